"""Replay a result in meshcat: into a self-contained HTML page, or live in the browser."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .exceptions import MotionoptError
from .results import load_result
from .solvers import SolveResult
from .viewer import serve, write_html

__all__ = ["replay"]

MAX_FRAMES = 100_000  # an hour of motion at 30 frames/s


def replay(
    result: SolveResult | str | os.PathLike,
    html: str | os.PathLike | None = None,
    *,
    open_browser: bool = False,
    loop: bool = True,
    fps: float = 30,
) -> Path | str:
    """Show the motion of ``result`` (a :class:`SolveResult` or a result file).

    With ``html``, write a self-contained page that loops the motion in real time and
    return its path; without, serve it live on 127.0.0.1 until Ctrl-C and return the URL.
    """
    if not isinstance(result, SolveResult):
        result = load_result(result)
    p = result.problem
    if not p.tf * fps <= MAX_FRAMES:
        raise MotionoptError(
            f"the motion lasts {p.tf:g} s, too long to replay at {fps:g} frames/s (at most {MAX_FRAMES} frames)"
        )
    t = np.linspace(0.0, p.tf, max(2, int(np.ceil(p.tf * fps)) + 1))
    q = p.sample(result.x, t).q
    if html is not None:
        return write_html(p.robot, t, q, html, loop=loop, fps=fps)
    return serve(p.robot, t, q, open_browser=open_browser, loop=loop)
