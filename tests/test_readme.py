"""The README's examples run, and what it states about the shipped files holds.

- every ```python block runs, in order, in one namespace, in a temporary directory (the second
  block uses q, v, a and λ = Wτ, which the prose defines as time samples: they are taken from the
  first block's sampled trajectory);
- the problem-file block is robots/two_link_lift.toml, field for field;
- every option of a command-line synopsis is an option of that subcommand (its --help);
- the quick start's `motionopt compare ... --html` runs (steepest descent capped at 20 iterations
  instead of 1000, to keep the suite fast) and writes what the README says it writes;
- the study table of the lifting problem is the one the solver tests pin.
"""

from __future__ import annotations

import re
import shutil
import sys
import types
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from helpers import ROOT, lift, run_motionopt

from motionopt import solve

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

README = (ROOT / "README.md").read_text(encoding="utf-8")


def blocks(lang: str) -> list[str]:
    """The README's fenced blocks of a language ("" for plain ``` blocks), in order."""
    out, current, kind = [], None, None
    for line in README.splitlines(keepends=True):
        if line.startswith("```"):
            if current is None:
                current, kind = [], line[3:].strip()
            else:
                if kind == lang:
                    out.append("".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return out


def section(title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, flags=re.S | re.M)
    assert m, f"README has no section {title!r}"
    return m.group(1)


def test_python_examples_run(tmp_path, monkeypatch):
    code = blocks("python")
    assert len(code) >= 2, "the README's Python examples are gone"
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__readme__"}
    exec(compile(code[0], "README.md[python 1]", "exec"), ns)
    result = ns["result"]
    assert result.success, result.message
    assert (tmp_path / "ur5.json").is_file() and (tmp_path / "ur5.npz").is_file()
    assert (tmp_path / "ur5.html").stat().st_size > 10_000
    traj = ns["traj"]
    assert traj.q.shape == (5, 6)
    np.testing.assert_allclose(traj.q[0], ns["q0"], atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], ns["qf"], atol=1e-12)
    # the names the later examples use, as the prose defines them: time samples (N, nv) and λ = Wτ for the
    # dynamics; a list of problems and a Dask executor for solve_many (Dask is not a test dependency: a
    # thread pool stands in for its executor, which the docstring says may be any concurrent.futures.Executor)
    ns.update(q=traj.q, v=traj.v, a=traj.a, lam=traj.tau)
    problems = [lift(), lift(tf=1.2)]
    pool = ThreadPoolExecutor(2)
    ns.update(problems=problems, address="tcp://127.0.0.1:8786", distributed=_FakeDistributed(pool))
    try:
        for i, block in enumerate(code[1:], start=2):
            if "solve_many(" in block:
                _check_solve_many(ns, block, problems)
            else:
                exec(compile(block, f"README.md[python {i}]", "exec"), ns)
    finally:
        pool.shutdown()
    N, nv = traj.q.shape
    assert ns["tau"].shape == (N, nv)
    np.testing.assert_allclose(ns["tau"], traj.tau, rtol=1e-12, atol=1e-9)
    assert ns["M"].shape == (N, nv, nv) and ns["d2q"].shape == (N, nv, nv, nv)
    # the contraction with λ equals Σ_i λ_i ∂²τ_i/∂q² from the full tensor (README: its qq block)
    np.testing.assert_allclose(
        ns["h"].qq, np.einsum("ki,kijl->kjl", traj.tau, ns["d2q"]), rtol=1e-9, atol=1e-9 * np.abs(ns["d2q"]).max()
    )


class _FakeDistributed:
    def __init__(self, pool):
        self.pool = pool

    def Client(self, address):  # noqa: N802  (distributed.Client)
        return types.SimpleNamespace(get_executor=lambda: self.pool)


def _check_solve_many(ns, block, problems):
    """Each line of the solve_many example, run on its own, returns one result per problem, in order,
    each equal to solve(problem) (README: "in order; each equals solve(problem)")."""
    alone = [solve(p) for p in problems]
    for line in block.strip().splitlines():
        exec(line.split("#")[0], ns)
        results = ns["results"]
        assert len(results) == len(problems), line
        for r, ref in zip(results, alone):
            assert r.success, (line, r.message)
            if "warm_start" not in line:
                np.testing.assert_array_equal(r.x, ref.x, err_msg=line)
            else:  # a different start converges to the same minimum
                assert r.fun == pytest.approx(ref.fun, rel=1e-6), line


def test_problem_file_block_is_the_shipped_lifting_problem():
    (toml_block,) = [b for b in blocks("toml") if "two_link_planar.urdf" in b]
    assert "robots/two_link_lift.toml" in section("Command line")
    documented = tomllib.loads(toml_block)
    shipped = tomllib.loads((ROOT / "robots" / "two_link_lift.toml").read_text(encoding="utf-8"))
    assert documented == shipped


def _synopses() -> dict[str, set[str]]:
    """Subcommand → the options the README's synopsis blocks (plain ``` blocks, lines `motionopt SUB ...`
    and their continuation lines) list for it."""
    options: dict[str, set[str]] = {}
    for text in blocks(""):
        sub = None
        for line in text.splitlines():
            m = re.match(r"motionopt (\w+)", line)
            if m:
                sub = m.group(1)
            elif not line.startswith(" "):
                sub = None
            if sub is not None:
                code = line.split("#")[0]
                options.setdefault(sub, set()).update(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", code))
    return options


def test_command_line_synopses_match_each_subcommands_help(capsys):
    from motionopt.cli import main

    options = _synopses()
    assert set(options) >= {"optimize", "compare", "check", "replay", "robots"}
    for sub, opts in options.items():
        assert main([sub, "--help"]) == 0, f"README shows `motionopt {sub}`, which is not a subcommand"
        help_text = capsys.readouterr().out
        assert help_text.startswith(f"usage: motionopt {sub}")
        missing = [o for o in opts if o not in help_text]
        assert not missing, f"README lists {missing} for `motionopt {sub}`, its --help does not"


def test_quick_start_compare_runs(tmp_path):
    quick = blocks("bash")[0]
    m = re.search(r"motionopt (compare robots/two_link_lift\.toml --html)", quick)
    assert m, quick
    shutil.copytree(ROOT / "robots", tmp_path / "robots")
    proc = run_motionopt(*m.group(1).split(), "--steepest-max-iter", "20", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    # README: "out/replay.html ... out/table.md, out/figure1_convergence.png and out/figure2_motion.png"
    for name in ("replay.html", "table.md", "figure1_convergence.png", "figure2_motion.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 500, name
    assert "696.547" in proc.stdout  # J at the linear initial guess, as the study section says


def test_study_table_is_what_the_solver_tests_pin():
    from test_solvers import EXPECTED_COUNTS

    table = section("The paper's study").split("**Lifting, tol = 1e-6**")[0]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] in ("newton", "bfgs", "hybrid"):
            rows[cells[0]] = (int(cells[1]), int(cells[5]), int(cells[6]), int(cells[7]))
    assert set(rows) == {"newton", "bfgs", "hybrid"}
    for method, counts in rows.items():
        assert counts == EXPECTED_COUNTS[("lift", "wolfe", method)], method


@pytest.mark.parametrize(
    "name", ["CITATION.cff", "docs/BENCHMARKS.md", "docs/BENCH_DERIVATIVES.md", "docs/scaling.png"]
)
def test_files_the_readme_points_to_exist(name):
    assert name in README
    assert (ROOT / name).is_file()
