"""Cost of one plant step (held torque, dt = 1 ms): MuJoCo's RK4 against a Pinocchio RK4.

    python benchmarks/bench_plants.py [--calls N] [--repeat R]

Per robot (the paper's 2-link arm, the Panda with its fingers locked): the median time of
`MujocoPlant.step` (mj_forward for q'' at the start + mj_RungeKutta), of bare `mj_step`
(the floor), and of a Pinocchio RK4 step (four ABA calls, as blf_pin.simulate integrates;
blf_pin.plant.PinocchioPlant when that module exists), each with and without friction.
Machines are shared and noisy: quote medians and ratios from one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blf_pin.friction import Friction  # noqa: E402
from blf_pin.model import load_robot  # noqa: E402
from blf_pin.mujoco_plant import MujocoPlant  # noqa: E402


class RK4Plant:
    """Classical RK4 of q'' = ABA(q, q', tau + extra(q, q')) with tau held (simulate.py's scheme)."""

    def __init__(self, model, dt, extra_torque=None):
        self.model, self.dt, self.extra = model, dt, extra_torque
        self.n = model.n
        self._K = np.empty((4, 2 * model.n))
        self._w = np.array([1.0, 2.0, 2.0, 1.0]) * (dt / 6.0)

    def reset(self, q0, dq0):
        self._y = np.concatenate([q0, dq0])

    def _f(self, y, out):
        n, u = self.n, self._tau
        q, v = y[:n], y[n:]
        if self.extra is not None:
            u = u + self.extra(q, v)
        out[:n] = v
        out[n:] = self.model.forward_dynamics(q, v, u)

    def step(self, t, tau):
        self._tau, K, y, h = tau, self._K, self._y, self.dt
        self._f(y, K[0])
        ddq = K[0, self.n:].copy()
        self._f(y + 0.5 * h * K[0], K[1])
        self._f(y + 0.5 * h * K[1], K[2])
        self._f(y + h * K[2], K[3])
        self._y = y + self._w @ K
        return ddq


def pinocchio_plant(model, dt, extra):
    try:
        from blf_pin.plant import PinocchioPlant
    except ImportError:
        return RK4Plant(model, dt, extra), "RK4 of ABA (benchmark's copy of simulate's scheme)"
    return PinocchioPlant(model, dt, extra_torque=extra), "blf_pin.plant.PinocchioPlant"


def per_call(step, calls: int, repeat: int) -> float:
    """Median seconds per call of step(k), k = 0..calls-1, over `repeat` runs."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(calls):
            step(k)
        times.append((time.perf_counter() - t0) / calls)
    return statistics.median(times)


def time_plant(plant, q0, dq0, tau, dt, calls, repeat) -> float:
    """A plant's step (Plant protocol), restarted from (q0, dq0) every 500 steps."""
    def call(k):
        if k % 500 == 0:
            plant.reset(q0, dq0)
        plant.step(k * dt, tau)
    return per_call(call, calls, repeat)


def time_mj_step(m, d, q0, dq0, tau, calls, repeat) -> float:
    """Bare mujoco.mj_step with tau in qfrc_applied, restarted every 500 steps."""
    import mujoco

    d.qfrc_applied[:] = tau

    def call(k):
        if k % 500 == 0:
            d.qpos[:], d.qvel[:] = q0, dq0
        mujoco.mj_step(m, d)
    return per_call(call, calls, repeat)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calls", type=int, default=5000)
    p.add_argument("--repeat", type=int, default=7)
    args = p.parse_args()
    dt = 1e-3
    robots = {
        "two_link": (load_robot(urdf=ROOT / "urdf" / "two_link.urdf"), np.array([-0.08, 0.05])),
        "panda": (load_robot(example="panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]),
                  np.array([0.08, -0.621, 0.302, -2.107, 0.373, 1.671, 0.927])),
    }
    print(f"{'robot':<9} {'friction':<9} {'MujocoPlant us':>15} {'mj_step us':>11} {'Pinocchio RK4 us':>17} "
          f"{'ratio':>6}")
    source = ""
    for name, (model, q0) in robots.items():
        tau = np.array(model.gravity_torque(q0)) + 0.5
        dq0 = np.full(model.n, 0.2)
        for friction in (None, Friction(0.1, 0.2, n=model.n)):
            mj = MujocoPlant(model, dt, friction=friction, urdf_dynamics=False)
            pin_plant, source = pinocchio_plant(model, dt, friction)
            raw = MujocoPlant(model, dt, friction=friction, urdf_dynamics=False)
            t_mj = time_plant(mj, q0, dq0, tau, dt, args.calls, args.repeat)
            t_raw = time_mj_step(raw.mj_model, raw.mj_data, q0, dq0, tau, args.calls, args.repeat)
            t_pin = time_plant(pin_plant, q0, dq0, tau, dt, args.calls, args.repeat)
            label = "none" if friction is None else "b, c"
            print(f"{name:<9} {label:<9} {t_mj * 1e6:>15.1f} {t_raw * 1e6:>11.1f} {t_pin * 1e6:>17.1f} "
                  f"{t_pin / t_mj:>6.2f}")
    print(f"Pinocchio plant: {source}; friction b = 0.1 N m s/rad, c = 0.2 N m "
          "(MuJoCo: damping + frictionloss; Pinocchio: extra_torque at each stage)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
