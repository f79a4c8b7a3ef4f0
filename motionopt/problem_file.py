"""Problem files: a TOML description of a :class:`~motionopt.problem.MotionProblem`.

    robot = "two_link_planar.urdf"   # URDF path (relative to this file) or example-robot-data name
    q0 = [1.5707963267948966, 0.0]   # [rad]; or "neutral"
    qf = [0.0, 0.0]
    tf = 1.0                         # [s]
    control_points = 9
    degree = 3
    boundary = "rest"                # or "position"
    quadrature = 10                  # Gauss–Legendre nodes per knot span
    weights = [1.0, 1.0]             # diagonal of W
    initial = "linear"               # or control points, a list of m lists of nv numbers

    [solver]                         # optional defaults for `motionopt optimize`
    method = "newton"
    tol = 1e-2

Every field is checked where it enters; a mistake raises :class:`MotionoptError`
naming the field (and the closest valid name for an unknown one).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import MotionoptError, did_you_mean
from .io_utils import path_exists, read_input_bytes
from .problem import MotionProblem
from .robot import load_robot

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "FIELDS",
    "SOLVER_FIELDS",
    "check_problem_table",
    "load_problem",
    "problem_from_dict",
    "read_problem_file",
]

# field → (accepted types, description); the first four are required
FIELDS: dict[str, tuple[tuple[type, ...], str]] = {
    "robot": ((str,), "a URDF path or an example-robot-data name"),
    "q0": ((list, str), 'a list of nv numbers [rad or m], or "neutral"'),
    "qf": ((list, str), 'a list of nv numbers [rad or m], or "neutral"'),
    "tf": ((int, float), "a duration in seconds"),
    "control_points": ((int,), "an integer"),
    "degree": ((int,), "an integer"),
    "boundary": ((str,), '"rest" or "position"'),
    "quadrature": ((int,), "an integer"),
    "weights": ((list, int, float), "a list of nv non-negative numbers"),
    "initial": ((str, list), '"linear" or a list of control points'),
    "lock": ((dict,), "a table joint name = value"),
    "fixed_base": ((bool,), "true or false"),
    "allow_outside_limits": ((bool,), "true or false"),
    "hessian": ((str,), '"exact" or "gauss-newton"'),
    "solver": ((dict,), "a table of solver options"),
}
REQUIRED = ("robot", "q0", "qf", "tf")
SOLVER_FIELDS: dict[str, tuple[tuple[type, ...], str]] = {
    "method": ((str,), "newton, bfgs, steepest or hybrid"),
    "tol": ((int, float), "a positive number"),
    "max_iter": ((int,), "an integer"),
    "line_search": ((str,), '"exact" or "wolfe"'),
}


def _check_fields(table: dict, fields: dict, where: str) -> None:
    for key, value in table.items():
        if key not in fields:
            raise MotionoptError(f"{where}: unknown field {key!r}{did_you_mean(key, fields)}")
        types, what = fields[key]
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            raise MotionoptError(f"{where}: field {key!r} must be {what}, got {type(value).__name__} {value!r}")


def check_problem_table(table: dict, where: str) -> None:
    """Check a problem table (of a problem file, or the ``problem`` of a result file):
    known fields only, the required ones present, each of the right type. ``where``
    starts every message (e.g. ``"problem file robots/lift.toml"``)."""
    if not isinstance(table, dict):
        raise MotionoptError(f"{where}: the problem must be a table of fields, got {type(table).__name__}")
    _check_fields(table, FIELDS, where)
    for key in REQUIRED:
        if key not in table:
            raise MotionoptError(f"{where}: required field {key!r} is missing")
    if not table["robot"].strip():
        raise MotionoptError(f"{where}: field 'robot' is empty; give a URDF path or an example-robot-data name")
    _check_fields(table.get("solver", {}), SOLVER_FIELDS, f"{where} [solver]")


def read_problem_file(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a problem file; returns its table with ``robot`` resolved to a
    path if it names a file beside the problem file."""
    path = Path(path)
    raw = read_input_bytes(path, "problem file", "problem file")
    try:
        table = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise MotionoptError(f"problem file {path} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise MotionoptError(f"problem file {path} is not valid TOML: {exc}") from None
    check_problem_table(table, f"problem file {path}")
    robot = table["robot"]
    beside = path.parent / robot
    if robot.lower().endswith((".urdf", ".xml")) or os.sep in robot or path_exists(beside):
        table["robot"] = str(beside.resolve() if not Path(robot).is_absolute() else Path(robot))
    return table


def _configuration(name: str, value, robot) -> np.ndarray:
    if isinstance(value, str):
        if value != "neutral":
            raise MotionoptError(f'{name} must be a list of {robot.nv} numbers or "neutral", got {value!r}')
        return robot.neutral()
    _numbers(name, value, robot.nv)
    return np.asarray(value, dtype=float)


def _numbers(name: str, value, n: int) -> None:
    if isinstance(value, list) and not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise MotionoptError(f"{name} must be a list of {n} numbers, got {value!r}")


def problem_from_dict(spec: dict[str, Any], robot=None) -> MotionProblem:
    """Build a :class:`MotionProblem` from a problem table (a problem file's, or a
    result file's ``problem``). ``robot`` may be passed to reuse a loaded one."""
    spec = {k: v for k, v in spec.items() if k != "solver"}
    if robot is None:
        robot = load_robot(spec["robot"], lock=spec.get("lock"), fixed_base=spec.get("fixed_base", False))
    _numbers("weights", spec.get("weights"), robot.nv)
    initial = spec.get("initial", "linear")
    if isinstance(initial, list):
        try:
            initial = np.array(initial, dtype=float)
        except (TypeError, ValueError):
            raise MotionoptError('initial must be "linear" or a list of equal-length lists of numbers') from None
    return MotionProblem(
        robot,
        _configuration("q0", spec["q0"], robot),
        _configuration("qf", spec["qf"], robot),
        tf=spec["tf"],
        control_points=spec.get("control_points", 9),
        degree=spec.get("degree", 3),
        boundary=spec.get("boundary", "rest"),
        quadrature=spec.get("quadrature", 10),
        weights=spec.get("weights"),
        initial=initial,
        allow_outside_limits=spec.get("allow_outside_limits", False),
        hessian=spec.get("hessian", "exact"),
    )


def load_problem(path: str | os.PathLike, **overrides: Any) -> MotionProblem:
    """Read a problem file and build its :class:`MotionProblem`; ``overrides`` replace fields."""
    table = read_problem_file(path)
    table.update({k: v for k, v in overrides.items() if v is not None})
    return problem_from_dict(table)
