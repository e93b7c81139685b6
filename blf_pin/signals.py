"""Time signals with analytic derivatives: references x_d(t), envelopes k_c(t), disturbances.

Every signal is per joint  s(t) = offset + amplitude * sin(frequency * t + phase), so

    s'  =  amplitude * frequency   * cos(frequency * t + phase)
    s'' = -amplitude * frequency^2 * sin(frequency * t + phase)

A constant is a sinusoid of zero amplitude; an infinite offset is "unconstrained" (its
derivatives are 0). Signals depend on time only, so the simulator samples them on the
whole time grid at once, outside the control loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .checks import SHOWN, per_joint
from .exceptions import InputTypeError, ScenarioError
from .text import show


class Samples(NamedTuple):
    """A signal and its first two derivatives on a time grid, each of shape (len(t), n)."""

    value: np.ndarray
    d1: np.ndarray
    d2: np.ndarray


@dataclass(frozen=True)
class Sinusoid:
    """offset + amplitude * sin(frequency * t + phase), per joint (arrays of length n).

    offset [unit], amplitude [unit], frequency [rad/s], phase [rad].
    """

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        _check_sinusoid(self)

    @classmethod
    def constant(cls, value: np.ndarray | float, n: int | None = None) -> Sinusoid:
        v = np.atleast_1d(np.asarray(value, dtype=float))
        if n is not None:
            v = np.broadcast_to(v, (n,))
        zero = np.zeros_like(v)
        return cls(v, zero, zero, zero)

    @property
    def n(self) -> int:
        return self.offset.size

    @property
    def is_zero(self) -> bool:
        return bool(np.all(self.offset == 0.0) and np.all(self.amplitude == 0.0))

    def sample(self, t: np.ndarray) -> Samples:
        """Value and analytic derivatives at times t [s] (1-D array)."""
        t = np.asarray(t, dtype=float)[:, None]
        arg = self.frequency * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a, w = self.amplitude, self.frequency
        with np.errstate(invalid="ignore"):
            value = self.offset + a * s
        return Samples(value, a * w * c, -a * w * w * s)

    def __call__(self, t: float) -> np.ndarray:
        """Value at one time t [s]."""
        return self.sample(np.array([t])).value[0]


@dataclass(frozen=True)
class Bound:
    """Position constraint |q - center| < k_c(t), error bound k_q = k_c - X1 (Assumption 4)."""

    k_c: Sinusoid  # [rad]; offset inf = unconstrained
    X1: np.ndarray  # [rad], X1 >= |x_d(t) - center|
    center: np.ndarray  # [rad]

    def __post_init__(self) -> None:
        _check_bound(self)

    def sample_kq(self, t: np.ndarray):
        """k_q, k_q', k_q'' on the grid t, each (len(t), n)."""
        kc = self.k_c.sample(t)
        return kc.value - self.X1, kc.d1, kc.d2


@dataclass(frozen=True)
class Disturbance:
    """f = M0(q) a(t) + C0(q, q') b(t) + d(t) (paper eq. 54 with an added direct torque d)."""

    M0: Sinusoid | None = None  # a(t) [rad/s^2]
    C0: Sinusoid | None = None  # b(t) [rad/s]
    torque: Sinusoid | None = None  # d(t) [N m]

    def __post_init__(self) -> None:
        for name in ("M0", "C0", "torque"):
            s = getattr(self, name)
            if s is not None and not isinstance(s, Sinusoid):
                raise InputTypeError(f"expected a Sinusoid or None, got {type(s).__name__}", key=f"Disturbance.{name}")
            if s is not None and s.is_zero:
                object.__setattr__(self, name, None)


# ---------------------------------------------------------------------- checks
_FIELDS = ("offset", "amplitude", "frequency", "phase")


def _check_sinusoid(s: Sinusoid) -> None:
    """Every field a scalar or a vector of one length n; amplitude, frequency and phase finite,
    offset not NaN (it may be infinite: unconstrained). Stores read-only float vectors."""
    arrays = []
    for name in _FIELDS:
        value = getattr(s, name)
        try:
            if value is None or isinstance(value, (str, bytes, dict)):
                raise TypeError
            arrays.append(np.atleast_1d(np.asarray(value, dtype=float)))
        except (TypeError, ValueError):
            raise InputTypeError(f"expected numbers, got {show(value, SHOWN)}", key=f"Sinusoid.{name}") from None
    n = max(a.size for a in arrays)
    for name, a in zip(_FIELDS, arrays):
        if a.size not in (1, n) or a.ndim != 1:
            raise ScenarioError(f"has shape {a.shape}, expected ({n},) or a scalar", key=f"Sinusoid.{name}")
        bad = np.isnan(a) if name == "offset" else ~np.isfinite(a)
        if bad.any():
            need = "not NaN" if name == "offset" else "finite"
            raise ScenarioError(f"must be {need}, got {float(a[int(np.argmax(bad))])!r}", key=f"Sinusoid.{name}")
        a = np.broadcast_to(a, (n,)).copy()
        a.setflags(write=False)
        object.__setattr__(s, name, a)


def _check_bound(b: Bound) -> None:
    """k_c a Sinusoid; X1 (>= 0) and center finite, a scalar or one per joint of k_c."""
    if not isinstance(b.k_c, Sinusoid):
        raise InputTypeError(f"expected a Sinusoid, got {type(b.k_c).__name__}", key="Bound.k_c")
    n = b.k_c.n
    object.__setattr__(b, "X1", per_joint(b.X1, "Bound.X1", n=n, positive=False, nonnegative=True, scalar_ok=True))
    object.__setattr__(b, "center", per_joint(b.center, "Bound.center", n=n, positive=False, scalar_ok=True))


# Rows are tabulated a chunk of _CHUNK steps at a time: memory bounded on long runs, and at
# most a chunk's rows sampled beyond the end of a run (the table does not know its length).
# (Growing chunks sampled up to 64 % past the end; blf_pin.fast.Grid reads both names.)
_CHUNK = 1 << 10
_FIRST_CHUNK = _CHUNK
# A time within this fraction of a step of the grid is taken as on it (a loop's t += dt).
_ON_GRID = 1e-6


class SignalTable:
    """Rows of time signals on the grid of a fixed-step loop, tabulated a chunk at a time.

    `sample(times)` gives a tuple of arrays (len(times), ...), or None for an absent signal.
    For the step starting at t = k dt, `at(t)` returns (columns, j): columns[m][j + p] is the
    row of signal m at t + p dt / substeps, p = 0..substeps (the RK4 stage times for
    substeps = 2), and columns[m] is None for an absent signal. Tabulated times are
    (integer j) * (dt / substeps), so every chunk gives the same bits as one whole-run
    sample; a t off the grid (beyond 1e-6 dt) is sampled at t itself.

    The columns are plain lists of row views (indexing a list costs less than indexing an
    array), and nothing else is kept per step: a chunk of per-step tuples is tens of
    thousands of objects for Python's garbage collector to walk, mid-run.
    """

    def __init__(self, sample: Callable[[np.ndarray], tuple[np.ndarray | None, ...]], dt: float,
                 substeps: int = 1) -> None:
        self._sample = sample
        self._dt = float(dt)
        self._inv = 1.0 / self._dt
        self._h = self._dt / substeps
        self._s = int(substeps)
        self._base = 0
        self._len = 0
        self._columns: tuple[list | None, ...] = ()

    def at(self, t: float) -> tuple[tuple[list | None, ...], int]:
        """(columns, j) of the step starting at t [s] (see the class docstring)."""
        k = round(t * self._inv)
        i = k - self._base
        if 0 <= i < self._len and t == k * self._dt:
            return self._columns, self._s * i
        return self._lookup(t, k)

    def _lookup(self, t: float, k: int) -> tuple[tuple[list | None, ...], int]:
        if abs(t - k * self._dt) > _ON_GRID * self._dt or k < 0:
            return self._columns_of(t + self._h * np.arange(self._s + 1)), 0
        i = k - self._base
        if not 0 <= i < self._len:  # the chunk of steps k, k + 1, ...
            self._base, i = k, 0
            self._len = _CHUNK
            s = self._s
            self._columns = self._columns_of(np.arange(s * k, s * (k + self._len) + 1) * self._h)
        return self._columns, self._s * i

    def _columns_of(self, times: np.ndarray) -> tuple[list | None, ...]:
        return tuple(None if a is None else list(a) for a in self._sample(times))
