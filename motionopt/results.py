"""Result files: a JSON document a person and a program can read, plus the sampled
trajectory as NPZ beside it.

``RESULT.json`` holds ``schema`` (``"motionopt-result"``), ``schema_version``, the
problem (everything :func:`~motionopt.problem_file.problem_from_dict` needs), the
method and its options, J, ‖g‖, iterations, success, status, message, evaluation
counts, the control points ``(m, nv)``, knots, degree, tf and the iteration history.
``RESULT.npz`` holds ``t (T,)`` [s] and ``q, v, a, tau (T, nv)`` sampled at 100 Hz
(at least 101 samples, at most 100 001: motions longer than 1000 s are sampled more
coarsely). Floats are written with ``repr`` precision, so saving and
loading round-trips exactly. Every file is written atomically.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from .exceptions import MotionoptError
from .io_utils import atomic_write_bytes, atomic_write_text, read_input_bytes
from .problem_file import check_problem_table, problem_from_dict
from .solvers import SolveResult

__all__ = ["SCHEMA", "SCHEMA_VERSION", "load_result", "save_result", "trajectory_path"]

SCHEMA = "motionopt-result"
SCHEMA_VERSION = 1
MAX_SAMPLES = 100_001  # of the NPZ trajectory (100 Hz up to tf = 1000 s)
# what load_result needs: field → accepted JSON types (a bool is not a number here)
_FIELDS: dict[str, tuple[type, ...]] = {
    "problem": (dict,),
    "method": (str,),
    "options": (dict,),
    "fun": (int, float),
    "grad_norm": (int, float),
    "nit": (int,),
    "nfev": (int,),
    "njev": (int,),
    "nhev": (int,),
    "success": (bool,),
    "status": (int,),
    "message": (str,),
    "time": (int, float),
    "control_points": (list,),
    "history": (dict,),
}


def trajectory_path(path: str | os.PathLike) -> Path:
    """The NPZ written beside a result JSON."""
    return Path(path).with_suffix(".npz")


def result_to_dict(result: SolveResult) -> dict:
    """The JSON document of a result."""
    p = result.problem
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "problem": p.spec(),
        "robot": {"name": p.robot.name, "joint_names": p.robot.joint_names},
        "method": result.method,
        "options": {"tol": result.tol, "line_search": result.line_search},
        "fun": result.fun,
        "grad_norm": result.grad_norm,
        "nit": result.nit,
        "nfev": result.nfev,
        "njev": result.njev,
        "nhev": result.nhev,
        "success": bool(result.success),
        "status": int(result.status),
        "message": result.message,
        "interrupted": bool(result.interrupted),
        "time": result.time,
        "control_points": p.control_points(result.x).tolist(),
        "knots": p.basis.knots.tolist(),
        "degree": p.degree,
        "tf": p.tf,
        "history": result.history,
    }


def save_result(result: SolveResult, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``path`` (JSON) and :func:`trajectory_path` (NPZ); returns both paths."""
    path = Path(path)
    doc = json.dumps(result_to_dict(result), indent=1, allow_nan=True)
    p = result.problem
    traj = p.sample(result.x, max(101, min(MAX_SAMPLES, round(min(p.tf, 1e6) * 100) + 1)))
    buf = io.BytesIO()
    np.savez(buf, t=traj.t, q=traj.q, v=traj.v, a=traj.a, tau=traj.tau, joint_names=np.array(p.robot.joint_names))
    npz = trajectory_path(path)
    try:
        atomic_write_bytes(npz, buf.getvalue())
        atomic_write_text(path, doc + "\n")
    except OSError as exc:
        raise MotionoptError(f"cannot write result file {path}: {exc.strerror or exc}") from None
    return path, npz


def load_result(path: str | os.PathLike, robot=None) -> SolveResult:
    """Read a result JSON and rebuild its problem; ``.sample(t)`` and ``.problem`` work as
    after :func:`~motionopt.solve`. ``robot`` may be passed to reuse a loaded one."""
    path = Path(path)
    raw = read_input_bytes(path, "result file", "result path")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MotionoptError(f"result file {path} is corrupt (not JSON: {exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise MotionoptError(f'{path} is not a motionopt result file (no "schema": "{SCHEMA}")')
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise MotionoptError(
            f"result file {path} has schema version {doc.get('schema_version')!r}; this motionopt reads version "
            f"{SCHEMA_VERSION}"
        )
    for key, types in _FIELDS.items():
        value = doc.get(key)
        if key not in doc:
            raise MotionoptError(f"result file {path} is corrupt or incomplete: field {key!r} is missing")
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            raise MotionoptError(
                f"result file {path} is corrupt: field {key!r} must be {' or '.join(t.__name__ for t in types)}, "
                f"got {type(value).__name__}"
            )
    for key in ("tol", "line_search"):
        if key not in doc["options"]:
            raise MotionoptError(f"result file {path} is corrupt or incomplete: field 'options.{key}' is missing")
    check_problem_table(doc["problem"], f"result file {path}: problem")
    saved_robot = doc.get("robot") if isinstance(doc.get("robot"), dict) else {}
    if robot is not None and saved_robot.get("joint_names", robot.joint_names) != robot.joint_names:
        raise MotionoptError(
            f"result file {path} is a motion of robot {saved_robot.get('name')!r}, not of {robot.name!r} "
            "(the joints differ)"
        )
    try:
        problem = problem_from_dict(doc["problem"], robot=robot)
        x = problem.x_from_control_points(np.array(doc["control_points"], dtype=float))
        history = {k: list(v) for k, v in doc["history"].items()}
        fields = {k: doc[k] for k in ("fun", "grad_norm", "nit", "nfev", "njev", "nhev", "success", "status")}
        fields.update(message=doc["message"], method=doc["method"], time=doc["time"])
        fields.update(tol=doc["options"]["tol"], line_search=doc["options"]["line_search"])
        fields["interrupted"] = doc.get("interrupted", False)
    except MotionoptError as exc:
        raise MotionoptError(f"result file {path}: {exc}") from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise MotionoptError(f"result file {path} is corrupt or incomplete ({exc.__class__.__name__}: {exc})") from None
    return SolveResult(x=x, jac=None, history=history, problem=problem, **fields)
