"""The counted, cached view of a problem that one solve uses (like scipy's ``ScalarFunction``).

:class:`~motionopt.problem.MotionProblem` holds no solve state; an :class:`Objective` is made
per run. It keeps the evaluation at the last x, so J, ∇J and ∇²J at one x share the states
and the dynamics, and counts the calls: ``nfev`` (J), ``njev`` (∇J), ``nhev`` (∇²J).
"""

from __future__ import annotations

import numpy as np

from ..evaluation import ProblemEvaluation
from ..problem import MotionProblem

__all__ = ["Objective"]


class Objective:
    """Counted J, ∇J, ∇²J of ``problem``, sharing one :class:`ProblemEvaluation` per x."""

    def __init__(self, problem: MotionProblem) -> None:
        self.problem = problem
        self.nfev = self.njev = self.nhev = 0
        # set by a method that asks for the Hessian wherever it asked for the gradient (Newton):
        # the gradient then comes from the Hessian's kernel pass (ProblemEvaluation.prepare_hessian)
        self.hessian_follows = False
        self._key: bytes | None = None
        self._evaluation: ProblemEvaluation | None = None

    def evaluation(self, x: np.ndarray) -> ProblemEvaluation:
        """The evaluation at x (recomputed only when x differs from the last one, bit for bit)."""
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._key or self._evaluation is None:
            self._evaluation, self._key = self.problem.evaluate(x), key
        return self._evaluation

    def cost(self, x: np.ndarray) -> float:
        """J(x); counts one J evaluation."""
        self.nfev += 1
        return self.evaluation(x).cost

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """∇J(x) ``(size,)``; counts one gradient evaluation."""
        self.njev += 1
        evaluation = self.evaluation(x)
        if self.hessian_follows:
            evaluation.prepare_hessian()
        return evaluation.gradient

    def cost_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(J, ∇J) at x; counts one of each."""
        return self.cost(x), self.gradient(x)

    def hessian(self, x: np.ndarray) -> np.ndarray:
        """∇²J(x) ``(size, size)``; counts one Hessian evaluation."""
        self.nhev += 1
        return self.evaluation(x).hessian

    @property
    def counts(self) -> tuple[int, int, int]:
        """(nfev, njev, nhev) so far."""
        return self.nfev, self.njev, self.nhev
