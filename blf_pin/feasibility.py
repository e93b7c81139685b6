"""Before the run: can the actuators produce the torque the reference alone needs?

Tracking x_d exactly against f = M0(q) a(t) + C0(q, q') b(t) + d(t) takes
tau = M0(x_d) x_d'' + C0(x_d, x_d') x_d' + G0(x_d) - f. Along x_d the check bounds it by

    need_i(t) = |ID_i(t)| + |(M0(x_d) a)_i| + |(C0(x_d, x_d') b)_i| + |d_i(t)|      [N m]

(ID = RobotModel.inverse_dynamics along x_d; the disturbance's terms taken with the worst
sign, as for an unknown f of that size) and reports where need_i > effort_i. `tracking` is
the exact ID - f(x_d) for the formula disturbance: where |tracking_i| > effort_i no controller
can make q follow x_d. Neither says whether the bound holds (q may lag x_d inside it and
the arm's actual q may need less); a ratio below 1 is necessary for exact tracking, not
sufficient: the feedback terms (-K2 e2 - phi, which grow near the bound) come on top.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .signals import Disturbance, Samples

if TYPE_CHECKING:
    from .model import RobotModel


class Excess(NamedTuple):
    """Where the reference needs more torque than a joint has (the largest ratio)."""

    joint: int  # index in model order
    t: float  # time of the largest ratio [s]
    ratio: float  # need / effort there
    need: float  # [N m]
    effort: float  # [N m]
    t_first: float  # first time any joint's need exceeds its effort [s]

    def describe(self, joint_names: Sequence[str]) -> str:
        """One line naming joint, time and ratio."""
        name = joint_names[self.joint] if self.joint < len(joint_names) else f"#{self.joint + 1}"
        return (f"joint {name}: the reference needs {self.need:.4g} N m at t = {self.t:.6g} s, "
                f"{self.ratio:.3g} x its effort limit {self.effort:.4g} N m "
                f"(first exceeded at t = {self.t_first:.6g} s)")


class TorqueNeed(NamedTuple):
    """The torque the reference needs on a time grid, each (len(t), n) [N m]."""

    t: np.ndarray  # [s]
    inverse_dynamics: np.ndarray  # M0(x_d) x_d'' + C0(x_d, x_d') x_d' + G0(x_d)
    disturbance: np.ndarray  # |M0 a| + |C0 b| + |d| along x_d (0 without a disturbance)
    need: np.ndarray  # |inverse_dynamics| + disturbance
    tracking: np.ndarray  # inverse_dynamics - f(x_d): the torque of exact tracking
    effort: np.ndarray  # (n,), inf for no limit

    @property
    def ratio(self) -> np.ndarray:
        """need / effort, (len(t), n) (0 where the effort is infinite)."""
        return self.need / self.effort

    def excess(self, exact: bool = False) -> Excess | None:
        """The joint and time of the largest need / effort above 1 (|tracking| / effort if
        `exact`), or None when it fits."""
        ratio = np.abs(self.tracking) / self.effort if exact else self.ratio
        need = np.abs(self.tracking) if exact else self.need
        over = ratio > 1.0
        if not over.any():
            return None
        k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        first = int(np.argmax(over.any(axis=1)))
        return Excess(int(j), float(self.t[k]), float(ratio[k, j]), float(need[k, j]),
                      float(self.effort[j]), float(self.t[first]))


def reference_torque(
    model: RobotModel,
    t: np.ndarray,
    reference: Samples,
    disturbance: Disturbance | None = None,
    effort: np.ndarray | None = None,
) -> TorqueNeed:
    """The torque bound `need` along x_d on the grid t [s] against `effort` [N m] (default:
    the URDF's, RobotModel.joints[i].effort). `reference` is x_d sampled on t."""
    xd, dxd, ddxd = reference
    T, n = xd.shape
    inv = np.empty((T, n))
    dist = np.zeros((T, n))  # the bound
    f = np.zeros((T, n))  # the signed formula
    d = disturbance if disturbance is not None else Disturbance()
    a = d.M0.sample(t).value if d.M0 is not None else None
    b = d.C0.sample(t).value if d.C0 is not None else None
    if d.torque is not None:
        f += d.torque.sample(t).value
        dist += np.abs(f)
    for k in range(T):
        inv[k] = model.inverse_dynamics(xd[k], dxd[k], ddxd[k])
        for signal, term in ((a, model.mass_matrix(xd[k]) if a is not None else None),
                             (b, model.coriolis_matrix(xd[k], dxd[k]) if b is not None else None)):
            if signal is not None:
                part = term @ signal[k]
                f[k] += part
                dist[k] += np.abs(part)
    if effort is None:
        effort = np.array([j.effort for j in model.joints], dtype=float)
    effort = np.broadcast_to(np.asarray(effort, dtype=float), (n,)).copy()
    return TorqueNeed(np.asarray(t, dtype=float), inv, dist, np.abs(inv) + dist, inv - f, effort)


# Points of the time grid the check before a run evaluates (inverse dynamics, M0 and C0 at
# each): the reference is smooth, so a subsampled grid finds its peaks to well within 1 %.
CHECK_POINTS = 2001


def check_scenario(scenario, points: int = CHECK_POINTS) -> tuple[Excess | None, Excess | None]:
    """The reference's torque need against the scenario's effort limits (`actuators.effort`,
    else the URDF's) on `points` times of its run: (excess of the bound `need`, excess of
    the exact tracking torque |ID - f|), each None when it fits. `blf-pin check` and `run`
    report them (the second means no controller can make q follow x_d there)."""
    actuators = getattr(scenario, "actuators", None)
    effort = actuators.effort if actuators is not None else np.array([j.effort for j in scenario.robot.joints])
    effort = np.asarray(effort, dtype=float)
    if not np.isfinite(effort).any():
        return None, None
    steps = int(round(scenario.duration / scenario.dt))
    t = np.linspace(0.0, steps * scenario.dt, min(points, steps + 1))
    with np.errstate(all="ignore"):  # e.g. gravity 1e308: the run itself reports its non-finite values
        need = reference_torque(scenario.robot, t, scenario.reference.sample(t), scenario.disturbance, effort)
    if not (np.isfinite(need.need).all() and np.isfinite(need.tracking).all()):
        return None, None  # no verdict on a torque that is not a number
    return need.excess(), need.excess(exact=True)


def describe_check(scenario, excesses: tuple[Excess | None, Excess | None]) -> list[str]:
    """The lines `blf-pin check` / `run` print for `check_scenario`'s result (none when it fits)."""
    bound, exact = excesses
    names = scenario.joint_names
    source = "actuators.effort" if getattr(scenario, "actuators", None) is not None else "the URDF's effort"
    out = []
    if bound is not None:
        out.append(f"{source}: the reference with the disturbance's bound may need more torque than the "
                   f"actuators have: {bound.describe(names)}")
    if exact is not None:
        name = names[exact.joint] if exact.joint < len(names) else f"#{exact.joint + 1}"
        out.append(f"{source}: infeasible reference: joint {name}: exact tracking needs {exact.need:.4g} N m at "
                   f"t = {exact.t:.6g} s, {exact.ratio:.3g} x its effort limit {exact.effort:.4g} N m (first exceeded "
                   f"at t = {exact.t_first:.6g} s); no controller can make q follow x_d there, and no bound is "
                   "guaranteed while the torque saturates")
    return out
