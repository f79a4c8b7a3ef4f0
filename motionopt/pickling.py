"""Pickling a :class:`~motionopt.robot.Robot` by what it was loaded from.

A robot's Pinocchio models pickle, but with their meshes (the visual model of ``ur5``
pickles to 176 MB). :meth:`Robot.__reduce__ <motionopt.robot.Robot.__reduce__>` sends
``(source, lock, fixed_base)``, the gravity and the small recursion model instead; the
receiving process loads the robot once (memoized per process, :func:`load_robot_memoized`)
and refuses it with :class:`~motionopt.exceptions.MotionoptError` if its numbers differ from
the pickled ones (a URDF file changed in between), so a solve in a worker repeats the serial
one exactly or fails loudly.
"""

from __future__ import annotations

from .robot import load_robot_memoized

__all__ = ["load_robot_memoized", "register"]


def register() -> None:
    """Kept for callers: :class:`~motionopt.robot.Robot` pickles itself (no copyreg entry needed)."""
