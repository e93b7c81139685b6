"""Fixed-step closed-loop simulation: a plant, the controller component, logging and checks.

At each control step k (t_k = k dt, k = 0..N) the controller (blf_pin.component.Controller)
reads (q_k, q'_k) and returns tau_k, held over [t_k, t_k + dt) (zero-order hold); its observer
advances once per step. The plant (blf_pin.plant.Plant; blf_pin.plant.PinocchioPlant for a
scenario) returns q'' at the start of the step and advances its state by dt. The logged f of a
step is the plant's own disturbance when it runs on the controller's model and knows it
(PinocchioPlant: the formula at t_k), else the lumped f = M0(q) q'' + C0 q' + G0 - tau of
the nominal model (at the true state). The plant also takes the last step (for that row's
q'' and f); its state after it is not logged.

With a measurement stage (blf_pin.sensing.Sensing: noise, delay) the controller reads
(q_m,k, q'_m,k) = sensing.measure(q_k, q'_k); the log, the breach check and the callbacks
keep the true state, and a step where the measured error leaves the bound while the true one
is inside ends the run with a SimulationError (the barrier is not defined there).

After each step the run stops if |e1_j| >= k_q,j (for a barrier that enforces the bound)
or if a value is not finite; the result then holds every step up to and including it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from . import fast as _fast
from .checks import number, per_joint
from .component import Controller
from .exceptions import ConstraintBreach, InputTypeError, Interrupted, ModelError, ScenarioError, SimulationError
from .plant import Plant
from .result import SimResult
from .sensing import Sensing

if TYPE_CHECKING:
    from .scenario import Scenario

StepCallback = Callable[[int, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


def simulate(
    plant: Plant,
    controller: Controller,
    *,
    q0: np.ndarray,
    dq0: np.ndarray,
    duration: float,
    callbacks: Sequence[StepCallback] = (),
    stop_on_breach: bool = True,
    name: str = "",
    sensing: Sensing | None = None,
) -> SimResult:
    """Run the closed loop from (q0, q'0) for `duration` [s] at the plant's step; every logged step.

    A breach, a non-finite value or Ctrl-C ends the run early: the result's `failure` says why
    (`ConstraintBreach`, `SimulationError`, `Interrupted`) and it holds every step up to then.
    `stop_on_breach=False` records the first breach and carries on (for barriers that do not
    enforce the bound, such as the quadratic law); non-finite values always stop the run.
    Callbacks are called after every step as cb(step, t, q, x_d, e1, k_q) (the last three are
    the controller's buffers: copy what you keep; e1 is the true error with `sensing`).
    `sensing` is what the controller sees of the state (default: the true state).
    """
    _check_run_args(plant, controller, q0, dq0, duration, callbacks, sensing)
    dt = controller.dt
    if plant.dt != dt:
        raise ModelError(f"simulate: the plant's dt = {plant.dt} s differs from the controller's dt = {dt} s")
    if tuple(plant.joint_names) != tuple(controller.joint_names):
        raise ModelError(f"simulate: the plant's joints ({', '.join(plant.joint_names)}) differ from the "
                         f"controller's model ({', '.join(controller.joint_names)})")
    steps = int(round(duration / dt))
    res = SimResult.allocate(name, controller.joint_names, np.arange(steps + 1) * dt, dt)
    res.center = np.array(controller.bound.center, dtype=float)
    res.X1 = np.array(controller.bound.X1, dtype=float)
    res.effort = np.array([j.effort for j in controller.model.joints], dtype=float)
    actuators = controller.actuators  # clipping stage: log tau_cmd too (tau is the applied torque)
    if actuators is not None:
        res.effort = actuators.effort.copy()
        if actuators.clips:
            res.tau_cmd = np.full_like(res.tau, np.nan)
    log_cmd, tau_cmd = res.tau_cmd, controller.last.tau_cmd
    # one compiled call per logged row, or None (tau_cmd logged, or sensing: f at the true state)
    fast_log = _fast.logger(res, plant, controller) if log_cmd is None and sensing is None else None
    log_q, log_dq, log_qd, log_kq = res.q, res.dq, res.qd, res.kq
    log_e2, log_tau, log_f, log_fhat = res.e2, res.tau, res.f, res.fhat
    enforce = stop_on_breach and controller.barrier.constrains

    plant.reset(q0, dq0)
    controller.reset(plant.q, plant.dq)
    measure = None
    if sensing is not None:
        sensing.reset(plant.q, plant.dq)
        measure = sensing.measure
    ctrl_step, plant_step = controller._step, plant.step  # the controller's step without input checks
    last_f = _f_of_step(plant, controller, measure is not None)
    values = controller.last
    xd, e1, e2, kq, f_hat = values.xd, values.e1, values.e2, values.kq, values.f_hat
    e1_seen = e1 if measure is None else np.full(controller.n, np.nan)  # the true e1 with sensing
    wall0 = time.perf_counter()
    last = -1
    try:
        with np.errstate(all="ignore"):  # non-finite values are detected and reported below
            for k in range(steps + 1):
                t = k * dt
                q, dq = plant.q, plant.dq
                tau = ctrl_step(t, q, dq) if measure is None else ctrl_step(t, *measure(q, dq))
                if fast_log is not None:
                    fast_log(k, q, dq, plant_step(t, tau))
                else:
                    log_q[k] = q
                    log_dq[k] = dq
                    log_qd[k] = xd
                    log_kq[k] = kq
                    log_e2[k] = e2
                    log_tau[k] = tau
                    log_fhat[k] = f_hat
                    if log_cmd is not None:
                        log_cmd[k] = tau_cmd
                    log_f[k] = last_f(plant_step(t, tau), tau, q, dq)
                last = k
                if measure is not None:
                    np.subtract(q, xd, e1_seen)
                for cb_ in callbacks:
                    cb_(k, t, log_q[k], xd, e1_seen, kq)

                u2 = controller._u2max if measure is None else _true_u2(controller, e1_seen, t, k)
                if not u2 < 1.0:  # a breach, or a non-finite state
                    ratio = np.abs(e1_seen) / kq
                    if np.isfinite(ratio).all():
                        jb = int(np.argmax(ratio))
                        breach = ConstraintBreach(t=t, step=k, joint=res.joint_names[jb],
                                                  e1=float(e1_seen[jb]), k_q=float(kq[jb]),
                                                  limit=_crossed(controller, jb))
                        if enforce:
                            raise breach
                        if res.first_breach is None:
                            res.first_breach = breach
                    else:
                        _raise_non_finite(res, k, dt)
                if k == steps and not math.isfinite(tau.sum() + dq.sum()):
                    _raise_non_finite(res, k, dt)
    except SimulationError as failure:
        res.failure = failure
    except KeyboardInterrupt:
        t_stop = max(last, 0) * dt
        res.failure = Interrupted(f"interrupted at t = {t_stop:.6g} s (step {last})", t=t_stop, step=last)
    finally:
        res.wall_time_s = time.perf_counter() - wall0
        if fast_log is not None:
            fast_log.close()  # the result's arrays become contiguous copies of the logged rows
        res.truncate(last + 1)
        np.subtract(res.q, res.qd, out=res.e1)  # e1 = q - x_d, the same operation as in the controller
        if controller.limits is not None:
            _log_limits(res, controller)
        for cb_ in callbacks:
            close = getattr(cb_, "close", None)
            if close is not None:
                close()
    return res


FOfStep = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _f_of_step(plant: Plant, controller: Controller, measured: bool = False) -> FOfStep:
    """f of the step just taken, from (q'' at its start, tau, the true q and q' there): see the
    module docstring. `measured`: the controller saw another state (its terms do not serve)."""
    exact = getattr(plant, "disturbance_torque", None)
    if exact is not None and getattr(plant, "model", None) is controller.model:
        if measured:
            return lambda ddq, tau, q, dq: exact()
        return lambda ddq, tau, q, dq: exact(controller.terms.M)  # type: ignore[union-attr]
    if measured:
        rnea = controller.model.inverse_dynamics  # M0 q'' + C0 q' + G0 at the true state
        return lambda ddq, tau, q, dq: rnea(q, dq, ddq) - tau

    def lumped(ddq: np.ndarray, tau: np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        terms = controller.terms  # the nominal model at the state the controller saw (the true one)
        assert terms is not None  # set by the step just taken
        return np.dot(terms.M, ddq) + terms.nle - tau

    return lumped


def _true_u2(controller: Controller, e1: np.ndarray, t: float, k: int) -> float:
    """max_j (e1_j / k_q,j)^2 of the true error; a SimulationError when the controller's
    measured error has left the bound (its u2max >= 1) while the true one is inside."""
    kq = controller.last.kq
    u2 = float(np.max(np.square(e1 / kq)))
    if u2 < 1.0 and not controller._u2max < 1.0:
        seen = controller.last.e1
        j = int(np.argmax(np.abs(seen) / kq))
        raise SimulationError(
            f"at t = {t:.6g} s (step {k}) the measured error of joint {controller.joint_names[j]} left the bound "
            f"(|e1| = {abs(seen[j]):.6g} >= k_q = {kq[j]:.6g} as measured, {abs(e1[j]):.6g} true): the barrier "
            "is not defined there; the sensing noise or delay is too large for this bound", t=t, step=k)
    return u2


def _crossed(controller: Controller, j: int) -> tuple[str, float, float] | None:
    """For asymmetric limits: which limit joint j crossed, its q and the limit [rad]."""
    if controller.limits is None:
        return None
    v = controller.last
    upper = v.e1[j] > 0.0
    q = float(v.xd[j] + v.e1[j])
    return ("upper", q, float(v.xd[j] + v.kq[j])) if upper else ("lower", q, float(v.xd[j] - v.kq[j]))


def _log_limits(res: SimResult, controller: Controller) -> None:
    """ka, kb (both sides of the bound) and the limits on the logged grid (computed once, after the run)."""
    limits = controller.limits
    sides = limits.sample_k(res.t, controller.reference.sample(res.t))  # type: ignore[union-attr]
    lower, upper = limits.sample_limits(res.t)  # type: ignore[union-attr]
    res.ka, res.kb, res.lower, res.upper = sides.ka, sides.kb, lower.value, upper.value


def _raise_non_finite(res: SimResult, k: int, dt: float) -> None:
    """A non-finite q at step k (or tau, dq at the last one): name the first step and joint.

    A non-finite tau or q' at step k makes q at step k + 1 non-finite, so checking q (through
    the barrier's u^2 max) every step finds it one step later at no cost per step.
    """
    for i in (k - 1, k):
        if i < 0:
            continue
        finite = np.isfinite(res.tau[i]) & np.isfinite(res.q[i]) & np.isfinite(res.dq[i])
        if not finite.all():
            joint = res.joint_names[int(np.argmin(finite))]
            raise SimulationError(f"a value stopped being finite at t = {i * dt:.6g} s (step {i}), joint {joint}",
                                  t=i * dt, step=i)
    raise SimulationError(f"a value stopped being finite at t = {k * dt:.6g} s (step {k})", t=k * dt, step=k)


def run(
    scenario: Scenario,
    *,
    callbacks: Sequence[StepCallback] = (),
    barrier: str | None = None,
    stop_on_breach: bool = True,
) -> SimResult:
    """Simulate a loaded scenario (optionally under another barrier) on its plant
    (scenario.make_plant: Pinocchio or MuJoCo), through its sensing stage if it has one."""
    _check_scenario(scenario)
    return simulate(
        scenario.make_plant(),
        Controller.from_scenario(scenario, barrier),
        q0=scenario.q0,
        dq0=scenario.dq0,
        duration=scenario.duration,
        callbacks=callbacks,
        stop_on_breach=stop_on_breach,
        name=scenario.name,
        sensing=scenario.make_sensing(),
    )


# ---------------------------------------------------------------------- argument checks
_MAX_STEPS = 10**10  # beyond any memory: a run logs 9 n floats per step


def _check_scenario(scenario: object) -> None:
    from .scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise InputTypeError(f"expected a Scenario (blf_pin.load_scenario(path)), got {type(scenario).__name__}",
                             key="run")


def _check_run_args(plant, controller, q0, dq0, duration, callbacks, sensing=None) -> None:
    """simulate()'s arguments, checked once before the loop: types, one size n for the initial
    state, a finite initial state, 0 < dt <= duration, a whole number of steps."""
    if not isinstance(controller, Controller):
        raise InputTypeError(f"expected a Controller (blf_pin.Controller.from_scenario(scenario)), got "
                             f"{type(controller).__name__}", key="controller")
    if not all(callable(getattr(plant, m, None)) for m in ("reset", "step")) or not hasattr(plant, "dt"):
        raise InputTypeError(f"expected a plant (reset, step, q, dq, dt: blf_pin.Plant), got {type(plant).__name__}",
                             key="plant")
    n = len(controller.joint_names)
    per_joint(q0, "q0", n=n, positive=False)
    per_joint(dq0, "dq0", n=n, positive=False)
    duration = number(duration, "duration", positive=True)
    dt = controller.dt
    if dt > duration:
        raise ScenarioError(f"must not exceed duration = {duration:g} s, got {dt:g}", key="dt")
    ratio = duration / dt
    if not ratio < _MAX_STEPS:
        raise ScenarioError(f"duration / dt = {ratio:.3g} steps is more than any run can log", key="duration")
    if abs(round(ratio) * dt - duration) > 1e-9 * duration:
        raise ScenarioError(f"duration = {duration:g} s is not a whole number of steps of {dt:g} s", key="dt")
    if isinstance(callbacks, (str, bytes)) or not all(callable(cb) for cb in callbacks):
        raise InputTypeError("expected a sequence of callables cb(step, t, q, x_d, e1, k_q)", key="callbacks")
    if sensing is not None and not (callable(getattr(sensing, "reset", None))
                                    and callable(getattr(sensing, "measure", None))):
        raise InputTypeError(f"expected a Sensing (reset, measure), got {type(sensing).__name__}", key="sensing")
