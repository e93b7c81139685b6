"""Cost of a closed-loop step: blf-pin's compiled and numpy paths, the Pinocchio calls alone, and
a hand-rolled numpy loop, measured interleaved in one run.

    python benchmarks/bench_steps.py [SCENARIO ...] [--repeat N] [--duration S] [--no-compile-times]

For each scenario (default: the paper's case 2 and panda_tracking) it runs, N rounds, one after
the other in each round (so that a change of the machine's load hits all of them alike):

- `compiled`: blf_pin.run with the compiled step (blf_pin.fast; needs numba);
- `numpy`: blf_pin.run on the numpy path (blf_pin.fast.use(False));
- `floor`: the Pinocchio calls the compiled step makes (CRBA + RNEA for the controller, per
  RK4 stage one ABA and, with a C0 b(t) disturbance, one gravity-free ABA), as bound by
  RobotModel.bound_calls, alone in a Python loop: what a Python loop making these calls costs at least
  (the numpy path makes a Coriolis matrix per stage instead of the second ABA: dearer);
- `hand-rolled`: the same closed loop written in straightforward numpy around the same
  Pinocchio calls, as a user would write it (`numpy_loop` below; it reproduces the run's
  trajectory, printed as max |dq|).

Each is timed two ways: the whole run (wall time / steps) and the median over steps of a
per-step time stamp (a callback for blf_pin.run, an append in the loops: the same ~0.2 us in
each). The per-step median is what a step costs when the process has the core; the whole-run
figure also holds the time the process waited for it on a loaded machine. It prints the
medians over rounds, the ratios compiled / floor and hand-rolled / compiled for both, the load
average before and after, and (unless --no-compile-times) the kernels' compile time with an
empty numba cache and with a warm one, each in a fresh process.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blf_pin import fast, load_scenario, run  # noqa: E402

clock = time.perf_counter_ns


def _median_step_us(stamps: list[int]) -> float:
    return float(np.median(np.diff(np.asarray(stamps)))) / 1e3


def time_run(s, compiled: bool) -> tuple[float, float, object]:
    """(whole-run us/step, median per-step us, result) of blf_pin.run on one path."""
    previous = fast.use(compiled)
    try:
        stamps: list[int] = []
        app = stamps.append
        r = run(s, callbacks=[lambda k, t, q, xd, e1, kq: app(clock())])
    finally:
        fast.use(previous)
    return r.wall_time_s / r.steps * 1e6, _median_step_us(stamps), r


def pinocchio_floor(s, steps: int) -> tuple[float, float]:
    """(us/step, median per-step us) of the Pinocchio calls one step makes, alone."""
    model = s.robot
    q, dq, tau = s.q0.copy(), s.dq0.copy() + 0.1, np.zeros(s.n)
    crba, nle, forward, product = model.bound_calls()
    with_C = s.disturbance.C0 is not None
    stamps: list[int] = []
    app = stamps.append
    t0 = time.perf_counter()
    for _ in range(steps):
        crba(q)
        nle(q, dq)
        for _ in range(4):
            forward(q, dq, tau)
            if with_C:
                product(q, dq)
        app(clock())
    return (time.perf_counter() - t0) / steps * 1e6, _median_step_us(stamps)


def _sin(sig, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sinusoid signal and its two derivatives at t, as a user would write them."""
    arg = sig.frequency * t + sig.phase
    s, c = np.sin(arg), np.cos(arg)
    a, w = sig.amplitude, sig.frequency
    return sig.offset + a * s, a * w * c, -a * w * w * s


def numpy_loop(s, steps: int) -> tuple[float, float, np.ndarray]:
    """The closed loop of blf-pin (improved barrier, eq. 30 observer, RK4 plant with the formula
    disturbance, logging) in straightforward numpy; (us/step, median per-step us, logged q')."""
    model, n, dt = s.robot, s.n, s.dt
    k1, K2 = s.k1, s.K2
    kf = s.kf if s.kf is not None else np.zeros(n)
    ref, kc, X1, dist = s.reference, s.bound.k_c, s.bound.X1, s.disturbance
    zero = np.zeros(n)

    def signal(sig, t):
        return zero if sig is None else _sin(sig, t)[0]

    def qdd(t, q, v, tau):
        u = tau + signal(dist.torque, t)
        if dist.C0 is not None:
            u = u + model.coriolis_matrix(q, v) @ signal(dist.C0, t)
        return model.forward_dynamics(q, v, u) + signal(dist.M0, t)

    q, dq = s.q0.copy(), s.dq0.copy()
    delta = -kf * (model.mass_matrix(q) @ dq)
    decay = np.exp(-kf * dt)
    log = np.empty((steps, 8, n))
    stamps: list[int] = []
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * dt
        xd, dxd, ddxd = _sin(ref, t)
        kcv, dkq, ddkq = _sin(kc, t)
        kq = kcv - X1
        e1, de1 = q - xd, dq - dxd
        u = e1 / kq
        x = u * u
        with np.errstate(all="ignore"):  # the closed form where it is accurate, its series near 0
            lg = np.log1p(-x)
            h = np.where(x > 1e-4, -(1 - x) * lg / u - u, -u * x / 2 - u * x * x / 6 - u * x ** 3 / 12)
            dh = np.where(x > 1e-4, ((1 + x) * lg + x) / x, -1.5 * x - 5 * x * x / 6 - 7 * x ** 3 / 12)
        phi = e1 / (1 - x)
        alpha = dxd - k1 * e1 - dkq * h
        dalpha = ddxd - k1 * de1 - ddkq * h - dkq * dh * (de1 - u * dkq) / kq
        e2 = dq - alpha
        M, nle, _ = model.dynamics_terms(q, dq, False)
        p = kf * (M @ dq)
        fhat = delta + p
        tau = M @ dalpha + nle - K2 * e2 - phi - fhat
        delta = decay * delta - (1 - decay) * (tau - nle + p)
        k_1 = np.concatenate([dq, qdd(t, q, dq, tau)])
        y = np.concatenate([q, dq])
        ys = y + 0.5 * dt * k_1
        k_2 = np.concatenate([ys[n:], qdd(t + 0.5 * dt, ys[:n], ys[n:], tau)])
        ys = y + 0.5 * dt * k_2
        k_3 = np.concatenate([ys[n:], qdd(t + 0.5 * dt, ys[:n], ys[n:], tau)])
        ys = y + dt * k_3
        k_4 = np.concatenate([ys[n:], qdd(t + dt, ys[:n], ys[n:], tau)])
        f = M @ k_1[n:] + nle - tau  # the lumped disturbance of the step
        log[k] = q, dq, xd, kq, e2, tau, f, fhat
        y = y + dt / 6 * (k_1 + 2 * k_2 + 2 * k_3 + k_4)
        q, dq = y[:n], y[n:]
        stamps.append(clock())
    return (time.perf_counter() - t0) / steps * 1e6, _median_step_us(stamps), log[:, 1]


def compile_times() -> tuple[float, float]:
    """Seconds of blf_pin.fast.compile_all in a fresh process: empty numba cache, then warm."""
    code = "import time; from blf_pin import fast; print(fast.compile_all())"
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        out = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                    check=True).stdout.split()[-1]) for _ in range(2)]
    return out[0], out[1]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", type=Path)
    p.add_argument("--repeat", type=int, default=5, help="rounds (default 5)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per run (default: the scenario's)")
    p.add_argument("--no-compile-times", action="store_true")
    args = p.parse_args()
    if not fast.AVAILABLE:
        print(fast.INSTALL_HINT, file=sys.stderr)
        return 2
    warnings.simplefilter("ignore")
    paths = args.scenarios or [ROOT / "scenarios" / "paper_case2.yaml", ROOT / "scenarios" / "panda_tracking.yaml"]
    load0 = os.getloadavg()
    if not args.no_compile_times:
        cold, warm = compile_times()
        print(f"compile time of the kernels (fresh process): empty cache {cold:.2f} s, warm cache {warm:.3f} s")
    fast.compile_all()
    print(f"{'scenario':<16} {'steps':>6} {'':<12} {'compiled':>9} {'numpy':>8} {'floor':>7} {'hand-rolled':>12} "
          f"{'comp/floor':>11} {'hand/comp':>10} {'numpy/comp':>11}")
    for path in paths:
        s = load_scenario(path)
        if args.duration is not None:
            s = replace(s, duration=args.duration)
        rows: dict[str, list[tuple[float, float]]] = {k: [] for k in ("compiled", "numpy", "floor", "hand")}
        for _ in range(args.repeat):
            c_whole, c_step, r = time_run(s, True)
            rows["compiled"].append((c_whole, c_step))
            n_whole, n_step, _ = time_run(s, False)
            rows["numpy"].append((n_whole, n_step))
            rows["floor"].append(pinocchio_floor(s, r.steps))
            h_whole, h_step, h_dq = numpy_loop(s, r.steps)
            rows["hand"].append((h_whole, h_step))
        agree = float(np.max(np.abs(h_dq - r.dq)))
        for col, label in ((0, "whole run"), (1, "per step")):
            med = {k: statistics.median(v[col] for v in rows[k]) for k in rows}
            c = med["compiled"]
            print(f"{s.name:<16} {r.steps:>6} {label:<12} {c:>9.1f} {med['numpy']:>8.1f} {med['floor']:>7.1f} "
                  f"{med['hand']:>12.1f} {c / med['floor']:>11.2f} {med['hand'] / c:>10.1f} {med['numpy'] / c:>11.1f}")
        print(f"{'':<16} hand-rolled loop vs run: max |dq| difference {agree:.1e} rad/s")
    load1 = os.getloadavg()
    print(f"us per step, medians of {args.repeat} interleaved rounds; load average (1 min) {load0[0]:.1f} before, "
          f"{load1[0]:.1f} after, on {os.cpu_count()} cores")
    return 0 if math.isfinite(load1[0]) else 1


if __name__ == "__main__":
    sys.exit(main())
