"""The compiled kernels (motionopt.kernels) against Pinocchio and the numpy reference.

Independent references: ``pin.rnea`` and ``pin.computeRNEADerivatives`` (outputs copied,
M symmetrized, armature included by Pinocchio), central differences of Pinocchio's first
derivatives for second order (helpers of test_dynamics), and the readable numpy
recursions of motionopt.dynamics, which are a different formulation (body frames,
forward mode) of the same quantities. Error measure: test_dynamics.rel_err.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import tempfile
import types
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_dynamics import TOL_FD, TOL_FD_EXACT, PinRef, fd_second_batch, make_states, rel_err

from motionopt import MotionoptError, load_robot, solve
from motionopt import dynamics as ref
from motionopt import kernels as K  # noqa: N812
from motionopt.kernels import cache as kcache
from motionopt.problem_file import load_problem

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = {
    "two_link": (str(ROOT / "robots" / "two_link_planar.urdf"), None),
    "ur5": ("ur5", None),
    "talos_arm": ("talos_arm", None),  # armature on six joints
    "panda_locked": ("panda", {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}),
    "panda": ("panda", None),  # a tree (two fingers) with prismatic joints, one on an unaligned axis
    "finger_edu": ("finger_edu", None),  # revolute joint about an unaligned axis
}
NAMES = list(ROBOTS)
# Both sides are exact recursions (world frame here, body frames or Pinocchio's there):
# only rounding separates them, observed ≤ 1e-14 relative.
TOL = 1e-10


@cache
def loaded(name: str):
    source, lock = ROBOTS[name]
    robot = load_robot(source, lock=lock)
    return robot, robot.recursion_model


@pytest.fixture(scope="module", params=NAMES)
def case(request):
    robot, model = loaded(request.param)
    q, v, a = make_states(robot, seed=10 + NAMES.index(request.param), N=5)
    lam = np.random.default_rng(3).normal(0.0, 10.0, q.shape)
    return types.SimpleNamespace(robot=robot, model=model, q=q, v=v, a=a, lam=lam, pin=PinRef(robot))


def test_robot_set_covers_trees_prismatic_and_armature() -> None:
    """The cases above really contain what they are meant to exercise."""
    panda, _ = loaded("panda")
    parents = panda.recursion_model.parents
    assert (~panda.revolute).sum() == 2 and len(set(parents.tolist())) < panda.nv
    assert loaded("panda_locked")[0].nv == panda.nv - 2
    assert np.any(loaded("talos_arm")[1].armature > 0)


def test_rnea(case) -> None:
    tau = K.rnea(case.model, case.q, case.v, case.a)
    assert rel_err(tau, case.pin.rnea_batch(case.q, case.v, case.a)) < TOL
    assert rel_err(tau, ref.rnea(case.robot, case.q, case.v, case.a)) < TOL


def test_first_derivatives(case) -> None:
    n = case.robot.nv
    tau, d = K.first_derivatives(case.model, case.q, case.v, case.a)
    dq, dv, M = case.pin.first_batch(case.q, case.v, case.a)
    for got, want in ((d[..., :n], dq), (d[..., n : 2 * n], dv), (d[..., 2 * n :], M)):
        assert rel_err(got, want) < TOL
    assert rel_err(d, ref.DynamicsEvaluation(case.robot, case.q, case.v, case.a).dtau) < TOL
    assert rel_err(tau, case.pin.rnea_batch(case.q, case.v, case.a)) < TOL


def test_vjp(case) -> None:
    dq, dv, M = case.pin.first_batch(case.q, case.v, case.a)
    want = np.einsum("ki,kij->kj", case.lam, np.concatenate((dq, dv, M), axis=2))
    tau, g = K.vjp(case.model, case.q, case.v, case.a, case.lam)
    assert rel_err(g, want) < TOL
    assert rel_err(tau, case.pin.rnea_batch(case.q, case.v, case.a)) < TOL


def test_weighted_vjp(case) -> None:
    rng = np.random.default_rng(4)
    weights, node_weights = rng.uniform(0.5, 2.0, case.robot.nv), rng.uniform(0.0, 1.0, len(case.q))
    _, lam, g = K.weighted_vjp(case.model, case.q, case.v, case.a, weights, node_weights)
    want_tau = case.pin.rnea_batch(case.q, case.v, case.a)
    want_lam = node_weights[:, None] * weights * want_tau
    dq, dv, M = case.pin.first_batch(case.q, case.v, case.a)
    assert rel_err(lam, want_lam) < TOL
    assert rel_err(g, np.einsum("ki,kij->kj", want_lam, np.concatenate((dq, dv, M), axis=2))) < TOL


def _fd_contracted(case) -> dict[str, np.ndarray]:
    fd = fd_second_batch(case.pin, case.q, case.v, case.a)
    return {k: np.einsum("ki,kijl->kjl", case.lam, x) for k, x in fd.items()}


def test_contraction(case) -> None:
    got = K.contraction(case.model, case.q, case.v, case.a, case.lam)
    numpy_ref = ref.rnea_second_order_contraction(case.robot, case.q, case.v, case.a, case.lam)
    for x, y in zip(got, (numpy_ref.qq, numpy_ref.vv, numpy_ref.qv, numpy_ref.aq), strict=True):
        assert rel_err(x, y) < TOL
    fd = _fd_contracted(case)
    qq, vv, qv, aq = got
    assert rel_err(qq, fd["qq"]) < TOL_FD
    assert rel_err(vv, fd["vv"]) < TOL_FD_EXACT
    assert rel_err(qv, fd["qv"]) < TOL_FD_EXACT
    assert rel_err(qv, fd["qv_alt"]) < TOL_FD
    assert rel_err(aq, fd["aq"]) < TOL_FD
    assert rel_err(aq, fd["aq_alt"]) < TOL_FD_EXACT


def test_first_and_contraction_in_one_pass(case) -> None:
    d, *blocks = K.first_and_contraction(case.model, case.q, case.v, case.a, case.lam)
    dq, dv, M = case.pin.first_batch(case.q, case.v, case.a)
    assert rel_err(d, np.concatenate((dq, dv, M), axis=2)) < TOL
    numpy_ref = ref.rnea_second_order_contraction(case.robot, case.q, case.v, case.a, case.lam)
    for x, y in zip(blocks, (numpy_ref.qq, numpy_ref.vv, numpy_ref.qv, numpy_ref.aq), strict=True):
        assert rel_err(x, y) < TOL


def test_full_second_order(case) -> None:
    got = K.second_derivatives(case.model, case.q, case.v, case.a)
    for x, y in zip(got, ref.rnea_second_order_derivatives(case.robot, case.q, case.v, case.a), strict=True):
        assert rel_err(x, y) < TOL
    fd = fd_second_batch(case.pin, case.q, case.v, case.a)
    qq, vv, qv, aq = got
    assert rel_err(qq, fd["qq"]) < TOL_FD
    assert rel_err(vv, fd["vv"]) < TOL_FD_EXACT
    assert rel_err(qv, fd["qv_alt"]) < TOL_FD
    assert rel_err(aq, fd["aq"]) < TOL_FD


@pytest.mark.parametrize("name", ["ur5", "panda", "finger_edu"])
def test_base_acceleration_with_angular_part(name: str) -> None:
    """gravity = any spatial motion; Pinocchio's derivatives refuse an angular part, so the
    reference mounts the robot on an accelerating free-flyer (test_dynamics.PinRef)."""
    rng = np.random.default_rng(20 + NAMES.index(name))
    g = pin.Motion(rng.normal(0.0, 10.0, 3), rng.normal(0.0, 5.0, 3))
    robot = loaded(name)[0].with_gravity(g)
    model = robot.recursion_model
    q, v, a = make_states(robot, seed=30, N=3)
    lam = rng.normal(0.0, 10.0, q.shape)
    emulated = PinRef(robot, base_acc=-g.vector)
    assert rel_err(K.rnea(model, q, v, a), PinRef(robot).rnea_batch(q, v, a)) < TOL
    _, d = K.first_derivatives(model, q, v, a)
    assert rel_err(d, np.concatenate(emulated.first_batch(q, v, a), axis=2)) < TOL
    c = ref.rnea_second_order_contraction(robot, q, v, a, lam)
    for x, y in zip(K.contraction(model, q, v, a, lam), (c.qq, c.vv, c.qv, c.aq), strict=True):
        assert rel_err(x, y) < TOL
    # the override argument gives the same as the model's own gravity, and gravity matters
    plain = loaded(name)[0].recursion_model
    assert rel_err(K.rnea(plain, q, v, a, gravity=g.vector), K.rnea(model, q, v, a)) < TOL
    assert rel_err(K.rnea(plain, q, v, a), PinRef(robot).rnea_batch(q, v, a)) > 1e-3


def test_many_samples_and_one_sample() -> None:
    robot, model = loaded("ur5")
    q, v, a = make_states(robot, seed=5, N=300)
    assert rel_err(K.first_derivatives(model, q, v, a)[1], ref.DynamicsEvaluation(robot, q, v, a).dtau) < TOL
    tau = K.rnea(model, q[7], v[7], a[7])
    assert tau.shape == (1, robot.nv)
    assert rel_err(tau, PinRef(robot).rnea_batch(q[7:8], v[7:8], a[7:8])) < TOL


# ------------------------------------------------------------------ compile cache and notice


def test_compile_notice_is_one_line_once(monkeypatch, capsys) -> None:
    monkeypatch.setitem(kcache._state, "ready", False)
    monkeypatch.setattr(kcache, "cache_is_warm", lambda: False)
    kcache.ensure_compiled()
    kcache.ensure_compiled()
    err = capsys.readouterr().err.splitlines()
    assert err == [f"motionopt: compiling dynamics kernels (once, ~{kcache.COMPILE_SECONDS} s)…"]
    monkeypatch.setitem(kcache._state, "ready", False)
    monkeypatch.setattr(kcache, "cache_is_warm", lambda: True)
    kcache.ensure_compiled()
    assert capsys.readouterr().err == ""


def test_load_all_loads_every_kernel_once_even_after_a_lazy_start(monkeypatch) -> None:
    """A process that made the kernels ready lazily (warm cache, nothing loaded) still loads them
    all when asked (as before forking workers), once; a plain call then loads nothing."""
    calls = []
    monkeypatch.setattr(kcache, "_call_all", lambda: calls.append(1))
    monkeypatch.setattr(kcache, "cache_is_warm", lambda: True)
    for key, value in (("ready", False), ("loaded", False), ("compiled", False)):
        monkeypatch.setitem(kcache._state, key, value)
    kcache.ensure_compiled()
    assert calls == [] and kcache.status()["ready"] and not kcache.status()["loaded"]
    kcache.ensure_compiled(load_all=True)
    kcache.ensure_compiled(load_all=True)
    kcache.ensure_compiled()
    assert calls == [1] and kcache.status()["loaded"]


def test_cache_is_warm_after_compiling() -> None:
    kcache.ensure_compiled(load_all=True)
    assert kcache.cache_is_warm()


def test_wrappers_call_the_one_compiled_signature() -> None:
    """Every public wrapper, fed the (read-only) arrays of a real RecursionModel and read-only,
    strided or integer states, calls its kernel with the signature ensure_compiled builds:
    no kernel compiles a second time on its first real call."""
    kcache.ensure_compiled(load_all=True)
    before = {k.__name__: list(k.signatures) for k in kcache.kernels()}
    assert all(len(sig) == 1 for sig in before.values()), before
    robot, model = loaded("talos_arm")
    assert not model.mass.flags.writeable  # the case that matters: the model is immutable
    q, v, a = make_states(robot, seed=7, N=6)
    q.flags.writeable = False
    v = np.asfortranarray(np.tile(v, (1, 2))[:, ::2])  # strided, not C-contiguous
    lam = np.ones(q.shape, dtype=np.int64)
    K.rnea(model, q, v, a)
    K.rnea(model, q, v, a, gravity=np.zeros(6))
    _, dtau = K.first_derivatives(model, q, v, a)
    K.vjp(model, q, v, a, lam)
    K.weighted_vjp(model, q, v, a, np.ones(robot.nv), np.ones(len(q)))
    K.contraction(model, q, v, a, lam)
    blocks = K.first_and_contraction(model, q, v, a, lam)[1:]
    K.second_derivatives(model, q, v, a)
    beta = np.ones((3, len(q), 4))
    beta.flags.writeable = False
    for b in (None, blocks):
        K.banded_hessian(dtau, beta, np.ones(len(q)), np.ones(robot.nv), b, m=len(q) + 3, quadrature=1)
    after = {k.__name__: list(k.signatures) for k in kcache.kernels()}
    assert after == before


_READ_ONLY_SCRIPT = """
import numpy as np
from motionopt.kernels.first_order import rnea_kernel
from motionopt.kernels.cache import _dummy_model
x = np.zeros((1, 1))
rnea_kernel(*_dummy_model(), x, x, x)
st = rnea_kernel.stats
print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))
"""


def test_read_only_installation_caches_in_the_user_cache_dir() -> None:
    """A copy of the package in a read-only directory compiles into $XDG_CACHE_HOME once,
    and the next process loads from there. Root ignores permission bits, so as root the
    processes run as the unprivileged user ``nobody``."""
    as_root = os.geteuid() == 0
    prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] if as_root else []
    top = Path(tempfile.mkdtemp(prefix="motionopt-ro-"))
    site, user_cache = top / "site", top / "cache"
    shutil.copytree(ROOT / "motionopt", site / "motionopt", ignore=shutil.ignore_patterns("__pycache__"))
    user_cache.mkdir()
    read_only = stat.S_IRUSR | stat.S_IXUSR | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH
    for p in [site, *site.rglob("*")]:
        p.chmod(read_only)
    top.chmod(0o755)
    user_cache.chmod(0o777)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env |= {"PYTHONPATH": str(site), "XDG_CACHE_HOME": str(user_cache), "HOME": str(top)}
    env["PYTHONDONTWRITEBYTECODE"] = "1"

    def run() -> list[str]:
        out = subprocess.run(
            [*prefix, sys.executable, "-c", _READ_ONLY_SCRIPT],
            env=env,
            cwd=top,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    try:
        assert run() == ["0", "1"]  # compiled (a miss)
        assert not list(site.rglob("*.nbi")), "wrote into the read-only package"
        assert list(user_cache.rglob("*.nbi")), "no cache index in the user cache dir"
        assert run() == ["1", "0"]  # loaded (a hit)
    finally:
        for p in [site, *site.rglob("*")]:
            p.chmod(0o755)
        shutil.rmtree(top, ignore_errors=True)


# ------------------------------------------------------------------ the backend in dynamics and solves


@pytest.mark.parametrize("name", ["talos_arm", "panda"])
def test_dynamics_backends_agree(name: str) -> None:
    robot, _ = loaded(name)
    q, v, a = make_states(robot, seed=40, N=4)
    lam = np.random.default_rng(5).normal(0.0, 10.0, q.shape)
    fast = {"backend": "numba"}
    slow = {"backend": "numpy"}
    assert rel_err(ref.rnea(robot, q, v, a, **fast), ref.rnea(robot, q, v, a, **slow)) < TOL
    for x, y in zip(ref.rnea_derivatives(robot, q, v, a, **fast), ref.rnea_derivatives(robot, q, v, a, **slow)):
        assert rel_err(x, y) < TOL
    full_fast = ref.rnea_second_order_derivatives(robot, q, v, a, **fast)
    for x, y in zip(full_fast, ref.rnea_second_order_derivatives(robot, q, v, a, **slow), strict=True):
        assert rel_err(x, y) < TOL
    c1 = ref.rnea_second_order_contraction(robot, q, v, a, lam, **fast)
    c0 = ref.rnea_second_order_contraction(robot, q, v, a, lam, **slow)
    for k in ("qq", "vv", "qv", "aq"):
        assert rel_err(getattr(c1, k), getattr(c0, k)) < TOL
    e1, e0 = ref.DynamicsEvaluation(robot, q, v, a, **fast), ref.DynamicsEvaluation(robot, q, v, a, **slow)
    assert rel_err(e1.vjp(lam), e0.vjp(lam)) < TOL
    assert rel_err(e1.vjp(lam), np.einsum("ki,kij->kj", lam, e0.dtau)) < TOL
    # single sample keeps its shape
    assert ref.rnea(robot, q[0], v[0], a[0], **fast).shape == (robot.nv,)


def test_backend_choice() -> None:
    assert ref.default_backend() == "numba"
    with pytest.raises(MotionoptError, match="backend must be one of numba, numpy, got 'fortran'"):
        ref.rnea(loaded("ur5")[0], np.zeros(6), np.zeros(6), np.zeros(6), backend="fortran")
    previous = ref.set_default_backend("numpy")
    try:
        assert ref.DynamicsEvaluation(loaded("ur5")[0], np.zeros(6), np.zeros(6), np.zeros(6)).backend == "numpy"
    finally:
        ref.set_default_backend(previous)


@pytest.mark.parametrize("hessian", ["exact", "gauss-newton"])
def test_problem_derivatives_agree_between_backends(hessian: str) -> None:
    weights = [1.0, 2.0, 0.5, 3.0, 1.5, 0.7, 2.5]  # W ≠ 1, so a dropped weight shows
    problem = load_problem(ROOT / "robots" / "talos_arm_reach.toml", hessian=hessian, weights=weights)
    x = problem.initial_guess() + np.random.default_rng(6).normal(0.0, 0.05, problem.size)
    out = {}
    for backend in ref.BACKENDS:
        previous = ref.set_default_backend(backend)
        try:
            e = problem.evaluate(x)
            out[backend] = (e.cost, e.gradient, e.hessian)
        finally:
            ref.set_default_backend(previous)
    (J1, g1, H1), (J0, g0, H0) = out["numba"], out["numpy"]
    assert abs(J1 - J0) <= TOL * abs(J0)
    assert np.abs(g1 - g0).max() <= TOL * np.abs(g0).max()
    assert np.abs(H1 - H0).max() <= TOL * np.abs(H0).max()


@pytest.mark.parametrize("problem_file", ["two_link_lift.toml", "talos_arm_reach.toml"])
@pytest.mark.parametrize(("method", "tol"), [("newton", 1e-6), ("hybrid", 1e-2), ("bfgs", 1e-2)])
def test_solves_take_the_same_iterations_with_either_backend(problem_file: str, method: str, tol: float) -> None:
    """Newton to a tight tolerance; BFGS (and the hybrid's BFGS phase) at the paper's 1e-2: over
    its ~80 iterations to 1e-6 the last-bit differences of the two backends (≤ 3e-16 relative in
    J, ∇J) grow into a different path (observed: 85 against 84 iterations on the lift)."""
    problem = load_problem(ROOT / "robots" / problem_file, limits=False)  # the paper's unconstrained problem
    results = {}
    for backend in ref.BACKENDS:
        previous = ref.set_default_backend(backend)
        try:
            results[backend] = solve(problem, method=method, tol=tol, max_iter=300)
        finally:
            ref.set_default_backend(previous)
    fast, slow = results["numba"], results["numpy"]
    assert fast.nit == slow.nit
    # a line search may take one trial step more or less on a last-bit difference (seen: 56 vs 57 J evaluations)
    for got, want in ((fast.nfev, slow.nfev), (fast.njev, slow.njev), (fast.nhev, slow.nhev)):
        assert abs(got - want) <= 2, (fast.nfev, fast.njev, fast.nhev, slow.nfev, slow.njev, slow.nhev)
    assert fast.status == slow.status
    assert abs(fast.fun - slow.fun) <= 1e-9 * abs(slow.fun)


def test_a_signal_during_a_kernel_call_raises_the_handlers_exception() -> None:
    """numba reports an exception raised by a signal handler while it boxes results as a
    SystemError chained to it; the wrappers re-raise the handler's exception (e.g. Ctrl-C)."""

    def interrupted_kernel(*_args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher returned a result with an exception set") from exc

    def interrupted_while_unpickling(*_args):  # as seen in CI: the handler ran in numba's _numba_unpickle
        try:
            interrupted_kernel()
        except SystemError as exc:
            raise SystemError("CPUDispatcher returned a result with an exception set") from exc

    with pytest.raises(KeyboardInterrupt):
        K._call(interrupted_kernel)
    with pytest.raises(KeyboardInterrupt):
        K._call(interrupted_while_unpickling)
    with pytest.raises(SystemError):  # a SystemError of its own stays one
        K._call(lambda: (_ for _ in ()).throw(SystemError("other")))
