"""Helpers shared by the benchmark scripts: what is being measured, and with which threads."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_CORETYPE")


def source_state() -> str:
    """The motionopt checkout being measured: commit, and whether the package has local changes."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "motionopt"],
                               capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "motionopt source: unknown (not a git checkout)"
    return f"motionopt source: commit {head}" + (" + uncommitted changes in motionopt/" if dirty else "")


def thread_settings() -> str:
    """The thread-count environment variables that are set, e.g. ``"OPENBLAS_NUM_THREADS=1"`` (or "")."""
    return ", ".join(f"{k}={os.environ[k]}" for k in THREAD_VARIABLES if k in os.environ)
