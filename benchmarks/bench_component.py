"""Cost of one call of the controller component, blf_pin.Controller.step, in a closed loop.

    python benchmarks/bench_component.py [SCENARIO ...] [--repeat N] [--duration S]

For each scenario (default: the paper's case 2 and the Panda scenario) it runs the loop of a
user (Controller.step, checked inputs, then PinocchioPlant.step) for `duration` seconds of
simulated time, N times, timing each call of ctrl.step (the timer's own cost subtracted), and
prints the median over calls of the fastest repeat, with the plant's step for comparison.
Machines are shared and noisy: compare medians from one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blf_pin import Controller, PinocchioPlant, load_scenario  # noqa: E402


def loop(s, steps: int) -> tuple[list[int], list[int]]:
    """ns per ctrl.step and per plant.step call, for every step of one run."""
    ctrl = Controller.from_scenario(s)
    plant = PinocchioPlant(s.robot, s.dt, s.disturbance)
    plant.reset(s.q0, s.dq0)
    ctrl.reset(plant.q, plant.dq)
    clock, dt = time.perf_counter_ns, s.dt
    c, p = [], []
    for k in range(steps):
        t = k * dt
        a = clock()
        tau = ctrl.step(t, plant.q, plant.dq)
        b = clock()
        plant.step(t, tau)
        c.append(b - a)
        p.append(clock() - b)
    return c, p


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", type=Path)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per repeat (default 5)")
    args = ap.parse_args()
    paths = args.scenarios or [ROOT / "scenarios" / "paper_case2.yaml", ROOT / "scenarios" / "panda_tracking.yaml"]
    clock = time.perf_counter_ns
    overhead = statistics.median(-clock() + clock() for _ in range(100000))
    print(f"{'scenario':<22} {'joints':>6} {'ctrl.step us':>13} {'plant.step us':>14} {'of dt':>7}")
    warnings.simplefilter("ignore")
    for path in paths:
        s = load_scenario(path)
        steps = int(round(min(args.duration, s.duration) / s.dt))
        runs = [loop(replace(s), steps) for _ in range(args.repeat)]
        ctrl_us = min(statistics.median(c) for c, _ in runs) / 1e3 - overhead / 1e3
        plant_us = min(statistics.median(p) for _, p in runs) / 1e3 - overhead / 1e3
        print(f"{s.name:<22} {s.n:>6} {ctrl_us:>13.1f} {plant_us:>14.1f} {ctrl_us * 1e-6 / s.dt:>7.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
