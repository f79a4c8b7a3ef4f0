"""Bad URDFs and robot names (motionopt/robot.py, motionopt/urdf.py): one ``motionopt: error:`` line
naming the file, link or joint and saying what to do, exit 2, nothing overwritten, and the same
MotionoptError from ``load_robot`` (error_cases.py says how each case is checked); missing meshes
are a warning, not an error.
"""

from __future__ import annotations

import numpy as np
import pytest
from error_cases import (
    BARE_LINK,
    LIFT,
    LINK,
    URDF,
    Case,
    Cases,
    check_api,
    check_cli,
    fifo,
    joint,
    make_env,
    one_link,
    optimize_robot,
    run_cases,
    run_cli,
    unreadable_file,
    urdf,
)

import motionopt
from motionopt import load_robot

CASES = Cases()
case = CASES.case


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


# --------------------------------------------------------------------------- running them
@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return make_env(tmp_path_factory)


@pytest.fixture(scope="module")
def runs(env, tmp_path_factory):
    yield from run_cases(CASES, env, tmp_path_factory)


@pytest.mark.parametrize("cid", CASES.ids())
def test_cli_one_error_line_exit_2_nothing_overwritten(runs, cid):
    check_cli(runs[cid])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # tf = 1e-200: the spline basis overflows, as it should
@pytest.mark.parametrize("cid", CASES.api_ids())
def test_api_raises_the_same_error(runs, cid):
    check_api(runs[cid])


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
