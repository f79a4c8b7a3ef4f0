"""The hybrid of the paper's conclusion: BFGS while far from the minimum (cheap iterations),
modified Newton once ‖∇J‖ ≤ ``switch_ratio``·‖∇J₀‖ (quadratic convergence near it)."""

from __future__ import annotations

import numpy as np

from .bfgs import Bfgs
from .driver import Direction
from .newton import Newton
from .objective import Objective

__all__ = ["Hybrid"]


class Hybrid(Direction):
    def __init__(self, objective: Objective, switch_ratio: float) -> None:
        self.bfgs, self.newton = Bfgs(), Newton(objective)
        self.switch_ratio = switch_ratio
        self.current: Direction = self.bfgs
        self.g0_norm = np.inf

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.current.name

    @property
    def c2(self) -> float:  # type: ignore[override]
        return self.current.c2

    def start(self, f: float, g: np.ndarray) -> None:
        self.g0_norm = np.linalg.norm(g)

    def direction(self, it: int, x: np.ndarray, g: np.ndarray, gnorm: float) -> tuple[np.ndarray, float, bool]:
        if self.current is self.bfgs and gnorm <= self.switch_ratio * self.g0_norm:
            self.current = self.newton  # for good
        return self.current.direction(it, x, g, gnorm)

    def restart(self) -> None:
        self.current.restart()

    def update(self, it: int, s: np.ndarray, y: np.ndarray, alpha: float) -> None:
        self.current.update(it, s, y, alpha)
