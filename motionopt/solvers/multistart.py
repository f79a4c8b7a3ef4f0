"""Multi-start: the same problem solved from several starts in parallel, the best kept.

Starts, in this order (``starts = K`` in all):

0. the problem's own initial guess (the paper's linear interpolation, or the given one);
1. for each joint j with a visible excursion in the solution x* of start 0, in the order of
   the excursion's size: x* with joint j's excursion from the straight line mirrored,
   P_cj ← ℓ_cj − (P*_cj − ℓ_cj) (ℓ the paper's linear guess) — the elbow folded the other way;
2. random starts: a configuration q_r drawn uniformly within the joint limits (±π around
   q0 and qf for unbounded joints) and the control points on the path q0 → q_r → qf,
   from ``numpy.random.default_rng(seed)``.

Start 0 is solved first (its solution defines the mirrored starts) together with the random
ones; the mirrored starts follow. Each solve runs in a worker process of a
:class:`concurrent.futures.ProcessPoolExecutor` with single-threaded BLAS. The results do not
depend on the number of workers or the order they finish: the set of starts depends only on
``seed`` and on the solution of start 0, and ties are broken by start index.

Distinct minima: two converged solves found the same local minimum when their J agree to
:data:`~motionopt.spec.SAME_MINIMUM_J` (relative) and their x to :data:`~motionopt.spec.SAME_MINIMUM_X` [rad] (∞-norm).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor

import numpy as np

from ..spec import MIRROR_EXCURSION, SAME_MINIMUM_J, SAME_MINIMUM_X

__all__ = [
    "distinct_minima",
    "mirrored_starts",
    "random_starts",
    "solve_multistart",
    "solve_starts",
]


def _line(problem) -> np.ndarray:
    """Control points ``(m, nv)`` of the paper's linear guess."""
    s = np.arange(problem.m)[:, None] / (problem.m - 1)
    P = problem.q0 + s * (problem.qf - problem.q0)
    return P


def mirrored_starts(problem, x_star: np.ndarray) -> list[np.ndarray]:
    """One start per joint with an excursion ≥ :data:`~motionopt.spec.MIRROR_EXCURSION`, largest excursion first."""
    P = problem.control_points(x_star)
    L = _line(problem)
    E = P - L
    size = np.max(np.abs(E[problem.free]), axis=0)
    out = []
    for j in np.argsort(-size, kind="stable"):
        if size[j] < MIRROR_EXCURSION:
            break
        Q = P.copy()
        Q[:, j] = L[:, j] - E[:, j]
        out.append(problem.x_from_control_points(Q))
    return out


def random_starts(problem, count: int, seed: int | None) -> list[np.ndarray]:
    """``count`` starts through a random configuration within the limits (seeded)."""
    rng = np.random.default_rng(seed)
    r = problem.robot
    lo = np.where(np.isfinite(r.lower), r.lower, np.minimum(problem.q0, problem.qf) - np.pi)
    hi = np.where(np.isfinite(r.upper), r.upper, np.maximum(problem.q0, problem.qf) + np.pi)
    s = np.arange(problem.m)[:, None] / (problem.m - 1)
    out = []
    for _ in range(count):
        qr = rng.uniform(lo, hi)
        P = np.where(s <= 0.5, problem.q0 + 2 * s * (qr - problem.q0), qr + (2 * s - 1) * (problem.qf - qr))
        out.append(problem.x_from_control_points(P))
    return out


def _solve_one(solve, problem, options, x0):
    """Worker task: ``solve`` (:func:`motionopt.solve`, pickled by name) from x0 (``None``: the
    problem's own guess); the result's fields without the problem (the parent has it)."""
    r = solve(problem, options, x0=x0)
    return {k: r[k] for k in r.keys() if k != "problem"}


def _context():
    """fork where the platform has it (no re-import, no ``__main__`` guard needed), else spawn."""
    return multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")


def _init_worker() -> None:
    from threadpoolctl import threadpool_limits

    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = "1"
    threadpool_limits(limits=1, user_api="blas")


def solve_starts(solve, problem, options, x_first: np.ndarray | None = None, executor: Executor | None = None):
    """Solve from ``options.starts`` starts with ``solve`` (:func:`motionopt.solve`); returns
    (results as dicts, starts), in start order.

    ``x_first``: start 0 (default the problem's initial guess); ``executor``: any
    :class:`concurrent.futures.Executor` (default a process pool of ``options.workers``).
    """
    starts, seed = options.starts, options.seed
    one = options.replace(starts=1)
    n_random = max(0, starts - 1 - problem.nv)
    first = [problem.initial_guess() if x_first is None else x_first] + random_starts(problem, n_random, seed)
    own = executor is None
    if own:
        workers = options.workers or min(starts, os.cpu_count() or 1)
        executor = ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=_init_worker)
    try:
        futures = [executor.submit(_solve_one, solve, problem, one, x_first)]
        futures += [executor.submit(_solve_one, solve, problem, one, x0) for x0 in first[1:]]
        r0 = futures[0].result()
        mirrored = mirrored_starts(problem, r0["x"])[: starts - 1 - n_random]
        # fewer joints moved than there are places: more random starts
        extra = starts - len(first) - len(mirrored)
        more = random_starts(problem, n_random + extra, seed)[n_random:] if extra > 0 else []
        later = [executor.submit(_solve_one, solve, problem, one, x0) for x0 in mirrored + more]
        results = [f.result() for f in futures]
        later_results = [f.result() for f in later]
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
    k = len(mirrored)
    # start order: the problem's guess, the mirrored starts, the random ones
    ordered = [results[0]] + later_results[:k] + results[1:] + later_results[k:]
    return ordered, [first[0]] + mirrored + first[1:] + more


def solve_multistart(solve, problem, options, x_first: np.ndarray | None = None, executor: Executor | None = None):
    """The best of :func:`solve_starts` as a :class:`~motionopt.solvers.result.SolveResult`
    with ``minima`` (:func:`distinct_minima`, best first) and ``starts`` (the number solved).

    The best is the converged run with the lowest J (the lowest J of all if none converged);
    ``time`` is the wall time of the whole multi-start, the counts are summed over the starts.
    """
    import time

    from .result import SolveResult

    t0 = time.perf_counter()
    results, _ = solve_starts(solve, problem, options, x_first, executor)
    order = sorted(range(len(results)), key=lambda i: (not results[i]["success"], results[i]["fun"], i))
    best = dict(results[order[0]])
    for key in ("nfev", "njev", "nhev"):
        best[key] = sum(r[key] for r in results)
    best.update(time=time.perf_counter() - t0, starts=len(results), minima=distinct_minima(results),
                best_start=order[0], options=options)  # fmt: skip
    return SolveResult(**best, problem=problem)


def distinct_minima(results: list[dict]) -> list[dict]:
    """The distinct local minima among converged results, best first:
    ``{"fun", "x", "grad_norm", "count", "starts"}`` (``starts``: indices into ``results``)."""
    minima: list[dict] = []
    for i in sorted(range(len(results)), key=lambda i: (results[i]["fun"], i)):
        r = results[i]
        if not r["success"] or not np.isfinite(r["fun"]):
            continue
        for m in minima:
            if (
                abs(r["fun"] - m["fun"]) <= SAME_MINIMUM_J * max(abs(m["fun"]), 1e-300)
                and np.max(np.abs(np.asarray(r["x"]) - m["x"])) <= SAME_MINIMUM_X
            ):
                m["count"] += 1
                m["starts"].append(i)
                break
        else:
            minima.append(
                {
                    "fun": float(r["fun"]),
                    "x": np.asarray(r["x"]),
                    "grad_norm": float(r["grad_norm"]),
                    "count": 1,
                    "starts": [i],
                }
            )
    return minima
