"""Figures (motionopt/plots.py): what each figure draws, read back from the matplotlib figure as it is
saved (Figure.savefig is wrapped to keep the figure), and the PNG written.

The 2-link arm (robots/two_link_planar.urdf) has two 1 m rods turning about the world y axis; it hangs
straight down at q = (π/2, 0) and is horizontal at q = (0, 0), so its stick figure is known in closed
form at both ends of the lifting motion.
"""

from __future__ import annotations

import matplotlib.figure
import numpy as np
import pytest
from helpers import lift

from motionopt import solve
from motionopt.plots import plot_convergence, plot_motion, plot_result

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def saved_figures(monkeypatch):
    figures = []
    original = matplotlib.figure.Figure.savefig

    def keep(self, *args, **kwargs):
        figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return figures


@pytest.fixture(scope="module")
def results():
    return {"newton": solve(lift(), "newton"), "bfgs": solve(lift(), "bfgs", max_iter=10)}


def _png(path):
    assert path.is_file() and path.read_bytes()[:8] == PNG_MAGIC
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # written atomically: no temporary left


def test_plot_result_draws_the_motion_and_the_history(tmp_path, saved_figures, results):
    r = results["newton"]
    path = plot_result(r, tmp_path / "r.png")
    _png(path)
    (fig,) = saved_figures
    ax_q, ax_v, ax_tau, ax_hist = fig.axes[:4]
    p = r.problem
    for ax, unit in ((ax_q, "[rad]"), (ax_v, "[rad/s]"), (ax_tau, "[N·m]")):
        assert len(ax.lines) == p.nv and unit in ax.get_ylabel()
        assert [ln.get_label() for ln in ax.lines] == ["shoulder", "elbow"]
    # positions: from q0 to qf at rest, sampled over [0, tf]
    for j, ln in enumerate(ax_q.lines):
        t, y = ln.get_xdata(), ln.get_ydata()
        assert t[0] == 0.0 and t[-1] == p.tf
        assert y[0] == pytest.approx(p.q0[j], abs=1e-12) and y[-1] == pytest.approx(p.qf[j], abs=1e-12)
        np.testing.assert_allclose(y, r.sample(t).q[:, j], rtol=0, atol=1e-12)
    for ln in ax_v.lines:
        assert ln.get_ydata()[0] == pytest.approx(0.0, abs=1e-10)
    J, g = ax_hist.lines[0], ax_hist.lines[1]
    assert J.get_ydata().tolist() == r.history["fun"] and g.get_ydata().tolist() == r.history["grad_norm"]
    assert ax_hist.lines[2].get_ydata()[0] == r.tol
    assert f"after {r.nit} iterations (converged)" in fig._suptitle.get_text()


def test_plot_convergence_one_line_per_method(tmp_path, saved_figures, results):
    _png(plot_convergence(results, tmp_path / "c.png", title="lifting"))
    (fig,) = saved_figures
    a1, a2 = fig.axes[:2]
    labels = [ln.get_label() for ln in a1.lines]
    assert labels == [f"{m} ({r.nit} it.)" for m, r in results.items()]
    for ln, r in zip(a1.lines, results.values()):
        assert ln.get_ydata().tolist() == r.history["fun"]
        assert ln.get_xdata().tolist() == list(range(r.nit + 1))
    for ln, r in zip(a2.lines, results.values()):
        assert ln.get_ydata().tolist() == r.history["grad_norm"]
    assert a1.get_yscale() == "log" and a2.get_yscale() == "log"
    assert fig._suptitle.get_text() == "lifting"


def test_plot_motion_stick_figure_of_the_two_link_arm(tmp_path, saved_figures, results):
    _png(plot_motion(results, tmp_path / "m.png"))
    (fig,) = saved_figures
    assert len(fig.axes) == 2 * len(results)
    top, bottom = fig.axes[0], fig.axes[len(results)]  # subplots (2, cols): row-major
    # top: per joint the linear initial guess (dotted) and the optimum (solid)
    assert len(top.lines) == 2 * 2
    p = results["newton"].problem
    t = top.lines[0].get_xdata()
    guess, optimum = top.lines[0].get_ydata(), top.lines[1].get_ydata()
    assert top.lines[0].get_linestyle() == ":" and top.lines[1].get_linestyle() == "-"
    np.testing.assert_allclose(guess, p.sample(p.initial_guess(), t).q[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(optimum, results["newton"].sample(t).q[:, 0], rtol=0, atol=1e-12)
    # the linear guess goes monotonically from q0 to qf; the optimum does not (it swings the elbow up)
    assert guess[0] == pytest.approx(p.q0[0]) and guess[-1] == pytest.approx(p.qf[0], abs=1e-12)
    assert np.all(np.diff(guess) <= 1e-12)
    elbow_opt = top.lines[3].get_ydata()
    assert elbow_opt.max() > 2.0  # README: +2.5 rad at mid-motion
    # bottom: 11 stick figures (shoulder, elbow, tip) in the x–z plane, t = 0 first, then the tip path
    sticks = bottom.lines[:11]
    for ln in sticks:
        x, z = ln.get_xdata(), ln.get_ydata()
        assert x.size == 3
        seg = np.hypot(np.diff(x), np.diff(z))
        np.testing.assert_allclose(seg, [1.0, 1.0], atol=1e-12)  # two 1 m rods
    x0, z0 = sticks[0].get_xdata(), sticks[0].get_ydata()
    np.testing.assert_allclose([x0[-1] - x0[0], z0[-1] - z0[0]], [0.0, -2.0], atol=1e-12)  # hanging
    x1, z1 = sticks[-1].get_xdata(), sticks[-1].get_ydata()
    assert abs(x1[-1] - x1[0]) == pytest.approx(2.0, abs=1e-12) and z1[-1] == pytest.approx(z1[0], abs=1e-12)
    tip = bottom.lines[11]
    assert tip.get_label() == "tip path"
    assert tip.get_xdata()[0] == pytest.approx(x0[-1], abs=1e-12)


def test_plot_result_of_a_limited_solve_names_the_kkt_residual(tmp_path, saved_figures):
    from helpers import ROOT

    from motionopt.problem_file import load_problem

    limited = solve(load_problem(ROOT / "robots" / "talos_arm_reach.toml"))
    plot_result(limited, tmp_path / "l.png")
    free = solve(lift(), "newton")
    plot_result(free, tmp_path / "f.png")
    fig_l, fig_f = saved_figures
    assert "KKT residual = " in fig_l._suptitle.get_text() and "‖∇J‖" not in fig_l._suptitle.get_text()
    assert fig_l.axes[3].lines[1].get_label() == "KKT residual"
    assert "‖∇J‖ = " in fig_f._suptitle.get_text() and fig_f.axes[3].lines[1].get_label() == "‖∇J‖"
