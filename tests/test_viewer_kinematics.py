"""motionopt.viewer.kinematics, without a browser: the stick figure keeps every joint attached
to its parent (prismatic ones included) at Pinocchio's joint positions, and the camera holds
the swept points centred in a pinhole view of the page's field of view."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from motionopt.robot import load_robot
from motionopt.viewer import Poses, frame_swept_volume, stick_figure
from motionopt.viewer.kinematics import FOV_Y

ROOT = Path(__file__).resolve().parents[1]
TREE_URDF = ROOT / "tests" / "data" / "prismatic_tree.urdf"


def _stick_graph(poses: Poses, q: np.ndarray) -> tuple[dict[int, np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """Sphere centres by joint id, and the end points of every cylinder, in the world at ``q``."""
    import coal

    spheres, segments = {}, []
    for g, T in zip(poses.visual.geometryObjects, poses.placements(q), strict=True):
        if isinstance(g.geometry, coal.Sphere):
            spheres[g.parentJoint] = T[:3, 3]
        else:
            half = T[:3, 2] * g.geometry.halfLength  # the cylinder's axis, stretched by its transform
            segments.append((T[:3, 3] - half, T[:3, 3] + half))
    return spheres, segments


def _connected(a: np.ndarray, b: np.ndarray, segments, tol: float = 1e-9) -> bool:
    """Whether a path of segments, end to end, leads from point a to point b."""
    reached, todo = [a], [a]
    while todo:
        p = todo.pop()
        for s, e in segments:
            for u, w in ((s, e), (e, s)):
                if np.linalg.norm(u - p) < tol and not any(np.linalg.norm(w - r) < tol for r in reached):
                    reached.append(w)
                    todo.append(w)
    return any(np.linalg.norm(b - r) < tol for r in reached)


def test_stick_figure_keeps_a_prismatic_joint_attached_to_its_parent() -> None:
    robot = load_robot(TREE_URDF)
    visual, sliders = stick_figure(robot.model)
    poses = Poses(robot, visual, sliders)
    slide = robot.joint_names.index("slide")
    assert [s.joint - 1 for s in sliders] == [slide]
    rng = np.random.default_rng(3)
    for q in (np.zeros(robot.nv), np.r_[0.4, 0.3, 0.35, -0.7], rng.uniform(robot.lower, robot.upper)):
        assert abs(q[slide]) > 0 or not q.any()
        spheres, segments = _stick_graph(poses, q)
        for j in range(2, robot.model.njoints):  # every joint reaches its parent along the sticks
            parent = robot.model.parents[j]
            assert _connected(spheres[j], spheres[parent], segments), (robot.model.names[j], q)
        # the sphere of the slide joint sits where Pinocchio puts the joint
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, q)
        np.testing.assert_allclose(spheres[slide + 1], data.oMi[slide + 1].translation, atol=1e-12)


def test_frame_holds_the_swept_points_centred_with_margin() -> None:
    """Projected through a pinhole camera of the page's field of view, every swept point lies
    inside the view, the box of the projections is centred and fills a good part of it."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        pts = rng.normal(0.0, 1.0, (200, 3)) * rng.uniform(0.05, 2.0, 3) + rng.uniform(-3, 3, 3)
        target, position = frame_swept_volume(pts)
        fwd = (target - position) / np.linalg.norm(target - position)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        d = pts - position
        depth = d @ fwd
        assert depth.min() > 0.1 * np.linalg.norm(target - position)  # all in front, none too near
        f = 0.5 / np.tan(FOV_Y / 2)  # in units of the view height
        x, y = f * (d @ right) / depth, f * (d @ up) / depth
        assert np.abs(y).max() <= 0.5 * 0.81 and np.abs(x).max() <= 0.5 * 4 / 3 * 0.81
        # centred: the extremes leave equal margins, and the view is filled in one direction
        # (exactly in the direction that binds, up to perspective in the other)
        skew_x, skew_y = abs(x.max() + x.min()), abs(y.max() + y.min())
        assert min(skew_x, skew_y) < 1e-9 and max(skew_x, skew_y) < 0.15, (x.min(), x.max(), y.min(), y.max())
        assert max(np.ptp(y), np.ptp(x) / (4 / 3)) > 0.6  # not a speck
