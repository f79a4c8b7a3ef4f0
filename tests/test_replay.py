"""motionopt.replay (motionopt/replay.py): the page carries the solved motion, and what it refuses.

The keyframes are read back out of the HTML (meshcat's commands, base64 msgpack) and compared
with Pinocchio's placement of the robot's visual geometry at ``result.sample`` at those times;
they must differ from the initial guess.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from error_cases import URDF
from helpers import lift

import motionopt
from motionopt import MotionoptError, load_robot, solve
from motionopt.viewer import keyframe_times


def page_animation(page: Path) -> tuple[dict[str, dict[str, list]], float]:
    """``{node path: {".position": [(time, value)], ".quaternion": [...]}}`` and the frame rate."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page.read_text())
    commands = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    tracks, fps = {}, None
    for a in animation["animations"]:
        fps = a["clip"]["fps"]
        tracks[a["path"]] = {tr["name"]: [(k["time"], k["value"]) for k in tr["keys"]] for tr in a["clip"]["tracks"]}
    return tracks, float(fps)


def placements(robot, q: np.ndarray) -> dict[str, pin.SE3]:
    """Pinocchio's world placement of each visual geometry at ``q``, by geometry name."""
    data, gdata = robot.model.createData(), robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, robot.to_pinocchio(q))
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return {g.name: gdata.oMg[i] for i, g in enumerate(robot.visual_model.geometryObjects)}


@pytest.fixture(scope="module")
def solved():
    problem = lift(tf=1.27)  # tf·fps = 38.1: the last keyframe interval is shorter
    return motionopt.solve(problem, method="newton")


def test_replay_page_carries_the_solved_motion(solved, tmp_path) -> None:
    problem = solved.problem
    page = motionopt.replay(solved, html=tmp_path / "lift.html")
    tracks, fps = page_animation(page)
    assert fps == 30
    robot = problem.robot
    moved = 0.0
    for name in ("link1_0", "link2_0"):
        track = tracks[f"/meshcat/robot/visuals/{name}"]
        frames = np.array([k for k, _ in track[".position"]])
        times = frames / fps
        np.testing.assert_allclose(times, keyframe_times(problem.tf, 30), atol=1e-12)
        assert times[-1] == pytest.approx(problem.tf)
        solved_q = problem.sample(solved.x, times).q
        guess_q = problem.sample(problem.initial_guess(), times).q
        for (_, p), (_, quat), q, q_guess in zip(
            track[".position"], track[".quaternion"], solved_q, guess_q, strict=True
        ):
            ref = placements(robot, q)[name]
            np.testing.assert_allclose(p, ref.translation, atol=1e-6)
            R = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()  # three.js stores (x, y, z, w)
            np.testing.assert_allclose(R, ref.rotation, atol=1e-6)
            moved = max(moved, float(np.linalg.norm(np.asarray(p) - placements(robot, q_guess)[name].translation)))
    assert moved > 0.05  # [m]: the page shows the optimum, not the initial guess


def test_replay_of_a_result_file_is_the_same_page(solved, tmp_path) -> None:
    solved.save(tmp_path / "lift.json")
    a = page_animation(motionopt.replay(solved, html=tmp_path / "a.html"))[0]
    b = page_animation(motionopt.replay(tmp_path / "lift.json", html=tmp_path / "b.html"))[0]
    for path, track in a.items():
        for prop, keys in track.items():
            np.testing.assert_allclose([v for _, v in keys], [v for _, v in b[path][prop]], atol=1e-9)


def test_replay_rejects_a_bad_frame_rate(solved, tmp_path) -> None:
    with pytest.raises(MotionoptError, match="fps"):
        motionopt.replay(solved, html=tmp_path / "x.html", fps=0)
    assert not (tmp_path / "x.html").exists()


def test_replay_of_an_absurdly_long_motion_is_refused():
    """A result with tf = 1e9 s would need 3e10 frames: refused with the package's error, not a memory blow-up."""
    from motionopt import MotionProblem, replay

    p = MotionProblem(load_robot(URDF), [1.5707963267948966, 0.0], [0.0, 0.0], tf=1e9)
    r = solve(p, "newton", max_iter=0)
    with pytest.raises(MotionoptError, match="too long to replay"):
        replay(r, html="never-written.html")
