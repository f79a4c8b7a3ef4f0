"""The minimum-effort motion problem (paper, section 3) as a smooth function of the
free B-spline control points, with its exact gradient (eq. 13) and Hessian (eq. 14).

    J(x) = ½ ∫₀^tf τᵀ W τ dt ≈ ½ Σ_k w_k τ_kᵀ W τ_k      (Gauss–Legendre nodes t_k)

The decision vector ``x`` holds the free control points, ``(m_free, nv)`` flattened
row by row: ``x[c·nv + j]`` is joint j of free control point c. Each node touches the
degree + 1 control points of its knot span, so the Hessian is block-banded; it is
assembled span by span.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import DynamicsEvaluation, rnea
from .exceptions import MotionoptError
from .robot import Robot
from .spline import SplineBasis

__all__ = ["MotionProblem", "Trajectory"]

BOUNDARIES = ("rest", "position")


@dataclass
class Trajectory:
    """A sampled motion: ``t (T,)`` [s]; ``q, v, a, tau (T, nv)`` [rad, rad/s, rad/s², N·m]."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MotionoptError(f"{name} must be a list of {n} numbers, got {value!r}") from None
    if x.ndim == 0:
        x = np.full(n, float(x)) if name == "weights" else x.reshape(1)
    if x.ndim != 1:
        raise MotionoptError(f"{name} must be a flat list of {n} numbers, got an array of shape {x.shape}")
    if x.shape != (n,):
        raise MotionoptError(f"{name} must have {n} entries (one per joint), got {x.size}")
    if not np.all(np.isfinite(x)):
        raise MotionoptError(f"{name} contains NaN or infinite values: {x.tolist()}")
    return x


def _integer(name: str, value, minimum: int, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise MotionoptError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise MotionoptError(f"{name} must be at least {minimum}, got {value}")
    if value > maximum:
        raise MotionoptError(f"{name} = {value} is unreasonably large (at most {maximum})")
    return int(value)


class MotionProblem:
    """Minimum-effort rest-to-rest (or position-to-position) motion of a robot.

    Args:
        robot: from :func:`motionopt.load_robot`.
        q0, qf: ``(nv,)`` start and goal configurations [rad or m].
        tf: duration [s].
        control_points: m, control points per joint.
        degree: spline degree d.
        boundary: ``"rest"`` fixes q and zero velocity at both ends (p_1 = p_2 = q0,
            p_{m−1} = p_m = qf); ``"position"`` fixes q only.
        quadrature: Gauss–Legendre nodes per knot span.
        weights: diagonal of W ``(nv,)`` (default identity), ≥ 0.
        initial: ``"linear"`` (the paper's linear interpolation: control point c at
            q0 + c/(m−1)·(qf − q0) on the joint-space line, for the free c) or an array
            of control points ``(m, nv)``.
        allow_outside_limits: accept q0 / qf outside the joint limits.
        hessian: ``"exact"`` (eq. 14) or ``"gauss-newton"`` (its first term only).
    """

    def __init__(
        self,
        robot: Robot,
        q0,
        qf,
        *,
        tf: float = 1.0,
        control_points: int = 9,
        degree: int = 3,
        boundary: str = "rest",
        quadrature: int = 10,
        weights=None,
        initial="linear",
        allow_outside_limits: bool = False,
        hessian: str = "exact",
    ) -> None:
        n = robot.nv
        self.robot = robot
        self.q0 = _vector("q0", q0, n)
        self.qf = _vector("qf", qf, n)
        if not allow_outside_limits:
            for name, q in (("q0", self.q0), ("qf", self.qf)):
                bad = np.flatnonzero((q < robot.lower - 1e-12) | (q > robot.upper + 1e-12))
                if bad.size:
                    j = bad[0]
                    raise MotionoptError(
                        f"{name}[{j}] = {q[j]:.6g} is outside the limits [{robot.lower[j]:.6g}, {robot.upper[j]:.6g}] "
                        f"of joint {robot.joint_names[j]!r} (allow_outside_limits=True, or --allow-outside-limits, "
                        "accepts it)"
                    )
        try:
            tf = float(tf)
        except (TypeError, ValueError):
            raise MotionoptError(f"tf must be a number of seconds, got {tf!r}") from None
        if not np.isfinite(tf) or tf <= 0:
            raise MotionoptError(f"tf must be a positive, finite duration in seconds, got {tf}")
        self.tf = tf
        self.degree = _integer("degree", degree, 1, 20)
        if boundary not in BOUNDARIES:
            raise MotionoptError(f"boundary must be one of {', '.join(map(repr, BOUNDARIES))}, got {boundary!r}")
        self.boundary = boundary
        fixed_each_end = 2 if boundary == "rest" else 1
        need = max(self.degree + 1, 2 * fixed_each_end + 1)
        self.m = _integer("control_points", control_points, 1, 1000)
        if self.m < need:
            raise MotionoptError(
                f"control_points = {self.m} is too few: degree {self.degree} with boundary {boundary!r} needs at "
                f"least {need} (degree + 1, and one free point besides the {2 * fixed_each_end} fixed ones)"
            )
        self.quadrature = _integer("quadrature", quadrature, 1, 100)
        self.weights = np.ones(n) if weights is None else _vector("weights", weights, n)
        if np.any(self.weights < 0):
            raise MotionoptError(f"weights must be non-negative, got {self.weights.tolist()}")
        if hessian not in ("exact", "gauss-newton"):
            raise MotionoptError(f"hessian must be 'exact' or 'gauss-newton', got {hessian!r}")
        self.hessian_kind = hessian
        self.allow_outside_limits = bool(allow_outside_limits)
        self.basis = SplineBasis(self.m, self.degree, self.tf, self.quadrature)
        self.free = np.arange(fixed_each_end, self.m - fixed_each_end)
        self._fixed = np.ones(self.m, dtype=bool)
        self._fixed[self.free] = False
        self._P_fixed = np.zeros((self.m, n))
        self._P_fixed[:fixed_each_end] = self.q0
        self._P_fixed[self.m - fixed_each_end :] = self.qf
        self._initial = self._initial_points(initial)
        with np.errstate(all="ignore"):
            finite = all(np.all(np.isfinite(s)) for s in self._states(self.initial_guess()))
        if not finite:
            raise MotionoptError(
                f"the initial trajectory's velocities or accelerations overflow: tf = {self.tf:g} s is too short "
                "for this motion (or q0 / qf are too large)"
            )
        self.nfev = self.ngev = self.nhev = 0
        self._cache_key: bytes | None = None
        self._cache: dict = {}

    # ---- decision vector ↔ control points -------------------------------------------------
    @property
    def nv(self) -> int:
        return self.robot.nv

    @property
    def size(self) -> int:
        """Length of x: free control points × nv."""
        return self.free.size * self.nv

    @property
    def hessian_bandwidth(self) -> int:
        """Sub-diagonals of the Hessian that can be nonzero: (degree + 1)·nv − 1."""
        return (self.degree + 1) * self.nv - 1

    def control_points(self, x: np.ndarray) -> np.ndarray:
        """x ``(size,)`` → all control points ``(m, nv)``, boundary rows included."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.size,):
            raise MotionoptError(f"x must have shape ({self.size},), got {x.shape}")
        P = self._P_fixed.copy()
        P[self.free] = x.reshape(-1, self.nv)
        return P

    def x_from_control_points(self, P: np.ndarray) -> np.ndarray:
        """Control points ``(m, nv)`` → x (the boundary rows of P are ignored)."""
        P = np.asarray(P, dtype=float)
        if P.shape != (self.m, self.nv):
            raise MotionoptError(f"control points must have shape ({self.m}, {self.nv}), got {P.shape}")
        return P[self.free].ravel().copy()

    def _initial_points(self, initial) -> np.ndarray:
        if isinstance(initial, str):
            if initial != "linear":
                raise MotionoptError(f"initial must be 'linear' or an array of control points, got {initial!r}")
            s = self.free[:, None] / (self.m - 1)
            P = self._P_fixed.copy()
            P[self.free] = self.q0 + s * (self.qf - self.q0)
            return P
        P = np.asarray(initial, dtype=float)
        if P.shape != (self.m, self.nv) or not np.all(np.isfinite(P)):
            raise MotionoptError(f"initial control points must be a finite ({self.m}, {self.nv}) array, got {P.shape}")
        return P

    def initial_guess(self) -> np.ndarray:
        """x of the initial trajectory (by default the paper's linear interpolation)."""
        return self.x_from_control_points(self._initial)

    # ---- objective ----------------------------------------------------------------------
    def _states(self, x: np.ndarray):
        P = self.control_points(x)
        b = self.basis
        return b.B @ P, b.dB @ P, b.ddB @ P

    def _lookup(self, x: np.ndarray) -> dict:
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._cache_key:
            self._cache_key, self._cache = key, {"states": self._states(x)}
        return self._cache

    def _dynamics(self, x: np.ndarray) -> DynamicsEvaluation | None:
        """The dynamics at the nodes of x, or ``None`` where the trajectory itself overflows
        (an absurd trial step): J is then +∞ and its derivatives NaN, which the solvers reject."""
        c = self._lookup(x)
        if "dynamics" not in c:
            finite = all(np.all(np.isfinite(s)) for s in c["states"])
            c["dynamics"] = DynamicsEvaluation(self.robot, *c["states"]) if finite else None
        return c["dynamics"]

    def _lam(self, tau: np.ndarray) -> np.ndarray:
        """λ_k = w_k W τ_k ``(N, nv)``: the weights of eq. (13) and of eq. (14)'s second term."""
        return self.basis.node_weights[:, None] * self.weights * tau

    def cost(self, x: np.ndarray) -> float:
        """J(x) [N²·m²·s]."""
        self.nfev += 1
        dyn = self._dynamics(x)
        if dyn is None:
            return np.inf
        tau = dyn.tau
        return float(0.5 * np.einsum("k,ki,ki->", self.basis.node_weights, tau * self.weights, tau))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """∂J/∂x ``(size,)``, eq. (13): ∫ τᵀ W ∂τ/∂P dt through B, Ḃ, B̈."""
        self.ngev += 1
        dyn = self._dynamics(x)
        if dyn is None:
            return np.full(self.size, np.nan)
        tau, dtau = dyn.tau, dyn.dtau
        n = self.nv
        G = np.einsum("ki,kij->kj", self._lam(tau), dtau)  # (N, 3n): τᵀW ∂τ/∂(q, v, a)
        b = self.basis
        gP = b.B.T @ G[:, :n] + b.dB.T @ G[:, n : 2 * n] + b.ddB.T @ G[:, 2 * n :]
        return gP[self.free].ravel()

    def cost_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(J, ∂J/∂x) sharing one pass (scipy's ``jac=True``)."""
        return self.cost(x), self.gradient(x)

    def hessian(self, x: np.ndarray) -> np.ndarray:
        """∂²J/∂x² ``(size, size)``, eq. (14), assembled from span blocks.

        With ``hessian="gauss-newton"`` only the first term ∫ ∂τᵀ/∂P W ∂τ/∂P dt (positive
        semidefinite) is used.
        """
        self.nhev += 1
        dyn = self._dynamics(x)
        if dyn is None:
            return np.full((self.size, self.size), np.nan)
        n, d = self.nv, self.degree
        b = self.basis
        spans, Q = b.spans, b.quadrature
        beta = b.local  # (3, N, d+1): B, Ḃ, B̈ on the active control points
        dtau = dyn.dtau
        # ∂τ/∂P on the active points: T[k, i, c, j] = Σ_x ∂τ_i/∂x_j β_x[k, c]
        dx = dtau.reshape(-1, n, 3, n)
        T = np.einsum("kixj,xkc->kicj", dx, beta).reshape(spans, Q * n, (d + 1) * n)
        TW = T * (b.node_weights.reshape(spans, Q, 1) * self.weights).reshape(spans, Q * n, 1)
        H_span = np.swapaxes(TW, 1, 2) @ T  # first term of eq. (14), (spans, (d+1)n, (d+1)n)
        if self.hessian_kind == "exact":
            s = dyn.contraction(self._lam(dyn.tau))
            z = np.zeros_like(s.qq)
            # Σ_i λ_i ∂²τ_i/∂x∂y for x, y ∈ (q, v, a); blocks [x][y][k, j, l]
            blocks = np.array(
                [
                    [s.qq, s.qv, np.swapaxes(s.aq, 1, 2)],
                    [np.swapaxes(s.qv, 1, 2), s.vv, z],
                    [s.aq, z, z],
                ]
            )  # (3, 3, N, n, n)
            second = np.einsum("xkc,ykd,xykjl->kcjdl", beta, beta, blocks, optimize=True)
            H_span += second.reshape(spans, Q, (d + 1) * n, (d + 1) * n).sum(axis=1)
        H = np.zeros((self.m * n, self.m * n))
        w = (d + 1) * n
        for s_idx in range(spans):
            H[s_idx * n : s_idx * n + w, s_idx * n : s_idx * n + w] += H_span[s_idx]
        idx = (self.free[:, None] * n + np.arange(n)).ravel()
        return H[np.ix_(idx, idx)]

    # ---- sampling -----------------------------------------------------------------------
    def sample(self, x: np.ndarray, t: np.ndarray | int = 200) -> Trajectory:
        """The motion of x at times ``t (T,)`` [s] (or at ``t`` evenly spaced times)."""
        if np.ndim(t) == 0:
            t = np.linspace(0.0, self.tf, int(t))
        t = np.asarray(t, dtype=float)
        P = self.control_points(x)
        B, dB, ddB = self.basis.evaluate(t)
        q, v, a = B @ P, dB @ P, ddB @ P
        return Trajectory(t, q, v, a, rnea(self.robot, q, v, a))

    def limit_violation(self, x: np.ndarray, samples: int = 400) -> tuple[float, str | None]:
        """Largest excursion of the motion beyond the position limits [rad or m] and its joint.

        Only q0 and qf are checked against the limits when the problem is built; the
        optimal motion in between may leave them. Returns ``(0.0, None)`` if it does not.
        """
        q = self.sample(x, samples).q
        r = self.robot
        with np.errstate(invalid="ignore"):
            excess = np.maximum(r.lower - q, q - r.upper)
        excess = np.where(np.isfinite(excess), excess, 0.0).max(axis=0)
        j = int(np.argmax(excess))
        return (float(excess[j]), r.joint_names[j]) if excess[j] > 1e-9 else (0.0, None)

    def spec(self) -> dict:
        """Everything needed to rebuild this problem (see :func:`motionopt.problem_file.problem_from_dict`)."""
        r = self.robot
        out = {
            "robot": r.source,
            "q0": self.q0.tolist(),
            "qf": self.qf.tolist(),
            "tf": self.tf,
            "control_points": self.m,
            "degree": self.degree,
            "boundary": self.boundary,
            "quadrature": self.quadrature,
            "weights": self.weights.tolist(),
            "hessian": self.hessian_kind,
            "allow_outside_limits": self.allow_outside_limits,
        }
        if r.locked:
            out["lock"] = dict(r.locked)
        if r.fixed_base:
            out["fixed_base"] = True
        if not np.array_equal(self._initial, self._initial_points("linear")):
            out["initial"] = self._initial.tolist()
        return out

    def __repr__(self) -> str:
        return (
            f"MotionProblem({self.robot.name!r}, tf={self.tf}, control_points={self.m}, degree={self.degree}, "
            f"boundary={self.boundary!r}, free variables={self.size})"
        )
