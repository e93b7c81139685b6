"""Scenario files: YAML -> validated, resolved configuration. Nothing else reads scenarios.

The format is described once, in blf_pin/scenario_format.py (SCENARIO: sections of keys
with types, defaults, units and docs, in the language of blf_pin/spec.py); the JSON Schema
and the README's key table are generated from that description. Here, one builder per
section reads its keys through the description and turns them into a run's pieces, in
order (robot, time grid, constraint, reference, bound, initial state, controller,
observer, sampled-data check, disturbance, plant, sensing, compare): each builder gets the shared `_Build`
state and sets Scenario fields (`b.fields`), the resolved scenario's section
(`b.resolved`), and warnings (`b.warn`). The feasibility of the run (Theorem 2 /
Assumption 4) is checked on the simulation's time grid before anything runs. Every problem
raises ScenarioError with one line naming the file, the key and the value; problems that do
not prevent a run are warnings (`scenario.warnings`, and `warnings.warn(..., BlfWarning)`).

Adding a section (e.g. `actuators`):
1. describe it in scenario_format.py: `ACTUATORS = Section([Key("effort", PerJoint(POSITIVE),
   "torque limit", "N m", default=Derived("the URDF's effort")), ...])`, and add
   `Key("actuators", ACTUATORS, "...", nullable=True, default={})` to SCENARIO (the key
   order there is the order of the resolved scenario);
2. write its builder here: `def _actuators(b)`: `a = b.section("actuators")`, then
   `ACTUATORS.get(b.ctx, "actuators", a, "effort", default=...)` per key (the description
   does the type checks, did-you-mean and messages), cross-key checks with
   `b.ctx.error(key, message)`, then `b.fields[...] = ...` (a new Scenario field, with a
   default) and `b.resolved["actuators"] = {...}` (plain numbers, so that the resolved
   scenario re-runs to the same result); add it to BUILDERS after what it needs;
3. `make schema` regenerates schema/scenario.schema.json and the README table (a test
   fails until you do).
Another file format (e.g. sweep files) is another root Section, read with
safe_yaml.read_yaml and its own builders, and added to scenario_format.FORMATS for its
schema.
"""

from __future__ import annotations

import math
import warnings as _warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .barrier import BARRIERS, Barrier, make_barrier
from .controller import BLFController
from .exceptions import BlfWarning, MissingExtra, ModelError, ScenarioError
from .friction import Friction
from .limits import JointLimits
from .mismatch import Mismatch, Payload, plant_model
from .model import RobotModel, load_robot
from .observer import OBSERVERS, Observer
from .overrides import apply_overrides
from .plant import PinocchioPlant, Plant
from .safe_yaml import read_yaml
from .saturation import SATURATION_MODES, Actuators
from .scenario_format import (
    ACTUATORS,
    COMPARE,
    CONSTRAINT,
    CONTROLLER,
    DISTURBANCE,
    FORMAT_VERSION,
    INITIAL,
    OBSERVER,
    PLANT,
    ROBOT,
    SCENARIO,
    SENSING,
)
from .sensing import Sensing
from .signals import Bound, Disturbance, Sinusoid
from .spec import NO_DEFAULT, Ctx
from .text import show

__all__ = ["FORMAT_VERSION", "PlantSpec", "Scenario", "SensingSpec", "apply_overrides", "dump_resolved",
           "load_scenario", "read_yaml", "sampled_data_ratio", "scenario_from_dict"]

# |x_d - c| may exceed X1 by rounding only; |e1(0)| < k_q(0) is strict.
_ASSUMPTION4_TOL = 1e-12
# Sampled-data check (issue 4): the ZOH velocity loop diverges at dt K2 / lambda_min(M0) = 2.
SAMPLED_DATA_LIMIT = 2.0
SAMPLED_DATA_SAFE_FRACTION = 0.75
# Memory a run may take for its log and its sampled signals [bytes].
MAX_RUN_BYTES = 6e9
# Explicit RK4 on q'' = -(s / m) q' is stable for dt s / m < 2.785; warn from 75 % of it.
RK4_STIFF_LIMIT = 2.785


@dataclass(frozen=True)
class PlantSpec:
    """The scenario's plant: the engine, the arm it simulates (the robot itself unless the
    `plant:` section changes it) and its friction."""

    engine: str  # "pinocchio" or "mujoco"
    model: RobotModel
    friction: Friction | None = None
    urdf_dynamics: bool = True  # MuJoCo applies the URDF's <dynamics>


@dataclass(frozen=True)
class SensingSpec:
    """What the controller sees: Gaussian noise [rad], [rad/s] and a delay of whole steps."""

    noise_q: np.ndarray
    noise_dq: np.ndarray
    delay_steps: int = 0
    seed: int = 0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: everything a run needs, resolved to n joints (model order).

    `raw` is the input mapping (overrides applied) it was built from, `base_dir` and `file`
    where relative paths and messages point: `replace` re-builds from them.
    """

    name: str
    path: Path | None
    robot: RobotModel
    duration: float  # [s]
    dt: float  # [s]
    q0: np.ndarray  # [rad]
    dq0: np.ndarray  # [rad/s]
    reference: Sinusoid  # x_d(t) [rad]
    bound: Bound
    barrier: str
    k1: np.ndarray  # [1/s]
    K2: np.ndarray  # [N m s/rad], diagonal: the torque -K2 e2
    kf: np.ndarray | None  # observer gain [1/s]; None = no observer
    observer_type: str
    disturbance: Disturbance
    compare_barriers: tuple[str, ...]
    resolved: dict[str, Any]
    warnings: tuple[str, ...] = field(default=())
    plant: PlantSpec | None = None  # None: the robot itself under the formula disturbance (Pinocchio)
    sensing: SensingSpec | None = None  # None: the controller reads the true state
    limits: JointLimits | None = None  # the asymmetric form lower(t) < q < upper(t) (else `bound`)
    actuators: Actuators | None = None  # effort limits and saturation (None: the law's torque is applied)
    compare_saturation: tuple[str, ...] = SATURATION_MODES
    raw: Mapping[str, Any] | None = field(default=None, repr=False, compare=False)
    base_dir: Path = field(default=Path("."), repr=False, compare=False)
    file: str = field(default="<scenario>", repr=False, compare=False)

    @property
    def n(self) -> int:
        return self.robot.n

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.robot.joint_names

    def make_controller(self, barrier: str | Barrier | None = None) -> BLFController:
        """The controller of this scenario, optionally with another barrier."""
        b = barrier if isinstance(barrier, Barrier) else make_barrier(barrier or self.barrier)
        return BLFController(self.k1, self.K2, b)

    def make_observer(self) -> Observer | None:
        return None if self.kf is None else OBSERVERS[self.observer_type](self.kf)

    def make_plant(self) -> Plant:
        """A new plant for one run: Pinocchio (robot or plant model, formula disturbance,
        friction at every RK4 stage) or MuJoCo (the plant model, friction as its damping and
        frictionloss)."""
        spec = self.plant
        if spec is None:
            return PinocchioPlant(self.robot, self.dt, self.disturbance)
        if spec.engine == "mujoco":
            from .mujoco_plant import MujocoPlant

            return MujocoPlant(spec.model, self.dt, friction=spec.friction, urdf_dynamics=spec.urdf_dynamics)
        return PinocchioPlant(spec.model, self.dt, self.disturbance, extra_torque=spec.friction)

    def make_sensing(self) -> Sensing | None:
        """A new measurement stage for one run (None: the controller reads the true state)."""
        s = self.sensing
        if s is None:
            return None
        return Sensing(self.n, noise_q=s.noise_q, noise_dq=s.noise_dq, delay_steps=s.delay_steps, seed=s.seed)

    def replace(self, overrides: Mapping[str, Any] | None = None, /, **top_level: Any) -> Scenario:
        """A new scenario from this one's input with dotted keys changed, validated as a file:
        `s.replace({"controller.K2": 40})`, `s.replace(duration=5.0)`; same warnings
        (emitted as BlfWarning), resolved values and errors as the edited file would give."""
        if self.raw is None:
            raise ScenarioError("this Scenario was not made by the loader; use load_scenario or scenario_from_dict",
                                file=self.file)
        changes = {**(overrides or {}), **top_level}
        scenario = _build(self.raw, base_dir=self.base_dir, file=self.file, overrides=changes)
        _emit(scenario.warnings)
        return scenario


# ====================================================================== entry points
def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read, validate and resolve a scenario file (relative paths are relative to it), with
    dotted-key `overrides` ({"controller.K2": 40}) applied before validation."""
    path = Path(path)
    scenario = _build(read_yaml(path), base_dir=path.parent, file=str(path), overrides=overrides)
    _emit(scenario.warnings)
    return scenario


def scenario_from_dict(data: Mapping[str, Any], *, base_dir: str | Path = ".", file: str = "<scenario>",
                       overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Validate and resolve a scenario given as a mapping (the parsed YAML), exactly as a file
    at `file` in folder `base_dir` would be; `overrides` as in `load_scenario`."""
    scenario = _build(data, base_dir=base_dir, file=file, overrides=overrides)
    _emit(scenario.warnings)
    return scenario


def _emit(messages: tuple[str, ...]) -> None:
    for message in messages:  # stacklevel 3: the caller of load_scenario / scenario_from_dict / replace
        _warnings.warn(message, BlfWarning, stacklevel=3)


def dump_resolved(scenario: Scenario) -> str:
    """The resolved scenario as YAML text (what the run actually used)."""
    return yaml.safe_dump(scenario.resolved, sort_keys=False, default_flow_style=None, width=100)


# ====================================================================== building
class _Build:
    """What the section builders share: the checked top level, and what they have built."""

    def __init__(self, data: Mapping[str, Any], base_dir: Path, file: str) -> None:
        self.ctx = Ctx(file)
        self.base_dir = base_dir
        self.top = SCENARIO.check(self.ctx, "", data)
        self.fields: dict[str, Any] = {}  # Scenario's fields
        self.resolved: dict[str, Any] = {}  # the resolved scenario, by top-level key
        self.warnings: list[str] = []
        # set by the builders, for the ones after them
        self.robot: RobotModel
        self.t: np.ndarray
        self.center: np.ndarray
        self.k_c: Sinusoid
        self.ref: Sinusoid
        self.x_d: np.ndarray  # x_d on the time grid, (steps + 1, n)
        self.kq: np.ndarray
        self.limits: JointLimits | None  # the asymmetric form (constraint.lower/upper/from_urdf), else None

    @property
    def names(self) -> tuple[str, ...]:
        return self.ctx.names

    def get(self, name: str, default: Any = NO_DEFAULT) -> Any:
        """A top-level key's checked value."""
        return SCENARIO.get(self.ctx, "", self.top, name, default)

    def section(self, name: str) -> dict[str, Any]:
        """A top-level section's checked mapping ({} when absent or null)."""
        value = self.top.get(name)
        return SCENARIO.key(name).type.check(self.ctx, name, {} if value is None else value)  # type: ignore[attr-defined]

    def warn(self, message: str) -> None:
        self.warnings.append(f"{self.ctx.file}: {message}")


def _build(data: Mapping[str, Any], *, base_dir: str | Path, file: str,
           overrides: Mapping[str, Any] | None) -> Scenario:
    raw = apply_overrides(data, overrides, file=file)
    b = _Build(raw, Path(base_dir), file)
    for builder in BUILDERS:
        builder(b)
    resolved = {k: b.resolved[k] for k in SCENARIO.by_name if k in b.resolved}
    return Scenario(**b.fields, path=Path(file) if file != "<scenario>" else None, resolved=resolved,
                    warnings=tuple(b.warnings), raw=raw, base_dir=Path(base_dir), file=file)


def _header(b: _Build) -> None:
    b.get("version")
    name = b.get("name", default=Path(b.ctx.file).stem)
    description = b.get("description")
    b.fields["name"] = name
    b.resolved.update(version=FORMAT_VERSION, name=name, description=description)


def _robot(b: _Build) -> None:
    r = b.section("robot")
    get = lambda key, default=NO_DEFAULT: ROBOT.get(b.ctx, "robot", r, key, default)  # noqa: E731
    package_dirs = get("package_dirs")
    dirs = [str((b.base_dir / p).resolve()) for p in package_dirs]
    for p, d in zip(package_dirs, dirs):
        if not Path(d).is_dir():
            raise b.ctx.error("robot.package_dirs", f"folder not found: {show(p)} (resolved to {d})")
    gravity = get("gravity", default=None)
    locked = get("locked_joints")
    if "urdf" in r:
        urdf = (b.base_dir / get("urdf", default=None)).resolve()
        if not urdf.is_file():
            raise b.ctx.error("robot.urdf", f"file not found: {show(r['urdf'])} (resolved to {urdf})")
        source: dict[str, Any] = {"urdf": str(urdf)}
    else:
        source = {"example": get("example")}
    key = f"robot.{next(iter(source))}"
    try:
        robot = load_robot(urdf=source.get("urdf"), example=source.get("example"), package_dirs=dirs,
                           locked_joints=locked, gravity=gravity)
    except ModelError as error:
        raise b.ctx.error(key if "locked" not in str(error) else "robot.locked_joints", str(error)) from None
    resolved = dict(source)
    if dirs:
        resolved["package_dirs"] = dirs
    if locked is not None:
        resolved["locked_joints"] = locked
    resolved["gravity"] = robot.gravity.tolist()
    b.robot, b.ctx.names = robot, robot.joint_names
    joints = b.get("joints")
    if joints is not None and joints != list(robot.joint_names):
        # a resolved scenario lists the joints it was made for: the model must still have them
        raise b.ctx.error("joints", f"the scenario was made for joints {show(joints)}, the robot has "
                                    f"{show(list(robot.joint_names), 300)}")
    b.fields["robot"] = robot
    b.resolved.update(robot=resolved, joints=list(robot.joint_names))
    b.warnings.extend(robot.warnings)


def _time(b: _Build) -> None:
    duration, dt, n = b.get("duration"), b.get("dt"), b.robot.n
    if dt > duration:
        raise b.ctx.error("dt", f"must not exceed duration = {duration:g}, got {show(dt)}")
    ratio = duration / dt
    if not ratio < 1e15:
        raise b.ctx.error("duration", f"duration / dt = {ratio:.3g} steps: far too many (a run keeps every step); "
                                      "shorten the run or raise dt")
    steps = round(ratio)
    if abs(steps * dt - duration) > 1e-9 * duration:
        raise b.ctx.error("dt", f"duration = {duration:g} s is not a whole number of steps of {dt:g} s "
                                f"(duration / dt = {ratio:.6g})")
    # the run keeps every step (9 signals per joint) and samples its signals ahead
    memory = (steps + 1) * n * 8 * (9 + 6 + 6) + (steps + 1) * 8
    if memory > MAX_RUN_BYTES:
        raise b.ctx.error("duration", f"{steps + 1} steps of {n} joints would need {memory / 1e9:.3g} GB of memory "
                                      f"(at most {MAX_RUN_BYTES / 1e9:g}): shorten the run or raise dt")
    b.t = np.arange(steps + 1) * dt
    b.fields.update(duration=duration, dt=dt)
    b.resolved.update(duration=duration, dt=dt)


def _constraint(b: _Build) -> None:
    """Centre and k_c; with from_urdf, from the URDF limits, joints without limits by hand."""
    c = b.section("constraint")
    get = lambda key, default=NO_DEFAULT: CONSTRAINT.get(b.ctx, "constraint", c, key, default)  # noqa: E731
    b.limits = None
    asymmetric = [k for k in ASYMMETRIC_KEYS if k in c]
    if asymmetric:
        _joint_limits(b, c, asymmetric)
        return
    lower = np.array([j.lower for j in b.robot.joints])
    upper = np.array([j.upper for j in b.robot.joints])
    if not get("from_urdf"):
        b.center = get("center", default=np.zeros(b.robot.n))
        b.k_c = get("k_c", default=math.inf)
        return
    limited = np.isfinite(lower) & np.isfinite(upper)
    with np.errstate(invalid="ignore"):
        b.center = get("center", default=np.where(limited, 0.5 * (lower + upper), 0.0))
        # |q - c| < k_c inside the URDF range: k_c = distance from c to the nearer limit - margin
        # (= (upper - lower)/2 - margin about the default centre); -inf: no limits, to be set by hand
        margin = get("margin")
        from_limits = np.where(limited, np.minimum(b.center - lower, upper - b.center) - margin, -np.inf)
    b.k_c = get("k_c", default=from_limits)
    offset = b.k_c.offset
    unlimited = [b.names[i] for i in np.flatnonzero(offset == -np.inf)]
    if unlimited:
        raise b.ctx.error("constraint.from_urdf", f"joints {show(unlimited)} have no finite URDF limits: give their "
                                                  f"range by hand, e.g. k_c: {{{unlimited[0]}: 1.0}} (and center)")
    bad = np.flatnonzero(~(offset > 0))
    if bad.size:
        i = int(bad[0])
        raise b.ctx.error("constraint.margin", f"margin {margin[i]} leaves no range for joint {b.names[i]} "
                                               f"about c = {b.center[i]:.6g} (limits [{lower[i]:.6g}, {upper[i]:.6g}])")


ASYMMETRIC_KEYS = ("lower", "upper", "limits")
SYMMETRIC_KEYS = ("k_c", "X1", "center", "from_urdf")


def _joint_limits(b: _Build, c: dict[str, Any], asymmetric: list[str]) -> None:
    """The asymmetric form (DESIGN.md section 6): lower(t) < q < upper(t), given or from the URDF."""
    get = lambda key, default=NO_DEFAULT: CONSTRAINT.get(b.ctx, "constraint", c, key, default)  # noqa: E731
    mixed = [k for k in SYMMETRIC_KEYS if k in c]
    if mixed:
        raise b.ctx.error(f"constraint.{mixed[0]}", f"the asymmetric form ({', '.join(asymmetric)}) excludes "
                                                    f"{', '.join(mixed)}: give lower/upper (or limits: urdf), or "
                                                    "the paper's k_c/X1/center")
    n = b.robot.n
    if "limits" in c:
        given = [k for k in ("lower", "upper") if k in c]
        if given:
            raise b.ctx.error(f"constraint.{given[0]}", "limits: urdf sets lower and upper from the URDF: "
                                                        "give one or the other")
        get("limits")
        margin = get("margin")
        lo = np.array([j.lower for j in b.robot.joints]) + margin
        up = np.array([j.upper for j in b.robot.joints]) - margin
        empty = np.flatnonzero(~(lo < up))
        if empty.size:
            i = int(empty[0])
            joint = b.robot.joints[i]
            raise b.ctx.error("constraint.margin", f"margin {margin[i]:.6g} leaves no range for joint {b.names[i]} "
                                                   f"(URDF limits [{joint.lower:.6g}, {joint.upper:.6g}])")
        try:
            limits = JointLimits.from_urdf(b.robot.joints, margin)
        except ValueError as error:
            raise b.ctx.error("constraint.margin", str(error)) from None
    else:
        limits = JointLimits(get("lower", default=-math.inf), get("upper", default=math.inf))
    lower, upper = _sides(limits)
    lo, up = lower.offset, upper.offset
    both = np.isfinite(lo) & np.isfinite(up)
    with np.errstate(invalid="ignore"):
        b.center = np.where(both, 0.5 * (lo + up), np.where(np.isfinite(lo), lo, np.where(np.isfinite(up), up, 0.0)))
    b.k_c = Sinusoid.constant(math.inf, n)
    b.limits = limits


def _reference(b: _Build) -> None:
    b.ref = b.get("reference", default=b.center)  # the offset defaults to the centre
    b.x_d = b.ref.sample(b.t).value
    b.fields["reference"] = b.ref
    b.resolved["reference"] = _sinusoid_dict(b.ref)


def _bound(b: _Build) -> None:
    """X1 (Assumption 4), k_q = k_c - X1 > 0 on the grid, the reference inside the URDF limits."""
    t, x_d, center, names = b.t, b.x_d, b.center, b.names
    if b.limits is not None:
        _check_reference_urdf(b)
        b.fields.update(bound=Bound(b.k_c, np.zeros(b.robot.n), center), limits=b.limits)
        lower, upper = _sides(b.limits)
        b.resolved["constraint"] = {"lower": _sinusoid_dict(lower), "upper": _sinusoid_dict(upper)}
        return
    # default X1: the tightest bound that holds for all t, |offset - center| + |amplitude|
    X1 = CONSTRAINT.get(b.ctx, "constraint", b.section("constraint"), "X1",
                        default=np.abs(b.ref.offset - center) + np.abs(b.ref.amplitude))
    deviation = np.max(np.abs(x_d - center), axis=0)
    over = deviation - X1
    if np.any(over > _ASSUMPTION4_TOL):
        i = int(np.argmax(over))
        k = int(np.argmax(np.abs(x_d[:, i] - center[i])))
        raise b.ctx.error("constraint.X1", f"|x_d - center| reaches {deviation[i]:.6g} > X1 = {X1[i]:.6g} for joint "
                                           f"{names[i]} at t = {t[k]:.6g} s (Assumption 4 needs |x_d| <= X1)")
    bound = Bound(b.k_c, X1, center)
    b.kq = bound.sample_kq(t)[0]
    if np.any(~(b.kq > 0)):
        rows, cols = np.nonzero(~(b.kq > 0))
        k, i = int(rows[0]), int(cols[0])
        raise b.ctx.error("constraint.k_c", f"k_q = k_c - X1 = {b.kq[k, i]:.6g} <= 0 for joint {names[i]} at "
                                            f"t = {t[k]:.6g} s (k_c = {b.kq[k, i] + X1[i]:.6g}, X1 = {X1[i]:.6g})")
    _check_reference_urdf(b)
    b.fields["bound"] = bound
    b.resolved["constraint"] = {"k_c": _sinusoid_dict(b.k_c), "X1": X1.tolist(), "center": center.tolist()}


def _check_reference_urdf(b: _Build) -> None:
    for i, joint in enumerate(b.robot.joints):
        lo, hi = b.x_d[:, i].min(), b.x_d[:, i].max()
        if lo < joint.lower or hi > joint.upper:
            raise b.ctx.error("reference", f"x_d of joint {b.names[i]} spans [{lo:.6g}, {hi:.6g}], outside its "
                                           f"URDF limits [{joint.lower:.6g}, {joint.upper:.6g}]")


def _initial(b: _Build) -> None:
    i = b.section("initial")
    q0 = INITIAL.get(b.ctx, "initial", i, "q", default=b.x_d[0])
    dq0 = INITIAL.get(b.ctx, "initial", i, "dq")
    e0 = np.abs(q0 - b.x_d[0])
    if b.limits is not None:  # lower < q(0) < upper and lower < x_d < upper on the whole grid
        violation = b.limits.check(b.t, b.ref.sample(b.t), q0)
        if violation is not None:
            key = "initial.q" if violation.what == "initial position" else "reference"
            raise b.ctx.error(key, violation.describe(b.names))
    elif np.any(e0 >= b.kq[0]):
        j = int(np.argmax(e0 - b.kq[0]))
        raise b.ctx.error("initial.q", f"|e1(0)| = |q0 - x_d(0)| = {e0[j]:.6g} >= k_q(0) = {b.kq[0, j]:.6g} for joint "
                                       f"{b.names[j]} (q0 = {q0[j]:.6g}, x_d(0) = {b.x_d[0, j]:.6g}); "
                                       "the barrier needs |e1(0)| < k_q(0)")
    b.fields.update(q0=q0, dq0=dq0)
    b.resolved["initial"] = {"q": q0.tolist(), "dq": dq0.tolist()}


def _controller(b: _Build) -> None:
    c = b.section("controller")
    get = lambda key: CONTROLLER.get(b.ctx, "controller", c, key)  # noqa: E731
    barrier, k1, K2 = get("barrier"), get("k1"), get("K2")
    if isinstance(K2, dict):
        # K2_j = w / (M0(q0)^-1)_jj: w [1/s] times joint j's effective inertia, so that every
        # diagonal entry of dt M0^-1 K2 is dt w and its largest eigenvalue at most n dt w
        K2 = K2["scale_by_inertia"] / _inverse_diagonal(b.robot, b.fields["q0"])
    if np.any(K2 <= 0.5):
        low = ", ".join(f"{b.names[i]} = {K2[i]:.3g}" for i in np.flatnonzero(K2 <= 0.5))
        b.warn(f"controller.K2: eq. 37 needs K2 > 1/2 per joint for its stability proof; {low}")
    b.fields.update(barrier=barrier, k1=k1, K2=K2)
    b.resolved["controller"] = {"barrier": barrier, "k1": k1.tolist(), "K2": K2.tolist()}


def _observer(b: _Build) -> None:
    kf, observer_type = None, "nonlinear"
    if b.top.get("observer") is not None:
        o = b.section("observer")
        observer_type = OBSERVER.get(b.ctx, "observer", o, "type")
        kf = OBSERVER.get(b.ctx, "observer", o, "kf")
        if np.any(kf <= 0.5):
            b.warn(f"observer.kf = {kf.tolist()}: eq. 37 needs kf > 1/2 per joint; stability is not guaranteed")
    b.fields.update(kf=kf, observer_type=observer_type)
    b.resolved["observer"] = None if kf is None else {"type": observer_type, "kf": kf.tolist()}


def _inertia_scale_below(b: _Build, safe: float) -> tuple[float, float]:
    """(w, ratio at w = 1) for the K2: {scale_by_inertia: w} suggestion: with K2 = w / diag(M0^-1)
    the sampled-data ratio is linear in w, so w = 0.9 safe / ratio(w = 1) (rounded down) passes."""
    q0, dt = b.fields["q0"], b.fields["dt"]
    per_w = sampled_data_ratio(b.robot, q0, 1.0 / _inverse_diagonal(b.robot, q0), dt)[0]
    return _round_down(0.9 * safe / per_w), per_w


def _sampled_data(b: _Build) -> None:
    """Warn when the zero-order-hold velocity loop is near divergence; suggest a K2 that is not."""
    q0, K2, dt = b.fields["q0"], b.fields["K2"], b.fields["dt"]
    rho, lam = sampled_data_ratio(b.robot, q0, K2, dt)
    safe = SAMPLED_DATA_SAFE_FRACTION * SAMPLED_DATA_LIMIT
    if rho > safe:
        w, per_w = _inertia_scale_below(b, safe)
        b.warn(f"controller.K2 = {K2.tolist()} with dt = {dt:.6g} s: the zero-order-hold velocity error evolves "
               f"as e2[k+1] = (I - dt M0^-1 K2) e2[k], whose largest eigenvalue of dt M0^-1 K2 at q0 is {rho:.3g} "
               f"(dt K2 / lambda_min(M0(q0)) for a scalar K2; lambda_min = {lam:.4g} kg m^2); it diverges above "
               f"{SAMPLED_DATA_LIMIT:g}: use K2: {{scale_by_inertia: {w:g}}} (which gives {w * per_w:.3g} here), "
               "lower K2 on the light joints, or lower dt")


def _disturbance(b: _Build) -> None:
    d = b.section("disturbance")
    parts = {k: DISTURBANCE.get(b.ctx, "disturbance", d, k, default=None) for k in DISTURBANCE.by_name}
    parts = {k: v for k, v in parts.items() if v is not None}
    b.fields["disturbance"] = Disturbance(**parts)
    b.resolved["disturbance"] = {k: _sinusoid_dict(v) for k, v in parts.items()}


_MODEL_KEYS = ("urdf", "example", "package_dirs", "locked_joints", "payload", "armature")


def _plant(b: _Build) -> None:
    """The plant: engine, arm (plant_model of the robot, another URDF or example) and friction."""
    b.fields["plant"] = b.resolved["plant"] = None
    if b.top.get("plant") is None:
        return
    p = b.section("plant")
    get = lambda key, default=NO_DEFAULT: PLANT.get(b.ctx, "plant", p, key, default)  # noqa: E731
    engine = get("engine")
    resolved: dict[str, Any] = {"engine": engine}
    if "urdf" in p and "example" in p:
        raise b.ctx.error("plant", f"give at most one of urdf or example, got {show(p)}")
    package_dirs = get("package_dirs")
    dirs = [str((b.base_dir / d).resolve()) for d in package_dirs]
    for d, full in zip(package_dirs, dirs):
        if not Path(full).is_dir():
            raise b.ctx.error("plant.package_dirs", f"folder not found: {show(d)} (resolved to {full})")
    urdf = example = None
    if "urdf" in p:
        urdf = (b.base_dir / get("urdf", default=None)).resolve()
        if not urdf.is_file():
            raise b.ctx.error("plant.urdf", f"file not found: {show(p['urdf'])} (resolved to {urdf})")
        resolved["urdf"] = str(urdf)
    elif "example" in p:
        example = resolved["example"] = get("example", default=None)
    if dirs:
        resolved["package_dirs"] = dirs
    locked = get("locked_joints", default=None)
    if locked is not None:
        resolved["locked_joints"] = locked
    scale = get("scale")["mass"]
    if scale:
        resolved["scale"] = {"mass": scale}
    payload = get("payload", default=None)
    payloads = [] if payload is None else [payload] if isinstance(payload, dict) else payload
    if payloads:
        resolved["payload"] = [{k: v for k, v in x.items()} for x in payloads]
    armature = get("armature") if "armature" in p else None
    if armature is not None:
        resolved["armature"] = armature.tolist()
    model = b.robot
    if scale or any(p.get(k) is not None for k in _MODEL_KEYS):
        try:
            mismatch = Mismatch(mass_scale=scale, armature=armature,
                                payloads=tuple(Payload(x["link"], x["mass"], tuple(x["com"]), tuple(x["inertia"]))
                                               for x in payloads))
            model = plant_model(b.robot, mismatch, urdf=urdf, example=example, package_dirs=dirs,
                                locked_joints=locked)
        except ModelError as error:
            text = str(error)
            key = next((f"plant.{k}" for k, word in (("scale.mass", "scale.mass"), ("payload", "payload"),
                                                     ("locked_joints", "lock"), ("armature", "armature"))
                        if word in text), "plant.urdf" if urdf else "plant.example" if example else "plant")
            raise b.ctx.error(key, text) from None
        b.warnings.extend(w for w in model.warnings if w not in b.robot.warnings)
    friction = None
    if p.get("friction") is not None:
        fr = get("friction", default=None)
        friction = Friction(fr["viscous"], fr["coulomb"], v_eps=fr["v_eps"], n=b.robot.n)
        resolved["friction"] = {"viscous": friction.viscous.tolist(), "coulomb": friction.coulomb.tolist(),
                                "v_eps": friction.v_eps}
    urdf_dynamics = get("urdf_dynamics")
    d = b.fields["disturbance"]
    if engine == "mujoco":
        resolved["urdf_dynamics"] = urdf_dynamics
        given = [k for k in ("M0", "C0", "torque") if getattr(d, k) is not None]
        if given:
            raise b.ctx.error(f"disturbance.{given[0]}", "a formula disturbance cannot act on the MuJoCo plant "
                                                         "(it would have to run inside MuJoCo's RK4 stages): remove "
                                                         "disturbance, or use plant.engine: pinocchio")
        from .mujoco_plant import MujocoPlant

        try:  # compiled once here so that a missing extra or a URDF MuJoCo refuses fails before the run
            MujocoPlant(model, b.fields["dt"], friction=friction, urdf_dynamics=urdf_dynamics)
        except MissingExtra as error:
            raise MissingExtra(error.feature, error.package, error.extra, file=b.ctx.file, key="plant.engine") \
                from None
        except ModelError as error:
            raise b.ctx.error("plant", str(error)) from None
    elif friction is not None:
        _check_friction_step(b, model, friction)
    b.fields["plant"] = PlantSpec(engine, model, friction, urdf_dynamics)
    b.resolved["plant"] = resolved


def _check_friction_step(b: _Build, model: RobotModel, friction: Friction) -> None:
    """Warn when the tanh Coulomb slope c / v_eps makes explicit RK4 at dt nearly unstable."""
    dt, lam = b.fields["dt"], float(np.linalg.eigvalsh(model.mass_matrix(b.fields["q0"]))[0])
    ratio = dt * float(friction.max_slope.max()) / lam
    if ratio > SAMPLED_DATA_SAFE_FRACTION * RK4_STIFF_LIMIT:
        b.warn(f"plant.friction: the friction's slope at rest, viscous + coulomb / v_eps = "
               f"{friction.max_slope.max():.4g} N m s/rad, gives dt slope / lambda_min(M) = {ratio:.3g} with "
               f"lambda_min = {lam:.4g} kg m^2; the plant's RK4 diverges above {RK4_STIFF_LIMIT}: raise "
               "plant.friction.v_eps or lower dt")


def _sensing(b: _Build) -> None:
    b.fields["sensing"] = b.resolved["sensing"] = None
    if b.top.get("sensing") is None:
        return
    s = b.section("sensing")
    get = lambda key: SENSING.get(b.ctx, "sensing", s, key)  # noqa: E731
    noise, whole = get("noise"), {}
    for key in ("delay_steps", "seed"):
        value = get(key)
        if value != int(value) or value > 2**62:
            raise b.ctx.error(f"sensing.{key}", f"must be a whole number >= 0, got {show(s[key])}")
        whole[key] = int(value)
    steps = len(b.t) - 1
    if whole["delay_steps"] > steps:
        raise b.ctx.error("sensing.delay_steps", f"{whole['delay_steps']} steps is longer than the run "
                                                 f"({steps} steps)")
    if whole["delay_steps"]:
        _check_delay(b, whole["delay_steps"])
    b.fields["sensing"] = SensingSpec(noise["q"], noise["dq"], **whole)
    b.resolved["sensing"] = {"noise": {"q": noise["q"].tolist(), "dq": noise["dq"].tolist()}, **whole}


def delayed_sampled_data_limit(delay_steps: int) -> float:
    """The largest eigenvalue of dt M0^-1 K2 for which e2[k+1] = e2[k] - dt M0^-1 K2 e2[k-d]
    is stable: z^(d+1) - z^d + rho = 0 has its roots inside the unit circle for
    rho < 2 sin(pi / (2 (2d + 1))): 2 (no delay), 1 (d = 1), 0.618 (d = 2), 0.445 (d = 3)."""
    return 2.0 * math.sin(math.pi / (2 * (2 * delay_steps + 1)))


def _check_delay(b: _Build, delay: int) -> None:
    """Warn when the measurement delay makes the zero-order-hold velocity loop near divergence."""
    q0, K2, dt = b.fields["q0"], b.fields["K2"], b.fields["dt"]
    rho = sampled_data_ratio(b.robot, q0, K2, dt)[0]
    limit = delayed_sampled_data_limit(delay)
    safe = SAMPLED_DATA_SAFE_FRACTION * limit
    if rho > safe:
        w = _inertia_scale_below(b, safe)[0]
        b.warn(f"sensing.delay_steps = {delay}: with the state measured {delay} steps late the zero-order-hold "
               f"velocity error evolves as e2[k+1] = e2[k] - dt M0^-1 K2 e2[k-{delay}], which diverges when the "
               f"largest eigenvalue of dt M0^-1 K2 exceeds 2 sin(pi / {2 * (2 * delay + 1)}) = {limit:.3g}; it is "
               f"{rho:.3g} at q0 with controller.K2 = {K2.tolist()}: use K2: {{scale_by_inertia: {w:g}}}, lower "
               "K2 or lower the delay")


def _actuators(b: _Build) -> None:
    """Effort limits [N m] and what the plant receives (docs/saturation.md)."""
    if b.top.get("actuators") is None:
        b.fields["actuators"] = None
        b.resolved["actuators"] = None  # no limit: the law's torque is applied
        return
    a = b.section("actuators")
    get = lambda key: ACTUATORS.get(b.ctx, "actuators", a, key)  # noqa: E731
    effort, saturation, compensation = get("effort"), get("saturation"), get("compensation")
    if isinstance(effort, str):  # urdf
        effort = np.array([j.effort for j in b.robot.joints], dtype=float)
        none = [b.names[i] for i in np.flatnonzero(~np.isfinite(effort))]
        if none and saturation != "none":
            b.warn(f"actuators.effort: urdf: joints {show(none)} have no effort limit in the URDF; "
                   "their torque is not clipped")
    if compensation != "none" and saturation == "none":
        raise b.ctx.error("actuators.compensation", f"{compensation} compensates a clipped torque: it needs "
                                                    "saturation: clip")
    K_xi = get("K_xi") if compensation == "auxiliary" else None
    if K_xi is not None:
        # the correction (K2 - M0 K_xi) xi lowers the command while M0 K_xi < K2 (docs/saturation.md)
        M = b.robot.mass_matrix(b.fields["q0"])
        over = np.flatnonzero(np.diag(M) * K_xi >= b.fields["K2"])
        if over.size:
            i = int(over[0])
            b.warn(f"actuators.K_xi = {K_xi[i]:g} for joint {b.names[i]}: M0_jj(q0) K_xi = {M[i, i] * K_xi[i]:.3g} "
                   f">= K2 = {b.fields['K2'][i]:.3g}; the compensation then raises the command (choose "
                   "M0 K_xi < K2)")
    b.fields["actuators"] = Actuators(effort, saturation, compensation, K_xi)
    resolved: dict[str, Any] = {"effort": effort.tolist(), "saturation": saturation, "compensation": compensation}
    if K_xi is not None:
        resolved["K_xi"] = K_xi.tolist()
    b.resolved["actuators"] = resolved


def _compare(b: _Build) -> None:
    c = b.section("compare")
    barriers = COMPARE.get(b.ctx, "compare", c, "barriers", default=list(BARRIERS))
    saturation = COMPARE.get(b.ctx, "compare", c, "saturation", default=list(SATURATION_MODES))
    if len(set(saturation)) != len(saturation):
        raise b.ctx.error("compare.saturation", f"expected distinct names, got {show(saturation)}")
    b.fields["compare_barriers"] = tuple(barriers)
    b.fields["compare_saturation"] = tuple(saturation)
    b.resolved["compare"] = {"barriers": list(barriers)}
    if "saturation" in c:
        b.resolved["compare"]["saturation"] = list(saturation)


BUILDERS: tuple[Callable[[_Build], None], ...] = (
    _header, _robot, _time, _constraint, _reference, _bound, _initial, _controller, _observer, _sampled_data,
    _disturbance, _actuators, _plant, _sensing, _compare,
)


# ====================================================================== helpers
def sampled_data_ratio(robot: RobotModel, q: np.ndarray, K2: np.ndarray, dt: float) -> tuple[float, float]:
    """Largest eigenvalue of dt M0(q)^-1 K2 (K2 diagonal) and lambda_min(M0(q)).

    With a zero-order hold the velocity-error loop is e2[k+1] = (I - dt M0^-1 K2) e2[k]: it
    diverges when this exceeds 2. For a scalar K2 it is dt K2 / lambda_min(M0).
    """
    M = robot.mass_matrix(q)
    root = np.sqrt(K2)
    S = dt * root[:, None] * np.linalg.inv(M) * root[None, :]
    return float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1]), float(np.linalg.eigvalsh(M)[0])


def _inverse_diagonal(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(M0(q)^-1)_jj [1/(kg m^2)]: 1 over joint j's effective inertia (K2 = w / this)."""
    return np.diag(np.linalg.inv(robot.mass_matrix(q)))


def _round_down(x: float) -> float:
    """x rounded down to two significant digits (a gain a person would type)."""
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.floor(x / step) * step


def _sides(limits: JointLimits) -> tuple[Sinusoid, Sinusoid]:
    """lower, upper of the loader's limits: Sinusoids (the file's, or constant from the URDF)."""
    lower, upper = limits.lower, limits.upper
    assert isinstance(lower, Sinusoid) and isinstance(upper, Sinusoid)
    return lower, upper


def _sinusoid_dict(s: Sinusoid) -> dict[str, list[float]]:
    return {"offset": s.offset.tolist(), "amplitude": s.amplitude.tolist(),
            "frequency": s.frequency.tolist(), "phase": s.phase.tolist()}
