"""Live streaming to a meshcat server: the server blf-pin owns, the pipelined link, `LiveViewer`."""

from __future__ import annotations

import atexit
import math
import subprocess
import sys
import time
from collections.abc import Callable

import meshcat
import numpy as np
import umsgpack
import zmq

from .._meshcat_server import BATCH, pack_batch
from ..model import RobotModel
from .scene import (
    _COLOUR_LEVELS,
    ViewerError,
    _check_fps,
    _colour_command,
    _FrameClock,
    _ratio,
    _Scene,
    _TransformEncoder,
)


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

    def wait(self, *, until_enter: bool = False) -> None:
        """Block until Ctrl-C (or until the server exits; with `until_enter`, also until a line
        is read from stdin), then stop the server this viewer owns.

        For `keep_open`: the command line calls it after the run. Returns at once when the
        server is not this viewer's (zmq_url given): that one stays up anyway.
        """
        if self._server is None:
            return
        try:
            if until_enter:
                sys.stdin.readline()  # Enter, or end of input
            else:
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


