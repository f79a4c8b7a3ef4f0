"""Clamped uniform B-spline joint trajectories q(t) = Σ_i B_i(t) p_i (paper, eq. 12),
their time derivatives, and Gauss–Legendre quadrature nodes on the knot spans.

Control points are ``P: (m, nv)``; basis matrices are ``(N, m)`` (time samples first).
The basis comes from :class:`scipy.interpolate.BSpline`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline

__all__ = ["SplineBasis"]


@dataclass
class SplineBasis:
    """Basis of a clamped B-spline of ``degree`` with ``m`` control points on [0, tf].

    Attributes:
        knots: ``(m + degree + 1,)`` clamped uniform knot vector [s].
        nodes: ``(N,)`` Gauss–Legendre nodes [s], ``N = spans · quadrature``, span-major.
        node_weights: ``(N,)`` quadrature weights [s]; Σ w f(t_k) ≈ ∫₀^tf f dt.
        span: ``(N,)`` index s of the knot span of each node; it touches control points s … s+degree.
        B, dB, ddB: ``(N, m)`` basis and its first and second time derivatives at the nodes
            [1, 1/s, 1/s²].
        local: ``(3, N, degree + 1)`` the nonzero columns of (B, dB, ddB) at each node.
    """

    m: int
    degree: int
    tf: float
    quadrature: int
    knots: np.ndarray = field(init=False)
    nodes: np.ndarray = field(init=False)
    node_weights: np.ndarray = field(init=False)
    span: np.ndarray = field(init=False)
    B: np.ndarray = field(init=False)
    dB: np.ndarray = field(init=False)
    ddB: np.ndarray = field(init=False)
    local: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        d, m = self.degree, self.m
        interior = np.linspace(0.0, self.tf, m - d + 1)
        self.knots = np.concatenate((np.zeros(d), interior, np.full(d, self.tf)))
        self._spline = BSpline(self.knots, np.eye(m), d, extrapolate=False)
        x, w = np.polynomial.legendre.leggauss(self.quadrature)
        a, b = interior[:-1, None], interior[1:, None]
        self.nodes = (0.5 * (b - a) * x + 0.5 * (a + b)).ravel()
        self.node_weights = (0.5 * (b - a) * w).ravel()
        self.span = np.repeat(np.arange(self.spans), self.quadrature)
        self.B, self.dB, self.ddB = self.evaluate(self.nodes)
        cols = self.span[:, None] + np.arange(d + 1)
        rows = np.arange(self.nodes.size)[:, None]
        self.local = np.stack([M[rows, cols] for M in (self.B, self.dB, self.ddB)])

    @property
    def spans(self) -> int:
        """Number of knot spans, ``m − degree``."""
        return self.m - self.degree

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Basis and its first two derivatives at times ``t: (T,)`` in [0, tf], each ``(T, m)``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.tf)
        out = []
        for nu in range(3):
            if nu > self.degree:
                out.append(np.zeros((t.size, self.m)))
            else:
                spline = self._spline if nu == 0 else self._spline.derivative(nu)
                out.append(np.nan_to_num(spline(t)))
        return out[0], out[1], out[2]
