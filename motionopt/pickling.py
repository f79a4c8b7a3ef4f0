"""Pickling a :class:`~motionopt.robot.Robot` by what it was loaded from.

A robot's Pinocchio models pickle, but with their meshes (the visual model of
``talos_arm`` pickles to 48 MB). A problem or a result sent to a worker process carries
its robot as ``(source, lock, fixed_base)`` instead, and the worker loads it once: robots
are memoized per process by those arguments. Loading the same URDF twice gives the same
model bit for bit, so a solve in a worker repeats the serial one exactly.

The reduction is registered with :mod:`copyreg` (it applies to :class:`Robot` exactly).
A robot whose source file changes between pickling and unpickling is loaded as it is then.
"""

from __future__ import annotations

import copyreg

from .robot import Robot, load_robot

__all__ = ["load_robot_memoized", "register"]

_MEMO: dict[tuple, Robot] = {}


def _key(source: str, lock: tuple, fixed_base: bool) -> tuple:
    return (str(source), tuple(sorted((str(k), float(v)) for k, v in lock)), bool(fixed_base))


def load_robot_memoized(source: str, lock: tuple = (), fixed_base: bool = False) -> Robot:
    """:func:`~motionopt.robot.load_robot`, once per process for each (source, lock, fixed_base)."""
    key = _key(source, lock, fixed_base)
    robot = _MEMO.get(key)
    if robot is None:
        robot = _MEMO[key] = load_robot(source, lock=dict(lock) or None, fixed_base=fixed_base)
    return robot


def _reduce_robot(robot: Robot):
    args = (robot.source, tuple(robot.locked.items()), bool(robot.fixed_base))
    _MEMO.setdefault(_key(*args), robot)  # unpickling in this process gives this very robot back
    return load_robot_memoized, args


def register() -> None:
    """Pickle :class:`Robot` by its load arguments (idempotent)."""
    copyreg.pickle(Robot, _reduce_robot)
