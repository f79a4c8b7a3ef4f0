"""The paper's comparison (motionopt/study.py): compare, its table, the label of the minimum reached."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import lift

from motionopt import MotionProblem, compare, load_robot, solve
from motionopt.study import describe_minimum, format_table, joint_units

CAPS = {"steepest": 20}


@pytest.fixture(scope="module")
def study():
    calls: dict[str, list[int]] = {}
    results = compare(lift(), max_iter=CAPS, callback=lambda m, info: calls.setdefault(m, []).append(info["iteration"]))
    return results, calls


def test_every_method_runs_from_the_same_guess_with_the_same_options(study):
    results, _ = study
    assert list(results) == ["newton", "bfgs", "steepest", "hybrid"]
    p = lift()
    for method, r in results.items():
        assert r.method == method and r.tol == 1e-2 and r.line_search == "wolfe"
        assert r.history["fun"][0] == pytest.approx(696.547, abs=5e-4)  # the linear guess
        # each run is the run solve() makes on its own with the same options
        alone = solve(p, method, tol=1e-2, max_iter=CAPS.get(method))
        np.testing.assert_array_equal(r.x, alone.x)
        assert (r.nit, r.nfev, r.njev, r.nhev) == (alone.nit, alone.nfev, alone.njev, alone.nhev)
    assert results["steepest"].nit == 20 and not results["steepest"].success
    for m in ("newton", "bfgs", "hybrid"):
        assert results[m].success


def test_callback_gets_every_iteration_of_every_method(study):
    results, calls = study
    assert list(calls) == list(results)
    for m, its in calls.items():
        assert its == list(range(results[m].nit + 1)), m


def test_tolerance_and_line_search_reach_every_run():
    results = compare(lift(), ["newton", "bfgs"], tol=1e-6, line_search="exact")
    for r in results.values():
        assert r.success and r.grad_norm < 1e-6 and r.tol == 1e-6 and r.line_search == "exact"


def test_study_cap_of_steepest_descent_is_1000():
    # README: steepest descent "hits its cap of 1000 iterations" in the study; tol is out of reach in 1000,
    # so a run capped at 1000 stops there. Checked with a one-step run of the same cap: the cap is the option.
    r = compare(lift(), ["steepest"], max_iter={"steepest": 1})["steepest"]
    assert r.nit == 1
    from motionopt.spec import STUDY_MAX_ITER

    assert STUDY_MAX_ITER["steepest"] == 1000


def test_an_interrupt_ends_the_comparison():
    def stop(method, info):
        if method == "bfgs" and info["iteration"] == 3:
            raise KeyboardInterrupt

    results = compare(lift(), callback=stop)
    assert list(results) == ["newton", "bfgs"]
    assert results["newton"].success and not results["newton"].interrupted
    assert results["bfgs"].interrupted and results["bfgs"].nit == 3


def test_table_rows_are_the_results(study):
    results, _ = study
    lines = format_table(results).splitlines()
    assert lines[0].split("|")[1].strip() == "method"
    assert set(lines[1].replace("|", "").replace(":", "")) == {"-"}  # the Markdown separator row
    rows = {cells[0]: cells for cells in ([c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:])}
    assert list(rows) == list(results)
    for m, r in results.items():
        cells = rows[m]
        assert int(cells[1]) == r.nit
        assert float(cells[2]) == pytest.approx(r.fun, abs=1e-6)
        assert float(cells[3]) == pytest.approx(r.grad_norm, rel=1e-2)
        assert (int(cells[5]), int(cells[6]), int(cells[7])) == (r.nfev, r.njev, r.nhev)
        assert cells[8] == ("converged" if r.success else "not converged")
    assert len({len(ln) for ln in lines}) == 1  # aligned


def test_describe_minimum_names_the_elbow_fold(study):
    results, _ = study
    # README: from the linear guess the methods reach J = 51.087, the elbow folding up by +2.5 rad at mid-motion
    label = describe_minimum(results["newton"])
    _, elbow = label.split(" rad")[:2]
    assert label.count("rad") == 2
    assert float(elbow) == pytest.approx(2.5, abs=0.1)


def test_joint_units_of_a_robot_with_prismatic_fingers():
    robot = load_robot("panda")
    units = joint_units(robot)
    fingers = [j for j, name in enumerate(robot.joint_names) if "finger" in name]
    assert len(fingers) == 2
    assert [units[j] for j in fingers] == ["m", "m"]
    assert all(u == "rad" for j, u in enumerate(units) if j not in fingers)
    # describe_minimum labels the fingers' excursion in metres
    q0 = 0.5 * (robot.lower + robot.upper)
    p = MotionProblem(robot, q0, q0 + 0.01, tf=1.0, control_points=5)
    label = describe_minimum(solve(p, "newton", max_iter=0))
    assert label.split()[1::2] == units


def test_compare_on_a_limited_problem_keeps_every_method_inside_the_model_limits():
    """compare on robots/talos_arm_reach.toml with the model's limits (the gripper's position and
    several velocities bind): every method's motion, rebuilt with scipy's BSpline on a dense grid,
    stays within the URDF's position and velocity limits read from Pinocchio's model."""
    from helpers import ROOT
    from scipy.interpolate import BSpline

    from motionopt.problem_file import load_problem

    problem = load_problem(ROOT / "robots" / "talos_arm_reach.toml")
    assert problem.limits is not None
    unlimited = solve(load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False), "newton")
    model = problem.robot.model
    lo, hi, vmax = model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit
    t = np.linspace(0.0, problem.tf, 20 * (problem.m - problem.degree) + 1)

    def worst(result):
        s = BSpline(problem.basis.knots, result.control_points(), problem.degree)
        q, v = s(t), s.derivative(1)(t)
        return max(float(np.max(q - hi)), float(np.max(lo - q))), float(np.max(np.abs(v) / vmax))

    assert worst(unlimited)[0] > 0.1  # the paper's problem leaves the limits: the check can fail
    results = compare(problem, methods=("newton", "bfgs"), max_iter={"bfgs": 300})
    for method, r in results.items():
        over_position, velocity_use = worst(r)
        assert over_position <= 1e-6 * np.max(hi - lo), method
        assert velocity_use <= 1.0 + 1e-6, method
        assert r.fun <= 1.001 * 11.8774, method  # the SLSQP reference of the limited problem


def test_table_of_a_limited_problem_heads_its_residual_column_kkt(tmp_path):
    from helpers import ROOT

    from motionopt import load_result
    from motionopt.problem_file import load_problem

    limited = solve(load_problem(ROOT / "robots" / "talos_arm_reach.toml"))
    assert format_table({"newton": limited}).splitlines()[0].split("|")[4].strip() == "KKT"
    assert format_table({"newton": solve(lift(), "newton")}).splitlines()[0].split("|")[4].strip() == "‖g‖"
    limited.save(tmp_path / "r.json")
    assert load_result(tmp_path / "r.json").residual_name == "KKT residual"  # a loaded result knows it too


def test_compare_warms_the_kernels_up_at_the_initial_guess_before_the_first_run(monkeypatch):
    """J, ∇J and the Hessian are evaluated once at the linear guess before any method starts (so the
    first method's time holds no one-off kernel loading); the runs' counts are those of solve() alone
    (test_every_method_runs_from_the_same_guess_with_the_same_options)."""
    problem = lift()
    before: list = []
    started = []
    evaluate = problem.evaluate

    def spy(x):
        e = evaluate(x)
        if not started:
            before.append(e)
        return e

    def solve_spy(*args, **kwargs):
        started.append(True)
        return solve(*args, **kwargs)

    problem.evaluate = spy
    monkeypatch.setattr("motionopt.study.solve", solve_spy)
    compare(problem, ["newton"])
    assert started
    x0 = problem.initial_guess()
    warm = [e for e in before if np.array_equal(e.x, x0) and {"cost", "gradient", "hessian"} <= set(vars(e))]
    assert warm, [sorted(vars(e)) for e in before]


def test_compare_imports_the_line_searches_scipy_before_the_first_run():
    """In a fresh process (the command line's case), scipy.optimize, which the line searches import
    on first use, is imported before the first method's run starts."""
    import subprocess
    import sys

    from helpers import LIFT

    code = (
        "import sys\n"
        "import motionopt.study as s\n"
        "from motionopt.problem_file import problem_from_dict, read_problem_file\n"
        "seen = []\n"
        "solve = s.solve\n"
        "s.solve = lambda *a, **k: seen.append('scipy.optimize' in sys.modules) or solve(*a, **k)\n"
        f"s.compare(problem_from_dict(read_problem_file({str(LIFT)!r})), ['newton'])\n"
        "print(seen)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[True]", proc.stdout
