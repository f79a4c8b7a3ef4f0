"""The banded trust-region subproblem against an independent dense solution."""

from __future__ import annotations

import numpy as np
import pytest

from motionopt.solvers.trust_step import banded_matvec, solve_trust_region_subproblem, to_banded


def _banded_symmetric(rng, n, bw, shift):
    A = rng.normal(size=(n, n))
    H = A + A.T
    H[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > bw] = 0.0
    return H + shift * np.eye(n)


def _reference(g, H, radius):
    """Global minimizer of gᵀp + ½pᵀHp on ‖p‖ ≤ Δ from the dense eigendecomposition and
    bisection on the secular equation ‖p(λ)‖ = Δ (Nocedal & Wright, Thm. 4.1)."""
    w, U = np.linalg.eigh(H)
    c = U.T @ g

    def p_of(lam):
        return -U @ (c / (w + lam))

    if w[0] > 0 and np.linalg.norm(p_of(0.0)) <= radius:
        return p_of(0.0)
    lo = max(0.0, -w[0])
    mask = w > w[0] + 1e-12 * abs(w).max()
    if np.linalg.norm(c[~mask]) < 1e-14 * np.linalg.norm(c):  # hard case candidate
        p = -U[:, mask] @ (c[mask] / (w[mask] + lo))
        if np.linalg.norm(p) <= radius:
            tau = np.sqrt(radius**2 - p @ p)
            return p + tau * U[:, 0]
    hi = lo + np.linalg.norm(g) / radius + abs(w).max()
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(p_of(mid)) > radius:
            lo = mid
        else:
            hi = mid
    return p_of(hi)


def _model(g, H, p):
    return g @ p + 0.5 * p @ H @ p


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shift, radius", [(12.0, 100.0), (12.0, 0.05), (0.0, 0.3), (-4.0, 2.0)])
def test_subproblem_matches_dense_reference(seed, shift, radius):
    rng = np.random.default_rng(seed)
    n, bw = 30, 5
    H = _banded_symmetric(rng, n, bw, shift)
    g = rng.normal(size=n)
    step = solve_trust_region_subproblem(g, to_banded(H, bw), radius, rtol=1e-6)
    ref = _reference(g, H, radius)
    assert np.linalg.norm(step.p) <= radius * (1 + 1e-12)
    m, m_ref = _model(g, H, step.p), _model(g, H, ref)
    assert m == pytest.approx(m_ref, rel=1e-6, abs=1e-12)
    assert step.predicted == pytest.approx(-m, rel=1e-12)
    if np.linalg.eigvalsh(H)[0] < 0:
        assert step.boundary and step.min_eigenvalue == pytest.approx(np.linalg.eigvalsh(H)[0], rel=1e-10)


def test_hard_case_moves_along_negative_curvature():
    rng = np.random.default_rng(7)
    n, bw = 20, 3
    H = _banded_symmetric(rng, n, bw, 0.0)
    w, U = np.linalg.eigh(H)
    assert w[0] < 0
    g = U[:, 1:] @ rng.normal(size=n - 1) * 1e-3  # orthogonal to v₁, small: ‖p(−λ₁)‖ < Δ
    radius = 1.0
    step = solve_trust_region_subproblem(g, to_banded(H, bw), radius, rtol=1e-6)
    assert step.hard_case
    assert np.linalg.norm(step.p) == pytest.approx(radius, rel=1e-9)
    assert _model(g, H, step.p) == pytest.approx(_model(g, H, _reference(g, H, radius)), rel=1e-6)


def test_zero_gradient_at_a_saddle_steps_downhill():
    H = np.diag([2.0, -1.0, 3.0])
    step = solve_trust_region_subproblem(np.zeros(3), to_banded(H, 0), 0.5)
    assert _model(np.zeros(3), H, step.p) == pytest.approx(-0.5 * 0.25)
    assert abs(step.p[1]) == pytest.approx(0.5)


def test_banded_matvec():
    rng = np.random.default_rng(3)
    H = _banded_symmetric(rng, 15, 4, 0.0)
    p = rng.normal(size=15)
    np.testing.assert_allclose(banded_matvec(to_banded(H, 4), p), H @ p, rtol=1e-13, atol=1e-13)
