"""The sweep's batched engine: a chunk's runs simulated together by blf_pin.batch.

`simulate_batched(runs, base)` is ENGINES["batched"]: the runs the batch supports (grouped by
robot, dt, duration, barrier and observer on/off; a chunk is one group by construction) go
through `blf_pin.batch.simulate_batch`, the rest (`--save-runs`, which needs each run's
trajectory, and the scenarios `blf_pin.batch.unsupported` names) through the single-run
engine. Its rows have table.metric_row's columns and values (to rounding).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import fast
from ..batch import RunSummary, batch_key, simulate_batch, unsupported
from .table import JOINT_METRICS

if TYPE_CHECKING:
    from ..scenario import Scenario
    from .engine import Base

# OpenMP threads of the batched Pinocchio calls; 1 unless BLF_PIN_BATCH_THREADS says otherwise
# (measured on the 2-core machine: threads lose to --jobs processes, see README)
THREADS = max(1, int(os.environ.get("BLF_PIN_BATCH_THREADS", "1") or 1))

# Fewer runs than this in a group go one by one: a batched step costs ~100 numpy calls plus
# Pinocchio per run, so a small batch loses to single runs. Measured crossover (paper case 2
# and the Panda, run-steps/s against B): B ~ 12-16 against the compiled single run (17 us/step),
# B ~ 4 against the numpy path's (45 us/step).
MIN_BATCH = {True: 16, False: 4}  # keyed by blf_pin.fast.enabled()


def simulate_batched(runs: list[tuple[int, Scenario]], base: Base) -> Iterator[tuple[int, dict[str, Any]]]:
    """ENGINES["batched"]: the chunk's supported runs in one batch (MIN_BATCH of them at least),
    the others one by one."""
    from .engine import simulate_single

    if base.runs_dir is not None:  # each run's own files need its whole trajectory
        yield from simulate_single(runs, base)
        return
    single = [(r, s) for r, s in runs if unsupported(s) is not None]
    groups: dict[tuple, list[tuple[int, Scenario]]] = {}
    for r, s in runs:
        if unsupported(s) is None:
            groups.setdefault(batch_key(s), []).append((r, s))
    smallest = MIN_BATCH[fast.enabled()]
    for group in groups.values():
        if len(group) < smallest:
            single.extend(group)
            continue
        summaries = simulate_batch([s for _, s in group], transient=base.transient, threads=THREADS)
        for (r, s), summary in zip(group, summaries):
            yield r, summary_row(summary, s)
    if single:
        yield from simulate_single(single, base)


def summary_row(m: RunSummary, scenario: Scenario) -> dict[str, Any]:
    """table.metric_row's columns from a batched run's summary (same rules: the `all` values
    are the max / min / rms / sum over joints, None when a joint's is)."""
    joints = m.joints
    n = len(joints)

    def agg(attr: str, how: str) -> float | None:
        vals = [getattr(j, attr) for j in joints]
        if any(v is None for v in vals):
            return None
        if how == "max":
            return max(vals)
        if how == "min":
            return min(vals)
        if how == "sum":
            return float(sum(vals))
        return (sum(v * v for v in vals) / n) ** 0.5

    b = m.breach
    row: dict[str, Any] = {
        "feasible": True, "reason": None,
        "constraint_satisfied": m.constraint_satisfied,
        "breach_t": None if b is None else b["t"], "breach_joint": None if b is None else b["joint"],
        "breach_by": None if b is None else abs(b["e1"]) - b["k_q"],
        "min_margin": agg("min_margin", "min"), "max_e1_over_kq": agg("max_e1_over_kq", "max"),
        "rms_e1_after_transient": agg("rms_e1_after_transient_all", "rms"), "rms_e2": agg("rms_e2_all", "rms"),
        "max_abs_tau": agg("max_abs_tau", "max"), "tau_squared_integral": agg("tau_squared_integral", "sum"),
        "t_within_5pct_kq0": agg("t_within_5pct_kq0", "max"), "t_within_5pct_e1_0": agg("t_within_5pct_e1_0", "max"),
        "completed": m.completed, "stopped_at": m.stopped_at, "failure": m.failure,
        "steps": m.steps, "warnings": " | ".join(scenario.warnings) or None,
    }
    for j, joint in enumerate(joints):
        for name in JOINT_METRICS:
            value = getattr(joint, name)
            row[f"{name}_{j + 1}"] = value
    row["wall_time_s"] = m.wall_time_s
    # plain Python values, as metric_row's (the table writes floats with repr)
    return {k: float(v) if isinstance(v, np.floating) else bool(v) if isinstance(v, np.bool_) else v
            for k, v in row.items()}
