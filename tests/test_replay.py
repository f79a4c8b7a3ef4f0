"""motionopt.replay (motionopt/replay.py): what it refuses."""

from __future__ import annotations

import pytest
from error_cases import URDF

from motionopt import MotionoptError, load_robot, solve


def test_replay_of_an_absurdly_long_motion_is_refused():
    """A result with tf = 1e9 s would need 3e10 frames: refused with the package's error, not a memory blow-up."""
    from motionopt import MotionProblem, replay

    p = MotionProblem(load_robot(URDF), [1.5707963267948966, 0.0], [0.0, 0.0], tf=1e9)
    r = solve(p, "newton", max_iter=0)
    with pytest.raises(MotionoptError, match="too long to replay"):
        replay(r, html="never-written.html")
