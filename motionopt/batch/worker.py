"""What runs in a worker process: one solve from a plain problem table.

A task is small plain data (the problem table, the solver options, a warm start), so
it pickles cheaply to a local process or a Dask worker; the worker loads each robot once
(:func:`worker_robot`, memoized per process) and sends back an :class:`Outcome` — the
solution and its statistics, never the robot or the problem. Everything a problem can
do wrong (bad input for one sample, a solver that does not converge) comes back as an
outcome; only a dying worker process is an exception on the submitting side.
"""

from __future__ import annotations

import os
import signal
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import MotionoptError

__all__ = ["Outcome", "Task", "init_worker", "run_task", "run_tasks", "worker_robot"]

SENT_APART = ("x", "jac", "history", "problem")  # of a SolveResult; the problem is rebuilt where it arrives


@dataclass(frozen=True)
class Task:
    """One solve to run.

    Attributes:
        index: position of the problem in the submitted list.
        spec: the problem table (as a problem file holds it; ``robot`` an absolute path or a name).
        options: keyword options of :func:`motionopt.solve` (method, tol, max_iter, line_search).
        warm: ``None`` (the problem's own initial guess) or ``(P, q0, qf)``: the control points
            ``(m, nv)`` of a solved neighbour and its end configurations ``(nv,)`` [rad or m].
        attempt: 0 for the first run, 1 for the retry after a worker died (keeps Dask's task keys apart).
        trajectory: also sample the solved motion as a result file's NPZ holds it
            (:func:`~motionopt.resultfile.result_trajectory`), so that the process writing the
            files runs no dynamics.
        robot: the caller's :class:`~motionopt.robot.Robot` when a problem was given as a
            ``MotionProblem`` (its gravity may differ from the file's, ``Robot.with_gravity``);
            it pickles by what it was loaded from and is reloaded once per process and checked
            against the caller's. ``None``: the robot the table names.
    """

    index: int
    spec: dict[str, Any]
    options: dict[str, Any]
    warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    attempt: int = 0
    trajectory: bool = False
    robot: Any = None


@dataclass
class Outcome:
    """What a worker sends back for a :class:`Task`.

    ``fields`` holds every field of the :class:`~motionopt.solvers.SolveResult` but those of
    :data:`SENT_APART` (``fun, nit, status, …``; a limited solve's ``active, kkt, limit_use,
    multipliers``; a multi-start's ``minima``). ``error`` is ``None`` when the solver ran
    (converged or not: see ``fields["success"]``); otherwise it is the one-line reason the
    problem could not be solved (``x`` is ``None``). ``trajectory``: the sampled motion, when
    the task asked for it.
    """

    index: int
    x: np.ndarray | None
    jac: np.ndarray | None = None
    fields: dict[str, Any] = field(default_factory=dict)
    history: dict[str, list] = field(default_factory=dict)
    error: str | None = None
    warm_started: bool = False
    pid: int = 0
    trajectory: Any = None


_WORKER_READY = False


def init_worker(ignore_sigint: bool = True) -> None:
    """Set up a worker process once: BLAS single-threaded (the matrices are small and the
    cores are taken by the other workers), every kernel loaded (a no-op in a worker forked
    from a process that holds them) and, in a local pool, Ctrl-C left to the parent, which
    stops the pool itself (SIGTERM then simply ends a worker)."""
    global _WORKER_READY
    if ignore_sigint:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command line's SIGTERM-as-Ctrl-C, inherited
    if _WORKER_READY:
        return
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # process-wide, for the life of the worker
    undo_small_malloc_trim()
    from ..kernels import ensure_compiled

    ensure_compiled(quiet=True, load_all=True)
    _WORKER_READY = True


MALLOC_THRESHOLDS = {-1: 256 << 20, -3: 64 << 20}  # glibc mallopt: M_TRIM_THRESHOLD, M_MMAP_THRESHOLD [bytes]


def undo_small_malloc_trim() -> bool:
    """Where the process was started with a small ``MALLOC_TRIM_THRESHOLD_`` (Dask's nanny
    sets 65536 for its workers), raise glibc's trim and mmap thresholds (``mallopt``).

    That variable also freezes glibc's mmap threshold at 128 KiB, so every temporary array
    above it (the dynamics at the nodes, the Hessian blocks) is mapped and unmapped anew: the
    same 20 limited talos solves took 1.6–2.2 s in a Dask worker against 0.9–1.2 s in a pool
    worker, 1.1–1.5 s with the thresholds raised. Returns whether they were raised (glibc only)."""
    value = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    if value is None or not value.isdigit() or int(value) >= MALLOC_THRESHOLDS[-1]:
        return False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        return all(libc.mallopt(param, size) == 1 for param, size in MALLOC_THRESHOLDS.items())
    except (OSError, AttributeError):  # not glibc
        return False


def worker_robot(spec: dict[str, Any]):
    """The robot of a problem table (``robot``, ``lock``, ``fixed_base``), loaded once per process
    by :func:`~motionopt.robot.load_robot_memoized`, the memo that unpickling shares."""
    from ..robot import load_robot_memoized

    return load_robot_memoized(str(spec["robot"]), spec.get("lock") or None, bool(spec.get("fixed_base", False)))


def build_problem(spec: dict[str, Any], robot=None):
    """The :class:`~motionopt.problem.MotionProblem` of a problem table, its robot memoized."""
    from ..problem_file import problem_from_dict

    return problem_from_dict(spec, robot=worker_robot(spec) if robot is None else robot)


def run_task(task: Task) -> Outcome:
    """Solve one task (the function the executor runs; top-level, so it pickles)."""
    init_worker(ignore_sigint=False)
    from ..resample import warm_start_x
    from ..resultfile import result_trajectory
    from ..solvers import solve

    try:
        problem = build_problem(task.spec, robot=task.robot)
        x0 = None if task.warm is None else warm_start_x(problem, *task.warm)
        result = solve(problem, x0=x0, **task.options)
        trajectory = result_trajectory(result) if task.trajectory else None
    except MotionoptError as exc:
        return Outcome(task.index, None, error=str(exc), pid=os.getpid())
    except Exception as exc:  # a bug must not stop a batch of thousands: record it with its place
        where = traceback.extract_tb(exc.__traceback__)[-1]
        reason = f"internal error {type(exc).__name__}: {exc} (at {os.path.basename(where.filename)}:{where.lineno})"
        return Outcome(task.index, None, error=reason, pid=os.getpid())
    return Outcome(
        task.index,
        np.asarray(result.x, dtype=float),
        jac=None if result.jac is None else np.asarray(result.jac, dtype=float),
        fields={k: v for k, v in result.items() if k not in SENT_APART},
        history=result.history,
        warm_started=x0 is not None,
        pid=os.getpid(),
        trajectory=trajectory,
    )


def run_tasks(tasks: Sequence[Task], solve_one: Callable[[Task], Outcome] = run_task) -> list[Outcome]:
    """Solve a chunk of tasks one after the other in this worker (one submission, one reply):
    short solves then share the executor's cost per task (≈ 10 ms through a Dask scheduler)."""
    return [solve_one(task) for task in tasks]
