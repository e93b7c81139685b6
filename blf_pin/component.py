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
   blf_pin.limits, DESIGN.md section 6) tabulate the sides k_a, k_b (JointLimits.sample_k)
   instead and choose here per joint from the side of e1 (select_side: k_b = upper - x_d where
   e1 > 0, else k_a = x_d - lower), with no other change: u2max < 1 means lower < q < upper.
4. law: the nominal model's M0 and C0 q' + G0 (C0 too if the observer asks), the observer's
   f_hat at this state, then BLFController.virtual_into (eqs. 21-25) and torque_into (eq. 33)
   into preallocated buffers. Both are elementwise over a leading axis except the barrier's
   max u^2 and M0 alpha' (a batch of B runs, issue 11, makes the buffers (B, n); store its
   gains as (B, n) too: numpy buffers a broadcast (n,) operand). The compiled path
   (issue 13, blf_pin.fast: built-in barriers and observers, numba installed) does stages 1-6
   as CRBA + RNEA and one kernel call on the same buffers; a controller with asymmetric limits
   or an actuator stage takes the numpy path.
5. actuator (blf_pin.saturation, only when the scenario clips): tau_cmd = the law's torque (plus
   the auxiliary anti-windup correction (K2 - M0 K_xi) xi), tau = clip(tau_cmd, -effort, effort),
   xi advanced with Delta = tau - tau_cmd; last.tau is the applied torque. Without saturation
   the stage is skipped.
6. observer: advanced over [t, t + dt) with the applied torque.

`step` checks its inputs (shapes, finiteness) and returns a new array; the law's own arrays
are preallocated and `last` is a read-only view of them, the same object every step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from . import fast as _fast
from .checks import number
from .controller import BLFController, LawBuffers
from .exceptions import InputTypeError, ModelError, SimulationError
from .limits import select_side
from .signals import Bound, SignalTable, Sinusoid

if TYPE_CHECKING:
    from .barrier import Barrier
    from .limits import JointLimits
    from .model import DynamicsTerms, RobotModel
    from .observer import Observer
    from .saturation import Actuators, AuxiliaryAntiWindup
    from .scenario import Scenario

_F64 = np.dtype(float)


class StepValues:
    """The values of the controller's last step, by name: read-only views of its buffers.

    Per joint [SI]: xd (x_d), e1, de1 (e1'), e2, alpha, dalpha (alpha'), phi (dV/de1), kq, dkq
    (the bound and its rate; with asymmetric limits, of the side of e1), f_hat (0 without
    observer), tau (the applied torque), tau_cmd (the law's; tau itself without an actuator
    stage), xi (the anti-windup state [rad/s], 0 without compensation); and
    u2max = max_j (e1_j / k_q,j)^2 (the bound is breached when it reaches 1). NaN before the
    first step. The arrays change in place at every step: copy what you keep.
    """

    __slots__ = ("xd", "e1", "de1", "e2", "alpha", "dalpha", "phi", "kq", "dkq", "f_hat", "tau", "tau_cmd", "xi",
                 "_owner")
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
    tau_cmd: np.ndarray
    xi: np.ndarray
    _owner: Controller
    NAMES = ("xd", "e1", "de1", "e2", "alpha", "dalpha", "phi", "kq", "dkq", "f_hat", "tau", "tau_cmd", "xi",
             "u2max")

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
    advances by dt per step); `observer` None or an Observer (blf_pin.observer); `limits`
    asymmetric JointLimits (replacing `bound`'s k_q); `actuators` the actuator stage.
    """

    def __init__(self, model: RobotModel, law: BLFController, reference: Sinusoid, bound: Bound, dt: float,
                 observer: Observer | None = None, *, limits: JointLimits | None = None,
                 actuators: Actuators | None = None) -> None:
        _check_parts(model, law, reference, bound, observer)
        dt = number(dt, "Controller.dt", positive=True)
        n = model.n
        sizes = {"law k1": law.k1.size, "law K2": law.K2.size, "reference": reference.n, "bound k_c": bound.k_c.n,
                 "bound X1": np.size(bound.X1)}
        kf = getattr(observer, "kf", None)
        if kf is not None:
            sizes["observer kf"] = np.size(kf)
        for what, size in sizes.items():
            if size != n:
                raise ModelError(f"Controller: {what} has {size} joints, the model {model.name!r} has {n} "
                                 f"({', '.join(model.joint_names)})")
        self.model = model
        self.law = law
        self.reference = reference
        self.bound = bound
        self.observer = observer
        self.dt = float(dt)
        self.n = n
        self.joint_names = model.joint_names
        self.terms: DynamicsTerms | None = None  # M0, C0 q' + G0 (and C0) at the last step's state
        self._shape = (n,)
        self._terms_at = model.dynamics_terms
        self._need_C = bool(getattr(observer, "needs_coriolis", False))
        self.limits = limits
        self.actuators = actuators  # the effort limits; the stage runs only when it clips
        self._table = SignalTable(self._sample if limits is None else self._sample_sides, self.dt)
        # the law's buffers, x_d, k_q, k_q', f_hat: rows of one workspace (the compiled path's, issue 13)
        self._w = _fast.workspace(n)
        self._out = LawBuffers(*self._w[:9, :n])
        self._xd, self._kq, self._dkq, self._fhat = self._w[9:13, :n]
        self._u2max = math.nan  # max_j u_j^2 of the last step (last.u2max)
        o = self._out
        self._tau_cmd, self._xi = np.full(n, np.nan), np.zeros(n)
        # the clip's (-effort, effort) [N m] and anti-windup, None unless the scenario clips
        self._clip: tuple[np.ndarray, np.ndarray] | None = None
        self._aw: AuxiliaryAntiWindup | None = None
        if actuators is not None and actuators.clips:
            self._clip = (-actuators.effort, actuators.effort)
            self._aw = actuators.make_compensation()
        clips = self._clip is not None
        self.last = StepValues({"xd": self._xd, "e1": o.e1, "de1": o.de1, "e2": o.e2, "alpha": o.alpha,
                                "dalpha": o.dalpha, "phi": o.phi, "kq": self._kq, "dkq": self._dkq,
                                "f_hat": self._fhat, "tau": o.tau,
                                "tau_cmd": self._tau_cmd if clips else o.tau,
                                "xi": self._xi}, self)
        self._ready = False
        # None: the numpy path (numba off, a barrier of one's own, asymmetric limits or an actuator stage)
        self._fast = _fast.for_controller(self) if limits is None and not clips else None
        if self._fast is not None:
            self._step = self._fast.step  # type: ignore[method-assign]  # stages 1-6 compiled (blf_pin.fast)

    @classmethod
    def from_scenario(cls, scenario: Scenario, barrier: str | Barrier | None = None) -> Controller:
        """The scenario's controller (optionally under another barrier): robot, gains, x_d, k_q, observer."""
        return cls(scenario.robot, scenario.make_controller(barrier), scenario.reference, scenario.bound,
                   scenario.dt, scenario.make_observer(), limits=getattr(scenario, "limits", None),
                   actuators=getattr(scenario, "actuators", None))

    @property
    def barrier(self) -> Barrier:
        return self.law.barrier

    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        ref = self.reference.sample(t)
        return (ref.value, ref.d1, ref.d2, *self.bound.sample_kq(t))

    def _sample_sides(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """x_d with its derivatives, then both sides' (k, k', k'') rows (T, 3, n) (limits.SideBounds)."""
        ref = self.reference.sample(t)
        return (ref.value, ref.d1, ref.d2, *self.limits.sample_k(t, ref))  # type: ignore[union-attr]

    # ----------------------------------------------------------------- state
    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Start a run at (q0, q'0) [rad, rad/s]: the observer's state (f_hat(0) = 0 for eq. 30)."""
        q0 = self._vector("reset", "q0", q0)
        dq0 = self._vector("reset", "dq0", dq0)
        self._check_finite("reset", 0.0, q0, dq0)
        if self.observer is not None:
            self.observer.reset(self._terms_at(q0, dq0, self._need_C), dq0)
        if self._fast is not None:
            self._fast.reset()
        for a in (*self._out, self._xd, self._kq, self._dkq, self._tau_cmd):
            a.fill(np.nan)
        self._xi.fill(0.0)
        if self._aw is not None:
            self._aw.reset()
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
        out = self._out
        columns, i = self._table.at(t)  # 1. signals
        if self.limits is None:
            c0, c1, c2, c3, c4, c5 = columns
            xd, dxd, ddxd, kq, dkq, ddkq = c0[i], c1[i], c2[i], c3[i], c4[i], c5[i]  # type: ignore[index]
            np.subtract(q, xd, out.e1)  # 2. errors
        else:
            c0, c1, c2, c3, c4 = columns
            xd, dxd, ddxd, a, b = c0[i], c1[i], c2[i], c3[i], c4[i]  # type: ignore[index]
            np.subtract(q, xd, out.e1)
            kq, dkq, ddkq = select_side(out.e1, a, b)  # 3. bound: the side of e1
        np.subtract(dq, dxd, out.de1)
        self._xd[...] = xd  # 3. bound
        self._kq[...] = kq
        self._dkq[...] = dkq
        law = self.law  # 4. law
        terms = self.terms = self._terms_at(q, dq, self._need_C)
        self._u2max = law.virtual_into(out, dq, dxd, ddxd, kq, dkq, ddkq)
        observer = self.observer
        f_hat = None
        if observer is not None:
            f_hat = observer.estimate(terms, dq)
            self._fhat[...] = f_hat
        tau = law.torque_into(out, terms.M, terms.nle, f_hat)
        clip = self._clip
        if clip is not None:  # 5. actuator
            self._actuate(tau, terms.M, clip)
        if observer is not None:
            observer.advance(tau, self.dt)  # 6. observer, fed the applied torque
        return tau

    def _actuate(self, tau: np.ndarray, M: np.ndarray, clip: tuple[np.ndarray, np.ndarray]) -> None:
        """tau (the law's buffer) becomes the applied torque: tau_cmd = tau + the anti-windup
        correction, tau = clip(tau_cmd, -effort, effort); xi advances with tau - tau_cmd."""
        cmd, aw = self._tau_cmd, self._aw
        if aw is not None:
            np.add(tau, aw.correction(M, self.law.K2), cmd)
        else:
            cmd[...] = tau
        np.minimum(np.maximum(cmd, clip[0], out=tau), clip[1], out=tau)
        if aw is not None:
            aw.advance(M, tau - cmd, self.dt)
            self._xi[...] = aw.xi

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


def _check_parts(model: object, law: object, reference: object, bound: object, observer: object) -> None:
    """The Controller's parts are of the right kinds (InputTypeError, also a TypeError, if not)."""
    from .model import RobotModel

    for key, value, cls in (("model", model, RobotModel), ("law", law, BLFController),
                            ("reference", reference, Sinusoid), ("bound", bound, Bound)):
        if not isinstance(value, cls):
            raise InputTypeError(f"expected a {cls.__name__}, got {type(value).__name__}", key=f"Controller.{key}")
    if observer is not None and not all(callable(getattr(observer, m, None)) for m in ("reset", "estimate", "advance")):
        raise InputTypeError(f"expected an observer (reset, estimate, advance), got {type(observer).__name__}",
                             key="Controller.observer")
