"""URDF files and ``example-robot-data`` names → a Pinocchio model and its visual geometry.

Everything about reading robot descriptions lives here, apart from the robot data model
(:mod:`motionopt.robot`): telling a path from a name, checking a URDF's text for the common
mistakes with a message that names them (before urdfdom, which only prints complaints), catching
what the C++ parser writes to file descriptor 2, loading the visual meshes and dropping the
visuals whose mesh file is missing, and rebuilding a legged robot of example-robot-data without
its floating root joint.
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
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import MotionoptError, did_you_mean
from .io_utils import path_exists, read_input_bytes

__all__ = ["check_urdf_text", "example_robot_names", "load_model", "lock_joints"]

_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def example_robot_names() -> list[str]:
    """Names that ``example_robot_data.load`` knows."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def load_model(
    source: str | os.PathLike, *, fixed_base: bool = False
) -> tuple[pin.Model, pin.GeometryModel | None, str, str]:
    """Read a URDF path or an ``example-robot-data`` name.

    Args:
        source: Path to a ``.urdf`` file (anything ending in ``.urdf``/``.xml``, containing a path
            separator, or naming an existing file), else an example-robot-data name.
        fixed_base: Rebuild a robot that example-robot-data loads on a floating root joint
            (the legged ones) without that joint, the base fixed at the origin.

    Returns:
        ``(model, visual_model, name, source)``: the Pinocchio model (all joints, before any
        locking), its visual geometry (``None`` if it could not be loaded), a short name (the
        example-robot-data name or the URDF file stem) and the resolved source (the name, or
        the absolute URDF path).

    Raises:
        MotionoptError: empty source, unknown name (with did-you-mean), unreadable or malformed
            URDF (the message names the file and the element).
    """
    text = os.fspath(source)
    if not text.strip():
        raise MotionoptError("robot is empty: give a URDF path or an example-robot-data name")
    path = Path(text).expanduser()
    if path.suffix.lower() in (".urdf", ".xml") or os.sep in text or path_exists(path):
        return _load_urdf(path)
    return _load_example(text, fixed_base)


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
        model, visual = _build_from_urdf(Path(wrapper.urdf))
    return model, visual, name, name


def _load_urdf(path: Path):
    raw = read_input_bytes(path, "URDF file", "URDF path")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise MotionoptError(f"cannot read URDF file {path}: it is not UTF-8 text") from None
    check_urdf_text(text, path)
    model, visual = _build_from_urdf(path.resolve())
    return model, visual, path.stem, str(path.resolve())


def check_urdf_text(text: str, path: Path) -> None:
    """Catch the common URDF mistakes with a message that names them.

    Checks: well-formed XML with a ``<robot>`` root, at least one link, known joint types,
    parent/child links that exist, at least one movable joint, finite non-negative inertial
    numbers, a tree (one parent joint per link, no loop), and mass behind every movable joint.

    Raises:
        MotionoptError: naming ``path`` and the offending element.
    """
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


def _build_from_urdf(path: Path) -> tuple[pin.Model, pin.GeometryModel | None]:
    """Pinocchio's URDF parser, its complaints on fd 2 turned into our message or warnings."""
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
    return model, visual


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


def lock_joints(
    model: pin.Model, visual: pin.GeometryModel | None, lock: dict[str, float]
) -> tuple[pin.Model, pin.GeometryModel | None]:
    """Fix the joints ``lock`` (name → value [rad or m]) with Pinocchio's ``buildReducedModel``;
    multi-dof joints are fixed at their neutral configuration. The other joints keep their order.

    Raises:
        MotionoptError: an unknown joint name (with did-you-mean) or a non-finite value.
    """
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
