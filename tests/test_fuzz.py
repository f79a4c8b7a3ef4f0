"""Property tests (hypothesis).

1. Random problem files — valid ones, broken ones (fields dropped, values of any type,
   unknown keys, random strings, TOML garbage) — run through the command line
   *in-process* (``motionopt.cli.main``): the exit code is always 0, 1 or 2, no
   exception escapes ``main``, a failure prints exactly one ``motionopt: error:`` line
   (besides one-line warnings) and a success writes its result file. ``capfd`` is used
   rather than ``capsys``: it also sees what C++ code (urdfdom, Pinocchio) writes
   straight to file descriptor 2, which would break the one-line rule just as well.
2. Random states of every shipped robot: ``motionopt.rnea`` and ``rnea_derivatives``
   are finite and agree with Pinocchio (τ to 1e-10, first derivatives to 1e-9, relative
   to max(1, max|reference|) per sample).
"""

from __future__ import annotations

import json
import math
import re
import tempfile
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from motionopt import load_robot, rnea, rnea_derivatives
from motionopt.cli import main
from motionopt.problem_file import FIELDS, SOLVER_FIELDS

ROOT = Path(__file__).resolve().parents[1]
URDF = str(ROOT / "robots" / "two_link_planar.urdf")
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# --------------------------------------------------------------------------- problem files
BASE = {
    "robot": URDF,
    "q0": [1.5707963267948966, 0.0],
    "qf": [0.0, 0.0],
    "tf": 1.0,
    "control_points": 9,
    "degree": 3,
    "boundary": "rest",
    "quadrature": 10,
    "weights": [1.0, 1.0],
    "initial": "linear",
}
WORDS = [
    "neutral",
    "linear",
    "rest",
    "position",
    "exact",
    "gauss-newton",
    "wolfe",
    "newton",
    "bfgs",
    "steepest",
    "hybrid",
    "ur5",
    "ur55",
    "",
    "two_link_planar.urdf",
    "missing.urdf",
    "/",
    "elbow",
    "shoulder",
]
TYPOS = ["control_point", "Tf", "q_0", "weight", "quadratures", "degre", "robots", "lock_", "solvr", "initial_guess"]

floats = st.one_of(
    st.floats(-5.0, 5.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e-12, 1e300, -1e300, math.inf, -math.inf, math.nan, 3.2, -3.2]),
)
ints = st.one_of(st.integers(-3, 25), st.sampled_from([0, 1, 2, 4, 5, 1000, 10**9, -(2**63), 2**63 - 1]))
texts = st.one_of(st.sampled_from(WORDS), st.text(st.characters(exclude_categories=("Cs",)), max_size=12))
scalars = st.one_of(floats, ints, st.booleans(), texts)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(WORDS[16:]) | texts, inner, max_size=3)
    ),
    max_leaves=8,
)
vectors = st.lists(st.one_of(floats, ints), min_size=0, max_size=3)


def value_for(key: str) -> st.SearchStrategy:
    """Mostly plausible values for ``key`` (to get past the type checks), sometimes anything."""
    typed = {
        "robot": st.sampled_from([URDF] * 6 + ["ur5", "ur55", "", "two_link_planar.urdf", "robots", "/"]) | texts,
        "q0": vectors | st.just("neutral"),
        "qf": vectors | st.just("neutral"),
        "weights": vectors | floats,
        "tf": floats | ints,
        "control_points": ints,
        "degree": ints,
        "quadrature": ints,
        "boundary": st.sampled_from(["rest", "position", "free"]),
        "hessian": st.sampled_from(["exact", "gauss-newton", "newton"]),
        "initial": st.just("linear") | st.lists(vectors, max_size=9),
        "lock": st.dictionaries(st.sampled_from(["elbow", "shoulder", "wrist"]), floats | ints, max_size=2),
        "fixed_base": st.booleans(),
        "allow_outside_limits": st.booleans(),
    }.get(key)
    return values if typed is None else st.one_of(typed, typed, values)


@st.composite
def problem_tables(draw) -> dict:
    required = ("robot", "q0", "qf", "tf")
    table = {k: v for k, v in BASE.items() if k in required or draw(st.booleans())}
    if draw(st.integers(0, 9)) == 0:
        del table[draw(st.sampled_from(required))]  # now and then a required one
    keys = draw(st.lists(st.sampled_from(list(FIELDS)), max_size=4))
    if draw(st.integers(0, 5)) == 0:  # an unknown key: a typo or anything
        keys.append(draw(st.sampled_from(TYPOS) | st.text(st.characters(exclude_categories=("Cs",)), min_size=1)))
    for key in keys:
        if key != "solver":
            table[key] = draw(value_for(key))
    if draw(st.booleans()):
        solver = {}
        for key in draw(st.lists(st.sampled_from([*SOLVER_FIELDS, "metod", "tolerance"]), max_size=3)):
            names = st.sampled_from(["newton", "bfgs", "steepest", "hybrid", "exact", "wolfe"])
            solver[key] = draw(st.one_of(names, floats, ints, values))
        table["solver"] = solver
    return table


def toml_key(key: str) -> str:
    bare = key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key)
    return key if bare else json.dumps(key)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON escapes are TOML escapes; a lone surrogate makes the file invalid TOML
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(table: dict) -> str:
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items() if k != "solver"]
    if "solver" in table:
        lines.append("[solver]")
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table["solver"].items()]
    return "\n".join(lines) + "\n"


@st.composite
def garbage(draw) -> bytes:
    """Text that is mostly not a problem file: random text or bytes, or a valid file mangled."""
    kind = draw(st.sampled_from(["text", "bytes", "mangled", "truncated"]))
    if kind == "text":
        return draw(st.text(max_size=200)).encode("utf-8", errors="surrogatepass")
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    valid = to_toml(BASE)
    if kind == "truncated":
        return valid[: draw(st.integers(0, len(valid)))].encode()
    chars = list(valid)
    for _ in range(draw(st.integers(1, 5))):
        i = draw(st.integers(0, len(chars)))
        if draw(st.booleans()) and i < len(chars):
            del chars[i]
        else:
            chars.insert(i, draw(st.sampled_from(list("[]{}=\"'#\n,.x0 \\"))))
    return "".join(chars).encode("utf-8", errors="surrogatepass")


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory(prefix="motionopt-fuzz-") as d:
        yield Path(d)


def run_in_process(capfd, scratch: Path, content: bytes, note=event) -> None:
    d = Path(tempfile.mkdtemp(dir=scratch))
    problem, out = d / "problem.toml", d / "out.json"
    problem.write_bytes(content)
    capfd.readouterr()
    code = main(["optimize", str(problem), "--max-iter", "3", "--quiet", "-o", str(out)])
    captured = capfd.readouterr()
    err = captured.err.splitlines()
    assert code in (0, 1, 2), (code, captured)
    note(f"exit {code}")
    assert "Traceback" not in captured.err
    errors = [ln for ln in err if ln.startswith("motionopt: error:")]
    if code == 2:
        assert len(errors) == 1, captured.err
        note(re.sub(r"/\S+", "<path>", errors[0])[18:70])
        others = [ln for ln in err if not ln.startswith(("motionopt: error:", "motionopt: warning:"))]
        assert others == [], captured.err  # nothing but the error line (and one-line warnings)
        assert not out.exists()
    else:
        assert errors == [], captured.err
        assert out.exists() and out.with_suffix(".npz").exists()
        doc = json.loads(out.read_text())
        assert doc["success"] is (code == 0) and doc["nit"] <= 3


@SETTINGS
@given(table=problem_tables())
def test_random_problem_files_exit_0_1_or_2_with_one_error_line(capfd, scratch, table):
    run_in_process(capfd, scratch, to_toml(table).encode("utf-8", errors="surrogatepass"))


@SETTINGS
@given(content=garbage())
def test_toml_garbage_exits_2_with_one_error_line(capfd, scratch, content):
    run_in_process(capfd, scratch, content)


def test_the_valid_base_file_runs(capfd, scratch):
    """The generator's starting point is a valid problem (so the fuzz reaches the solver)."""
    run_in_process(capfd, scratch, to_toml(BASE).encode(), note=lambda _: None)
    d = Path(tempfile.mkdtemp(dir=scratch))
    (d / "p.toml").write_text(to_toml(BASE))
    assert main(["optimize", str(d / "p.toml"), "--max-iter", "3", "--quiet"]) == 1


# --------------------------------------------------------------------------- dynamics vs Pinocchio
ROBOTS = {
    "two_link": URDF,
    "ur5": "ur5",
    "talos_arm": "talos_arm",
    "panda": "panda",
    "kinova": "kinova",
    "finger_edu": "finger_edu",
}
TOL_RNEA, TOL_FIRST = 1e-10, 1e-9
SAMPLES = 3


@cache
def robot(name: str):
    return load_robot(ROBOTS[name])


def rel_err(x, ref) -> float:
    """Worst per-sample max|x − ref| / max(1, max|ref|)."""
    axes = tuple(range(1, ref.ndim))
    return float(np.max(np.abs(x - ref).max(axis=axes) / np.maximum(1.0, np.abs(ref).max(axis=axes))))


unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def states(draw, r):
    """(q, v, a), each (SAMPLES, nv): angles over the whole circle (continuous joints over
    three turns), prismatic joints within their limits, |v| ≤ 20, |a| ≤ 50."""
    n = r.nv
    u = np.array(draw(st.lists(unit, min_size=3 * SAMPLES * n, max_size=3 * SAMPLES * n))).reshape(3, SAMPLES, n)
    bounded = np.isfinite(r.lower) & np.isfinite(r.upper)
    lo = np.where(r.revolute, -np.pi, np.where(bounded, r.lower, -0.5))
    hi = np.where(r.revolute, np.pi, np.where(bounded, r.upper, 0.5))
    lo[r.continuous], hi[r.continuous] = -3 * np.pi, 3 * np.pi
    q = 0.5 * (lo + hi) + 0.5 * (hi - lo) * u[0]
    return q, 20.0 * u[1], 50.0 * u[2]


def pinocchio_reference(r, q, v, a):
    data = r.model.createData()
    tau, dq, dv, M = [], [], [], []
    for qk, vk, ak in zip(q, v, a, strict=True):
        qp = r.to_pinocchio(qk)
        tau.append(pin.rnea(r.model, data, qp, vk, ak).copy())
        pin.computeRNEADerivatives(r.model, data, qp, vk, ak)
        dq.append(data.dtau_dq.copy())
        dv.append(data.dtau_dv.copy())
        M.append(np.triu(data.M) + np.triu(data.M, 1).T)  # Pinocchio fills the upper triangle
    return np.array(tau), np.array(dq), np.array(dv), np.array(M)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_dynamics_agree_with_pinocchio_at_random_states(name):
    r = robot(name)

    @SETTINGS
    @given(s=states(r))
    def check(s):
        q, v, a = s
        tau = rnea(r, q, v, a)
        dq, dv, da = rnea_derivatives(r, q, v, a)
        for x in (tau, dq, dv, da):
            assert np.all(np.isfinite(x))
        ref_tau, ref_dq, ref_dv, ref_M = pinocchio_reference(r, q, v, a)
        assert rel_err(tau, ref_tau) < TOL_RNEA
        assert rel_err(dq, ref_dq) < TOL_FIRST
        assert rel_err(dv, ref_dv) < TOL_FIRST
        assert rel_err(da, ref_M) < TOL_FIRST

    check()
