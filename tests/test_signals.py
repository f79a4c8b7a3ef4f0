"""Work is never lost: Ctrl-C (SIGINT) and SIGTERM mid-run, and atomic writes.

Real ``motionopt`` subprocesses on the 7-dof example with steepest descent (which
would run for minutes): once the iteration log shows a few iterations, a signal is
sent; the process must exit with 130 and leave the best iterate so far in the result
file, marked interrupted, with a finite J no larger than at the start.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import LIFT, run_motionopt

from motionopt import load_result

ROOT = Path(__file__).resolve().parents[1]
TALOS = ROOT / "robots" / "talos_arm_reach.toml"
STARTUP_TIMEOUT = 90  # s until the iteration log shows enough lines (normally ~2 s)
EXIT_TIMEOUT = 60  # s from the signal to the exit (normally well under 1 s)
ITERATION = re.compile(r"^\s*(?:(?P<method>[a-z]+)\s+)?(?P<it>\d+)\s+\S+\s+\S+\s+\S+\s+\S+s$")
SIGNALS = [pytest.param(signal.SIGINT, id="SIGINT"), pytest.param(signal.SIGTERM, id="SIGTERM")]


def _default_sigint() -> None:
    """In the child: SIGINT back to its default, so that Python turns it into KeyboardInterrupt
    even when the test runner itself was started with SIGINT ignored (a background job)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Running:
    """A ``motionopt`` subprocess whose stdout is collected line by line in a thread."""

    def __init__(self, argv: list[str], cwd: Path):
        env = dict(os.environ, PYTHONIOENCODING="utf-8", PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "motionopt.cli", *map(str, argv)],
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            encoding="utf-8",
            preexec_fn=_default_sigint,
        )
        self.lines: list[str] = []
        self.stderr = ""
        self._out = threading.Thread(target=self._read_stdout, daemon=True)
        self._err = threading.Thread(target=self._read_stderr, daemon=True)
        self._out.start()
        self._err.start()

    def _read_stdout(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def _read_stderr(self):
        self.stderr = self.proc.stderr.read()

    def iterations(self, method: str | None = None) -> list[int]:
        out = []
        for line in list(self.lines):
            m = ITERATION.match(line)
            if m and (method is None or m["method"] == method):
                out.append(int(m["it"]))
        return out

    def wait_for_iteration(self, n: int, method: str | None = None) -> None:
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while max(self.iterations(method), default=-1) < n:
            assert self.proc.poll() is None, f"exited early ({self.proc.returncode}):\n{self.text()}"
            assert time.monotonic() < deadline, f"no iteration {n} after {STARTUP_TIMEOUT} s:\n{self.text()}"
            time.sleep(0.05)

    def interrupt(self, sig: int) -> int:
        self.proc.send_signal(sig)  # by pid: only the process this test started
        try:
            code = self.proc.wait(timeout=EXIT_TIMEOUT)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        self._out.join(10)
        self._err.join(10)
        return code

    def text(self) -> str:
        return "\n".join(self.lines) + "\n--- stderr ---\n" + self.stderr


def assert_interrupted_result(path: Path) -> dict:
    doc = json.loads(path.read_text())
    assert doc["interrupted"] is True and doc["success"] is False and doc["status"] == 4
    assert "interrupted" in doc["message"]
    assert math.isfinite(doc["fun"])
    assert doc["fun"] <= doc["history"]["fun"][0]  # the best iterate, never worse than the start
    assert doc["nit"] >= 3
    assert path.with_suffix(".npz").exists()
    back = load_result(path)  # and it is a complete, loadable result
    assert back.interrupted and back.fun == doc["fun"]
    assert back.problem.cost(back.x) == pytest.approx(doc["fun"], rel=1e-12)
    return doc


def no_temporary_files(d: Path) -> None:
    assert not [p.name for p in d.iterdir() if ".tmp" in p.name], sorted(p.name for p in d.iterdir())


@pytest.mark.parametrize("sig", SIGNALS)
def test_optimize_interrupted_writes_the_best_iterate(tmp_path, sig):
    out = tmp_path / "OUT.json"
    run = Running(["optimize", TALOS, "--method", "steepest", "--max-iter", "100000", "-o", out], tmp_path)
    run.wait_for_iteration(3)
    code = run.interrupt(sig)
    assert code == 130, run.text()
    assert "Traceback" not in run.stderr, run.stderr
    assert "interrupted" in run.stderr
    doc = assert_interrupted_result(out)
    assert doc["method"] == "steepest"
    assert f"wrote {out}" in "\n".join(run.lines)
    no_temporary_files(tmp_path)


@pytest.mark.parametrize("sig", SIGNALS)
def test_optimize_interrupted_replaces_an_older_result_completely(tmp_path, sig):
    """An earlier OUT.json is replaced by the interrupted run's complete result (atomic)."""
    out = tmp_path / "OUT.json"
    out.write_text('{"old": true}\n')
    run = Running(["optimize", TALOS, "--method", "steepest", "--max-iter", "100000", "-o", out], tmp_path)
    run.wait_for_iteration(3)
    assert run.interrupt(sig) == 130, run.text()
    assert_interrupted_result(out)
    no_temporary_files(tmp_path)


@pytest.mark.parametrize("sig", SIGNALS)
def test_compare_interrupted_writes_table_and_results(tmp_path, sig):
    d = tmp_path / "study"
    run = Running(
        ["compare", TALOS, "--methods", "newton", "steepest", "--steepest-max-iter", "100000", "--out-dir", d],
        tmp_path,
    )
    run.wait_for_iteration(3, method="steepest")  # newton has converged, steepest is running
    code = run.interrupt(sig)
    assert code == 130, run.text()
    assert "Traceback" not in run.stderr, run.stderr
    table = (d / "table.md").read_text()
    assert re.search(r"\| newton +\|.*\| converged +\|", table), table
    assert re.search(r"\| steepest +\|.*\| interrupted +\|", table), table
    assert_interrupted_result(d / "steepest.json")
    newton = json.loads((d / "newton.json").read_text())
    assert newton["success"] is True and newton["interrupted"] is False
    assert not (d / "figure1_convergence.png").exists()  # figures only after a complete study
    no_temporary_files(d)


def test_interrupt_before_the_run_starts_writes_nothing(tmp_path):
    """A signal during start-up (importing, loading the robot) exits 130 without output files."""
    out = tmp_path / "OUT.json"
    run = Running(["optimize", TALOS, "--method", "steepest", "--max-iter", "100000", "-o", out], tmp_path)
    time.sleep(0.3)
    code = run.interrupt(signal.SIGTERM)
    # 130 once our handler is installed; -SIGTERM if it came even before that (the interpreter starting)
    assert code in (130, -signal.SIGTERM), run.text()
    assert "Traceback" not in run.stderr
    if not out.exists():
        return
    assert_interrupted_result(out)  # the run had started after all: then it must be complete


# --------------------------------------------------------------------------- atomic writes
def _run(*argv, cwd) -> subprocess.CompletedProcess:
    return run_motionopt(*argv, cwd=cwd)


def test_existing_result_survives_a_failed_run(tmp_path):
    out = tmp_path / "OUT.json"
    ok = _run("optimize", LIFT, "--quiet", "-o", out, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    before = out.read_bytes(), out.with_suffix(".npz").read_bytes()
    for bad in (
        ["optimize", LIFT, "--tf", "-1", "-o", out],  # bad value
        ["optimize", LIFT, "--robot", "ur55", "-o", out],  # bad robot
        ["optimize", LIFT, "--init", tmp_path / "missing.json", "-o", out],  # bad warm start
        ["optimize", LIFT, "-o", out, "--plot", tmp_path / "nowhere" / "p.png"],  # bad second output
    ):
        proc = _run(*bad, cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.splitlines()) == 1 and proc.stderr.startswith("motionopt: error:")
        assert (out.read_bytes(), out.with_suffix(".npz").read_bytes()) == before
    assert load_result(out).success
    no_temporary_files(tmp_path)


@pytest.mark.parametrize("name", ["problem.json", "problem.toml"])
def test_the_problem_file_is_never_overwritten(tmp_path, name):
    p = tmp_path / name
    p.write_text(LIFT.read_text().replace('"two_link_planar.urdf"', f'"{ROOT / "robots" / "two_link_planar.urdf"}"'))
    before = p.read_bytes()
    proc = _run("optimize", p, "-o", p, cwd=tmp_path)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert line.startswith("motionopt: error:") and "\n" not in line
    assert ("would overwrite the input file" in line) if name.endswith(".json") else ("must end in .json" in line)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == [name]


def test_warm_start_file_is_not_overwritten(tmp_path):
    r = tmp_path / "r.json"
    assert _run("optimize", LIFT, "--max-iter", "2", "--quiet", "-o", r, cwd=tmp_path).returncode == 1
    before = r.read_bytes()
    proc = _run("optimize", LIFT, "--init", r, "-o", r, cwd=tmp_path)
    assert proc.returncode == 2 and "would overwrite the input file" in proc.stderr
    assert r.read_bytes() == before
