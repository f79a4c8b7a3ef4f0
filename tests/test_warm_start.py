"""Warm starts (`--init`), resampling onto another spline, and `--starts` on the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import LIFT, ROOT, lift, run_motionopt

from motionopt import load_result, solve
from motionopt.resample import resample, warm_start, warm_start_x

URDF = ROOT / "robots" / "two_link_planar.urdf"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("warm")
    proc = run_motionopt("optimize", LIFT, "-o", d / "a.json", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return d, load_result(d / "a.json")


def test_resample_onto_the_same_spline_is_the_identity():
    p = lift()
    x = solve(p).x
    np.testing.assert_allclose(resample(p, x, p), x, rtol=0, atol=1e-10)


@pytest.mark.parametrize("overrides", [{"control_points": 33}, {"control_points": 17, "tf": 1.5}])
def test_resample_reproduces_the_motion_on_a_finer_spline(overrides):
    p = lift()
    x = solve(p).x
    q = lift(**overrides)
    y = resample(p, x, q)
    u = np.linspace(0.0, 1.0, 501)  # compare q(t) at the same normalized times, on a dense grid
    a, b = p.sample(x, u * p.tf).q, q.sample(y, u * q.tf).q
    assert np.max(np.abs(a - b)) < 2e-3 * np.max(np.abs(a))
    np.testing.assert_allclose(b[[0, -1]], a[[0, -1]], atol=1e-12)  # the boundary rows are kept


def test_init_alone_reruns_its_problem(saved, tmp_path):
    d, first = saved
    proc = run_motionopt("optimize", "--init", d / "a.json", "-o", tmp_path / "b.json")
    assert proc.returncode == 0, proc.stderr
    again = load_result(tmp_path / "b.json")
    assert again.problem.to_spec().to_dict() == first.problem.to_spec().to_dict()
    assert again.fun == pytest.approx(first.fun, rel=1e-12) and again.nit <= 1


def test_init_with_other_control_points_and_tf_is_resampled(saved, tmp_path):
    d, first = saved
    proc = run_motionopt("optimize", "--init", d / "a.json", "--control-points", "41", "-o", tmp_path / "c.json")
    assert proc.returncode == 0, proc.stderr
    c = load_result(tmp_path / "c.json")
    assert c.problem.m == 41 and c.success
    start = float(proc.stdout.split("J at the start = ")[1].split()[0])
    assert start == pytest.approx(first.fun, rel=2e-2)  # the resampled motion, not the linear guess
    assert c.fun <= 34.70  # 41 control points from the 36.716 motion: the finer optimum
    proc = run_motionopt("optimize", LIFT, "--init", d / "a.json", "--tf", "1.5", "--quiet")
    assert proc.returncode == 0, proc.stderr


def _renamed_urdf(tmp_path, name, joints=False):
    text = URDF.read_text()
    if joints:
        assert 'name="shoulder"' in text
        text = text.replace('name="shoulder"', 'name="joint_a"')
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "case, expect",
    [
        ("talos", "the result is for 2 joints"),
        ("other_robot", "the result belongs to robot 'two_link_planar', the problem to 'other_arm'"),
        ("joint_names", "the result's joints differ from the problem's"),
    ],
)
def test_init_from_another_robot_is_refused(saved, tmp_path, case, expect):
    d, _ = saved
    out = tmp_path / "x.json"
    if case == "talos":
        args = [ROOT / "robots" / "talos_arm_reach.toml"]
    else:
        name = "other_arm" if case == "other_robot" else "two_link_planar"
        urdf = _renamed_urdf(tmp_path, name, joints=case == "joint_names")
        if case == "joint_names":
            (tmp_path / "j").mkdir()
            urdf = urdf.rename(tmp_path / "j" / "two_link_planar.urdf")
        args = [LIFT, "--robot", urdf]
    proc = run_motionopt("optimize", *args, "--init", d / "a.json", "-o", out)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"motionopt: error: --init {d / 'a.json'}: "), proc.stderr
    assert expect in lines[0]
    assert not out.exists()


def test_warm_start_checks_the_joints_in_python():
    p = lift()
    r = solve(p, max_iter=2)
    np.testing.assert_array_equal(warm_start(r, p), r.x)


def test_warm_start_on_the_same_spline_with_another_tf_is_the_resampled_motion():
    """The knots are uniform in t/tf: the control points as they are fit the motion at the new tf."""
    p, q = lift(), lift(tf=1.5)
    r = solve(p)
    np.testing.assert_allclose(warm_start(r, q), resample(p, r.x, q), rtol=0, atol=1e-9)


def test_warm_start_moves_the_ends_onto_the_problem_as_the_batch_does():
    p, q = lift(qf=[0.3, -0.4]), lift(q0=[1.2, 0.2], qf=[0.5, -0.1], tf=1.3)
    r = solve(p)
    P, Q = p.control_points(r.x), q.control_points(warm_start(r, q))
    s = np.arange(q.m)[:, None] / (q.m - 1)  # control point c moves by (1 − s)Δq0 + sΔqf, s = c/(m − 1)
    blend = (1 - s) * (q.q0 - p.q0) + s * (q.qf - p.qf)
    np.testing.assert_allclose(Q[q.free] - P[q.free], blend[q.free], atol=1e-14)
    np.testing.assert_array_equal(warm_start(r, q), warm_start_x(q, P, p.q0, p.qf))  # --init and batch: one rule


def test_starts_on_the_command_line_lists_the_minima(tmp_path):
    out = tmp_path / "m.json"
    proc = run_motionopt("optimize", LIFT, "--starts", "4", "--seed", "1", "--quiet", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "distinct local minima from 4 starts" in proc.stdout
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["starts"] == 4 and [m["fun"] for m in doc["minima"]] == sorted(m["fun"] for m in doc["minima"])
    assert doc["fun"] == pytest.approx(doc["minima"][0]["fun"], rel=1e-12)
    assert load_result(out).options.starts == 4


def test_every_cap_and_tolerance_is_in_help():
    from motionopt import spec

    proc = run_motionopt("optimize", "--help")
    text = " ".join(proc.stdout.split())
    for flag, value in [
        ("--rtol", spec.RTOL),
        ("--tol", spec.TOL),
        ("--radius", spec.RADIUS),
        ("--max-radius", spec.MAX_RADIUS),
        ("--coarse", spec.COARSE),
        ("--coarse", spec.COARSE_RTOL),
        ("--starts", spec.SAME_MINIMUM_J),
        ("--seed", spec.SEED),
    ]:
        assert flag in text and f"{value:g}" in text, (flag, value)
    for method, cap in spec.DEFAULT_MAX_ITER.items():
        assert f"{method} {cap}" in text
