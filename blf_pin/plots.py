"""Figures of a run, like the paper's figures 1-13 (matplotlib, PNG, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .result import SimResult  # noqa: E402

_DPI = 110


def _grid(n: int, title: str):
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 1.2 + 2.0 * n), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def _save(fig, path: Path) -> Path:
    axes = fig.get_axes()
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=_DPI)
    plt.close(fig)
    tmp.replace(path)
    return path


def plot_tracking(r: SimResult, path: Path) -> Path:
    """q and x_d per joint, with the error envelope x_d +- k_q and the constraint c +- k_c."""
    fig, axes = _grid(r.n, f"{r.name}: tracking")
    for j, ax in enumerate(axes):
        ax.plot(r.t, r.qd[:, j], "k--", lw=1.0, label="x_d")
        ax.plot(r.t, r.q[:, j], "C0", lw=1.2, label="q")
        kq = r.kq[:, j]
        if r.lower is not None:  # asymmetric limits: lower < q < upper
            _limit_lines(ax, r.t, r.lower[:, j], r.upper[:, j])
        elif (kq < 1e6).all():
            ax.fill_between(r.t, r.qd[:, j] - kq, r.qd[:, j] + kq, color="C0", alpha=0.12, label="x_d ± k_q")
            if r.center is not None and r.X1 is not None:
                kc = kq + r.X1[j]
                ax.plot(r.t, r.center[j] + kc, "C3", lw=0.8, label="c ± k_c")
                ax.plot(r.t, r.center[j] - kc, "C3", lw=0.8)
        ax.set_ylabel(f"{r.joint_names[j]} [rad]")
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    return _save(fig, path)


def plot_error(r: SimResult, path: Path) -> Path:
    """e1 per joint with its bound +-k_q."""
    fig, axes = _grid(r.n, f"{r.name}: position error e1 = q - x_d")
    for j, ax in enumerate(axes):
        ax.plot(r.t, r.e1[:, j], "C0", lw=1.2, label="e1")
        kq = r.kq[:, j]
        if r.ka is not None:  # asymmetric: e1 in (-k_a, k_b)
            _limit_lines(ax, r.t, -r.ka[:, j], r.kb[:, j], ("-k_a = lower - x_d", "k_b = upper - x_d"))
        elif (kq < 1e6).all():
            ax.plot(r.t, kq, "C3", lw=0.9, label="± k_q")
            ax.plot(r.t, -kq, "C3", lw=0.9)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{r.joint_names[j]} [rad]")
        ax.legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def _limit_lines(ax, t, lower, upper, labels=("lower", "upper")) -> None:
    """The finite parts of two limits (an absent side is +-inf and not drawn)."""
    for values, style, label in ((lower, "C2", labels[0]), (upper, "C3", labels[1])):
        if np.isfinite(values).all() and (np.abs(values) < 1e6).all():
            ax.plot(t, values, style, lw=0.9, label=label)


def plot_torque(r: SimResult, path: Path) -> Path:
    """The applied torque, and with an actuator stage the law's command and +-effort."""
    if r.tau_cmd is None:
        return _simple(r, path, "tau", "control torque tau", "N m")
    fig, axes = _grid(r.n, f"{r.name}: torque: applied tau and commanded tau_cmd")
    for j, ax in enumerate(axes):
        ax.plot(r.t, r.tau_cmd[:, j], "C1--", lw=1.0, label="tau_cmd")
        ax.plot(r.t, r.tau[:, j], "C0", lw=1.2, label="tau (applied)")
        if r.effort is not None and np.isfinite(r.effort[j]):
            ax.axhline(r.effort[j], color="C3", lw=0.8, label="± effort")
            ax.axhline(-r.effort[j], color="C3", lw=0.8)
        ax.set_ylabel(f"{r.joint_names[j]} [N m]")
        ax.legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def _simple(r: SimResult, path: Path, attr: str, title: str, unit: str) -> Path:
    fig, axes = _grid(r.n, f"{r.name}: {title}")
    data = getattr(r, attr)
    for j, ax in enumerate(axes):
        ax.plot(r.t, data[:, j], "C0", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{r.joint_names[j]} [{unit}]")
    return _save(fig, path)


def plot_disturbance(r: SimResult, path: Path) -> Path:
    """The disturbance f acting on the plant against the observer's estimate f_hat."""
    fig, axes = _grid(r.n, f"{r.name}: disturbance f and estimate f_hat")
    for j, ax in enumerate(axes):
        ax.plot(r.t, r.f[:, j], "k", lw=1.2, label="f")
        ax.plot(r.t, r.fhat[:, j], "C1--", lw=1.2, label="f_hat")
        ax.set_ylabel(f"{r.joint_names[j]} [N m]")
        ax.legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def plot_run(r: SimResult, out: Path, *, observer: bool) -> list[Path]:
    """Every figure of a run into `out`; returns the paths written."""
    paths = [
        plot_tracking(r, out / "tracking.png"),
        plot_error(r, out / "position_error.png"),
        _simple(r, out / "velocity_error.png", "e2", "velocity error e2 = dq - alpha", "rad/s"),
        plot_torque(r, out / "torque.png"),
    ]
    if observer:
        paths.append(plot_disturbance(r, out / "disturbance.png"))
    return paths


# ---- comparison figures ----
_STYLES = ("-", "--", ":", "-.")


def _overlay(results: dict[str, SimResult], path: Path, attr: str, title: str, unit: str, *,
             bound: bool = False, axes=None) -> None:
    """One signal of every run, overlaid per joint; e1 with +-k_q and a cross at each breach."""
    own = axes is None
    if own:
        first = next(iter(results.values()))
        fig, axes = _grid(first.n, title)
    for i, (name, r) in enumerate(results.items()):
        style = dict(color=f"C{i}", ls=_STYLES[i % len(_STYLES)], lw=1.3 if i == 0 else 1.1)
        data = getattr(r, attr)
        for j, ax in enumerate(axes):
            ax.plot(r.t, data[:, j], label=name, **style)
            breach = r.breach
            if bound and breach is not None and breach.joint == r.joint_names[j]:
                ax.plot([breach.t], [breach.e1], "x", color=f"C{i}", ms=8, mew=2)
    for j, ax in enumerate(axes):
        ax.axhline(0.0, color="k", lw=0.5)
        if bound:
            # the bound is the same for every run (same scenario): draw it from the longest run
            r = max(results.values(), key=lambda x: x.steps)
            kq = r.kq[:, j]
            if (kq < 1e6).all():
                ax.plot(r.t, kq, color="k", lw=0.9, label="± k_q")
                ax.plot(r.t, -kq, color="k", lw=0.9)
            else:
                ax.text(0.99, 0.04, f"k_q = {kq[0]:.3g}: the bound is off the scale", transform=ax.transAxes,
                        fontsize=7, ha="right")
        ax.set_ylabel(f"{next(iter(results.values())).joint_names[j]} [{unit}]")
    axes[0].legend(loc="upper right", fontsize=7, ncol=len(results) + 1)  # the same on every joint
    if own:
        _save(fig, path)


def plot_comparison(results: dict[str, SimResult], out: Path, *, title: str = "") -> list[Path]:
    """Overlaid figures of the runs of one scenario under several barriers, into `out`.

    compare_e1.png (with +-k_q and the breaches), compare_e2.png, compare_tau.png, and
    comparison.png: the three as columns of one figure, one row per joint.
    """
    specs = [("e1", "position error e1 = q - x_d", "rad", True, "compare_e1.png"),
             ("e2", "velocity error e2 = dq - alpha", "rad/s", False, "compare_e2.png"),
             ("tau", "control torque tau", "N m", False, "compare_tau.png")]
    paths = []
    for attr, what, unit, bound, file in specs:
        _overlay(results, out / file, attr, f"{title}: {what}", unit, bound=bound)
        paths.append(out / file)
    n = next(iter(results.values())).n
    fig, grid = plt.subplots(n, 3, figsize=(15.0, 1.2 + 2.4 * n), sharex=True, squeeze=False)
    fig.suptitle(f"{title}: " + ", ".join(results))
    for col, (attr, what, unit, bound, _) in enumerate(specs):
        _overlay(results, out, attr, what, unit, bound=bound, axes=grid[:, col])
        grid[0, col].set_title(what, fontsize=9)
        grid[-1, col].set_xlabel("t [s]")
    height = fig.get_size_inches()[1]
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.2 / height))  # room for the suptitle
    tmp = out / ".comparison.tmp.png"
    fig.savefig(tmp, dpi=_DPI)
    plt.close(fig)
    tmp.replace(out / "comparison.png")
    paths.append(out / "comparison.png")
    return paths
