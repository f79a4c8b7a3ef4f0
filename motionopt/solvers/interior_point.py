"""A primal–dual interior-point method for the limited motion problem

    min_x J(x)   s.t.   g(x) ≤ 0  (limits, normalized by their size),   E x = e  (via points)

that keeps the paper's strengths: the exact Hessian of the Lagrangian (eq. 14 with
λ = s·w W τ + the torque multipliers, one λ-contraction) and a banded Newton system.

With slacks g + s = 0, s > 0, duals z ≥ 0 and the barrier parameter μ, each iteration solves

    (H_L + Gᵀ Σ G) Δx + Eᵀ y = −(s_f ∇J + Gᵀ (Σ r_p + μ / s)),   E Δx = e − E x,   Σ = Z S⁻¹

(Nocedal & Wright, §19.2; r_p = g + s). Each constraint row touches at most d + 1
consecutive control points, so H_L + GᵀΣG keeps the bandwidth (d + 1)·nv of ∇²J and is
factorized by banded Cholesky; where it is not positive definite, a multiple of the identity is
added, the smallest of a geometric sequence that makes it so (IPOPT's inertia correction). The
few via rows enter by a Schur complement. Steps keep s, z > 0 (fraction to the boundary 0.99) and are accepted by
backtracking on the ℓ1 merit φ = s_f J − μ Σ log s + ν ‖g + s‖₁, at every trial point with the
slacks that minimize it (s = max(−g, μ/ν) on the satisfied rows), so that on a feasible iterate
φ is the barrier function of the torque rows themselves; μ falls superlinearly
(μ ← min(0.2 μ, μ^1.5)) once the barrier problem is solved to 10 μ (Fiacco–McCormick, as IPOPT).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..constraints import LinearConstraints, TorqueConstraints, lagrangian_hessian
from ..spec import DEFAULT_MAX_ITER, METHOD, SWITCH_RATIO, TOL
from .ipm_system import RowSystem, factorize, reset_slacks

__all__ = ["IPMResult", "interior_point"]

FRACTION = 0.99  # fraction to the boundary (at least; 1 − μ once μ < 0.01)
MU0 = 1.0  # initial barrier parameter (rows are normalized, J scaled to ‖∇J‖∞ ≤ 100)
WARM_SLACK = 1e-4  # slack floor with warm duals (cold: 1e-2)
MU_MIN = 1e-11  # floor of μ (lower where the gap test needs it)
KAPPA = 0.2  # monotone decrease μ ← min(KAPPA μ, μ^1.5) once the barrier problem is solved
SIGMA = 0.05  # after a full, unmodified step: μ ← min(μ, SIGMA · sᵀz / rows)
ADAPT_FLOOR = 0.1  # the adaptive rule lowers μ by at most this factor per iteration
GAP_TOL = 1e-7  # stop when Σ s z ≤ GAP_TOL · max(1, J): J within that of the constrained minimum
GN_MU, GN_RATIO = 1e-3, 1e-2  # "newton" uses the Gauss–Newton H_L until μ ≤ GN_MU or KKT ≤ GN_RATIO × start


@dataclass
class IPMResult:
    x: np.ndarray
    z: np.ndarray  # duals of the one-sided rows (linear rows first, then torque upper, torque lower)
    y: np.ndarray  # via multipliers
    converged: bool
    status: str  # "converged" | "max_iter" | "line_search" | "not_finite" | "interrupted"
    nit: int
    violation: float  # max normalized violation max(g, 0) at x
    kkt: float  # ‖∇J + Gᵀz + Eᵀy‖ in J units
    history: dict = field(default_factory=dict)
    nfev: int = 0
    njev: int = 0
    nhev: int = 0
    best_violation_x: np.ndarray | None = None
    g: np.ndarray | None = None  # normalized row values at x (≤ 0 holds), rows as z


def interior_point(
    problem,
    lin: LinearConstraints,
    torque: TorqueConstraints,
    evaluate,
    x0: np.ndarray,
    *,
    tol: float = TOL,
    max_iter: int = DEFAULT_MAX_ITER[METHOD],
    hessian: str = METHOD,
    switch_ratio: float = SWITCH_RATIO,
    callback=None,
    gap_tol: float | None = None,
    feas_tol: float = 1e-9,
    z0: np.ndarray | None = None,
) -> IPMResult:
    """Run the interior-point iterations from ``x0``.

    Args:
        evaluate: ``x -> ev`` with ``ev.cost``, ``ev.gradient``, ``ev.dynamics`` (at the nodes)
            and ``ev.extra`` (dynamics at the extra torque check times, or None).
        z0: duals ``(rows,)`` in J units to start from (``IPMResult.z`` of a neighbouring problem
            with the same rows, e.g. the previous point of a sweep); ignored if the rows differ.
        tol: stop when ‖∇J + Gᵀz + Eᵀy‖ < tol (J units, the unconstrained test on the
            Lagrangian), the rows hold to ``feas_tol`` and Σ s z ≤ gap_tol·max(1, J).
        hessian: "newton" (exact H_L), "bfgs" (damped BFGS of H_L), "hybrid" (BFGS until the
            KKT residual ≤ switch_ratio × its start, then exact), "steepest" (H_L ≈ c·I).
    """
    t0 = time.perf_counter()
    gap_tol = GAP_TOL if gap_tol is None else gap_tol
    sysm = RowSystem(problem, lin, torque)
    counts = {"f": 0, "g": 0, "h": 0}
    x = np.array(x0, dtype=float)
    E, e = sysm.E, sysm.e
    if E.shape[0]:
        x = x - E.T @ np.linalg.solve(E @ E.T, E @ x - e)
    ev = evaluate(x)
    counts["f"] += 1
    counts["g"] += 1
    grad = ev.gradient
    if not (np.isfinite(ev.cost) and np.all(np.isfinite(grad))):
        return IPMResult(x=x, z=np.zeros(0), y=np.zeros(0), converged=False, status="not_finite", nit=0,
                         violation=np.inf, kkt=np.inf, history={"iteration": [0], "fun": [float(ev.cost)],
                         "grad_norm": [np.inf], "step": [0.0], "time": [0.0], "method": [hessian],
                         "hessian_modified": [False], "mu": [MU0], "violation": [np.inf]}, nfev=1, njev=1,
                         best_violation_x=x)  # fmt: skip
    sf = min(1.0, 100.0 / max(np.max(np.abs(grad)), 1e-300))
    g = sysm.values(x, ev)
    p = g.size
    if z0 is not None and z0.shape == g.shape:  # warm duals: the barrier starts at their complementarity
        s = np.maximum(-g, WARM_SLACK)
        z = np.maximum(z0 * sf, 1e-8)
        mu = max(float(s @ z) / max(p, 1), 1e-9)
        z = np.maximum(z, 1e-3 * mu / s)
    else:
        s = np.maximum(-g, 1e-2)
        mu = MU0
        z = mu / s
    y = np.zeros(E.shape[0])
    nu = 1.0
    Bq = None  # quasi-Newton H_L
    sub = {"hybrid": "bfgs", "newton": "gauss-newton"}.get(hessian, hessian)
    hist = {
        k: []
        for k in ("iteration", "fun", "grad_norm", "step", "time", "method", "hessian_modified", "mu", "violation")
    }
    best = (np.inf, np.inf, x.copy())
    status, kkt0 = "max_iter", None

    def record(it, J, kkt, alpha, modified, viol):
        for k, v in zip(hist, (it, J, kkt, alpha, time.perf_counter() - t0, sub, modified, mu, viol)):
            hist[k].append(v)
        if callback is not None:
            callback({k: v[-1] for k, v in hist.items()})

    Gm = sysm.jacobian(ev)
    it, alpha, modified, last_shift = 0, 0.0, False, 0.0
    try:
        while True:
            J = ev.cost
            rd = sf * grad + Gm.rmatvec(z) + (E.T @ y if E.shape[0] else 0.0)
            viol = float(np.max(g, initial=0.0))
            kkt = float(np.linalg.norm(rd)) / sf
            gap = float(s @ z) / sf
            if viol < best[0] - 1e-12 or (viol <= max(best[0], feas_tol) and J < best[1]):
                best = (viol, J, x.copy())
            record(it, J, kkt, alpha, modified, viol)
            kkt0 = kkt if kkt0 is None else kkt0
            if kkt < tol and viol <= feas_tol and gap <= gap_tol * max(1.0, abs(J)):
                status = "converged"
                break
            if it >= max_iter:
                break
            # barrier update (Fiacco–McCormick); the floor lets Σ s z reach the gap test whatever
            # the objective scale s_f and the number of rows (p μ ≤ 0.1 of the allowed gap)
            mu_min = min(MU_MIN, 0.1 * gap_tol * max(1.0, abs(J)) * sf / max(p, 1))
            rp = g + s
            if alpha >= 0.9 and not modified and np.max(np.abs(rp), initial=0.0) < 1e-2:
                mu = max(mu_min, min(mu, max(SIGMA * float(s @ z) / max(p, 1), ADAPT_FLOOR * mu)))
            while mu > mu_min:
                err = max(
                    np.max(np.abs(rd), initial=0.0),
                    np.max(np.abs(rp), initial=0.0),
                    np.max(np.abs(s * z - mu), initial=0.0),
                )
                if err > 10 * mu:
                    break
                mu = max(mu_min, min(KAPPA * mu, mu**1.5))
            if hessian == "hybrid" and sub == "bfgs" and kkt <= switch_ratio * kkt0:
                sub = "newton"
            if sub == "gauss-newton" and (mu <= GN_MU or kkt <= GN_RATIO * kkt0):
                sub = "newton"
            # the Newton system
            if sub in ("gauss-newton", "newton"):
                if sub == "newton":
                    nodes, extra = sysm.torque_multipliers(z)
                    nodes = np.zeros_like(ev.dynamics.tau) if nodes is None else nodes
                else:  # Gauss–Newton: no second terms
                    nodes = extra = None
                H = lagrangian_hessian(problem, ev.dynamics, sf, nodes, torque, ev.extra, extra)
                counts["h"] += 1
                bw = problem.hessian_bandwidth
            else:
                if Bq is None:
                    c = max(np.linalg.norm(rd), 1.0) if sub == "steepest" else max(np.linalg.norm(sf * grad), 1.0)
                    Bq = np.eye(x.size) * c
                H, bw = Bq, x.size - 1
            Sig = z / s
            hscale = max(float(np.max(np.abs(np.diagonal(H)))), 1e-300)
            K = H + Gm.gram(Sig) if p else H.copy()
            rt = sf * grad + (Gm.rmatvec(Sig * rp + mu / s) if p else 0.0)
            if not np.all(np.isfinite(K)) or not np.all(np.isfinite(rt)):
                status = "not_finite"
                break
            solve, shift = factorize(K, bw, hscale, last_shift)
            modified, last_shift = shift > 0, shift or last_shift
            V = solve(E.T) if E.shape[0] else None

            def step(rt, V=V, solve=solve, x=x, y=y):
                """Δx and the via multipliers for the right-hand side rt (Schur complement on E)."""
                u = solve(-rt)
                if V is None:
                    return u, y
                y_new = np.linalg.solve(E @ V, E @ u - (e - E @ x))
                return u - V @ y_new, y_new

            dx, y_new = step(rt)
            Gdx = Gm @ dx if p else np.zeros(0)
            ds = -rp - Gdx
            dz = Sig * (rp + Gdx) - z + mu / s
            tau_f = max(FRACTION, 1.0 - mu)
            a_s = _max_step(s, ds, tau_f)
            a_z = _max_step(z, dz, tau_f)
            # merit and its directional derivative
            rp1 = float(np.abs(rp).sum())
            dphi = sf * grad @ dx - mu * np.sum(ds / s)
            if rp1 > 1e-14:
                curv = max(-(dx @ rt) - (dx @ (E.T @ y_new) if E.shape[0] else 0.0), 0.0)
                zn = float(np.max(np.abs(z + a_z * dz), initial=0.0))
                # Nocedal & Wright (18.36), the growth capped: a tiny residual must not blow ν up
                nu = max(nu, min((dphi + 0.5 * curv) / (0.9 * rp1), max(10 * nu, 2 * zn)))
            D = dphi - nu * rp1
            phi0 = sf * J - mu * np.sum(np.log(s)) + nu * rp1
            alpha, accepted = a_s, False

            def merit(xt, st, mu=mu, nu=nu):
                """φ at (xt, st) with the slacks of the satisfied rows reset (:func:`.ipm_system.reset_slacks`)."""
                evt = evaluate(xt)
                counts["f"] += 1
                if not np.isfinite(evt.cost):
                    return np.inf, evt, None, st
                gt = sysm.values(xt, evt)
                st = reset_slacks(gt, st, mu, nu)
                return sf * evt.cost - mu * np.sum(np.log(st)) + nu * float(np.abs(gt + st).sum()), evt, gt, st

            for trial in range(40):
                xt, st = x + alpha * dx, s + alpha * ds
                phit, evt, gt, st = merit(xt, st)
                if np.isfinite(phit) and phit <= phi0 + 1e-4 * alpha * min(D, 0.0) + 1e-14 * abs(phi0):
                    accepted = True
                    break
                if trial == 0 and gt is not None and sysm.n_t:
                    # second-order correction (Nocedal & Wright §18.3): the full step was rejected;
                    # correct it for the curvature of the torque rows with the same factorization
                    rp_soc = alpha * rp + gt + st
                    dx_c, y_c = step(sf * grad + Gm.rmatvec(Sig * rp_soc + mu / s))
                    ds_c = -rp_soc - Gm @ dx_c
                    a_c = _max_step(s, ds_c, tau_f)
                    if a_c >= 0.99 * alpha:
                        phic, evc, gc, sc = merit(x + a_c * dx_c, s + a_c * ds_c)
                        if np.isfinite(phic) and phic <= phi0 + 1e-4 * alpha * min(D, 0.0):
                            xt, st, evt, gt, y_new, accepted = x + a_c * dx_c, sc, evc, gc, y_c, True
                            break
                alpha *= 0.5
            if not accepted:
                status = "line_search"
                break
            grad_old_L = sf * grad + Gm.rmatvec(z + a_z * dz) if sub in ("bfgs",) else None
            x, s, ev, g = xt, st, evt, gt
            z = z + a_z * dz
            z = np.clip(z, mu / (1e10 * s), 1e10 * mu / s)
            y = y_new
            grad = ev.gradient
            counts["g"] += 1
            if not np.all(np.isfinite(grad)):
                status = "not_finite"
                break
            Gm = sysm.jacobian(ev) if p else Gm
            if sub == "bfgs":
                yv = sf * grad + Gm.rmatvec(z) - grad_old_L
                Bq = _damped_bfgs(Bq, alpha * dx, yv)
            it += 1
    except KeyboardInterrupt:
        status = "interrupted"
    viol = float(np.max(g, initial=0.0))
    rd = sf * grad + Gm.rmatvec(z) + (E.T @ y if E.shape[0] else 0.0)
    return IPMResult(
        x=x,
        z=z / sf,
        y=y / sf,
        converged=status == "converged",
        status=status,
        nit=it,
        violation=viol,
        kkt=float(np.linalg.norm(rd)) / sf,
        history=hist,
        nfev=counts["f"],
        njev=counts["g"],
        nhev=counts["h"],
        best_violation_x=best[2],
        g=g,
    )


def _max_step(v: np.ndarray, dv: np.ndarray, tau: float) -> float:
    """Largest α ≤ 1 with v + α dv ≥ (1 − τ) v."""
    neg = dv < 0
    if not np.any(neg):
        return 1.0
    return float(min(1.0, np.min(-tau * v[neg] / dv[neg])))


def _damped_bfgs(B: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Powell-damped BFGS update of a Lagrangian Hessian approximation (Nocedal & Wright, Proc. 18.2)."""
    Bs = B @ s
    sBs = float(s @ Bs)
    if sBs <= 0:
        return B
    sy = float(s @ y)
    theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
    r = theta * y + (1 - theta) * Bs
    return B - np.outer(Bs, Bs) / sBs + np.outer(r, r) / float(s @ r)
