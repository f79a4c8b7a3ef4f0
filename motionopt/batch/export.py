"""Export a result for a robot controller or a spreadsheet: CSV at a fixed rate, every joint of
the robot in its own (URDF / Pinocchio) order, locked joints included.

Columns: ``t [s]``, then ``q[J] [rad]`` for every joint J, ``qd[J] [rad/s]``, ``qdd[J] [rad/s²]``,
``tau[J] [N·m]`` (m, m/s, m/s², N for a prismatic joint). A locked joint holds its value
(q̇ = q̈ = 0) and its torque column is the torque that holds it there, from the RNEA of the
robot without the lock. Samples are at t = k / rate from 0; the last one is at tf exactly
(when tf is not a multiple of 1 / rate, the last interval is shorter).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..exceptions import MotionoptError
from ..io_utils import atomic_write_text
from ..spec import EXPORT_RATE

__all__ = ["export_csv", "full_trajectory", "sample_times"]

MAX_ROWS = 10_000_001


def sample_times(tf: float, rate: float) -> np.ndarray:
    """``(T,)`` [s]: k / rate for k = 0, 1, … up to tf, and tf itself."""
    if not (np.isfinite(rate) and rate > 0):
        raise MotionoptError(f"--rate must be a positive number of samples per second, got {rate!r}")
    n = int(np.floor(tf * rate * (1 + 1e-12))) + 1
    if n + 1 > MAX_ROWS:
        raise MotionoptError(f"--rate {rate:g} gives {n} rows for tf = {tf:g} s (at most {MAX_ROWS}); lower it")
    t = np.arange(n) / rate
    if tf - t[-1] > 1e-9 / rate:
        t = np.append(t, tf)
    t[-1] = min(t[-1], tf)
    return t


def _revolute(robot) -> np.ndarray:
    if hasattr(robot, "revolute"):
        return np.asarray(robot.revolute, dtype=bool)
    return np.asarray(robot.recursion_model.joint_type) == 0  # pragma: no cover - a later Robot layout


def full_trajectory(result, t: np.ndarray):
    """The motion of ``result`` at times ``t`` on every joint of the robot, locked ones
    included: ``(names, revolute, q, v, a, tau)``, arrays ``(T, n_all)``."""
    from ..dynamics import rnea
    from ..robot import load_robot

    robot = result.problem.robot
    traj = result.sample(t)
    if not robot.locked:
        return list(robot.joint_names), _revolute(robot), traj.q, traj.v, traj.a, traj.tau
    full = load_robot(robot.source, fixed_base=robot.fixed_base)
    n = full.nv
    q, v, a = np.zeros((t.size, n)), np.zeros((t.size, n)), np.zeros((t.size, n))
    for j, name in enumerate(full.joint_names):
        if name in robot.locked:
            q[:, j] = robot.locked[name]
        else:
            k = robot.joint_names.index(name)
            q[:, j], v[:, j], a[:, j] = traj.q[:, k], traj.v[:, k], traj.a[:, k]
    return list(full.joint_names), _revolute(full), q, v, a, rnea(full, q, v, a)


def export_csv(result, path: str | os.PathLike, rate: float = EXPORT_RATE) -> Path:
    """Write the CSV described in the module docstring (atomically); returns its path."""
    t = sample_times(result.problem.tf, float(rate))
    names, revolute, q, v, a, tau = full_trajectory(result, t)
    units = {True: ("rad", "rad/s", "rad/s²", "N·m"), False: ("m", "m/s", "m/s²", "N")}
    header = ["t [s]"]
    for k, key in enumerate(("q", "qd", "qdd", "tau")):
        header += [f"{key}[{name}] [{units[bool(r)][k]}]" for name, r in zip(names, revolute)]
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    data = np.column_stack([t, q, v, a, tau])
    np.savetxt(buf, data, delimiter=",", fmt="%.17g")
    return atomic_write_text(path, buf.getvalue())
