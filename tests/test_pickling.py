"""Problems and results pickle, and a problem solved in a worker process gives exactly the
serial result: the robot travels as what it was loaded from and is reloaded in the worker."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import motionopt
from motionopt import MotionProblem, SolverOptions, load_problem, solve

ROBOTS = Path(__file__).resolve().parent.parent / "robots"


@pytest.fixture(scope="module")
def problems():
    lift = load_problem(ROBOTS / "two_link_lift.toml")
    talos = load_problem(ROBOTS / "talos_arm_reach.toml")
    return lift, talos


def test_problem_round_trips_through_pickle(problems):
    for p in problems:
        data = pickle.dumps(p)
        # the robot is pickled by reference: talos_arm's meshes alone pickle to tens of MB
        assert len(data) < 200_000
        q = pickle.loads(data)
        assert q.to_spec() == p.to_spec()
        x = p.initial_guess() + 0.01 * np.arange(p.size)
        assert q.cost(x) == p.cost(x)
        np.testing.assert_array_equal(q.gradient(x), p.gradient(x))


def test_spec_round_trip_rebuilds_the_same_problem(problems):
    for p in problems:
        q = MotionProblem.from_spec(p.to_spec(), robot=p.robot)
        x = p.initial_guess() - 0.02 * np.arange(p.size)
        np.testing.assert_array_equal(q.hessian(x), p.hessian(x))


def _solve_pair(args):
    problem, options = args
    return solve(problem, options)


def test_process_pool_solves_equal_the_serial_solves(problems):
    """Fresh interpreters ("spawn"): nothing is inherited, the robots are reloaded from disk."""
    lift, talos = problems
    jobs = [
        (lift, SolverOptions(method="newton", tol=1e-6)),
        (lift, SolverOptions(method="bfgs")),
        (lift, SolverOptions(method="hybrid", line_search="exact")),
        (talos, SolverOptions(method="newton")),
    ]
    serial = [solve(p, o) for p, o in jobs]
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        parallel = list(pool.map(_solve_pair, jobs))
    for s, r in zip(serial, parallel, strict=True):
        assert r.x.tobytes() == s.x.tobytes()  # bit for bit
        assert (r.nit, r.nfev, r.njev, r.nhev, r.status) == (s.nit, s.nfev, s.njev, s.nhev, s.status)
        assert r.fun == s.fun and r.history["fun"] == s.history["fun"]
        assert r.options == s.options
        # the returned problem works in this process (its robot reloaded, or this very one)
        np.testing.assert_array_equal(r.sample(7).tau, s.sample(7).tau)
    assert all(r.success for r in parallel)


def test_result_round_trips_through_pickle(problems):
    lift, _ = problems
    r = solve(lift, "newton")
    back = pickle.loads(pickle.dumps(r))
    assert isinstance(back, motionopt.SolveResult)
    assert back.x.tobytes() == r.x.tobytes()
    assert {k: back[k] for k in ("nit", "nfev", "message", "history", "options")} == {
        k: r[k] for k in ("nit", "nfev", "message", "history", "options")
    }
    np.testing.assert_array_equal(back.control_points(), r.control_points())
