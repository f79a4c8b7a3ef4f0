"""Shared by the bad-input tests of each module (test_problem_file, test_urdf_errors, test_results,
test_cli): one clear error line, exit code 2, no traceback, nothing overwritten.

Every case is checked twice:

* through the CLI, as a real subprocess: exit code 2, stderr is exactly one line that
  starts with ``motionopt: error:`` and names the problem, no ``Traceback`` anywhere,
  and the output files that existed before the run (``OUT.json``/``OUT.npz``/
  ``OUT.html`` with sentinel content) are byte-for-byte unchanged;
* through the API: ``pytest.raises(MotionoptError, match=...)``, and where the CLI only
  forwards the API's exception, the CLI line is exactly ``motionopt: error: <message>``.

Each test module registers its cases in a :class:`Cases` and takes its fixtures and tests
from :func:`bad_input_tests`: one module fixture runs them with :func:`run_cases`, all
subprocesses together (each costs ~0.7 s of start-up, mostly importing Pinocchio); the
tests then inspect their results with :func:`check_cli` and :func:`check_api`.

Unreadable files: ``chmod 000`` does not stop root (CAP_DAC_OVERRIDE). :func:`make_env`
detects whether permission bits block reads here; if they do not, the "unreadable"
cases use ``/proc/self/mem``, a regular file whose first bytes cannot be read by
anyone (EIO), so the read-error path is exercised either way. Files that are not
UTF-8 and FIFOs (which would block a naive reader forever) are tested in any case.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from motionopt import MotionoptError, load_problem, load_robot, save_result, solve

ROOT = Path(__file__).resolve().parents[1]
LIFT = ROOT / "robots" / "two_link_lift.toml"
TALOS = ROOT / "robots" / "talos_arm_reach.toml"
URDF = ROOT / "robots" / "two_link_planar.urdf"
TIMEOUT = 120  # s; a run takes ~1 s, the cap only keeps a hang (a FIFO read, say) from stalling the suite
FAST = 15.0  # s; "fails before the optimization starts" (the steepest run it replaces takes minutes)
SENTINEL = b"previous result, must survive a failed run\n"

# --------------------------------------------------------------------------- inputs
LIFT_TOML = LIFT.read_text()
VALID_FIELDS = f"""robot = "{URDF}"
q0 = [1.5707963267948966, 0.0]
qf = [0.0, 0.0]
tf = 1.0
"""
RESULT_DOC: dict = {}  # filled by the module fixture: a valid result document

URDF_HEAD = '<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base"/>\n'
LINK = """  <link name="{name}">
    <inertial><mass value="{mass}"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
"""
BARE_LINK = '  <link name="{name}"/>\n'
JOINT = """  <joint name="{name}" type="{type}">
    <parent link="{parent}"/><child link="{child}"/>
    <axis xyz="0 1 0"/>{limit}
  </joint>
"""
LIMIT = '<limit lower="-3" upper="3" effort="100" velocity="10"/>'


def urdf(name: str, links: list[str], joints: list[str]) -> str:
    return URDF_HEAD.format(name=name) + "".join(links) + "".join(joints) + "</robot>\n"


def joint(name, type_, parent, child, limit=LIMIT):
    return JOINT.format(name=name, type=type_, parent=parent, child=child, limit=limit if type_ != "fixed" else "")


def one_link(name: str, type_: str = "revolute", jname: str = "j1", limit: str = LIMIT) -> str:
    return urdf(name, [LINK.format(name="link1", mass=1.0)], [joint(jname, type_, "base", "link1", limit)])


# --------------------------------------------------------------------------- cases
@dataclass
class Case:
    """argv for ``motionopt`` (run in the case's directory), the API call that must raise
    the same error, and the text the error line must contain."""

    argv: list[str]
    api: Callable[[], object] | None
    needles: tuple[str, ...]
    same_message: bool = True  # the CLI line is exactly "motionopt: error: " + str(API exception)
    fast: bool = False  # must fail before the optimization starts (a long run otherwise)
    protected: list[Path] = field(default_factory=list)  # extra files that must stay unchanged


BUILDERS: dict[str, Callable[[Path, dict], Case]] = {}


class Cases:
    """The error cases of one test module: id → builder ``(directory, env) → Case``."""

    def __init__(self) -> None:
        self.builders: dict[str, Callable[[Path, dict], Case]] = {}
        self.cli_only: set[str] = set()  # inputs that only the command line has (output paths of optimize/compare)

    def case(self, fn):
        self.builders[fn.__name__.removeprefix("case_")] = fn
        return fn

    def cli_case(self, fn):
        self.cli_only.add(fn.__name__.removeprefix("case_"))
        return self.case(fn)

    def add(self, cid: str, fn: Callable[[Path, dict], Case]) -> None:
        self.builders[cid] = fn

    def ids(self) -> list[str]:
        return list(self.builders)

    def api_ids(self) -> list[str]:
        return [cid for cid in self.builders if cid not in self.cli_only]


def _outputs(d: Path) -> list[Path]:
    return [d / "OUT.json", d / "OUT.npz", d / "OUT.html"]


def optimize_file(d: Path, text: str | None, *needles, name="p.toml", extra=(), api_overrides=None) -> Case:
    p = d / name
    if text is not None:
        p.write_text(text)
    overrides = api_overrides or {}
    return Case(
        ["optimize", str(p), "-o", str(d / "OUT.json"), *extra],
        lambda: load_problem(p, **overrides),
        needles,
        protected=[p] if text is not None else [],
    )


def optimize_robot(d: Path, robot: str, *needles, extra=()) -> Case:
    """The lifting problem with its robot replaced (the robot fails to load first)."""
    return Case(
        ["optimize", str(LIFT), "--robot", robot, "-o", str(d / "OUT.json"), *extra],
        lambda: load_robot(robot),
        needles,
    )


def unreadable_file(d: Path, env: dict, name: str, text: str) -> Path:
    if env["permission_bits_block_reads"]:
        p = d / name
        p.write_text(text)
        p.chmod(0o000)
        return p
    return Path("/proc/self/mem")


def fifo(d: Path, name: str) -> Path:
    p = d / name
    os.mkfifo(p)
    return p


def long_run(d: Path, *outputs: str) -> list[str]:
    """A run that would take minutes: an output-path error must stop it before it starts."""
    return ["optimize", str(TALOS), "--method", "steepest", "--max-iter", "100000", *outputs]


# --------------------------------------------------------------------------- running them
RESULT_DOC: dict = {}  # filled by make_env: a valid result document


def _probe_permissions(d: Path) -> dict:
    f = d / "probe"
    f.write_text("x")
    f.chmod(0o000)
    try:
        f.read_text()
        reads = False
    except PermissionError:
        reads = True
    f.chmod(0o644)
    ro = d / "probe_dir"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        (ro / "x").write_text("x")
        writes = False
    except PermissionError:
        writes = True
    ro.chmod(0o755)
    return {"permission_bits_block_reads": reads, "permission_bits_block_writes": writes}


def run_cli(argv: list[str], cwd: Path) -> tuple[subprocess.CompletedProcess, float]:
    env = dict(os.environ, PYTHONIOENCODING="utf-8", MPLBACKEND="Agg")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "motionopt.cli", *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        encoding="utf-8",
        errors="replace",
        timeout=TIMEOUT,
    )
    return proc, time.perf_counter() - t0


def make_env(tmp_path_factory) -> dict:
    """What the builders need: a short solve of the lifting problem (``result``), its saved document
    (``RESULT_DOC``), and whether permission bits block reads / writes for this user."""
    d = tmp_path_factory.mktemp("env")
    problem = load_problem(LIFT)
    result = solve(problem, "newton", max_iter=2)
    save_result(result, d / "valid.json")
    RESULT_DOC.clear()
    RESULT_DOC.update(json.loads((d / "valid.json").read_text()))
    out = _probe_permissions(d)
    out["result"] = result
    return out


def run_cases(cases: Cases, env: dict, tmp_path_factory):
    """Generator for a module fixture: id → (case, process, seconds, {protected file: bytes before}),
    all subprocesses run in parallel; afterwards restores permissions for pytest's cleanup."""
    prepared = {}
    for cid, build in cases.builders.items():
        d = tmp_path_factory.mktemp(re.sub(r"\W", "_", cid))
        for p in _outputs(d):
            p.write_bytes(SENTINEL)
        c = build(d, env)
        files = _outputs(d) + c.protected
        prepared[cid] = (c, d, {p: p.read_bytes() for p in files})
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        futures = {cid: pool.submit(run_cli, c.argv, d) for cid, (c, d, _) in prepared.items()}
        done = {cid: f.result() for cid, f in futures.items()}
    yield {cid: (c, *done[cid], before) for cid, (c, d, before) in prepared.items()}
    for _, d, _ in prepared.values():  # let pytest clean up what we made read-only
        for p in d.rglob("*"):
            if not p.is_symlink():
                p.chmod(0o755)


def error_line(proc: subprocess.CompletedProcess) -> str:
    """Assert the exit code 2, exactly one stderr line "motionopt: error: ...", no traceback."""
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert proc.returncode == 2, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("motionopt: error: "), proc.stderr
    return lines[0]


def check_cli(run) -> None:
    """One error line with every needle, exit 2, the protected files unchanged (and, for a ``fast``
    case, the run stopped before the optimization started)."""
    c, proc, seconds, before = run
    line = error_line(proc)
    for needle in c.needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    for p, content in before.items():
        assert p.read_bytes() == content, f"{p} was changed by a failed run"
    if c.fast:
        assert seconds < FAST, f"took {seconds:.1f} s: the output check must come before the optimization"
        assert proc.stdout == "", f"the run started:\n{proc.stdout}"  # no iteration log, not even the header


def check_api(run) -> None:
    """The API call raises MotionoptError with the first needle (and, where the CLI only forwards it,
    the very message of the CLI's line)."""
    c, proc, _, _ = run
    with pytest.raises(MotionoptError, match=re.escape(c.needles[0])) as info:
        c.api()
    message = str(info.value)
    for needle in c.needles[1:] if c.same_message else ():
        assert needle in message
    if c.same_message:
        assert proc.stderr.strip() == f"motionopt: error: {message}"


def bad_input_tests(cases: Cases) -> tuple:
    """The module fixtures ``env`` (:func:`make_env`) and ``runs`` (:func:`run_cases`) and the two
    tests of a module's error cases, one per case id; at the end of the module, after the cases::

        env, runs, test_cli_one_error_line_exit_2_nothing_overwritten, test_api_raises_the_same_error = (
            bad_input_tests(CASES)
        )
    """

    @pytest.fixture(scope="module")
    def env(tmp_path_factory):
        return make_env(tmp_path_factory)

    @pytest.fixture(scope="module")
    def runs(env, tmp_path_factory):
        yield from run_cases(cases, env, tmp_path_factory)

    @pytest.mark.parametrize("cid", cases.ids())
    def test_cli_one_error_line_exit_2_nothing_overwritten(runs, cid):
        check_cli(runs[cid])

    @pytest.mark.filterwarnings("ignore::RuntimeWarning")  # tf = 1e-200: the spline basis overflows, as it should
    @pytest.mark.parametrize("cid", cases.api_ids())
    def test_api_raises_the_same_error(runs, cid):
        check_api(runs[cid])

    return env, runs, test_cli_one_error_line_exit_2_nothing_overwritten, test_api_raises_the_same_error
