"""The plant protocol and the Pinocchio plant: the simulated arm that a controller drives.

A plant holds its state (q, q') and advances it over one control period dt with the torque
held (zero-order hold):

    plant.reset(q0, dq0)
    ddq = plant.step(t, tau)      # q'' at (t, q, q') under tau, then (q, q') advanced to t + dt

`PinocchioPlant` integrates

    M(q) q'' + C(q, q') q' + G(q) = tau + f,    f = M(q) a(t) + C(q, q') b(t) + d(t) + e(q, q')

by one classical RK4 step per period with Pinocchio's ABA: the formula disturbance
(blf_pin.signals.Disturbance, paper eq. 54 plus a direct torque d) and an extra torque
e(q, q') (e.g. friction: negative when it opposes motion) are evaluated at every RK4 stage,
since they are part of the plant. As M^-1 (M a) = a this is q'' = a + ABA(q, q', tau + C b + d + e).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from . import fast as _fast
from .checks import number
from .exceptions import ModelError
from .signals import Disturbance, SignalTable

if TYPE_CHECKING:
    from .model import RobotModel

_dot, _add, _mul = np.dot, np.add, np.multiply
ExtraTorque = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (q, q') -> torque [N m]


@runtime_checkable
class Plant(Protocol):
    """What a closed loop (blf_pin.simulate) needs of a simulated or real arm."""

    n: int
    joint_names: tuple[str, ...]
    dt: float  # [s], the control period

    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None: ...

    @property
    def q(self) -> np.ndarray:  # current position [rad] (do not modify)
        ...

    @property
    def dq(self) -> np.ndarray:  # current velocity [rad/s] (do not modify)
        ...

    def step(self, t: float, tau: np.ndarray) -> np.ndarray:
        """q'' at (t, q, q') under the held tau (the start of the step) [rad/s^2], then advance
        the state from t to t + dt with tau held."""
        ...


class PinocchioPlant:
    """The arm of `model` under the formula disturbance and an extra torque, RK4 with ABA.

    `disturbance`: f = M a(t) + C b(t) + d(t) (default none); `extra_torque(q, dq)` [N m] is
    added to it at every stage (default none). `q`, `dq` are new arrays after every step (a
    reference kept by the caller stays the state it was). The signals are tabulated on the
    half-step grid t = j dt / 2 a chunk at a time; the C b(t) term's Coriolis matrix at the
    start of the step serves both the first stage and `disturbance_torque`.
    """

    def __init__(self, model: RobotModel, dt: float, disturbance: Disturbance | None = None,
                 extra_torque: ExtraTorque | None = None) -> None:
        dt = number(dt, "PinocchioPlant.dt", positive=True)
        if extra_torque is not None and not callable(extra_torque):
            raise ModelError(f"PinocchioPlant: extra_torque = {extra_torque!r} must be a function (q, dq) -> torque")
        self.model = model
        self.n: int = model.n
        self.joint_names: tuple[str, ...] = model.joint_names
        self.dt = float(dt)
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        for name in ("M0", "C0", "torque"):
            s = getattr(self.disturbance, name)
            if s is not None and s.n != self.n:
                raise ModelError(f"PinocchioPlant: disturbance {name} has {s.n} joints, the model {self.n}")
        self.extra_torque = extra_torque
        d = self.disturbance
        self._signals = (d.M0, d.C0, d.torque)
        self._table = None if all(s is None for s in self._signals) else SignalTable(self._sample, self.dt, 2)
        self._no_columns = ((None, None, None), 0)
        n = self.n
        self._y = np.full(2 * n, np.nan)
        self._q, self._dq = self._y[:n], self._y[n:]
        # RK4 stage derivatives of y = (q, q') and the stage states, with their halves as views
        # made once (slicing in the step costs more than the arithmetic at small n)
        self._K = K = np.empty((4, 2 * n))
        self._Kr = tuple(K[i] for i in range(4))
        self._Kq = tuple(K[i, :n] for i in range(4))
        self._Kv = tuple(K[i, n:] for i in range(4))
        self._ys = ys = np.empty(2 * n)
        self._qs, self._vs = ys[:n], ys[n:]
        self._weights = np.array([1.0, 2.0, 2.0, 1.0]) * (self.dt / 6.0)
        self._later = ((0.5 * self.dt, 1, 0), (0.5 * self.dt, 1, 1), (self.dt, 2, 2))  # (step, row, stage)
        self._shape = (n,)
        self._forward, self._coriolis = model.forward_dynamics, model.coriolis_matrix
        self._f0: np.ndarray | None = None  # C b + d + e at the start of the last step
        self._a0: np.ndarray | None = None  # a at the start of the last step
        self._q0_last = self._q
        self._zeros = np.zeros(n)
        self._ready = False
        self._fast = _fast.for_plant(self)  # None: the numpy RK4 below (numba off, or an extra torque)

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray | None, ...]:
        return tuple(None if s is None else s.sample(t).value for s in self._signals)

    # ----------------------------------------------------------------- state
    @property
    def q(self) -> np.ndarray:
        """Current position [rad]."""
        return self._q

    @property
    def dq(self) -> np.ndarray:
        """Current velocity [rad/s]."""
        return self._dq

    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Set the state (q, q') [rad, rad/s]."""
        y = np.concatenate([self._vector("q0", q0), self._vector("dq0", dq0)])
        self._y, self._q, self._dq = y, y[:self.n], y[self.n:]
        self._f0 = self._a0 = None
        self._ready = True

    def _vector(self, name: str, x: np.ndarray) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n,):
            raise ModelError(f"PinocchioPlant.reset: {name} has shape {a.shape}, the model has {self.n} joints")
        return a

    # ----------------------------------------------------------------- dynamics
    def step(self, t: float, tau: np.ndarray) -> np.ndarray:
        """q'' at the start of the step [rad/s^2]; then (q, q') advanced by RK4 to t + dt, tau held."""
        n = self.n
        if type(tau) is not np.ndarray or tau.shape != self._shape:
            tau = np.asarray(tau, dtype=float)
            if tau.shape != self._shape:
                raise ModelError(f"PinocchioPlant.step: tau has shape {tau.shape}, the model has {n} joints")
        if not (self._ready and math.isfinite(t)):
            raise ModelError(f"PinocchioPlant.step: t = {t!r} s is not finite" if self._ready
                             else "PinocchioPlant.step: call reset(q0, dq0) first")
        if self._fast is not None:
            return self._fast.step(t, tau)
        columns, j = self._no_columns if self._table is None else self._table.at(t)
        al, bl, dl = columns  # rows of a, b, d at j, j + 1, j + 2: t, t + dt/2, t + dt
        forward, coriolis, extra = self._forward, self._coriolis, self.extra_torque
        dot, add, mul = _dot, _add, _mul
        y, K, Kr, Kq, Kv = self._y, self._K, self._Kr, self._Kq, self._Kv
        ys, qs, vs = self._ys, self._qs, self._vs
        q, dq = self._q, self._dq

        # stage 1 at (t, q, q'): its input is also the disturbance at the start of the step
        a = None if al is None else al[j]
        b = None if bl is None else bl[j]
        d = None if dl is None else dl[j]
        u0 = tau
        if b is not None:
            u0 = u0 + dot(coriolis(q, dq), b)
        if d is not None:
            u0 = u0 + d
        if extra is not None:
            u0 = u0 + extra(q, dq)
        self._f0 = None if u0 is tau else u0 - tau
        self._a0 = a
        self._q0_last = q
        ddq = forward(q, dq, u0)
        if a is not None:
            ddq = ddq + a
        Kq[0][...] = dq
        Kv[0][...] = ddq
        for h, dj, prev in self._later:  # stages 2-4 at (t + h, y + h K_prev)
            mul(Kr[prev], h, ys)
            add(y, ys, ys)
            js = j + dj
            a = None if al is None else al[js]
            b = None if bl is None else bl[js]
            d = None if dl is None else dl[js]
            u = tau
            if b is not None:
                u = u + dot(coriolis(qs, vs), b)
            if d is not None:
                u = u + d
            if extra is not None:
                u = u + extra(qs, vs)
            Kq[prev + 1][...] = vs
            if a is not None:
                add(forward(qs, vs, u), a, Kv[prev + 1])
            else:
                Kv[prev + 1][...] = forward(qs, vs, u)
        self._y = y = y + self._weights @ K
        self._q, self._dq = y[:n], y[n:]
        return ddq

    def disturbance_torque(self, M: np.ndarray | None = None) -> np.ndarray:
        """f at the start of the last step: M a(t) + C b(t) + d(t) + e(q, q') [N m], a new array.

        M is M(q) at that state if the caller has it (a controller on the same model does);
        else it is computed. Equal to M q'' + C q' + G - tau to rounding.
        """
        if self._fast is not None:
            return self._fast.disturbance_torque(M)
        f = self._zeros if self._f0 is None else self._f0
        if self._a0 is not None:
            if M is None:
                M = self.model.mass_matrix(self._q0_last)
            return f + np.dot(M, self._a0)
        return f.copy()
