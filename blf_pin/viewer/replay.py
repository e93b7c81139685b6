"""An offline HTML replay of a run: `Recorder`, a simulator callback, and the page it writes."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import meshcat
import numpy as np
import umsgpack
from meshcat.servers.zmqserver import VIEWER_ROOT

from ..model import RobotModel
from .scene import ViewerError, _check_fps, _CommandLog, _FrameClock, _Scene, bound_ratio, ratio_colour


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
