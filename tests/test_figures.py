"""Figures: returned as Figures, written only when asked, legends and titles clear of the data,
the transient apart when it dwarfs the rest, the stop of a run marked."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.figure import Figure
from reference import ROOT, SCENARIOS, shipped

from blf_pin import load_scenario, plots
from blf_pin.simulate import run


def _case2(**changes):
    return shipped("paper_case2", **changes)


@pytest.fixture(scope="module")
def breached():
    """K2 = 40 on case 2: breaches at t = 0.075 s on joint 1 (step 75)."""
    return run(_case2(controller__K2=40.0, duration=0.2))


@pytest.fixture(scope="module")
def panda():
    s = load_scenario(SCENARIOS / "panda_tracking.yaml")
    return run(replace(s, duration=1.0))


def _boxes(fig: Figure):
    """(axes extents, legend extent or None, title extent) in display pixels, after a draw."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # what savefig to PNG draws with
    canvas.draw()
    renderer = canvas.get_renderer()
    axes = [ax.get_window_extent(renderer) for ax in fig.axes]
    legend = fig.legends[0].get_window_extent(renderer) if fig.legends else None
    title = (fig.legends[0].get_title() if fig.legends else fig._suptitle).get_window_extent(renderer)
    return axes, legend, title


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_plot_functions_return_figures_and_write_only_when_given_a_path(paper_results, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = paper_results[2]
    for fn in (plots.plot_tracking, plots.plot_error, plots.plot_velocity_error, plots.plot_torque,
               plots.plot_disturbance):
        assert isinstance(fn(r), Figure)
    assert list(tmp_path.iterdir()) == []  # nothing written without a path
    fig = plots.plot_torque(r, tmp_path / "tau.png")
    assert isinstance(fig, Figure) and (tmp_path / "tau.png").stat().st_size > 10_000
    figs = r.plot()
    assert list(figs) == ["tracking", "position_error", "velocity_error", "torque", "disturbance"]
    assert r.plot("e1").get_label() == figs["position_error"].get_label()
    assert paper_results[1].plot().keys() == {"tracking", "position_error", "velocity_error", "torque"}  # no observer
    r.plot(path=tmp_path / "all")
    assert sorted(p.name for p in (tmp_path / "all").iterdir()) == sorted(f"{n}.png" for n in figs)
    with pytest.raises(ValueError, match="unknown figure 'e3'"):
        r.plot("e3")


def test_importing_the_figures_leaves_the_backend_alone():
    # a notebook's inline backend must survive `import blf_pin.plots` (no matplotlib.use("Agg"))
    code = "import matplotlib; matplotlib.use('svg'); import blf_pin.plots; print(matplotlib.get_backend())"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "svg", done.stderr


@pytest.mark.parametrize("which", ["tracking", "position_error", "velocity_error", "torque", "disturbance"])
def test_legend_and_title_never_overlap_the_axes(paper_results, panda, which):
    # the complaints: legends on +k_q and c + k_c (2 joints), titles on the top axes (7 joints)
    for r in (paper_results[2], panda):
        fig = r.plot(which)
        axes, legend, title = _boxes(fig)
        for box in axes:
            assert not _overlap(title, box), (r.name, which, "title")
            if legend is not None:
                assert not _overlap(legend, box), (r.name, which, "legend")
        for a, b in zip(axes, axes[1:]):  # nor do the joints' panels overlap each other
            assert not _overlap(a, b)


def test_comparison_legends_are_clear_of_the_data(paper_results):
    results = {"case1": paper_results[1], "case2": paper_results[2]}
    for name, fig in plots.comparison_figures(results, title="cases").items():
        axes, legend, title = _boxes(fig)
        assert legend is not None and not any(_overlap(legend, a) or _overlap(title, a) for a in axes), name


def test_a_dominating_transient_gets_its_own_panel(paper_results):
    r = paper_results[3]  # case 3: e2 starts near -0.9 rad/s and is ~2e-4 rad/s after 1 s
    split, settle = plots.transient_split(r.t, r.e2)
    assert split == pytest.approx(0.05) and split <= settle <= 1.0
    fig = r.plot("e2")
    grid = np.array(fig.axes).reshape(2, 2)  # joints x (transient, rest)
    assert grid[0, 0].get_xlim() == (0.0, split) and grid[0, 1].get_xlim() == (split, 20.0)
    lo, hi = grid[0, 1].get_ylim()
    late = r.e2[r.t >= settle, 0]
    assert lo <= late.min() and late.max() <= hi  # the rest is entirely on its own scale
    assert hi - lo < 0.01 * np.ptp(r.e2[:, 0])  # which is at least 100x finer than the spike's
    # nothing dwarfs a plain sinusoid, nor case 2's position error: one panel
    t = np.linspace(0, 20, 2001)
    assert plots.transient_split(t, np.sin(t)) is None
    assert len(paper_results[2].plot("e1").axes) == 2


def test_a_breached_run_is_marked_where_it_stopped(breached):
    assert breached.status == "breached" and breached.failure.t == pytest.approx(0.075)
    for name, fig in breached.plot().items():
        assert "BREACHED at t = 0.075 s of 0.2 s" in fig.get_label(), name
        for ax in fig.axes:  # a vertical line at the stop on every panel
            assert any(np.allclose(line.get_xdata(), 0.075) and len(line.get_xdata()) == 2 for line in ax.lines), name
    e1 = breached.plot("e1")
    crosses = [line for line in e1.axes[0].lines if line.get_marker() == "x"]  # joint 1 breached
    assert len(crosses) == 1
    assert crosses[0].get_xdata()[0] == pytest.approx(0.075) and crosses[0].get_ydata()[0] == breached.e1[75, 0]
    assert not any(line.get_marker() == "x" for line in e1.axes[1].lines)


def test_an_interrupted_run_is_marked_where_it_stopped():
    def stop(step, t, *args):
        if t >= 0.4:
            raise KeyboardInterrupt

    r = run(_case2(duration=1.0), callbacks=[stop])
    fig = r.plot("tracking")
    assert "INTERRUPTED at t = 0.4 s of 1 s" in fig.get_label()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "interrupted at t = 0.4 s" in labels
    assert all(any(np.allclose(line.get_xdata(), 0.4) for line in ax.lines) for ax in fig.axes)


def test_a_bound_far_off_the_datas_scale_is_noted_not_drawn(paper_results):
    s = load_scenario(SCENARIOS / "example_unconstrained.yaml")  # joint 1 free, joint 2 k_q = 0.15 rad
    r = run(replace(s, duration=2.0))
    fig = r.plot("e1")
    notes = [[t.get_text() for t in ax.texts] for ax in fig.axes]
    assert notes[0] == ["unconstrained (k_q = ∞)"]
    assert np.abs(r.e1[:, 1]).max() < 0.05 * 0.15 and notes[1] == ["± k_q off the scale (k_q ≥ 0.15 rad)"]
    lo, hi = fig.axes[1].get_ylim()
    assert hi - lo < 0.1  # scaled to e1, not to +-0.15
    # where the bound matters it is drawn: case 2, |e1| up to 0.9 k_q
    e1 = paper_results[2].plot("e1")
    kq = paper_results[2].kq
    assert all(any(np.shape(line.get_ydata()) == kq[:, j].shape and np.allclose(line.get_ydata(), kq[:, j])
                   for line in ax.lines) for j, ax in enumerate(e1.axes))
