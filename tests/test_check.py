"""motionopt.check: the self-check passes on good dynamics and fails on corrupted ones."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import motionopt.check as check
from motionopt import MotionoptError, load_robot
from motionopt.robot import Robot

TWO_LINK = str(Path(__file__).resolve().parents[1] / "robots" / "two_link_planar.urdf")


@cache
def robot(source: str) -> Robot:
    return load_robot(source)


@pytest.mark.parametrize("source", [TWO_LINK, "ur5"], ids=["two_link", "ur5"])
def test_check_passes(source: str) -> None:
    r = robot(source)
    rows = check.check_robot(r, samples=4, seed=1)
    assert len(rows) == 11
    assert all(isinstance(x, check.CheckRow) for x in rows)
    failed = [x for x in rows if not x.passed]
    assert not failed, check.format_report(r, rows)
    assert all(0.0 <= x.max_rel <= x.tol and x.max_abs >= 0.0 for x in rows)
    report = check.format_report(r, rows)
    lines = report.splitlines()
    assert r.name in lines[0] and f"nv = {r.nv}" in lines[0] and "4 samples" in lines[0]
    assert len(lines) == 2 + len(rows) + 1
    assert lines[-1] == "all checks passed"
    assert sum("PASS" in line for line in lines) == len(rows)


def _scaled(fn, factor):
    def wrapped(*args, **kwargs):
        out = fn(*args, **kwargs)
        return tuple(x * factor for x in out) if isinstance(out, tuple) else out * factor

    return wrapped


@pytest.mark.parametrize(
    ("target", "factor", "failing"),
    [
        # 1e-6 relative on τ ≫ the 1e-10 tolerance: only the rnea row can notice it
        ("rnea", 1 + 1e-6, {"tau vs pinocchio.rnea"}),
        (
            "rnea_derivatives",
            1 + 1e-7,
            {f"{x} vs computeRNEADerivatives" for x in ("dtau_dq", "dtau_dv", "dtau_da = M")},
        ),
        (
            "rnea_second_order_derivatives",
            1 + 1e-4,
            {
                "d2tau_dq2 vs FD of Pinocchio",
                "d2tau_dv2 vs FD of Pinocchio",
                "d2tau_dqdv vs FD of Pinocchio",
                "d2tau_dadq vs FD of pinocchio.crba",
                "sum_i lam_i d2tau_i vs einsum",
            },
        ),
    ],
)
def test_check_fails_on_corruption(monkeypatch, target: str, factor: float, failing: set[str]) -> None:
    monkeypatch.setattr(check, target, _scaled(getattr(check, target), factor))
    r = robot("ur5")
    rows = check.check_robot(r, samples=3)
    assert {x.quantity for x in rows if not x.passed} == failing
    report = check.format_report(r, rows)
    assert report.splitlines()[-1] == f"{len(failing)} checks FAILED"
    assert report.count("FAIL") == len(failing) + 1  # the rows and the summary line


def test_check_fails_on_asymmetry(monkeypatch) -> None:
    """An asymmetric error in ∂²τ/∂q² must fail both the FD and the symmetry rows."""
    real = check.rnea_second_order_derivatives

    def corrupted(*args):
        qq, vv, qv, aq = real(*args)
        qq = qq.copy()
        qq[..., 0, 1] += 1e-3
        return qq, vv, qv, aq

    monkeypatch.setattr(check, "rnea_second_order_derivatives", corrupted)
    rows = {x.quantity: x for x in check.check_robot(robot("ur5"), samples=2)}
    assert not rows["d2tau_dq2 vs FD of Pinocchio"].passed
    assert not rows["d2tau_dq2 symmetry (j <-> l)"].passed
    assert rows["d2tau_dv2 symmetry (j <-> l)"].passed


def test_nan_is_a_failure(monkeypatch) -> None:
    monkeypatch.setattr(check, "rnea", lambda *args: np.full((2, robot(TWO_LINK).nv), np.nan))
    rows = check.check_robot(robot(TWO_LINK), samples=2)
    assert not rows[0].passed


def test_check_is_deterministic() -> None:
    r = robot(TWO_LINK)
    assert check.check_robot(r, samples=2, seed=3) == check.check_robot(r, samples=2, seed=3)


def test_random_states_within_limits() -> None:
    r = robot("ur5")
    q, v, a = check.random_states(r, 200, np.random.default_rng(0))
    assert q.shape == v.shape == a.shape == (200, r.nv)
    assert np.all((q >= r.lower) & (q <= r.upper))
    k = load_robot("kinova")
    qk = check.random_states(k, 200, np.random.default_rng(0))[0]
    assert np.all(np.abs(qk[:, k.continuous]) <= np.pi)
    assert np.all((qk[:, ~k.continuous] >= k.lower[~k.continuous]) & (qk[:, ~k.continuous] <= k.upper[~k.continuous]))


def test_bad_arguments() -> None:
    with pytest.raises(MotionoptError):
        check.check_robot(robot(TWO_LINK), samples=0)
    r = robot(TWO_LINK).with_gravity(pin.Motion(np.zeros(3), np.array([0.0, 0.0, 1.0])))
    with pytest.raises(MotionoptError, match="angular"):
        check.check_robot(r)
