"""Design studies: a scenario run many times with varied values (`blf-pin sweep`, issue 11).

    import blf_pin
    table = blf_pin.sweep("sweeps/case2_gains.yaml", jobs=2)   # a pandas DataFrame

spec.py (sweep files -> runs), engine.py (a chunk of runs -> rows), backends.py (where
chunks execute), table.py (the columns, sweep.csv), runner.py (resume, progress, files),
report.py (summary.md, figures).
"""

from ..exceptions import MissingExtra
from .runner import Outcome, SweepInterrupted, run_sweep, sweep
from .spec import Axis, RunSpec, Sweep, load_sweep, sweep_from_dict

__all__ = ["Axis", "MissingExtra", "Outcome", "RunSpec", "Sweep", "SweepInterrupted", "load_sweep", "run_sweep",
           "sweep", "sweep_from_dict"]
