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
        arrays = [np.atleast_1d(np.asarray(a, dtype=float)) for a in
                  (self.offset, self.amplitude, self.frequency, self.phase)]
        n = max(a.size for a in arrays)
        for field, a in zip(("offset", "amplitude", "frequency", "phase"), arrays):
            if a.size not in (1, n) or a.ndim != 1:
                raise ValueError(f"{field} has shape {a.shape}, expected ({n},) or a scalar")
            a = np.broadcast_to(a, (n,)).copy()
            a.setflags(write=False)
            object.__setattr__(self, field, a)
        if not (np.all(np.isfinite(self.amplitude)) and np.all(np.isfinite(self.frequency))
                and np.all(np.isfinite(self.phase))):
            raise ValueError("amplitude, frequency and phase must be finite")
        if np.any(np.isnan(self.offset)):
            raise ValueError("offset must not be NaN")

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
            if s is not None and s.is_zero:
                object.__setattr__(self, name, None)
