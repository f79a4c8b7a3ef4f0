"""Constraints of a limited motion on the free control points ``x`` of a
:class:`~motionopt.problem.MotionProblem`.

- **Position, velocity, acceleration** (:class:`LinearConstraints`): a clamped B-spline lies
  in the convex hull of its control points, and its derivative is a B-spline of degree d − 1
  whose control points are d·(P_{i+1} − P_i)/(t_{i+d+1} − t_{i+1}) on the knots t[1:-1]
  (de Boor). Bounding the control points of q, q̇ and q̈ therefore bounds q(t), q̇(t), q̈(t)
  at *every* instant in [0, tf]. The rows are linear and banded: a position row touches one
  control point, a velocity row two, an acceleration row three (of one joint).
- **Via points**: q_j(t) = Σ_i B_i(t) P_ij, one equality row per given joint, d + 1 points.
- **Torque** (:class:`TorqueConstraints`): |τ_i(t_k)| ≤ τ̄_i at check times t_k (the
  quadrature nodes, plus the points a dense check adds), with Jacobian
  ∂τ_i/∂P = ∂τ_i/∂q B + ∂τ_i/∂q̇ Ḃ + ∂τ_i/∂q̈ B̈ (the chain rule of eq. 13) and curvature
  Σ ν_ki ∂²τ_i(t_k)/∂P² from the same λ-contraction the Hessian of J uses (eq. 14), with
  λ = ν, the torque multipliers.

Every inequality is stored two-sided, ``lower ≤ u(x) ≤ upper``, with a ``scale`` (the limit's
size) that the solver divides by, so that all constraints are O(1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .dynamics import DynamicsEvaluation
from .limits import Limits

__all__ = [
    "LinearConstraints",
    "TorqueConstraints",
    "derivative_matrix",
    "gauss_newton_term",
    "lagrangian_hessian",
    "local_basis",
    "second_order_term",
]


def derivative_matrix(knots: np.ndarray, degree: int) -> np.ndarray:
    """``D (m − 1, m)``: control points of the derivative spline are ``D @ P``.

    For a B-spline of degree d on ``knots`` (m + d + 1 of them),
    Q_i = d (P_{i+1} − P_i)/(t_{i+d+1} − t_{i+1}), i = 0 … m − 2, a spline of degree d − 1 on
    ``knots[1:-1]``. Zero-length denominators (only possible for repeated interior knots)
    give a zero row.
    """
    d = degree
    m = len(knots) - d - 1
    D = np.zeros((m - 1, m))
    for i in range(m - 1):
        h = knots[i + d + 1] - knots[i + 1]
        if h > 0 and d > 0:
            D[i, i], D[i, i + 1] = -d / h, d / h
    return D


def local_basis(problem, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knot span ``(T,)`` of each time and the nonzero basis columns ``(3, T, d + 1)``
    (B, Ḃ, B̈ on control points span … span + d) at times ``t (T,)`` [s]."""
    b = problem.basis
    d = problem.degree
    t = np.asarray(t, dtype=float)
    interior = b.knots[d : problem.m + 1]
    span = np.clip(np.searchsorted(interior, t, side="right") - 1, 0, problem.m - d - 1)
    full = b.evaluate(t)
    cols = span[:, None] + np.arange(d + 1)
    rows = np.arange(t.size)[:, None]
    return span, np.stack([M[rows, cols] for M in full])


def _free_column(problem) -> np.ndarray:
    """``(m,)`` index of each control point among the free ones, −1 for a fixed one."""
    col = np.full(problem.m, -1)
    col[problem.free] = np.arange(problem.free.size)
    return col


@dataclass
class LinearConstraints:
    """Rows ``lower ≤ A x + offset ≤ upper`` on the free control points.

    Attributes:
        A: ``(r, size)`` sparse (CSR). offset: ``(r,)`` the fixed control points' share.
        lower, upper: ``(r,)`` (±inf where one side is open). scale: ``(r,)`` the limit's size.
        kind: ``(r,)`` "position" | "velocity" | "acceleration" | "via". joint: ``(r,)``.
        index: ``(r,)`` control point of the (derivative) spline, or the via entry.
        equality: ``(r,)`` bool, rows with lower == upper (via points).
    """

    A: sp.csr_matrix
    offset: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    kind: np.ndarray
    joint: np.ndarray
    index: np.ndarray

    @property
    def equality(self) -> np.ndarray:
        return self.lower == self.upper

    def values(self, x: np.ndarray) -> np.ndarray:
        """``u = A x + offset (r,)``."""
        return self.A @ x + self.offset

    @classmethod
    def empty(cls, size: int) -> LinearConstraints:
        z = np.zeros(0)
        return cls(sp.csr_matrix((0, size)), z, z, z, z, np.zeros(0, dtype=object), z.astype(int), z.astype(int))

    @classmethod
    def stack(cls, parts: list[LinearConstraints], size: int) -> LinearConstraints:
        parts = [p for p in parts if p.A.shape[0]]
        if not parts:
            return cls.empty(size)
        cat = np.concatenate
        return cls(
            sp.vstack([p.A for p in parts]).tocsr(),
            *(
                cat([getattr(p, f) for p in parts])
                for f in ("offset", "lower", "upper", "scale", "kind", "joint", "index")
            ),
        )

    @classmethod
    def from_limits(cls, problem, limits: Limits) -> tuple[LinearConstraints, list[str]]:
        """Convex-hull rows for the position, velocity and acceleration limits.

        Returns the rows and a list of problems found in rows that involve only fixed
        control points (e.g. q0 itself outside a position limit), as messages.
        """
        knots, d = problem.basis.knots, problem.degree
        D1 = derivative_matrix(knots, d)
        D2 = derivative_matrix(knots[1:-1], d - 1) @ D1 if d >= 2 else np.zeros((0, problem.m))
        mats = {"position": np.eye(problem.m), "velocity": D1, "acceleration": D2}
        n, col = problem.nv, _free_column(problem)
        P_fixed = problem.control_points(np.zeros(problem.size))  # free rows zero: the fixed share
        parts, problems = [], []
        for kind, C in mats.items():
            lo, hi = limits.bounds(kind)
            Cf = C[:, problem.free]
            touches = np.any(Cf != 0, axis=1)
            off = C @ P_fixed  # (r, n)
            for j in np.flatnonzero(limits.limited(kind)):
                scale = (hi[j] - lo[j]) / 2 if kind == "position" else hi[j]
                const = off[~touches, j]
                bad = (const < lo[j] - 1e-9 * scale) | (const > hi[j] + 1e-9 * scale)
                if np.any(bad):
                    problems.append(
                        f"the {kind} limit of joint {limits.joint_names[j]!r} cannot hold: it is set by the fixed "
                        f"boundary control points alone (value {const[bad][0]:.6g}, limits [{lo[j]:.6g}, {hi[j]:.6g}])"
                    )
                rows = np.flatnonzero(touches)
                if not rows.size:
                    continue
                sub = Cf[rows]
                r_idx, c_idx = np.nonzero(sub)
                A = sp.csr_matrix(
                    (sub[r_idx, c_idx], (r_idx, col[problem.free][c_idx] * n + j)), shape=(rows.size, problem.size)
                )
                k = rows.size
                parts.append(
                    cls(
                        A,
                        off[rows, j],
                        np.full(k, lo[j]),
                        np.full(k, hi[j]),
                        np.full(k, scale),
                        np.full(k, kind, dtype=object),
                        np.full(k, j),
                        rows,
                    )
                )
        return cls.stack(parts, problem.size), problems


def local_columns(problem, span: np.ndarray) -> np.ndarray:
    """``(T, (d + 1)·nv)``: for points in knot spans ``span (T,)``, the index in x of each entry
    of the local block (control points span … span + d, joint-major within a point); a fixed
    control point's entries get the index ``problem.size`` (a dummy slot past the end)."""
    n, d = problem.nv, problem.degree
    col = _free_column(problem)[span[:, None] + np.arange(d + 1)]  # (T, d+1)
    idx = col[:, :, None] * n + np.arange(n)
    return np.where(col[:, :, None] >= 0, idx, problem.size).reshape(span.size, (d + 1) * n)


def scatter_blocks(size: int, cols: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """Σ_t blocks[t] added at rows and columns ``cols[t]`` of a ``(size, size)`` matrix; entries
    at index ``size`` (fixed control points) are dropped. ``cols (T, w)``, ``blocks (T, w, w)``.

    Consecutive points with the same columns (the nodes of one knot span) are summed first, so
    the scatter handles one block per run."""
    if cols.shape[0] > 1:
        starts = np.flatnonzero(np.r_[True, np.any(cols[1:] != cols[:-1], axis=1)])
        if 2 * starts.size <= cols.shape[0]:
            runs = np.diff(np.r_[starts, cols.shape[0]])
            if np.all(runs == runs[0]):  # the nodes: the same count in every span
                blocks = blocks.reshape(starts.size, runs[0], *blocks.shape[1:]).sum(axis=1)
            else:
                blocks = np.add.reduceat(blocks, starts, axis=0)
            cols = cols[starts]
    idx = (cols[:, :, None] * (size + 1) + cols[:, None, :]).ravel()
    full = np.bincount(idx, weights=blocks.ravel(), minlength=(size + 1) ** 2).reshape(size + 1, size + 1)
    return full[:size, :size]


def _spans_to_matrix(problem, span: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """Sum per-point blocks ``(T, (d+1)n, (d+1)n)`` on control points span … span + d into the
    ``(size, size)`` matrix on the free control points."""
    return scatter_blocks(problem.size, local_columns(problem, span), blocks)


def second_order_term(problem, dyn: DynamicsEvaluation, lam: np.ndarray, span: np.ndarray, beta: np.ndarray):
    """Σ_k Σ_i λ_ki ∂²τ_i(t_k)/∂x² ``(size, size)`` from the λ-contraction (eq. 14's second term).

    Args:
        dyn: dynamics at the points t_k; lam: ``(T, nv)``; span, beta: from :func:`local_basis`.
    """
    n, d = problem.nv, problem.degree
    s = dyn.contraction(lam)
    z = np.zeros_like(s.qq)
    blocks = np.array([[s.qq, s.qv, np.swapaxes(s.aq, 1, 2)], [np.swapaxes(s.qv, 1, 2), s.vv, z], [s.aq, z, z]])
    T, c = span.size, d + 1
    # second[k, c, j, e, l] = Σ_{x,y} β_x[k, c] β_y[k, e] blocks[x, y, k, j, l], as one batched product
    bb = (beta[:, None, :, :, None] * beta[None, :, :, None, :]).reshape(9, T, c * c)
    second = np.matmul(bb.transpose(1, 2, 0), blocks.reshape(9, T, n * n).transpose(1, 0, 2))
    second = second.reshape(T, c, c, n, n).transpose(0, 1, 3, 2, 4)
    return _spans_to_matrix(problem, span, second.reshape(T, c * n, c * n))


def gauss_newton_term(problem, dyn: DynamicsEvaluation, weights: np.ndarray, span, beta) -> np.ndarray:
    """Σ_k ∂τ_kᵀ/∂x diag(weights_k) ∂τ_k/∂x ``(size, size)`` (eq. 14's first term for
    ``weights = w_k W``)."""
    n, d = problem.nv, problem.degree
    T = np.einsum("kixj,xkc->kicj", dyn.dtau.reshape(-1, n, 3, n), beta).reshape(-1, n, (d + 1) * n)
    blocks = np.swapaxes(T * weights[:, :, None], 1, 2) @ T
    return _spans_to_matrix(problem, span, blocks)


class TorqueConstraints:
    """|τ_i(t_k)| ≤ τ̄_i at check times t_k for the joints with a torque limit.

    The check times are the quadrature nodes (shared with J's dynamics) plus ``extra`` times
    (added where a dense check found a violation between nodes).
    """

    def __init__(self, problem, limits: Limits, extra=()) -> None:
        self.problem = problem
        self.joints = np.flatnonzero(limits.limited("torque"))
        self.limit = limits.torque[self.joints]
        self.extra = np.unique(np.asarray(extra, dtype=float))
        self.node_span, self.node_beta = problem.basis.span, problem.basis.local
        self.extra_span, self.extra_beta = local_basis(problem, self.extra)

    @property
    def active(self) -> bool:
        return self.joints.size > 0

    @property
    def times(self) -> np.ndarray:
        """All check times ``(K,)`` [s]: the nodes, then the extra times."""
        return np.concatenate((self.problem.basis.nodes, self.extra))

    @property
    def count(self) -> int:
        """Number of two-sided torque rows."""
        return self.times.size * self.joints.size

    def extra_dynamics(self, x: np.ndarray) -> DynamicsEvaluation | None:
        """Dynamics at the extra times, or None if there are none."""
        if not self.extra.size:
            return None
        P = self.problem.control_points(x)
        full = self.problem.basis.evaluate(self.extra)
        return DynamicsEvaluation(self.problem.robot, *(M @ P for M in full))

    def values(self, tau_nodes: np.ndarray, dyn_extra: DynamicsEvaluation | None) -> np.ndarray:
        """τ_i(t_k) ``(K · n_limited,)``, time-major, for the limited joints."""
        tau = tau_nodes if dyn_extra is None else np.concatenate((tau_nodes, dyn_extra.tau))
        return tau[:, self.joints].ravel()

    def local_jacobian(
        self, dyn_nodes: DynamicsEvaluation, dyn_extra: DynamicsEvaluation | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """∂τ_i(t_k)/∂x in blocks: ``T (K, n_limited, (d + 1)·nv)``, the derivative of the limited
        torques at check time k with respect to its d + 1 control points (∂τ/∂q B + ∂τ/∂q̇ Ḃ +
        ∂τ/∂q̈ B̈), and ``cols (K, (d + 1)·nv)``, their indices in x (:func:`local_columns`)."""
        n = self.problem.nv
        parts = [(dyn_nodes.dtau, self.node_span, self.node_beta)]
        if dyn_extra is not None:
            parts.append((dyn_extra.dtau, self.extra_span, self.extra_beta))
        T = [np.einsum("kixj,xkc->kicj", dt.reshape(-1, n, 3, n)[:, self.joints], b) for dt, _, b in parts]
        T = np.concatenate([t.reshape(t.shape[0], t.shape[1], -1) for t in T])
        cols = np.concatenate([local_columns(self.problem, span) for _, span, _ in parts])
        return T, cols

    def jacobian(self, dyn_nodes: DynamicsEvaluation, dyn_extra: DynamicsEvaluation | None) -> sp.csr_matrix:
        """∂τ_i(t_k)/∂x ``(K · n_limited, size)``, sparse, rows as in :meth:`values`."""
        T, cols = self.local_jacobian(dyn_nodes, dyn_extra)
        K, nl, _ = T.shape
        rows = np.broadcast_to(np.arange(K * nl).reshape(K, nl, 1), T.shape)
        c = np.broadcast_to(cols[:, None, :], T.shape)
        keep = c < self.problem.size
        return sp.csr_matrix((T[keep], (rows[keep], c[keep])), shape=(K * nl, self.problem.size))

    def multipliers(self, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row multipliers ``(K · n_limited,)`` → λ ``(N, nv)`` at the nodes and ``(E, nv)`` at the
        extra times, zero on unlimited joints."""
        n, N = self.problem.nv, self.problem.basis.nodes.size
        lam = np.zeros((self.times.size, n))
        lam[:, self.joints] = nu.reshape(-1, self.joints.size)
        return lam[:N], lam[N:]


def lagrangian_hessian(
    problem, dyn_nodes, objective_scale: float, lam_nodes=None, torque=None, dyn_extra=None, lam_extra=None
):
    """∇²(s·J + Σ ν_ki τ_i(t_k)) ``(size, size)``: eq. (14) for s·J with λ = s·w_k W τ_k + ν_k at
    the nodes (one λ-contraction), plus the contraction with ν at the extra check times of
    ``torque`` (a :class:`TorqueConstraints`).

    With ``problem.hessian_kind == "gauss-newton"`` J's second term is dropped (the torque
    constraints' curvature is kept); with ``lam_nodes=None``, every second term (the
    Gauss–Newton part of eq. 14 alone, positive semidefinite).
    """
    b = problem.basis
    wW = objective_scale * b.node_weights[:, None] * problem.weights
    H = gauss_newton_term(problem, dyn_nodes, np.broadcast_to(wW, dyn_nodes.tau.shape), b.span, b.local)
    lam = 0.0 if lam_nodes is None else lam_nodes + (wW * dyn_nodes.tau if problem.hessian_kind == "exact" else 0.0)
    if np.any(lam):
        H += second_order_term(problem, dyn_nodes, lam, b.span, b.local)
    if lam_nodes is not None and dyn_extra is not None and lam_extra is not None and np.any(lam_extra):
        H += second_order_term(problem, dyn_extra, lam_extra, torque.extra_span, torque.extra_beta)
    if getattr(problem, "smoothing", None) is not None:  # ½∫ q̇ᵀW_v q̇ + q̈ᵀW_a q̈: constant
        H += objective_scale * problem.smoothing.hessian
    return H

