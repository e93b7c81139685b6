"""blf-pin: position-constrained tracking of robot arms with an improved time-varying BLF.

    import blf_pin
    result = blf_pin.run(blf_pin.load_scenario("scenarios/paper_case2.yaml"))
    result.e1, result.metrics()["constraint_satisfied"]
    faster = blf_pin.load_scenario("scenarios/paper_case2.yaml", overrides={"controller.K2": 40})
    shorter = faster.replace(duration=5.0)  # validated again, as a file would be

The viewer (`blf_pin.viewer`) is optional and not imported here.
"""

from .barrier import BARRIERS, Barrier, ImprovedLog, Log, Quadratic, Tan, make_barrier
from .compare import Comparison, run_comparison
from .component import Controller
from .controller import BLFController
from .exceptions import (
    BlfError,
    BlfWarning,
    ConstraintBreach,
    InputTypeError,
    Interrupted,
    MissingDependency,
    MissingExtra,
    ModelError,
    ScenarioError,
    SimulationError,
)
from .model import RobotModel, load_robot
from .observer import NonlinearObserver
from .overrides import apply_overrides
from .plant import PinocchioPlant, Plant
from .result import SimResult
from .runner import run
from .scenario import Scenario, load_scenario, scenario_from_dict
from .signals import Bound, Disturbance, Sinusoid
from .simulate import simulate

__version__ = "0.1.0"


def __getattr__(name: str):
    """`sweep` and `load_sweep` (blf_pin.study), imported on first use: `blf-pin run` does not load them."""
    if name in ("sweep", "load_sweep"):
        from . import study

        return getattr(study, name)
    raise AttributeError(f"module 'blf_pin' has no attribute {name!r}")


__all__ = [
    "BARRIERS", "BLFController", "Barrier", "BlfError", "BlfWarning", "Bound", "Comparison", "ConstraintBreach",
    "Controller", "Disturbance", "ImprovedLog", "InputTypeError", "Interrupted", "Log", "MissingDependency",
    "MissingExtra", "ModelError", "NonlinearObserver", "PinocchioPlant", "Plant", "Quadratic", "RobotModel", "Scenario",
    "ScenarioError", "SimResult", "SimulationError", "Sinusoid", "Tan", "apply_overrides", "load_robot",
    "load_scenario", "load_sweep", "make_barrier", "run", "run_comparison", "scenario_from_dict", "simulate", "sweep",
]
