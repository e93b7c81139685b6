"""The viewer's scene: the arm, its reference ghost and the |e1|/k_q readouts, as meshcat commands.

Shared by the live viewer (live.py) and the replay (replay.py): the static scene, the
per-frame transforms of its moving nodes, the colours of the readout, the msgpack encoding
of transforms and the decimation of frames by simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import meshcat
import meshcat.geometry as mg
import numpy as np
import umsgpack

from ..exceptions import BlfError
from ..model import RobotModel


class ViewerError(BlfError):
    """The viewer cannot start: no server at the given address, bad option, nothing recorded."""


ROBOT = "blf/robot"
GHOST = "blf/ghost"
READOUT = "blf/readout"
GHOST_RGBA = (0.30, 0.80, 0.45, 0.30)  # the reference arm: translucent green
CAMERA_FOV = 30.0  # [deg] vertical; narrower than meshcat's 75: less perspective distortion
BACKGROUND = (1.0, 1.0, 1.0)  # solid white: a clean screenshot, an easy pixel test
# |e1|/k_q -> colour of the readout bar: green, yellow from 0.6, red from 0.9.
_RATIO_STOPS = np.array([0.0, 0.6, 0.9])
_RATIO_COLOURS = np.array([[0.15, 0.70, 0.30], [0.95, 0.78, 0.10], [0.85, 0.10, 0.10]])
_COLOUR_LEVELS = 20  # live: a bar's colour is re-sent only when round(ratio * 20) changes


def ratio_colour(ratio: np.ndarray | float) -> np.ndarray:
    """RGB in [0, 1] (shape (..., 3)) of the readout for |e1|/k_q = ratio (clipped to [0, 1])."""
    r = np.clip(np.asarray(ratio, dtype=float), 0.0, 1.0)
    return np.stack([np.interp(r, _RATIO_STOPS, _RATIO_COLOURS[:, c]) for c in range(3)], axis=-1)


def bound_ratio(e1: np.ndarray, kq: np.ndarray) -> np.ndarray:
    """|e1| / k_q per joint: 0 where k_q = inf, 1 where k_q <= 0 (an infeasible bound)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(e1) / kq
    r = np.where(np.asarray(kq) > 0.0, r, 1.0)
    return np.nan_to_num(r, nan=1.0, posinf=1.0)


def _ratio(e1: float, kq: float) -> float:
    """bound_ratio for one joint, in plain floats (the live viewer's per-frame path)."""
    if kq > 0.0:
        r = abs(e1) / kq  # 0 for k_q = inf
        return r if r == r else 1.0  # nan (e1 not finite) reads as "at the bound"
    return 1.0


def _colour_command(path: str, ratio: float) -> tuple[bytes, bytes, bytes]:
    rgb = [float(c) for c in ratio_colour(ratio)]
    full = f"/meshcat/{path}"
    data = umsgpack.packb({"type": "set_property", "path": full, "property": "color", "value": [*rgb, 1.0]})
    return b"set_property", full.encode(), data


def _check_fps(fps: float) -> float:
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ViewerError(f"fps must be a positive number of frames per simulated second, got {fps!r}")
    return float(fps)


# ----------------------------------------------------------------------------- scene
class _CommandLog:
    """A meshcat window that keeps the packed commands instead of sending them."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, str, bytes]] = []  # (type, path, msgpack)

    def send(self, command: object) -> None:
        data = command.lower()  # type: ignore[attr-defined]
        self.commands.append((data["type"], data["path"], umsgpack.packb(data)))


class _Scene:
    """The static part of the scene and the per-frame transforms of its moving nodes.

    Moving nodes, in this order: robot joints (n), ghost joints (n), then with `readout` the
    readout bars (n). The replay draws its readout in HTML instead (readout=False). The camera
    frames the layout in a pane of width/height `aspect` or wider.
    """

    def __init__(self, robot: RobotModel, vis: meshcat.Visualizer, frame: np.ndarray | None = None, *,
                 readout: bool = True, aspect: float = 4.0 / 3.0) -> None:
        self.robot = robot
        n = self.n = robot.n
        vis["blf"].delete()
        robot.load_meshcat_visuals(vis, ROBOT)
        robot.load_meshcat_visuals(vis, GHOST, rgba=GHOST_RGBA, moving_only=True)
        names = [p.rsplit("/", 1)[-1] for p in robot.meshcat_node_names("")]
        self.bar_paths = [f"{READOUT}/{name}/bar" for name in names] if readout else []
        self.paths = [*robot.meshcat_node_names(ROBOT), *robot.meshcat_node_names(GHOST), *self.bar_paths]

        # Layout in the x-z plane (the camera looks along +y): the box around the visuals'
        # origins over the configurations to frame, with a margin for the visuals' size.
        configurations = np.atleast_2d(robot.neutral() if frame is None else np.asarray(frame, dtype=float))
        configurations = configurations[:: max(1, len(configurations) // 100)]
        pts = np.vstack([np.zeros((1, 3)), *(robot.compute_visual_origins(q) for q in configurations)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        margin = 0.08 * float(np.max(hi - lo)) + 0.02  # [m]
        x0, x1 = lo[0] - margin, hi[0] + margin
        z0, z1 = lo[2] - margin, hi[2] + margin
        top = z1
        if readout:
            # Readouts above: per joint a label, then a track whose full length is the bound;
            # sized on the larger side of the arm's box, so that a tall arm's labels stay legible.
            size = max(x1 - x0, z1 - z0)
            bar_h = self.bar_h = 0.035 * size
            row = 1.8 * bar_h
            label_w = 0.3 * size
            self.bar_len = 0.62 * size
            self.bar_x = x0 + label_w + 0.02 * size
            x1 = max(x1, self.bar_x + self.bar_len + 0.02 * size)
            top = z1 + row * (n + 1)
            self.bar_z = [top - row * (j + 1.5) for j in range(n)]
            labels = [(READOUT + "/header", "|e1| / k_q", top - 0.5 * row, self.bar_x + 0.5 * label_w)]
            for j, (name, text) in enumerate(zip(names, short_names(names), strict=True)):
                node = vis[f"{READOUT}/{name}"]
                z = self.bar_z[j]
                node["track"].set_object(mg.Box([self.bar_len, 0.002, 1.3 * bar_h]),
                                         mg.MeshBasicMaterial(color=0xE6E6E6))
                node["track"].set_transform(_translation(self.bar_x + self.bar_len / 2, 0.01, z))
                node["limit"].set_object(mg.Box([0.006 * size, 0.004, 1.6 * bar_h]),
                                         mg.MeshBasicMaterial(color=0x880000))
                node["limit"].set_transform(_translation(self.bar_x + self.bar_len, 0.0, z))
                node["bar"].set_object(mg.Box([1.0, 0.01, bar_h]), mg.MeshBasicMaterial(color=_hex(ratio_colour(0.0))))
                labels.append((f"{READOUT}/{name}/label", text, z, x0 + label_w / 2))
            for path, text, z, x in labels:
                # meshcat's "_text" texture: a 256 x 256 canvas, the text centred and shrunk to fit.
                texture = mg.GenericTexture({"type": "_text", "text": text, "font_size": 48,
                                             "font_face": "sans-serif"})
                material = mg.MeshBasicMaterial(map=texture, transparent=True, depthWrite=False)
                vis[path].set_object(_Plane(label_w, label_w), material)
                # The text sits on the canvas' middle line: lower the plane to centre the glyphs.
                vis[path].set_transform(_translation(x, 0.0, z - 0.055 * label_w) @ _rot_x(math.pi / 2))  # faces -y
        width = x1 - x0

        # Background, grid and axes off; camera looking along +y at the centre of the layout.
        vis["/Background"].set_property("top_color", list(BACKGROUND))
        vis["/Background"].set_property("bottom_color", list(BACKGROUND))
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        cx, cy, cz = 0.5 * (x0 + x1), 0.5 * (lo[1] + hi[1]), 0.5 * (z0 + top)
        half_h, half_w = 0.5 * (top - z0), 0.5 * width
        tan = math.tan(math.radians(CAMERA_FOV / 2))
        dist = 1.05 * max(half_h / tan, half_w / (tan * aspect))  # fits a pane of that aspect or wider
        dist += cy - lo[1] + margin  # from the front of the box, not its middle
        # meshcat's orbit controls look at the world origin whatever /Cameras/default's
        # transform: move the scene so that the centre of the layout is at the origin, and
        # place the camera in its parent frame (rotated +90 deg about x: (x, z, -y) of the
        # world), i.e. at -y, looking along +y with z up.
        vis["blf"].set_transform(_translation(-cx, -cy, -cz))
        vis["/Cameras/default"].set_transform(np.eye(4))
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("fov", CAMERA_FOV)
        camera.set_property("position", [0.0, 0.0, float(dist)])

        self._bar = np.tile(np.eye(4), (n, 1, 1))
        for j in range(n if readout else 0):
            self._bar[j, 2, 3] = self.bar_z[j]

    def transforms(
        self, q: np.ndarray, xd: np.ndarray, ratio: Sequence[float] | np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """Fill out (len(paths) x 4 x 4): robot joints at q, ghost joints at xd, bars at the ratios."""
        n = self.n
        self.robot.compute_joint_placements(q, out[:n])
        self.robot.compute_joint_placements(xd, out[n : 2 * n])
        if not self.bar_paths:
            return out
        for j, r in enumerate(ratio):
            length = max(min(float(r), 1.0), 1e-3) * self.bar_len  # a scale of 0 is singular
            bar = out[2 * n + j]
            bar[:] = self._bar[j]
            bar[0, 0] = length
            bar[0, 3] = self.bar_x + 0.5 * length
        return out


def short_names(names: Sequence[str]) -> list[str]:
    """Joint names without the prefix they all share up to an underscore ("panda_joint1" ->
    "joint1"), when that leaves them distinct and non-empty: shorter labels, larger glyphs."""
    if len(names) < 2:
        return list(names)
    common = names[0]
    for name in names[1:]:
        while not name.startswith(common):
            common = common[:-1]
    cut = common.rfind("_") + 1
    short = [name[cut:] for name in names]
    return short if cut and all(short) and len(set(short)) == len(short) else list(names)


class _Plane(mg.Geometry):
    """three.js PlaneGeometry (meshcat 0.3.2 has none): width x height [m] in the local x-y plane."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width, self.height = width, height

    def lower(self, object_data: object) -> dict:
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width, "height": self.height,
                "widthSegments": 1, "heightSegments": 1}


def _translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[1:3, 1:3] = ((c, -s), (s, c))
    return m


def _hex(rgb: np.ndarray) -> int:
    r, g, b = (int(round(255 * float(c))) for c in rgb)
    return (r << 16) + (g << 8) + b


class _TransformEncoder:
    """msgpack `set_transform` commands for fixed paths, packed with numpy (~1 us each).

    Byte-identical to meshcat's own packing (umsgpack of SetTransform.lower()): a prefix
    for the keys and the path, then a 16-element array of float64 (0xcb + big endian).
    """

    _DTYPE = np.dtype([("tag", "u1"), ("value", ">f8")])

    def __init__(self, paths: list[str]) -> None:
        self.paths = [f"/meshcat/{p}".encode() for p in paths]
        self.prefixes = []
        for p in self.paths:
            packed = umsgpack.packb({"type": "set_transform", "path": p.decode(), "matrix": [0.0] * 16})
            self.prefixes.append(packed[: -16 * 9])
        self._buf = np.zeros((len(paths), 16), self._DTYPE)
        self._buf["tag"] = 0xCB

    def encode(self, matrices: np.ndarray) -> list[bytes]:
        self._buf["value"] = matrices.transpose(0, 2, 1).reshape(len(self.paths), 16)  # column-major
        raw = self._buf.tobytes()
        return [prefix + raw[144 * i : 144 * (i + 1)] for i, prefix in enumerate(self.prefixes)]


class _FrameClock:
    """Decimation by simulated time: is t the first step at or after the next frame time?"""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.next_t = -math.inf

    def due(self, t: float) -> bool:
        if t < self.next_t:
            return False
        self.next_t = (math.floor(t * self.fps + 1e-9) + 1) / self.fps
        return True


