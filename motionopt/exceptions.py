"""The one exception type of motionopt.

Every problem with what a user gave us (files, robots, numbers) is raised as
:class:`MotionoptError` with a one-line message that names the offending field
or file and, where possible, says what to do. The command line turns it into
that line on stderr and exit code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class MotionoptError(Exception):
    """Bad input or an unrecoverable condition, with a message meant for a person."""


def closest(word: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """Return up to ``n`` of ``candidates`` that look like ``word`` (for "did you mean")."""
    return difflib.get_close_matches(word, list(candidates), n=n, cutoff=0.5)


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """A suffix such as ``"; did you mean 'tf'?"`` or an empty string."""
    matches = closest(word, candidates)
    if not matches:
        return ""
    return "; did you mean " + " or ".join(repr(m) for m in matches) + "?"
