"""Batched recursive Newton–Euler inverse dynamics and its first- and second-order
derivatives: the recursions of section 2 of the paper, on a robot's
:class:`~motionopt.robot.RecursionModel` (its single input; the public functions take
the :class:`~motionopt.robot.Robot` and use ``robot.recursion_model``).

Shapes (time samples first, ``N`` samples, ``n = nv`` joints):

- ``q, v, a``: ``(N, n)`` joint positions [rad or m], velocities, accelerations; a
  single ``(n,)`` sample is accepted and the batch axis is then dropped from outputs.
- ``tau``: ``(N, n)`` joint torques [N·m] or forces [N].
- first derivatives ``dtau_dx``: ``(N, n, n)``, ``[k, i, j] = ∂τ_i/∂x_j`` at sample k.
- second derivatives ``d2tau_dxdy``: ``(N, n, n, n)``, ``[k, i, j, l] = ∂²τ_i/∂x_j∂y_l``.

Spatial vectors are (linear, angular) as in Pinocchio, see :mod:`motionopt.spatial`.
Velocities V_k, accelerations V̇_k and forces F_k of body k are expressed in joint
frame k. The base accelerates by −``gravity`` (a full spatial motion, so an arbitrary
base acceleration is set through it, as in Pinocchio). ``parent`` is the parent joint
of joint k (the paper's k − 1 on a chain; on a tree the backward sums run over the
children); I_k is the spatial inertia of body k (the paper's "generalized inertia
matrix" J_k; J is the cost here).

Citations. The paper numbers its operators — τ = M q̈ + C q̇ + G (eq. 1), the exponential
of a joint screw (eq. 4), Ad (eq. 7), ad (eq. 8), Ad* (eq. 9), ad* (eq. 10) — but not the
six recursions of section 2, which are displays without numbers. They are cited by name,
and the line of the display:

- *RNEA forward*: f = M e^{Sq} (line 1), V_k (line 2), V̇_k (line 3);
- *RNEA backward*: F_k (line 1), τ_k = S_kᵀ F_k (line 2);
- *first-order forward*: ∂V_k/∂p_i, ∂V̇_k/∂p_i; *first-order backward*: ∂F_k/∂p_i, ∂τ_k/∂p_i;
- *second-order forward*: ∂²V_k, ∂²V̇_k; *second-order backward*: ∂²F_k, ∂²τ_k;
- the *basic derivatives* ∂Ad/∂p = ∂q/∂p Ad ad_S, ∂ad_V/∂p = ad_{∂V/∂p} (and duals) before them.

Derivatives are taken in forward mode with respect to the directions
``p = (q_1..q_n, v_1..v_n, a_1..a_n)``; since ∂²q/∂p² = 0 for these directions the
paper's ∂²q terms vanish, and ∂q_k/∂p_i is the indicator of direction ``q_k``,
which turns each ``∂q_k/∂p_i X`` term into an addition at one index.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..exceptions import MotionoptError
from ..robot import Robot
from .first_order import First, first_order_pass, forward_pass
from .operators import JointOperators, joint_operators
from .second_order import by_chunks, contraction_pass, second_order_pass, split_second

__all__ = [
    "BACKENDS",
    "DynamicsEvaluation",
    "JointOperators",
    "SecondOrderContraction",
    "default_backend",
    "joint_operators",
    "rnea",
    "rnea_derivatives",
    "rnea_second_order_contraction",
    "rnea_second_order_derivatives",
    "set_default_backend",
]

BACKENDS = ("numba", "numpy")
"""``"numba"``: the compiled kernels of :mod:`motionopt.kernels` (world frame, fast);
``"numpy"``: the readable batched recursions of this package, their reference."""
_default: dict[str, str | None] = {"backend": None}


def default_backend() -> str:
    """The backend used when none is given: ``$MOTIONOPT_BACKEND`` if set, else ``"numba"``
    when numba imports, else ``"numpy"`` (or what :func:`set_default_backend` chose)."""
    if _default["backend"] is None:
        name = os.environ.get("MOTIONOPT_BACKEND", "").strip().lower()
        if not name:
            try:
                import numba  # noqa: F401

                name = "numba"
            except ImportError:
                name = "numpy"
        _default["backend"] = _check_backend(name, "MOTIONOPT_BACKEND")
    return _default["backend"]


def set_default_backend(name: str | None) -> str | None:
    """Choose the default backend for this process (``None``: back to automatic); returns the previous choice."""
    previous = _default["backend"]
    _default["backend"] = None if name is None else _check_backend(name, "backend")
    return previous


def _check_backend(name: str | None, what: str = "backend") -> str:
    if name is None:
        return default_backend()
    if name not in BACKENDS:
        raise MotionoptError(f"{what} must be one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def _check_gravity(robot: Robot) -> None:
    if not np.array_equal(robot.model.gravity.vector, robot.recursion_model.gravity):
        raise MotionoptError(
            f"robot {robot.name!r}: model.gravity was changed after loading, which the recursions do not "
            "see; use robot.with_gravity(g) instead"
        )


def _batch(robot: Robot, *arrays: np.ndarray, names=("q", "v", "a")) -> tuple[list[np.ndarray], bool]:
    _check_gravity(robot)
    n = robot.nv
    out, single = [], None
    for name, x in zip(names, arrays):
        x = np.asarray(x, dtype=float)
        one = x.ndim == 1
        if one:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != n:
            raise MotionoptError(
                f"{name} must have shape (N, {n}) or ({n},) for robot {robot.name!r}, got {np.shape(x)}"
            )
        if not np.all(np.isfinite(x)):
            raise MotionoptError(f"{name} contains NaN or infinite values")
        if single is None:
            single = one
        out.append(x)
    if len({x.shape[0] for x in out}) > 1:
        raise MotionoptError(
            "q, v and a must have the same number of samples, got " + ", ".join(str(x.shape) for x in out)
        )
    return out, bool(single)


def rnea(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, backend: str | None = None) -> np.ndarray:
    """Inverse dynamics τ = M(q) a + C(q, v) v + G(q) (eq. 1), batched (paper, section 2).

    Args:
        q, v, a: ``(N, nv)`` or ``(nv,)`` [rad, rad/s, rad/s² or m, m/s, m/s²].
        backend: one of :data:`BACKENDS` (default :func:`default_backend`); the same for
            every function below.

    Returns:
        tau: ``(N, nv)`` (or ``(nv,)``) [N·m or N].
    """
    (q, v, a), single = _batch(robot, q, v, a)
    if _check_backend(backend) == "numba":
        tau = kernels.rnea(robot.recursion_model, q, v, a)
    else:
        tau = forward_pass(robot.recursion_model, q, v, a)[1]
    return tau[0] if single else tau


def rnea_derivatives(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, backend: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order derivatives of :func:`rnea` (paper, section 2, first-order recursions).

    Returns:
        ``(dtau_dq, dtau_dv, dtau_da)``, each ``(N, nv, nv)``, ``[k, i, j] = ∂τ_i/∂x_j``;
        ``dtau_da`` is the joint-space inertia matrix M(q).
    """
    (q, v, a), single = _batch(robot, q, v, a)
    if _check_backend(backend) == "numba":
        d = kernels.first_derivatives(robot.recursion_model, q, v, a)[1]
    else:
        d = DynamicsEvaluation(robot, q, v, a, backend="numpy").dtau
    n = robot.nv
    out = (d[:, :, :n], d[:, :, n : 2 * n], d[:, :, 2 * n :])
    return tuple(x[0] for x in out) if single else out


def rnea_second_order_derivatives(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, backend: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Second-order derivatives of :func:`rnea` (paper, section 2, second-order recursions).

    Returns:
        ``(d2tau_dq2, d2tau_dv2, d2tau_dqdv, d2tau_dadq)``, each ``(N, nv, nv, nv)``,
        ``[k, i, j, l] = ∂²τ_i/∂x_j∂y_l``: for ``dqdv`` j runs over q and l over v; for
        ``dadq`` j runs over a and l over q, i.e. ∂M_ij/∂q_l.
    """
    (q, v, a), single = _batch(robot, q, v, a)
    model = robot.recursion_model
    if _check_backend(backend) == "numba":
        out = kernels.second_derivatives(model, q, v, a)
    else:
        fw, _ = forward_pass(model, q, v, a)
        h = by_chunks(second_order_pass, model, fw, first_order_pass(model, fw, v), v)
        out = split_second(h, robot.nv)
    return tuple(x[0] for x in out) if single else out


@dataclass
class SecondOrderContraction:
    """Σ_i λ_i ∂²τ_i, blocks ``(N, nv, nv)``; ``[k, j, l] = Σ_i λ_i ∂²τ_i/∂x_j∂y_l``.

    ``qv[k, j, l]`` is with respect to q_j and v_l; ``aq[k, j, l]`` to a_j and q_l.
    The (a, a) and (a, v) blocks are zero.
    """

    qq: np.ndarray
    vv: np.ndarray
    qv: np.ndarray
    aq: np.ndarray


def rnea_second_order_contraction(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, lam: np.ndarray, backend: str | None = None
) -> SecondOrderContraction:
    """Σ_i λ_i ∂²τ_i/∂(q, v, a)², without forming the ``(N, nv, ·, ·)`` tensor.

    Args:
        q, v, a: ``(N, nv)`` state.
        lam: ``(N, nv)`` weights λ (the optimizer passes W τ).
    """
    (q, v, a, lam), single = _batch(robot, q, v, a, lam, names=("q", "v", "a", "lam"))
    if _check_backend(backend) == "numba":
        out = SecondOrderContraction(*kernels.contraction(robot.recursion_model, q, v, a, lam))
    else:
        out = DynamicsEvaluation(robot, q, v, a, backend="numpy").contraction(lam)
    if single:
        out = SecondOrderContraction(out.qq[0], out.vv[0], out.qv[0], out.aq[0])
    return out


class DynamicsEvaluation:
    """τ and its derivatives at one batch of states, computed on demand and sharing work
    (the optimizer evaluates value, gradient and Hessian at the same x).

    Attributes:
        robot: the robot; ``model`` its :class:`RecursionModel`, the recursions' input.
        backend: ``"numba"`` or ``"numpy"`` (:data:`BACKENDS`).
        tau: ``(N, nv)``.
        dtau: ``(N, nv, 3 nv)``, ``[k, i, j]`` = ∂τ_i/∂p_j over p = (q, v, a).
    """

    def __init__(self, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, backend: str | None = None) -> None:
        (q, v, a), _ = _batch(robot, q, v, a)
        self._setup(robot, q, v, a, _check_backend(backend))

    @classmethod
    def of_checked(cls, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> DynamicsEvaluation:
        """The same for states the caller has checked: finite float ``(N, nv)`` arrays (a
        problem's quadrature nodes), with the default backend. It skips the constructor's shape
        and finiteness checks (≈ 10 µs, a tenth of a 7-dof J evaluation)."""
        _check_gravity(robot)
        self = cls.__new__(cls)
        self._setup(robot, q, v, a, default_backend())
        return self

    def _setup(self, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, backend: str) -> None:
        self.q, self.v, self.a = q, v, a
        self.robot = robot
        self.model = robot.recursion_model
        self.backend = backend
        self._fd: First | None = None
        self._dtau: np.ndarray | None = None
        if self.backend == "numba":
            self.tau = kernels.rnea(self.model, self.q, self.v, self.a)
        else:
            self._fw, self.tau = forward_pass(self.model, self.q, self.v, self.a)

    @property
    def dtau(self) -> np.ndarray:
        if self._dtau is None:
            if self.backend == "numba":
                self._dtau = kernels.first_derivatives(self.model, self.q, self.v, self.a)[1]
            else:
                self._fd = first_order_pass(self.model, self._fw, self.v)
                self._dtau = self._fd.dtau
        return self._dtau

    def vjp(self, lam: np.ndarray) -> np.ndarray:
        """``(N, 3 nv)``: λ_kᵀ ∂τ/∂(q, v, a) at each sample for ``lam (N, nv)`` — the gradient's
        need (eq. 13); the numba backend takes it in reverse mode without forming ∂τ."""
        if self.backend == "numba" and self._dtau is None:
            return kernels.vjp(self.model, self.q, self.v, self.a, lam)[1]
        return np.einsum("ki,kij->kj", lam, self.dtau)

    def contraction(self, lam: np.ndarray) -> SecondOrderContraction:
        """Σ_i λ_i ∂²τ_i for ``lam (N, nv)``; see :func:`rnea_second_order_contraction`.
        With numba, ∂τ is computed in the same pass if it was not yet."""
        if self.backend == "numba":
            if self._dtau is None:
                self._dtau, *blocks = kernels.first_and_contraction(self.model, self.q, self.v, self.a, lam)
            else:
                blocks = kernels.contraction(self.model, self.q, self.v, self.a, lam)
            return SecondOrderContraction(*blocks)
        self.dtau  # noqa: B018 (ensures the first-order pass)
        h = by_chunks(contraction_pass, self.model, self._fw, self._fd, self.v, lam)
        return SecondOrderContraction(*split_second(h, self.robot.nv))
