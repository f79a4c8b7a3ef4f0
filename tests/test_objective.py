"""The counted objective of a solve: where Newton or the trust region asks for the Hessian at every point where it
asked for the gradient, the gradient comes from the Hessian's kernel pass (∂τ with the
λ-contraction), not from a separate reverse-mode pass — with the same value.

Independent references: the numpy backend's gradient (forward-mode ∂τ, a different
formulation), and the reverse-mode gradient of the same backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionopt import dynamics, kernels, solve
from motionopt.problem_file import load_problem

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-10  # exact recursions on both sides: rounding only (observed ≤ 1e-14)


@pytest.fixture(scope="module")
def talos():
    return load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False)


def _numpy_gradient(problem, x):
    previous = dynamics.set_default_backend("numpy")
    try:
        return problem.evaluate(x).gradient
    finally:
        dynamics.set_default_backend(previous)


@pytest.mark.parametrize("hessian", ["exact", "gauss-newton"])
def test_prepared_gradient_equals_the_reverse_mode_one_and_the_numpy_one(hessian):
    problem = load_problem(ROOT / "robots" / "talos_arm_reach.toml", limits=False, hessian=hessian)
    x = problem.initial_guess() + np.random.default_rng(2).normal(0.0, 0.05, problem.size)
    plain = problem.evaluate(x)
    prepared = problem.evaluate(x)
    prepared.prepare_hessian()
    assert prepared.dynamics._dtau is not None  # ∂τ is there before the gradient is asked for
    scale = np.abs(plain.gradient).max()
    assert np.abs(prepared.gradient - plain.gradient).max() <= TOL * scale
    assert np.abs(prepared.gradient - _numpy_gradient(problem, x)).max() <= TOL * scale
    np.testing.assert_array_equal(prepared.hessian, plain.hessian)  # the same kernel calls, reused


@pytest.mark.parametrize("method", ["newton", "trust-region"])
def test_newton_takes_no_reverse_mode_pass_after_its_first_step(talos, monkeypatch, method):
    calls = []
    vjp = kernels.vjp

    def counted(*args, **kwargs):
        calls.append(1)
        return vjp(*args, **kwargs)

    monkeypatch.setattr(kernels, "vjp", counted)
    r = solve(talos, method, tol=1e-6)
    assert r.success and r.njev > 10
    assert len(calls) == 1  # the gradient at x0, before the first Hessian


def test_bfgs_keeps_the_reverse_mode_gradient(talos, monkeypatch):
    calls = []
    first = kernels.first_and_contraction
    monkeypatch.setattr(kernels, "first_and_contraction", lambda *a, **k: calls.append(1) or first(*a, **k))
    r = solve(talos, "bfgs", tol=1e-2)
    assert r.nit > 0 and calls == []  # BFGS never builds ∂τ or the contraction
