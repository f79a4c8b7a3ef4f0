"""The constraint rows on the control points, against independent references: scipy's BSpline
derivative, the spline on a dense grid, finite differences of τ from Pinocchio, and the
Hessian of J."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from scipy.interpolate import BSpline
from scipy.optimize import linprog

from motionopt import MotionProblem, load_robot
from motionopt.constraints import (
    LinearConstraints,
    TorqueConstraints,
    derivative_matrix,
    lagrangian_hessian,
)
from motionopt.dynamics import DynamicsEvaluation
from motionopt.limits import Limits
from motionopt.via import via_constraints

RNG = np.random.default_rng(7)


def problem_for(name, m=9, boundary="rest", limits=None, tf=1.5, **kw):
    robot = load_robot(name)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -3.0)
    hi = np.where(np.isfinite(robot.upper), robot.upper, 3.0)
    q0 = lo + 0.3 * (hi - lo)
    qf = lo + 0.6 * (hi - lo)
    return MotionProblem(robot, q0, qf, tf=tf, control_points=m, boundary=boundary, limits=limits, **kw)


@pytest.mark.parametrize("degree", [2, 3, 4, 5])
def test_derivative_matrix_matches_scipy(degree):
    p = problem_for("ur5", m=10, degree=degree)
    knots = p.basis.knots
    P = RNG.normal(size=(p.m, 3))
    D = derivative_matrix(knots, degree)
    ref = BSpline(knots, P, degree).derivative()
    np.testing.assert_allclose(D @ P, ref.c[: p.m - 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ref.t, knots[1:-1])


def dense_spline(p, x, per_span=25):
    """q, q̇, q̈ on ≥ 20 points per span, from scipy's BSpline (not the problem's basis)."""
    d = p.degree
    interior = p.basis.knots[d : p.m + 1]
    t = np.concatenate([np.linspace(a, b, per_span, endpoint=False) for a, b in itertools.pairwise(interior)])
    t = np.append(t, p.tf)
    s = BSpline(p.basis.knots, p.control_points(x), d)
    return t, s(t), s.derivative(1)(t), s.derivative(2)(t)


@pytest.mark.parametrize("boundary", ["rest", "position"])
def test_rows_bound_the_whole_spline(boundary):
    """Random control points that satisfy the rows keep q, q̇, q̈ inside the limits at every
    instant of a dense grid (the convex-hull guarantee), and some come close to the limits."""
    robot = load_robot("ur5")
    limits = Limits.from_model(robot, acceleration={n: 12.0 for n in robot.joint_names})
    p = problem_for("ur5", boundary=boundary, limits=limits, tf=3.0)
    lin, trouble = LinearConstraints.from_limits(p, limits)
    assert not trouble
    best = {"position": 0.0, "velocity": 0.0, "acceleration": 0.0}
    A = lin.A.toarray()
    A_ub = np.vstack([A, -A])
    b_ub = np.concatenate([lin.upper - lin.offset, lin.offset - lin.lower])
    for _ in range(30):
        # a vertex of the feasible set: many rows exactly at their bound
        res = linprog(RNG.normal(size=p.size), A_ub=A_ub, b_ub=b_ub, bounds=(None, None), method="highs")
        assert res.status == 0
        x = res.x
        _, q, v, a = dense_spline(p, x)
        mid, half = (limits.lower + limits.upper) / 2, (limits.upper - limits.lower) / 2
        ratios = {
            "position": np.max(np.abs(q - mid) / half),
            "velocity": np.max(np.abs(v) / limits.velocity),
            "acceleration": np.max(np.abs(a) / limits.acceleration),
        }
        for k, r in ratios.items():
            assert r <= 1 + 1e-9, (k, r)
            best[k] = max(best[k], r)
    assert min(best.values()) > 0.9  # the rows are tight, not merely safe


def test_rows_are_the_derivative_control_points():
    """A row value is exactly the derivative spline's control point (scipy), so a violated row
    is a violated control point; position rows are the control points themselves."""
    robot = load_robot("ur5")
    limits = Limits.from_model(robot, acceleration={n: 12.0 for n in robot.joint_names})
    p = problem_for("ur5", limits=limits)
    lin, _ = LinearConstraints.from_limits(p, limits)
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)
    s = BSpline(p.basis.knots, p.control_points(x), p.degree)
    coef = {
        "position": s.c[: p.m],
        "velocity": s.derivative(1).c[: p.m - 1],
        "acceleration": s.derivative(2).c[: p.m - 2],
    }
    u = lin.values(x)
    for r in range(u.size):
        assert u[r] == pytest.approx(coef[lin.kind[r]][lin.index[r], lin.joint[r]], rel=1e-12, abs=1e-12)
    assert {"position", "velocity", "acceleration"} == set(lin.kind)
    assert lin.A.shape == (u.size, p.size)


def test_via_rows_put_the_spline_through_the_points():
    p = problem_for("ur5")
    via = [(0.5, [0.1, None, 0.3, None, None, -0.2]), (1.1, {"elbow_joint": 1.0})]
    rows = via_constraints(p, via, p.robot.joint_names)
    x = p.initial_guess() + RNG.normal(scale=0.3, size=p.size)
    s = BSpline(p.basis.knots, p.control_points(x), p.degree)
    residual = rows.values(x) - rows.lower
    want = np.array([s(0.5)[0] - 0.1, s(0.5)[2] - 0.3, s(0.5)[5] + 0.2, s(1.1)[2] - 1.0])
    np.testing.assert_allclose(residual, want, atol=1e-12)


def pin_tau(robot, q, v, a):
    model, data = robot.model, robot.model.createData()
    return np.array([pin.rnea(model, data, robot.to_pinocchio(q[k]), v[k], a[k]) for k in range(len(q))])


@pytest.mark.parametrize("name", ["ur5", "panda", "talos_arm"])
def test_torque_values_and_jacobian_against_pinocchio_and_fd(name):
    robot = load_robot(name)
    limits = Limits.from_model(robot)
    p = problem_for(name, limits=limits)
    extra = [0.123, 0.777, 1.4]
    tq = TorqueConstraints(p, limits, extra)
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)

    def values(x):
        P = p.control_points(x)
        t = tq.times
        B, dB, ddB = p.basis.evaluate(t)
        return pin_tau(robot, B @ P, dB @ P, ddB @ P)[:, tq.joints].ravel()

    P = p.control_points(x)
    b = p.basis
    dyn = DynamicsEvaluation(robot, b.B @ P, b.dB @ P, b.ddB @ P)
    ext = tq.extra_dynamics(x)
    np.testing.assert_allclose(tq.values(dyn.tau, ext), values(x), rtol=1e-10, atol=1e-10)
    Jac = tq.jacobian(dyn, ext).toarray()
    h = 1e-6
    fd = np.column_stack([(values(x + h * e) - values(x - h * e)) / (2 * h) for e in np.eye(p.size)])
    np.testing.assert_allclose(Jac, fd, rtol=1e-6, atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.parametrize("name", ["two_link", "ur5"])
def test_lagrangian_hessian(name):
    if name == "two_link":
        robot = load_robot("robots/two_link_planar.urdf")
        p = MotionProblem(robot, [1.5, 0.0], [0.0, 0.0], limits=None)
    else:
        robot = load_robot(name)
        p = problem_for(name)
    limits = Limits.from_model(robot)
    tq = TorqueConstraints(p, limits, [0.31, 0.62])
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)
    b = p.basis

    def parts(x):
        P = p.control_points(x)
        dyn = DynamicsEvaluation(robot, b.B @ P, b.dB @ P, b.ddB @ P)
        return dyn, tq.extra_dynamics(x)

    dyn, ext = parts(x)
    zero = np.zeros_like(dyn.tau)
    # ν = 0, scale 2: twice the Hessian of J (eq. 14)
    np.testing.assert_allclose(lagrangian_hessian(p, dyn, 2.0, zero, tq), 2 * p.hessian(x), rtol=1e-11, atol=1e-9)
    nu = RNG.normal(size=tq.count)
    lam_nodes, lam_extra = tq.multipliers(nu)
    H = lagrangian_hessian(p, dyn, 1.0, lam_nodes, tq, ext, lam_extra)

    def grad_lagrangian(x):  # ∇J + (∂τ/∂x)ᵀ ν, with the Jacobian checked against FD above
        d, e = parts(x)
        return p.gradient(x) + tq.jacobian(d, e).T @ nu

    h = 1e-6
    fd = np.column_stack([(grad_lagrangian(x + h * e) - grad_lagrangian(x - h * e)) / (2 * h) for e in np.eye(p.size)])
    np.testing.assert_allclose(H, fd, rtol=1e-6, atol=1e-6 * np.max(np.abs(fd)))
    np.testing.assert_allclose(H, H.T, atol=1e-9 * np.max(np.abs(H)))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_interior_point_rows_products_against_finite_differences_of_pinocchio(name):
    """The block form of the row Jacobian G (linear rows, ± torque rows at the nodes and at
    extra check times, fixed boundary points dropped): G Δx, Gᵀ z and Gᵀ diag(σ) G against the
    matrix of central differences of the rows computed from Pinocchio's rnea."""
    from motionopt.solvers.constrained import _Evaluation
    from motionopt.solvers.ipm_system import RowSystem

    robot = load_robot(name)
    limits = Limits.from_model(robot, acceleration={n: 4.0 for n in robot.joint_names})
    p = problem_for(name, limits=limits)
    lin, _ = LinearConstraints.from_limits(p, limits)
    tq = TorqueConstraints(p, limits, [0.123, 0.777, 1.4])
    rows = RowSystem(p, lin, tq)
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)

    def g(x):
        P = p.control_points(x)
        B, dB, ddB = p.basis.evaluate(tq.times)
        u = pin_tau(robot, B @ P, dB @ P, ddB @ P)[:, tq.joints].ravel() / rows.tau_scale
        return np.concatenate([rows.G_lin @ x + rows.h_lin, u - 1, -u - 1])

    np.testing.assert_allclose(rows.values(x, _Evaluation(p, tq, x)), g(x), rtol=1e-10, atol=1e-10)
    h = 1e-6
    G = np.column_stack([(g(x + h * e) - g(x - h * e)) / (2 * h) for e in np.eye(p.size)])
    Gm = rows.jacobian(_Evaluation(p, tq, x))
    assert Gm.shape == G.shape and rows.n_lin > 0 and rows.n_t > 0
    dx, z, sigma = RNG.normal(size=p.size), RNG.random(G.shape[0]), RNG.random(G.shape[0])
    scale = np.max(np.abs(G))
    np.testing.assert_allclose(Gm @ dx, G @ dx, rtol=1e-6, atol=1e-6 * scale * np.abs(dx).sum())
    np.testing.assert_allclose(Gm.rmatvec(z), G.T @ z, rtol=1e-6, atol=1e-6 * scale * z.sum())
    want = G.T @ (sigma[:, None] * G)
    np.testing.assert_allclose(Gm.gram(sigma), want, rtol=1e-5, atol=1e-6 * np.max(np.abs(want)))
