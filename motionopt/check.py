"""Self-check of the in-house dynamics against Pinocchio, for one robot.

:func:`check_robot` evaluates :mod:`motionopt.dynamics` at random states and
compares it with Pinocchio: τ with ``pinocchio.rnea``; ∂τ/∂q, ∂τ/∂v and M with
``pinocchio.computeRNEADerivatives``; the second derivatives with central finite
differences of those analytic first derivatives (and of ``pinocchio.crba`` for
∂M/∂q); plus the symmetry of ∂²τ/∂q² and ∂²τ/∂v² and the λ-contraction against
the full tensor. :func:`format_report` prints the result as a table.

Errors are relative per sample, ``max|x − ref| / max(1, max|ref|)``, and the
worst sample is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import rnea, rnea_derivatives, rnea_second_order_contraction, rnea_second_order_derivatives
from .exceptions import MotionoptError
from .robot import Robot
from .spec import CHECK_SAMPLES

__all__ = ["CheckRow", "check_robot", "format_report", "pinocchio_second_order_fd", "random_states"]

# Relative tolerances. The first two are analytic vs analytic (rounding only, ~1e-15
# observed). FD: central differences along q with h = 1e-6 have truncation
# ~h²|∂⁴τ| and rounding ~eps|∂τ|/h, i.e. 1e-9..1e-8 relative; along v the first
# derivatives are quadratic, so the central difference is exact and a large step
# (1e-2) leaves only rounding. Symmetry and the contraction compare the same
# numbers summed in another order.
TOL_RNEA = 1e-10
TOL_FIRST = 1e-9
TOL_FD = 1e-6
TOL_SYMMETRY = 1e-10
TOL_CONTRACTION = 1e-12
FD_STEP_Q = 1e-6
FD_STEP_V = 1e-2


@dataclass(frozen=True)
class CheckRow:
    """One compared quantity: worst absolute and relative error over the samples."""

    quantity: str
    max_abs: float
    max_rel: float
    tol: float
    passed: bool
    samples: int = 0


def random_states(robot: Robot, samples: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(samples, nv)`` q uniform within finite joint limits (else ±π), v and a normal with scale 3."""
    n = robot.nv
    bounded = np.isfinite(robot.lower) & np.isfinite(robot.upper)
    lo = np.where(bounded, robot.lower, -np.pi)
    hi = np.where(bounded, robot.upper, np.pi)
    q = rng.uniform(lo, hi, (samples, n))
    v = rng.normal(0.0, 3.0, (samples, n))
    a = rng.normal(0.0, 3.0, (samples, n))
    return q, v, a


def _symmetrized(M: np.ndarray) -> np.ndarray:
    """Pinocchio fills only the upper triangle of M."""
    return np.triu(M) + np.triu(M, 1).T


def _pinocchio_first(robot: Robot, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray):
    """``(dtau_dq, dtau_dv, M)`` of one sample from ``pinocchio.computeRNEADerivatives``."""
    pin.computeRNEADerivatives(robot.model, data, robot.to_pinocchio(q), v, a)
    return data.dtau_dq.copy(), data.dtau_dv.copy(), _symmetrized(data.M)


def pinocchio_second_order_fd(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, hq: float = FD_STEP_Q, hv: float = FD_STEP_V
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Central differences (steps ``hq`` along q, ``hv`` along v) of Pinocchio's analytic
    first derivatives at one sample ``(nv,)``.

    Returns ``(d2tau_dq2, d2tau_dv2, d2tau_dqdv, d2tau_dadq)``, each ``(nv, nv, nv)``, in
    the layout of :func:`motionopt.dynamics.rnea_second_order_derivatives`; ∂M/∂q
    comes from ``pinocchio.crba``.
    """
    model, data = robot.model, robot.model.createData()
    n = robot.nv
    qq, vv, qv, aq = (np.zeros((n, n, n)) for _ in range(4))

    def crba(x: np.ndarray) -> np.ndarray:
        return _symmetrized(pin.crba(model, data, robot.to_pinocchio(x)))

    for l in range(n):
        e = np.zeros(n)
        e[l] = hq
        dq_p, _, _ = _pinocchio_first(robot, data, q + e, v, a)
        dq_m, _, _ = _pinocchio_first(robot, data, q - e, v, a)
        qq[:, :, l] = (dq_p - dq_m) / (2 * hq)
        aq[:, :, l] = (crba(q + e) - crba(q - e)) / (2 * hq)
        e[l] = hv
        dq_p, dv_p, _ = _pinocchio_first(robot, data, q, v + e, a)
        dq_m, dv_m, _ = _pinocchio_first(robot, data, q, v - e, a)
        vv[:, :, l] = (dv_p - dv_m) / (2 * hv)
        qv[:, :, l] = (dq_p - dq_m) / (2 * hv)
    return qq, vv, qv, aq


def _stack(per_sample: list[tuple[np.ndarray, ...]]) -> list[np.ndarray]:
    """Per-sample tuples of arrays → one array per tuple entry, samples first."""
    return [np.array(x) for x in zip(*per_sample, strict=True)]


def _row(name: str, x: np.ndarray, ref: np.ndarray, tol: float) -> CheckRow:
    """Compare batched ``x`` with ``ref`` (sample axis first)."""
    x, ref = np.asarray(x, dtype=float), np.asarray(ref, dtype=float)
    axes = tuple(range(1, ref.ndim))
    diff = np.abs(x - ref).max(axis=axes)
    rel = diff / np.maximum(1.0, np.abs(ref).max(axis=axes))
    max_abs, max_rel = float(diff.max()), float(rel.max())
    return CheckRow(name, max_abs, max_rel, tol, bool(max_rel <= tol), samples=len(ref))


def check_robot(robot: Robot, samples: int = CHECK_SAMPLES, seed: int = 0) -> list[CheckRow]:
    """Compare :mod:`motionopt.dynamics` with Pinocchio at ``samples`` random states.

    Raises:
        MotionoptError: ``samples < 1``, or the gravity has an angular part (which
            ``pinocchio.computeRNEADerivatives`` refuses).
    """
    if samples < 1:
        raise MotionoptError(f"samples must be at least 1, got {samples}")
    if np.any(robot.model.gravity.angular != 0.0):
        raise MotionoptError("check_robot needs a gravity without angular part (Pinocchio's derivatives require it)")
    rng = np.random.default_rng(seed)
    q, v, a = random_states(robot, samples, rng)
    lam = rng.normal(size=q.shape)
    model, data = robot.model, robot.model.createData()

    tau_ref = np.array([pin.rnea(model, data, robot.to_pinocchio(q[k]), v[k], a[k]) for k in range(samples)])
    first_ref = _stack([_pinocchio_first(robot, data, q[k], v[k], a[k]) for k in range(samples)])
    fd_ref = _stack([pinocchio_second_order_fd(robot, q[k], v[k], a[k]) for k in range(samples)])

    tau = rnea(robot, q, v, a)
    first = rnea_derivatives(robot, q, v, a)
    second = rnea_second_order_derivatives(robot, q, v, a)
    c = rnea_second_order_contraction(robot, q, v, a, lam)
    contracted = np.concatenate([c.qq, c.vv, c.qv, c.aq], axis=1)
    expected = np.concatenate([np.einsum("ki,kijl->kjl", lam, h) for h in second], axis=1)

    rows = [_row("tau vs pinocchio.rnea", tau, tau_ref, TOL_RNEA)]
    for name, x, ref in zip(("dtau_dq", "dtau_dv", "dtau_da = M"), first, first_ref, strict=True):
        rows.append(_row(f"{name} vs computeRNEADerivatives", x, ref, TOL_FIRST))
    for name, x, ref in zip(("d2tau_dq2", "d2tau_dv2", "d2tau_dqdv"), second[:3], fd_ref[:3], strict=True):
        rows.append(_row(f"{name} vs FD of Pinocchio", x, ref, TOL_FD))
    rows.append(_row("d2tau_dadq vs FD of pinocchio.crba", second[3], fd_ref[3], TOL_FD))
    for name, x in zip(("d2tau_dq2", "d2tau_dv2"), second[:2], strict=True):
        rows.append(_row(f"{name} symmetry (j <-> l)", x, np.swapaxes(x, -1, -2), TOL_SYMMETRY))
    rows.append(_row("sum_i lam_i d2tau_i vs einsum", contracted, expected, TOL_CONTRACTION))
    return rows


def format_report(robot: Robot, rows: list[CheckRow]) -> str:
    """A table of ``rows`` with a header naming the robot and a pass/fail summary line."""
    samples = max((r.samples for r in rows), default=0)
    width = max([len("quantity"), *(len(r.quantity) for r in rows)])
    lines = [
        f"check of robot {robot.name!r} (nv = {robot.nv}) against Pinocchio {pin.__version__}, {samples} samples",
        f"{'quantity':<{width}}  {'max abs err':>11}  {'max rel err':>11}  {'tolerance':>9}  result",
    ]
    for r in rows:
        result = "PASS" if r.passed else "FAIL"
        lines.append(f"{r.quantity:<{width}}  {r.max_abs:>11.2e}  {r.max_rel:>11.2e}  {r.tol:>9.0e}  {result}")
    failed = sum(not r.passed for r in rows)
    lines.append("all checks passed" if failed == 0 else f"{failed} checks FAILED")
    return "\n".join(lines)
