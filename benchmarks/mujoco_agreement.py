"""MuJoCo against Pinocchio: the same closed loop and the same torques on two engines.

    python benchmarks/mujoco_agreement.py [--out docs/mujoco_vs_pinocchio.png]

Paper case 2 with the disturbance removed (20 s) and the Panda scenario likewise (5 s):
`blf_pin.run` (Pinocchio ABA + the package's RK4) against MuJoCo's RK4 at the same 1 ms,
(a) closed loop: `blf_pin.run` of the scenario with plant: {engine: mujoco};
(b) open loop: the torques logged by `run` are replayed on MuJoCo from the same state;
(c) one step: from each logged state, one MuJoCo step under the logged torque;
(d) sensitivity: the closed loop (a) on a MuJoCo arm whose link 2 is 0.01 % heavier.
Prints the largest differences and draws |q_MuJoCo - q_run| (max over joints) against t.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blf_pin import run  # noqa: E402
from blf_pin.mujoco_plant import MujocoPlant  # noqa: E402
from blf_pin.scenario import scenario_from_dict  # noqa: E402

FLOOR = 1e-18  # exact agreement is drawn at this level on the log axis


def without_disturbance(name: str, duration: float | None = None):
    data = yaml.safe_load((ROOT / "scenarios" / name).read_text())
    data.pop("disturbance", None)
    if duration is not None:
        data["duration"] = duration
    return scenario_from_dict(data, base_dir=ROOT / "scenarios", file=name)


def closed_loop(scenario, **plant):
    """`blf_pin.run` of the scenario with MuJoCo as its plant engine (plant: {engine: mujoco, ...})."""
    res = run(scenario.replace({"plant": {"engine": "mujoco", **plant}}))
    return res.q, res.dq


def open_loop(plant, res):
    plant.reset(res.q[0], res.dq[0])
    Q, dQ = np.empty_like(res.q), np.empty_like(res.dq)
    Q[0], dQ[0] = res.q[0], res.dq[0]
    for k in range(res.steps - 1):
        plant.step(k * res.dt, res.tau[k])
        Q[k + 1], dQ[k + 1] = plant.q, plant.dq
    return Q, dQ


def one_step(plant, res):
    """|q| and |q'| differences after one MuJoCo step from each logged state, max over joints."""
    err = np.zeros((res.steps, 2))
    for k in range(res.steps - 1):
        plant.reset(res.q[k], res.dq[k])
        plant.step(k * res.dt, res.tau[k])
        err[k + 1] = np.abs(plant.q - res.q[k + 1]).max(), np.abs(plant.dq - res.dq[k + 1]).max()
    return err


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "mujoco_vs_pinocchio.png")
    args = p.parse_args()

    case2 = without_disturbance("paper_case2.yaml")
    res2 = run(case2)
    mj2 = MujocoPlant(case2.robot, case2.dt)
    curves = {}
    Q, dQ = closed_loop(case2)
    curves["case 2, closed loop"] = (res2.t, Q - res2.q, dQ - res2.dq)
    Q, dQ = open_loop(mj2, res2)
    curves["case 2, logged torques replayed open loop"] = (res2.t, Q - res2.q, dQ - res2.dq)
    step_err = one_step(mj2, res2)
    Q, dQ = closed_loop(case2, scale={"mass": {"link2": 1.0001}})
    curves["case 2, closed loop, MuJoCo's link 2 0.01 % heavier"] = (res2.t, Q - res2.q, dQ - res2.dq)

    panda = without_disturbance("panda_tracking.yaml", duration=5.0)
    resp = run(panda)
    Q, dQ = closed_loop(panda, urdf_dynamics=False)
    curves["Panda, closed loop (URDF damping off)"] = (resp.t, Q - resp.q, dQ - resp.dq)

    dv = "max|Δq'| rad/s"
    print(f"{'run':<55} {'max|Δq| rad':>12} {dv:>15} {'Δq to 5 s':>9} {'to 10 s':>9}")
    for label, (t, eq, ev) in curves.items():
        e = np.abs(eq).max(axis=1)
        at = [f"{e[: int(round(T / 1e-3)) + 1].max():9.2g}" if T <= t[-1] else f"{'':>9}" for T in (5.0, 10.0)]
        print(f"{label:<55} {e.max():12.2g} {np.abs(ev).max():15.2g} {' '.join(at)}")
    print(f"{'case 2, one step from each logged state':<55} {step_err[:, 0].max():12.2g} {step_err[:, 1].max():15.2g}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.4), constrained_layout=True)
    styles = ["-", "-", ":", "--"]
    for (label, (t, eq, _)), style in zip(curves.items(), styles):
        ax.semilogy(t, np.maximum(np.abs(eq).max(axis=1), FLOOR), style, lw=1.2, label=label)
    window = 100  # steps: the largest one-step difference per 0.1 s
    worst = step_err[: len(step_err) // window * window, 0].reshape(-1, window).max(axis=1)
    ax.semilogy(res2.t[::window][: len(worst)], np.maximum(worst, FLOOR), color="0.5", lw=0.8,
                label="case 2, one step from each logged state (max per 0.1 s)")
    ax.axhline(1e-12, color="k", lw=0.6, ls="--")
    ax.text(0.2, 1.6e-12, "test bound, closed loop: 1e-12 rad", fontsize=7)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"max$_j$ |q$_{MuJoCo}$ - q$_{run}$| [rad]")
    ax.set_ylim(FLOOR / 2, 1e-2)
    ax.set_title("MuJoCo RK4 vs blf-pin (Pinocchio ABA + RK4), dt = 1 ms, disturbance off", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, frameon=False)
    ax.grid(True, which="major", lw=0.3)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
