"""`make mutate`: mutation testing of the named modules of blf_pin with mutmut, and their score.

    python tools/mutate.py [--jobs N] MODULE...     (e.g. barrier controller observer simulate)
    python tools/mutate.py --report MODULE...       (the score of the last run, without running)

Modules that do not exist (yet) are skipped with a note. Each mutant is run against the fast
test selection of pyproject.toml's [tool.mutmut] (only the tests that execute the mutated
function). Prints, per module and in all, the mutants killed / tested and the survivors;
`mutmut show NAME` prints a survivor's diff. Exit 0 when mutmut ran, whatever the score.
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTMUT = [sys.executable, "-c", "import sys; from mutmut.__main__ import cli; sys.exit(cli())"]
KILLED = {"killed", "timeout"}  # a mutant that makes the tests hang is caught too
NOT_TESTED = {"skipped", "not checked"}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=1, help="mutants run at once (default 1: the machine is shared)")
    p.add_argument("--report", action="store_true", help="print the last run's score only")
    p.add_argument("modules", nargs="+")
    args = p.parse_args(argv)
    modules = []
    for m in args.modules:
        if (ROOT / "blf_pin" / f"{m}.py").exists():
            modules.append(m)
        else:
            print(f"mutate: blf_pin/{m}.py does not exist (yet): skipped")
    if not modules:
        print("mutate: no module to mutate")
        return 2
    if not args.report:
        run = subprocess.run([*MUTMUT, "run", "--max-children", str(args.jobs),
                              *(f"blf_pin.{m}.*" for m in modules)], cwd=ROOT)
        if run.returncode != 0:
            print(f"mutate: mutmut run failed (exit {run.returncode})")
            return run.returncode
    listing = subprocess.run([*MUTMUT, "results", "--all", "true"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout
    status: dict[str, dict[str, str]] = {m: {} for m in modules}
    for line in listing.splitlines():
        name, _, state = line.strip().rpartition(": ")
        parts = name.split(".")
        if len(parts) > 2 and parts[0] == "blf_pin" and parts[1] in status:
            status[parts[1]][name] = state
    print()
    print(f"{'module':<12} {'killed':>7} {'tested':>7} {'score':>7}   other")
    total_k = total_t = 0
    for m in modules:
        counts = collections.Counter(status[m].values())
        tested = sum(v for k, v in counts.items() if k not in NOT_TESTED)
        killed = sum(counts[k] for k in KILLED)
        total_k, total_t = total_k + killed, total_t + tested
        other = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()) if k not in KILLED)
        print(f"{m:<12} {killed:>7} {tested:>7} {100.0 * killed / max(tested, 1):>6.1f}%   {other}")
    print(f"{'all':<12} {total_k:>7} {total_t:>7} {100.0 * total_k / max(total_t, 1):>6.1f}%")
    survivors = [n for m in modules for n, s in sorted(status[m].items()) if s not in KILLED | NOT_TESTED]
    if survivors:
        print("\nnot killed (mutmut show NAME for the diff):")
        for n in survivors:
            print(f"  {status[n.split('.')[1]][n]:<10} {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
