"""Barrier functions V(e, k) for the backstepping law, pure numpy, vectorised over joints.

For any barrier, with phi = dV/de and B = (dV/dk) / (dV/de), the virtual control
alpha = x_d' - k1 e1 - k_q' B makes dV1/dt = sum(-k1 phi e1 + phi e2) exactly (paper eq. 28,
DESIGN.md section 1). Every barrier here is of the form B = g(u) with u = e / k, so

    B_e = dB/de = g'(u) / k,       B_k = dB/dk = -u g'(u) / k,

and DESIGN.md's alpha' = x_d'' - k1 e1' - k_q'' B - k_q' (B_e e1' + B_k k_q') is the same as
alpha' = x_d'' - k1 e1' - k_q'' g(u) - k_q' g'(u) u'  with  u' = (e1' - u k_q') / k_q.

All functions accept k = inf (unconstrained) and very large k (1e8) and are accurate near
u = 0, where closed forms cancel catastrophically: small |u| uses the Taylor series.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

# |u| below this uses the series (h, h'); above it the closed form loses < 1e-14 relative.
_SERIES_U = 0.3
# The tangent barrier's closed form cancels harder (B ~ u^5): series below |u| = 0.3 too.
_SERIES_TAN = 0.3
# h(u) = u x S_h(x), h'(u) = x S_dh(x) with x = u^2 and
# S_h = -sum_{n>=2} x^(n-2) / (n (n-1)),  S_dh = -sum_{n>=2} (2n-1) x^(n-2) / (n (n-1)),
# n = 2..21: at x < 0.09 the first omitted term is below 1e-22 of the sum.
_N = np.arange(2, 22, dtype=float)
_POWERS = _N - 2.0
_SERIES = np.stack([-1.0 / (_N * (_N - 1.0)), -(2.0 * _N - 1.0) / (_N * (_N - 1.0))], axis=1)  # (20, 2)


def _improved_g_dg(u: np.ndarray, x: np.ndarray, xmax: float) -> tuple[np.ndarray, np.ndarray]:
    """h(u) and h'(u) given x = u^2 and its maximum (series below |u| = 0.3); any shape
    ((n,) or (B, n) for B runs at once: elementwise)."""
    if xmax < _SERIES_U * _SERIES_U:
        s = (x[..., None] ** _POWERS) @ _SERIES
        return u * x * s[..., 0], x * s[..., 1]
    g = np.empty_like(u)
    dg = np.empty_like(u)
    small = x < _SERIES_U * _SERIES_U
    if small.any():
        xs = x[small]
        s = (xs[:, None] ** _POWERS) @ _SERIES
        g[small] = u[small] * xs * s[:, 0]
        dg[small] = xs * s[:, 1]
    big = ~small
    ub, xb = u[big], x[big]
    log = np.log1p(-xb)
    g[big] = -(1.0 - xb) * log / ub - ub
    dg[big] = ((1.0 + xb) * log + xb) / xb
    return g, dg


class BarrierTerms(NamedTuple):
    """What the controller needs of a barrier at (e, k), one entry per joint."""

    u: np.ndarray  # e / k (0 where k = inf)
    phi: np.ndarray  # dV/de
    B: np.ndarray  # (dV/dk) / (dV/de) = g(u) [dimensionless]
    dB: np.ndarray  # g'(u) = dB/du
    u2max: float  # max_j u_j^2: the run breaches the bound when it reaches 1 (over all runs of a batch)


def u2max_per_run(u: np.ndarray) -> np.ndarray:
    """max_j u_j^2 per run of a batch u (B, n) -> (B,): a run breaches when its entry reaches 1
    (NaN when its state is not finite)."""
    return np.max(u * u, axis=-1)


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
        return self.g(e / k) * self.phi(e, k)

    def partials(self, e: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """B_e = dB/de = g'(u)/k and B_k = dB/dk = -u g'(u)/k (DESIGN.md section 1)."""
        u = e / k
        be = self.dg(u) / k
        return be, -u * be

    def terms(self, e: np.ndarray, k: np.ndarray) -> BarrierTerms:
        """u, phi, B, dB/du at (e, k)."""
        u = e / k
        return BarrierTerms(u, self.phi(e, k), self.g(u), self.dg(u), float((u * u).max()))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


# ---------------------------------------------------------------- improved log (paper)
def h(u: np.ndarray) -> np.ndarray:
    """h(u) = (1 - u^2)(-log(1 - u^2)) / u - u  (the bracket B' of eq. 24, simplified); h(0) = 0."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    x = u * u
    return _improved_g_dg(u, x, float(x.max()))[0]


def dh(u: np.ndarray) -> np.ndarray:
    """h'(u) = ((1 + u^2) log(1 - u^2) + u^2) / u^2; h'(0) = 0."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    x = u * u
    return _improved_g_dg(u, x, float(x.max()))[1]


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

    def terms(self, e, k):
        u = e / k
        x = u * u
        xmax = float(x.max())
        g, dg = _improved_g_dg(u, x, xmax)
        return BarrierTerms(u, e / (1.0 - x), g, dg, xmax)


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
    cls = BARRIERS.get(name) if isinstance(name, str) else None
    if cls is None:
        from .exceptions import InputTypeError, ScenarioError

        error = ScenarioError if isinstance(name, str) else InputTypeError
        raise error(f"unknown barrier {repr(name)[:60]}; known: {', '.join(BARRIERS)}", key="barrier")
    return cls()
