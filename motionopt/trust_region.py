"""Trust-region Newton on the exact Hessian (eq. 14), banded (Nocedal & Wright, Alg. 4.1).

Each iteration minimizes the quadratic model m(p) = J + ∇Jᵀp + ½pᵀ∇²J p over ‖p‖₂ ≤ Δ
(:func:`~motionopt.trust_step.solve_trust_region_subproblem`: Moré–Sorensen with banded
Cholesky factorizations), compares the actual decrease with the model's,
ρ = (J(x) − J(x + p)) / (m(0) − m(p)), accepts the step where ρ > η and adapts Δ: ×¼ where
ρ < ¼, ×2 where ρ > ¾ and the step reached the boundary. Where ∇²J is indefinite the step
follows its negative curvature to the boundary instead of modifying the Hessian, so an
iterate near a saddle leaves it downhill; a rejected step costs one J evaluation (the
Hessian is reused for the smaller region).

Iterations count accepted steps (one gradient and one Hessian each); rejected trial steps are
counted in ``nfev`` only. The loop is a plain function of the objective's callables, so the
constrained solver can run it on its own merit function.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .stopping import ROUNDING, StoppingRule
from .trust_step import solve_trust_region_subproblem, to_banded

__all__ = ["ACCEPT", "GROW", "SHRINK", "trust_region_loop"]

ACCEPT = 0.15  # η: accept the step when ρ > η (scipy's trust-region methods use 0.15 too)
SHRINK = 0.25  # ρ < SHRINK: Δ ← ¼·min(Δ, ‖p‖)
GROW = 0.75  # ρ > GROW with ‖p‖ = Δ: Δ ← min(2Δ, max_radius)

# status codes, as in motionopt's results
CONVERGED, MAX_ITER, NO_PROGRESS, NOT_FINITE = 0, 1, 2, 3


def trust_region_loop(
    cost: Callable[[np.ndarray], float],
    gradient: Callable[[np.ndarray], np.ndarray],
    hessian: Callable[[np.ndarray], np.ndarray],
    bandwidth: int,
    x: np.ndarray,
    f: float,
    g: np.ndarray,
    *,
    stop: StoppingRule,
    max_iter: int,
    radius: float,
    max_radius: float,
    record: Callable[[np.ndarray, float, np.ndarray, float, bool], None],
) -> tuple[int, str]:
    """Iterate from x (J = f, ∇J = g) until ``stop`` is met or ``max_iter`` steps are accepted.

    Args:
        cost, gradient, hessian: J(x), ∇J(x) ``(n,)``, ∇²J(x) ``(n, n)`` (dense, banded content).
        bandwidth: sub-diagonals of ∇²J that can be nonzero.
        stop: the stopping rule.
        radius: initial Δ [units of x: rad or m]; max_radius: its cap.
        record: called after every accepted step with ``(x, J, ∇J, ‖p‖, indefinite)``.

    Returns:
        ``(status, message)``; the last recorded iterate is the result.
    """
    H = None
    for it in range(max_iter + 1):
        if stop.met(f, g):
            return CONVERGED, stop.describe(f, g)
        if it == max_iter:
            break
        if H is None:
            with np.errstate(all="ignore"):
                H = hessian(x)
            if not np.all(np.isfinite(H)):
                return NOT_FINITE, f"the Hessian is not finite at iteration {it}; stopped at the last finite iterate"
            ab = to_banded(H, bandwidth)
        while True:  # trial steps on this model until one is accepted
            step = solve_trust_region_subproblem(g, ab, radius)
            indefinite = bool(step.min_eigenvalue < 0.0)
            scale = max(abs(f), 1e-300)
            if not step.boundary and step.lam == 0.0 and step.predicted <= ROUNDING * scale:
                # the Newton step of a positive definite Hessian predicts a decrease within the
                # rounding of J: x is a minimizer to machine precision
                if stop.kind == "relative":
                    return CONVERGED, (
                        f"converged: the Newton step predicts ΔJ = {step.predicted:.3g}, within rounding of J "
                        f"(‖g‖ = {np.linalg.norm(g):.3g})"
                    )
                return NO_PROGRESS, (
                    f"J cannot decrease further at rounding level at iteration {it}; {stop.not_met(f, g)}; "
                    "the best iterate is returned"
                )
            x_try = x + step.p
            with np.errstate(all="ignore"):
                f_try = cost(x_try)
            pnorm = float(np.linalg.norm(step.p))
            rho = (f - f_try) / step.predicted if step.predicted > 0.0 and np.isfinite(f_try) else -np.inf
            if rho < SHRINK:
                radius = SHRINK * min(radius, pnorm)
            elif rho > GROW and step.boundary:
                radius = min(2.0 * radius, max_radius)
            if rho > ACCEPT:
                break
            if radius <= 1e-14 * (1.0 + float(np.linalg.norm(x))):
                return NO_PROGRESS, (
                    f"the trust region collapsed at iteration {it} ({stop.not_met(f, g)}): the model does not "
                    "predict J; the best iterate is returned"
                )
        with np.errstate(all="ignore"):
            g_try = gradient(x_try)
        if not np.all(np.isfinite(g_try)):
            return NOT_FINITE, f"the gradient is not finite at iteration {it + 1}; stopped at the last finite iterate"
        x, f, g, H = x_try, f_try, g_try, None
        record(x, f, g, pnorm, indefinite)
    return MAX_ITER, f"stopped at max_iter = {max_iter} with {stop.not_met(f, g)}"
