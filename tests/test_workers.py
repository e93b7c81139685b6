"""blf_pin.workers: every item comes back once, a worker's error or death is reported for its
item, and stopping while a worker sends a large result ends everything promptly (the stock
ProcessPoolExecutor waits forever at exit in that case: issue 8's SIGTERM-to-compare hang)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from blf_pin.workers import WorkerDied, WorkerPool


def square(x: int) -> int:
    if x == 13:
        raise ValueError("thirteen")
    if x == 99:
        os._exit(3)  # the worker dies without a word
    return x * x


def test_every_item_comes_back_once_with_its_value_or_its_error():
    with WorkerPool(2) as pool:
        got = {item: (value, error) for item, value, error in pool.map_unordered(square, iter(range(20)))}
    assert sorted(got) == list(range(20))
    assert all(got[i] == (i * i, None) for i in range(20) if i != 13)
    assert isinstance(got[13][1], ValueError) and str(got[13][1]) == "thirteen"


def test_a_dead_worker_is_reported_for_its_item_and_the_others_go_on():
    with WorkerPool(2) as pool:
        got = {item: error for item, _, error in pool.map_unordered(square, [1, 99, 2, 3, 4])}
    assert sorted(got) == [1, 2, 3, 4, 99]
    assert isinstance(got[99], WorkerDied)
    assert [got[i] for i in (1, 2, 3, 4)] == [None] * 4  # the surviving worker ran them


def test_when_every_worker_died_the_rest_are_reported_not_waited_for():
    with WorkerPool(1) as pool:
        got = [(item, type(error).__name__) for item, _, error in pool.map_unordered(square, [99, 1, 2])]
    assert got == [(99, "WorkerDied"), (1, "WorkerDied"), (2, "WorkerDied")]


SCRIPT = textwrap.dedent("""
    import signal, sys
    from blf_pin.workers import WorkerPool

    def big(n):
        return b"x" * n

    def stop(signum, frame):
        raise KeyboardInterrupt

    if __name__ == "__main__":
        signal.signal(signal.SIGTERM, stop)
        try:
            with WorkerPool(2) as pool:
                print("started", flush=True)
                for _ in pool.map_unordered(big, [300_000_000] * 8):
                    print("one", flush=True)
        except KeyboardInterrupt:
            print("stopped", flush=True)
            sys.exit(143)
""")


@pytest.mark.serial
@pytest.mark.parametrize("delay", [0.05, 0.3, 0.6, 1.0])
def test_sigterm_while_workers_send_large_results_ends_the_process_within_3_s(tmp_path, delay):
    # Results of 300 MB take ~0.1-0.5 s each to send: at some of these delays the signal lands
    # mid-transfer. 3 s: stop() gives a worker 1 s after SIGTERM before SIGKILL, plus start-up.
    script = tmp_path / "s.py"
    script.write_text(SCRIPT)
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "started"
    time.sleep(delay)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        code = p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    assert code == 143 and time.monotonic() - t0 < 3.0
    assert "stopped" in p.stdout.read()
    # the workers end on SIGTERM at once, not through the parent's handler a fork inherits
    # (which raised in each worker and printed its traceback)
    assert "Traceback" not in p.stderr.read()


def test_a_worker_killed_while_idle_hands_its_next_item_to_another():
    with WorkerPool(2) as pool:
        assert sorted(item for item, _, _ in pool.map_unordered(square, [1, 2])) == [1, 2]  # both started
        victim = pool._processes[0]
        victim.kill()  # idle between two maps: the next item sent to it cannot be delivered
        victim.join(2.0)
        got = {item: (value, error) for item, value, error in pool.map_unordered(square, range(6))}
    assert got == {i: (i * i, None) for i in range(6)}  # all run by the surviving worker
