"""BFGS (paper, section 3), by its inverse-Hessian update (Nocedal & Wright eq. 6.17):

    H⁺ = (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ,   ρ = 1 / (yᵀ s)

with s = x⁺ − x, y = ∇J⁺ − ∇J. (The paper prints the DFP form of the update under the BFGS
name.) The first H is I / max(‖g₀‖, 1), rescaled to (yᵀs / yᵀy) I after the first step
(Nocedal & Wright eq. 6.20); an update is skipped where yᵀs ≤ 1e-10 ‖s‖ ‖y‖ (no positive
curvature along s), and H is forgotten where −H g is not a descent direction.
"""

from __future__ import annotations

import numpy as np

from ..spec import WOLFE_C2
from .driver import Direction

__all__ = ["Bfgs", "bfgs_update"]


def bfgs_update(Hinv: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The BFGS inverse-Hessian update H⁺ of ``Hinv`` ``(n, n)`` for ``s, y`` ``(n,)`` (needs yᵀs > 0)."""
    rho = 1.0 / float(s @ y)
    Hy = Hinv @ y
    return Hinv - rho * (np.outer(s, Hy) + np.outer(Hy, s)) + (rho * rho * (y @ Hy) + rho) * np.outer(s, s)


class Bfgs(Direction):
    name = "bfgs"
    c2 = WOLFE_C2

    def __init__(self) -> None:
        self.Hinv: np.ndarray | None = None  # the inverse-Hessian approximation

    def direction(self, it: int, x: np.ndarray, g: np.ndarray, gnorm: float) -> tuple[np.ndarray, float, bool]:
        if self.Hinv is None:
            self.Hinv = np.eye(g.size) / max(gnorm, 1.0)
        return -self.Hinv @ g, 1.0, False

    def restart(self) -> None:
        self.Hinv = None

    def update(self, it: int, s: np.ndarray, y: np.ndarray, alpha: float) -> None:
        sy = float(s @ y)
        if sy > 1e-10 * np.linalg.norm(s) * np.linalg.norm(y):
            if it == 0 or self.Hinv is None:
                self.Hinv = np.eye(s.size) * sy / float(y @ y)
            self.Hinv = bfgs_update(self.Hinv, s, y)
