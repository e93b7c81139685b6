"""Reading and checking URDF files before Pinocchio sees them (yourdfpy + ElementTree).

Pinocchio reports broken files and missing meshes poorly; this module gives one-line
messages instead, and normalises the XML it hands over:

- `continuous` joints (no limits) become `revolute` with unbounded limits, so that every
  joint is 1-DoF with nq = nv = 1 (Pinocchio would model them as cos/sin pairs, nq = 2);
- mesh file names are resolved (package://, file://, relative to the URDF) to absolute paths.

Missing meshes do not stop a simulation (dynamics do not need them): they become warnings,
and the viewer reports that it has no geometry to show.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .exceptions import ModelError

# Limits written for continuous joints: read back as "no limit" (|value| >= 1e300).
UNBOUNDED = 1e300
SUPPORTED = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class UrdfSource:
    """A checked URDF: its normalised XML, joint types and what could not be resolved."""

    path: Path
    xml: str
    joint_types: dict[str, str]  # joint name -> URDF type, in file order
    warnings: tuple[str, ...]


def resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[str]) -> Path | None:
    """The file a mesh URI names, or None: package://PKG/REST in each package folder
    (as PKG/REST or REST), file://PATH, or a path relative to the URDF's folder."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        package, _, inner = rest.partition("/")
        for d in package_dirs:
            for candidate in (Path(d) / package / inner, Path(d) / inner):
                if candidate.is_file():
                    return candidate.resolve()
        return None
    if filename.startswith("file://"):
        path = Path(filename[len("file://"):])
    else:
        path = Path(filename)
        if not path.is_absolute():
            path = urdf_dir / path
    return path.resolve() if path.is_file() else None


def read_urdf(path: str | Path, package_dirs: Sequence[str] = ()) -> UrdfSource:
    """Parse and check a URDF file; raise ModelError with one line naming what is wrong."""
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
        root = ET.fromstring(text)
    except (OSError, UnicodeDecodeError) as error:
        raise ModelError(f"{path}: cannot read the URDF: {error}") from None
    except ET.ParseError as error:
        raise ModelError(f"{path}: malformed XML: {error}") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: the root element is <{root.tag}>, a URDF needs <robot>")
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  filename_handler=yourdfpy.filename_handler_null)
    except Exception as error:  # yourdfpy raises assorted types for broken files
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ModelError(f"{path}: not a valid URDF: {first}") from None
    if not urdf.validate(validation_fn=lambda errors: len(errors) == 0):
        raise ModelError(f"{path}: not a valid URDF: {urdf.errors[0].message}")

    robot = urdf.robot
    links = {link.name for link in robot.links}
    if not links:
        raise ModelError(f"{path}: the URDF has no <link>")
    children: set[str] = set()
    joint_types: dict[str, str] = {}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ModelError(f"{path}: joint '{joint.name}' names {role} link '{link}', which does not exist")
        if joint.child in children:
            raise ModelError(f"{path}: link '{joint.child}' is the child of two joints")
        children.add(joint.child)
        joint_types[joint.name] = joint.type
    roots = sorted(links - children)
    if len(roots) != 1:
        raise ModelError(f"{path}: the links form {len(roots)} trees (roots {roots}); a URDF needs exactly one root")

    # Normalise: continuous -> revolute without bounds; meshes -> absolute paths.
    urdf_dir = path.parent.resolve()
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-UNBOUNDED))
            limit.set("upper", repr(UNBOUNDED))
    missing: list[str] = []
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for element in link.iter(kind):
                for mesh in element.iter("mesh"):
                    name = mesh.get("filename", "")
                    found = resolve_mesh(name, urdf_dir, package_dirs)
                    if found is None:
                        missing.append(f"{link.get('name')}/{kind}: {name}")
                    else:
                        mesh.set("filename", str(found))
    warnings: list[str] = []
    if missing:
        dirs = ", ".join(os.fspath(d) for d in package_dirs) or "none given"
        warnings.append(f"{path}: {len(missing)} mesh file(s) not found (first: {missing[0]}; package_dirs: {dirs}); "
                        "the dynamics do not need them, the viewer cannot show the robot")
    return UrdfSource(path=path, xml=ET.tostring(root, encoding="unicode"), joint_types=joint_types,
                      warnings=tuple(warnings))
