"""solve_many: the same results as serial solves, on a local pool and on a Dask LocalCluster;
warm starts; short solves in chunks; failures recorded, not fatal; a worker that dies is retried once."""

from __future__ import annotations

import os
import pickle
import signal
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from helpers import LIFT, lift

import motionopt
from motionopt.batch import FAILED, solve_many
from motionopt.batch.executor import MAX_CHUNK, TASK_SECONDS, WorkerPool, chunk_size, execute
from motionopt.batch.warm import features, plan_warm_starts
from motionopt.batch.worker import Task, run_task, run_tasks, worker_robot
from motionopt.problem_file import read_problem_file
from motionopt.resample import warm_start_x

QF = [[0.0, 0.0], [0.3, -0.4], [-0.5, 0.6], [0.1, 0.2], [0.35, -0.3]]


def _problems():
    return [lift(qf=qf, tf=1.0 + 0.1 * k) for k, qf in enumerate(QF)]


def _many_problems(count: int = 16):
    """``count`` different lifting problems (each solves in a few ms: chunks form)."""
    return [lift(qf=[0.05 * k - 0.4, 0.5 - 0.06 * k], tf=1.0 + 0.05 * k) for k in range(count)]


def _same(a, b) -> None:
    assert a.x is not None and b.x is not None
    np.testing.assert_array_equal(a.x, b.x)  # bit for bit: the same arithmetic in another process
    assert (a.fun, a.nit, a.nfev, a.njev, a.nhev, a.status) == (b.fun, b.nit, b.nfev, b.njev, b.nhev, b.status)
    assert a.history["fun"] == b.history["fun"]


def test_solve_many_equals_serial_solves_in_order():
    serial = [motionopt.solve(p) for p in _problems()]
    parallel = solve_many(_problems(), workers=2)
    assert len(parallel) == len(serial)
    for a, b in zip(parallel, serial):
        _same(a, b)
        assert a.problem.qf.tolist() == b.problem.qf.tolist()  # in the order given


LIMITED = {"torque": {"shoulder": 16.0, "elbow": 6.0}}  # the lift in 1 s: both limits bind


def _same_value(a, b, where: str) -> None:
    """a == b, recursively through dicts, lists and arrays (arrays bit for bit)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            _same_value(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _same_value(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif hasattr(a, "to_dict"):
        _same_value(a.to_dict(), b.to_dict(), where)
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("problem, options", [
    (lambda: lift(tf=1.0, limits=LIMITED), {}),
    (lambda: lift(), {"starts": 3}),
], ids=["limited", "multi-start"])  # fmt: skip
def test_solve_many_returns_every_field_of_the_serial_solve(problem, options):
    """A limited solve's active limits, KKT residual, limit use and multipliers, and a multi-start's
    minima, come back from the worker as solve() returns them (only the times differ)."""
    serial = motionopt.solve(problem(), **options)
    (got,) = solve_many([problem()], workers=1, **options)
    assert set(got) == set(serial)
    if options == {}:
        assert {a["kind"] for a in serial.active} == {"torque"}  # the case shows the limits' fields
    for key in sorted(set(serial) - {"problem", "time"}):
        if key == "history":
            _same_value({k: v for k, v in got.history.items() if k != "time"},
                        {k: v for k, v in serial.history.items() if k != "time"}, key)  # fmt: skip
        elif key == "minima":
            _same_value([{k: v for k, v in m.items() if k != "time"} for m in got.minima],
                        [{k: v for k, v in m.items() if k != "time"} for m in serial.minima], key)  # fmt: skip
        else:
            _same_value(got[key], serial[key], key)


def test_solve_many_takes_tables_and_options():
    table = read_problem_file(LIFT)
    table.pop("solver")
    tables = [dict(table, qf=qf) for qf in QF[:3]]
    got = solve_many(tables, workers=2, method="bfgs", tol=1e-3)
    for t, r in zip(tables, got):
        ref = motionopt.solve(lift(qf=t["qf"]), method="bfgs", tol=1e-3)
        _same(r, ref)
        assert r.method == "bfgs" and r.grad_norm < 1e-3


def test_solve_many_takes_every_solver_option():
    """The trust-region, stopping-rule and multi-start options reach the workers as solve() takes them."""
    problems = _problems()[:2]
    options = dict(method="trust-region", rtol=1e-8, radius=0.5, coarse=0)
    for r, p in zip(solve_many(problems, workers=1, **options), problems):
        _same(r, motionopt.solve(p, **options))


def test_a_bad_problem_is_recorded_not_fatal():
    table = read_problem_file(LIFT)
    table.pop("solver")
    tables = [dict(table, qf=QF[1]), dict(table, qf=[9.0, 0.0]), dict(table, qf=QF[2])]  # 9 rad: outside limits
    got = solve_many(tables, workers=2)
    assert got[1].status == FAILED and not got[1].success and got[1].x is None
    assert "outside the limits" in got[1].message
    _same(got[0], motionopt.solve(lift(qf=QF[1])))
    _same(got[2], motionopt.solve(lift(qf=QF[2])))


def test_unknown_option_and_warm_start_are_refused():
    with pytest.raises(motionopt.MotionoptError, match="did you mean 'tol'"):
        solve_many(_problems()[:1], tool=1e-3)
    with pytest.raises(motionopt.MotionoptError, match="warm_start"):
        solve_many(_problems()[:1], warm_start="closest")


def test_a_bad_option_value_is_refused_once_before_any_worker_starts(monkeypatch):
    monkeypatch.setattr(WorkerPool, "__init__", lambda *a, **k: pytest.fail("a pool was started"))
    with pytest.raises(motionopt.MotionoptError, match=r"^solve_many: .*'tol'"):
        solve_many(_problems()[:2], tol="x")
    bad = [dict(read_problem_file(LIFT), tf=-1.0)]  # nothing can be built: every result is a failure
    assert [r.status for r in solve_many(bad)] == [FAILED]


def test_a_robot_with_its_own_gravity_reaches_the_workers():
    """A problem on ``robot.with_gravity(...)`` is solved under that gravity (a problem table
    cannot say it: the worker used to reload the robot with the file's gravity)."""
    base = lift()
    weightless = base.robot.with_gravity(np.zeros(6))
    problem = motionopt.MotionProblem(weightless, base.q0, base.qf, tf=base.tf, limits=None)
    serial = motionopt.solve(problem)
    (got,) = solve_many([problem], workers=1)
    _same(got, serial)
    assert abs(serial.fun - motionopt.solve(lift()).fun) > 1e-3  # gravity matters to this problem


class _LostScheduler(ThreadPoolExecutor):
    """An executor whose tasks after the first ``ok`` fail as a lost Dask connection does."""

    def __init__(self, ok: int):
        super().__init__(1)
        self.ok = ok

    def submit(self, fn, *args):
        self.ok -= 1
        if self.ok >= 0:
            return super().submit(fn, *args)
        return super().submit(_raise_stream_closed)


def _raise_stream_closed():
    raise OSError("Stream is closed")


def test_an_executor_that_fails_stops_the_run_and_records_no_failure():
    """Only a worker's death counts against a problem; an executor's own failure (a lost scheduler)
    stops the run with one message, after delivering what finished, and records nothing as failed."""
    problems = _problems()
    seen = []
    executor = _LostScheduler(ok=1)
    try:
        with pytest.raises(motionopt.MotionoptError, match=r"^the executor failed \(OSError: Stream is closed\)$"):
            solve_many(problems, executor=executor, callback=lambda i, r: seen.append((i, r.status)))
    finally:
        executor.shutdown()
    assert seen == [(0, 0)]  # the first problem, solved; none recorded as failed


def test_an_executor_that_refuses_work_stops_the_run_and_records_no_failure():
    """A caller's executor that no longer takes work (shut down, its cluster lost) stops the run
    with one message; no problem is recorded as failed for it."""
    executor = ThreadPoolExecutor(1)
    executor.shutdown()
    seen = []
    with pytest.raises(motionopt.MotionoptError, match=r"^the executor refused new work \(shut down"):
        solve_many(_problems()[:2], executor=executor, callback=lambda i, r: seen.append(i))
    assert seen == []


def test_warm_start_plan_is_nearest_earlier_problem():
    problems = _problems()
    seeds = plan_warm_starts(problems)
    F = features(problems)
    assert seeds[0] is None
    for i in range(1, len(problems)):
        d = [np.linalg.norm(F[j] - F[i]) for j in range(i)]  # brute force over the earlier ones
        assert seeds[i] == int(np.argmin(d))
    # features: each varied input scaled to unit spread, constant ones dropped (q0, weights here)
    assert F.shape == (len(problems), 3) and np.allclose(F.std(axis=0), 1.0)
    # a problem that could not be built (None) neither seeds nor is seeded; the others keep their plan
    gapped = plan_warm_starts([problems[0], None, *problems[1:]])
    assert gapped == [None, None, *(None if s is None else s + (s >= 1) for s in seeds[1:])]


def _planned(qf, tf, m=9):
    """What the plan reads of a problem: its inputs and its spline layout."""
    from types import SimpleNamespace

    robot = SimpleNamespace(joint_names=("shoulder", "elbow"))
    return SimpleNamespace(q0=np.zeros(2), qf=np.asarray(qf, float), tf=tf, weights=np.ones(2), robot=robot,
                           m=m, degree=3, boundary="rest")  # fmt: skip


@pytest.mark.parametrize("kind", ["random, two layouts", "grid (equal distances)"])
def test_warm_start_plan_in_blocks_is_the_brute_force_rule(kind, monkeypatch):
    """Blocks of distances (small blocks here, so that there are many) give exactly the seeds of the
    rule applied one problem at a time: the nearest earlier compatible problem, the earliest of ties."""
    monkeypatch.setattr("motionopt.batch.warm.PLAN_BLOCK_FLOATS", 200)
    rng = np.random.default_rng(4)
    if kind.startswith("random"):
        problems = [_planned(rng.uniform(-1, 1, 2), rng.uniform(1, 2), m=9 if rng.random() < 0.7 else 11)
                    for _ in range(300)]  # fmt: skip
        problems[7] = None
    else:
        problems = [_planned([a, b], 1.0) for a in np.linspace(-1, 1, 9) for b in np.linspace(-1, 1, 9)]
    ok = [i for i, p in enumerate(problems) if p is not None]
    F = features([problems[i] for i in ok])
    want: list = [None] * len(problems)
    for k, i in enumerate(ok):
        earlier = [(float(np.linalg.norm(F[j] - F[k])), ok[j]) for j in range(k) if problems[ok[j]].m == problems[i].m]
        if earlier:
            want[i] = min(earlier)[1]  # the smallest distance, then the smallest index
    assert plan_warm_starts(problems) == want
    if kind.startswith("grid"):
        assert sum(s is not None for s in want) == len(want) - 1


def test_warm_start_moves_the_neighbours_ends():
    a, b = lift(qf=[0.3, -0.4]), lift(q0=[1.2, 0.2], qf=[0.5, -0.1], tf=1.3)
    P = a.control_points(motionopt.solve(a).x)
    x = warm_start_x(b, P, a.q0, a.qf)
    Pb = b.control_points(x)
    np.testing.assert_allclose(Pb[-1], b.qf, atol=1e-15)
    # interior points keep the neighbour's shape: P_b − P_a is the linear blend of the end changes
    s = np.arange(b.m)[:, None] / (b.m - 1)
    blend = (1 - s) * (b.q0 - a.q0) + s * (b.qf - a.qf)
    np.testing.assert_allclose(Pb[b.free] - P[b.free], blend[b.free], atol=1e-14)


def test_warm_started_solve_many_equals_serial_with_the_same_seeds():
    problems = _problems()
    seeds = plan_warm_starts(problems)
    serial = []
    for p, s in zip(problems, seeds):
        x0 = None
        if s is not None:
            src = serial[s]
            x0 = warm_start_x(p, src.control_points(), src.problem.q0, src.problem.qf)
        serial.append(motionopt.solve(p, x0=x0))
    got = solve_many(_problems(), workers=2, warm_start="nearest")
    for a, b in zip(got, serial):
        _same(a, b)
    assert sum(r.nit for r in got[1:]) < sum(motionopt.solve(p).nit for p in problems[1:])


def test_worker_robot_is_the_process_memo_that_unpickling_uses(monkeypatch):
    from motionopt import robot as robot_module

    spec = read_problem_file(LIFT)
    before = worker_robot(spec)
    monkeypatch.setattr(robot_module, "_LOADED", {})  # as in a fresh worker process
    fresh = robot_module.load_robot_memoized(spec["robot"])
    assert fresh is not before and worker_robot(spec) is fresh  # one memo, not a second one beside it
    assert pickle.loads(pickle.dumps(before)) is fresh  # a robot sent to this process is that one too
    assert worker_robot({**spec, "lock": {"elbow": 0.1}}) is not fresh  # the locked joints are part of the key


def _die_on_index_5(task: Task):
    """A task function whose worker process is killed (SIGKILL) while it runs problem 5, which
    goes in the first chunk of several (16 problems, 4 tasks in flight)."""
    if task.index == 5:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def _die_once_on_index_5(task: Task):
    if task.index == 5 and task.attempt == 0:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


class _DeadlyPool(WorkerPool):
    """The local pool, its workers running ``fn`` on each task; records what was sent."""

    def __init__(self, fn, workers):
        super().__init__(workers)
        self.fn = fn
        self.sent: list[list[tuple[int, int]]] = []  # per submission: (index, attempt) of its tasks

    def submit(self, tasks):
        self.sent.append([(t.index, t.attempt) for t in tasks])
        return self.executor.submit(run_tasks, tasks, self.fn)


@pytest.mark.parametrize("fn, fails", [(_die_on_index_5, True), (_die_once_on_index_5, False)])
def test_a_killed_worker_is_retried_once_then_recorded(fn, fails):
    problems = _many_problems()
    tasks = [Task(i, p.spec(), {}) for i, p in enumerate(problems)]
    pool = _DeadlyPool(fn, 2)
    try:
        out = execute(tasks, pool)
    finally:
        pool.close()
    assert sorted(out) == list(range(len(problems)))
    for i, o in out.items():
        if i == 5 and fails:
            assert o.x is None and "died twice" in o.error
            continue
        assert o.error is None
        np.testing.assert_array_equal(o.x, motionopt.solve(problems[i]).x)
    first = next(c for c in pool.sent if (5, 0) in c)
    assert len(first) > 1  # it died inside a chunk of several problems
    for index, _ in first:  # ... and every problem of that chunk was retried alone
        assert [(index, 1)] in pool.sent
    assert [(5, 1)] in pool.sent


class _CallersDeadlyPool(WorkerPool):
    """A caller's process pool (not replaced when it breaks), its workers running ``fn``."""

    def __init__(self, fn):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        super().__init__(executor=ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")))
        self.fn = fn

    def submit(self, tasks):
        return self.executor.submit(run_tasks, tasks, self.fn)


def _die_on_index_0(task: Task):
    if task.index == 0:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def test_a_broken_callers_executor_records_every_problem_left_even_those_seeded_by_failures():
    problems = _problems()
    tasks = [Task(i, p.spec(), {}) for i, p in enumerate(problems)]
    seeds = [None] + list(range(len(problems) - 1))  # a chain: each problem waits for the one before
    pool = _CallersDeadlyPool(_die_on_index_0)
    try:
        out = execute(tasks, pool, seeds=seeds, warm_from=lambda i, seed: None)
    finally:
        pool.executor.shutdown(wait=False, cancel_futures=True)
    assert sorted(out) == list(range(len(problems)))  # none left waiting for a seed that failed
    assert all(o.x is None and "broke" in o.error for o in out.values())


def test_chunk_size_aims_at_task_seconds_and_keeps_every_slot_busy():
    assert chunk_size(40, 4, None) == 1  # no solve time known yet
    assert chunk_size(4, 4, 0.001) == 1  # no more ready problems than slots
    assert chunk_size(36, 4, 0.05) == 4  # 0.2 s / 50 ms
    assert chunk_size(36, 4, 0.001) == 9  # 200 wanted, 36 // 4 keeps a chunk for every slot
    assert chunk_size(1000, 4, 1e-4) == MAX_CHUNK
    assert chunk_size(1000, 4, 5.0) == 1  # long solves: one per task
    assert TASK_SECONDS / 0.05 == 4


class _RecordingExecutor(ThreadPoolExecutor):
    """An executor that is not the local pool (as a Dask client's is), recording the chunks."""

    def __init__(self):
        super().__init__(max_workers=1)
        self.chunks: list[list[int]] = []

    def submit(self, fn, tasks, *args):
        self.chunks.append([t.index for t in tasks])
        return super().submit(fn, tasks, *args)


def test_short_solves_go_in_chunks_with_the_serial_results():
    problems = _many_problems()
    serial = [motionopt.solve(p) for p in problems]
    with _RecordingExecutor() as executor:
        got = solve_many(_many_problems(), executor=executor)
    assert max(len(c) for c in executor.chunks) > 1
    assert sorted(i for c in executor.chunks for i in c) == list(range(len(problems)))  # each sent once
    for a, b in zip(got, serial, strict=True):
        _same(a, b)


@pytest.fixture(scope="module")
def dask_cluster():
    """A LocalCluster on 127.0.0.1: 2 worker processes, 1 thread each, closed after the module."""
    import distributed  # a dependency: a missing install must fail, not skip
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
        death_timeout=60,  # workers end on their own if this process dies without closing the cluster
    ) as cluster:
        yield cluster


def test_dask_local_cluster_gives_the_serial_results(dask_cluster):
    import distributed

    serial = [motionopt.solve(p) for p in _problems()]
    with distributed.Client(dask_cluster, timeout="60s") as client:
        got = solve_many(_problems(), executor=client.get_executor())
        pids = set(client.run(os.getpid).values())
    assert len(pids) == 2 and os.getpid() not in pids
    for a, b in zip(got, serial):
        _same(a, b)


def test_batch_command_on_a_dask_scheduler(dask_cluster, tmp_path):
    from helpers import run_motionopt

    from motionopt.batch.dataset import read_index

    batch = tmp_path / "b.toml"
    batch.write_text(f'problem = "{LIFT}"\n[[problems]]\nqf = [0.3, -0.4]\n[[problems]]\nqf = [-0.5, 0.6]\n')
    out = tmp_path / "out"
    r = run_motionopt("batch", batch, "-o", out, "--scheduler", dask_cluster.scheduler_address, "--quiet")
    assert r.returncode == 0, r.stderr
    index = read_index(out)
    assert list(index["status"]) == ["converged", "converged"]
    first = motionopt.solve(lift(qf=[0.3, -0.4]))
    second = lift(qf=[-0.5, 0.6])  # warm-started from the first (the default --warm-start nearest)
    ref = motionopt.solve(second, x0=warm_start_x(second, first.control_points(), first.problem.q0, first.problem.qf))
    got = [motionopt.load_result(out / "results" / f"{pid}.json") for pid in index["id"]]
    np.testing.assert_array_equal(got[0].x, first.x)
    np.testing.assert_array_equal(got[1].x, ref.x)
    bad = run_motionopt("batch", batch, "-o", tmp_path / "o2", "--scheduler", "tcp://127.0.0.1:9")
    assert bad.returncode == 2 and bad.stderr.startswith("motionopt: error: --scheduler tcp://127.0.0.1:9: cannot")
    assert bad.stderr.count("\n") == 1 and not (tmp_path / "o2").exists()


def test_execute_keeps_only_what_seeding_needs():
    """The run's own record of each outcome is its x and error (the whole outcome, with its sampled
    motion and multipliers, goes to on_outcome): a long batch does not hold every motion."""
    problems = _problems()[:3]
    tasks = [Task(i, p.spec(), {}, trajectory=True) for i, p in enumerate(problems)]
    full = []
    pool = WorkerPool(1)
    try:
        out = execute(tasks, pool, on_outcome=full.append)
    finally:
        pool.close()
    assert all(o.trajectory is not None and o.fields for o in full)
    assert all(o.trajectory is None and not o.fields and not o.history and o.x is not None for o in out.values())


def test_worker_undoes_a_small_malloc_trim_threshold():
    """Under MALLOC_TRIM_THRESHOLD_=65536 (what Dask's nanny gives its workers) glibc maps every
    allocation above 128 KiB anew; after the worker's set-up an 8 MB array comes from the heap."""
    import subprocess
    import sys

    code = """
import ctypes, numpy as np
from motionopt.batch.worker import init_worker
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                 "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = Info
def mapped_while_alive():
    a = np.ones(1 << 20)
    n = libc.mallinfo2().hblks
    del a
    return n - libc.mallinfo2().hblks
before = mapped_while_alive()
init_worker(ignore_sigint=False)
print(before, mapped_while_alive())
"""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1", "0"], out.stdout + out.stderr
