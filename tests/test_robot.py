"""motionopt.robot: the RecursionModel against Pinocchio's model, and pickling of a Robot.

The recursion model's arrays are checked through what Pinocchio computes with its own model,
not by reading the same fields back: the placements and axes by recomposing Pinocchio's
forward kinematics (``oMi``) and world-frame joint Jacobian columns from them, the spatial
inertias by the paper's formula J_k = [[m 1, −m [r]], [m [r], I − m [r]²]] (section 2, in
(linear, angular) order) from mass, lever and rotational inertia and against
``model.inertias``, the armature by ``crba`` with and without it.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import pickle
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import motionopt.robot as robot_module
from motionopt import MotionoptError, load_robot, rnea
from motionopt.robot import PRISMATIC, REVOLUTE, RecursionModel, Robot
from motionopt.spatial import skew

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = str(ROOT / "robots" / "two_link_planar.urdf")
TREE = str(ROOT / "tests" / "data" / "prismatic_tree.urdf")  # tree, prismatic joint with a child
ROBOTS = {
    "two_link": TWO_LINK,
    "ur5": "ur5",
    "talos_arm": "talos_arm",  # armature 0.1
    "panda": "panda",  # tree (two fingers), prismatic joints
    "kinova": "kinova",  # continuous joints
    "finger_edu": "finger_edu",  # unaligned revolute axis
    "prismatic_tree": TREE,
}
# Recomposing a chain of products of 3×3 rotations: rounding only (observed ~1e-15).
TOL_KINEMATICS = 1e-12


@cache
def cached_robot(name: str) -> Robot:
    return load_robot(ROBOTS[name])


def random_q(robot: Robot, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    bounded = np.isfinite(robot.lower) & np.isfinite(robot.upper)
    return rng.uniform(np.where(bounded, robot.lower, -np.pi), np.where(bounded, robot.upper, np.pi))


def test_the_tree_robot_has_what_it_is_for() -> None:
    m = cached_robot("prismatic_tree").recursion_model
    assert list(m.parents) == [-1, 0, 0, 2]  # turn; side and slide on link1; wrist on slide
    assert list(m.joint_type) == [REVOLUTE, REVOLUTE, PRISMATIC, REVOLUTE]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_placements_axes_and_parents_recompose_pinocchio_kinematics(name: str) -> None:
    """oMi[k] = oMi[parent] · M_k · exp(S_k q_k) and J[:, k] = Ad_{oMi[k]} S_k, from our arrays only."""
    robot = cached_robot(name)
    m = robot.recursion_model
    data = robot.model.createData()
    for seed in range(3):
        q = random_q(robot, seed)
        qp = robot.to_pinocchio(q)
        pin.forwardKinematics(robot.model, data, qp)
        J = pin.computeJointJacobians(robot.model, data, qp)  # world frame, (linear, angular)
        Rw, pw = [], []
        for k in range(m.nv):
            # exp(S_k q_k) by Pinocchio's own exponential (not our joint_transform)
            M = pin.SE3(m.placement_rotation[k], m.placement_translation[k])
            if m.joint_type[k] == REVOLUTE:
                M = M * pin.SE3(pin.exp3(m.axis[k] * q[k]), np.zeros(3))
            else:
                M = M * pin.SE3(np.eye(3), m.axis[k] * q[k])
            R, p = M.rotation, M.translation
            if m.parents[k] >= 0:
                R, p = Rw[m.parents[k]] @ R, Rw[m.parents[k]] @ p + pw[m.parents[k]]
            Rw.append(R)
            pw.append(p)
            oMi = data.oMi[k + 1]
            np.testing.assert_allclose(R, oMi.rotation, atol=TOL_KINEMATICS)
            np.testing.assert_allclose(p, oMi.translation, atol=TOL_KINEMATICS)
            # the joint screw, moved to the world frame: Ad_g S = (R v + p × R ω, R ω)
            w = R @ m.axis[k] if m.joint_type[k] == REVOLUTE else np.zeros(3)
            lin = np.cross(p, w) if m.joint_type[k] == REVOLUTE else R @ m.axis[k]
            np.testing.assert_allclose(np.r_[lin, w], J[:, k], atol=TOL_KINEMATICS)
    assert np.allclose(np.linalg.norm(m.axis, axis=1), 1.0)
    assert list(m.parents) == [robot.model.parents[j] - 1 for j in range(1, robot.model.njoints)]


@pytest.mark.parametrize("name", list(ROBOTS))
def test_inertias_match_pinocchio_and_the_papers_formula(name: str) -> None:
    robot = cached_robot(name)
    m = robot.recursion_model
    for k in range(m.nv):
        ref = robot.model.inertias[k + 1]
        assert m.mass[k] == pytest.approx(ref.mass, rel=1e-15)
        np.testing.assert_allclose(m.lever[k], ref.lever, atol=1e-15)
        np.testing.assert_allclose(m.rotational_inertia[k], ref.inertia, atol=1e-15)
        np.testing.assert_allclose(m.spatial_inertia[k], ref.matrix(), atol=1e-15)
        # the paper's J_k in (linear, angular) order, from mass, lever and inertia about the com
        r, mass = skew(m.lever[k]), m.mass[k]
        J = np.block([[mass * np.eye(3), -mass * r], [mass * r, m.rotational_inertia[k] - mass * r @ r]])
        np.testing.assert_allclose(m.spatial_inertia[k], J, atol=1e-12 * max(1.0, np.abs(J).max()))
    assert np.all(m.mass > 0) or name == "panda"  # panda's hand links carry the finger masses


@pytest.mark.parametrize("name", ["talos_arm", "ur5"])
def test_armature_is_what_crba_adds_to_the_diagonal(name: str) -> None:
    robot = cached_robot(name)
    qp = robot.to_pinocchio(random_q(robot, 1))
    model = robot.model.copy()
    M = pin.crba(model, model.createData(), qp).copy()
    model.armature = np.zeros(model.nv)
    M0 = pin.crba(model, model.createData(), qp)
    np.testing.assert_allclose(np.diag(M - M0), robot.recursion_model.armature, atol=1e-12)
    if name == "talos_arm":
        assert np.count_nonzero(robot.recursion_model.armature) == 6


def test_arrays_are_plain_contiguous_and_read_only() -> None:
    m = cached_robot("panda").recursion_model
    shapes = {
        "parents": (m.nv,),
        "joint_type": (m.nv,),
        "axis": (m.nv, 3),
        "placement_rotation": (m.nv, 3, 3),
        "placement_translation": (m.nv, 3),
        "spatial_inertia": (m.nv, 6, 6),
        "mass": (m.nv,),
        "lever": (m.nv, 3),
        "rotational_inertia": (m.nv, 3, 3),
        "armature": (m.nv,),
        "gravity": (6,),
    }
    for name, shape in shapes.items():
        x = getattr(m, name)
        assert x.shape == shape and x.flags.c_contiguous and not x.flags.writeable, name
        assert x.dtype == (np.int64 if name in ("parents", "joint_type") else np.float64), name
    np.testing.assert_array_equal(m.gravity, cached_robot("panda").model.gravity.vector)
    with pytest.raises(AttributeError):
        m.nv = 3
    with pytest.raises(ValueError):
        m.mass[0] = 1.0


def test_recursion_model_rejects_bad_arrays() -> None:
    good = cached_robot("two_link").recursion_model
    fields = {f: getattr(good, f) for f in good.__dataclass_fields__}
    with pytest.raises(ValueError, match="parents"):
        RecursionModel(**{**fields, "parents": [0, 0]})  # a joint its own parent
    with pytest.raises(ValueError, match="axis"):
        RecursionModel(**{**fields, "axis": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="joint_type"):
        RecursionModel(**{**fields, "joint_type": [0, 2]})


def test_no_hidden_attributes_after_dynamics() -> None:
    robot = load_robot(TWO_LINK)
    before = set(vars(robot))
    rnea(robot, np.zeros(2), np.ones(2), np.ones(2))
    assert set(vars(robot)) == before == set(Robot.__dataclass_fields__)


def test_with_gravity_reaches_the_recursions_and_mutating_the_model_is_refused() -> None:
    robot = cached_robot("two_link")
    q, v, a = np.array([0.3, -0.4]), np.zeros(2), np.zeros(2)
    zero_g = robot.with_gravity(np.zeros(6))
    np.testing.assert_allclose(rnea(zero_g, q, v, a), 0.0, atol=1e-14)  # static, no gravity: no torque
    data = robot.model.createData()
    np.testing.assert_allclose(rnea(robot, q, v, a), pin.rnea(robot.model, data, q, v, a), atol=1e-12)
    assert robot.model.gravity.linear[2] == pytest.approx(-9.81)  # the original is untouched
    mutated = load_robot(TWO_LINK)
    mutated.model.gravity = pin.Motion.Zero()
    with pytest.raises(MotionoptError, match="with_gravity"):
        rnea(mutated, q, v, a)


def test_a_problem_sees_a_mutated_model_gravity_too() -> None:
    """The problem's evaluations skip the state checks of the public functions (the states are
    its own), not the check of the model's gravity."""
    from motionopt import MotionProblem

    mutated = load_robot(TWO_LINK)
    problem = MotionProblem(mutated, [0.0, 0.0], [0.5, -0.5], tf=1.0, limits=False)
    x = problem.initial_guess()
    problem.cost(x)  # fine before
    mutated.model.gravity = pin.Motion.Zero()
    for evaluate in (problem.cost, problem.gradient, problem.hessian):
        with pytest.raises(MotionoptError, match="with_gravity"):
            evaluate(x)


# ----------------------------------------------------------------------------- pickling
def test_pickle_is_small_and_returns_the_same_robot_in_this_process() -> None:
    robot = cached_robot("ur5")
    blob = pickle.dumps(robot)
    assert len(blob) < 20_000  # the meshes (≈ 176 MB for ur5 through pin's own pickling) stay home
    assert pickle.loads(blob) is robot


def test_unpickle_reloads_once_per_process(monkeypatch) -> None:
    robot = load_robot(TREE, lock={"side": 0.2})
    blob = pickle.dumps(robot)
    monkeypatch.setattr(robot_module, "_LOADED", {})  # as in a fresh worker process
    first = pickle.loads(blob)
    assert first is not robot and pickle.loads(blob) is first
    assert first.joint_names == robot.joint_names == ["turn", "slide", "wrist"]
    assert first.locked == {"side": 0.2}
    assert first.recursion_model.same_as(robot.recursion_model)
    q = random_q(robot, 3)
    np.testing.assert_array_equal(rnea(first, q, q, q), rnea(robot, q, q, q))


def test_load_robot_memoized_loads_once(monkeypatch) -> None:
    monkeypatch.setattr(robot_module, "_LOADED", {})
    calls = []
    real = robot_module.load_robot
    monkeypatch.setattr(robot_module, "load_robot", lambda *a, **k: calls.append(a) or real(*a, **k))
    a = robot_module.load_robot_memoized(TREE, (("side", 0.2),), False)  # lock as pairs, as batch passes it
    b = robot_module.load_robot_memoized(TREE, {"side": 0.2}, False)
    assert a is b and len(calls) == 1 and a.locked == {"side": 0.2}
    g = np.array([0.0, 0.0, -1.62, 0.0, 0.0, 0.0])  # the Moon
    c = robot_module.load_robot_memoized(TREE, {"side": 0.2}, False, g)
    assert c is not a and len(calls) == 2 and np.array_equal(c.recursion_model.gravity, g)


def test_pickle_keeps_gravity(monkeypatch) -> None:
    g = np.array([0.5, -1.0, -3.0, 0.1, 0.0, 0.2])
    robot = cached_robot("two_link").with_gravity(g)
    blob = pickle.dumps(robot)
    monkeypatch.setattr(robot_module, "_LOADED", {})
    back = pickle.loads(blob)
    np.testing.assert_array_equal(back.recursion_model.gravity, g)
    np.testing.assert_array_equal(back.model.gravity.vector, g)


def test_unpickle_refuses_a_robot_file_changed_since(tmp_path, monkeypatch) -> None:
    path = tmp_path / "tree.urdf"
    text = Path(TREE).read_text()
    path.write_text(text)
    blob = pickle.dumps(load_robot(path))
    path.write_text(text.replace('<mass value="0.7"/>', '<mass value="0.9"/>'))
    monkeypatch.setattr(robot_module, "_LOADED", {})
    with pytest.raises(MotionoptError, match="differs from the pickled one"):
        pickle.loads(blob)


def _worker_rnea(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, int, int]:
    import os

    return rnea(robot, q, q, q), id(robot), os.getpid()


def test_robot_crosses_a_process_pool() -> None:
    robot = cached_robot("prismatic_tree")
    qs = [random_q(robot, s) for s in range(3)]
    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter, nothing inherited
    with concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        out = list(pool.map(_worker_rnea, [robot] * 3, qs))
    for (tau, _, _), q in zip(out, qs, strict=True):
        np.testing.assert_array_equal(tau, rnea(robot, q, q, q))
    assert len({pid for *_, pid in out}) == 1
    assert len({rid for _, rid, _ in out}) == 1  # loaded once in the worker, then reused
