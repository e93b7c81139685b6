"""The backstepping BLF tracking law for n joints (paper eqs. 21-25 and 33), pure numpy.

With e1 = q - x_d, e1' = q' - x_d', a barrier giving phi = dV/de and B = g(e1 / k_q):

    alpha  = x_d' - k1 e1 - k_q' B(u),   u = e1 / k_q                       (eq. 21-25)
    alpha' = x_d'' - k1 e1' - k_q'' B - k_q' B'(u) u',  u' = (e1' - u k_q') / k_q   (analytic)
    e2     = q' - alpha
    tau    = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi                  (eq. 33)

and C0 q' + G0 + M0 alpha' is one RNEA call. The paper's case 1 (eqs. 55-57) is this law
with k_q constant and f_hat = 0; case 3 is k_q = 1e8. k1, K2 are diagonal gains [1/s].
Stability (eq. 37) needs k1 > 0 and K2 > 1/2 per joint.

`virtual_into` and `torque_into` are the law's one implementation: they write into
preallocated `LawBuffers` (the hot loop of blf_pin.component.Controller); `virtual` and
`torque_from_terms` call them with new arrays.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from .barrier import Barrier, ImprovedLog
from .checks import per_joint
from .exceptions import InputTypeError

_sub, _mul = np.subtract, np.multiply


class InverseDynamics(Protocol):
    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray: ...


class VirtualControl(NamedTuple):
    """The first backstepping step at one instant, per joint."""

    e1: np.ndarray  # q - x_d [rad]
    de1: np.ndarray  # q' - x_d' [rad/s]
    alpha: np.ndarray  # desired velocity [rad/s]
    dalpha: np.ndarray  # its time derivative [rad/s^2]
    e2: np.ndarray  # q' - alpha [rad/s]
    phi: np.ndarray  # dV/de1
    u2max: float  # max_j (e1_j / k_q,j)^2: the bound is breached when it reaches 1


class LawBuffers(NamedTuple):
    """Arrays the law writes into, all of one shape ((n,), or (B, n) for B runs at once)."""

    e1: np.ndarray  # q - x_d [rad] (set by the caller)
    de1: np.ndarray  # q' - x_d' [rad/s] (set by the caller)
    alpha: np.ndarray  # [rad/s]
    dalpha: np.ndarray  # [rad/s^2]
    e2: np.ndarray  # [rad/s]
    phi: np.ndarray  # dV/de1
    tau: np.ndarray  # eq. 33 [N m]
    work1: np.ndarray  # scratch
    work2: np.ndarray  # scratch

    @classmethod
    def full(cls, shape: tuple[int, ...], value: float = np.nan) -> LawBuffers:
        return cls(*(np.full(shape, value) for _ in cls._fields))


class BLFController:
    """One controller for every case: a barrier object and two diagonal gains."""

    def __init__(self, k1: np.ndarray, K2: np.ndarray, barrier: Barrier | None = None) -> None:
        self.k1, self.K2 = _check_gains(k1, K2, barrier)
        self.barrier = barrier if barrier is not None else ImprovedLog()

    @classmethod
    def for_batch(cls, k1: np.ndarray, K2: np.ndarray, barrier: Barrier | None = None) -> BLFController:
        """B laws at once (blf_pin.batch): k1, K2 of shape (B, n), one row per run, each row
        checked as one law's gains; the methods then take (B, n) buffers."""
        k1, K2 = np.array(k1, dtype=float, ndmin=2), np.array(K2, dtype=float, ndmin=2)
        law = cls(k1[0], K2[0], barrier)
        for a, b in zip(k1[1:], K2[1:]):
            _check_gains(a, b, barrier)
        law.k1, law.K2 = k1, K2
        return law

    def virtual(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        xd: np.ndarray,
        dxd: np.ndarray,
        ddxd: np.ndarray,
        kq: np.ndarray,
        dkq: np.ndarray,
        ddkq: np.ndarray,
    ) -> VirtualControl:
        """alpha, alpha', e2 and phi at one instant (eqs. 21-25), in new arrays."""
        e1 = np.subtract(q, xd, dtype=float)
        out = LawBuffers(e1, np.subtract(dq, dxd, dtype=float), *(np.empty_like(e1) for _ in range(7)))
        u2max = self.virtual_into(out, dq, dxd, ddxd, kq, dkq, ddkq)
        return VirtualControl(out.e1, out.de1, out.alpha, out.dalpha, out.e2, out.phi, u2max)

    def virtual_into(
        self,
        out: LawBuffers,
        dq: np.ndarray,
        dxd: np.ndarray,
        ddxd: np.ndarray,
        kq: np.ndarray,
        dkq: np.ndarray,
        ddkq: np.ndarray,
    ) -> float:
        """alpha, alpha', e2, phi (eqs. 21-25) into `out` from out.e1, out.de1; returns max u^2.

        Elementwise (over joints and any leading axis) except the barrier's max u^2; no array
        is allocated here beyond what the barrier returns.
        """
        e1, de1, alpha, dalpha, e2, phi, _, w1, w2 = out
        u, ph, B, dB, u2max = self.barrier.terms(e1, kq)
        k1, sub, mul = self.k1, _sub, _mul
        mul(k1, e1, alpha)  # alpha = x_d' - k1 e1 - k_q' B
        sub(dxd, alpha, alpha)
        mul(dkq, B, w1)
        sub(alpha, w1, alpha)
        mul(u, dkq, w1)  # u' = (e1' - u k_q') / k_q
        sub(de1, w1, w1)
        np.divide(w1, kq, w1)
        mul(k1, de1, dalpha)  # alpha' = x_d'' - k1 e1' - k_q'' B - k_q' B'(u) u'
        sub(ddxd, dalpha, dalpha)
        mul(ddkq, B, w2)
        sub(dalpha, w2, dalpha)
        mul(dkq, dB, w2)
        mul(w2, w1, w2)
        sub(dalpha, w2, dalpha)
        sub(dq, alpha, e2)
        phi[...] = ph
        return u2max

    def torque(
        self,
        model: InverseDynamics,
        q: np.ndarray,
        dq: np.ndarray,
        v: VirtualControl,
        f_hat: np.ndarray | None = None,
    ) -> np.ndarray:
        """tau = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi  (eq. 33) [N m]."""
        tau = model.inverse_dynamics(q, dq, v.dalpha) - self.K2 * v.e2 - v.phi
        if f_hat is not None:
            tau -= f_hat
        return tau

    def torque_from_terms(self, M: np.ndarray, nle: np.ndarray, v: VirtualControl, f_hat: np.ndarray) -> np.ndarray:
        """Eq. 33 from M0 and C0 q' + G0 already computed at this state [N m], in a new array."""
        tau, work = np.empty_like(v.e2), np.empty_like(v.e2)
        out = LawBuffers(v.e1, v.de1, v.alpha, v.dalpha, v.e2, v.phi, tau, work, work)
        return self.torque_into(out, M, nle, f_hat)

    def torque_into(self, out: LawBuffers, M: np.ndarray, nle: np.ndarray, f_hat: np.ndarray | None) -> np.ndarray:
        """out.tau = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi (eq. 33) [N m]; returns out.tau.

        M0 alpha' is the one product that is not elementwise: for B runs (buffers (B, n), M
        (B, n, n)) it is a batched matmul.
        """
        tau = out.tau
        if tau.ndim == 1:
            np.dot(M, out.dalpha, tau)
        else:
            np.matmul(M, out.dalpha[..., None], tau[..., None])
        np.add(nle, tau, tau)
        return self.torque_from_id_into(out, tau, f_hat)

    def torque_from_id_into(self, out: LawBuffers, id_tau: np.ndarray, f_hat: np.ndarray | None) -> np.ndarray:
        """out.tau = id_tau - K2 e2 - phi - f_hat (eq. 33) given id_tau = C0 q' + G0 + M0 alpha'
        (one RNEA(q, q', alpha') per run: the batched path) [N m]; returns out.tau. Elementwise."""
        tau, w1 = out.tau, out.work1
        if id_tau is not tau:
            tau[...] = id_tau
        np.multiply(self.K2, out.e2, w1)
        np.subtract(tau, w1, tau)
        np.subtract(tau, out.phi, tau)
        if f_hat is not None:
            np.subtract(tau, f_hat, tau)
        return tau

    def lyapunov_rate(self, v: VirtualControl) -> np.ndarray:
        """dV1/dt per joint as eq. 28 states it: -k1 phi e1 + phi e2."""
        return -self.k1 * v.phi * v.e1 + v.phi * v.e2


def _check_gains(k1, K2, barrier) -> tuple[np.ndarray, np.ndarray]:
    """BLFController's arguments: k1 and K2 finite, > 0, one per joint; barrier a Barrier."""
    k1 = per_joint(k1, "BLFController.k1")
    K2 = per_joint(K2, "BLFController.K2", n=k1.size)
    if barrier is not None and not isinstance(barrier, Barrier):
        raise InputTypeError(f"expected a Barrier (e.g. blf_pin.make_barrier('improved_log')), got "
                             f"{type(barrier).__name__}", key="BLFController.barrier")
    return k1, K2
