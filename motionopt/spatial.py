"""Batched spatial algebra on se(3) and its dual, the operators of the paper's eqs. (4)–(10).

Convention, said once for the whole package: a spatial vector is a length-6 array
in Pinocchio's order **(linear, angular)** — a twist ``(v, ω)``, a wrench ``(f, n)``.
The paper writes ``(ω, v)``; the operators below are its Ad, ad and duals
rewritten in Pinocchio's order. Batch axes lead: ``(N, ..., 6)``; a rigid
transform ``g = (R, p)`` is ``R: (N, 3, 3)``, ``p: (N, 3)``.

- ``motion_cross(v, m)`` = ad_v m = v × m (eq. 8)
- ``force_cross(v, f)`` = −ad_vᵀ f = v ×* f (eq. 10 with the paper's sign in the backward pass)
- ``act_inv(R, p, m)`` = Ad_{g⁻¹} m: a twist in the parent frame → the child frame (eq. 7)
- ``act_force(R, p, f)`` = Ad_{g⁻¹}ᵀ f: a wrench in the child frame → the parent frame (eq. 9)
- ``joint_transform`` = M_k exp(S_k q_k) for revolute and prismatic joints (eq. 4)
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "act_force",
    "act_inv",
    "act_inv_matrix",
    "cross3",
    "force_cross",
    "force_cross_matrix",
    "joint_transform",
    "motion_cross",
    "motion_cross_matrix",
    "skew",
    "wrench_cross_matrix",
]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Broadcast cross product over the last axis (3)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def skew(w: np.ndarray) -> np.ndarray:
    """``(..., 3)`` → ``(..., 3, 3)`` matrix [w] with [w] x = w × x."""
    out = np.zeros(w.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def motion_cross(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """ad_v m = v × m, twists ``(..., 6)`` (linear, angular), broadcast."""
    vl, w = v[..., :3], v[..., 3:]
    ml, mw = m[..., :3], m[..., 3:]
    return np.concatenate((cross3(w, ml) + cross3(vl, mw), cross3(w, mw)), axis=-1)


def force_cross(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """v ×* f = −ad_vᵀ f, twist v and wrench f ``(..., 6)`` (linear, angular), broadcast."""
    vl, w = v[..., :3], v[..., 3:]
    fl, fn = f[..., :3], f[..., 3:]
    return np.concatenate((cross3(w, fl), cross3(w, fn) + cross3(vl, fl)), axis=-1)


def _rows(x: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    shape = x.shape
    return x.reshape(shape[0], -1, 6), shape


def act_inv(R: np.ndarray, p: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Ad_{g⁻¹} m for g = (R, p): twists ``(N, ..., 6)`` in the parent frame → child frame."""
    x, shape = _rows(m)
    ml, mw = x[..., :3], x[..., 3:]
    lin = (ml - cross3(p[:, None, :], mw)) @ R  # row form of Rᵀ(ml − p × mw)
    ang = mw @ R
    return np.concatenate((lin, ang), axis=-1).reshape(shape)


def act_force(R: np.ndarray, p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Ad_{g⁻¹}ᵀ f for g = (R, p): wrenches ``(N, ..., 6)`` in the child frame → parent frame."""
    x, shape = _rows(f)
    Rt = np.swapaxes(R, -1, -2)
    lin = x[..., :3] @ Rt
    ang = x[..., 3:] @ Rt + cross3(p[:, None, :], lin)
    return np.concatenate((lin, ang), axis=-1).reshape(shape)


def joint_transform(
    placement_R: np.ndarray, placement_p: np.ndarray, axis: np.ndarray, revolute: bool, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """g = M exp(S q) for one joint over ``N`` samples.

    Args:
        placement_R, placement_p: M, the joint frame in its parent at q = 0, ``(3, 3)``, ``(3,)``.
        axis: unit axis of S in the joint frame ``(3,)`` (angular for revolute, linear for prismatic).
        revolute: joint kind.
        q: ``(N,)`` joint positions [rad or m].

    Returns:
        ``R (N, 3, 3)``, ``p (N, 3)`` of g (Rodrigues' formula, eq. 4, for revolute joints).
    """
    n = q.shape[0]
    if revolute:
        K = skew(axis)
        s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
        Rj = np.eye(3) + s * K + (1.0 - c) * (K @ K)
        return placement_R @ Rj, np.broadcast_to(placement_p, (n, 3)).copy()
    R = np.broadcast_to(placement_R, (n, 3, 3)).copy()
    return R, placement_p + q[:, None] * (placement_R @ axis)


# ---- the same operators as 6×6 matrices, applied to row stacks as ``x @ M.T`` ---------------
def motion_cross_matrix(v: np.ndarray) -> np.ndarray:
    """ad_v ``(..., 6, 6)``: ad_v m = v × m (eq. 8, in (linear, angular) order)."""
    out = np.zeros(v.shape[:-1] + (6, 6))
    W = skew(v[..., 3:])
    out[..., :3, :3] = W
    out[..., 3:, 3:] = W
    out[..., :3, 3:] = skew(v[..., :3])
    return out


def force_cross_matrix(v: np.ndarray) -> np.ndarray:
    """−ad_vᵀ ``(..., 6, 6)``: v ×* f (eq. 10)."""
    return -np.swapaxes(motion_cross_matrix(v), -1, -2)


def wrench_cross_matrix(f: np.ndarray) -> np.ndarray:
    """``(..., 6, 6)`` matrix C_f with v ×* f = C_f v: the dual cross product as linear in the twist."""
    out = np.zeros(f.shape[:-1] + (6, 6))
    Fl = skew(f[..., :3])
    out[..., :3, 3:] = -Fl
    out[..., 3:, :3] = -Fl
    out[..., 3:, 3:] = -skew(f[..., 3:])
    return out


def act_inv_matrix(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Ad_{g⁻¹} ``(N, 6, 6)`` for g = (R, p) (eq. 7); its transpose acts on wrenches (eq. 9)."""
    out = np.zeros(R.shape[:-2] + (6, 6))
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., 3:, 3:] = Rt
    out[..., :3, 3:] = -Rt @ skew(p)
    return out
