"""Limits on the command line: on by default, --no-limits, [limits] and [[via]] in problem
files, the summary and result JSON report, bad input as one line with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import run_motionopt

from motionopt import load_result

ROOT = Path(__file__).resolve().parents[1]
TALOS = ROOT / "robots" / "talos_arm_reach.toml"


def run(*args, expect=0):
    proc = run_motionopt(*map(str, args), timeout=300)
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert proc.returncode == expect, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_talos_file_is_solved_within_its_limits_and_reported(tmp_path):
    out = tmp_path / "r.json"
    proc = run("optimize", TALOS, "-o", out, "--quiet")
    text = proc.stdout
    assert "converged within the limits" in text
    assert "velocity: largest use 100 % of the limit" in text and "binding:" in text
    assert "acceleration: no limits" in text
    assert "interior point (newton Hessian): converged within the limits" in text
    # q0 = neutral lies on arm_left_2_joint's lower limit: the largest position use is q0's own
    assert "position: largest use 100 % of the limit (arm_left_2_joint, t = 0 s: q0 itself)" in text
    doc = json.loads(out.read_text())
    rep = doc["limits"]
    assert rep["use"]["position"]["joint"] == "arm_left_2_joint"
    assert rep["use"]["velocity"]["percent"] == pytest.approx(100.0, abs=1e-3)
    assert rep["unlimited"]["acceleration"] == doc["robot"]["joint_names"]
    assert "limits" not in doc["problem"]  # the default: the robot's limits
    assert doc["fun"] <= 11.8774
    back = load_result(out)
    assert back.problem.constrained and back.fun == doc["fun"]


def test_the_log_and_summary_name_the_kkt_residual_of_a_limited_solve():
    limited = run("optimize", TALOS).stdout.splitlines()
    header = next(line for line in limited if line.strip().startswith("iter"))
    assert header.split()[2] == "KKT"
    assert any(line.startswith("  J = ") and ", KKT residual = " in line for line in limited)
    free = run("optimize", TALOS, "--no-limits").stdout.splitlines()
    assert next(line for line in free if line.strip().startswith("iter")).split()[2] == "|grad"
    assert any(line.startswith("  J = ") and ", |grad J| = " in line for line in free)


def test_no_limits_gives_the_unconstrained_problem(tmp_path):
    proc = run("optimize", TALOS, "--no-limits", "--quiet")
    assert "converged: ‖g‖" in proc.stdout
    assert "leaves the position limits of joint 'gripper_left_joint'" in proc.stdout


def test_limits_table_and_via_in_a_problem_file(tmp_path):
    f = tmp_path / "p.toml"
    q0 = "q0 = [0.3, 0.0, -0.3, 0.0, 0.0, 0.0, -0.3]"
    body = TALOS.read_text().split("[solver]")[0].replace('q0 = "neutral"', q0)
    f.write_text(  # q0 inside the range shrunk by scale (neutral is at three joints' limits)
        body
        + "\n[limits]\nscale = 0.9\nvelocity = { arm_left_7_joint = 1.0 }\n"
        + '\n[[via]]\nt = 0.75\nq = { arm_left_2_joint = 0.4 }\n'
    )
    out = tmp_path / "r.json"
    proc = run("optimize", f, "-o", out)
    assert "via points: 1" in proc.stdout
    assert "(before the solve moves the start onto the via points)" in proc.stdout  # its J is the guess's
    back = load_result(out)
    s = back.sample([0.75])
    assert s.q[0, 0] == pytest.approx(0.4, abs=1e-8)
    assert back.problem.limits.velocity[5] == 1.0
    assert back.problem.limits.velocity[0] == pytest.approx(0.9 * 3.66)


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        ("\n[limits]\nvelocity = { arm_left_7 = 1.0 }\n", "unknown joint 'arm_left_7'; did you mean 'arm_left_7_j"),
        ("\n[limits]\nsacle = 0.9\n", "unknown field 'sacle'; did you mean 'scale'"),
        ("\n[limits]\ntorque = { arm_left_2_joint = -3 }\n", "torque.arm_left_2_joint must be positive"),
        ('\nlimits = "maybe"\n', "limits must be true, false"),
        ("\n[[via]]\nt = 0.5\n", "needs both t [s] and q"),
        ("\n[[via]]\nt = 2.0\nq = { arm_left_2_joint = 0.1 }\n", "strictly inside (0, tf = 1.5)"),
        ("\n[[via]]\nt = 0.5\nq = { arm_left_2 = 0.1 }\n", "did you mean 'arm_left_2_joint'"),
        ("\n[[via]]\nt = 0.5\nq = { arm_left_2_joint = 9.0 }\n", "outside its position limits"),
        ("\n[[via]]\nt = 0.5\nqq = 1\n", "unknown field 'qq'; did you mean 'q'"),
    ],
)
def test_bad_limits_or_via_one_line_exit_2_nothing_written(tmp_path, extra, fragment):
    f = tmp_path / "p.toml"
    body = TALOS.read_text().split("[solver]")[0]
    if extra.startswith("\nlimits"):
        body = extra + body
        extra = ""
    f.write_text(body + extra)
    out = tmp_path / "r.json"
    proc = run("optimize", f, "-o", out, expect=2)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("motionopt: error:") and fragment in lines[0], proc.stderr
    assert not out.exists()


def test_infeasible_duration_is_one_line_before_solving(tmp_path):
    out = tmp_path / "r.json"
    proc = run(
        "optimize", "--robot", "ur5", "--q0", "neutral", "--qf", "0", "0", "1.5", "0", "0", "0", "--tf", "0.3",
        "-o", out, expect=2,
    )  # fmt: skip
    line = proc.stderr.strip()
    assert line.startswith("motionopt: error: infeasible:") and "elbow_joint" in line and "tf ≥" in line
    assert not out.exists() and "iter" not in proc.stdout


@pytest.mark.parametrize(
    "extra, fragments",
    [
        ('[limits]\nvelocity = { arm_lef_7_joint = 1.5 }\n', ["[limits]: velocity: unknown joint", "arm_left_7_joint"]),
        ('[[via]]\nt = 0.7\nq = { arm_left_2_joint = 9.0 }\n', ["via[0]: q = 9 of joint", "[0, 2.87979] rad"]),
        ('[limits]\nscale = 0.9\n', ["q0[0] = 0 is outside the position limits", "allow_outside_limits = true"]),
    ],
)
def test_limit_errors_of_a_problem_file_name_the_file(tmp_path, extra, fragments):
    f = tmp_path / "mine.toml"
    f.write_text(TALOS.read_text().split("[solver]")[0] + extra)
    proc = run("optimize", f, "-o", tmp_path / "r.json", expect=2)
    line = proc.stderr.strip()
    assert line.startswith(f"motionopt: error: problem file {f}: ") and "\n" not in line, line
    for fragment in fragments:
        assert fragment in line, line
    assert not (tmp_path / "r.json").exists()


def test_compare_takes_no_limits_like_optimize(tmp_path):
    limited = run("compare", TALOS, "--methods", "newton", "--quiet", "--out-dir", tmp_path / "a")
    free = run("compare", TALOS, "--methods", "newton", "--quiet", "--no-limits", "--out-dir", tmp_path / "b")
    J_limited = json.loads((tmp_path / "a" / "newton.json").read_text())["fun"]
    J_free = json.loads((tmp_path / "b" / "newton.json").read_text())["fun"]
    assert J_limited == pytest.approx(11.8773796, abs=1e-6) and J_free < J_limited - 3  # the limits cost effort

    def head(proc):
        line = next(x for x in proc.stdout.splitlines() if x.startswith("| method"))
        return [c.strip() for c in line.strip("|").split("|")]

    assert head(limited)[3] == "KKT" and head(free)[3] == "‖g‖"
