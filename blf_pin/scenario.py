"""Scenario files: YAML -> validated, resolved configuration. Nothing else reads files.

A scenario is read with yaml.safe_load, every key is checked (unknown keys are rejected
with the closest known one suggested), every per-joint value is resolved to one entry per
joint, and the run's feasibility (Theorem 2 / Assumption 4) is checked on the simulation's
time grid before anything runs. Every problem raises ScenarioError with one line naming the
file, the key and the value; problems that do not prevent a run become `warnings`.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .barrier import BARRIERS, Barrier, make_barrier
from .controller import BLFController
from .exceptions import ModelError, ScenarioError
from .model import RobotModel, load_robot
from .observer import OBSERVERS, Observer
from .signals import Bound, Disturbance, Sinusoid

FORMAT_VERSION = 1

_TOP = {"version", "name", "description", "robot", "joints", "duration", "dt", "initial", "reference",
        "constraint", "controller", "observer", "disturbance", "compare"}
_ROBOT = {"urdf", "example", "package_dirs", "locked_joints", "gravity"}
_SIGNAL = {"offset", "amplitude", "frequency", "phase"}
_INITIAL = {"q", "dq"}
_CONSTRAINT = {"k_c", "X1", "center", "from_urdf", "margin"}
_CONTROLLER = {"barrier", "k1", "K2"}
_OBSERVER = {"type", "kf"}
_DISTURBANCE = {"M0", "C0", "torque"}
_COMPARE = {"barriers"}

# |x_d - c| may exceed X1 by rounding only; |e1(0)| < k_q(0) is strict.
_ASSUMPTION4_TOL = 1e-12
# Sampled-data check (issue 4): the ZOH velocity loop diverges at dt K2 / lambda_min(M0) = 2.
SAMPLED_DATA_LIMIT = 2.0
SAMPLED_DATA_SAFE_FRACTION = 0.75
# Memory a run may take for its log and its sampled signals [bytes].
MAX_RUN_BYTES = 6e9


class _SafeLoader(yaml.SafeLoader):
    """yaml.SafeLoader that also reads 1e8 and 1.0e8 as floats (YAML 1.2), not strings."""


_SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: everything a run needs, resolved to n joints (model order)."""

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


# ====================================================================== reading helpers
class _Ctx:
    """File name and joint names for messages and per-joint resolution."""

    def __init__(self, file: str, names: tuple[str, ...] = ()) -> None:
        self.file = file
        self.names = names

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(message, file=self.file, key=key)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _mapping(ctx: _Ctx, key: str, value: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error(key, f"expected a mapping with keys {sorted(allowed)}, got {_show(value)}")
    for k in value:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), sorted(allowed), n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else f"; known keys: {', '.join(sorted(allowed))}"
            where = f"{key}.{k}" if key else str(k)
            raise ctx.error(where, f"unknown key{hint}")
    return dict(value)


def _choice(ctx: _Ctx, key: str, value: Any, known: Mapping[str, Any], what: str) -> str:
    """One of the names in `known`, with the closest one suggested."""
    if not isinstance(value, str) or value not in known:
        close = difflib.get_close_matches(str(value), list(known), n=1, cutoff=0.4) if isinstance(value, str) else []
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ctx.error(key, f"unknown {what} {_show(value)}; {hint}known: {', '.join(known)}")
    return value


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(ctx: _Ctx, key: str, value: Any, *, positive: bool = False, finite: bool = True,
            nonnegative: bool = False) -> float:
    if not _is_number(value):
        raise ctx.error(key, f"expected a number, got {_show(value)}")
    x = float(value)
    if math.isnan(x) or (finite and not math.isfinite(x)):
        raise ctx.error(key, f"must be finite, got {_show(value)}")
    if positive and not x > 0:
        raise ctx.error(key, f"must be > 0, got {_show(value)}")
    if nonnegative and not x >= 0:
        raise ctx.error(key, f"must be >= 0, got {_show(value)}")
    return x


def _vector(ctx: _Ctx, key: str, value: Any, *, default: float | None = None,
            defaults: np.ndarray | None = None, positive: bool = False, finite: bool = True) -> np.ndarray:
    """A per-joint value: a scalar (every joint), a list (model order) or a map joint -> value."""
    n = len(ctx.names)
    if _is_number(value):
        items = [value] * n
    elif isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ctx.error(key, f"expected {n} values (one per joint: {', '.join(ctx.names)}), "
                                 f"got {len(value)}: {_show(value)}")
        items = list(value)
    elif isinstance(value, Mapping):
        unknown = [k for k in value if k not in ctx.names]
        if unknown:
            close = difflib.get_close_matches(str(unknown[0]), ctx.names, n=1, cutoff=0.5)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ctx.error(f"{key}.{unknown[0]}", f"unknown joint; {hint}joints are: {', '.join(ctx.names)}")
        base = defaults if defaults is not None else (np.full(n, default) if default is not None else None)
        missing = [name for name in ctx.names if name not in value]
        if missing and base is None:
            raise ctx.error(key, f"missing joints {missing}: give every joint, or a scalar or a list")
        items = [value[name] if name in value else base[i] for i, name in enumerate(ctx.names)]  # type: ignore[index]
    else:
        raise ctx.error(key, f"expected a number, a list of {n} numbers or a map joint -> number, "
                             f"got {_show(value)}")
    out = np.empty(n)
    for i, x in enumerate(items):
        sub = f"{key}[{i}]" if isinstance(value, (list, tuple)) else (
            f"{key}.{ctx.names[i]}" if isinstance(value, Mapping) else key)
        out[i] = _number(ctx, sub, x, positive=positive, finite=finite)
    return out


def _sinusoid(ctx: _Ctx, key: str, value: Any, *, offset_default: np.ndarray | float = 0.0,
              finite_offset: bool = True, positive_offset: bool = False) -> Sinusoid:
    """A signal: a number/list/map (a constant) or {offset, amplitude, frequency, phase}."""
    n = len(ctx.names)
    by_joint = isinstance(value, Mapping) and bool(value) and all(k in ctx.names for k in value)
    if not isinstance(value, Mapping) or by_joint:
        # a constant: a number, a list, or a map joint name -> number
        off = _vector(ctx, key, value, finite=finite_offset, positive=positive_offset)
        return Sinusoid.constant(off, n)
    d = _mapping(ctx, key, value, _SIGNAL)
    off_default = np.broadcast_to(np.asarray(offset_default, dtype=float), (n,))
    offset = _vector(ctx, f"{key}.offset", d["offset"], defaults=off_default, finite=finite_offset,
                     positive=positive_offset) if "offset" in d else off_default.copy()
    amplitude = _vector(ctx, f"{key}.amplitude", d.get("amplitude", 0.0), default=0.0)
    frequency = _vector(ctx, f"{key}.frequency", d.get("frequency", 0.0), default=0.0)
    phase = _vector(ctx, f"{key}.phase", d.get("phase", 0.0), default=0.0)
    return Sinusoid(offset, amplitude, frequency, phase)


def _sinusoid_dict(s: Sinusoid) -> dict[str, list[float]]:
    return {"offset": s.offset.tolist(), "amplitude": s.amplitude.tolist(),
            "frequency": s.frequency.tolist(), "phase": s.phase.tolist()}


# ====================================================================== loading
def read_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a scenario file with the safe loader; errors name the file and the line."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("file not found", file=file) from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"cannot read the file: {error}", file=file) from None
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.constructor.ConstructorError as error:
        line = f"line {error.problem_mark.line + 1}: " if error.problem_mark else ""
        tag = str(error.problem).split("'")[1] if "'" in str(error.problem) else str(error.problem)
        raise ScenarioError(f"{line}YAML tag {tag!r} is not allowed (scenarios are read with a safe "
                            "loader: plain mappings, lists, numbers and strings only)", file=file) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ScenarioError(f"{line}malformed YAML: {problem}", file=file) from None
    if not isinstance(data, Mapping):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {_show(data)}", file=file)
    return dict(data)


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and resolve a scenario file (relative paths are relative to it)."""
    path = Path(path)
    return scenario_from_dict(read_yaml(path), base_dir=path.parent, file=str(path))


def scenario_from_dict(data: Mapping[str, Any], *, base_dir: str | Path = ".", file: str = "<scenario>") -> Scenario:
    """Validate and resolve a scenario given as a mapping (the parsed YAML)."""
    ctx = _Ctx(file)
    top = _mapping(ctx, "", data, _TOP)
    version = top.get("version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise ctx.error("version", f"this blf-pin reads scenario format {FORMAT_VERSION}, got {_show(version)}")
    for key in ("robot", "reference", "controller"):
        if key not in top:
            raise ctx.error(key, "missing (required)")
    name = top.get("name", Path(file).stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\") or name.startswith("."):
        raise ctx.error("name", f"expected a plain name (letters, digits, '_' or '-'), got {_show(name)}")

    description = top.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("description", f"expected text, got {_show(description)}")
    robot, robot_resolved = _robot(ctx, top["robot"], Path(base_dir))
    ctx.names = robot.joint_names
    n = robot.n
    if "joints" in top and top["joints"] != list(robot.joint_names):
        # a resolved scenario lists the joints it was made for: the model must still have them
        raise ctx.error("joints", f"the scenario was made for joints {_show(top['joints'])}, the robot has "
                                  f"{list(robot.joint_names)}")
    warnings: list[str] = list(robot.warnings)

    duration = _number(ctx, "duration", top.get("duration", 20.0), positive=True)
    dt = _number(ctx, "dt", top.get("dt", 1e-3), positive=True)
    if dt > duration:
        raise ctx.error("dt", f"must not exceed duration = {duration}, got {_show(dt)}")
    steps = round(duration / dt)
    if abs(steps * dt - duration) > 1e-9 * duration:
        raise ctx.error("dt", f"duration = {duration:g} s is not a whole number of steps of {dt:g} s "
                              f"(duration / dt = {duration / dt:.6g})")
    # the run keeps every step (9 signals per joint) and samples its signals ahead
    memory = (steps + 1) * n * 8 * (9 + 6 + 6) + (steps + 1) * 8
    if memory > MAX_RUN_BYTES:
        raise ctx.error("duration", f"{steps + 1} steps of {n} joints would need {memory / 1e9:.3g} GB of memory "
                                    f"(at most {MAX_RUN_BYTES / 1e9:g}): shorten the run or raise dt")

    # ---- constraint first: the centre is the reference offset's default
    cons = _mapping(ctx, "constraint", top.get("constraint", {"k_c": math.inf}), _CONSTRAINT)
    from_urdf = cons.get("from_urdf", False)
    if not isinstance(from_urdf, bool):
        raise ctx.error("constraint.from_urdf", f"expected true or false, got {_show(from_urdf)}")
    lower = np.array([j.lower for j in robot.joints])
    upper = np.array([j.upper for j in robot.joints])
    if from_urdf:
        if "k_c" in cons:
            raise ctx.error("constraint.k_c", "give either k_c or from_urdf: true, not both")
        unlimited = [robot.joint_names[i] for i in range(n) if not (np.isfinite(lower[i]) and np.isfinite(upper[i]))]
        if unlimited:
            raise ctx.error("constraint.from_urdf", f"joints {unlimited} have no finite URDF limits")
        margin = _vector(ctx, "constraint.margin", cons.get("margin", 0.0), default=0.0)
        center_default = 0.5 * (lower + upper)
    else:
        if "margin" in cons:
            raise ctx.error("constraint.margin", "margin goes with from_urdf: true")
        center_default = np.zeros(n)
    center = _vector(ctx, "constraint.center", cons["center"], defaults=center_default) \
        if "center" in cons else center_default
    if from_urdf:
        # |q - c| < k_c inside the URDF range: k_c = distance from c to the nearer limit - margin
        # (= (upper - lower)/2 - margin about the default centre)
        kc_value = np.minimum(center - lower, upper - center) - margin
        bad = np.flatnonzero(kc_value <= 0)
        if bad.size:
            i = int(bad[0])
            raise ctx.error("constraint.margin", f"margin {margin[i]} leaves no range for joint {robot.joint_names[i]} "
                                                 f"about c = {center[i]:.6g} (limits [{lower[i]:.6g}, {upper[i]:.6g}])")
        k_c = Sinusoid.constant(kc_value, n)
    else:
        k_c = _sinusoid(ctx, "constraint.k_c", cons.get("k_c", math.inf), finite_offset=False, positive_offset=True)

    ref = _sinusoid(ctx, "reference", top["reference"], offset_default=center)
    t = np.arange(steps + 1) * dt
    ref_s = ref.sample(t)
    deviation = np.max(np.abs(ref_s.value - center), axis=0)
    # default X1: the tightest bound that holds for all t, |offset - center| + |amplitude|
    X1 = _vector(ctx, "constraint.X1", cons["X1"], finite=True) if "X1" in cons else \
        np.abs(ref.offset - center) + np.abs(ref.amplitude)
    if np.any(X1 < 0):
        i = int(np.argmax(X1 < 0))
        raise ctx.error("constraint.X1", f"must be >= 0, got {X1[i]} for joint {ctx.names[i]}")
    over = deviation - X1
    if np.any(over > _ASSUMPTION4_TOL):
        i = int(np.argmax(over))
        k = int(np.argmax(np.abs(ref_s.value[:, i] - center[i])))
        raise ctx.error("constraint.X1", f"|x_d - center| reaches {deviation[i]:.6g} > X1 = {X1[i]:.6g} for joint "
                                         f"{ctx.names[i]} at t = {t[k]:.6g} s (Assumption 4 needs |x_d| <= X1)")
    bound = Bound(k_c, X1, center)
    kq = bound.sample_kq(t)[0]
    if np.any(~(kq > 0)):
        rows, cols = np.nonzero(~(kq > 0))
        k, i = int(rows[0]), int(cols[0])
        raise ctx.error("constraint.k_c", f"k_q = k_c - X1 = {kq[k, i]:.6g} <= 0 for joint {ctx.names[i]} at "
                                          f"t = {t[k]:.6g} s (k_c = {kq[k, i] + X1[i]:.6g}, X1 = {X1[i]:.6g})")
    # joint limits: the reference must stay inside the URDF range
    for i in range(n):
        lo, hi = ref_s.value[:, i].min(), ref_s.value[:, i].max()
        if lo < lower[i] or hi > upper[i]:
            raise ctx.error("reference", f"x_d of joint {ctx.names[i]} spans [{lo:.6g}, {hi:.6g}], outside its "
                                         f"URDF limits [{lower[i]:.6g}, {upper[i]:.6g}]")

    # ---- initial state
    init = _mapping(ctx, "initial", top.get("initial") or {}, _INITIAL)
    q0 = _vector(ctx, "initial.q", init["q"], defaults=ref_s.value[0]) if "q" in init else ref_s.value[0].copy()
    dq0 = _vector(ctx, "initial.dq", init.get("dq", 0.0), default=0.0)
    e0 = np.abs(q0 - ref_s.value[0])
    if np.any(e0 >= kq[0]):
        i = int(np.argmax(e0 - kq[0]))
        raise ctx.error("initial.q", f"|e1(0)| = |q0 - x_d(0)| = {e0[i]:.6g} >= k_q(0) = {kq[0, i]:.6g} for joint "
                                     f"{ctx.names[i]} (q0 = {q0[i]:.6g}, x_d(0) = {ref_s.value[0, i]:.6g}); "
                                     "the barrier needs |e1(0)| < k_q(0)")

    # ---- controller and observer
    c = _mapping(ctx, "controller", top["controller"], _CONTROLLER)
    for key in ("k1", "K2"):
        if key not in c:
            raise ctx.error(f"controller.{key}", "missing (required)")
    barrier = _choice(ctx, "controller.barrier", c.get("barrier", "improved_log"), BARRIERS, "barrier")
    k1 = _vector(ctx, "controller.k1", c["k1"], positive=True)
    K2_in = c["K2"]
    if isinstance(K2_in, Mapping) and list(K2_in) == ["scale_by_inertia"]:
        # K2_j = w / (M0(q0)^-1)_jj: w [1/s] times joint j's effective inertia, so that every
        # diagonal entry of dt M0^-1 K2 is dt w and its largest eigenvalue at most n dt w
        w = _number(ctx, "controller.K2.scale_by_inertia", K2_in["scale_by_inertia"], positive=True)
        K2 = w / np.diag(np.linalg.inv(robot.mass_matrix(q0)))
    else:
        K2 = _vector(ctx, "controller.K2", K2_in, positive=True)
    if np.any(K2 <= 0.5):
        low = ", ".join(f"{ctx.names[i]} = {K2[i]:.3g}" for i in np.flatnonzero(K2 <= 0.5))
        warnings.append(f"{file}: controller.K2: eq. 37 needs K2 > 1/2 per joint for its stability proof; "
                        f"{low}")
    obs = top.get("observer")
    kf = None
    observer_type = "nonlinear"
    if obs is not None:
        o = _mapping(ctx, "observer", obs, _OBSERVER)
        observer_type = _choice(ctx, "observer.type", o.get("type", "nonlinear"), OBSERVERS, "observer")
        if "kf" not in o:
            raise ctx.error("observer.kf", "missing (required when observer is given; omit observer for none)")
        kf = _vector(ctx, "observer.kf", o["kf"], positive=True)
        if np.any(kf <= 0.5):
            warnings.append(f"{file}: observer.kf = {kf.tolist()}: eq. 37 needs kf > 1/2 per joint; "
                            "stability is not guaranteed")
    rho, lam = sampled_data_ratio(robot, q0, K2, dt)
    if rho > SAMPLED_DATA_SAFE_FRACTION * SAMPLED_DATA_LIMIT:
        warnings.append(
            f"{file}: controller.K2 = {K2.tolist()} with dt = {dt:.6g} s: the zero-order-hold velocity error evolves "
            f"as e2[k+1] = (I - dt M0^-1 K2) e2[k], whose largest eigenvalue of dt M0^-1 K2 at q0 is {rho:.3g} "
            f"(dt K2 / lambda_min(M0(q0)) for a scalar K2; lambda_min = {lam:.4g} kg m^2); it diverges above "
            f"{SAMPLED_DATA_LIMIT:g}: lower K2 on the light joints, or dt")

    # ---- disturbance
    dist_in = top.get("disturbance")
    dist = Disturbance()
    if dist_in is not None:
        d = _mapping(ctx, "disturbance", dist_in, _DISTURBANCE)
        parts = {k: _sinusoid(ctx, f"disturbance.{k}", d[k]) for k in _DISTURBANCE if k in d and d[k] is not None}
        dist = Disturbance(**parts)

    # ---- compare
    comp = _mapping(ctx, "compare", top.get("compare") or {}, _COMPARE)
    barriers = comp.get("barriers", list(BARRIERS))
    if not isinstance(barriers, list) or not barriers:
        raise ctx.error("compare.barriers", f"expected a non-empty list of barrier names, got {_show(barriers)}")
    for i, b in enumerate(barriers):
        _choice(ctx, f"compare.barriers[{i}]", b, BARRIERS, "barrier")

    resolved = {
        "version": FORMAT_VERSION,
        "name": name,
        "description": description,
        "robot": robot_resolved,
        "joints": list(robot.joint_names),
        "duration": duration,
        "dt": dt,
        "initial": {"q": q0.tolist(), "dq": dq0.tolist()},
        "reference": _sinusoid_dict(ref),
        "constraint": {"k_c": _sinusoid_dict(k_c), "X1": X1.tolist(), "center": center.tolist()},
        "controller": {"barrier": barrier, "k1": k1.tolist(), "K2": K2.tolist()},
        "observer": None if kf is None else {"type": observer_type, "kf": kf.tolist()},
        "disturbance": {k: _sinusoid_dict(getattr(dist, k)) for k in ("M0", "C0", "torque")
                        if getattr(dist, k) is not None},
        "compare": {"barriers": list(barriers)},
    }
    return Scenario(
        name=name, path=Path(file) if file != "<scenario>" else None, robot=robot, duration=duration, dt=dt,
        q0=q0, dq0=dq0, reference=ref, bound=bound, barrier=barrier, k1=k1, K2=K2, kf=kf,
        observer_type=observer_type, disturbance=dist, compare_barriers=tuple(barriers),
        resolved=resolved, warnings=tuple(warnings),
    )


def sampled_data_ratio(robot: RobotModel, q: np.ndarray, K2: np.ndarray, dt: float) -> tuple[float, float]:
    """Largest eigenvalue of dt M0(q)^-1 K2 (K2 diagonal) and lambda_min(M0(q)).

    With a zero-order hold the velocity-error loop is e2[k+1] = (I - dt M0^-1 K2) e2[k]: it
    diverges when this exceeds 2. For a scalar K2 it is dt K2 / lambda_min(M0).
    """
    M = robot.mass_matrix(q)
    root = np.sqrt(K2)
    S = dt * root[:, None] * np.linalg.inv(M) * root[None, :]
    return float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1]), float(np.linalg.eigvalsh(M)[0])


def _robot(ctx: _Ctx, value: Any, base_dir: Path) -> tuple[RobotModel, dict[str, Any]]:
    r = _mapping(ctx, "robot", value, _ROBOT)
    if ("urdf" in r) == ("example" in r):
        raise ctx.error("robot", "give exactly one of urdf: PATH or example: NAME")
    package_dirs = r.get("package_dirs", [])
    if not isinstance(package_dirs, list) or not all(isinstance(p, str) for p in package_dirs):
        raise ctx.error("robot.package_dirs", f"expected a list of folder paths, got {_show(package_dirs)}")
    dirs = [str((base_dir / p).resolve()) for p in package_dirs]
    for p, d in zip(package_dirs, dirs):
        if not Path(d).is_dir():
            raise ctx.error("robot.package_dirs", f"folder not found: {p!r} (resolved to {d})")
    gravity = r.get("gravity")
    if gravity is not None:
        if not (isinstance(gravity, list) and len(gravity) == 3 and all(_is_number(g) for g in gravity)
                and all(math.isfinite(g) for g in gravity)):
            raise ctx.error("robot.gravity", f"expected [x, y, z] in m/s^2, got {_show(gravity)}")
    locked = r.get("locked_joints")
    if locked is not None and not (
            (isinstance(locked, list) and all(isinstance(x, str) for x in locked))
            or (isinstance(locked, Mapping) and all(isinstance(k, str) and _is_number(v) for k, v in locked.items()))):
        raise ctx.error("robot.locked_joints", f"expected a list of joint names or a map name -> value, "
                                               f"got {_show(locked)}")
    if "urdf" in r:
        if not isinstance(r["urdf"], str):
            raise ctx.error("robot.urdf", f"expected a file path, got {_show(r['urdf'])}")
        urdf = (base_dir / r["urdf"]).resolve()
        if not urdf.is_file():
            raise ctx.error("robot.urdf", f"file not found: {r['urdf']!r} (resolved to {urdf})")
        source: dict[str, Any] = {"urdf": str(urdf)}
        key = "robot.urdf"
    else:
        if not isinstance(r["example"], str):
            raise ctx.error("robot.example", f"expected a robot name, got {_show(r['example'])}")
        source = {"example": r["example"]}
        key = "robot.example"
    try:
        robot = load_robot(urdf=source.get("urdf"), example=source.get("example"), package_dirs=dirs,
                           locked_joints=locked, gravity=gravity)
    except ModelError as error:
        raise ctx.error(key if "locked" not in str(error) else "robot.locked_joints", str(error)) from None
    resolved = dict(source)
    if dirs:
        resolved["package_dirs"] = dirs
    if locked is not None:
        resolved["locked_joints"] = dict(locked) if isinstance(locked, Mapping) else list(locked)
    resolved["gravity"] = robot.gravity.tolist()
    return robot, resolved


def dump_resolved(scenario: Scenario) -> str:
    """The resolved scenario as YAML text (what the run actually used)."""
    return yaml.safe_dump(scenario.resolved, sort_keys=False, default_flow_style=None, width=100)
