"""MuJoCo as the plant engine: the same URDF, another simulator (optional extra `mujoco`).

The plant's RobotModel (its `urdf_xml`, locked joints, gravity and armature) is loaded
into MuJoCo with its URDF compiler and stepped with MuJoCo's own RK4 at the control
period dt, the torque applied as generalised forces held over the step:

    M(q) q'' + C(q, q') q' + G(q) = tau + tau_passive + J^T lambda          [N m]

where tau_passive is MuJoCo's joint damping (viscous friction b q') and J^T lambda its
constraint forces: joint limits and dry friction (`frictionloss`), and contacts if asked
for. What differs from the Pinocchio plant is listed in docs/mujoco.md.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from .exceptions import MissingExtra, ModelError
from .friction import Friction
from .model import RobotModel
from .urdf import UNBOUNDED

FEATURE = "the MuJoCo plant"  # MissingExtra(FEATURE, "mujoco", "mujoco") when mujoco is not installed
# MuJoCo's URDF compiler: keep one body per URDF link (fusestatic off), inertias as written
# (no balancing), absolute mesh paths as blf_pin.urdf resolved them (no path stripping).
_COMPILER = {"discardvisual": "true", "fusestatic": "false", "balanceinertia": "false", "strippath": "false",
             "angle": "radian"}


def _import_mujoco():
    try:
        import mujoco
    except ImportError:
        raise MissingExtra(FEATURE, "mujoco", "mujoco") from None
    return mujoco


def mujoco_urdf(robot: RobotModel, *, urdf_dynamics: bool = True, contacts: bool = False) -> str:
    """The robot's URDF text as MuJoCo's compiler should read it.

    Unbounded revolute joints (blf_pin.urdf's normal form of `continuous`) become continuous
    again; visuals go; collisions go unless `contacts`; <dynamics> (damping, friction) go
    unless `urdf_dynamics`; a <mujoco><compiler .../></mujoco> element sets _COMPILER.
    """
    root = ET.fromstring(robot.urdf_xml)
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("type") == "revolute" and limit is not None and \
                abs(float(limit.get("lower", "0"))) >= UNBOUNDED and abs(float(limit.get("upper", "0"))) >= UNBOUNDED:
            joint.set("type", "continuous")
            for key in ("lower", "upper"):
                limit.attrib.pop(key, None)
        if not urdf_dynamics:
            for dynamics in joint.findall("dynamics"):
                joint.remove(dynamics)
    for link in root.iter("link"):
        for kind in ("visual",) if contacts else ("visual", "collision"):
            for element in link.findall(kind):
                link.remove(element)
    mj = root.find("mujoco")
    if mj is None:
        mj = ET.SubElement(root, "mujoco")
    compiler = mj.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(mj, "compiler")
    compiler.attrib.update(_COMPILER)
    return ET.tostring(root, encoding="unicode")


def _first_line(error: Exception) -> str:
    text = str(error).strip()
    return text.splitlines()[0].removeprefix("Error: ") if text else type(error).__name__


class MujocoPlant:
    """The plant stepped by MuJoCo (Plant protocol: reset, q, dq, step).

    `model` is the plant's RobotModel (blf_pin.mismatch.plant_model for a mismatched one);
    joints are mapped to MuJoCo's by name, in the model's order. `friction` becomes MuJoCo's
    joint damping (viscous, added to the URDF's) and frictionloss (Coulomb). With
    `urdf_dynamics` False the URDF's <dynamics> damping and friction are ignored; with
    `contacts` False (default) MuJoCo computes no contacts (the Pinocchio plant has none).
    """

    def __init__(
        self,
        model: RobotModel,
        dt: float,
        *,
        friction: Friction | None = None,
        urdf_dynamics: bool = True,
        contacts: bool = False,
    ) -> None:
        mujoco = _import_mujoco()
        self._mujoco = mujoco
        source = model.source or model.name
        if not model.urdf_xml:
            raise ModelError(f"{source}: the MuJoCo plant needs a robot read from a URDF file")
        if not (np.isfinite(dt) and dt > 0):
            raise ModelError(f"MuJoCo plant: dt must be finite and > 0 s, got {dt}")
        self.n: int = model.n
        self.joint_names: tuple[str, ...] = model.joint_names
        self.dt = float(dt)
        try:
            spec = mujoco.MjSpec.from_string(mujoco_urdf(model, urdf_dynamics=urdf_dynamics, contacts=contacts))
            for name, value in model.locked.items():
                _weld(mujoco, spec, name, value)
            names = {j.name for j in spec.joints}
            extra = sorted(names - set(self.joint_names))
            if extra or len(names) != self.n:
                raise ModelError(f"{source}: MuJoCo's joints {sorted(names)} are not the model's "
                                 f"{list(self.joint_names)}")
            armature = model.armature
            for i, name in enumerate(self.joint_names):
                joint = spec.joint(name)
                joint.armature = float(armature[i])
                if friction is not None:
                    damping = np.atleast_1d(np.array(joint.damping, dtype=float))  # MuJoCo 4: [linear, ...]
                    damping[0] += friction.viscous[i]
                    joint.damping = damping if np.ndim(joint.damping) else float(damping[0])
                    joint.frictionloss = float(joint.frictionloss) + float(friction.coulomb[i])
            spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
            spec.option.timestep = self.dt
            spec.option.gravity = np.asarray(model.gravity, dtype=float)
            if not contacts:
                spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
            self.mj_model = spec.compile()
        except ModelError:
            raise
        except (ValueError, RuntimeError) as error:
            raise ModelError(f"{source}: MuJoCo cannot compile this URDF: {_first_line(error)}") from None
        m = self.mj_model
        if m.nq != self.n or m.nv != self.n:
            raise ModelError(f"{source}: MuJoCo has nq = {m.nq}, nv = {m.nv} for {self.n} joints")
        ids = [m.joint(name).id for name in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in ids])
        self._vadr = np.array([m.jnt_dofadr[j] for j in ids])
        self._ordered = bool(np.array_equal(self._qadr, np.arange(self.n))
                             and np.array_equal(self._vadr, np.arange(self.n)))
        self.mj_data = mujoco.MjData(m)
        self._q = np.zeros(self.n)
        self._dq = np.zeros(self.n)
        self._forward = mujoco.mj_forward
        self._rk4 = mujoco.mj_RungeKutta

    # ------------------------------------------------------------------ Plant protocol
    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Start from (q0 [rad], q'0 [rad/s]) at t = 0, MuJoCo's warm start cleared."""
        d = self.mj_data
        self._mujoco.mj_resetData(self.mj_model, d)
        d.qpos[self._qadr] = q0
        d.qvel[self._vadr] = dq0
        self._read()

    @property
    def q(self) -> np.ndarray:
        """Current position [rad], model order: a new array after every step (a kept one stays as it was)."""
        return self._q

    @property
    def dq(self) -> np.ndarray:
        """Current velocity [rad/s], model order: a new array after every step."""
        return self._dq

    def step(self, t: float, tau: np.ndarray) -> np.ndarray:
        """q'' at (t, q, q') under tau [N m] held over the step (constraint forces included)
        [rad/s^2]; then one MuJoCo RK4 step to t + dt (exactly what mj_step does for RK4)."""
        d = self.mj_data
        d.time = t
        if self._ordered:
            d.qfrc_applied[:] = tau
        else:
            d.qfrc_applied[self._vadr] = tau
        self._forward(self.mj_model, d)
        ddq = d.qacc.copy() if self._ordered else d.qacc[self._vadr]
        self._rk4(self.mj_model, d, 4)
        self._read()
        return ddq

    # ------------------------------------------------------------------ inspection
    def mass_matrix(self) -> np.ndarray:
        """MuJoCo's M(q) at the current state, model order [kg m^2] (after a step or reset)."""
        d = self.mj_data
        self._forward(self.mj_model, d)
        M = np.zeros((self.n, self.n))
        self._mujoco.mj_fullM(self.mj_model, d, M)
        return M[np.ix_(self._vadr, self._vadr)]

    def _read(self) -> None:
        d = self.mj_data
        if self._ordered:
            self._q = d.qpos.copy()
            self._dq = d.qvel.copy()
        else:
            self._q = d.qpos[self._qadr]
            self._dq = d.qvel[self._vadr]


def _weld(mujoco, spec, name: str, value: float) -> None:
    """Remove joint `name`, fixing its body where the joint's value puts it [rad or m]."""
    joint = spec.joint(name)
    if joint is None:
        return  # not in the URDF MuJoCo read: nothing to weld
    body = joint.parent
    if value != 0.0:
        axis = np.asarray(joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        pos, quat = np.asarray(body.pos, dtype=float), np.asarray(body.quat, dtype=float)
        if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
            shift, turn = axis * value, np.array([1.0, 0.0, 0.0, 0.0])
        elif joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            turn = np.zeros(4)
            mujoco.mju_axisAngle2Quat(turn, axis, value)
            p = np.asarray(joint.pos, dtype=float)
            rotated = np.zeros(3)
            mujoco.mju_rotVecQuat(rotated, p, turn)
            shift = p - rotated  # the rotation is about the axis through the joint's position
        else:
            raise ModelError(f"cannot lock MuJoCo joint {name!r} of type {joint.type}")
        moved = np.zeros(3)
        mujoco.mju_rotVecQuat(moved, shift, quat / np.linalg.norm(quat))
        new_quat = np.zeros(4)
        mujoco.mju_mulQuat(new_quat, quat, turn)
        body.pos = pos + moved
        body.quat = new_quat
    for eq in list(spec.equalities):  # <mimic> couplings naming the joint
        if name in (eq.name1, eq.name2):
            spec.delete(eq)
    spec.delete(joint)
