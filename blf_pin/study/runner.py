"""Run a sweep: expand it, skip what a previous session wrote, execute chunks, write the table.

    DIR/sweep.csv     one row per run (blf_pin.study.table), appended as chunks finish;
                      sorted by run id once the sweep is complete
    DIR/sweep.json    the sweep's name, files, size, columns and digest (resume checks it)
    DIR/summary.md    counts, the table per grid point, reasons, breaches (complete sweeps)
    DIR/*.png         figures chosen by the sweep's shape (blf_pin.study.report)
    DIR/runs/<id>/    with save_runs: each run's own files (DESIGN.md section 4)
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

from ..exceptions import MissingExtra, ScenarioError
from .backends import check_dask, make_backend
from .engine import CHUNK_SIZE, ENGINES, Base, Chunk, batch_key
from .spec import Sweep, load_sweep, sweep_from_dict
from .table import TableFile, breached, columns, failed, read_table, write_sorted

CSV_NAME, META_NAME = "sweep.csv", "sweep.json"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: `done` of `total` runs are in the table (resume continues)."""

    def __init__(self, done: int, total: int, path: Path | None) -> None:
        self.done, self.total, self.path = done, total, path
        where = f" in {path}" if path is not None else ""
        super().__init__(f"interrupted: {done} of {total} runs{where}")


@dataclass
class Outcome:
    """What a sweep produced: the whole table (this session's runs and a resumed one's)."""

    sweep: Sweep
    header: list[str]
    rows: list[dict[str, Any]]  # in run order
    ran: int = 0  # runs executed in this session
    run_steps: int = 0  # control steps simulated in this session
    wall_time_s: float = 0.0  # of this session's execution
    backend: str = ""
    out: Path | None = None
    written: list[Path] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return len(self.rows) == self.sweep.size

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if failed(r)]

    @property
    def breached(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if breached(r)]

    @property
    def infeasible(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if not r["feasible"]]

    @property
    def throughput(self) -> float | None:
        """Control steps simulated per second of wall time in this session [run-steps/s]."""
        return self.run_steps / self.wall_time_s if self.wall_time_s > 0 and self.run_steps else None

    def dataframe(self):
        return to_dataframe(self.header, self.rows)


def to_dataframe(header: list[str], rows: list[dict[str, Any]]):
    try:
        import pandas as pd
    except ImportError:
        raise MissingExtra("blf_pin.sweep", "pandas", "pandas") from None  # (run_sweep, the CLI: no pandas)
    return pd.DataFrame([[r.get(c) for c in header] for r in rows], columns=header)


def as_sweep(source: str | Path | Mapping[str, Any] | Sweep, base_dir: str | Path = ".") -> Sweep:
    if isinstance(source, Sweep):
        return source
    if isinstance(source, Mapping):
        return sweep_from_dict(source, base_dir=base_dir)
    return load_sweep(source)


def run_sweep(sweep: Sweep, *, out: str | Path | None = None, jobs: int | None = None, dask: str | None = None,
              resume: bool = False, save_runs: bool = False, plots: bool = True, progress: bool | None = None,
              chunk_size: int | None = None, engine: str | None = None) -> Outcome:
    """Execute the runs of `sweep` not yet in out/sweep.csv; see the module docstring for the files.

    `engine`: "batched" by default (blf_pin.batch; it runs what it does not support one by one),
    "single" with save_runs (each run's files need its trajectory) or when asked."""
    engine = engine or ("single" if save_runs else "batched")
    if engine not in ENGINES:
        raise ScenarioError(f"unknown engine {engine!r}; known: {', '.join(ENGINES)}", key="engine")
    header = columns(sweep.columns, len(sweep.joint_names))
    out = Path(out) if out is not None else None
    if out is None and (resume or save_runs):
        raise ScenarioError("resume and save_runs need an output folder (out=...)", key="out")
    if dask is not None:  # a malformed --dask or a missing extra: refused before anything is written
        check_dask(dask)
    done_rows: dict[int, dict[str, Any]] = {}
    csv_path = None
    if out is not None:
        _make_folder(out)
        csv_path = out / CSV_NAME
        has_table = csv_path.exists() and csv_path.stat().st_size > 0
        if has_table and not resume:
            raise ScenarioError(f"{csv_path} exists: add --resume to continue that sweep, or choose another --out",
                                key="--out")
        if resume and has_table:
            _check_meta(out / META_NAME, sweep)
            for row in read_table(csv_path, header):
                if 0 <= row["run"] < sweep.size:  # a row written twice counts once
                    done_rows.setdefault(row["run"], row)
        _write_meta(out / META_NAME, sweep, header)
    total, todo = sweep.size, sweep.size - len(done_rows)
    outcome = Outcome(sweep, header, [], out=out)
    base = Base(data=sweep.base, base_dir=sweep.base_dir, file=sweep.base_file, transient=sweep.transient,
                runs_dir=str(out / "runs") if save_runs and out is not None else None, plots=plots and save_runs,
                width=len(str(max(total - 1, 0))))
    bar = _Progress(sweep.name, total, len(done_rows), _auto(progress))
    counts = _Counts.of(done_rows.values())
    writer = TableFile(csv_path, header) if csv_path is not None else None
    fresh: list[dict[str, Any]] = []  # the rows run now (chunks never overlap)
    backend = None
    aborted = True
    t0 = time.perf_counter()
    try:
        if todo:
            backend = make_backend(jobs, dask)
            outcome.backend = backend.description
            t0 = time.perf_counter()  # a cluster's start-up is not the sweep's
            size = chunk_size or max(1, min(CHUNK_SIZE[engine], math.ceil(todo / (2 * backend.workers))))
            for chunk, rows in backend.execute(_chunks(sweep, base, set(done_rows), size, engine)):
                specs = dict(chunk.runs)
                full = [_complete(header, {"run": r["run"], **sweep.cells(specs[r["run"]]), **r}) for r in rows]
                if writer is not None:
                    writer.append(full)
                fresh.extend(full)
                outcome.run_steps += sum(r.get("steps") or 0 for r in full)
                counts.add(full)
                bar.update(len(full), counts)
        aborted = False
    finally:
        outcome.wall_time_s = time.perf_counter() - t0
        if backend is not None:
            backend.close(abort=aborted)
        if writer is not None:
            writer.close()
        bar.close()
        if aborted and sys.exc_info()[0] is KeyboardInterrupt:
            # the file is the truth: a chunk written just before Ctrl-C is in it
            done = len({r["run"] for r in read_table(csv_path, header)}) if csv_path is not None \
                else len(done_rows) + len(fresh)
            raise SweepInterrupted(done, total, csv_path) from None
    outcome.ran = len(fresh)
    rows = outcome.rows = fresh  # no second index of the rows: a sweep's memory is its table (issue 11)
    if done_rows:
        rows.extend(done_rows.values())
    if any(a["run"] > b["run"] for a, b in zip(rows, islice(rows, 1, None))):  # chunks from several workers
        rows.sort(key=_run_of)
    if out is not None and outcome.complete:
        write_sorted(csv_path, header, outcome.rows)  # type: ignore[arg-type]
        from .report import write_report

        outcome.written = [csv_path, out / META_NAME, *write_report(outcome, out, plots=plots)]  # type: ignore[list-item]
    return outcome


def sweep(source: str | Path | Mapping[str, Any], *, out: str | Path | None = None, jobs: int | None = 1,
          dask: str | None = None, resume: bool = False, save_runs: bool = False, plots: bool = True,
          progress: bool | None = None, chunk_size: int | None = None, base_dir: str | Path = "."):
    """Run a sweep file (or mapping; its `scenario` path relative to `base_dir`): the table as a DataFrame.

    jobs = 1 runs in this process; jobs = N in N local processes; dask = "tcp://host:port" on
    a Dask scheduler, "local[:N]" on a LocalCluster. With `out`, writes the files of
    `blf-pin sweep` there (and `resume` continues an interrupted sweep). Needs pandas.
    """
    s = as_sweep(source, base_dir)
    to_dataframe([], [])  # pandas missing: say so before running anything
    return run_sweep(s, out=out, jobs=jobs, dask=dask, resume=resume, save_runs=save_runs, plots=plots,
                     progress=progress, chunk_size=chunk_size).dataframe()


# ====================================================================== helpers
def _complete(header: list[str], row: dict[str, Any]) -> dict[str, Any]:
    """Every column of the table, None where the run has no value (as read back from sweep.csv)."""
    return {c: row.get(c) for c in header}


def _chunks(sweep: Sweep, base: Base, skip: set[int], size: int, engine: str) -> Iterator[Chunk]:
    """Consecutive runs with the same batch key, at most `size` per chunk."""
    runs: list[tuple[int, dict[str, Any]]] = []
    key = None
    for spec in sweep.runs(skip=skip):
        k = batch_key(spec.overrides)
        if runs and (k != key or len(runs) >= size):
            yield Chunk(base, tuple(runs), engine)
            runs = []
        key = k
        runs.append((spec.run, spec.overrides))
    if runs:
        yield Chunk(base, tuple(runs), engine)


def _make_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ScenarioError(f"--out {out}: cannot create the folder: {error.strerror}") from None


def _write_meta(path: Path, sweep: Sweep, header: list[str]) -> None:
    from .. import __version__

    meta = {"format": 1, "name": sweep.name, "sweep_file": sweep.file, "scenario": sweep.base_file,
            "digest": sweep.digest, "runs": sweep.size, "shape": sweep.shape, "blf_pin": __version__,
            "columns": header}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _check_meta(path: Path, sweep: Sweep) -> None:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
        digest = meta["digest"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ScenarioError(f"--resume: {path} is missing or unreadable, so the table cannot be matched to this "
                            "sweep; choose another --out") from None
    if digest != sweep.digest:
        raise ScenarioError(f"--resume: the sweep or its base scenario changed since the table was started "
                            f"({meta.get('sweep_file', '?')}, digest {digest[:12]} != {sweep.digest[:12]}); "
                            "choose another --out, or remove it to start again", file=str(path.parent / CSV_NAME))


def _run_of(row: dict[str, Any]) -> int:
    return row["run"]


@dataclass
class _Counts:
    breached: int = 0
    infeasible: int = 0
    failed: int = 0

    @classmethod
    def of(cls, rows) -> _Counts:
        c = cls()
        c.add(rows)
        return c

    def add(self, rows) -> None:
        for r in rows:
            self.breached += breached(r)
            self.failed += failed(r)
            self.infeasible += not r["feasible"]


def _auto(progress: bool | None) -> bool:
    if progress is not None:
        return progress
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


class _Progress:
    """tqdm on a terminal (runs done/total, breaches, ETA); plain lines every few seconds otherwise."""

    EVERY = 5.0  # [s] between plain lines

    def __init__(self, name: str, total: int, initial: int, enabled: bool) -> None:
        self.name, self.total, self.done, self.initial = name, total, initial, initial
        self.enabled = enabled and initial < total
        self.bar = None
        self.t0 = self.last = time.monotonic()
        if self.enabled and sys.stderr.isatty():
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self.bar = tqdm(total=total, initial=initial, desc=name, unit="run", file=sys.stderr,
                                dynamic_ncols=True, smoothing=0.05)

    def update(self, n: int, counts: _Counts) -> None:
        if not self.enabled:
            return
        self.done += n
        if self.bar is not None:
            self.bar.set_postfix(breached=counts.breached, infeasible=counts.infeasible, failed=counts.failed,
                                 refresh=False)
            self.bar.update(n)
            return
        now = time.monotonic()
        if now - self.last < self.EVERY and self.done < self.total:
            return
        self.last = now
        rate = (self.done - self.initial) / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        print(f"{self.name}: {self.done}/{self.total} runs, {counts.breached} breached, {counts.infeasible} "
              f"infeasible, {counts.failed} failed, {now - self.t0:.0f} s elapsed, ETA {_duration(eta)}",
              file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"
