"""What the viewer draws, without meshcat: where every visual geometry is at a pose, the stick
figure of a robot without visuals, and the camera that frames the volume a motion sweeps.

Transforms are 4×4 homogeneous matrices in the world frame of the robot (z up), with a
geometry's ``meshScale`` folded in, as meshcat's ``set_transform`` takes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..robot import Robot

__all__ = ["FOV_Y", "Poses", "Slider", "frame_swept_volume", "stick_figure"]

FOV_Y = math.radians(40.0)  # vertical field of view set on meshcat's camera (its default 75° distorts)
ASPECT = 4.0 / 3.0  # framing assumes a window at least this wide
FILL = 0.8  # fraction of the half-view the swept volume's bounding sphere may use
_AZIMUTH, _ELEVATION = math.radians(30.0), math.radians(25.0)


@dataclass(frozen=True)
class Slider:
    """A stick-figure segment that spans a prismatic joint: from the joint's origin at q = 0,
    fixed in the parent joint's frame, to the joint's origin at q. Geometry ``index`` is a
    cylinder of unit length along its z axis, stretched to the segment at each pose."""

    index: int
    joint: int  # Pinocchio joint id of the prismatic joint
    start: np.ndarray  # (3,) in the parent joint frame [m]


@dataclass
class Poses:
    """Placements of a robot's visual geometries at joint positions ``q (nv,)``.

    Args:
        robot: the robot (its Pinocchio model gives the kinematics).
        visual: the geometry to place (the robot's visual model, or a :func:`stick_figure`).
        sliders: segments to stretch across prismatic joints (from :func:`stick_figure`).
    """

    robot: Robot
    visual: pin.GeometryModel
    sliders: tuple[Slider, ...] = ()
    _data: pin.Data = field(init=False, repr=False)
    _gdata: pin.GeometryData = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._data = self.robot.model.createData()
        self._gdata = self.visual.createData()

    def _update(self, q: np.ndarray) -> None:
        model = self.robot.model
        pin.forwardKinematics(model, self._data, self.robot.to_pinocchio(q))
        pin.updateFramePlacements(model, self._data)
        pin.updateGeometryPlacements(model, self._data, self.visual, self._gdata)

    def placements(self, q: np.ndarray) -> list[np.ndarray]:
        """4×4 world transforms of every visual geometry at ``q (nv,)`` [rad or m]."""
        self._update(q)
        out = [_scaled(self._gdata.oMg[i], g.meshScale) for i, g in enumerate(self.visual.geometryObjects)]
        for s in self.sliders:
            parent = self._data.oMi[self.robot.model.parents[s.joint]]
            out[s.index] = _segment_transform(parent.act(s.start), self._data.oMi[s.joint].translation)
        return out

    def sample_points(self, qs: np.ndarray, max_samples: int = 64) -> np.ndarray:
        """``(M, 3)`` points whose hull holds the robot over the poses ``qs (N, nv)`` (up to
        ``max_samples`` of them, evenly spread): the corners of every geometry's bounding box
        and every frame origin (the only points left where a geometry has no bounding box)."""
        boxes = [_local_box(g) for g in self.visual.geometryObjects]
        idx = np.unique(np.linspace(0, len(qs) - 1, min(len(qs), max_samples)).round().astype(int))
        points = []
        for i in idx:
            transforms = self.placements(qs[i])  # also updates the frames
            points.append(np.array([f.translation for f in self._data.oMf]))
            for T, box in zip(transforms, boxes, strict=True):
                points.append(box @ T[:3, :3].T + T[:3, 3])
        return np.concatenate(points)


def _scaled(M: pin.SE3, scale: np.ndarray) -> np.ndarray:
    T = M.homogeneous.copy()
    T[:3, :3] = T[:3, :3] * np.asarray(scale, dtype=float)[None, :]
    return T


def _local_box(g: pin.GeometryObject) -> np.ndarray:
    """The 8 corners of the geometry's own bounding box (its origin if it has none)."""
    try:
        g.geometry.computeLocalAABB()
        box = g.geometry.aabb_local
        lo, hi = np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)
        if np.isfinite(lo).all() and np.isfinite(hi).all() and (hi >= lo).all():
            return np.array([[(lo, hi)[b >> k & 1][k] for k in range(3)] for b in range(8)])
    except Exception:
        pass
    return np.zeros((1, 3))


def _segment_transform(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Transform of a unit-length z-axis cylinder centred at the origin onto the segment a–b."""
    d = b - a
    length = float(np.linalg.norm(d))
    T = np.eye(4)
    if length > 1e-9:
        T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / length).toRotationMatrix()
    T[:3, 2] *= max(length, 1e-9)
    T[:3, 3] = (a + b) / 2
    return T


def stick_figure(model: pin.Model) -> tuple[pin.GeometryModel, tuple[Slider, ...]]:
    """Spheres at the joints and cylinders along the links, for a robot without visuals.

    A link segment runs, in the parent joint's frame, from the parent joint's origin to the
    child joint's origin at q = 0. A prismatic joint moves its child's origin by q along the
    axis, away from that end: a :class:`Slider` segment, stretched at every pose, spans the gap.
    """
    import coal

    size = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints))
    size += sum(float(np.linalg.norm(f.placement.translation)) for f in model.frames if f.type != pin.JOINT)
    radius = float(np.clip(0.03 * max(size, 0.1), 0.005, 0.05))
    geom = pin.GeometryModel()
    sliders = []

    def add(name, joint, placement, shape, color) -> int:
        obj = pin.GeometryObject(name, joint, placement, shape)
        obj.meshColor = np.array(color, dtype=float)
        return geom.addGeometryObject(obj)

    def segment(name, joint, end):
        length = float(np.linalg.norm(end))
        if length < 1e-6:
            return
        rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), end / length).toRotationMatrix()
        add(name, joint, pin.SE3(rot, end / 2), coal.Cylinder(radius * 0.6, length), (0.9, 0.5, 0.1, 1.0))

    for j in range(1, model.njoints):
        add(f"joint_{j}", j, pin.SE3.Identity(), coal.Sphere(radius), (0.25, 0.25, 0.3, 1.0))
        segment(f"link_{j}", model.parents[j], model.jointPlacements[j].translation)
        if model.joints[j].shortname().startswith(("JointModelP", "JointModelPrismatic")):
            index = add(f"slide_{j}", j, pin.SE3.Identity(), coal.Cylinder(radius * 0.45, 1.0), (0.6, 0.6, 0.65, 1.0))
            sliders.append(Slider(index, j, model.jointPlacements[j].translation.copy()))
    ends = set()
    for i, f in enumerate(model.frames):
        end = (f.parentJoint, *np.round(f.placement.translation, 9))
        if f.type != pin.JOINT and f.parentJoint > 0 and end not in ends:
            ends.add(end)
            segment(f"frame_{i}", f.parentJoint, f.placement.translation)
    return geom, tuple(sliders)


def frame_swept_volume(points: np.ndarray, aspect: float = ASPECT) -> tuple[np.ndarray, np.ndarray]:
    """Camera target and position (world frame, z up) that frame the volume the points sweep.

    The view is from the side across the thinner horizontal extent of the points (a planar
    arm is seen face-on), turned 30° about the vertical and looking 25° down. For that view
    direction the camera is the closest one whose view holds every point within ``FILL`` of
    its half-widths (vertical ``FOV_Y``, horizontal from ``aspect``), with the points'
    extremes at equal margins left and right, top and bottom: the swept volume is centred
    and fills the view. The camera then backs off along its axis (which keeps every point in
    view) until it is at least 1.2 times the radius of the points' bounding sphere away from
    their centre, so that no part is seen from so near that it dwarfs the rest. The target is
    on the axis at the depth of that centre.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = hi - lo
    centre = (lo + hi) / 2
    base = np.array([0.0, -1.0, 0.0]) if extent[1] <= extent[0] else np.array([1.0, 0.0, 0.0])
    c, s = math.cos(_AZIMUTH), math.sin(_AZIMUTH)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    fwd = -((rz @ base) * math.cos(_ELEVATION) + np.array([0.0, 0.0, math.sin(_ELEVATION)]))  # camera → target
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    ky = math.tan(FOV_Y / 2) * FILL
    kx = ky * aspect
    # p is in view from P iff |(p − P)·right| <= kx (p − P)·fwd and |(p − P)·up| <= ky (p − P)·fwd:
    # four half-spaces for P, each bounded by one extreme point; their apex is the camera.
    a1, a2 = (points @ (kx * fwd - right)).min(), (points @ (kx * fwd + right)).min()
    b1, b2 = (points @ (ky * fwd - up)).min(), (points @ (ky * fwd + up)).min()
    depth = min((a1 + a2) / (2 * kx), (b1 + b2) / (2 * ky))
    position = (a2 - a1) / 2 * right + (b2 - b1) / 2 * up + depth * fwd
    radius = max(float(np.linalg.norm(points - centre, axis=1).max()), 0.05)
    distance = float((centre - position) @ fwd)
    if distance < 1.2 * radius:
        position = position - (1.2 * radius - distance) * fwd
        distance = 1.2 * radius
    return position + distance * fwd, position
