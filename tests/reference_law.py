"""An independent reference of the closed loop, written from DESIGN.md section 1 (never the package's code).

It reads a scenario mapping (the YAML of scenarios/*.yaml, loaded with yaml.safe_load) for the
2-link arm of tests/reference.py and runs the same sampled-data loop the package documents:
at t_k = k dt the law is evaluated once at (q_k, q'_k), tau_k is held over [t_k, t_k + dt)
(zero-order hold), the plant

    M0(q) q'' + C0(q, q') q' + G0(q) = tau_k + f(t, q, q'),   f = M0 a(t) + C0 b(t) + d(t)

is integrated over the step at tight tolerance (DOP853, rtol = atol = 1e-12) with the closed
form of M0, C0, G0 (paper eq. 51, G11 corrected), and the observer state delta of eq. 30 is
advanced over the step with tau, q, q' held, by the exact exponential solution (as the
package's observer docstring documents):

    delta_{k+1} = e^{-kf dt} delta_k + (e^{-kf dt} - 1) w_k,   w_k = tau_k - C0 q'_k - G0 + kf M0 q'_k.

The law (per joint; u = e1 / k_q):

    h(u)   = (1 - u^2)(-log(1 - u^2)) / u - u = -sum_{n>=2} u^(2n-1) / (n (n-1))
    h'(u)  = ((1 + u^2) log(1 - u^2) + u^2) / u^2 = -sum_{n>=2} (2n-1) u^(2n-2) / (n (n-1))
    alpha  = x_d' - k1 e1 - k_q' h(u)
    alpha' = x_d'' - k1 e1' - k_q'' h(u) - k_q' h'(u) (e1' - u k_q') / k_q
    e2     = q' - alpha,   phi = e1 / (1 - u^2)
    tau    = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi                     (eq. 33)
    f_hat  = delta + kf M0 q',   delta(0) = -kf M0(q0) q'0                    (eq. 30)

Everything here is plain Python floats for speed (one DOP853 integration per 1 ms step).
The series and closed-form switch is at |u| = 0.5 (the package's is at 0.3: a shared
threshold bug would not hide here).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from reference import GRAV, I1, I2, L1, M1, M2, R1, R2
from scipy.integrate import DOP853

N_JOINTS = 2

# ---------------------------------------------------------------- the closed-form arm (eq. 51)
# M0 = [[P1 + 2 P2 c2, P3 + P2 c2], [P3 + P2 c2, P3]], C0 from hs = m2 l1 r2 sin q2, G0 with
# (m1 r1 + m2 l1) g cos q1 (the corrected G11); the same closed form as tests/reference.py,
# in floats (tests/test_reference_law.py checks that the two agree to rounding).
_P1 = M1 * R1**2 + M2 * (L1**2 + R2**2) + I1 + I2
_P2 = M2 * L1 * R2
_P3 = M2 * R2**2 + I2
_G1 = (M1 * R1 + M2 * L1) * GRAV
_G2 = M2 * R2 * GRAV


def arm_terms(q1: float, q2: float, v1: float, v2: float):
    """(m11, m12, m22), C0 (c11, c12, c21, c22) and G0 (g1, g2) of the 2-link arm at (q, q')."""
    c2, s2 = math.cos(q2), math.sin(q2)
    m12 = _P3 + _P2 * c2
    m11 = _P1 + 2.0 * _P2 * c2
    hs = _P2 * s2
    c12 = math.cos(q1 + q2)
    g2 = _G2 * c12
    return (m11, m12, _P3), (-hs * v2, -hs * (v1 + v2), hs * v1, 0.0), (_G1 * math.cos(q1) + g2, g2)


# ---------------------------------------------------------------- the improved barrier
_SWITCH = 0.5
_NS = range(2, 61)  # at u^2 < 0.25 the first omitted term is below 0.25^59 / 3600 ~ 1e-39 of h


def h(u: float) -> float:
    """h(u) = (1 - u^2)(-log(1 - u^2)) / u - u; series below |u| = 0.5, log1p above."""
    x = u * u
    if x < _SWITCH * _SWITCH:
        return -u * sum(x ** (n - 1) / (n * (n - 1)) for n in reversed(_NS))
    return -(1.0 - x) * math.log1p(-x) / u - u


def dh(u: float) -> float:
    """h'(u) = ((1 + u^2) log(1 - u^2) + u^2) / u^2; series below |u| = 0.5, log1p above."""
    x = u * u
    if x < _SWITCH * _SWITCH:
        return -sum((2 * n - 1) * x ** (n - 1) / (n * (n - 1)) for n in reversed(_NS))
    return ((1.0 + x) * math.log1p(-x) + x) / x


def h_array(u: np.ndarray) -> np.ndarray:
    """h(u) of an array (the same series and log1p forms as h, in numpy)."""
    u = np.asarray(u, dtype=float)
    x = u * u
    out = np.empty_like(u)
    small = x < _SWITCH * _SWITCH
    xs = x[small]
    series = np.zeros_like(xs)
    for n in reversed(_NS):  # -u sum_{n>=2} x^(n-1) / (n (n-1)), Horner in x from n = 60 down
        series = series * xs + 1.0 / (n * (n - 1))
    out[small] = -u[small] * xs * series
    xb, ub = x[~small], u[~small]
    out[~small] = -(1.0 - xb) * np.log1p(-xb) / ub - ub
    return out


def V1(e: np.ndarray, k: np.ndarray) -> np.ndarray:
    """V1 = k^2/2 (-log(1 - u^2)) per joint (eq. 1, 18); e^2/2 where k = inf.

    log1p(-u^2) is accurate to an ulp for every |u| < 1 (no cancellation: it is not the
    difference of two logs), so V1 is accurate to a few ulps even at k = 1e8 (u ~ 1e-9).
    """
    e, k = (np.array(a, dtype=float) for a in np.broadcast_arrays(np.atleast_1d(e), np.atleast_1d(k)))
    out = 0.5 * e * e
    fin = np.isfinite(k)
    u = e[fin] / k[fin]
    x = u * u
    big = x > 1e-8
    vals = out[fin]
    vals[big] = -0.5 * k[fin][big] ** 2 * np.log1p(-x[big])
    vals[~big] = 0.5 * e[fin][~big] ** 2 * (1.0 + x[~big] / 2.0 + x[~big] ** 2 / 3.0)  # -log(1-x)/x to x^2
    out[fin] = vals
    return out


def dV1_dk(e: np.ndarray, k: np.ndarray) -> np.ndarray:
    """dV1/dk = k (-log(1 - u^2) - u^2 / (1 - u^2)) = -k sum_{n>=2} (n - 1)/n u^(2n) per joint.

    The closed form (eq. 19) subtracts two numbers of size k u^2 to get one of size k u^4 / 2
    (a relative error of eps / u^2: the cause of the old flaky 1e-9 check); the series has
    terms of one sign (no cancellation). Closed form above u^2 = 0.25, where the loss is < 8 eps.
    """
    e, k = (np.array(a, dtype=float) for a in np.broadcast_arrays(np.atleast_1d(e), np.atleast_1d(k)))
    out = np.zeros_like(e)
    fin = np.isfinite(k)
    u = e[fin] / k[fin]
    x = u * u
    kf_ = k[fin]
    res = np.empty_like(x)
    small = x < 0.25
    xs = x[small]
    series = np.zeros_like(xs)
    for n in range(80, 1, -1):  # 0.25^79 ~ 1e-48: far below rounding
        series = series * xs + (n - 1) / n
    res[small] = -kf_[small] * xs * xs * series
    xb = x[~small]
    res[~small] = kf_[~small] * (-np.log1p(-xb) - xb / (1.0 - xb))
    out[fin] = res
    return out


# ---------------------------------------------------------------- scenario values
@dataclass(frozen=True)
class Sine:
    """offset + amplitude sin(frequency t + phase) per joint, with two analytic derivatives."""

    offset: tuple[float, ...]
    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]

    @classmethod
    def read(cls, value, n: int = N_JOINTS) -> Sine:
        def vec(v, default=0.0):
            v = default if v is None else v
            out = [float(x) for x in v] if isinstance(v, list | tuple) else [float(v)] * n
            assert len(out) == n, value
            return tuple(out)

        if isinstance(value, Mapping):
            assert set(value) <= {"offset", "amplitude", "frequency", "phase"}, value
            return cls(vec(value.get("offset")), vec(value.get("amplitude")), vec(value.get("frequency")),
                       vec(value.get("phase")))
        return cls(vec(value), vec(0.0), vec(0.0), vec(0.0))

    def at(self, t: float) -> tuple[list[float], list[float], list[float]]:
        v, d1, d2 = [], [], []
        for o, a, w, p in zip(self.offset, self.amplitude, self.frequency, self.phase):
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            v.append(o + a * s)
            d1.append(a * w * c)
            d2.append(-a * w * w * s)
        return v, d1, d2

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value and two derivatives on a grid t, each (len(t), n)."""
        o, a, w, p = (np.asarray(x)[None, :] for x in (self.offset, self.amplitude, self.frequency, self.phase))
        arg = w * np.asarray(t, dtype=float)[:, None] + p
        with np.errstate(invalid="ignore"):  # inf + 0 * sin
            value = o + a * np.sin(arg)
        return value, a * w * np.cos(arg), -a * w * w * np.sin(arg)

    def value(self, t: float) -> list[float]:
        return [o + a * math.sin(w * t + p) for o, a, w, p in zip(self.offset, self.amplitude, self.frequency,
                                                                    self.phase)]


@dataclass(frozen=True)
class Setup:
    """The parts of a scenario mapping this reference supports (the paper's arm, centre 0)."""

    duration: float
    dt: float
    q0: tuple[float, ...]
    dq0: tuple[float, ...]
    xd: Sine
    kc: Sine
    X1: tuple[float, ...]
    k1: tuple[float, ...]
    K2: tuple[float, ...]
    kf: tuple[float, ...] | None
    a: Sine | None  # f = M0 a(t) + C0 b(t) + d(t)
    b: Sine | None
    d: Sine | None

    @classmethod
    def read(cls, data: Mapping) -> Setup:
        assert data["robot"]["urdf"].endswith("two_link.urdf"), "the reference knows the paper's arm only"
        assert data["controller"].get("barrier", "improved_log") == "improved_log"
        assert "center" not in data["constraint"] and "from_urdf" not in data["constraint"]
        n = N_JOINTS

        def vec(v):
            return tuple(float(x) for x in v) if isinstance(v, list | tuple) else (float(v),) * n

        xd = Sine.read(data["reference"])
        X1 = vec(data["constraint"]["X1"]) if "X1" in data["constraint"] else tuple(
            abs(o) + abs(a) for o, a in zip(xd.offset, xd.amplitude))
        init = data.get("initial") or {}
        q0 = vec(init["q"]) if "q" in init else tuple(xd.value(0.0))
        obs = data.get("observer")
        dist = data.get("disturbance") or {}
        return cls(
            duration=float(data["duration"]), dt=float(data["dt"]), q0=q0, dq0=vec(init.get("dq", 0.0)),
            xd=xd, kc=Sine.read(data["constraint"].get("k_c", math.inf)), X1=X1,
            k1=vec(data["controller"]["k1"]), K2=vec(data["controller"]["K2"]),
            kf=None if obs is None else vec(obs["kf"]),
            a=Sine.read(dist["M0"]) if "M0" in dist else None,
            b=Sine.read(dist["C0"]) if "C0" in dist else None,
            d=Sine.read(dist["torque"]) if "torque" in dist else None,
        )

    def disturbance(self, t: float, m, c, v1: float, v2: float) -> tuple[float, float]:
        """f = M0 a(t) + C0 b(t) + d(t) at one instant (m, c the arm's terms)."""
        f1 = f2 = 0.0
        if self.a is not None:
            a1, a2 = self.a.value(t)
            f1 += m[0] * a1 + m[1] * a2
            f2 += m[1] * a1 + m[2] * a2
        if self.b is not None:
            b1, b2 = self.b.value(t)
            f1 += c[0] * b1 + c[1] * b2
            f2 += c[2] * b1 + c[3] * b2
        if self.d is not None:
            d1, d2 = self.d.value(t)
            f1 += d1
            f2 += d2
        return f1, f2


def plant_rhs(setup: Setup, t: float, y, tau1: float, tau2: float) -> np.ndarray:
    """d/dt (q, q') of M0 q'' + C0 q' + G0 = tau + f with tau held."""
    q1, q2, v1, v2 = y
    m, c, g = arm_terms(q1, q2, v1, v2)
    f1, f2 = setup.disturbance(t, m, c, v1, v2)
    r1 = tau1 + f1 - c[0] * v1 - c[1] * v2 - g[0]
    r2 = tau2 + f2 - c[2] * v1 - c[3] * v2 - g[1]
    det = m[0] * m[2] - m[1] * m[1]
    return np.array([v1, v2, (m[2] * r1 - m[1] * r2) / det, (m[0] * r2 - m[1] * r1) / det])


# ---------------------------------------------------------------- the law
def law(setup: Setup, t: float, q, dq, fhat) -> dict:
    """alpha, alpha', e2, phi, tau (eq. 21-25, 33) at one instant; plain floats per joint."""
    xd, dxd, ddxd = setup.xd.at(t)
    kc, dkc, ddkc = setup.kc.at(t)
    m, c, g = arm_terms(q[0], q[1], dq[0], dq[1])
    out = {k: [0.0, 0.0] for k in ("e1", "de1", "alpha", "dalpha", "e2", "phi", "kq", "u", "kq1_term", "kq2_term")}
    for j in range(N_JOINTS):
        kq, dkq, ddkq = kc[j] - setup.X1[j], dkc[j], ddkc[j]
        e1, de1 = q[j] - xd[j], dq[j] - dxd[j]
        u = e1 / kq if math.isfinite(kq) else 0.0
        hu = h(u)
        du = (de1 - u * dkq) / kq if math.isfinite(kq) else 0.0
        alpha = dxd[j] - setup.k1[j] * e1 - dkq * hu
        dalpha = ddxd[j] - setup.k1[j] * de1 - ddkq * hu - dkq * dh(u) * du
        for key, value in (("e1", e1), ("de1", de1), ("alpha", alpha), ("dalpha", dalpha), ("e2", dq[j] - alpha),
                           ("phi", e1 / (1.0 - u * u)), ("kq", kq), ("u", u),
                           ("kq1_term", dkq * dh(u) * du), ("kq2_term", ddkq * hu)):
            out[key][j] = value
    da = out["dalpha"]
    nle = (c[0] * dq[0] + c[1] * dq[1] + g[0], c[2] * dq[0] + c[3] * dq[1] + g[1])
    Mda = (m[0] * da[0] + m[1] * da[1], m[1] * da[0] + m[2] * da[1])
    out["tau"] = [nle[j] + Mda[j] - fhat[j] - setup.K2[j] * out["e2"][j] - out["phi"][j] for j in range(N_JOINTS)]
    out["terms"] = (m, c, g)
    return out


@dataclass
class Trajectory:
    """Logged samples of the reference loop, arrays of shape (steps, 2) (t: (steps,))."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    kq: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    fhat: np.ndarray
    kq1_term: np.ndarray  # k_q' h'(u) u' of alpha' [rad/s^2]
    kq2_term: np.ndarray  # k_q'' h(u) of alpha' [rad/s^2]


def sampled_data_loop(data: Mapping, duration: float | None = None, rtol: float = 1e-12,
                      atol: float = 1e-12) -> Trajectory:
    """The zero-order-hold loop of the module docstring for `duration` [s] (default the scenario's)."""
    s = Setup.read(data)
    dt = s.dt
    steps = int(round((s.duration if duration is None else duration) / dt))
    y = np.array(s.q0 + s.dq0, dtype=float)
    kf = s.kf
    if kf is not None:
        m0, _, _ = arm_terms(*y)
        Mdq0 = (m0[0] * y[2] + m0[1] * y[3], m0[1] * y[2] + m0[2] * y[3])
        delta = [-kf[j] * Mdq0[j] for j in range(N_JOINTS)]
        decay = [math.exp(-kf[j] * dt) for j in range(N_JOINTS)]
    log = {k: np.empty((steps + 1, N_JOINTS)) for k in ("q", "dq", "e1", "e2", "kq", "tau", "f", "fhat",
                                                          "kq1_term", "kq2_term")}
    for k in range(steps + 1):
        t = k * dt
        q, dq = y[:2].tolist(), y[2:].tolist()
        m, _, _ = arm_terms(q[0], q[1], dq[0], dq[1])
        Mdq = (m[0] * dq[0] + m[1] * dq[1], m[1] * dq[0] + m[2] * dq[1])
        fhat = [delta[j] + kf[j] * Mdq[j] for j in range(N_JOINTS)] if kf is not None else [0.0, 0.0]
        v = law(s, t, q, dq, fhat)
        m, c, g = v["terms"]
        tau = v["tau"]
        for key in ("e1", "e2", "kq", "kq1_term", "kq2_term"):
            log[key][k] = v[key]
        log["q"][k], log["dq"][k], log["tau"][k], log["fhat"][k] = q, dq, tau, fhat
        log["f"][k] = s.disturbance(t, m, c, dq[0], dq[1])
        if k == steps:
            break
        if kf is not None:  # eq. 30 over the step, tau, q, q' held: the exact exponential solution
            for j in range(N_JOINTS):
                w = tau[j] - (c[2 * j] * dq[0] + c[2 * j + 1] * dq[1] + g[j]) + kf[j] * Mdq[j]
                delta[j] = decay[j] * delta[j] + (decay[j] - 1.0) * w
        y = integrate_step(s, t, y, tau, dt, rtol, atol)
    return Trajectory(np.arange(steps + 1) * dt, **log)


def integrate_step(setup: Setup, t: float, y: np.ndarray, tau, dt: float, rtol: float = 1e-12,
                   atol: float = 1e-12) -> np.ndarray:
    """The plant from t to t + dt with tau held, by DOP853 at tight tolerance."""
    tau1, tau2 = tau

    def rhs(tt, yy):
        return plant_rhs(setup, tt, yy, tau1, tau2)

    t_end = t + dt
    solver = DOP853(rhs, t, y, t_end, rtol=rtol, atol=atol, first_step=t_end - t)
    while solver.status == "running":
        solver.step()
    assert solver.status == "finished", solver.status
    return solver.y


def continuous_loop(data: Mapping, t_eval: np.ndarray, rtol: float = 1e-10, atol: float = 1e-12) -> np.ndarray:
    """The same law in continuous time (no hold; delta a state of the ODE); q at t_eval, (len, 2)."""
    from scipy.integrate import solve_ivp

    s = Setup.read(data)
    kf = s.kf or (0.0, 0.0)
    on = s.kf is not None

    def rhs(t, y):
        q, dq, delta = y[:2].tolist(), y[2:4].tolist(), y[4:].tolist()
        m, _, _ = arm_terms(q[0], q[1], dq[0], dq[1])
        Mdq = (m[0] * dq[0] + m[1] * dq[1], m[1] * dq[0] + m[2] * dq[1])
        fhat = [delta[j] + kf[j] * Mdq[j] for j in range(N_JOINTS)] if on else [0.0, 0.0]
        v = law(s, t, q, dq, fhat)
        m, c, g = v["terms"]
        ddelta = [(-kf[j] * delta[j] - kf[j] * (v["tau"][j] - (c[2 * j] * dq[0] + c[2 * j + 1] * dq[1] + g[j])
                                                  + kf[j] * Mdq[j])) if on else 0.0 for j in range(N_JOINTS)]
        return np.concatenate([plant_rhs(s, t, y[:4], *v["tau"]), ddelta])

    m0, _, _ = arm_terms(*s.q0, *s.dq0)
    Mdq0 = (m0[0] * s.dq0[0] + m0[1] * s.dq0[1], m0[1] * s.dq0[0] + m0[2] * s.dq0[1])
    y0 = np.array([*s.q0, *s.dq0, *(-kf[j] * Mdq0[j] for j in range(N_JOINTS))])
    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
    assert sol.success, sol.message
    return sol.y[:2].T


# ---------------------------------------------------------------- many independent steps at once
def arm_rhs_batch(setup: Setup, t: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """q'' of M0 q'' + C0 q' + G0 = tau + f(t, q, q') for a batch: t (B,), q, dq, tau (B, 2)."""
    q1, q2, v1, v2 = q[:, 0], q[:, 1], dq[:, 0], dq[:, 1]
    c2, s2 = np.cos(q2), np.sin(q2)
    m11, m12, m22 = _P1 + 2.0 * _P2 * c2, _P3 + _P2 * c2, _P3
    hs = _P2 * s2
    c11, c12, c21 = -hs * v2, -hs * (v1 + v2), hs * v1
    g2 = _G2 * np.cos(q1 + q2)
    g1 = _G1 * np.cos(q1) + g2
    r1 = tau[:, 0] - c11 * v1 - c12 * v2 - g1
    r2 = tau[:, 1] - c21 * v1 - g2
    for sig, kind in ((setup.a, "M"), (setup.b, "C"), (setup.d, "d")):
        if sig is None:
            continue
        arg = np.asarray(sig.frequency)[None, :] * t[:, None] + np.asarray(sig.phase)[None, :]
        x = np.asarray(sig.offset)[None, :] + np.asarray(sig.amplitude)[None, :] * np.sin(arg)
        if kind == "M":
            r1 = r1 + m11 * x[:, 0] + m12 * x[:, 1]
            r2 = r2 + m12 * x[:, 0] + m22 * x[:, 1]
        elif kind == "C":
            r1 = r1 + c11 * x[:, 0] + c12 * x[:, 1]
            r2 = r2 + c21 * x[:, 0]
        else:
            r1, r2 = r1 + x[:, 0], r2 + x[:, 1]
    det = m11 * m22 - m12 * m12
    return np.stack([(m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det], axis=1)


def exact_steps(data: Mapping, t0: np.ndarray, q0: np.ndarray, dq0: np.ndarray, tau: np.ndarray, dt: float,
                max_step: float = np.inf, rtol: float = 1e-12, atol: float = 1e-12, chunk: int = 250):
    """The plant's exact flow over [t0_i, t0_i + dt] from (q0_i, dq0_i) with tau_i held, for every i.

    All the steps are independent initial-value problems over the same length dt, so they are
    integrated as one ODE (in chunks: DOP853's error norm is an RMS over the components, so a
    component's error can reach sqrt(4 chunk) times the tolerance; 250 steps: 32x). Returns q, dq
    at the ends, each (B, 2).
    """
    from scipy.integrate import solve_ivp

    setup = Setup.read(data)
    for name, a in (("t0", t0), ("q0", q0), ("dq0", dq0), ("tau", tau)):  # DOP853 never ends on NaN
        assert np.all(np.isfinite(a)), f"exact_steps: {name} is not finite"
    qs, dqs = [], []
    for lo in range(0, len(t0), chunk):
        sl = slice(lo, lo + chunk)
        tt, T = t0[sl], tau[sl]
        B = len(tt)

        def rhs(s, y, tt=tt, T=T, B=B):
            y = y.reshape(4, B)
            q, dq = y[:2].T, y[2:].T
            return np.concatenate([dq.T, arm_rhs_batch(setup, tt + s, q, dq, T).T]).ravel()

        y0 = np.concatenate([q0[sl].T, dq0[sl].T]).ravel()
        sol = solve_ivp(rhs, (0.0, dt), y0, method="DOP853", rtol=rtol, atol=atol, max_step=max_step)
        assert sol.success, sol.message
        y = sol.y[:, -1].reshape(4, B)
        qs.append(y[:2].T)
        dqs.append(y[2:].T)
    return np.concatenate(qs), np.concatenate(dqs)


def read_scenario(path) -> dict:
    """A scenario file as a mapping (safe loader), with YAML 1.1's unquoted '1.0e8'-style strings as numbers."""
    import yaml

    def fix(v):
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list):
            return [fix(x) for x in v]
        if isinstance(v, str):
            try:
                return float(v)
            except ValueError:
                return v
        return v

    with open(path, encoding="utf-8") as fh:
        return fix(yaml.safe_load(fh))
