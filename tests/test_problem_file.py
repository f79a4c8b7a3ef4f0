"""Problem files (motionopt/problem_file.py): reading, checking and building a MotionProblem.

Bad input (error_cases.py says how each case is checked): every mistake in a problem file, or in
a value the command line puts into one, is one ``motionopt: error:`` line naming the field,
exit 2, nothing overwritten, and the same MotionoptError from the API.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from error_cases import (
    LIFT,
    LIFT_TOML,
    RESULT_DOC,
    URDF,
    VALID_FIELDS,
    Cases,
    bad_input_tests,
    error_line,
    fifo,
    optimize_file,
    run_cli,
    unreadable_file,
)

import motionopt
from motionopt import MotionoptError, load_problem, load_result, load_robot, solve
from motionopt.problem_file import problem_from_dict, read_problem_file

CASES = Cases()
case = CASES.case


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
        d, text, "q0[1] = 4 is outside the limits [-3.14159, 3.14159] rad of joint 'elbow'", "--allow-outside-limits"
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


# --------------------------------------------------------------------------- running them
env, runs, test_cli_one_error_line_exit_2_nothing_overwritten, test_api_raises_the_same_error = bad_input_tests(CASES)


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


def test_error_line_stays_one_line_for_odd_names(tmp_path):
    """A file name with a newline (TOML strings may hold one) is shown escaped."""
    p = tmp_path / "p.toml"
    p.write_text(VALID_FIELDS.replace(f'robot = "{URDF}"', 'robot = "arm\\nv2.urdf"'))
    proc, _ = run_cli(["optimize", str(p)], tmp_path)
    assert "URDF file not found" in error_line(proc) and "arm\\nv2.urdf" in proc.stderr


def test_problem_from_dict_of_a_result_reports_the_field(tmp_path, env):
    # a result file names its URDF relative to itself (robot.source keeps the absolute path)
    spec = dict(RESULT_DOC["problem"], tf=-1.0, robot=RESULT_DOC["robot"]["source"])
    with pytest.raises(MotionoptError, match="tf must be a positive"):
        problem_from_dict(spec)


def test_relative_robot_path_is_resolved_beside_the_problem_file(tmp_path, monkeypatch):
    """`robot = "two_link_planar.urdf"` in robots/two_link_lift.toml names the file beside it, whatever
    the working directory."""
    monkeypatch.chdir(tmp_path)
    p = load_problem(LIFT)
    assert p.robot.joint_names == ["shoulder", "elbow"]
    assert Path(p.robot.source).resolve() == URDF.resolve()


def test_fields_and_overrides_reach_the_problem(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(
        VALID_FIELDS + 'control_points = 11\ndegree = 4\nboundary = "position"\nquadrature = 7\nweights = [2.0, 0.5]\n'
    )
    p = load_problem(f)
    assert (p.m, p.degree, p.boundary, p.quadrature, p.tf) == (11, 4, "position", 7, 1.0)
    assert p.weights.tolist() == [2.0, 0.5]
    assert p.q0.tolist() == [1.5707963267948966, 0.0] and p.qf.tolist() == [0.0, 0.0]
    # free variables: 11 control points, one fixed at each end (position boundary), 2 joints
    assert p.size == (11 - 2) * 2
    q = load_problem(f, tf=2.5, control_points=9, weights=None)  # None leaves the file's value
    assert (q.tf, q.m) == (2.5, 9) and q.weights.tolist() == [2.0, 0.5]


def test_neutral_configuration(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(VALID_FIELDS.replace("q0 = [1.5707963267948966, 0.0]", 'q0 = "neutral"'))
    assert load_problem(f).q0.tolist() == [0.0, 0.0]


def test_solver_table_is_read(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(VALID_FIELDS + '[solver]\nmethod = "bfgs"\ntol = 1e-4\nmax_iter = 7\nline_search = "exact"\n')
    assert read_problem_file(f)["solver"] == {"method": "bfgs", "tol": 1e-4, "max_iter": 7, "line_search": "exact"}
