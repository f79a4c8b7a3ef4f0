"""A motion of one problem as the start of another: least squares on the B-spline.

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

__all__ = ["check_same_robot", "resample", "warm_start"]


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


def warm_start(result, problem, where: str = "--init") -> np.ndarray:
    """x of ``problem`` from a saved or returned ``result`` (a :class:`~motionopt.solvers.result.SolveResult`).

    The robot must be the same (:func:`check_same_robot`). With the same spline (control points,
    degree, boundary) and tf the result's free control points are used as they are; otherwise
    its motion is resampled onto the problem (:func:`resample`).
    """
    source = result.problem
    check_same_robot(source.robot, problem.robot, where)
    spline = (source.m, source.degree, source.boundary, source.tf)
    if spline == (problem.m, problem.degree, problem.boundary, problem.tf):
        return problem.x_from_control_points(source.control_points(result.x))
    return resample(source, result.x, problem)
