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
from .spatial import act_force, act_inv, force_cross, joint_transform, motion_cross

__all__ = [
    "rnea",
    "rnea_derivatives",
    "rnea_second_order_derivatives",
    "rnea_second_order_contraction",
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
            raise MotionoptError(f"{name} must have shape (N, {n}) or ({n},) for robot {robot.name!r}, got {np.shape(x)}")
        if not np.all(np.isfinite(x)):
            raise MotionoptError(f"{name} contains NaN or infinite values")
        if single is None:
            single = one
        out.append(x)
    if len({x.shape[0] for x in out}) > 1:
        raise MotionoptError("q, v and a must have the same number of samples, got " + ", ".join(str(x.shape) for x in out))
    return out, bool(single)


@dataclass
class _Forward:
    """Per-joint results of the forward recursion over N samples."""

    R: list[np.ndarray]  # (N, 3, 3) rotation of f_{λ,k} = M_k exp(S_k q_k)
    p: list[np.ndarray]  # (N, 3)
    V: list[np.ndarray]  # (N, 6) body twist
    A: list[np.ndarray]  # (N, 6) body spatial acceleration
    XV: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V_λ
    XA: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V̇_λ
    IV: list[np.ndarray]  # (N, 6) J_k V_k
    F: list[np.ndarray]  # (N, 6) body wrench after the backward pass


def _forward(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[_Forward, np.ndarray]:
    N, n = q.shape
    S = robot.motion_subspace
    a0 = np.broadcast_to(-robot.gravity.vector, (N, 6))
    fw = _Forward([], [], [], [], [], [], [], [])
    b = []
    for k in range(n):
        R, p = joint_transform(
            robot.placement_rotation[k], robot.placement_translation[k], robot.axis[k], robot.revolute[k], q[:, k]
        )
        lam = robot.parents[k]
        Vp = np.zeros((N, 6)) if lam < 0 else fw.V[lam]
        Ap = a0 if lam < 0 else fw.A[lam]
        XV = act_inv(R, p, Vp)
        XA = act_inv(R, p, Ap)
        Sqd = S[k] * v[:, k, None]
        V = XV + Sqd  # V_k = Ad_{f⁻¹} V_{k−1} + S_k q̇_k
        A = XA + S[k] * a[:, k, None] + motion_cross(V, Sqd)  # V̇_k = S q̈ + Ad V̇_{k−1} + ad_V S q̇
        I = robot.inertia_matrix[k]
        IV = V @ I.T
        b.append(A @ I.T + force_cross(V, IV))  # J V̇ − ad*_V J V
        for lst, x in zip((fw.R, fw.p, fw.V, fw.A, fw.XV, fw.XA, fw.IV), (R, p, V, A, XV, XA, IV)):
            lst.append(x)
    # Backward recursion: F_k = Σ_children Ad*_{f⁻¹} F_c + J V̇ − ad*_V J V, τ_k = S_kᵀ F_k.
    F = [None] * n
    tau = np.empty((N, n))
    for k in range(n - 1, -1, -1):
        Fk = b[k]
        for c in robot.children[k]:
            Fk = Fk + act_force(fw.R[c], fw.p[c], F[c])
        F[k] = Fk
        tau[:, k] = Fk @ S[k]
    fw.F = F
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
    dV: list[np.ndarray]  # (N, 3n, 6) ∂V_k/∂p
    dA: list[np.ndarray]  # (N, 3n, 6) ∂V̇_k/∂p
    XdV: list[np.ndarray]  # (N, 3n, 6) Ad_{f⁻¹} ∂V_λ/∂p
    XdA: list[np.ndarray]  # (N, 3n, 6) Ad_{f⁻¹} ∂V̇_λ/∂p
    dF: list[np.ndarray]  # (N, 3n, 6) ∂F_k/∂p
    dtau: np.ndarray  # (N, n, 3n)


def _first(robot: Robot, fw: _Forward, v: np.ndarray) -> _First:
    """The paper's differentiated recursion, directions p = (q, v, a), D = 3n."""
    N, n = v.shape
    D = 3 * n
    S = robot.motion_subspace
    out = _First([], [], [], [], [None] * n, np.zeros((N, n, D)))
    db = []
    for k in range(n):
        lam = robot.parents[k]
        R, p, V = fw.R[k], fw.p[k], fw.V[k]
        if lam < 0:
            XdV = np.zeros((N, D, 6))
            XdA = np.zeros((N, D, 6))
        else:
            XdV = act_inv(R, p, out.dV[lam])
            XdA = act_inv(R, p, out.dA[lam])
        VxS = motion_cross(V, S[k])
        # ∂V_k = ∂q_k ad_{−S} Ad V_{k−1} + Ad ∂V_{k−1} + S ∂q̇_k   (ad_{−S} Ad V_{k−1} = V_k × S)
        dV = XdV.copy()
        dV[:, k] += VxS
        dV[:, n + k] += S[k]
        # ∂V̇_k = S ∂q̈ + ∂q_k ad_{−S} Ad V̇_{k−1} + Ad ∂V̇_{k−1} + ad_{∂V} S q̇ + ad_V S ∂q̇
        dA = XdA + v[:, k, None, None] * motion_cross(dV, S[k])
        dA[:, k] += motion_cross(fw.XA[k], S[k])
        dA[:, n + k] += VxS
        dA[:, 2 * n + k] += S[k]
        I = robot.inertia_matrix[k]
        IdV = dV @ I.T
        # ∂(J V̇ − ad*_V J V) = J ∂V̇ − ad*_{∂V} J V − ad*_V J ∂V
        db.append(dA @ I.T + force_cross(dV, fw.IV[k][:, None]) + force_cross(V[:, None], IdV))
        for lst, x in zip((out.dV, out.dA, out.XdV, out.XdA), (dV, dA, XdV, XdA)):
            lst.append(x)
    # ∂F_k = Σ_c Ad*_{f_c⁻¹} (∂F_c + ∂q_c S_c ×* F_c) + ∂(J V̇ − ad*_V J V),  ∂τ_k = S_kᵀ ∂F_k
    acc = [None] * n
    for k in range(n - 1, -1, -1):
        dF = db[k] if acc[k] is None else db[k] + acc[k]
        out.dF[k] = dF
        out.dtau[:, k] = dF @ S[k]
        lam = robot.parents[k]
        if lam >= 0:
            Y = dF.copy()
            Y[:, k] += force_cross(S[k], fw.F[k])
            Y = act_force(fw.R[k], fw.p[k], Y)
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


def _second(robot: Robot, fw: _Forward, fd: _First, v: np.ndarray, weights: np.ndarray | None):
    """The paper's second-order recursion over direction pairs (i ∈ (q, v, a), j ∈ (q, v)).

    ∂²/∂a² and ∂²/∂a∂v vanish (τ is linear in a with coefficient M(q)), so the right
    directions are (q, v) only. With ``weights`` λ ``(N, n)`` returns Σ_k λ_k ∂²τ_k,
    ``(N, 3n, 2n)``; without, the full ``(N, n, 3n, 2n)`` tensor.
    """
    N, n = v.shape
    L, Rr = 3 * n, 2 * n
    S = robot.motion_subspace
    d2V, d2A, d2b = [], [], []
    for k in range(n):
        lam = robot.parents[k]
        R, p = fw.R[k], fw.p[k]
        Sk, qd = S[k], v[:, k, None, None, None]
        XdV, XdA = fd.XdV[k], fd.XdA[k]
        SxSxXV = motion_cross(Sk, motion_cross(Sk, fw.XV[k]))
        # ∂²V_k: (ad_{−S})² Ad V_{k−1} at (q_k, q_k); ad_{−S} Ad ∂V_{k−1} at row/column q_k; Ad ∂²V_{k−1}
        W = np.zeros((N, L, Rr, 6)) if lam < 0 else act_inv(R, p, d2V[lam])
        W[:, k, :] += motion_cross(XdV[:, :Rr], Sk)
        W[:, :, k] += motion_cross(XdV, Sk)
        W[:, k, k] += SxSxXV
        # ∂²V̇_k: the same three terms on V̇, plus ad_{∂²V} S q̇ + ad_{∂V_i} S ∂q̇_j + ad_{∂V_j} S ∂q̇_i
        SxSxXA = motion_cross(Sk, motion_cross(Sk, fw.XA[k]))
        Z = np.zeros((N, L, Rr, 6)) if lam < 0 else act_inv(R, p, d2A[lam])
        Z[:, k, :] += motion_cross(XdA[:, :Rr], Sk)
        Z[:, :, k] += motion_cross(XdA, Sk)
        Z[:, k, k] += SxSxXA
        Z += qd * motion_cross(W, Sk)
        Z[:, :, n + k] += motion_cross(fd.dV[k], Sk)
        Z[:, n + k, :] += motion_cross(fd.dV[k][:, :Rr], Sk)
        d2V.append(W)
        d2A.append(Z)
        # ∂²(J V̇ − ad*_V J V) = J ∂²V̇ − ad*_{∂²V} J V − ad*_{∂V_i} J ∂V_j − ad*_{∂V_j} J ∂V_i − ad*_V J ∂²V
        I = robot.inertia_matrix[k]
        dV = fd.dV[k]
        IdV = dV @ I.T
        V = fw.V[k]
        t = Z @ I.T
        t += force_cross(W, fw.IV[k][:, None, None])
        t += force_cross(V[:, None, None], W @ I.T)
        t += force_cross(dV[:, :, None], IdV[:, None, :Rr])
        t += force_cross(dV[:, None, :Rr], IdV[:, :, None])
        d2b.append(t)
    out = np.zeros((N, L, Rr)) if weights is not None else np.zeros((N, n, L, Rr))
    acc = [None] * n
    for k in range(n - 1, -1, -1):
        d2F = d2b[k] if acc[k] is None else d2b[k] + acc[k]
        d2tau = d2F @ S[k]
        if weights is not None:
            out += weights[:, k, None, None] * d2tau
        else:
            out[:, k] = d2tau
        lam = robot.parents[k]
        if lam >= 0:
            # Ad*_{f⁻¹}[∂²F + ∂q_i S×*∂F_j + ∂q_j S×*∂F_i + ∂q_i ∂q_j S×*(S×*F)]
            Sk, dF = S[k], fd.dF[k]
            Y = d2F.copy()
            Y[:, k, :] += force_cross(Sk, dF[:, :Rr])
            Y[:, :, k] += force_cross(Sk, dF)
            Y[:, k, k] += force_cross(Sk, force_cross(Sk, fw.F[k]))
            Y = act_force(fw.R[k], fw.p[k], Y)
            acc[lam] = Y if acc[lam] is None else acc[lam] + Y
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
    h = _second(robot, fw, _first(robot, fw, v), v, None)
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
    fw, _ = _forward(robot, q, v, a)
    h = _second(robot, fw, _first(robot, fw, v), v, lam)
    blocks = _split_second(h, robot.nv)
    if single:
        blocks = tuple(x[0] for x in blocks)
    return SecondOrderContraction(*blocks)


def derivatives_up_to_second(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, lam_fn
) -> tuple[np.ndarray, np.ndarray, SecondOrderContraction]:
    """τ, its first derivatives ``(N, nv, 3nv)`` over (q, v, a), and Σ λ_i ∂²τ_i with
    λ = ``lam_fn(tau)``, sharing one forward pass (used by the objective's Hessian)."""
    (q, v, a), _ = _batch(robot, q, v, a)
    fw, tau = _forward(robot, q, v, a)
    fd = _first(robot, fw, v)
    h = _second(robot, fw, fd, v, lam_fn(tau))
    return tau, fd.dtau, SecondOrderContraction(*_split_second(h, robot.nv))


def value_and_first(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """τ ``(N, nv)`` and its first derivatives ``(N, nv, 3nv)`` over (q, v, a), one forward pass."""
    (q, v, a), _ = _batch(robot, q, v, a)
    fw, tau = _forward(robot, q, v, a)
    return tau, _first(robot, fw, v).dtau
