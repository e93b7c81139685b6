"""The backstepping BLF tracking law for n joints (paper eqs. 21-25 and 33), pure numpy.

With e1 = q - x_d, e1' = q' - x_d', a barrier giving phi = dV/de and B = g(e1 / k_q):

    alpha  = x_d' - k1 e1 - k_q' B(u),   u = e1 / k_q                       (eq. 21-25)
    alpha' = x_d'' - k1 e1' - k_q'' B - k_q' B'(u) u',  u' = (e1' - u k_q') / k_q   (analytic)
    e2     = q' - alpha
    tau    = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi                  (eq. 33)

and C0 q' + G0 + M0 alpha' is one RNEA call. The paper's case 1 (eqs. 55-57) is this law
with k_q constant and f_hat = 0; case 3 is k_q = 1e8. k1, K2 are diagonal gains [1/s].
Stability (eq. 37) needs k1 > 0 and K2 > 1/2 per joint.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from .barrier import Barrier, ImprovedLog
from .checks import per_joint
from .exceptions import InputTypeError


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


class BLFController:
    """One controller for every case: a barrier object and two diagonal gains."""

    def __init__(self, k1: np.ndarray, K2: np.ndarray, barrier: Barrier | None = None) -> None:
        self.k1, self.K2 = _check_gains(k1, K2, barrier)
        self.barrier = barrier if barrier is not None else ImprovedLog()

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
        """alpha, alpha', e2 and phi at one instant (eqs. 21-25)."""
        e1 = q - xd
        de1 = dq - dxd
        u, phi, B, dB, u2max = self.barrier.terms(e1, kq)
        k1 = self.k1
        alpha = dxd - k1 * e1 - dkq * B
        du = (de1 - u * dkq) / kq
        dalpha = ddxd - k1 * de1 - ddkq * B - dkq * dB * du
        return VirtualControl(e1, de1, alpha, dalpha, dq - alpha, phi, u2max)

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
        """Eq. 33 from M0 and C0 q' + G0 already computed at this state [N m]."""
        return nle + M @ v.dalpha - self.K2 * v.e2 - v.phi - f_hat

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
