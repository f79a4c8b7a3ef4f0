"""The banded Hessian of J (paper, eq. 14) assembled from per-node blocks, compiled.

At quadrature node k of knot span s the states depend only on the control points
s … s + d, through β_x[k, c] (x ∈ {q, q̇, q̈}: B, Ḃ, B̈ on the active points). Per node,
T_k = Σ_x ∂τ/∂x β_x[k, ·] is ``(n, (d + 1) n)`` and the span block of H gains
w_k T_kᵀ W T_k (the Gauss–Newton term) plus Σ_{x, y} β_x β_y (Σ_i λ_i ∂²τ_i/∂x∂y).

The Gauss–Newton products are one batched BLAS product per span, taken by numpy between
the two kernels below (numba's own BLAS binding added seconds to the cold compile).
"""

from __future__ import annotations

import numpy as np

from ._core import kernel


@kernel
def span_rows_kernel(dtau, beta, node_weights, weights, quadrature):
    """The per-span rows ``(T, TW)``, each ``(spans, quadrature n, (d + 1) n)``.

    Row ``kk n + i`` of span s is T_k's row i at node k = s·quadrature + kk; TW is it scaled
    by w_k W_ii, so that the span's Gauss–Newton block is ``TW[s]ᵀ T[s]``.

    Args:
        dtau: ``(N, n, 3n)`` ∂τ/∂(q, q̇, q̈) at the nodes (span-major, ``quadrature`` per span).
        beta: ``(3, N, d + 1)`` basis values B, Ḃ, B̈ on the active control points.
        node_weights: ``(N,)`` quadrature weights [s]; weights: ``(n,)`` diagonal of W.
    """
    N, n = dtau.shape[0], dtau.shape[1]
    dp1 = beta.shape[2]
    spans = N // quadrature
    T = np.empty((spans, quadrature * n, dp1 * n))
    TW = np.empty((spans, quadrature * n, dp1 * n))
    for k in range(N):
        s, kk = k // quadrature, k % quadrature
        for i in range(n):
            row = kk * n + i
            wi = node_weights[k] * weights[i]
            for c in range(dp1):
                b0, b1, b2 = beta[0, k, c], beta[1, k, c], beta[2, k, c]
                for j in range(n):
                    t = b0 * dtau[k, i, j] + b1 * dtau[k, i, n + j] + b2 * dtau[k, i, 2 * n + j]
                    T[s, row, c * n + j] = t
                    TW[s, row, c * n + j] = wi * t
    return T, TW


@kernel
def hessian_kernel(gauss_newton, beta, qq, vv, qv, aq, m, quadrature, exact):
    """H ``(m n, m n)`` over all control points (boundary rows included).

    Args:
        gauss_newton: ``(spans, (d + 1) n, (d + 1) n)`` the spans' Gauss–Newton blocks
            Σ_k w_k T_kᵀ W T_k (see :func:`span_rows_kernel`).
        beta: ``(3, N, d + 1)`` basis values B, Ḃ, B̈ on the active control points.
        qq, vv, qv, aq: ``(N, n, n)`` the λ-contraction blocks (λ = w_k W τ_k), used if ``exact``.
    """
    N, dp1 = beta.shape[1], beta.shape[2]
    n = qq.shape[1]
    w = dp1 * n
    H = np.zeros((m * n, m * n))
    for s in range(gauss_newton.shape[0]):
        off = s * n
        for r in range(w):
            for c in range(r, w):
                H[off + r, off + c] += gauss_newton[s, r, c]
    if exact:
        for k in range(N):
            off = (k // quadrature) * n
            # Σ_{x,y} β_x(c) β_y(e) blocks[x][y][j, l]; the (a, a), (a, v), (v, a) blocks are zero
            for c in range(dp1):
                bq, bv, ba = beta[0, k, c], beta[1, k, c], beta[2, k, c]
                for e in range(c, dp1):
                    eq, ev, ea = beta[0, k, e], beta[1, k, e], beta[2, k, e]
                    k_qq, k_qv, k_qa = bq * eq, bq * ev, bq * ea
                    k_vq, k_vv, k_aq = bv * eq, bv * ev, ba * eq
                    r0, c0 = off + c * n, off + e * n
                    for j in range(n):
                        for l in range(n):
                            H[r0 + j, c0 + l] += (
                                k_qq * qq[k, j, l]
                                + k_qv * qv[k, j, l]
                                + k_qa * aq[k, l, j]
                                + k_vq * qv[k, l, j]
                                + k_vv * vv[k, j, l]
                                + k_aq * aq[k, j, l]
                            )
    # mirror the upper triangle (exact blocks with e ≥ c were summed; within c = e, rows and columns)
    for r in range(m * n):
        for c in range(r + 1, m * n):
            H[c, r] = H[r, c]
    return H
