"""The modified Newton step d = −H̃⁻¹ g, checked on small matrices whose answer is worked out by hand.

Documented rule: where H is positive definite, H̃ = H (pure Newton, banded Cholesky); where
the factorization fails, H̃ = U diag(max(|λ_i|, δ)) Uᵀ with δ = 1e-6 · max|λ| (negative
eigenvalues flipped, tiny ones floored).
"""

from __future__ import annotations

import numpy as np
import pytest

from motionopt.solvers.newton import newton_direction, to_banded

S = 1.0 / np.sqrt(2.0)


def test_positive_definite_is_pure_newton():
    # H = [[4, 1], [1, 3]], H⁻¹ = [[3, −1], [−1, 4]] / 11, g = (1, 2): d = −H⁻¹g = −(1, 7)/11
    d, modified = newton_direction(np.array([[4.0, 1.0], [1.0, 3.0]]), np.array([1.0, 2.0]))
    assert modified is False
    np.testing.assert_allclose(d, [-1.0 / 11.0, -7.0 / 11.0], rtol=1e-14, atol=0)


def test_positive_definite_banded():
    # the tridiagonal T = tridiag(−1, 2, −1) of size 3 has T⁻¹ = [[3, 2, 1], [2, 4, 2], [1, 2, 3]] / 4;
    # with g = (1, 0, 0): d = −(3, 2, 1)/4, through the banded factorization (bandwidth 1)
    T = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    d, modified = newton_direction(T, np.array([1.0, 0.0, 0.0]), bandwidth=1)
    assert modified is False
    np.testing.assert_allclose(d, [-0.75, -0.5, -0.25], rtol=1e-14, atol=0)


def test_indefinite_eigenvalues_are_flipped():
    # H = [[1, 3], [3, 1]] = 4 u uᵀ − 2 w wᵀ with u = (1, 1)/√2, w = (1, −1)/√2 (indefinite).
    # H̃ = 4 u uᵀ + 2 w wᵀ. For g = (1, 0): u·g = w·g = 1/√2, so
    # d = −(u (1/√2)/4 + w (1/√2)/2) = −((1, 1)/8 + (1, −1)/4) = (−3/8, 1/8).
    # (Shifting by a multiple of I, or clipping −2 up to δ, gives a different step.)
    H = np.array([[1.0, 3.0], [3.0, 1.0]])
    g = np.array([1.0, 0.0])
    d, modified = newton_direction(H, g)
    assert modified is True
    np.testing.assert_allclose(d, [-0.375, 0.125], rtol=1e-13, atol=1e-15)
    assert g @ d < 0  # a descent direction, which the pure Newton step −H⁻¹g = (1/8, −3/8) is not
    np.testing.assert_allclose(-np.linalg.solve(H, g), [0.125, -0.375], rtol=1e-13)


def test_indefinite_banded_matrix():
    # diag(2, −1, 3) in band storage (bandwidth 1, zero off-diagonals): H̃ = diag(2, 1, 3)
    H = np.diag([2.0, -1.0, 3.0])
    d, modified = newton_direction(H, np.array([2.0, 1.0, 3.0]), bandwidth=1)
    assert modified is True
    np.testing.assert_allclose(d, [-1.0, -1.0, -1.0], rtol=1e-14, atol=0)


def test_tiny_eigenvalues_are_floored_at_1e_minus_6_of_the_largest():
    # H = R diag(1, −1e-9) Rᵀ (R: rotation by 45°): |−1e-9| is below δ = 1e-6 · 1, so H̃ = R diag(1, 1e-6) Rᵀ.
    # For g = R (1, 1): d = −R (1/1, 1/1e-6) = −R (1, 1e6). Without the floor it would be −R (1, 1e9).
    R = np.array([[S, -S], [S, S]])
    H = R @ np.diag([1.0, -1e-9]) @ R.T
    g = R @ np.array([1.0, 1.0])
    d, modified = newton_direction(H, g)
    assert modified is True
    np.testing.assert_allclose(R.T @ d, [-1.0, -1e6], rtol=1e-6)


def test_singular_positive_semidefinite_is_modified_too():
    # diag(5, 0): Cholesky cannot factor a zero pivot; the zero eigenvalue is floored at 5e-6
    d, modified = newton_direction(np.diag([5.0, 0.0]), np.array([1.0, 1e-6]))
    assert modified is True
    np.testing.assert_allclose(d, [-0.2, -0.2], rtol=1e-9)


def test_random_indefinite_matrix_against_the_formula():
    # a random symmetric indefinite matrix, with the spectrum set so that δ matters for one eigenvalue
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lam = np.array([10.0, 3.0, -2.0, 0.5, -4e-6, 1e-9])
    H = Q @ np.diag(lam) @ Q.T
    H = 0.5 * (H + H.T)
    g = rng.normal(size=6)
    d, modified = newton_direction(H, g)
    assert modified is True
    floored = np.array([10.0, 3.0, 2.0, 0.5, 1e-5, 1e-5])  # |λ|, at least 1e-6 · 10
    expected = -Q @ ((Q.T @ g) / floored)
    np.testing.assert_allclose(d, expected, rtol=1e-7)


def test_to_banded_layout():
    # lower band storage: ab[k, j] = H[j + k, j]
    H = np.array([[1.0, 2.0, 0.0], [2.0, 3.0, 4.0], [0.0, 4.0, 5.0]])
    np.testing.assert_array_equal(to_banded(H, 1), [[1.0, 3.0, 5.0], [2.0, 4.0, 0.0]])


@pytest.mark.parametrize("n", [1, 4])
def test_zero_gradient_gives_zero_step(n):
    d, _ = newton_direction(np.eye(n) * 3.0, np.zeros(n))
    np.testing.assert_array_equal(d, np.zeros(n))
