"""Cost terms beside the torque: ½ ∫ q̇ᵀ W_v q̇ + q̈ᵀ W_a q̈ dt, to damp a light joint without
touching its limits. Quadratic in the control points, so the gradient is linear and the Hessian
constant (and block-banded like eq. 14's):

    J_s = ½ Σ_k w_k (q̇_kᵀ W_v q̇_k + q̈_kᵀ W_a q̈_k),   q̇_k = Ḃ_k P,  q̈_k = B̈_k P

on the Gauss–Legendre nodes, which is exact: q̇², q̈² are polynomials of degree ≤ 2d − 2 on each
knot span, and Q nodes integrate degree 2Q − 1 exactly (Q = 10 by default).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Smoothing", "optional_weights"]


@dataclass(eq=False)
class Smoothing:
    """The velocity and acceleration terms of a problem.

    Attributes:
        velocity, acceleration: ``(nv,)`` diagonals of W_v [N²·m²·s²/rad²…], W_a (zeros for none).
        hessian: ``(size, size)`` the constant ∂²J_s/∂x² on the free control points.
    """

    problem: object
    velocity: np.ndarray
    acceleration: np.ndarray
    hessian: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        p, b = self.problem, self.problem.basis
        w = b.node_weights
        n = p.nv
        Mv = b.dB.T @ (w[:, None] * b.dB)  # (m, m)
        Ma = b.ddB.T @ (w[:, None] * b.ddB)
        full = np.zeros((p.m, n, p.m, n))
        for j in range(n):  # joint j couples only with itself
            full[:, j, :, j] = self.velocity[j] * Mv + self.acceleration[j] * Ma
        full = full.reshape(p.m * n, p.m * n)
        free = (p.free[:, None] * n + np.arange(n)).ravel()
        self.hessian = full[np.ix_(free, free)]

    def cost(self, v: np.ndarray, a: np.ndarray) -> float:
        """J_s from the node velocities and accelerations ``(N, nv)``."""
        w = self.problem.basis.node_weights
        Jv = np.einsum("k,kj,j,kj->", w, v, self.velocity, v)
        Ja = np.einsum("k,kj,j,kj->", w, a, self.acceleration, a)
        return float(0.5 * (Jv + Ja))

    def gradient_points(self, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """∂J_s/∂P ``(m, nv)`` on all control points."""
        b = self.problem.basis
        w = b.node_weights[:, None]
        return b.dB.T @ (w * self.velocity * v) + b.ddB.T @ (w * self.acceleration * a)


def optional_weights(name: str, value, n: int, vector) -> np.ndarray | None:
    """An optional ``(nv,)`` non-negative weight vector (a number: the same for every joint);
    ``vector`` is the problem's checker of an nv-vector (shape, finiteness)."""
    if value is None:
        return None
    w = vector(name, value, n)
    if np.any(w < 0):
        from .exceptions import MotionoptError

        raise MotionoptError(f"{name} must be non-negative, got {w.tolist()}")
    return w
