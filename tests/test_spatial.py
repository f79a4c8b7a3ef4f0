"""motionopt.spatial against Pinocchio's SE3, Motion and Force.

All inputs are O(1) (unit axes, rotations, normal vectors), so an absolute
tolerance of 1e-12 leaves ~4 orders of magnitude above rounding (~1e-15) while
any sign, order or transpose mistake gives an O(1) error.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from motionopt import spatial
from motionopt.spatial import act_force, act_inv, cross3, force_cross, joint_transform, motion_cross, skew

TOL = 1e-12
N = 7


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(42)


def random_transforms(rng: np.random.Generator, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    """``R (n, 3, 3)``, ``p (n, 3)``; rotations from exp3 of normal vectors (not pin's own RNG)."""
    R = np.array([pin.exp3(w) for w in rng.normal(0.0, 2.0, (n, 3))])
    return R, rng.normal(0.0, 1.0, (n, 3))


def close(x, y) -> bool:
    return float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) < TOL


def test_cross3_and_skew(rng) -> None:
    a, b = rng.normal(size=(2, N, 3))
    assert close(cross3(a, b), np.cross(a, b))
    assert close(skew(a) @ b[..., None], np.cross(a, b)[..., None])
    assert all(close(skew(a)[k], pin.skew(a[k])) for k in range(N))
    assert skew(rng.normal(size=(2, 3, 3))).shape == (2, 3, 3, 3)


@pytest.mark.parametrize("revolute", [True, False], ids=["revolute", "prismatic"])
def test_joint_transform_is_placement_times_exp6(rng, revolute: bool) -> None:
    R0, p0 = random_transforms(rng, 1)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q = rng.uniform(-2 * np.pi, 2 * np.pi, N)
    R, p = joint_transform(R0[0], p0[0], axis, revolute, q)
    assert R.shape == (N, 3, 3) and p.shape == (N, 3)
    M = pin.SE3(R0[0], p0[0])
    for k in range(N):
        S = pin.Motion(np.zeros(3), axis) if revolute else pin.Motion(axis, np.zeros(3))
        g = M * pin.exp6(S * q[k])
        assert close(R[k], g.rotation) and close(p[k], g.translation)


def test_joint_transform_zero_angle_is_placement(rng) -> None:
    R0, p0 = random_transforms(rng, 1)
    R, p = joint_transform(R0[0], p0[0], np.array([0.0, 0.0, 1.0]), True, np.zeros(3))
    assert close(R, np.broadcast_to(R0[0], (3, 3, 3))) and close(p, np.broadcast_to(p0[0], (3, 3)))


def test_act_inv_and_act_force_match_se3(rng) -> None:
    R, p = random_transforms(rng)
    m, f = rng.normal(size=(2, N, 6))
    got_m, got_f = act_inv(R, p, m), act_force(R, p, f)
    for k in range(N):
        g = pin.SE3(R[k], p[k])
        assert close(got_m[k], g.actInv(pin.Motion(m[k])).vector)
        assert close(got_f[k], g.act(pin.Force(f[k])).vector)
        # the same as the 6x6 matrices Ad_{g⁻¹} and Ad_{g⁻¹}ᵀ
        assert close(got_m[k], g.inverse().action @ m[k])
        assert close(got_f[k], g.inverse().action.T @ f[k])


def test_cross_products_match_pinocchio(rng) -> None:
    v, m, f = rng.normal(size=(3, N, 6))
    got_m, got_f = motion_cross(v, m), force_cross(v, f)
    for k in range(N):
        assert close(got_m[k], pin.Motion(v[k]).cross(pin.Motion(m[k])).vector)
        assert close(got_f[k], pin.Motion(v[k]).cross(pin.Force(f[k])).vector)
    # duality: ⟨v ×* f, m⟩ = −⟨f, v × m⟩
    assert close(np.sum(got_f * m, -1), -np.sum(f * motion_cross(v, m), -1))


def test_group_identities(rng) -> None:
    R1, p1 = random_transforms(rng)
    R2, p2 = random_transforms(rng)
    g12 = [pin.SE3(R1[k], p1[k]) * pin.SE3(R2[k], p2[k]) for k in range(N)]
    R12 = np.array([g.rotation for g in g12])
    p12 = np.array([g.translation for g in g12])
    m, f, x = rng.normal(size=(3, N, 6))
    # Ad_{(g1 g2)⁻¹} = Ad_{g2⁻¹} Ad_{g1⁻¹}; its dual in the other order
    assert close(act_inv(R12, p12, m), act_inv(R2, p2, act_inv(R1, p1, m)))
    assert close(act_force(R12, p12, f), act_force(R1, p1, act_force(R2, p2, f)))
    # power is frame-invariant: ⟨Ad*ᵀ f, m⟩ = ⟨f, Ad⁻¹ m⟩
    assert close(np.sum(act_force(R1, p1, f) * m, -1), np.sum(f * act_inv(R1, p1, m), -1))
    # Ad is a Lie-algebra homomorphism: Ad(x × m) = Ad x × Ad m
    assert close(act_inv(R1, p1, motion_cross(x, m)), motion_cross(act_inv(R1, p1, x), act_inv(R1, p1, m)))
    assert close(act_force(R1, p1, force_cross(act_inv(R1, p1, x), f)), force_cross(x, act_force(R1, p1, f)))
    # identity transform
    eye, zero = np.broadcast_to(np.eye(3), (N, 3, 3)), np.zeros((N, 3))
    assert close(act_inv(eye, zero, m), m) and close(act_force(eye, zero, f), f)


@pytest.mark.parametrize("extra", [(), (4,), (3, 5)], ids=["N", "N,K", "N,K,L"])
def test_batched_shapes(rng, extra: tuple[int, ...]) -> None:
    R, p = random_transforms(rng)
    m = rng.normal(size=(N, *extra, 6))
    out_m, out_f = act_inv(R, p, m), act_force(R, p, m)
    assert out_m.shape == out_f.shape == m.shape
    # every batched entry equals the per-sample operation
    flat_m, flat_f = out_m.reshape(N, -1, 6), out_f.reshape(N, -1, 6)
    for k in range(N):
        for j, x in enumerate(m[k].reshape(-1, 6)):
            g = pin.SE3(R[k], p[k])
            assert close(flat_m[k, j], g.actInv(pin.Motion(x)).vector)
            assert close(flat_f[k, j], g.act(pin.Force(x)).vector)
    # cross products broadcast like numpy
    v = rng.normal(size=(N, *(1 for _ in extra), 6))
    assert motion_cross(v, m).shape == force_cross(v, m).shape == m.shape
    assert close(motion_cross(v, m), motion_cross(np.broadcast_to(v, m.shape), m))
    assert motion_cross(rng.normal(size=6), m).shape == m.shape


def test_matrix_forms_match_the_operators(rng) -> None:
    """The 6×6 matrix forms apply the same operators as the functions above."""
    names = ("motion_cross_matrix", "force_cross_matrix", "wrench_cross_matrix", "act_inv_matrix")
    ops = {n: getattr(spatial, n) for n in names}
    R, p = random_transforms(rng)
    v, m, f = rng.normal(size=(3, N, 6))

    def apply(M, x):
        return np.einsum("kij,kj->ki", M, x)

    assert close(apply(ops["motion_cross_matrix"](v), m), motion_cross(v, m))
    assert close(apply(ops["force_cross_matrix"](v), f), force_cross(v, f))
    assert close(apply(ops["wrench_cross_matrix"](f), v), force_cross(v, f))
    X = ops["act_inv_matrix"](R, p)
    assert close(X, np.array([pin.SE3(R[k], p[k]).inverse().action for k in range(N)]))
    assert close(apply(X, m), act_inv(R, p, m))
    assert close(apply(np.swapaxes(X, -1, -2), f), act_force(R, p, f))
