"""Limits from the model (the rules for absent, zero-width, zero and infinite limits),
overrides by joint name, scale, kinds turned off, the [limits] table round trip."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from motionopt import MotionoptError, load_robot
from motionopt.limits import Limits

INF = np.inf


def fake_robot(lower, upper, velocity, effort):
    n = len(lower)
    return SimpleNamespace(
        joint_names=[f"j{i}" for i in range(n)],
        lower=np.array(lower, float),
        upper=np.array(upper, float),
        velocity_limit=np.array(velocity, float),
        effort_limit=np.array(effort, float),
    )


def test_model_rules_absent_zero_width_zero_infinite_huge():
    big = np.finfo(float).max  # what Pinocchio stores for an absent URDF limit
    r = fake_robot(
        lower=[-1.0, 0.0, -INF, -big, -2.0],
        upper=[2.0, 0.0, INF, big, 3.0],
        velocity=[1.5, 0.0, INF, big, -1.0],
        effort=[10.0, 0.0, np.nan, 5.0, 7.0],
    )
    lim = Limits.from_model(r)
    assert lim.lower.tolist() == [-1.0, -INF, -INF, -INF, -2.0]
    assert lim.upper.tolist() == [2.0, INF, INF, INF, 3.0]
    assert lim.velocity.tolist() == [1.5, INF, INF, INF, INF]
    assert lim.acceleration.tolist() == [INF] * 5  # URDFs carry none
    assert lim.torque.tolist()[:2] == [10.0, INF] and np.isinf(lim.torque[2]) and lim.torque[3] == 5.0
    assert lim.unlimited_joints("position") == ["j1", "j2", "j3"]
    assert lim.unlimited_joints("velocity") == ["j1", "j2", "j3", "j4"]


def test_double_pendulum_has_no_limits():
    lim = Limits.from_model(load_robot("double_pendulum"))
    assert not lim.any
    assert lim.unlimited_joints("torque") == list(lim.joint_names)


def test_scale_shrinks_model_limits_not_overrides():
    r = fake_robot([-1.0, 0.0], [3.0, 2.0], [2.0, 4.0], [10.0, 20.0])
    lim = Limits.from_model(r, scale=0.5, velocity={"j1": 3.0})
    assert lim.lower.tolist() == [0.0, 0.5] and lim.upper.tolist() == [2.0, 1.5]  # about the midpoint
    assert lim.velocity.tolist() == [1.0, 3.0]  # the override is used as given
    assert lim.torque.tolist() == [5.0, 10.0]


def test_overrides_and_kinds_off():
    r = fake_robot([-1.0, -1.0], [1.0, 1.0], [2.0, 2.0], [10.0, 20.0])
    lim = Limits.from_model(
        r, position={"j0": [-0.5, 0.25], "j1": False}, acceleration={"j1": 7.0}, torque=False, velocity={"j0": False}
    )
    assert lim.lower.tolist() == [-0.5, -INF] and lim.upper.tolist() == [0.25, INF]
    assert lim.acceleration.tolist() == [INF, 7.0]
    assert lim.torque.tolist() == [INF, INF]
    assert lim.velocity.tolist() == [INF, 2.0]


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"velocity": {"shoulder_pan": 1.0}}, "unknown joint 'shoulder_pan'; did you mean 'shoulder_pan_joint'"),
        ({"velocty": {}}, "unknown field 'velocty'; did you mean 'velocity'"),
        ({"velocity": {"elbow_joint": -1.0}}, "velocity.elbow_joint must be positive"),
        ({"velocity": {"elbow_joint": "fast"}}, "velocity.elbow_joint must be a number"),
        ({"torque": {"elbow_joint": float("inf")}}, "must be finite"),
        ({"position": {"elbow_joint": [1.0, 0.0]}}, "is empty"),
        ({"position": {"elbow_joint": 1.0}}, "must be [lower, upper]"),
        ({"scale": 0}, "scale must be positive"),
        ({"scale": True}, "scale must be a number"),
        ({"torque": "yes"}, "torque must be true, false or a table"),
    ],
)
def test_bad_tables_name_the_field(table, fragment):
    robot = load_robot("ur5")
    with pytest.raises(MotionoptError) as e:
        Limits.from_dict(table, robot, where="p.toml: [limits]")
    msg = str(e.value)
    assert fragment in msg and msg.startswith("p.toml: [limits]") and "\n" not in msg


def test_to_dict_round_trips_exactly_whatever_the_model():
    robot = load_robot("ur5")
    lim = Limits.from_dict(
        {"scale": 0.9, "acceleration": {"elbow_joint": 5.0}, "torque": {"wrist_3_joint": False}}, robot
    )
    table = lim.to_dict()
    assert Limits.from_dict(table, robot) == lim
    other = load_robot("ur10")  # same joint names, other model limits: the table still rebuilds lim
    assert Limits.from_dict(table, other) == lim
    assert table["torque"]["wrist_3_joint"] is False and table["acceleration"]["elbow_joint"] == 5.0


def test_pickling_keeps_the_values_and_the_arrays_read_only():
    """A limited result comes back from a worker process pickled: its limits must stay immutable."""
    import pickle

    lim = Limits.from_dict({"scale": 0.9, "torque": {"wrist_3_joint": False}}, load_robot("ur5"))
    back = pickle.loads(pickle.dumps(lim))
    assert back == lim
    for name in ("lower", "upper", "velocity", "acceleration", "torque"):
        assert not getattr(back, name).flags.writeable, name


def test_switches():
    robot = load_robot("ur5")
    assert Limits.from_dict(True, robot) == Limits.from_model(robot)
    assert not Limits.from_dict(False, robot).any
    assert Limits.from_model(robot).velocity.tolist() == robot.velocity_limit.tolist()


def test_arrays_are_read_only():
    lim = Limits.from_model(load_robot("ur5"))
    with pytest.raises(ValueError):
        lim.velocity[0] = 1.0
