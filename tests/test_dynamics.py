"""Validation of motionopt.dynamics against Pinocchio.

Error measure used throughout: per sample, ``max|x − ref| / max(1, max|ref|)`` over
the whole array of that sample, then the worst sample ("relative error"). The
floor 1 keeps quantities that are (close to) zero from turning rounding noise
into a large relative error.

Reference values come from Pinocchio directly (``pin.rnea``,
``pin.computeRNEADerivatives``, ``pin.crba``); second derivatives, which Pinocchio
does not provide, from central differences of its analytic first derivatives.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import motionopt.dynamics as dynamics
import motionopt.dynamics.second_order as second_order
from motionopt import MotionoptError, load_robot
from motionopt.dynamics import (
    rnea,
    rnea_derivatives,
    rnea_second_order_contraction,
    rnea_second_order_derivatives,
)
from motionopt.robot import Robot

TWO_LINK = str(Path(__file__).resolve().parents[1] / "robots" / "two_link_planar.urdf")
ROBOTS = {
    "two_link": TWO_LINK,
    "ur5": "ur5",
    "talos_arm": "talos_arm",  # has armature 0.1 on six joints
    "panda": "panda",  # tree (two fingers), prismatic joints (one of them unaligned)
    "kinova": "kinova",  # continuous joints, stored as (cos, sin) by Pinocchio
    "finger_edu": "finger_edu",  # revolute joint about an unaligned axis
    # tree whose prismatic joint (unaligned axis) carries a child, full inertia tensors
    "prismatic_tree": str(Path(__file__).resolve().parent / "data" / "prismatic_tree.urdf"),
}
NAMES = list(ROBOTS)

# Analytic vs analytic: both sides are the same recursion up to summation order, so
# only rounding separates them (~1e-15 relative observed); the bounds leave 5 and 6
# orders of magnitude of slack while still catching any modelling error.
TOL_RNEA = 1e-10
TOL_FIRST = 1e-9
# Central differences of Pinocchio's analytic first derivatives.
# - along q, step h = 1e-6: truncation ~h²|∂⁴τ|/6 ≈ 1e-12 relative, rounding
#   ~eps|∂τ|/h ≈ 1e-10 relative, so 1e-9..1e-8 is expected (observed ≤ 1e-8, also at
#   |v| = 20 rad/s, where |∂τ| and |∂²τ| grow together); 1e-6 is the spec's bound.
# - along v and a, step 1e-2: ∂τ/∂q and ∂τ/∂v are polynomials of degree ≤ 2 in
#   (v, a), for which the central difference is exact, so only rounding
#   ~eps|∂τ|/h ≈ 1e-13..1e-11 relative remains (observed ≤ 1.1e-11); bound 1e-9. (With
#   h = 1e-6 there the rounding would be ~1e-7 at |v| = 20.)
FD_STEP_Q = 1e-6
FD_STEP_VA = 1e-2
TOL_FD = 1e-6
TOL_FD_EXACT = 1e-9
# Symmetry of ∂²τ/∂q² and ∂²τ/∂v²: both triangles are computed by the same
# recursion, so they agree up to rounding (observed ≤ 3e-16 relative).
TOL_SYMMETRY = 1e-10
# The λ-contraction is the einsum of the same terms summed in another order.
TOL_CONTRACTION = 1e-12
# Exact algebraic identities (τ affine in a, quadratic in v, periodic in angles).
TOL_IDENTITY = 1e-10


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    """Worst per-sample ``max|x − ref| / max(1, max|ref|)`` (sample axis first)."""
    x, ref = np.asarray(x, dtype=float), np.asarray(ref, dtype=float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    axes = tuple(range(1, ref.ndim))
    return float(np.max(np.abs(x - ref).max(axis=axes) / np.maximum(1.0, np.abs(ref).max(axis=axes))))


def symmetrized(M: np.ndarray) -> np.ndarray:
    """Pinocchio fills only the upper triangle of M."""
    return np.triu(M) + np.triu(M, 1).T


@cache
def cached_robot(name: str) -> Robot:
    """One load per robot per test session (do not mutate the result: use load_robot for that)."""
    return load_robot(ROBOTS[name])


def make_states(robot: Robot, seed: int, N: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(N, nv)`` states: sample 0 static (v = a = 0), sample 1 at q = 0 with moderate v,
    the others with revolute angles over the whole circle (continuous joints over
    several turns), |v| up to 20 rad/s and a ~ N(0, 10²)."""
    rng = np.random.default_rng(seed)
    n = robot.nv
    bounded = np.isfinite(robot.lower) & np.isfinite(robot.upper)
    lo = np.where(robot.revolute, -np.pi, np.where(bounded, robot.lower, -0.5))
    hi = np.where(robot.revolute, np.pi, np.where(bounded, robot.upper, 0.5))
    lo[robot.continuous], hi[robot.continuous] = -3 * np.pi, 3 * np.pi
    q = rng.uniform(lo, hi, (N, n))
    v = rng.uniform(-20.0, 20.0, (N, n))
    a = rng.normal(0.0, 10.0, (N, n))
    v[0] = a[0] = 0.0
    q[1] = 0.0
    v[1] = rng.normal(0.0, 1.0, n)
    return q, v, a


@dataclass
class Case:
    name: str
    robot: Robot
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


@pytest.fixture(scope="module", params=NAMES)
def case(request) -> Case:
    robot = cached_robot(request.param)
    return Case(request.param, robot, *make_states(robot, seed=NAMES.index(request.param)))


class PinRef:
    """Pinocchio's τ, first derivatives and M at one sample, in motionopt's coordinates.

    With ``base_acc`` the robot is mounted on a free-flyer joint of ``Pinocchio`` held at
    the identity with zero velocity and spatial acceleration ``base_acc`` (and zero
    gravity): this emulates a base acceleration with an angular part, which
    ``pin.computeRNEADerivatives`` refuses to take through ``model.gravity``.
    """

    def __init__(self, robot: Robot, base_acc: np.ndarray | None = None):
        self.robot = robot
        self.base_acc = base_acc
        self.model = robot.model if base_acc is None else floating_copy(robot.model)
        self.data = self.model.createData()
        self.o = 0 if base_acc is None else 6

    def _state(self, q, v, a):
        qp = self.robot.to_pinocchio(q)
        if self.base_acc is None:
            return qp, np.asarray(v, float), np.asarray(a, float)
        return np.r_[np.zeros(6), 1.0, qp], np.r_[np.zeros(6), v], np.r_[self.base_acc, a]

    def rnea(self, q, v, a) -> np.ndarray:
        return pin.rnea(self.model, self.data, *self._state(q, v, a))[self.o :].copy()

    def first(self, q, v, a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pin.computeRNEADerivatives(self.model, self.data, *self._state(q, v, a))
        s = slice(self.o, None)
        return self.data.dtau_dq[s, s].copy(), self.data.dtau_dv[s, s].copy(), symmetrized(self.data.M)[s, s]

    def crba(self, q) -> np.ndarray:
        qp = self._state(q, np.zeros_like(q), np.zeros_like(q))[0]
        return symmetrized(pin.crba(self.model, self.data, qp))[self.o :, self.o :]

    # batched helpers, samples first
    def rnea_batch(self, q, v, a) -> np.ndarray:
        return np.array([self.rnea(*x) for x in zip(q, v, a, strict=True)])

    def first_batch(self, q, v, a) -> list[np.ndarray]:
        return [np.array(x) for x in zip(*(self.first(*s) for s in zip(q, v, a, strict=True)), strict=True)]


def floating_copy(model: pin.Model) -> pin.Model:
    """``model`` mounted on a free-flyer root joint, gravity zero."""
    ff = pin.Model()
    root = ff.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "emulated_base")
    ff.appendBodyToJoint(root, pin.Inertia.Zero(), pin.SE3.Identity())
    for j in range(1, model.njoints):
        jid = ff.addJoint(model.parents[j] + 1, model.joints[j], model.jointPlacements[j], model.names[j])
        ff.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
    ff.armature = np.r_[np.zeros(6), model.armature]
    ff.gravity = pin.Motion.Zero()
    return ff


def fd_second(ref: PinRef, q, v, a, hq: float = FD_STEP_Q, hva: float = FD_STEP_VA) -> dict[str, np.ndarray]:
    """Central differences of Pinocchio's first derivatives at one sample, steps ``hq``
    along q and ``hva`` along v and a.

    Keys follow motionopt's layout ``[i, j, l] = ∂²τ_i/∂x_j∂y_l``: ``qq``, ``vv``,
    ``qv`` (from ∂(∂τ/∂q)/∂v), ``qv_alt`` (from ∂(∂τ/∂v)/∂q, transposed), ``aq``
    (∂M/∂q from crba) and ``aq_alt`` (from ∂(∂τ/∂q)/∂a, transposed).
    """
    n = len(q)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("qq", "vv", "qv", "vq", "aq", "qa")}
    for l in range(n):
        e, h = np.eye(n)[l], hq
        dqp, dvp, _ = ref.first(q + h * e, v, a)
        dqm, dvm, _ = ref.first(q - h * e, v, a)
        cols["qq"].append((dqp - dqm) / (2 * h))
        cols["vq"].append((dvp - dvm) / (2 * h))  # [i, j(v), l(q)]
        cols["aq"].append((ref.crba(q + h * e) - ref.crba(q - h * e)) / (2 * h))
        h = hva  # exact differences from here on (see FD_STEP_VA)
        dqp, dvp, _ = ref.first(q, v + h * e, a)
        dqm, dvm, _ = ref.first(q, v - h * e, a)
        cols["vv"].append((dvp - dvm) / (2 * h))
        cols["qv"].append((dqp - dqm) / (2 * h))
        dqp, _, _ = ref.first(q, v, a + h * e)
        dqm, _, _ = ref.first(q, v, a - h * e)
        cols["qa"].append((dqp - dqm) / (2 * h))  # [i, j(q), l(a)]
    out = {k: np.stack(c, axis=-1) for k, c in cols.items()}
    out["qv_alt"] = np.swapaxes(out.pop("vq"), -1, -2)
    out["aq_alt"] = np.swapaxes(out.pop("qa"), -1, -2)
    return out


def fd_second_batch(ref: PinRef, q, v, a) -> dict[str, np.ndarray]:
    per = [fd_second(ref, *s) for s in zip(q, v, a, strict=True)]
    return {k: np.array([p[k] for p in per]) for k in per[0]}


def assert_matches_pinocchio(robot: Robot, ref: PinRef, q, v, a, second: bool = True) -> dict[str, float]:
    """Compare τ, first and (optionally) second derivatives with ``ref``; returns the errors."""
    err = {"rnea": rel_err(rnea(robot, q, v, a), ref.rnea_batch(q, v, a))}
    got, want = rnea_derivatives(robot, q, v, a), ref.first_batch(q, v, a)
    for key, x, y in zip(("dq", "dv", "M"), got, want, strict=True):
        err[key] = rel_err(x, y)
    if second:
        qq, vv, qv, aq = rnea_second_order_derivatives(robot, q, v, a)
        fd = fd_second_batch(ref, q, v, a)
        for key, x in (("qq", qq), ("vv", vv), ("qv", qv), ("qv_alt", qv), ("aq", aq), ("aq_alt", aq)):
            err[key] = rel_err(x, fd[key])
    tol = {"rnea": TOL_RNEA, "dq": TOL_FIRST, "dv": TOL_FIRST, "M": TOL_FIRST, "qq": TOL_FD, "qv_alt": TOL_FD}
    tol |= {"aq": TOL_FD, "vv": TOL_FD_EXACT, "qv": TOL_FD_EXACT, "aq_alt": TOL_FD_EXACT}
    bad = {k: e for k, e in err.items() if not e < tol[k]}
    assert not bad, f"{robot.name}: errors above tolerance {bad} (all: {err})"
    return err


# --------------------------------------------------------------------------- values


def test_rnea_matches_pinocchio(case: Case) -> None:
    ref = PinRef(case.robot)
    err = rel_err(rnea(case.robot, case.q, case.v, case.a), ref.rnea_batch(case.q, case.v, case.a))
    assert err < TOL_RNEA


def test_first_order_matches_pinocchio(case: Case) -> None:
    ref = PinRef(case.robot)
    dq, dv, M = ref.first_batch(case.q, case.v, case.a)
    got = rnea_derivatives(case.robot, case.q, case.v, case.a)
    assert rel_err(got[0], dq) < TOL_FIRST
    assert rel_err(got[1], dv) < TOL_FIRST
    assert rel_err(got[2], M) < TOL_FIRST


def test_second_order_matches_finite_differences(case: Case) -> None:
    fd = fd_second_batch(PinRef(case.robot), case.q, case.v, case.a)
    qq, vv, qv, _ = rnea_second_order_derivatives(case.robot, case.q, case.v, case.a)
    assert rel_err(qq, fd["qq"]) < TOL_FD
    assert rel_err(vv, fd["vv"]) < TOL_FD_EXACT
    # the mixed block against both orders of differentiation (catches a swapped layout)
    assert rel_err(qv, fd["qv"]) < TOL_FD_EXACT
    assert rel_err(qv, fd["qv_alt"]) < TOL_FD


def test_dadq_matches_finite_differences_of_crba(case: Case) -> None:
    fd = fd_second_batch(PinRef(case.robot), case.q, case.v, case.a)
    aq = rnea_second_order_derivatives(case.robot, case.q, case.v, case.a)[3]
    assert rel_err(aq, fd["aq"]) < TOL_FD
    assert rel_err(aq, fd["aq_alt"]) < TOL_FD_EXACT  # ∂(∂τ/∂q)/∂a, exact difference


def test_second_order_symmetry(case: Case) -> None:
    qq, vv, _, aq = rnea_second_order_derivatives(case.robot, case.q, case.v, case.a)
    assert rel_err(qq, np.swapaxes(qq, -1, -2)) < TOL_SYMMETRY
    assert rel_err(vv, np.swapaxes(vv, -1, -2)) < TOL_SYMMETRY
    # ∂M_ij/∂q_l is symmetric in (i, j) because M is
    assert rel_err(aq, np.swapaxes(aq, 1, 2)) < TOL_SYMMETRY


def test_contraction_matches_einsum(case: Case) -> None:
    lam = np.random.default_rng(7).normal(0.0, 10.0, case.q.shape)
    full = rnea_second_order_derivatives(case.robot, case.q, case.v, case.a)
    c = rnea_second_order_contraction(case.robot, case.q, case.v, case.a, lam)
    for got, h in zip((c.qq, c.vv, c.qv, c.aq), full, strict=True):
        assert rel_err(got, np.einsum("ki,kijl->kjl", lam, h)) < TOL_CONTRACTION


def test_algebraic_identities(case: Case) -> None:
    """τ = M a + τ(q, v, 0); τ is quadratic in v; ∂²τ/∂v² and ∂M/∂q do not depend on v, a."""
    r, q, v, a = case.robot, case.q, case.v, case.a
    z = np.zeros_like(v)
    M = rnea_derivatives(r, q, v, a)[2]
    tau_v, tau_0 = rnea(r, q, v, z), rnea(r, q, z, z)
    assert rel_err(np.einsum("kij,kj->ki", M, a) + tau_v, rnea(r, q, v, a)) < TOL_IDENTITY
    _, vv, _, aq = rnea_second_order_derivatives(r, q, v, a)
    _, vv0, _, aq0 = rnea_second_order_derivatives(r, q, z, z)
    assert rel_err(vv, vv0) < TOL_IDENTITY
    assert rel_err(aq, aq0) < TOL_IDENTITY
    assert rel_err(0.5 * np.einsum("kijl,kj,kl->ki", vv, v, v), tau_v - tau_0) < TOL_IDENTITY


def test_periodic_in_joint_angles(case: Case) -> None:
    r = case.robot
    shift = np.where(r.revolute, 2 * np.pi, 0.0) * np.array([[1], [-1], [2], [3], [-2], [1]])
    q2 = case.q + shift
    assert rel_err(rnea(r, q2, case.v, case.a), rnea(r, case.q, case.v, case.a)) < TOL_IDENTITY
    shifted, plain = rnea_derivatives(r, q2, case.v, case.a), rnea_derivatives(r, case.q, case.v, case.a)
    for x, y in zip(shifted, plain, strict=True):
        assert rel_err(x, y) < TOL_IDENTITY


# ----------------------------------------------------------- gravity and base acceleration


def _random_motion(seed: int, angular: bool) -> pin.Motion:
    rng = np.random.default_rng(seed)
    return pin.Motion(rng.normal(0.0, 10.0, 3), rng.normal(0.0, 5.0, 3) if angular else np.zeros(3))


@pytest.mark.parametrize("name", NAMES)
def test_rnea_with_arbitrary_base_acceleration(name: str) -> None:
    robot = cached_robot(name).with_gravity(_random_motion(100 + NAMES.index(name), angular=True))
    q, v, a = make_states(robot, seed=200)
    assert rel_err(rnea(robot, q, v, a), PinRef(robot).rnea_batch(q, v, a)) < TOL_RNEA
    # and the gravity really enters: zero gravity gives another τ
    tau = rnea(robot, q, v, a)
    assert rel_err(rnea(robot.with_gravity(pin.Motion.Zero()), q, v, a), tau) > 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_derivatives_with_random_linear_gravity(name: str) -> None:
    robot = cached_robot(name).with_gravity(_random_motion(300 + NAMES.index(name), angular=False))
    q, v, a = make_states(robot, seed=400, N=3)
    assert_matches_pinocchio(robot, PinRef(robot), q, v, a)


@pytest.mark.parametrize("name", NAMES)
def test_derivatives_with_angular_base_acceleration(name: str) -> None:
    """Pinocchio's derivatives reject a gravity with angular part; compare instead with
    the robot mounted on a free-flyer that accelerates by −gravity (PinRef docstring)."""
    g = _random_motion(500 + NAMES.index(name), angular=True)
    robot = cached_robot(name).with_gravity(g)
    q, v, a = make_states(robot, seed=600, N=3)
    emulated = PinRef(robot, base_acc=-g.vector)
    # the emulation itself reproduces pin.rnea on the robot's own model
    assert rel_err(emulated.rnea_batch(q, v, a), PinRef(robot).rnea_batch(q, v, a)) < TOL_RNEA
    assert_matches_pinocchio(robot, emulated, q, v, a)


# ------------------------------------------------------------------------ shapes, errors


FUNCTIONS = [rnea, rnea_derivatives, rnea_second_order_derivatives]


def test_single_sample_shapes() -> None:
    r = cached_robot("ur5")
    n = r.nv
    q, v, a = (x[2] for x in make_states(r, seed=1))
    assert rnea(r, q, v, a).shape == (n,)
    assert [x.shape for x in rnea_derivatives(r, q, v, a)] == [(n, n)] * 3
    assert [x.shape for x in rnea_second_order_derivatives(r, q, v, a)] == [(n, n, n)] * 4
    c = rnea_second_order_contraction(r, q, v, a, np.ones(n))
    assert [x.shape for x in (c.qq, c.vv, c.qv, c.aq)] == [(n, n)] * 4
    # the single sample equals row 2 of the batch
    Q, V, A = make_states(r, seed=1)
    assert np.array_equal(rnea(r, q, v, a), rnea(r, Q, V, A)[2])


@pytest.mark.parametrize("N", [1, 4])
def test_batch_shapes(N: int) -> None:
    r = cached_robot("panda")
    n = r.nv
    q, v, a = (x[:N] for x in make_states(r, seed=2))
    assert rnea(r, q, v, a).shape == (N, n)
    assert [x.shape for x in rnea_derivatives(r, q, v, a)] == [(N, n, n)] * 3
    assert [x.shape for x in rnea_second_order_derivatives(r, q, v, a)] == [(N, n, n, n)] * 4
    c = rnea_second_order_contraction(r, q, v, a, np.ones((N, n)))
    assert [x.shape for x in (c.qq, c.vv, c.qv, c.aq)] == [(N, n, n)] * 4


def _bad_inputs(n: int):
    ok = np.zeros((3, n))
    yield "too many joints", (np.zeros((3, n + 1)), ok, ok)
    yield "too few joints", (ok, np.zeros(n - 1), ok)
    yield "3-d array", (np.zeros((3, 1, n)), ok, ok)
    yield "scalar", (0.0, ok, ok)
    yield "sample counts differ", (ok, np.zeros((2, n)), ok)
    nan = ok.copy()
    nan[1, 2] = np.nan
    yield "NaN in q", (nan, ok, ok)
    yield "NaN in v", (ok, nan, ok)
    inf = ok.copy()
    inf[0, 0] = np.inf
    yield "inf in a", (ok, ok, inf)


@pytest.mark.parametrize("fn", FUNCTIONS, ids=lambda f: f.__name__)
def test_bad_inputs_raise(fn) -> None:
    r = cached_robot("ur5")
    for what, args in _bad_inputs(r.nv):
        with pytest.raises(MotionoptError):
            fn(r, *args)
            pytest.fail(f"{fn.__name__} accepted {what}")


def test_contraction_bad_weights_raise() -> None:
    r = cached_robot("ur5")
    ok = np.zeros((3, r.nv))
    lam_nan = np.ones((3, r.nv))
    lam_nan[0, 0] = np.nan
    for lam in (np.ones((3, r.nv + 1)), np.ones((2, r.nv)), lam_nan):
        with pytest.raises(MotionoptError):
            rnea_second_order_contraction(r, ok, ok, ok, lam)


# -------------------------------------------------------------- continuous joints


def test_continuous_joint_conversion_round_trip() -> None:
    r = cached_robot("kinova")
    assert r.continuous.any() and not r.continuous.all()
    q = make_states(r, seed=3)[0]
    qp = r.to_pinocchio(q)
    assert qp.shape == (len(q), r.model.nq)
    back = r.from_pinocchio(qp)
    wrapped = np.where(r.continuous, np.angle(np.exp(1j * q)), q)  # angles mod 2π into (−π, π]
    np.testing.assert_allclose(back, wrapped, rtol=0, atol=1e-12)
    # Pinocchio's own configurations (cos, sin on the unit circle) survive the round trip too
    np.random.seed(0)  # pin.randomConfiguration is not driven by numpy; keep the test deterministic
    for _ in range(5):
        qp1 = pin.randomConfiguration(r.model, -np.pi * np.ones(r.model.nq), np.pi * np.ones(r.model.nq))
        np.testing.assert_allclose(r.to_pinocchio(r.from_pinocchio(qp1)), qp1, rtol=0, atol=1e-12)
    # single sample and the neutral configuration
    assert r.to_pinocchio(q[0]).shape == (r.model.nq,)
    np.testing.assert_allclose(r.to_pinocchio(r.neutral()), pin.neutral(r.model), atol=1e-15)


def test_no_continuous_joint_is_identity() -> None:
    r = cached_robot("ur5")
    q = make_states(r, seed=4)[0]
    assert np.array_equal(r.to_pinocchio(q), q)
    assert np.array_equal(r.from_pinocchio(q), q)


# ----------------------------------------------------------------- locking, bases


def test_locked_joint() -> None:
    locked = load_robot("ur5", lock={"wrist_3_joint": 0.3})
    full = cached_robot("ur5")
    assert locked.nv == 5 == locked.model.nv
    assert "wrist_3_joint" not in locked.joint_names
    assert locked.joint_names == [n for n in full.joint_names if n != "wrist_3_joint"]
    q, v, a = make_states(locked, seed=5, N=3)
    assert_matches_pinocchio(locked, PinRef(locked), q, v, a)
    # the reduced model is the full one with wrist_3 held at 0.3 rad (not at 0)
    keep = [full.joint_names.index(n) for n in locked.joint_names]
    w3 = full.joint_names.index("wrist_3_joint")
    Q, V, A = np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))
    Q[:, keep], V[:, keep], A[:, keep] = q, v, a
    Q[:, w3] = 0.3
    assert rel_err(rnea(locked, q, v, a), rnea(full, Q, V, A)[:, keep]) < TOL_RNEA
    Q[:, w3] = 0.0
    assert rel_err(rnea(locked, q, v, a), rnea(full, Q, V, A)[:, keep]) > 1e-6


def test_floating_base_is_refused_with_the_joint_name() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # missing meshes of solo12
        with pytest.raises(MotionoptError, match="root_joint") as info:
            load_robot("solo12")
        assert "fixed_base" in str(info.value)
        robot = load_robot("solo12", fixed_base=True)
    assert robot.nv == 12 == robot.model.nv
    q, v, a = make_states(robot, seed=6, N=2)
    assert_matches_pinocchio(robot, PinRef(robot), q, v, a, second=False)


# ----------------------------------------------------------- chunked second-order passes
@pytest.mark.parametrize("name", ["prismatic_tree", "ur5"])
def test_chunked_pair_recursions_equal_the_unchunked_ones(name: str, monkeypatch) -> None:
    """300 samples run in chunks of 128, 128, 44 give the numbers of one pass over all 300."""
    robot = cached_robot(name)
    rng = np.random.default_rng(7)
    q, v, a = make_states(robot, seed=70, N=300)
    lam = rng.normal(0.0, 5.0, q.shape)
    assert second_order.CHUNK == 128
    passes = []

    def counted(fn):
        def run(*args):
            passes.append(args[3].shape[0])  # samples of this pass
            return fn(*args)

        return run

    for fn in ("second_order_pass", "contraction_pass"):
        monkeypatch.setattr(dynamics, fn, counted(getattr(dynamics, fn)))
    numpy = {"backend": "numpy"}  # the chunked passes are the numpy backend's
    chunked = rnea_second_order_derivatives(robot, q, v, a, **numpy)
    contracted = rnea_second_order_contraction(robot, q, v, a, lam, **numpy)
    assert passes == [128, 128, 44] * 2
    monkeypatch.setattr(second_order, "CHUNK", 10_000)
    whole = rnea_second_order_derivatives(robot, q, v, a, **numpy)
    whole_contracted = rnea_second_order_contraction(robot, q, v, a, lam, **numpy)
    assert passes[6:] == [300, 300]
    for x, y in zip(chunked, whole, strict=True):
        assert rel_err(x, y) < 1e-13
    for f in ("qq", "vv", "qv", "aq"):
        assert rel_err(getattr(contracted, f), getattr(whole_contracted, f)) < 1e-13
    # and the last chunk is right, not only equal: against Pinocchio's finite differences
    ref = PinRef(robot)
    for k in (129, 299):
        fd = fd_second(ref, q[k], v[k], a[k])
        assert rel_err(chunked[0][k : k + 1], fd["qq"][None]) < TOL_FD
