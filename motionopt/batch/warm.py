"""Warm starts from solved neighbours.

Each problem of a set may start from the solution of its nearest *earlier* problem in the
inputs that vary (q0, qf, tf, weights, each input scaled by its spread over the set).
Choosing among earlier problems only makes the plan a tree fixed by the list itself: the
same seeds, and so bit-for-bit the same results, on one worker or many, locally or on a
cluster, and after a resumed run. A problem waits for its seed; if the seed failed, it
takes the seed's own seed, and so on (or starts cold). The seed's control points become
the start by :func:`motionopt.resample.warm_start_x`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["WARM_STARTS", "features", "plan_warm_starts"]

WARM_STARTS = ("nearest", "none")


def features(problems: Sequence) -> np.ndarray:
    """``(n, k)`` the varied inputs of each problem (q0, qf [rad or m], tf [s], weights),
    each column scaled to unit standard deviation; constant columns are dropped."""
    rows = np.array([np.concatenate([p.q0, p.qf, [p.tf], p.weights]) for p in problems], dtype=float)
    if rows.size == 0:
        return rows.reshape(len(problems), 0)
    spread = rows.std(axis=0)
    keep = spread > 1e-12 * np.maximum(1.0, np.abs(rows).max(axis=0))
    return rows[:, keep] / spread[keep]


def _compatible_key(p) -> tuple:
    """Problems whose control points can seed one another: same robot joints and spline layout."""
    return (tuple(p.robot.joint_names), p.m, p.degree, p.boundary)


def plan_warm_starts(problems: Sequence) -> list[int | None]:
    """For each problem, the index of its seed (the nearest earlier compatible problem in
    :func:`features`), or ``None`` for a cold start (the first of each compatible group).

    A ``None`` entry (a problem that could not be built) neither seeds nor is seeded; the
    others are planned among themselves, their indices those of ``problems``.
    """
    ok = [i for i, p in enumerate(problems) if p is not None]
    built = [problems[i] for i in ok]
    F = features(built)
    keys = [_compatible_key(p) for p in built]
    seeds: list[int | None] = [None] * len(problems)
    for k in range(len(built)):
        earlier = [j for j in range(k) if keys[j] == keys[k]]
        if earlier:
            d = np.linalg.norm(F[earlier] - F[k], axis=1)
            seeds[ok[k]] = ok[earlier[int(np.argmin(d))]]  # ties: the earliest
    return seeds
