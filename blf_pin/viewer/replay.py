"""An offline HTML replay of a run: `Recorder`, a simulator callback, and the page it writes."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import meshcat
import numpy as np
import umsgpack
from meshcat.servers.zmqserver import VIEWER_ROOT

from ..model import RobotModel
from .scene import (
    _RATIO_COLOURS,
    _RATIO_STOPS,
    ViewerError,
    _check_fps,
    _CommandLog,
    _FrameClock,
    _Scene,
    bound_ratio,
    short_names,
)


# ----------------------------------------------------------------------------- recorder
class Recorder:
    """Record the run (one frame per 1/fps s of simulated time) into an offline HTML replay.

    Needs neither a server nor a browser. save() writes one file: meshcat's viewer bundle
    (three.js included) inlined, the scene, and a meshcat animation of robot and ghost that
    plays (looping) with no network access; beside the 3D pane, an HTML panel shows the
    simulated time and per joint |e1|/k_q as a bar and a number (legible at any number of
    joints), following the animation. The camera frames the recorded motion.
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
        # the pane beside the panel: about square in an 800 x 600 window, wider in a larger one
        scene = _Scene(self.robot, vis, np.vstack([self._q, self._xd]), readout=False, aspect=0.95)
        n, k = self.robot.n, len(self._t)
        frames = np.empty((k, 2 * n, 4, 4))
        for i in range(k):
            scene.transforms(self._q[i], self._xd[i], self._ratio[i], frames[i])
        for p, m in zip(scene.paths, frames[0], strict=True):  # the first frame, before the clip starts
            vis[p].set_transform(m)
        times = [t * self.fps for t in self._t]  # meshcat keys are in frames of the clip's fps
        animations = []
        for i, p in enumerate(scene.paths):
            position = frames[:, i, :3, 3]
            quaternion = _quaternions_xyzw(frames[:, i, :3, :3])
            animations.append(_clip(p, self.fps, [
                _track(".position", "vector3", times, position),
                _track(".quaternion", "quaternion", times, quaternion),
            ]))
        command = {
            "type": "set_animation",
            "path": "",
            "animations": animations,
            "options": {"play": True, "repetitions": math.inf},  # LoopRepeat, forever
        }
        log.commands.append(("set_animation", "", umsgpack.packb(command)))
        title = f"blf-pin replay: {self.robot.name}, {self._t[-1]:.3g} s"
        readout = {
            "t": [round(t, 9) for t in self._t],
            "names": short_names(list(self.robot.joint_names)),
            "ratio": np.round(np.array(self._ratio), 4).tolist(),
            "stops": _RATIO_STOPS.tolist(),
            "colours": [_css(c) for c in _RATIO_COLOURS],
        }
        html = _replay_html([c[2] for c in log.commands], title, readout)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(html, encoding="utf-8")
        return path


def _css(rgb: np.ndarray) -> list[int]:
    return [int(round(255 * float(c))) for c in rgb]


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
body {{ margin: 0; display: flex; height: 100vh; overflow: hidden; background: #fff;
        font-family: sans-serif; color: #222; }}
#blf-panel {{ flex: 0 0 auto; padding: 10px 12px; border-right: 1px solid #ddd; overflow-y: auto;
              font-size: 14px; line-height: 1.4; }}
#blf-time {{ font-size: 18px; font-weight: bold; font-variant-numeric: tabular-nums; margin-bottom: 10px;
             white-space: nowrap; }}
.blf-head {{ color: #555; margin-bottom: 4px; }}
.blf-row {{ display: flex; align-items: center; gap: 8px; margin: 3px 0; white-space: nowrap; }}
.blf-name {{ min-width: 4.5em; }}
.blf-track {{ position: relative; width: 100px; height: 12px; background: #e6e6e6; }}
.blf-track::after {{ content: ""; position: absolute; right: -2px; top: -3px; width: 3px; height: 18px;
                     background: #880000; }}
.blf-bar {{ display: block; height: 100%; width: 0; }}
.blf-value {{ min-width: 3.2em; text-align: right; font-variant-numeric: tabular-nums; }}
#meshcat-pane {{ flex: 1 1 auto; height: 100vh; overflow: hidden; position: relative; }}
</style>
</head>
<body>
<div id="blf-panel">
<div id="blf-time">t = 0 s</div>
<div class="blf-head">|e1| / k_q</div>
<div id="blf-rows"></div>
</div>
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
(function () {{  // the readout panel: simulated time and |e1|/k_q of the frame shown
  var data = {readout};
  var rows = document.getElementById("blf-rows"), bars = [], values = [];
  data.names.forEach(function (name) {{
    var row = document.createElement("div"); row.className = "blf-row";
    row.innerHTML = '<span class="blf-name"></span><span class="blf-track"><span class="blf-bar"></span></span>' +
                    '<span class="blf-value"></span>';
    row.firstChild.textContent = name;
    rows.appendChild(row);
    bars.push(row.querySelector(".blf-bar")); values.push(row.querySelector(".blf-value"));
  }});
  var clock = document.getElementById("blf-time"), end = data.t[data.t.length - 1], shown = -1;
  function colour(r) {{  // the live viewer's colours: green, yellow from 0.6, red from 0.9
    var st = data.stops, c = data.colours, k = 0;
    r = Math.min(Math.max(r, 0), 1);
    if (r >= st[st.length - 1]) return "rgb(" + c[c.length - 1].join(",") + ")";
    while (r > st[k + 1]) k++;
    var f = (r - st[k]) / (st[k + 1] - st[k]), m = [0, 1, 2].map(function (i) {{
      return Math.round(c[k][i] + f * (c[k + 1][i] - c[k][i])); }});
    return "rgb(" + m.join(",") + ")";
  }}
  function frameAt(time) {{  // the last recorded frame at or before `time`
    var lo = 0, hi = data.t.length - 1;
    while (lo < hi) {{ var mid = (lo + hi + 1) >> 1; if (data.t[mid] <= time + 1e-9) lo = mid; else hi = mid - 1; }}
    return lo;
  }}
  function update() {{
    var actions = viewer.animator.actions, time = 0;
    for (var a = 0; a < actions.length; a++) time = Math.max(time, actions[a].time);
    var i = frameAt(time);
    clock.textContent = "t = " + time.toFixed(2) + " s / " + end.toFixed(2) + " s";
    if (i !== shown) {{
      shown = i;
      data.ratio[i].forEach(function (r, j) {{
        bars[j].style.width = (100 * Math.min(r, 1)) + "%";
        bars[j].style.background = colour(r);
        values[j].textContent = r.toFixed(2);
      }});
    }}
    window.requestAnimationFrame(update);
  }}
  update();
}})();
</script>
</body>
</html>
"""


def _replay_html(commands: list[bytes], title: str, readout: dict) -> str:
    """One self-contained page: meshcat's bundle inlined, then the commands (base64 msgpack) and
    the readout panel's data."""
    bundle = (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
    bundle = bundle.replace("</script", "<\\/script")  # cannot end the inline script early
    lines = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    safe_title = title.replace("&", "&amp;").replace("<", "&lt;")
    data = json.dumps(readout, allow_nan=False).replace("</", "<\\/")
    return _REPLAY_TEMPLATE.format(title=safe_title, bundle=bundle, commands=lines, readout=data)
