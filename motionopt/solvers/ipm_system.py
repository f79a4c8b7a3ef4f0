"""The rows of the interior-point method (:mod:`.interior_point`) and its linear algebra.

The one-sided, normalized rows g(x) ≤ 0 are the linear limit rows (position, velocity,
acceleration: constant, sparse), then the torque rows τ_i(t_k)/τ̄_i − 1 ≤ 0 and
−τ_i(t_k)/τ̄_i − 1 ≤ 0 at the check times. Their Jacobian G is never formed as a matrix: the
torque part is kept as one ``(n_limited, (d + 1)·nv)`` block per check time (the torques at
t_k depend on the d + 1 control points of its knot span only), and the three products the
method needs — G Δx, Gᵀ z and Gᵀ Σ G — are computed block by block.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from ..constraints import LinearConstraints, TorqueConstraints, scatter_blocks
from .newton import banded_cholesky, to_banded

__all__ = ["RowJacobian", "RowSystem", "factorize", "reset_slacks"]


class RowJacobian:
    """G = [G_lin; J_τ/τ̄; −J_τ/τ̄] ``(rows, size)`` as products.

    Args:
        lin, lin_T: ``(r, size)`` sparse rows of the linear limits and their transpose (CSR);
            lin_cols, lin_vals: the same rows
            as ``(r, c)`` column indices (``size`` where padded) and values.
        blocks: ``(K, n_limited, w)`` ∂τ_i(t_k)/∂x on the local columns ``cols (K, w)``,
            already divided by τ̄_i; None without torque rows.
    """

    def __init__(self, size, lin, lin_T, lin_cols, lin_vals, blocks=None, cols=None):
        self.size, self.lin, self.lin_T, self.lin_cols, self.lin_vals = size, lin, lin_T, lin_cols, lin_vals
        self.blocks, self.cols = blocks, cols
        self.shape = (lin.shape[0] + (0 if blocks is None else 2 * blocks.shape[0] * blocks.shape[1]), size)

    def __matmul__(self, dx: np.ndarray) -> np.ndarray:
        """G Δx ``(rows,)``."""
        out = [self.lin @ dx]
        if self.blocks is not None:
            u = np.einsum("kiw,kw->ki", self.blocks, np.append(dx, 0.0)[self.cols]).ravel()
            out += [u, -u]
        return np.concatenate(out)

    def rmatvec(self, z: np.ndarray) -> np.ndarray:
        """Gᵀ z ``(size,)``."""
        r = self.lin.shape[0]
        out = self.lin_T @ z[:r]
        if self.blocks is not None:
            nt = (z.size - r) // 2
            nu = (z[r : r + nt] - z[r + nt :]).reshape(self.blocks.shape[:2])
            per = np.einsum("kiw,ki->kw", self.blocks, nu)
            out = out + np.bincount(self.cols.ravel(), weights=per.ravel(), minlength=self.size + 1)[: self.size]
        return out

    def gram(self, sigma: np.ndarray) -> np.ndarray:
        """Gᵀ diag(σ) G ``(size, size)``, dense."""
        r = self.lin.shape[0]
        v = self.lin_vals
        out = scatter_blocks(self.size, self.lin_cols, sigma[:r, None, None] * v[:, :, None] * v[:, None, :])
        if self.blocks is not None:
            nt = (sigma.size - r) // 2
            s = (sigma[r : r + nt] + sigma[r + nt :]).reshape(self.blocks.shape[:2])
            weighted = np.swapaxes(self.blocks * s[:, :, None], 1, 2)  # (K, w, n_limited)
            out += scatter_blocks(self.size, self.cols, weighted @ self.blocks)
        return out


def _padded_rows(A: sp.csr_matrix, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``A`` as ``(r, c)`` column indices (padded with ``size``) and values (0)."""
    counts = np.diff(A.indptr)
    c = int(counts.max(initial=1))
    cols = np.full((A.shape[0], c), size)
    vals = np.zeros((A.shape[0], c))
    pos = np.arange(A.nnz) - np.repeat(A.indptr[:-1], counts)
    rows = np.repeat(np.arange(A.shape[0]), counts)
    cols[rows, pos], vals[rows, pos] = A.indices, A.data
    return cols, vals


class RowSystem:
    """g(x) and G(x) for the one-sided normalized rows: the linear rows (upper, then lower
    sides), then the torque rows (upper, then lower, time-major); the via rows as E x = e."""

    def __init__(self, problem, lin: LinearConstraints, torque: TorqueConstraints):
        self.problem, self.torque = problem, torque
        ineq = ~lin.equality
        A, off = lin.A[ineq], lin.offset[ineq]
        lo, hi, sc = lin.lower[ineq], lin.upper[ineq], lin.scale[ineq]
        up, dn = np.isfinite(hi), np.isfinite(lo)
        self.G_lin = sp.vstack([A[up].multiply(1 / sc[up, None]), A[dn].multiply(-1 / sc[dn, None])]).tocsr()
        self.G_lin.sort_indices()
        self.G_lin_T = self.G_lin.T.tocsr()
        self.lin_cols, self.lin_vals = _padded_rows(self.G_lin, problem.size)
        self.h_lin = np.concatenate(((off[up] - hi[up]) / sc[up], (lo[dn] - off[dn]) / sc[dn]))
        self.n_lin = self.G_lin.shape[0]
        self.E = lin.A[lin.equality].toarray()
        self.e = lin.lower[lin.equality] - lin.offset[lin.equality]
        self.tau_scale = np.tile(torque.limit, torque.times.size) if torque.active else np.zeros(0)
        self.n_t = self.tau_scale.size

    @property
    def size(self) -> int:
        return self.n_lin + 2 * self.n_t

    def values(self, x, ev) -> np.ndarray:
        """g(x) ``(rows,)``; ``ev`` holds the dynamics at the nodes and the extra check times."""
        g = [self.G_lin @ x + self.h_lin]
        if self.n_t:
            u = self.torque.values(ev.dynamics.tau, ev.extra) / self.tau_scale
            g += [u - 1.0, -u - 1.0]
        return np.concatenate(g)

    def jacobian(self, ev) -> RowJacobian:
        """G(x) at the evaluation ``ev``."""
        if not self.n_t:
            return RowJacobian(self.problem.size, self.G_lin, self.G_lin_T, self.lin_cols, self.lin_vals)
        T, cols = self.torque.local_jacobian(ev.dynamics, ev.extra)
        T = T / self.torque.limit[None, :, None]
        return RowJacobian(self.problem.size, self.G_lin, self.G_lin_T, self.lin_cols, self.lin_vals, T, cols)

    def torque_multipliers(self, z):
        """λ at the nodes and at the extra times from the duals z of the torque rows."""
        if not self.n_t:
            return None, None
        zt = z[self.n_lin :]
        nu = (zt[: self.n_t] - zt[self.n_t :]) / self.tau_scale
        return self.torque.multipliers(nu)


def factorize(K: np.ndarray, bandwidth: int, scale: float, last: float):
    """``(solve, δ)``: banded Cholesky of K + δ·scale·I with the smallest δ of the sequence
    IPOPT's inertia correction tries (Wächter & Biegler 2006, §3.1): δ = 0 first, then 1e-4
    (or a third of ``last``, the last nonzero δ) and up by ×100 (×8 after a shift) until the
    matrix is positive definite. ``solve(rhs)`` applies its inverse."""
    ab = to_banded(K, min(bandwidth, K.shape[0] - 1))
    delta = 0.0
    while True:
        if delta:
            ab[0] = np.diagonal(K) + delta * scale
        c = banded_cholesky(ab)
        if c is not None:
            return (lambda rhs, c=c: scipy.linalg.cho_solve_banded((c, True), rhs, check_finite=False)), delta
        if delta == 0.0:
            delta = 1e-4 if last == 0.0 else max(1e-20, last / 3)
        else:
            delta *= 100.0 if last == 0.0 else 8.0
        if delta > 1e40:
            raise np.linalg.LinAlgError("no shift makes the Newton matrix positive definite")


def reset_slacks(g: np.ndarray, s: np.ndarray, mu: float, nu: float) -> np.ndarray:
    """The slacks that minimize the merit at a given x: for each satisfied row (g < 0),
    argmin_{s>0} −μ log s + ν |g + s| = max(−g, μ/ν); a violated row keeps its slack.

    Without this reset the slack of a torque row drifts from −g(x) as the step moves along the
    curved torque surface; ν ‖g + s‖₁ then grows as α², and with the large ν an infeasible start
    leaves behind, the line search shrinks every step to ~1e-3 (the barrier loop stalls at
    μ = 0.1). With it, a feasible iterate has g + s = 0 on every row and the merit is the barrier
    function J − μ Σ log(−g(x)) itself.
    """
    return np.where(g < 0, np.maximum(-g, mu / nu), s)
