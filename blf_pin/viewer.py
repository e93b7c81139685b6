"""Watch a run in meshcat: live streaming (`LiveViewer`) and an offline HTML replay (`Recorder`).

Both are simulator callbacks, called after every control step k (step 0 included) as

    callback(k, t_k, q, x_d, e1, k_q)          e1 = q - x_d, k_q may be inf (unconstrained)

and both render one frame every 1/fps seconds of *simulated* time; on the other steps they
return after one comparison. The scene, under the meshcat path /meshcat/blf:

- `robot`: the arm at q (Pinocchio's MeshcatVisualizer, the URDF's materials);
- `ghost`: the arm at the reference x_d(t), translucent;
- `readout/<joint>`: per joint a bar of length |e1| / k_q (0 when k_q = inf), green while
  the joint is far from its bound, yellow, then red as the ratio approaches 1.

This module is optional (blf_pin/__init__ does not import it) and never prints: the command
line prints the URL. Pinocchio is reached only through `RobotModel` (model.py).
"""

from __future__ import annotations

import atexit
import base64
import math
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import umsgpack
import zmq
from meshcat.servers.zmqserver import VIEWER_ROOT

from ._meshcat_server import BATCH, pack_batch
from .exceptions import BlfError
from .model import RobotModel

__all__ = ["LiveViewer", "Recorder", "ViewerError"]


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

    Moving nodes, in this order: robot joints (n), ghost joints (n), readout bars (n).
    """

    def __init__(self, robot: RobotModel, vis: meshcat.Visualizer, frame: np.ndarray | None = None) -> None:
        self.robot = robot
        n = self.n = robot.n
        vis["blf"].delete()
        robot.load_meshcat_visuals(vis, ROBOT)
        robot.load_meshcat_visuals(vis, GHOST, rgba=GHOST_RGBA, moving_only=True)
        names = [p.rsplit("/", 1)[-1] for p in robot.meshcat_node_names("")]
        self.bar_paths = [f"{READOUT}/{name}/bar" for name in names]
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
        width = x1 - x0
        # Readouts above: per joint a label, then a track whose full length is the bound.
        bar_h = self.bar_h = 0.03 * width
        row = 1.8 * bar_h
        label_w = 0.26 * width
        self.bar_len = 0.62 * width
        self.bar_x = x0 + label_w + 0.02 * width
        top = z1 + row * (n + 1)
        self.bar_z = [top - row * (j + 1.5) for j in range(n)]
        labels = [(READOUT + "/header", "|e1| / k_q", top - 0.5 * row, self.bar_x + 0.5 * label_w)]
        for j, name in enumerate(names):
            node = vis[f"{READOUT}/{name}"]
            z = self.bar_z[j]
            node["track"].set_object(mg.Box([self.bar_len, 0.002, 1.3 * bar_h]), mg.MeshBasicMaterial(color=0xE6E6E6))
            node["track"].set_transform(_translation(self.bar_x + self.bar_len / 2, 0.01, z))
            node["limit"].set_object(mg.Box([0.006 * width, 0.004, 1.6 * bar_h]), mg.MeshBasicMaterial(color=0x880000))
            node["limit"].set_transform(_translation(self.bar_x + self.bar_len, 0.0, z))
            node["bar"].set_object(mg.Box([1.0, 0.01, bar_h]), mg.MeshBasicMaterial(color=_hex(ratio_colour(0.0))))
            labels.append((f"{READOUT}/{name}/label", name, z, x0 + label_w / 2))
        for path, text, z, x in labels:
            # meshcat's "_text" texture: a 256 x 256 canvas, the text centred and shrunk to fit.
            texture = mg.GenericTexture({"type": "_text", "text": text, "font_size": 40, "font_face": "sans-serif"})
            material = mg.MeshBasicMaterial(map=texture, transparent=True, depthWrite=False)
            vis[path].set_object(_Plane(label_w, label_w), material)
            # The text sits on the canvas' middle line: lower the plane to centre the glyphs.
            vis[path].set_transform(_translation(x, 0.0, z - 0.055 * label_w) @ _rot_x(math.pi / 2))  # faces -y

        # Background, grid and axes off; camera looking along +y at the centre of the layout.
        vis["/Background"].set_property("top_color", list(BACKGROUND))
        vis["/Background"].set_property("bottom_color", list(BACKGROUND))
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        cx, cy, cz = 0.5 * (x0 + x1), 0.5 * (lo[1] + hi[1]), 0.5 * (z0 + top)
        half_h, half_w = 0.5 * (top - z0), 0.5 * width
        tan = math.tan(math.radians(CAMERA_FOV / 2))
        dist = 1.05 * max(half_h / tan, half_w / (tan * 4.0 / 3.0))  # fits a 4:3 or wider pane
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
        for j in range(n):
            self._bar[j, 2, 3] = self.bar_z[j]

    def transforms(
        self, q: np.ndarray, xd: np.ndarray, ratio: Sequence[float] | np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """Fill out (3n x 4 x 4): robot joints at q, ghost joints at xd, bars at the ratios."""
        n = self.n
        self.robot.compute_joint_placements(q, out[:n])
        self.robot.compute_joint_placements(xd, out[n : 2 * n])
        for j, r in enumerate(ratio):
            length = max(min(float(r), 1.0), 1e-3) * self.bar_len  # a scale of 0 is singular
            bar = out[2 * n + j]
            bar[:] = self._bar[j]
            bar[0, 0] = length
            bar[0, 3] = self.bar_x + 0.5 * length
        return out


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


# ----------------------------------------------------------------------------- server and link
class _OwnedServer:
    """A loopback-only meshcat server in a child process (blf_pin._meshcat_server)."""

    def __init__(self, timeout: float) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "blf_pin._meshcat_server"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        atexit.register(self.shutdown)
        lines: list[str] = []
        assert self.proc.stdout is not None
        deadline = time.monotonic() + max(timeout, 10.0)  # a cold import of tornado can be slow
        import selectors

        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while len(lines) < 2:
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    self.shutdown()
                    raise ViewerError("the meshcat server did not start within "
                                      f"{max(timeout, 10.0):g} s ({sys.executable} -m blf_pin._meshcat_server)")
                line = self.proc.stdout.readline().decode()
                if not line:
                    code = self.proc.wait()
                    raise ViewerError(f"the meshcat server exited at start-up with code {code} "
                                      f"(run `{sys.executable} -m blf_pin._meshcat_server` to see why)")
                lines.append(line.strip())
        self.proc.stdout.close()  # the server writes nothing more to it
        self.zmq_url = lines[0].removeprefix("zmq_url=")
        self.web_url = lines[1].removeprefix("web_url=")

    def wait(self) -> None:
        self.proc.wait()

    def shutdown(self) -> None:
        if self.proc.poll() is None:
            if self.proc.stdin is not None:
                self.proc.stdin.close()  # end of file: the server stops its loop
            try:
                self.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        atexit.unregister(self.shutdown)


def _probe(zmq_url: str, timeout: float) -> str:
    """Ask the server at zmq_url for its web URL; ViewerError within `timeout` s if none answers.

    meshcat's own client (a blocking REQ socket) would wait forever.
    """
    sock: zmq.Socket = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, int(1000 * timeout))
    sock.setsockopt(zmq.SNDTIMEO, int(1000 * timeout))
    try:
        try:
            sock.connect(zmq_url)
        except zmq.ZMQError as error:
            raise ViewerError(
                f"--zmq-url {zmq_url!r} is not a ZeroMQ address ({error}); e.g. tcp://127.0.0.1:6000"
            ) from None
        try:
            sock.send(b"url")
            return sock.recv().decode()
        except zmq.Again:
            raise ViewerError(
                f"no meshcat server answers at {zmq_url} within {timeout:g} s "
                "(start one with `meshcat-server`, or drop --zmq-url to let blf-pin start its own)"
            ) from None
    finally:
        sock.close()


class _Link:
    """Pipelined commands to a meshcat server: a DEALER socket in front of its REP socket.

    A REQ socket waits a round trip per command (~100 us); this one queues the command and
    returns (~1.5 us), reading the server's replies in batches. When more than `max_inflight`
    commands are unanswered the caller drops frames instead of slowing the loop.
    """

    DRAIN_AT = 256

    def __init__(self, zmq_url: str, *, batch: bool = False) -> None:
        self.batch = batch  # the server understands blf_batch (it is blf_pin._meshcat_server)
        self.sock: zmq.Socket = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 1000)
        self.sock.connect(zmq_url)
        self.inflight = 0
        self._send: Callable[..., object] = self.sock.send

    def send(self, kind: bytes, path: bytes, data: bytes) -> None:
        more = zmq.SNDMORE
        self._send(b"", more)
        self._send(kind, more)
        self._send(path, more)
        self._send(data)
        self.inflight += 1

    def send_frame(self, commands: list[tuple[bytes, bytes, bytes]]) -> None:
        """Several commands: one `blf_batch` message if the server is ours, else one each."""
        if self.batch:
            self._send(b"", zmq.SNDMORE)
            self._send(BATCH, zmq.SNDMORE)
            self._send(pack_batch(commands))
            self.inflight += 1
        else:
            for kind, path, data in commands:
                self.send(kind, path, data)

    def drain(self) -> None:
        recv = self.sock.recv
        while self.inflight:
            try:
                recv(zmq.NOBLOCK)  # empty delimiter
            except zmq.Again:
                return
            recv()  # b"ok"
            self.inflight -= 1

    def flush(self, timeout: float) -> bool:
        """Wait until every command is answered (True) or `timeout` s pass (False)."""
        deadline = time.monotonic() + timeout
        while self.inflight:
            left = deadline - time.monotonic()
            if left <= 0 or not self.sock.poll(int(1000 * left)):
                return False
            self.drain()
        return True

    def close(self) -> None:
        self.sock.close()


class _LinkWindow:
    """A meshcat window (what meshcat.Visualizer sends through) writing to a `_Link`."""

    def __init__(self, link: _Link) -> None:
        self.link = link

    def send(self, command: object) -> None:
        data = command.lower()  # type: ignore[attr-defined]
        self.link.send(data["type"].encode(), data["path"].encode(), umsgpack.packb(data))


# ----------------------------------------------------------------------------- live viewer
class LiveViewer:
    """Stream the run to a meshcat viewer while it runs; a simulator callback.

    With zmq_url None it starts a meshcat server of its own, bound to 127.0.0.1 and shut
    down by close() (unless keep_open); otherwise it connects to the server at zmq_url and
    raises ViewerError within connect_timeout [s] if none answers. One frame per 1/fps s of
    simulated time; realtime = FACTOR sleeps so that simulated time / wall time <= FACTOR.
    Without pacing, a run faster than real time would make more frames than anyone can
    watch: a due frame is also skipped when the last one went out less than 1/fps s of wall
    time before (at most fps frames per wall-clock second too; the last state of the run is
    sent by close()). Frames are dropped, never queued without bound, when the server falls
    behind. The camera frames the arm over `frame`, configurations [rad] (k x n) such as
    samples of x_d(t); by default the neutral configuration.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        zmq_url: str | None = None,
        fps: float = 30.0,
        realtime: float | None = None,
        keep_open: bool = False,
        connect_timeout: float = 3.0,
        frame: np.ndarray | None = None,
    ) -> None:
        self.fps = _check_fps(fps)
        if realtime is not None and not (math.isfinite(realtime) and realtime > 0):
            raise ViewerError(f"realtime must be a positive factor (simulated s per wall s), got {realtime!r}")
        self.realtime = realtime
        self.keep_open = keep_open
        self.frames = 0  # frames sent
        self.skipped = 0  # frames due less than 1/fps wall seconds after the last one
        self.dropped = 0  # frames skipped because the server was behind
        self._server: _OwnedServer | None = None
        self._link: _Link | None = None
        if zmq_url is None:
            self._server = _OwnedServer(connect_timeout)
            zmq_url = self._server.zmq_url
            self.url = self._server.web_url
        else:
            self.url = _probe(zmq_url, connect_timeout)
        self.zmq_url = zmq_url
        try:
            self._link = _Link(zmq_url, batch=self._server is not None)
            self._scene = _Scene(robot, meshcat.Visualizer(window=_LinkWindow(self._link)), frame)
            if not self._link.flush(max(connect_timeout, 5.0)):
                raise ViewerError(f"the meshcat server at {zmq_url} stopped answering while the scene was loaded")
        except BaseException:
            self._shutdown()
            raise
        n = robot.n
        self._encoder = _TransformEncoder(self._scene.paths)
        self._out = np.zeros((3 * n, 4, 4))
        self._kinds = [b"set_transform"] * len(self._encoder.paths)
        self._colour_level = [-1] * n
        self._colour_commands = [  # [joint][level]: the packed set_property, made once
            [_colour_command(p, level / _COLOUR_LEVELS) for level in range(_COLOUR_LEVELS + 1)]
            for p in self._scene.bar_paths
        ]
        self._clock = _FrameClock(self.fps)
        # Unanswered messages beyond which frames are dropped (~2 s of video at 60 fps).
        self._max_inflight = 120 * (1 if self._link.batch else len(self._encoder.paths) + n)
        self._wall0: float | None = None
        self._last_wall = -math.inf
        self._wall_period = 1.0 / self.fps
        self._pending: tuple[np.ndarray, ...] | None = None

    def __call__(self, step: int, t: float, q: np.ndarray, xd: np.ndarray, e1: np.ndarray, kq: np.ndarray) -> None:
        if t < self._clock.next_t:  # the hot path: one comparison
            return
        self._clock.due(t)
        now = time.perf_counter()
        if self.realtime is not None:
            if self._wall0 is None:
                self._wall0 = now - t / self.realtime
            delay = self._wall0 + t / self.realtime - now
            if delay > 0:
                time.sleep(delay)
                now += delay
        elif now - self._last_wall < self._wall_period:
            # Faster than a browser can show: skip, keeping a copy for close() to send in case
            # this is the last state of the run.
            self.skipped += 1
            self._pending = (q.copy(), xd.copy(), e1.copy(), kq.copy())
            return
        self._last_wall = now
        self._pending = None
        self._send_frame(q, xd, e1, kq)

    def _send_frame(self, q: np.ndarray, xd: np.ndarray, e1: np.ndarray, kq: np.ndarray) -> None:
        link = self._link
        if link is None:
            return
        if link.inflight > _Link.DRAIN_AT:
            link.drain()
        if link.inflight > self._max_inflight:
            self.dropped += 1
            return
        ratio = [_ratio(a, b) for a, b in zip(e1.tolist(), kq.tolist(), strict=True)]
        transforms = self._scene.transforms(q, xd, ratio, self._out)
        commands = list(zip(self._kinds, self._encoder.paths, self._encoder.encode(transforms), strict=True))
        levels = self._colour_level
        for j, r in enumerate(ratio):
            level = int(round(min(r, 1.0) * _COLOUR_LEVELS))
            if level != levels[j]:
                levels[j] = level
                commands.append(self._colour_commands[j][level])
        link.send_frame(commands)
        self.frames += 1

    def close(self) -> None:
        """Deliver what is queued, then stop the server this viewer started (unless keep_open)."""
        if self._link is not None:
            if self._pending is not None:  # the last state, skipped by the wall-clock cap
                self._send_frame(*self._pending)
                self._pending = None
            self._link.flush(1.0 if self._server is not None and not self.keep_open else 5.0)
            self._link.close()
            self._link = None
        if not self.keep_open:
            self._shutdown()

    def wait(self) -> None:
        """Block until Ctrl-C (or until the server exits), then stop the server this viewer owns.

        For `keep_open`: the command line calls it after the run. Returns at once when the
        server is not this viewer's (zmq_url given): that one stays up anyway.
        """
        if self._server is None:
            return
        try:
            self._server.wait()
        except KeyboardInterrupt:
            pass
        finally:
            self._shutdown()

    def _shutdown(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None
        if self._server is not None:
            self._server.shutdown()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----------------------------------------------------------------------------- recorder
class Recorder:
    """Record the run (one frame per 1/fps s of simulated time) into an offline HTML replay.

    Needs neither a server nor a browser. save() writes one file: meshcat's viewer bundle
    (three.js included) inlined, the scene, and a meshcat animation of robot, ghost and
    readouts that plays (looping) with no network access. The camera frames the recorded
    motion.
    """

    def __init__(self, robot: RobotModel, *, fps: float = 30.0) -> None:
        self.robot = robot
        self.fps = _check_fps(fps)
        self._clock = _FrameClock(self.fps)
        self._t: list[float] = []
        self._q: list[np.ndarray] = []
        self._xd: list[np.ndarray] = []
        self._ratio: list[np.ndarray] = []

    @property
    def frames(self) -> int:
        return len(self._t)

    def __call__(self, step: int, t: float, q: np.ndarray, xd: np.ndarray, e1: np.ndarray, kq: np.ndarray) -> None:
        if t < self._clock.next_t:
            return
        self._clock.due(t)
        self._t.append(float(t))
        self._q.append(np.array(q, dtype=float))
        self._xd.append(np.array(xd, dtype=float))
        self._ratio.append(bound_ratio(e1, kq))

    def save(self, path: str | Path) -> Path:
        """Write the replay to `path` (parent folders created); returns the path."""
        if not self._t:
            raise ViewerError("nothing recorded: the recorder was never called")
        path = Path(path)
        log = _CommandLog()
        vis = meshcat.Visualizer(window=log)
        scene = _Scene(self.robot, vis, np.vstack([self._q, self._xd]))
        n, k = self.robot.n, len(self._t)
        frames = np.empty((k, 3 * n, 4, 4))
        for i in range(k):
            scene.transforms(self._q[i], self._xd[i], self._ratio[i], frames[i])
        for p, m in zip(scene.paths, frames[0], strict=True):  # the first frame, before the clip starts
            vis[p].set_transform(m)
        times = [t * self.fps for t in self._t]  # meshcat keys are in frames of the clip's fps
        animations = []
        for i, p in enumerate(scene.paths[: 2 * n]):
            position = frames[:, i, :3, 3]
            quaternion = _quaternions_xyzw(frames[:, i, :3, :3])
            animations.append(_clip(p, self.fps, [
                _track(".position", "vector3", times, position),
                _track(".quaternion", "quaternion", times, quaternion),
            ]))
        ratio = np.array(self._ratio)
        for j, p in enumerate(scene.bar_paths):
            bars = frames[:, 2 * n + j]
            scale = np.stack([bars[:, 0, 0], np.ones(k), np.ones(k)], axis=1)
            animations.append(_clip(p, self.fps, [
                _track(".position", "vector3", times, bars[:, :3, 3]),
                _track(".scale", "vector3", times, scale),
            ]))
            animations.append(_clip(f"{p}/<object>", self.fps, [
                _track(".material.color", "color", times, ratio_colour(ratio[:, j])),
            ]))
        command = {
            "type": "set_animation",
            "path": "",
            "animations": animations,
            "options": {"play": True, "repetitions": math.inf},  # LoopRepeat, forever
        }
        log.commands.append(("set_animation", "", umsgpack.packb(command)))
        title = f"blf-pin replay: {self.robot.name}, {self._t[-1]:.3g} s"
        html = _replay_html([c[2] for c in log.commands], title)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(html, encoding="utf-8")
        return path


def _clip(path: str, fps: float, tracks: list[dict]) -> dict:
    return {"path": f"/meshcat/{path}", "clip": {"fps": fps, "name": "default", "tracks": tracks}}


def _track(name: str, kind: str, times: list[float], values: np.ndarray) -> dict:
    keys = [{"time": t, "value": [float(x) for x in v]} for t, v in zip(times, values, strict=True)]
    return {"name": name, "type": kind, "keys": keys}


def _quaternions_xyzw(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), as three.js orders them, of rotation matrices (k x 3 x 3)."""
    m = rot
    w = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.copysign(x, m[:, 2, 1] - m[:, 1, 2])
    y = np.copysign(y, m[:, 0, 2] - m[:, 2, 0])
    z = np.copysign(z, m[:, 1, 0] - m[:, 0, 1])
    q = np.stack([x, y, z, w], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


_REPLAY_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]);
    var bytes = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) bytes[j] = s.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def _replay_html(commands: list[bytes], title: str) -> str:
    """One self-contained page: meshcat's bundle inlined, then the commands (base64 msgpack)."""
    bundle = (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
    bundle = bundle.replace("</script", "<\\/script")  # cannot end the inline script early
    lines = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    safe_title = title.replace("&", "&amp;").replace("<", "&lt;")
    return _REPLAY_TEMPLATE.format(title=safe_title, bundle=bundle, commands=lines)
