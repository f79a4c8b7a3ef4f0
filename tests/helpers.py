"""Shared by the test files: the shipped lifting problem and a real `motionopt` subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from functools import cache
from pathlib import Path

from motionopt import load_robot
from motionopt.problem_file import problem_from_dict, read_problem_file

ROOT = Path(__file__).resolve().parents[1]
LIFT = ROOT / "robots" / "two_link_lift.toml"


@cache
def _robot(source: str):
    return load_robot(source)


def lift(**overrides):
    """A fresh lifting problem (fresh evaluation counters), its robot loaded once per session."""
    spec = read_problem_file(LIFT)
    spec.update(overrides)
    return problem_from_dict(spec, robot=_robot(spec["robot"]))


def run_motionopt(*argv, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the command line as a real subprocess (``python -m motionopt.cli``), capturing its output."""
    env = dict(os.environ, PYTHONIOENCODING="utf-8", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "motionopt.cli", *map(str, argv)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        encoding="utf-8",
        timeout=timeout,
    )
