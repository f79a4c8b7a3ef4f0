"""The RNEA recursions and their first-order derivatives (paper, section 2), batched over
samples; see :mod:`motionopt.dynamics` for shapes, conventions and how the paper is cited."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import RecursionModel
from ..spatial import act_inv_matrix, force_cross, force_cross_matrix, joint_transform, wrench_cross_matrix
from .operators import apply_rows, from_parent, joint_operators

__all__ = ["First", "Forward", "first_order_pass", "forward_pass"]


@dataclass
class Forward:
    """Per-joint results of the RNEA forward and backward recursions over N samples."""

    R: list[np.ndarray]  # (N, 3, 3) rotation of f_{parent,k} = M_k exp(S_k q_k)
    p: list[np.ndarray]  # (N, 3)
    X: list[np.ndarray]  # (N, 6, 6) Ad_{f⁻¹}, parent frame → frame k
    XT: list[np.ndarray]  # (N, 6, 6) its transpose, contiguous (right factor for twists)
    V: list[np.ndarray]  # (N, 6) body twist
    A: list[np.ndarray]  # (N, 6) body spatial acceleration
    XV: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V_parent
    XA: list[np.ndarray]  # (N, 6) Ad_{f⁻¹} V̇_parent
    IV: list[np.ndarray]  # (N, 6) I V, the body momentum
    Bv: list[np.ndarray]  # (N, 6, 6) ∂(−ad*_V I V)/∂V, row form (filled by _first)
    F: list[np.ndarray]  # (N, 6) body wrench after the backward pass
    b: list[np.ndarray]  # (N, 6) I V̇ − ad*_V I V, the body's own wrench


def forward_pass(model: RecursionModel, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[Forward, np.ndarray]:
    """RNEA forward and backward recursions (paper, section 2): τ ``(N, n)`` and what the
    derivative recursions reuse."""
    N, n = q.shape
    ops = joint_operators(model)
    a0 = np.broadcast_to(-model.gravity, (N, 6))
    fw = Forward([], [], [], [], [], [], [], [], [], [], [], [])
    b = []
    # RNEA forward, for k = 1 … n (parents before children).
    for k in range(n):
        S, xS, IT = ops.S[k], ops.xS[k], ops.IT[k]
        # f_{parent,k} = M_k e^{S_k q_k}  (RNEA forward, line 1; eq. 4)
        R, p = joint_transform(
            model.placement_rotation[k], model.placement_translation[k], model.axis[k], ops.revolute[k], q[:, k]
        )
        X = act_inv_matrix(R, p)  # Ad_{f⁻¹}  (eq. 7)
        XT = np.ascontiguousarray(np.swapaxes(X, 1, 2))
        parent = model.parents[k]
        XV = np.zeros((N, 6)) if parent < 0 else apply_rows(fw.V[parent], XT)
        XA = apply_rows(np.ascontiguousarray(a0), XT) if parent < 0 else apply_rows(fw.A[parent], XT)
        # V_k = Ad_{f⁻¹} V_parent + S_k q̇_k  (RNEA forward, line 2)
        V = XV + S * v[:, k, None]
        # V̇_k = S_k q̈_k + Ad_{f⁻¹} V̇_parent + ad_{V_k} S_k q̇_k  (RNEA forward, line 3; eq. 8)
        A = XA + S * a[:, k, None] + (V @ xS) * v[:, k, None]
        IV = V @ IT
        # I_k V̇_k − ad*_{V_k} I_k V_k, the body's own term of RNEA backward, line 1 (eq. 10)
        b.append(A @ IT + force_cross(V, IV))
        for lst, x in zip((fw.R, fw.p, fw.X, fw.XT, fw.V, fw.A, fw.XV, fw.XA, fw.IV), (R, p, X, XT, V, A, XV, XA, IV)):
            lst.append(x)
    # RNEA backward, for k = n … 1 (children before parents).
    F = [None] * n
    tau = np.empty((N, n))
    for k in range(n - 1, -1, -1):
        # F_k = Σ_children Ad*_{f_c⁻¹} F_c + I_k V̇_k − ad*_{V_k} I_k V_k  (RNEA backward, line 1; eq. 9)
        Fk = b[k]
        for child in ops.children[k]:
            Fk = Fk + apply_rows(F[child], fw.X[child])
        F[k] = Fk
        tau[:, k] = Fk @ ops.S[k]  # τ_k = S_kᵀ F_k  (RNEA backward, line 2)
    fw.F, fw.b = F, b
    tau += model.armature * a  # rotor inertia on the diagonal of M (eq. 1), as pinocchio.rnea
    return fw, tau


@dataclass
class First:
    """First-order results. Directions are blocks (type, joint): type 0, 1, 2 = q, v, a.

    Forward quantities of joint k depend only on the joints 0…k (a parent has a lower
    index than its children), so they are stored for that prefix: ``K = k + 1``.
    """

    dV: list[np.ndarray]  # (N, 2, K, 6) ∂V_k/∂(q, v); ∂V/∂a = 0
    dA: list[np.ndarray]  # (N, 3, K, 6) ∂V̇_k/∂(q, v, a)
    XdV: list[np.ndarray]  # (N, 2, K, 6) Ad_{f⁻¹} ∂V_parent
    XdA: list[np.ndarray]  # (N, 3, K, 6) Ad_{f⁻¹} ∂V̇_parent
    db: list[np.ndarray]  # (N, 3, K, 6) ∂b_k, b_k = I V̇ − ad*_V I V
    dF: list[np.ndarray]  # (N, 3, n, 6) ∂F_k (all joints: the subtree's directions too)
    dtau: np.ndarray  # (N, n, 3n), columns (q block, v block, a block)


def first_order_pass(model: RecursionModel, fw: Forward, v: np.ndarray) -> First:
    """The paper's first-order recursions (section 2), directions p = (q, v, a)."""
    N, n = v.shape
    ops = joint_operators(model)
    out = First([], [], [], [], [], [None] * n, np.zeros((N, n, 3 * n)))
    # First-order forward, for k = 1 … n.
    for k in range(n):
        S, xS, IT, K, parent = ops.S[k], ops.xS[k], ops.IT[k], k + 1, model.parents[k]
        XT = fw.XT[k]
        XdV = from_parent(out.dV[parent] if parent >= 0 else None, XT, (N, 2, K, 6), (2,))
        XdA = from_parent(out.dA[parent] if parent >= 0 else None, XT, (N, 3, K, 6), (2,))
        VxS = fw.V[k] @ xS
        # ∂(−ad*_V I V) = −ad*_{δV} I V − ad*_V I δV = δV @ Bv  (basic derivatives: ∂ad*_V = ad*_{∂V})
        Bv = np.swapaxes(wrench_cross_matrix(fw.IV[k]) + force_cross_matrix(fw.V[k]) @ model.spatial_inertia[k], 1, 2)
        fw.Bv.append(np.ascontiguousarray(Bv))
        # ∂V_k = ∂q_k ad_{−S} Ad V_parent + Ad ∂V_parent + S ∂q̇_k  (first-order forward, ∂V_k/∂p_i;
        # ad_{−S} Ad V_parent = V_k × S, since S × S = 0)
        dV = XdV.copy()
        dV[:, 0, k] += VxS
        dV[:, 1, k] += S
        # ∂V̇_k = S ∂q̈ + ∂q_k ad_{−S} Ad V̇_parent + Ad ∂V̇_parent + ad_{∂V} S q̇ + ad_V S ∂q̇
        # (first-order forward, ∂V̇_k/∂p_i)
        dA = XdA.copy()
        dA[:, :2] += apply_rows(dV, v[:, k, None, None] * xS)
        dA[:, 0, k] += fw.XA[k] @ xS
        dA[:, 1, k] += VxS
        dA[:, 2, k] += S
        # ∂(I V̇ − ad*_V I V) = I ∂V̇ − ad*_{∂V} I V − ad*_V I ∂V  (first-order backward, last three terms)
        db = dA @ IT
        db[:, :2] += apply_rows(dV, fw.Bv[k])
        for lst, x in zip((out.dV, out.dA, out.XdV, out.XdA, out.db), (dV, dA, XdV, XdA, db)):
            lst.append(x)
    # First-order backward, for k = n … 1:
    # ∂F_k = Σ_c Ad*_{f_c⁻¹} (∂F_c + ∂q_c ad*_{−S_c} F_c) + ∂(I V̇ − ad*_V I V)  (∂F_k/∂p_i; eq. 9, 10)
    # ∂τ_k = S_kᵀ ∂F_k  (∂τ_k/∂p_i)
    acc: list[np.ndarray | None] = [None] * n
    for k in range(n - 1, -1, -1):
        dF = np.zeros((N, 3, n, 6)) if acc[k] is None else acc[k]
        dF[:, :, : k + 1] += out.db[k]
        out.dF[k] = dF
        out.dtau[:, k] = (dF @ ops.S[k]).reshape(N, 3 * n)
        parent = model.parents[k]
        if parent >= 0:
            Y = dF.copy()
            Y[:, 0, k] += fw.F[k] @ ops.Sx[k]
            Y = apply_rows(Y, fw.X[k])
            if acc[parent] is None:
                acc[parent] = Y
            else:
                acc[parent] += Y
    idx = np.arange(n)
    out.dtau[:, idx, 2 * n + idx] += model.armature
    return out
