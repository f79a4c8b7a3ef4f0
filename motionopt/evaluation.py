"""J, its gradient (eq. 13) and Hessian (eq. 14) at one x of a
:class:`~motionopt.problem.MotionProblem`, sharing the states at the quadrature nodes and
the dynamics between them (the optimizer asks for value, gradient and Hessian at one x).
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from . import kernels
from .dynamics import DynamicsEvaluation

if TYPE_CHECKING:
    from .problem import MotionProblem

__all__ = ["ProblemEvaluation"]


class ProblemEvaluation:
    """J, ∇J and ∇²J of a problem at one x, sharing the states and the dynamics.

    Attributes (computed on first use):
        q, v, a: ``(N, nv)`` states at the quadrature nodes [rad, rad/s, rad/s²].
        dynamics: :class:`~motionopt.dynamics.DynamicsEvaluation` at the nodes, or ``None``
            where the trajectory itself overflows (an absurd trial step): J is then +∞ and
            its derivatives NaN, which the solvers reject.
        cost, gradient ``(size,)``, hessian ``(size, size)``.
    """

    def __init__(self, problem: MotionProblem, x: np.ndarray) -> None:
        self.problem = problem
        self.x = np.array(x, dtype=float)
        self.q, self.v, self.a = problem._states(self.x)

    @cached_property
    def dynamics(self) -> DynamicsEvaluation | None:
        if not (np.isfinite(self.q).all() and np.isfinite(self.v).all() and np.isfinite(self.a).all()):
            return None
        return DynamicsEvaluation.of_checked(self.problem.robot, self.q, self.v, self.a)

    def _lam(self, tau: np.ndarray) -> np.ndarray:
        """λ_k = w_k W τ_k ``(N, nv)``: the weights of eq. (13) and of eq. (14)'s second term."""
        p = self.problem
        return p.basis.node_weights[:, None] * p.weights * tau

    @cached_property
    def cost(self) -> float:
        """J ≈ ½ Σ_k w_k τ_kᵀ W τ_k."""
        dyn = self.dynamics
        if dyn is None:
            return np.inf
        tau = dyn.tau
        p = self.problem
        J = float(0.5 * np.einsum("k,ki,ki->", p.basis.node_weights, tau * p.weights, tau))
        return J + p.smoothing.cost(self.v, self.a) if p.smoothing is not None else J

    @cached_property
    def gradient(self) -> np.ndarray:
        """Eq. (13): ∫ τᵀ W ∂τ/∂P dt through B, Ḃ, B̈."""
        p = self.problem
        dyn = self.dynamics
        if dyn is None:
            return np.full(p.size, np.nan)
        n = p.nv
        G = dyn.vjp(self._lam(dyn.tau))  # (N, 3n): τᵀW ∂τ/∂(q, v, a), reverse mode with numba
        b = p.basis
        gP = b.B.T @ G[:, :n] + b.dB.T @ G[:, n : 2 * n] + b.ddB.T @ G[:, 2 * n :]
        if p.smoothing is not None:
            gP = gP + p.smoothing.gradient_points(self.v, self.a)
        return gP[p.free].ravel()

    @cached_property
    def contraction(self):
        """Σ_i λ_i ∂²τ_i at the nodes, λ = w_k W τ_k (:class:`~motionopt.dynamics.SecondOrderContraction`;
        with numba computed together with ∂τ)."""
        return self.dynamics.contraction(self._lam(self.dynamics.tau))

    def prepare_hessian(self) -> None:
        """For a caller that will ask for the Hessian at this x (Newton): with the compiled
        kernels, compute ∂τ (and the λ-contraction of the exact Hessian) now, in their one pass,
        so that the gradient takes λᵀ ∂τ from ∂τ instead of a separate reverse-mode pass
        (one kernel call of three per Newton iteration saved)."""
        dyn = self.dynamics
        if dyn is None or dyn.backend != "numba" or "gradient" in self.__dict__:
            return
        if self.problem.hessian_kind == "exact":
            self.contraction  # noqa: B018
        else:
            dyn.dtau  # noqa: B018

    @cached_property
    def hessian(self) -> np.ndarray:
        """Eq. (14), assembled from span blocks: the first term ∫ ∂τᵀ/∂P W ∂τ/∂P dt (positive
        semidefinite), plus, for ``hessian="exact"``, ∫ Σ_i λ_i ∂²τ_i/∂P² dt."""
        p = self.problem
        dyn = self.dynamics
        if dyn is None:
            return np.full((p.size, p.size), np.nan)
        n, d = p.nv, p.degree
        b = p.basis
        spans, Q = b.spans, b.quadrature
        beta = b.local  # (3, N, d+1): B, Ḃ, B̈ on the active control points
        exact = p.hessian_kind == "exact"
        s = self.contraction if exact else None  # with numba, computes ∂τ in the same pass
        if dyn.backend == "numba":  # the same assembly, compiled
            blocks = (s.qq, s.vv, s.qv, s.aq) if exact else None
            H = kernels.banded_hessian(dyn.dtau, b.local, b.node_weights, p.weights, blocks, p.m, Q)
            idx = (p.free[:, None] * n + np.arange(n)).ravel()
            H = H[np.ix_(idx, idx)]
            return H + p.smoothing.hessian if p.smoothing is not None else H
        # ∂τ/∂P on the active points: T[k, i, c, j] = Σ_x ∂τ_i/∂x_j β_x[k, c]
        dx = dyn.dtau.reshape(-1, n, 3, n)
        T = np.einsum("kixj,xkc->kicj", dx, beta).reshape(spans, Q * n, (d + 1) * n)
        TW = T * (b.node_weights.reshape(spans, Q, 1) * p.weights).reshape(spans, Q * n, 1)
        H_span = np.swapaxes(TW, 1, 2) @ T  # first term of eq. (14), (spans, (d+1)n, (d+1)n)
        if exact:
            z = np.zeros_like(s.qq)
            # Σ_i λ_i ∂²τ_i/∂x∂y for x, y ∈ (q, v, a); blocks [x][y][k, j, l]
            blocks = np.array(
                [
                    [s.qq, s.qv, np.swapaxes(s.aq, 1, 2)],
                    [np.swapaxes(s.qv, 1, 2), s.vv, z],
                    [s.aq, z, z],
                ]
            )  # (3, 3, N, n, n)
            second = np.einsum("xkc,ykd,xykjl->kcjdl", beta, beta, blocks, optimize=True)
            H_span += second.reshape(spans, Q, (d + 1) * n, (d + 1) * n).sum(axis=1)
        H = np.zeros((p.m * n, p.m * n))
        w = (d + 1) * n
        for s_idx in range(spans):
            H[s_idx * n : s_idx * n + w, s_idx * n : s_idx * n + w] += H_span[s_idx]
        idx = (p.free[:, None] * n + np.arange(n)).ravel()
        H = H[np.ix_(idx, idx)]
        return H + p.smoothing.hessian if p.smoothing is not None else H
