"""Files of a run (DESIGN.md section 4): trajectory.csv, metrics.json, scenario.yaml, figures.

A run's files are written as one set. `Staging(out)` makes a private folder beside `out`
(in its parent, so on the same file system); the files are written there, and on success
it replaces `out` in one rename (Linux renameat2 RENAME_EXCHANGE; where the file system
lacks it, two renames, between which `out` is briefly absent). So a reader never sees a mix
of two runs or half a file, two runs into one folder leave the set of the one that finished
last, and files of an earlier run that this run does not write (say a stale
disturbance.png) go with it. Every file is created exclusively (O_EXCL | O_NOFOLLOW) under a
random name and renamed into place: nothing is written through a planted symbolic link.

The output folder belongs to blf-pin: `check_output_folder` refuses, before a run, a folder
holding files blf-pin did not write (its manifest `.blf-pin.json` lists what it wrote), a
symbolic link, a mount point, the current folder or one of its parents, and a place where
nothing can be created.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import json
import os
import secrets
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from .exceptions import ScenarioError, printable
from .interrupts import deferred
from .result import SimResult

MANIFEST = ".blf-pin.json"
# What a run and a comparison write, for folders written before the manifest existed.
_KNOWN_FILES = frozenset({
    "trajectory.csv", "metrics.json", "scenario.yaml", "tracking.png", "position_error.png",
    "velocity_error.png", "torque.png", "disturbance.png", "comparison.csv", "comparison.md",
    "compare_e1.png", "compare_e2.png", "compare_tau.png", "comparison.png",
})
_OPEN_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_STAGE_TAG = ".blf-"  # in the names of staging folders and temporary files: .<name>.blf-<random>


# ====================================================================== single files
def _temp_name(path: Path, suffix: str = "") -> Path:
    # at most 60 characters of the name (4 bytes each at worst), so the result fits NAME_MAX
    return path.with_name(f".{path.name[:60]}{_STAGE_TAG}{secrets.token_hex(6)}{suffix}")


@contextlib.contextmanager
def _atomic(path: Path, *, newline: str | None = None) -> Iterator[IO[str]]:
    """A text file written under a unique temporary name beside `path` (created exclusively,
    never through a symbolic link), renamed to `path` when the block ends without error."""
    path = Path(path)
    while True:
        tmp = _temp_name(path, ".tmp")
        try:
            fd = os.open(tmp, _OPEN_FLAGS, 0o666)
            break
        except FileExistsError:  # a random name taken: draw another
            continue
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline=newline) as fh:
            yield fh
        os.replace(tmp, path)  # replaces a symbolic link at `path`, never writes through it
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_csv(result: SimResult, path: Path) -> None:
    """trajectory.csv: header, then one row per control step (t = 0 included), SI units."""
    with _atomic(path, newline="") as fh, np.errstate(all="ignore"):
        fh.write(",".join(result.columns) + "\n")
        np.savetxt(fh, result.table, delimiter=",", fmt="%.12g")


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
    write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n", path)


def write_text(text: str, path: Path) -> None:
    with _atomic(path) as fh:
        fh.write(text)


# ====================================================================== the output folder
def _show(path: Path) -> str:
    return printable(os.fspath(path))


def _manifest(folder: Path) -> set[str] | None:
    """The entries a blf-pin run listed in `folder`'s manifest, or None (no valid manifest)."""
    try:
        with open(folder / MANIFEST, encoding="utf-8") as fh:
            entries = json.load(fh).get("entries")
    except (OSError, ValueError, AttributeError):
        return None
    return set(entries) if isinstance(entries, list) and all(isinstance(e, str) for e in entries) else None


def _foreign_entry(folder: Path) -> str | None:
    """The first entry of `folder` that blf-pin did not write, or None."""
    listed = _manifest(folder)
    for entry in sorted(os.listdir(folder)):
        if entry == MANIFEST or (listed is not None and entry in listed):
            continue
        if listed is None:  # written before the manifest existed: the known names only
            from .barrier import BARRIERS

            path = folder / entry
            if entry in _KNOWN_FILES and path.is_file() and not path.is_symlink():
                continue
            if entry in BARRIERS and path.is_dir() and not path.is_symlink() and _foreign_entry(path) is None:
                continue
        return entry
    return None


def check_output_folder(out: Path, option: str = "--out") -> None:
    """Raise ScenarioError (one line naming `option` and the path) unless `out` can be
    replaced by a run's files: new, empty, or written by blf-pin before, in a place where
    folders can be created. Creates the missing parents of `out`, nothing else."""
    out = Path(out)
    shown = f"{option} {_show(out)}"
    try:
        if out.is_symlink():
            raise ScenarioError(f"{shown}: is a symbolic link; give the folder itself")
        if out.exists():
            if not out.is_dir():
                raise ScenarioError(f"{shown}: exists and is not a folder")
            if os.path.ismount(out):
                raise ScenarioError(f"{shown}: is a mount point; blf-pin replaces its output folder as a whole: "
                                    "give a folder inside it")
            foreign = _foreign_entry(out)
            if foreign is not None:
                raise ScenarioError(f"{shown}: holds {printable(repr(foreign))}, which blf-pin did not write; "
                                    "blf-pin replaces its output folder as a whole: give a new or empty folder, or "
                                    "one that blf-pin wrote")
        target, cwd = out.resolve(), Path.cwd().resolve()
        if target == cwd or target in cwd.parents:
            raise ScenarioError(f"{shown}: is the current folder or contains it; blf-pin replaces its output "
                                "folder as a whole: give a folder of its own")
        parent = out.absolute().parent
        max_name = os.pathconf(parent, "PC_NAME_MAX") if parent.is_dir() else 255
        if len(os.fsencode(out.name)) > max_name:
            raise ScenarioError(f"{shown}: the name is longer than {max_name} bytes")
    except OSError as error:
        raise ScenarioError(f"{shown}: cannot use this path: {error.strerror or error}") from None
    except ValueError as error:  # e.g. an embedded NUL character
        raise ScenarioError(f"{shown}: not a valid path: {error}") from None
    try:
        parent.mkdir(parents=True, exist_ok=True)
        os.rmdir(_private_dir(parent, out.name))  # can folders be made there?
    except OSError as error:
        raise ScenarioError(f"{shown}: cannot create the folder: {error.strerror or error}") from None


def check_output_file(path: Path, option: str) -> None:
    """Raise ScenarioError unless a file can be written at `path` (renamed into place: an
    existing file or symbolic link there is replaced). Creates the missing parents."""
    path = Path(path)
    shown = f"{option} {_show(path)}"
    try:
        if path.is_dir() and not path.is_symlink():
            raise ScenarioError(f"{shown}: is a folder; give a file name")
        parent = path.absolute().parent
        max_name = os.pathconf(parent, "PC_NAME_MAX") if parent.is_dir() else 255
        if len(os.fsencode(path.name)) > max_name:
            raise ScenarioError(f"{shown}: the name is longer than {max_name} bytes")
        parent.mkdir(parents=True, exist_ok=True)
        os.rmdir(_private_dir(parent, path.name))  # can entries be made there?
    except OSError as error:
        raise ScenarioError(f"{shown}: cannot write there: {error.strerror or error}") from None
    except ValueError as error:
        raise ScenarioError(f"{shown}: not a valid path: {error}") from None


def _private_dir(parent: Path, name: str) -> Path:
    """A new folder `.<name>.blf-<random>` in `parent` (never an existing one)."""
    while True:
        path = _temp_name(parent / (name or "out"))
        try:
            os.mkdir(path, 0o777)
            return path
        except FileExistsError:
            continue


@functools.lru_cache(maxsize=1)
def _renameat2():
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):  # not glibc >= 2.28
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap the entries `a` and `b` in one step; False when the system cannot (then nothing changed)."""
    fn = _renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), os.fspath(b))


def _replace_folder(stage: Path, out: Path) -> None:
    """Make the folder `stage` be `out`, removing the folder `out` was (if any)."""
    for _ in range(100):  # each pass loses only to another run committing the same folder
        try:
            if not os.path.lexists(out):
                os.rename(stage, out)  # fails if another run made `out` meanwhile: try again
                return
            if _exchange(stage, out):
                shutil.rmtree(stage, ignore_errors=True)  # now the previous set
                return
            old = _private_dir(out.parent, out.name)
            os.rename(out, old / "old")
            os.rename(stage, out)
            shutil.rmtree(old, ignore_errors=True)
            return
        except FileNotFoundError:  # `out` went away between the test and the rename
            continue
        except OSError as error:
            if error.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
    raise OSError(errno.EBUSY, "other runs keep replacing this folder", os.fspath(out))


class Staging:
    """A private folder beside `out` in which a run's files are written, then swapped in.

        with Staging(out) as stage:
            write_run_data(result, metrics, resolved_yaml, stage.path)
            stage.complete = True            # from here on, a failure still keeps the set
            write_run_figures(result, stage.path, observer=...)

    On leaving the block it replaces `out` (after re-checking that `out` holds only files
    blf-pin wrote) if the block ended normally, if `complete` was set, or on Ctrl-C/SIGTERM
    when something was written (`commit_on_interrupt`); otherwise it is removed and `out` is
    left as it was. Temporary files and unfinished inner stages (names starting with a dot)
    are removed first, and a manifest of what is left is added.
    """

    def __init__(self, out: Path, *, option: str = "--out", commit_on_interrupt: bool = True) -> None:
        self.out = Path(out).absolute()
        self.option = option
        self.commit_on_interrupt = commit_on_interrupt
        self.complete = False
        check_output_folder(self.out, option)
        self.path = _private_dir(self.out.parent, self.out.name)

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, kind, error, tb) -> None:
        interrupted = kind is not None and issubclass(kind, KeyboardInterrupt)
        keep = kind is None or self.complete or (interrupted and self.commit_on_interrupt and self._written())
        with deferred():
            if keep:
                self.commit()
            else:
                self.discard()

    def _written(self) -> bool:
        return any(not entry.startswith(".") for entry in os.listdir(self.path))

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

    def commit(self) -> None:
        """Swap the staged files in as the set of `out`."""
        for entry in os.listdir(self.path):
            if entry.startswith("."):  # temporary files, inner stages left by an interrupted writer
                path = self.path / entry
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
        entries = sorted(os.listdir(self.path))
        write_json({"written_by": "blf-pin", "entries": entries}, self.path / MANIFEST)
        if os.path.lexists(self.out) and not self.out.is_symlink() and self.out.is_dir():
            foreign = _foreign_entry(self.out)
            if foreign is not None:  # someone put a file there during the run: keep both
                kept = self.out.with_name(f"{self.out.name}.new-{secrets.token_hex(3)}")
                os.rename(self.path, kept)
                raise ScenarioError(f"{self.option} {_show(self.out)}: {printable(repr(foreign))} appeared there "
                                    f"during the run; this run's files are in {_show(kept)}")
        _replace_folder(self.path, self.out)


# ====================================================================== a run's files
def write_run_data(result: SimResult, metrics: dict[str, Any], resolved_yaml: str, folder: Path, *,
                   log_every: int = 1) -> list[Path]:
    """trajectory.csv (every `log_every`-th step, see log_rows), metrics.json and scenario.yaml
    into `folder`; Ctrl-C waits until all three are written. Returns their paths."""
    folder = Path(folder)
    paths = [folder / "trajectory.csv", folder / "metrics.json", folder / "scenario.yaml"]
    with deferred():
        write_csv(log_rows(result, log_every, metrics), paths[0])
        write_json(metrics, paths[1])
        write_text(resolved_yaml, paths[2])
    return paths


# Values beyond this are not drawn (a diverging run): matplotlib cannot place ticks near 1e308.
_PLOT_LIMIT = 1e100


def for_plotting(result: SimResult) -> SimResult:
    """The result with values that cannot be drawn (non-finite, or beyond 1e100) left out (NaN)."""
    from dataclasses import replace

    from .result import SIGNALS

    masked: dict[str, Any] = {}
    with np.errstate(invalid="ignore"):
        for name in SIGNALS:
            a = getattr(result, name)
            if not (np.abs(a) <= _PLOT_LIMIT).all():
                masked[name] = np.where(np.abs(a) <= _PLOT_LIMIT, a, np.nan)
    return replace(result, **masked) if masked else result


def write_run_figures(result: SimResult, folder: Path, *, observer: bool = False) -> list[Path]:
    """The run's figures into `folder`, a private one (a Staging's): f against f_hat too
    with an `observer`; none for a run of fewer than two steps."""
    if result.steps < 2:
        return []
    from .plots import plot_run  # matplotlib only when figures are asked for

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. an empty legend: the figures of a run that failed early
        return plot_run(for_plotting(result), Path(folder), observer=observer)


def write_run(result: SimResult, metrics: dict[str, Any], resolved_yaml: str, out: Path, *,
              plots: bool = False, observer: bool = False, option: str = "--out", log_every: int = 1) -> list[Path]:
    """Write the run's files as one set replacing the folder `out` (see `Staging`): the data
    files and, with `plots`, the figures. Returns the paths written (in `out`).

    log_every = N keeps every N-th step in trajectory.csv (t = 0 and the last step always);
    the metrics, computed by the caller from every step, and the figures are not decimated.
    """
    out = Path(out)
    with Staging(out, option=option) as stage:
        written = write_run_data(result, metrics, resolved_yaml, stage.path, log_every=log_every)
        stage.complete = True
        if plots:
            written += write_run_figures(result, stage.path, observer=observer)
    return [out / p.name for p in written]


@contextlib.contextmanager
def private_folder(parent: Path, name: str = "tmp") -> Iterator[Path]:
    """A new empty folder in `parent` (for files to be renamed into `parent`), removed after."""
    path = _private_dir(Path(parent), name)
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)
