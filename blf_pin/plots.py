"""Figures of a run and of a comparison, like the paper's figures 1-13 (matplotlib).

Every `plot_*` function returns its `matplotlib.figure.Figure` and writes a PNG only when
given a path; `plot_run` and `plot_comparison` write a whole set into a folder. Figures are
made without pyplot (no global backend switch: a notebook keeps its own, and nothing
accumulates in pyplot's registry). The title and the legend (one per figure) sit above the
axes, which are laid out below them: neither covers data, and they never overlap.

Layout: one row per joint. A signal whose first steps dwarf the rest of the run (e2 and tau
at t = 0, where the initial error meets the gains) is drawn in two panels per joint: the
transient at full scale, then the rest of the run at its own scale (see `transient_split`).
A run that stopped early (breach, non-finite value, Ctrl-C) or went on past a breach has
the time marked by a vertical line on every panel, a cross at the breach, and says so in
its title.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from .exceptions import ConstraintBreach, Interrupted
from .result import SimResult

_DPI = 110
_WIDTH = 8.0  # [in] of a one-run figure
_ROW = 1.75  # [in] per joint row
_HEAD = 0.9  # [in] for the title and the legend
UNCONSTRAINED = 1e6  # [rad] a bound this large is not drawn (k_q = 1e8 or inf: case 3)
OFF_SCALE = 3.0  # a bound wider than 3x the span of the data it bounds is not drawn, but noted
DOMINANCE = 2.0  # a transient "dwarfs" the rest when its peak exceeds twice the rest's peak
_STYLES = ("-", "--", ":", "-.")
FIGURES = ("tracking", "position_error", "velocity_error", "torque", "disturbance")
ALIASES = {"q": "tracking", "e1": "position_error", "e2": "velocity_error", "tau": "torque", "f": "disturbance"}

Window = tuple[float, float]  # [s] a time span drawn in one column of panels


# ============================================================================ layout
def transient_split(t: np.ndarray, *signals: np.ndarray) -> tuple[float, float] | None:
    """(split, settle) [s] of an initial spike that dwarfs the rest of the run, or None.

    With `rest` the peak of |x| over the last 90% of the run (per column of every signal), a
    column is dominated when its overall peak exceeds DOMINANCE x rest. The spike ends at the
    last time a dominated column exceeds rest + (peak - rest) / 10; the transient panel spans that
    rounded up to 1, 2 or 5 x 10^k s (`split`, at least 20 steps). The rest of the run is
    drawn from `split` at the scale of what follows `settle`, the last time a dominated column
    is outside 1.5 x rest (its decay between split and settle may leave that panel's scale).
    None when the spike lasts more than 30% of the run.
    """
    if t.size < 20 or not signals:
        return None
    t0, duration = float(t[0]), float(t[-1] - t[0])
    x = np.abs(np.hstack([np.asarray(s, dtype=float).reshape(t.size, -1) for s in signals]))
    x = np.where(np.isfinite(x), x, 0.0)
    tail = t >= t0 + 0.1 * duration
    peak, rest = x.max(axis=0), x[tail].max(axis=0)
    dominated = peak > DOMINANCE * rest
    if not dominated.any():
        return None
    x, peak, rest = x[:, dominated], peak[dominated], rest[dominated]
    spike_end = float(t[int(np.flatnonzero((x > rest + 0.1 * (peak - rest)).any(axis=1))[-1])])
    settle = float(t[int(np.flatnonzero((x > 1.5 * rest).any(axis=1))[-1])])
    split = t0 + _nice(max(1.2 * (spike_end - t0), 20.0 * float(t[1] - t[0])))
    if split - t0 > 0.3 * duration:
        return None
    return split, max(settle, split)


def _nice(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is >= x > 0."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= x * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)  # pragma: no cover


def _windows(t_end: float, split: tuple[float, float] | None) -> list[Window]:
    return [(0.0, t_end)] if split is None else [(0.0, split[0]), (split[0], t_end)]


def _own_scale(ax: Axes, data: Sequence[np.ndarray], t: Sequence[np.ndarray], settle: float) -> None:
    """y limits of a `rest` panel from the data after `settle` (10% margin)."""
    values = [d[np.asarray(tt) >= settle] for d, tt in zip(data, t, strict=True)]
    values = [v[np.isfinite(v)] for v in values]
    values = [v for v in values if v.size]
    if not values:
        return
    lo, hi = min(float(v.min()) for v in values), max(float(v.max()) for v in values)
    pad = 0.1 * (hi - lo) if hi > lo else max(abs(hi), 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


def _figure(rows: int, columns: Sequence[float], title: str, *, width: float = _WIDTH) -> tuple[Figure, np.ndarray]:
    """A figure of rows x len(columns) axes (width ratios `columns`), one time axis per column
    (_finish gives a column one x range and labels only its bottom axes: the same as sharex,
    without matplotlib comparing every sibling's tick labels at each layout pass, which costs
    more than the drawing at 7 joints)."""
    fig = Figure(figsize=(width, _HEAD + _ROW * rows), dpi=_DPI)
    axes = fig.subplots(rows, len(columns), squeeze=False, gridspec_kw={"width_ratios": list(columns)})
    fig.set_label(title)  # drawn by _finish, above the axes (as the title of the figure's legend)
    for ax in axes[:-1].flat:
        ax.tick_params(labelbottom=False)
    for ax in axes.flat:
        ax.grid(True, lw=0.4, alpha=0.35)
        ax.tick_params(labelsize=8)
        formatter = ScalarFormatter(useMathText=False)
        formatter.set_powerlimits((-2, 4))  # 2e-4 as 2 and "1e-4" above the axis, like 5e-5: one style
        ax.yaxis.set_major_formatter(formatter)
    return fig, axes


def _window_titles(axes: np.ndarray, windows: list[Window]) -> None:
    """Top-row titles of a split figure: the transient at full scale, the rest at its own scale."""
    if len(windows) < 2:
        return
    axes[0, 0].set_title(f"first {windows[0][1]:g} s", fontsize=8)
    axes[0, 1].set_title(f"t ≥ {windows[1][0]:g} s (own scale)", fontsize=8)


def _finish(fig: Figure, axes: np.ndarray, *, ncol: int | None = None) -> None:
    """x labels on the bottom row; the title and one legend for the figure, above the axes.

    The title is the legend's title (one block at the top of the figure), and the axes are
    laid out (tight_layout) in the space below it: the same result as constrained layout at
    half its cost (one pass instead of two, and no dry-run draw before saving).
    """
    for column in axes.T:
        lo = min(ax.get_xlim()[0] for ax in column)
        hi = max(ax.get_xlim()[1] for ax in column)
        for ax in column:
            ax.set_xlim(lo, hi)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=9)
    handles: dict[str, Artist] = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    title = str(fig.get_label())
    renderer = fig._get_renderer()  # type: ignore[attr-defined]  # (Agg, the one savefig uses for PNG)
    edge = 1.0 - 0.08 / fig.get_figheight()  # 0.08 in below the top edge
    head: Artist
    if len(handles) < 2:  # one signal: the y labels say what it is
        head = fig.suptitle(title, fontsize=11, y=edge, va="top")
    else:
        ncol = ncol or (len(handles) if len(handles) <= 6 else (len(handles) + 1) // 2)
        head = legend = fig.legend(list(handles.values()), list(handles), loc="upper center",
                                   bbox_to_anchor=(0.5, edge), fontsize=8, frameon=False, ncols=ncol, title=title,
                                   title_fontsize=11, alignment="center", borderaxespad=0.3)
        legend.get_title().set_multialignment("center")
    # the axes below the title and legend: tight_layout in the rest of the figure (one pass)
    top = head.get_window_extent(renderer).y0 / fig.bbox.height
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top), pad=0.5, h_pad=0.6, w_pad=0.8)


def _rows(t: np.ndarray, window: Window) -> slice:
    """The index range of t inside [lo, hi] (both ends included: panels join without a gap)."""
    lo, hi = window
    return slice(int(np.searchsorted(t, lo - 1e-12, "left")), int(np.searchsorted(t, hi + 1e-12, "right")))


def save(fig: Figure, path: str | Path) -> Path:
    """Write `fig` as a PNG to `path` (through a temporary name: no half-written file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=_DPI)
    tmp.replace(path)
    return path


def _maybe_save(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        save(fig, path)
    return fig


def _span(*series: np.ndarray) -> float:
    """max - min of the finite values of the series (0 if none)."""
    values = np.concatenate([np.asarray(x, dtype=float).ravel() for x in series])
    values = values[np.isfinite(values)]
    return float(values.max() - values.min()) if values.size else 0.0


def _peak(x: np.ndarray) -> float:
    x = np.abs(np.asarray(x, dtype=float))
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else 0.0


def _note(ax: Axes, text: str) -> None:
    """A small note in the lower right corner of the axes (about what is not drawn)."""
    ax.text(0.99, 0.04, text, transform=ax.transAxes, fontsize=7, ha="right", va="bottom", color="C3",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.0})


# ============================================================================ stops
def _stop(r: SimResult):
    """(time [s], legend text, breach or None) of where the run stopped or first breached, or None."""
    if r.failure is not None:
        f = r.failure
        if isinstance(f, ConstraintBreach):
            return f.t, f"stopped: breach at t = {f.t:.4g} s ({f.joint})", f
        if isinstance(f, Interrupted):
            return f.t, f"interrupted at t = {f.t:.4g} s", None
        return f.t, f"stopped: non-finite value at t = {f.t:.4g} s", None
    if r.first_breach is not None:
        b = r.first_breach
        return b.t, f"first breach at t = {b.t:.4g} s ({b.joint}); ran on", b
    return None


def _status_title(title: str, r: SimResult) -> str:
    stop = _stop(r)
    if stop is None or r.failure is None:
        return title
    return f"{title}\n{r.status.upper()} at t = {stop[0]:.4g} s of {r.dt * (r.planned_steps - 1):.4g} s"


def _mark_stop(axes: np.ndarray, windows: list[Window], r: SimResult, *, color: str = "0.35",
               values: np.ndarray | None = None, label: str | None = None) -> None:
    """A vertical line at the stop (or first breach) on every panel that contains it, and a
    cross at (t, values[step, joint]) on the breached joint's panels."""
    stop = _stop(r)
    if stop is None:
        return
    t_stop, text, breach = stop
    j_breach = r.joint_names.index(breach.joint) if breach is not None else -1
    for c, (lo, hi) in enumerate(windows):
        if not lo - 1e-12 <= t_stop <= hi + 1e-12:
            continue
        for j, ax in enumerate(axes[:, c]):
            ax.axvline(t_stop, color=color, ls=(0, (4, 2)), lw=1.0, label=label or text)
            if j == j_breach and values is not None and 0 <= breach.step < len(values):
                ax.plot([t_stop], [values[breach.step, j]], "x", color=color, ms=8, mew=2)


# ============================================================================ one run
def plot_tracking(r: SimResult, path: str | Path | None = None) -> Figure:
    """q and x_d per joint, with the error envelope x_d +- k_q and the constraint c +- k_c."""
    fig, axes = _figure(r.n, [1.0], _status_title(f"{r.name}: tracking q against x_d", r))
    for j, ax in enumerate(axes[:, 0]):
        kq = r.kq[:, j]
        ax.plot(r.t, r.q[:, j], "C0", lw=1.3, label="q", zorder=3)  # drawn first: first in the legend
        ax.plot(r.t, r.qd[:, j], "k--", lw=1.0, label="x_d", zorder=3)
        span = _span(r.q[:, j], r.qd[:, j])
        if r.lower is not None and r.upper is not None:  # asymmetric limits (issue 9): lower < q < upper
            _limit_lines(ax, r.t, r.lower[:, j], r.upper[:, j])
        elif (kq < UNCONSTRAINED).all() and np.nanmin(kq) > OFF_SCALE * span:
            _note(ax, f"x_d ± k_q and c ± k_c off the scale (k_q ≥ {np.nanmin(kq):.3g} rad)")
        elif (kq < UNCONSTRAINED).all():
            ax.fill_between(r.t, r.qd[:, j] - kq, r.qd[:, j] + kq, color="C0", alpha=0.12, lw=0, label="x_d ± k_q")
            if r.center is not None and r.X1 is not None:
                kc = kq + r.X1[j]
                ax.plot(r.t, r.center[j] + kc, "C3", lw=0.9, label="constraint c ± k_c")
                ax.plot(r.t, r.center[j] - kc, "C3", lw=0.9)
        ax.set_ylabel(f"{r.joint_names[j]} [rad]", fontsize=9)
    windows = _windows(float(r.t[-1]) if r.steps else 0.0, None)
    _mark_stop(axes, windows, r, values=r.q)
    _finish(fig, axes)
    return _maybe_save(fig, path)


def plot_error(r: SimResult, path: str | Path | None = None) -> Figure:
    """e1 per joint with its bound +-k_q."""
    fig, axes = _figure(r.n, [1.0], _status_title(f"{r.name}: position error e1 = q - x_d", r))
    for j, ax in enumerate(axes[:, 0]):
        kq = r.kq[:, j]
        ax.axhline(0.0, color="k", lw=0.5)
        ax.plot(r.t, r.e1[:, j], "C0", lw=1.3, label="e1", zorder=3)
        if r.ka is not None and r.kb is not None:  # asymmetric: e1 in (-k_a, k_b)
            _limit_lines(ax, r.t, -r.ka[:, j], r.kb[:, j], ("-k_a = lower - x_d", "k_b = upper - x_d"))
        elif (kq < UNCONSTRAINED).all() and np.nanmin(kq) > OFF_SCALE * 2 * _peak(r.e1[:, j]):
            _note(ax, f"± k_q off the scale (k_q ≥ {np.nanmin(kq):.3g} rad)")
        elif (kq < UNCONSTRAINED).all():
            ax.plot(r.t, kq, "C3", lw=1.0, label="± k_q")
            ax.plot(r.t, -kq, "C3", lw=1.0)
        else:
            _note(ax, f"unconstrained (k_q = {kq[0]:.3g} rad)" if np.isfinite(kq[0]) else "unconstrained (k_q = ∞)")
        ax.set_ylabel(f"{r.joint_names[j]} [rad]", fontsize=9)
    _mark_stop(axes, _windows(float(r.t[-1]) if r.steps else 0.0, None), r, values=r.e1)
    _finish(fig, axes)
    return _maybe_save(fig, path)


def _limit_lines(ax: Axes, t: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 labels: tuple[str, str] = ("lower", "upper")) -> None:
    """The finite sides of asymmetric limits (an absent side is -inf / +inf and not drawn)."""
    for values, color, label in ((lower, "C2", labels[0]), (upper, "C3", labels[1])):
        if np.isfinite(values).all() and (np.abs(values) < UNCONSTRAINED).all():
            ax.plot(t, values, color, lw=1.0, label=label)


def _signal_figure(r: SimResult, title: str, unit: str,
                   series: Sequence[tuple[np.ndarray, str, dict]], path: str | Path | None) -> Figure:
    """series: (data (N, n), label, plot style); split into transient and rest when it dwarfs."""
    t_end = float(r.t[-1]) if r.steps else 0.0
    split = transient_split(r.t, *(d for d, _, _ in series))
    windows = _windows(t_end, split)
    fig, axes = _figure(r.n, [1.0, 2.6] if split else [1.0], _status_title(f"{r.name}: {title}", r))
    for c, window in enumerate(windows):
        rows = _rows(r.t, window)
        for j, ax in enumerate(axes[:, c]):
            ax.axhline(0.0, color="k", lw=0.5)
            for data, label, style in series:
                ax.plot(r.t[rows], data[rows, j], label=label, **style)
            ax.set_xlim(*window)
            if c == 0:
                ax.set_ylabel(f"{r.joint_names[j]} [{unit}]", fontsize=9)
            elif split is not None:
                _own_scale(ax, [d[:, j] for d, _, _ in series], [r.t] * len(series), split[1])
    _window_titles(axes, windows)
    _mark_stop(axes, windows, r)
    _finish(fig, axes)
    return _maybe_save(fig, path)


def plot_velocity_error(r: SimResult, path: str | Path | None = None) -> Figure:
    """e2 = q' - alpha per joint (the transient apart when it dwarfs the rest)."""
    return _signal_figure(r, "velocity error e2 = dq - alpha", "rad/s", [(r.e2, "e2", {"color": "C0", "lw": 1.1})],
                          path)


def plot_torque(r: SimResult, path: str | Path | None = None) -> Figure:
    """The control torque tau per joint (the transient apart when it dwarfs the rest); with an
    actuator stage (issue 9) the applied tau and the law's tau_cmd."""
    if r.tau_cmd is None:
        return _signal_figure(r, "control torque tau", "N m", [(r.tau, "tau", {"color": "C0", "lw": 1.1})], path)
    return _signal_figure(r, "torque: applied tau (clipped to the effort) and commanded tau_cmd", "N m",
                          [(r.tau_cmd, "tau_cmd", {"color": "C1", "lw": 1.0, "ls": "--"}),
                           (r.tau, "tau (applied)", {"color": "C0", "lw": 1.1})], path)


def plot_disturbance(r: SimResult, path: str | Path | None = None) -> Figure:
    """The disturbance f acting on the plant against the observer's estimate f_hat."""
    series = [(r.f, "f", {"color": "k", "lw": 1.3}), (r.fhat, "f_hat", {"color": "C1", "ls": "--", "lw": 1.2})]
    return _signal_figure(r, "disturbance f and its estimate f_hat", "N m", series, path)


_PLOTTERS: dict[str, Callable[[SimResult], Figure]] = {
    "tracking": plot_tracking, "position_error": plot_error, "velocity_error": plot_velocity_error,
    "torque": plot_torque, "disturbance": plot_disturbance,
}


def figures(r: SimResult, *, observer: bool | None = None) -> dict[str, Figure]:
    """Every figure of a run by name (FIGURES); `disturbance` only with an observer (None: when
    f_hat is not identically 0)."""
    if observer is None:
        observer = bool(np.any(r.fhat[np.isfinite(r.fhat)] != 0.0))
    return {name: _PLOTTERS[name](r) for name in FIGURES if name != "disturbance" or observer}


def plot_result(r: SimResult, which: str | None = None, *,
                path: str | Path | None = None) -> Figure | dict[str, Figure]:
    """SimResult.plot: every figure ({name: Figure}, PNGs into the folder `path`), or the one
    named by `which` (a FIGURES name or an ALIASES signal; a PNG at `path`)."""
    if which is None:
        figs = figures(r)
        if path is not None:
            Path(path).mkdir(parents=True, exist_ok=True)
            for name, fig in figs.items():
                save(fig, Path(path) / f"{name}.png")
        return figs
    name = ALIASES.get(which, which)
    if name not in _PLOTTERS:
        raise ValueError(f"unknown figure {which!r}; known: {', '.join(FIGURES)} or {', '.join(ALIASES)}")
    return _PLOTTERS[name](r, path)  # type: ignore[call-arg]


def plot_run(r: SimResult, out: Path, *, observer: bool) -> list[Path]:
    """Every figure of a run written into `out` as <name>.png; returns the paths written."""
    return [save(fig, out / f"{name}.png") for name, fig in figures(r, observer=observer).items()]


# ============================================================================ comparison
_COMPARED = (("e1", "position error e1 = q - x_d", "rad", True, "compare_e1"),
             ("e2", "velocity error e2 = dq - alpha", "rad/s", False, "compare_e2"),
             ("tau", "control torque tau", "N m", False, "compare_tau"))


def _overlay(results: dict[str, SimResult], attr: str, unit: str, axes: np.ndarray, windows: list[Window], *,
             bound: bool, settle: float | None = None) -> None:
    """One signal of every run, overlaid per joint, in each window's column of `axes`; e1 with
    +-k_q; each run's stop (or first breach) marked in its colour."""
    first = next(iter(results.values()))
    longest = max(results.values(), key=lambda x: x.steps)  # the bound is the same for every run
    for c, window in enumerate(windows):
        for j, ax in enumerate(axes[:, c]):
            ax.axhline(0.0, color="k", lw=0.5)
            for i, (name, r) in enumerate(results.items()):  # the runs first: first in the legend
                rows = _rows(r.t, window)
                ax.plot(r.t[rows], getattr(r, attr)[rows, j], color=f"C{i}", ls=_STYLES[i % len(_STYLES)],
                        lw=1.4 if i == 0 else 1.1, label=name, zorder=3)
            if bound:
                kq = longest.kq[:, j]
                if (kq < UNCONSTRAINED).all():
                    ax.plot(longest.t, kq, color="k", lw=0.9, label="± k_q")
                    ax.plot(longest.t, -kq, color="k", lw=0.9)
                elif c == 0:
                    _note(ax, f"k_q = {kq[0]:.3g} rad: off the scale")
            ax.set_xlim(*window)
            if c == 0:
                ax.set_ylabel(f"{first.joint_names[j]} [{unit}]", fontsize=9)
            elif settle is not None:
                _own_scale(ax, [getattr(r, attr)[:, j] for r in results.values()], [r.t for r in results.values()],
                           settle)
    for i, (name, r) in enumerate(results.items()):
        stop = _stop(r)
        if stop is not None:
            _mark_stop(axes, windows, r, color=f"C{i}", values=getattr(r, attr) if bound else None,
                       label=f"{name}: {stop[1]}")


def _split_of(results: dict[str, SimResult], attr: str) -> tuple[float, tuple[float, float] | None]:
    """The compared runs' end time and common split (the latest of the complete runs')."""
    longest = max(results.values(), key=lambda x: x.steps)
    t_end = float(longest.t[-1]) if longest.steps else 0.0
    if attr == "e1":
        return t_end, None
    found = [transient_split(r.t, getattr(r, attr)) for r in results.values() if r.steps == longest.steps]
    splits = [s for s in found if s is not None]
    if not splits:
        return t_end, None
    return t_end, (max(s[0] for s in splits), max(s[1] for s in splits))


def compare_figure(results: dict[str, SimResult], attr: str, *, title: str = "",
                   path: str | Path | None = None) -> Figure:
    """One compared signal (`e1`, `e2` or `tau`) of every run, overlaid per joint."""
    what, unit, bound = {a: (w, u, b) for a, w, u, b, _ in _COMPARED}[attr]
    first = next(iter(results.values()))
    t_end, split = _split_of(results, attr)
    windows = _windows(t_end, split)
    fig, axes = _figure(first.n, [1.0, 2.6] if split else [1.0], f"{title}: {what}" if title else what)
    _overlay(results, attr, unit, axes, windows, bound=bound, settle=None if split is None else split[1])
    _window_titles(axes, windows)
    _finish(fig, axes)
    return _maybe_save(fig, path)


def comparison_figures(results: dict[str, SimResult], *, title: str = "") -> dict[str, Figure]:
    """compare_e1, compare_e2, compare_tau (one signal each) and comparison (the three side by
    side, one row per joint), by name."""
    figs = {file: compare_figure(results, attr, title=title) for attr, _, _, _, file in _COMPARED}
    first = next(iter(results.values()))
    layout = []  # (attr, windows, first column index, settle)
    ratios: list[float] = []
    for attr, *_ in _COMPARED:
        t_end, split = _split_of(results, attr)
        windows = _windows(t_end, split)
        layout.append((attr, windows, len(ratios), None if split is None else split[1]))
        ratios += [3.2] if split is None else [1.0, 2.2]
    fig, axes = _figure(first.n, ratios, f"{title}: " + ", ".join(results), width=4.6 * len(_COMPARED) + 1.0)
    for (attr, windows, c0, settle), (_, what, unit, bound, _) in zip(layout, _COMPARED, strict=True):
        block = axes[:, c0:c0 + len(windows)]
        _overlay(results, attr, unit, block, windows, bound=bound, settle=settle)
        if len(windows) == 1:
            block[0, 0].set_title(what, fontsize=9)
        else:  # the narrow transient panel gets the signal's symbol only
            block[0, 0].set_title(f"{attr}: first {windows[0][1]:g} s", fontsize=9)
            block[0, 1].set_title(f"{what}, t ≥ {windows[1][0]:g} s (own scale)", fontsize=9)
    _finish(fig, axes)
    figs["comparison"] = fig
    return figs


def plot_comparison(results: dict[str, SimResult], out: Path, *, title: str = "") -> list[Path]:
    """The overlaid figures of the runs of one scenario under several barriers, written into
    `out`: compare_e1.png (with +-k_q and the breaches), compare_e2.png, compare_tau.png and
    comparison.png. Returns the paths written."""
    return [save(fig, out / f"{name}.png") for name, fig in comparison_figures(results, title=title).items()]
