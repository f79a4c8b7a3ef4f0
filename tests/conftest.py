"""Session setup shared by all test files."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    """Compile (or load) the numba kernels once, before any test: the CLI subprocess tests then load
    them from the on-disk cache instead of each compiling (and printing the compile notice on stderr)."""
    from motionopt.kernels import ensure_compiled

    ensure_compiled(quiet=True, load_all=True)
