"""Independent continuous-time oracle of the asymmetric law (DESIGN.md section 6).

Written from the design notes only, never calling blf_pin: the 2-link closed form of
tests/reference.py, its own h(u), h'(u), its own side selection, the eq. 33 law evaluated
continuously (no hold), the eq. 30 observer as an ODE, optionally the clip and the
auxiliary anti-windup system of docs/saturation.md, integrated by scipy's DOP853.
"""

from __future__ import annotations

import math

import numpy as np
from reference import closed_form_C, closed_form_G, closed_form_M
from scipy.integrate import solve_ivp


def h(u: float) -> float:
    """h(u) = (1 - u^2)(-log(1 - u^2)) / u - u; series below |u| = 0.01 (next term u^11/30)."""
    if abs(u) < 1e-2:
        x = u * u
        return -u * x * (0.5 + x * (1 / 6 + x * (1 / 12 + x / 20)))
    x = u * u
    return (1 - x) * (-math.log1p(-x)) / u - u


def dh(u: float) -> float:
    """h'(u) = ((1 + u^2) log(1 - u^2) + u^2) / u^2; series below |u| = 0.01."""
    x = u * u
    if abs(u) < 1e-2:
        return -x * (1.5 + x * (5 / 6 + x * (7 / 12 + x * 9 / 20)))
    return ((1 + x) * math.log1p(-x) + x) / x


def solve2(M, b):
    """M^-1 b for a 2 x 2 M by Cramer's rule (np.linalg.solve costs 10 us a call here)."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return np.array([M[1, 1] * b[0] - M[0, 1] * b[1], M[0, 0] * b[1] - M[1, 0] * b[0]]) / det


class Sine:
    """offset + amplitude sin(w t + p) per joint, with two derivatives (plain Python)."""

    def __init__(self, offset, amplitude, w, p):
        self.o, self.a, self.w, self.p = (tuple(float(x) for x in np.broadcast_to(np.asarray(v, float), (2,)))
                                          for v in (offset, amplitude, w, p))
        self.constant = (list(self.o), [0.0, 0.0], [0.0, 0.0]) if not any(self.a) else None

    def __call__(self, t):
        if self.constant is not None:
            return self.constant
        v, d1, d2 = [], [], []
        for o, a, w, p in zip(self.o, self.a, self.w, self.p):
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            v.append(o + a * s)
            d1.append(a * w * c)
            d2.append(-a * w * w * s)
        return v, d1, d2


class AsymmetricLaw:
    """The closed loop of the paper's arm under the asymmetric improved-BLF law."""

    def __init__(self, *, ref: Sine, lower: Sine, upper: Sine, k1, K2, kf, a: Sine, b: Sine, d,
                 effort=None, K_xi=None):
        self.ref, self.lower, self.upper = ref, lower, upper
        self.k1, self.K2, self.kf = (np.broadcast_to(np.asarray(v, float), (2,)) for v in (k1, K2, kf))
        self.a, self.b, self.d = a, b, np.asarray(d, float)
        self.effort = None if effort is None else np.broadcast_to(np.asarray(effort, float), (2,))
        self.K_xi = None if K_xi is None else np.broadcast_to(np.asarray(K_xi, float), (2,))

    def control(self, t, q, dq, delta, xi):
        """alpha, alpha', e2, phi, f_hat, tau_cmd, tau at (t, q, q', observer state, xi)."""
        xd, dxd, ddxd = self.ref(t)
        lo, dlo, ddlo = self.lower(t)
        up, dup, ddup = self.upper(t)
        alpha, dalpha, phi = np.empty(2), np.empty(2), np.empty(2)
        for i in range(2):
            e, de = q[i] - xd[i], dq[i] - dxd[i]
            if e > 0:
                k, dk, ddk = up[i] - xd[i], dup[i] - dxd[i], ddup[i] - ddxd[i]
            else:
                k, dk, ddk = xd[i] - lo[i], dxd[i] - dlo[i], ddxd[i] - ddlo[i]
            u = e / k
            phi[i] = e / (1 - u * u)
            alpha[i] = dxd[i] - self.k1[i] * e - dk * h(u)
            dalpha[i] = ddxd[i] - self.k1[i] * de - ddk * h(u) - dk * dh(u) * (de - u * dk) / k
        M, C, G = closed_form_M(q), closed_form_C(q, dq), closed_form_G(q)
        fhat = delta + self.kf * (M @ dq)
        e2 = dq - alpha
        if self.K_xi is None:
            tau_cmd = C @ dq + G + M @ dalpha - fhat - self.K2 * e2 - phi
        else:  # docs/saturation.md: z = e2 - xi, tau_cmd = C q' + G + M (alpha' - K_xi xi) - f_hat - K2 z - phi
            tau_cmd = C @ dq + G + M @ (dalpha - self.K_xi * xi) - fhat - self.K2 * (e2 - xi) - phi
        tau = tau_cmd if self.effort is None else np.minimum(np.maximum(tau_cmd, -self.effort), self.effort)
        return alpha, dalpha, e2, phi, fhat, tau_cmd, tau, M, C, G

    def disturbance(self, t, q, dq, M=None, C=None):
        M = closed_form_M(q) if M is None else M
        C = closed_form_C(q, dq) if C is None else C
        return M @ np.array(self.a(t)[0]) + C @ np.array(self.b(t)[0]) + self.d

    def rhs(self, t, y):
        q, dq, delta = y[0:2], y[2:4], y[4:6]
        xi = y[6:8] if self.K_xi is not None else None
        *_, tau_cmd, tau, M, C, G = self.control(t, q, dq, delta, xi)
        f = self.disturbance(t, q, dq, M, C)
        ddq = solve2(M, tau + f - C @ dq - G)
        ddelta = -self.kf * delta - self.kf * (tau - C @ dq - G + self.kf * (M @ dq))
        parts = [dq, ddq, ddelta]
        if self.K_xi is not None:
            parts.append(-self.K_xi * xi + solve2(M, tau - tau_cmd))
        return np.concatenate(parts)

    def integrate(self, q0, dq0, t_eval, rtol=1e-10, atol=1e-12):
        q0, dq0 = np.asarray(q0, float), np.asarray(dq0, float)
        delta0 = -self.kf * (closed_form_M(q0) @ dq0)  # f_hat(0) = 0
        y0 = np.concatenate([q0, dq0, delta0] + ([np.zeros(2)] if self.K_xi is not None else []))
        sol = solve_ivp(self.rhs, (t_eval[0], t_eval[-1]), y0, method="DOP853", t_eval=t_eval,
                        rtol=rtol, atol=atol)
        assert sol.success, sol.message
        return sol


def section6_law(**extra) -> AsymmetricLaw:
    """DESIGN.md section 6's check: limits [-0.2, 1.0] and [-0.6, 0.3] rad, x_d = (0.5 + 0.4 sin t,
    -0.1 + 0.3 sin 2t), paper gains, observer and disturbance plus a (1.5, -0.8) N m load."""
    return AsymmetricLaw(
        ref=Sine([0.5, -0.1], [0.4, 0.3], [1.0, 2.0], 0.0),
        lower=Sine([-0.2, -0.6], 0.0, 0.0, 0.0), upper=Sine([1.0, 0.3], 0.0, 0.0, 0.0),
        k1=1.8, K2=20.0, kf=20.0,
        a=Sine(0.0, 0.3, 1.0, [0.0, math.pi / 2]), b=Sine(0.0, 0.3, 0.5, [math.pi / 2, 0.0]),
        d=[1.5, -0.8], **extra)


SECTION6_Q0 = (0.9, 0.25)
