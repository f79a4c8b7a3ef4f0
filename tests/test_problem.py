"""MotionProblem: the cost J, its exact gradient (eq. 13) and Hessian (eq. 14), the
Gauss–Newton variant, quadrature convergence and the boundary conditions.

Finite-difference tolerances: central differences with step h = 1e-5 on x (control
points in rad, O(1)) have truncation error ~h²·|J'''| and rounding error ~eps·|J|/h.
Measured on these problems the worst entry error relative to max|g| (or max|H|) is
~1e-11; we allow 1e-7, four orders of margin, while a wrong or missing term of eq. 13/14
shows up at the 1e-3 … 1 level.
"""

from __future__ import annotations

from functools import cache
from itertools import pairwise
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.interpolate import BSpline

from motionopt import MotionProblem, load_robot
from motionopt.problem_file import problem_from_dict, read_problem_file

ROOT = Path(__file__).resolve().parents[1]
LIFT = ROOT / "robots" / "two_link_lift.toml"
TALOS = ROOT / "robots" / "talos_arm_reach.toml"
H_FD = 1e-5
FD_RTOL = 1e-7


@cache
def _robot(source: str):
    return load_robot(source)


def make(path: Path, **overrides) -> MotionProblem:
    """The problem of ``path`` with fields replaced (robots are loaded once per session)."""
    spec = read_problem_file(path)
    spec.update(overrides)
    return problem_from_dict(spec, robot=_robot(spec["robot"]))


def random_x(p: MotionProblem, seed: int, scale: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return p.initial_guess() + scale * rng.normal(size=p.size)


def fd_gradient(p: MotionProblem, x: np.ndarray, h: float = H_FD) -> np.ndarray:
    g = np.empty(x.size)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        g[i] = (p.cost(x + e) - p.cost(x - e)) / (2 * h)
    return g


def fd_hessian(p: MotionProblem, x: np.ndarray, h: float = H_FD) -> np.ndarray:
    H = np.empty((x.size, x.size))
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        H[:, i] = (p.gradient(x + e) - p.gradient(x - e)) / (2 * h)
    return H


def rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / max(1.0, np.abs(ref).max()))


# --------------------------------------------------------------------------- cost
def test_cost_at_linear_initial_guess_of_lifting_problem():
    p = make(LIFT)
    # the documented value, to 3 decimals
    assert round(p.cost(p.initial_guess()), 3) == 696.547


def _independent_cost(p: MotionProblem, x: np.ndarray) -> float:
    """½ Σ_k w_k τ_kᵀ W τ_k with q, v, a from scipy's BSpline on the problem's knots and
    control points, τ from pinocchio.rnea one node at a time, nodes from numpy's
    Gauss–Legendre rule mapped onto each knot span."""
    P = p.control_points(x)
    d = p.degree
    knots = p.basis.knots
    spline = BSpline(knots, P, d)
    vel, acc = spline.derivative(1), spline.derivative(2)
    breaks = np.unique(knots)
    gx, gw = np.polynomial.legendre.leggauss(p.quadrature)
    model = p.robot.model
    data = model.createData()
    total = 0.0
    for lo, hi in pairwise(breaks):
        for xi, wi in zip(gx, gw, strict=True):
            t = 0.5 * (hi - lo) * xi + 0.5 * (hi + lo)
            w = 0.5 * (hi - lo) * wi
            q, v, a = spline(t), vel(t), acc(t)
            tau = pin.rnea(model, data, p.robot.to_pinocchio(q), v, a)
            total += 0.5 * w * float(tau @ (p.weights * tau))
    return total


@pytest.mark.parametrize(
    ("path", "overrides"),
    [
        (LIFT, {}),
        (LIFT, {"weights": [2.0, 0.5], "degree": 4, "control_points": 10, "boundary": "position"}),
        (TALOS, {}),
    ],
    ids=["lift", "lift-variant", "talos"],
)
def test_cost_matches_independent_pinocchio_evaluation(path, overrides):
    p = make(path, **overrides)
    for x in (p.initial_guess(), random_x(p, seed=11)):
        ref = _independent_cost(p, x)
        # same quadrature, same dynamics: only summation-order rounding differs (1e-12 relative)
        assert p.cost(x) == pytest.approx(ref, rel=1e-12)
    # and the nodes we built are the problem's nodes (so the comparison is at the same points)
    breaks = np.unique(p.basis.knots)
    gx, _ = np.polynomial.legendre.leggauss(p.quadrature)
    nodes = (0.5 * np.diff(breaks)[:, None] * gx + 0.5 * (breaks[:-1] + breaks[1:])[:, None]).ravel()
    np.testing.assert_allclose(p.basis.nodes, nodes, rtol=1e-14, atol=1e-15)


def test_cost_scales_linearly_with_weights():
    p1 = make(LIFT)
    p2 = make(LIFT, weights=[3.0, 0.0])
    p3 = make(LIFT, weights=[0.0, 1.0])
    x = random_x(p1, seed=5)
    # J is linear in W: J(diag(3, 0)) + 3·J(diag(0, 1)) = 3·J(I)
    assert p2.cost(x) + 3 * p3.cost(x) == pytest.approx(3 * p1.cost(x), rel=1e-12)


# --------------------------------------------------------------------------- derivatives
LIFT_CASES = [
    {},
    {"boundary": "position"},
    {"weights": [2.0, 0.3]},
    {"degree": 2},
    {"degree": 4, "control_points": 10},
    {"degree": 4, "control_points": 10, "boundary": "position", "weights": [0.7, 1.9], "quadrature": 6},
]
TALOS_CASES = [
    {},
    {"boundary": "position"},
    {"weights": [1.0, 2.0, 3.0, 0.5, 0.5, 0.1, 4.0]},
    {"degree": 2},
    {"degree": 4},
]


def _case_id(case: dict) -> str:
    return "-".join(f"{k}={v}" for k, v in case.items()) or "default"


@pytest.mark.parametrize("overrides", LIFT_CASES, ids=_case_id)
def test_gradient_and_hessian_vs_finite_differences_lift(overrides):
    p = make(LIFT, **overrides)
    for seed in range(4):
        x = p.initial_guess() if seed == 0 else random_x(p, seed)
        g, H = p.gradient(x), p.hessian(x)
        assert g.shape == (p.size,) and H.shape == (p.size, p.size)
        assert rel_err(g, fd_gradient(p, x)) < FD_RTOL
        assert rel_err(H, fd_hessian(p, x)) < FD_RTOL
        # exact Hessian of a smooth function: symmetric up to rounding
        np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())


@pytest.mark.parametrize("overrides", TALOS_CASES, ids=_case_id)
def test_gradient_and_hessian_vs_finite_differences_talos(overrides):
    # 7 dof, 35 (or 49) variables: one random point per variant keeps this ~0.5 s each
    p = make(TALOS, **overrides)
    x = random_x(p, seed=len(overrides) + 20)
    g, H = p.gradient(x), p.hessian(x)
    assert rel_err(g, fd_gradient(p, x)) < FD_RTOL
    assert rel_err(H, fd_hessian(p, x)) < FD_RTOL
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())


def test_cost_and_gradient_agree_with_separate_calls():
    p = make(LIFT)
    x = random_x(p, seed=3)
    f, g = p.cost_and_gradient(x)
    q = make(LIFT)  # fresh cache
    assert f == q.cost(x)
    np.testing.assert_array_equal(g, q.gradient(x))
    # the cache must not serve a stale value at a new point
    y = x + 1e-3
    assert p.cost(y) == q.cost(y) and p.cost(y) != f


# --------------------------------------------------------------------------- Gauss–Newton
def _first_term(p: MotionProblem, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∫ ∂τᵀ/∂x W ∂τ/∂x dt by quadrature, ∂τ/∂x at the nodes by central differences of sample()."""
    nodes, w = p.basis.nodes, p.basis.node_weights
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        cols.append(((p.sample(x + e, nodes).tau - p.sample(x - e, nodes).tau) / (2 * h)).ravel())
    Jt = np.array(cols).T  # (N·nv, size)
    scale = np.repeat(w, p.nv) * np.tile(p.weights, nodes.size)
    return Jt.T @ (scale[:, None] * Jt)


@pytest.mark.parametrize(
    ("path", "overrides"),
    [(LIFT, {}), (LIFT, {"weights": [2.0, 0.3]}), (TALOS, {})],
    ids=["lift", "lift-weights", "talos"],
)
def test_gauss_newton_is_the_first_term(path, overrides):
    exact = make(path, **overrides)
    gn = make(path, hessian="gauss-newton", **overrides)
    x = random_x(exact, seed=7)
    H_gn, H = gn.hessian(x), exact.hessian(x)
    # FD Jacobian of τ: relative error ~1e-9 on J_τ, squared into the product → 1e-7 of max|H_gn|
    assert rel_err(H_gn, _first_term(gn, x)) < 1e-6
    # PSD: eigenvalues ≥ 0 up to rounding of a (size × size) product, 1e-10 of the largest
    ev = np.linalg.eigvalsh(H_gn)
    assert ev.min() >= -1e-10 * ev.max()
    # away from τ ≡ 0 the second term of eq. (14) is not small
    assert np.abs(H - H_gn).max() > 1e-2 * np.abs(H).max()
    # the Hessian choice does not touch J or its gradient
    assert gn.cost(x) == exact.cost(x)
    np.testing.assert_array_equal(gn.gradient(x), exact.gradient(x))


def test_gauss_newton_equals_exact_at_zero_torque():
    # hanging at rest (q1 = π/2, q2 = 0): gravity torque is zero, so τ ≡ 0 along the constant
    # trajectory and the second term of eq. (14) (weighted by τ) vanishes.
    robot = _robot(read_problem_file(LIFT)["robot"])
    hang = [np.pi / 2, 0.0]
    exact = MotionProblem(robot, hang, hang)
    gn = MotionProblem(robot, hang, hang, hessian="gauss-newton")
    x = exact.initial_guess()
    tau = exact.sample(x, exact.basis.nodes).tau
    assert np.abs(tau).max() < 1e-10
    assert exact.cost(x) < 1e-20
    np.testing.assert_allclose(exact.gradient(x), 0.0, atol=1e-10)
    H, H_gn = exact.hessian(x), gn.hessian(x)
    # |τ| ≲ 1e-12 times second derivatives O(10): the difference is pure rounding
    np.testing.assert_allclose(H, H_gn, rtol=0, atol=1e-9 * np.abs(H).max())
    assert np.abs(H).max() > 1.0


# --------------------------------------------------------------------------- quadrature
@pytest.mark.parametrize("seed", [None, 1, 2])
def test_cost_converges_with_quadrature_order(seed):
    ref_p = make(LIFT, quadrature=20)
    x = ref_p.initial_guess() if seed is None else random_x(ref_p, seed)
    J20 = ref_p.cost(x)
    diffs = [abs(make(LIFT, quadrature=k).cost(x) - J20) for k in (1, 2, 4, 8)]
    # Gauss–Legendre converges quickly for this smooth integrand: every doubling must shrink the error,
    # and 8 nodes per span must be close (1e-8 relative) to 20.
    assert all(a > b for a, b in pairwise(diffs)), diffs
    assert diffs[-1] < 1e-8 * J20
    assert diffs[0] > 1e-6 * J20  # a single node per span is visibly inexact (the test can fail)


# --------------------------------------------------------------------------- boundaries
@pytest.mark.parametrize("boundary", ["rest", "position"])
@pytest.mark.parametrize("path", [LIFT, TALOS], ids=["lift", "talos"])
def test_control_points_keep_boundary_values(path, boundary):
    p = make(path, boundary=boundary)
    fixed = 2 if boundary == "rest" else 1
    assert p.size == (p.m - 2 * fixed) * p.nv
    for seed in range(3):
        x = random_x(p, seed, scale=1.0)
        P = p.control_points(x)
        assert P.shape == (p.m, p.nv)
        for r in range(fixed):
            np.testing.assert_array_equal(P[r], p.q0)
            np.testing.assert_array_equal(P[p.m - 1 - r], p.qf)
        np.testing.assert_array_equal(P[fixed : p.m - fixed].ravel(), x)
        np.testing.assert_array_equal(p.x_from_control_points(P), x)
        tr = p.sample(x, np.array([0.0, p.tf]))
        # the clamped spline interpolates its end control points
        np.testing.assert_allclose(tr.q[0], p.q0, atol=1e-12)
        np.testing.assert_allclose(tr.q[1], p.qf, atol=1e-12)
        if boundary == "rest":
            # v(0) = d/Δ (p_2 − p_1) = 0 and v(tf) = 0; rounding of ±(d/Δ)·q: 1e-12 · d/Δ · |q|
            np.testing.assert_allclose(tr.v, 0.0, atol=1e-10)
        else:
            # the end velocities are free: for a random x they are not zero
            assert np.abs(tr.v).max() > 1e-3


def test_sample_shapes_and_default_grid():
    p = make(LIFT)
    x = random_x(p, 4)
    tr = p.sample(x, 57)
    assert tr.t.shape == (57,)
    assert tr.t[0] == 0.0 and tr.t[-1] == p.tf
    for arr in (tr.q, tr.v, tr.a, tr.tau):
        assert arr.shape == (57, p.nv)
        assert np.all(np.isfinite(arr))
    # sample(x, nodes) reproduces the quadrature J
    nodes = p.basis.nodes
    tau = p.sample(x, nodes).tau
    J = 0.5 * np.sum(p.basis.node_weights[:, None] * p.weights * tau**2)
    assert J == pytest.approx(p.cost(x), rel=1e-12)


def test_initial_guess_is_the_linear_interpolation():
    p = make(LIFT)
    P = p.control_points(p.initial_guess())
    s = np.arange(p.m) / (p.m - 1)
    expected = p.q0 + s[:, None] * (p.qf - p.q0)
    np.testing.assert_allclose(P[p.free], expected[p.free], rtol=1e-15, atol=1e-15)
    # the sampled path stays on the joint-space line between q0 and qf
    q = p.sample(p.initial_guess(), 50).q
    direction = (p.qf - p.q0) / np.linalg.norm(p.qf - p.q0)
    off_line = (q - p.q0) - ((q - p.q0) @ direction)[:, None] * direction
    np.testing.assert_allclose(off_line, 0.0, atol=1e-12)
