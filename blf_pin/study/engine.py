"""A chunk of runs -> their table rows: the unit of work every backend executes.

    run_chunk(chunk) -> [row, ...]        (a module-level function: processes and Dask pickle it)

A chunk is a few runs of one sweep that share the batch key (the robot, dt, duration and
barrier their overrides give; see `batch_key`). `run_chunk` validates each run's resolved
scenario (an infeasible one becomes its row right away), then hands the feasible ones to
the chunk's engine in one call:

    engine(runs: list[(run id, Scenario)], base: Base) -> iterable of (run id, metric row)

The engine `single` simulates them one after another with `blf_pin.run`; a batched engine
registered in ENGINES takes the whole list as one batch (same robot, dt, duration and
barrier by construction) and returns the same metric rows (`table.metric_row`'s columns).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exceptions import BlfWarning, Interrupted, ScenarioError
from .robots import reuse_robots
from .table import infeasible_row, metric_row

if TYPE_CHECKING:
    from ..scenario import Scenario

# overrides that decide whether two runs can share a batch (and so a chunk)
BATCH_KEYS = ("controller.barrier", "dt", "duration")


@dataclass(frozen=True)
class Base:
    """What every run of a sweep shares; sent with each chunk (a few kB)."""

    data: dict[str, Any]  # the base scenario's raw mapping
    base_dir: str  # its relative paths start here
    file: str  # its name in messages
    transient: float  # [s], start of the rms e1 window
    runs_dir: str | None = None  # --save-runs: each run's files in runs_dir/<run id>/
    plots: bool = False  # with runs_dir: draw each run's figures too
    width: int = 1  # digits of the run ids in folder names


@dataclass(frozen=True)
class Chunk:
    """Runs executed together: (run id, overrides) pairs sharing a batch key."""

    base: Base
    runs: tuple[tuple[int, dict[str, Any]], ...]
    engine: str = "single"

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(r for r, _ in self.runs)


Engine = Callable[[list[tuple[int, "Scenario"]], Base], Iterable[tuple[int, dict[str, Any]]]]


def batch_key(overrides: Mapping[str, Any]) -> tuple:
    """Runs with equal keys have the same robot, dt, duration and barrier."""
    return tuple((k, repr(v)) for k, v in overrides.items() if k in BATCH_KEYS or k.startswith("robot."))


def resolve(base: Base, overrides: Mapping[str, Any]) -> Scenario:
    """A run's validated scenario: the base with the overrides, checked like a file."""
    from ..overrides import apply_overrides
    from ..scenario import scenario_from_dict

    return scenario_from_dict(apply_overrides(base.data, overrides, file=base.file), base_dir=base.base_dir,
                              file=base.file)


def reason(error: ScenarioError, base: Base) -> str:
    """The validation message without the base file's name (every row would repeat it)."""
    text = str(error)
    prefix = f"{base.file}: "
    return text[len(prefix):] if text.startswith(prefix) else text


def run_chunk(chunk: Chunk) -> list[dict[str, Any]]:
    """The rows of a chunk's runs (metric columns and `run`), in the chunk's order."""
    rows: dict[int, dict[str, Any]] = {}
    feasible: list[tuple[int, Scenario]] = []
    with reuse_robots(), warnings.catch_warnings():  # the base's robot is built once per chunk
        # a run's scenario warnings go to its row (`warnings`), not once per run to stderr
        warnings.simplefilter("ignore", BlfWarning)
        for run, overrides in chunk.runs:
            try:
                feasible.append((run, resolve(chunk.base, overrides)))
            except ScenarioError as error:
                rows[run] = infeasible_row(reason(error, chunk.base))
        if feasible:
            for run, row in ENGINES[chunk.engine](feasible, chunk.base):
                rows[run] = row
    return [{"run": run, **rows[run]} for run, _ in chunk.runs]


def warm_up() -> None:
    """Import what a run needs (a fresh worker process takes ~2 s), before the clock starts."""
    from .. import scenario, simulate  # noqa: F401
    from ..urdf import read_urdf  # noqa: F401

    try:
        import yourdfpy  # noqa: F401 (imported on the first URDF read otherwise)
    except ImportError:
        pass


def simulate_single(runs: list[tuple[int, Scenario]], base: Base) -> Iterator[tuple[int, dict[str, Any]]]:
    """The reference engine: each run on its own, exactly as `blf-pin run` does it."""
    from ..simulate import run

    for run_id, scenario in runs:
        result = run(scenario)
        if isinstance(result.failure, Interrupted):  # Ctrl-C in this process: the chunk is not done
            raise KeyboardInterrupt
        if base.runs_dir is not None:
            _save_run(scenario, result, base, Path(base.runs_dir), run_id)
        yield run_id, metric_row(result, scenario, transient=base.transient)


def _save_run(scenario: Scenario, result, base: Base, runs_dir: Path, run_id: int) -> None:
    from ..output import write_run
    from ..scenario import dump_resolved

    metrics = result.metrics(transient=base.transient)
    metrics["sweep_run"] = run_id
    write_run(result, metrics, dump_resolved(scenario), runs_dir / f"{run_id:0{base.width}d}",
              plots=base.plots, observer=scenario.kf is not None)


def simulate_batched(runs: list[tuple[int, Scenario]], base: Base) -> Iterator[tuple[int, dict[str, Any]]]:
    """The batched engine (blf_pin.study.batched): the chunk's runs in one batch (blf_pin.batch),
    falling back to `single` for --save-runs and the scenarios the batch does not support."""
    from .batched import simulate_batched as batched

    return batched(runs, base)


ENGINES: dict[str, Engine] = {"single": simulate_single, "batched": simulate_batched}
# runs per chunk by default (single runs: a few seconds of work, so Ctrl-C loses little;
# batched: large enough that the per-step numpy and Pinocchio call overheads are spread thin)
CHUNK_SIZE = {"single": 8, "batched": 256}
