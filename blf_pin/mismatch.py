"""A plant that is not the controller's model, and the disturbance that difference makes.

The controller keeps its nominal model M0, C0, G0 (the scenario's robot); the plant is
another RobotModel: the same URDF with links made heavier, a payload, rotor inertia, or a
different URDF altogether. Per link L with scale s (mass and rotational inertia together,
the centre of mass unchanged):

    m_L -> s m_L,   I_L -> s I_L                                  [kg], [kg m^2]

A payload is a rigid body fixed to a link's frame: mass m [kg] at `com` [m] (link axes),
with inertia I_c [kg m^2] about its centre (zero: a point mass). Both are written into the
URDF text (edit_urdf), so Pinocchio and MuJoCo read the same modified arm. Armature J_a
[kg m^2] (rotor inertia reflected to the joint) adds diag(J_a) to M(q).

The plant's dynamics are M(q) q'' + C(q, q') q' + G(q) = tau + tau_extra; what the
controller's observer faces is the lumped difference (paper eq. 14-16, nominal model on
the left):

    f = M0(q) q'' + C0(q, q') q' + G0(q) - tau                    [N m]

with q'' the plant's actual acceleration (`lumped_disturbance`).
"""

from __future__ import annotations

import difflib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from .exceptions import ModelError
from .model import RobotModel, example_urdf
from .urdf import breaks_triangle

_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class Payload:
    """A rigid body fixed to `link`: mass [kg] at com [m] in the link's frame."""

    link: str
    mass: float  # [kg] > 0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m], link axes
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (ixx, iyy, izz) about com [kg m^2]; 0 = point mass

    def __post_init__(self) -> None:
        com = tuple(float(c) for c in np.asarray(self.com, dtype=float).ravel())
        inertia = tuple(float(c) for c in np.asarray(self.inertia, dtype=float).ravel())
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ModelError(f"payload on {self.link!r}: mass must be finite and > 0 kg, got {self.mass}")
        if len(com) != 3 or not np.all(np.isfinite(com)):
            raise ModelError(f"payload on {self.link!r}: com must be [x, y, z] in m, got {list(com)}")
        if not (len(inertia) == 3 and np.all(np.isfinite(inertia)) and min(inertia) >= 0):
            raise ModelError(f"payload on {self.link!r}: inertia must be [ixx, iyy, izz] >= 0 kg m^2 (principal "
                             f"moments about com), got {list(inertia)}")
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)


@dataclass(frozen=True)
class Mismatch:
    """How the plant differs from the URDF it is read from (all optional)."""

    mass_scale: Mapping[str, float] = field(default_factory=dict)  # link -> s > 0 (mass and inertia)
    payloads: tuple[Payload, ...] = ()
    armature: Sequence[float] | Mapping[str, float] | None = None  # per joint [kg m^2], list or name -> value

    def __post_init__(self) -> None:
        for link, s in self.mass_scale.items():
            if not (isinstance(s, (int, float)) and np.isfinite(s) and s > 0):
                raise ModelError(f"mass scale of link {link!r} must be a finite number > 0, got {s!r}")
        object.__setattr__(self, "mass_scale", dict(self.mass_scale))
        object.__setattr__(self, "payloads", tuple(self.payloads))

    @property
    def edits_urdf(self) -> bool:
        return bool(self.mass_scale or self.payloads)


def edit_urdf(xml: str, mismatch: Mismatch, source: str = "<urdf>") -> str:
    """The URDF text with link masses scaled and payloads added as fixed child links.

    Each payload becomes `<link name="payload_<i>_<link>">` with its <inertial>, fixed to
    its link by `<joint name="payload_<i>_<link>_joint" type="fixed">` at the link's origin.
    """
    root = ET.fromstring(xml)
    links = {name: link for link in root.iter("link") if (name := link.get("name")) is not None}

    def find(name: str, what: str) -> ET.Element:
        if name not in links:
            close = difflib.get_close_matches(name, list(links), n=3, cutoff=0.5)
            hint = f"did you mean {', '.join(repr(c) for c in close)}? " if close else ""
            raise ModelError(f"{source}: {what} names link {name!r}, which does not exist; {hint}"
                             f"links are: {', '.join(links)}")
        return links[name]

    for name, s in mismatch.mass_scale.items():
        inertial = find(name, "scale.mass").find("inertial")
        mass = None if inertial is None else inertial.find("mass")
        if inertial is None or mass is None:
            raise ModelError(f"{source}: scale.mass names link {name!r}, which has no <inertial> mass to scale")
        mass.set("value", repr(float(mass.get("value", "0")) * s))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in _INERTIA:
                inertia.set(key, repr(float(inertia.get(key, "0")) * s))
    for i, p in enumerate(mismatch.payloads):
        find(p.link, "payload")
        name = f"payload_{i}_{p.link}"
        link = ET.SubElement(root, "link", {"name": name})
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", {"xyz": " ".join(repr(c) for c in p.com), "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": repr(p.mass)})
        ixx, iyy, izz = p.inertia
        ET.SubElement(inertial, "inertia", {"ixx": repr(ixx), "ixy": "0", "ixz": "0", "iyy": repr(iyy),
                                            "iyz": "0", "izz": repr(izz)})
        joint = ET.SubElement(root, "joint", {"name": f"{name}_joint", "type": "fixed"})
        ET.SubElement(joint, "parent", {"link": p.link})
        ET.SubElement(joint, "child", {"link": name})
        ET.SubElement(joint, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    return ET.tostring(root, encoding="unicode")


def check_joints(plant: RobotModel, robot: RobotModel) -> None:
    """Raise ModelError unless the plant's joints are the robot's, by name and in order."""
    if plant.joint_names != robot.joint_names:
        raise ModelError(f"plant {plant.source or plant.name}: its joints {list(plant.joint_names)} do not match "
                         f"the robot's {list(robot.joint_names)} (by name, in order)")


def plant_model(
    robot: RobotModel,
    mismatch: Mismatch | None = None,
    *,
    urdf: str | Path | None = None,
    example: str | None = None,
    package_dirs: Sequence[str | Path] = (),
    locked_joints: Sequence[str] | Mapping[str, float] | None = None,
) -> RobotModel:
    """The plant's RobotModel: the robot's own URDF (default), another URDF or an
    example-robot-data arm, with the mismatch applied; gravity is the robot's.

    Locked joints default to the robot's. The plant's joints must be the robot's by name.
    """
    if urdf is not None and example is not None:
        raise ModelError("plant: give at most one of urdf or example")
    mismatch = mismatch or Mismatch()
    if urdf is None and example is None:
        if not robot.urdf_xml:
            raise ModelError(f"{robot.source or robot.name}: this robot was not read from a URDF file; "
                             "give the plant's urdf or example")
        path: Path = Path(robot.source)
        dirs = list(robot.package_dirs)
    elif example is not None:
        path, example_dirs = example_urdf(example)
        dirs = [str(d) for d in package_dirs] + example_dirs
    else:
        path, dirs = Path(urdf), [str(d) for d in package_dirs]  # type: ignore[arg-type]
    lock = robot.locked if locked_joints is None else locked_joints
    edit = partial(edit_urdf, mismatch=mismatch, source=str(path)) if mismatch.edits_urdf else None
    plant = RobotModel.from_urdf(path, package_dirs=dirs, gravity=robot.gravity, lock=lock or None, edit=edit)
    check_joints(plant, robot)
    impossible = [p for p in mismatch.payloads if breaks_triangle(p.inertia)]
    if impossible:  # positive semi-definite all the same: a warning, as for a URDF's (blf_pin.urdf)
        plant.warnings = (*plant.warnings, *(
            f"{plant.source}: payload on {p.link!r}: the principal inertia moments {list(p.inertia)} kg m^2 break the "
            "triangle inequality (the largest exceeds the sum of the other two): no rigid body has them; the "
            "dynamics are those of the tensor as written" for p in impossible))
    if mismatch.armature is not None:
        a = mismatch.armature
        if isinstance(a, Mapping):
            unknown = [k for k in a if k not in plant.joint_names]
            if unknown:
                raise ModelError(f"plant armature names joint {unknown[0]!r}; joints are: "
                                 f"{', '.join(plant.joint_names)}")
            a = [float(a.get(name, 0.0)) for name in plant.joint_names]
        plant.set_armature(np.asarray(a, dtype=float))
    return plant


def lumped_disturbance(
    nominal: RobotModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """f = M0(q) q'' + C0(q, q') q' + G0(q) - tau [N m]: one RNEA of the nominal model at the
    plant's actual acceleration q'' [rad/s^2] under the applied torque tau [N m]."""
    return nominal.inverse_dynamics(q, dq, ddq) - tau
