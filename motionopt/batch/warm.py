"""Warm starts from solved neighbours.

Each problem of a set may start from the solution of its nearest *earlier* problem in the
inputs that vary (q0, qf, tf, weights, each input scaled by its spread over the set).
Choosing among earlier problems only makes the plan a tree fixed by the list itself: the
same seeds, and so bit-for-bit the same results, on one worker or many, locally or on a
cluster, and after a resumed run. A problem waits for its seed; if the seed failed, it
takes the seed's own seed, and so on (or starts cold).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["WARM_STARTS", "features", "plan_warm_starts", "warm_start_x"]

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
    :func:`features`), or ``None`` for a cold start (the first of each compatible group)."""
    F = features(problems)
    keys = [_compatible_key(p) for p in problems]
    seeds: list[int | None] = []
    for i in range(len(problems)):
        earlier = [j for j in range(i) if keys[j] == keys[i]]
        if not earlier:
            seeds.append(None)
            continue
        d = np.linalg.norm(F[earlier] - F[i], axis=1)
        seeds.append(earlier[int(np.argmin(d))])  # ties: the earliest
    return seeds


def warm_start_x(problem, P: np.ndarray, q0: np.ndarray, qf: np.ndarray) -> np.ndarray:
    """x of ``problem`` started from a neighbour's control points ``P (m, nv)`` (solved for
    end configurations ``q0, qf (nv,)`` [rad or m]).

    The neighbour's shape is kept and its end points moved onto this problem's: control
    point c (of m) is shifted by (1 − s)(q0' − q0) + s(qf' − qf) with s = c/(m − 1), so the
    boundary rows match and a neighbour with the same ends is taken as it is. The time
    scale needs no change: the knots are uniform in t/tf.
    """
    P = np.asarray(P, dtype=float)
    if P.shape != (problem.m, problem.nv):
        raise ValueError(f"warm start control points {P.shape} do not fit a ({problem.m}, {problem.nv}) problem")
    s = np.arange(problem.m)[:, None] / (problem.m - 1)
    shifted = P + (1.0 - s) * (problem.q0 - np.asarray(q0)) + s * (problem.qf - np.asarray(qf))
    return problem.x_from_control_points(shifted)
