"""Control steps per second of the closed loop, next to the cost of its Pinocchio calls alone.

    python benchmarks/bench_steps.py [SCENARIO ...] [--repeat N]

For each scenario (default: the paper's case 2 and the Panda scenario when present) it runs
the whole simulation N times (plots and files off) and prints the median time per control
step, the real-time factor, and the median cost of the same Pinocchio calls made without any
controller, observer or logging (the floor a Python loop over Pinocchio can reach).
Machines are shared and noisy: compare medians and ratios from one run.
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

from blf_pin import load_scenario, run  # noqa: E402


def pinocchio_floor(s, steps: int) -> float:
    """Seconds per step of the Pinocchio calls one closed-loop step makes, alone."""
    model = s.robot
    n = model.n
    q, dq, tau = s.q0.copy(), s.dq0.copy() + 0.1, np.zeros(n)
    stages_with_C = 3 if s.disturbance.C0 is not None else 0
    t0 = time.perf_counter()
    for _ in range(steps):
        model.dynamics_terms(q, dq)
        for _ in range(stages_with_C):
            model.coriolis_matrix(q, dq)
        for _ in range(4):
            model.forward_dynamics(q, dq, tau)
    return (time.perf_counter() - t0) / steps


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", type=Path)
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args()
    paths = args.scenarios or [q for q in (ROOT / "scenarios" / "paper_case2.yaml",
                                           ROOT / "scenarios" / "panda_tracking.yaml") if q.exists()]
    print(f"{'scenario':<22} {'joints':>6} {'steps':>7} {'us/step':>9} {'RTF':>7} {'pin-only us':>12} {'ratio':>6}")
    for path in paths:
        s = load_scenario(path)
        times = []
        for _ in range(args.repeat):
            r = run(s)
            times.append(r.wall_time_s / r.steps)
        floor = statistics.median(pinocchio_floor(s, 5000) for _ in range(3))
        per = statistics.median(times)
        print(f"{s.name:<22} {s.n:>6} {r.steps:>7} {per * 1e6:>9.1f} {s.dt / per:>7.1f} {floor * 1e6:>12.1f} "
              f"{per / floor:>6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
