"""The meshcat viewer: encoding, decimation, server ownership, command line, real browser.

The browser tests drive Debian's Chromium headless through Playwright (tests/browser.py) and
are skipped, with the reason, when either is missing; CI (.ci/run) installs Chromium.
Set BLF_VIEWER_SCREENSHOT=docs/viewer.png to rewrite the README's screenshot.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")

import browser  # noqa: E402  (tests/browser.py)
import umsgpack  # noqa: E402
from meshcat.commands import SetTransform  # noqa: E402
from meshcat.path import Path as MeshcatPath  # noqa: E402

from blf_pin._meshcat_server import pack_batch, unpack_batch  # noqa: E402
from blf_pin.model import RobotModel  # noqa: E402
from blf_pin.viewer import LiveViewer, Recorder, ViewerError, bound_ratio, ratio_colour  # noqa: E402
from blf_pin.viewer.scene import _FrameClock, _TransformEncoder  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TWO_LINK = ROOT / "urdf" / "two_link.urdf"
CASE2 = ROOT / "scenarios" / "paper_case2.yaml"
SKIP_BROWSER = browser.skip_reason()
needs_browser = pytest.mark.skipif(SKIP_BROWSER is not None, reason=SKIP_BROWSER or "")


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.from_urdf(TWO_LINK)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def feed(callback, q: np.ndarray, *, steps: int = 3, dt: float = 1e-3, kq=(0.1, 0.1), t0: float = 0.0) -> None:
    """Call a viewer callback like the simulator does, with the arm held at q, x_d = 0."""
    xd = np.zeros_like(q)
    kq = np.asarray(kq, dtype=float)
    for k in range(steps):
        callback(k, t0 + k * dt, q, xd, q - xd, kq)


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "blf_pin", *args], cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout)


# ----------------------------------------------------------------------------- pure parts
def test_transform_encoder_matches_meshcat_packing():
    rng = np.random.default_rng(0)
    paths = ["blf/robot/joint1", "blf/ghost/joint2"]
    matrices = rng.normal(size=(2, 4, 4))
    encoded = _TransformEncoder(paths).encode(matrices)
    for path, m, data in zip(paths, matrices, encoded, strict=True):
        reference = umsgpack.packb(SetTransform(m, MeshcatPath(("meshcat", *path.split("/")))).lower())
        assert data == reference


def test_batch_round_trip():
    commands = [(b"set_transform", b"/meshcat/a", b"\x01\x02"), (b"set_property", b"/meshcat/b/c", b"")]
    assert [tuple(c) for c in unpack_batch(pack_batch(commands))] == commands


def test_bound_ratio_and_colour():
    e1 = np.array([0.05, -0.05, 0.2, 0.1])
    kq = np.array([0.1, math.inf, 0.1, 0.0])
    np.testing.assert_allclose(bound_ratio(e1, kq), [0.5, 0.0, 2.0, 1.0], rtol=0, atol=1e-15)
    green, red = ratio_colour(0.0), ratio_colour(1.0)
    assert green[1] > green[0] and red[0] > red[1]  # green, then red
    np.testing.assert_array_equal(ratio_colour(5.0), red)  # clipped at the bound
    redness = ratio_colour(np.linspace(0, 1, 11))[:, 0] - ratio_colour(np.linspace(0, 1, 11))[:, 1]
    assert np.all(np.diff(redness) >= -1e-12)  # reddens monotonically as |e1|/k_q -> 1


def test_frames_are_decimated_by_simulated_time():
    clock, dt = _FrameClock(30.0), 1e-3
    times = [k * dt for k in range(2001) if clock.due(k * dt)]
    assert len(times) == 61  # t = 0, 1/30, ..., 2 s
    np.testing.assert_allclose(np.diff(times), 1 / 30, atol=dt)


def test_invalid_options_are_viewer_errors(robot):
    with pytest.raises(ViewerError, match="fps"):
        Recorder(robot, fps=0.0)
    with pytest.raises(ViewerError, match="realtime"):
        LiveViewer(robot, realtime=-1.0, zmq_url="tcp://127.0.0.1:1")
    with pytest.raises(ViewerError, match="nothing recorded"):
        Recorder(robot).save("/nonexistent/never.html")


# ----------------------------------------------------------------------------- server
@pytest.mark.serial
def test_dead_zmq_url_fails_fast_with_a_clear_message(robot):
    url = f"tcp://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    with pytest.raises(ViewerError, match=url.replace(".", r"\.")):
        LiveViewer(robot, zmq_url=url, connect_timeout=1.0)
    assert time.monotonic() - t0 < 3.0
    with pytest.raises(ViewerError, match="not a ZeroMQ address"):
        LiveViewer(robot, zmq_url="nonsense", connect_timeout=1.0)


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on `port`."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:
                found.append(address)
    return found


@pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="needs Linux's /proc/net/tcp")
def test_owned_server_is_loopback_only_and_stops_on_close(robot):
    viewer = LiveViewer(robot)
    proc = viewer._server.proc
    web_port = int(viewer.url.rsplit(":", 1)[1].split("/")[0])
    zmq_port = int(viewer.zmq_url.rsplit(":", 1)[1])
    try:
        assert viewer.url.startswith("http://127.0.0.1:") and viewer.zmq_url.startswith("tcp://127.0.0.1:")
        for port in (web_port, zmq_port):
            assert _listening(port) == ["0100007F"], f"port {port} must listen on 127.0.0.1 only"
    finally:
        viewer.close()
    assert proc.poll() is not None
    assert _listening(web_port) == []


def test_server_keeps_answering_after_many_browser_connections(robot):
    """The stock server writes a line per websocket to a pipe nobody reads, then hangs."""
    import tornado.websocket

    from blf_pin.viewer.live import _probe

    viewer = LiveViewer(robot)
    ws_url = viewer.url.replace("http://", "ws://").replace("/static/", "/")

    async def connect_many(n: int) -> None:
        for _ in range(n):
            ws = await tornado.websocket.websocket_connect(ws_url)
            ws.close()

    try:
        asyncio.run(connect_many(400))
        assert _probe(viewer.zmq_url, 3.0) == viewer.url
    finally:
        viewer.close()


def scene_messages(ws_url: str, quiet: float = 1.0) -> list[dict]:
    """What a browser connecting to ws_url receives (the server's scene), decoded."""
    import tornado.websocket

    async def receive() -> list[dict]:
        ws = await tornado.websocket.websocket_connect(ws_url)
        got = []
        while True:
            try:
                message = await asyncio.wait_for(ws.read_message(), quiet)
            except asyncio.TimeoutError:
                break
            if message is None:
                break
            got.append(umsgpack.unpackb(message))
        ws.close()
        return got

    return asyncio.run(receive())


@pytest.mark.serial
def test_stream_to_a_server_the_user_runs(robot):
    """--zmq-url: plain meshcat commands (no batches), and the user's server stays up."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    server = subprocess.Popen([sys.executable, "-m", "blf_pin._meshcat_server"], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    try:
        zmq_url = server.stdout.readline().decode().strip().removeprefix("zmq_url=")
        web_url = server.stdout.readline().decode().strip().removeprefix("web_url=")
        viewer = LiveViewer(robot, zmq_url=zmq_url)
        assert viewer.url == web_url and not viewer._link.batch
        q = np.array([0.2, -0.5])
        feed(viewer, q)
        viewer.close()
        assert server.poll() is None  # not ours to stop
        expected = robot.compute_joint_placements(q, np.zeros((2, 4, 4)))[1]
        scene = scene_messages(web_url.replace("http://", "ws://").replace("/static/", "/"))
        joint2 = [m for m in scene if m["type"] == "set_transform" and m["path"] == "/meshcat/blf/robot/joint2"]
        np.testing.assert_allclose(np.array(joint2[-1]["matrix"]).reshape(4, 4).T, expected, atol=1e-12)
        assert any(m["type"] == "set_object" and m["path"].startswith("/meshcat/blf/ghost/joint2/") for m in scene)
    finally:
        server.stdin.close()
        server.wait(timeout=5)


@pytest.mark.serial
def test_realtime_paces_simulated_time_against_the_wall_clock(robot):
    viewer = LiveViewer(robot, realtime=2.0)
    q = np.zeros(2)
    try:
        t0 = time.perf_counter()
        feed(viewer, q, steps=1001)  # 1 s of simulated time
        wall = time.perf_counter() - t0
    finally:
        viewer.close()
    # 1 s at 2x real time: the last frame (t = 29/30 s) is sent at 29/60 = 0.483 s of wall time;
    # within 10 % (1x would take 0.97 s, no pacing ~0.01 s)
    paced = (29 / 30) / 2.0
    assert 0.9 * paced <= wall <= 1.1 * paced, wall


def test_steps_between_frames_send_nothing(robot):
    # What keeps streaming cheap: a step before the next frame time sends no message (its
    # cost, ~0.1 us, is measured by benchmarks/bench_viewer.py, not asserted here).
    viewer = LiveViewer(robot)
    q = np.zeros(2)
    try:
        feed(viewer, q, steps=1)
        frames, skipped = viewer.frames, viewer.skipped
        for k in range(20000):
            viewer(k, 1e-6, q, q, q, q)  # before the next frame time
        assert (viewer.frames, viewer.skipped) == (frames, skipped)
        viewer(20000, 1.0, q, q, q, q)  # a frame is due: sent, or skipped by the wall-clock cap
        assert viewer.frames + viewer.skipped == frames + skipped + 1
    finally:
        viewer.close()


# ----------------------------------------------------------------------------- command line
@pytest.fixture(scope="module")
def case2_replay(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("case2")
    done = cli("run", str(CASE2), "--out", str(out / "run"), "--no-plots", "--record", str(out / "case2.html"))
    assert done.returncode == 0, done.stderr
    assert "replay:" in done.stdout
    return out / "case2.html"


def test_cli_record_writes_a_self_contained_replay(case2_replay):
    html = case2_replay.read_text(encoding="utf-8")
    assert len(html) > 500_000  # three.js and meshcat inlined
    assert "<script src" not in html and "<link" not in html and "fetch(" not in html.split("MeshCat.Viewer(")[-1]
    import base64

    commands = [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'^"([A-Za-z0-9+/=]+)",?$', html, re.M)]
    animation = commands[-1]
    assert animation["type"] == "set_animation"
    paths = {a["path"] for a in animation["animations"]}
    assert {"/meshcat/blf/robot/joint1", "/meshcat/blf/ghost/joint2"} <= paths
    assert not any("readout" in p for p in paths)  # the replay's readout is its HTML panel
    keys = next(a for a in animation["animations"] if a["path"] == "/meshcat/blf/robot/joint1")["clip"]["tracks"][0]
    assert len(keys["keys"]) == 601  # 20 s at 30 frames per simulated second
    readout = json.loads(re.search(r"var data = (\{.*\});", html).group(1))
    assert readout["names"] == ["joint1", "joint2"] and len(readout["t"]) == len(readout["ratio"]) == 601
    # joint 2 starts at |e1| = 0.09 against k_q = 0.1 (the paper's case 2)
    assert readout["ratio"][0][1] == pytest.approx(0.9, abs=1e-4) and readout["t"][-1] == pytest.approx(20.0)


@pytest.mark.serial
def test_cli_view_with_dead_zmq_url_exits_2_fast(tmp_path):
    url = f"tcp://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    done = cli("run", str(CASE2), "--out", str(tmp_path / "run"), "--view", "--zmq-url", url, timeout=30)
    assert done.returncode == 2
    assert time.monotonic() - t0 < 10.0
    assert url in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_cli_viewer_options_need_view(tmp_path):
    done = cli("run", str(CASE2), "--out", str(tmp_path / "run"), "--zmq-url", "tcp://127.0.0.1:1")
    assert done.returncode == 2 and "--zmq-url needs --view" in done.stderr


@pytest.mark.serial
def test_cli_keep_open_serves_until_interrupted(tmp_path):
    import signal
    import urllib.request

    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "blf_pin", "run", str(CASE2), "--out", str(tmp_path / "run"),
                             "--no-plots", "--view", "--keep-open"], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        lines = []
        while not any("still serving" in x for x in lines):
            line = proc.stdout.readline()
            assert line, f"the run ended without keeping the viewer open: {proc.stderr.read()}"
            lines.append(line)
        url = next(x for x in lines if x.startswith("viewer: ")).split()[1]
        with urllib.request.urlopen(url, timeout=5) as page:  # still served after the run
            assert page.status == 200 and b"MeshCat" in page.read()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_cli_view_streams_and_stops_its_server(tmp_path):
    done = cli("run", str(CASE2), "--out", str(tmp_path / "run"), "--no-plots", "--view")
    assert done.returncode == 0, done.stderr
    line = next(x for x in done.stdout.splitlines() if x.startswith("viewer: "))
    port = int(line.rsplit(":", 1)[1].split("/")[0])
    with socket.socket() as s:  # the run's server is gone with the run
        assert s.connect_ex(("127.0.0.1", port)) != 0


@pytest.mark.serial
def test_cli_view_alone_on_a_terminal_serves_until_enter(tmp_path):
    # stdin a terminal (a pty): after the run the page stays up, the run says so, Enter stops it.
    import pty
    import urllib.request

    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "blf_pin", "run", str(CASE2), "--out", str(tmp_path / "run"),
                             "--no-plots", "--view"], cwd=ROOT, env=env, text=True, stdin=slave,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    os.close(slave)
    try:
        lines = []
        while not any("press Enter" in x for x in lines):
            line = proc.stdout.readline()
            assert line, f"the run ended without holding the viewer: {lines} {proc.stderr.read()}"
            lines.append(line)
        assert any("steps in" in x for x in lines)  # said after the run's summary
        url = next(x for x in lines if x.startswith("viewer: http")).split()[1]
        time.sleep(0.5)
        assert proc.poll() is None  # still waiting
        with urllib.request.urlopen(url, timeout=5) as page:
            assert page.status == 200 and b"MeshCat" in page.read()
        os.write(master, b"\n")
        assert proc.wait(timeout=10) == 0
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0


# ----------------------------------------------------------------------------- browser
@pytest.fixture(scope="module")
def chromium():
    if SKIP_BROWSER is not None:
        pytest.skip(SKIP_BROWSER)
    with browser.chromium() as b:
        yield b


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.2)


def shot(page) -> bytes:
    return page.screenshot()


def wait_shot(page, condition, timeout: float, what: str) -> bytes:
    """The first screenshot of `page` that satisfies condition(png)."""
    def attempt():
        png = shot(page)
        return png if condition(png) else None

    return wait_for(attempt, timeout, what)


@pytest.mark.serial
@needs_browser
def test_browser_live_page_shows_the_robot_and_follows_it(chromium, robot):
    import meshcat

    viewer = LiveViewer(robot)
    try:
        feed(viewer, np.array([0.3, -0.4]), kq=(0.35, 0.5))
        page = chromium.new_page(viewport=browser.VIEWPORT)
        page.goto(viewer.url)
        page.add_style_tag(content=browser.HIDE_GUI)
        first = wait_shot(page, lambda png: browser.foreground(png) > 5000, 30, "the robot on the live page")
        shown = browser.foreground(first)

        time.sleep(2 / 30)  # frames closer than 1/fps in wall time are skipped
        feed(viewer, np.array([-0.3, 0.6]), kq=(0.35, 0.7), t0=1.0)  # live state: the arm moves
        wait_for(lambda: browser.changed(first, shot(page)) > 1000, 10, "the live page to follow q")

        vis = meshcat.Visualizer(zmq_url=viewer.zmq_url)
        vis["blf/robot"].set_property("visible", False)
        vis["blf/ghost"].set_property("visible", False)
        readouts_only = browser.foreground(
            wait_shot(page, lambda png: browser.foreground(png) < shown - 3000, 10, "the arm to vanish"))
        vis["blf"].set_property("visible", False)
        wait_for(lambda: browser.foreground(shot(page)) < 100, 10, "every visual to vanish")
        assert readouts_only > 500  # the bars stay until they are hidden too
        page.close()
    finally:
        viewer.close()


@pytest.mark.serial
@needs_browser
def test_browser_replay_plays_offline(chromium, case2_replay):
    page = chromium.new_page(viewport=browser.VIEWPORT)
    requests: list[str] = []
    page.route("**/*", lambda route: (requests.append(route.request.url), route.abort()))
    page.set_content(case2_replay.read_text(encoding="utf-8"), wait_until="load")
    page.add_style_tag(content=browser.HIDE_GUI)
    wait_for(lambda: browser.foreground(shot(page)) > 5000, 30, "the robot in the replay")
    a = shot(page)
    time.sleep(1.0)
    b = shot(page)
    assert browser.foreground(b) > 5000
    assert browser.changed(a, b) > 500, "the replay does not move"
    assert requests == [], f"the replay asked the network for {requests}"
    target = os.environ.get("BLF_VIEWER_SCREENSHOT")
    if target:  # the README picture: case 2 at t = 0.1 s, |e1|/k_q = (0.48, 0.73), the ghost apart
        page.set_viewport_size({"width": 1000, "height": 640})
        page.evaluate("viewer.animator.pause(); viewer.animator.seek(0.1)")
        time.sleep(0.5)
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=target)
    page.close()


def _replay_clock(page) -> float:
    text = page.text_content("#blf-time")
    match = re.fullmatch(r"t = (\d+\.\d\d) s / (\d+\.\d\d) s", text.strip())
    assert match, text
    return float(match.group(1))


@pytest.mark.serial
@needs_browser
def test_browser_replay_shows_simulated_time_and_the_bound_ratios(chromium, case2_replay):
    page = chromium.new_page(viewport=browser.VIEWPORT)
    page.set_content(case2_replay.read_text(encoding="utf-8"), wait_until="load")
    wait_for(lambda: _replay_clock(page) > 0.0, 30, "the replay's clock to run")
    a = _replay_clock(page)
    time.sleep(1.0)
    b = _replay_clock(page)
    assert 0.5 < b - a < 1.5 or b < a  # plays at about real time (or looped back to 0)
    assert page.text_content("#blf-time").strip().endswith("/ 20.00 s")
    page.evaluate("viewer.animator.pause(); viewer.animator.seek(0.0)")
    time.sleep(0.3)
    assert _replay_clock(page) == 0.0
    values = [float(v) for v in page.eval_on_selector_all(".blf-value", "els => els.map(e => e.textContent)")]
    # t = 0: |e1| / k_q = 0.08 / 0.15 and 0.09 / 0.10 (the paper's case 2), shown to 2 decimals
    assert values == [pytest.approx(0.08 / 0.15, abs=0.006), pytest.approx(0.90, abs=0.006)]
    page.close()


@needs_browser
def test_browser_replay_labels_are_legible_at_seven_joints(chromium, tmp_path):
    # The Panda's 7 joints, 0.3 s: every label at least 12 px high, inside an 800 x 600 page, and
    # the arm drawn beside the panel (not under it).
    from dataclasses import replace

    from blf_pin import load_scenario
    from blf_pin.simulate import run

    s = load_scenario(ROOT / "scenarios" / "panda_tracking.yaml")
    recorder = Recorder(s.robot)
    run(replace(s, duration=0.3), callbacks=[recorder])
    html = recorder.save(tmp_path / "panda.html")
    page = chromium.new_page(viewport=browser.VIEWPORT)
    page.set_content(html.read_text(encoding="utf-8"), wait_until="load")
    page.add_style_tag(content=browser.HIDE_GUI)
    boxes = page.eval_on_selector_all(".blf-name", "els => els.map(e => [e.textContent, e.getBoundingClientRect().top,"
                                                   " e.getBoundingClientRect().bottom, parseFloat(getComputedStyle(e).fontSize)])")
    assert [b[0] for b in boxes] == [f"joint{j}" for j in range(1, 8)]  # the shared "panda_" prefix dropped
    for name, top, bottom, size in boxes:
        assert size >= 12 and bottom - top >= 12 and 0 <= top and bottom <= 600, (name, top, bottom, size)
    pane = page.eval_on_selector("#meshcat-pane", "e => e.getBoundingClientRect().left")
    panel = page.eval_on_selector("#blf-panel", "e => e.getBoundingClientRect().right")
    assert pane >= panel - 1
    wait_for(lambda: browser.foreground(page.screenshot(clip={"x": pane, "y": 0, "width": 800 - pane,
                                                               "height": 600})) > 3000, 30, "the arm in the replay")
    page.close()
