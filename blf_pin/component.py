"""The controller as a component: what any fixed-step loop (a simulator, a robot driver) calls.

    ctrl = Controller.from_scenario(scenario)   # law, reference, bound, observer, nominal model
    ctrl.reset(q0, dq0)                          # observer state: delta(0) = -kf M0(q0) q'0
    tau = ctrl.step(t, q, dq)                    # once per control period dt [N m]
    ctrl.last.e1, ctrl.last.kq, ctrl.last.f_hat  # that step's values by name

One step at t = k dt, in order; each stage is where later work slots in:

1. signals: x_d, x_d', x_d'', k_q, k_q', k_q'' at t, tabulated on the control grid a chunk at a
   time (blf_pin.signals.SignalTable); a t off the grid is evaluated at t itself.
2. errors: e1 = q - x_d, e1' = q' - x_d'.
3. bound: the rows of k_q, k_q', k_q'' into the kq/dkq buffers. Asymmetric limits (issue 9,
   blf_pin.limits) tabulate the sides k_a, k_b (JointLimits.sample_k) instead and choose here
   per joint from the side of e1 (select_side: k_b where e1 > 0, else k_a), with no other change.
4. law: the nominal model's M0 and C0 q' + G0 (C0 too if the observer asks), the observer's
   f_hat at this state, then BLFController.virtual_into (eqs. 21-25) and torque_into (eq. 33)
   into preallocated buffers. Both are elementwise over a leading axis except the barrier's
   max u^2 and M0 alpha' (a batch of B runs, issue 11, makes the buffers (B, n); store its
   gains as (B, n) too: numpy buffers a broadcast (n,) operand); a compiled path (issue 13)
   replaces this stage by one call on the same buffers.
5. actuator: none yet: the applied torque is the law's. Issue 9 (blf_pin.saturation) slots in
   here: tau_cmd = eq. 33 + AuxiliaryAntiWindup.correction, tau = clip_torque(tau_cmd,
   effort), the auxiliary state advanced with tau - tau_cmd, and last.tau the applied torque.
6. observer: advanced over [t, t + dt) with the applied torque.

`step` checks its inputs (shapes, finiteness) and returns a new array; the law's own arrays
are preallocated and `last` is a read-only view of them, the same object every step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .controller import BLFController, LawBuffers
from .exceptions import ModelError, SimulationError
from .signals import Bound, SignalTable, Sinusoid

if TYPE_CHECKING:
    from .barrier import Barrier
    from .model import DynamicsTerms, RobotModel
    from .observer import Observer
    from .scenario import Scenario

_F64 = np.dtype(float)


class StepValues:
    """The values of the controller's last step, by name: read-only views of its buffers.

    Per joint [SI]: xd (x_d), e1, de1 (e1'), e2, alpha, dalpha (alpha'), phi (dV/de1), kq, dkq
    (the bound and its rate), f_hat (0 without observer), tau (the applied torque); and
    u2max = max_j (e1_j / k_q,j)^2 (the bound is breached when it reaches 1). NaN before the
    first step. The arrays change in place at every step: copy what you keep.
    """

    __slots__ = ("xd", "e1", "de1", "e2", "alpha", "dalpha", "phi", "kq", "dkq", "f_hat", "tau", "_owner")
    xd: np.ndarray
    e1: np.ndarray
    de1: np.ndarray
    e2: np.ndarray
    alpha: np.ndarray
    dalpha: np.ndarray
    phi: np.ndarray
    kq: np.ndarray
    dkq: np.ndarray
    f_hat: np.ndarray
    tau: np.ndarray
    _owner: Controller
    NAMES = ("xd", "e1", "de1", "e2", "alpha", "dalpha", "phi", "kq", "dkq", "f_hat", "tau", "u2max")

    def __init__(self, arrays: dict[str, np.ndarray], owner: Controller) -> None:
        for name, a in arrays.items():
            view = a.view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)
        object.__setattr__(self, "_owner", owner)

    @property
    def u2max(self) -> float:
        return self._owner._u2max

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"Controller.last is read-only ({name})")

    def as_dict(self) -> dict[str, Any]:
        """A copy of every value, by name."""
        return {name: getattr(self, name) if name == "u2max" else getattr(self, name).copy() for name in self.NAMES}

    def __repr__(self) -> str:
        return "StepValues(" + ", ".join(f"{k}={getattr(self, k)!r}" for k in ("e1", "kq", "tau", "u2max")) + ")"


class Controller:
    """Law, reference, bound, observer and nominal model, stepped once per control period.

    `model` is the nominal model (M0, C0, G0); `law` the BLFController (gains and barrier);
    `reference` x_d(t) [rad]; `bound` k_q(t) [rad]; `dt` the control period [s] (the observer
    advances by dt per step); `observer` None or an Observer (blf_pin.observer).
    """

    def __init__(self, model: RobotModel, law: BLFController, reference: Sinusoid, bound: Bound, dt: float,
                 observer: Observer | None = None) -> None:
        n = model.n
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ModelError(f"Controller: dt = {dt!r} must be a positive number of seconds")
        sizes = {"law k1": law.k1.size, "law K2": law.K2.size, "reference": reference.n, "bound k_c": bound.k_c.n,
                 "bound X1": np.size(bound.X1)}
        kf = getattr(observer, "kf", None)
        if kf is not None:
            sizes["observer kf"] = np.size(kf)
        for what, size in sizes.items():
            if size != n:
                raise ModelError(f"Controller: {what} has {size} joints, the model {model.name!r} has {n} "
                                 f"({', '.join(model.joint_names)})")
        self._model, self._law, self._reference, self._bound = model, law, reference, bound
        self._observer, self._dt = observer, float(dt)
        self.n = n
        self.joint_names = model.joint_names
        self.terms: DynamicsTerms | None = None  # M0, C0 q' + G0 (and C0) at the last step's state
        self._shape = (n,)
        self._terms_at = model.dynamics_terms
        self._need_C = bool(getattr(observer, "needs_coriolis", False))
        self._table = SignalTable(self._sample, self._dt)
        # every array of a step in one block (fewer cache lines for the step to touch)
        block = np.full((len(LawBuffers._fields) + 4, n), np.nan)
        self._out = LawBuffers(*block[:-4])
        self._xd, self._kq, self._dkq, self._fhat = block[-4:]
        self._u2max = math.nan  # max_j u_j^2 of the last step (last.u2max)
        o = self._out
        self.last = StepValues({"xd": self._xd, "e1": o.e1, "de1": o.de1, "e2": o.e2, "alpha": o.alpha,
                                "dalpha": o.dalpha, "phi": o.phi, "kq": self._kq, "dkq": self._dkq,
                                "f_hat": self._fhat, "tau": o.tau}, self)
        self._ready = False
        # what a step reads, in one attribute (a step is ~20 us, a dozen attribute reads ~0.5)
        self._hot = (self._table.at, self._out, self._xd, self._kq, self._dkq, self._fhat, self._terms_at,
                     self._need_C, law.virtual_into, law.torque_into, observer, self._dt)

    @classmethod
    def from_scenario(cls, scenario: Scenario, barrier: str | Barrier | None = None) -> Controller:
        """The scenario's controller (optionally under another barrier): robot, gains, x_d, k_q, observer."""
        return cls(scenario.robot, scenario.make_controller(barrier), scenario.reference, scenario.bound,
                   scenario.dt, scenario.make_observer())

    # the configuration is fixed at construction (the step reads it once, in _hot): read-only
    @property
    def model(self) -> RobotModel:
        """The nominal model (M0, C0, G0)."""
        return self._model

    @property
    def law(self) -> BLFController:
        return self._law

    @property
    def reference(self) -> Sinusoid:
        return self._reference

    @property
    def bound(self) -> Bound:
        return self._bound

    @property
    def observer(self) -> Observer | None:
        return self._observer

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return self._dt

    @property
    def barrier(self) -> Barrier:
        return self._law.barrier

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        ref = self.reference.sample(t)
        return (ref.value, ref.d1, ref.d2, *self.bound.sample_kq(t))

    # ----------------------------------------------------------------- state
    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Start a run at (q0, q'0) [rad, rad/s]: the observer's state (f_hat(0) = 0 for eq. 30)."""
        q0 = self._vector("reset", "q0", q0)
        dq0 = self._vector("reset", "dq0", dq0)
        self._check_finite("reset", 0.0, q0, dq0)
        if self.observer is not None:
            self.observer.reset(self._terms_at(q0, dq0, self._need_C), dq0)
        for a in (*self._out, self._xd, self._kq, self._dkq):
            a.fill(np.nan)
        self._fhat.fill(np.nan if self.observer is not None else 0.0)
        self._u2max = math.nan
        self.terms = None
        self._ready = True

    # ----------------------------------------------------------------- the step
    def step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """tau [N m] at (t, q, q') (eq. 33), held over [t, t + dt); advances the observer.

        q [rad] and dq [rad/s] are the measured state (arrays of the model's n joints). Raises
        ModelError for a wrong shape or a step before reset, SimulationError for a non-finite
        value. A breach of the bound is not an error here: it shows as last.u2max >= 1.
        """
        if not self._ready:
            raise ModelError("Controller.step: call reset(q0, dq0) first")
        try:
            finite_t = math.isfinite(t)
        except TypeError:
            finite_t = False
        if not finite_t:
            raise ModelError(f"Controller.step: t = {t!r} is not a finite time [s]")
        shape = self._shape
        if type(q) is not np.ndarray or q.dtype is not _F64 or q.shape != shape:
            q = self._vector("step", "q", q)
        if type(dq) is not np.ndarray or dq.dtype is not _F64 or dq.shape != shape:
            dq = self._vector("step", "dq", dq)
        if not math.isfinite(np.dot(q, dq)):  # non-finite if any entry is (or on overflow: checked next)
            self._check_finite("step", t, q, dq)
        return self._step(t, q, dq).copy()

    def _step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The step without input checks (blf_pin.simulate checks the state itself); returns the
        controller's own tau buffer, valid until the next step."""
        at, out, xd_, kq_, dkq_, fhat_, terms_at, need_C, virtual_into, torque_into, observer, dt = self._hot
        columns, i = at(t)  # 1. signals
        c0, c1, c2, c3, c4, c5 = columns
        xd, dxd, ddxd, kq, dkq, ddkq = c0[i], c1[i], c2[i], c3[i], c4[i], c5[i]  # type: ignore[index]
        np.subtract(q, xd, out.e1)  # 2. errors
        np.subtract(dq, dxd, out.de1)
        xd_[...] = xd  # 3. bound (issue 9: k from the side of e1, into kq / dkq)
        kq_[...] = kq
        dkq_[...] = dkq
        terms = self.terms = terms_at(q, dq, need_C)  # 4. law
        self._u2max = virtual_into(out, dq, dxd, ddxd, kq, dkq, ddkq)
        f_hat = None
        if observer is not None:
            f_hat = observer.estimate(terms, dq)
            fhat_[...] = f_hat
        tau = torque_into(out, terms.M, terms.nle, f_hat)
        # 5. actuator: tau is applied as the law asks (issue 9: clip / anti-windup here)
        if observer is not None:
            observer.advance(tau, dt)  # 6. observer, fed the applied torque
        return tau

    # ----------------------------------------------------------------- checks
    def _vector(self, where: str, name: str, x: Any) -> np.ndarray:
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"Controller.{where}: {name} = {x!r} is not an array of {self.n} numbers") from None
        if a.shape != self._shape:
            raise ModelError(f"Controller.{where}: {name} has shape {a.shape}, expected ({self.n},) "
                             f"for joints {', '.join(self.joint_names)}")
        return a

    def _check_finite(self, where: str, t: float, q: np.ndarray, dq: np.ndarray) -> None:
        for name, a in (("q", q), ("dq", dq)):
            bad = ~np.isfinite(a)
            if bad.any():
                j = int(np.argmax(bad))
                step = round(t / self.dt) if math.isfinite(t) else -1
                raise SimulationError(f"Controller.{where}: {name} of joint {self.joint_names[j]} is {a[j]} at "
                                      f"t = {t:.6g} s", t=t, step=step)
