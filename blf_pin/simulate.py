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

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .controller import BLFController
from .exceptions import ConstraintBreach, SimulationError
from .observer import Observer
from .result import SimResult
from .signals import Bound, Disturbance, Sinusoid

if TYPE_CHECKING:
    from .scenario import Scenario

StepCallback = Callable[[int, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@dataclass
class Plant:
    """What simulate() integrates: the model and its initial state."""

    model: object  # RobotModel (duck-typed: forward/inverse dynamics, matrices)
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

    A breach or a non-finite value ends the run early: the result's `failure` says why.
    `stop_on_breach=False` records the first breach and carries on (for barriers that do not
    enforce the bound, such as the quadratic law); non-finite values always stop the run.
    """
    model = plant.model
    n = model.n
    steps = int(round(duration / dt))
    t_grid = np.arange(steps + 1) * dt
    t_half = np.arange(2 * steps + 1) * (0.5 * dt)  # RK4 stages at t_k, t_k + dt/2, t_k + dt

    ref = reference.sample(t_grid)
    kq, dkq, ddkq = bound.sample_kq(t_grid)
    dist = plant.disturbance
    a_half = dist.M0.sample(t_half).value if dist.M0 is not None else None
    b_half = dist.C0.sample(t_half).value if dist.C0 is not None else None
    d_half = dist.torque.sample(t_half).value if dist.torque is not None else None

    res = SimResult.allocate(name, model.joint_names, t_grid, dt)
    res.qd[:] = ref.value
    res.kq[:] = kq
    res.center = np.array(bound.center, dtype=float)
    res.X1 = np.array(bound.X1, dtype=float)
    res.effort = np.array([j.effort for j in model.joints], dtype=float) if hasattr(model, "joints") else None
    enforce = stop_on_breach and controller.barrier.constrains

    q = np.array(plant.q0, dtype=float)
    dq = np.array(plant.dq0, dtype=float)
    if observer is not None:
        observer.reset(model, q, dq)
    zeros = np.zeros(n)
    half = 0.5 * dt
    sixth = dt / 6.0
    forward = model.forward_dynamics
    coriolis = model.coriolis_matrix
    mass = model.mass_matrix

    def accel(j: int, qs: np.ndarray, vs: np.ndarray, tau: np.ndarray) -> np.ndarray:
        u = tau
        if b_half is not None:
            u = u + coriolis(qs, vs) @ b_half[j]
        if d_half is not None:
            u = u + d_half[j]
        acc = forward(qs, vs, u)
        if a_half is not None:
            acc += a_half[j]
        return acc

    wall0 = time.perf_counter()
    last = -1
    try:
        for k in range(steps + 1):
            v = controller.virtual(q, dq, ref.value[k], ref.d1[k], ref.d2[k], kq[k], dkq[k], ddkq[k])
            f_hat = observer.estimate(model, q, dq) if observer is not None else zeros
            tau = controller.torque(model, q, dq, v, f_hat if observer is not None else None)

            # the disturbance acting at t_k, for the log
            f = zeros
            if a_half is not None:
                f = f + mass(q) @ a_half[2 * k]
            if b_half is not None:
                f = f + coriolis(q, dq) @ b_half[2 * k]
            if d_half is not None:
                f = f + d_half[2 * k]

            res.q[k] = q
            res.dq[k] = dq
            res.e1[k] = v.e1
            res.e2[k] = v.e2
            res.tau[k] = tau
            res.f[k] = f
            res.fhat[k] = f_hat
            last = k
            for cb in callbacks:
                cb(k, k * dt, q, ref.value[k], v.e1, kq[k])

            if not (np.isfinite(tau).all() and np.isfinite(q).all() and np.isfinite(dq).all()):
                bad = res.joint_names[int(np.argmax(~(np.isfinite(tau) & np.isfinite(q) & np.isfinite(dq))))]
                raise SimulationError(
                    f"a value stopped being finite at t = {k * dt:.6g} s (step {k}), joint {bad}",
                    t=k * dt, step=k)
            ratio = np.abs(v.e1) / kq[k]
            if (ratio >= 1.0).any():
                j = int(np.argmax(ratio))
                breach = ConstraintBreach(t=k * dt, step=k, joint=res.joint_names[j], e1=float(v.e1[j]),
                                          k_q=float(kq[k][j]))
                if enforce:
                    raise breach
                if res.first_breach is None:
                    res.first_breach = breach
            if k == steps:
                break

            if observer is not None:
                observer.advance(tau, dt)
            # RK4 over [t_k, t_k + dt] with tau held
            j0 = 2 * k
            a1 = accel(j0, q, dq, tau)
            q2 = q + half * dq
            v2 = dq + half * a1
            a2 = accel(j0 + 1, q2, v2, tau)
            q3 = q + half * v2
            v3 = dq + half * a2
            a3 = accel(j0 + 1, q3, v3, tau)
            q4 = q + dt * v3
            v4 = dq + dt * a3
            a4 = accel(j0 + 2, q4, v4, tau)
            q = q + sixth * (dq + 2.0 * (v2 + v3) + v4)
            dq = dq + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    except SimulationError as failure:
        res.failure = failure
    finally:
        res.wall_time_s = time.perf_counter() - wall0
        res.truncate(last + 1)
        for cb in callbacks:
            close = getattr(cb, "close", None)
            if close is not None:
                close()
    return res


def run(
    scenario: Scenario,
    *,
    callbacks: Sequence[StepCallback] = (),
    barrier: str | None = None,
    stop_on_breach: bool = True,
) -> SimResult:
    """Simulate a loaded scenario (optionally under another barrier)."""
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
