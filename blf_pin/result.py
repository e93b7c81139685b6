"""The result of a run: arrays named as in the CSV contract, and the metrics of DESIGN.md.

Every array has one row per control step, including t = 0, and one column per joint in
model order: q, dq, qd (= x_d), e1, e2, kq, tau, f, fhat. kq is inf when unconstrained.
Two optional groups (absent from the paper's form, whose columns stay as DESIGN.md section 4
fixes them): with asymmetric limits, kq is the bound on the side of e1 (|e1| < kq still
means inside) and ka = x_d - lower, kb = upper - x_d follow kq; with an actuator stage
(`actuators.saturation: clip`), tau is the applied torque and tau_cmd (the law's) follows fhat.
A run that stopped early (a breach, a non-finite value, Ctrl-C) keeps every step up to
then and says so: `status`, its repr, `warnings` and `raise_for_failure()`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import ConstraintBreach, Interrupted, MissingExtra, SimulationError

if TYPE_CHECKING:
    import pandas
    from matplotlib.figure import Figure

SIGNALS = ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat")
OPTIONAL = ("ka", "kb", "tau_cmd", "lower", "upper")  # None unless the run has them


def _csv_signals(result: SimResult) -> list[str]:
    """The CSV's signal groups in order: ka, kb after kq and tau_cmd after fhat when present."""
    out = []
    for s in SIGNALS:
        out.append(s)
        if s == "kq" and result.ka is not None:
            out += ["ka", "kb"]
        if s == "fhat" and result.tau_cmd is not None:
            out.append("tau_cmd")
    return out


@dataclass(repr=False)
class SimResult:
    """Logged closed-loop run. Shapes: t (N,), every signal (N, n)."""

    name: str
    joint_names: tuple[str, ...]
    dt: float  # [s]
    t: np.ndarray  # [s]
    q: np.ndarray  # [rad]
    dq: np.ndarray  # [rad/s]
    qd: np.ndarray  # reference x_d [rad]
    e1: np.ndarray  # q - x_d [rad]
    e2: np.ndarray  # q' - alpha [rad/s]
    kq: np.ndarray  # error bound k_q [rad]
    tau: np.ndarray  # control torque [N m]
    f: np.ndarray  # disturbance acting on the plant [N m]
    fhat: np.ndarray  # observer estimate [N m] (0 without observer)
    planned_steps: int = 0  # control steps the run was to have, t = 0 included
    wall_time_s: float = 0.0
    failure: SimulationError | None = None  # why the run stopped early, if it did
    first_breach: ConstraintBreach | None = None  # first breach when runs go on past one
    effort: np.ndarray | None = None  # URDF effort limits [N m], for the metrics
    center: np.ndarray | None = None  # constraint centre c [rad]: |q - c| < k_c = k_q + X1
    X1: np.ndarray | None = None  # [rad]
    extra: dict[str, Any] = field(default_factory=dict)
    ka: np.ndarray | None = None  # asymmetric limits: x_d - lower [rad]
    kb: np.ndarray | None = None  # upper - x_d [rad]
    lower: np.ndarray | None = None  # the limits themselves [rad] (for figures)
    upper: np.ndarray | None = None
    tau_cmd: np.ndarray | None = None  # actuator stage: the law's torque [N m] (tau: the applied one)

    @classmethod
    def allocate(cls, name: str, joint_names: tuple[str, ...], t: np.ndarray, dt: float) -> SimResult:
        n = len(joint_names)
        arrays: dict[str, Any] = {s: np.full((t.size, n), np.nan) for s in SIGNALS}
        return cls(name=name, joint_names=tuple(joint_names), dt=dt, t=t.copy(), planned_steps=t.size, **arrays)

    def truncate(self, rows: int) -> None:
        """Keep the first `rows` steps (a run that stopped early keeps what it computed)."""
        self.t = self.t[:rows]
        for s in SIGNALS + OPTIONAL:
            if getattr(self, s) is not None:
                setattr(self, s, getattr(self, s)[:rows])

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def steps(self) -> int:
        return int(self.t.size)

    @property
    def completed(self) -> bool:
        """No failure, and the last logged step is the last planned one (t = k dt)."""
        return self.failure is None and self.steps > 0 and round(float(self.t[-1]) / self.dt) + 1 == self.planned_steps

    @property
    def breach(self) -> ConstraintBreach | None:
        """The breach that stopped the run, or the first one recorded."""
        if isinstance(self.failure, ConstraintBreach):
            return self.failure
        return self.first_breach

    @property
    def constraint_satisfied(self) -> bool:
        """|e1| < k_q at every logged step (and the run did not stop on a breach)."""
        if self.breach is not None:
            return False
        with np.errstate(invalid="ignore"):
            return bool(np.all(np.abs(self.e1) < self.kq))

    @property
    def e1_over_kq(self) -> np.ndarray:
        """|e1| / k_q per step and joint (0 where unconstrained)."""
        return np.abs(self.e1) / self.kq

    @property
    def status(self) -> str:
        """`completed`, `completed, bound breached` (a run that went on past a breach),
        `breached` (stopped at one), `failed` (a value stopped being finite), `interrupted`."""
        if isinstance(self.failure, Interrupted):
            return "interrupted"
        if isinstance(self.failure, ConstraintBreach):
            return "breached"
        if self.failure is not None:
            return "failed"
        if self.first_breach is not None:
            return "completed, bound breached"
        return "completed" if self.completed else "incomplete"

    @property
    def warnings(self) -> list[str]:
        """What a user of this result should be told (empty for a run that completed within its
        bound); `blf_pin.run` emits each as a `BlfWarning`."""
        done = f"{self.steps} of {self.planned_steps} steps"
        if isinstance(self.failure, Interrupted):
            return [f"{self.name}: {self.failure}; the result holds {done}"]
        if self.failure is not None:
            return [f"{self.name}: run stopped: {self.failure}; the result holds {done}"]
        if self.first_breach is not None:
            return [f"{self.name}: the run went on past a breach: {self.first_breach}"]
        return []

    def raise_for_failure(self) -> SimResult:
        """Raise the failure that stopped the run (`ConstraintBreach`, `SimulationError`,
        `Interrupted`), or the first breach of a run that went on past one; else return self."""
        if self.failure is not None:
            raise self.failure
        if self.first_breach is not None:
            raise self.first_breach
        return self

    def __repr__(self) -> str:
        where = ""
        if self.failure is not None or self.first_breach is not None:
            stop = self.failure if self.failure is not None else self.first_breach
            where = f" at t = {stop.t:.6g} s"  # type: ignore[union-attr]
            b = self.breach
            if b is not None and (self.failure is None or b is self.failure):
                where += f" ({b.joint}: |e1| = {abs(b.e1):.3g} >= k_q = {b.k_q:.3g})"
        every = self.extra.get("every", 1)
        if every > 1:
            steps = f"{self.steps} rows (every {ordinal(every)} of {self.planned_steps} steps of {self.dt:g} s)"
        elif self.steps == self.planned_steps:
            steps = f"{self.steps} steps of {self.dt:g} s"
        else:
            steps = f"{self.steps}/{self.planned_steps} steps of {self.dt:g} s"
        return f"<SimResult {self.name!r}: {self.n} joints, {steps}, {self.status}{where}>"

    # ------------------------------------------------------------------ metrics
    def metrics(self, *, transient: float = 5.0) -> dict[str, Any]:
        """The metrics.json content (DESIGN.md section 4). RMS 'after' uses t >= transient [s]."""
        simulated = float(self.t[-1]) if self.steps else 0.0
        after = self.t >= transient
        joints = []
        for j, name in enumerate(self.joint_names):
            e1, tau = self.e1[:, j], self.tau[:, j]
            item: dict[str, Any] = {
                "name": name,
                "max_abs_e1": _max(np.abs(e1)),
                "max_e1_over_kq": _max(self.e1_over_kq[:, j]),
                "rms_e1": _rms(e1),
                "rms_e1_after_transient": _rms(e1[after]) if after.any() else None,
                "rms_e2": _rms(self.e2[:, j]),
                "max_abs_tau": _max(np.abs(tau)),
                "tau_squared_integral": float(np.sum(tau[:-1] ** 2) * self.dt) if self.steps > 1 else 0.0,
                "rms_f_minus_fhat_after_transient": _rms((self.f - self.fhat)[after, j]) if after.any() else None,
            }
            if self.effort is not None:
                effort = float(self.effort[j])
                item["effort"] = effort if np.isfinite(effort) else None
                peak = item["max_abs_tau"]  # None when no torque of the run was finite
                item["max_abs_tau_over_effort"] = peak / effort if np.isfinite(effort) and peak is not None else None
            if self.tau_cmd is not None:
                cmd = self.tau_cmd[:, j]
                item["max_abs_tau_cmd"] = _max(np.abs(cmd))
                # steps whose command the clip changed (the applied torque at the limit)
                item["saturated_fraction"] = float(np.mean(cmd != tau)) if self.steps else 0.0
            if self.lower is not None and self.upper is not None:  # asymmetric limits (with ka, kb)
                item["min_margin_to_limit"] = _min(np.minimum(self.q[:, j] - self.lower[:, j],
                                                              self.upper[:, j] - self.q[:, j]))
            joints.append(item)
        breach = self.breach
        return {
            "scenario": self.name,
            "steps": self.steps,
            "planned_steps": self.planned_steps,
            "completed": self.completed,
            "dt": self.dt,
            "simulated_time_s": simulated,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": simulated / self.wall_time_s if self.wall_time_s > 0 else None,
            "us_per_step": 1e6 * self.wall_time_s / self.steps if self.steps else None,
            "status": self.status,
            # not known for a run stopped before its end by the user
            "constraint_satisfied": None if isinstance(self.failure, Interrupted) else self.constraint_satisfied,
            "transient_s": transient,
            "breach": None if breach is None else {
                "t": breach.t, "step": breach.step, "joint": breach.joint,
                "abs_e1": abs(breach.e1), "k_q": breach.k_q, "by": abs(breach.e1) - breach.k_q,
                **({} if (limit := getattr(breach, "limit", None)) is None else {"limit": limit[0]})},
            "failure": None if self.failure is None else str(self.failure),
            "csv_joints": {str(j + 1): name for j, name in enumerate(self.joint_names)},  # q_1 -> joint name
            "joints": joints,
        }

    # ------------------------------------------------------------------ table and data frame
    @property
    def columns(self) -> list[str]:
        """CSV header: t, then q_1..q_n, dq_1..dq_n, ... (1-based joint indices)."""
        return ["t"] + [f"{s}_{j + 1}" for s in _csv_signals(self) for j in range(self.n)]

    @property
    def table(self) -> np.ndarray:
        """All logged signals as one (steps, 1 + 9 n) array (more with the optional groups) in CSV
        column order (a new array)."""
        return np.column_stack([self.t] + [getattr(self, s) for s in _csv_signals(self)])

    def every(self, n: int) -> SimResult:
        """The result at every n-th step, t = 0 and the last step always kept (for files and
        figures: the metrics of the decimated result are those of its rows only)."""
        if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
            raise ValueError(f"log every n-th step: n must be a positive integer, got {n!r}")
        if n == 1 or self.steps <= 2:
            return self
        rows = np.arange(0, self.steps, int(n))
        if rows[-1] != self.steps - 1:
            rows = np.append(rows, self.steps - 1)
        extra = dict(self.extra, every=int(n) * self.extra.get("every", 1))
        return replace(self, t=self.t[rows], extra=extra,
                       **{s: getattr(self, s)[rows] for s in SIGNALS + OPTIONAL if getattr(self, s) is not None})

    def to_dataframe(self, *, flat: bool = False) -> pandas.DataFrame:
        """Every logged signal as a pandas DataFrame indexed by time t [s].

        Columns are a MultiIndex (signal, joint) with joint names: `df["e1"]` is the joints'
        e1 (one column per joint), `df["e1", "joint2"]` one series. `flat=True` names them
        `e1[joint2]` instead. Units are those of the CSV (SI). `df.attrs` holds name, dt and
        status. Needs pandas (`pip install 'blf-pin[pandas]'`).
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingExtra("SimResult.to_dataframe", "pandas", "pandas") from None
        signals = _csv_signals(self)  # with ka, kb, tau_cmd when the run has them
        if flat:
            columns = pd.Index([f"{s}[{j}]" for s in signals for j in self.joint_names])
        else:
            columns = pd.MultiIndex.from_product([signals, self.joint_names], names=["signal", "joint"])
        df = pd.DataFrame(self.table[:, 1:], index=pd.Index(self.t, name="t"), columns=columns)
        df.attrs.update(name=self.name, dt=self.dt, status=self.status)
        return df

    # ------------------------------------------------------------------ figures
    def plot(self, which: str | None = None, *, path: str | Path | None = None) -> Figure | dict[str, Figure]:
        """The run's figures (matplotlib): all of them as {name: Figure}, or the one named
        (`tracking`, `position_error`, `velocity_error`, `torque`, `disturbance`, or the signal
        `q`, `e1`, `e2`, `tau`, `f`). With `path` (a folder for all, a file for one) they are
        also written as PNG."""
        from . import plots

        return plots.plot_result(self, which, path=path)


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, ..., 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x
    return float(np.max(x)) if x.size else None


def _min(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x
    return float(np.min(x)) if x.size else None


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x  # a run stopped by a breach may end on a non-finite row
    if not x.size:
        return None
    with np.errstate(over="ignore"):  # values near 1e200 (a diverging run): the rms is inf
        return float(np.sqrt(np.mean(x * x)))
