"""Constant per-joint operators of a :class:`~motionopt.robot.RecursionModel`, derived once
per model, and the row-stack helpers the recursions share."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..robot import REVOLUTE, RecursionModel
from ..spatial import force_cross_matrix, motion_cross_matrix

__all__ = ["JointOperators", "apply_rows", "from_parent", "joint_operators"]


@dataclass(frozen=True, eq=False)
class JointOperators:
    """Constant per-joint operators of a :class:`RecursionModel`, as right factors for row
    stacks (``x @ op`` applies the operator to every row of ``x``).

    Derived by :func:`joint_operators`, once per model.

    Attributes:
        S: ``(n, 6)`` joint screws S_k in their own frames (linear, angular).
        xS: ``(n, 6, 6)``: ``m @ xS[k] = m × S_k = ad_{−S_k} m`` (eq. 8).
        Sx: ``(n, 6, 6)``: ``f @ Sx[k] = S_k ×* f = ad*_{−S_k} f`` (eq. 10).
        IT: ``(n, 6, 6)``: ``x @ IT[k] = I_k x``, the transposed spatial inertia.
        children: ``n`` tuples of child joint indices.
        revolute: ``(n,)`` bool joint kind, for :func:`~motionopt.spatial.joint_transform`.
    """

    S: np.ndarray
    xS: np.ndarray
    Sx: np.ndarray
    IT: np.ndarray
    children: tuple[tuple[int, ...], ...]
    revolute: np.ndarray


@lru_cache(maxsize=64)
def joint_operators(model: RecursionModel) -> JointOperators:
    """The :class:`JointOperators` of ``model``, computed on the first call and cached,
    keyed on the model object (``RecursionModel`` compares by identity; its arrays are
    read-only, so the cache cannot go stale)."""
    S = model.motion_subspace
    n = model.nv
    return JointOperators(
        S=S,
        xS=-np.swapaxes(motion_cross_matrix(S), 1, 2).copy(),
        Sx=np.swapaxes(force_cross_matrix(S), 1, 2).copy(),
        IT=np.swapaxes(model.spatial_inertia, 1, 2).copy(),
        children=tuple(tuple(int(c) for c in np.flatnonzero(model.parents == k)) for k in range(n)),
        revolute=model.joint_type == REVOLUTE,
    )


def apply_rows(x: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Row stacks ``x (N, ..., 6)`` times per-sample ``M (N, 6, 6)``: x_row @ M."""
    return (x.reshape(x.shape[0], -1, 6) @ M).reshape(x.shape)


def from_parent(x: np.ndarray | None, XT: np.ndarray, shape: tuple[int, ...], axes: tuple[int, ...]) -> np.ndarray:
    """Ad_{f⁻¹} applied to a parent's prefix array, embedded in the child's larger prefix.

    ``axes`` are the joint axes of ``shape`` whose prefix grows from parent to child.
    """
    out = np.zeros(shape)
    if x is not None:
        idx = [slice(None)] * len(shape)
        for ax in axes:
            idx[ax] = slice(0, x.shape[ax])
        out[tuple(idx)] = apply_rows(x, XT)
    return out
