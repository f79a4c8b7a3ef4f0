"""The line searches, each checked against its own definition.

- ``wolfe``: the accepted step satisfies the strong Wolfe conditions with the constants the
  solvers use, c1 = 1e-4 and c2 = 0.9 (0.1 for steepest descent), evaluated here from f and
  ∇f at the returned step:
      φ(α) ≤ φ(0) + c1 α φ'(0)          (sufficient decrease, Armijo)
      |φ'(α)| ≤ c2 |φ'(0)|               (strong curvature)
  with φ(α) = f(x + α d). Two one-dimensional "traps" are built so that the first trial step
  α = 1 violates exactly one condition by a margin: a looser c1 or c2 would accept it.
- ``exact``: the returned α is the minimizer of φ, compared with the minimizer known in
  closed form.
- When no step decreases f (an ascent direction; f constant at rounding level) the search
  reports ``success = False`` with α = 0 and f unchanged; a trial point where f is NaN counts
  as +∞ and is never accepted.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from motionopt.solvers.linesearch import search

C1 = 1e-4


def rosenbrock(x):
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def rosenbrock_grad(x):
    return np.array([-400.0 * x[0] * (x[1] - x[0] ** 2) - 2.0 * (1.0 - x[0]), 200.0 * (x[1] - x[0] ** 2)])


def one_d(phi, dphi):
    """f, ∇f on R¹ from φ and φ' (x = α, d = 1)."""
    return (lambda x: float(phi(x[0]))), (lambda x: np.array([float(dphi(x[0]))]))


# φ(α) = −α + k α²/2, φ'(0) = −1, φ'(1) = k − 1 = −0.95: α = 1 satisfies Armijo and the strong
# curvature condition for c2 ≥ 0.95, but not for c2 = 0.9.
K_CURV = 0.05
CURVATURE_TRAP = one_d(lambda a: -a + 0.5 * K_CURV * a * a, lambda a: -1.0 + K_CURV * a)
# φ(α) = −α + b α² + c α³ with φ(1) = −1e-5 and φ'(1) = 0: α = 1 satisfies the curvature
# condition for any c2 and decreases φ, but by less than c1·α·|φ'(0)| = 1e-4.
_B, _C = 2.0 - 3e-5, -1.0 + 2e-5
ARMIJO_TRAP = one_d(lambda a: -a + _B * a * a + _C * a**3, lambda a: -1.0 + 2 * _B * a + 3 * _C * a * a)


def assert_strong_wolfe(f, grad, x, d, res, c2):
    f0, slope0 = f(x), float(grad(x) @ d)
    assert slope0 < 0
    assert res.success and res.alpha > 0
    xa = x + res.alpha * d
    assert res.fun == f(xa)
    assert res.fun <= f0 + C1 * res.alpha * slope0, "sufficient decrease (Armijo) violated"
    assert abs(float(grad(xa) @ d)) <= c2 * abs(slope0), "strong curvature condition violated"
    if res.grad is not None:
        np.testing.assert_allclose(res.grad, grad(xa), rtol=1e-13, atol=0)


def run(kind, f, grad, x, d, alpha0=1.0, c2=0.9):
    x = np.asarray(x, dtype=float)
    d = np.asarray(d, dtype=float)
    return search(kind, f, grad, x, d, f(x), grad(x), alpha0, c2=c2)


# --------------------------------------------------------------------------- strong Wolfe
# (from (2, 2) with c2 = 0.1 scipy's zoom gives up and the Armijo fallback answers; see below)
@pytest.mark.parametrize(
    ("x0", "c2"),
    [((-1.2, 1.0), 0.9), ((0.0, 0.0), 0.9), ((2.0, 2.0), 0.9), ((0.5, -0.3), 0.9)]
    + [((-1.2, 1.0), 0.1), ((0.0, 0.0), 0.1), ((0.5, -0.3), 0.1)],
)
def test_wolfe_steepest_direction_on_rosenbrock(x0, c2):
    x = np.array(x0)
    d = -rosenbrock_grad(x)
    # the first trial step of the solvers' steepest descent: 1/‖g‖
    res = run("wolfe", rosenbrock, rosenbrock_grad, x, d, alpha0=1.0 / np.linalg.norm(d), c2=c2)
    assert_strong_wolfe(rosenbrock, rosenbrock_grad, x, d, res, c2)


@pytest.mark.parametrize("x0", [(-1.2, 1.0), (2.0, 2.0), (0.5, -0.3)])
def test_wolfe_scaled_direction_on_rosenbrock(x0):
    # a direction of the wrong scale (100× the gradient): α = 1 overshoots and must be cut back
    x = np.array(x0)
    d = -100.0 * rosenbrock_grad(x)
    res = run("wolfe", rosenbrock, rosenbrock_grad, x, d)
    assert_strong_wolfe(rosenbrock, rosenbrock_grad, x, d, res, 0.9)
    assert res.alpha < 1.0


def test_wolfe_rejects_a_step_failing_only_the_curvature_condition():
    f, g = CURVATURE_TRAP
    res = run("wolfe", f, g, [0.0], [1.0])
    assert_strong_wolfe(f, g, np.zeros(1), np.ones(1), res, 0.9)
    assert res.alpha > 1.0  # the curvature condition asks for a longer step: |−1 + 0.05 α| ≤ 0.9 ⇔ α ≥ 2


def test_wolfe_rejects_a_step_failing_only_sufficient_decrease():
    f, g = ARMIJO_TRAP
    res = run("wolfe", f, g, [0.0], [1.0])
    assert_strong_wolfe(f, g, np.zeros(1), np.ones(1), res, 0.9)
    assert res.alpha < 1.0


@pytest.mark.parametrize(("alpha0", "expected"), [(4.0, 1.0), (3.0, 1.5), (1.0, 1.0), (0.3, 0.3)])
def test_wolfe_falls_back_to_armijo_backtracking_from_alpha0(alpha0, expected):
    # φ(α) = (α − 1)² but the "gradient" claims a constant slope −2, so |φ'(α)| ≤ 0.9·2 never holds and no
    # strong Wolfe step exists. The documented fallback halves α from alpha0 until
    # φ(α) ≤ φ(0) + c1 α φ'(0) = 1 − 2e-4 α: from 4: φ(4) = 9, φ(2) = 1 fail, φ(1) = 0 passes; from 3:
    # φ(3) = 4 fails, φ(1.5) = 0.25 passes; from 1 and from 0.3 the first trial passes.
    f = lambda x: float((x[0] - 1.0) ** 2)  # noqa: E731
    grad = lambda x: np.array([-2.0])  # noqa: E731
    res = run("wolfe", f, grad, [0.0], [1.0], alpha0=alpha0)
    assert res.success
    assert res.alpha == expected
    assert res.fun == (expected - 1.0) ** 2


def test_armijo_fallback_rejects_a_decrease_that_is_not_sufficient():
    # ARMIJO_TRAP's values, with a "gradient" of constant slope −1 (no strong Wolfe step exists):
    # φ(1) = −1e-5 decreases φ but not by c1·1·1 = 1e-4; φ(0.5) = −0.125005 does
    f = ARMIJO_TRAP[0]
    grad = lambda x: np.array([-1.0])  # noqa: E731
    res = run("wolfe", f, grad, [0.0], [1.0], alpha0=1.0)
    assert res.success and res.alpha == 0.5
    assert res.fun == f(np.array([0.5]))


# --------------------------------------------------------------------------- exact
@pytest.mark.parametrize(
    ("phi", "alpha_star", "alpha0"),
    [
        (lambda a: math.exp(a) - 2.0 * a, math.log(2.0), 1.0),  # argmin ln 2
        (lambda a: (a - 37.0) ** 2 + 5.0, 37.0, 1.0),  # far beyond the first trial: the bracket grows
        (lambda a: (a - 1e-3) ** 2, 1e-3, 1.0),  # far short of it: the bracket shrinks
        (lambda a: math.cosh(4.0 * (a - 0.3)) - 0.2 * a, 0.3 + math.asinh(0.05) / 4.0, 1.0),  # φ' = 4 sinh − 0.2
    ],
)
def test_exact_line_search_finds_the_minimizer(phi, alpha_star, alpha0):
    f = lambda x: float(phi(x[0]))  # noqa: E731
    grad = lambda x: np.array([(phi(x[0] + 1e-7) - phi(x[0] - 1e-7)) / 2e-7])  # noqa: E731  (not used by exact)
    res = run("exact", f, grad, [0.0], [1.0], alpha0=alpha0)
    assert res.success
    assert res.alpha == pytest.approx(alpha_star, rel=1e-5)
    assert res.fun == f(np.array([res.alpha]))
    assert res.fun < f(np.zeros(1))


def test_exact_line_search_along_a_direction_in_several_dimensions():
    # f = ½ xᵀ A x − bᵀx; along d from x the minimizer is α* = −(∇f·d) / (dᵀ A d)
    rng = np.random.default_rng(3)
    M = rng.normal(size=(5, 5))
    A = M @ M.T + 5 * np.eye(5)
    b = rng.normal(size=5)
    f = lambda x: float(0.5 * x @ A @ x - b @ x)  # noqa: E731
    grad = lambda x: A @ x - b  # noqa: E731
    x = rng.normal(size=5)
    d = -grad(x) + 0.3 * rng.normal(size=5)
    assert grad(x) @ d < 0
    res = run("exact", f, grad, x, d)
    alpha_star = -float(grad(x) @ d) / float(d @ A @ d)
    assert res.alpha == pytest.approx(alpha_star, rel=1e-5)
    # at the minimizer along d the slope vanishes (relative to the starting slope)
    assert abs(grad(x + res.alpha * d) @ d) <= 1e-4 * abs(grad(x) @ d)


# --------------------------------------------------------------------------- no progress
@pytest.mark.parametrize("kind", ["wolfe", "exact"])
def test_ascent_direction_reports_failure_and_no_step(kind):
    x = np.array([-1.2, 1.0])
    d = rosenbrock_grad(x)  # uphill
    f0 = rosenbrock(x)
    res = search(kind, rosenbrock, rosenbrock_grad, x, d, f0, rosenbrock_grad(x), 1.0)
    assert res.success is False
    assert res.alpha == 0.0
    assert res.fun == f0


@pytest.mark.parametrize("kind", ["wolfe", "exact"])
def test_flat_function_without_a_better_gradient_reports_failure(kind):
    # f is constant; the gradient claims a descent slope but never shrinks: nothing to accept
    f = lambda x: 1.0  # noqa: E731
    grad = lambda x: np.array([-1.0])  # noqa: E731
    res = search(kind, f, grad, np.zeros(1), np.ones(1), 1.0, grad(np.zeros(1)), 1.0)
    assert res.success is False and res.alpha == 0.0 and res.fun == 1.0


@pytest.mark.parametrize("kind", ["wolfe", "exact"])
def test_flat_at_rounding_level_accepts_a_step_that_reduces_the_gradient(kind):
    # f = 1 + 1e-30 (x − 3)² equals 1.0 in double precision everywhere near x = 0, while its
    # gradient 2e-30 (x − 3) (scaled here by 1e30 to be visible) shrinks toward x = 3: the
    # documented near-minimum fallback takes a step with f unchanged within rounding and a smaller ‖∇f‖
    f = lambda x: float(1.0 + 1e-30 * (x[0] - 3.0) ** 2)  # noqa: E731
    grad = lambda x: np.array([2.0 * (x[0] - 3.0)])  # noqa: E731
    x, d = np.zeros(1), np.ones(1)
    assert f(x + 2.0 * d) == f(x) == 1.0
    res = search(kind, f, grad, x, d, f(x), grad(x), 1.0)
    assert res.success and res.alpha > 0
    assert res.fun <= 1.0
    assert abs(grad(x + res.alpha * d)[0]) < abs(grad(x)[0])


@pytest.mark.parametrize("kind", ["wolfe", "exact"])
def test_a_nan_trial_point_is_never_accepted(kind):
    # φ(α) = (α − 1)² for α < 0.4, NaN beyond: the unconstrained minimizer α = 1 is out of reach
    def f(x):
        return float((x[0] - 1.0) ** 2) if x[0] < 0.4 else float("nan")

    def grad(x):
        return np.array([2.0 * (x[0] - 1.0)]) if x[0] < 0.4 else np.array([float("nan")])

    res = search(kind, f, grad, np.zeros(1), np.ones(1), 1.0, grad(np.zeros(1)), 1.0)
    assert res.success
    assert 0 < res.alpha < 0.4
    assert np.isfinite(res.fun) and res.fun < 1.0


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown line search"):
        run("armijo", rosenbrock, rosenbrock_grad, [0.0, 0.0], [1.0, 0.0])


def test_default_curvature_constant_is_0_9():
    # called as the quasi-Newton and Newton methods call it, without c2: the documented c2 = 0.9 holds
    f, g = CURVATURE_TRAP
    x, d = np.zeros(1), np.ones(1)
    res = search("wolfe", f, g, x, d, f(x), g(x), 1.0)
    assert_strong_wolfe(f, g, x, d, res, 0.9)
