"""A motion of one problem as the start of another (``--init``, batch and sweep warm starts).

:func:`warm_start_x` is the one rule: on the same spline layout (control points, degree,
boundary) the source's control points are kept and their ends moved onto the target's;
on another layout the motion is resampled by least squares (:func:`resample`).

The source motion q_s(t), t ∈ [0, tf_s], is read at normalized time t/tf_s and fitted by the
target spline (its own control points, degree, knots and duration tf_t): the free control
points minimize Σ_k ‖B_t(u_k) P − q_s(u_k·tf_s)‖² over a dense grid u_k ∈ [0, 1], with the
target's fixed boundary rows (q0, qf and rest) kept. Where both splines are the same the
fit returns the source's control points (to rounding); with more control points it
reproduces the motion closely, with fewer it is the nearest motion the target can represent.
"""

from __future__ import annotations

import numpy as np

from .exceptions import MotionoptError

__all__ = ["check_same_robot", "resample", "warm_start", "warm_start_x"]


def resample(source, x_source: np.ndarray, target, samples: int | None = None) -> np.ndarray:
    """x of ``target`` (a MotionProblem) closest to the motion ``x_source`` of ``source``.

    Args:
        source, target: problems on robots with the same joints (see :func:`check_same_robot`).
        x_source: free control points of ``source`` ``(source.size,)``.
        samples: grid points in time (default 20 per target control point, at least 400).

    Returns:
        ``(target.size,)``, in the joints' units [rad or m].
    """
    n = samples or max(400, 20 * target.m)
    u = np.linspace(0.0, 1.0, n)
    q = source.sample(x_source, u * source.tf).q  # (n, nv)
    B, _, _ = target.basis.evaluate(u * target.tf)
    fixed = np.ones(target.m, dtype=bool)
    fixed[target.free] = False
    P_fixed = target.control_points(np.zeros(target.size))
    rhs = q - B[:, fixed] @ P_fixed[fixed]
    P_free, *_ = np.linalg.lstsq(B[:, target.free], rhs, rcond=None)
    return P_free.ravel()


def check_same_robot(source_robot, target_robot, where: str) -> None:
    """Raise :class:`MotionoptError` (naming ``where``) unless both robots have the same joints."""
    if source_robot.nv != target_robot.nv:
        raise MotionoptError(
            f"{where}: the result is for {source_robot.nv} joints ({source_robot.name!r}), the problem has "
            f"{target_robot.nv} ({target_robot.name!r})"
        )
    if list(source_robot.joint_names) != list(target_robot.joint_names):
        diff = [(a, b) for a, b in zip(source_robot.joint_names, target_robot.joint_names, strict=True) if a != b]
        raise MotionoptError(
            f"{where}: the result's joints differ from the problem's (joint {diff[0][0]!r} where the problem has "
            f"{diff[0][1]!r}); it belongs to robot {source_robot.name!r}, the problem to {target_robot.name!r}"
        )
    if source_robot.name != target_robot.name:
        raise MotionoptError(
            f"{where}: the result belongs to robot {source_robot.name!r}, the problem to {target_robot.name!r}"
        )


def warm_start_x(problem, P: np.ndarray, q0: np.ndarray, qf: np.ndarray, source=None) -> np.ndarray:
    """x of ``problem`` started from a solved motion: its control points ``P`` and end
    configurations ``q0, qf (nv,)`` [rad or m].

    Args:
        problem: the MotionProblem to start.
        P: all control points of the solved motion, boundary rows included ``(m_s, nv)``.
        q0, qf: the ends ``P`` was solved for ``(nv,)`` [rad or m].
        source: the MotionProblem of ``P``, or ``None`` when it has ``problem``'s layout
            (the batch's plain-data tasks carry only ``P, q0, qf``).

    On the same layout (``source`` ``None``, or its control points, degree and boundary
    those of ``problem``) the neighbour's shape is kept and its end points moved onto this
    problem's: control point c (of m) is shifted by (1 − s)(q0' − q0) + s(qf' − qf) with
    s = c/(m − 1), so the boundary rows match and a motion with the same ends is taken as it
    is. The time scale needs no change: the knots are uniform in t/tf. On another layout the
    motion of ``source`` is resampled (:func:`resample`; the target's boundary rows are kept).

    Returns:
        ``(problem.size,)`` [rad or m].
    """
    P = np.asarray(P, dtype=float)
    layout = (problem.m, problem.degree, problem.boundary)
    if source is not None and (source.m, source.degree, source.boundary) != layout:
        return resample(source, source.x_from_control_points(P), problem)
    if P.shape != (problem.m, problem.nv):
        raise ValueError(f"warm start control points {P.shape} do not fit a ({problem.m}, {problem.nv}) problem")
    s = np.arange(problem.m)[:, None] / (problem.m - 1)
    shifted = P + (1.0 - s) * (problem.q0 - np.asarray(q0)) + s * (problem.qf - np.asarray(qf))
    return problem.x_from_control_points(shifted)


def warm_start(result, problem, where: str = "--init") -> np.ndarray:
    """x of ``problem`` from a saved or returned ``result`` (a :class:`~motionopt.solvers.result.SolveResult`).

    The robot must be the same (:func:`check_same_robot`); then :func:`warm_start_x` from the
    result's control points and ends (the same spline with the same ends and tf gives the
    result's free control points as they are).
    """
    source = result.problem
    check_same_robot(source.robot, problem.robot, where)
    return warm_start_x(problem, source.control_points(result.x), source.q0, source.qf, source)
