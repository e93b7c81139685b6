"""Compare barriers on one scenario: the paper's section 4.3 (case 3), for any robot.

Every barrier runs the same scenario: same robot, reference, bound k_q(t), gains k1, K2,
observer and disturbance; only V(e, k) changes (DESIGN.md section 1):

    alpha = x_d' - k1 e1 - k_q' B,     tau = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi,

with phi = dV/de and B = (dV/dk)/(dV/de) of that barrier. `quadratic` (V = e^2/2, phi = e,
B = 0) is the unconstrained backstepping / computed-torque law. The runs are independent
and each is done in its own process (it re-loads the scenario file: the Pinocchio model is
not shared across processes).

A breach is a result, not a failure: a constraining barrier's run stops at the first step
with |e1_j| >= k_q,j (its barrier is undefined beyond), the quadratic law's run carries on
and its first breach is recorded. Per joint j the comparison reports

    max |e1_j| / k_q,j                  rms e1_j for t >= transient       rms e2_j
    max |tau_j|                         int tau_j^2 dt (effort, ZOH: sum tau_k^2 dt)
    t_kq0:  first t* with |e1_j(t)| <= 0.05 k_q,j(0) for every logged t >= t*
    t_e0:   first t* with |e1_j(t)| <= 0.05 |e1_j(0)| for every logged t >= t*
    margin: min_t (k_q,j - |e1_j|)  (< 0: how far the bound was exceeded)

t_kq0 is the issue's "time to enter and stay within 5% of the bound's initial value"; it
is 0 whenever 0.05 k_q(0) exceeds every error, e.g. with k_q = 1e8 in case 3, where t_e0
(settling to 5% of the initial error) is the meaningful one. Both are None ("never") when
the last logged sample is outside, or the run stopped early; t_e0 is None ("n/a") on a joint
that starts on its reference (e1(0) = 0: no band to settle into), and `all` takes the
joints where it applies. The row `all` aggregates the
joints: max of maxima, times and margins; rms over all joints; sum of the effort integrals.

The same code path compares saturation handling (`saturation=`, `--saturation`): each run
is one (barrier, mode) variant, mode none (the law's torque applied, no limit), clip, or
auxiliary (clip + the anti-windup compensation of docs/saturation.md), with the scenario's
`actuators.effort`; the table then adds the largest commanded torque and the fraction of
steps saturated (max over joints). A run's label (its folder) is the barrier, the mode,
or barrier-mode when both vary.
"""

from __future__ import annotations

import csv
import io
import math
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .barrier import BARRIERS
from .exceptions import (
    ConstraintBreach,
    InputTypeError,
    Interrupted,
    MissingExtra,
    ModelError,
    ScenarioError,
    SimulationError,
    printable,
)
from .result import SimResult
from .saturation import SATURATION_MODES
from .workers import WorkerPool

if TYPE_CHECKING:
    from .scenario import Scenario

SETTLE_FRACTION = 0.05  # "within 5%" of the settling times
TRANSIENT = 5.0  # [s], start of the "after the transient" window of rms e1


def parse_barriers(text: str) -> tuple[str, ...]:
    """Barrier names of the --barriers option: comma-separated, known, each once."""
    names = tuple(part.strip() for part in text.split(","))
    known = ", ".join(BARRIERS)
    for name in names:
        if name not in BARRIERS:
            raise ScenarioError(f"unknown barrier {name!r}; known: {known}", key="--barriers")
        if names.count(name) > 1:
            raise ScenarioError(f"barrier {name!r} given more than once", key="--barriers")
    return names


def settling_time(t: np.ndarray, e: np.ndarray, threshold: float) -> float | None:
    """First t* such that |e(t)| <= threshold at every logged t >= t*; None if never."""
    outside = np.flatnonzero(~(np.abs(e) <= threshold))
    if outside.size == 0:
        return float(t[0]) if t.size else None
    i = int(outside[-1]) + 1
    return float(t[i]) if i < t.size else None


@dataclass(frozen=True)
class Row:
    """One row of the comparison table: one barrier and one joint (or `all` joints)."""

    barrier: str
    joint: str
    bound_held: bool
    max_e1_over_kq: float | None
    rms_e1_after_transient: float | None  # [rad]
    rms_e2: float | None  # [rad/s]
    max_abs_tau: float | None  # [N m]
    tau_squared_integral: float | None  # [N^2 m^2 s]
    t_within_5pct_kq0: float | None  # [s]
    t_within_5pct_e1_0: float | None  # [s]
    min_margin: float | None  # min_t (k_q - |e1|) [rad]; < 0 after a breach
    breach_t: float | None  # [s], the run's first breach (on any joint: the same on every row of a run)
    breach_joint: str | None
    breach_by: float | None  # |e1| - k_q at the first breach [rad]
    stopped_at: float | None  # [s], the last logged time when the run stopped early
    failure: str | None  # why a run failed other than by a breach (non-finite values)
    saturation: str | None = None  # the saturation handling compared (none, clip, auxiliary), if any
    max_abs_tau_cmd: float | None = None  # [N m], the law's command (with an actuator stage)
    saturated_fraction: float | None = None  # steps whose command was clipped
    max_abs_e1: float | None = None  # [rad]
    rms_e1: float | None = None  # [rad], over the whole run
    abs_e1_0: float | None = None  # |e1(0)| [rad] (max over joints for `all`); 0: t_e0 does not apply


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def summarize(result: SimResult, barrier: str, *, transient: float = TRANSIENT,
              saturation: str | None = None) -> tuple[Row, ...]:
    """The comparison rows of one run: one per joint, then `all`."""
    b = result.breach
    failure = None if result.failure is None or isinstance(result.failure, ConstraintBreach) else str(result.failure)
    # the run-level fields; the metrics are filled in per joint and for `all` below
    base = Row(
        barrier=barrier, joint="all", bound_held=result.constraint_satisfied,
        max_e1_over_kq=None, rms_e1_after_transient=None, rms_e2=None, max_abs_tau=None,
        tau_squared_integral=None, t_within_5pct_kq0=None, t_within_5pct_e1_0=None, min_margin=None,
        breach_t=None if b is None else b.t, breach_joint=None if b is None else b.joint,
        breach_by=None if b is None else abs(b.e1) - b.k_q,
        stopped_at=None if result.completed or not result.steps else float(result.t[-1]), failure=failure,
        saturation=saturation,
    )
    t, after = result.t, result.t >= transient
    with np.errstate(invalid="ignore"):
        abs_e1 = np.abs(result.e1)
        ratio = abs_e1 / result.kq
        margin = result.kq - abs_e1
    rows = []
    for j, name in enumerate(result.joint_names):
        e1 = result.e1[:, j]
        tau = result.tau[:, j]
        kq0 = float(result.kq[0, j]) if result.steps else math.nan
        e0 = abs(float(e1[0])) if result.steps else 0.0
        done = result.completed
        rows.append(replace(
            base,
            joint=name,
            bound_held=bool(np.all(abs_e1[:, j] < result.kq[:, j])),
            max_e1_over_kq=_finite_max(ratio[:, j]),
            rms_e1_after_transient=_rms(e1[after]) if after.any() else None,
            rms_e2=_rms(result.e2[:, j]),
            max_abs_tau=_finite_max(np.abs(tau)),
            tau_squared_integral=float(np.sum(tau[:-1] ** 2) * result.dt) if result.steps > 1 else 0.0,
            t_within_5pct_kq0=settling_time(t, e1, SETTLE_FRACTION * kq0) if done and math.isfinite(kq0) else None,
            t_within_5pct_e1_0=settling_time(t, e1, SETTLE_FRACTION * e0) if done and e0 > 0 else None,
            min_margin=_finite_min(margin[:, j]),
            max_abs_tau_cmd=None if result.tau_cmd is None else _finite_max(np.abs(result.tau_cmd[:, j])),
            saturated_fraction=None if result.tau_cmd is None or not result.steps
            else float(np.mean(result.tau_cmd[:, j] != tau)),
            max_abs_e1=_finite_max(abs_e1[:, j]),
            rms_e1=_rms(e1[np.isfinite(e1)]),
            abs_e1_0=e0 if result.steps else None,
        ))
    n = len(rows)

    def agg(attr: str, how: str) -> float | None:
        vals = [getattr(r, attr) for r in rows]
        if attr == "t_within_5pct_e1_0":  # over the joints it applies to (e1(0) != 0)
            vals = [v for v, r in zip(vals, rows, strict=True) if r.abs_e1_0 != 0.0]
            if not vals:
                return None
        if any(v is None for v in vals):
            return None
        if how == "max":
            return max(vals)
        if how == "min":
            return min(vals)
        if how == "sum":
            return float(sum(vals))
        return math.sqrt(sum(v * v for v in vals) / n)  # rms over joints (equal sample counts)

    rows.append(replace(
        base,
        max_e1_over_kq=agg("max_e1_over_kq", "max"),
        rms_e1_after_transient=agg("rms_e1_after_transient", "rms"),
        rms_e2=agg("rms_e2", "rms"),
        max_abs_tau=agg("max_abs_tau", "max"),
        tau_squared_integral=agg("tau_squared_integral", "sum"),
        t_within_5pct_kq0=agg("t_within_5pct_kq0", "max"),
        t_within_5pct_e1_0=agg("t_within_5pct_e1_0", "max"),
        min_margin=agg("min_margin", "min"),
        max_abs_tau_cmd=agg("max_abs_tau_cmd", "max"),
        saturated_fraction=agg("saturated_fraction", "max"),
        max_abs_e1=agg("max_abs_e1", "max"),
        rms_e1=agg("rms_e1", "rms"),
        abs_e1_0=agg("abs_e1_0", "max"),
    ))
    return tuple(rows)


def _finite_max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else None


def _finite_min(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.min()) if x.size else None


# ====================================================================== running
@dataclass(frozen=True)
class _Task:
    """What a worker process needs: a scenario file, a barrier, where to write (or None)."""

    path: str
    barrier: str
    out: str | None
    plots: bool
    transient: float
    saturation: str | None = None  # none, clip, auxiliary: the actuator stage of this run (None: the scenario's)
    raw: Any = None  # the scenario's input mapping (overrides applied), re-validated in the worker
    base_dir: str = "."
    label: str = ""  # the run's name in the comparison (default: the barrier)


def _run_task(task: _Task) -> SimResult:
    """Worker: load the scenario, run it under one barrier, write its own files."""
    import warnings

    from .exceptions import BlfWarning
    from .scenario import load_scenario, scenario_from_dict

    with warnings.catch_warnings():  # shown once, when the parent loaded the scenario
        warnings.simplefilter("ignore", BlfWarning)
        # the parent's scenario as it was given (a Scenario.replace'd one too), else the file
        scenario = (scenario_from_dict(task.raw, base_dir=task.base_dir, file=task.path) if task.raw is not None
                    else load_scenario(task.path))
    return _run_loaded(scenario, task)


def _run_indexed(item: tuple[int, _Task]) -> SimResult:
    return _run_task(item[1])


def _run_loaded(scenario: Scenario, task: _Task) -> SimResult:
    from .simulate import run

    if task.saturation is not None:
        scenario = with_saturation(scenario, task.saturation)
    result = run(scenario, barrier=task.barrier, stop_on_breach=True)
    if isinstance(result.failure, Interrupted):  # Ctrl-C: stop the comparison; this run is dropped
        raise KeyboardInterrupt
    if task.out is not None:
        write_barrier_run(scenario, result, task.barrier, Path(task.out), plots=task.plots, transient=task.transient)
    return result


def with_saturation(scenario: Scenario, mode: str) -> Scenario:
    """The scenario with its actuator stage set to `mode` (none, clip, auxiliary), the rest of its
    `actuators` section (effort, K_xi) kept."""
    import warnings

    from .exceptions import BlfWarning

    if mode not in SATURATION_MODES:
        raise ScenarioError(f"unknown saturation handling {mode!r}; known: {', '.join(SATURATION_MODES)}",
                            key="--saturation")
    raw = scenario.raw or {}
    section = dict(raw.get("actuators") or {})
    section["saturation"] = "none" if mode == "none" else "clip"
    section["compensation"] = "auxiliary" if mode == "auxiliary" else "none"
    if mode != "auxiliary":
        section.pop("K_xi", None)
    with warnings.catch_warnings():  # the scenario's own warnings were shown when it was loaded
        warnings.simplefilter("ignore", BlfWarning)
        return scenario.replace({"actuators": section})


def parse_saturation(text: str) -> tuple[str, ...]:
    """Modes of the --saturation option: comma-separated, known, each once."""
    names = tuple(part.strip() for part in text.split(","))
    for name in names:
        if name not in SATURATION_MODES:
            raise ScenarioError(f"unknown saturation handling {name!r}; known: {', '.join(SATURATION_MODES)}",
                                key="--saturation")
    if len(set(names)) != len(names):
        raise ScenarioError(f"expected distinct names, got {list(names)}", key="--saturation")
    return names


def _worker_failure(scenario: Scenario, task: _Task, error: BaseException) -> SimResult:
    """The result of a barrier whose worker failed for a reason other than the run itself
    (killed, out of memory, a bug): no step, and the failure in one line."""
    text = str(error).strip().splitlines()
    detail = f"{type(error).__name__}: {text[0]}" if text else type(error).__name__
    result = SimResult.allocate(scenario.name, scenario.joint_names, np.zeros(0), scenario.dt)
    result.planned_steps = int(round(scenario.duration / scenario.dt)) + 1
    result.failure = SimulationError(f"its worker process failed ({printable(detail)})", t=0.0, step=0)
    return result


def _run_parallel(scenario: Scenario, tasks: list[_Task], workers: int,
                  on_done: Callable[[str, SimResult], None] | None) -> list[SimResult]:
    results: list[SimResult | None] = [None] * len(tasks)
    with WorkerPool(workers) as pool:  # an error stops them
        for (i, _), result, error in pool.map_unordered(_run_indexed, list(enumerate(tasks))):
            if isinstance(error, (ScenarioError, ModelError, MissingExtra)):  # e.g. the scenario file changed
                raise error
            if isinstance(error, KeyboardInterrupt):
                raise KeyboardInterrupt
            results[i] = result if error is None else _worker_failure(scenario, tasks[i], error)
            if on_done is not None:
                on_done(tasks[i].label or tasks[i].barrier, results[i])
    return results  # type: ignore[return-value]


def write_barrier_run(scenario: Scenario, result: SimResult, barrier: str, out: Path, *, plots: bool,
                      transient: float = TRANSIENT) -> list[Path]:
    """One run's own files (DESIGN.md section 4) in `out`; scenario.yaml names its barrier."""
    from .output import write_run
    from .scenario import dump_resolved

    resolved = dict(scenario.resolved)
    resolved["controller"] = dict(resolved["controller"], barrier=barrier)
    metrics = result.metrics(transient=transient)
    metrics["barrier"] = barrier
    if scenario.actuators is not None:
        metrics["saturation"] = scenario.actuators.mode
    if scenario.path is not None:
        metrics["scenario_file"] = str(scenario.path)
    return write_run(result, metrics, dump_resolved(replace(scenario, barrier=barrier, resolved=resolved)), out,
                     plots=plots, observer=scenario.kf is not None)


@dataclass(frozen=True)
class Comparison:
    """The runs of one scenario under several barriers, in the order given."""

    scenario: str
    barriers: tuple[str, ...]  # the runs' labels: barrier names (or modes, barrier-mode: `variants`)
    results: tuple[SimResult, ...]
    transient: float = TRANSIENT
    variants: tuple[tuple[str, str | None], ...] | None = None  # per run (barrier, saturation mode)

    def result(self, barrier: str) -> SimResult:
        return self.results[self.barriers.index(barrier)]

    @property
    def saturation(self) -> bool:
        """True when the runs compare saturation handling."""
        return self.variants is not None and any(m is not None for _, m in self.variants)

    def rows(self) -> list[Row]:
        """Every row: per run, its joints then `all`."""
        variants = self.variants or tuple((b, None) for b in self.barriers)
        pairs = zip(variants, self.results, strict=True)
        return [row for (b, m), r in pairs for row in summarize(r, b, transient=self.transient, saturation=m)]

    def summary(self) -> list[Row]:
        """The `all` row of each barrier."""
        return [row for row in self.rows() if row.joint == "all"]

    @property
    def failed(self) -> tuple[str, ...]:
        """Barriers whose run failed other than by a breach (e.g. non-finite values)."""
        return tuple(b for b, r in zip(self.barriers, self.results, strict=True)
                     if r.failure is not None and not isinstance(r.failure, ConstraintBreach))


def run_comparison(scenario: Scenario, barriers: Sequence[str] | None = None, *, out: Path | None = None,
                   plots: bool = True, workers: int | None = None, transient: float = TRANSIENT,
                   saturation: Sequence[str] | None = None,
                   on_done: Callable[[str, SimResult], None] | None = None) -> Comparison:
    """Run `scenario` under each barrier (default: its `compare.barriers`), and with `saturation`
    (modes none, clip, auxiliary) under each mode too (then the barriers default to the
    scenario's own barrier; `()`: the scenario's `compare.saturation`).

    With a scenario loaded from a file and more than one worker, each run is done in its own
    process (workers default to min(runs, os.cpu_count())); otherwise in this one. With `out`,
    each run writes its own files to out/<label>/ (see write_barrier_run; the label is the
    barrier, the mode, or barrier-mode when both vary). `on_done(label, result)` is called as
    each run finishes. A run that fails in its worker for another reason than its values (the
    process was killed, ...) is a failed result with no step. Ctrl-C or SIGTERM cancels the
    runs not started, ends the workers at once and raises KeyboardInterrupt; the folders of the
    runs that finished stay in `out`.
    """
    from .scenario import Scenario as _Scenario

    if not isinstance(scenario, _Scenario):
        raise InputTypeError(f"expected a Scenario (blf_pin.load_scenario), got {type(scenario).__name__}",
                             key="run_comparison")
    if barriers is not None and (isinstance(barriers, str) or not isinstance(barriers, Sequence)):
        raise InputTypeError(f"expected a list of barrier names, got {printable(repr(barriers))[:80]}",
                             key="barriers")
    if saturation is not None and (isinstance(saturation, str) or not isinstance(saturation, Sequence)):
        raise InputTypeError(f"expected a list of saturation modes, got {printable(repr(saturation))[:80]}",
                             key="saturation")
    if barriers is None and saturation is not None:
        barriers = (scenario.barrier,)
    names = tuple(barriers) if barriers is not None else tuple(scenario.compare_barriers)
    for name in names:
        if not isinstance(name, str) or name not in BARRIERS:
            raise ScenarioError(f"unknown barrier {printable(repr(name))[:80]}; known: {', '.join(BARRIERS)}",
                                key="barriers")
    if len(set(names)) != len(names) or not names:
        raise ScenarioError(f"expected distinct barrier names, got {list(names)}", key="barriers")
    modes: tuple[str | None, ...] = (None,)
    if saturation is not None:
        modes = parse_saturation(",".join(saturation)) if saturation else tuple(scenario.compare_saturation)
    variants = tuple((b, m) for b in names for m in modes)
    labels = tuple(b if m is None else m if len(names) == 1 else f"{b}-{m}" for b, m in variants)
    if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise ScenarioError(f"expected a positive number of worker processes, got {workers!r}", key="workers")
    if workers is None:
        workers = min(len(variants), os.cpu_count() or 1)
    tasks = [_Task(str(scenario.path) if scenario.path is not None else "", b,
                   None if out is None else str(Path(out) / label), plots, transient, m,
                   scenario.raw, str(scenario.base_dir), label)
             for (b, m), label in zip(variants, labels, strict=True)]
    if workers > 1 and scenario.path is not None and len(tasks) > 1:
        if out is not None and plots:
            from . import plots as _  # noqa: F401 (imported once here, inherited by forked workers)
        results = tuple(_run_parallel(scenario, tasks, min(workers, len(tasks)), on_done))
    else:
        done = []
        for task in tasks:
            done.append(_run_loaded(scenario, task))
            if on_done is not None:
                on_done(task.label or task.barrier, done[-1])
        results = tuple(done)
    return Comparison(scenario.name, labels, results, transient, variants if saturation is not None else None)


# ====================================================================== tables
_COLUMNS = (  # (header, Row attribute, format)
    ("barrier", "barrier", "s"),
    ("bound held", "bound_held", "b"),
    ("first breach", None, "breach"),
    ("max |e1|/k_q", "max_e1_over_kq", ".3g"),
    ("rms e1 t>={T} [rad]", "rms_e1_after_transient", ".3g"),
    ("rms e2 [rad/s]", "rms_e2", ".3g"),
    ("max |tau| [N m]", "max_abs_tau", ".4g"),
    ("int tau^2 dt [N^2 m^2 s]", "tau_squared_integral", ".5g"),
    ("t in 5% k_q(0) [s]", "t_within_5pct_kq0", ".3f"),
    ("t in 5% |e1(0)| [s]", "t_within_5pct_e1_0", ".3f"),
    ("min margin [rad]", "min_margin", ".3g"),
)


def _cell(row: Row, attr: str | None, fmt: str) -> str:
    if attr is None:  # the breach: when, which joint, by how much (on that joint's row and `all`)
        if row.breach_t is None or row.joint not in ("all", row.breach_joint):
            return "none" if row.failure is None else "failed"
        return f"t={row.breach_t:.3f} s {row.breach_joint} by {row.breach_by:.2g} rad"
    value = getattr(row, attr)
    if fmt == "b":
        return "yes" if value else "NO"
    if value is None and attr == "t_within_5pct_e1_0" and row.abs_e1_0 == 0.0:
        return "n/a"  # e1(0) = 0: "5% of the initial error" is no band at all
    if value is None:
        return "never" if attr.startswith("t_within") else "-"
    return format(value, fmt)


_SATURATION_COLUMNS = (  # after the barrier, when the runs compare saturation handling
    ("saturation", "saturation", "s"),
    ("max |e1| [rad]", "max_abs_e1", ".3g"),
    ("rms e1 [rad]", "rms_e1", ".3g"),
    ("max |tau_cmd| [N m]", "max_abs_tau_cmd", ".4g"),
    ("saturated", "saturated_fraction", ".2%"),
)


def _columns(c: Comparison) -> tuple[tuple[str, str | None, str], ...]:
    if not c.saturation:
        return _COLUMNS
    sat = _SATURATION_COLUMNS
    return _COLUMNS[:1] + sat[:1] + _COLUMNS[1:4] + sat[1:3] + _COLUMNS[4:7] + sat[3:] + _COLUMNS[7:]


def _headers(c: Comparison) -> list[str]:
    return [h.replace("{T}", f"{c.transient:g}s") for h, _, _ in _columns(c)]


def _grid(c: Comparison, rows: list[Row]) -> list[list[str]]:
    return [[_cell(r, attr, fmt) for _, attr, fmt in _columns(c)] for r in rows]


def notes(c: Comparison) -> list[str]:
    """What the table's terms mean, and what stopped or failed."""
    out = [
        f"Same scenario ({c.scenario}), gains, observer and disturbance for every barrier; one row per "
        "barrier aggregates the joints (max of maxima, times and margins; rms over joints; sum of efforts).",
        "t in 5% k_q(0): first t after which |e1| <= 0.05 k_q(0) and until the end of the run (0 when "
        "k_q is huge, e.g. 1e8); t in 5% |e1(0)|: the same against 5% of the initial error ('n/a' where e1(0) = 0; "
        "`all` over the joints where it applies); 'never': not by the end.",
        "min margin = min over t of k_q - |e1| (negative: the bound was exceeded by that much).",
    ]
    if c.saturation:
        out.append("saturation: none = the law's torque applied as asked (no limit), clip = clip(tau_cmd, -effort, "
                   "effort), auxiliary = clip + the anti-windup compensation (docs/saturation.md); max |tau| is the "
                   "applied torque, max |tau_cmd| the law's, saturated = the fraction of steps clipped (max over "
                   "joints).")
    for b, r in zip(c.barriers, c.results, strict=True):
        if isinstance(r.failure, ConstraintBreach):
            out.append(f"{b}: stopped at the breach (its barrier is undefined beyond |e1| = k_q): {r.failure}")
        elif r.failure is not None:
            out.append(f"{b}: FAILED: {r.failure}")
        elif r.first_breach is not None:
            out.append(f"{b}: does not enforce the bound; ran on past its first breach: {r.first_breach}")
    return out


def text_table(c: Comparison) -> str:
    """The summary table as aligned text (for the terminal)."""
    grid = [_headers(c)] + _grid(c, c.summary())
    widths = [max(len(r[i]) for r in grid) for i in range(len(grid[0]))]
    def line(r: list[str]) -> str:  # text columns to the left, numbers to the right
        return "  ".join(x.ljust(w) if i < text else x.rjust(w) for i, (x, w) in enumerate(zip(r, widths, strict=True)))

    text = 4 if c.saturation else 3

    return "\n".join(line(r) for r in grid)


def _md(headers: list[str], grid: list[list[str]]) -> list[str]:
    esc = [[x.replace("|", "\\|") for x in r] for r in [headers] + grid]
    return (["| " + " | ".join(esc[0]) + " |", "|" + "|".join(" --- " for _ in headers) + "|"]
            + ["| " + " | ".join(r) + " |" for r in esc[1:]])


def markdown(c: Comparison) -> str:
    """comparison.md: the summary table, the per-joint table and the notes."""
    per_joint = [r for r in c.rows() if r.joint != "all"]
    headers = _headers(c)
    what = "saturation handling" if c.saturation else "barriers"
    lines = [f"# Comparison of {what}: {c.scenario}", ""] + _md(headers, _grid(c, c.summary()))
    grid = [[g[0], r.joint] + g[1:] for r, g in zip(per_joint, _grid(c, per_joint), strict=True)]
    lines += ["", "## Per joint", ""] + _md([headers[0], "joint"] + headers[1:], grid)
    lines += ["", "## Notes", ""] + [f"- {n}" for n in notes(c)]
    return "\n".join(lines) + "\n"


def csv_text(c: Comparison) -> str:
    """comparison.csv: one row per barrier and joint (and `all`), every Row field, SI units."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    names = [f.name for f in fields(Row)]
    writer.writerow(names)
    for row in c.rows():
        writer.writerow(["" if getattr(row, n) is None else _csv_value(getattr(row, n)) for n in names])
    return buf.getvalue()


def _csv_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return format(x, ".12g")
    return str(x)


def write_comparison(c: Comparison, out: Path, *, plots: bool = True) -> list[Path]:
    """comparison.csv, comparison.md and (with plots) the overlaid figures, in `out` (each file
    written under a unique temporary name and renamed into place)."""
    from .output import for_plotting, private_folder, write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "comparison.csv", out / "comparison.md"]
    write_text(csv_text(c), written[0])
    write_text(markdown(c), written[1])
    if plots:
        from .plots import plot_comparison

        results = {b: for_plotting(r) for b, r in zip(c.barriers, c.results, strict=True)}
        with private_folder(out, "figures") as tmp, np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for path in plot_comparison(results, tmp, title=c.scenario):
                os.replace(path, out / path.name)
                written.append(out / path.name)
    return written
