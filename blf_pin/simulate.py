"""Fixed-step closed-loop simulation: zero-order-hold control, RK4 plant, per-step logging.

At each control step k (t_k = k dt, k = 0..N) the controller reads (q_k, q'_k), computes
tau_k once and holds it over [t_k, t_k + dt); the observer estimate f_hat_k is taken at the
same state and the observer advances once per step. The plant

    M0(q) q'' = tau_k + f(t, q, q') - C0(q, q') q' - G0(q)

is integrated over the step by classical RK4 with Pinocchio's forward dynamics, the
disturbance f = M0 a(t) + C0 b(t) + d(t) being evaluated at every RK4 stage (it is part of
the plant). With M0^-1 (M0 a) = a this is q'' = a + ABA(q, q', tau + C0 b + d).

After each step the run stops if |e1_j| >= k_q,j (for a barrier that enforces the bound)
or if a value is not finite; the result then holds every step up to and including it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .checks import number, per_joint
from .controller import BLFController
from .exceptions import ConstraintBreach, InputTypeError, Interrupted, ScenarioError, SimulationError
from .observer import Observer
from .result import SimResult
from .signals import Bound, Disturbance, Sinusoid

if TYPE_CHECKING:
    from .model import RobotModel
    from .scenario import Scenario

_CHUNK = 1 << 16  # steps of signal rows listed at a time

StepCallback = Callable[[int, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@dataclass
class Plant:
    """What simulate() integrates: the model and its initial state."""

    model: RobotModel
    q0: np.ndarray
    dq0: np.ndarray
    disturbance: Disturbance = field(default_factory=Disturbance)


def simulate(
    plant: Plant,
    controller: BLFController,
    reference: Sinusoid,
    bound: Bound,
    *,
    duration: float,
    dt: float,
    observer: Observer | None = None,
    callbacks: Sequence[StepCallback] = (),
    stop_on_breach: bool = True,
    name: str = "",
) -> SimResult:
    """Run the closed loop for `duration` [s] at step `dt` [s]; returns every logged step.

    A breach, a non-finite value or Ctrl-C ends the run early: the result's `failure` says why
    (`ConstraintBreach`, `SimulationError`, `Interrupted`) and it holds every step up to then.
    `stop_on_breach=False` records the first breach and carries on (for barriers that do not
    enforce the bound, such as the quadratic law); non-finite values always stop the run.
    """
    _check_run_args(plant, controller, reference, bound, duration, dt, observer, callbacks)
    model = plant.model
    n = model.n
    steps = int(round(duration / dt))
    t_grid = np.arange(steps + 1) * dt
    t_half = np.arange(2 * steps + 1) * (0.5 * dt)  # RK4 stages at t_k, t_k + dt/2, t_k + dt

    # Signals depend on time only: sample them once; the loop indexes lists of their rows
    # (cheaper than indexing the arrays), built a chunk of steps at a time to bound memory.
    ref = reference.sample(t_grid)
    kq_all, dkq_all, ddkq_all = bound.sample_kq(t_grid)
    grid = (ref.value, ref.d1, ref.d2, kq_all, dkq_all, ddkq_all)
    dist = plant.disturbance
    halves = tuple(None if sig is None else sig.sample(t_half).value for sig in (dist.M0, dist.C0, dist.torque))
    base = -_CHUNK  # the first step of the listed chunk; the loop lists the first one at k = 0

    res = SimResult.allocate(name, model.joint_names, t_grid, dt)
    res.qd[:] = ref.value
    res.kq[:] = kq_all
    res.center = np.array(bound.center, dtype=float)
    res.X1 = np.array(bound.X1, dtype=float)
    res.effort = np.array([j.effort for j in model.joints], dtype=float)
    log_q, log_dq, log_e2 = res.q, res.dq, res.e2
    log_tau, log_f, log_fhat = res.tau, res.f, res.fhat
    enforce = stop_on_breach and controller.barrier.constrains

    y = np.concatenate([np.asarray(plant.q0, dtype=float), np.asarray(plant.dq0, dtype=float)])
    K = np.empty((4, 2 * n))  # RK4 stage derivatives of y = (q, q')
    weights = np.array([1.0, 2.0, 2.0, 1.0]) * (dt / 6.0)
    zeros = np.zeros(n)
    half = 0.5 * dt
    terms_at = model.dynamics_terms
    forward = model.forward_dynamics
    coriolis = model.coriolis_matrix
    virtual = controller.virtual
    torque = controller.torque_from_terms
    need_C = dist.C0 is not None or getattr(observer, "needs_coriolis", False)
    if observer is not None:
        observer.reset(terms_at(y[:n], y[n:], need_C), y[n:])

    def plant_input(j: int, qs: np.ndarray, vs: np.ndarray, tau: np.ndarray, C: np.ndarray | None = None):
        """tau + C0(q, q') b(t_j) + d(t_j): what ABA takes (the M0 a part is added to q'')."""
        u = tau
        if b_half is not None:
            u = u + (coriolis(qs, vs) if C is None else C) @ b_half[j]
        if d_half is not None:
            u = u + d_half[j]
        return u

    def derivative(j: int, qs: np.ndarray, vs: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        """out = d/dt (q, q') at (qs, vs) and time t_j, for the plant input u."""
        out[:n] = vs
        if a_half is not None:
            np.add(forward(qs, vs, u), a_half[j], out=out[n:])
        else:
            out[n:] = forward(qs, vs, u)

    later_stages = ((half, 1, 0), (half, 1, 1), (dt, 2, 2))  # (step, half-step index, previous stage)
    wall0 = time.perf_counter()
    last = -1
    try:
        with np.errstate(all="ignore"):  # non-finite values are detected and reported below
            for k in range(steps + 1):
                if k - base >= _CHUNK:  # the next chunk of signal rows: steps k.., half steps 2k..
                    base = k
                    xd, dxd, ddxd, kq, dkq, ddkq = (list(a[base:base + _CHUNK]) for a in grid)
                    a_half, b_half, d_half = (None if a is None else list(a[2 * base:2 * base + 2 * _CHUNK + 1])
                                              for a in halves)
                i = k - base
                q, dq = y[:n], y[n:]
                terms = terms_at(q, dq, need_C)
                v = virtual(q, dq, xd[i], dxd[i], ddxd[i], kq[i], dkq[i], ddkq[i])
                f_hat = observer.estimate(terms, dq) if observer is not None else zeros
                tau = torque(terms.M, terms.nle, v, f_hat)

                # the plant's input over the first RK4 stage, and the disturbance acting at t_k
                j0 = 2 * i  # the half-step row of t_k in this chunk
                u0 = plant_input(j0, q, dq, tau, terms.C)
                f = u0 - tau if u0 is not tau else zeros
                if a_half is not None:
                    f = f + terms.M @ a_half[j0]

                log_q[k] = q
                log_dq[k] = dq
                log_e2[k] = v.e2
                log_tau[k] = tau
                log_f[k] = f
                log_fhat[k] = f_hat
                last = k
                for cb_ in callbacks:
                    cb_(k, k * dt, q, xd[i], v.e1, kq[i])

                if not v.u2max < 1.0:  # a breach, or a non-finite state
                    ratio = np.abs(v.e1) / kq[i]
                    if np.isfinite(ratio).all():
                        jb = int(np.argmax(ratio))
                        breach = ConstraintBreach(t=k * dt, step=k, joint=res.joint_names[jb],
                                                  e1=float(v.e1[jb]), k_q=float(kq[i][jb]))
                        if enforce:
                            raise breach
                        if res.first_breach is None:
                            res.first_breach = breach
                    else:
                        _raise_non_finite(res, k, dt)
                if k == steps:
                    if not math.isfinite(tau.sum() + dq.sum()):
                        _raise_non_finite(res, k, dt)
                    break

                if observer is not None:
                    observer.advance(tau, dt)
                # RK4 over [t_k, t_k + dt] with tau held; stage 1 reuses C0 at (q_k, q'_k)
                derivative(j0, q, dq, u0, K[0])
                for h_step, dj, prev in later_stages:
                    ys = y + h_step * K[prev]
                    qs, vs = ys[:n], ys[n:]
                    derivative(j0 + dj, qs, vs, plant_input(j0 + dj, qs, vs, tau), K[prev + 1])
                y = y + weights @ K
    except SimulationError as failure:
        res.failure = failure
    except KeyboardInterrupt:
        t_stop = max(last, 0) * dt
        res.failure = Interrupted(f"interrupted at t = {t_stop:.6g} s (step {last})", t=t_stop, step=last)
    finally:
        res.wall_time_s = time.perf_counter() - wall0
        res.truncate(last + 1)
        np.subtract(res.q, res.qd, out=res.e1)  # e1 = q - x_d, the same operation as in the loop
        for cb_ in callbacks:
            close = getattr(cb_, "close", None)
            if close is not None:
                close()
    return res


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
    """Simulate a loaded scenario (optionally under another barrier)."""
    _check_scenario(scenario)
    plant = Plant(scenario.robot, scenario.q0, scenario.dq0, scenario.disturbance)
    return simulate(
        plant,
        scenario.make_controller(barrier),
        scenario.reference,
        scenario.bound,
        duration=scenario.duration,
        dt=scenario.dt,
        observer=scenario.make_observer(),
        callbacks=callbacks,
        stop_on_breach=stop_on_breach,
        name=scenario.name,
    )


# ---------------------------------------------------------------------- argument checks
_MAX_STEPS = 10**10  # beyond any memory: a run logs 9 n floats per step


def _check_scenario(scenario: object) -> None:
    from .scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise InputTypeError(f"expected a Scenario (blf_pin.load_scenario(path)), got {type(scenario).__name__}",
                             key="run")


def _check_run_args(plant, controller, reference, bound, duration, dt, observer, callbacks) -> None:
    """simulate()'s arguments, checked once before the loop: types, one size n for every
    per-joint value, a finite initial state, 0 < dt <= duration, a whole number of steps."""
    from .model import RobotModel

    if not isinstance(plant, Plant) or not isinstance(plant.model, RobotModel):
        raise InputTypeError(f"expected a Plant(model, q0, dq0, disturbance), got {type(plant).__name__}", key="plant")
    n = plant.model.n
    per_joint(plant.q0, "Plant.q0", n=n, positive=False)
    per_joint(plant.dq0, "Plant.dq0", n=n, positive=False)
    if not isinstance(plant.disturbance, Disturbance):
        raise InputTypeError(f"expected a Disturbance, got {type(plant.disturbance).__name__}", key="Plant.disturbance")
    for key, value, cls in (("controller", controller, BLFController), ("reference", reference, Sinusoid),
                            ("bound", bound, Bound)):
        if not isinstance(value, cls):
            raise InputTypeError(f"expected a {cls.__name__}, got {type(value).__name__}", key=key)
    sizes = {"controller.k1": controller.k1.size, "reference": reference.n, "bound.k_c": bound.k_c.n}
    dist = plant.disturbance
    for k in ("M0", "C0", "torque"):
        if getattr(dist, k) is not None:
            sizes[f"disturbance.{k}"] = getattr(dist, k).n
    if observer is not None:
        if not all(callable(getattr(observer, m, None)) for m in ("reset", "estimate", "advance")):
            raise InputTypeError(f"expected an observer (reset, estimate, advance), got {type(observer).__name__}",
                                 key="observer")
        kf = getattr(observer, "kf", None)
        if kf is not None:
            sizes["observer.kf"] = np.size(kf)
    for key, size in sizes.items():
        if size != n:
            raise ScenarioError(f"has {size} joints, the robot {n}", key=key)
    duration = number(duration, "duration", positive=True)
    dt = number(dt, "dt", positive=True)
    if dt > duration:
        raise ScenarioError(f"must not exceed duration = {duration:g} s, got {dt:g}", key="dt")
    ratio = duration / dt
    if not ratio < _MAX_STEPS:
        raise ScenarioError(f"duration / dt = {ratio:.3g} steps is more than any run can log", key="duration")
    if abs(round(ratio) * dt - duration) > 1e-9 * duration:
        raise ScenarioError(f"duration = {duration:g} s is not a whole number of steps of {dt:g} s", key="dt")
    if isinstance(callbacks, (str, bytes)) or not all(callable(cb) for cb in callbacks):
        raise InputTypeError("expected a sequence of callables cb(step, t, q, x_d, e1, k_q)", key="callbacks")
