"""Disturbance observers: estimate the unknown torque f of M0 q'' + C0 q' + G0 = tau + f.

Pure numpy. An observer is reset at the initial state, gives its estimate f_hat at the state
of each control step from the dynamics terms there (M0, C0 q' + G0, C0), and then advances its
own state over the step with the torque held.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .checks import per_joint


class Terms(Protocol):
    """M0, C0 q' + G0 and C0 at one state (blf_pin.model.DynamicsTerms)."""

    @property
    def M(self) -> np.ndarray: ...
    @property
    def nle(self) -> np.ndarray: ...
    @property
    def C(self) -> np.ndarray | None: ...


class Observer(Protocol):
    """What the simulator needs of an observer."""

    def reset(self, terms: Terms, dq0: np.ndarray) -> None: ...
    def estimate(self, terms: Terms, dq: np.ndarray) -> np.ndarray: ...
    def advance(self, tau: np.ndarray, dt: float) -> None: ...


class NonlinearObserver:
    """The paper's observer (eq. 30), kf diagonal [1/s]:

        f_hat  = delta + kf M0(q) q'
        delta' = -kf delta - kf (tau - C0 q' - G0 + kf M0(q) q'),   delta(0) = -kf M0(q0) q'0

    Its proof (eq. 35) treats M0 as constant; with configuration-dependent M0 the estimate
    carries a bias driven by M0' q'. Over one step of length dt, with tau, q and q' held,
    delta is advanced exactly (exponential integrator), which is stable for any kf dt.
    """

    def __init__(self, kf: np.ndarray) -> None:
        self.kf = _check_kf(kf, "NonlinearObserver.kf")
        self.delta = np.zeros_like(self.kf)
        self._w_base = np.zeros_like(self.kf)  # kf M0 q' - C0 q' - G0 at the last estimate
        self._dt = -1.0

    @classmethod
    def for_batch(cls, kf: np.ndarray) -> NonlinearObserver:
        """B observers at once (blf_pin.batch): kf of shape (B, n), each row checked as one's."""
        kf = np.array(kf, dtype=float, ndmin=2)
        obs = cls(kf[0])
        for row in kf[1:]:
            _check_kf(row, "NonlinearObserver.kf")
        obs.kf, obs.delta, obs._w_base = kf, np.zeros_like(kf), np.zeros_like(kf)
        return obs

    def reset(self, terms: Terms, dq0: np.ndarray) -> None:
        self.reset_from(terms.M @ dq0)

    def estimate(self, terms: Terms, dq: np.ndarray) -> np.ndarray:
        return self.estimate_from(terms.M @ dq, terms.nle)

    # The observer itself, elementwise given M0 q' [N m s]: shape (n,), or (B, n) for B runs at
    # once (kf then (n,) or (B, n)); the batched simulator (blf_pin.batch) calls these directly.
    def reset_from(self, p0: np.ndarray) -> None:
        """delta(0) = -kf M0(q0) q'0 from p0 = M0(q0) q'0."""
        self.delta = -self.kf * p0
        self._dt = -1.0

    def estimate_from(self, p: np.ndarray, nle: np.ndarray) -> np.ndarray:
        """f_hat = delta + kf M0 q' from p = M0 q' and nle = C0 q' + G0."""
        kf_p = self.kf * p
        self._w_base = kf_p - nle
        return self.delta + kf_p

    def advance(self, tau: np.ndarray, dt: float) -> None:
        # delta' = -kf delta - kf w,  w = tau - C0 q' - G0 + kf M0 q' held over the step
        if dt != self._dt:
            self._dt = dt
            self._decay = np.exp(-self.kf * dt)
            self._gain = 1.0 - self._decay
        self.delta = self._decay * self.delta - self._gain * (tau + self._w_base)


class MomentumObserver:
    """Generalised-momentum observer (De Luca and Mattone), kf diagonal [1/s]:

        p = M0(q) q',   r = kf (p - p(0) - integral_0^t (tau + C0^T q' - G0 + r) ds)

    Since M0' = C0 + C0^T (Pinocchio's C0), p' = tau + f + C0^T q' - G0, so r' = kf (f - r)
    exactly, whatever M0(q) does: no bias from M0' q' (compare eq. 30). The integral is
    advanced once per step with tau, q and q' held (rectangle rule). f_hat = r.
    """

    needs_coriolis = True  # the simulator then passes C0 in the terms

    def __init__(self, kf: np.ndarray) -> None:
        self.kf = _check_kf(kf, "MomentumObserver.kf")
        self._p0 = np.zeros_like(self.kf)
        self._integral = np.zeros_like(self.kf)
        self._rate = np.zeros_like(self.kf)  # C0^T q' - G0 + r at the last estimate

    def reset(self, terms: Terms, dq0: np.ndarray) -> None:
        self._p0 = terms.M @ dq0
        self._integral = np.zeros_like(self.kf)

    def estimate(self, terms: Terms, dq: np.ndarray) -> np.ndarray:
        C = terms.C
        assert C is not None, "MomentumObserver needs C0 in the dynamics terms"
        r = self.kf * (terms.M @ dq - self._p0 - self._integral)
        self._rate = C.T @ dq - (terms.nle - C @ dq) + r  # C0^T q' - G0 + r
        return r

    def advance(self, tau: np.ndarray, dt: float) -> None:
        self._integral = self._integral + dt * (tau + self._rate)


OBSERVERS: dict[str, type[NonlinearObserver] | type[MomentumObserver]] = {
    "nonlinear": NonlinearObserver,
    "momentum": MomentumObserver,
}


def _check_kf(kf, key: str) -> np.ndarray:
    """The observer gain: finite, > 0, one per joint [1/s]."""
    return per_joint(kf, key)
