"""Steepest descent (paper, section 3): d = −∇J.

The first trial step is 1/‖g‖ (a unit move in x), later ones twice the last accepted step;
the strong Wolfe search uses the tight curvature constant c2 = 0.1, as for gradient methods
(Nocedal & Wright §3.1). It zig-zags, as the paper shows.
"""

from __future__ import annotations

import numpy as np

from ..spec import WOLFE_C2_STEEPEST
from .driver import Direction

__all__ = ["Steepest"]


class Steepest(Direction):
    name = "steepest"
    c2 = WOLFE_C2_STEEPEST

    def __init__(self) -> None:
        self.alpha_prev = 1.0

    def direction(self, it: int, x: np.ndarray, g: np.ndarray, gnorm: float) -> tuple[np.ndarray, float, bool]:
        alpha0 = self.alpha_prev * 2.0 if it else 1.0 / max(gnorm, 1e-12)
        return -g, alpha0, False

    def update(self, it: int, s: np.ndarray, y: np.ndarray, alpha: float) -> None:
        self.alpha_prev = alpha
