"""Throughput of the batched simulator against the single-run loop, threads against processes,
and the memory of a sweep against its size.

    python benchmarks/bench_sweep.py [--batch B] [--repeat N] [--seconds S]
    python benchmarks/bench_sweep.py --memory [--runs 1000,100000]

Throughput (run-steps per second = runs x control steps / wall time), for paper case 2 and
panda_tracking, each measured N times in this one process, medians printed:

- single: `blf_pin.run` one scenario after another (the loop `blf-pin run` uses);
- batched: `blf_pin.batch.simulate_batch` of B runs (varied initial states), 1 OpenMP thread;
- batched, 2 threads: the same with abaInParallel / rneaInParallel on 2 OpenMP threads;
- batched, 2 processes: two processes each simulating B runs at once (what `--jobs 2` does).

--memory runs a sweep of short runs (0.002 s, 3 steps each: the cost is the per-run validation) per size in a fresh
process, on this process (jobs = 1), and prints the peak traced memory minus the memory its table holds
at the end: the sweep's working memory, which must not grow with the number of runs.
Machines are shared and noisy: compare medians and ratios from one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES = {"paper_case2": 2.0, "panda_tracking": 1.0}  # scenario -> simulated seconds per run


def scenarios(name: str, duration: float, count: int) -> list:
    from blf_pin.exceptions import BlfWarning
    from blf_pin.scenario import load_scenario
    from blf_pin.study.robots import reuse_robots

    with warnings.catch_warnings(), reuse_robots():  # one robot model for all (the Panda's is ~50 MB)
        warnings.simplefilter("ignore", BlfWarning)
        s = load_scenario(ROOT / "scenarios" / f"{name}.yaml", {"duration": duration})
        rng = np.random.default_rng(1)
        return [s.replace({"initial.q": (s.q0 + rng.uniform(-0.005, 0.005, s.n)).tolist()}) for _ in range(count)]


def single(name: str, duration: float, runs: int) -> float:
    from blf_pin.simulate import run

    batch = scenarios(name, duration, runs)
    t0 = time.perf_counter()
    steps = sum(run(s).steps for s in batch)
    return steps / (time.perf_counter() - t0)


def batched(name: str, duration: float, size: int, threads: int = 1) -> float:
    from blf_pin.batch import simulate_batch

    batch = scenarios(name, duration, size)
    t0 = time.perf_counter()
    steps = sum(r.steps for r in simulate_batch(batch, threads=threads))
    return steps / (time.perf_counter() - t0)


def two_processes(name: str, duration: float, size: int) -> float:
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(scenarios, [name] * 2, [0.01] * 2, [1] * 2))  # workers warm (imports, URDF)
        t0 = time.perf_counter()
        list(pool.map(batched, [name] * 2, [duration] * 2, [size] * 2))
        wall = time.perf_counter() - t0
    run_steps = 2 * size * (int(round(duration / 0.001)) + 1)
    return run_steps / wall


def throughput(args) -> None:
    print(f"# bench_sweep: B = {args.batch}, {args.repeat} repeats, loadavg {os.getloadavg()[0]:.1f} "
          f"(medians of run-steps/s; the machine is shared)")
    for name, duration in CASES.items():
        duration = args.seconds or duration
        rates: dict[str, list[float]] = {"single": [], "batched": [], "batched_2threads": [], "batched_2procs": []}
        for _ in range(args.repeat):
            rates["single"].append(single(name, min(duration, 1.0), 2))
            rates["batched"].append(batched(name, duration, args.batch))
            rates["batched_2threads"].append(batched(name, duration, args.batch, threads=2))
            rates["batched_2procs"].append(two_processes(name, duration, args.batch))
        med = {k: statistics.median(v) for k, v in rates.items()}
        line = ", ".join(f"{k} {v:,.0f}" for k, v in med.items())
        print(f"{name}: {line}; batched / single = {med['batched'] / med['single']:.1f}x, "
              f"2 processes / single = {med['batched_2procs'] / med['single']:.1f}x")


def memory_child(runs: int) -> dict:
    import tracemalloc

    from blf_pin.study import run_sweep, sweep_from_dict

    spec = {"version": 1, "name": f"memory_{runs}", "scenario": str(ROOT / "scenarios" / "paper_case2.yaml"),
            "samples": runs, "seed": 1,
            "vary": {"initial.q": {"uniform": {"low": [-0.1, 0.0], "high": [-0.06, 0.06]}},
                     "duration": {"grid": [0.002]}}}
    sw = sweep_from_dict(spec, base_dir=ROOT)
    tracemalloc.start()
    t0 = time.perf_counter()
    outcome = run_sweep(sw, jobs=1, progress=False)
    wall = time.perf_counter() - t0
    current, peak = tracemalloc.get_traced_memory()
    del outcome
    table = current - tracemalloc.get_traced_memory()[0]  # what the outcome (its rows) held
    return {"runs": runs, "wall_s": wall, "peak_MB": peak / 1e6, "table_MB": table / 1e6,
            "working_MB": (peak - table) / 1e6}


def memory(args) -> None:
    print("# bench_sweep --memory: tracemalloc peak of run_sweep (jobs = 1, 0.002 s runs) minus its table")
    for runs in (int(r) for r in args.runs.split(",")):
        out = subprocess.run([sys.executable, __file__, "--memory-child", str(runs)], capture_output=True,
                             text=True, check=True).stdout
        m = json.loads(out.strip().splitlines()[-1])
        print(f"{m['runs']:>7} runs: peak {m['peak_MB']:.1f} MB, table {m['table_MB']:.1f} MB, "
              f"working memory {m['working_MB']:.1f} MB ({m['wall_s']:.0f} s)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=512, help="runs per batch (default 512)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seconds", type=float, default=None, help="simulated seconds per batched run")
    p.add_argument("--memory", action="store_true")
    p.add_argument("--runs", default="1000,100000")
    p.add_argument("--memory-child", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.memory_child is not None:
        print(json.dumps(memory_child(args.memory_child)))
    elif args.memory:
        memory(args)
    else:
        throughput(args)


if __name__ == "__main__":
    main()
