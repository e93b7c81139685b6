"""Paper case 2 on a plant that is not the model: observer on and off, and the f it faces.

    python benchmarks/mismatch_table.py [--out docs/paper_case2_mismatch_disturbance.png]

Runs scenarios/paper_case2_mismatch.yaml (link 2 30 % heavier, 0.5 kg payload, friction,
observer on, no formula disturbance) and its _no_observer twin through `blf_pin.run`, prints
the README's table (joint1 / joint2 per cell) and draws f (the lumped difference from the
nominal model) against f_hat for the observer run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blf_pin import load_scenario, run  # noqa: E402
from blf_pin.plots import plot_disturbance  # noqa: E402


def cell(values: np.ndarray, fmt: str) -> str:
    return " / ".join(format(v, fmt) for v in values)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "paper_case2_mismatch_disturbance.png")
    args = p.parse_args()
    rows = []
    results = {}
    for name in ("paper_case2_mismatch", "paper_case2_mismatch_no_observer"):
        res = run(load_scenario(ROOT / "scenarios" / f"{name}.yaml"))
        results[name] = res
        late, settled = res.t > 5.0, res.t >= 1.0
        rows.append((name, "none" if res.failure is None else str(res.failure),
                     cell((np.abs(res.e1) / res.kq).max(axis=0), ".3f"),
                     cell(np.abs(res.e1[late]).max(axis=0), ".2e"),
                     cell(np.sqrt(np.mean(res.e1[late] ** 2, axis=0)), ".2e"),
                     cell(np.abs(res.tau).max(axis=0), ".2f"),
                     cell(np.sqrt(np.mean((res.fhat - res.f)[settled] ** 2, axis=0)), ".3f"),
                     cell(np.abs(res.f[settled]).max(axis=0), ".2f")))
    print("| scenario | failure | max \\|e1\\|/k_q | max \\|e1\\|, t > 5 s [rad] | rms e1, t > 5 s [rad] | "
          "max \\|tau\\| [N m] | rms(f_hat - f), t >= 1 s [N m] | max \\|f\\|, t >= 1 s [N m] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    res = results["paper_case2_mismatch"]
    res.name = "paper_case2_mismatch: f from the mismatch only (no formula)"
    print(f"wrote {plot_disturbance(res, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
