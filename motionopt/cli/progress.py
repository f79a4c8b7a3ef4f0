"""The iteration log of ``optimize`` and ``compare``."""

from __future__ import annotations

import time

from ..spec import LOG_EVERY_ITERATION

__all__ = ["Progress"]


class Progress:
    """The iteration log: every iteration for the first 10, then at most one line a second.
    ``constrained``: the third column is the KKT residual ‖∇J + Gᵀz + Eᵀy‖ of the limited
    solve (what it converges on), not ‖∇J‖."""

    def __init__(self, quiet: bool, prefix: str = "", constrained: bool = False):
        self.quiet, self.prefix = quiet, prefix
        self.column = "KKT" if constrained else "|grad J|"
        self.last = -1.0
        self.pending: dict | None = None

    def header(self) -> None:
        if not self.quiet:
            print(f"{self.prefix}{'iter':>6} {'J':>14} {self.column:>10} {'step':>10} {'elapsed':>9}", flush=True)

    def __call__(self, info: dict) -> None:
        now = time.perf_counter()
        if info["iteration"] < LOG_EVERY_ITERATION or now - self.last >= 1.0:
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
