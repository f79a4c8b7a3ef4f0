"""Second-order derivatives of the RNEA (paper, section 2, second-order recursions), full
tensor and λ-contracted, batched over samples in chunks; see :mod:`motionopt.dynamics`."""

from __future__ import annotations

import numpy as np

from ..robot import RecursionModel
from ..spatial import force_cross_matrix, motion_cross
from .first_order import First, Forward
from .operators import apply_rows, from_parent, joint_operators

__all__ = ["CHUNK", "by_chunks", "contraction_pass", "pair_forward", "second_order_pass", "split_second"]

CHUNK = 128  # samples per pass of the pair recursions: keeps their (chunk, 3, K, 2, K, 6) arrays in cache


def pair_forward(model: RecursionModel, fw: Forward, fd: First, v: np.ndarray, k: int, d2V: list, d2A: list):
    """∂²V_k ``(N, 2, K, 2, K, 6)`` over (q, v)² and ∂²V̇_k ``(N, 3, K, 2, K, 6)`` over (q, v, a) × (q, v).

    The paper's second-order forward recursion with ∂²q = ∂²q̇ = ∂²q̈ = 0 (the directions
    are the joint variables themselves); ∂q_k/∂p_i is the indicator of direction q_k.
    """
    N = v.shape[0]
    ops = joint_operators(model)
    xS, K, parent = ops.xS[k], k + 1, model.parents[k]
    XT = fw.XT[k]
    XdV, XdA, dV = fd.XdV[k], fd.XdA[k], fd.dV[k]
    # ∂²V_k = ∂q_i∂q_j (ad_{−S})² Ad V_parent + ∂q_i ad_{−S} Ad ∂_j V_parent + ∂q_j ad_{−S} Ad ∂_i V_parent
    #         + Ad ∂²V_parent  (second-order forward, ∂²V_k/∂p_i∂p_j, lines 2–5)
    W = from_parent(d2V[parent] if parent >= 0 else None, XT, (N, 2, K, 2, K, 6), (2, 4))
    t = XdV @ xS
    W[:, 0, k] += t
    W[:, :, :, 0, k] += t
    W[:, 0, k, 0, k] += fw.XV[k] @ xS @ xS
    # ∂²V̇_k: the same three terms on V̇, plus ad_{∂²V} S q̇ + ad_{∂_i V} S ∂_j q̇ + ad_{∂_j V} S ∂_i q̇
    # (second-order forward, ∂²V̇_k/∂p_i∂p_j, lines 3–8)
    Z = from_parent(d2A[parent] if parent >= 0 else None, XT, (N, 3, K, 2, K, 6), (2, 4))
    Z[:, 0, k] += XdA[:, :2] @ xS
    Z[:, :, :, 0, k] += XdA @ xS
    Z[:, 0, k, 0, k] += fw.XA[k] @ xS @ xS
    Z[:, :2] += apply_rows(W, v[:, k, None, None] * xS)
    t = dV @ xS
    Z[:, :2, :, 1, k] += t
    Z[:, 1, k] += t
    return W, Z


def second_order_pass(model: RecursionModel, fw: Forward, fd: First, v: np.ndarray) -> np.ndarray:
    """The paper's second-order recursions over direction pairs (i ∈ (q, v, a), j ∈ (q, v)),
    returning ∂²τ ``(N, n, 3n, 2n)``.

    ∂²/∂a² and ∂²/∂a∂v vanish (τ is linear in a with coefficient M(q)), so the right
    directions are (q, v) only; ∂²V_k involves (q, v) × (q, v) only.
    """
    N, n = v.shape
    ops = joint_operators(model)
    d2V, d2A, d2b = [], [], []
    for k in range(n):
        IT, K = ops.IT[k], k + 1
        W, Z = pair_forward(model, fw, fd, v, k, d2V, d2A)
        d2V.append(W)
        d2A.append(Z)
        # ∂²(I V̇ − ad*_V I V) = I ∂²V̇ − ad*_{∂²V} I V − ad*_V I ∂²V − ad*_{∂_i V} I ∂_j V − ad*_{∂_j V} I ∂_i V
        # (second-order backward, ∂²F_k/∂p_i∂p_j: the I ∂²V̇ term of line 5, lines 6–7)
        dV = fd.dV[k].reshape(N, 2 * K, 6)
        IdV = dV @ IT
        cross = (force_cross_matrix(dV) @ IdV[:, None].swapaxes(-1, -2)).swapaxes(-1, -2)  # [i, j] = ∂_iV ×* I∂_jV
        cross = cross.reshape(N, 2, K, 2, K, 6)
        t = Z @ IT
        t[:, :2] += apply_rows(W, fw.Bv[k])
        t[:, :2] += cross
        t[:, :2] += cross.transpose(0, 3, 4, 1, 2, 5)
        d2b.append(t)
    out = np.zeros((N, n, 3, n, 2, n))
    acc: list[np.ndarray | None] = [None] * n
    for k in range(n - 1, -1, -1):
        K = k + 1
        d2F = np.zeros((N, 3, n, 2, n, 6)) if acc[k] is None else acc[k]
        d2F[:, :, :K, :, :K] += d2b[k]
        out[:, k] = d2F @ ops.S[k]  # ∂²τ_k = S_kᵀ ∂²F_k  (second-order backward, ∂²τ_k/∂p_i∂p_j)
        parent = model.parents[k]
        if parent >= 0:
            # Ad*_{f⁻¹}[∂²F + ∂q_i ad*_{−S} ∂_j F + ∂q_j ad*_{−S} ∂_i F + ∂q_i ∂q_j (ad*_{−S})² F]
            # (second-order backward, ∂²F_k/∂p_i∂p_j, lines 2–4 and the Ad* ∂²F term of line 5, sent from
            # child k to its parent)
            dF = fd.dF[k]
            Sx = ops.Sx[k]
            Y = d2F
            Y[:, 0, k] += dF[:, :2] @ Sx
            Y[:, :, :, 0, k] += dF @ Sx
            Y[:, 0, k, 0, k] += fw.F[k] @ Sx @ Sx
            Y = apply_rows(Y, fw.X[k])
            if acc[parent] is None:
                acc[parent] = Y
            else:
                acc[parent] += Y
    return out.reshape(N, n, 3 * n, 2 * n)


def contraction_pass(model: RecursionModel, fw: Forward, fd: First, v: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Σ_k λ_k ∂²τ_k ``(N, 3n, 2n)`` without the backward pass over direction pairs.

    Since F_k = b_k + Σ_c Ad*_{f_c⁻¹} F_c (RNEA backward, line 1), Σ_k λ_k S_kᵀ F_k = Σ_k ψ_kᵀ b_k
    with ψ_k = Ad_{f_k⁻¹} ψ_parent + S_k λ_k — RNEA forward line 2 with q̇ replaced by λ (λ is a
    constant here). So the Hessian of Σ λ_k τ_k is
    Σ_k ψ_k·∂²b_k + ∂_iψ_k·∂_j b_k + ∂_jψ_k·∂_i b_k + ∂²ψ_k·b_k, where ψ depends on q only
    and ∂²b_k needs only the second-order forward recursion (∂²V, ∂²V̇) of :func:`_pair_forward`.
    """
    N, n = v.shape
    ops = joint_operators(model)
    out = np.zeros((N, 3, n, 2, n))
    d2V, d2A, psi, dpsi, d2psi = [], [], [], [], []
    for k in range(n):
        S, xS, IT, K, parent = ops.S[k], ops.xS[k], ops.IT[k], k + 1, model.parents[k]
        XT = fw.XT[k]
        W, Z = pair_forward(model, fw, fd, v, k, d2V, d2A)
        d2V.append(W)
        d2A.append(Z)
        # ψ_k and its q-derivatives: the velocity recursions (first- and second-order forward,
        # ∂V_k and ∂²V_k) with rates λ, directions q_0…q_k
        Xpsi = np.zeros((N, 6)) if parent < 0 else apply_rows(psi[parent], XT)
        Xdpsi = from_parent(dpsi[parent] if parent >= 0 else None, XT, (N, K, 6), (1,))
        d2p = from_parent(d2psi[parent] if parent >= 0 else None, XT, (N, K, K, 6), (1, 2))
        t = Xdpsi @ xS
        d2p[:, k] += t
        d2p[:, :, k] += t
        d2p[:, k, k] += Xpsi @ xS @ xS
        dp = Xdpsi
        dp[:, k] += Xpsi @ xS
        p_k = Xpsi + S * lam[:, k, None]
        psi.append(p_k)
        dpsi.append(dp)
        d2psi.append(d2p)
        # ψ·∂²b = (I ψ)·∂²V̇ + (Bv ψ)·∂²V − (I ∂_j V)·(∂_i V × ψ) − (I ∂_i V)·(∂_j V × ψ)
        # (ψ-weighted second-order backward, ∂²F_k/∂p_i∂p_j: the I ∂²V̇ term of line 5, lines 6–7; eq. 8, 10)
        Ipsi = p_k @ IT
        Bpsi = (fw.Bv[k] @ p_k[:, :, None])[:, :, 0]
        h = (Z.reshape(N, -1, 6) @ Ipsi[:, :, None]).reshape(N, 3, K, 2, K)
        h[:, :2] += (W.reshape(N, -1, 6) @ Bpsi[:, :, None]).reshape(N, 2, K, 2, K)
        dV = fd.dV[k].reshape(N, 2 * K, 6)
        u = motion_cross(dV, p_k[:, None])  # ∂_i V × ψ
        m = (u @ (dV @ IT).swapaxes(1, 2)).reshape(N, 2, K, 2, K)  # (∂_i V × ψ)·(I ∂_j V)
        h[:, :2] -= m
        h[:, :2] -= m.transpose(0, 3, 4, 1, 2)
        # + ∂_iψ·∂_j b + ∂_jψ·∂_i b (ψ depends on q only) + ∂²ψ·b
        db = fd.db[k]
        h[:, 0] += (dp @ db[:, :2].reshape(N, 2 * K, 6).swapaxes(1, 2)).reshape(N, K, 2, K)
        h[:, :, :, 0] += (db.reshape(N, 3 * K, 6) @ dp.swapaxes(1, 2)).reshape(N, 3, K, K)
        h[:, 0, :, 0] += (d2p.reshape(N, K * K, 6) @ fw.b[k][:, :, None]).reshape(N, K, K)
        out[:, :, :K, :, :K] += h
    return out.reshape(N, 3 * n, 2 * n)


def sample_rows(obj, rows: slice):
    """The same dataclass of per-joint lists (or arrays) restricted to samples ``rows``."""
    fields = {}
    for name, value in vars(obj).items():
        if isinstance(value, list):
            fields[name] = [None if x is None else x[rows] for x in value]
        else:
            fields[name] = value[rows]
    return type(obj)(**fields)


def by_chunks(fn, model: RecursionModel, fw: Forward, fd: First, v: np.ndarray, *extra: np.ndarray) -> np.ndarray:
    """Run a pair recursion ``fn`` on chunks of at most :data:`CHUNK` samples and stack the results
    (each sample's recursion is independent of the others, so the split changes no number)."""
    N = v.shape[0]
    chunk = CHUNK
    if N <= chunk:
        return fn(model, fw, fd, v, *extra)
    parts = []
    for start in range(0, N, chunk):
        rows = slice(start, start + chunk)
        parts.append(fn(model, sample_rows(fw, rows), sample_rows(fd, rows), v[rows], *(x[rows] for x in extra)))
    return np.concatenate(parts)


def split_second(h: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(…, 3n, 2n) → (∂²/∂q², ∂²/∂v², ∂²/∂q∂v, ∂²/∂a∂q), each (…, n, n)."""
    q, v, a = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    return h[..., q, q], h[..., v, v], h[..., q, v], h[..., a, q]
