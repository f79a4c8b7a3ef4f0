"""Result files: save_result / load_result (JSON + NPZ trajectory) on the lifting problem.

The JSON writes floats with repr precision, so the round trip is exact: compared with
array_equal / ==, not with a tolerance. The NPZ is compared with problem.sample at
the same times; the same code on the same inputs, so also exact.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from error_cases import (
    RESULT_DOC,
    TALOS,
    Case,
    Cases,
    bad_input_tests,
    error_line,
    fifo,
    run_cli,
    unreadable_file,
)

from motionopt import MotionoptError, load_problem, load_result, load_robot, save_result, solve
from motionopt.results import SCHEMA, trajectory_path

ROOT = Path(__file__).resolve().parents[1]
LIFT = ROOT / "robots" / "two_link_lift.toml"


@pytest.fixture(scope="module")
def result():
    p = load_problem(LIFT)
    return solve(p, "hybrid", tol=1e-2)


@pytest.fixture(scope="module")
def unconverged():
    # a non-default problem (weights, position boundary, explicit initial control points) that stops early
    p0 = load_problem(LIFT)
    P = p0.control_points(p0.initial_guess()) + 0.05
    p = load_problem(LIFT, weights=[2.0, 0.5], boundary="position", initial=P.tolist(), quadrature=6)
    return solve(p, "bfgs", max_iter=3)


def _assert_same(loaded, original):
    np.testing.assert_array_equal(loaded.x, original.x)
    assert loaded.fun == original.fun
    assert loaded.grad_norm == original.grad_norm
    for key in ("nit", "nfev", "njev", "nhev", "status", "message", "method", "line_search", "tol", "interrupted"):
        assert loaded[key] == original[key], key
    assert bool(loaded.success) == bool(original.success)
    assert loaded.history == original.history
    assert loaded.problem.spec() == original.problem.spec()
    t = np.linspace(0.0, original.problem.tf, 37)
    a, b = loaded.sample(t), original.sample(t)
    for name in ("t", "q", "v", "a", "tau"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(loaded.control_points(), original.control_points())
    # the rebuilt problem evaluates J identically at x
    assert loaded.problem.cost(loaded.x) == original.problem.cost(original.x)


@pytest.mark.parametrize("which", ["result", "unconverged"])
def test_round_trip_is_exact(tmp_path, request, which):
    res = request.getfixturevalue(which)
    path = tmp_path / "r.json"
    json_path, npz_path = save_result(res, path)
    assert json_path == path and npz_path == tmp_path / "r.npz" == trajectory_path(path)
    assert path.stat().st_size > 0 and npz_path.stat().st_size > 0
    loaded = load_result(path)
    _assert_same(loaded, res)
    # reusing a loaded robot gives the same thing
    _assert_same(load_result(path, robot=res.problem.robot), res)


def test_json_document_contents(tmp_path, result):
    path = tmp_path / "r.json"
    save_result(result, path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["schema"] == SCHEMA
    p = result.problem
    # the URDF path is stored relative to the result file, the absolute one beside it
    assert doc["problem"] == {**p.spec(), "robot": os.path.relpath(p.robot.source, tmp_path)}
    assert doc["robot"]["source"] == p.robot.source and os.path.isabs(p.robot.source)
    assert np.array(doc["control_points"]).shape == (p.m, p.nv)
    np.testing.assert_array_equal(doc["knots"], p.basis.knots)
    assert doc["degree"] == p.degree and doc["tf"] == p.tf
    assert doc["fun"] == result.fun and doc["success"] is True
    assert len(doc["history"]["fun"]) == result.nit + 1


def test_npz_holds_the_sampled_trajectory(tmp_path, result):
    path = tmp_path / "r.json"
    _, npz_path = save_result(result, path)
    p = result.problem
    with np.load(npz_path) as z:
        data = {k: z[k] for k in z.files}
    assert {"t", "q", "v", "a", "tau"} <= set(data)
    T = data["t"].size
    # 100 Hz over tf = 1 s: 101 samples
    assert data["t"].shape == (T,) and T == 101
    assert data["t"][0] == 0.0 and data["t"][-1] == p.tf
    for name in ("q", "v", "a", "tau"):
        assert data[name].shape == (T, p.nv), name
    ref = p.sample(result.x, data["t"])
    for name in ("q", "v", "a", "tau"):
        np.testing.assert_array_equal(data[name], getattr(ref, name), err_msg=name)
    np.testing.assert_allclose(data["q"][0], p.q0, atol=1e-12)
    np.testing.assert_allclose(data["q"][-1], p.qf, atol=1e-12)
    assert data["joint_names"].tolist() == ["shoulder", "elbow"]  # robots/two_link_planar.urdf


@pytest.mark.parametrize(("tf", "samples"), [(0.5, 51), (2.5, 251), (0.013, 2)])
def test_npz_is_sampled_at_100_hz(tmp_path, tf, samples):
    """10 ms between samples (the README's 100 Hz) whatever tf, and joint names, at tf ≠ 1."""
    p = load_problem(LIFT, tf=tf)
    r = solve(p, "newton", max_iter=2)
    _, npz_path = save_result(r, tmp_path / "r.json")
    with np.load(npz_path) as z:
        t, names, q = z["t"], list(z["joint_names"]), z["q"]
    assert t.shape == (samples,) and q.shape == (samples, 2)
    assert t[0] == 0.0 and t[-1] == tf
    if samples > 2:
        np.testing.assert_allclose(np.diff(t), 0.01, rtol=1e-9)
    assert names == ["shoulder", "elbow"]


def test_result_save_method(tmp_path, result):
    path = tmp_path / "sub.json"
    result.save(path)
    assert path.exists() and trajectory_path(path).exists()
    _assert_same(load_result(path), result)
    # saving again overwrites in place (atomic write) and still loads
    result.save(str(path))
    _assert_same(load_result(str(path)), result)


def test_load_errors_are_motionopt_errors(tmp_path, result):
    with pytest.raises(MotionoptError, match="not found"):
        load_result(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(MotionoptError, match="not JSON"):
        load_result(bad)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hello": 1}))
    with pytest.raises(MotionoptError, match="not a motionopt result"):
        load_result(other)
    good = tmp_path / "good.json"
    save_result(result, good)
    doc = json.loads(good.read_text())
    del doc["history"]
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps(doc))
    with pytest.raises(MotionoptError, match="corrupt or incomplete"):
        load_result(broken)


# --------------------------------------------------------------------------- every field, non-default values
TALOS_UNLOCKED = [  # talos_arm's movable joints in its URDF, minus the locked elbow arm_left_4_joint
    "arm_left_2_joint",
    "arm_left_3_joint",
    "arm_left_5_joint",
    "arm_left_6_joint",
    "arm_left_7_joint",
    "gripper_left_joint",
]


@pytest.fixture(scope="module")
def unusual(tmp_path_factory):
    """A result far from every default: talos_arm with a locked joint, tf = 1.37 s, degree 4, 7 control
    points, position boundary, 6 quadrature nodes, non-uniform weights, the Gauss–Newton Hessian, explicit
    initial control points, hybrid with the exact line search at tol = 0.5, interrupted at iteration 2."""
    from motionopt import MotionProblem, load_robot

    robot = load_robot("talos_arm", lock={"arm_left_4_joint": -0.5})
    q0 = np.array([0.1, 0.2, 0.3, -0.2, 0.1, -0.5])
    qf = q0 + np.array([0.4, -0.3, 0.2, 0.3, -0.2, 0.25])
    P = np.linspace(q0, qf, 7) + 0.01 * np.arange(7)[:, None]
    p = MotionProblem(
        robot,
        q0,
        qf,
        tf=1.37,
        control_points=7,
        degree=4,
        boundary="position",
        quadrature=6,
        weights=[2.0, 0.5, 1.5, 1.0, 3.0, 0.25],
        initial=P,
        hessian="gauss-newton",
    )

    def stop(entry):
        if entry["iteration"] == 2:
            raise KeyboardInterrupt

    r = solve(p, "hybrid", tol=0.5, line_search="exact", callback=stop)
    path = tmp_path_factory.mktemp("unusual") / "r.json"
    r.save(path)
    return r, path, load_result(path)


def test_unusual_result_is_what_was_asked_for(unusual):
    # the fixture's result really has the non-default values (else the round trip below proves little)
    r, _, _ = unusual
    assert r.interrupted is True and r.status == 4 and not r.success
    assert r.nit == 2
    assert (r.method, r.line_search, r.tol) == ("hybrid", "exact", 0.5)


def test_every_field_round_trips_at_non_default_values(unusual):
    r, _, loaded = unusual
    np.testing.assert_array_equal(loaded.x, r.x)
    for key in ("fun", "grad_norm", "nit", "nfev", "njev", "nhev", "status", "message", "time", "history"):
        assert loaded[key] == r[key], key
    assert loaded.success is False
    assert loaded.interrupted is True
    assert loaded.method == "hybrid" and loaded.line_search == "exact" and loaded.tol == 0.5
    lp = loaded.problem
    assert lp.robot.joint_names == TALOS_UNLOCKED
    assert lp.robot.locked == {"arm_left_4_joint": -0.5}
    assert lp.tf == 1.37 and lp.degree == 4 and lp.m == 7 and lp.quadrature == 6
    assert lp.boundary == "position"
    assert lp.weights.tolist() == [2.0, 0.5, 1.5, 1.0, 3.0, 0.25]
    np.testing.assert_array_equal(lp.q0, r.problem.q0)
    np.testing.assert_array_equal(lp.qf, r.problem.qf)
    # the initial control points survive: the rebuilt problem starts where the original did
    np.testing.assert_array_equal(lp.initial_guess(), r.problem.initial_guess())
    np.testing.assert_array_equal(loaded.control_points(), r.control_points())


def test_round_tripped_problem_behaves_like_the_original(unusual):
    r, _, loaded = unusual
    lp, p = loaded.problem, r.problem
    x = loaded.x
    assert lp.cost(x) == p.cost(x)
    np.testing.assert_array_equal(lp.gradient(x), p.gradient(x))
    # the Hessian is the Gauss–Newton one (eq. 14's first term): positive semidefinite, and not the exact one
    H = lp.hessian(x)
    np.testing.assert_array_equal(H, p.hessian(x))
    assert np.linalg.eigvalsh(H).min() >= -1e-10 * np.abs(H).max()
    from motionopt import MotionProblem

    exact = MotionProblem(
        p.robot,
        p.q0,
        p.qf,
        tf=p.tf,
        control_points=7,
        degree=4,
        boundary="position",
        quadrature=6,
        weights=p.weights,
        initial=p.control_points(p.initial_guess()),
    )
    assert np.abs(exact.hessian(x) - H).max() > 1e-6 * np.abs(H).max()
    # position boundary: q is fixed at both ends, the end velocities are free (not zero here)
    tr = loaded.sample(np.array([0.0, 1.37]))
    np.testing.assert_allclose(tr.q, [p.q0, p.qf], atol=1e-12)
    assert np.abs(tr.v).max() > 1e-3


def test_json_records_the_non_default_values(unusual):
    _, path, _ = unusual
    doc = json.loads(path.read_text(encoding="utf-8"))
    prob = doc["problem"]
    assert prob["hessian"] == "gauss-newton" and prob["boundary"] == "position"
    assert prob["lock"] == {"arm_left_4_joint": -0.5}
    assert prob["weights"] == [2.0, 0.5, 1.5, 1.0, 3.0, 0.25]
    assert prob["tf"] == 1.37 and prob["degree"] == 4 and prob["control_points"] == 7 and prob["quadrature"] == 6
    assert doc["interrupted"] is True and doc["success"] is False and doc["status"] == 4
    assert doc["method"] == "hybrid"
    assert doc["options"]["tol"] == 0.5 and doc["options"]["line_search"] == "exact"
    assert doc["robot"]["joint_names"] == TALOS_UNLOCKED


@pytest.mark.parametrize("tf", [1.37, 2.5, 0.5, 0.123])
def test_npz_is_sampled_at_100_hz_with_joint_names(tmp_path, tf, unusual):
    """tf ≠ 1: round(100·tf) + 1 samples (0.5 s: 51, not the 101 of a 200 Hz minimum), from 0 to tf; the joint
    names of the (locked) robot."""
    r, path, _ = unusual
    if tf != r.problem.tf:
        from motionopt import MotionProblem

        p = r.problem
        q = MotionProblem(p.robot, p.q0, p.qf, tf=tf, control_points=7, degree=4, boundary="position", limits=None)
        r = solve(q, "newton", max_iter=1)
        path = tmp_path / "r.json"
        r.save(path)
    with np.load(trajectory_path(path)) as z:
        t, qs, names = z["t"], z["q"], z["joint_names"]
        taus = z["tau"]
    assert t.shape == (round(100 * tf) + 1,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(tf, abs=1e-12)
    # evenly spaced from 0 to tf: exactly 0.01 s apart where 100·tf is a whole number, else the nearest spacing
    # to 0.01 s that ends at tf (0.123 s: 13 samples 0.01025 s apart)
    n = round(100 * tf)
    np.testing.assert_allclose(np.diff(t), tf / n, rtol=0, atol=1e-12)
    if abs(100 * tf - n) < 1e-9:
        np.testing.assert_allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)
    assert qs.shape == taus.shape == (t.size, 6)
    assert names.tolist() == TALOS_UNLOCKED
    np.testing.assert_allclose(qs[0], r.problem.q0, atol=1e-12)
    np.testing.assert_allclose(qs[-1], r.problem.qf, atol=1e-12)


# --------------------------------------------------------------------------- bad result files
# (error_cases.py says how each case is checked: one error line, exit 2, nothing overwritten, same API error)
CASES = Cases()


# result files: replay --html, optimize --init, load_result ----------------------------
def result_cases(name: str, make: Callable[[Path, dict], Path], *needles: str):
    def replay(d, env):
        r = make(d, env)
        return Case(["replay", str(r), "--html", str(d / "OUT.html")], lambda: load_result(r), needles)

    def init(d, env):
        r = make(d, env)
        argv = ["optimize", str(LIFT), "--init", str(r), "-o", str(d / "OUT.json")]
        return Case(argv, lambda: load_result(r), needles)

    CASES.add(f"{name}[replay]", replay)
    CASES.add(f"{name}[init]", init)


def _write_doc(d: Path, edit: Callable[[dict], None], text: str | None = None) -> Path:
    p = d / "result.json"
    if text is None:
        doc = json.loads(json.dumps(RESULT_DOC))
        edit(doc)
        text = json.dumps(doc)
    p.write_text(text)
    return p


def _drop(*keys):
    def edit(doc):
        target = doc
        for k in keys[:-1]:
            target = target[k]
        del target[keys[-1]]

    return edit


result_cases("result_missing", lambda d, env: d / "result.json", "result file not found")
result_cases("result_is_directory", lambda d, env: (d / "result.json").mkdir() or d / "result.json", "is a directory")
result_cases("result_fifo", lambda d, env: fifo(d, "result.json"), "result path is not a regular file")
result_cases(
    "result_unreadable",
    lambda d, env: unreadable_file(d, env, "result.json", json.dumps(RESULT_DOC)),
    "cannot read result file",
)
result_cases(
    "result_corrupt_json", lambda d, env: _write_doc(d, None, json.dumps(RESULT_DOC)[:300]), "is corrupt (not JSON"
)
result_cases(
    "result_not_a_result", lambda d, env: _write_doc(d, None, '{"hello": 1}'), "is not a motionopt result file"
)
result_cases(
    "result_other_schema_version",
    lambda d, env: _write_doc(d, lambda doc: doc.update(schema_version=2)),
    "has schema version 2; this motionopt reads version 1",
)
result_cases(
    "result_missing_control_points",
    lambda d, env: _write_doc(d, _drop("control_points")),
    "is corrupt or incomplete: field 'control_points' is missing",
)
result_cases(
    "result_missing_problem_field",
    lambda d, env: _write_doc(d, _drop("problem", "q0")),
    "problem: required field 'q0' is missing",
)
result_cases(
    "result_wrong_type",
    lambda d, env: _write_doc(d, lambda doc: doc.update(history=None)),
    "field 'history' must be dict, got NoneType",
)


# --------------------------------------------------------------------------- running them
env, runs, test_cli_one_error_line_exit_2_nothing_overwritten, test_api_raises_the_same_error = bad_input_tests(CASES)


def test_init_with_a_result_of_another_robot(tmp_path, env):
    r = tmp_path / "r.json"
    r.write_text(json.dumps(RESULT_DOC))
    proc, _ = run_cli(["optimize", str(TALOS), "--init", str(r), "-o", "OUT.json"], tmp_path)
    assert "the result is for 2 joints ('two_link_planar'), the problem has 7 ('talos_arm')" in error_line(proc)
    with pytest.raises(MotionoptError, match="is a motion of robot 'two_link_planar', not of 'talos_arm'"):
        load_result(r, robot=load_robot("talos_arm"))


def test_init_with_a_result_of_another_size_is_resampled(tmp_path, env):
    r = tmp_path / "r.json"
    r.write_text(json.dumps(RESULT_DOC))
    proc, _ = run_cli(["optimize", str(LIFT), "--init", str(r), "--control-points", "10", "-o", "OUT.json"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "OUT.json").exists()
