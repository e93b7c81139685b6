"""Cost of watching a run: steps/s of paper case 2 with no callback, --view and --record.

    python benchmarks/bench_viewer.py [--repeat 5] [SCENARIO]

Runs alternate between the three set-ups (so load from other processes hits them alike)
and the best of `repeat` is reported, with the time spent inside the callback itself,
which noise on a shared machine does not inflate much.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from blf_pin import load_scenario, run  # noqa: E402
from blf_pin.viewer import LiveViewer, Recorder  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


class Timed:
    """Wraps a viewer callback; adds up the wall time of the steps on which it renders.

    The steps it does not render are one float comparison (timed apart below): timing each
    of them here would measure perf_counter, not the viewer.
    """

    def __init__(self, inner):
        self.inner, self.seconds = inner, 0.0

    def __call__(self, step, t, *args):
        if t < self.inner._clock.next_t:
            return
        t0 = time.perf_counter()
        self.inner(step, t, *args)
        self.seconds += time.perf_counter() - t0

    def close(self):
        getattr(self.inner, "close", lambda: None)()


def skip_cost(viewer, n: int = 200_000) -> float:
    """Seconds per call of a step the viewer does not render."""
    q = np.zeros(viewer_n(viewer))
    viewer._clock.next_t = math.inf
    t0 = time.perf_counter()
    for k in range(n):
        viewer(k, 0.0, q, q, q, q)
    return (time.perf_counter() - t0) / n


def viewer_n(viewer) -> int:
    return len(viewer._scene.paths) // 3 if hasattr(viewer, "_scene") else 2


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/paper_case2.yaml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    s = load_scenario(args.scenario)
    best: dict[str, tuple[float, float, int]] = {}
    for _ in range(args.repeat):
        for label in ("none", "view", "record"):
            cb = []
            if label == "view":
                cb = [Timed(LiveViewer(s.robot))]
            elif label == "record":
                cb = [Timed(Recorder(s.robot))]
            result = run(s, callbacks=cb)
            in_cb = cb[0].seconds if cb else 0.0
            frames = cb[0].inner.frames if cb else 0
            if label not in best or result.wall_time_s < best[label][0]:
                best[label] = (result.wall_time_s, in_cb, frames)
    steps = result.steps
    base = best["none"][0]
    print(f"{Path(args.scenario).name}: {steps} steps, best of {args.repeat} (wall time of the loop)")
    for label, (wall, in_cb, frames) in best.items():
        extra = f"; {frames} frames, {1e6 * in_cb / max(frames, 1):.0f} us/frame, in the callback " \
                f"{100 * in_cb / wall:.2f} % of the run" if frames else ""
        print(f"  {label:7s} {steps / wall:8.0f} steps/s  {1e6 * wall / steps:6.1f} us/step  "
              f"{100 * (wall / base - 1):+5.1f} %{extra}")
    live = LiveViewer(s.robot)
    try:
        skip = skip_cost(live)
    finally:
        live.close()
    print(f"  a step the viewer does not render costs {1e9 * skip:.0f} ns "
          f"({100 * skip * steps / base:.2f} % of the run)")


if __name__ == "__main__":
    main()
