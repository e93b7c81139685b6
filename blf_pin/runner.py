"""`blf_pin.run`: simulate a scenario as a Python user expects it.

It is `blf_pin.simulate.run` (the loop) plus what a notebook or a script needs around it:
a progress bar on a terminal for runs longer than about 2 s, and a run that stopped early
(a breach, a non-finite value, Ctrl-C) or went on past a breach is said out loud: a
`BlfWarning` per `result.warnings`, or with `check=True` the failure raised.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .exceptions import BlfWarning
from .progress import progress_callbacks

if TYPE_CHECKING:
    from .result import SimResult
    from .scenario import Scenario
    from .simulate import StepCallback


def run(scenario: Scenario, *, callbacks: Sequence[StepCallback] = (), check: bool = False,
        progress: bool | None = None, **options: Any) -> SimResult:
    """Simulate a loaded scenario; returns its `SimResult` (every step up to a stop).

    callbacks: called after every step as cb(step, t, q, x_d, e1, k_q) (viewer, recorder, ...);
    check: raise the run's failure (`ConstraintBreach`, `SimulationError`, `Interrupted`) instead
    of returning the result with a warning; progress: None shows a bar when stderr is a terminal
    and the run takes longer than about 2 s, True/False forces it on/off. Other keywords
    (`barrier`, `stop_on_breach`) go to `blf_pin.simulate.run`.
    """
    from .scenario import Scenario
    from .simulate import run as simulate_run

    if not isinstance(scenario, Scenario):  # the loop's own one-line error, before anything is read
        return simulate_run(scenario, callbacks=callbacks, **options)
    steps = int(round(scenario.duration / scenario.dt)) + 1
    bars = progress_callbacks(steps, name=scenario.name, enabled=progress)
    result = simulate_run(scenario, callbacks=[*callbacks, *bars], **options)
    if check:
        result.raise_for_failure()
    for message in result.warnings:
        warnings.warn(message, BlfWarning, stacklevel=2)
    return result
