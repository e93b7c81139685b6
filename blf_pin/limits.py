"""Asymmetric position limits lower(t) < q < upper(t) (DESIGN.md section 6), pure numpy.

Per joint, with lower(t) < x_d(t) < upper(t) on the whole run (`check`),

    k_a = x_d - lower > 0,   k_b = upper - x_d > 0     [rad]
    e1 = q - x_d in (-k_a, k_b)   <=>   lower < q < upper       (no X1, no Assumption 4)

and the barrier takes k, k', k'' from the side of e1: k_b where e1 > 0, k_a where e1 <= 0
(`select_side`). The law of section 1 is then unchanged (BLFController.virtual with that
k): u = e1 / k, phi = e1 / (1 - u^2), alpha = x_d' - k1 e1 - k' g(u), eq. 28 piecewise.
An infinite side (lower = -inf or upper = +inf) has k = inf, k' = k'' = 0: the law there
is the unconstrained one (u = 0, B = 0).

Across the switch at e1 = 0 (e1, e1' and the side's k' continuous, only k jumping from
k_a to k_b), from B = g(u), phi and alpha' = x_d'' - k1 e1' - k'' g(u) - k' g'(u) u',
u' = (e1' - u k') / k, as functions of e1 at fixed t (checked in tests/test_limits.py):

| barrier      | phi near 0            | g(u) near 0   | smoothness across e1 = 0                    |
| ------------ | --------------------- | ------------- | ------------------------------------------- |
| improved_log | e1 + e1^3/k^2         | -u^3/2        | V1 C3; phi, alpha C2; alpha', tau C1        |
| tan          | e1 + pi^2 e1^5/(4k^4) | -pi^2 u^5/6   | phi, alpha C4; alpha', tau C3               |
| log          | e1/k^2 + e1^3/k^4     | -u            | V1 C1; phi, alpha C0; alpha', tau jump      |
| quadratic    | e1                    | 0             | no switch (k unused)                        |

For log, phi' jumps from 1/k_a^2 to 1/k_b^2, alpha = x_d' - k1 e1 + k' e1/k has slope
-k1 + k'/k on each side, and alpha' jumps by e1' (k_b'/k_b - k_a'/k_a) (tau by M0 times
that) whenever e1' != 0 and the two sides' k'/k differ (constant limits: k_a' = x_d',
k_b' = -x_d'). The improved barrier needs no Tee-style high-order exponent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from .signals import Samples, Sinusoid


class Signal(Protocol):
    """A per-joint time signal with analytic derivatives (blf_pin.signals.Sinusoid)."""

    def sample(self, t: np.ndarray) -> Samples: ...


class Joint(Protocol):
    """What `JointLimits.from_urdf` reads of blf_pin.model.JointInfo."""

    @property
    def lower(self) -> float: ...  # [rad]

    @property
    def upper(self) -> float: ...  # [rad]


class SideBounds(NamedTuple):
    """k, k', k'' of both sides on a time grid: `a` and `b` each (len(t), 3, n).

    a[:, 0] = k_a = x_d - lower, a[:, 1] = k_a', a[:, 2] = k_a''; b likewise for
    k_b = upper - x_d [rad, rad/s, rad/s^2]; inf (with zero derivatives) for an absent side.
    """

    a: np.ndarray
    b: np.ndarray

    @property
    def ka(self) -> np.ndarray:
        """k_a on the grid, (len(t), n) [rad] (the CSV's ka_j)."""
        return self.a[:, 0]

    @property
    def kb(self) -> np.ndarray:
        """k_b on the grid, (len(t), n) [rad] (the CSV's kb_j)."""
        return self.b[:, 0]


class LimitViolation(NamedTuple):
    """The first place where lower < value < upper fails (time, then joint order)."""

    what: str  # "reference" or "initial position"
    joint: int  # index in model order
    t: float  # [s]
    value: float  # x_d or q(0) [rad]
    lower: float  # [rad]
    upper: float  # [rad]

    def describe(self, joint_names: Sequence[str]) -> str:
        """One line for the loader, e.g. 'reference x_d = 1.02 at t = 3.1 s is not inside ...'."""
        name = joint_names[self.joint] if self.joint < len(joint_names) else f"#{self.joint + 1}"
        symbol = "x_d" if self.what == "reference" else "q(0)"
        return (f"joint {name}: {self.what} {symbol} = {self.value:.6g} at t = {self.t:.6g} s is not inside "
                f"(lower, upper) = ({self.lower:.6g}, {self.upper:.6g})")


def _side(value: np.ndarray, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Stack (k, k', k'') as (T, 3, n), with zero derivatives where k is infinite."""
    finite = np.isfinite(value)
    return np.stack([value, np.where(finite, d1, 0.0), np.where(finite, d2, 0.0)], axis=1)


@dataclass(frozen=True)
class JointLimits:
    """lower(t) < q < upper(t) per joint [rad]: any signals with `sample(t)` (Sinusoid:
    offset + amplitude sin(frequency t + phase); offset -inf / +inf for an absent side)."""

    lower: Signal
    upper: Signal

    def __post_init__(self) -> None:
        n_lo, n_up = getattr(self.lower, "n", None), getattr(self.upper, "n", None)
        if n_lo is not None and n_up is not None and n_lo != n_up:
            raise ValueError(f"lower has {n_lo} joints and upper {n_up}")

    @classmethod
    def constant(cls, lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray) -> JointLimits:
        """Constant limits [rad] (-inf / +inf allowed)."""
        lo, up = np.atleast_1d(np.asarray(lower, float)), np.atleast_1d(np.asarray(upper, float))
        n = max(lo.size, up.size)
        return cls(Sinusoid.constant(lo, n), Sinusoid.constant(up, n))

    @classmethod
    def from_urdf(cls, joints: Sequence[Joint], margin: float | Sequence[float] | np.ndarray = 0.0) -> JointLimits:
        """lower = URDF lower + margin, upper = URDF upper - margin [rad] (RobotModel.joints).

        A joint without a URDF limit stays unbounded on that side. Raises ValueError for a
        negative or non-finite margin or a margin that leaves no range.
        """
        lo = np.array([j.lower for j in joints], dtype=float)
        up = np.array([j.upper for j in joints], dtype=float)
        m = np.broadcast_to(np.asarray(margin, dtype=float), lo.shape)
        if not (np.all(np.isfinite(m)) and np.all(m >= 0.0)):
            raise ValueError(f"margin must be finite and >= 0, got {np.asarray(margin).tolist()}")
        lo, up = lo + m, up - m
        empty = np.flatnonzero(~(lo < up))
        if empty.size:
            i = int(empty[0])
            raise ValueError(f"margin {m[i]:.6g} leaves no range for joint #{i + 1} "
                             f"(URDF limits [{joints[i].lower:.6g}, {joints[i].upper:.6g}])")
        return cls.constant(lo, up)

    def sample_limits(self, t: np.ndarray) -> tuple[Samples, Samples]:
        """lower and upper with their derivatives on the grid t [s] (for figures)."""
        return self.lower.sample(t), self.upper.sample(t)

    def sample_k(self, t: np.ndarray, reference: Samples) -> SideBounds:
        """k_a = x_d - lower and k_b = upper - x_d with two derivatives, on the grid t [s].

        `reference` is x_d sampled on the same grid (Sinusoid.sample(t)).
        """
        lo, up = self.sample_limits(t)
        xd, dxd, ddxd = reference
        with np.errstate(invalid="ignore"):
            a = _side(xd - lo.value, dxd - lo.d1, ddxd - lo.d2)
            b = _side(up.value - xd, up.d1 - dxd, up.d2 - ddxd)
        return SideBounds(a, b)

    def check(self, t: np.ndarray, reference: Samples, q0: np.ndarray) -> LimitViolation | None:
        """The first violation of lower < q(0) < upper at t[0] (the initial time) or of
        lower < x_d < upper on the grid t (earliest time, then lowest joint), or None."""
        lo, up = self.sample_limits(t)
        q0 = np.asarray(q0, dtype=float)
        bad0 = ~((lo.value[0] < q0) & (q0 < up.value[0]))
        if bad0.any():
            j = int(np.argmax(bad0))
            return LimitViolation("initial position", j, float(t[0]), float(q0[j]),
                                  float(lo.value[0, j]), float(up.value[0, j]))
        xd = reference.value
        bad = ~((lo.value < xd) & (xd < up.value))
        if bad.any():
            k, j = (int(i) for i in np.unravel_index(int(np.argmax(bad)), bad.shape))
            return LimitViolation("reference", j, float(t[k]), float(xd[k, j]),
                                  float(lo.value[k, j]), float(up.value[k, j]))
        return None


def select_side(e1: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k, k', k'') of the side of e1: from b (k_b, upper side) where e1 > 0, else from a.

    e1 is (..., n); a and b are (..., 3, n) rows of `SideBounds` (any leading batch axes
    that broadcast). Returns three (..., n) arrays for BLFController.virtual's kq, dkq, ddkq.
    """
    upper = e1 > 0.0
    if upper.ndim == 1:  # one run: (n,) broadcasts against (3, n)
        s = np.where(upper, b, a)
        return s[0], s[1], s[2]
    s = np.where(upper[..., None, :], b, a)
    return s[..., 0, :], s[..., 1, :], s[..., 2, :]


def margins(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Distance to the nearer limit, min(q - lower, upper - q) [rad] (negative: outside)."""
    return np.minimum(q - lower, upper - q)
