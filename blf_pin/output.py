"""Files of a run (DESIGN.md section 4): trajectory.csv, metrics.json, scenario.yaml.

Files are written to a temporary name and renamed, so a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .result import SimResult


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_csv(result: SimResult, path: Path) -> None:
    """trajectory.csv: header, then one row per control step (t = 0 included), SI units."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(result.columns) + "\n")
        np.savetxt(fh, result.table, delimiter=",", fmt="%.12g")
    os.replace(tmp, path)


def log_rows(result: SimResult, log_every: int, metrics: dict[str, Any] | None = None) -> SimResult:
    """The rows of `result` the files keep (every `log_every`-th step); records it in `metrics`."""
    rows = result.every(log_every)
    if metrics is not None:
        metrics["log_every"] = log_every
        metrics["csv_rows"] = rows.steps
    return rows


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not np.isfinite(x):
        return None if np.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    return x


def write_json(data: dict[str, Any], path: Path) -> None:
    _atomic_write(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


def write_text(text: str, path: Path) -> None:
    _atomic_write(path, text)


def write_run(result: SimResult, metrics: dict[str, Any], resolved_yaml: str, out: Path, *,
              plots: bool = False, observer: bool = False, log_every: int = 1) -> list[Path]:
    """Write the run's files into `out` (created): the data files and, with `plots`, the figures
    (f against f_hat too when the run had an `observer`). Returns the paths written.

    log_every = N keeps every N-th step in trajectory.csv (t = 0 and the last step always);
    the metrics, computed by the caller from every step, and the figures are not decimated.
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "trajectory.csv", out / "metrics.json", out / "scenario.yaml"]
    write_csv(log_rows(result, log_every, metrics), paths[0])
    write_json(metrics, paths[1])
    write_text(resolved_yaml, paths[2])
    if plots and result.steps > 1:
        from .plots import plot_run  # matplotlib only when figures are asked for

        paths += plot_run(result, out, observer=observer)
    return paths
