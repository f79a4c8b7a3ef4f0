"""Progress of long runs (batch, sweep, compare, optimize): a tqdm bar with count, rate and
ETA when stderr is a terminal; a plain line at every 10 % otherwise (a log file, CI); nothing
with ``quiet``."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]

PLAIN_STEP = 10  # [%] between the plain lines written when stderr is not a terminal


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """``total`` units of work, ``initial`` of them already done (a resumed batch).

    Use :meth:`update` as units finish and :meth:`close` at the end (or as a context manager).
    """

    def __init__(
        self, total: int, desc: str, *, quiet: bool = False, initial: int = 0, unit: str = "problem",
        stream: TextIO | None = None,
    ) -> None:  # fmt: skip
        self.total, self.desc, self.unit, self.done = max(0, int(total)), desc, unit, int(initial)
        self.initial = self.done
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()
        self.bar = None
        self.quiet = quiet
        self.next_pct = (self._pct() // PLAIN_STEP + 1) * PLAIN_STEP
        if quiet or self.total == 0:
            return
        isatty = getattr(self.stream, "isatty", lambda: False)
        if isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, desc=desc, unit=unit, file=self.stream,
                            dynamic_ncols=True, leave=True)  # fmt: skip

    def _pct(self) -> int:
        return 100 if self.total == 0 else int(100 * self.done // self.total)

    def update(self, n: int = 1, note: str | None = None) -> None:
        """``n`` more units are done; ``note`` (e.g. the last J) shows beside the bar."""
        self.done += n
        if self.quiet or self.total == 0:
            return
        if self.bar is not None:
            if note:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(n)
            return
        if self._pct() >= self.next_pct or self.done >= self.total:
            self.next_pct = (self._pct() // PLAIN_STEP + 1) * PLAIN_STEP
            elapsed = time.perf_counter() - self.t0
            rate = (self.done - self.initial) / elapsed if elapsed > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else float("nan")
            eta_text = _duration(eta) if eta == eta else "?"
            extra = f", {note}" if note else ""
            print(
                f"{self.desc}: {self.done}/{self.total} ({self._pct()}%), {rate:.3g} {self.unit}/s, "
                f"elapsed {_duration(elapsed)}, ETA {eta_text}{extra}",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SolveProgress:
    """Progress of one long solve, as an iteration callback: the share of the way from the first
    ‖∇J‖ down to ``tol`` on a log scale (Newton's last iterations take it most of the way at
    once). Nothing shows during the first ``delay`` seconds, so short runs stay quiet."""

    def __init__(self, tol: float, desc: str = "optimize", *, quiet: bool = False, delay: float = 2.0,
                 stream: TextIO | None = None) -> None:  # fmt: skip
        self.tol, self.desc, self.quiet, self.delay, self.stream = float(tol), desc, quiet, delay, stream
        self.g0: float | None = None
        self.t0 = time.perf_counter()
        self.bar: Progress | None = None

    def fraction(self, grad_norm: float) -> float:
        """Share of the way from the first ‖∇J‖ to tol, in [0, 1]."""
        import math

        if self.g0 is None or not (grad_norm > 0 and math.isfinite(grad_norm)):
            return 0.0
        if grad_norm < self.tol or self.g0 <= self.tol:
            return 1.0
        return min(1.0, max(0.0, math.log(self.g0 / grad_norm) / math.log(self.g0 / self.tol)))

    def __call__(self, info: dict) -> None:
        g = float(info["grad_norm"])
        if self.g0 is None:
            self.g0 = g
        if self.quiet or time.perf_counter() - self.t0 < self.delay:
            return
        pct = int(100 * self.fraction(g) + 1e-9)  # 0.75 computed as 0.7499… is 75 %
        if self.bar is None:  # the rate and ETA count from here
            self.bar = Progress(100, self.desc, unit="%", stream=self.stream, initial=pct)
        if pct > self.bar.done:
            self.bar.update(pct - self.bar.done, note=f"iteration {info['iteration']}, |grad J| = {g:.3g}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
