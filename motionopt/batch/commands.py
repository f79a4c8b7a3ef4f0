"""The ``motionopt batch``, ``sweep`` and ``export`` subcommands."""

from __future__ import annotations

from pathlib import Path

from ..exceptions import MotionoptError
from .warm import WARM_STARTS

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INTERRUPTED = 0, 1, 130
DEFAULT_WARM_START = "nearest"  # measured: fewer iterations on talos_arm (docs/BENCHMARKS.md)


def _check_outdir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise MotionoptError(f"output folder {out} exists and is not a directory")
    parent = out.parent if str(out.parent) else Path(".")
    if not out.exists() and not parent.is_dir():
        raise MotionoptError(f"cannot create output folder {out}: directory {parent} does not exist")
    return out


def scheduler_executor(address: str):
    """A ``concurrent.futures`` executor on the Dask cluster at ``address`` (and its client)."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - a dependency
        raise MotionoptError("--scheduler needs Dask: pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise MotionoptError(f"--scheduler {address}: cannot connect to a Dask scheduler ({exc})") from None
    return client.get_executor(), client


def _batch(args) -> int:
    from .config import read_batch
    from .run import run_batch

    out = _check_outdir(args.output)
    if args.workers is not None and args.workers < 1:
        raise MotionoptError(f"--workers must be at least 1, got {args.workers}")
    batch = read_batch(args.batch)
    executor = client = None
    if args.scheduler:
        executor, client = scheduler_executor(args.scheduler)
    try:
        report = run_batch(batch, out, workers=args.workers, executor=executor, warm_start=args.warm_start,
                           quiet=args.quiet, retry_failed=args.retry_failed)  # fmt: skip
    finally:
        if client is not None:
            client.close()
    left = report.total - report.skipped - report.solved - report.failed
    text = (
        f"batch {args.batch}: {report.total} problems; {report.skipped} finished earlier, {report.solved} solved "
        f"and {report.failed} failed now; mean iterations (converged) {report.mean_iterations:.3g}; "
        f"{report.wall:.1f} s; wrote {out / 'index.csv'}"
    )
    if report.interrupted:
        print(f"{text}\nmotionopt: interrupted with {left} problems left; rerun the same command to finish them")
        return EXIT_INTERRUPTED
    print(text)
    from .dataset import read_index

    status = read_index(out)["status"]
    return EXIT_OK if (status == "converged").all() else EXIT_NOT_CONVERGED


def add_commands(sub) -> None:
    """Register the subcommands on the ``motionopt`` parser's subparsers."""
    p = sub.add_parser(
        "batch",
        help="solve many problems (a grid, random samples or a list) into a resumable folder",
        description="Solve every problem of a batch file (a base problem plus what varies) on local worker "
        "processes or a Dask cluster. Each result is written when it finishes; rerunning the same command "
        "skips what is done.",
    )
    p.add_argument("batch", help="batch file (TOML); see robots/talos_arm_batch.toml")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created; resumed if present)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786) instead of local workers")
    p.add_argument("--warm-start", choices=WARM_STARTS, default=DEFAULT_WARM_START,
                   help=f"seed each problem from its nearest solved neighbour (default {DEFAULT_WARM_START})")
    p.add_argument("--retry-failed", action="store_true", help="solve again the problems recorded as failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_batch)

