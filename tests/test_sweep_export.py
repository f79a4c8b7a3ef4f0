"""motionopt sweep (continuation), motionopt export (CSV), and the plain progress lines."""

from __future__ import annotations

import io

import numpy as np
import pinocchio as pin
import pytest
from helpers import LIFT, ROOT, lift, run_motionopt

import motionopt
from motionopt.batch.export import export_csv, sample_times
from motionopt.batch.progress import Progress
from motionopt.batch.sweep import model_limit_use, sweep
from motionopt.problem_file import problem_from_dict, read_problem_file
from motionopt.resample import warm_start_x


def _table():
    t = read_problem_file(LIFT)
    t.pop("solver")
    return t


def test_sweep_is_continuation_from_the_neighbour():
    values = [0.8, 1.0, 1.25]
    points = sweep(_table(), "tf", values)
    prev = None
    for v, p in zip(values, points):
        problem = lift(tf=v)
        x0 = None if prev is None else warm_start_x(problem, prev.control_points(), prev.problem.q0, prev.problem.qf)
        ref = motionopt.solve(problem, x0=x0)
        np.testing.assert_array_equal(p.result.x, ref.x)
        assert p.result.success and p.start == ("linear" if prev is None else "neighbour")
        prev = ref
    assert points[1].result.nit < motionopt.solve(lift(tf=1.0)).nit  # the neighbour is a better start


def test_limited_sweep_starts_the_interior_point_from_the_neighbours_multipliers():
    """talos_arm_reach within its limits over tf = 0.8 … 3 s: each point starts from the previous
    motion and its multipliers; the same minima as from the motion alone (checked inside every
    limit, independently), in far fewer iterations."""
    from test_constrained import assert_within

    table = read_problem_file(ROOT / "robots" / "talos_arm_reach.toml")
    table.pop("solver")
    values = [0.8, 1.0, 1.2, 1.4, 1.6, 1.8]
    points = sweep(table, "tf", values)
    plain, prev = [], None
    for v, point in zip(values, points):
        problem = problem_from_dict({**table, "tf": v})
        x0 = None if prev is None else warm_start_x(problem, prev.control_points(), prev.problem.q0, prev.problem.qf)
        prev = motionopt.solve(problem, x0=x0)
        plain.append(prev)
        assert point.result.success and point.result.fun == pytest.approx(prev.fun, abs=1e-6)
        assert_within(problem, point.result)
    warm = sum(p.result.nit for p in points[1:])
    assert warm < 0.75 * sum(r.nit for r in plain[1:]), (warm, [r.nit for r in plain])


def test_also_linear_keeps_the_lower_minimum():
    values = [1.75, 2.0]
    paper = {"method": "newton", "tol": 1e-2}  # the trust region reaches the lower minimum either way
    cont = sweep(_table(), "tf", values, solver_options=paper)
    both = sweep(_table(), "tf", values, also_linear=True, solver_options=paper)
    cold = motionopt.solve(lift(tf=2.0), **paper)
    assert both[1].result.fun == min(cont[1].result.fun, cold.fun)
    assert both[1].result.fun < cont[1].result.fun - 1.0  # on this problem continuation stays on a worse branch


def test_limit_use_against_a_dense_sample():
    problem = lift(tf=0.6)
    x = motionopt.solve(problem).x
    use = model_limit_use(problem, x)
    traj = problem.sample(x, 20001)
    r = problem.robot
    effort = np.abs(traj.tau) / r.effort_limit
    velocity = np.abs(traj.v) / r.velocity_limit
    position = np.abs(traj.q - (r.upper + r.lower) / 2) / ((r.upper - r.lower) / 2)
    for kind, dense in (("torque", effort), ("velocity", velocity), ("position", position)):
        j = int(np.argmax(dense.max(axis=0)))
        assert use[kind][1] == r.joint_names[j]
        assert use[kind][0] == pytest.approx(dense.max(), rel=1e-3)  # 400 samples against 20001


def test_sweep_command_writes_table_csv_plot(tmp_path):
    out = tmp_path / "sw"
    r = run_motionopt("sweep", LIFT, "--tf", "0.8:1.2:3", "-o", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("| converged |") == 3 and "max torque use [%] (joint)" in r.stdout
    assert "effort" not in r.stdout
    for name in ("sweep.md", "sweep.csv", "sweep.png"):
        assert (out / name).stat().st_size > 0
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("tf,J,iterations,start,status")
    saved = motionopt.load_result(out / rows[2].split(",")[-1])
    assert saved.problem.tf == 1.0
    # the limit use in %, as the summaries give it: the CSV's against the model's limits on a dense sample
    import csv

    header = next(csv.reader(rows[:1]))
    assert header[5:11] == ["max position use [%]", "max velocity use [%]", "max torque use [%]",
                            "max position use joint", "max velocity use joint", "max torque use joint"]  # fmt: skip
    row = dict(zip(header, next(csv.reader(rows[2:3]))))
    traj = saved.sample(np.linspace(0.0, 1.0, 20001))
    torque = 100 * np.abs(traj.tau) / saved.problem.robot.effort_limit
    assert float(row["max torque use [%]"]) == pytest.approx(torque.max(), rel=1e-3)
    table = next(ln for ln in r.stdout.splitlines() if ln.startswith("| 1 |"))
    assert f"| {float(row['max torque use [%]']):.4g} % ({row['max torque use joint']}) |" in table
    bad = run_motionopt("sweep", LIFT, "--tf", "0.5:3", "-o", out)
    assert bad.returncode == 2 and bad.stderr.startswith("motionopt: error: --tf expects START:STOP:COUNT")


def test_sweep_grid_values_carry_no_float_noise(tmp_path):
    """np.linspace(0.8, 1.6, 3)[1] is 1.2000000000000002: the grid is rounded where it is made,
    so neither the CSV, the table nor the point files show the noise."""
    from motionopt.batch.sweep import parse_range

    assert np.linspace(0.8, 1.6, 3)[1] != 1.2  # the noise this guards against
    assert parse_range("0.8:1.6:3", "tf") == [0.8, 1.2, 1.6]
    assert parse_range("0.5:3.0:4", "tf")[1] == pytest.approx(0.5 + 2.5 / 3, abs=1e-12)
    out = tmp_path / "sw"
    r = run_motionopt("sweep", LIFT, "--tf", "0.8:1.6:3", "-o", out, "--quiet", "--max-iter", "1")
    assert r.returncode in (0, 1), r.stderr
    rows = (out / "sweep.csv").read_text().splitlines()[1:]
    assert [row.split(",")[0] for row in rows] == ["0.8", "1.2", "1.6"]
    assert [ln.split("|")[1].strip() for ln in r.stdout.splitlines() if ln.startswith("| 1")] == ["1.2", "1.6"]
    assert sorted(f.name for f in (out / "points").glob("*.json")) == [
        "000_tf_0.8.json", "001_tf_1.2.json", "002_tf_1.6.json"]  # fmt: skip
    assert "1.2000000000000002" not in (out / "sweep.csv").read_text() + (out / "sweep.md").read_text()


def test_sweep_tol_help_states_the_default_rule_it_uses(tmp_path):
    """Without --tol and without a tolerance in the file, a sweep stops by the relative rule, as its help says."""
    from motionopt import spec

    points = sweep(_table(), "tf", [1.0])
    options = points[0].result.options
    assert options.stop == "relative" and options.rtol == spec.RTOL
    text = " ".join(run_motionopt("sweep", "--help").stdout.split())
    assert f"else the relative rule |grad J| <= {spec.RTOL:g}*|J|" in text and "1e-2" not in text


def test_export_csv_samples_every_joint(tmp_path):
    result = motionopt.solve(lift(tf=0.9))
    path = export_csv(result, tmp_path / "m.csv", rate=500)
    lines = path.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    assert header == [
        "t [s]",
        "q[shoulder] [rad]",
        "q[elbow] [rad]",
        "qd[shoulder] [rad/s]",
        "qd[elbow] [rad/s]",
        "qdd[shoulder] [rad/s²]",
        "qdd[elbow] [rad/s²]",
        "tau[shoulder] [N·m]",
        "tau[elbow] [N·m]",
    ]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (451, 9)  # 0.9 s at 500 Hz, both ends
    np.testing.assert_allclose(np.diff(data[:, 0]), 1 / 500, rtol=1e-9)
    traj = result.sample(data[:, 0])
    np.testing.assert_array_equal(data[:, 1:3], traj.q)
    robot = result.problem.robot
    d = robot.model.createData()
    for k in (0, 100, 450):
        tau = pin.rnea(robot.model, d, data[k, 1:3], data[k, 3:5], data[k, 5:7])
        np.testing.assert_allclose(data[k, 7:9], tau, rtol=1e-10, atol=1e-10)
    assert sample_times(1.0005, 1000)[-2:].tolist() == [1.0, 1.0005]  # tf itself is the last sample


def test_export_includes_locked_joints_in_robot_order(tmp_path):
    problem = motionopt.load_problem(ROOT / "robots" / "talos_arm_reach.toml", lock={"arm_left_4_joint": -0.7},
                                     qf=[0.5, 0.5, 0.5, 0.5, 0.5, -0.5], control_points=6)  # fmt: skip
    result = motionopt.solve(problem, max_iter=2)
    path = export_csv(result, tmp_path / "m.csv", rate=100)
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    full = motionopt.load_robot("talos_arm")
    assert header[1 : 1 + full.nv] == [f"q[{n}] [rad]" for n in full.joint_names]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    n, j4 = full.nv, full.joint_names.index("arm_left_4_joint")
    q, v, a, tau = (data[:, 1 + k * n : 1 + (k + 1) * n] for k in range(4))
    assert np.all(q[:, j4] == -0.7) and np.all(v[:, j4] == 0) and np.all(a[:, j4] == 0)
    free = [k for k in range(n) if k != j4]
    np.testing.assert_array_equal(q[:, free], result.sample(data[:, 0]).q)
    d = full.model.createData()
    for k in (0, len(data) // 2, len(data) - 1):  # the locked joint's column: the torque that holds it
        ref = pin.rnea(full.model, d, full.to_pinocchio(q[k]), v[k], a[k])
        np.testing.assert_allclose(tau[k], ref, rtol=1e-9, atol=1e-9)
    assert abs(tau[:, j4]).max() > 1e-3


def test_export_command_errors_are_one_line(tmp_path):
    r = run_motionopt("export", tmp_path / "missing.json", "--csv", tmp_path / "o.csv")
    assert r.returncode == 2 and r.stderr.startswith("motionopt: error: result file not found")
    r = run_motionopt("export", tmp_path / "missing.json")
    assert r.returncode == 2 and r.stderr.startswith("motionopt: error: the following arguments are required: --csv")
    usage = " ".join(run_motionopt("export", "--help").stdout.split("\n\n")[0].split())
    assert " --csv OUT.csv " in usage and "[--csv OUT.csv]" not in usage, usage  # required, as the usage says


def test_every_quiet_option_says_what_it_does():
    import argparse

    from motionopt.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    quiet = {name: a for name, p in sub.choices.items() for a in p._actions if "--quiet" in a.option_strings}
    assert {"optimize", "compare", "batch", "sweep", "export"} <= set(quiet)
    assert all(a.help for a in quiet.values()), [name for name, a in quiet.items() if not a.help]


def test_plain_progress_every_ten_percent():
    s = io.StringIO()
    p = Progress(20, "batch", stream=s)
    for _ in range(20):
        p.update()
    lines = s.getvalue().splitlines()
    assert [ln.split()[1] for ln in lines] == [f"{k}/20" for k in range(2, 21, 2)]
    assert all("ETA" in ln and "problem/s" in ln for ln in lines)
    s = io.StringIO()
    p = Progress(20, "batch", stream=s, initial=5)  # resumed: 25 % done already, next line at 30 %
    p.update()
    assert s.getvalue().startswith("batch: 6/20 (30%)")
    s = io.StringIO()
    q = Progress(20, "batch", stream=s, quiet=True)
    q.update(20)
    assert s.getvalue() == ""


def test_a_results_folder_moves_with_its_robot(tmp_path):
    import json
    import shutil

    project = tmp_path / "project"
    (project / "robots").mkdir(parents=True)
    (project / "out").mkdir()
    shutil.copy(ROOT / "robots" / "two_link_planar.urdf", project / "robots")
    table = _table()
    table["robot"] = str(project / "robots" / "two_link_planar.urdf")
    result = motionopt.solve(motionopt.problem_file.problem_from_dict(table))
    result.save(project / "out" / "r.json")
    doc = json.loads((project / "out" / "r.json").read_text())
    assert doc["problem"]["robot"] == "../robots/two_link_planar.urdf"
    moved = tmp_path / "elsewhere"
    project.rename(moved)  # the whole folder: the relative path still finds the robot
    back = motionopt.load_result(moved / "out" / "r.json")
    assert back.problem.robot.source == str(moved / "robots" / "two_link_planar.urdf")
    np.testing.assert_array_equal(back.x, result.x)
    assert back.fun == result.fun
    # moving only the results (the robot stays): the absolute path saved beside it is used
    (moved / "robots").rename(project.parent / "robots_kept")
    doc["robot"]["source"] = str(project.parent / "robots_kept" / "two_link_planar.urdf")
    (moved / "out" / "r.json").write_text(json.dumps(doc))
    assert motionopt.load_result(moved / "out" / "r.json").problem.robot.source == doc["robot"]["source"]


def test_npz_carries_locked_joints(tmp_path):
    problem = motionopt.load_problem(ROOT / "robots" / "talos_arm_reach.toml", lock={"arm_left_4_joint": -0.7},
                                     qf=[0.5, 0.5, 0.5, 0.5, 0.5, -0.5], control_points=6)  # fmt: skip
    motionopt.solve(problem, max_iter=1).save(tmp_path / "r.json")
    with np.load(tmp_path / "r.npz") as z:
        assert z["locked_joint_names"].tolist() == ["arm_left_4_joint"] and z["locked_q"].tolist() == [-0.7]
        assert z["q"].shape[1] == 6 and "arm_left_4_joint" not in z["joint_names"].tolist()
    motionopt.solve(lift(), max_iter=1).save(tmp_path / "l.json")
    with np.load(tmp_path / "l.npz") as z:
        assert z["locked_joint_names"].shape == (0,) and z["locked_q"].shape == (0,)


def test_solve_progress_follows_the_gradient_on_a_log_scale():
    from motionopt.batch.progress import SolveProgress

    s = io.StringIO()
    p = SolveProgress(1e-2, stream=s, delay=0.0)
    for it, g in enumerate([1e2, 1e1, 1.0, 1e-1, 1e-3]):  # 0, 25, 50, 75, 100 % of the way (log scale)
        p(dict(iteration=it, grad_norm=g))
    p.close()
    assert [ln.split()[1] for ln in s.getvalue().splitlines()] == ["25/100", "50/100", "75/100", "100/100"]
    quiet = io.StringIO()
    p = SolveProgress(1e-2, stream=quiet, delay=3600.0)  # a short run shows nothing
    p(dict(iteration=0, grad_norm=1.0))
    p(dict(iteration=1, grad_norm=1e-3))
    assert quiet.getvalue() == ""


def test_compare_and_batch_report_progress_on_stderr(tmp_path):
    r = run_motionopt("compare", LIFT, "--methods", "newton", "bfgs", "--out-dir", tmp_path / "c")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("compare:")]
    assert [ln.split()[1] for ln in lines] == ["1/2", "2/2"] and "ETA" in lines[0]
    r = run_motionopt("compare", LIFT, "--methods", "newton", "bfgs", "--out-dir", tmp_path / "c", "--quiet")
    assert r.returncode == 0 and "compare:" not in r.stderr
