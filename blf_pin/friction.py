"""Joint friction as a torque acting on the plant, pure numpy.

Viscous and smooth Coulomb friction per joint, opposing the motion:

    tau_f(q') = -(b q' + c tanh(q' / v_eps))            [N m]

b [N m s/rad] viscous coefficient, c [N m] Coulomb level, v_eps [rad/s] the smoothing
velocity: tanh reaches 0.76 of c at |q'| = v_eps and 0.995 at 3 v_eps. The default
v_eps = 0.01 rad/s is small against the paper's velocities (0.14 rad/s amplitude), so the
Coulomb force is fully developed except near velocity reversals. The slope at q' = 0 is
b + c / v_eps: an explicit RK4 step stays stable while dt (b + c/v_eps) / lambda_min(M)
is below about 2.78 (`max_slope` lets a caller check it).

A `Friction` is the `extra_torque(q, dq)` of a Pinocchio plant, added to tau at every RK4
stage; the MuJoCo plant maps b to MuJoCo's joint damping and c to its `frictionloss` (a
dry-friction constraint, not tanh: see docs/mujoco.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

DEFAULT_V_EPS = 0.01  # [rad/s]


class Friction:
    """tau_f(q, q') = -(viscous q' + coulomb tanh(q' / v_eps)) per joint [N m]."""

    def __init__(
        self,
        viscous: float | Sequence[float] | np.ndarray = 0.0,
        coulomb: float | Sequence[float] | np.ndarray = 0.0,
        *,
        v_eps: float = DEFAULT_V_EPS,
        n: int | None = None,
    ) -> None:
        b = np.atleast_1d(np.asarray(viscous, dtype=float))
        c = np.atleast_1d(np.asarray(coulomb, dtype=float))
        size = n if n is not None else max(b.size, c.size)
        for name, a in (("viscous", b), ("coulomb", c)):
            if a.ndim != 1 or a.size not in (1, size):
                raise ValueError(f"friction {name} has {a.size} values, expected {size} (one per joint) or one")
            if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                raise ValueError(f"friction {name} must be finite and >= 0, got {a.tolist()}")
        if not (np.isfinite(v_eps) and v_eps > 0):
            raise ValueError(f"friction v_eps must be finite and > 0 rad/s, got {v_eps}")
        self.viscous = np.broadcast_to(b, (size,)).copy()  # [N m s/rad]
        self.coulomb = np.broadcast_to(c, (size,)).copy()  # [N m]
        self.v_eps = float(v_eps)  # [rad/s]
        self.n = size
        self._inv_eps = 1.0 / self.v_eps

    def __call__(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The friction torque at velocity dq [rad/s] (q unused) [N m]; a new array."""
        out = np.tanh(dq * self._inv_eps)
        out *= self.coulomb
        out += self.viscous * dq
        np.negative(out, out=out)
        return out

    @property
    def max_slope(self) -> np.ndarray:
        """|d tau_f / d q'| at q' = 0, per joint: viscous + coulomb / v_eps [N m s/rad]."""
        return self.viscous + self.coulomb * self._inv_eps

    def __repr__(self) -> str:
        return (f"Friction(viscous={self.viscous.tolist()}, coulomb={self.coulomb.tolist()}, "
                f"v_eps={self.v_eps})")
