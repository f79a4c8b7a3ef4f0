#!/usr/bin/env python
"""Benchmark motionopt's batched RNEA and its derivatives against per-sample Pinocchio loops.

For each robot and batch size N, times (medians of repeated calls, ours and Pinocchio's interleaved in the
same process on the same inputs), with the chosen backend (``--backend``, default numba):

- rnea:        ``dynamics.rnea``                          vs a loop of ``pinocchio.rnea``
- first:       ``dynamics.rnea_derivatives``              vs a loop of ``pinocchio.computeRNEADerivatives``
                                                             (copying dtau_dq, dtau_dv, M out)
- vjp:         ``DynamicsEvaluation(...).vjp(λ)``         vs that loop plus λᵀ[∂τ/∂q, ∂τ/∂q̇, M] (what ∇J needs)
- contraction: ``dynamics.rnea_second_order_contraction`` vs the same first-derivative loop (the issue's
                                                             measure: how many first-derivative passes it costs)
- second:      ``dynamics.rnea_second_order_derivatives`` vs central finite differences of
                                                             Pinocchio's first derivatives (4·nv calls/sample)

ratio = ours / Pinocchio (< 1: motionopt faster). Outputs are checked against Pinocchio once per robot
before anything is timed. A last section measures the kernels' cold compile (fresh cache directory, in a
subprocess) and a warm start (cached kernels: import + load + first call), with --compile.

Usage: python scripts/bench_derivatives.py [--quick] [--robots ...] [--samples 1 10 100 1000]
                                           [--backend numba|numpy] [--compile] [--compile-only]
                                           [--markdown OUT.md]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import motionopt
from motionopt import dynamics

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ["robots/two_link_planar.urdf", "ur5", "talos_arm", "panda"]
SAMPLES = [1, 10, 100, 200, 1000]
KINDS = ["rnea", "first", "vjp", "contraction", "second"]
FD_STEP = 1e-5


def load(name: str) -> motionopt.Robot:
    path = Path(name)
    if path.suffix.lower() == ".urdf" and not path.is_absolute():
        name = str(ROOT / path)
    return motionopt.load_robot(name)


def random_state(robot: motionopt.Robot, N: int, rng: np.random.Generator):
    lo = np.maximum(robot.lower, -np.pi)
    hi = np.minimum(robot.upper, np.pi)
    q = lo + (hi - lo) * rng.random((N, robot.nv))
    v, a, lam = rng.uniform(-2.0, 2.0, (3, N, robot.nv))
    return q, v, a, lam


# --- Pinocchio baselines: what a user would write, one sample at a time -------------------------


def pin_rnea(model, data, qp, v, a):
    tau = np.empty_like(v)
    for k in range(len(v)):
        tau[k] = pin.rnea(model, data, qp[k], v[k], a[k])
    return tau


def pin_first(model, data, qp, v, a):
    N, n = v.shape
    dq, dv, M = np.empty((3, N, n, n))
    for k in range(N):
        pin.computeRNEADerivatives(model, data, qp[k], v[k], a[k])
        dq[k], dv[k], M[k] = data.dtau_dq, data.dtau_dv, data.M
    return dq, dv, M


def pin_second_fd(robot, data, q, v, a, h=FD_STEP):
    """(d2tau_dq2, d2tau_dv2, d2tau_dqdv, d2tau_dadq) by central differences, motionopt's layout."""
    model = robot.model
    N, n = v.shape
    E = h * np.eye(n)
    qq, vv, qv, aq = np.empty((4, N, n, n, n))
    for k in range(N):
        Qp, Qm = robot.to_pinocchio(q[k] + E), robot.to_pinocchio(q[k] - E)
        qk, Vp, Vm = robot.to_pinocchio(q[k]), v[k] + E, v[k] - E
        for l in range(n):
            pin.computeRNEADerivatives(model, data, Qp[l], v[k], a[k])
            qq[k, :, :, l], qv[k, :, l, :], aq[k, :, :, l] = data.dtau_dq, data.dtau_dv, data.M
            pin.computeRNEADerivatives(model, data, Qm[l], v[k], a[k])
            qq[k, :, :, l] -= data.dtau_dq
            qv[k, :, l, :] -= data.dtau_dv
            aq[k, :, :, l] -= data.M
            pin.computeRNEADerivatives(model, data, qk, Vp[l], a[k])
            vv[k, :, :, l] = data.dtau_dv
            pin.computeRNEADerivatives(model, data, qk, Vm[l], a[k])
            vv[k, :, :, l] -= data.dtau_dv
    for x in (qq, vv, qv, aq):
        x /= 2 * h
    return qq, vv, qv, aq


# --- correctness, then timing --------------------------------------------------------------------


def pin_vjp(model, data, qp, v, a, lam):
    """λᵀ ∂τ/∂(q, q̇, q̈) ``(N, 3 nv)`` from the Pinocchio first-derivative loop."""
    dq, dv, M = pin_first(model, data, qp, v, a)
    M = np.triu(M) + np.swapaxes(np.triu(M, 1), 1, 2)  # Pinocchio fills the upper triangle
    return np.einsum("ki,kij->kj", lam, np.concatenate((dq, dv, M), axis=2))


def check(robot: motionopt.Robot, rng: np.random.Generator, backend: str) -> None:
    """Abort unless our outputs agree with Pinocchio's (never time a wrong result)."""
    q, v, a, lam = random_state(robot, 8, rng)
    data, qp = robot.model.createData(), robot.to_pinocchio(q)
    ours_second = dynamics.rnea_second_order_derivatives(robot, q, v, a, backend=backend)
    c = dynamics.rnea_second_order_contraction(robot, q, v, a, lam, backend=backend)
    fd = pin_second_fd(robot, data, q, v, a)
    first = list(dynamics.rnea_derivatives(robot, q, v, a, backend=backend))
    first[2] = np.triu(first[2])  # compare with Pinocchio's upper triangle of M
    vjp = dynamics.DynamicsEvaluation(robot, q, v, a, backend=backend).vjp(lam)
    checks = [
        ("rnea", [dynamics.rnea(robot, q, v, a, backend=backend)], [pin_rnea(robot.model, data, qp, v, a)], 1e-10),
        (
            "first derivatives",
            first,
            [np.triu(x) if i == 2 else x for i, x in enumerate(pin_first(robot.model, data, qp, v, a))],
            1e-9,
        ),
        ("vjp", [vjp], [pin_vjp(robot.model, data, qp, v, a, lam)], 1e-9 * max(1.0, np.abs(vjp).max())),
        # finite differences are accurate to ~1e-9 relative here; this catches wrong formulas, not rounding
        ("second derivatives vs FD", ours_second, fd, 1e-7 * max(1.0, max(np.abs(x).max() for x in fd))),
        (
            "contraction vs full tensor",
            [c.qq, c.vv, c.qv, c.aq],
            [np.einsum("ki,kijl->kjl", lam, x) for x in ours_second],
            1e-9,
        ),
    ]
    report = []
    for what, ours, ref, tol in checks:
        err = max(np.abs(x - y).max() for x, y in zip(ours, ref, strict=True))
        if not err <= tol:
            sys.exit(f"ABORT: {robot.name}: {what} differ by {err:.3g} > {tol:.3g}; not timing a wrong result.")
        report.append(f"{what} {err:.1e} (tol {tol:.0e})")
    print(f"# check {robot.name} OK, max abs error: " + ", ".join(report), flush=True)


def median_times(fns, min_time: float, min_repeats: int, block: float = 0.01) -> list[float]:
    """Median wall time [ms] per call of each fn(). The fns run in interleaved rounds, so that all see the
    same machine load; in a round each runs back to back for ≥ ~block [s] (calls shorter than that are
    averaged over the block). Rounds go on until there are ≥ min_repeats and ≥ min_time [s] elapsed."""
    reps = []
    for fn in fns:  # warm-up call, also sizes the blocks
        t0 = time.perf_counter()
        fn()
        reps.append(max(1, math.ceil(block / (time.perf_counter() - t0))))
    times: list[list[float]] = [[] for _ in fns]
    start = time.perf_counter()
    while len(times[0]) < min_repeats or time.perf_counter() - start < min_time:
        for fn, n, ts in zip(fns, reps, times, strict=True):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            ts.append((time.perf_counter() - t0) / n)
    return [1e3 * statistics.median(ts) for ts in times]


def bench(
    robot: motionopt.Robot, N: int, rng: np.random.Generator, min_time: float, min_repeats: int, backend: str
) -> dict:
    """One table row: (ours, pinocchio) median times [ms] for each of KINDS at batch size N."""
    q, v, a, lam = random_state(robot, N, rng)
    model, data, qp = robot.model, robot.model.createData(), robot.to_pinocchio(q)
    b = {"backend": backend}

    def t(*fns) -> list[float]:
        return median_times(fns, min_time, min_repeats)

    first, vjp, contraction, pin1, pinv = t(
        lambda: dynamics.rnea_derivatives(robot, q, v, a, **b),
        lambda: dynamics.DynamicsEvaluation(robot, q, v, a, **b).vjp(lam),
        lambda: dynamics.rnea_second_order_contraction(robot, q, v, a, lam, **b),
        lambda: pin_first(model, data, qp, v, a),
        lambda: pin_vjp(model, data, qp, v, a, lam),
    )
    return {
        "robot": robot.name,
        "nv": robot.nv,
        "N": N,
        "rnea": t(lambda: dynamics.rnea(robot, q, v, a, **b), lambda: pin_rnea(model, data, qp, v, a)),
        "first": (first, pin1),
        "vjp": (vjp, pinv),
        "contraction": (contraction, pin1),
        "second": t(
            lambda: dynamics.rnea_second_order_derivatives(robot, q, v, a, **b),
            lambda: pin_second_fd(robot, data, q, v, a),
        ),
    }


# --- output --------------------------------------------------------------------------------------

HEADER = ["robot", "nv", "N"] + [
    f"{k} {c}"
    for k in KINDS
    for c in ("ours [ms]", {"contraction": "pin 1st [ms]", "second": "pin FD [ms]"}.get(k, "pin [ms]"), "ratio")
]
WIDTHS = [16, 3, 5] + [9, 9, 6] * len(KINDS)
REF = {"rnea": "pin", "first": "pin", "vjp": "pin", "contraction": "pin 1st", "second": "pin FD"}


def cells(row: dict) -> list[str]:
    out = [row["robot"], str(row["nv"]), str(row["N"])]
    for k in KINDS:
        ours, ref = row[k]
        out += [f"{ours:.3f}", f"{ref:.3f}", f"{ours / ref:.2f}"]
    return out


def format_row(row: dict) -> str:
    return " ".join(c.rjust(w) for c, w in zip(cells(row), WIDTHS, strict=True))


def table(rows: list[dict], markdown: bool = False) -> str:
    """The results table, plain text (aligned columns) or Markdown."""
    if markdown:
        lines = ["| " + " | ".join(HEADER) + " |", "|" + "---:|" * len(HEADER)]
        return "\n".join(lines + ["| " + " | ".join(cells(r)) + " |" for r in rows])
    groups = " " * 26 + " ".join(f" {k} ".center(26, "-") for k in KINDS)
    short = ["robot", "nv", "N"] + ["ours[ms]", "pin[ms]", "ratio"] * len(KINDS)
    head = " ".join(h.rjust(w) for h, w in zip(short, WIDTHS, strict=True))
    return "\n".join([groups, head] + [format_row(r) for r in rows])


def verdicts(rows: list[dict]) -> list[str]:
    row = next((r for r in rows if r["robot"] == "talos_arm" and r["N"] == 200), None)
    if row is None:
        return ["Targets not evaluated (needs talos_arm with N = 200)."]
    first, vjp, contr, second = (row[k][0] / row[k][1] for k in ("first", "vjp", "contraction", "second"))

    def verdict(ok: bool) -> str:
        return "MET" if ok else "NOT MET"

    return [
        f"Target (talos_arm, N=200): first derivatives <= 0.35x the Pinocchio loop: {first:.2f}x -> "
        f"{verdict(first <= 0.35)}",
        f"(info) vjp (what the gradient needs) / Pinocchio first-derivative loop + contraction: {vjp:.2f}x",
        f"Target: lambda-contracted second order <= 3.5x the Pinocchio first-derivative loop: {contr:.2f}x -> "
        f"{verdict(contr <= 3.5)} (stretch <= 1.5x: {verdict(contr <= 1.5)})",
        f"Target: full second-order tensor >= 5x faster than finite differences of Pinocchio's first "
        f"derivatives: {1 / second:.1f}x faster -> {verdict(1 / second >= 5)}",
    ]


_COMPILE_SCRIPT = """
import sys, time
t0 = time.perf_counter()
from motionopt.kernels import cache
cache.ensure_compiled()
print(time.perf_counter() - t0, cache.status()["compiled"])
"""


CLI_PROBLEM = "robots/talos_arm_reach.toml"
CLI_STARTS = 7


def cli_first_iteration(env: dict, tmp: str, extra: tuple[str, ...] = ()) -> tuple[float, float]:
    """Seconds from launching ``motionopt optimize CLI_PROBLEM`` (a fresh process) to the moment its
    iteration-0 log line arrives on the pipe, and the CPU seconds of the whole run (which a busy
    machine does not inflate as it does wall time)."""
    import resource
    import subprocess

    cmd = [sys.executable, "-m", "motionopt", "optimize", str(ROOT / CLI_PROBLEM), "-o", f"{tmp}/cli.json", *extra]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=tmp)
    first = math.nan
    for line in proc.stdout:
        if math.isnan(first) and line.split()[:1] == ["0"]:
            first = time.perf_counter() - t0
    proc.wait()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return first, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)


def compile_times() -> list[str]:
    """Cold compile of every kernel (fresh NUMBA_CACHE_DIR) and a warm start, each in a fresh process [s];
    then the warm CLI start to its first iteration (median of CLI_STARTS launches, limits on and off)."""
    import subprocess
    import tempfile

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for what in ("cold (compile)", "warm (load)"):
            t0 = time.perf_counter()
            c0 = os.times()
            res = subprocess.run([sys.executable, "-c", _COMPILE_SCRIPT], env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            c1 = os.times()
            cpu = (c1.children_user + c1.children_system) - (c0.children_user + c0.children_system)
            inner, compiled = res.stdout.split()
            out.append(
                f"kernels {what}: {float(inner):.2f} s inside the process (import motionopt + "
                f"ensure_compiled), {wall:.2f} s process wall time, {cpu:.2f} s CPU; compiled={compiled}"
            )
        for label, extra in (("limits on (the file's default)", ()), ("--no-limits", ("--no-limits",))):
            runs = [cli_first_iteration(env, tmp, extra) for _ in range(CLI_STARTS)]
            times, cpu = [r[0] for r in runs], [r[1] for r in runs]
            out.append(
                f"warm CLI start, `motionopt optimize {CLI_PROBLEM}` {label}: iteration 0 printed after "
                f"{statistics.median(times):.2f} s (median of {CLI_STARTS}; min {min(times):.2f}, "
                f"max {max(times):.2f}); the whole run took {statistics.median(cpu):.2f} s CPU (median)"
            )
    load = os.getloadavg()
    out.append(f"load average after the compile section: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1/5/15 min)")
    return out


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.exists() else []
    names = [x.split(":", 1)[1].strip() for x in lines if x.startswith("model name")]
    if names:
        cpu = f"{cpu} ({names[0]})"
    return (
        f"machine: {cpu}, {os.cpu_count()} CPUs, {platform.system()} | python {platform.python_version()}, "
        f"numpy {np.__version__}, pinocchio {pin.__version__}, motionopt {motionopt.__version__}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run: N = 10 200, fewer repeats")
    parser.add_argument("--robots", nargs="+", default=ROBOTS, help="URDF paths (relative to the repo) or names")
    parser.add_argument("--samples", nargs="+", type=int, default=None, help=f"batch sizes N (default {SAMPLES})")
    parser.add_argument("--markdown", metavar="OUT.md", help="also write the table as Markdown")
    parser.add_argument("--backend", choices=dynamics.BACKENDS, default=dynamics.default_backend())
    parser.add_argument("--compile", action="store_true", help="also time a cold compile and a warm start")
    parser.add_argument("--compile-only", action="store_true", help="only the compile and start-up section")
    args = parser.parse_args(argv)
    if args.compile_only:
        print(machine() + "\n" + "\n".join(compile_times()))
        return
    samples = args.samples or ([10, 200] if args.quick else SAMPLES)
    min_time, min_repeats = (0.02, 3) if args.quick else (0.2, 5)
    command = "python " + " ".join(shlex.quote(x) for x in [os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    info = [
        machine(),
        f"timing: medians over >= {min_repeats} interleaved rounds (ours, pinocchio) and >= {min_time} s per cell, "
        f"after one warm-up; FD step {FD_STEP:g}; ratio = ours / pinocchio (< 1: motionopt faster); "
        f"backend {args.backend}",
    ]
    print("\n".join(info), flush=True)

    rng = np.random.default_rng(0)
    rows: list[dict] = []
    robots = [load(name) for name in args.robots]
    for robot in robots:
        check(robot, rng, args.backend)
    print(table([]), flush=True)
    for robot in robots:
        for N in samples:
            rows.append(bench(robot, N, rng, min_time, min_repeats, args.backend))
            print(format_row(rows[-1]), flush=True)
    notes = verdicts(rows) + (compile_times() if args.compile else [])
    print("\n" + table(rows) + "\n\n" + "\n".join(notes))
    if args.markdown:
        md = [
            f"Command: `{command}`",
            "",
            *(f"- {x}" for x in info),
            "",
            table(rows, markdown=True),
            "",
            *(f"- {x}" for x in notes),
        ]
        Path(args.markdown).write_text("\n".join(md) + "\n")
        print(f"\nwrote {args.markdown}")


if __name__ == "__main__":
    main()
