"""The progress bar: shown on a terminal for long runs only, steps/s and ETA, ~free per step."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS

from blf_pin import progress
from blf_pin.progress import ProgressBar, progress_callbacks

Z = np.zeros(2)


class Terminal(io.StringIO):
    """A text stream that says it is a terminal (what tqdm writes to is kept)."""

    def isatty(self) -> bool:
        return True


def feed(bar: ProgressBar, steps: int, seconds: float, dt: float = 1e-3) -> None:
    """Call the bar like the simulator, `steps` steps spread over about `seconds` of wall time."""
    pause = seconds / steps
    for k in range(steps):
        bar(k, k * dt, Z, Z, Z, Z)
        time.sleep(pause)
    bar.close()


def test_a_long_run_on_a_terminal_shows_steps_per_second_and_eta():
    out = Terminal()
    bar = ProgressBar(400_000, name="long", file=out, after=2.0)
    feed(bar, 1200, 0.6)  # 2000 steps/s: 400,000 steps would take 200 s
    text = out.getvalue()
    assert bar.shown
    assert "long: " in text and "steps/s" in text and "ETA " in text and "/400k steps" in text and "t = " in text
    assert text.endswith("\r") or "\x1b[A" in text or text.rstrip(" ").endswith("\r")  # removed when done


def test_a_short_run_shows_nothing():
    out = Terminal()
    bar = ProgressBar(1000, file=out, after=2.0)
    feed(bar, 1000, 0.4)  # all 1000 steps in 0.4 s: under 2 s
    assert not bar.shown and out.getvalue() == ""


def test_off_when_the_stream_is_not_a_terminal():
    assert progress_callbacks(10**6, file=io.StringIO()) == []  # a pipe or a file: not even the comparison
    assert progress_callbacks(10**6, file=Terminal()) != []
    assert progress_callbacks(10**6, file=Terminal(), enabled=False) == []


@pytest.mark.serial
def test_steps_between_looks_cost_one_comparison(monkeypatch):
    # The clock is read about 10 times per wall-clock second, not per step: count the reads.
    reads = []
    real = time.perf_counter
    monkeypatch.setattr(progress.time, "perf_counter", lambda: reads.append(1) or real())
    bar = ProgressBar(10**6, file=Terminal(), after=1e9)  # never shows: only the looks are counted
    t0 = real()
    for k in range(200_000):
        bar(k, k * 1e-3, Z, Z, Z, Z)
    elapsed = real() - t0
    # up to SETTLE (0.25 s) it looks every 64 steps; after that ~LOOKS_PER_SECOND per second
    assert len(reads) <= 200_000 / 64 + progress.LOOKS_PER_SECOND * elapsed + 5
    bar.close()


@pytest.mark.serial
def test_the_command_line_shows_the_bar_on_a_terminal_only(tmp_path):
    import pty

    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    data.update(duration=60.0, robot={"urdf": str(ROOT / "urdf" / "two_link.urdf")})  # 60,001 steps: ~3 s
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(data))
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), COLUMNS="120")
    args = [sys.executable, "-m", "blf_pin", "run", str(path), "--no-plots"]
    master, slave = pty.openpty()
    proc = subprocess.Popen([*args, "--out", str(tmp_path / "tty")], cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    seen = b""
    try:
        while proc.poll() is None or True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed its end
                break
            if not chunk:
                break
            seen += chunk
    finally:
        proc.wait(timeout=120)
        os.close(master)
    assert proc.returncode == 0
    text = seen.decode(errors="replace")
    assert "steps/s" in text and "ETA" in text and "/60.0k steps" in text
    assert b"steps/s" not in proc.stdout.read()  # the bar is on stderr only
    piped = subprocess.run([*args, "--out", str(tmp_path / "pipe")], cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                           capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0 and "steps/s" not in piped.stderr and "ETA" not in piped.stderr
