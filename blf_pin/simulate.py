"""Fixed-step closed-loop simulation: a plant, the controller component, logging and checks.

At each control step k (t_k = k dt, k = 0..N) the controller (blf_pin.component.Controller)
reads (q_k, q'_k) and returns tau_k, held over [t_k, t_k + dt) (zero-order hold); its observer
advances once per step. The plant (blf_pin.plant.Plant; blf_pin.plant.PinocchioPlant for a
scenario) returns q'' at the start of the step and advances its state by dt. The logged f of a
step is the plant's own disturbance when it runs on the controller's model and knows it
(PinocchioPlant: the formula at t_k), else the lumped f = M0(q) q'' + C0 q' + G0 - tau of
the nominal model. The plant also takes the last step (for that row's q'' and f); its
state after it is not logged.

After each step the run stops if |e1_j| >= k_q,j (for a barrier that enforces the bound)
or if a value is not finite; the result then holds every step up to and including it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .component import Controller
from .exceptions import ConstraintBreach, Interrupted, ModelError, SimulationError
from .plant import PinocchioPlant, Plant
from .result import SimResult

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
) -> SimResult:
    """Run the closed loop from (q0, q'0) for `duration` [s] at the plant's step; every logged step.

    A breach, a non-finite value or Ctrl-C ends the run early: the result's `failure` says why
    (`ConstraintBreach`, `SimulationError`, `Interrupted`) and it holds every step up to then.
    `stop_on_breach=False` records the first breach and carries on (for barriers that do not
    enforce the bound, such as the quadratic law); non-finite values always stop the run.
    Callbacks are called after every step as cb(step, t, q, x_d, e1, k_q) (the last three are
    the controller's buffers: copy what you keep).
    """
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
    log_q, log_dq, log_qd, log_kq = res.q, res.dq, res.qd, res.kq
    log_e2, log_tau, log_f, log_fhat = res.e2, res.tau, res.f, res.fhat
    enforce = stop_on_breach and controller.barrier.constrains

    plant.reset(q0, dq0)
    controller.reset(plant.q, plant.dq)
    ctrl_step, plant_step = controller._step, plant.step  # the controller's step without input checks
    exact_f, lumped_f = _f_of_step(plant, controller)
    values = controller.last
    xd, e1, e2, kq, f_hat = values.xd, values.e1, values.e2, values.kq, values.f_hat
    wall0 = time.perf_counter()
    last = -1
    try:
        with np.errstate(all="ignore"):  # non-finite values are detected and reported below
            for k in range(steps + 1):
                t = k * dt
                q, dq = plant.q, plant.dq
                log_q[k] = q
                log_dq[k] = dq
                tau = ctrl_step(t, q, dq)
                log_qd[k] = xd
                log_kq[k] = kq
                log_e2[k] = e2
                log_tau[k] = tau
                log_fhat[k] = f_hat
                ddq = plant_step(t, tau)
                log_f[k] = exact_f(controller.terms.M) if exact_f is not None else lumped_f(ddq, tau)  # type: ignore[union-attr]
                last = k
                for cb_ in callbacks:
                    cb_(k, t, log_q[k], xd, e1, kq)

                if not controller._u2max < 1.0:  # a breach, or a non-finite state
                    ratio = np.abs(e1) / kq
                    if np.isfinite(ratio).all():
                        jb = int(np.argmax(ratio))
                        breach = ConstraintBreach(t=t, step=k, joint=res.joint_names[jb],
                                                  e1=float(e1[jb]), k_q=float(kq[jb]))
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
        res.truncate(last + 1)
        np.subtract(res.q, res.qd, out=res.e1)  # e1 = q - x_d, the same operation as in the controller
        for cb_ in callbacks:
            close = getattr(cb_, "close", None)
            if close is not None:
                close()
    return res


def _f_of_step(plant: Plant, controller: Controller) -> tuple[Callable[[np.ndarray], np.ndarray] | None,
                                                               Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """How to log f of the step just taken (see the module docstring): the plant's own
    disturbance_torque(M0) when it runs on the controller's model and has one (else None),
    and the lumped f from (q'' at the start of the step, tau)."""
    exact = getattr(plant, "disturbance_torque", None)
    if getattr(plant, "model", None) is not controller.model:
        exact = None

    def lumped(ddq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        # the nominal model at the state the controller saw: the plant's own while the
        # controller reads plant.q, plant.dq (sensing between them would need the true state's)
        terms = controller.terms
        assert terms is not None  # set by the step just taken
        return np.dot(terms.M, ddq) + terms.nle - tau

    return exact, lumped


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
    """Simulate a loaded scenario (optionally under another barrier) on the Pinocchio plant."""
    return simulate(
        PinocchioPlant(scenario.robot, scenario.dt, scenario.disturbance),
        Controller.from_scenario(scenario, barrier),
        q0=scenario.q0,
        dq0=scenario.dq0,
        duration=scenario.duration,
        callbacks=callbacks,
        stop_on_breach=stop_on_breach,
        name=scenario.name,
    )
