"""`motionopt batch`: batch files, the output folder, load_dataset, and nothing lost when a
worker or the whole run is killed (real subprocesses and signals)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from helpers import LIFT, ROOT, run_motionopt

from motionopt import MotionoptError, load_robot
from motionopt.batch.config import problem_id, read_batch
from motionopt.batch.dataset import load_dataset, read_index

N = 24  # problems of the subprocess batch: enough to kill it mid-way on a busy machine


def _batch_file(tmp: Path, body: str, name: str = "batch.toml") -> Path:
    path = tmp / name
    path.write_text(f'problem = "{LIFT}"\n{body}', encoding="utf-8")
    return path


RANDOM = f"samples = {N}\nseed = 3\n[vary]\nqf = {{ range = [[-1.0, 1.0], [-1.0, 1.0]] }}\ntf = [0.8, 1.6]\n"


# ----------------------------------------------------------------------------- batch files
def test_random_samples_are_seeded_and_inside_their_ranges(tmp_path):
    b = read_batch(_batch_file(tmp_path, RANDOM))
    assert len(b.items) == N and b.columns == ["qf[shoulder]", "qf[elbow]", "tf"]
    qf = np.array([it.table["qf"] for it in b.items])
    tf = np.array([it.table["tf"] for it in b.items])
    assert np.all(np.abs(qf) <= 1.0) and np.all((0.8 <= tf) & (tf <= 1.6))
    assert qf.std(axis=0).min() > 0.3  # spread over the range, not one value
    assert [it.id for it in read_batch(_batch_file(tmp_path, RANDOM)).items] == [it.id for it in b.items]
    other = read_batch(_batch_file(tmp_path, RANDOM.replace("seed = 3", "seed = 4")))
    assert not {it.id for it in other.items} & {it.id for it in b.items}


def test_limits_keep_a_margin(tmp_path):
    b = read_batch(_batch_file(tmp_path, "samples = 50\n[vary]\nqf = 'limits'\n"))
    robot = load_robot(str(ROOT / "robots" / "two_link_planar.urdf"))
    qf = np.array([it.table["qf"] for it in b.items])
    span = robot.upper - robot.lower
    assert np.all(qf >= robot.lower + 0.05 * span - 1e-12) and np.all(qf <= robot.upper - 0.05 * span + 1e-12)


def test_grid_values_and_explicit_list(tmp_path):
    body = (
        "kind = 'grid'\n[vary]\ntf = { range = [1.0, 2.0], points = 3 }\n"
        "qf = { joints = { elbow = [-0.5, 0.5] }, points = 2 }\n"
        "weights = { values = [[1.0, 1.0], [2.0, 1.0]] }\n"
        "[[problems]]\nqf = [0.25, 0.25]\ntf = 1.25\n"
    )
    b = read_batch(_batch_file(tmp_path, body))
    got = sorted((it.table["tf"], tuple(it.table["qf"]), tuple(it.table["weights"])) for it in b.items[:-1])
    want = sorted(
        (tf, (0.0, q2), w) for tf in (1.0, 1.5, 2.0) for q2 in (-0.5, 0.5) for w in ((1.0, 1.0), (2.0, 1.0))
    )  # shoulder stays at the base problem's qf[0] = 0
    assert got == want
    assert b.items[-1].table["qf"] == [0.25, 0.25] and b.items[-1].table["tf"] == 1.25


def test_ids_hash_the_problem_not_its_spelling():
    base = {"robot": "r.urdf", "q0": [1.0, 0.0], "qf": [0.0, 0.0], "tf": 2, "control_points": 9}
    same = {"tf": 2.0, "control_points": 9, "qf": [0, 0], "q0": [1, 0.0], "robot": "r.urdf", "solver": {"tol": 1}}
    assert problem_id(base) == problem_id(same)  # key order, int vs float, solver options: same problem
    assert problem_id(base) != problem_id({**base, "tf": 2.0000000001})
    assert len(problem_id(base)) == 12 and int(problem_id(base), 16) >= 0


@pytest.mark.parametrize(
    "body, message",
    [
        ("sample = 3\n[vary]\ntf = [1, 2]\n", "unknown field 'sample'; did you mean 'samples'"),
        ("samples = 3\n[vary]\ntff = [1, 2]\n", "unknown field 'tff'; did you mean 'tf'"),
        ("samples = 3\n[vary]\nqf = { range = [[-9.0, 0.0], [0.0, 0.1]] }\n", "outside its limits"),
        ("kind = 'grid'\n[vary]\ntf = [1, 2]\n", "a grid needs points"),
        ("samples = 3\n[vary]\nqf = { joints = { elbo = [0, 1] } }\n", "unknown joint 'elbo'; did you mean 'elbow'"),
        ("samples = 3\n[vary]\ntf = [2, 1]\n", "low > high"),
    ],
)
def test_bad_batch_files_name_the_field(tmp_path, body, message):
    with pytest.raises(MotionoptError, match=message.replace("[", r"\[").replace("(", r"\(")):
        read_batch(_batch_file(tmp_path, body))


def test_cli_bad_batch_is_one_line_exit_2_nothing_written(tmp_path):
    path = _batch_file(tmp_path, "samples = 3\n[vary]\ntff = [1, 2]\n")
    out = tmp_path / "out"
    r = run_motionopt("batch", path, "-o", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("motionopt: error: batch file") and "'tf'" in r.stderr


# ----------------------------------------------------------------------------- real runs
def test_an_infeasible_problem_lists_no_seed_and_its_progress_says_why(tmp_path):
    """The lifting arm (velocity limit 100 rad/s) cannot travel π/2 rad in 0.01 s: that problem is
    recorded as failed without running, so it lists no warm-start seed (the first problem, which
    the plan names, was never used) and its progress line names the failure, not J = nan."""
    base = (ROOT / LIFT).read_text(encoding="utf-8").replace("limits = false", "limits = true")
    urdf = ROOT / "robots" / "two_link_planar.urdf"
    (tmp_path / "base.toml").write_text(base.replace('"two_link_planar.urdf"', f'"{urdf}"'), encoding="utf-8")
    batch = tmp_path / "batch.toml"
    batch.write_text('problem = "base.toml"\n[[problems]]\ntf = 1.0\n[[problems]]\ntf = 0.01\n', encoding="utf-8")
    r = run_motionopt("batch", batch, "-o", tmp_path / "out", "--workers", "1")
    assert r.returncode == 1, r.stderr
    index = read_index(tmp_path / "out")
    assert list(index["status"]) == ["converged", "failed"] and index["iterations"][1] == 0
    assert index["message"][1].startswith("infeasible:")
    assert list(index["warm_start"]) == ["", ""]
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("batch: 2/2 (100%)") and last.endswith(", failed: infeasible") and "nan" not in r.stderr


def _popen(batch: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONIOENCODING="utf-8", OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "motionopt.cli", "batch", str(batch), "-o", str(out), "--workers", "2", *extra],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


def _wait_for_results(out: Path, count: int, proc: subprocess.Popen, timeout: float = 120) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = len(list((out / "results").glob("[!.]*.json"))) if (out / "results").is_dir() else 0
        if n >= count or proc.poll() is not None:
            return n
        time.sleep(0.01)
    raise AssertionError("the batch did not make progress")


def _children(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
    return kids


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the batch: every result, keyed by id."""
    tmp = tmp_path_factory.mktemp("ref")
    batch = _batch_file(tmp, RANDOM)
    r = run_motionopt("batch", batch, "-o", tmp / "out", "--workers", "2", "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"0 finished earlier, {N} solved and 0 failed now" in r.stdout
    return batch, tmp / "out"


def _complete_and_equal(out: Path, ref: Path) -> None:
    index, want = read_index(out), read_index(ref)
    assert len(index["id"]) == N and sorted(index["id"]) == sorted(want["id"])
    assert set(index["status"]) == {"converged"}
    assert len(list((out / "results").glob("[!.]*.json"))) == N and not list((out / "failed").iterdir())
    a, b = load_dataset(out, samples=11), load_dataset(ref, samples=11)
    order = np.argsort(a.index["id"]), np.argsort(b.index["id"])
    np.testing.assert_array_equal(a.control_points[order[0]], b.control_points[order[1]])


def test_killing_a_worker_loses_nothing(reference, tmp_path):
    batch, ref = reference
    out = tmp_path / "out"
    proc = _popen(batch, out, "--quiet")
    try:
        assert _wait_for_results(out, 3, proc) < N, "finished before a worker could be killed"
        workers = _children(proc.pid)
        assert len(workers) >= 2
        os.kill(workers[0], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr
    assert f"0 finished earlier, {N} solved and 0 failed now" in stdout  # each problem recorded once
    _complete_and_equal(out, ref)


def test_killing_the_run_then_rerunning_finishes_the_rest(reference, tmp_path):
    batch, ref = reference
    out = tmp_path / "out"
    proc = _popen(batch, out, "--quiet")
    try:
        assert _wait_for_results(out, 4, proc) < N, "finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its workers, with no chance to write anything
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    first = {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("[!.]*.json")}
    assert 0 < len(first) < N
    r = run_motionopt("batch", batch, "-o", out, "--workers", "2", "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{len(first)} finished earlier, {N - len(first)} solved and 0 failed now" in r.stdout
    assert {n: (out / "results" / n).stat().st_mtime_ns for n in first} == first  # not solved again
    assert not [p for p in (out / "results").iterdir() if p.name.startswith(".")]  # no stale temporaries
    _complete_and_equal(out, ref)


def test_ctrl_c_writes_the_index_and_exits_130(reference, tmp_path):
    batch, ref = reference
    out = tmp_path / "out"
    proc = _popen(batch, out)
    try:
        assert _wait_for_results(out, 3, proc) < N, "finished before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends: the whole process group
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout and "rerun the same command" in stdout and "Traceback" not in stderr
    index = read_index(out)
    files = {p.stem for p in (out / "results").glob("[!.]*.json")}
    assert set(index["id"]) == files and 0 < len(files) < N
    assert not _children(proc.pid)
    r = run_motionopt("batch", batch, "-o", out, "--workers", "2", "--quiet", timeout=300)
    assert r.returncode == 0 and f"{len(files)} finished earlier" in r.stdout
    _complete_and_equal(out, ref)


def test_another_batch_in_the_same_folder_is_refused(reference, tmp_path):
    batch, ref = reference
    r = run_motionopt("batch", batch, "-o", ref, "--warm-start", "none")
    assert r.returncode == 2 and "holds another batch" in r.stderr


def test_load_dataset_samples_the_motions(reference):
    _, ref = reference
    ds = load_dataset(ref, samples=21)
    n = len(ds)
    assert n == N and ds.q.shape == (n, 21, 2) and ds.control_points.shape == (n, 9, 2) and ds.t.shape == (n, 21)
    qf = np.stack([ds.index["qf[shoulder]"], ds.index["qf[elbow]"]], axis=1)
    np.testing.assert_allclose(ds.q[:, -1], qf, atol=1e-12)
    np.testing.assert_allclose(ds.q[:, 0], np.tile([np.pi / 2, 0.0], (n, 1)), atol=1e-12)
    np.testing.assert_allclose(ds.t[:, -1], ds.index["tf"], rtol=1e-15)
    np.testing.assert_allclose(ds.v[:, [0, -1]], 0.0, atol=1e-10)  # rest to rest
    robot = load_robot(str(ROOT / "robots" / "two_link_planar.urdf"))
    data = robot.model.createData()
    for k in (0, n // 2, n - 1):
        for j in (0, 7, 20):
            tau = pin.rnea(robot.model, data, ds.q[k, j], ds.v[k, j], ds.a[k, j])
            np.testing.assert_allclose(ds.tau[k, j], tau, rtol=1e-10, atol=1e-10)
    # J in the index is the quadrature of ½∫τᵀτ dt: check it against the sampled torques
    ds_fine = load_dataset(ref, samples=2001)
    J = [0.5 * np.trapezoid((ds_fine.tau[k] ** 2).sum(axis=1), ds_fine.t[k]) for k in range(3)]
    np.testing.assert_allclose(J, ds.index["J"][:3], rtol=1e-4)


def test_a_batch_writes_the_result_files_a_serial_solve_writes(tmp_path):
    """Each result file of a batch (the JSON and its NPZ) holds what ``solve(problem).save()``
    writes, times aside: the worker sends back every field of its result (a limited solve's active
    limits, limit use and multipliers) and the sampled motion, which the batch writes as they are."""
    from motionopt.batch.run import run_batch
    from motionopt.batch.worker import build_problem
    from motionopt.solvers import solve

    base = (ROOT / LIFT).read_text(encoding="utf-8").replace("limits = false", "")
    urdf = ROOT / "robots" / "two_link_planar.urdf"
    base = base.replace('"two_link_planar.urdf"', f'"{urdf}"') + "\n[limits.torque]\nshoulder = 16.0\nelbow = 6.0\n"
    (tmp_path / "base.toml").write_text(base, encoding="utf-8")
    batch_file = tmp_path / "batch.toml"
    batch_file.write_text('problem = "base.toml"\n[[problems]]\ntf = 1.0\n[[problems]]\ntf = 1.2\n', encoding="utf-8")
    batch = read_batch(batch_file)
    report = run_batch(batch, tmp_path / "out", workers=1, warm_start="none", quiet=True)
    assert report.solved == 2 and report.failed == 0
    for item in batch.items:
        got = tmp_path / "out" / "results" / f"{item.id}.json"
        want = tmp_path / "serial" / "results" / f"{item.id}.json"  # at the same depth: the same relative URDF path
        result = solve(build_problem(item.table), **batch.solver)
        want.parent.mkdir(parents=True, exist_ok=True)
        result.save(want)
        a, b = (json.loads(p.read_text(encoding="utf-8")) for p in (got, want))
        assert a["limits"]["active"] and a["limits"]["active"] == b["limits"]["active"]
        for doc in (a, b):
            doc.pop("time")
            doc["history"].pop("time")
        assert a == b
        with np.load(got.with_suffix(".npz")) as x, np.load(want.with_suffix(".npz")) as y:
            assert sorted(x.files) == sorted(y.files)
            for name in x.files:
                np.testing.assert_array_equal(x[name], y[name], err_msg=name)


def test_bad_input_in_one_listed_problem_is_recorded_and_the_others_run(tmp_path):
    """A [[problems]] entry with a tf that is not a number, a qf of the wrong length or a q0 that
    is not numbers fails alone, with the reason in the index (one line each, no traceback)."""
    batch = _batch_file(tmp_path, '[[problems]]\ntf = 1.0\n[[problems]]\ntf = "abc"\n'
                                  '[[problems]]\nqf = [0.1]\n[[problems]]\nq0 = [0.1, "x"]\n')  # fmt: skip
    r = run_motionopt("batch", batch, "-o", tmp_path / "out", "--workers", "1", "--quiet")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    index = read_index(tmp_path / "out")
    assert list(index["status"]) == ["converged", "failed", "failed", "failed"]
    assert "'tf'" in index["message"][1] and "qf" in index["message"][2] and "q0" in index["message"][3]
    assert np.isnan(index["tf"][1]) and np.isnan(index["qf[elbow]"][2]) and np.isnan(index["q0[shoulder]"][3])


def test_a_lost_executor_stops_the_batch_keeps_what_finished_and_a_rerun_does_the_rest(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from motionopt.batch.executor import ExecutorError
    from motionopt.batch.run import run_batch

    class LostAfterTwo(ThreadPoolExecutor):
        calls = 0

        def submit(self, fn, *args):
            LostAfterTwo.calls += 1
            return super().submit(fn if LostAfterTwo.calls <= 2 else _stream_closed, *args)

    batch = read_batch(_batch_file(tmp_path, "samples = 6\nseed = 1\n[vary]\ntf = [0.8, 1.6]\n"))
    out = tmp_path / "out"
    executor = LostAfterTwo(1)
    try:
        with pytest.raises(ExecutorError, match=r"^the executor failed \(OSError: Stream is closed\); the 2 "):
            run_batch(batch, out, executor=executor, warm_start="none", quiet=True)
    finally:
        executor.shutdown()
    assert len(list((out / "results").glob("*.json"))) == 2 and not list((out / "failed").iterdir())
    assert len(read_index(out)["id"]) == 2  # the index of what finished
    report = run_batch(batch, out, workers=1, warm_start="none", quiet=True)
    assert (report.skipped, report.solved, report.failed) == (2, 4, 0)


def _stream_closed(*args):
    raise OSError("Stream is closed")


def test_retry_failed_reruns_a_failure_and_drops_its_record(tmp_path):
    from motionopt.batch.dataset import write_failure
    from motionopt.batch.run import run_batch

    batch = read_batch(_batch_file(tmp_path, "[[problems]]\ntf = 1.0\n[[problems]]\ntf = 1.2\n"))
    out = tmp_path / "out"
    run_batch(batch, out, workers=1, warm_start="none", quiet=True)
    lost = batch.items[1]
    for suffix in (".json", ".npz"):
        (out / "results" / f"{lost.id}{suffix}").unlink()
    write_failure(out, lost.id, lost.table, "its worker process died twice (SIGKILL)")
    again = run_batch(batch, out, workers=1, warm_start="none", quiet=True)
    assert (again.skipped, again.solved) == (2, 0) and list(read_index(out)["status"]) == ["converged", "failed"]
    retried = run_batch(batch, out, workers=1, warm_start="none", quiet=True, retry_failed=True)
    assert (retried.skipped, retried.solved, retried.failed) == (1, 1, 0)
    assert list(read_index(out)["status"]) == ["converged", "converged"]
    assert not (out / "failed" / f"{lost.id}.json").exists()


_CLUSTER = """
import sys, time, distributed
if __name__ == "__main__":
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", death_timeout=30)
    print(cluster.scheduler_address, flush=True)
    time.sleep(300)
"""


def test_losing_the_dask_scheduler_mid_batch_is_one_line_and_keeps_what_finished(tmp_path):
    """The whole cluster is killed while the batch runs on it: the command ends with one line (no
    Dask log, no traceback) and exit 2, the finished results and their index are kept, nothing is
    recorded as failed, and a rerun on local workers does the rest."""
    script = tmp_path / "cluster.py"
    script.write_text(_CLUSTER, encoding="utf-8")
    cluster = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True, start_new_session=True)  # fmt: skip
    try:
        address = cluster.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), address
        batch = _batch_file(tmp_path, "samples = 300\nseed = 5\n[vary]\ntf = [0.8, 1.6]\n")
        out = tmp_path / "out"
        proc = _popen(batch, out, "--quiet", "--scheduler", address)
        try:
            assert _wait_for_results(out, 3, proc) < 300, "finished before the cluster could be killed"
            os.killpg(cluster.pid, signal.SIGKILL)
            _, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if cluster.poll() is None:
            os.killpg(cluster.pid, signal.SIGKILL)
        cluster.wait(timeout=30)
    assert proc.returncode == 2, stderr
    assert stderr.count("\n") == 1, stderr
    assert stderr.startswith(f"motionopt: error: --scheduler {address}: the executor "), stderr  # failed / refused
    assert "rerun the same command" in stderr
    done = len(list((out / "results").glob("[!.]*.json")))
    assert 3 <= done < 300 and len(read_index(out)["id"]) == done, (done, len(read_index(out)["id"]))
    assert not list((out / "failed").iterdir())
    r = run_motionopt("batch", batch, "-o", out, "--workers", "2", "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{done} finished earlier, {300 - done} solved and 0 failed now" in r.stdout
