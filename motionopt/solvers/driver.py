"""The descent loop the methods share: directions from a method, a line search, the
stopping rule, the history and the best iterate (paper, section 3).

A method is a :class:`Direction`: it proposes a search direction d and a first trial step
α₀ at the current iterate and learns from the accepted step. The loop is the same for all:
stop by the options' rule (:mod:`motionopt.stopping`); restart from −g where d is not a
descent direction; search along d; stop with the last finite iterate where the search fails
or the gradient is not finite.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..spec import WOLFE_C2, SolverOptions
from .linesearch import search
from .objective import Objective
from .result import (
    CONVERGED,
    INTERRUPTED,
    LINE_SEARCH_FAILED,
    MAX_ITER,
    NOT_FINITE,
    SolveResult,
    status_message,
)

__all__ = ["Direction", "Stop", "run"]


class Stop(Exception):  # noqa: N818 (a control-flow signal, not an error)
    """Raised by a method to end the run with ``status`` and ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


class Direction:
    """A descent method: override :meth:`direction` (and :meth:`update`, :meth:`restart`).

    ``name`` is what the history records for an iteration (the hybrid changes it);
    ``c2`` the curvature constant of the strong Wolfe search for its steps.
    """

    name = ""
    c2 = WOLFE_C2

    def start(self, f: float, g: np.ndarray) -> None:
        """Called once with J and ∇J at the initial guess."""

    def direction(self, it: int, x: np.ndarray, g: np.ndarray, gnorm: float) -> tuple[np.ndarray, float, bool]:
        """``(d, alpha0, hessian_modified)`` at iterate ``it``; may raise :class:`Stop`."""
        raise NotImplementedError

    def restart(self) -> None:
        """d was not a descent direction and is replaced by −g: forget curvature information."""

    def update(self, it: int, s: np.ndarray, y: np.ndarray, alpha: float) -> None:
        """After the accepted step s = x⁺ − x with y = g⁺ − g and step length α."""


class _Run:
    """Book-keeping: history, best iterate, counts, the result."""

    def __init__(self, objective: Objective, method: str, options: SolverOptions, callback) -> None:
        self.objective, self.method, self.options, self.callback = objective, method, options, callback
        self.t0 = time.perf_counter()
        self.history: dict[str, list] = {
            k: [] for k in ("iteration", "fun", "grad_norm", "step", "time", "method", "hessian_modified")
        }
        self.x = self.f = self.g = None

    def start(self, x: np.ndarray) -> tuple[float, np.ndarray, SolveResult | None]:
        """J and its gradient at the start ``x`` ``(size,)``, and the ``NOT_FINITE`` result to
        return at once if either is not finite (else ``None``)."""
        with np.errstate(all="ignore"):
            f, g = self.objective.cost_and_gradient(x)
        if np.isfinite(f) and np.all(np.isfinite(g)):
            return f, g, None
        self.x, self.f, self.g = x, f, g
        self.history["fun"].append(float(f))
        message = status_message(NOT_FINITE, quantity="J or its gradient", where="the initial guess")
        return f, g, self.result(NOT_FINITE, message)

    def record(self, x, f, g, step, submethod, modified=False) -> None:
        self.x, self.f, self.g = x, f, g
        h = self.history
        h["iteration"].append(len(h["fun"]))
        h["fun"].append(float(f))
        h["grad_norm"].append(float(np.linalg.norm(g)))
        h["step"].append(float(step))
        h["time"].append(time.perf_counter() - self.t0)
        h["method"].append(submethod)
        h["hessian_modified"].append(bool(modified))
        if self.callback is not None:
            self.callback({k: v[-1] for k, v in h.items()})

    def result(self, status: int, message: str) -> SolveResult:
        o = self.options
        nfev, njev, nhev = self.objective.counts
        return SolveResult(
            x=self.x,
            fun=self.f,
            jac=self.g,
            grad_norm=float(np.linalg.norm(self.g)),
            success=status == CONVERGED,
            status=status,
            message=message,
            nit=len(self.history["fun"]) - 1,
            nfev=nfev,
            njev=njev,
            nhev=nhev,
            method=self.method,
            line_search=o.line_search,
            tol=o.tol,
            options=o,
            time=time.perf_counter() - self.t0,
            interrupted=status == INTERRUPTED,
            history=self.history,
            problem=self.objective.problem,
        )


def run(
    objective: Objective,
    method: Direction,
    options: SolverOptions,
    x: np.ndarray,
    callback: Callable[[dict], None] | None = None,
) -> SolveResult:
    """Minimize from ``x`` with the directions of ``method``; returns the result (Ctrl-C returns
    the best iterate with status ``INTERRUPTED``)."""
    r = _Run(objective, options.method, options, callback)
    f, g, failed = r.start(x)
    if failed is not None:
        return failed
    method.start(f, g)
    r.record(x, f, g, 0.0, method.name)
    try:
        status, message = _iterate(r, method, options.iteration_cap)
    except KeyboardInterrupt:
        status, message = INTERRUPTED, status_message(INTERRUPTED)
    return r.result(status, message)


def _iterate(r: _Run, method: Direction, max_iter: int) -> tuple[int, str]:
    obj, line_search = r.objective, r.options.line_search
    x, f, g = r.x, r.f, r.g
    rule = r.options.stopping_rule(f)
    for it in range(max_iter):
        gnorm = np.linalg.norm(g)
        if rule.met(f, g):
            return CONVERGED, rule.describe(f, g)
        try:
            d, alpha0, modified = method.direction(it, x, g, gnorm)
        except Stop as stop:
            return stop.status, stop.message
        if not g @ d < 0:  # not a descent direction (BFGS after a bad update): restart
            d = -g
            method.restart()
            alpha0 = 1.0 / max(gnorm, 1e-12)
        ls = search(line_search, obj.cost, obj.gradient, x, d, f, g, alpha0, c2=method.c2)
        if not ls.success:
            return LINE_SEARCH_FAILED, status_message(LINE_SEARCH_FAILED, it=it, gnorm=gnorm)
        x_new = x + ls.alpha * d
        with np.errstate(all="ignore"):
            g_new = ls.grad if ls.grad is not None else obj.gradient(x_new)
        if not np.all(np.isfinite(g_new)):
            where = f"iteration {it + 1}; stopped at the last finite iterate"
            return NOT_FINITE, status_message(NOT_FINITE, quantity="the gradient", where=where)
        method.update(it, x_new - x, g_new - g, ls.alpha)
        x, f, g = x_new, ls.fun, g_new
        r.record(x, f, g, ls.alpha, method.name, modified)
    if rule.met(f, g):
        return CONVERGED, rule.describe(f, g)
    return MAX_ITER, f"stopped at max_iter = {max_iter} with {rule.not_met(f, g)}"
