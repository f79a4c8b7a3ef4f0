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


PLAN_BLOCK_FLOATS = 1 << 18  # differences held at once while planning (2 MB: 4000 problems 0.22 s, 10 000 1.3 s)


def plan_warm_starts(problems: Sequence) -> list[int | None]:
    """For each problem, the index of its seed (the nearest earlier compatible problem in
    :func:`features`, the earliest of equally near ones), or ``None`` for a cold start (the
    first of each compatible group).

    A ``None`` entry (a problem that could not be built) neither seeds nor is seeded; the
    others are planned among themselves, their indices those of ``problems``. The distances
    of a block of problems to all earlier ones are computed at once (O(n²) arithmetic in
    numpy, in blocks of :data:`PLAN_BLOCK_FLOATS`).
    """
    ok = [i for i, p in enumerate(problems) if p is not None]
    built = [problems[i] for i in ok]
    F = features(built)
    groups: dict[tuple, list[int]] = {}
    for k, p in enumerate(built):
        groups.setdefault(_compatible_key(p), []).append(k)
    seeds: list[int | None] = [None] * len(problems)
    for members in groups.values():
        G = F[members]  # (n, d) this group's features, in list order
        n = len(members)
        block = max(1, min(n, PLAN_BLOCK_FLOATS // max(1, n * G.shape[1])))
        for b in range(1, n, block):  # the group's first problem starts cold
            rows = np.arange(b, min(n, b + block))
            dist = np.linalg.norm(G[None, : rows[-1]] - G[rows, None], axis=-1)  # (rows, earlier)
            dist[np.arange(rows[-1])[None, :] >= rows[:, None]] = np.inf  # only earlier problems
            for r, j in zip(rows, np.argmin(dist, axis=1)):  # argmin: the earliest of equal ones
                seeds[ok[members[r]]] = ok[members[int(j)]]
    return seeds
