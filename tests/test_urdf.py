"""motionopt.urdf: telling paths from names, the URDF checks, native stderr capture, mesh repair.

The command-line side of the same errors (one line, exit 2) is in test_errors.py; here each
check of :func:`check_urdf_text` is called directly, and the loader's results are compared
with Pinocchio's own parser.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import pinocchio as pin
import pytest

from motionopt import MotionoptError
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
