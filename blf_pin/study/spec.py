"""Sweep files: a base scenario and the values to vary -> the list of runs (issue 11).

    version: 1
    name: case2_monte_carlo
    scenario: ../scenarios/paper_case2.yaml    # the base, relative to this file
    samples: 1000                              # random draws per grid point
    seed: 7
    vary:                                      # dotted scenario keys (blf_pin.overrides)
      initial.q: {uniform: {low: [-0.1, -0.05], high: [0.1, 0.09]}}
      disturbance.torque.offset: {normal: {mean: 0.0, std: 0.5}}
      controller.barrier: {grid: [improved_log, quadratic]}

Grid axes form a cartesian product (file order, the last axis fastest). Random axes draw
`samples` values, the same draws at every grid point (common random numbers: grid points
are compared on the same draws); run id = grid point * samples + draw. Each random axis
has its own generator, seeded from (seed, crc32(key)), so adding an axis leaves the others'
draws unchanged. A scalar distribution draws one number per run (a per-joint key then gives
it to every joint); a list of k bounds draws k independent numbers.

Every file error raises ScenarioError naming the file, the key and the value. Before
anything runs each axis is tried alone on the base scenario with its grid values (or the
centre of its distribution): a value the scenario format rejects (unknown key, wrong type,
unknown choice) is an error of the sweep file; a value that is well formed but infeasible
(e.g. |e1(0)| >= k_q(0)) is a result, a row marked infeasible.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import os
import warnings
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import BlfWarning, InputTypeError, ScenarioError
from ..overrides import apply_overrides
from ..text import show
from .robots import reuse_robots

SWEEP_VERSION = 1
MAX_RUNS = 10_000_000
_TOP = ("version", "name", "description", "scenario", "vary", "samples", "seed", "metric", "transient")
_KINDS = {"grid": (), "uniform": ("low", "high"), "normal": ("mean", "std")}
# keys a sweep may not vary: the base scenario fixes the robot (and so the table's joints)
_FIXED = ("version", "name", "joints", "robot")
_FIXED_OK = ("robot.gravity",)
# scenario messages that mean "not a value of the format" (an error of the sweep file), as
# opposed to a well-formed value that is infeasible for this scenario (a row)
_FORMAT_ERRORS = ("unknown", "expected", "missing", "give ", "cannot set", "malformed", "must be finite")
DEFAULT_METRIC = "max_e1_over_kq"
DEFAULT_TRANSIENT = 5.0  # [s], as blf-pin run's metrics


_BLOCK = 4096  # draws held at a time (Axis.draws)


@dataclass(frozen=True)
class Axis:
    """One varied key: a grid of values, or a distribution (`a`, `b` = low, high or mean, std)."""

    key: str
    kind: str  # "grid" | "uniform" | "normal"
    values: tuple[Any, ...] = ()  # grid values, as given (numbers, text, booleans, null, lists)
    a: Any = None  # float or list of floats
    b: Any = None
    width: int | None = None  # None: scalar values; k: lists of k numbers (k columns)

    @property
    def random(self) -> bool:
        return self.kind != "grid"

    @property
    def columns(self) -> tuple[str, ...]:
        """Table columns of this axis: the key, or key_1..key_k for lists (1-based, as trajectory.csv)."""
        return (self.key,) if self.width is None else tuple(f"{self.key}_{j + 1}" for j in range(self.width))

    def cells(self, value: Any) -> tuple[Any, ...]:
        """The value as table cells (a list: one cell per entry)."""
        return (value,) if self.width is None else tuple(value)

    def centre(self) -> Any:
        """The distribution's centre (a well-formed value to try on the base scenario)."""
        if self.kind == "uniform":
            return (0.5 * (np.asarray(self.a) + np.asarray(self.b))).tolist()
        return self.a

    def draw(self, seed: int, samples: int) -> list[Any]:
        """`samples` draws (floats, or lists of floats), reproducible from (seed, key)."""
        return [value for block in self.draws(seed, samples) for value in block]

    def draws(self, seed: int, samples: int, block: int = 4096) -> Iterator[list[Any]]:
        """The same draws as `draw`, `block` at a time (a sweep of 10^5 runs never holds them all:
        numpy's Generator fills an array in order, so consecutive blocks are the one array's rows)."""
        rng = np.random.default_rng([seed, zlib.crc32(self.key.encode("utf-8"))])
        a = np.asarray(self.a, dtype=float)
        b = np.asarray(self.b, dtype=float)
        for start in range(0, samples, block):
            size = min(block, samples - start)
            shape = (size,) if self.width is None else (size, self.width)
            x = rng.uniform(a, b, size=shape) if self.kind == "uniform" else rng.normal(a, b, size=shape)
            yield x.tolist()


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, the grid point and draw it comes from, its overrides."""

    run: int
    point: int
    sample: int | None
    overrides: dict[str, Any]  # dotted key -> value, in the order of the axes


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file. `runs()` expands it lazily (a sweep of 10^5 runs is never listed)."""

    name: str
    file: str
    description: str
    base_file: str  # the base scenario's path (or "<inline>")
    base_dir: str  # where the base scenario's relative paths start
    base: dict[str, Any]  # the base scenario's raw mapping, as parsed
    axes: tuple[Axis, ...]
    samples: int | None
    seed: int | None
    metric: str
    transient: float  # [s]
    joint_names: tuple[str, ...]
    digest: str  # sha256 of the sweep and base scenario contents (resume refuses a changed sweep)
    warnings: tuple[str, ...] = ()  # the base scenario's (each run's own are in its row)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def points(self) -> int:
        """Grid points (1 without grid axes)."""
        return math.prod(len(a.values) for a in self.grid_axes)

    @property
    def size(self) -> int:
        """Runs in the sweep."""
        return self.points * (self.samples or 1)

    @property
    def shape(self) -> str:
        """'grid 4 x 3', '1000 draws', 'grid 2 x 1000 draws'."""
        grid = " x ".join(str(len(a.values)) for a in self.grid_axes)
        draws = f"{self.samples} draws" if self.samples else ""
        return " x ".join(p for p in (f"grid {grid}" if grid else "", draws) if p) or "1 run"

    @property
    def columns(self) -> tuple[str, ...]:
        """The table columns of the varied values, in the order of the axes."""
        return tuple(c for a in self.axes for c in a.columns)

    def point_values(self, point: int) -> dict[str, Any]:
        """Grid key -> value at grid point `point`."""
        out: dict[str, Any] = {}
        for axis in reversed(self.grid_axes):
            point, i = divmod(point, len(axis.values))
            out[axis.key] = axis.values[i]
        return {a.key: out[a.key] for a in self.grid_axes}

    def runs(self, skip: frozenset[int] | set[int] = frozenset()) -> Iterator[RunSpec]:
        """The runs in id order, except those in `skip`."""
        samples = self.samples or 1
        grid = itertools.product(*(a.values for a in self.grid_axes))
        for point, values in enumerate(grid):
            fixed = dict(zip((a.key for a in self.grid_axes), values))
            # every grid point takes the same draws: drawn again per point, a block at a time
            blocks = {a.key: a.draws(self.seed or 0, samples, _BLOCK) for a in self.random_axes}
            draws: dict[str, list[Any]] = {}
            for s in range(samples):
                if s % _BLOCK == 0:
                    draws = {key: next(it) for key, it in blocks.items()}
                run = point * samples + s
                if run in skip:
                    continue
                overrides = {a.key: fixed[a.key] if not a.random else draws[a.key][s % _BLOCK] for a in self.axes}
                yield RunSpec(run, point, s if self.samples else None, overrides)

    def cells(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The varied-value columns of a run."""
        return {c: v for a in self.axes for c, v in zip(a.columns, a.cells(overrides[a.key]))}

    def resolve(self, overrides: Mapping[str, Any]):
        """The run's validated Scenario (ScenarioError if infeasible)."""
        from ..scenario import scenario_from_dict

        data = apply_overrides(self.base, overrides, file=self.file)
        return scenario_from_dict(data, base_dir=self.base_dir, file=self.base_file)


# ====================================================================== reading
def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (the base scenario's path is relative to it)."""
    from ..scenario import read_yaml

    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"expected the path of a sweep file, got {show(path)} (blf_pin.sweep takes a "
                             "mapping too)", key="load_sweep")
    path = Path(path)
    return sweep_from_dict(read_yaml(path), base_dir=path.parent, file=str(path))


def sweep_from_dict(data: Mapping[str, Any], *, base_dir: str | Path = ".", file: str = "<sweep>") -> Sweep:
    """Validate a sweep given as a mapping; `scenario` (a path) is relative to `base_dir`."""
    from ..scenario import read_yaml, scenario_from_dict

    def error(key: str, message: str) -> ScenarioError:
        return ScenarioError(message, file=file, key=key)

    if not isinstance(data, Mapping):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {show(data)}", file=file)
    for k in data:
        if k not in _TOP:
            close = difflib.get_close_matches(str(k), _TOP, n=1, cutoff=0.5)
            hint = f"did you mean '{close[0]}'?" if close else f"known keys: {', '.join(_TOP)}"
            raise error(str(k), f"unknown key; {hint}")
    version = data.get("version", SWEEP_VERSION)
    if version != SWEEP_VERSION or isinstance(version, bool):
        raise error("version", f"this blf-pin reads sweep format {SWEEP_VERSION}, got {show(version)}")
    for key in ("scenario", "vary"):
        if key not in data:
            raise error(key, "missing (required)")
    name = data.get("name", Path(file).stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\") or name.startswith("."):
        raise error("name", f"expected a plain name (letters, digits, '_' or '-'), got {show(name)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise error("description", f"expected text, got {show(description)}")

    # ---- the base scenario
    scenario = data["scenario"]
    if isinstance(scenario, str) and scenario:
        base_path = Path(os.path.normpath(Path(base_dir) / scenario))  # sweeps/../scenarios/x -> scenarios/x
        try:
            base = read_yaml(base_path)
        except ScenarioError as e:  # name the sweep's key too: "sweep.yaml: scenario: base.yaml: file not found"
            raise error("scenario", str(e)) from None
        base_file, scen_dir = str(base_path), str(base_path.parent)
    elif isinstance(scenario, Mapping):
        base, base_file, scen_dir = dict(scenario), f"{file}: scenario", str(base_dir)
    else:
        raise error("scenario", f"expected the path of the base scenario file, got {show(scenario)}")

    # ---- what varies
    vary = data["vary"]
    if not isinstance(vary, Mapping) or not vary:
        raise error("vary", f"expected a mapping of dotted scenario keys to {{grid: [...]}}, {{uniform: {{low, "
                            f"high}}}} or {{normal: {{mean, std}}}}, got {show(vary)}")
    axes = tuple(_axis(error, key, spec) for key, spec in vary.items())
    keys = [a.key for a in axes]
    for a in keys:
        for b in keys:
            if a != b and b.startswith(a + "."):
                raise error(f"vary.{b}", f"overlaps vary.{a} (one sets the other's value)")
    randoms = [a for a in axes if a.random]
    samples = data.get("samples")
    if samples is not None and (not isinstance(samples, int) or isinstance(samples, bool) or samples < 1):
        raise error("samples", f"expected a positive whole number of draws, got {show(samples)}")
    if randoms and samples is None:
        raise error("samples", f"missing (required with the random axis vary.{randoms[0].key})")
    if samples is not None and not randoms:
        raise error("samples", f"{show(samples)} draws of nothing: no axis of vary is uniform or normal")
    seed = data.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise error("seed", f"expected a whole number >= 0, got {show(seed)}")
    if randoms and seed is None:
        raise error("seed", "missing (required with random axes, so that the draws can be reproduced)")
    if seed is not None and not randoms:
        raise error("seed", "no axis of vary is uniform or normal: there is nothing to seed")
    transient = data.get("transient", DEFAULT_TRANSIENT)
    if not _is_number(transient) or not math.isfinite(transient) or transient < 0:
        raise error("transient", f"expected a time >= 0 [s], got {show(transient)}")
    size = math.prod(len(a.values) for a in axes if not a.random) * (samples or 1)
    if size > MAX_RUNS:
        raise error("vary", f"{size} runs: more than {MAX_RUNS}; split the sweep")

    # ---- the base must be a valid scenario; each axis alone must give well-formed values
    with reuse_robots(), warnings.catch_warnings():  # the base's warnings are emitted once, below
        warnings.simplefilter("ignore", BlfWarning)
        try:
            base_scenario = scenario_from_dict(base, base_dir=scen_dir, file=base_file)
        except ScenarioError as e:
            raise error("scenario", f"the base scenario is not valid: {e}") from None
        for axis in axes:
            for value in axis.values if not axis.random else (axis.centre(),):
                _probe(error, axis, value, base, scen_dir, base_file, file)

    from .table import metric_columns  # the metrics the table has, per run and per joint

    names = base_scenario.joint_names
    metric = data.get("metric", DEFAULT_METRIC)
    known = metric_columns(len(names))
    if metric not in known:
        close = difflib.get_close_matches(str(metric), known, n=1, cutoff=0.5)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise error("metric", f"unknown metric {show(metric)}; {hint}known: {', '.join(known[:14])}, ... "
                              "(per joint: name_1, name_2, ...)")
    digest = _digest({"sweep": data, "scenario": base})
    for message in base_scenario.warnings:
        warnings.warn(f"base scenario: {message}", BlfWarning, stacklevel=3)
    return Sweep(name=name, file=file, description=description, base_file=base_file, base_dir=scen_dir,
                 base=base, axes=axes, samples=samples, seed=seed, metric=metric, transient=float(transient),
                 joint_names=tuple(names), digest=digest, warnings=tuple(base_scenario.warnings))


def _probe(error, axis: Axis, value: Any, base: dict, scen_dir: str, base_file: str, file: str) -> None:
    """The axis alone at `value` on the base: raise if the format rejects the value."""
    from ..scenario import scenario_from_dict

    where = f"vary.{axis.key}"
    shown = f"grid value {show(value)}" if not axis.random else f"value {show(value)} (the distribution's centre)"
    try:
        data = apply_overrides(base, {axis.key: value}, file=file)
    except ScenarioError as e:  # a malformed key: say it once
        text = _inner(e)
        raise error(where, text[len(e.key) + 2:] if e.key and text.startswith(e.key + ": ") else text) from None
    try:
        scenario_from_dict(data, base_dir=scen_dir, file=base_file)
    except ScenarioError as e:
        message = _inner(e)
        if message.split(": ", 1)[-1].startswith(_FORMAT_ERRORS) or (e.key or "").startswith("robot"):
            raise error(where, f"{shown}: {message}") from None


def _inner(e: ScenarioError) -> str:
    """The message without its file (the key stays)."""
    text = str(e)
    return text[len(e.file) + 2:] if e.file and text.startswith(e.file + ": ") else text


def _axis(error, key: Any, spec: Any) -> Axis:
    if not isinstance(key, str) or not key:
        raise error("vary", f"expected dotted scenario keys like 'controller.K2', got {show(key)}")
    where = f"vary.{key}"
    top = key.split(".")[0]
    if top in _FIXED and key not in _FIXED_OK:
        raise error(where, "a sweep keeps its base scenario's robot, joints and name; vary other keys")
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in _KINDS:
        raise error(where, f"expected one of {{grid: [...]}}, {{uniform: {{low, high}}}}, {{normal: {{mean, std}}}}; "
                           f"got {show(spec)}")
    kind, body = next(iter(spec.items()))
    if kind == "grid":
        return _grid(error, f"{where}.grid", key, body)
    if not isinstance(body, Mapping) or set(body) != set(_KINDS[kind]):
        a_name, b_name = _KINDS[kind]
        raise error(f"{where}.{kind}", f"expected {{{a_name}: ..., {b_name}: ...}} (numbers or per-joint lists), "
                                       f"got {show(body)}")
    a_name, b_name = _KINDS[kind]
    a, wa = _numbers(error, f"{where}.{kind}.{a_name}", body[a_name])
    b, wb = _numbers(error, f"{where}.{kind}.{b_name}", body[b_name])
    if wa is not None and wb is not None and wa != wb:
        raise error(f"{where}.{kind}", f"{a_name} has {wa} values and {b_name} {wb}: give as many of each")
    width = wa if wa is not None else wb
    if width is not None:  # one list and one number: the number for every entry
        a = a if wa is not None else [a] * width
        b = b if wb is not None else [b] * width
    av, bv = np.atleast_1d(a), np.atleast_1d(b)
    if kind == "uniform" and np.any(av > bv):
        i = int(np.argmax(av > bv))
        raise error(f"{where}.uniform", f"low must not exceed high, got low = {av[i]:g} > high = {bv[i]:g}"
                                        + (f" (entry {i})" if width is not None else ""))
    if kind == "normal" and np.any(bv < 0):
        raise error(f"{where}.normal.std", f"must be >= 0, got {show(body['std'])}")
    return Axis(key, kind, a=a, b=b, width=width)


def _grid(error, where: str, key: str, body: Any) -> Axis:
    if not isinstance(body, list) or not body:
        raise error(where, f"expected a non-empty list of values, got {show(body)}")
    widths: set[int | None] = set()  # a list's length, None for a single value
    for i, v in enumerate(body):
        if isinstance(v, list):
            if not v or not all(_is_number(x) for x in v):
                raise error(f"{where}[{i}]", f"expected a number, text, true/false, null or a list of numbers "
                                             f"(per joint), got {show(v)}")
            widths.add(len(v))
        elif isinstance(v, Mapping):
            raise error(f"{where}[{i}]", f"a mapping cannot be a grid value ({show(v)}); vary one dotted key per "
                                         "entry (e.g. controller.k1.joint2) or give a per-joint list")
        elif not (v is None or isinstance(v, (str, bool)) or _is_number(v)):
            raise error(f"{where}[{i}]", f"expected a number, text, true/false, null or a list, got {show(v)}")
        elif _is_number(v) and not math.isfinite(v):
            raise error(f"{where}[{i}]", f"must be finite, got {show(v)}")
        else:
            widths.add(None)
        if any(v == w and type(v) is type(w) for w in body[:i]):
            raise error(f"{where}[{i}]", f"{show(v)} is given twice")
    if len(widths) > 1:
        raise error(where, f"mixes lists and single values, or lists of different lengths: {show(body)}")
    return Axis(key, "grid", values=tuple(body), width=widths.pop())


def _numbers(error, where: str, value: Any) -> tuple[Any, int | None]:
    """A finite number, or a non-empty list of them (with its length)."""
    if _is_number(value) and math.isfinite(value):
        return float(value), None
    if isinstance(value, list) and value and all(_is_number(x) and math.isfinite(x) for x in value):
        return [float(x) for x in value], len(value)
    raise error(where, f"expected a finite number or a list of finite numbers (per joint), got {show(value)}")


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _digest(data: Any) -> str:
    """sha256 of a canonical JSON form (key order and YAML formatting do not matter)."""

    def canon(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {str(k): canon(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [canon(v) for v in x]
        return x if isinstance(x, (str, int, float, bool)) or x is None else repr(x)

    text = json.dumps(canon(data), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
