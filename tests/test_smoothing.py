"""Velocity and acceleration cost terms: J_s against an independent dense integration with
scipy's BSpline, ∇J and ∇²J against finite differences, and their effect."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import BSpline

import motionopt
from motionopt import MotionProblem, load_robot

RNG = np.random.default_rng(3)


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def make(robot, **kw):
    q0 = robot.neutral()
    return MotionProblem(robot, q0, q0 + np.array([0.8, -0.6, 0.9, 0.0, 0.5, 0.0]), tf=2.0, **kw)


def test_cost_term_is_the_integral(ur5):
    Wv = np.array([0.1, 0.2, 0.0, 0.5, 1.0, 3.0])
    Wa = np.array([0.0, 0.01, 0.02, 0.0, 0.3, 0.1])
    p = make(ur5, limits=None, velocity_weights=Wv, acceleration_weights=Wa)
    plain = make(ur5, limits=None)
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)
    s = BSpline(p.basis.knots, p.control_points(x), p.degree)
    v, a = s.derivative(1), s.derivative(2)
    ref = 0.5 * sum(
        quad(lambda t, j=j: Wv[j] * v(t)[j] ** 2 + Wa[j] * a(t)[j] ** 2, ka, kb, limit=200)[0]
        for j in range(6)
        for ka, kb in zip(p.basis.knots[3:-4], p.basis.knots[4:-3])
    )
    assert p.cost(x) - plain.cost(x) == pytest.approx(ref, rel=1e-10)


def test_gradient_and_hessian_against_finite_differences(ur5):
    p = make(ur5, limits=None, velocity_weights=[0.3] * 6, acceleration_weights=0.05)
    x = p.initial_guess() + RNG.normal(scale=0.2, size=p.size)
    h = 1e-6
    E = np.eye(p.size)
    fd_g = np.array([(p.cost(x + h * e) - p.cost(x - h * e)) / (2 * h) for e in E])
    np.testing.assert_allclose(p.gradient(x), fd_g, rtol=1e-6, atol=1e-6 * np.abs(fd_g).max())
    fd_h = np.column_stack([(p.gradient(x + h * e) - p.gradient(x - h * e)) / (2 * h) for e in E])
    np.testing.assert_allclose(p.hessian(x), fd_h, rtol=1e-6, atol=1e-6 * np.abs(fd_h).max())


def test_damping_a_light_joint_slows_it_and_round_trips(ur5, tmp_path):
    Wv = np.array([0, 0, 0, 0, 0, 50.0])
    p = make(ur5, velocity_weights=Wv)
    plain = motionopt.solve(make(ur5))
    damped = motionopt.solve(p)
    assert damped.success
    vmax = lambda r: np.abs(r.sample(400).v[:, 5]).max()  # noqa: E731
    assert vmax(damped) < 0.5 * vmax(plain)
    damped.save(tmp_path / "r.json")
    back = motionopt.load_result(tmp_path / "r.json")
    assert back.problem.velocity_weights.tolist() == Wv.tolist()
    assert back.problem.cost(damped.x) == pytest.approx(damped.fun, rel=1e-12)


def test_bad_weights(ur5):
    with pytest.raises(motionopt.MotionoptError, match="velocity_weights must be non-negative"):
        make(ur5, velocity_weights=[-1, 0, 0, 0, 0, 0])
    with pytest.raises(motionopt.MotionoptError, match="acceleration_weights must have 6 entries"):
        make(ur5, acceleration_weights=[1, 2])
