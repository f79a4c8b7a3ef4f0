"""Trust-region Newton, the relative stopping rule and multi-start, against independent references:
scipy's trust-exact on the same derivatives, and the physics of scaling a robot's inertia."""

from __future__ import annotations

import re
from functools import cache

import numpy as np
import pytest
import scipy.optimize
from helpers import LIFT, ROOT

from motionopt import MotionProblem, load_robot, solve
from motionopt.problem_file import load_problem
from motionopt.spec import SolverOptions
from motionopt.stopping import StoppingRule

URDF = (ROOT / "robots" / "two_link_planar.urdf").read_text()


@cache
def _scaled_arm(tmp_dir: str, s: float):
    """The 2-link arm with every mass and inertia scaled by s (a URDF of its own)."""
    text = re.sub(r'mass value="([^"]+)"', lambda m: f'mass value="{float(m.group(1)) * s!r}"', URDF)
    text = re.sub(r'(i[xyz][xyz])="([^"]+)"', lambda m: f'{m.group(1)}="{float(m.group(2)) * s!r}"', text)
    assert text != URDF or s == 1.0
    path = f"{tmp_dir}/arm_{s!r}.urdf"
    with open(path, "w") as fh:
        fh.write(text)
    return load_robot(path)


def _lift_on(robot, **kw):
    kw.setdefault("limits", None)  # the paper's unconstrained lifting problem
    return MotionProblem(robot, [np.pi / 2, 0.0], [0.0, 0.0], tf=1.0, control_points=9, **kw)


@pytest.fixture(scope="module")
def tmp_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("arms"))


def _scipy_trust_exact(problem, x0=None, gtol=1e-10):
    """The reference: scipy's trust-exact fed the problem's J, ∇J, ∇²J."""
    x0 = problem.initial_guess() if x0 is None else x0
    r = scipy.optimize.minimize(
        problem.cost_and_gradient, x0, jac=True, hess=problem.hessian, method="trust-exact",
        options={"gtol": gtol, "maxiter": 500},
    )  # fmt: skip
    return r


def test_default_solve_of_the_lifting_problem_finds_the_lower_minimum():
    p = load_problem(LIFT)
    r = solve(p)
    assert r.method == "trust-region" and r.success
    ref = _scipy_trust_exact(p)
    assert ref.fun == pytest.approx(36.716, abs=5e-4)  # the minimum the issue names
    assert r.fun == pytest.approx(ref.fun, rel=1e-10)
    np.testing.assert_allclose(r.x, ref.x, atol=1e-6)
    # the paper's line-search Newton, same guess, lands in the other minimum
    assert solve(p, method="newton", tol=1e-2).fun == pytest.approx(51.087, abs=5e-4)


def test_matches_scipy_trust_exact_on_seven_joints():
    p = load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False)  # the paper's problem
    r = solve(p, rtol=1e-9)
    ref = _scipy_trust_exact(p)
    assert r.success
    assert r.fun == pytest.approx(ref.fun, rel=1e-10)
    np.testing.assert_allclose(r.x, ref.x, atol=1e-5)
    assert r.nit <= r.nhev <= r.nit + 1  # one Hessian per accepted step (+ the last iterate's)


def test_scaling_every_inertia_leaves_iterates_and_iteration_count(tmp_dir):
    a = solve(_lift_on(_scaled_arm(tmp_dir, 1.0)))
    b = solve(_lift_on(_scaled_arm(tmp_dir, 1e-3)))
    assert a.success and b.success
    # τ is linear in masses and inertias: J scales by s², the minimizer does not move
    assert b.fun == pytest.approx(1e-6 * a.fun, rel=1e-9)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-9)
    assert b.nit == a.nit and b.nfev == a.nfev
    np.testing.assert_allclose(b.history["fun"], 1e-6 * np.array(a.history["fun"]), rtol=1e-8)


@pytest.mark.parametrize("method", ["trust-region", "newton"])
def test_light_robot_stops_near_its_optimum(tmp_dir, method):
    p = _lift_on(_scaled_arm(tmp_dir, 0.0165))  # J ≈ 0.01 at its optimum
    r = solve(p, method=method)
    ref = _scipy_trust_exact(p, x0=r.x, gtol=1e-14)  # polish the same minimum independently
    assert 0.005 < ref.fun < 0.02
    assert r.success
    assert abs(r.fun - ref.fun) <= 1e-4 * ref.fun


def test_absolute_rule_on_the_light_robot_stops_far_from_the_optimum(tmp_dir):
    """Why the rule had to change: the paper's ‖g‖ < 1e-2 is met before the optimum."""
    p = _lift_on(_scaled_arm(tmp_dir, 0.0165))
    r = solve(p, method="newton", stop="absolute", tol=1e-2)
    ref = _scipy_trust_exact(p, x0=r.x, gtol=1e-14)
    assert r.success and r.fun - ref.fun > 1e-3 * ref.fun


def test_relative_rule_threshold_and_the_implied_rule():
    rule = StoppingRule("relative", 1e-2, 1e-6, f0=100.0)
    assert rule.threshold(36.0) == pytest.approx(3.6e-5)
    assert rule.threshold(0.0) == pytest.approx(1e-6 * 1e-6 * 100.0)  # the J₀ floor
    assert SolverOptions().stop == "relative"
    assert SolverOptions(tol=1e-6).stop == "absolute"
    assert SolverOptions().replace(tol=1e-6).stop == "absolute"
    assert SolverOptions(tol=1e-6).replace(rtol=1e-8).stop == "relative"
    assert SolverOptions.from_dict({"tol": 1e-3}).stop == "absolute"
    assert SolverOptions.from_dict({"tol": 1e-3, "stop": "relative"}).stop == "relative"


def test_coarse_stage_reaches_the_fine_optimum_of_41_control_points():
    p = load_problem(LIFT, control_points=41)
    r = solve(p)
    assert r.success and "trust-region (coarse)" in r.history["method"]
    assert r.fun <= 34.70  # the continuous-time optimum is ≈ 34.69
    ref = _scipy_trust_exact(p, x0=r.x, gtol=1e-12)
    assert r.fun == pytest.approx(ref.fun, rel=1e-10)
    direct = solve(p, coarse=0)  # without the coarse stage: another minimum of this problem
    assert "trust-region (coarse)" not in direct.history["method"] and direct.fun > r.fun


def test_overflowing_trial_steps_are_rejected():
    p = load_problem(LIFT)
    r = solve(p, radius=1e12, max_radius=1e12)  # the first trial steps overflow: J = inf
    assert r.success and np.isfinite(r.fun) and r.nfev > r.nit + 1


def test_multistart_lists_both_minima_of_the_lifting_problem():
    p = load_problem(LIFT)
    r = solve(p, starts=6, seed=3, workers=2)
    funs = [m["fun"] for m in r.minima]
    assert funs == sorted(funs)
    assert any(abs(f - 36.716) < 5e-4 for f in funs) and any(abs(f - 51.087) < 5e-4 for f in funs)
    assert sum(m["count"] for m in r.minima) <= r.starts == 6
    assert r.fun == pytest.approx(funs[0], rel=1e-12) and r.success
    for m in r.minima:  # each listed minimum is a stationary point of J
        assert np.linalg.norm(p.gradient(m["x"])) <= 1e-6 * m["fun"]
    again = solve(p, starts=6, seed=3, workers=1)  # another pool size: the same answer
    assert [(m["fun"], m["count"]) for m in again.minima] == [(m["fun"], m["count"]) for m in r.minima]
