"""Reading and checking URDF files before Pinocchio sees them (yourdfpy + ElementTree).

Pinocchio reports broken files and missing meshes poorly; this module gives one-line
messages instead, and normalises the XML it hands over:

- `continuous` joints (no limits) become `revolute` with unbounded limits, so that every
  joint is 1-DoF with nq = nv = 1 (Pinocchio would model them as cos/sin pairs, nq = 2);
- mesh file names are resolved (package://, file://, relative to the URDF) to absolute paths.

Missing meshes do not stop a simulation (dynamics do not need them): they become warnings,
and the viewer reports that it has no geometry to show. A `package://` mesh whose path leaves
its package folder (`package://pkg/../../x.obj`) is not looked for: its visual or collision
element is dropped, with a warning, so neither Pinocchio nor a replay ever reads that file.

The physics is checked before Pinocchio sees the file (`check_physics`): every mass finite
and > 0 (0 only for a massless link with no inertia), every inertia tensor finite and
positive semi-definite, every moving joint with a non-zero finite axis, and revolute and
prismatic joints with finite limits, lower <= upper. Mimic joints are listed
(`UrdfSource.mimic`): blf-pin refuses them unless they are locked. Two inertia defects are
warnings, not errors, because they leave M0 positive definite (shipped example-robot-data
files have them):

- principal moments I1 <= I2 <= I3 breaking the triangle inequality I3 <= I1 + I2: no rigid
  body has them, but the tensor is positive semi-definite and the dynamics are those of the
  tensor as written;
- a tensor that is not positive semi-definite on a link welded to the world (only fixed, or
  locked, joints between it and the root link, which is the fixed base): its inertia never
  enters M0(q), C0 or G0, so the dynamics ignore it. On a link that moves it is refused.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .exceptions import InputTypeError, ModelError, printable

# Limits written for continuous joints: read back as "no limit" (|value| >= 1e300).
UNBOUNDED = 1e300
MAX_URDF_BYTES = 64 << 20  # the largest example-robot-data URDF is under 1 MiB
SUPPORTED = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class UrdfSource:
    """A checked URDF: its normalised XML, joint types and what could not be resolved."""

    path: Path
    xml: str
    joint_types: dict[str, str]  # joint name -> URDF type, in file order
    warnings: tuple[str, ...]
    mimic: dict[str, str] = field(default_factory=dict)  # moving joint -> the joint it mimics


def resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[str]) -> Path | None:
    """The file a mesh URI names, or None: package://PKG/REST in each package folder
    (as PKG/REST or REST), file://PATH, or a path relative to the URDF's folder."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        package, _, inner = rest.partition("/")
        for d in package_dirs:
            for candidate in (Path(d) / package / inner, Path(d) / inner):
                if inside(candidate, Path(d)) and candidate.is_file():
                    return candidate.resolve()
        return None
    if filename.startswith("file://"):
        path = Path(filename[len("file://"):])
    else:
        path = Path(filename)
        if not path.is_absolute():
            path = urdf_dir / path
    return path.resolve() if path.is_file() else None


def inside(path: Path, folder: Path) -> bool:
    """Whether `path` names an entry below `folder` once '..' is folded (lexically: links the
    folder's owner placed inside it are followed, a path that climbs out is not)."""
    root = os.path.normpath(os.path.abspath(folder))
    return os.path.normpath(os.path.abspath(path)).startswith(root.rstrip(os.sep) + os.sep)


def read_urdf(path: str | Path, package_dirs: Sequence[str] = (), locked: Collection[str] = ()) -> UrdfSource:
    """Parse and check a URDF file; raise ModelError with one line naming what is wrong.
    `locked`: the joints the model will lock (for check_physics)."""
    import yourdfpy

    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"expected a URDF file path, got {type(path).__name__}", key="urdf")
    path = Path(path)
    shown = printable(str(path))
    if not path.is_file():
        raise ModelError(f"URDF file not found: {shown}")
    try:
        if path.stat().st_size > MAX_URDF_BYTES:
            raise ModelError(f"{shown}: {path.stat().st_size} bytes, more than the {MAX_URDF_BYTES >> 20} MiB a URDF "
                             "may have (meshes are separate files)")
        text = path.read_text(encoding="utf-8")
        root = ET.fromstring(text)
    except (OSError, UnicodeDecodeError) as error:
        raise ModelError(f"{shown}: cannot read the URDF: {error}") from None
    except ET.ParseError as error:
        raise ModelError(f"{shown}: malformed XML: {error}") from None
    if root.tag != "robot":
        raise ModelError(f"{shown}: the root element is <{printable(str(root.tag))}>, a URDF needs <robot>")
    physics = check_physics(root, shown, locked)  # before yourdfpy, whose messages do not name the joint
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  filename_handler=yourdfpy.filename_handler_null)
    except Exception as error:  # yourdfpy raises assorted types for broken files
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ModelError(f"{shown}: not a valid URDF: {first}") from None
    if not urdf.validate(validation_fn=lambda errors: len(errors) == 0):
        first = urdf.errors[0]
        raise ModelError(f"{shown}: not a valid URDF: {getattr(first, 'message', None) or first}")

    robot = urdf.robot
    links = {link.name for link in robot.links}
    if not links:
        raise ModelError(f"{shown}: the URDF has no <link>")
    children: set[str] = set()
    joint_types: dict[str, str] = {}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ModelError(f"{shown}: joint '{joint.name}' names {role} link '{link}', which does not exist")
        if joint.child in children:
            raise ModelError(f"{shown}: link '{joint.child}' is the child of two joints")
        children.add(joint.child)
        joint_types[joint.name] = joint.type
    roots = sorted(links - children)
    if len(roots) != 1:
        raise ModelError(f"{shown}: the links form {len(roots)} trees (roots {roots}); a URDF needs exactly one root")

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
    escaping: list[str] = []
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for element in list(link.iter(kind)):
                for mesh in element.iter("mesh"):
                    name = mesh.get("filename", "")
                    if name.startswith("package://") and not _stays_in_package(name):
                        escaping.append(f"{link.get('name')}/{kind}: {name}")
                        link.remove(element)  # Pinocchio would resolve it itself: drop the element
                        break
                    found = resolve_mesh(name, urdf_dir, package_dirs)
                    if found is None:
                        missing.append(f"{link.get('name')}/{kind}: {name}")
                    else:
                        mesh.set("filename", str(found))
    warnings = list(physics.warnings)
    if escaping:
        warnings.append(f"{shown}: {len(escaping)} mesh path(s) leave their package folder and are ignored "
                        f"(first: {escaping[0]})")
    if missing:
        dirs = ", ".join(os.fspath(d) for d in package_dirs) or "none given"
        warnings.append(f"{shown}: {len(missing)} mesh file(s) not found (first: {missing[0]}; package_dirs: {dirs}); "
                        "the dynamics do not need them, the viewer cannot show the robot")
    return UrdfSource(path=path, xml=ET.tostring(root, encoding="unicode"), joint_types=joint_types,
                      warnings=tuple(printable(w) for w in warnings), mimic=physics.mimic)


def _stays_in_package(uri: str) -> bool:
    """package://PKG/REST stays inside the package folder: REST never climbs above it."""
    package, _, inner = uri[len("package://"):].partition("/")
    return bool(package) and package not in (".", "..") and inside(Path("/pkg") / inner, Path("/pkg"))


# ---------------------------------------------------------------------- physics
_TENSOR_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
# Relative slack on the inertia checks: the rounding of tensors printed to 6-9 digits.
_INERTIA_RTOL = 1e-6
# Absolute slack [kg m^2]: a moment within 1e-12 kg m^2 of 0 is 0. In example-robot-data's
# URDFs (measured over all of them) the smallest principal moment that is not noise is 1e-8
# kg m^2 (baxter), while the 54 non-zero moments below 1e-12 are all under 4e-18: rounding
# noise (icub's head: ixz = 2.4e-35 with all else 0, moments -/+2.4e-35, which a slack
# relative to that scale does not absorb). A 1 g sphere of 1 mm radius has 4e-10. What the
# slack lets through shifts M0's eigenvalues by ~1e-12 kg m^2 per link at most, and
# RobotModel checks M0 itself (smallest eigenvalue > 1e-12 of the largest) after this.
_INERTIA_ATOL = 1e-12


@dataclass(frozen=True)
class Physics:
    """What check_physics found that is not an error."""

    mimic: dict[str, str]  # moving joint -> the joint it mimics
    warnings: tuple[str, ...]  # one line each, naming the file


def _floats(file: str, where: str, text: str | None, count: int, default: str) -> list[float]:
    words = (default if text is None else text).split()
    try:
        values = [float(w) for w in words]
    except ValueError:
        values = []
    if len(values) != count:
        raise ModelError(f"{file}: {where}: expected {count} number(s), got {printable(repr(text))[:60]}")
    if not all(math.isfinite(v) for v in values):
        raise ModelError(f"{file}: {where}: must be finite, got {printable(repr(text))[:60]}")
    return values


def inertia_slack(moments: Sequence[float] | np.ndarray) -> float:
    """The slack [kg m^2] of the inertia checks for these principal moments: the larger of
    the relative rounding (_INERTIA_RTOL of the largest |moment|) and the absolute floor."""
    return max(_INERTIA_RTOL * max((abs(m) for m in moments), default=0.0), _INERTIA_ATOL)


def breaks_triangle(moments: Sequence[float] | np.ndarray) -> bool:
    """Principal moments (any order) whose largest exceeds the sum of the other two (beyond the slack)."""
    low, mid, high = sorted(moments)
    return bool(high > low + mid + inertia_slack(moments))


def welded_links(root: ET.Element, locked: Collection[str] = ()) -> set[str]:
    """Links joined to the root link (the fixed base) by fixed (or `locked`) joints only: their
    inertia never enters M0. A file whose links do not form one tree has none (the tree check
    comes later; until then every link counts as moving)."""
    parent: dict[str, tuple[str, bool]] = {}  # child -> (parent, fixed)
    links = {link.get("name", "") for link in root.findall("link")}
    for joint in root.findall("joint"):  # the top level's (a <transmission> names joints too)
        p, c = joint.find("parent"), joint.find("child")
        if p is None or c is None:
            return set()
        child = c.get("link", "")
        if child in parent:
            return set()
        parent[child] = (p.get("link", ""), joint.get("type") == "fixed" or joint.get("name", "") in locked)
    roots = links - set(parent)
    if len(roots) != 1:
        return set()
    welded = set(roots)
    for link in links:
        chain: list[str] = []
        node = link
        while node not in welded and node in parent and len(chain) <= len(links):
            up, fixed = parent[node]
            if not fixed:
                break
            chain.append(node)
            node = up
        if node in welded:
            welded.update(chain)
    return welded


def _links_named(found: list[str]) -> str:
    """"link 'a' (moments)", with how many more and the next three."""
    more = len(found) - 1
    if not more:
        return f"link {found[0]}"
    return f"link {found[0]} (and {more} more: {', '.join(found[1:4])}{', ...' if more > 3 else ''})"


def check_physics(root: ET.Element, file: str, locked: Collection[str] = ()) -> Physics:
    """Check masses, inertias, joint axes and limits (see the module's docstring); raise
    ModelError naming the file, the link or joint and the value. Returns the mimic joints
    and the warnings (impossible but harmless inertias). `locked`: joints that will be
    locked (held fixed), so that the links behind them count as welded when they are."""
    welded: set[str] | None = None  # computed on the first tensor that needs it
    triangle: list[str] = []
    ignored: list[str] = []
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = printable(link.get("name", ""))
        mass_el = inertial.find("mass")
        mass = _floats(file, f"link '{name}' mass", None if mass_el is None else mass_el.get("value"), 1, "0")[0]
        tensor_el = inertial.find("inertia")
        values = {k: _floats(file, f"link '{name}' inertia {k}", None if tensor_el is None else tensor_el.get(k),
                             1, "0")[0] for k in _TENSOR_KEYS}
        xx, xy, xz, yy, yz, zz = (values[k] for k in _TENSOR_KEYS)
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        moments = np.linalg.eigvalsh(inertia)
        scale = float(np.abs(moments).max())
        shown = ", ".join(f"{m:.6g}" for m in moments)
        if mass < 0 or (mass == 0 and scale > _INERTIA_ATOL):
            detail = "a mass must be > 0" if mass < 0 else "a body of no mass has no inertia"
            raise ModelError(f"{file}: link '{name}' has mass {mass:g} kg with principal inertia moments "
                             f"({shown}) kg m^2: {detail}")
        slack = inertia_slack(moments)
        if moments[0] < -slack:
            if welded is None:
                welded = welded_links(root, locked)
            if link.get("name", "") not in welded:
                raise ModelError(f"{file}: link '{name}': the inertia tensor (ixx {xx:g}, iyy {yy:g}, izz {zz:g}, "
                                 f"ixy {xy:g}, ixz {xz:g}, iyz {yz:g}) is not positive semi-definite: principal "
                                 f"moments ({shown}) kg m^2")
            ignored.append(f"'{name}' ({shown})")
        elif breaks_triangle(moments):
            triangle.append(f"'{name}' ({shown})")
    warnings: list[str] = []
    if triangle:
        warnings.append(f"{file}: the principal inertia moments [kg m^2] of {_links_named(triangle)} break the "
                        "triangle inequality (the largest exceeds the sum of the other two): no rigid body has them; "
                        "the dynamics are those of the tensor as written")
    if ignored:
        warnings.append(f"{file}: the inertia tensor of {_links_named(ignored)} is not positive semi-definite "
                        "(principal moments [kg m^2]), on a link welded to the fixed base (only fixed joints to "
                        "the root link): it never enters M0, the dynamics ignore it")
    mimic: dict[str, str] = {}
    for joint in root.iter("joint"):
        kind = joint.get("type")
        if kind not in ("revolute", "continuous", "prismatic"):
            continue
        name = printable(joint.get("name", ""))
        axis_el = joint.find("axis")
        axis = _floats(file, f"joint '{name}' axis", None if axis_el is None else axis_el.get("xyz"), 3, "1 0 0")
        if not any(axis):
            raise ModelError(f"{file}: joint '{name}' ({kind}) has the axis (0, 0, 0): it needs a direction")
        limit = joint.find("limit")
        if kind != "continuous":
            if limit is None:
                raise ModelError(f"{file}: joint '{name}' ({kind}) has no <limit> (lower, upper, effort, velocity); "
                                 "make it continuous for a joint without limits")
            lower = _floats(file, f"joint '{name}' limit lower", limit.get("lower"), 1, "0")[0]
            upper = _floats(file, f"joint '{name}' limit upper", limit.get("upper"), 1, "0")[0]
            if lower > upper:
                raise ModelError(f"{file}: joint '{name}': limit lower = {lower:g} > upper = {upper:g}")
        if limit is not None:
            for key in ("effort", "velocity"):
                value = _floats(file, f"joint '{name}' limit {key}", limit.get(key), 1, "0")[0]
                if value < 0:
                    raise ModelError(f"{file}: joint '{name}': limit {key} = {value:g} must be >= 0")
        mimic_el = joint.find("mimic")
        if mimic_el is not None:
            mimic[joint.get("name", "")] = mimic_el.get("joint", "")
    return Physics(mimic, tuple(warnings))
