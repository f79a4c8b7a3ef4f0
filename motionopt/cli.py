"""The ``motionopt`` command line.

Exit codes: 0 success (converged), 1 finished without converging (the result is still
written and says why), 2 bad input or usage, 130 interrupted (Ctrl-C or SIGTERM; the
best iterate so far is written, marked interrupted).

All user errors arrive here as :class:`MotionoptError` and leave as one line on
stderr; this module is the only place that turns them into exit codes.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import __version__, spec
from .exceptions import MotionoptError, did_you_mean
from .spec import LINE_SEARCHES, METHODS, STUDY_MAX_ITER, TOL

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
ROBOTS_DIR = Path(__file__).resolve().parent.parent / "robots"


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors as one line and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"motionopt: error: {message} (see `{self.prog} --help`)\n")


# --------------------------------------------------------------------------- helpers
def _numbers(text: str) -> list[float] | str:
    """'0.1,0.2' or '0.1' → floats; 'neutral' stays a word."""
    if text.strip() == "neutral":
        return "neutral"
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas or spaces, got {text!r}") from None


def _vector_arg(values) -> list[float] | str | None:
    if values is None:
        return None
    if values == ["neutral"] or values == "neutral":
        return "neutral"
    out: list[float] = []
    for v in values:
        if v == "neutral":
            raise MotionoptError("'neutral' cannot be mixed with numbers")
        out.extend(v)
    return out


def _locks(items: Sequence[str] | None) -> dict[str, float] | None:
    if not items:
        return None
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise MotionoptError(f"--lock expects JOINT=VALUE, got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise MotionoptError(f"--lock {item!r}: {value!r} is not a number") from None
    return out


def _unwritable(directory: Path) -> str | None:
    """Why no file can be created in ``directory``, or None if one can. Creating one is the
    only reliable test: permission bits do not stop root, and a read-only mount stops everyone."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".motionopt-probe-")
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(name)
    return None


def _check_output(path: str | None, suffix: str, what: str, inputs: Sequence[str | None] = ()) -> Path | None:
    """Fail before any work if ``path`` cannot be written: wrong suffix, missing or
    read-only directory, a directory in the way, or one of the inputs."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise MotionoptError(f"{what} {path!r} must end in {suffix}")
    try:
        return _check_writable(p, str(path), what, inputs)
    except (OSError, ValueError) as exc:  # a name the file system cannot hold
        raise MotionoptError(f"cannot write {what} {path}: {getattr(exc, 'strerror', None) or exc}") from None


def _check_writable(p: Path, path: str, what: str, inputs: Sequence[str | None]) -> Path:
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise MotionoptError(f"cannot write {what} {path}: directory {parent} does not exist")
    if p.is_dir():
        raise MotionoptError(f"cannot write {what} {path}: it is a directory")
    if p.suffix.lower() == ".json" and p.with_suffix(".npz").is_dir():  # the trajectory written beside it
        raise MotionoptError(f"cannot write {what} {path}: {p.with_suffix('.npz')} is a directory")
    why = _unwritable(parent)
    if why is not None:
        raise MotionoptError(f"cannot write {what} {path}: directory {parent} is not writable ({why})")
    for src in inputs:
        if src is not None and Path(src).exists() and p.resolve() == Path(src).resolve():
            raise MotionoptError(f"{what} {path} would overwrite the input file {src}")
    return p


class _Progress:
    """The iteration log: every iteration for the first 10, then at most one line a second."""

    def __init__(self, quiet: bool, prefix: str = ""):
        self.quiet, self.prefix = quiet, prefix
        self.last = -1.0
        self.pending: dict | None = None

    def header(self) -> None:
        if not self.quiet:
            print(f"{self.prefix}{'iter':>6} {'J':>14} {'|grad J|':>10} {'step':>10} {'elapsed':>9}", flush=True)

    def __call__(self, info: dict) -> None:
        now = time.perf_counter()
        if info["iteration"] < 10 or now - self.last >= 1.0:
            self._line(info)
            self.last, self.pending = now, None
        else:
            self.pending = info

    def _line(self, info: dict) -> None:
        if not self.quiet:
            print(
                f"{self.prefix}{info['iteration']:>6} {info['fun']:>14.8g} {info['grad_norm']:>10.3e} "
                f"{info['step']:>10.3g} {info['time']:>8.2f}s",
                flush=True,
            )

    def flush(self) -> None:
        if self.pending is not None:
            self._line(self.pending)
            self.pending = None


def _summary(result) -> str:
    text = (
        f"{result.method}: {result.message}\n"
        f"  J = {result.fun:.10g}, |grad J| = {result.grad_norm:.3e}, {result.nit} iterations, "
        f"{result.nfev} J / {result.njev} gradient / {result.nhev} Hessian evaluations, {result.time:.2f} s"
    )
    excess, joint = result.problem.limit_violation(result.x)
    if excess > 0:
        text += (
            f"\n  note: the motion leaves the position limits of joint {joint!r} by {excess:.3g} "
            "(limits are enforced at q0 and qf only)"
        )
    return text


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


# --------------------------------------------------------------------------- commands
def _problem_from_args(args):
    from .problem import MotionProblem
    from .problem_file import read_problem_file
    from .spec import ProblemSpec, SolverOptions

    if args.problem:
        table = read_problem_file(args.problem)
        where = f"problem file {args.problem}"
    else:
        missing = [f"--{n.replace('_', '-')}" for n in ("robot", "q0", "qf") if getattr(args, n) is None]
        if missing:
            raise MotionoptError(f"give a problem file, or {', '.join(missing)} (see motionopt optimize --help)")
        table = {"robot": args.robot, "tf": 1.0}
        where = "command line"
    overrides = {
        "robot": args.robot,
        "q0": _vector_arg(args.q0),
        "qf": _vector_arg(args.qf),
        "tf": args.tf,
        "control_points": args.control_points,
        "degree": args.degree,
        "boundary": args.boundary,
        "quadrature": args.quadrature,
        "weights": _vector_arg(args.weights),
        "lock": _locks(args.lock),
        "hessian": args.hessian,
    }
    table.update({k: v for k, v in overrides.items() if v is not None})
    if args.fixed_base:
        table["fixed_base"] = True
    if args.allow_outside_limits:
        table["allow_outside_limits"] = True
    spec = ProblemSpec.from_dict(table, where=where)
    # the solver options are checked before anything is loaded or printed
    options = SolverOptions.from_dict(table.get("solver", {}), where=f"{where} [solver]")
    options = options.replace(
        method=getattr(args, "method", None),
        tol=args.tol,
        max_iter=getattr(args, "max_iter", None),
        line_search=args.line_search,
    )
    return MotionProblem.from_spec(spec), options


def _optimize(args) -> int:
    from .results import load_result
    from .solvers import solve

    out = _check_output(args.output, ".json", "result file", [args.problem, args.init])
    plot = _check_output(args.plot, ".png", "plot", [args.problem])
    html = _check_output(args.html, ".html", "HTML replay", [args.problem])
    problem, options = _problem_from_args(args)
    x0 = None
    if args.init:
        warm = load_result(args.init, robot=problem.robot)
        P = warm.control_points()
        if P.shape != (problem.m, problem.nv):
            raise MotionoptError(
                f"--init {args.init}: its control points are {P.shape[0]}×{P.shape[1]}, "
                f"this problem needs {problem.m}×{problem.nv}"
            )
        x0 = problem.x_from_control_points(P)
    if not args.quiet:
        print(f"{problem}; J at the start = {problem.cost(problem.initial_guess() if x0 is None else x0):.8g}")
    progress = _Progress(args.quiet)
    progress.header()
    result = solve(problem, options, x0=x0, callback=progress)
    _write_outputs(result, out, plot, html, args.view, args.quiet, progress)
    if result.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if result.success else EXIT_NOT_CONVERGED


def _write_outputs(result, out, plot, html, view, quiet, progress) -> None:
    from .results import save_result

    # The run is over: a (further) Ctrl-C or SIGTERM, or a closed stdout, must not stop its result
    # from being written, so it is written first.
    with _DeferredInterrupts():
        if out is not None:
            json_path, npz = save_result(result, out)
        progress.flush()
        print(_summary(result), file=sys.stdout if result.success else sys.stderr)
        if out is not None and not quiet:
            print(f"wrote {json_path} and {npz}")
    if result.interrupted:
        return
    if plot is not None:
        from .plots import plot_result

        plot_result(result, plot)
        if not quiet:
            print(f"wrote {plot}")
    if html is not None:
        from .replay import replay

        replay(result, html=html)
        if not quiet:
            print(f"wrote {html} (open it in a browser)")
    if view:
        from .replay import replay

        replay(result)


class _DeferredInterrupts:
    """Hold SIGINT/SIGTERM until the block ends (short, atomic writes)."""

    def __enter__(self):
        self.hit = False
        self.old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self.old:
            signal.signal(s, self._note)
        return self

    def _note(self, signum, frame):
        self.hit = True

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        if self.hit and exc[0] is None:
            raise KeyboardInterrupt
        return False


def _compare(args) -> int:
    from .plots import plot_convergence, plot_motion
    from .results import save_result
    from .study import compare, describe_minimum, format_table

    outdir = Path(args.out_dir)
    if outdir.exists() and not outdir.is_dir():
        raise MotionoptError(f"--out-dir {outdir} exists and is not a directory")
    if not outdir.exists():
        parent = outdir.parent if str(outdir.parent) else Path(".")
        if not parent.is_dir():
            raise MotionoptError(f"cannot create --out-dir {outdir}: directory {parent} does not exist")
        why = _unwritable(parent)
        if why is not None:
            raise MotionoptError(f"cannot create --out-dir {outdir}: directory {parent} is not writable ({why})")
    else:
        why = _unwritable(outdir)
        if why is not None:
            raise MotionoptError(f"--out-dir {outdir} is not writable ({why})")
    from .problem import MotionProblem
    from .problem_file import read_spec

    spec, options = read_spec(args.problem)
    options = options.replace(tol=args.tol, line_search=args.line_search)
    methods = args.methods or list(METHODS)
    for m in methods:
        if m not in METHODS:
            raise MotionoptError(
                f"--methods: unknown method {m!r}{did_you_mean(m, METHODS)} (choose among {', '.join(METHODS)})"
            )
    caps = {"steepest": args.steepest_max_iter} if args.steepest_max_iter is not None else {}
    if args.max_iter is not None:
        caps = dict.fromkeys(methods, args.max_iter)
    problem = MotionProblem.from_spec(spec)
    print(f"{problem}; J at the linear initial guess = {problem.cost(problem.initial_guess()):.6f}")
    progress = {m: _Progress(args.quiet, prefix=f"{m:>9} ") for m in methods}

    def callback(method, info):
        if info["iteration"] == 0:
            progress[method].header()
        progress[method](info)
        if info["iteration"] == 0:
            progress[method].last = time.perf_counter()

    results = compare(problem, methods, options, max_iter=caps, callback=callback)
    from .io_utils import atomic_write_text

    # The runs are over: a (further) Ctrl-C or SIGTERM, or a closed stdout, must not stop the results
    # from being written, so they are written first.
    with _DeferredInterrupts():
        interrupted = any(r.interrupted for r in results.values())
        table = format_table(results)
        minima = "\n".join(
            f"- {m}: {describe_minimum(r)} (mid-motion excursion from the line)" for m, r in results.items()
        )
        outdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(outdir / "table.md", table + "\n\n" + minima + "\n")
        for m, r in results.items():
            save_result(r, outdir / f"{m}.json")
        for p in progress.values():
            p.flush()
        print()
        print(table)
        print(minima)
    if not interrupted:
        title = f"{problem.robot.name}: tol = {options.tol:g}"
        plot_convergence(results, outdir / "figure1_convergence.png", title=title)
        plot_motion(results, outdir / "figure2_motion.png", title=title)
        if args.html:
            from .replay import replay

            best = min(results, key=lambda m: results[m].fun)
            replay(results[best], html=outdir / "replay.html")
    figures = "" if interrupted else ", figure1_convergence.png, figure2_motion.png"
    page = ", replay.html (the lowest J)" if args.html and not interrupted else ""
    print(f"wrote {outdir}/: table.md, <method>.json/.npz{figures}{page}")
    return EXIT_INTERRUPTED if interrupted else EXIT_OK


def _check(args) -> int:
    from .check import check_robot, format_report
    from .robot import load_robot

    robot = load_robot(args.robot, lock=_locks(args.lock), fixed_base=args.fixed_base)
    rows = check_robot(robot, samples=args.samples, seed=args.seed)
    print(format_report(robot, rows))
    return EXIT_OK if all(r.passed for r in rows) else EXIT_NOT_CONVERGED


def _replay(args) -> int:
    from .replay import replay
    from .results import load_result

    html = _check_output(args.html, ".html", "HTML replay", [args.result])
    result = load_result(args.result)
    if html is not None:
        replay(result, html=html)
        print(f"wrote {html} (open it in a browser)")
    else:
        replay(result, open_browser=args.open)
    return EXIT_OK


def _robots(args) -> int:
    from .robot import example_robot_names

    print("shipped problems and robots (" + str(ROBOTS_DIR) + "):")
    for p in sorted(ROBOTS_DIR.glob("*.toml")) + sorted(ROBOTS_DIR.glob("*.urdf")):
        first = next(
            (
                ln.strip().lstrip("#").removeprefix("<!--").strip()
                for ln in p.read_text().splitlines()
                if ln.startswith("#") or ln.strip().startswith("<!--")
            ),
            "",
        )
        print(f"  {p.name:28s} {first}")
    print("\nexample-robot-data names (fixed-base arms load directly; legged robots need --fixed-base):")
    names = example_robot_names()
    for i in range(0, len(names), 6):
        print("  " + "  ".join(f"{n:20s}" for n in names[i : i + 6]).rstrip())
    return EXIT_OK


# --------------------------------------------------------------------------- parser
def _add_problem_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("problem (override the file, or define it without one)")
    g.add_argument("--robot", help="URDF path or example-robot-data name")
    g.add_argument("--q0", type=_numbers, nargs="+", metavar="Q", help="start configuration [rad] (or 'neutral')")
    g.add_argument("--qf", type=_numbers, nargs="+", metavar="Q", help="goal configuration [rad] (or 'neutral')")
    g.add_argument("--tf", type=float, help=f"duration [s] (default {spec.TF:g})")
    g.add_argument(
        "--control-points", type=int, help=f"B-spline control points per joint (default {spec.CONTROL_POINTS})"
    )
    g.add_argument("--degree", type=int, help=f"B-spline degree (default {spec.DEGREE})")
    g.add_argument("--boundary", choices=["rest", "position"], help="rest-to-rest (default) or positions only")
    g.add_argument("--quadrature", type=int, help=f"Gauss-Legendre nodes per knot span (default {spec.QUADRATURE})")
    g.add_argument("--weights", type=_numbers, nargs="+", metavar="W", help="torque weights, diagonal of W")
    g.add_argument("--lock", action="append", metavar="JOINT=VALUE", help="fix a joint (repeatable)")
    g.add_argument("--fixed-base", action="store_true", help="drop a floating root joint")
    g.add_argument("--allow-outside-limits", action="store_true", help="accept q0/qf outside the joint limits")
    g.add_argument("--hessian", choices=["exact", "gauss-newton"], help="Hessian for newton/hybrid (default exact)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="motionopt",
        description="Minimum-effort robot motions (½∫τᵀWτ dt over B-spline trajectories) with exact gradients "
        "and Hessians from an in-house Lie-group RNEA on Pinocchio.",
        epilog="exit codes: 0 converged / ok, 1 not converged (result still written), 2 bad input, 130 interrupted",
    )
    parser.add_argument("--version", action="version", version=f"motionopt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("optimize", help="optimize one motion", description="Optimize one motion and write the result.")
    p.add_argument("problem", nargs="?", help="problem file (TOML); see robots/two_link_lift.toml")
    p.add_argument("--method", choices=METHODS, help=f"default: the file's, else {spec.METHOD}")
    p.add_argument("--tol", type=float, help=f"stop when |grad J| < tol (default: the file's, else {TOL:g})")
    p.add_argument(
        "--max-iter",
        type=int,
        help="iteration cap (default: the file's, else per method: "
        + ", ".join(f"{m} {n}" for m, n in spec.DEFAULT_MAX_ITER.items())
        + ")",
    )
    p.add_argument(
        "--line-search", choices=LINE_SEARCHES, help=f"default: the file's, else {spec.LINE_SEARCH} (strong Wolfe)"
    )
    p.add_argument("--init", metavar="RESULT", help="warm start from an earlier result file")
    p.add_argument("-o", "--output", metavar="RESULT.json", help="write the result (JSON + NPZ trajectory)")
    p.add_argument("--plot", metavar="PNG", help="write trajectories, torques and convergence")
    p.add_argument("--html", metavar="REPLAY.html", help="write a self-contained meshcat replay")
    p.add_argument("--view", action="store_true", help="replay live in meshcat (127.0.0.1) after optimizing")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    _add_problem_options(p)
    p.set_defaults(func=_optimize)

    p = sub.add_parser(
        "compare",
        help="the paper's study: all methods, table and figures",
        description="Run newton, bfgs, steepest and hybrid from the linear initial guess.",
    )
    p.add_argument("problem", help="problem file (TOML)")
    p.add_argument(
        "--tol", type=float, help=f"stop when |grad J| < tol (default: the file's, else {TOL:g}, the paper's)"
    )
    p.add_argument("--methods", nargs="+", metavar="METHOD", help="subset of newton bfgs steepest hybrid")
    p.add_argument("--max-iter", type=int, help="iteration cap for every method")
    p.add_argument(
        "--steepest-max-iter", type=int, help=f"cap for steepest descent (default {STUDY_MAX_ITER['steepest']})"
    )
    p.add_argument(
        "--line-search", choices=LINE_SEARCHES, help=f"default: the file's, else {spec.LINE_SEARCH} (strong Wolfe)"
    )
    p.add_argument("--out-dir", default="out", help="where the table, results and figures go (default ./out)")
    p.add_argument("--html", action="store_true", help="also write replay.html of the lowest-J motion")
    p.add_argument("--quiet", action="store_true", help="no iteration log")
    p.set_defaults(func=_compare)

    p = sub.add_parser(
        "check",
        help="validate our dynamics derivatives against Pinocchio",
        description="Compare rnea and its first/second derivatives with Pinocchio at random states.",
    )
    p.add_argument("robot", help="URDF path or example-robot-data name")
    p.add_argument("--samples", type=int, default=5, help="random states (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lock", action="append", metavar="JOINT=VALUE")
    p.add_argument("--fixed-base", action="store_true")
    p.set_defaults(func=_check)

    p = sub.add_parser("replay", help="replay a result in meshcat", description="Replay a saved result in meshcat.")
    p.add_argument("result", help="result file (JSON)")
    p.add_argument("--html", metavar="OUT.html", help="write a self-contained page instead of serving live")
    p.add_argument("--open", action="store_true", help="open the live viewer in a browser")
    p.set_defaults(func=_replay)

    p = sub.add_parser("robots", help="list shipped problems and loadable robots")
    p.set_defaults(func=_robots)
    from .batch.commands import add_commands

    add_commands(sub)
    return parser


def _one_line(text: object) -> str:
    """``text`` on one printable line: newlines, control characters and lone surrogates
    (from a file name, say) are shown as escapes."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"motionopt: warning: {_one_line(message)}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``motionopt`` command; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, a usage error: argparse has printed its line
        return EXIT_OK if exc.code is None else exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    # Process-wide settings for the run, restored on return (main may be called in-process).
    saved = warnings.showwarning, signal.getsignal(signal.SIGTERM), np.seterr(all="ignore")
    warnings.showwarning = _one_line_warning
    _sigterm_as_interrupt()
    try:
        return args.func(args)
    except MotionoptError as exc:
        print(f"motionopt: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("motionopt: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    finally:
        warnings.showwarning = saved[0]
        signal.signal(signal.SIGTERM, saved[1])
        np.seterr(**saved[2])


if __name__ == "__main__":
    sys.exit(main())
