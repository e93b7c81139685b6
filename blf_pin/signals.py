"""Time signals with analytic derivatives: references x_d(t), envelopes k_c(t), disturbances.

Every signal is per joint  s(t) = offset + amplitude * sin(frequency * t + phase), so

    s'  =  amplitude * frequency   * cos(frequency * t + phase)
    s'' = -amplitude * frequency^2 * sin(frequency * t + phase)

A constant is a sinusoid of zero amplitude; an infinite offset is "unconstrained" (its
derivatives are 0). Signals depend on time only, so the simulator samples them on the
whole time grid at once, outside the control loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .checks import per_joint, show
from .exceptions import InputTypeError, ScenarioError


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
            raise InputTypeError(f"expected numbers, got {show(value)}", key=f"Sinusoid.{name}") from None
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
