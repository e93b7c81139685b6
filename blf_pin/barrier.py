"""Barrier functions V(e, k) for the backstepping law, pure numpy, vectorised over joints.

For any barrier, with phi = dV/de and B = (dV/dk) / (dV/de), the virtual control
alpha = x_d' - k1 e1 - k_q' B makes dV1/dt = sum(-k1 phi e1 + phi e2) exactly (paper eq. 28,
DESIGN.md section 1). Every barrier here is of the form B = g(u) with u = e / k, so

    B_e = dB/de = g'(u) / k,       B_k = dB/dk = -u g'(u) / k,

and alpha' = x_d'' - k1 e1' - k_q'' B - k_q' (B_e e1' + B_k k_q').

All functions accept k = inf (unconstrained) and very large k (1e8) and are accurate near
u = 0, where closed forms cancel catastrophically: small |u| uses the Taylor series.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

# |u| below this uses the series; above it the closed form loses at most ~2e-14 relative.
_SERIES_U = 0.1
# The tangent barrier's closed form cancels harder (B ~ u^5): series below |u| = 0.3.
_SERIES_TAN = 0.3
# Coefficients of h(u) = -sum_{n>=2} u^(2n-1) / (n (n-1)) and h'(u), n = 2..12 (enough for
# |u| < 0.1: the next term is below 1e-22 relative).
_N = np.arange(2, 13, dtype=float)
_H_COEF = 1.0 / (_N * (_N - 1.0))  # multiplies -u^(2n-1)
_DH_COEF = (2.0 * _N - 1.0) / (_N * (_N - 1.0))  # multiplies -u^(2n-2)


def _horner(coef: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_j coef[j] x^j by Horner's rule."""
    acc = np.full_like(x, coef[-1])
    for c in coef[-2::-1]:
        acc *= x
        acc += c
    return acc


def _ratio(e: np.ndarray, k: np.ndarray) -> np.ndarray:
    """u = e / k (0 where k = inf)."""
    return e / k


class BarrierTerms(NamedTuple):
    """What the controller needs of a barrier at (e, k), one entry per joint."""

    phi: np.ndarray  # dV/de [V-units / rad]
    B: np.ndarray  # (dV/dk) / (dV/de) [dimensionless]
    B_e: np.ndarray  # dB/de [1/rad]
    B_k: np.ndarray  # dB/dk [1/rad]


class Barrier:
    """A barrier V(e, k) with B = g(u), u = e/k. Subclasses define value, phi, g, dg."""

    name: str = ""
    constrains: bool = True  # False for the quadratic law: the bound is not enforced

    def value(self, e: np.ndarray, k: np.ndarray) -> np.ndarray:
        """V(e, k) per joint."""
        raise NotImplementedError

    def phi(self, e: np.ndarray, k: np.ndarray) -> np.ndarray:
        """phi = dV/de per joint."""
        raise NotImplementedError

    def g(self, u: np.ndarray) -> np.ndarray:
        """B as a function of u = e / k."""
        raise NotImplementedError

    def dg(self, u: np.ndarray) -> np.ndarray:
        """dB/du."""
        raise NotImplementedError

    def dV_dk(self, e: np.ndarray, k: np.ndarray) -> np.ndarray:
        """dV/dk = B phi (for the Lyapunov-derivative identity)."""
        return self.g(_ratio(e, k)) * self.phi(e, k)

    def terms(self, e: np.ndarray, k: np.ndarray) -> BarrierTerms:
        """phi, B, B_e, B_k at (e, k)."""
        u = e / k
        dg = self.dg(u)
        return BarrierTerms(self.phi(e, k), self.g(u), dg / k, -u * dg / k)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


# ---------------------------------------------------------------- improved log (paper)
def h(u: np.ndarray) -> np.ndarray:
    """h(u) = (1 - u^2)(-log(1 - u^2)) / u - u  (the bracket B' of eq. 24, simplified); h(0) = 0."""
    u = np.asarray(u, dtype=float)
    x = u * u
    small = np.abs(u) < _SERIES_U
    out = np.empty_like(u)
    if small.any():
        us, xs = u[small], x[small]
        out[small] = -us * xs * _horner(_H_COEF, xs)
    if not small.all():
        ub, xb = u[~small], x[~small]
        out[~small] = -(1.0 - xb) * np.log1p(-xb) / ub - ub
    return out


def dh(u: np.ndarray) -> np.ndarray:
    """h'(u) = ((1 + u^2) log(1 - u^2) + u^2) / u^2; h'(0) = 0."""
    u = np.asarray(u, dtype=float)
    x = u * u
    small = np.abs(u) < _SERIES_U
    out = np.empty_like(u)
    if small.any():
        xs = x[small]
        out[small] = -xs * _horner(_DH_COEF, xs)
    if not small.all():
        xb = x[~small]
        out[~small] = ((1.0 + xb) * np.log1p(-xb) + xb) / xb
    return out


def _neg_log1m_over(x: np.ndarray) -> np.ndarray:
    """-log(1 - x) / x, equal to 1 at x = 0 (series below 1e-4)."""
    out = np.ones_like(x)
    nz = x > 1e-4
    out[nz] = -np.log1p(-x[nz]) / x[nz]
    sm = ~nz
    out[sm] = 1.0 + x[sm] * (0.5 + x[sm] * (1.0 / 3.0 + x[sm] * 0.25))
    return out


class ImprovedLog(Barrier):
    """The paper's barrier (eq. 1, 18): V = k^2/2 log(k^2 / (k^2 - e^2)).

    phi = k^2 e / (k^2 - e^2) = e / (1 - u^2);  B = h(u).  With k = inf it is e^2/2.
    """

    name = "improved_log"

    def value(self, e, k):
        u = e / k
        x = u * u
        return 0.5 * e * e * _neg_log1m_over(x)

    def phi(self, e, k):
        u = e / k
        return e / (1.0 - u * u)

    def g(self, u):
        return h(u)

    def dg(self, u):
        return dh(u)


# ---------------------------------------------------------------- traditional log
class Log(Barrier):
    """Traditional time-varying log barrier (paper ref. [43]): V = 1/2 log(k^2 / (k^2 - e^2)).

    phi = e / (k^2 - e^2);  B = -u.  As k -> inf both V and phi go to 0 (it degenerates).
    """

    name = "log"

    def value(self, e, k):
        u = e / k
        return -0.5 * np.log1p(-u * u)

    def phi(self, e, k):
        u = e / k
        return u / (k * (1.0 - u * u))

    def g(self, u):
        return -np.asarray(u, dtype=float)

    def dg(self, u):
        return -np.ones_like(np.asarray(u, dtype=float))


# ---------------------------------------------------------------- tangent
def _tan_g(u: np.ndarray) -> np.ndarray:
    """g(u) = sin(pi u^2) / (pi u) - u  (B of the tangent barrier)."""
    u = np.asarray(u, dtype=float)
    out = np.empty_like(u)
    small = np.abs(u) < _SERIES_TAN
    if small.any():
        # u (sin(y)/y - 1) with y = pi u^2 = u (-y^2/6 + y^4/120 - ...), to y^10
        us = u[small]
        y2 = (math.pi * us * us) ** 2
        out[small] = us * y2 * (
            -1.0 / 6.0 + y2 * (1.0 / 120.0 + y2 * (-1.0 / 5040.0 + y2 * (1.0 / 362880.0 - y2 / 39916800.0)))
        )
    if not small.all():
        ub = u[~small]
        out[~small] = np.sin(math.pi * ub * ub) / (math.pi * ub) - ub
    return out


def _tan_dg(u: np.ndarray) -> np.ndarray:
    """g'(u) = 2 cos(pi u^2) - sin(pi u^2) / (pi u^2) - 1."""
    u = np.asarray(u, dtype=float)
    out = np.empty_like(u)
    small = np.abs(u) < _SERIES_TAN
    if small.any():
        # derivative of the series above: -5 pi^2 u^4/6 + 9 pi^4 u^8/120 - 13 pi^6 u^12/5040 + ...
        y2 = (math.pi * u[small] ** 2) ** 2
        out[small] = y2 * (
            -5.0 / 6.0 + y2 * (9.0 / 120.0 + y2 * (-13.0 / 5040.0 + y2 * (17.0 / 362880.0 - y2 * 21.0 / 39916800.0)))
        )
    if not small.all():
        y = math.pi * u[~small] ** 2
        out[~small] = 2.0 * np.cos(y) - np.sin(y) / y - 1.0
    return out


class Tan(Barrier):
    """Tangent barrier: V = k^2/pi tan(pi e^2 / (2 k^2)).

    phi = e sec^2(pi u^2 / 2);  B = sin(pi u^2)/(pi u) - u.  With k = inf it is e^2/2.
    """

    name = "tan"

    def value(self, e, k):
        u = e / k
        y = 0.5 * math.pi * u * u
        ratio = np.ones_like(y)
        nz = y > 1e-8
        ratio[nz] = np.tan(y[nz]) / y[nz]
        return 0.5 * e * e * ratio

    def phi(self, e, k):
        u = e / k
        c = np.cos(0.5 * math.pi * u * u)
        return e / (c * c)

    def g(self, u):
        return _tan_g(u)

    def dg(self, u):
        return _tan_dg(u)


# ---------------------------------------------------------------- quadratic
class Quadratic(Barrier):
    """V = e^2/2: no barrier (plain backstepping); phi = e, B = 0. The bound is not enforced."""

    name = "quadratic"
    constrains = False

    def value(self, e, k):
        return 0.5 * np.asarray(e, dtype=float) ** 2

    def phi(self, e, k):
        return np.array(e, dtype=float)

    def g(self, u):
        return np.zeros_like(np.asarray(u, dtype=float))

    def dg(self, u):
        return np.zeros_like(np.asarray(u, dtype=float))


BARRIERS: dict[str, type[Barrier]] = {cls.name: cls for cls in (ImprovedLog, Log, Tan, Quadratic)}


def make_barrier(name: str) -> Barrier:
    """The barrier registered under `name` (one of BARRIERS)."""
    return BARRIERS[name]()
