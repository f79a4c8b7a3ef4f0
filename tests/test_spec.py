"""ProblemSpec and SolverOptions: checks at the door, round trips, and every default in one place."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from helpers import LIFT, lift

import motionopt
from motionopt import MotionoptError, MotionProblem, ProblemSpec, SolverOptions, compare, solve
from motionopt import spec as spec_module
from motionopt.problem_file import read_spec

PACKAGE = Path(motionopt.__file__).resolve().parent

NON_DEFAULT = {
    "robot": "two_link_planar.urdf",
    "q0": [1.0, -0.5],
    "qf": "neutral",
    "tf": 2.5,
    "control_points": 11,
    "degree": 4,
    "boundary": "position",
    "quadrature": 7,
    "weights": [2.0, 0.5],
    "initial": [[0.0, 1.0]] * 11,
    "lock": {"elbow": 0.25},
    "fixed_base": True,
    "allow_outside_limits": True,
    "hessian": "gauss-newton",
}


def test_problem_spec_round_trips_at_non_default_values():
    s = ProblemSpec.from_dict(NON_DEFAULT)
    assert s.to_dict() == NON_DEFAULT
    assert ProblemSpec.from_dict(s.to_dict()) == s
    assert s.lock == (("elbow", 0.25),) and s.q0 == (1.0, -0.5)
    hash(s)  # frozen and hashable: usable as a key
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.tf = 1.0  # type: ignore[misc]
    v = dataclasses.replace(s, tf=1.0)
    assert v.tf == 1.0 and s.tf == 2.5 and v.to_dict() == {**NON_DEFAULT, "tf": 1.0}


def test_problem_spec_defaults_are_the_documented_ones():
    s = ProblemSpec.from_dict({"robot": "ur5", "q0": "neutral", "qf": "neutral", "tf": 1})
    # the README's problem-file defaults
    assert (s.control_points, s.degree, s.boundary, s.quadrature, s.initial, s.hessian) == (
        9,
        3,
        "rest",
        10,
        "linear",
        "exact",
    )
    assert s.weights is None and s.lock == () and not s.fixed_base and not s.allow_outside_limits


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"q0": "neutral", "qf": "neutral", "tf": 1}, "required field 'robot' is missing"),
        ({"robot": "ur5", "q0": "up", "qf": "neutral", "tf": 1}, "'q0' must be a list of numbers or \"neutral\""),
        ({"robot": "ur5", "q0": "neutral", "qf": "neutral", "tf": 1, "boundry": "rest"}, "did you mean 'boundary'"),
        ({"robot": "ur5", "q0": "neutral", "qf": "neutral", "tf": 1, "boundary": "rst"}, "did you mean 'rest'"),
        ({"robot": "ur5", "q0": "neutral", "qf": "neutral", "tf": "1"}, "field 'tf' must be a duration"),
    ],
)
def test_problem_spec_names_the_field(table, needle):
    with pytest.raises(MotionoptError, match=r"^here: ") as e:
        ProblemSpec.from_dict(table, where="here")
    assert needle in str(e.value)


def test_solver_options_check_and_suggest():
    o = SolverOptions.from_dict({"method": "bfgs", "tol": 1e-6, "max_iter": 7, "line_search": "exact"})
    assert o == SolverOptions("bfgs", 1e-6, 7, "exact") and SolverOptions.from_dict(o.to_dict()) == o
    assert SolverOptions().iteration_cap == 200 and SolverOptions(method="steepest").iteration_cap == 5000
    assert SolverOptions(method="bfgs").iteration_cap == 1000 and o.iteration_cap == 7
    for table, needle in [
        ({"method": "newtn"}, "unknown method 'newtn'; did you mean 'newton'?"),
        ({"metod": "bfgs"}, "unknown field 'metod'; did you mean 'method'"),
        ({"line_search": "wolf"}, "did you mean 'wolfe'?"),
        ({"tol": -1.0}, "'tol' must be a positive number"),
        ({"tol": True}, "'tol' must be a positive number"),
        ({"max_iter": -2}, "'max_iter' must be a non-negative integer"),
        ({"switch_ratio": 2.0}, "'switch_ratio' must be a number between 0 and 1"),
    ]:
        with pytest.raises(MotionoptError) as e:
            SolverOptions.from_dict(table, where="problem file p.toml [solver]")
        assert str(e.value).startswith("problem file p.toml [solver]: ") and needle in str(e.value), str(e.value)
    with pytest.raises(MotionoptError, match="unknown solver option 'tl'; did you mean 'tol'"):
        SolverOptions().replace(tl=1.0)


def test_solve_takes_options_or_keywords_alike():
    p = lift()
    a = solve(p, SolverOptions(method="hybrid", tol=1e-5, line_search="exact"))
    b = solve(p, method="hybrid", tol=1e-5, line_search="exact")
    c = solve(p, "hybrid", tol=1e-5, line_search="exact")
    for r in (b, c):
        assert r.x.tobytes() == a.x.tobytes() and r.nit == a.nit and r.options == a.options
    assert a.options == SolverOptions("hybrid", 1e-5, None, "exact") and a.tol == 1e-5
    # an override on top of options
    d = solve(p, SolverOptions(method="bfgs", max_iter=500), max_iter=4)
    assert d.nit == 4 and d.method == "bfgs"


def test_compare_runs_every_method_with_the_same_options():
    p = lift()
    results = compare(p, ["newton", "steepest"], SolverOptions(tol=1e-6, line_search="exact"))
    assert [r.options.method for r in results.values()] == ["newton", "steepest"]
    assert all(r.tol == 1e-6 and r.line_search == "exact" for r in results.values())
    assert results["newton"].grad_norm < 1e-6
    assert results["steepest"].nit == 1000  # the study's cap for steepest descent


def test_problem_from_spec_and_back():
    spec, options = read_spec(LIFT)
    assert options == SolverOptions(method="trust-region")  # the file's [solver] table
    p = MotionProblem.from_spec(dataclasses.replace(spec, tf=2.0, weights=(1.0, 3.0), boundary="position"))
    assert p.tf == 2.0 and p.boundary == "position" and p.weights.tolist() == [1.0, 3.0]
    back = p.to_spec()
    q = MotionProblem.from_spec(back, robot=p.robot)
    assert q.to_spec() == back
    x = p.initial_guess() + 0.03
    assert q.cost(x) == p.cost(x)


def test_evaluate_shares_one_pass_and_matches_the_separate_calls():
    p = lift()
    x = p.initial_guess() - 0.07
    e = p.evaluate(x)
    assert e.cost == p.cost(x)
    np.testing.assert_array_equal(e.gradient, p.gradient(x))
    np.testing.assert_array_equal(e.hessian, p.hessian(x))
    assert e.dynamics is e.dynamics  # computed once
    # J = ½ Σ w τᵀ W τ from the evaluation's own dynamics
    tau = e.dynamics.tau
    assert e.cost == pytest.approx(0.5 * np.sum(p.basis.node_weights[:, None] * tau**2), rel=1e-14)


# --------------------------------------------------------------------------- defaults once
def _scanned_defaults() -> set:
    s = spec_module
    values = {s.CONTROL_POINTS, s.QUADRATURE, s.BOUNDARY, s.INITIAL, s.HESSIAN, s.METHOD, s.TOL, s.LINE_SEARCH}
    values |= {s.SWITCH_RATIO, s.NPZ_RATE, s.SAMPLES, s.LIMIT_CHECK_SAMPLES, s.CHECK_SAMPLES, s.WOLFE_C1, s.WOLFE_C2}
    values |= {s.WOLFE_C2_STEEPEST, *s.DEFAULT_MAX_ITER.values(), *s.STUDY_MAX_ITER.values()}
    values |= {s.BATCH_WARM_START, s.LIMIT_MARGIN, s.DATASET_SAMPLES, s.EXPORT_RATE, s.SWEEP_OUT_DIR}
    values |= {s.RTOL, s.MAX_RADIUS, s.COARSE_RTOL, s.TR_ACCEPT, s.TR_GROW, s.SAME_MINIMUM_J}
    return values


def literal_defaults(root: Path) -> list[str]:
    """Defaults written as literals outside spec.py that equal one of spec.py's defaults:
    function parameters, dataclass fields, argparse ``default=``, and literal lists of the
    method / line-search / boundary / Hessian names."""
    values = _scanned_defaults()
    choices = [set(c) for c in (spec_module.METHODS, spec_module.PAPER_METHODS, spec_module.LINE_SEARCHES)]
    choices += [set(spec_module.BOUNDARIES), set(spec_module.STOPPING_RULES)]
    choices.append(set(spec_module.HESSIANS))
    found = []
    for path in sorted(root.rglob("*.py")):
        if path.name == "spec.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            candidates = []
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                candidates = [d for d in node.args.defaults + node.args.kw_defaults if d is not None]
            elif isinstance(node, ast.ClassDef):
                candidates = [b.value for b in node.body if isinstance(b, ast.AnnAssign) and b.value is not None]
            elif isinstance(node, ast.Call):
                candidates = [k.value for k in node.keywords if k.arg == "default"]
            elif isinstance(node, (ast.List, ast.Tuple)) and node.elts:
                if all(isinstance(e, ast.Constant) for e in node.elts) and {e.value for e in node.elts} in choices:
                    found.append(f"{path.relative_to(root)}:{node.lineno} {ast.unparse(node)}")
            for c in candidates:
                if isinstance(c, ast.Constant) and not isinstance(c.value, bool) and c.value in values:
                    found.append(f"{path.relative_to(root)}:{c.lineno} {c.value!r}")
    return found


def test_every_default_is_defined_once_in_spec():
    assert literal_defaults(PACKAGE) == []


def test_the_defaults_scan_finds_a_copy(tmp_path):
    (tmp_path / "m.py").write_text(
        "import argparse\ndef solve(tol=1e-2):\n    pass\np = argparse.ArgumentParser()\n"
        'p.add_argument("--method", default="trust-region", choices=["newton", "bfgs", "steepest", "hybrid"])\n'
    )
    assert len(literal_defaults(tmp_path)) == 3
