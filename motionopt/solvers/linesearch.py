"""Line searches along a descent direction d from x: α > 0 with J(x + α d) < J(x).

- ``exact``: the paper's α = argmin_{α>0} J(x + α d), by bracketing and Brent's method
  (:func:`scipy.optimize.minimize_scalar`); values only. Where values alone cannot
  resolve a decrease (J changing at rounding level near a minimum) it falls back to
  the strong Wolfe search, which also uses the slope.
- ``wolfe``: a step satisfying the strong Wolfe conditions
  (:func:`scipy.optimize.line_search`), values and gradients; if it fails, Armijo
  backtracking from the same initial step, and last, near a minimum where J changes
  only at rounding level, a step that keeps J within rounding and reduces ‖∇J‖.

A trial point whose J is NaN or infinite counts as +∞ (rejected), so an absurd step
never becomes an iterate.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..spec import LINE_SEARCHES, WOLFE_C1, WOLFE_C2

__all__ = ["LINE_SEARCHES", "LineSearchResult", "search"]


@dataclass
class LineSearchResult:
    """Accepted step α (0.0 if none decreased J), the new value and, if known, gradient."""

    alpha: float
    fun: float
    grad: np.ndarray | None
    success: bool


def _finite(f: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], float]:
    def safe(x: np.ndarray) -> float:
        with np.errstate(all="ignore"):
            try:
                value = f(x)
            except FloatingPointError:
                return np.inf
        return value if np.isfinite(value) else np.inf

    return safe


def _exact(f, x, d, f0, alpha0, max_evals=60) -> LineSearchResult:
    phi_cache: dict[float, float] = {0.0: f0}

    def phi(alpha: float) -> float:
        if alpha not in phi_cache:
            phi_cache[alpha] = f(x + alpha * d)
        return phi_cache[alpha]

    # Bracket a minimum a < b < c with φ(b) < φ(a), φ(b) ≤ φ(c).
    b = alpha0
    if phi(b) >= f0:
        while phi(b) >= f0:
            b *= 0.25
            if b < 1e-16 * max(1.0, alpha0) or len(phi_cache) > max_evals:
                return LineSearchResult(0.0, f0, None, False)
        a, c = 0.0, 4.0 * b
    else:
        a, c = 0.0, 2.0 * b
        while phi(c) < phi(b) and len(phi_cache) < max_evals:
            a, b, c = b, c, 2.0 * c
    if not phi(c) >= phi(b):  # unbounded decrease within the evaluation budget: take the best seen
        best = min(phi_cache, key=phi_cache.get)
        return LineSearchResult(best, phi_cache[best], None, True)
    from scipy.optimize import minimize_scalar  # here: scipy.optimize is slow to import

    minimize_scalar(phi, bracket=(a, b, c), method="brent", options={"xtol": 1e-6, "maxiter": 40})
    best = min(phi_cache, key=phi_cache.get)  # Brent's answer is among the evaluated points
    if best == 0.0:
        return LineSearchResult(0.0, f0, None, False)
    return LineSearchResult(best, phi_cache[best], None, True)


def _wolfe(f, grad, x, d, f0, g0, alpha0, c2) -> LineSearchResult:
    from scipy.optimize import line_search as scipy_line_search  # here: scipy.optimize is slow to import

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alpha, _, _, f_new, _, g_new = scipy_line_search(
            f, grad, x, d, gfk=g0, old_fval=f0, c1=WOLFE_C1, c2=c2, amax=1e6 * max(1.0, alpha0), maxiter=30
        )
    if alpha is not None and f_new is not None and np.isfinite(f_new) and f_new < f0:
        return LineSearchResult(float(alpha), float(f_new), g_new, True)
    # Armijo backtracking
    slope = float(g0 @ d)
    alpha = alpha0
    for _ in range(60):
        fa = f(x + alpha * d)
        if fa <= f0 + WOLFE_C1 * alpha * slope and fa < f0:
            return LineSearchResult(alpha, fa, None, True)
        alpha *= 0.5
    # Near a minimum J changes at rounding level: accept a step that leaves J unchanged
    # within rounding and reduces the gradient norm (an approximate Wolfe condition).
    noise = 1e-13 * max(1.0, abs(f0))
    g0_norm = float(np.linalg.norm(g0))
    alpha = alpha0
    for _ in range(8):
        xa = x + alpha * d
        fa = f(xa)
        if fa <= f0 + noise:
            ga = grad(xa)
            if np.all(np.isfinite(ga)) and np.linalg.norm(ga) < g0_norm:
                return LineSearchResult(alpha, min(fa, f0), ga, True)
        alpha *= 0.5
    return LineSearchResult(0.0, f0, None, False)


def search(
    kind: str,
    f: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    d: np.ndarray,
    f0: float,
    g0: np.ndarray,
    alpha0: float = 1.0,
    c2: float = WOLFE_C2,
) -> LineSearchResult:
    """Search along ``d`` from ``x`` (``J(x) = f0``, ``∇J(x) = g0``) starting at step ``alpha0``."""
    f = _finite(f)
    if kind == "exact":
        res = _exact(f, x, d, f0, alpha0)
        if res.success:
            return res
        # Near convergence values alone may not resolve a decrease: use the slope too.
        return _wolfe(f, grad, x, d, f0, g0, alpha0, c2)
    if kind == "wolfe":
        return _wolfe(f, grad, x, d, f0, g0, alpha0, c2)
    raise ValueError(f"unknown line search {kind!r}")
