"""Robots: a URDF file or an ``example-robot-data`` name → Pinocchio model → the
constant arrays the recursions of :mod:`motionopt.dynamics` need.

Every supported joint has one degree of freedom, so joint ``k`` (Pinocchio joint
id ``k + 1``) owns velocity index ``k``; ``q`` here is always the joint angle or
displacement, shape ``(nv,)``. Continuous (unbounded) joints, which Pinocchio
stores as ``(cos θ, sin θ)``, are converted by :meth:`Robot.to_pinocchio`.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import MotionoptError, did_you_mean
from .io_utils import path_exists, read_input_bytes

__all__ = ["Robot", "example_robot_names", "load_robot"]

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelRevoluteUnaligned": None}
_CONTINUOUS = {
    "JointModelRUBX": 0,
    "JointModelRUBY": 1,
    "JointModelRUBZ": 2,
    "JointModelRevoluteUnboundedUnaligned": None,
}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2, "JointModelPrismaticUnaligned": None}
_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_ADVICE = {
    "JointModelFreeFlyer": "a floating base: load it with a fixed base (load_robot(..., fixed_base=True), "
    "or --fixed-base on the command line)",
    "JointModelSpherical": "a spherical joint: replace it in the URDF by three revolute joints, or lock it",
    "JointModelSphericalZYX": "a spherical joint: replace it in the URDF by three revolute joints, or lock it",
    "JointModelPlanar": "a planar joint: replace it in the URDF by two prismatic and one revolute joint, or lock it",
    "JointModelTranslation": "a 3-dof translation joint: replace it by three prismatic joints, or lock it",
}


@dataclass(eq=False)
class Robot:
    """A fixed-base robot with 1-dof joints, ready for the batched recursions.

    Attributes:
        name: Short name (example-robot-data name or URDF file stem).
        source: What it was loaded from (a name or an absolute URDF path).
        model: The Pinocchio model (after locking, if any).
        visual_model: Pinocchio visual geometry, or ``None`` if it could not be loaded.
        joint_names: ``nv`` joint names, in velocity order.
        parents: ``(nv,)`` parent joint index, ``-1`` for the base.
        placements: ``nv`` ``pin.SE3``, joint frame in parent joint frame at q = 0.
        motion_subspace: ``(nv, 6)`` joint screw S_k in its own frame (linear, angular).
        inertias: ``nv`` ``pin.Inertia`` of each joint's body, in the joint frame.
        continuous: ``(nv,)`` bool, joints stored by Pinocchio as (cos, sin).
        lower, upper: ``(nv,)`` position limits [rad or m] (±inf where unbounded).
        velocity_limit, effort_limit: ``(nv,)`` [rad/s or m/s], [N·m or N].
        gravity: ``pin.Motion``; Pinocchio's convention: the base accelerates by −gravity.
        locked: the joints fixed at load time, name → value.
    """

    name: str
    source: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    joint_names: list[str]
    parents: np.ndarray
    placements: list[pin.SE3]
    motion_subspace: np.ndarray
    inertias: list[pin.Inertia]
    continuous: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    locked: dict[str, float] = field(default_factory=dict)
    fixed_base: bool = False

    # Arrays derived once for the recursions (see motionopt.dynamics).
    revolute: np.ndarray = field(init=False)
    axis: np.ndarray = field(init=False)
    placement_rotation: np.ndarray = field(init=False)
    placement_translation: np.ndarray = field(init=False)
    inertia_matrix: np.ndarray = field(init=False)
    children: list[list[int]] = field(init=False)

    def __post_init__(self) -> None:
        S = self.motion_subspace
        self.revolute = np.linalg.norm(S[:, 3:], axis=1) > 0.5
        self.axis = np.where(self.revolute[:, None], S[:, 3:], S[:, :3])
        self.placement_rotation = np.array([M.rotation for M in self.placements]).reshape(-1, 3, 3)
        self.placement_translation = np.array([M.translation for M in self.placements]).reshape(-1, 3)
        self.inertia_matrix = np.array([I.matrix() for I in self.inertias]).reshape(-1, 6, 6)
        self.children = [[c for c in range(self.nv) if self.parents[c] == k] for k in range(self.nv)]

    @property
    def nv(self) -> int:
        """Number of joints (= degrees of freedom)."""
        return len(self.joint_names)

    @property
    def gravity(self) -> pin.Motion:
        return self.model.gravity

    @property
    def armature(self) -> np.ndarray:
        """``(nv,)`` rotor inertia added to the diagonal of M, as Pinocchio's rnea does."""
        return np.asarray(self.model.armature, dtype=float).copy()

    def neutral(self) -> np.ndarray:
        """``(nv,)`` the neutral configuration, as angles/displacements."""
        return self.from_pinocchio(pin.neutral(self.model))

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """Angles ``(..., nv)`` → Pinocchio configuration ``(..., nq)`` (cos/sin for continuous joints)."""
        q = np.asarray(q, dtype=float)
        if not self.continuous.any():
            return q.copy()
        cols = []
        for k in range(self.nv):
            if self.continuous[k]:
                cols += [np.cos(q[..., k]), np.sin(q[..., k])]
            else:
                cols.append(q[..., k])
        return np.stack(cols, axis=-1)

    def from_pinocchio(self, q_pin: np.ndarray) -> np.ndarray:
        """Pinocchio configuration ``(..., nq)`` → angles ``(..., nv)``."""
        q_pin = np.asarray(q_pin, dtype=float)
        cols, i = [], 0
        for k in range(self.nv):
            if self.continuous[k]:
                cols.append(np.arctan2(q_pin[..., i + 1], q_pin[..., i]))
                i += 2
            else:
                cols.append(q_pin[..., i])
                i += 1
        return np.stack(cols, axis=-1)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nv={self.nv}, joints={self.joint_names})"


def example_robot_names() -> list[str]:
    """Names that ``example_robot_data.load`` knows."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def load_robot(
    source: str | os.PathLike,
    *,
    lock: dict[str, float] | None = None,
    fixed_base: bool = False,
) -> Robot:
    """Load a robot from a URDF path or an ``example-robot-data`` name.

    Args:
        source: Path to a ``.urdf`` file, or a name such as ``"ur5"``, ``"panda"``.
        lock: Joints to fix, ``{"joint_name": value}`` [rad or m]; built with
            Pinocchio's ``buildReducedModel``. The remaining joints keep their order.
        fixed_base: Drop a floating root joint (legged robots of example-robot-data
            are loaded with one) and fix the base at the origin.

    Raises:
        MotionoptError: the file or name is unknown or unreadable, the URDF is
            malformed, or a joint is not supported (the message names it).
    """
    text = os.fspath(source)
    if not text.strip():
        raise MotionoptError("robot is empty: give a URDF path or an example-robot-data name")
    path = Path(text).expanduser()
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or os.sep in text or path_exists(path)
    if looks_like_path:
        model, visual, name, src = _load_urdf(path, fixed_base)
    else:
        model, visual, name, src = _load_example(text, fixed_base)
    if lock:
        model, visual = _lock(model, visual, lock)
    return _from_model(model, visual, name, src, dict(lock or {}), fixed_base)


def _load_example(name: str, fixed_base: bool):
    names = example_robot_names()
    if name not in names:
        raise MotionoptError(
            f"unknown robot {name!r}: not a file and not an example-robot-data name{did_you_mean(name, names)}"
            " (`motionopt robots` lists them)"
        )
    import example_robot_data as erd

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            wrapper = erd.load(name)
        except Exception as exc:  # the loader's own failure (a missing file of its package)
            raise MotionoptError(f"example-robot-data could not load {name!r}: {exc}") from None
    model, visual = wrapper.model, wrapper.visual_model
    root = model.joints[1].shortname() if model.njoints > 1 else ""
    if fixed_base and root == "JointModelFreeFlyer":
        model, _, visual = _build_from_urdf(Path(wrapper.urdf), fixed_base=True)
    return model, visual, name, name


def _load_urdf(path: Path, fixed_base: bool):
    raw = read_input_bytes(path, "URDF file", "URDF path")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise MotionoptError(f"cannot read URDF file {path}: it is not UTF-8 text") from None
    _check_urdf_text(text, path)
    model, _, visual = _build_from_urdf(path.resolve(), fixed_base)
    return model, visual, path.stem, str(path.resolve())


def _check_urdf_text(text: str, path: Path) -> None:
    """Catch the common URDF mistakes with a message that names them."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise MotionoptError(f"URDF {path} is not valid XML: {exc}") from None
    if root.tag != "robot":
        raise MotionoptError(f"URDF {path}: the root element is <{root.tag}>, expected <robot>")
    links = {link.get("name"): link for link in root.findall("link")}
    if not links:
        raise MotionoptError(f"URDF {path} has no <link>")
    movable = []
    for joint in root.findall("joint"):
        jname = joint.get("name")
        kind = joint.get("type")
        if kind not in _URDF_JOINT_TYPES:
            raise MotionoptError(
                f"URDF {path}: joint {jname!r} "
                + (f"has type {kind!r}" if kind else "has no type")
                + "; URDF joint types are "
                + ", ".join(_URDF_JOINT_TYPES)
                + did_you_mean(str(kind), _URDF_JOINT_TYPES)
            )
        for tag in ("parent", "child"):
            el = joint.find(tag)
            ref = None if el is None else el.get("link")
            if ref not in links:
                raise MotionoptError(
                    f"URDF {path}: joint {jname!r} references {tag} link {ref!r}, which is not defined"
                    + did_you_mean(str(ref), [n for n in links if n])
                )
        if kind != "fixed":
            movable.append(joint)
    if not movable:
        raise MotionoptError(f"URDF {path} has no movable joint (all joints are fixed)")
    mass = {name: _link_mass(link, name, path) for name, link in links.items()}
    # The joints must form a tree: one parent joint per link, no loop.
    child_of: dict[str, list[str]] = {}
    parent_joint: dict[str, str] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent").get("link"), joint.find("child").get("link")
        if child in parent_joint:
            raise MotionoptError(
                f"URDF {path}: link {child!r} is the child of joints {parent_joint[child]!r} and "
                f"{joint.get('name')!r}; a link has at most one parent joint"
            )
        parent_joint[child] = joint.get("name")
        child_of.setdefault(parent, []).append(child)
    reached, todo = set(), [name for name in links if name not in parent_joint]
    while todo:
        reached.add(link := todo.pop())
        todo.extend(child_of.get(link, []))
    if len(reached) < len(links):
        loop = ", ".join(repr(n) for n in links if n not in reached)
        raise MotionoptError(f"URDF {path}: the joints form a loop through link(s) {loop}")

    def subtree_mass(link: str) -> float:  # terminates: the joints form a tree
        return mass[link] + sum(subtree_mass(c) for c in child_of.get(link, []))

    # A moving link subtree without any mass makes the mass matrix singular.
    for joint in movable:
        child = joint.find("child").get("link")
        if subtree_mass(child) <= 0.0:
            raise MotionoptError(
                f"URDF {path}: joint {joint.get('name')!r} moves link {child!r}, which has no <inertial> "
                "(nor do the links after it); give it a mass and inertia, or make the joint fixed"
            )


def _link_mass(link: ET.Element, name: str, path: Path) -> float:
    """The mass of a link (0 without <inertial>), after checking its inertial numbers
    (urdfdom only prints a complaint about a bad one and drops the whole <inertial>)."""
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    checks = [("mass", "value")] + [("inertia", a) for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")]
    values = {}
    for tag, attr in checks:
        el = inertial.find(tag)
        text = None if el is None else el.get(attr)
        if text is None:
            continue  # urdfdom reports what is missing
        try:
            values[attr] = float(text)
        except ValueError:
            values[attr] = math.nan
        if not math.isfinite(values[attr]) or (attr == "value" and values[attr] < 0):
            what = "a finite, non-negative number" if attr == "value" else "a finite number"
            raise MotionoptError(f"URDF {path}: link {name!r} has <{tag} {attr}={text!r}>, which must be {what}")
    return values.get("value", 0.0)


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Collect what C++ code (urdfdom) writes to file descriptor 2 during the block, so that
    its complaints end up in our one-line message (or a warning), not as loose lines on stderr."""
    lines: list[str] = []
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all (closed): nothing to keep clean
        yield lines
        return
    try:
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield lines
            finally:
                os.dup2(saved, 2)
                tmp.seek(0)
                text = tmp.read().decode("utf-8", errors="replace")
                lines += [ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith(("Error:", "Warn"))]
    finally:
        os.close(saved)


def _package_dirs(path: Path) -> list[str]:
    dirs = [str(p) for p in list(path.parents)[:4]]
    try:
        import example_robot_data

        robots = Path(example_robot_data.getModelPath("ur_description/urdf/ur5_robot.urdf")).resolve()
        dirs += [str(robots.parent), str(robots.parent.parent)]  # package://example-robot-data/robots/...
    except Exception:
        pass
    return dirs


def _build_from_urdf(path: Path, fixed_base: bool):
    error = None
    with _native_stderr() as said:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:
            error = exc
    if error is not None:
        raise MotionoptError(f"Pinocchio cannot parse URDF {path}: {said[0] if said else error}")
    for line in said:
        warnings.warn(f"URDF {path.name}: {line}", stacklevel=3)
    visual = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, package_dirs=_package_dirs(path))
    except Exception as exc:
        warnings.warn(
            f"visual geometry of {path.name} could not be loaded ({exc}); dynamics are unaffected, "
            "the viewer draws the robot without the missing meshes",
            stacklevel=3,
        )
        visual = _visual_without_missing_meshes(model, path)
    return model, None, visual


def _visual_without_missing_meshes(model: pin.Model, path: Path) -> pin.GeometryModel | None:
    """Rebuild the visual model from the URDF with the visuals whose mesh file is missing removed."""
    root = ET.fromstring(path.read_text())
    dirs = _package_dirs(path)
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None and not _mesh_exists(mesh.get("filename", ""), path, dirs):
                link.remove(visual)
    try:
        return pin.buildGeomFromUrdfString(
            model, ET.tostring(root, encoding="unicode"), pin.GeometryType.VISUAL, package_dirs=dirs
        )
    except Exception:
        return None


def _mesh_exists(uri: str, path: Path, dirs: list[str]) -> bool:
    if uri.startswith("package://"):
        rel = uri[len("package://") :]
        return any((Path(d) / rel).exists() for d in dirs)
    if uri.startswith("file://"):
        uri = uri[len("file://") :]
    p = Path(uri)
    return p.exists() if p.is_absolute() else (path.parent / p).exists()


def _lock(model: pin.Model, visual, lock: dict[str, float]):
    q_ref = pin.neutral(model)
    ids = []
    for jname, value in lock.items():
        if not model.existJointName(jname):
            raise MotionoptError(
                f"cannot lock joint {jname!r}: the robot has no such joint"
                + did_you_mean(jname, [model.names[i] for i in range(1, model.njoints)])
            )
        jid = model.getJointId(jname)
        joint = model.joints[jid]
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise MotionoptError(f"lock value of joint {jname!r} must be a number, got {value!r}") from None
        if not np.isfinite(value):
            raise MotionoptError(f"lock value of joint {jname!r} must be finite, got {value}")
        if joint.nq == 1:
            q_ref[joint.idx_q] = value
        elif joint.nq == 2 and joint.nv == 1:
            q_ref[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        # multi-dof joints are locked at their neutral configuration
        ids.append(jid)
    if visual is not None:
        model, visual = pin.buildReducedModel(model, visual, ids, q_ref)
    else:
        model = pin.buildReducedModel(model, ids, q_ref)
    return model, visual


def _from_model(model: pin.Model, visual, name: str, source: str, locked: dict, fixed_base: bool) -> Robot:
    data = model.createData()
    if model.njoints <= 1:
        raise MotionoptError(f"robot {name!r} has no movable joint (after locking)")
    joint_names, parents, placements, S, inertias, continuous = [], [], [], [], [], []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = joint.shortname()
        jname = model.names[jid]
        if kind not in _REVOLUTE and kind not in _CONTINUOUS and kind not in _PRISMATIC:
            what = _ADVICE.get(kind, f"a {kind} joint, which motionopt does not support: lock it")
            if kind == "JointModelFreeFlyer" and os.path.isfile(source):  # written in the URDF itself
                what = "a floating joint: make it fixed in the URDF, or lock it"
            if what.endswith("lock it"):
                what += f" (lock = {{ {jname} = 0.0 }} in a problem file, --lock {jname}=0 on the command line)"
            raise MotionoptError(f"robot {name!r}: joint {jname!r} is {what}")
        if joint.idx_v != jid - 1:
            raise MotionoptError(f"robot {name!r}: joint {jname!r} is not a plain 1-dof joint (mimic?); lock it")
        jdata = joint.createData()
        joint.calc(jdata, pin.neutral(model))
        s = np.array(jdata.S).reshape(6)
        joint_names.append(jname)
        parents.append(model.parents[jid] - 1)
        placements.append(model.jointPlacements[jid].copy())
        S.append(s)
        inertias.append(model.inertias[jid].copy())
        continuous.append(kind in _CONTINUOUS)
    del data
    continuous = np.array(continuous)
    lower = np.array([model.lowerPositionLimit[model.joints[j].idx_q] for j in range(1, model.njoints)])
    upper = np.array([model.upperPositionLimit[model.joints[j].idx_q] for j in range(1, model.njoints)])
    lower[continuous], upper[continuous] = -np.inf, np.inf
    return Robot(
        name=name,
        source=source,
        model=model,
        visual_model=visual,
        joint_names=joint_names,
        parents=np.array(parents, dtype=int),
        placements=placements,
        motion_subspace=np.array(S),
        inertias=inertias,
        continuous=continuous,
        lower=lower,
        upper=upper,
        velocity_limit=np.array(model.velocityLimit, dtype=float).copy(),
        effort_limit=np.array(model.effortLimit, dtype=float).copy(),
        locked=locked,
        fixed_base=fixed_base,
    )
