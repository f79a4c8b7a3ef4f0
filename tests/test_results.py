"""Result files: save_result / load_result (JSON + NPZ trajectory) on the lifting problem.

The JSON writes floats with repr precision, so the round trip is exact: compared with
array_equal / ==, not with a tolerance. The NPZ is compared with problem.sample at
the same times; the same code on the same inputs, so also exact.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from motionopt import MotionoptError, load_problem, load_result, save_result, solve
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
    if "joint_names" in data:
        assert list(data["joint_names"]) == p.robot.joint_names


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
