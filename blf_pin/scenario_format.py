"""The scenario format (version 1), described once: validation (blf_pin/scenario.py's
builders read every key through it), the JSON Schema (schema/scenario.schema.json) and the
README's table of keys (`python -m blf_pin.schema` writes both) all follow from SCENARIO.

Pure description: no Pinocchio, no file access. To add a section, see blf_pin/scenario.py.
"""

from __future__ import annotations

from .barrier import BARRIERS
from .observer import OBSERVERS
from .spec import (
    Bool,
    Choice,
    Const,
    Derived,
    Either,
    Key,
    ListOf,
    MapOf,
    Name,
    Number,
    PerJoint,
    Section,
    Signal,
    Text,
    signal_section,
)

FORMAT_VERSION = 1

POSITIVE = Number(gt=0)
NONNEGATIVE = Number(ge=0)

ROBOT = Section([
    Key("urdf", Text("a file path"), "URDF file, relative to the scenario file"),
    Key("example", Text("a robot name"), "an example-robot-data arm: panda, ur5, z1, xarm7, so101, ..."),
    Key("package_dirs", ListOf(Text("a folder path"), "a list of folder paths"),
        "folders that resolve package:// meshes, relative to the scenario file", default=[]),
    Key("locked_joints", Either(ListOf(Text("a joint name"), "a list of joint names"),
                                MapOf(Number(), "a map name -> value"),
                                what="a list of joint names or a map name -> value"),
        "joints removed from the model: held at neutral (a list) or at a value (a map) [rad or m]"),
    Key("gravity", ListOf(Number(), "[x, y, z] in m/s^2", length=3), "gravity vector", "m/s^2",
        default=Derived("[0, 0, -9.81]")),
], "the arm: a URDF file or an example-robot-data name", exactly_one=[("urdf", "example")])

CONSTRAINT = Section([
    Key("k_c", Signal(Number(gt=0, finite=False), "rad"), "bound of |q - center|, a signal (.inf: unconstrained)",
        "rad", default=Derived("`.inf`; with from_urdf, the URDF range (joints left out of a map too)")),
    Key("X1", PerJoint(NONNEGATIVE), "bound of |x_d - center| (Assumption 4); k_q = k_c - X1", "rad",
        default=Derived("abs(offset - center) + abs(amplitude) of the reference")),
    Key("center", PerJoint(), "centre c of the constraint", "rad",
        default=Derived("0; with from_urdf, (lower + upper)/2 (0 for joints without limits)")),
    Key("from_urdf", Bool(), "k_c from the URDF limits: the distance from c to the nearer limit, less margin",
        default=False),
    Key("margin", PerJoint(NONNEGATIVE), "taken off the URDF range (with from_urdf)", "rad", default=0.0,
        only_with=("from_urdf", True)),
], "|q - center| < k_c(t); the barrier keeps |e1| < k_q = k_c - X1")

INITIAL = Section([
    Key("q", PerJoint(), "initial position", "rad", default=Derived("x_d(0)")),
    Key("dq", PerJoint(), "initial velocity", "rad/s", default=0.0),
], "the state at t = 0")

CONTROLLER = Section([
    Key("barrier", Choice(lambda: BARRIERS, "barrier"), "barrier function", default="improved_log"),
    Key("k1", PerJoint(POSITIVE), "position gain (eq. 19)", "1/s", required=True),
    Key("K2", Either(PerJoint(POSITIVE),
                     Section([Key("scale_by_inertia", POSITIVE, "K2_j = w / (M0(q0)^-1)_jj", "1/s", required=True)]),
                     what="a per-joint number > 0 or {scale_by_inertia: w}"),
        "velocity gain, the diagonal of K2 (eq. 26); or {scale_by_inertia: w}", "N m s/rad", required=True),
], "the backstepping controller (eqs. 19, 26)")

OBSERVER = Section([
    Key("type", Choice(lambda: OBSERVERS, "observer"), "nonlinear (eq. 30) or momentum", default="nonlinear"),
    Key("kf", PerJoint(POSITIVE), "observer gain", "1/s",
        required="when observer is given; omit observer for none"),
], "the disturbance observer; omit (or null) for none")

DISTURBANCE = Section([
    Key("M0", Signal(unit="rad/s^2"), "a(t) in f = M0(q) a(t) + C0(q, dq) b(t) + torque(t)", "rad/s^2",
        nullable=True, default=Derived("none")),
    Key("C0", Signal(unit="rad/s"), "b(t) in f", "rad/s", nullable=True, default=Derived("none")),
    Key("torque", Signal(unit="N m"), "torque(t) in f", "N m", nullable=True, default=Derived("none")),
], "the lumped disturbance f acting on the plant")

COMPARE = Section([
    Key("barriers", ListOf(Choice(lambda: BARRIERS, "barrier"), "a non-empty list of barrier names", min_length=1),
        "barriers `blf-pin compare` runs", default=Derived("every barrier")),
], "for `blf-pin compare`")

SCENARIO = Section([
    Key("version", Const(FORMAT_VERSION, f"this blf-pin reads scenario format {FORMAT_VERSION}"),
        "format version", default=FORMAT_VERSION),
    Key("name", Name(), "the run's name (its output folder runs/NAME)", default=Derived("the file name without .yaml")),
    Key("description", Text("text", multiline=True), "free text", default=""),
    Key("robot", ROBOT, "the arm", required=True),
    Key("joints", ListOf(Text("a joint name"), "a list of joint names"),
        "the joints the scenario was made for, in model order (a resolved scenario lists them; checked on load)"),
    Key("duration", POSITIVE, "simulated time, a whole number of steps", "s", default=20.0),
    Key("dt", POSITIVE, "control period (zero-order hold) and integration step", "s", default=1e-3),
    Key("initial", INITIAL, "initial state", nullable=True, default={}),
    Key("reference", Signal(unit="rad"), "x_d(t); its offset defaults to the constraint centre", "rad",
        required=True),
    Key("constraint", CONSTRAINT, "the position constraint", nullable=True, default=Derived("unconstrained")),
    Key("controller", CONTROLLER, "gains and barrier", required=True),
    Key("observer", OBSERVER, "disturbance observer", nullable=True, default=Derived("none")),
    Key("disturbance", DISTURBANCE, "disturbance", nullable=True, default=Derived("none")),
    Key("compare", COMPARE, "options of `blf-pin compare`", nullable=True, default={}),
], "A blf-pin scenario: robot, reference, constraint, gains, observer and disturbance of one run")

# the mapping form of any signal, for the README table
SIGNAL = signal_section(PerJoint())

# root sections: name -> (description, title); the schema module writes one schema each
FORMATS = {"scenario": (SCENARIO, f"blf-pin scenario (format {FORMAT_VERSION})")}
