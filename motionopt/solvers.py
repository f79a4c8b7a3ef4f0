"""Descent methods of the paper (section 3) on a :class:`~motionopt.problem.MotionProblem`:
steepest descent, BFGS, modified Newton, and the BFGS→Newton hybrid of its conclusion.

All stop when ‖∇J‖ < ``tol`` (the paper uses 1e-2) or after ``max_iter`` iterations,
and return a :class:`SolveResult` shaped like scipy's ``OptimizeResult``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import scipy.linalg
from scipy.optimize import OptimizeResult
from threadpoolctl import threadpool_limits

from .exceptions import MotionoptError
from .linesearch import LINE_SEARCHES, search
from .problem import MotionProblem

__all__ = ["METHODS", "SolveResult", "newton_direction", "solve", "to_banded"]

METHODS = ("newton", "bfgs", "steepest", "hybrid")

# status codes, one message each
CONVERGED, MAX_ITER, LINE_SEARCH_FAILED, NOT_FINITE, INTERRUPTED = 0, 1, 2, 3, 4


class SolveResult(OptimizeResult):
    """Result of :func:`solve`.

    Attributes (scipy's): ``x, fun, jac, success, status, message, nit, nfev, njev, nhev``.
    Ours: ``grad_norm`` (‖∇J‖ at x), ``method``, ``line_search``, ``tol``, ``time`` [s],
    ``interrupted``, ``history`` (dict of per-iteration lists, iteration 0 is the start:
    ``iteration, fun, grad_norm, step, time, method`` and ``hessian_modified``, whether the
    Newton step of that iteration had to modify an indefinite Hessian), ``problem``; and the method
    :meth:`control_points` ``(m, nv)``.
    """

    def control_points(self) -> np.ndarray:
        return self.problem.control_points(self.x)

    def sample(self, t=200):
        """The optimized motion at times t, a :class:`~motionopt.problem.Trajectory`."""
        return self.problem.sample(self.x, t)

    def save(self, path) -> None:
        """Write ``path`` (JSON) and the sampled trajectory beside it; see :mod:`motionopt.results`."""
        from .results import save_result  # results sits downstream of solvers

        save_result(self, path)


def to_banded(H: np.ndarray, bandwidth: int) -> np.ndarray:
    """Lower band storage ``(bandwidth + 1, n)`` of a symmetric matrix: ``ab[k, j] = H[j + k, j]``."""
    n = H.shape[0]
    ab = np.zeros((bandwidth + 1, n))
    for k in range(min(bandwidth, n - 1) + 1):
        ab[k, : n - k] = np.diagonal(H, -k)
    return ab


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
    ab = to_banded(H, bw)
    try:
        c = scipy.linalg.cholesky_banded(ab, lower=True, check_finite=False)
        if np.all(np.isfinite(c)) and np.min(c[0]) > 1e-12 * max(1.0, np.max(c[0])):
            return -scipy.linalg.cho_solve_banded((c, True), g, check_finite=False), False
    except np.linalg.LinAlgError:
        pass
    w, U = np.linalg.eigh(H)
    scale = float(np.max(np.abs(w))) if w.size else 1.0
    w = np.maximum(np.abs(w), max(1e-6 * scale, np.finfo(float).tiny))
    return -U @ ((U.T @ g) / w), True


class _Run:
    """Book-keeping shared by the methods: counts, history, best iterate, stopping."""

    def __init__(self, problem: MotionProblem, method: str, tol: float, callback):
        self.problem, self.method, self.tol, self.callback = problem, method, tol, callback
        self.t0 = time.perf_counter()
        self.counts0 = (problem.nfev, problem.ngev, problem.nhev)
        self.history: dict[str, list] = {
            k: [] for k in ("iteration", "fun", "grad_norm", "step", "time", "method", "hessian_modified")
        }
        self.x = self.f = self.g = None

    def record(self, x, f, g, step, submethod, modified=False):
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

    def result(self, status: int, message: str, line_search: str) -> SolveResult:
        p = self.problem
        nf, ng, nh = self.counts0
        return SolveResult(
            x=self.x,
            fun=self.f,
            jac=self.g,
            grad_norm=float(np.linalg.norm(self.g)),
            success=status == CONVERGED,
            status=status,
            message=message,
            nit=len(self.history["fun"]) - 1,
            nfev=p.nfev - nf,
            njev=p.ngev - ng,
            nhev=p.nhev - nh,
            method=self.method,
            line_search=line_search,
            tol=self.tol,
            time=time.perf_counter() - self.t0,
            interrupted=status == INTERRUPTED,
            history=self.history,
            problem=p,
        )


def solve(
    problem: MotionProblem,
    method: str = "newton",
    *,
    tol: float = 1e-2,
    max_iter: int | None = None,
    line_search: str | None = None,
    x0: np.ndarray | None = None,
    callback: Callable[[dict], None] | None = None,
    switch_ratio: float = 1e-2,
) -> SolveResult:
    """Minimize J over the free control points of ``problem``.

    Args:
        method: ``"newton"`` (modified Newton, exact Hessian, see
            :func:`newton_direction`), ``"bfgs"`` (BFGS inverse-Hessian update),
            ``"steepest"`` (steepest descent), ``"hybrid"`` (BFGS until
            ‖g‖ ≤ ``switch_ratio``·‖g₀‖, then modified Newton).
        tol: stop when ‖∇J‖ < tol.
        max_iter: iteration cap (default 200 for newton/hybrid, 1000 for bfgs, 5000 for steepest).
        line_search: ``"exact"`` (the paper's argmin α) or ``"wolfe"`` (strong Wolfe,
            the default: on both shipped problems it needs 2–12× fewer J evaluations
            and less wall time for every method; ``scripts/compare_line_searches.py``).
        x0: start (default ``problem.initial_guess()``).
        callback: called after every iteration with that iteration's history entry.

    Returns:
        :class:`SolveResult`. Ctrl-C during the run returns the best iterate with
        ``status = 4`` (interrupted) instead of raising.

    BLAS runs single-threaded during the solve (:mod:`threadpoolctl`): the matrices are
    small, and on a busy 2-core machine threaded OpenBLAS made a 7-dof Newton solve 3×
    slower (0.56 s against 0.17 s).
    """
    if method not in METHODS:
        raise MotionoptError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if line_search is None:
        line_search = "wolfe"
    if line_search not in LINE_SEARCHES:
        raise MotionoptError(f"unknown line search {line_search!r}; choose one of {', '.join(LINE_SEARCHES)}")
    if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol > 0):
        raise MotionoptError(f"tol must be a positive number, got {tol!r}")
    if max_iter is None:
        max_iter = {"newton": 200, "hybrid": 200, "bfgs": 1000, "steepest": 5000}[method]
    if not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise MotionoptError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    x = problem.initial_guess() if x0 is None else np.asarray(x0, dtype=float).copy()
    if x.shape != (problem.size,):
        raise MotionoptError(f"x0 must have shape ({problem.size},), got {x.shape}")
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(problem, method, tol, max_iter, line_search, x, callback, switch_ratio)


def _solve(problem, method, tol, max_iter, line_search, x, callback, switch_ratio) -> SolveResult:
    run = _Run(problem, method, tol, callback)
    with np.errstate(all="ignore"):
        f, g = problem.cost_and_gradient(x)
    if not (np.isfinite(f) and np.all(np.isfinite(g))):
        run.x, run.f, run.g = x, f, g
        run.history["fun"].append(float(f))
        return run.result(NOT_FINITE, "J or its gradient is not finite at the initial guess", line_search)
    run.record(x, f, g, 0.0, method if method != "hybrid" else "bfgs")
    try:
        status, message = _iterate(run, method, line_search, max_iter, switch_ratio)
    except KeyboardInterrupt:
        status, message = INTERRUPTED, "interrupted; the best iterate so far is returned"
    return run.result(status, message, line_search)


def _iterate(run: _Run, method: str, line_search: str, max_iter: int, switch_ratio: float) -> tuple[int, str]:
    p = run.problem
    x, f, g = run.x, run.f, run.g
    g0_norm = np.linalg.norm(g)
    Hinv = None  # BFGS inverse-Hessian approximation
    sub = "bfgs" if method == "hybrid" else method
    alpha_prev = 1.0
    for it in range(max_iter):
        gnorm = np.linalg.norm(g)
        if gnorm < run.tol:
            return CONVERGED, f"converged: ‖g‖ = {gnorm:.3g} < tol = {run.tol:g}"
        if method == "hybrid" and sub == "bfgs" and gnorm <= switch_ratio * g0_norm:
            sub = "newton"
        modified = False
        if sub == "steepest":
            d = -g
            alpha0 = alpha_prev * 2.0 if it else 1.0 / max(gnorm, 1e-12)
        elif sub == "bfgs":
            if Hinv is None:
                Hinv = np.eye(g.size) / max(gnorm, 1.0)
            d = -Hinv @ g
            alpha0 = 1.0
        else:  # newton
            with np.errstate(all="ignore"):
                H = p.hessian(x)
            if not np.all(np.isfinite(H)):
                return NOT_FINITE, f"the Hessian is not finite at iteration {it}; stopped at the last finite iterate"
            d, modified = newton_direction(H, g, p.hessian_bandwidth)
            alpha0 = 1.0
        if not g @ d < 0:  # not a descent direction (BFGS after a bad update): restart
            d, Hinv = -g, None
            alpha0 = 1.0 / max(gnorm, 1e-12)
        ls = search(line_search, p.cost, p.gradient, x, d, f, g, alpha0, c2=0.1 if sub == "steepest" else 0.9)
        if not ls.success:
            return LINE_SEARCH_FAILED, (
                f"the line search could not decrease J at iteration {it} (‖g‖ = {gnorm:.3g}); "
                "the best iterate is returned"
            )
        x_new = x + ls.alpha * d
        with np.errstate(all="ignore"):
            g_new = ls.grad if ls.grad is not None else p.gradient(x_new)
        if not np.all(np.isfinite(g_new)):
            return NOT_FINITE, f"the gradient is not finite at iteration {it + 1}; stopped at the last finite iterate"
        if sub == "bfgs":
            s, y = x_new - x, g_new - g
            sy = float(s @ y)
            if sy > 1e-10 * np.linalg.norm(s) * np.linalg.norm(y):
                if it == 0 or Hinv is None:
                    Hinv = np.eye(g.size) * sy / float(y @ y)
                rho = 1.0 / sy
                Hy = Hinv @ y
                # H⁺ = (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ
                Hinv = Hinv - rho * (np.outer(s, Hy) + np.outer(Hy, s)) + (rho * rho * (y @ Hy) + rho) * np.outer(s, s)
        alpha_prev = ls.alpha
        x, f, g = x_new, ls.fun, g_new
        run.record(x, f, g, ls.alpha, sub, modified)
    gnorm = np.linalg.norm(g)
    if gnorm < run.tol:
        return CONVERGED, f"converged: ‖g‖ = {gnorm:.3g} < tol = {run.tol:g}"
    return MAX_ITER, f"stopped at max_iter = {max_iter} with ‖g‖ = {gnorm:.3g} ≥ tol = {run.tol:g}"
