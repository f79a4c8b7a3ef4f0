"""Numerical trouble is handled, never a crash: indefinite and singular Hessians, a line
search that cannot decrease J, overflow (NaN/inf) during a run, and the iteration cap.

In every case ``solve`` returns (no exception) a finite iterate with ``success``,
``status`` and a message saying what happened, and the CLI exits 0 or 1 with the
result file written.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import LIFT, lift, run_motionopt

from motionopt import MotionoptError, load_problem, load_result, load_robot, solve
from motionopt.solvers import newton_direction

ROOT = Path(__file__).resolve().parents[1]
# overflow is what these tests provoke: numpy's RuntimeWarnings about it are expected
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")
# status codes of motionopt.solvers
CONVERGED, MAX_ITER, LINE_SEARCH_FAILED, NOT_FINITE = 0, 1, 2, 3


def run_cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = run_motionopt(*argv, cwd=cwd)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert "motionopt: error:" not in proc.stderr, proc.stderr
    return proc


# --------------------------------------------------------------------------- indefinite Hessian
def test_hessian_is_indefinite_at_the_linear_initial_guess_and_newton_still_descends():
    p = lift()
    x = p.initial_guess()
    H, g = p.hessian(x), p.gradient(x)
    eig = np.linalg.eigvalsh(H)
    assert eig[0] < -1.0 < 1.0 < eig[-1], eig  # clearly indefinite (≈ −32.4 and −21.7 here)
    d, modified = newton_direction(H, g)
    assert modified  # H itself was not used
    assert np.all(np.isfinite(d)) and g @ d < 0  # a descent direction
    # ... and a good one: J decreases along it
    assert p.cost(x + 1e-3 * d) < p.cost(x)
    r = solve(lift(), "newton")
    assert r.success and r.status == CONVERGED
    assert r.history["fun"][-1] < r.history["fun"][0]
    assert all(b <= a for a, b in zip(r.history["fun"], r.history["fun"][1:], strict=False))
    assert np.linalg.eigvalsh(p.hessian(r.x))[0] > 0  # a strict local minimum


@pytest.mark.parametrize(
    "H",
    [
        np.diag([2.0, -3.0, 0.5]),  # indefinite
        np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, -1e-9]]),  # indefinite, eigenvalues 3, −1, −1e-9
        np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 2.0]]),  # singular (eigenvalue 0)
        np.diag([1.0, 0.0, 0.0]),  # singular, rank 1
        np.zeros((3, 3)) + 1e-300 * np.eye(3),  # numerically zero
    ],
    ids=["indefinite", "indefinite-nearly-singular", "singular", "rank-1", "tiny"],
)
def test_newton_direction_on_indefinite_and_singular_matrices(H):
    """The modified Newton step (motionopt.solvers.newton_direction, which replaced
    modified_cholesky) is finite and a descent direction whatever H is."""
    g = np.array([0.3, -1.0, 0.2])
    d, modified = newton_direction(H, g)
    assert modified
    assert d.shape == g.shape and np.all(np.isfinite(d))
    assert g @ d < 0


def test_newton_direction_is_the_newton_step_where_h_is_positive_definite():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    H = A @ A.T + 6 * np.eye(6)
    g = rng.normal(size=6)
    d, modified = newton_direction(H, g)
    assert not modified
    np.testing.assert_allclose(d, -np.linalg.solve(H, g), rtol=1e-12)


# --------------------------------------------------------------------------- line search failure
@pytest.fixture(scope="module")
def minimum():
    r = solve(lift(), "newton", tol=1e-7)
    assert r.success
    return r


@pytest.mark.parametrize("method", ["newton", "bfgs", "steepest", "hybrid"])
def test_line_search_that_cannot_decrease_j_stops_cleanly(minimum, method):
    """From the minimum with an unreachable tolerance no step decreases J beyond rounding."""
    p = lift()
    J0 = p.cost(minimum.x)
    r = solve(p, method, tol=1e-300, max_iter=60, x0=minimum.x)
    assert not r.success
    assert r.status in (MAX_ITER, LINE_SEARCH_FAILED), r.message
    if r.status == LINE_SEARCH_FAILED:
        assert "line search could not decrease J" in r.message and "best iterate" in r.message
    else:
        assert "max_iter" in r.message
    assert np.all(np.isfinite(r.x)) and np.isfinite(r.fun)
    assert r.fun <= J0  # the best iterate: never worse than the start
    assert r.fun == pytest.approx(p.cost(r.x), rel=1e-15)


def test_line_search_failure_reaches_the_cli_as_exit_1(tmp_path, minimum):
    minimum.save(tmp_path / "min.json")
    proc = run_cli("optimize", LIFT, "--init", "min.json", "--tol", "1e-300", "-o", "again.json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    doc = json.loads((tmp_path / "again.json").read_text())
    assert doc["success"] is False and doc["status"] in (MAX_ITER, LINE_SEARCH_FAILED)
    assert doc["fun"] <= doc["history"]["fun"][0]  # not worse than where this run started


# --------------------------------------------------------------------------- NaN / inf
@pytest.mark.parametrize(
    ("method", "tf"),
    [(m, tf) for m in ("newton", "bfgs", "steepest") for tf in (1e-12, 1e-40, 1e-80)],
)
def test_absurdly_short_motion_stops_with_a_finite_iterate(method, tf):
    """Torques ~1/tf²: J reaches 1e242 at tf = 1e-80, and trial points of the line search
    overflow (J = +inf, even the trajectory itself at bfgs/steepest steps), which the line
    search rejects; no exception, a finite best iterate."""
    p = lift(tf=tf)
    J0 = p.cost(p.initial_guess())
    r = solve(p, method, max_iter=40)
    assert np.all(np.isfinite(r.x)) and np.isfinite(r.fun)
    assert r.fun <= J0
    assert r.message
    assert r.success == (r.status == CONVERGED)


@pytest.mark.parametrize("method", ["newton", "trust-region"])  # the line-search driver and the trust region
def test_overflow_at_the_start_is_reported_not_raised(method):
    p = lift(tf=1e-150)  # states finite (~1e300), torques² overflow
    r = solve(p, method)
    assert not r.success and r.status == NOT_FINITE
    assert "not finite at the initial guess" in r.message
    assert np.all(np.isfinite(r.x))
    np.testing.assert_array_equal(r.x, p.initial_guess())
    assert r.nit == 0 and len(r.history["fun"]) == 1


HEAVY_URDF = """<?xml version="1.0"?>
<robot name="neutron_star_arm">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1e300"/>
      <inertia ixx="1e299" ixy="0" ixz="0" iyy="1e299" iyz="0" izz="1e299"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
</robot>
"""


def test_robot_whose_torques_overflow(tmp_path):
    (tmp_path / "heavy.urdf").write_text(HEAVY_URDF)
    from motionopt import MotionProblem

    p = MotionProblem(load_robot(tmp_path / "heavy.urdf"), [0.0], [1.0])
    for method in ("newton", "bfgs", "steepest"):
        r = solve(p, method)
        assert r.status == NOT_FINITE and not r.success and "not finite" in r.message
        assert np.all(np.isfinite(r.x))
    proc = run_cli("optimize", "--robot", "heavy.urdf", "--q0", "0", "--qf", "1", "-o", "heavy.json", cwd=tmp_path)
    assert proc.returncode == 1
    back = load_result(tmp_path / "heavy.json")
    assert back.status == NOT_FINITE and not back.success and np.all(np.isfinite(back.x))


def test_overflow_on_the_command_line_exits_1_and_writes_the_result(tmp_path):
    proc = run_cli("optimize", LIFT, "--tf", "1e-150", "-o", "r.json", cwd=tmp_path)
    assert proc.returncode == 1
    assert "not finite" in proc.stderr
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["success"] is False and doc["status"] == NOT_FINITE and "not finite" in doc["message"]
    assert np.all(np.isfinite(doc["control_points"]))
    assert (tmp_path / "r.npz").exists()


def test_overflow_at_a_trial_point_on_the_command_line_keeps_the_work(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "motionopt.cli",
            "optimize",
            str(LIFT),
            "--tf",
            "1e-80",
            "--method",
            "steepest",
            "--max-iter",
            "40",
            "-o",
            "r.json",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if proc.returncode == 2:  # today: "motionopt: error: v contains NaN or infinite values", nothing written
        raise MotionoptError(proc.stderr.strip())
    assert proc.returncode == 1 and (tmp_path / "r.json").exists()


def test_motion_too_short_to_represent_is_bad_input():
    """At tf = 1e-200 not even the initial trajectory's accelerations are representable:
    that is an input error, raised where the problem is built."""
    with pytest.raises(MotionoptError, match=r"tf = 1e-200 s is too short"):
        lift(tf=1e-200)


# --------------------------------------------------------------------------- iteration cap
def test_max_iter_reached_api():
    r = solve(lift(), "bfgs", max_iter=3)
    assert not r.success and r.status == MAX_ITER and r.nit == 3
    assert "stopped at max_iter = 3" in r.message
    assert r.fun < r.history["fun"][0]


def test_max_iter_reached_cli_exit_1_result_still_written(tmp_path):
    proc = run_cli("optimize", LIFT, "--method", "bfgs", "--max-iter", "3", "-o", "r.json", cwd=tmp_path)
    assert proc.returncode == 1
    assert "stopped at max_iter = 3" in proc.stderr  # the summary of an unconverged run goes to stderr
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["success"] is False and doc["status"] == MAX_ITER and doc["nit"] == 3
    assert "stopped at max_iter = 3" in doc["message"]
    back = load_result(tmp_path / "r.json")
    assert not back.success and back.fun == doc["fun"]
    assert load_problem(LIFT).cost(back.x) == pytest.approx(doc["fun"], rel=1e-12)
