"""The limited solve, checked independently of the code that enforces the limits: the spline
sampled on a dense grid (≥ 20 points per knot span) with scipy's BSpline, torques from
pinocchio.rnea; on the shipped robots, ur5 / ur10 and a tree with prismatic joints (panda)."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from helpers import ROOT, lift
from scipy.interpolate import BSpline
from scipy.optimize import linprog

import motionopt
from motionopt import MotionoptError, MotionProblem, load_robot
from motionopt.constraints import derivative_matrix
from motionopt.limits import Limits
from motionopt.problem_file import load_problem
from motionopt.solvers.constrained import InfeasibleError
from motionopt.solvers.result import INFEASIBLE

PER_SPAN = 25


def independent_use(problem, x, limits: Limits) -> dict:
    """Per kind, the largest |value| / limit over a dense grid (position: |q − mid| / half-width)."""
    d = problem.degree
    interior = problem.basis.knots[d : problem.m + 1]
    t = np.concatenate([np.linspace(a, b, PER_SPAN, endpoint=False) for a, b in itertools.pairwise(interior)])
    t = np.append(t, problem.tf)
    s = BSpline(problem.basis.knots, problem.control_points(x), d)
    q, v, a = s(t), s.derivative(1)(t), s.derivative(2)(t)
    r = problem.robot
    data = r.model.createData()
    tau = np.array([pin.rnea(r.model, data, r.to_pinocchio(q[k]), v[k], a[k]) for k in range(t.size)])
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(limits.lower) & np.isfinite(limits.upper)
        mid = np.where(ok, (limits.lower + limits.upper) / 2, 0)
        half = np.where(ok, (limits.upper - limits.lower) / 2, np.inf)
        out["position"] = np.max(np.abs(q - mid) / half)
        out["velocity"] = np.max(np.abs(v) / limits.velocity)
        out["acceleration"] = np.max(np.abs(a) / limits.acceleration)
        out["torque"] = np.max(np.abs(tau) / limits.torque)
    return out


def assert_within(problem, res, tol_torque=1e-3):
    use = independent_use(problem, res.x, problem.limits)
    assert use["position"] <= 1 + 1e-9 and use["velocity"] <= 1 + 1e-9 and use["acceleration"] <= 1 + 1e-9, use
    assert use["torque"] <= 1 + tol_torque, use
    return use


def test_talos_within_all_limits_and_at_least_as_low_as_slsqp():
    p = load_problem(ROOT / "robots" / "talos_arm_reach.toml")
    assert p.constrained
    res = motionopt.solve(p)
    assert res.success and res.status == 0, res.message
    use = assert_within(p, res)
    # SLSQP fed Pinocchio's J, ∇J and torque Jacobians with the same constraints reaches 11.87738
    assert res.fun <= 11.8774
    assert use["position"] > 0.999 and use["velocity"] > 0.999 and use["torque"] < 0.5  # what binds (the issue)
    kinds = {(a["kind"], a["joint"]) for a in res.active}
    assert ("position", "arm_left_2_joint") in kinds and any(k == "velocity" for k, _ in kinds)
    assert res.limit_use["velocity"]["percent"] == pytest.approx(100 * use["velocity"], abs=1e-3)


def test_ur10_command_of_the_issue_is_inside_all_limits():
    r = load_robot("ur10")
    p = MotionProblem(r, r.neutral(), [1.0, -1.2, 1.5, -0.8, 0.7, 0.5], tf=2.0)
    res = motionopt.solve(p)
    assert res.success, res.message
    assert_within(p, res)
    unlimited = MotionProblem(r, r.neutral(), [1.0, -1.2, 1.5, -0.8, 0.7, 0.5], tf=2.0, limits=None)
    free = motionopt.solve(unlimited)
    assert independent_use(p, free.x, p.limits)["velocity"] > 5  # the unconstrained optimum spins a wrist


def test_panda_tree_with_prismatic_fingers():
    pa = load_robot("panda")
    q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.5, 0.01, 0.01])
    qf = q0 + np.array([1.0, 0.5, -0.5, 0.8, 0.7, -0.6, 1.0, 0.02, 0.02])
    p = MotionProblem(pa, q0, qf, tf=1.0)
    res = motionopt.solve(p)
    assert res.success, res.message
    assert_within(p, res)


def test_torque_binding_between_nodes_is_refined_by_the_dense_check():
    r = load_robot("ur5")
    lim = Limits.from_model(r, torque={"shoulder_pan_joint": 60.0, "shoulder_lift_joint": 60.0, "elbow_joint": 30.0})
    q0 = r.neutral()
    p = MotionProblem(r, q0, q0 + np.array([0.8, -0.6, 0.9, 0.0, 0.5, 0.0]), tf=2.0, limits=lim)
    res = motionopt.solve(p)
    assert res.success, res.message
    assert res.refinements >= 1 and res.check_times  # the nodes alone let the torque overshoot between them
    use = assert_within(p, res)
    assert use["torque"] > 0.999


def test_acceleration_limits_hold_at_every_instant():
    r = load_robot("ur5")
    lim = Limits.from_model(r, acceleration={n: 3.0 for n in r.joint_names})
    p = MotionProblem(r, r.neutral(), r.neutral() + np.array([0.8, -0.6, 0.9, 0.0, 0.5, 0.0]), tf=2.0, limits=lim)
    res = motionopt.solve(p)
    assert res.success, res.message
    use = assert_within(p, res)
    assert use["acceleration"] > 0.999


def test_via_points_are_passed():
    r = load_robot("ur5")
    q0 = r.neutral()
    qf = q0 + np.array([0.8, -0.6, 0.9, 0.0, 0.5, 0.0])
    via = [(0.7, {"shoulder_pan_joint": -0.3}), (1.3, [None, None, 1.2, None, None, None])]
    p = MotionProblem(r, q0, qf, tf=2.0, via=via)
    res = motionopt.solve(p)
    assert res.success, res.message
    s = BSpline(p.basis.knots, p.control_points(res.x), p.degree)
    assert s(0.7)[0] == pytest.approx(-0.3, abs=1e-9) and s(1.3)[2] == pytest.approx(1.2, abs=1e-9)
    assert_within(p, res)


def test_infeasible_travel_is_stated_before_solving_with_the_shortest_tf():
    r = load_robot("ur5")
    q0 = r.neutral()
    qf = q0.copy()
    qf[2] += 1.5  # 1.5 rad in 0.3 s at 3.15 rad/s
    p = MotionProblem(r, q0, qf, tf=0.3)
    with pytest.raises(InfeasibleError) as e:
        motionopt.solve(p)
    msg = str(e.value)
    assert "elbow_joint" in msg and "velocity limit 3.15" in msg and "tf ≥" in msg and "\n" not in msg
    tf_min = float(msg.split("tf ≥ ")[1].split(" s")[0])
    # independently: the velocity control points of the elbow (scipy's derivative coefficients are
    # D P) admit the travel at 1.01·tf_min and not at 0.99·tf_min (an LP on the free points)
    for factor, feasible in ((1.01, True), (0.99, False)):
        q = MotionProblem(r, q0, qf, tf=factor * tf_min, limits=None)
        D = derivative_matrix(q.basis.knots, q.degree)
        P_fix = q.control_points(np.zeros(q.size))[:, 2]
        Df = D[:, q.free]
        off = D @ P_fix
        A = np.vstack([Df, -Df])
        b = np.concatenate([3.15 - off, 3.15 + off])
        assert (linprog(np.zeros(q.free.size), A_ub=A, b_ub=b, bounds=(None, None)).status == 0) is feasible


def test_unreachable_torque_ends_with_the_least_violating_motion():
    robot = load_robot(str(ROOT / "robots" / "two_link_planar.urdf"))
    lim = Limits.from_model(robot, torque={"shoulder": 2.0})  # gravity alone needs ≈ 15 N·m at the end
    p = MotionProblem(robot, [np.pi / 2, 0.0], [0.0, 0.0], tf=1.0, limits=lim)
    res = motionopt.solve(p, max_iter=60)
    assert res.status == INFEASIBLE and not res.success
    assert "torque limit of joint 'shoulder'" in res.message


def test_position_limit_excursion_of_the_unconstrained_optimum_is_removed():
    p = load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False)
    assert not p.constrained
    free = motionopt.solve(p)
    lim = Limits.from_model(p.robot)
    assert independent_use(p, free.x, lim)["position"] > 2  # the gripper goes ~2.8 rad past its range


def test_q0_outside_position_override_is_refused():
    r = load_robot("ur5")
    with pytest.raises(MotionoptError, match="outside the position limits"):
        MotionProblem(r, r.neutral(), r.neutral() + 0.1, limits={"position": {"elbow_joint": [0.5, 1.0]}})


def test_locked_joint_outside_its_limits_is_refused_like_q0():
    pa = load_robot("panda", lock={"panda_finger_joint1": 0.5, "panda_finger_joint2": 0.01})  # range [0, 0.04] m
    q0 = np.array([0, -0.5, 0, -2.0, 0, 1.5, 0.5])
    with pytest.raises(MotionoptError, match=r"locked joint 'panda_finger_joint1' = 0\.5 is outside its limits"):
        MotionProblem(pa, q0, q0 + 0.1)
    MotionProblem(pa, q0, q0 + 0.1, allow_outside_limits=True)
    ok = load_robot("panda", lock={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02})
    MotionProblem(ok, q0, q0 + 0.1)


def test_forty_random_talos_goals_converge_within_all_limits():
    """The batch of robots/talos_arm_batch.toml (qf uniform inside the joint limits): every
    limited solve converges and the motion holds every limit on an independent dense grid.
    (Before the merit-optimal slack reset, 23 of the 40 stalled at the iteration cap.)"""
    from motionopt.batch.config import read_batch
    from motionopt.batch.worker import build_problem

    batch = read_batch(ROOT / "robots" / "talos_arm_batch.toml")
    assert len(batch.items) == 40
    iterations = []
    for item in batch.items:
        p = build_problem(item.table)
        res = motionopt.solve(p, **dict(batch.solver))
        assert res.success and res.status == 0, (item.table["qf"], res.message)
        assert_within(p, res)
        iterations.append(res.nit)
    assert max(iterations) < 100, iterations


def test_start_far_over_the_torque_limits_converges_within_them():
    """The 2-link lift in 1 s with torque limits 16 / 6 N·m: the linear initial guess needs about
    six times the elbow's limit; the solve still ends converged and inside every limit."""
    p = lift(tf=1.0, limits={"torque": {"shoulder": 16.0, "elbow": 6.0}})
    start = independent_use(p, p.initial_guess(), p.limits)
    assert start["torque"] > 5
    res = motionopt.solve(p)
    assert res.success and res.status == 0, res.message
    use = assert_within(p, res)
    assert use["torque"] > 0.999  # the limit binds


def test_fine_spline_reaches_the_gap_test():
    """talos_arm_reach with 65 control points: the objective is scaled by ~1e-6 (its start
    gradient is ~4e7) and there are thousands of rows, so a fixed floor of μ would keep Σ s z
    above the gap test forever; the solve must converge, inside every limit, below the
    9-point J (a finer spline contains the coarse one)."""
    from motionopt.problem_file import problem_from_dict, read_problem_file

    spec = read_problem_file(ROOT / "robots" / "talos_arm_reach.toml")
    spec["control_points"] = 65
    p = problem_from_dict(spec)
    res = motionopt.solve(p)
    assert res.success and res.status == 0, res.message
    assert_within(p, res)
    assert res.fun <= 11.8774


def test_duals_that_do_not_fit_the_rows_are_ignored():
    p = load_problem(ROOT / "robots" / "talos_arm_reach.toml")
    cold = motionopt.solve(p)
    odd = motionopt.solve(p, duals=np.ones(3))
    np.testing.assert_array_equal(odd.x, cold.x)
    assert odd.nit == cold.nit
    again = motionopt.solve(p, x0=cold.x, duals=cold.multipliers)  # the solution itself, with its duals
    assert again.success and again.nit < cold.nit / 2 and again.fun == pytest.approx(cold.fun, abs=1e-9)


def test_allow_outside_limits_widens_the_position_limits_just_enough():
    """talos_arm_reach with every model limit scaled by 0.9: q0 = neutral sits on the model's lower
    limit of arm_left_2_joint (0 rad), outside the scaled range. allow_outside_limits widens that
    range to start at q0 and keeps the rest; the motion holds the widened range (dense check)."""
    p0 = load_problem(ROOT / "robots" / "talos_arm_reach.toml")
    with pytest.raises(MotionoptError, match=r"allow_outside_limits = true in a problem file"):
        MotionProblem(p0.robot, p0.robot.neutral(), p0.qf, tf=1.5, limits={"scale": 0.9})
    p = MotionProblem(p0.robot, p0.robot.neutral(), p0.qf, tf=1.5, limits={"scale": 0.9}, allow_outside_limits=True)
    scaled = Limits.from_model(p0.robot, scale=0.9)
    want_lo = np.where(np.isfinite(scaled.lower), np.minimum(scaled.lower, np.minimum(p.q0, p.qf)), scaled.lower)
    want_hi = np.where(np.isfinite(scaled.upper), np.maximum(scaled.upper, np.maximum(p.q0, p.qf)), scaled.upper)
    np.testing.assert_array_equal(p.limits.lower, want_lo)
    np.testing.assert_array_equal(p.limits.upper, want_hi)
    j = p.robot.joint_names.index("arm_left_2_joint")
    assert p.limits.lower[j] == 0.0 and p.limits.upper[j] == scaled.upper[j]  # only the side q0 needs
    res = motionopt.solve(p)
    assert res.success, res.message
    assert_within(p, res)
