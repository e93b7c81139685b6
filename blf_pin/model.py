"""Robot dynamics from a URDF through Pinocchio: the only module that imports pinocchio.

Plant (paper eq. 14/16):  M0(q) q'' + C0(q, q') q' + G0(q) = tau + f.

`RobotModel` wraps a Pinocchio model and its data and exposes M0, C0, G0, inverse dynamics
(RNEA) and forward dynamics (ABA) for fixed-base arms whose joints are all 1-DoF (revolute
or prismatic), so that q and q' have the same length n.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .exceptions import InputTypeError, ModelError, ScenarioError, printable

# What Pinocchio raises for arguments it cannot take: Boost.Python's ArgumentError (a
# TypeError) for a wrong type, ValueError (or RuntimeError) for a wrong size.
_REFUSED = (TypeError, ValueError, RuntimeError)


class DynamicsTerms(NamedTuple):
    """M0, C0 q' + G0 and C0 at one state."""

    M: np.ndarray  # M0(q) [kg m^2], symmetric
    nle: np.ndarray  # C0(q, q') q' + G0(q) [N m]
    C: np.ndarray | None  # C0(q, q') [N m s], None when not asked for


class BoundCalls(NamedTuple):
    """RobotModel.bound_calls(): Pinocchio calls bound to one model and data."""

    mass_matrix: Callable[[np.ndarray], np.ndarray]  # q -> M0(q)
    nonlinear_effects: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (q, q') -> C0 q' + G0
    forward_dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]  # (q, q', tau) -> q''
    velocity_product_acceleration: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (q, b) -> -M0^-1 C0(q, b) b


def _aba_zero_tau(model: pin.Model, data: pin.Data, zero: np.ndarray, q: np.ndarray, b: np.ndarray) -> np.ndarray:
    return pin.aba(model, data, q, b, zero)


@dataclass(frozen=True)
class JointInfo:
    """Static facts of one actuated joint, from the URDF."""

    name: str
    kind: str  # "revolute" or "prismatic"
    lower: float  # [rad] or [m]; -inf when the URDF gives no limit
    upper: float  # [rad] or [m]; +inf when the URDF gives no limit
    effort: float  # [N m] or [N]; inf when the URDF gives none
    velocity: float  # [rad/s] or [m/s]; inf when the URDF gives none


class RobotModel:
    """Pinocchio model and data of an n-joint fixed-base arm.

    Every method takes and returns numpy arrays of length n (or n x n) in [SI] units.
    The arrays returned by the hot-loop methods (`inverse_dynamics`, `forward_dynamics`,
    `coriolis_matrix`) may be views into Pinocchio's data: copy them to keep them.
    """

    def __init__(
        self,
        model: pin.Model,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        *,
        source: str = "",
        package_dirs: Sequence[str] = (),
        joint_types: Mapping[str, str] | None = None,
    ) -> None:
        for joint in list(model.joints)[1:]:
            if joint.nq != 1 or joint.nv != 1:
                name = model.names[joint.id]
                kind = (joint_types or {}).get(name, joint.shortname())
                raise ModelError(
                    f"{source or model.name}: joint '{name}' is {kind} ({joint.shortname()}, "
                    f"nq = {joint.nq}, nv = {joint.nv}); blf-pin supports 1-DoF revolute, continuous and "
                    "prismatic joints: lock it (robot.locked_joints) or change it in the URDF"
                )
        if model.nv == 0:
            raise ModelError(f"{source or model.name}: the model has no actuated joint")
        self.model = model
        self.data = model.createData()
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.source = source
        self.package_dirs = tuple(package_dirs)
        self.n: int = model.nv
        self.warnings: tuple[str, ...] = ()
        self.urdf_xml: str = ""  # the normalised URDF the model was built from (from_urdf), for other engines
        self.locked: dict[str, float] = {}  # joints removed by from_urdf(lock=...) -> their value [rad or m]
        self.joints: tuple[JointInfo, ...] = tuple(self._joint_info(j) for j in range(1, model.njoints))
        self._zero = np.zeros(self.n)
        # M0 finite and positive definite at the neutral configuration and at a generic one
        q = pin.neutral(model) + np.linspace(0.2, 0.9, self.n)
        for q_check in (pin.neutral(model), q):
            self._check_mass_matrix(q_check)

    def _check_mass_matrix(self, q: np.ndarray) -> None:
        """M0(q) must be finite and positive definite: every joint moves some mass or inertia."""
        M = self._crba(q)
        finite = bool(np.isfinite(M).all())
        lam, vectors = np.linalg.eigh(M) if finite else (np.array([math.nan]), np.eye(self.n))
        if finite and lam[0] > 1e-12 * max(lam[-1], 0.0):
            return
        joint = self.joints[int(np.argmax(np.abs(vectors[:, 0])))].name
        where = f"at q = {np.round(q, 6).tolist()}"
        raise ModelError(f"{self.source or self.model.name}: the mass matrix M0 is not positive definite {where} "
                         f"(smallest eigenvalue {lam[0]:.3g} kg m^2): joint '{printable(joint)}' moves no mass or "
                         "inertia; check the masses and inertias of the links it carries")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        package_dirs: Sequence[str | Path] = (),
        gravity: Sequence[float] | np.ndarray | None = None,  # [m/s^2]
        lock: Sequence[str] | Mapping[str, float] | None = None,
        edit: Callable[[str], str] | None = None,
    ) -> RobotModel:
        """Build the model, its visual and collision geometry from a URDF file.

        `lock` removes joints (held at neutral, or at the given values) by buildReducedModel.
        `edit` rewrites the checked, normalised URDF text before Pinocchio reads it (plant
        variants: blf_pin.mismatch.edit_urdf); the result is kept as `urdf_xml`.
        """
        from .urdf import read_urdf

        dirs = [str(p) for p in package_dirs]
        held = () if isinstance(lock, (str, bytes)) or not isinstance(lock, (Sequence, Mapping)) else \
            [name for name in lock if isinstance(name, str)]  # _check_lock refuses the rest below
        source = read_urdf(path, dirs, held)
        path = source.path
        shown = printable(str(path))
        _check_lock(lock, shown)
        xml = source.xml if edit is None else edit(source.xml)
        with _stderr_captured() as printed:  # urdfdom and Pinocchio print their errors on fd 2
            try:
                model = pin.buildModelFromXML(xml)
            except (RuntimeError, ValueError) as error:
                model = error
        if isinstance(model, BaseException):
            detail = next((line.removeprefix("Error:").strip() for line in printed if line.startswith("Error:")),
                          None) or _first_line(model)
            raise ModelError(f"{shown}: Pinocchio cannot build this URDF: {printable(detail)}")
        model.name = model.name or path.stem
        geometry = []
        for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
            with _stderr_captured():
                try:  # geometry only serves the viewer; missing meshes were reported by read_urdf
                    geometry.append(pin.buildGeomFromUrdfString(model, xml, kind, package_dirs=dirs))
                except (RuntimeError, ValueError):
                    geometry.append(None)
        visual, collision = geometry
        if lock:
            model, visual, collision = _reduce(model, visual, collision, lock, shown)
        for joint, leader in source.mimic.items():
            if model.existJointName(joint):  # not locked
                raise ModelError(f"{shown}: joint '{printable(joint)}' mimics joint '{printable(leader)}': blf-pin "
                                 "does not support mimic joints (it would move them independently): lock it in the "
                                 "scenario's robot section, or remove its <mimic>")
        if gravity is not None:
            model.gravity.linear = np.asarray(gravity, dtype=float)
        robot = cls(model, visual, collision, source=shown, package_dirs=dirs,
                    joint_types=source.joint_types)
        robot.warnings = source.warnings
        robot.urdf_xml = xml
        if lock:
            robot.locked = {name: float(lock[name]) if isinstance(lock, Mapping) else 0.0 for name in lock}
        return robot

    def _joint_info(self, j: int) -> JointInfo:
        m = self.model
        joint = m.joints[j]
        kind = "prismatic" if joint.shortname().removeprefix("JointModel").startswith("P") else "revolute"
        iq, iv = joint.idx_q, joint.idx_v

        def finite_or(value: float, default: float) -> float:
            # "no limit": +-max double (Pinocchio) or +-1e300 (continuous joints, blf_pin.urdf)
            return default if not np.isfinite(value) or abs(value) >= 1e300 else float(value)

        return JointInfo(
            name=m.names[j],
            kind=kind,
            lower=finite_or(m.lowerPositionLimit[iq], -np.inf),
            upper=finite_or(m.upperPositionLimit[iq], np.inf),
            effort=finite_or(m.effortLimit[iv], np.inf) or np.inf,
            velocity=finite_or(m.velocityLimit[iv], np.inf) or np.inf,
        )

    # ----------------------------------------------------------------- properties
    @property
    def name(self) -> str:
        return self.model.name

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector of the model [m/s^2]."""
        return np.array(self.model.gravity.linear)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia per joint [kg m^2] (or [kg]): added to the diagonal of M(q) by CRBA,
        and honoured by ABA and RNEA (Pinocchio's model.armature)."""
        return np.array(self.model.armature)

    def set_armature(self, armature: Sequence[float] | np.ndarray) -> None:
        """Set the rotor inertia per joint, model order [kg m^2]; each >= 0 and finite."""
        a = np.asarray(armature, dtype=float)
        if a.shape != (self.n,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ModelError(f"{self.source or self.name}: armature must be {self.n} finite values >= 0, "
                             f"got {a.tolist()}")
        self.model.armature = a
        nog = self.__dict__.get("_no_gravity")
        if nog is not None:  # the gravity-free copy follows (in place: bound calls stay valid)
            nog[0].armature = a

    def neutral(self) -> np.ndarray:
        """Neutral configuration [rad or m] (zeros for revolute and prismatic joints)."""
        return np.array(pin.neutral(self.model))

    # ----------------------------------------------------------------- dynamics
    # Each method calls Pinocchio with the arguments as given (no cost in the hot loop); only
    # when Pinocchio refuses them (Boost.Python's ArgumentError, a size check) are they
    # converted and checked, to be called again or refused with InputTypeError/ScenarioError
    # naming the argument and its shape.
    def _checked(self, method: str, **arrays) -> tuple[np.ndarray, ...]:
        out = []
        for name, value in arrays.items():
            key = f"RobotModel.{method}: {name}"
            try:
                if value is None or isinstance(value, (str, bytes)):
                    raise TypeError
                a = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise InputTypeError(f"expected {self.n} numbers, got {printable(repr(value))[:60]}", key=key) from None
            if a.shape != (self.n,):
                raise ScenarioError(f"expected shape ({self.n},) (one value per joint), got {a.shape}", key=key)
            out.append(np.ascontiguousarray(a))
        return tuple(out)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M0(q) [kg m^2], symmetric, an array of its own."""
        try:
            return np.array(self._crba(q))
        except _REFUSED:
            return np.array(self._crba(*self._checked("mass_matrix", q=q)))

    def _crba(self, q: np.ndarray) -> np.ndarray:
        """CRBA. Pinocchio's C++ fills the upper triangle of data.M; its Python binding (pin >= 4,
        the declared dependency) returns the full symmetric matrix (tests/test_model.py checks it
        on three arms, exactly)."""
        return pin.crba(self.model, self.data, q)

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray, coriolis: bool = True) -> DynamicsTerms:
        """M0 (CRBA), C0 q' + G0 (RNEA) and, if asked, C0 (computeCoriolisMatrix) at (q, q').

        (computeAllTerms would give M0 and C0 q' + G0 in one call, but it leaves data.C as it
        was: C0 needs its own call.) Without `coriolis`, C is None.
        """
        m, d = self.model, self.data
        try:
            M = self._crba(q)
            nle = pin.nonLinearEffects(m, d, q, dq)
        except _REFUSED:
            q, dq = self._checked("dynamics_terms", q=q, dq=dq)
            M = self._crba(q)
            nle = pin.nonLinearEffects(m, d, q, dq)
        C = pin.computeCoriolisMatrix(m, d, q, dq) if coriolis else None
        return DynamicsTerms(M, nle, C)

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C0(q, q') [N m s] with M0' - 2 C0 skew-symmetric (Pinocchio's factorisation)."""
        try:
            return pin.computeCoriolisMatrix(self.model, self.data, q, dq)
        except _REFUSED:
            return pin.computeCoriolisMatrix(self.model, self.data, *self._checked("coriolis_matrix", q=q, dq=dq))

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """G0(q) [N m]."""
        try:
            return pin.computeGeneralizedGravity(self.model, self.data, q)
        except _REFUSED:
            return pin.computeGeneralizedGravity(self.model, self.data, *self._checked("gravity_torque", q=q))

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C0(q, q') q' + G0(q) [N m]."""
        try:
            return pin.nonLinearEffects(self.model, self.data, q, dq)
        except _REFUSED:
            return pin.nonLinearEffects(self.model, self.data, *self._checked("nonlinear_effects", q=q, dq=dq))

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """RNEA: M0(q) q'' + C0(q, q') q' + G0(q) [N m]."""
        try:
            return pin.rnea(self.model, self.data, q, dq, ddq)
        except _REFUSED:
            return pin.rnea(self.model, self.data, *self._checked("inverse_dynamics", q=q, dq=dq, ddq=ddq))

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ABA: q'' = M0(q)^-1 (tau - C0(q, q') q' - G0(q)) [rad/s^2]."""
        try:
            return pin.aba(self.model, self.data, q, dq, tau)
        except _REFUSED:
            return pin.aba(self.model, self.data, *self._checked("forward_dynamics", q=q, dq=dq, tau=tau))

    def velocity_product_acceleration(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        """-M0(q)^-1 C0(q, b) b [rad/s^2]: ABA at (q, b, tau = 0) of the model without gravity.

        With C0(q, v) b = c(v, b) the symmetric bilinear velocity product (DESIGN.md section 8),
        ABA(q, v - b/2, tau) - this(q, b/2) = M0^-1 (tau + C0(q, v) b - C0 q' - G0): the RK4
        stage of a C0 b(t) disturbance in two ABA calls (blf_pin.fast). The gravity-free copy of
        the model is made on first use (and again after set_armature).
        """
        nog = self._gravity_free()
        return pin.aba(nog[0], nog[1], q, b, self._zero)

    def _gravity_free(self) -> tuple[pin.Model, pin.Data]:
        nog = self.__dict__.get("_no_gravity")
        if nog is None:
            m = pin.Model(self.model)
            m.gravity.linear = np.zeros(3)
            nog = self._no_gravity = (m, m.createData())
        return nog

    def bound_calls(self) -> BoundCalls:
        """CRBA, RNEA's C0 q' + G0, ABA and velocity_product_acceleration as functions of the
        state only, bound to this model's data (functools.partial: the methods' calls without
        their Python frame, for compiled loops, blf_pin.fast). pin.crba's result is the whole
        symmetric M0 (see _crba)."""
        m, d = self.model, self.data
        nog_m, nog_d = self._gravity_free()
        return BoundCalls(partial(pin.crba, m, d), partial(pin.nonLinearEffects, m, d), partial(pin.aba, m, d),
                          partial(_aba_zero_tau, nog_m, nog_d, self._zero))

    def momentum(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Generalised momentum M0(q) q' [N m s]."""
        try:
            return pin.rnea(self.model, self.data, q, self._zero, dq) - pin.computeGeneralizedGravity(
                self.model, self.data, q
            )
        except _REFUSED:
            q, dq = self._checked("momentum", q=q, dq=dq)
            return pin.rnea(self.model, self.data, q, self._zero, dq) - pin.computeGeneralizedGravity(
                self.model, self.data, q
            )

    # ---- viewer support (pinocchio.visualize) ----
    # Used by blf_pin.viewer only. pinocchio.visualize (and through it meshcat) is imported
    # lazily, so the dynamics never need the viewer's dependencies.
    #
    # Scene layout: every visual hangs, at its fixed placement relative to its parent joint,
    # under the node `<root>/<joint name>` (`<root>/universe` for the fixed base). A frame of
    # the animation is then one transform per joint (oMi), not one per visual.
    def meshcat_node_names(self, root_node_name: str) -> tuple[str, ...]:
        """Node per moving joint, model order: `<root>/<joint name>` ('/' replaced by '_')."""
        return tuple(f"{root_node_name}/{name.replace('/', '_')}" for name in self.joint_names)

    def load_meshcat_visuals(
        self,
        viewer: object,
        root_node_name: str,
        *,
        rgba: Sequence[float] | None = None,
        moving_only: bool = False,
    ) -> list[object]:
        """Load the visual model into `viewer` (a meshcat.Visualizer) under `root_node_name`.

        One Pinocchio MeshcatVisualizer per joint that carries geometry, each loaded with
        that joint's visuals re-parented to its frame; returns them. `rgba` (each in [0, 1])
        overrides the colour and opacity of every visual; None keeps the URDF's materials.
        `moving_only` leaves out the visuals fixed to the base (the universe joint).
        """
        if self.visual_model is None or len(self.visual_model.geometryObjects) == 0:
            raise ModelError(
                f"{self.source or self.name}: no visual geometry to show (meshes missing? "
                f"package_dirs = {list(self.package_dirs)})"
            )
        from pinocchio.visualize import MeshcatVisualizer

        nodes = ("universe", *(n.rsplit("/", 1)[-1] for n in self.meshcat_node_names("")))
        color = None if rgba is None else [float(c) for c in rgba]
        loaded = []
        for joint_id, node in enumerate(nodes):
            local = pin.GeometryModel()
            for g in self.visual_model.geometryObjects:
                if g.parentJoint == joint_id:
                    h = g.copy()
                    h.parentJoint, h.parentFrame = 0, 0  # placement stays relative to the joint
                    local.addGeometryObject(h)
            if local.ngeoms == 0 or (moving_only and joint_id == 0):
                continue
            viz = MeshcatVisualizer(pin.Model(), None, local)
            viz.initViewer(viewer=viewer)
            viz.loadViewerModel(rootNodeName=f"{root_node_name}/{node}", visual_color=color)
            loaded.append(viz)
        return loaded

    def compute_joint_placements(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Fill `out` (n x 4 x 4) with the world placement oMi of each joint at q [m].

        Uses a pin.Data of its own, so it never disturbs `self.data` mid-step.
        """
        data = self.__dict__.get("_viewer_data")
        if data is None:
            data = self._viewer_data = self.model.createData()
        pin.forwardKinematics(self.model, data, q)
        oMi = data.oMi
        for j in range(self.n):
            out[j] = oMi[j + 1].homogeneous
        return out

    def compute_visual_origins(self, q: np.ndarray) -> np.ndarray:
        """World position [m] (k x 3) of the origin of each visual at q, to frame a camera."""
        if self.visual_model is None:
            return np.zeros((0, 3))
        data = self.model.createData()
        geometry_data = self.visual_model.createData()
        pin.updateGeometryPlacements(self.model, data, self.visual_model, geometry_data, q)
        return np.array([m.translation for m in geometry_data.oMg]).reshape(-1, 3)

def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


@contextlib.contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """File descriptor 2 goes to a temporary file inside the block (C++ libraries print their
    errors there, beside blf-pin's one line); its lines are in the yielded list afterwards."""
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no fd 2 to redirect
        yield lines
        return
    try:
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield lines
            finally:
                os.dup2(saved, 2)
                tmp.seek(0)
                lines.extend(tmp.read(1 << 16).decode("utf-8", "replace").splitlines())
    finally:
        os.close(saved)


def _check_lock(lock, source: str) -> None:
    """locked_joints: a list of distinct names, or a map name -> finite value."""
    if lock is None:
        return
    if isinstance(lock, (str, bytes)) or not isinstance(lock, (Sequence, Mapping)):
        raise InputTypeError(f"expected a list of joint names or a map name -> value, got {type(lock).__name__}",
                             key="locked_joints")
    names = list(lock)
    for name in names:
        if not isinstance(name, str):
            raise InputTypeError(f"joint names are text, got {printable(repr(name))[:60]}", key="locked_joints")
        if names.count(name) > 1:
            raise ModelError(f"{source}: locked joint {printable(repr(name))} is given twice")
        if isinstance(lock, Mapping):
            value = lock[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ModelError(f"{source}: locked joint {printable(repr(name))}: the value must be a finite "
                                 f"number, got {printable(repr(value))[:60]}")


def _reduce(model, visual, collision, lock, source):
    """buildReducedModel with the named joints locked at neutral or at the given values."""
    names = list(lock)
    unknown = [name for name in names if not model.existJointName(name)]
    if unknown:
        valid = [model.names[j] for j in range(1, model.njoints)]
        raise ModelError(f"{source}: locked joint {printable(repr(unknown[0]))} does not exist; joints are: "
                         f"{printable(', '.join(valid))}")
    q_ref = pin.neutral(model)
    ids = []
    for name in names:
        jid = model.getJointId(name)
        ids.append(jid)
        if isinstance(lock, Mapping):
            joint = model.joints[jid]
            if joint.nq != 1:
                raise ModelError(f"{source}: locked joint {name!r} has nq = {joint.nq}; give no value for it")
            q_ref[joint.idx_q] = float(lock[name])
    if visual is not None and collision is not None:
        reduced, (rv, rc) = pin.buildReducedModel(model, [visual, collision], ids, q_ref)
        return reduced, rv, rc
    return pin.buildReducedModel(model, ids, q_ref), None, None


# ---------------------------------------------------------------------- loading
def example_urdf(name: str) -> tuple[Path, list[str]]:
    """URDF path and package folders of an example-robot-data robot, without building it."""
    try:
        from example_robot_data import robots_loader
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ModelError("example-robot-data-loaders is not installed") from error
    loaders = robots_loader.ROBOTS
    if name not in loaders:
        import difflib

        close = difflib.get_close_matches(name, sorted(loaders), n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(repr(c) for c in close)}? " if close else ""
        raise ModelError(f"unknown example-robot-data robot {name!r}; {hint}known: {', '.join(sorted(loaders))}")
    loader = loaders[name]
    if not getattr(loader, "urdf_filename", ""):
        raise ModelError(f"example-robot-data robot {name!r} has no URDF (it is described in SDF)")
    relative = str(Path(loader.path) / loader.urdf_subpath / loader.urdf_filename)
    root = Path(robots_loader.getModelPath(relative))
    return (root / relative).resolve(), [str((root / "../..").resolve()), str(root.resolve())]


def load_robot(
    *,
    urdf: str | Path | None = None,
    example: str | None = None,
    package_dirs: Sequence[str | Path] = (),
    locked_joints: Sequence[str] | Mapping[str, float] | None = None,
    gravity: Sequence[float] | None = None,
) -> RobotModel:
    """A RobotModel from a URDF file or an example-robot-data name, with joints locked.

    Locked joints (a list of names, held at the neutral configuration, or a map name ->
    value [rad or m]) are removed with pinocchio.buildReducedModel.
    """
    if (urdf is None) == (example is None):
        raise ModelError("give exactly one of urdf or example")
    dirs = [str(p) for p in package_dirs]
    if example is not None:
        path, example_dirs = example_urdf(example)
        dirs = dirs + example_dirs
    else:
        path = Path(urdf)  # type: ignore[arg-type]
    robot = RobotModel.from_urdf(path, package_dirs=dirs, gravity=gravity, lock=locked_joints)
    return robot


# ---------------------------------------------------------------------- batches
class BatchDynamics:
    """RNEA and ABA of one model at B states at once (pin.ModelPool, rneaInParallel /
    abaInParallel with OpenMP `threads`): for the batched simulator (blf_pin.batch).

    Arrays are (B, n) row-major, one run per row; Pinocchio sees their transposes, the (n, B)
    column blocks it takes, without a copy. The pool copies the model (armature, gravity
    included) when it is made; `gravity=False` makes it of a copy without gravity, where
    RNEA(q, 0, x) = M0(q) x and RNEA(q, v, 0) = C0(q, v) v exactly (no G0 to cancel).
    """

    def __init__(self, robot: RobotModel, threads: int = 1, gravity: bool = True) -> None:
        if not (isinstance(threads, int) and threads >= 1):
            raise ModelError(f"BatchDynamics: threads = {threads!r} must be an integer >= 1")
        self.robot = robot
        self.n = robot.n
        self.threads = threads
        model = robot.model
        if not gravity:
            model = pin.Model(model)
            model.gravity.linear = np.zeros(3)
        self._pool = pin.ModelPool(model, threads)
        self._rnea, self._aba = pin.rneaInParallel, pin.abaInParallel

    def rnea_into(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[i] = M0(q_i) a_i + C0(q_i, v_i) v_i + G0(q_i) [N m] for every row i; returns out.
        All (B, n) C-contiguous float arrays."""
        self._rnea(self.threads, self._pool, q.T, v.T, a.T, out.T)
        return out

    def aba_into(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[i] = M0(q_i)^-1 (tau_i - C0 v_i - G0) [rad/s^2] for every row i; returns out."""
        self._aba(self.threads, self._pool, q.T, v.T, tau.T, out.T)
        return out

    def coriolis_times(self, q: np.ndarray, v: np.ndarray, b: np.ndarray) -> np.ndarray:
        """C0(q_i, v_i) b_i per row by polarisation (DESIGN.md section 8) [N m]:

            C(q, v) b = (RNEA(q, v + b, 0) - RNEA(q, v - b, 0)) / 4

        (the velocity term of RNEA is a symmetric bilinear form c(q; v, w) with C(q, v) w =
        c(q; v, w) in Pinocchio's factorisation, and the gravity term cancels). Its rounding
        error is ~1e-16 (|v| + |b|)^2 / |v| |b| relative: fine unless |v| and |b| are far apart.
        """
        B = q.shape[0]
        Q = np.concatenate([q, q])
        V = np.concatenate([v + b, v - b])
        out = np.empty_like(Q)
        self.rnea_into(Q, V, np.zeros_like(Q), out)
        return (out[:B] - out[B:]) * 0.25
