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
    fw = _Forward([], [], [], [], [], [], [], [], [], [], [])
    b = []
    for k in range(n):
        c = C[k]
        R, p = joint_transform(
            robot.placement_rotation[k], robot.placement_translation[k], robot.axis[k], robot.revolute[k], q[:, k]
        )
        X = act_inv_matrix(R, p)
        XT = np.swapaxes(X, 1, 2)
        lam = robot.parents[k]
        XV = np.zeros((N, 6)) if lam < 0 else _apply(fw.V[lam], XT)
        XA = _apply(np.ascontiguousarray(a0), XT) if lam < 0 else _apply(fw.A[lam], XT)
        V = XV + c.S * v[:, k, None]  # V_k = Ad_{f⁻¹} V_{k−1} + S_k q̇_k
        A = XA + c.S * a[:, k, None] + (V @ c.xS) * v[:, k, None]  # V̇_k = S q̈ + Ad V̇_{k−1} + ad_V S q̇
        IV = V @ c.IT
        b.append(A @ c.IT + force_cross(V, IV))  # J V̇ − ad*_V J V
        for lst, x in zip((fw.R, fw.p, fw.X, fw.V, fw.A, fw.XV, fw.XA, fw.IV), (R, p, X, V, A, XV, XA, IV)):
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
    dV: list[np.ndarray]  # (N, 2n, 6) ∂V_k/∂p over p = (q, v); ∂V/∂a = 0
    dA: list[np.ndarray]  # (N, 3n, 6) ∂V̇_k/∂p
    XdV: list[np.ndarray]  # (N, 2n, 6) Ad_{f⁻¹} ∂V_λ/∂p
    XdA: list[np.ndarray]  # (N, 3n, 6) Ad_{f⁻¹} ∂V̇_λ/∂p
    dF: list[np.ndarray]  # (N, 3n, 6) ∂F_k/∂p
    db: list[np.ndarray]  # (N, 3n, 6) ∂b_k/∂p
    dtau: np.ndarray  # (N, n, 3n)


def _first(robot: Robot, fw: _Forward, v: np.ndarray) -> _First:
    """The paper's differentiated recursion, directions p = (q, v, a), D = 3n."""
    N, n = v.shape
    D, Dv = 3 * n, 2 * n
    C = _constants(robot)
    out = _First([], [], [], [], [None] * n, [], np.zeros((N, n, D)))
    for k in range(n):
        c = C[k]
        lam = robot.parents[k]
        XT = np.swapaxes(fw.X[k], 1, 2)
        if lam < 0:
            XdV, XdA = np.zeros((N, Dv, 6)), np.zeros((N, D, 6))
        else:
            XdV, XdA = out.dV[lam] @ XT, out.dA[lam] @ XT
        VxS = fw.V[k] @ c.xS
        # ∂(−ad*_V J V) = −ad*_{δV} J V − ad*_V J δV = δV @ Bv
        Bv = np.swapaxes(wrench_cross_matrix(fw.IV[k]) + force_cross_matrix(fw.V[k]) @ robot.inertia_matrix[k], 1, 2)
        fw.Bv.append(Bv)
        # ∂V_k = ∂q_k ad_{−S} Ad V_{k−1} + Ad ∂V_{k−1} + S ∂q̇_k   (ad_{−S} Ad V_{k−1} = V_k × S)
        dV = XdV.copy()
        dV[:, k] += VxS
        dV[:, n + k] += c.S
        # ∂V̇_k = S ∂q̈ + ∂q_k ad_{−S} Ad V̇_{k−1} + Ad ∂V̇_{k−1} + ad_{∂V} S q̇ + ad_V S ∂q̇
        dA = XdA.copy()
        dA[:, :Dv] += (dV @ c.xS) * v[:, k, None, None]
        dA[:, k] += fw.XA[k] @ c.xS
        dA[:, n + k] += VxS
        dA[:, 2 * n + k] += c.S
        # ∂(J V̇ − ad*_V J V) = J ∂V̇ − ad*_{∂V} J V − ad*_V J ∂V
        b = dA @ c.IT
        b[:, :Dv] += dV @ Bv
        for lst, x in zip((out.dV, out.dA, out.XdV, out.XdA, out.db), (dV, dA, XdV, XdA, b)):
            lst.append(x)
    # ∂F_k = Σ_c Ad*_{f_c⁻¹} (∂F_c + ∂q_c ad*_{−S_c} F_c) + ∂(J V̇ − ad*_V J V),  ∂τ_k = S_kᵀ ∂F_k
    acc = [None] * n
    db = out.db
    for k in range(n - 1, -1, -1):
        dF = db[k] if acc[k] is None else db[k] + acc[k]
        out.dF[k] = dF
        out.dtau[:, k] = dF @ C[k].S
        lam = robot.parents[k]
        if lam >= 0:
            Y = dF.copy()
            Y[:, k] += fw.F[k] @ C[k].Sx
            Y = Y @ fw.X[k]
            acc[lam] = Y if acc[lam] is None else acc[lam] + Y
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


def _second(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray) -> np.ndarray:
    """The paper's second-order recursion over direction pairs (i ∈ (q, v, a), j ∈ (q, v)),
    returning ∂²τ ``(N, n, 3n, 2n)``.

    ∂²/∂a² and ∂²/∂a∂v vanish (τ is linear in a with coefficient M(q)), so the right
    directions are (q, v) only; ∂²V_k involves (q, v) × (q, v) only.
    """
    N, n = v.shape
    L, Rr = 3 * n, 2 * n
    C = _constants(robot)
    d2V, d2A, d2b = [], [], []
    for k in range(n):
        c = C[k]
        lam = robot.parents[k]
        XT = np.swapaxes(fw.X[k], 1, 2)
        XdV, XdA, dV = fd.XdV[k], fd.XdA[k], fd.dV[k]
        qd = v[:, k, None, None, None]
        # ∂²V_k = ∂q_i∂q_j (ad_{−S})² Ad V_{k−1} + ∂q_i ad_{−S} Ad ∂_j V_{k−1} + ∂q_j ad_{−S} Ad ∂_i V_{k−1}
        #         + Ad ∂²V_{k−1}                                             (∂²q = ∂²q̇ = 0)
        W = np.zeros((N, Rr, Rr, 6)) if lam < 0 else _apply(d2V[lam], XT)
        t = XdV @ c.xS
        W[:, k, :] += t
        W[:, :, k] += t
        W[:, k, k] += fw.XV[k] @ c.xS @ c.xS
        # ∂²V̇_k: the same three terms on V̇, plus ad_{∂²V} S q̇ + ad_{∂_i V} S ∂_j q̇ + ad_{∂_j V} S ∂_i q̇
        Z = np.zeros((N, L, Rr, 6)) if lam < 0 else _apply(d2A[lam], XT)
        Z[:, k, :] += XdA[:, :Rr] @ c.xS
        Z[:, :, k] += XdA @ c.xS
        Z[:, k, k] += fw.XA[k] @ c.xS @ c.xS
        Z[:, :Rr] += (W @ c.xS) * qd
        t = dV @ c.xS
        Z[:, :Rr, n + k] += t
        Z[:, n + k, :] += t
        d2V.append(W)
        d2A.append(Z)
        # ∂²(J V̇ − ad*_V J V) = J ∂²V̇ − ad*_{∂²V} J V − ad*_V J ∂²V − ad*_{∂_i V} J ∂_j V − ad*_{∂_j V} J ∂_i V
        IdV = dV @ c.IT  # (N, 2n, 6)
        cross = force_cross_matrix(dV) @ IdV[:, None].swapaxes(-1, -2)  # (N, i, 6, j): ∂_i V ×* J ∂_j V
        cross = cross.swapaxes(-1, -2)
        t = Z @ c.IT
        t[:, :Rr] += _apply(W, fw.Bv[k]) + cross + cross.swapaxes(1, 2)
        d2b.append(t)
    out = np.zeros((N, n, L, Rr))
    acc = [None] * n
    for k in range(n - 1, -1, -1):
        c = C[k]
        d2F = d2b[k] if acc[k] is None else d2b[k] + acc[k]
        out[:, k] = d2F @ c.S
        lam = robot.parents[k]
        if lam >= 0:
            # Ad*_{f⁻¹}[∂²F + ∂q_i ad*_{−S} ∂_j F + ∂q_j ad*_{−S} ∂_i F + ∂q_i ∂q_j (ad*_{−S})² F]
            dF = fd.dF[k]
            Y = d2F
            Y[:, k, :] += dF[:, :Rr] @ c.Sx
            Y[:, :, k] += dF @ c.Sx
            Y[:, k, k] += fw.F[k] @ c.Sx @ c.Sx
            Y = _apply(Y, fw.X[k])
            acc[lam] = Y if acc[lam] is None else acc[lam] + Y
    return out


def _second_contracted(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Σ_k λ_k ∂²τ_k ``(N, 3n, 2n)`` without the backward pass over direction pairs.

    Since F_k = b_k + Σ_c Ad*_{f_c⁻¹} F_c, Σ_k λ_k S_kᵀ F_k = Σ_k ψ_kᵀ b_k with
    ψ_k = Ad_{f_k⁻¹} ψ_λ + S_k λ_k — the velocity recursion with q̇ replaced by λ (λ is a
    constant here). So the Hessian of Σ λ_k τ_k is
    Σ_k ψ_k·∂²b_k + ∂_iψ_k·∂_j b_k + ∂_jψ_k·∂_i b_k + ∂²ψ_k·b_k, where ψ depends on q only
    and ∂²b_k needs only the forward pair recursions (∂²V, ∂²V̇) of :func:`_second`.
    """
    N, n = v.shape
    L, Rr = 3 * n, 2 * n
    C = _constants(robot)
    out = np.zeros((N, L, Rr))
    d2V, d2A, psi, dpsi, d2psi = [], [], [], [], []
    for k in range(n):
        c = C[k]
        lam_k = robot.parents[k]
        X = fw.X[k]
        XT = np.swapaxes(X, 1, 2)
        XdV, XdA, dV = fd.XdV[k], fd.XdA[k], fd.dV[k]
        qd = v[:, k, None, None, None]
        # forward pair recursions, as in _second
        W = np.zeros((N, Rr, Rr, 6)) if lam_k < 0 else _apply(d2V[lam_k], XT)
        t = XdV @ c.xS
        W[:, k, :] += t
        W[:, :, k] += t
        W[:, k, k] += fw.XV[k] @ c.xS @ c.xS
        Z = np.zeros((N, L, Rr, 6)) if lam_k < 0 else _apply(d2A[lam_k], XT)
        Z[:, k, :] += XdA[:, :Rr] @ c.xS
        Z[:, :, k] += XdA @ c.xS
        Z[:, k, k] += fw.XA[k] @ c.xS @ c.xS
        Z[:, :Rr] += (W @ c.xS) * qd
        t = dV @ c.xS
        Z[:, :Rr, n + k] += t
        Z[:, n + k, :] += t
        d2V.append(W)
        d2A.append(Z)
        # ψ_k and its q-derivatives (n directions), the velocity recursion with rates λ
        if lam_k < 0:
            Xpsi, Xdpsi, Xd2psi = np.zeros((N, 6)), np.zeros((N, n, 6)), np.zeros((N, n, n, 6))
        else:
            Xpsi, Xdpsi, Xd2psi = _apply(psi[lam_k], XT), _apply(dpsi[lam_k], XT), _apply(d2psi[lam_k], XT)
        p_k = Xpsi + c.S * lam[:, k, None]
        dp = Xdpsi.copy()
        dp[:, k] += Xpsi @ c.xS
        d2p = Xd2psi
        t = Xdpsi @ c.xS
        d2p[:, k, :] += t
        d2p[:, :, k] += t
        d2p[:, k, k] += Xpsi @ c.xS @ c.xS
        psi.append(p_k)
        dpsi.append(dp)
        d2psi.append(d2p)
        # ψ·∂²b = (J ψ)·∂²V̇ + (Bv ψ)·∂²V − (J ∂_j V)·(∂_i V × ψ) − (J ∂_i V)·(∂_j V × ψ)
        Ipsi = p_k @ c.IT
        Bpsi = (fw.Bv[k] @ p_k[:, :, None])[:, :, 0]
        h = (Z.reshape(N, L * Rr, 6) @ Ipsi[:, :, None]).reshape(N, L, Rr)
        h[:, :Rr] += (W.reshape(N, Rr * Rr, 6) @ Bpsi[:, :, None]).reshape(N, Rr, Rr)
        u = motion_cross(dV, p_k[:, None])  # ∂_i V × ψ
        IdV = dV @ c.IT
        m = u @ IdV.swapaxes(1, 2)  # [i, j] = (∂_i V × ψ)·(J ∂_j V)
        h[:, :Rr] -= m + m.swapaxes(1, 2)
        # + ∂_iψ·∂_j b + ∂_jψ·∂_i b (ψ depends on q only) + ∂²ψ·b
        db = fd.db[k]
        h[:, :n] += dp @ db[:, :Rr].swapaxes(1, 2)  # i over q: ∂_iψ·∂_j b
        h[:, :, :n] += db @ dp.swapaxes(1, 2)  # j over q: ∂_jψ·∂_i b
        h[:, :n, :n] += (d2p.reshape(N, n * n, 6) @ fw.b[k][:, :, None]).reshape(N, n, n)
        out += h
    return out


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
    h = _second(robot, fw, _first(robot, fw, v), v)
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
        h = _second_contracted(self.robot, self._fw, self._fd, self.v, lam)
        return SecondOrderContraction(*_split_second(h, self.robot.nv))
