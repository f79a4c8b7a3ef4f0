"""The ``motionopt`` command line (also ``python -m motionopt`` and ``python -m motionopt.cli``).

Exit codes (:mod:`.exits`): success, not converged (the result is still written and says
why), bad input or usage, interrupted (Ctrl-C or SIGTERM; the best iterate so far is written).

All user errors arrive here as :class:`MotionoptError` and leave as one line on
stderr; :func:`main` is the only place that turns them into exit codes. Parts:
:mod:`.parser` (arguments), :mod:`.inputs` (arguments → spec and options),
:mod:`.commands` (the subcommands), :mod:`.outputs` (output checks, summary, writing),
:mod:`.progress` (the iteration log), :mod:`.exits` (exit codes).
"""

from __future__ import annotations

import signal
import sys
import warnings
from collections.abc import Sequence

import numpy as np

from ..exceptions import MotionoptError
from .exits import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK
from .parser import build_parser

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_NOT_CONVERGED", "EXIT_OK", "build_parser", "main"]


def sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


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
    sigterm_as_interrupt()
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
