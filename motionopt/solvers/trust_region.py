"""``method="trust-region"``: trust-region Newton on the exact, banded Hessian (eq. 14).

The loop is :func:`trust_region_loop`: each iteration minimizes the quadratic model
m(p) = J + ∇Jᵀp + ½pᵀ∇²J p over ‖p‖₂ ≤ Δ (:func:`.trust_step.solve_trust_region_subproblem`,
Moré–Sorensen on banded Cholesky factorizations), compares the actual decrease with the
model's, ρ = (J(x) − J(x + p)) / (m(0) − m(p)), accepts the step where ρ > η and adapts Δ:
×¼ where ρ < ¼, ×2 where ρ > ¾ and the step reached the boundary (Nocedal & Wright, Alg. 4.1).
Where ∇²J is indefinite the step follows its negative curvature to the boundary instead of
modifying the Hessian. A rejected step costs one J evaluation (the model is reused with a
smaller region). Iterations count accepted steps, one gradient and one Hessian each.

Coarse stage (``coarse``, default 10): a problem with ``control_points`` ≥ 2·coarse is first
solved with ``coarse`` control points (same robot, q0, qf, tf, degree, boundary, quadrature),
from that problem's own initial guess when the start is the problem's (the paper's guess), else
from the start resampled; its optimum is resampled onto the problem (least squares on the
spline, :func:`motionopt.resample.resample`) and refined there if it is lower than the start.
A coarse iteration costs about coarse/control_points of a fine one. Its iterations are in the
history with method ``"trust-region (coarse)"`` and the coarse problem's J; ``nit`` and the
evaluation counts include them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..resample import resample
from ..spec import COARSE_RTOL, TR_ACCEPT, TR_GROW, TR_SHRINK, SolverOptions
from ..stopping import ROUNDING, StoppingRule
from .driver import _Run
from .objective import Objective
from .result import CONVERGED, INTERRUPTED, LINE_SEARCH_FAILED, MAX_ITER, NOT_FINITE, SolveResult, status_message
from .trust_step import solve_trust_region_subproblem, to_banded

__all__ = ["run_trust_region", "trust_region_loop"]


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
        cost, gradient, hessian: J(x), ∇J(x) ``(n,)``, ∇²J(x) ``(n, n)`` (banded content).
        bandwidth: sub-diagonals of ∇²J that can be nonzero.
        stop: the stopping rule.
        radius: initial Δ [units of x: rad or m]; max_radius: its cap.
        record: called after every accepted step with ``(x, J, ∇J, ‖p‖, indefinite)``.

    Returns:
        ``(status, message)``; the last recorded iterate is the result.
    """
    for it in range(max_iter + 1):
        if stop.met(f, g):
            return CONVERGED, stop.describe(f, g)
        if it == max_iter:
            break
        with np.errstate(all="ignore"):
            H = hessian(x)
        if not np.all(np.isfinite(H)):
            return NOT_FINITE, status_message(
                NOT_FINITE, quantity="the Hessian", where=f"iteration {it}; stopped at the last finite iterate"
            )
        ab = to_banded(H, min(bandwidth, H.shape[0] - 1))
        while True:  # trial steps on this model until one is accepted
            step = solve_trust_region_subproblem(g, ab, radius)
            if not step.boundary and step.lam == 0.0 and step.predicted <= ROUNDING * abs(f):
                # the Newton step of a positive definite Hessian predicts a decrease within the
                # rounding of J: x is a minimizer to machine precision
                if stop.kind == "relative":
                    return CONVERGED, (
                        f"converged: the Newton step predicts ΔJ = {step.predicted:.3g}, within rounding of J "
                        f"(‖g‖ = {np.linalg.norm(g):.3g})"
                    )
                return LINE_SEARCH_FAILED, (
                    f"J cannot decrease further at rounding level at iteration {it}; {stop.not_met(f, g)}; "
                    "the best iterate is returned"
                )
            x_try = x + step.p
            with np.errstate(all="ignore"):
                f_try = cost(x_try)
            pnorm = float(np.linalg.norm(step.p))
            rho = (f - f_try) / step.predicted if step.predicted > 0.0 and np.isfinite(f_try) else -np.inf
            if rho < TR_SHRINK:
                radius = 0.25 * min(radius, pnorm)
            elif rho > TR_GROW and step.boundary:
                radius = min(2.0 * radius, max_radius)
            if rho > TR_ACCEPT:
                break
            if radius <= 1e-14 * (1.0 + float(np.linalg.norm(x))):
                return LINE_SEARCH_FAILED, (
                    f"the trust region collapsed at iteration {it} ({stop.not_met(f, g)}): the quadratic model "
                    "does not predict J; the best iterate is returned"
                )
        with np.errstate(all="ignore"):
            g_try = gradient(x_try)
        if not np.all(np.isfinite(g_try)):
            return NOT_FINITE, status_message(
                NOT_FINITE, quantity="the gradient", where=f"iteration {it + 1}; stopped at the last finite iterate"
            )
        x, f, g = x_try, f_try, g_try
        record(x, f, g, pnorm, bool(step.min_eigenvalue < 0.0))
    return MAX_ITER, f"stopped at max_iter = {max_iter} with {stop.not_met(f, g)}"


def _loop(objective: Objective, x, f, g, stop, max_iter, options, record):
    objective.hessian_follows = True  # the Hessian is asked for at every point the gradient is
    return trust_region_loop(
        objective.cost,
        objective.gradient,
        objective.hessian,
        objective.problem.hessian_bandwidth,
        x,
        f,
        g,
        stop=stop,
        max_iter=max_iter,
        radius=options.radius,
        max_radius=options.max_radius,
        record=record,
    )


def run_trust_region(
    objective: Objective,
    options: SolverOptions,
    x: np.ndarray,
    callback: Callable[[dict], None] | None = None,
    own_start: bool = True,
) -> SolveResult:
    """Minimize from x; ``own_start``: x is the problem's initial guess (see the coarse stage)."""
    r = _Run(objective, options.method, options, callback)
    f, g, failed = r.start(x)
    if failed is not None:
        return failed
    problem = objective.problem
    stop = options.stopping_rule(f)
    r.record(x, f, g, 0.0, "trust-region")
    name = "trust-region"
    extra = (0, 0, 0)
    max_iter = options.iteration_cap
    try:
        mc = options.coarse
        if mc and problem.m >= 2 * mc and max_iter > 0:
            coarse = type(problem).from_spec(
                dataclasses.replace(problem.to_spec(), control_points=mc, initial="linear"), robot=problem.robot
            )
            cobj = Objective(coarse)
            xc = coarse.initial_guess() if own_start else resample(problem, x, coarse)
            fc, gc = cobj.cost_and_gradient(xc)
            best = [xc, fc]
            fine = (x, f, g)

            def record_coarse(xk, fk, gk, step, indefinite):
                best[:] = [xk, fk]
                r.record(xk, fk, gk, step, f"{name} (coarse)", indefinite)
                r.x, r.f, r.g = fine  # the best iterate of the problem stays the fine start

            if np.isfinite(fc) and np.all(np.isfinite(gc)):
                cstop = StoppingRule("relative", options.tol, max(options.rtol, COARSE_RTOL), fc)
                _loop(cobj, xc, fc, gc, cstop, max_iter, options, record_coarse)
            extra = cobj.counts
            x1 = resample(coarse, best[0], problem)
            with np.errstate(all="ignore"):
                f1, g1 = objective.cost_and_gradient(x1)
            if np.isfinite(f1) and f1 < f and np.all(np.isfinite(g1)):
                x, f, g = x1, f1, g1
                r.record(x, f, g, float(np.linalg.norm(x1 - fine[0])), name)
            max_iter = max(0, max_iter - (len(r.history["fun"]) - 1))
        status, message = _loop(objective, x, f, g, stop, max_iter, options, lambda *a: r.record(*a[:4], name, a[4]))
    except KeyboardInterrupt:
        status, message = INTERRUPTED, status_message(INTERRUPTED)
    result = r.result(status, message)
    result.nfev, result.njev, result.nhev = (a + b for a, b in zip(objective.counts, extra, strict=True))
    return result
