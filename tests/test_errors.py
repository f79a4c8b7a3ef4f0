"""Bad input: one clear error line, exit code 2, no traceback, nothing overwritten.

Every case is checked twice:

* through the CLI, as a real subprocess: exit code 2, stderr is exactly one line that
  starts with ``motionopt: error:`` and names the problem, no ``Traceback`` anywhere,
  and the output files that existed before the run (``OUT.json``/``OUT.npz``/
  ``OUT.html`` with sentinel content) are byte-for-byte unchanged;
* through the API: ``pytest.raises(MotionoptError, match=...)``, and where the CLI only
  forwards the API's exception, the CLI line is exactly ``motionopt: error: <message>``.

The subprocesses of all cases are started together by one module fixture (each costs
~0.7 s of start-up, mostly importing Pinocchio), the tests then inspect their results.

Unreadable files: ``chmod 000`` does not stop root (CAP_DAC_OVERRIDE). The fixture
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

import numpy as np
import pytest

import motionopt
from motionopt import MotionoptError, load_problem, load_result, load_robot, save_result, solve
from motionopt.problem_file import problem_from_dict, read_problem_file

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
CLI_ONLY: set[str] = set()  # inputs that only the command line has (output paths of optimize/compare)


def case(fn):
    BUILDERS[fn.__name__.removeprefix("case_")] = fn
    return fn


def cli_only(fn):
    CLI_ONLY.add(fn.__name__.removeprefix("case_"))
    return case(fn)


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


# problem files -----------------------------------------------------------------------
@case
def case_problem_missing(d, env):
    return optimize_file(d, None, "problem file not found", str(d / "p.toml"))


@case
def case_problem_is_directory(d, env):
    (d / "p.toml").mkdir()
    return optimize_file(d, None, "problem file is a directory", str(d / "p.toml"))


@case
def case_problem_unreadable(d, env):
    p = unreadable_file(d, env, "p.toml", LIFT_TOML)
    why = "Permission denied" if env["permission_bits_block_reads"] else "Input/output error"
    return optimize_file(d, None, f"cannot read problem file {p}: {why}", name=str(p))


@case
def case_problem_not_utf8(d, env):
    (d / "p.toml").write_bytes(b'robot = "\xff\xfe"\n')
    return optimize_file(d, None, "is not UTF-8 text")


@case
def case_problem_fifo(d, env):
    fifo(d, "p.toml")
    return optimize_file(d, None, "problem file is not a regular file", str(d / "p.toml"))


@case
def case_toml_invalid(d, env):
    return optimize_file(d, VALID_FIELDS + "control_points = [9\n", "is not valid TOML", "Unclosed array")


@case
def case_toml_missing_required_field(d, env):
    return optimize_file(d, VALID_FIELDS.replace("qf = [0.0, 0.0]\n", ""), "required field 'qf' is missing")


@case
def case_toml_unknown_field_suggests(d, env):
    return optimize_file(
        d, VALID_FIELDS + "control_point = 9\n", "unknown field 'control_point'; did you mean 'control_points'?"
    )


@case
def case_toml_unknown_solver_field_suggests(d, env):
    return optimize_file(
        d, VALID_FIELDS + '[solver]\nmetod = "bfgs"\n', "[solver]: unknown field 'metod'; did you mean 'method'"
    )


@case
def case_toml_wrong_type_tf(d, env):
    text = VALID_FIELDS.replace("tf = 1.0", 'tf = "1.0"')
    return optimize_file(d, text, "field 'tf' must be a duration in seconds, got str '1.0'")


@case
def case_toml_wrong_type_control_points(d, env):
    return optimize_file(d, VALID_FIELDS + "control_points = 9.5\n", "field 'control_points' must be an integer")


@case
def case_toml_wrong_type_q0_entries(d, env):
    text = VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", 'q0 = ["up", 0.0]')
    return optimize_file(d, text, "q0 must be a list of 2 numbers, got ['up', 0.0]")


@case
def case_toml_wrong_type_boolean(d, env):
    return optimize_file(d, VALID_FIELDS + 'fixed_base = "yes"\n', "field 'fixed_base' must be true or false")


@case
def case_q0_wrong_length(d, env):
    text = VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", "q0 = [1.0, 0.0, 0.0]")
    return optimize_file(d, text, "q0 must have 2 entries (one per joint), got 3")


@case
def case_qf_wrong_length_on_command_line(d, env):
    return optimize_file(
        d,
        VALID_FIELDS,
        "qf must have 2 entries (one per joint), got 1",
        extra=["--qf", "1"],
        api_overrides={"qf": [1.0]},
    )


@case
def case_q0_nan(d, env):
    text = VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", "q0 = [nan, 0.0]")
    return optimize_file(d, text, "q0 contains NaN or infinite values: [nan, 0.0]")


@case
def case_qf_inf(d, env):
    text = VALID_FIELDS.replace("qf = [0.0, 0.0]", "qf = [0.0, -inf]")
    return optimize_file(d, text, "qf contains NaN or infinite values: [0.0, -inf]")


@case
def case_q0_outside_limits(d, env):
    text = VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", "q0 = [1.0, 4.0]")
    return optimize_file(
        d, text, "q0[1] = 4 is outside the limits [-3.14159, 3.14159] of joint 'elbow'", "--allow-outside-limits"
    )


@case
def case_tf_zero(d, env):
    return optimize_file(d, VALID_FIELDS.replace("tf = 1.0", "tf = 0"), "tf must be a positive, finite duration")


@case
def case_tf_negative(d, env):
    text = VALID_FIELDS.replace("tf = 1.0", "tf = -2.5")
    return optimize_file(d, text, "tf must be a positive, finite duration in seconds, got -2.5")


@case
def case_tf_nan(d, env):
    return optimize_file(d, VALID_FIELDS.replace("tf = 1.0", "tf = nan"), "tf must be a positive, finite", "nan")


@case
def case_tf_so_short_that_the_trajectory_overflows(d, env):
    return optimize_file(d, VALID_FIELDS.replace("tf = 1.0", "tf = 1e-200"), "tf = 1e-200 s is too short")


@case
def case_too_few_control_points(d, env):
    return optimize_file(
        d, VALID_FIELDS + "control_points = 4\n", "control_points = 4 is too few: degree 3 with boundary 'rest'"
    )


@case
def case_too_few_control_points_for_degree(d, env):
    text = VALID_FIELDS + 'degree = 5\ncontrol_points = 5\nboundary = "position"\n'
    return optimize_file(d, text, "control_points = 5 is too few: degree 5", "needs at least 6")


@case
def case_degree_zero(d, env):
    return optimize_file(d, VALID_FIELDS + "degree = 0\n", "degree must be at least 1, got 0")


@case
def case_quadrature_zero(d, env):
    return optimize_file(d, VALID_FIELDS + "quadrature = 0\n", "quadrature must be at least 1, got 0")


@case
def case_control_points_absurd(d, env):
    text = VALID_FIELDS + "control_points = 1000000000\n"
    return optimize_file(d, text, "control_points = 1000000000 is unreasonably large")


@case
def case_weights_negative(d, env):
    return optimize_file(d, VALID_FIELDS + "weights = [1.0, -0.5]\n", "weights must be non-negative, got [1.0, -0.5]")


@case
def case_solver_method_unknown(d, env):
    c = optimize_file(d, VALID_FIELDS + '[solver]\nmethod = "gradient"\n', "unknown method 'gradient'")
    p = Path(c.argv[1])
    c.api = lambda: solve(load_problem(p), read_problem_file(p)["solver"]["method"])
    return c


# URDFs --------------------------------------------------------------------------------
@case
def case_urdf_missing(d, env):
    return optimize_robot(d, str(d / "arm.urdf"), "URDF file not found", str(d / "arm.urdf"))


@case
def case_urdf_is_directory(d, env):
    (d / "arm.urdf").mkdir()
    return optimize_robot(d, str(d / "arm.urdf"), "URDF path is a directory")


@case
def case_urdf_unreadable(d, env):
    p = unreadable_file(d, env, "arm.urdf", URDF.read_text())
    why = "Permission denied" if env["permission_bits_block_reads"] else "Input/output error"
    return optimize_robot(d, str(p), f"cannot read URDF file {p}: {why}")


@case
def case_urdf_not_utf8(d, env):
    (d / "arm.urdf").write_bytes(b"<robot name='\xff'/>")
    return optimize_robot(d, str(d / "arm.urdf"), "is not UTF-8 text")


@case
def case_urdf_fifo(d, env):
    return optimize_robot(d, str(fifo(d, "arm.urdf")), "URDF path is not a regular file")


@case
def case_urdf_not_xml(d, env):
    (d / "arm.urdf").write_text("robot: two_link\njoints: [shoulder, elbow]\n")
    return optimize_robot(d, str(d / "arm.urdf"), "is not valid XML")


@case
def case_urdf_no_movable_joint(d, env):
    text = urdf("rigid", [LINK.format(name="link1", mass=1.0)], [joint("weld", "fixed", "base", "link1")])
    (d / "rigid.urdf").write_text(text)
    return optimize_robot(d, str(d / "rigid.urdf"), "has no movable joint")


@case
def case_urdf_missing_link(d, env):
    text = urdf(
        "broken",
        [LINK.format(name="link1", mass=1.0), LINK.format(name="link2", mass=1.0)],
        [joint("shoulder", "revolute", "base", "link1"), joint("elbow", "revolute", "link1", "link_2")],
    )
    (d / "broken.urdf").write_text(text)
    return optimize_robot(
        d,
        str(d / "broken.urdf"),
        "joint 'elbow' references child link 'link_2', which is not defined",
        "did you mean 'link2'",
    )


@case
def case_urdf_moving_link_without_inertia(d, env):
    text = urdf(
        "ghost",
        [LINK.format(name="link1", mass=1.0), BARE_LINK.format(name="link2")],
        [joint("shoulder", "revolute", "base", "link1"), joint("elbow", "revolute", "link1", "link2")],
    )
    (d / "ghost.urdf").write_text(text)
    return optimize_robot(d, str(d / "ghost.urdf"), "joint 'elbow' moves link 'link2', which has no <inertial>")


@case
def case_urdf_mass_not_a_number(d, env):
    (d / "heavy.urdf").write_text(one_link("heavy").replace('mass value="1.0"', 'mass value="heavy"'))
    return optimize_robot(d, str(d / "heavy.urdf"), "link 'link1' has <mass value='heavy'>", "finite")


@case
def case_urdf_joints_form_a_loop(d, env):
    text = urdf(
        "loop",
        [LINK.format(name="link1", mass=1.0), LINK.format(name="link2", mass=1.0)],
        [
            joint("a", "revolute", "base", "link1"),
            joint("b", "revolute", "link1", "link2"),
            joint("c", "revolute", "link2", "link1"),
        ],
    )
    (d / "loop.urdf").write_text(text)
    return optimize_robot(d, str(d / "loop.urdf"), "link 'link1' is the child of joints 'a' and 'c'")


@case
def case_urdf_revolute_without_limits(d, env):
    # urdfdom's own complaint (printed by C++ on stderr) becomes the one line
    (d / "nolimit.urdf").write_text(one_link("nolimit", limit=""))
    return optimize_robot(d, str(d / "nolimit.urdf"), "Joint [j1] is of type REVOLUTE but it does not specify limits")


@case
def case_urdf_unknown_joint_type(d, env):
    (d / "hinge.urdf").write_text(one_link("hinge", type_="hinge"))
    return optimize_robot(d, str(d / "hinge.urdf"), "joint 'j1' has type 'hinge'", "revolute")


@case
def case_urdf_floating_joint(d, env):
    (d / "float.urdf").write_text(one_link("float", type_="floating", jname="drift", limit=""))
    return optimize_robot(
        d,
        str(d / "float.urdf"),
        "joint 'drift' is a floating joint",
        "make it fixed in the URDF, or lock it",
        "--lock drift=0",
    )


@case
def case_urdf_planar_joint(d, env):
    (d / "planar.urdf").write_text(one_link("planar", type_="planar", jname="slide_plane", limit=""))
    return optimize_robot(
        d, str(d / "planar.urdf"), "joint 'slide_plane' is a planar joint", "two prismatic and one revolute", "lock it"
    )


# robots by name ----------------------------------------------------------------------
@case
def case_robot_unknown_name_suggests(d, env):
    return optimize_robot(d, "ur55", "unknown robot 'ur55'", "did you mean 'ur5'")


@case
def case_robot_floating_base(d, env):
    return Case(
        ["optimize", "--robot", "solo12", "--q0", "neutral", "--qf", "neutral", "-o", str(d / "OUT.json")],
        lambda: load_robot("solo12"),
        ("robot 'solo12': joint 'root_joint' is a floating base", "--fixed-base", "fixed_base=True"),
    )


@case
def case_robot_lock_unknown_joint_suggests(d, env):
    return Case(
        ["optimize", str(LIFT), "--lock", "elbw=0.5", "-o", str(d / "OUT.json")],
        lambda: load_robot(URDF, lock={"elbw": 0.5}),
        ("cannot lock joint 'elbw'", "did you mean 'elbow'"),
    )


# output paths: must fail before a run that would take minutes ------------------------
def long_run(d: Path, *outputs: str) -> list[str]:
    return ["optimize", str(TALOS), "--method", "steepest", "--max-iter", "100000", *outputs]


@case
def case_output_directory_missing(d, env):
    out = d / "no_such_dir" / "r.json"
    return Case(
        long_run(d, "-o", str(out)),
        lambda: save_result(env["result"], out),
        (f"cannot write result file {out}", "does not exist"),
        same_message=False,
        fast=True,
    )


@case
def case_output_directory_not_writable(d, env):
    if env["permission_bits_block_writes"]:
        ro = d / "read_only"
        ro.mkdir()
        ro.chmod(0o555)
    else:  # root: no permission bit stops it, but nobody can create a file in /proc
        ro = Path("/proc")
    out = ro / "r.json"
    return Case(
        long_run(d, "-o", str(out)),
        lambda: save_result(env["result"], out),
        (f"cannot write result file {out}", "not writable"),
        same_message=False,
        fast=True,
    )


@case
def case_output_is_a_directory(d, env):
    (d / "r.json").mkdir()
    return Case(
        long_run(d, "-o", str(d / "r.json")),
        lambda: save_result(env["result"], d / "r.json"),
        (f"cannot write result file {d / 'r.json'}",),
        same_message=False,
        fast=True,
    )


@cli_only
def case_output_is_the_problem_file(d, env):
    p = d / "problem.json"  # a problem file (TOML) that happens to end in .json
    p.write_text(TALOS.read_text())
    return Case(
        ["optimize", str(p), "--method", "steepest", "--max-iter", "100000", "-o", str(p)],
        None,
        (f"result file {p} would overwrite the input file {p}",),
        fast=True,
        protected=[p],
    )


@cli_only
def case_output_wrong_suffix_would_hit_the_problem_file(d, env):
    p = d / "problem.toml"
    p.write_text(LIFT_TOML.replace('"two_link_planar.urdf"', f'"{URDF}"'))
    return Case(["optimize", str(p), "-o", str(p)], None, ("must end in .json",), fast=True, protected=[p])


@cli_only
def case_html_directory_missing(d, env):
    out = d / "nowhere" / "replay.html"
    return Case(long_run(d, "--html", str(out)), None, (f"cannot write HTML replay {out}", "does not exist"), fast=True)


@cli_only
def case_plot_directory_missing(d, env):
    out = d / "nowhere" / "plot.png"
    return Case(long_run(d, "--plot", str(out)), None, (f"cannot write plot {out}", "does not exist"), fast=True)


@cli_only
def case_compare_out_dir_parent_missing(d, env):
    out = d / "nowhere" / "study"
    return Case(
        ["compare", str(TALOS), "--steepest-max-iter", "100000", "--out-dir", str(out)],
        None,
        (f"cannot create --out-dir {out}", "does not exist"),
        fast=True,
    )


@cli_only
def case_compare_out_dir_is_a_file(d, env):
    (d / "study").write_bytes(SENTINEL)
    return Case(
        ["compare", str(TALOS), "--steepest-max-iter", "100000", "--out-dir", str(d / "study")],
        None,
        ("exists and is not a directory",),
        fast=True,
        protected=[d / "study"],
    )


# result files: replay --html, optimize --init, load_result ----------------------------
def result_cases(name: str, make: Callable[[Path, dict], Path], *needles: str):
    def replay(d, env):
        r = make(d, env)
        return Case(["replay", str(r), "--html", str(d / "OUT.html")], lambda: load_result(r), needles)

    def init(d, env):
        r = make(d, env)
        argv = ["optimize", str(LIFT), "--init", str(r), "-o", str(d / "OUT.json")]
        return Case(argv, lambda: load_result(r), needles)

    BUILDERS[f"{name}[replay]"] = replay
    BUILDERS[f"{name}[init]"] = init


def _write_doc(d: Path, edit: Callable[[dict], None], text: str | None = None) -> Path:
    p = d / "result.json"
    if text is None:
        doc = json.loads(json.dumps(RESULT_DOC))
        edit(doc)
        text = json.dumps(doc)
    p.write_text(text)
    return p


def _drop(*keys):
    def edit(doc):
        target = doc
        for k in keys[:-1]:
            target = target[k]
        del target[keys[-1]]

    return edit


result_cases("result_missing", lambda d, env: d / "result.json", "result file not found")
result_cases("result_is_directory", lambda d, env: (d / "result.json").mkdir() or d / "result.json", "is a directory")
result_cases("result_fifo", lambda d, env: fifo(d, "result.json"), "result path is not a regular file")
result_cases(
    "result_unreadable",
    lambda d, env: unreadable_file(d, env, "result.json", json.dumps(RESULT_DOC)),
    "cannot read result file",
)
result_cases(
    "result_corrupt_json", lambda d, env: _write_doc(d, None, json.dumps(RESULT_DOC)[:300]), "is corrupt (not JSON"
)
result_cases(
    "result_not_a_result", lambda d, env: _write_doc(d, None, '{"hello": 1}'), "is not a motionopt result file"
)
result_cases(
    "result_other_schema_version",
    lambda d, env: _write_doc(d, lambda doc: doc.update(schema_version=2)),
    "has schema version 2; this motionopt reads version 1",
)
result_cases(
    "result_missing_control_points",
    lambda d, env: _write_doc(d, _drop("control_points")),
    "is corrupt or incomplete: field 'control_points' is missing",
)
result_cases(
    "result_missing_problem_field",
    lambda d, env: _write_doc(d, _drop("problem", "q0")),
    "problem: required field 'q0' is missing",
)
result_cases(
    "result_wrong_type",
    lambda d, env: _write_doc(d, lambda doc: doc.update(history=None)),
    "field 'history' must be dict, got NoneType",
)


# --------------------------------------------------------------------------- running them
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


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    d = tmp_path_factory.mktemp("env")
    problem = load_problem(LIFT)
    result = solve(problem, "newton", max_iter=2)
    save_result(result, d / "valid.json")
    RESULT_DOC.update(json.loads((d / "valid.json").read_text()))
    out = _probe_permissions(d)
    out["result"] = result
    return out


@pytest.fixture(scope="module")
def runs(env, tmp_path_factory):
    """id → (case, process, seconds, {protected file: bytes before}); all run in parallel."""
    prepared = {}
    for cid, build in BUILDERS.items():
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


IDS = list(BUILDERS)


@pytest.mark.parametrize("cid", IDS)
def test_cli_one_error_line_exit_2_nothing_overwritten(runs, cid):
    c, proc, seconds, before = runs[cid]
    line = error_line(proc)
    for needle in c.needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    for p, content in before.items():
        assert p.read_bytes() == content, f"{p} was changed by a failed run"
    if c.fast:
        assert seconds < FAST, f"took {seconds:.1f} s: the output check must come before the optimization"
        assert proc.stdout == "", f"the run started:\n{proc.stdout}"  # no iteration log, not even the header


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # tf = 1e-200: the spline basis overflows, as it should
@pytest.mark.parametrize("cid", [cid for cid in IDS if cid not in CLI_ONLY])
def test_api_raises_the_same_error(runs, cid):
    c, proc, _, _ = runs[cid]
    with pytest.raises(MotionoptError, match=re.escape(c.needles[0])) as info:
        c.api()
    message = str(info.value)
    for needle in c.needles[1:] if c.same_message else ():
        assert needle in message
    if c.same_message:
        assert proc.stderr.strip() == f"motionopt: error: {message}"


# --------------------------------------------------------------------------- the good side
def test_unreadable_detection_is_not_a_silent_skip(env, tmp_path):
    """Whoever runs the tests, the "unreadable" cases above used a file that really cannot be
    read: a chmod-000 file where permission bits are enforced, else (root) /proc/self/mem."""
    p = unreadable_file(tmp_path, env, "x.toml", "x")
    with pytest.raises(OSError):
        p.read_bytes()
    if p != Path("/proc/self/mem"):
        p.chmod(0o644)  # chmod 000 did block the read


def test_allow_outside_limits_accepts_what_the_default_rejects(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text(VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", "q0 = [1.0, 4.0]"))
    with pytest.raises(MotionoptError, match=r"q0\[1\] = 4 is outside the limits"):
        load_problem(p)
    assert load_problem(p, allow_outside_limits=True).q0.tolist() == [1.0, 4.0]
    robot = load_robot(URDF)
    assert motionopt.MotionProblem(robot, [1.0, 4.0], [0.0, 0.0], allow_outside_limits=True).size == 10
    proc, _ = run_cli(["optimize", str(p), "--allow-outside-limits", "--max-iter", "2", "--quiet"], tmp_path)
    assert proc.returncode in (0, 1) and "error" not in proc.stderr and "Traceback" not in proc.stderr
    p.write_text(p.read_text() + "allow_outside_limits = true\n")
    proc, _ = run_cli(["optimize", str(p), "--max-iter", "2", "--quiet", "-o", "r.json"], tmp_path)
    assert proc.returncode in (0, 1) and "error" not in proc.stderr
    assert load_result(tmp_path / "r.json").problem.allow_outside_limits


def test_solo12_loads_with_a_fixed_base():
    robot = load_robot("solo12", fixed_base=True)
    assert robot.nv == 12 and "root_joint" not in robot.joint_names


MESH_URDF = """<?xml version="1.0"?>
<robot name="meshy">
  <link name="base"/>
  <link name="link1">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="meshes/missing_forearm.stl"/></geometry></visual>
    <visual><geometry><box size="0.1 0.1 0.5"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
</robot>
"""


def test_missing_mesh_dynamics_work_and_the_viewer_still_writes_a_page(tmp_path):
    from motionopt.viewer import write_html

    (tmp_path / "meshy.urdf").write_text(MESH_URDF)
    with pytest.warns(UserWarning, match="missing_forearm.stl could not be found"):
        robot = load_robot(tmp_path / "meshy.urdf")
    tau = motionopt.rnea(robot, np.zeros(1), np.zeros(1), np.ones(1))
    np.testing.assert_allclose(tau, [0.1])  # I_yy · a: the mass sits on the axis, gravity has no lever
    t = np.linspace(0.0, 1.0, 11)
    page = write_html(robot, t, np.sin(t)[:, None], tmp_path / "meshy.html")
    assert page.stat().st_size > 10_000 and "<html" in page.read_text()[:2000].lower()


def test_missing_mesh_on_the_command_line_is_one_warning(tmp_path):
    (tmp_path / "meshy.urdf").write_text(MESH_URDF)
    proc, _ = run_cli(
        [
            "optimize",
            "--robot",
            "meshy.urdf",
            "--q0",
            "0",
            "--qf",
            "1",
            "--max-iter",
            "3",
            "--quiet",
            "-o",
            "r.json",
            "--html",
            "r.html",
        ],
        tmp_path,
    )
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr and "error" not in proc.stderr
    warnings_ = [ln for ln in proc.stderr.splitlines() if ln.startswith("motionopt: warning:")]
    assert len(warnings_) == 1 and "missing_forearm.stl" in warnings_[0], proc.stderr
    assert (tmp_path / "r.json").exists() and (tmp_path / "r.html").stat().st_size > 10_000


def test_usage_errors_are_one_line_too(tmp_path):
    proc, _ = run_cli(["optimize", str(LIFT), "--max-iter", "many"], tmp_path)
    line = error_line(proc)
    assert "--max-iter: invalid int value: 'many'" in line and "motionopt optimize --help" in line


def test_error_line_stays_one_line_for_odd_names(tmp_path):
    """A file name with a newline (TOML strings may hold one) is shown escaped."""
    p = tmp_path / "p.toml"
    p.write_text(VALID_FIELDS.replace(f'robot = "{URDF}"', 'robot = "arm\\nv2.urdf"'))
    proc, _ = run_cli(["optimize", str(p)], tmp_path)
    assert "URDF file not found" in error_line(proc) and "arm\\nv2.urdf" in proc.stderr


def test_problem_from_dict_of_a_result_reports_the_field(tmp_path, env):
    spec = dict(RESULT_DOC["problem"], tf=-1.0)
    with pytest.raises(MotionoptError, match="tf must be a positive"):
        problem_from_dict(spec)


def test_init_with_a_result_of_another_robot(tmp_path, env):
    r = tmp_path / "r.json"
    r.write_text(json.dumps(RESULT_DOC))
    proc, _ = run_cli(["optimize", str(TALOS), "--init", str(r), "-o", "OUT.json"], tmp_path)
    assert "is a motion of robot 'two_link_planar', not of 'talos_arm'" in error_line(proc)
    with pytest.raises(MotionoptError, match="is a motion of robot 'two_link_planar', not of 'talos_arm'"):
        load_result(r, robot=load_robot("talos_arm"))


def test_init_with_a_result_of_another_size(tmp_path, env):
    r = tmp_path / "r.json"
    r.write_text(json.dumps(RESULT_DOC))
    proc, _ = run_cli(["optimize", str(LIFT), "--init", str(r), "--control-points", "10", "-o", "OUT.json"], tmp_path)
    assert "its control points are 9×2, this problem needs 10×2" in error_line(proc)
    assert not (tmp_path / "OUT.json").exists()


def test_replay_of_an_absurdly_long_motion_is_refused():
    """A result with tf = 1e9 s would need 3e10 frames: refused with the package's error, not a memory blow-up."""
    from motionopt import MotionProblem, replay

    p = MotionProblem(load_robot(URDF), [1.5707963267948966, 0.0], [0.0, 0.0], tf=1e9)
    r = solve(p, "newton", max_iter=0)
    with pytest.raises(MotionoptError, match="too long to replay"):
        replay(r, html="never-written.html")
