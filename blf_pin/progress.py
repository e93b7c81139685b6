"""A progress bar for long runs (tqdm): a simulator step callback, called after every step.

On a step where it does nothing it is one integer comparison. It looks at the wall clock
about ten times a second of wall time (the number of steps between looks adapts to the
run's speed) and shows the bar only once the run, at the speed measured so far, will take
longer than `after` [s] in all; the bar shows steps, simulated time, steps/s and the ETA,
and is removed when the run ends. Off when the stream is not a terminal (a pipe, a file,
a notebook), unless forced.
"""

from __future__ import annotations

import importlib.util
import io
import os
import sys
import time
from typing import IO

import numpy as np

LOOKS_PER_SECOND = 10.0  # wall-clock looks (and bar refreshes) per second of wall time
SETTLE = 0.25  # [s] of wall time measured before deciding whether the run is long
_NEVER = sys.maxsize

_FORMAT = ("{desc}{percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} steps{postfix} "
           "[{elapsed} elapsed, ETA {remaining}, {rate_fmt}]")


def _tqdm_present() -> bool:
    try:
        return importlib.util.find_spec("tqdm") is not None
    except (ImportError, ValueError):  # e.g. sys.modules["tqdm"] = None
        return False


def _is_terminal(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def _size(stream: IO[str]) -> tuple[int, int]:
    """The terminal's (columns, lines), 0 where it does not say."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        return 0, 0
    return size.columns, size.lines


class ProgressBar:
    """Step callback `cb(step, t, q, x_d, e1, k_q)` drawing a tqdm bar on `file` (stderr).

    steps: the run's control steps (t = 0 included); after: show the bar only for a run that
    will take longer than this [s of wall time]; enabled: None (default) for "when `file` is
    a terminal" (and tqdm is installed), True or False to force it (True without tqdm raises
    MissingExtra).
    """

    def __init__(self, steps: int, *, name: str = "", after: float = 2.0, file: IO[str] | None = None,
                 enabled: bool | None = None) -> None:
        self.total = int(steps)
        self.after = float(after)
        self.file = sys.stderr if file is None else file
        self.enabled = _is_terminal(self.file) if enabled is None else bool(enabled)
        if self.enabled and not _tqdm_present():
            if enabled:  # asked for: say what is missing (before the run, not when the bar would open)
                from .exceptions import MissingExtra

                raise MissingExtra("the progress bar", "tqdm", "progress")
            self.enabled = False  # on a terminal by default: no bar
        self.name = name
        self.shown = False  # whether the bar was ever drawn
        self._bar = None
        self._next = 0 if self.enabled else _NEVER  # the step of the next look at the clock
        self._stride = 64
        self._start_step = 0
        self._t0 = 0.0

    def __call__(self, step: int, t: float, q: np.ndarray, xd: np.ndarray, e1: np.ndarray, kq: np.ndarray) -> None:
        if step < self._next:  # every step but ~10 per second of wall time
            return
        self._look(step, t)

    def _look(self, step: int, t: float) -> None:
        now = time.perf_counter()
        if self._next == 0:  # the first step: start the clock
            self._t0, self._start_step = now, step
            self._next = step + self._stride
            return
        elapsed = now - self._t0
        rate = (step - self._start_step) / elapsed if elapsed > 0 else 0.0  # [steps/s]
        if self._bar is None:
            if elapsed < SETTLE:
                self._next = step + self._stride
                return
            if rate > 0 and (self.total - self._start_step) / rate < self.after:
                self._next = _NEVER  # a short run: no bar
                return
            self._open(step)
        bar = self._bar
        assert bar is not None
        bar.set_postfix_str(f"t = {t:.4g} s", refresh=False)
        bar.update(step + 1 - bar.n)
        self._stride = max(1, int(rate / LOOKS_PER_SECOND))
        self._next = step + self._stride

    def _open(self, step: int) -> None:
        from tqdm import tqdm

        # follow the terminal's size, unless it reports none (a bare pty, where tqdm would hide
        # the bar as "below the screen"): then 100 x 24
        sized = min(_size(self.file)) > 0
        self._bar = tqdm(total=self.total, initial=step + 1, desc=f"{self.name}: " if self.name else "",
                         unit=" steps", unit_scale=True, file=self.file, leave=False, dynamic_ncols=sized,
                         ncols=None if sized else 100, nrows=None if sized else 24,
                         mininterval=1.0 / LOOKS_PER_SECOND, bar_format=_FORMAT, postfix="t = 0 s")
        self.shown = True

    def close(self) -> None:
        """Remove the bar (the simulator calls it when the run ends, however it ends)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self._next = _NEVER


def progress_callbacks(steps: int, *, name: str = "", enabled: bool | None = None,
                       file: IO[str] | None = None) -> list[ProgressBar]:
    """[ProgressBar] when it can show (see ProgressBar.enabled), else []: a run without a
    terminal does not pay even the comparison."""
    bar = ProgressBar(steps, name=name, enabled=enabled, file=file)
    return [bar] if bar.enabled else []
