"""Actuator limits |tau| <= effort: the clip and an auxiliary anti-windup system, pure numpy.

The plant receives tau = clip(tau_cmd, -effort, effort) [N m]; Delta = tau - tau_cmd is 0
while nothing saturates. `AuxiliaryAntiWindup` is the compensated-error design of
docs/saturation.md (the auxiliary-system family of Chen, Ge, Ren, Automatica 47 (2011) 452,
in the linear compensated-error form of command-filtered backstepping, Farrell, Polycarpou,
Sharma, Dong, IEEE TAC 54 (2009) 1391), applied to the velocity step of eq. 33 only:

    xi'   = -K_xi xi + M0(q)^-1 Delta                 xi(0) = 0      [rad/s]
    z     = e2 - xi                                   (compensated velocity error)
    tau_cmd = C0 q' + G0 + M0 (alpha' - K_xi xi) - f_hat - K2 z - phi
            = eq. 33 + (K2 - M0 K_xi) xi

so that, saturated or not, M0 z' = -K2 z - phi + (f - f_hat) exactly: the velocity step
keeps the paper's closed loop in z, and the whole effect of the saturation reaches the
position step as the known signal xi in e1' = z + xi + alpha - x_d'. alpha and phi use the
true e1 (the bound stays on q). With V = V1 + 1/2 z^T M0 z:

    V' = sum(-k1 phi e1 + phi xi) - z^T K2 z + z^T (f - f_hat) + 1/2 z^T M0' z

(the paper's eq. 36 drops 1/2 z^T M0' z, as it treats M0 as constant). The term phi^T xi is
what saturation costs: it is not dominated near the barrier (phi grows like 1/(1 - u^2)),
so while the torque saturates nothing guarantees the bound; once it stops, xi decays as
exp(-K_xi t) and the unsaturated guarantees hold again from the state reached. Choose
K_xi with M0 K_xi < K2 (K_xi -> K2 M0^-1 gives back the plain clip).
"""

from __future__ import annotations

import numpy as np


def clip_torque(tau_cmd: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """tau = clip(tau_cmd, -effort, effort) [N m], elementwise (effort inf: no limit)."""
    return np.minimum(np.maximum(tau_cmd, -effort), effort)  # np.clip costs 3x more per call


def _matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M x for (n, n) @ (n,) or a batch (..., n, n) @ (..., n)."""
    return M @ x if x.ndim == 1 else (M @ x[..., None])[..., 0]


def _solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """M^-1 b for (n, n), (n,) or a batch (..., n, n), (..., n)."""
    return np.linalg.solve(M, b) if b.ndim == 1 else np.linalg.solve(M, b[..., None])[..., 0]


class AuxiliaryAntiWindup:
    """xi' = -K_xi xi + M0^-1 (tau - tau_cmd), K_xi diagonal [1/s] (module docstring).

    Over one control step of length dt, with Delta and M0(q_k) held (the zero-order hold
    holds Delta exactly; M0 is held as the observer holds its terms), xi advances exactly:

        xi_{k+1} = exp(-K_xi dt) xi_k + (1 - exp(-K_xi dt)) / K_xi * M0(q_k)^-1 Delta_k

    stable for any K_xi dt. Arrays may carry a leading batch axis.
    """

    def __init__(self, K_xi: np.ndarray) -> None:
        self.K_xi = np.asarray(K_xi, dtype=float)
        if self.K_xi.ndim != 1 or not np.all(np.isfinite(self.K_xi)) or not np.all(self.K_xi > 0.0):
            raise ValueError(f"K_xi must be a vector of positive finite gains [1/s], got {self.K_xi.tolist()}")
        self.xi = np.zeros_like(self.K_xi)
        self._dt = -1.0
        self._active = False  # xi != 0 (skip the work while nothing ever saturated)

    def reset(self, shape: tuple[int, ...] | None = None) -> None:
        """xi = 0 (of `shape`, default (n,))."""
        self.xi = np.zeros(shape if shape is not None else self.K_xi.shape)
        self._active = False

    @property
    def active(self) -> bool:
        """False until the first saturated step (xi = 0: correction and advance are no-ops)."""
        return self._active

    def compensated_error(self, e2: np.ndarray) -> np.ndarray:
        """z = e2 - xi [rad/s]."""
        return e2 - self.xi

    def correction(self, M: np.ndarray, K2: np.ndarray) -> np.ndarray:
        """tau_cmd - eq. 33 = (K2 - M0 K_xi) xi [N m]."""
        if not self._active:
            return np.zeros_like(self.xi)
        return K2 * self.xi - _matvec(M, self.K_xi * self.xi)

    def rate(self, M: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """xi' = -K_xi xi + M0^-1 Delta [rad/s^2] (continuous time)."""
        return -self.K_xi * self.xi + _solve(M, delta)

    def advance(self, M: np.ndarray, delta: np.ndarray, dt: float) -> None:
        """Exact step of xi over dt [s] with Delta = tau - tau_cmd [N m] and M0 held."""
        if dt != self._dt:
            self._dt = dt
            self._decay = np.exp(-self.K_xi * dt)
            self._gain = -np.expm1(-self.K_xi * dt) / self.K_xi
        if delta.any():
            self.xi = self._decay * self.xi + self._gain * _solve(M, delta)
            self._active = True
        elif self._active:
            self.xi = self._decay * self.xi


SATURATION_MODES = ("none", "clip", "auxiliary")  # what `compare --saturation` runs


class Actuators:
    """The actuator stage of a scenario (`actuators:`): effort [N m] per joint (inf: no limit),
    saturation "none" | "clip", compensation "none" | "auxiliary" with its K_xi [1/s]."""

    __slots__ = ("effort", "saturation", "compensation", "K_xi")

    def __init__(self, effort: np.ndarray, saturation: str = "none", compensation: str = "none",
                 K_xi: np.ndarray | None = None) -> None:
        self.effort = np.asarray(effort, dtype=float)
        if saturation not in ("none", "clip") or compensation not in ("none", "auxiliary"):
            raise ValueError(f"unknown saturation {saturation!r} or compensation {compensation!r}")
        if compensation != "none" and saturation == "none":
            raise ValueError("compensation needs saturation: clip")
        if compensation == "auxiliary" and K_xi is None:
            raise ValueError("compensation auxiliary needs K_xi")
        self.saturation, self.compensation = saturation, compensation
        self.K_xi = None if K_xi is None else np.asarray(K_xi, dtype=float)

    @property
    def clips(self) -> bool:
        """True when the plant gets clip(tau_cmd, -effort, effort)."""
        return self.saturation == "clip"

    @property
    def mode(self) -> str:
        """none, clip or auxiliary (clip + compensation): the names of `compare --saturation`."""
        return "auxiliary" if self.compensation == "auxiliary" else self.saturation

    def make_compensation(self) -> AuxiliaryAntiWindup | None:
        if self.compensation != "auxiliary" or self.K_xi is None:  # (auxiliary has a K_xi: __init__)
            return None
        return AuxiliaryAntiWindup(self.K_xi)

    def __repr__(self) -> str:
        return (f"Actuators(effort={self.effort.tolist()}, saturation={self.saturation!r}, "
                f"compensation={self.compensation!r}, K_xi={None if self.K_xi is None else self.K_xi.tolist()})")
