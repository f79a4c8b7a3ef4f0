#!/usr/bin/env python
"""Where the time of one Newton iteration goes, per backend (numpy reference vs numba kernels).

At fresh points near the initial guess of a problem (so no cache hits), times the pieces of an
iteration: the states at the quadrature nodes, τ (J), the gradient (eq. 13: λᵀ∂τ plus the chain
through the spline basis), the Hessian's dynamics (τ, ∂τ and the λ-contraction), the Hessian's banded
assembly (eq. 14, from ∂τ and the contraction already computed) and the Newton step (banded solve);
"iteration" is all of it at a fresh x. Medians of
--repeats runs, milliseconds, both backends in the same process.

Usage: python scripts/profile_newton.py [--problem robots/talos_arm_reach.toml] [--repeats 30] [--markdown OUT.md]
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from motionopt import dynamics, load_problem, solvers
from motionopt.kernels import ensure_compiled

ROOT = Path(__file__).resolve().parents[1]
PIECES = ["states", "tau (J)", "gradient", "Hessian dynamics", "Hessian assembly", "Newton step", "iteration"]


def median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def profile(problem, backend: str, repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    x0 = problem.initial_guess()
    robot = problem.robot

    def fresh() -> np.ndarray:
        return x0 + 1e-6 * rng.standard_normal(x0.size)

    previous = dynamics.set_default_backend(backend)
    try:
        e = problem.evaluate(fresh())
        lam = e._lam(e.dynamics.tau)
        out = {
            "states": median_ms(lambda: problem.evaluate(fresh()), repeats),
            "tau (J)": median_ms(lambda: dynamics.DynamicsEvaluation(robot, e.q, e.v, e.a), repeats),
            "gradient": median_ms(lambda: problem.evaluate(fresh()).gradient, repeats),
            "Hessian dynamics": median_ms(
                lambda: dynamics.DynamicsEvaluation(robot, e.q, e.v, e.a).contraction(lam), repeats
            ),
        }
        out["gradient"] -= out["states"] + out["tau (J)"]
        # the assembly alone: an evaluation whose ∂τ and contraction are already there
        dyn = e.dynamics
        contraction = dyn.contraction(lam)
        dyn.dtau  # noqa: B018
        dyn.contraction = lambda _lam: contraction
        out["Hessian assembly"] = median_ms(lambda: type(e).hessian.func(e), repeats)
        H, g = e.hessian, e.gradient
        out["Newton step"] = median_ms(lambda: solvers.newton_direction(H, g, problem.hessian_bandwidth), repeats)

        def iteration():
            ev = problem.evaluate(fresh())
            return solvers.newton_direction(ev.hessian, ev.gradient, problem.hessian_bandwidth)

        out["iteration"] = median_ms(iteration, repeats)
    finally:
        dynamics.set_default_backend(previous)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--problem", default="robots/talos_arm_reach.toml")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--markdown", metavar="OUT.md")
    args = parser.parse_args(argv)
    ensure_compiled()
    path = Path(args.problem)
    problem = load_problem(path if path.is_absolute() else ROOT / path, limits=False)  # the paper's problem
    rows = {b: profile(problem, b, args.repeats) for b in dynamics.BACKENDS}
    N = problem.basis.nodes.size
    head = f"{problem!r}, N = {N} nodes; medians of {args.repeats} runs [ms]"
    lines = ["| piece | numpy [ms] | numba [ms] | numpy / numba |", "|---|---:|---:|---:|"]
    for k in PIECES:
        a, b = rows["numpy"][k], rows["numba"][k]
        lines.append(f"| {k} | {a:.3f} | {b:.3f} | {a / b:.1f} |" if b > 0 else f"| {k} | {a:.3f} | {b:.3f} | |")
    command = "python " + " ".join(shlex.quote(x) for x in [os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    text = "\n".join([f"Command: `{command}`", "", head, "", *lines])
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")


if __name__ == "__main__":
    main()
