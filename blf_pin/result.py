"""The result of a run: arrays named as in the CSV contract, and the metrics of DESIGN.md.

Every array has one row per control step, including t = 0, and one column per joint in
model order: q, dq, qd (= x_d), e1, e2, kq, tau, f, fhat. kq is inf when unconstrained.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .exceptions import ConstraintBreach, SimulationError

SIGNALS = ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat")


@dataclass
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

    @classmethod
    def allocate(cls, name: str, joint_names: tuple[str, ...], t: np.ndarray, dt: float) -> SimResult:
        n = len(joint_names)
        arrays: dict[str, Any] = {s: np.full((t.size, n), np.nan) for s in SIGNALS}
        return cls(name=name, joint_names=tuple(joint_names), dt=dt, t=t.copy(), planned_steps=t.size, **arrays)

    def truncate(self, rows: int) -> None:
        """Keep the first `rows` steps (a run that stopped early keeps what it computed)."""
        self.t = self.t[:rows]
        for s in SIGNALS:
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
        return self.failure is None and self.steps == self.planned_steps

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

    def e1_over_kq(self) -> np.ndarray:
        """|e1| / k_q per step and joint (0 where unconstrained)."""
        return np.abs(self.e1) / self.kq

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
                "max_e1_over_kq": _max(self.e1_over_kq()[:, j]),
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
            "constraint_satisfied": self.constraint_satisfied,
            "transient_s": transient,
            "breach": None if breach is None else {
                "t": breach.t, "step": breach.step, "joint": breach.joint,
                "abs_e1": abs(breach.e1), "k_q": breach.k_q, "by": abs(breach.e1) - breach.k_q},
            "failure": None if self.failure is None else str(self.failure),
            "csv_joints": {str(j + 1): name for j, name in enumerate(self.joint_names)},  # q_1 -> joint name
            "joints": joints,
        }

    # ------------------------------------------------------------------ table
    def columns(self) -> list[str]:
        """CSV header: t, then q_1..q_n, dq_1..dq_n, ... (1-based joint indices)."""
        return ["t"] + [f"{s}_{j + 1}" for s in SIGNALS for j in range(self.n)]

    def table(self) -> np.ndarray:
        """All logged signals as one (steps, 1 + 9 n) array in CSV column order."""
        return np.column_stack([self.t] + [getattr(self, s) for s in SIGNALS])


def _max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x
    return float(np.max(x)) if x.size else None


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x  # a run stopped by a breach may end on a non-finite row
    if not x.size:
        return None
    with np.errstate(over="ignore"):  # values near 1e200 (a diverging run): the rms is inf
        return float(np.sqrt(np.mean(x * x)))
