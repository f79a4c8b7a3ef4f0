"""The paper's comparison: every method from the same initial guess with the same
stopping rule, and its table (method, iterations, J, ‖g‖, time, evaluations)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .problem import MotionProblem
from .problem_file import problem_from_dict
from .solvers import METHODS, SolveResult, solve

__all__ = ["compare", "describe_minimum", "format_table"]


def compare(
    problem: MotionProblem,
    methods: Sequence[str] = METHODS,
    *,
    tol: float = 1e-2,
    max_iter: dict[str, int] | None = None,
    line_search: str | None = None,
    callback: Callable[[str, dict], None] | None = None,
) -> dict[str, SolveResult]:
    """Run ``methods`` on fresh copies of ``problem`` (so evaluation counts are per method).

    ``max_iter`` maps a method to its cap (solver defaults otherwise). A run that is
    interrupted (Ctrl-C) ends the comparison; the results so far are returned, the last
    one marked ``interrupted``.
    """
    results: dict[str, SolveResult] = {}
    for method in methods:
        fresh = problem_from_dict(problem.spec(), robot=problem.robot)
        cb = None if callback is None else (lambda info, m=method: callback(m, info))
        res = solve(
            fresh,
            method,
            tol=tol,
            max_iter=(max_iter or {}).get(method),
            line_search=line_search,
            callback=cb,
        )
        results[method] = res
        if res.interrupted:
            break
    return results


def describe_minimum(result: SolveResult) -> str:
    """A short label of the local minimum reached: e.g. the sign of each joint's excursion
    at mid-motion beyond the straight line (for the lifting problem: the elbow folds up or down)."""
    p = result.problem
    mid = p.sample(result.x, np.array([0.5 * p.tf])).q[0]
    line = 0.5 * (p.q0 + p.qf)
    return " ".join(f"{d:+.2f}" for d in mid - line)


def format_table(results: dict[str, SolveResult]) -> str:
    """The paper's table as aligned text (and valid Markdown)."""
    head = ("method", "iterations", "final J", "‖g‖", "time [s]", "J evals", "∇J evals", "Hessian evals", "status")
    rows = []
    for name, r in results.items():
        status = "converged" if r.success else ("interrupted" if r.interrupted else "not converged")
        rows.append(
            (
                name,
                str(r.nit),
                f"{r.fun:.6f}",
                f"{r.grad_norm:.2e}",
                f"{r.time:.3f}",
                str(r.nfev),
                str(r.njev),
                str(r.nhev),
                status,
            )
        )
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    fmt = "| " + " | ".join(f"{{:{'<' if i in (0, 8) else '>'}{w}}}" for i, w in enumerate(widths)) + " |"
    sep = (
        "|"
        + "|".join(("-" * (w + 1) + ":") if i not in (0, 8) else ("-" * (w + 2)) for i, w in enumerate(widths))
        + "|"
    )
    return "\n".join([fmt.format(*head), sep, *(fmt.format(*row) for row in rows)])
