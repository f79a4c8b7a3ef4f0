"""Descent methods of the paper (section 3) on a :class:`~motionopt.problem.MotionProblem`:
steepest descent, BFGS, modified Newton, and the BFGS→Newton hybrid of its conclusion.

All stop when ‖∇J‖ < ``tol`` (the paper uses 1e-2) or after ``max_iter`` iterations and
return a :class:`SolveResult` shaped like scipy's ``OptimizeResult``. One module per method
(:mod:`.steepest`, :mod:`.bfgs`, :mod:`.newton`, :mod:`.hybrid`), the loop they share
(:mod:`.driver`), the line searches (:mod:`.linesearch`), the counted objective of a run
(:mod:`.objective`) and the result with its status codes (:mod:`.result`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ..exceptions import MotionoptError
from ..problem import MotionProblem
from ..spec import METHODS, SolverOptions
from .bfgs import Bfgs
from .driver import Direction, run
from .hybrid import Hybrid
from .newton import Newton, newton_direction, to_banded
from .objective import Objective
from .result import SolveResult
from .steepest import Steepest

__all__ = ["METHODS", "Objective", "SolveResult", "SolverOptions", "newton_direction", "solve", "to_banded"]


def _direction(options: SolverOptions, objective: Objective) -> Direction:
    m = options.method
    if m == "steepest":
        return Steepest()
    if m == "bfgs":
        return Bfgs()
    if m == "newton":
        return Newton(objective)
    return Hybrid(objective, options.switch_ratio)


def solve(
    problem: MotionProblem,
    options: SolverOptions | str | None = None,
    *,
    x0: np.ndarray | None = None,
    callback: Callable[[dict], None] | None = None,
    **overrides: Any,
) -> SolveResult:
    """Minimize J over the free control points of ``problem``.

    Args:
        options: a :class:`~motionopt.spec.SolverOptions` (default ``SolverOptions()``: newton,
            tol 1e-2, the method's iteration cap, strong Wolfe line search), or a method name.
        x0: start (default ``problem.initial_guess()``).
        callback: called after every iteration with that iteration's history entry.
        **overrides: options to change, by name: ``method`` (``"newton"``: modified Newton,
            exact Hessian, see :func:`newton_direction`; ``"bfgs"``; ``"steepest"``;
            ``"hybrid"``: BFGS until ‖g‖ ≤ ``switch_ratio``·‖g₀‖, then Newton), ``tol``
            (stop when ‖∇J‖ < tol), ``max_iter`` (``None``: 200 for newton and hybrid, 1000
            for bfgs, 5000 for steepest), ``line_search`` (``"wolfe"``, strong Wolfe, or
            ``"exact"``, the paper's argmin α; on both shipped problems Wolfe needs 2–12× fewer
            J evaluations, ``scripts/compare_line_searches.py``), ``switch_ratio``.

    Returns:
        :class:`SolveResult`. Ctrl-C during the run returns the best iterate with
        ``status = 4`` (interrupted) instead of raising. The problem is not changed: the
        evaluation counts and the cache belong to the run (:class:`Objective`).

    BLAS runs single-threaded during the solve (:mod:`threadpoolctl`): the matrices are
    small, and on a busy 2-core machine threaded OpenBLAS made a 7-dof Newton solve 3×
    slower (0.56 s against 0.17 s).
    """
    if isinstance(options, str):
        overrides.setdefault("method", options)
        options = None
    if options is None:
        options = SolverOptions()
    elif not isinstance(options, SolverOptions):
        raise MotionoptError(f"options must be SolverOptions or a method name, got {type(options).__name__}")
    # an explicit None keeps the option (max_iter=None is the method's default either way)
    options = options.replace(**overrides)
    x = problem.initial_guess() if x0 is None else np.asarray(x0, dtype=float).copy()
    if x.shape != (problem.size,):
        raise MotionoptError(f"x0 must have shape ({problem.size},), got {x.shape}")
    objective = Objective(problem)
    with threadpool_limits(limits=1, user_api="blas"):
        return run(objective, _direction(options, objective), options, x, callback)
