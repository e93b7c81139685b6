"""A zero-order-hold loop made of the package's pieces, for the issue-9 tests.

RobotModel (Pinocchio) + BLFController + blf_pin.limits.select_side + the eq. 30 observer +
blf_pin.saturation, RK4 plant with the disturbance f = M0 a + C0 b + d at every stage (as
blf_pin.simulate does). It stands in for `blf_pin.run` until the Controller component
gains the asymmetric bound and the actuator stage; it is not the thing under test's oracle
(tests/asym_oracle.py is).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from blf_pin.limits import JointLimits, select_side
from blf_pin.saturation import AuxiliaryAntiWindup, clip_torque
from blf_pin.signals import Bound, Disturbance, Sinusoid


def zoh_run(model, ctrl, reference: Sinusoid, q0, dq0, *, duration: float, dt: float,
            limits: JointLimits | None = None, bound: Bound | None = None, observer=None,
            disturbance: Disturbance | None = None, effort=None,
            antiwindup: AuxiliaryAntiWindup | None = None, observer_gets_command: bool = False,
            stop_outside: bool = True):
    """Closed loop for `duration` [s] at step `dt` [s]; returns the logged arrays by name.

    `limits` (asymmetric, k from the side of e1) or `bound` (the paper's symmetric k_q).
    `effort` clips the torque; `antiwindup` adds the auxiliary system; the observer gets the
    applied torque unless `observer_gets_command`.
    """
    n = model.n
    steps = int(round(duration / dt))
    t = np.arange(steps + 1) * dt
    th = np.arange(2 * steps + 1) * (0.5 * dt)
    R = reference.sample(t)
    if limits is not None:
        sides = limits.sample_k(t, R)
        lo, up = (s.value for s in limits.sample_limits(t))
    else:
        kq_all, dkq_all, ddkq_all = bound.sample_kq(t)
    dist = disturbance or Disturbance()
    a_h, b_h, d_h = (None if s is None else s.sample(th).value for s in (dist.M0, dist.C0, dist.torque))
    log = {name: np.full((steps + 1, n), np.nan) for name in
           ("q", "dq", "e1", "de1", "e2", "kq", "tau", "tau_cmd", "fhat", "f", "xi", "phi", "alpha", "dalpha")}
    y = np.concatenate([np.asarray(q0, float), np.asarray(dq0, float)])
    if observer is not None:
        observer.reset(model.dynamics_terms(y[:n], y[n:], False), y[n:])
    if antiwindup is not None:
        antiwindup.reset()
    zeros = np.zeros(n)

    def deriv(j, ys, tau):
        qs, vs = ys[:n], ys[n:]
        u = tau.copy()
        if b_h is not None:
            u += model.coriolis_matrix(qs, vs) @ b_h[j]
        if d_h is not None:
            u += d_h[j]
        acc = np.array(model.forward_dynamics(qs, vs, u))
        if a_h is not None:
            acc += a_h[j]
        return np.concatenate([vs, acc])

    last = steps
    errstate = np.errstate(all="ignore")  # a breach makes log(1 - u^2) NaN: detected below
    errstate.__enter__()
    for k in range(steps + 1):
        q, dq = y[:n].copy(), y[n:].copy()
        terms = model.dynamics_terms(q, dq, False)
        M, nle = np.array(terms.M), np.array(terms.nle)
        xd, dxd, ddxd = R.value[k], R.d1[k], R.d2[k]
        if limits is not None:
            kq, dkq, ddkq = select_side(q - xd, sides.a[k], sides.b[k])
        else:
            kq, dkq, ddkq = kq_all[k], dkq_all[k], ddkq_all[k]
        v = ctrl.virtual(q, dq, xd, dxd, ddxd, kq, dkq, ddkq)
        fhat = observer.estimate(terms, dq) if observer is not None else zeros
        tau_cmd = ctrl.torque_from_terms(M, nle, v, fhat)
        if antiwindup is not None:
            tau_cmd = tau_cmd + antiwindup.correction(M, ctrl.K2)
        tau = clip_torque(tau_cmd, effort) if effort is not None else tau_cmd
        f = zeros.copy()
        if a_h is not None:
            f += M @ a_h[2 * k]
        if b_h is not None:
            f += model.coriolis_matrix(q, dq) @ b_h[2 * k]
        if d_h is not None:
            f += d_h[2 * k]
        for name, value in (("q", q), ("dq", dq), ("e1", v.e1), ("de1", v.de1), ("e2", v.e2), ("kq", kq),
                            ("tau", tau), ("tau_cmd", tau_cmd), ("fhat", fhat), ("f", f), ("phi", v.phi),
                            ("alpha", v.alpha), ("dalpha", v.dalpha),
                            ("xi", antiwindup.xi if antiwindup is not None else zeros)):
            log[name][k] = value
        outside = (not v.u2max < 1.0) if limits is None else bool(np.any((q <= lo[k]) | (q >= up[k])))
        if (stop_outside and outside and ctrl.barrier.constrains) or not np.isfinite(tau).all():
            last = k
            break
        if k == steps:
            break
        if observer is not None:
            observer.advance(tau_cmd if observer_gets_command else tau, dt)
        if antiwindup is not None:
            antiwindup.advance(M, tau - tau_cmd, dt)
        j = 2 * k
        k1 = deriv(j, y, tau)
        k2 = deriv(j + 1, y + 0.5 * dt * k1, tau)
        k3 = deriv(j + 1, y + 0.5 * dt * k2, tau)
        k4 = deriv(j + 2, y + dt * k3, tau)
        y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    errstate.__exit__(None, None, None)
    out = SimpleNamespace(t=t[:last + 1], steps=last, completed=last == steps, dt=dt,
                          **{name: a[:last + 1] for name, a in log.items()})
    if limits is not None:
        out.lower, out.upper = lo[:last + 1], up[:last + 1]
        out.ka, out.kb = sides.ka[:last + 1], sides.kb[:last + 1]
    return out
