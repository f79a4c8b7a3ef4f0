"""motionopt.urdf: telling paths from names, the URDF checks, native stderr capture, mesh repair.

The command-line side of the same errors (one line, exit 2) is in test_errors.py; here each
check of :func:`check_urdf_text` is called directly, and the loader's results are compared
with Pinocchio's own parser.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import error_cases as ec
import numpy as np
import pinocchio as pin
import pytest

import motionopt
from motionopt import MotionoptError, load_robot
from motionopt.urdf import _native_stderr, check_urdf_text, example_robot_names, load_model

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = ROOT / "robots" / "two_link_planar.urdf"
TREE = ROOT / "tests" / "data" / "prismatic_tree.urdf"

LINK = (
    '<link name="{name}"><inertial><mass value="{mass}"/>'
    '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
)
JOINT = (
    '<joint name="{name}" type="{type}"><parent link="{parent}"/><child link="{child}"/>'
    '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
)


def robot_xml(links: list[str], joints: list[str]) -> str:
    return '<robot name="t"><link name="base"/>' + "".join(links) + "".join(joints) + "</robot>"


def j(name: str, type_: str = "revolute", parent: str = "base", child: str = "l1") -> str:
    return JOINT.format(name=name, type=type_, parent=parent, child=child)


def link(name: str, mass: str = "1.0") -> str:
    return LINK.format(name=name, mass=mass)


GOOD = robot_xml([link("l1"), link("l2")], [j("a"), j("b", parent="l1", child="l2")])
BAD = {
    "not_xml": ("robot: two_link\n", "is not valid XML"),
    "root": ("<robots/>", "the root element is <robots>, expected <robot>"),
    "no_link": ('<robot name="t"/>', "has no <link>"),
    "joint_type": (robot_xml([link("l1")], [j("a", type_="revolut")]), "has type 'revolut'.*did you mean 'revolute'"),
    "no_type": (robot_xml([link("l1")], [j("a").replace(' type="revolute"', "")]), "joint 'a' has no type"),
    "child_missing": (robot_xml([link("l1")], [j("a", child="l9")]), "child link 'l9', which is not defined"),
    "parent_typo": (robot_xml([link("l1")], [j("a", parent="bse")]), "parent link 'bse'.*did you mean 'base'"),
    "all_fixed": (robot_xml([link("l1")], [j("a", type_="fixed")]), "has no movable joint"),
    "nan_mass": (robot_xml([link("l1", "nan")], [j("a")]), "link 'l1' has <mass value='nan'>"),
    "negative_mass": (robot_xml([link("l1", "-1")], [j("a")]), "finite, non-negative number"),
    "two_parents": (
        robot_xml([link("l1"), link("l2")], [j("a"), j("b", parent="l2", child="l1"), j("c", child="l2")]),
        "link 'l1' is the child of joints 'a' and 'b'",
    ),
    "loop": (
        robot_xml([link("l1"), link("l2")], [j("a", parent="l2", child="l1"), j("b", parent="l1", child="l2")]),
        "the joints form a loop through link",
    ),
    "massless_subtree": (
        robot_xml(['<link name="l1"/>'], [j("a")]),
        "joint 'a' moves link 'l1', which has no <inertial>",
    ),
}


def test_a_good_urdf_passes_the_checks() -> None:
    check_urdf_text(GOOD, Path("good.urdf"))
    check_urdf_text(TWO_LINK.read_text(), TWO_LINK)
    check_urdf_text(TREE.read_text(), TREE)


@pytest.mark.parametrize("case", list(BAD))
def test_each_mistake_is_named(case: str) -> None:
    text, message = BAD[case]
    with pytest.raises(MotionoptError, match=message) as info:
        check_urdf_text(text, Path("arm.urdf"))
    assert "arm.urdf" in str(info.value) and "\n" not in str(info.value)


def test_massless_link_is_fine_when_a_later_link_carries_mass() -> None:
    text = robot_xml(['<link name="l1"/>', link("l2")], [j("a"), j("b", parent="l1", child="l2")])
    check_urdf_text(text, Path("ok.urdf"))


def test_paths_and_names_are_told_apart(tmp_path, monkeypatch) -> None:
    model, visual, name, source = load_model(TWO_LINK)
    ref = pin.buildModelFromUrdf(str(TWO_LINK))
    assert (name, source) == ("two_link_planar", str(TWO_LINK.resolve()))
    assert model.nv == ref.nv and list(model.names) == list(ref.names) and visual.ngeoms == 3
    assert load_model("ur5")[2:] == ("ur5", "ur5")
    # a file without the .urdf suffix, given by a bare name, is still a file when it exists
    monkeypatch.chdir(tmp_path)
    Path("arm").write_text(TWO_LINK.read_text())
    assert load_model("arm")[2] == "arm"
    with pytest.raises(MotionoptError, match=r"unknown robot 'ur55'.*did you mean 'ur5'"):
        load_model("ur55")
    with pytest.raises(MotionoptError, match="robot is empty"):
        load_model("  ")
    assert "ur5" in example_robot_names() and example_robot_names() == sorted(example_robot_names())


def test_fixed_base_drops_the_floating_root_joint() -> None:
    floating = load_model("solo12")[0]
    fixed = load_model("solo12", fixed_base=True)[0]
    assert floating.joints[1].shortname() == "JointModelFreeFlyer"
    assert fixed.joints[1].shortname() != "JointModelFreeFlyer" and fixed.nv == floating.nv - 6 == 12


def test_native_stderr_is_captured_not_leaked(capfd) -> None:
    with _native_stderr() as said:
        os.write(2, b"Error: first complaint\nsome noise\nWarning: second\n")
    assert said == ["first complaint", "second"]
    assert capfd.readouterr().err == ""
    os.write(2, b"after\n")  # fd 2 is restored
    assert capfd.readouterr().err == "after\n"


def test_urdfdom_complaint_becomes_our_message(tmp_path, capfd) -> None:
    # well-formed for our checks, but urdfdom refuses a joint limit without effort
    text = GOOD.replace('effort="1" ', "", 1)
    (tmp_path / "bad.urdf").write_text(text)
    with pytest.raises(MotionoptError, match=r"Pinocchio cannot parse URDF .*bad\.urdf"):
        load_model(tmp_path / "bad.urdf")
    assert capfd.readouterr().err == ""


MESHES = """<robot name="meshy"><link name="base"/>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><geometry><mesh filename="missing_forearm.stl"/></geometry></visual>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
    <visual><geometry><sphere radius="0.1"/></geometry></visual>
  </link>
  <joint name="a" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_missing_mesh_drops_only_that_visual(tmp_path) -> None:
    (tmp_path / "meshy.urdf").write_text(MESHES)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model, visual, _, _ = load_model(tmp_path / "meshy.urdf")
    assert any("missing_forearm.stl" in str(w.message) for w in caught)
    assert model.nv == 1
    assert visual is not None and visual.ngeoms == 2  # the box and the sphere stay


# --------------------------------------------------------------------------- bad input through load_robot and the CLI
# One ``motionopt: error:`` line naming the file, link or joint and saying what to do, exit 2, nothing
# overwritten, and the same MotionoptError from ``load_robot`` (error_cases.py says how each case is
# checked); a missing mesh is a warning, not an error.
CASES = ec.Cases()
case = CASES.case


# URDFs --------------------------------------------------------------------------------
@case
def case_urdf_missing(d, env):
    return ec.optimize_robot(d, str(d / "arm.urdf"), "URDF file not found", str(d / "arm.urdf"))


@case
def case_urdf_is_directory(d, env):
    (d / "arm.urdf").mkdir()
    return ec.optimize_robot(d, str(d / "arm.urdf"), "URDF path is a directory")


@case
def case_urdf_unreadable(d, env):
    p = ec.unreadable_file(d, env, "arm.urdf", ec.URDF.read_text())
    why = "Permission denied" if env["permission_bits_block_reads"] else "Input/output error"
    return ec.optimize_robot(d, str(p), f"cannot read URDF file {p}: {why}")


@case
def case_urdf_not_utf8(d, env):
    (d / "arm.urdf").write_bytes(b"<robot name='\xff'/>")
    return ec.optimize_robot(d, str(d / "arm.urdf"), "is not UTF-8 text")


@case
def case_urdf_fifo(d, env):
    return ec.optimize_robot(d, str(ec.fifo(d, "arm.urdf")), "URDF path is not a regular file")


@case
def case_urdf_not_xml(d, env):
    (d / "arm.urdf").write_text("robot: two_link\njoints: [shoulder, elbow]\n")
    return ec.optimize_robot(d, str(d / "arm.urdf"), "is not valid XML")


@case
def case_urdf_no_movable_joint(d, env):
    text = ec.urdf("rigid", [ec.LINK.format(name="link1", mass=1.0)], [ec.joint("weld", "fixed", "base", "link1")])
    (d / "rigid.urdf").write_text(text)
    return ec.optimize_robot(d, str(d / "rigid.urdf"), "has no movable joint")


@case
def case_urdf_missing_link(d, env):
    text = ec.urdf(
        "broken",
        [ec.LINK.format(name="link1", mass=1.0), ec.LINK.format(name="link2", mass=1.0)],
        [ec.joint("shoulder", "revolute", "base", "link1"), ec.joint("elbow", "revolute", "link1", "link_2")],
    )
    (d / "broken.urdf").write_text(text)
    return ec.optimize_robot(
        d,
        str(d / "broken.urdf"),
        "joint 'elbow' references child link 'link_2', which is not defined",
        "did you mean 'link2'",
    )


@case
def case_urdf_moving_link_without_inertia(d, env):
    text = ec.urdf(
        "ghost",
        [ec.LINK.format(name="link1", mass=1.0), ec.BARE_LINK.format(name="link2")],
        [ec.joint("shoulder", "revolute", "base", "link1"), ec.joint("elbow", "revolute", "link1", "link2")],
    )
    (d / "ghost.urdf").write_text(text)
    return ec.optimize_robot(d, str(d / "ghost.urdf"), "joint 'elbow' moves link 'link2', which has no <inertial>")


@case
def case_urdf_mass_not_a_number(d, env):
    (d / "heavy.urdf").write_text(ec.one_link("heavy").replace('mass value="1.0"', 'mass value="heavy"'))
    return ec.optimize_robot(d, str(d / "heavy.urdf"), "link 'link1' has <mass value='heavy'>", "finite")


@case
def case_urdf_joints_form_a_loop(d, env):
    text = ec.urdf(
        "loop",
        [ec.LINK.format(name="link1", mass=1.0), ec.LINK.format(name="link2", mass=1.0)],
        [
            ec.joint("a", "revolute", "base", "link1"),
            ec.joint("b", "revolute", "link1", "link2"),
            ec.joint("c", "revolute", "link2", "link1"),
        ],
    )
    (d / "loop.urdf").write_text(text)
    return ec.optimize_robot(d, str(d / "loop.urdf"), "link 'link1' is the child of joints 'a' and 'c'")


@case
def case_urdf_revolute_without_limits(d, env):
    # urdfdom's own complaint (printed by C++ on stderr) becomes the one line
    (d / "nolimit.urdf").write_text(ec.one_link("nolimit", limit=""))
    return ec.optimize_robot(
        d, str(d / "nolimit.urdf"), "Joint [j1] is of type REVOLUTE but it does not specify limits"
    )


@case
def case_urdf_unknown_joint_type(d, env):
    (d / "hinge.urdf").write_text(ec.one_link("hinge", type_="hinge"))
    return ec.optimize_robot(d, str(d / "hinge.urdf"), "joint 'j1' has type 'hinge'", "revolute")


@case
def case_urdf_floating_joint(d, env):
    (d / "float.urdf").write_text(ec.one_link("float", type_="floating", jname="drift", limit=""))
    return ec.optimize_robot(
        d,
        str(d / "float.urdf"),
        "joint 'drift' is a floating joint",
        "make it fixed in the URDF, or lock it",
        "--lock drift=0",
    )


@case
def case_urdf_planar_joint(d, env):
    (d / "planar.urdf").write_text(ec.one_link("planar", type_="planar", jname="slide_plane", limit=""))
    return ec.optimize_robot(
        d, str(d / "planar.urdf"), "joint 'slide_plane' is a planar joint", "two prismatic and one revolute", "lock it"
    )


# robots by name ----------------------------------------------------------------------
@case
def case_robot_unknown_name_suggests(d, env):
    return ec.optimize_robot(d, "ur55", "unknown robot 'ur55'", "did you mean 'ur5'")


@case
def case_robot_floating_base(d, env):
    return ec.Case(
        ["optimize", "--robot", "solo12", "--q0", "neutral", "--qf", "neutral", "-o", str(d / "OUT.json")],
        lambda: load_robot("solo12"),
        ("robot 'solo12': joint 'root_joint' is a floating base", "--fixed-base", "fixed_base=True"),
    )


@case
def case_robot_lock_unknown_joint_suggests(d, env):
    return ec.Case(
        ["optimize", str(ec.LIFT), "--lock", "elbw=0.5", "-o", str(d / "OUT.json")],
        lambda: load_robot(ec.URDF, lock={"elbw": 0.5}),
        ("cannot lock joint 'elbw'", "did you mean 'elbow'"),
    )


# --------------------------------------------------------------------------- running the bad-input cases
env, runs, test_cli_one_error_line_exit_2_nothing_overwritten, test_api_raises_the_same_error = ec.bad_input_tests(
    CASES
)


# --------------------------------------------------------------------------- the good side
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
    proc, _ = ec.run_cli(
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
