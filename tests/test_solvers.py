"""The descent methods on the paper's lifting problem (robots/two_link_lift.toml).

The lifting problem has two local minima (the elbow folds one way or the other,
J ≈ 36.716 and J ≈ 51.087), so results are compared only between methods that
reach the same one. Bounds used below, with λ_min ≈ 7 the smallest Hessian
eigenvalue at either minimum and ‖g‖ < tol = 1e-2 at a converged result:
    J − J* ≤ ‖g‖² / (2 λ_min) ≈ 7e-6   and   ‖x − x*‖ ≤ ‖g‖ / λ_min ≈ 1.5e-3,
so two converged results in the same basin differ in J by far less than 1e-3, while
the two minima differ by ≈ 14.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
from helpers import lift

from motionopt import MotionoptError, dynamics, solve
from motionopt.solvers.objective import Objective

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-2
STEEPEST_CAP = 300


@pytest.fixture(scope="module")
def solved():
    """method → (problem, result), each on its own fresh problem, default line search.
    The calls the run made to J, ∇J and ∇²J, counted by wrapping the Objective's methods,
    are kept in COUNTS."""
    out = {}
    for method in ("newton", "bfgs", "hybrid", "steepest"):
        p = lift()
        cap = STEEPEST_CAP if method == "steepest" else None
        calls = {"cost": 0, "gradient": 0, "hessian": 0}
        with pytest.MonkeyPatch.context() as mp:
            for name in calls:
                original = getattr(Objective, name)

                def counted(self, x, _name=name, _original=original, _calls=calls):
                    _calls[_name] += 1
                    return _original(self, x)

                mp.setattr(Objective, name, counted)
            out[method] = (p, solve(p, method, tol=TOL, max_iter=cap))
        COUNTS[method] = (calls["cost"], calls["gradient"], calls["hessian"])
    return out


COUNTS: dict[str, tuple[int, int, int]] = {}


@pytest.fixture(scope="module")
def newton_tight():
    """Our Newton solution polished to ‖g‖ < 1e-7 (quadratic convergence: one or two more steps).
    Much tighter is not resolvable: J ≈ 37 changes by only ~‖g‖²/λ_min along a step, which is
    below its rounding (~1e-14) once ‖g‖ ≲ 1e-7, so a line search can then fail legitimately."""
    p = lift()
    r = solve(p, "newton", tol=1e-7)
    assert r.success
    return p, r


CONVERGING = ["newton", "bfgs", "hybrid"]


# --------------------------------------------------------------------------- convergence
@pytest.mark.parametrize("method", CONVERGING)
def test_converges_to_a_strict_local_minimum(solved, method):
    p, r = solved[method]
    assert r.success and r.status == 0, r.message
    assert "converged" in r.message
    assert r.grad_norm < TOL
    # the reported gradient is the gradient at the reported x
    g = p.gradient(r.x)
    assert np.linalg.norm(g) < TOL
    assert np.linalg.norm(g) == pytest.approx(r.grad_norm, rel=1e-12)
    assert r.fun == pytest.approx(p.cost(r.x), rel=1e-14)
    # a large decrease from the linear guess (696.547)
    assert r.fun < 0.1 * p.cost(p.initial_guess())
    # strict minimum: the exact Hessian is positive definite, with margin against rounding
    ev = np.linalg.eigvalsh(p.hessian(r.x))
    assert ev.min() > 1e-6 * ev.max(), ev


@pytest.mark.parametrize("method", ["newton", "bfgs", "hybrid", "steepest"])
def test_boundary_conditions_exact_at_result(solved, method):
    p, r = solved[method]
    P = r.control_points()
    np.testing.assert_array_equal(P[:2], [p.q0, p.q0])
    np.testing.assert_array_equal(P[-2:], [p.qf, p.qf])
    tr = r.sample(np.array([0.0, p.tf]))
    np.testing.assert_allclose(tr.q, [p.q0, p.qf], atol=1e-12)
    np.testing.assert_allclose(tr.v, 0.0, atol=1e-10)


def test_steepest_descent_zig_zags_and_does_not_converge(solved):
    _, r = solved["steepest"]
    # the paper's observation: after STEEPEST_CAP exact-line-search steps it is still far from ‖g‖ < 1e-2
    assert not r.success
    assert r.status == 1
    assert r.nit == STEEPEST_CAP
    assert r.grad_norm > TOL
    f = np.array(r.history["fun"])
    # descent: J never increases (the exact line search only accepts decreases)
    assert np.all(np.diff(f) <= 0), np.diff(f).max()
    assert f[-1] < f[0]
    # and it is nowhere near either minimum yet
    assert r.fun > solved["newton"][1].fun + 1.0 and r.fun > solved["bfgs"][1].fun + 1.0


def _pairs_in_same_basin(results: dict) -> list[tuple[str, str]]:
    """Pairs of methods whose results lie at the same minimum, judged by J (see the module docstring:
    same basin ⇒ |ΔJ| ≲ 1e-5 at tol 1e-2, different minima ⇒ |ΔJ| ≈ 14; nothing in between is allowed)."""
    pairs = []
    for a, b in combinations(results, 2):
        ra, rb = results[a], results[b]
        dJ = abs(ra.fun - rb.fun)
        assert dJ < 1e-3 or dJ > 1.0, (a, b, ra.fun, rb.fun)
        if dJ < 1e-3:
            pairs.append((a, b))
        else:
            # distinct minima really are different trajectories
            assert np.abs(ra.x - rb.x).max() > 0.1, (a, b)
    # three methods, at most two minima: by pigeonhole at least one pair shares a minimum
    assert pairs, {m: r.fun for m, r in results.items()}
    return pairs


def test_methods_reaching_the_same_minimum_agree(solved):
    results = {m: solved[m][1] for m in CONVERGING}
    for a, b in _pairs_in_same_basin(results):
        ra, rb = results[a], results[b]
        p = solved[a][0]
        ev_min = np.linalg.eigvalsh(p.hessian(ra.x)).min()
        # each is within ≈ ‖g‖/λ_min of the common minimizer (factor 2 for the nonlinearity)
        assert np.linalg.norm(ra.x - rb.x) <= 2 * (ra.grad_norm + rb.grad_norm) / ev_min, (a, b)
        if abs(ra.fun - rb.fun) < 1e-8:
            # J within 1e-8 ⇒ ‖δx‖ ≲ sqrt(2·1e-8/λ_min) ≈ 5e-5 each side of the minimum
            np.testing.assert_allclose(ra.x, rb.x, rtol=0, atol=1e-4, err_msg=f"{a} vs {b}")


def test_methods_agree_at_tight_tolerance():
    # at tol = 1e-5: J − J* ≤ ‖g‖²/(2 λ_min) ≈ 1e-11 and ‖x − x*‖ ≤ ‖g‖/λ_min ≈ 1.5e-6, so methods in the
    # same basin must agree in J to 1e-8 and in x to 1e-4 (wide margins on both)
    results = {}
    for m in CONVERGING:
        results[m] = solve(lift(), m, tol=1e-5)
        assert results[m].success, (m, results[m].message)
    for a, b in _pairs_in_same_basin(results):
        ra, rb = results[a], results[b]
        assert abs(ra.fun - rb.fun) < 1e-8, (a, b, ra.fun, rb.fun)
        np.testing.assert_allclose(ra.x, rb.x, rtol=0, atol=1e-4, err_msg=f"{a} vs {b}")


@pytest.mark.parametrize("method", CONVERGING)
def test_result_is_near_the_polished_minimum_of_its_basin(solved, method):
    p, r = solved[method]
    ref = solve(lift(), "newton", tol=1e-7, x0=r.x)  # see newton_tight for why 1e-7
    assert ref.success
    ev_min = np.linalg.eigvalsh(p.hessian(ref.x)).min()
    # ‖x − x*‖ ≤ ‖g‖/λ_min to first order; factor 2 for the nonlinearity over that distance
    assert np.linalg.norm(r.x - ref.x) <= 2 * r.grad_norm / ev_min
    assert 0 <= r.fun - ref.fun <= r.grad_norm**2 / ev_min


def test_scipy_trust_exact_returns_to_our_newton_solution(solved, newton_tight):
    p, tight = newton_tight
    rng = np.random.default_rng(0)
    start = tight.x + 1e-2 * rng.normal(size=p.size)
    res = scipy.optimize.minimize(p.cost, start, jac=p.gradient, hess=p.hessian, method="trust-exact")
    assert res.success, res.message
    assert res.nit <= 10  # exact Hessian from 1e-2 away: a few steps, not a long crawl
    # scipy stops at ‖g‖ < 1e-5 (its default gtol), ours at 1e-7: both within 1e-5/λ_min ≈ 6e-7 of x*;
    # allow 1e-5
    np.testing.assert_allclose(res.x, tight.x, rtol=0, atol=1e-5)
    assert res.fun == pytest.approx(tight.fun, rel=1e-12)
    # the default-tol Newton result is within ‖g‖/λ_min ≈ 1e-5 of it (1e-4 allowed)
    np.testing.assert_allclose(solved["newton"][1].x, res.x, rtol=0, atol=1e-4)


# --------------------------------------------------------------------------- line searches
@pytest.mark.parametrize("method", CONVERGING)
@pytest.mark.parametrize("line_search", ["exact", "wolfe"])
def test_both_line_searches_converge(method, line_search):
    p = lift()
    r = solve(p, method, tol=TOL, line_search=line_search)
    assert r.success, r.message
    assert r.line_search == line_search
    assert np.linalg.norm(p.gradient(r.x)) < TOL
    assert np.all(np.diff(r.history["fun"]) <= 0)
    # one of the two minima (see the module docstring)
    assert min(abs(r.fun - 36.716), abs(r.fun - 51.087)) < 1e-3, r.fun


def test_steepest_with_wolfe_line_search_descends():
    p = lift()
    r = solve(p, "steepest", line_search="wolfe", max_iter=40)
    assert r.line_search == "wolfe"
    assert r.nit == 40 and r.status == 1
    f = np.array(r.history["fun"])
    assert np.all(np.diff(f) < 0)
    assert f[-1] < 0.5 * f[0]


def test_default_line_searches():
    assert solve(lift(), "newton", max_iter=1).line_search == "wolfe"
    assert solve(lift(), "steepest", max_iter=1).line_search == "wolfe"


# --------------------------------------------------------------------------- book-keeping
@pytest.mark.parametrize("method", ["newton", "bfgs", "hybrid", "steepest"])
def test_history_lengths_and_monotone_cost(solved, method):
    _, r = solved[method]
    h = r.history
    assert set(h) >= {"iteration", "fun", "grad_norm", "step", "time", "method"}
    for key, values in h.items():
        assert len(values) == r.nit + 1, key
    assert h["iteration"] == list(range(r.nit + 1))
    assert np.all(np.diff(h["fun"]) <= 0)
    assert h["fun"][-1] == r.fun
    assert h["grad_norm"][-1] == pytest.approx(r.grad_norm, rel=1e-14)
    assert h["step"][0] == 0.0 and all(s > 0 for s in h["step"][1:])
    assert np.all(np.diff(h["time"]) >= 0)


@pytest.mark.parametrize("method", ["newton", "bfgs", "hybrid", "steepest"])
def test_evaluation_counts(solved, method):
    _, r = solved[method]
    # every J evaluation and gradient evaluation is counted, at least one per iterate
    assert r.nfev >= r.nit + 1 and r.njev >= r.nit + 1
    # the result counts are the calls the run made (counted independently by wrapping the methods)
    assert (r.nfev, r.njev, r.nhev) == COUNTS[method]
    if method in ("bfgs", "steepest"):
        assert r.nhev == 0
    elif method == "newton":
        assert r.nhev == r.nit  # one Hessian per Newton step
    else:  # hybrid: one Hessian per Newton-phase step, and it does switch
        n_newton = r.history["method"][1:].count("newton")
        assert r.nhev == n_newton > 0
        assert r.history["method"][1] == "bfgs"


def test_the_problem_holds_no_solve_state():
    """Counts and the cache belong to the run: the same problem solved again, after other
    solves and evaluations in between, gives the same iterates and the same counts."""
    p = lift()
    r = solve(p, "bfgs", tol=TOL)
    solve(p, "newton", tol=TOL)
    p.cost(p.initial_guess() + 0.1)
    again = solve(p, "bfgs", tol=TOL)
    assert (again.nfev, again.njev, again.nhev, again.nit) == (r.nfev, r.njev, r.nhev, r.nit)
    np.testing.assert_array_equal(again.x, r.x)
    assert not any(k in vars(p) for k in ("nfev", "ngev", "njev", "nhev", "_cache", "_cache_key"))


@pytest.mark.parametrize("method", CONVERGING)
def test_warm_start_from_solution(solved, method):
    _, r = solved[method]
    p = lift()
    warm = solve(p, method, tol=TOL, x0=r.x)
    assert warm.success
    assert warm.nit <= 1
    assert warm.fun <= r.fun
    np.testing.assert_allclose(warm.x, r.x, rtol=0, atol=2e-3)  # ≤ ‖g‖/λ_min ≈ 1.5e-3
    # x0 is copied, not modified in place
    x0 = r.x.copy()
    solve(lift(), method, x0=x0, max_iter=1)
    np.testing.assert_array_equal(x0, r.x)


@pytest.mark.parametrize("method", ["newton", "bfgs", "steepest", "hybrid"])
def test_max_iter_reached(method):
    r = solve(lift(), method, tol=TOL, max_iter=2)
    assert bool(r.success) is False
    assert r.status == 1
    assert r.nit == 2
    assert "max_iter = 2" in r.message
    assert r.grad_norm >= TOL


def test_max_iter_zero_returns_start():
    p = lift()
    r = solve(p, "newton", max_iter=0)
    assert r.nit == 0 and r.status == 1
    np.testing.assert_array_equal(r.x, p.initial_guess())
    assert r.fun == pytest.approx(696.547, abs=5e-4)


@pytest.mark.parametrize("method", ["newton", "bfgs", "hybrid", "steepest"])
def test_callback_once_per_iteration(method):
    calls = []
    r = solve(lift(), method, tol=TOL, max_iter=25, callback=calls.append)
    # once for the start (iteration 0) and once after every iteration
    assert len(calls) == r.nit + 1
    assert [c["iteration"] for c in calls] == list(range(r.nit + 1))
    assert [c["fun"] for c in calls] == r.history["fun"]
    assert calls[-1]["grad_norm"] == r.history["grad_norm"][-1]


def test_invalid_arguments_raise_motionopt_error():
    p = lift()
    with pytest.raises(MotionoptError, match="unknown method"):
        solve(p, "gradient")
    with pytest.raises(MotionoptError, match="line search"):
        solve(p, "newton", line_search="armijo")
    with pytest.raises(MotionoptError, match="tol"):
        solve(p, "newton", tol=0.0)
    with pytest.raises(MotionoptError, match="max_iter"):
        solve(p, "newton", max_iter=-1)
    with pytest.raises(MotionoptError, match="x0"):
        solve(p, "newton", x0=np.zeros(3))


# --------------------------------------------------------------------------- pinned behaviour
# Iteration and evaluation counts on the shipped problems at tol = 1e-2 (the paper's), from the linear
# initial guess: the figures of the README's study tables (iterations, J evals, ∇J evals, Hessian evals;
# strong Wolfe line search, the default), the "exact" rows as scripts/compare_line_searches.py reports
# them. The bands are tight (±10 %, at least ±1 iteration and ±2 evaluations) so that a weakened BFGS
# update, Newton modification or line-search condition shows up as changed counts, while a last-bit change
# of the floating-point arithmetic (another BLAS) does not.
EXPECTED_COUNTS = {  # (problem, line search, method): (nit, nfev, njev, nhev)
    ("lift", "wolfe", "newton"): (9, 19, 12, 9),
    ("lift", "wolfe", "bfgs"): (79, 92, 82, 0),
    ("lift", "wolfe", "hybrid"): (18, 33, 23, 14),
    ("lift", "exact", "newton"): (9, 105, 10, 9),
    ("lift", "exact", "bfgs"): (54, 621, 55, 0),
    ("lift", "exact", "hybrid"): (14, 152, 15, 10),
    ("talos", "wolfe", "newton"): (12, 31, 14, 12),
    ("talos", "wolfe", "hybrid"): (49, 57, 51, 5),
}


def assert_counts_in_band(key, r):
    got = (r.nit, r.nfev, r.njev, r.nhev)
    for name, value, expected, least in zip(("nit", "nfev", "njev", "nhev"), got, EXPECTED_COUNTS[key], (1, 2, 2, 1)):
        band = max(least, round(0.1 * expected))
        assert abs(value - expected) <= band, f"{key}: {name} = {value}, expected {expected} ± {band} (all: {got})"


@pytest.mark.parametrize("method", CONVERGING)
def test_iteration_and_evaluation_counts_on_the_lifting_problem(solved, method):
    _, r = solved[method]
    assert r.success
    assert_counts_in_band(("lift", "wolfe", method), r)


@pytest.mark.parametrize("method", CONVERGING)
def test_iteration_and_evaluation_counts_with_the_exact_line_search(method, monkeypatch):
    # Brent to xtol 1e-6 resolves J near a line minimum at its rounding noise (~3e-13 relative on the
    # lift), so its evaluation count follows the last bits of J: pinned with the numpy backend, whose
    # arithmetic the figures come from (the numba backend: 116 J evaluations for Newton, not 105).
    monkeypatch.setitem(dynamics._default, "backend", "numpy")
    r = solve(lift(), method, tol=TOL, line_search="exact")
    assert r.success, r.message
    assert_counts_in_band(("lift", "exact", method), r)


@pytest.fixture(scope="module")
def talos_problem():
    from motionopt import load_problem

    return load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False)  # the paper's problem


@pytest.mark.parametrize("method", ["newton", "hybrid"])
def test_iteration_and_evaluation_counts_on_the_7_dof_problem(talos_problem, method):
    r = solve(talos_problem, method, tol=TOL)
    assert r.success, r.message
    assert_counts_in_band(("talos", "wolfe", method), r)
    # both reach the same minimum (README: J = 8.290051)
    assert r.fun == pytest.approx(8.290051, abs=1e-5)


def test_newton_modifies_while_indefinite_then_takes_full_steps(solved):
    """README: the lifting Hessian is indefinite in iterations 1–4 and the modification handles it;
    near the minimum the pure Newton step (α = 1, unmodified) converges quadratically."""
    _, r = solved["newton"]
    h = r.history
    assert h["hessian_modified"][1:5] == [True] * 4
    assert not any(h["hessian_modified"][5:])
    assert h["step"][-3:] == [1.0, 1.0, 1.0]
    g = np.array(h["grad_norm"])
    # quadratic convergence over the last steps: ‖g_{k+1}‖ ≤ C ‖g_k‖² with one C for all of them
    # (README: 22 → 0.42 → 4.9e-3), i.e. far faster than linear
    assert g[-1] / g[-2] < 0.05 and g[-2] / g[-3] < 0.05
    assert g[-1] <= 0.1 * g[-2] ** 2 and g[-2] <= 0.1 * g[-3] ** 2


def test_hybrid_switches_at_the_documented_ratio(solved):
    """BFGS until ‖g‖ ≤ 1e-2·‖g₀‖, then Newton (and never back)."""
    _, r = solved["hybrid"]
    h = r.history
    g0 = h["grad_norm"][0]
    first_newton = h["method"].index("newton")
    assert h["method"][first_newton:] == ["newton"] * (len(h["method"]) - first_newton)
    # the switch happens at the first iterate (the one before the first Newton step) with ‖g‖ ≤ 1e-2 ‖g₀‖
    assert h["grad_norm"][first_newton - 1] <= 1e-2 * g0
    assert all(gn > 1e-2 * g0 for gn in h["grad_norm"][: first_newton - 1])


def test_steepest_descent_progress_after_the_cap(solved):
    """J after STEEPEST_CAP steepest steps (strong Wolfe, c2 = 0.1): 105.756 today; README: ≈ 103.4 after 1000."""
    _, r = solved["steepest"]
    assert r.fun == pytest.approx(105.756, rel=5e-3)
