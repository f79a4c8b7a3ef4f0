"""Modified Newton (paper, section 3): the exact Hessian of eq. (14), made positive definite
where it is not, and the step d = −H̃⁻¹ ∇J with a unit first trial step.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg

from ..spec import WOLFE_C2
from .driver import Direction, Stop
from .objective import Objective
from .result import NOT_FINITE, status_message

__all__ = ["Newton", "banded_cholesky", "newton_direction", "to_banded"]


@functools.lru_cache(maxsize=32)
def _band_index(n: int, bandwidth: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices into an ``(n, n)`` matrix of the lower band storage's entries, and where they go."""
    k, j = np.divmod(np.arange((bandwidth + 1) * n), n)
    inside = j + k < n
    return ((j + k) * n + j)[inside], np.flatnonzero(inside)


def to_banded(H: np.ndarray, bandwidth: int) -> np.ndarray:
    """Lower band storage ``(bandwidth + 1, n)`` of a symmetric matrix: ``ab[k, j] = H[j + k, j]``
    (zero below the matrix's end)."""
    n = H.shape[0]
    source, target = _band_index(n, min(bandwidth, n - 1))
    ab = np.zeros((bandwidth + 1, n))
    ab.reshape(-1)[target] = np.ascontiguousarray(H).reshape(-1)[source]
    return ab


def banded_cholesky(ab: np.ndarray) -> np.ndarray | None:
    """The lower banded Cholesky factor of the matrix in lower band storage ``ab``
    (:func:`to_banded`), or ``None`` where it is not numerically positive definite (the
    factorization fails, or a pivot is below 1e-12 of the largest)."""
    try:
        c = scipy.linalg.cholesky_banded(ab, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    if np.all(np.isfinite(c)) and np.min(c[0]) > 1e-12 * max(1.0, np.max(c[0])):
        return c
    return None


def newton_direction(H: np.ndarray, g: np.ndarray, bandwidth: int | None = None) -> tuple[np.ndarray, bool]:
    """The modified Newton step d = −H̃⁻¹ g and whether H had to be modified.

    Where H is positive definite, H̃ = H and the step comes from a banded Cholesky
    factorization (O(size · bandwidth²)): pure Newton, quadratic convergence near a
    minimum. Where it is not (the factorization fails), H̃ = U diag(max(|λ_i|, δ)) Uᵀ
    from the eigendecomposition H = U diag(λ) Uᵀ, with δ = 1e-6 · max|λ| (Nocedal &
    Wright §3.4; "saddle-free" Newton): negative curvature is flipped rather than
    shifted away, so the step keeps its scale along every eigenvector. Measured on the
    7-dof example: 14 iterations to ‖g‖ < 1e-6, against 36 with Cholesky plus a
    multiple of the identity (Nocedal & Wright Alg. 3.3), whose shift shortens every step
    while the Hessian is indefinite (most iterations far from the minimum).

    Args:
        H: symmetric ``(size, size)``; g: ``(size,)``.
        bandwidth: nonzero sub-diagonals of H (default dense).
    """
    size = H.shape[0]
    bw = size - 1 if bandwidth is None else min(bandwidth, size - 1)
    c = banded_cholesky(to_banded(H, bw))
    if c is not None:
        return -scipy.linalg.cho_solve_banded((c, True), g, check_finite=False), False
    w, U = np.linalg.eigh(H)
    scale = float(np.max(np.abs(w))) if w.size else 1.0
    w = np.maximum(np.abs(w), max(1e-6 * scale, np.finfo(float).tiny))
    return -U @ ((U.T @ g) / w), True


class Newton(Direction):
    name = "newton"
    c2 = WOLFE_C2

    def __init__(self, objective: Objective) -> None:
        self.objective = objective

    def direction(self, it: int, x: np.ndarray, g: np.ndarray, gnorm: float) -> tuple[np.ndarray, float, bool]:
        self.objective.hessian_follows = True  # from now on (a hybrid switches here)
        with np.errstate(all="ignore"):
            H = self.objective.hessian(x)
        if not np.all(np.isfinite(H)):
            where = f"iteration {it}; stopped at the last finite iterate"
            raise Stop(NOT_FINITE, status_message(NOT_FINITE, quantity="the Hessian", where=where))
        d, modified = newton_direction(H, g, self.objective.problem.hessian_bandwidth)
        return d, 1.0, modified
