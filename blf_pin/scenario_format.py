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
    Key("margin", PerJoint(NONNEGATIVE), "taken off the URDF range (with from_urdf or limits: urdf)", "rad",
        default=0.0, only_with=(("from_urdf", True), ("limits", "urdf"))),
    Key("lower", Signal(Number(finite=False), "rad"),
        "asymmetric form: lower limit, q > lower(t) (`-.inf`: none); excludes k_c, X1, center, from_urdf", "rad",
        default=Derived("`-.inf` when only upper is given")),
    Key("upper", Signal(Number(finite=False), "rad"),
        "asymmetric form: upper limit, q < upper(t) (`.inf`: none)", "rad",
        default=Derived("`.inf` when only lower is given")),
    Key("limits", Choice(["urdf"], "limits source"),
        "asymmetric form: lower/upper = the URDF limits +/- margin (instead of lower/upper)"),
], "|q - center| < k_c(t) (the barrier keeps |e1| < k_q = k_c - X1); or the asymmetric form lower(t) < q < "
   "upper(t) (lower/upper or limits: urdf; k_a = x_d - lower, k_b = upper - x_d)")

ACTUATORS = Section([
    Key("effort", Either(Choice(["urdf"], "effort source"), PerJoint(POSITIVE),
                         what="urdf or a per-joint number > 0"),
        "torque limit |tau| <= effort (urdf: the URDF's effort)", "N m", default="urdf"),
    Key("saturation", Choice(["none", "clip"], "saturation"),
        "none: the plant gets the law's torque; clip: clip(tau_cmd, -effort, effort)", default="none"),
    Key("compensation", Choice(["none", "auxiliary"], "compensation"),
        "auxiliary: the anti-windup system of docs/saturation.md (with saturation: clip)", default="none"),
    Key("K_xi", PerJoint(POSITIVE), "decay rate of the anti-windup state xi (with compensation: auxiliary)",
        "1/s", default=20.0, only_with=("compensation", "auxiliary")),
], "actuator limits: what the plant receives of the law's torque (docs/saturation.md)")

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
    Key("saturation", ListOf(Choice(["none", "clip", "auxiliary"], "saturation handling"),
                             "a non-empty list of none, clip, auxiliary", min_length=1),
        "saturation handling `blf-pin compare --saturation` runs: none (no limit), clip, auxiliary "
        "(clip + compensation)", default=Derived("none, clip, auxiliary")),
], "for `blf-pin compare`")

PAYLOAD = Section([
    Key("link", Text("a link name"), "the link it is fixed to (its frame)", required=True),
    Key("mass", POSITIVE, "payload mass", "kg", required=True),
    Key("com", ListOf(Number(), "[x, y, z] in m", length=3), "its centre of mass in the link's frame", "m",
        default=[0.0, 0.0, 0.0]),
    Key("inertia", ListOf(NONNEGATIVE, "[ixx, iyy, izz] in kg m^2", length=3),
        "principal inertia about its centre (0: a point mass)", "kg m^2", default=[0.0, 0.0, 0.0]),
], "a rigid body fixed to a link")

FRICTION = Section([
    Key("viscous", PerJoint(NONNEGATIVE), "b in tau_f = -(b dq + c tanh(dq / v_eps))", "N m s/rad", default=0.0),
    Key("coulomb", PerJoint(NONNEGATIVE), "c, the Coulomb level (MuJoCo: frictionloss)", "N m", default=0.0),
    Key("v_eps", POSITIVE, "smoothing velocity of the tanh (Pinocchio engine)", "rad/s", default=0.01),
], "joint friction acting on the plant, opposing motion")

PLANT = Section([
    Key("engine", Choice(["pinocchio", "mujoco"], "engine"), "what integrates the plant: Pinocchio's RK4 of ABA "
        "or MuJoCo's RK4 (extra blf-pin[mujoco])", default="pinocchio"),
    Key("urdf", Text("a file path"), "the plant's URDF, relative to the scenario file",
        default=Derived("the robot's")),
    Key("example", Text("a robot name"), "the plant as an example-robot-data arm", default=Derived("the robot's")),
    Key("package_dirs", ListOf(Text("a folder path"), "a list of folder paths"),
        "folders that resolve the plant's package:// meshes", default=[]),
    Key("locked_joints", Either(ListOf(Text("a joint name"), "a list of joint names"),
                                MapOf(Number(), "a map name -> value"),
                                what="a list of joint names or a map name -> value"),
        "the plant's locked joints", "rad or m", default=Derived("the robot's")),
    Key("scale", Section([Key("mass", MapOf(POSITIVE, "a map link -> factor > 0"),
                              "per link: mass and rotational inertia scaled together", default={})],
                         "per-link scale factors"), "the plant's links made heavier or lighter", default={}),
    Key("payload", Either(PAYLOAD, ListOf(PAYLOAD, "a list of payloads"), what="a payload or a list of payloads"),
        "rigid bodies fixed to links", default=Derived("none")),
    Key("armature", PerJoint(NONNEGATIVE), "rotor inertia reflected to the joint, added to M(q)", "kg m^2",
        default=0.0),
    Key("friction", FRICTION, "joint friction", nullable=True, default=Derived("none")),
    Key("urdf_dynamics", Bool(), "MuJoCo applies the URDF's <dynamics> damping and friction", default=True,
        only_with=("engine", "mujoco")),
], "the simulated arm when it is not the robot (the controller's nominal model): another URDF, heavier links, "
   "payloads, rotor inertia, friction, another engine")

SENSING = Section([
    Key("noise", Section([
        Key("q", PerJoint(NONNEGATIVE), "standard deviation of the position noise", "rad", default=0.0),
        Key("dq", PerJoint(NONNEGATIVE), "standard deviation of the velocity noise", "rad/s", default=0.0),
    ], "Gaussian measurement noise"), "what the controller's measurements add", default={}),
    Key("delay_steps", Number(ge=0), "the controller sees the state of this many control periods ago",
        "steps", default=0),
    Key("seed", Number(ge=0), "seed of the noise (a run is reproducible for a seed)", default=0),
], "what the controller sees of the plant's state (the bound is judged on the true state)")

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
    Key("plant", PLANT, "the simulated arm", nullable=True, default=Derived("the robot itself, Pinocchio")),
    Key("sensing", SENSING, "measurement noise and delay", nullable=True, default=Derived("exact, undelayed")),
    Key("actuators", ACTUATORS, "actuator limits and saturation", nullable=True, default=Derived("no limit")),
    Key("compare", COMPARE, "options of `blf-pin compare`", nullable=True, default={}),
], "A blf-pin scenario: robot, reference, constraint, gains, observer and disturbance of one run")

# the mapping form of any signal, for the README table
SIGNAL = signal_section(PerJoint())

# root sections: name -> (description, title); the schema module writes one schema each
FORMATS = {"scenario": (SCENARIO, f"blf-pin scenario (format {FORMAT_VERSION})")}
