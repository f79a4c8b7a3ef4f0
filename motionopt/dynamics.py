"""Batched recursive Newton–Euler inverse dynamics and its first- and second-order
derivatives, the recursions of section 2 of the paper, on Pinocchio's model data.

Shapes (time samples first, ``N`` samples, ``n = nv`` joints):

- ``q, v, a``: ``(N, n)`` joint positions [rad or m], velocities, accelerations; a
  single ``(n,)`` sample is accepted and the batch axis is then dropped from outputs.
- ``tau``: ``(N, n)`` joint torques [N·m] or forces [N].
- first derivatives ``dtau_dx``: ``(N, n, n)``, ``[k, i, j] = ∂τ_i/∂x_j`` at sample k.
- second derivatives ``d2tau_dxdy``: ``(N, n, n, n)``, ``[k, i, j, l] = ∂²τ_i/∂x_j∂y_l``.

Spatial vectors are (linear, angular) as in Pinocchio, see :mod:`motionopt.spatial`.
Velocities V_k, accelerations V̇_k and forces F_k of body k are expressed in joint
frame k. The base accelerates by −``model.gravity`` (a full spatial motion, so an
arbitrary base acceleration is set through it, as in Pinocchio).

Derivatives are taken in forward mode with respect to the directions
``p = (q_1..q_n, v_1..v_n, a_1..a_n)``; since ∂²q/∂p² = 0 for these directions the
paper's ∂²q terms vanish, and ∂q_k/∂p_i is the indicator of direction ``q_k``,
which turns each ``∂q_k/∂p_i X`` term into an addition at one index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .exceptions import MotionoptError
from .robot import Robot
from .spatial import (
    act_inv_matrix,
    force_cross,
    force_cross_matrix,
    joint_transform,
    motion_cross,
    motion_cross_matrix,
    wrench_cross_matrix,
)

__all__ = [
    "rnea",
    "rnea_derivatives",
    "rnea_second_order_contraction",
    "rnea_second_order_derivatives",
]


def _batch(robot: Robot, *arrays: np.ndarray, names=("q", "v", "a")) -> tuple[list[np.ndarray], bool]:
    n = robot.nv
    out, single = [], None
    for name, x in zip(names, arrays):
        x = np.asarray(x, dtype=float)
        one = x.ndim == 1
        if one:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != n:
            raise MotionoptError(
                f"{name} must have shape (N, {n}) or ({n},) for robot {robot.name!r}, got {np.shape(x)}"
            )
        if not np.all(np.isfinite(x)):
            raise MotionoptError(f"{name} contains NaN or infinite values")
        if single is None:
            single = one
        out.append(x)
    if len({x.shape[0] for x in out}) > 1:
        raise MotionoptError(
            "q, v and a must have the same number of samples, got " + ", ".join(str(x.shape) for x in out)
        )
    return out, bool(single)


@dataclass
class _Forward:
    """Per-joint results of the forward recursion over N samples."""

    R: list[np.ndarray]  # (N, 3, 3) rotation of f_{λ,k} = M_k exp(S_k q_k)
    p: list[np.ndarray]  # (N, 3)
    X: list[np.ndarray]  # (N, 6, 6) Ad_{f⁻¹}, parent frame → frame k
    XT: list[np.ndarray]  # (N, 6, 6) its transpose, contiguous (right factor for twists)
    V: list[np.ndarray]  # (N, 6) body twist
    A: list[np.ndarray]  # (N, 6) body spatial acceleration
    XV: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V_λ
    XA: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V̇_λ
    IV: list[np.ndarray]  # (N, 6) J V
    Bv: list[np.ndarray]  # (N, 6, 6) ∂(−ad*_V J V)/∂V, row form (filled by _first)
    F: list[np.ndarray]  # (N, 6) body wrench after the backward pass
    b: list[np.ndarray]  # (N, 6) J V̇ − ad*_V J V, the body's own wrench


@dataclass(frozen=True)
class _JointConstants:
    """Constant 6×6 operators of joint k, as right factors for row stacks."""

    S: np.ndarray  # (6,) motion subspace
    xS: np.ndarray  # (6, 6): m @ xS = m × S = ad_{−S} m
    Sx: np.ndarray  # (6, 6): f @ Sx = S ×* f = ad*_{−S} f
    IT: np.ndarray  # (6, 6): x @ IT = J x


def _constants(robot: Robot) -> list[_JointConstants]:
    cached = getattr(robot, "_dynamics_constants", None)
    if cached is None:
        cached = [
            _JointConstants(
                S=robot.motion_subspace[k],
                xS=-motion_cross_matrix(robot.motion_subspace[k]).T,
                Sx=force_cross_matrix(robot.motion_subspace[k]).T,
                IT=robot.inertia_matrix[k].T.copy(),
            )
            for k in range(robot.nv)
        ]
        robot._dynamics_constants = cached
    return cached


def _apply(x: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Row stacks ``x (N, ..., 6)`` times per-sample ``M (N, 6, 6)``: x_row @ M."""
    return (x.reshape(x.shape[0], -1, 6) @ M).reshape(x.shape)


def _forward(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[_Forward, np.ndarray]:
    N, n = q.shape
    C = _constants(robot)
    a0 = np.broadcast_to(-robot.gravity.vector, (N, 6))
    fw = _Forward([], [], [], [], [], [], [], [], [], [], [], [])
    b = []
    for k in range(n):
        c = C[k]
        R, p = joint_transform(
            robot.placement_rotation[k], robot.placement_translation[k], robot.axis[k], robot.revolute[k], q[:, k]
        )
        X = act_inv_matrix(R, p)
        XT = np.ascontiguousarray(np.swapaxes(X, 1, 2))
        lam = robot.parents[k]
        XV = np.zeros((N, 6)) if lam < 0 else _apply(fw.V[lam], XT)
        XA = _apply(np.ascontiguousarray(a0), XT) if lam < 0 else _apply(fw.A[lam], XT)
        V = XV + c.S * v[:, k, None]  # V_k = Ad_{f⁻¹} V_{k−1} + S_k q̇_k
        A = XA + c.S * a[:, k, None] + (V @ c.xS) * v[:, k, None]  # V̇_k = S q̈ + Ad V̇_{k−1} + ad_V S q̇
        IV = V @ c.IT
        b.append(A @ c.IT + force_cross(V, IV))  # J V̇ − ad*_V J V
        for lst, x in zip((fw.R, fw.p, fw.X, fw.XT, fw.V, fw.A, fw.XV, fw.XA, fw.IV), (R, p, X, XT, V, A, XV, XA, IV)):
            lst.append(x)
    # Backward recursion: F_k = Σ_children Ad*_{f⁻¹} F_c + J V̇ − ad*_V J V, τ_k = S_kᵀ F_k.
    F = [None] * n
    tau = np.empty((N, n))
    for k in range(n - 1, -1, -1):
        Fk = b[k]
        for ch in robot.children[k]:
            Fk = Fk + _apply(F[ch], fw.X[ch])
        F[k] = Fk
        tau[:, k] = Fk @ C[k].S
    fw.F, fw.b = F, b
    tau += robot.armature * a
    return fw, tau


def rnea(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Inverse dynamics τ = M(q) a + C(q, v) v + G(q), batched (paper, section 2).

    Args:
        q, v, a: ``(N, nv)`` or ``(nv,)`` [rad, rad/s, rad/s² or m, m/s, m/s²].

    Returns:
        tau: ``(N, nv)`` (or ``(nv,)``) [N·m or N].
    """
    (q, v, a), single = _batch(robot, q, v, a)
    tau = _forward(robot, q, v, a)[1]
    return tau[0] if single else tau


@dataclass
class _First:
    """First-order results. Directions are blocks (type, joint): type 0, 1, 2 = q, v, a.

    Forward quantities of joint k depend only on the joints 0…k (a parent has a lower
    index than its children), so they are stored for that prefix: ``K = k + 1``.
    """

    dV: list[np.ndarray]  # (N, 2, K, 6) ∂V_k/∂(q, v); ∂V/∂a = 0
    dA: list[np.ndarray]  # (N, 3, K, 6) ∂V̇_k/∂(q, v, a)
    XdV: list[np.ndarray]  # (N, 2, K, 6) Ad_{f⁻¹} ∂V_λ
    XdA: list[np.ndarray]  # (N, 3, K, 6) Ad_{f⁻¹} ∂V̇_λ
    db: list[np.ndarray]  # (N, 3, K, 6) ∂b_k, b_k = J V̇ − ad*_V J V
    dF: list[np.ndarray]  # (N, 3, n, 6) ∂F_k (all joints: the subtree's directions too)
    dtau: np.ndarray  # (N, n, 3n), columns (q block, v block, a block)


def _from_parent(x: np.ndarray | None, XT: np.ndarray, shape: tuple[int, ...], axes: tuple[int, ...]) -> np.ndarray:
    """Ad_{f⁻¹} applied to a parent's prefix array, embedded in the child's larger prefix.

    ``axes`` are the joint axes of ``shape`` whose prefix grows from parent to child.
    """
    out = np.zeros(shape)
    if x is not None:
        idx = [slice(None)] * len(shape)
        for ax in axes:
            idx[ax] = slice(0, x.shape[ax])
        out[tuple(idx)] = _apply(x, XT)
    return out


def _first(robot: Robot, fw: _Forward, v: np.ndarray) -> _First:
    """The paper's differentiated recursion, directions p = (q, v, a)."""
    N, n = v.shape
    C = _constants(robot)
    out = _First([], [], [], [], [], [None] * n, np.zeros((N, n, 3 * n)))
    for k in range(n):
        c, K, lam = C[k], k + 1, robot.parents[k]
        XT = fw.XT[k]
        XdV = _from_parent(out.dV[lam] if lam >= 0 else None, XT, (N, 2, K, 6), (2,))
        XdA = _from_parent(out.dA[lam] if lam >= 0 else None, XT, (N, 3, K, 6), (2,))
        VxS = fw.V[k] @ c.xS
        # ∂(−ad*_V J V) = −ad*_{δV} J V − ad*_V J δV = δV @ Bv
        Bv = np.swapaxes(wrench_cross_matrix(fw.IV[k]) + force_cross_matrix(fw.V[k]) @ robot.inertia_matrix[k], 1, 2)
        fw.Bv.append(np.ascontiguousarray(Bv))
        # ∂V_k = ∂q_k ad_{−S} Ad V_{k−1} + Ad ∂V_{k−1} + S ∂q̇_k   (ad_{−S} Ad V_{k−1} = V_k × S)
        dV = XdV.copy()
        dV[:, 0, k] += VxS
        dV[:, 1, k] += c.S
        # ∂V̇_k = S ∂q̈ + ∂q_k ad_{−S} Ad V̇_{k−1} + Ad ∂V̇_{k−1} + ad_{∂V} S q̇ + ad_V S ∂q̇
        dA = XdA.copy()
        dA[:, :2] += _apply(dV, v[:, k, None, None] * c.xS)
        dA[:, 0, k] += fw.XA[k] @ c.xS
        dA[:, 1, k] += VxS
        dA[:, 2, k] += c.S
        # ∂(J V̇ − ad*_V J V) = J ∂V̇ − ad*_{∂V} J V − ad*_V J ∂V
        db = dA @ c.IT
        db[:, :2] += _apply(dV, fw.Bv[k])
        for lst, x in zip((out.dV, out.dA, out.XdV, out.XdA, out.db), (dV, dA, XdV, XdA, db)):
            lst.append(x)
    # ∂F_k = Σ_c Ad*_{f_c⁻¹} (∂F_c + ∂q_c ad*_{−S_c} F_c) + ∂(J V̇ − ad*_V J V),  ∂τ_k = S_kᵀ ∂F_k
    acc: list[np.ndarray | None] = [None] * n
    for k in range(n - 1, -1, -1):
        dF = np.zeros((N, 3, n, 6)) if acc[k] is None else acc[k]
        dF[:, :, : k + 1] += out.db[k]
        out.dF[k] = dF
        out.dtau[:, k] = (dF @ C[k].S).reshape(N, 3 * n)
        lam = robot.parents[k]
        if lam >= 0:
            Y = dF.copy()
            Y[:, 0, k] += fw.F[k] @ C[k].Sx
            Y = _apply(Y, fw.X[k])
            if acc[lam] is None:
                acc[lam] = Y
            else:
                acc[lam] += Y
    idx = np.arange(n)
    out.dtau[:, idx, 2 * n + idx] += robot.armature
    return out


def rnea_derivatives(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order derivatives of :func:`rnea` (paper, section 2, differentiated recursion).

    Returns:
        ``(dtau_dq, dtau_dv, dtau_da)``, each ``(N, nv, nv)``, ``[k, i, j] = ∂τ_i/∂x_j``;
        ``dtau_da`` is the joint-space inertia matrix M(q).
    """
    (q, v, a), single = _batch(robot, q, v, a)
    fw, _ = _forward(robot, q, v, a)
    d = _first(robot, fw, v).dtau
    n = robot.nv
    out = (d[:, :, :n], d[:, :, n : 2 * n], d[:, :, 2 * n :])
    return tuple(x[0] for x in out) if single else out


def _pair_forward(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray, k: int, d2V: list, d2A: list):
    """∂²V_k ``(N, 2, K, 2, K, 6)`` over (q, v)² and ∂²V̇_k ``(N, 3, K, 2, K, 6)`` over (q, v, a) × (q, v).

    The paper's second-order forward recursion with ∂²q = ∂²q̇ = ∂²q̈ = 0 (the directions
    are the joint variables themselves); ∂q_k/∂p_i is the indicator of direction q_k.
    """
    N = v.shape[0]
    c, K, lam = _constants(robot)[k], k + 1, robot.parents[k]
    XT = fw.XT[k]
    XdV, XdA, dV = fd.XdV[k], fd.XdA[k], fd.dV[k]
    # ∂²V_k = ∂q_i∂q_j (ad_{−S})² Ad V_{k−1} + ∂q_i ad_{−S} Ad ∂_j V_{k−1} + ∂q_j ad_{−S} Ad ∂_i V_{k−1}
    #         + Ad ∂²V_{k−1}
    W = _from_parent(d2V[lam] if lam >= 0 else None, XT, (N, 2, K, 2, K, 6), (2, 4))
    t = XdV @ c.xS
    W[:, 0, k] += t
    W[:, :, :, 0, k] += t
    W[:, 0, k, 0, k] += fw.XV[k] @ c.xS @ c.xS
    # ∂²V̇_k: the same three terms on V̇, plus ad_{∂²V} S q̇ + ad_{∂_i V} S ∂_j q̇ + ad_{∂_j V} S ∂_i q̇
    Z = _from_parent(d2A[lam] if lam >= 0 else None, XT, (N, 3, K, 2, K, 6), (2, 4))
    Z[:, 0, k] += XdA[:, :2] @ c.xS
    Z[:, :, :, 0, k] += XdA @ c.xS
    Z[:, 0, k, 0, k] += fw.XA[k] @ c.xS @ c.xS
    Z[:, :2] += _apply(W, v[:, k, None, None] * c.xS)
    t = dV @ c.xS
    Z[:, :2, :, 1, k] += t
    Z[:, 1, k] += t
    return W, Z


def _second(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray) -> np.ndarray:
    """The paper's second-order recursion over direction pairs (i ∈ (q, v, a), j ∈ (q, v)),
    returning ∂²τ ``(N, n, 3n, 2n)``.

    ∂²/∂a² and ∂²/∂a∂v vanish (τ is linear in a with coefficient M(q)), so the right
    directions are (q, v) only; ∂²V_k involves (q, v) × (q, v) only.
    """
    N, n = v.shape
    C = _constants(robot)
    d2V, d2A, d2b = [], [], []
    for k in range(n):
        c, K = C[k], k + 1
        W, Z = _pair_forward(robot, fw, fd, v, k, d2V, d2A)
        d2V.append(W)
        d2A.append(Z)
        # ∂²(J V̇ − ad*_V J V) = J ∂²V̇ − ad*_{∂²V} J V − ad*_V J ∂²V − ad*_{∂_i V} J ∂_j V − ad*_{∂_j V} J ∂_i V
        dV = fd.dV[k].reshape(N, 2 * K, 6)
        IdV = dV @ c.IT
        cross = (force_cross_matrix(dV) @ IdV[:, None].swapaxes(-1, -2)).swapaxes(-1, -2)  # [i, j] = ∂_iV ×* J∂_jV
        cross = cross.reshape(N, 2, K, 2, K, 6)
        t = Z @ c.IT
        t[:, :2] += _apply(W, fw.Bv[k])
        t[:, :2] += cross
        t[:, :2] += cross.transpose(0, 3, 4, 1, 2, 5)
        d2b.append(t)
    out = np.zeros((N, n, 3, n, 2, n))
    acc: list[np.ndarray | None] = [None] * n
    for k in range(n - 1, -1, -1):
        c, K = C[k], k + 1
        d2F = np.zeros((N, 3, n, 2, n, 6)) if acc[k] is None else acc[k]
        d2F[:, :, :K, :, :K] += d2b[k]
        out[:, k] = d2F @ c.S
        lam = robot.parents[k]
        if lam >= 0:
            # Ad*_{f⁻¹}[∂²F + ∂q_i ad*_{−S} ∂_j F + ∂q_j ad*_{−S} ∂_i F + ∂q_i ∂q_j (ad*_{−S})² F]
            dF = fd.dF[k]
            Y = d2F
            Y[:, 0, k] += dF[:, :2] @ c.Sx
            Y[:, :, :, 0, k] += dF @ c.Sx
            Y[:, 0, k, 0, k] += fw.F[k] @ c.Sx @ c.Sx
            Y = _apply(Y, fw.X[k])
            if acc[lam] is None:
                acc[lam] = Y
            else:
                acc[lam] += Y
    return out.reshape(N, n, 3 * n, 2 * n)


def _second_contracted(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Σ_k λ_k ∂²τ_k ``(N, 3n, 2n)`` without the backward pass over direction pairs.

    Since F_k = b_k + Σ_c Ad*_{f_c⁻¹} F_c, Σ_k λ_k S_kᵀ F_k = Σ_k ψ_kᵀ b_k with
    ψ_k = Ad_{f_k⁻¹} ψ_λ + S_k λ_k — the velocity recursion with q̇ replaced by λ (λ is a
    constant here). So the Hessian of Σ λ_k τ_k is
    Σ_k ψ_k·∂²b_k + ∂_iψ_k·∂_j b_k + ∂_jψ_k·∂_i b_k + ∂²ψ_k·b_k, where ψ depends on q only
    and ∂²b_k needs only the forward pair recursions (∂²V, ∂²V̇) of :func:`_pair_forward`.
    """
    N, n = v.shape
    C = _constants(robot)
    out = np.zeros((N, 3, n, 2, n))
    d2V, d2A, psi, dpsi, d2psi = [], [], [], [], []
    for k in range(n):
        c, K, lam_k = C[k], k + 1, robot.parents[k]
        XT = fw.XT[k]
        W, Z = _pair_forward(robot, fw, fd, v, k, d2V, d2A)
        d2V.append(W)
        d2A.append(Z)
        # ψ_k and its q-derivatives: the velocity recursion with rates λ, directions q_0…q_k
        Xpsi = np.zeros((N, 6)) if lam_k < 0 else _apply(psi[lam_k], XT)
        Xdpsi = _from_parent(dpsi[lam_k] if lam_k >= 0 else None, XT, (N, K, 6), (1,))
        d2p = _from_parent(d2psi[lam_k] if lam_k >= 0 else None, XT, (N, K, K, 6), (1, 2))
        t = Xdpsi @ c.xS
        d2p[:, k] += t
        d2p[:, :, k] += t
        d2p[:, k, k] += Xpsi @ c.xS @ c.xS
        dp = Xdpsi
        dp[:, k] += Xpsi @ c.xS
        p_k = Xpsi + c.S * lam[:, k, None]
        psi.append(p_k)
        dpsi.append(dp)
        d2psi.append(d2p)
        # ψ·∂²b = (J ψ)·∂²V̇ + (Bv ψ)·∂²V − (J ∂_j V)·(∂_i V × ψ) − (J ∂_i V)·(∂_j V × ψ)
        Ipsi = p_k @ c.IT
        Bpsi = (fw.Bv[k] @ p_k[:, :, None])[:, :, 0]
        h = (Z.reshape(N, -1, 6) @ Ipsi[:, :, None]).reshape(N, 3, K, 2, K)
        h[:, :2] += (W.reshape(N, -1, 6) @ Bpsi[:, :, None]).reshape(N, 2, K, 2, K)
        dV = fd.dV[k].reshape(N, 2 * K, 6)
        u = motion_cross(dV, p_k[:, None])  # ∂_i V × ψ
        m = (u @ (dV @ c.IT).swapaxes(1, 2)).reshape(N, 2, K, 2, K)  # (∂_i V × ψ)·(J ∂_j V)
        h[:, :2] -= m
        h[:, :2] -= m.transpose(0, 3, 4, 1, 2)
        # + ∂_iψ·∂_j b + ∂_jψ·∂_i b (ψ depends on q only) + ∂²ψ·b
        db = fd.db[k]
        h[:, 0] += (dp @ db[:, :2].reshape(N, 2 * K, 6).swapaxes(1, 2)).reshape(N, K, 2, K)
        h[:, :, :, 0] += (db.reshape(N, 3 * K, 6) @ dp.swapaxes(1, 2)).reshape(N, 3, K, K)
        h[:, 0, :, 0] += (d2p.reshape(N, K * K, 6) @ fw.b[k][:, :, None]).reshape(N, K, K)
        out[:, :, :K, :, :K] += h
    return out.reshape(N, 3 * n, 2 * n)


CHUNK = 128  # samples per pass of the pair recursions: keeps their (chunk, 3, K, 2, K, 6) arrays in cache


def _rows(obj, rows: slice):
    """The same dataclass of per-joint lists (or arrays) restricted to samples ``rows``."""
    fields = {}
    for name, value in vars(obj).items():
        if isinstance(value, list):
            fields[name] = [None if x is None else x[rows] for x in value]
        else:
            fields[name] = value[rows]
    return type(obj)(**fields)


def _by_chunks(fn, robot: Robot, fw: _Forward, fd: _First, v: np.ndarray, *extra: np.ndarray) -> np.ndarray:
    """Run a pair recursion ``fn`` on chunks of at most :data:`CHUNK` samples and stack the results."""
    N = v.shape[0]
    if N <= CHUNK:
        return fn(robot, fw, fd, v, *extra)
    parts = []
    for start in range(0, N, CHUNK):
        rows = slice(start, start + CHUNK)
        parts.append(fn(robot, _rows(fw, rows), _rows(fd, rows), v[rows], *(x[rows] for x in extra)))
    return np.concatenate(parts)


def _split_second(h: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(…, 3n, 2n) → (∂²/∂q², ∂²/∂v², ∂²/∂q∂v, ∂²/∂a∂q), each (…, n, n)."""
    q, v, a = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    return h[..., q, q], h[..., v, v], h[..., q, v], h[..., a, q]


def rnea_second_order_derivatives(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Second-order derivatives of :func:`rnea` (paper, section 2, second-order recursion).

    Returns:
        ``(d2tau_dq2, d2tau_dv2, d2tau_dqdv, d2tau_dadq)``, each ``(N, nv, nv, nv)``,
        ``[k, i, j, l] = ∂²τ_i/∂x_j∂y_l``: for ``dqdv`` j runs over q and l over v; for
        ``dadq`` j runs over a and l over q, i.e. ∂M_ij/∂q_l.
    """
    (q, v, a), single = _batch(robot, q, v, a)
    fw, _ = _forward(robot, q, v, a)
    h = _by_chunks(_second, robot, fw, _first(robot, fw, v), v)
    out = _split_second(h, robot.nv)
    return tuple(x[0] for x in out) if single else out


@dataclass
class SecondOrderContraction:
    """Σ_i λ_i ∂²τ_i, blocks ``(N, nv, nv)``; ``[k, j, l] = Σ_i λ_i ∂²τ_i/∂x_j∂y_l``.

    ``qv[k, j, l]`` is with respect to q_j and v_l; ``aq[k, j, l]`` to a_j and q_l.
    The (a, a) and (a, v) blocks are zero.
    """

    qq: np.ndarray
    vv: np.ndarray
    qv: np.ndarray
    aq: np.ndarray


def rnea_second_order_contraction(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, lam: np.ndarray
) -> SecondOrderContraction:
    """Σ_i λ_i ∂²τ_i/∂(q, v, a)², without forming the ``(N, nv, ·, ·)`` tensor.

    Args:
        q, v, a: ``(N, nv)`` state.
        lam: ``(N, nv)`` weights λ (the optimizer passes W τ).
    """
    (q, v, a, lam), single = _batch(robot, q, v, a, lam, names=("q", "v", "a", "lam"))
    out = DynamicsEvaluation(robot, q, v, a).contraction(lam)
    if single:
        out = SecondOrderContraction(out.qq[0], out.vv[0], out.qv[0], out.aq[0])
    return out


class DynamicsEvaluation:
    """τ and its derivatives at one batch of states, computed on demand and sharing the
    forward pass (the optimizer evaluates value, gradient and Hessian at the same x).

    Attributes:
        tau: ``(N, nv)``.
        dtau: ``(N, nv, 3 nv)``, ``[k, i, j]`` = ∂τ_i/∂p_j over p = (q, v, a).
    """

    def __init__(self, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        (self.q, self.v, self.a), _ = _batch(robot, q, v, a)
        self.robot = robot
        self._fw, self.tau = _forward(robot, self.q, self.v, self.a)
        self._fd: _First | None = None

    @property
    def dtau(self) -> np.ndarray:
        if self._fd is None:
            self._fd = _first(self.robot, self._fw, self.v)
        return self._fd.dtau

    def contraction(self, lam: np.ndarray) -> SecondOrderContraction:
        """Σ_i λ_i ∂²τ_i for ``lam (N, nv)``; see :func:`rnea_second_order_contraction`."""
        self.dtau  # noqa: B018 (ensures the first-order pass)
        h = _by_chunks(_second_contracted, self.robot, self._fw, self._fd, self.v, lam)
        return SecondOrderContraction(*_split_second(h, self.robot.nv))
