"""A motion as the viewer takes it: checked times and joint positions, resampled to keyframes."""

from __future__ import annotations

import math

import numpy as np

from ..exceptions import MotionoptError
from ..robot import Robot

__all__ = ["check_motion", "keyframe_times", "resample"]


def check_motion(robot: Robot, t, q, fps) -> tuple[np.ndarray, np.ndarray]:
    try:
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MotionoptError(f"viewer: t and q must be numeric arrays ({exc})") from None
    if t.ndim != 1 or t.size == 0:
        raise MotionoptError(f"viewer: t must be a non-empty 1-D array of times, got shape {t.shape}")
    if q.shape != (t.size, robot.nv):
        raise MotionoptError(
            f"viewer: q must have shape (len(t), nv) = ({t.size}, {robot.nv}) for {robot.name!r}, got {q.shape}"
        )
    if not (np.isfinite(t).all() and np.isfinite(q).all()):
        raise MotionoptError("viewer: t and q must be finite (found NaN or inf)")
    if t.size > 1 and not (np.diff(t) > 0).all():
        raise MotionoptError("viewer: t must be strictly increasing")
    try:
        ok = math.isfinite(float(fps)) and float(fps) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise MotionoptError(f"viewer: fps must be a positive number, got {fps!r}")
    return t, q


def keyframe_times(duration: float, fps: float) -> np.ndarray:
    """The page's keyframe times ``0, 1/fps, 2/fps, …`` and the end, ``(K,)`` [s] from the start
    of a motion lasting ``duration`` [s]; sample a motion there and the page shows it exactly."""
    n = math.floor(duration * fps + 1e-9)
    times = np.arange(n + 1) / fps
    if duration - times[-1] > 1e-9:
        times = np.append(times, duration)
    return times


def resample(t: np.ndarray, q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`keyframe_times` relative to ``t[0]``, and ``q (T, nv)`` interpolated (linearly)
    there: ``(times (K,), qs (K, nv))``."""
    times = keyframe_times(float(t[-1] - t[0]), fps)
    qs = np.stack([np.interp(times + t[0], t, q[:, k]) for k in range(q.shape[1])], axis=-1)
    return times, qs
