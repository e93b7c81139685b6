"""summary.md and the figures of a finished sweep, chosen by its shape.

- two or more grid axes: heatmap_<metric>.png over the first two (the median over the
  other axes and the draws when a cell holds several runs; each cell names its breaches);
- one grid axis and no draws: <metric>_vs_<axis>.png;
- random draws: histograms.png (the metric's distribution per grid point) and draws.png
  (the draws of the first two random columns, one panel per grid point, breaches marked).
"""

from __future__ import annotations

import math
import statistics
from collections import Counter, defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .spec import Sweep
from .table import breached, failed

if TYPE_CHECKING:
    from .runner import Outcome

_DPI = 110
MAX_PANELS = 6  # grid points shown in draws.png


def write_report(outcome: Outcome, out: Path, *, plots: bool = True) -> list[Path]:
    from ..output import write_text

    path = out / "summary.md"
    figures = figures_for(outcome, out) if plots else []
    write_text(summary(outcome, [p.name for p in figures]), path)
    return [path, *figures]


def _label(sweep: Sweep, point: int) -> str:
    values = sweep.point_values(point)
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in values.items()) or "all runs"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def by_point(outcome: Outcome) -> dict[int, list[dict[str, Any]]]:
    samples = outcome.sweep.samples or 1
    groups: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for r in outcome.rows:
        groups[r["run"] // samples].append(r)
    return dict(sorted(groups.items()))


def summary(outcome: Outcome, figures: list[str]) -> str:
    s = outcome.sweep
    rows = outcome.rows
    feasible = [r for r in rows if r["feasible"]]
    held = [r for r in feasible if not breached(r) and not failed(r)]
    lines = [f"# Sweep {s.name}", ""]
    if s.description:
        lines += [s.description, ""]
    lines += [
        f"- sweep file: `{s.file}`; base scenario: `{s.base_file}`",
        f"- {s.size} runs ({s.shape}" + (f", seed {s.seed}" if s.seed is not None else "") + "); joints: "
        + ", ".join(f"{j + 1} = {n}" for j, n in enumerate(s.joint_names)),
        "- varied: " + "; ".join(_axis_text(a) for a in s.axes),
        f"- feasible: {len(feasible)}; infeasible: {len(outcome.infeasible)}; bound kept: {len(held)}; "
        f"breached: {len(outcome.breached)}; failed (non-finite): {len(outcome.failed)}",
        f"- rms e1 after t = {s.transient:g} s; heatmap and histogram metric: `{s.metric}`",
    ]
    if outcome.ran:
        tp = outcome.throughput
        lines.append(f"- this session: {outcome.ran} runs on {outcome.backend} in {outcome.wall_time_s:.1f} s"
                     + (f", {outcome.run_steps} run-steps, {tp:,.0f} run-steps/s" if tp else ""))
    lines += ["", "## Per grid point", "",
              "| grid point | runs | feasible | bound kept | breached | failed | "
              f"median {s.metric} | max {s.metric} |", "|---|---|---|---|---|---|---|---|"]
    for point, group in by_point(outcome).items():
        f = [r for r in group if r["feasible"]]
        vals = _values(f, s.metric)
        b, x = sum(map(breached, f)), sum(map(failed, f))
        lines.append(f"| {_label(s, point)} | {len(group)} | {len(f)} | {len(f) - b - x} of {len(f)} | {b} | {x} "
                     f"| {_fmt(statistics.median(vals)) if vals else '-'} | {_fmt(max(vals)) if vals else '-'} |")
    reasons = Counter(r["reason"] for r in outcome.infeasible)
    if reasons:
        lines += ["", "## Infeasible runs", "", "| runs | reason |", "|---|---|"]
        lines += [f"| {k} | {_md(reason)} |" for reason, k in reasons.most_common(10)]
        if len(reasons) > 10:
            lines.append(f"| {sum(reasons.values()) - sum(k for _, k in reasons.most_common(10))} | "
                         f"({len(reasons) - 10} other reasons) |")
    breaches = outcome.breached
    if breaches:
        lines += ["", "## First breaches", "", "| run | " + " | ".join(s.columns) + " | t [s] | joint | by [rad] |",
                  "|---|" + "---|" * (len(s.columns) + 3)]
        for r in breaches[:20]:
            lines.append(f"| {r['run']} | " + " | ".join(_fmt(r[c]) for c in s.columns)
                         + f" | {_fmt(r['breach_t'])} | {r['breach_joint'] or '-'} | {_fmt(r['breach_by'])} |")
        if len(breaches) > 20:
            lines.append(f"| ... | {len(breaches) - 20} more in sweep.csv |" + " |" * (len(s.columns) + 2))
    if outcome.failed:
        lines += ["", "## Failed runs", ""] + [f"- run {r['run']}: {_md(r['failure'])}" for r in outcome.failed[:20]]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def _axis_text(a) -> str:
    if not a.random:
        return f"`{a.key}` grid {_fmt(list(a.values))}"
    if a.kind == "uniform":
        return f"`{a.key}` uniform [{_fmt(a.a)}, {_fmt(a.b)}]"
    return f"`{a.key}` normal (mean {_fmt(a.a)}, std {_fmt(a.b)})"


def _md(text: Any) -> str:
    return str(text).replace("|", "\\|")


def _values(rows: list[dict[str, Any]], metric: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(metric)
        if isinstance(v, bool):
            v = float(v)
        if isinstance(v, (int, float)) and math.isfinite(v):
            out.append(float(v))
    return out


# ====================================================================== figures
def figures_for(outcome: Outcome, out: Path) -> list[Path]:
    s = outcome.sweep
    if not any(r["feasible"] for r in outcome.rows):
        return []
    import matplotlib

    matplotlib.use("Agg")
    paths = []
    grid = [a for a in s.grid_axes if len(a.values) > 1]  # a grid of one value is a setting, not an axis
    if len(grid) >= 2:
        paths.append(_heatmap(outcome, out / f"heatmap_{_safe(s.metric)}.png"))
    elif len(grid) == 1 and not s.random_axes:
        paths.append(_line(outcome, out / f"{_safe(s.metric)}_vs_{_safe(grid[0].key)}.png"))
    if s.random_axes:
        paths.append(_histograms(outcome, out / "histograms.png"))
        paths.append(_draws(outcome, out / "draws.png"))
    return paths


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    if fig.get_layout_engine() is None:
        fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=_DPI)
    plt.close(fig)
    tmp.replace(path)
    return path


def _heatmap(outcome: Outcome, path: Path) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np

    s = outcome.sweep
    ax_y, ax_x = [a for a in s.grid_axes if len(a.values) > 1][:2]
    cells: dict[tuple[int, int], list[dict[str, Any]]] = defaultdict(list)
    index = {a.key: {repr(v): i for i, v in enumerate(a.values)} for a in (ax_x, ax_y)}
    for point, group in by_point(outcome).items():
        values = s.point_values(point)
        cells[(index[ax_y.key][repr(values[ax_y.key])], index[ax_x.key][repr(values[ax_x.key])])] += group
    z = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(ax_x.values), 1.4 + 0.9 * len(ax_y.values)))
    for (i, j), group in cells.items():
        vals = _values([r for r in group if r["feasible"]], s.metric)
        if vals:
            z[i, j] = statistics.median(vals)
    im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label=s.metric + (" (median)" if len(outcome.rows) > z.size else ""))
    finite = z[np.isfinite(z)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    for (i, j), group in cells.items():
        f = [r for r in group if r["feasible"]]
        light = bool(f) and hi > lo and (z[i, j] - lo) / (hi - lo) > 0.6  # viridis is light at the top
        b = sum(map(breached, f))
        text = "infeasible" if not f else f"{z[i, j]:.3g}" + (f"\n{b} breached" if b else "")
        if f and len(f) < len(group):
            text += f"\n{len(group) - len(f)} infeasible"
        ax.text(j, i, text, ha="center", va="center", fontsize=8,
                color="red" if b else ("0.4" if not f else ("black" if light else "white")))
    ax.set_xticks(range(len(ax_x.values)), [_fmt(v) for v in ax_x.values])
    ax.set_yticks(range(len(ax_y.values)), [_fmt(v) for v in ax_y.values])
    ax.set_xlabel(ax_x.key)
    ax.set_ylabel(ax_y.key)
    ax.set_title(f"{s.name}: {s.metric}")
    return _save(fig, path)


def _line(outcome: Outcome, path: Path) -> Path:
    import matplotlib.pyplot as plt

    s = outcome.sweep
    axis = next(a for a in s.grid_axes if len(a.values) > 1)
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    xs = list(range(len(axis.values)))
    ys = [_values([r], s.metric)[0] if r["feasible"] and _values([r], s.metric) else math.nan for r in outcome.rows]
    ax.plot(xs, ys, "o-", color="C0")
    for x, r in zip(xs, outcome.rows):
        if breached(r):
            ax.plot(x, ys[x], "x", color="red", ms=10, mew=2)
        elif not r["feasible"]:
            ax.annotate("infeasible", (x, 0), xycoords=("data", "axes fraction"), ha="center", va="bottom",
                        fontsize=8, color="0.4")
    ax.set_xticks(xs, [_fmt(v) for v in axis.values])
    ax.set_xlabel(axis.key)
    ax.set_ylabel(s.metric)
    ax.set_title(f"{s.name}: {s.metric} (x: breached)")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _histograms(outcome: Outcome, path: Path) -> Path:
    import matplotlib.pyplot as plt
    import numpy as np

    s = outcome.sweep
    groups = by_point(outcome)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    every = _values([r for r in outcome.rows if r["feasible"]], s.metric)
    # the same bin edges for every group (a list: matplotlib's stubs take a sequence, not an array)
    bins: int | list[float] = np.histogram_bin_edges(
        every, bins=min(40, max(5, int(math.sqrt(len(every)))))).tolist() if every else 10
    for k, (point, group) in enumerate(groups.items()):
        f = [r for r in group if r["feasible"]]
        vals = _values(f, s.metric)
        b = sum(map(breached, f)) + sum(map(failed, f))
        ax.hist(vals, bins=bins, histtype="step", lw=1.6, color=f"C{k % 10}",
                label=f"{_label(s, point)}: {len(f) - b} of {len(f)} feasible keep the bound")
    if s.metric.startswith("max_e1_over_kq"):
        ax.axvline(1.0, color="red", ls="--", lw=1.0, label="|e1| = k_q")
    ax.set_xlabel(s.metric)
    ax.set_ylabel("runs")
    ax.set_title(f"{s.name}: {len(outcome.rows)} runs ({s.shape})")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _draws(outcome: Outcome, path: Path) -> Path:
    import matplotlib.pyplot as plt

    s = outcome.sweep
    cols = [c for a in s.random_axes for c in a.columns]
    groups = list(by_point(outcome).items())[:MAX_PANELS]
    n = len(groups)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n + 1.0, 4.2), squeeze=False, sharex=True, sharey=True,
                             layout="constrained")
    x_col = cols[0]
    y_col = cols[1] if len(cols) > 1 else s.metric
    every = _values([r for r in outcome.rows if r["feasible"]], s.metric)
    lo, hi = (min(every), max(every)) if every else (0.0, 1.0)
    for ax, (point, group) in zip(axes[0], groups):
        def pick(rows, col):
            return [r.get(col) if r.get(col) is not None else math.nan for r in rows]

        broke = [r for r in group if breached(r)]
        bad = [r for r in group if failed(r)]
        held = [r for r in group if r["feasible"] and not breached(r) and not failed(r)]
        off = [r for r in group if not r["feasible"]]
        sc = ax.scatter(pick(held, x_col), pick(held, y_col), c=pick(held, s.metric), s=12, cmap="viridis",
                        vmin=lo, vmax=hi, label=f"bound kept ({len(held)})")
        ax.scatter(pick(broke, x_col), pick(broke, y_col), marker="x", color="red", s=30,
                   label=f"breached ({len(broke)})")
        if bad:
            ax.scatter(pick(bad, x_col), pick(bad, y_col), marker="s", color="black", s=20,
                       label=f"failed ({len(bad)})")
        if off:
            ax.scatter(pick(off, x_col), pick(off, y_col), marker=".", color="0.6", s=10,
                       label=f"infeasible ({len(off)})")
        ax.set_title(_label(s, point), fontsize=9)
        ax.set_xlabel(x_col)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(y_col)
    fig.colorbar(sc, ax=list(axes[0]), label=s.metric)
    fig.suptitle(f"{s.name}: draws" + (f" (first {MAX_PANELS} grid points)" if len(by_point(outcome)) > n else ""))
    return _save(fig, path)
