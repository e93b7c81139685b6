"""The sweep table: one row per run, its columns, and sweep.csv (append, resume, sort).

Columns, in order:

    run                                   the run id (grid point * samples + draw)
    <varied values>                       one column per key (lists: key_1 .. key_n)
    feasible, reason                      false + the validation message for an infeasible run
    constraint_satisfied                  |e1| < k_q at every step (DESIGN.md section 4)
    breach_t, breach_joint, breach_by     the first breach [s], its joint, |e1| - k_q [rad]
    min_margin, max_e1_over_kq,           over the joints (as `blf-pin compare`'s `all` row:
    rms_e1_after_transient, rms_e2,       max of maxima, min of margins, rms over joints,
    max_abs_tau, tau_squared_integral,    sum of the effort integrals)
    t_within_5pct_kq0, t_within_5pct_e1_0
    completed, stopped_at, failure        the run ended early: when, and why if not by a breach
    steps, warnings                       the scenario's warnings, joined by " | "
    <metric>_<j> for each joint j         the run's metrics.json per joint, and compare's
                                          per-joint margin, settling times and bound
    wall_time_s                           the only column that differs between two sweeps

Values are written with repr() (floats round-trip exactly), booleans as true/false,
missing values (None) as empty cells.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..compare import summarize
from ..exceptions import ConstraintBreach, ScenarioError

if TYPE_CHECKING:
    from ..result import SimResult
    from ..scenario import Scenario

RUN_METRICS = ("constraint_satisfied", "breach_t", "breach_joint", "breach_by", "min_margin", "max_e1_over_kq",
               "rms_e1_after_transient", "rms_e2", "max_abs_tau", "tau_squared_integral", "t_within_5pct_kq0",
               "t_within_5pct_e1_0", "completed", "stopped_at", "failure", "steps", "warnings")
# per joint: metrics.json's, then compare's (summarize) that metrics.json does not have
JOINT_METRICS = ("max_abs_e1", "max_e1_over_kq", "rms_e1", "rms_e1_after_transient", "rms_e2", "max_abs_tau",
                 "tau_squared_integral", "rms_f_minus_fhat_after_transient", "max_abs_tau_over_effort",
                 "min_margin", "t_within_5pct_kq0", "t_within_5pct_e1_0", "bound_held")
_FROM_SUMMARY = ("min_margin", "t_within_5pct_kq0", "t_within_5pct_e1_0", "bound_held")
_INT = {"run", "steps"}
_BOOL = {"feasible", "constraint_satisfied", "completed"} | {"bound_held"}
_TEXT = {"reason", "breach_joint", "failure", "warnings"}


def metric_columns(n: int) -> list[str]:
    """The metric columns of a table of n joints (those a heatmap may show)."""
    return list(RUN_METRICS) + [f"{m}_{j + 1}" for m in JOINT_METRICS for j in range(n)]


def columns(varied: Sequence[str], n: int) -> list[str]:
    """Every column of the table, in order."""
    return ["run", *varied, "feasible", "reason", *metric_columns(n), "wall_time_s"]


def metric_row(result: SimResult, scenario: Scenario, *, transient: float) -> dict[str, Any]:
    """The metric columns of a run that was simulated (feasible)."""
    with np.errstate(over="ignore", invalid="ignore"):  # a run that diverged has inf metrics, not warnings
        m = result.metrics(transient=transient)
        rows = summarize(result, scenario.barrier, transient=transient)
    total = rows[-1]
    failure = result.failure
    row: dict[str, Any] = {
        "feasible": True, "reason": None,
        "constraint_satisfied": m["constraint_satisfied"],
        "breach_t": total.breach_t, "breach_joint": total.breach_joint, "breach_by": total.breach_by,
        "min_margin": total.min_margin, "max_e1_over_kq": total.max_e1_over_kq,
        "rms_e1_after_transient": total.rms_e1_after_transient, "rms_e2": total.rms_e2,
        "max_abs_tau": total.max_abs_tau, "tau_squared_integral": total.tau_squared_integral,
        "t_within_5pct_kq0": total.t_within_5pct_kq0, "t_within_5pct_e1_0": total.t_within_5pct_e1_0,
        "completed": m["completed"], "stopped_at": total.stopped_at,
        "failure": None if failure is None or isinstance(failure, ConstraintBreach) else str(failure),
        "steps": m["steps"], "warnings": " | ".join(scenario.warnings) or None,
    }
    for j, joint in enumerate(m["joints"]):
        for name in JOINT_METRICS:
            value = getattr(rows[j], name) if name in _FROM_SUMMARY else joint.get(name)
            row[f"{name}_{j + 1}"] = value
    row["wall_time_s"] = result.wall_time_s
    return row


def infeasible_row(reason: str) -> dict[str, Any]:
    """The metric columns of a run whose resolved scenario did not validate."""
    return {"feasible": False, "reason": reason}


def failed(row: dict[str, Any]) -> bool:
    """A run that failed other than by a breach (non-finite values)."""
    return bool(row.get("feasible")) and row.get("failure") is not None


def breached(row: dict[str, Any]) -> bool:
    """A run that breached the bound (and did not fail otherwise)."""
    return bool(row.get("feasible")) and row.get("constraint_satisfied") is False and row.get("failure") is None


# ====================================================================== CSV
def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def parse(column: str, text: str) -> Any:
    """A cell read back to the value that was written."""
    if text == "":
        return None
    base = column.rsplit("_", 1)[0] if column.rsplit("_", 1)[-1].isdigit() else column
    if column in _INT:
        return int(text)
    if column in _BOOL or base in _BOOL:
        return text == "true"
    if column in _TEXT or base in _TEXT:
        return text
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


class TableFile:
    """sweep.csv, appended a chunk of rows at a time (flushed and synced: a crash loses only
    the chunks not yet written)."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self.path = path
        self.header = list(header)
        new = not path.exists() or path.stat().st_size == 0
        self._fh = open(path, "a", encoding="utf-8", newline="")
        self._writer = csv.writer(self._fh, lineterminator="\n")
        if new:
            self._writer.writerow(self.header)
            self._sync()

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow([cell(row.get(c)) for c in self.header])
        self._sync()

    def _sync(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_table(path: Path, header: Sequence[str]) -> list[dict[str, Any]]:
    """The rows of an existing sweep.csv (resume). A last line cut short by a crash is dropped
    from the file; a header that is not `header` is refused (the table is of another sweep)."""
    with open(path, "rb") as fh:
        data = fh.read()
    cut = data.rfind(b"\n") + 1  # everything after the last newline is a row cut short
    if cut < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        data = data[:cut]
    lines = list(csv.reader(io.StringIO(data.decode("utf-8"))))
    if not lines:
        return []
    if lines[0] != list(header):
        raise ScenarioError("--resume: the table's columns are not this sweep's (was it started by another "
                            "sweep or blf-pin version?); choose another --out", file=str(path))
    rows = []
    for line in lines[1:]:
        if len(line) != len(header):
            raise ScenarioError(f"--resume: a row has {len(line)} cells, expected {len(header)}; the table is "
                                "damaged", file=str(path))
        rows.append({c: parse(c, t) for c, t in zip(header, line)})
    return rows


def write_sorted(path: Path, header: Sequence[str], rows: Sequence[dict[str, Any]]) -> None:
    """The finished table in run order, replacing the file at once (never half-written)."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        for row in rows:
            writer.writerow([cell(row.get(c)) for c in header])
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def same_value(a: Any, b: Any) -> bool:
    """Cell equality with nan == nan (for comparing tables)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b
