"""Every promise of the README under hostile input, faults and concurrency (issue 8).

The promises: exit 0 success; 1 a failed run whose files hold every step up to the failure;
2 bad input with one line naming file, key and value, no traceback and nothing written;
130 on Ctrl-C (143 on SIGTERM) with the files kept; a run's files written as one set; the
Python API raises the package's errors, which are also the matching builtins.

The classes of the issue, in order: 1 failed runs keep their files, 2 output written as a
set, 3 signals, 4 the loader (scenario.py), 5 physics checked before Pinocchio, 6 paths, 7
the Python API, 8 no noise. Most cases call the real command line in this process
(`cli.main`, with the file descriptors captured, so that a C++ library's output counts);
signals, concurrency and process handling use real processes. One tiny scenario (21 steps)
is shared; only the signal cases run long enough to be interrupted.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import os
import pickle
import queue
import re
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import ROOT, SCENARIOS, TWO_LINK

import blf_pin
from blf_pin.cli import main
from blf_pin.exceptions import BlfError, InputTypeError, ModelError, ScenarioError, SimulationError

URDF_TEXT = TWO_LINK.read_text()
TINY = {  # the paper's arm, case 2's law, observer and disturbance; 21 steps
    "name": "tiny",
    "robot": {"urdf": str(TWO_LINK)},
    "duration": 0.02,
    "dt": 0.001,
    "initial": {"q": [-0.08, 0.05]},
    "reference": {"amplitude": [0.14, 0.14], "frequency": 1.0, "phase": [0.0, 1.5707963267948966]},
    "constraint": {"k_c": 0.24, "X1": [0.14, 0.14]},
    "controller": {"k1": 1.8, "K2": 20.0},
    "observer": {"kf": 20.0},
    "disturbance": {"M0": {"amplitude": 0.3, "frequency": 1.0}, "C0": {"amplitude": 0.3, "frequency": 0.5}},
}
FIELDS = 1 + 9 * 2  # CSV fields per row: t and nine signals of two joints


# ====================================================================== helpers
def scenario(tmp_path: Path, file_name: str = "s.yaml", **changes) -> Path:
    """TINY with dotted keys changed (value None deletes), written to tmp_path/file_name."""
    data = copy.deepcopy(TINY)
    for key, value in changes.items():
        *parents, last = key.split(".")
        target = data
        for p in parents:
            target = target.setdefault(p, {})
        if value is None:
            target.pop(last, None)
        else:
            target[last] = value
    path = tmp_path / file_name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def cli(capfd, *args) -> tuple[int, str, str]:
    """The command line in this process; stdout and stderr as the file descriptors saw them."""
    code = main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def blf(*args, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    """The command line as a user runs it: a new Python process."""
    return subprocess.run([sys.executable, "-m", "blf_pin", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, **kw)


def error_lines(err: str) -> list[str]:
    """stderr without the scenario's warnings (which are lines of their own)."""
    return [line for line in err.splitlines() if not line.startswith("warning: ")]


def assert_bad_input(code: int, err: str, *needles: str, out: Path | None = None) -> str:
    """Exit 2, exactly one line (no traceback) naming every needle, nothing written at `out`."""
    lines = error_lines(err)
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    if out is not None:
        assert not os.path.lexists(out), f"{out} was written"
        leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]
        assert not leftovers, leftovers
    return lines[0]


def assert_one_line(err: str, *needles: str) -> str:
    lines = error_lines(err)
    assert len(lines) == 1 and "Traceback" not in err and "Warning" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def assert_consistent(folder: Path, *, complete: bool | None = None) -> dict:
    """The files of one run, consistent with each other: every CSV row has the header's field
    count, metrics' steps == CSV rows, the last row's t is step (steps - 1), scenario.yaml is
    the same run's, and no temporary file is left. Returns the metrics."""
    m = json.loads((folder / "metrics.json").read_text())
    with open(folder / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows[0]) == FIELDS and rows[0][0] == "t"
    assert all(len(r) == FIELDS for r in rows), "rows of different runs"
    assert len(rows) - 1 == m["steps"]
    if m["steps"]:
        assert float(rows[-1][0]) == pytest.approx((m["steps"] - 1) * m["dt"], abs=1e-9)
    resolved = yaml.safe_load((folder / "scenario.yaml").read_text())
    assert resolved["name"] == m["scenario"] and resolved["duration"] == pytest.approx(
        (m["planned_steps"] - 1) * m["dt"])
    hidden = [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != ".blf-pin.json"]
    assert not hidden, hidden
    if complete is not None:
        assert (m["steps"] == m["planned_steps"]) is complete, m["steps"]
    return m


def no_litter(parent: Path, keep: set[str]) -> None:
    """Nothing in `parent` but `keep`: no staging folder, no temporary file."""
    assert {p.name for p in parent.iterdir()} <= keep, sorted(p.name for p in parent.iterdir())


def children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    stat = fh.read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry))
    return found


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except OSError:
        return False


class Proc:
    """A blf-pin process in its own session, its stdout read line by line as it comes."""

    def __init__(self, *args, cwd: Path | None = None) -> None:
        self.p = subprocess.Popen([sys.executable, "-m", "blf_pin", *map(str, args)], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, cwd=cwd, start_new_session=True)
        self.lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:  # type: ignore[union-attr]
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, pattern: str, timeout: float = 60) -> str | None:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                return None
            if line is None:
                return None
            if re.search(pattern, line):
                return line
        return None

    def stop(self, sig: int, *, group: bool = False) -> tuple[int, str, float]:
        """Send `sig` (to the process group: as a terminal's Ctrl-C does); exit code, stderr, seconds to exit."""
        t0 = time.monotonic()
        if group:
            os.killpg(self.p.pid, sig)
        else:
            self.p.send_signal(sig)
        try:
            code = self.p.wait(timeout=30)
        finally:
            if self.p.poll() is None:
                os.killpg(self.p.pid, signal.SIGKILL)
                self.p.wait()
        return code, self.p.stderr.read(), time.monotonic() - t0  # type: ignore[union-attr]


# ====================================================================== 1. a failed run keeps its files
NON_FINITE = {  # runs whose values stop being finite from the first steps
    "gravity_z_1e308": {"robot.gravity": [0.0, 0.0, -1e308]},
    "gravity_x_1e308": {"robot.gravity": [1e308, 0.0, 0.0]},
    "initial_dq_1e200": {"initial.dq": [1e200, 0.0]},
    "k1_1e308": {"controller.k1": 1e308},
    "K2_1e150": {"controller.K2": 1e150},
    "kf_1e308": {"observer.kf": 1e308},
    "torque_1e308": {"disturbance.torque": {"offset": [1e308, 0.0]}},
    "M0_amplitude_1e308": {"disturbance.M0": {"amplitude": 1e308, "frequency": 1.0}},
    "reference_frequency_1e300": {"reference.frequency": 1e300},
    "no_observer_gravity_1e308": {"robot.gravity": [0.0, 0.0, -1e308], "observer": None},
}


PLOTTED = ("gravity_z_1e308", "k1_1e308")  # the figures of a run of values near 1e308 too


@pytest.mark.parametrize("case", list(NON_FINITE))
def test_a_run_that_is_not_finite_from_the_start_exits_1_and_keeps_its_files(tmp_path, capfd, case):
    out = tmp_path / "out"
    plots = () if case in PLOTTED else ("--no-plots",)
    code, stdout, err = cli(capfd, "run", scenario(tmp_path, **NON_FINITE[case]), "--out", out, *plots)
    assert code == 1, err
    assert_one_line(err, "run failed", "finite", "joint")
    m = assert_consistent(out, complete=False)
    assert m["steps"] >= 1 and m["failure"] and "finite" in m["failure"]
    if case in PLOTTED:
        assert {"tracking.png", "torque.png", "disturbance.png"} <= {p.name for p in out.iterdir()}
    no_litter(tmp_path, {"s.yaml", "out"})


def test_a_breach_exits_1_with_every_step_up_to_it(tmp_path, capfd):
    out = tmp_path / "out"  # dt K2 / lambda_min(M0) = 10: the zero-order-hold loop diverges
    code, _, err = cli(capfd, "run", scenario(tmp_path, dt=0.01, duration=0.5), "--out", out, "--no-plots")
    assert code == 1
    assert_one_line(err, "constraint breached at t =", "joint", "k_q")
    m = assert_consistent(out, complete=False)
    assert m["breach"]["step"] == m["steps"] - 1


def test_compare_of_runs_not_finite_from_the_start_exits_1_in_one_line(tmp_path, capfd):
    out = tmp_path / "cmp"
    path = scenario(tmp_path, **{"robot.gravity": [0.0, 0.0, -1e308]})
    code, _, err = cli(capfd, "compare", path, "--out", out, "--barriers", "improved_log,quadratic", "--no-plots")
    assert code == 1
    assert_one_line(err, "run failed", "improved_log", "quadratic", "finite")
    assert (out / "comparison.csv").is_file()
    for b in ("improved_log", "quadratic"):
        assert_consistent(out / b, complete=False)


def test_compare_in_worker_processes_reports_failures_in_one_line(tmp_path):
    out = tmp_path / "cmp"
    done = blf("compare", scenario(tmp_path, **{"robot.gravity": [0.0, 0.0, -1e308]}), "--out", out,
               "--barriers", "log,tan", "--no-plots", "--jobs", "2")
    assert done.returncode == 1
    assert_one_line(done.stderr, "run failed", "log", "tan", "finite")
    for b in ("log", "tan"):
        assert_consistent(out / b, complete=False)


@pytest.mark.serial
def test_a_worker_killed_mid_run_is_one_line_and_no_process_is_left(tmp_path):
    out = tmp_path / "cmp"
    proc = Proc("compare", scenario(tmp_path, duration=60.0, observer=None, disturbance=None), "--out", out,
                "--barriers", "improved_log,log", "--no-plots", "--jobs", "2")
    deadline = time.monotonic() + 30
    while len(workers := children(proc.p.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(workers) == 2
    time.sleep(0.5)
    os.kill(workers[0], signal.SIGKILL)  # e.g. the out-of-memory killer
    code = proc.p.wait(timeout=60)
    err = proc.p.stderr.read()  # type: ignore[union-attr]
    assert code == 1
    assert_one_line(err, "run failed", "worker process")
    assert (out / "comparison.csv").is_file()
    assert not [w for w in workers if alive(w)]


@pytest.mark.parametrize("steps", [0, 1, 2])
def test_results_of_zero_one_and_two_steps_write_consistent_files(tmp_path, steps):
    from blf_pin.output import write_run
    from blf_pin.scenario import dump_resolved

    s = blf_pin.load_scenario(scenario(tmp_path))
    r = blf_pin.run(s)
    r.truncate(steps)
    r.failure = SimulationError("stopped", t=0.0, step=max(steps - 1, 0))
    write_run(r, r.metrics(), dump_resolved(s), tmp_path / "out", plots=True, observer=True)
    m = assert_consistent(tmp_path / "out", complete=False)
    assert m["steps"] == steps


def test_an_all_nan_result_writes_valid_json(tmp_path):
    from blf_pin.output import write_run
    from blf_pin.scenario import dump_resolved

    s = blf_pin.load_scenario(scenario(tmp_path))
    r = blf_pin.run(s)
    for name in ("q", "dq", "e1", "e2", "tau", "f", "fhat"):
        getattr(r, name)[:] = np.nan
    write_run(r, r.metrics(), dump_resolved(s), tmp_path / "out", plots=True, observer=True)
    m = assert_consistent(tmp_path / "out")
    assert all(j["max_abs_tau"] is None and j["rms_e1"] is None for j in m["joints"])


# ====================================================================== 2. output written as a set
def _fork_main(args: list[str]) -> int:
    """The command line in a forked copy of this process (cheaper than a new interpreter)."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        code = 99
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            code = main(args)
        finally:
            os._exit(code)
    return pid


def _read_set(out: Path) -> tuple[dict, list[list[str]], dict] | None:
    """The three data files read through one open handle of the folder (None if the folder or a
    file went away meanwhile: a set being replaced)."""
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return None
    try:
        texts = {}
        for name in ("metrics.json", "trajectory.csv", "scenario.yaml"):
            f = os.open(name, os.O_RDONLY, dir_fd=fd)
            with os.fdopen(f) as fh:
                texts[name] = fh.read()
    except FileNotFoundError:
        return None
    finally:
        os.close(fd)
    return (json.loads(texts["metrics.json"]), list(csv.reader(texts["trajectory.csv"].splitlines())),
            yaml.safe_load(texts["scenario.yaml"]))


def test_two_concurrent_runs_into_one_folder_never_leave_a_mixed_set(tmp_path):
    out = tmp_path / "out"
    alpha = scenario(tmp_path, "alpha.yaml", name="alpha", duration=0.3)
    beta = scenario(tmp_path, "beta.yaml", name="beta", duration=0.31, observer=None)
    seen: list[str] = []
    stop = threading.Event()
    blf_pin.load_scenario(alpha)  # the forks inherit the imports (yourdfpy, Pinocchio) from here

    def reader() -> None:  # reads the folder while the runs replace it
        while not stop.wait(0.005):
            got = _read_set(out)
            if got is not None:
                m, rows, resolved = got
                assert m["scenario"] == resolved["name"] and len(rows) - 1 == m["steps"]
                assert all(len(r) == FIELDS for r in rows)
                seen.append(m["scenario"])

    watcher = threading.Thread(target=reader)
    watcher.start()
    try:
        for _ in range(20):
            pids = [_fork_main(["run", str(p), "--out", str(out), "--no-plots"]) for p in (alpha, beta)]
            codes = [os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) for pid in pids]
            assert codes == [0, 0]
            m = assert_consistent(out, complete=True)
            assert m["scenario"] in ("alpha", "beta")
            no_litter(tmp_path, {"alpha.yaml", "beta.yaml", "out"})
    finally:
        stop.set()
        watcher.join()
    assert seen  # the reader did read sets while they were replaced


def test_a_rerun_removes_the_files_the_earlier_run_wrote_and_this_one_does_not(tmp_path, capfd):
    out = tmp_path / "out"
    assert cli(capfd, "run", scenario(tmp_path), "--out", out)[0] == 0
    assert (out / "disturbance.png").is_file()
    assert cli(capfd, "run", scenario(tmp_path, "b.yaml", observer=None), "--out", out)[0] == 0
    assert not (out / "disturbance.png").exists()  # no observer this time: no stale figure
    assert_consistent(out)
    assert json.loads((out / ".blf-pin.json").read_text())["entries"] == sorted(
        p.name for p in out.iterdir() if p.name != ".blf-pin.json")


def test_a_compare_rerun_removes_the_barriers_it_does_not_run(tmp_path, capfd):
    out = tmp_path / "cmp"
    path = scenario(tmp_path)
    assert cli(capfd, "compare", path, "--out", out, "--barriers", "log,tan", "--no-plots")[0] == 0
    assert cli(capfd, "compare", path, "--out", out, "--barriers", "quadratic", "--no-plots")[0] == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["quadratic"]


@pytest.mark.parametrize("name", ["trajectory.csv", ".trajectory.csv.tmp", "metrics.json", ".metrics.json.tmp"])
def test_a_planted_symlink_is_never_written_through(tmp_path, capfd, name):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    assert cli(capfd, "run", scenario(tmp_path), "--out", out, "--no-plots")[0] == 0
    (out / name).unlink(missing_ok=True)
    (out / name).symlink_to(victim)
    code, _, err = cli(capfd, "run", scenario(tmp_path), "--out", out, "--no-plots")
    assert victim.read_text() == "precious\n"
    if code == 0:  # the planted link went with the previous set
        assert_consistent(out)
        assert not (out / name).is_symlink()
    else:  # or the folder was refused, as holding what blf-pin did not write
        assert_bad_input(code, err, "--out")


def test_an_output_folder_that_is_a_symlink_is_refused(tmp_path, capfd):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (tmp_path / "out").symlink_to(target)
    code, out, err = cli(capfd, "run", scenario(tmp_path), "--out", tmp_path / "out")
    assert_bad_input(code, err, "--out", "symbolic link")
    assert not list(target.iterdir()) and "simulating" not in out


def test_an_output_folder_with_files_blf_pin_did_not_write_is_refused(tmp_path, capfd):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    code, stdout, err = cli(capfd, "run", scenario(tmp_path), "--out", out)
    assert_bad_input(code, err, "--out", "notes.txt", "did not write")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"] and "simulating" not in stdout


def test_the_current_folder_is_refused_as_output(tmp_path, capfd, monkeypatch):
    folder = tmp_path / "here"
    folder.mkdir()
    monkeypatch.chdir(folder)
    code, _, err = cli(capfd, "run", scenario(tmp_path), "--out", ".")
    assert_bad_input(code, err, "--out", "current folder")
    assert not list(folder.iterdir())


@pytest.mark.parametrize("where", ["a_file", "under_a_file", "name_too_long", "proc", "under_a_device"])
def test_an_unusable_output_path_is_refused_before_the_run(tmp_path, capfd, where):
    (tmp_path / "file").write_text("x")
    out = {"a_file": tmp_path / "file", "under_a_file": tmp_path / "file" / "sub",
           "name_too_long": tmp_path / ("x" * 300), "proc": Path("/proc/blf-pin-out"),
           "under_a_device": Path("/dev/null/x")}[where]
    code, stdout, err = cli(capfd, "run", scenario(tmp_path), "--out", out)
    assert_bad_input(code, err, "--out")
    assert "simulating" not in stdout
    assert (tmp_path / "file").read_text() == "x"


def test_a_folder_written_before_the_manifest_existed_is_replaced(tmp_path, capfd):
    out = tmp_path / "old"
    out.mkdir()
    for name in ("trajectory.csv", "metrics.json", "scenario.yaml", "disturbance.png"):
        (out / name).write_text("old\n")
    assert cli(capfd, "run", scenario(tmp_path), "--out", out, "--no-plots")[0] == 0
    assert_consistent(out)
    assert not (out / "disturbance.png").exists()


def test_the_python_api_refuses_to_replace_a_folder_of_other_files(tmp_path):
    from blf_pin.output import write_run
    from blf_pin.scenario import dump_resolved

    s = blf_pin.load_scenario(scenario(tmp_path))
    r = blf_pin.run(s)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("years of work\n")
    with pytest.raises(ScenarioError, match="thesis.tex"):
        write_run(r, r.metrics(), dump_resolved(s), tmp_path / "mine")
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "years of work\n"


@pytest.mark.serial
def test_a_kill_between_files_leaves_the_previous_set_whole(tmp_path):
    out = tmp_path / "out"
    assert blf("run", scenario(tmp_path, duration=1.0, observer=None), "--out", out, "--no-plots").returncode == 0
    first = assert_consistent(out)
    before = (out / "trajectory.csv").stat().st_mtime_ns
    proc = Proc("run", scenario(tmp_path, "b.yaml", name="second", duration=20.0, observer=None, disturbance=None),
                "--out", out, "--no-plots")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.p.poll() is None:
        if any(mtime > before for mtime in _mtimes(tmp_path, "trajectory.csv")):
            break  # this run's CSV is written: kill it before the other files
        time.sleep(0.002)
    proc.stop(signal.SIGKILL)
    m = assert_consistent(out)
    assert m["scenario"] in (first["scenario"], "second")


def _mtimes(folder: Path, pattern: str) -> list[int]:
    """Modification times of the files matching `pattern` below `folder` (vanishing ones skipped)."""
    found = []
    for dirpath, _, names in os.walk(folder):
        for name in names:
            if Path(name).match(pattern):
                try:
                    found.append(os.stat(os.path.join(dirpath, name)).st_mtime_ns)
                except OSError:
                    pass
    return found


# ====================================================================== 3. signals
SLOW = {"duration": 60.0, "observer": None, "disturbance": None}  # 60,001 cheap steps


@pytest.mark.serial
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_run_which_keeps_every_step(tmp_path, sig, code):
    out = tmp_path / "out"
    proc = Proc("run", scenario(tmp_path, **SLOW), "--out", out, "--no-plots")
    assert proc.wait_for("simulating")
    time.sleep(1.0)  # past the signals sampled before the loop (0.1 s)
    got, err, _ = proc.stop(sig, group=sig == signal.SIGINT)
    assert got == code, err
    assert_one_line(err, "interrupted at t =")
    m = assert_consistent(out, complete=False)
    assert 0 < m["steps"] < m["planned_steps"]


@pytest.mark.serial
def test_sigterm_to_compare_ends_it_and_its_workers_within_2_s_keeping_finished_runs(tmp_path):
    out = tmp_path / "cmp"
    proc = Proc("compare", scenario(tmp_path, **SLOW), "--out", out, "--barriers", "quadratic,log,tan",
                "--jobs", "2", "--no-plots")
    deadline = time.monotonic() + 30
    while len(workers := children(proc.p.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    finished = proc.wait_for(r": \w+: \d+ of \d+ steps", timeout=90)
    assert finished, "no run finished"
    code, err, seconds = proc.stop(signal.SIGTERM)
    assert code == 143 and seconds < 2.0, (code, seconds, err)
    assert_one_line(err, "SIGTERM", "kept")
    time.sleep(0.2)
    assert len(workers) == 2 and not [w for w in workers if alive(w)]
    kept = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert finished.split(": ")[1] in kept and len(kept) < 3
    for b in kept:
        assert_consistent(out / b, complete=True)
    assert not (out / "comparison.csv").exists()
    no_litter(tmp_path, {"s.yaml", "cmp"})


@pytest.mark.serial
def test_ctrl_c_to_compare_ends_its_workers_within_2_s(tmp_path):
    out = tmp_path / "cmp"
    proc = Proc("compare", scenario(tmp_path, **SLOW), "--out", out, "--barriers", "improved_log,log",
                "--jobs", "2", "--no-plots")
    deadline = time.monotonic() + 30
    while len(workers := children(proc.p.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    code, err, seconds = proc.stop(signal.SIGINT, group=True)  # as a terminal's Ctrl-C
    assert code == 130 and seconds < 2.0, (code, seconds, err)
    assert_one_line(err, "interrupted")
    time.sleep(0.2)
    assert len(workers) == 2 and not [w for w in workers if alive(w)]
    assert not out.exists()  # nothing had finished: nothing written
    no_litter(tmp_path, {"s.yaml"})


@pytest.mark.serial
def test_ctrl_c_on_compare_jobs_1_stops_everything(tmp_path):
    out = tmp_path / "cmp"
    proc = Proc("compare", scenario(tmp_path, **SLOW), "--out", out, "--barriers", "quadratic,improved_log",
                "--jobs", "1", "--no-plots")
    assert proc.wait_for(r"quadratic: \d+ of \d+ steps", timeout=90), "quadratic did not finish"
    time.sleep(0.5)
    code, err, seconds = proc.stop(signal.SIGINT, group=True)
    assert code == 130 and seconds < 2.0, (code, seconds, err)
    assert_one_line(err, "interrupted", "quadratic")
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["quadratic"]
    assert_consistent(out / "quadratic", complete=True)
    assert not (out / "comparison.csv").exists()


@pytest.mark.serial
def test_ctrl_c_while_the_files_are_written_leaves_a_whole_set(tmp_path):
    out = tmp_path / "out"  # 30,001 rows take ~0.3 s to write
    proc = Proc("run", scenario(tmp_path, **{**SLOW, "duration": 30.0}), "--out", out, "--no-plots")
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.p.poll() is None:
        if _mtimes(tmp_path, "*trajectory.csv*"):  # the CSV is being written
            break
        time.sleep(0.002)
    code, err, _ = proc.stop(signal.SIGINT, group=True)
    assert code == 130, err
    assert_one_line(err, "interrupted")
    assert_consistent(out, complete=True)  # the loop had finished: every step is in the files
    no_litter(tmp_path, {"s.yaml", "out"})


@pytest.mark.serial
def test_sigterm_during_view_stops_the_viewer_server(tmp_path):
    pytest.importorskip("meshcat")
    proc = Proc("run", scenario(tmp_path, **SLOW), "--out", tmp_path / "out", "--no-plots", "--view")
    assert proc.wait_for("simulating", timeout=60)
    server = children(proc.p.pid)
    time.sleep(1.0)
    code, err, _ = proc.stop(signal.SIGTERM)
    assert code == 143, err
    time.sleep(0.5)
    assert server and not [s for s in server if alive(s)]
    assert_consistent(tmp_path / "out", complete=False)


@pytest.mark.serial
def test_deferred_holds_a_signal_until_the_section_ends():
    from blf_pin.interrupts import Terminated, deferred, handle_signals

    reached = []
    with handle_signals(), pytest.raises(Terminated):
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            reached.append("end of the section")
    assert reached == ["end of the section"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


@pytest.mark.serial
def test_deferred_without_the_cli_holds_ctrl_c_too():
    from blf_pin.interrupts import deferred

    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            reached.append("end")
    assert reached == ["end"] and signal.getsignal(signal.SIGINT) is signal.default_int_handler


# ====================================================================== 4. the loader (scenario.py)
# The YAML loader's bounds (developer scen's part of the issue; tests/test_scenario_hostile.py
# has more): each case ends in exit 2 and one line naming the file.
def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))


def _alias_bomb() -> str:
    """700 bytes that a YAML parser expands to 10^9 strings, where an error message shows the value."""
    levels = ["&a0 [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    return "name: [" + ", ".join(levels) + "]\nrobot: {urdf: x}\nreference: {}\ncontroller: {k1: 1, K2: 1}\n"


@pytest.mark.parametrize("case", ["nested_900_lists", "nested_900_maps", "duration_overflow", "nul_in_name",
                                  "integer_of_5000_digits", "duplicate_key", "version_true", "initial_is_a_list"])
def test_the_loader_survives_what_a_file_can_hold(tmp_path, capfd, case):
    base = yaml.safe_dump(TINY)
    text, key = {
        "nested_900_lists": ("name: " + "[" * 900 + "]" * 900 + "\n", "nested deeper"),
        "nested_900_maps": ("name: " + "{a: " * 900 + "1" + "}" * 900 + "\n", "nested deeper"),
        "duration_overflow": (yaml.safe_dump({**TINY, "duration": 1e300, "dt": 1e-10}), "d"),
        "nul_in_name": (yaml.safe_dump({**TINY, "name": "ti\x00ny"}), "name"),
        "integer_of_5000_digits": (base + "duration: " + "7" * 5000 + "\n", "duration"),
        "duplicate_key": (base.replace("controller:\n  K2: 20.0\n  k1: 1.8\n", "controller: {k1: 1.8, k1: 5, K2: 20}\n"),
                          "k1"),
        "version_true": (yaml.safe_dump({**TINY, "version": True}), "version"),
        "initial_is_a_list": (yaml.safe_dump({**TINY, "initial": []}), "initial"),
    }[case]
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    code, _, err = cli(capfd, "check", path)
    assert key in assert_bad_input(code, err, str(path))


@pytest.mark.serial
@pytest.mark.parametrize("case", ["alias_bomb_in_a_message", "huge_file", "dev_zero", "fifo", "folder"])
def test_the_loader_neither_hangs_nor_runs_out_of_memory(tmp_path, case):
    # each in a process of its own (1 GiB of address space, 8 s): these hang or exhaust memory when unbounded
    path = tmp_path / "s.yaml"
    if case == "alias_bomb_in_a_message":
        path.write_text(_alias_bomb())
    elif case == "huge_file":
        path.write_text(yaml.safe_dump(TINY) + "description: '" + "x" * (64 << 20) + "'\n")
    elif case == "dev_zero":
        path = Path("/dev/zero")
    elif case == "fifo":
        os.mkfifo(path)
    else:
        path = tmp_path
    done = blf("check", path, timeout=8, preexec_fn=_limited)
    assert done.returncode == 2, done.stderr[-300:]
    assert_one_line(done.stderr, str(path))


# ====================================================================== 5. physics before Pinocchio
def _urdf(**edits: tuple[str, str]) -> str:
    text = URDF_TEXT
    for old, new in edits.values():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


_LINK2_MASS = '<mass value="0.85"/>'
_LINK2_INERTIA = '<inertia ixx="0.00017" ixy="0" ixz="0" iyy="0.02042125" iyz="0" izz="0.02042125"/>'
_AXIS = '<axis xyz="0 -1 0"/>'
_LIMIT = '<limit lower="-3.14159265" upper="3.14159265" effort="200" velocity="20"/>'
PHYSICS = {  # URDF edit -> what the one line must name
    "iyy_negative": ({"i": (_LINK2_INERTIA, _LINK2_INERTIA.replace('iyy="0.02042125"', 'iyy="-5"'))},
                     ["link2", "-5", "positive semi-definite"]),
    "inertia_nan": ({"i": (_LINK2_INERTIA, _LINK2_INERTIA.replace('ixy="0"', 'ixy="nan"'))}, ["link2", "ixy", "nan"]),
    "inertia_text": ({"i": (_LINK2_INERTIA, _LINK2_INERTIA.replace('izz="0.02042125"', 'izz="big"'))},
                     ["link2", "izz", "big"]),
    "mass_zero": ({"m": (_LINK2_MASS, '<mass value="0"/>')}, ["link2", "mass 0"]),
    "mass_negative": ({"m": (_LINK2_MASS, '<mass value="-1"/>')}, ["link2", "mass -1"]),
    "mass_nan": ({"m": (_LINK2_MASS, '<mass value="nan"/>')}, ["link2", "mass", "nan"]),
    "mass_inf": ({"m": (_LINK2_MASS, '<mass value="inf"/>')}, ["link2", "mass", "inf"]),
    "mass_missing": ({"m": (_LINK2_MASS, "")}, ["link2", "mass 0"]),
    "axis_zero": ({"a": (_AXIS, '<axis xyz="0 0 0"/>')}, ["joint1", "axis (0, 0, 0)"]),
    "axis_nan": ({"a": (_AXIS, '<axis xyz="0 nan 0"/>')}, ["joint1", "axis", "nan"]),
    "axis_two_numbers": ({"a": (_AXIS, '<axis xyz="0 1"/>')}, ["joint1", "axis", "3 number"]),
    "revolute_without_limit": ({"l": (_LIMIT, "")}, ["joint1", "no <limit>"]),
    "prismatic_without_limit": ({"t": ('type="revolute"', 'type="prismatic"'), "l": (_LIMIT, "")},
                                ["joint1", "prismatic", "no <limit>"]),
    "limit_lower_above_upper": ({"l": (_LIMIT, _LIMIT.replace('lower="-3.14159265"', 'lower="4"'))},
                                ["joint1", "lower = 4 > upper"]),
    "limit_nan": ({"l": (_LIMIT, _LIMIT.replace('upper="3.14159265"', 'upper="nan"'))}, ["joint1", "upper", "nan"]),
    "effort_negative": ({"l": (_LIMIT, _LIMIT.replace('effort="200"', 'effort="-200"'))}, ["joint1", "effort", "-200"]),
    "velocity_inf": ({"l": (_LIMIT, _LIMIT.replace('velocity="20"', 'velocity="inf"'))}, ["joint1", "velocity", "inf"]),
    "mimic_joint": ({"l": (_LIMIT, _LIMIT + '\n    <mimic joint="joint2" multiplier="1"/>')},
                    ["joint1", "mimics joint 'joint2'"]),
    "massless_links": ({"m": (_LINK2_MASS, '<mass value="0"/>'),
                        "i": (_LINK2_INERTIA, _LINK2_INERTIA.replace("0.00017", "0").replace("0.02042125", "0"))},
                       ["mass matrix", "not positive definite", "joint2"]),
    "joint_name_twice": ({"j": ('name="joint2"', 'name="joint1"')}, ["joint1", "not unique"]),  # Pinocchio's own
    "entity_bomb": ({"x": ('<robot name="two_link">', '<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
                           + "".join(f'<!ENTITY a{i} "{"&a;" if i == 0 else f"&a{i - 1};" * 10}">' for i in range(8))
                           + ']><robot name="&a7;">')}, ["malformed XML"]),
}


@pytest.mark.parametrize("case", list(PHYSICS))
def test_broken_physics_is_one_line_before_pinocchio_sees_it(tmp_path, capfd, case):
    edits, needles = PHYSICS[case]
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(**edits))
    path = scenario(tmp_path, **{"robot.urdf": str(urdf)})
    code, _, err = cli(capfd, "run", path, "--out", tmp_path / "out")
    assert_bad_input(code, err, str(urdf), *needles, out=tmp_path / "out")  # Pinocchio's own lines are not there


def _welded(parent: str, ixy: str) -> tuple[str, str]:
    """An edit adding link 'antenna' (0.01 kg, ixx = iyy = izz = 1e-6 kg m^2, the given ixy)
    fixed to `parent`: ixy = 3e-6 makes its tensor indefinite (moments -2e-6, 1e-6, 4e-6)."""
    return ("</robot>", f'''  <link name="antenna"><inertial><mass value="0.01"/>
    <inertia ixx="1e-6" ixy="{ixy}" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
  <joint name="antenna_joint" type="fixed"><parent link="{parent}"/><child link="antenna"/></joint>
</robot>''')


def test_an_impossible_but_semidefinite_inertia_is_a_warning_and_the_run_works(tmp_path, capfd):
    # principal moments (0.1, 0.0204, 0.0204): 0.1 > 0.0408 breaks the triangle inequality, yet the tensor is
    # positive definite, so M0 is: the run goes on with the tensor as written (issue 8's refusal relaxed)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(i=(_LINK2_INERTIA, _LINK2_INERTIA.replace('ixx="0.00017"', 'ixx="0.1"'))))
    code, _, err = cli(capfd, "run", scenario(tmp_path, **{"robot.urdf": str(urdf)}), "--out", tmp_path / "out")
    assert code == 0 and not error_lines(err), err
    (line,) = [w for w in err.splitlines() if "triangle inequality" in w]
    assert line.startswith("warning: ") and str(urdf) in line and "'link2' (0.0204212, 0.0204212, 0.1)" in line
    assert "the dynamics are those of the tensor as written" in line
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["status"] == "completed"
    # and the dynamics are the tensor's: M0's (2, 2) entry holds link2's iyy, unchanged (0.02042125 + m2 r2^2)
    robot = blf_pin.load_robot(urdf=urdf)
    assert robot.warnings and "triangle inequality" in robot.warnings[0]
    np.testing.assert_allclose(robot.mass_matrix(np.zeros(2))[1, 1], 0.02042125 + 0.85 * 0.155**2, rtol=1e-12)


def test_an_indefinite_inertia_welded_to_the_base_is_ignored_with_a_warning(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(w=_welded("base_link", "3e-6")))
    code, _, err = cli(capfd, "run", scenario(tmp_path, **{"robot.urdf": str(urdf)}), "--out", tmp_path / "out")
    assert code == 0 and not error_lines(err), err
    (line,) = [w for w in err.splitlines() if "positive semi-definite" in w]
    assert str(urdf) in line and "'antenna' (-2e-06, 1e-06, 4e-06)" in line and "welded to the fixed base" in line
    # ignored indeed: M0 and G0 are those of the arm without it
    plain = blf_pin.load_robot(urdf=TWO_LINK)
    robot = blf_pin.load_robot(urdf=urdf)
    q = np.array([0.3, -0.7])
    np.testing.assert_array_equal(robot.mass_matrix(q), plain.mass_matrix(q))
    np.testing.assert_array_equal(robot.gravity_torque(q), plain.gravity_torque(q))


@pytest.mark.parametrize("parent", ["link2", "link1"])
def test_an_indefinite_inertia_on_a_moving_body_is_refused(tmp_path, capfd, parent):
    # fixed to a link that moves: it moves too, and would make M0 indefinite for a light enough arm
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(w=_welded(parent, "3e-6")))
    code, _, err = cli(capfd, "run", scenario(tmp_path, **{"robot.urdf": str(urdf)}), "--out", tmp_path / "out")
    assert_bad_input(code, err, str(urdf), "'antenna'", "not positive semi-definite", "-2e-06", out=tmp_path / "out")


def test_an_indefinite_inertia_behind_a_locked_joint_counts_as_welded(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(w=_welded("link1", "3e-6")))
    robot = blf_pin.load_robot(urdf=urdf, locked_joints=["joint1"])  # link1 and the antenna held still
    assert robot.n == 1 and any("'antenna'" in w and "welded" in w for w in robot.warnings)
    with pytest.raises(ModelError, match="'antenna'.*not positive semi-definite"):
        blf_pin.load_robot(urdf=urdf, locked_joints=["joint2"])  # joint1 still moves link1


@pytest.mark.parametrize(("ixy", "passes"), [("1e-13", True), ("3e-12", False)])
def test_rounding_noise_below_the_absolute_floor_is_semidefinite(tmp_path, ixy, passes):
    # a point mass (tensor 0) with an off-diagonal ixy: moments -+|ixy|; the floor is 1e-12 kg m^2
    # (icub's head ships ixz = 2.4e-35 with all else 0), relative slack alone would refuse any of these
    edit = (_LINK2_INERTIA, f'<inertia ixx="0" ixy="{ixy}" ixz="0" iyy="0" iyz="0" izz="0"/>')
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(i=edit))
    if passes:
        assert blf_pin.load_robot(urdf=urdf).n == 2
    else:
        with pytest.raises(ModelError, match="'link2'.*not positive semi-definite"):
            blf_pin.load_robot(urdf=urdf)


def test_a_unit_free_axis_is_normalised_not_refused(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(a=(_AXIS, '<axis xyz="0 -2 0"/>')))
    code, _, err = cli(capfd, "check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert code == 0 and not error_lines(err)


def test_a_point_mass_is_a_valid_link(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(i=(_LINK2_INERTIA, _LINK2_INERTIA.replace("0.00017", "0").replace("0.02042125", "0"))))
    code, _, err = cli(capfd, "check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert code == 0 and not error_lines(err)


@pytest.mark.parametrize(("locked", "needle"), [
    (["joint1", "joint1"], "'joint1' is given twice"),
    ({"joint1": float("nan")}, "finite"),
    (["joint1", "joint2"], "no actuated joint"),
])
def test_locking_joints_badly_is_one_line(tmp_path, capfd, locked, needle):
    path = scenario(tmp_path, **{"robot.locked_joints": locked})
    code, _, err = cli(capfd, "check", path)
    assert_bad_input(code, err, needle)


def test_the_panda_with_its_mimic_finger_free_is_refused_in_one_line(tmp_path, capfd):
    data = yaml.safe_load((SCENARIOS / "panda_tracking.yaml").read_text())
    data["robot"]["locked_joints"] = ["panda_finger_joint1"]
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    code, _, err = cli(capfd, "check", path)
    assert_bad_input(code, err, "panda_finger_joint2", "mimics joint 'panda_finger_joint1'")


# ====================================================================== 6. paths
def _package_tree(tmp_path: Path) -> tuple[Path, Path]:
    """A package folder with one mesh, and a 'secret' mesh outside it."""
    pkg = tmp_path / "pkgs" / "arm_description" / "meshes"
    pkg.mkdir(parents=True)
    stl = (ROOT / "urdf" / "packages" / "planar3_description" / "meshes" / "link1.stl").read_bytes()
    (pkg / "ok.stl").write_bytes(stl)
    secret = tmp_path / "secret" / "secret.stl"
    secret.parent.mkdir()
    secret.write_bytes(b"SECRET-MESH-MARKER-0123456789".ljust(80, b" ") + stl[80:])
    return tmp_path / "pkgs", secret


@pytest.mark.parametrize("uri", ["package://arm_description/../../secret/secret.stl",
                                 "package://arm_description/meshes/../../../secret/secret.stl",
                                 "package://../secret/secret.stl"])
def test_a_package_path_cannot_leave_its_package_folder(tmp_path, capfd, uri):
    dirs, secret = _package_tree(tmp_path)
    visual = ('<visual><geometry><mesh filename="package://arm_description/meshes/ok.stl"/></geometry></visual>'
              f'<visual><geometry><mesh filename="{uri}"/></geometry></visual>')
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(v=("</inertial>\n    <visual>", "</inertial>\n    " + visual + "\n    <visual>")))
    path = scenario(tmp_path, **{"robot.urdf": str(urdf), "robot.package_dirs": [str(dirs)]})
    record = tmp_path / "replay.html"
    code, _, err = cli(capfd, "run", path, "--out", tmp_path / "out", "--no-plots", "--record", record)
    assert code == 0, err
    assert "leave their package folder" in err and len(err.strip().splitlines()) == 1
    with pytest.warns(blf_pin.BlfWarning, match="leave their package folder"):
        robot = blf_pin.load_scenario(path).robot
    meshes = {g.meshPath for g in robot.visual_model.geometryObjects if g.meshPath}
    assert meshes and all(str(secret) not in m for m in meshes)
    html = record.read_text()
    import base64

    decoded = b"".join(base64.b64decode(c) for c in re.findall(r'^"([A-Za-z0-9+/=]+)",?$', html, re.M))
    assert b"SECRET-MESH-MARKER" not in decoded


@pytest.mark.parametrize("where", ["existing_folder", "not_html", "under_a_file", "name_too_long", "in_proc"])
def test_a_bad_record_path_is_refused_before_the_run(tmp_path, capfd, where):
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder.html").mkdir()
    record = {"existing_folder": tmp_path / "folder.html", "not_html": tmp_path / "replay.txt",
              "under_a_file": tmp_path / "file" / "r.html", "name_too_long": tmp_path / ("r" * 300 + ".html"),
              "in_proc": Path("/proc/blf-pin/r.html")}[where]
    out = tmp_path / "out"
    code, stdout, err = cli(capfd, "run", scenario(tmp_path), "--out", out, "--record", record)
    assert_bad_input(code, err, "--record", out=out)
    assert "simulating" not in stdout


def test_a_record_inside_the_output_folder_is_part_of_its_set(tmp_path, capfd):
    out = tmp_path / "out"
    code, _, err = cli(capfd, "run", scenario(tmp_path), "--out", out, "--no-plots", "--record", out / "replay.html")
    assert code == 0, err
    assert (out / "replay.html").stat().st_size > 100_000
    assert "replay.html" in json.loads((out / ".blf-pin.json").read_text())["entries"]
    assert cli(capfd, "run", scenario(tmp_path), "--out", out, "--no-plots")[0] == 0  # a rerun may replace it
    assert not (out / "replay.html").exists()


def test_a_record_at_a_planted_symlink_replaces_the_link(tmp_path, capfd):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (tmp_path / "replay.html").symlink_to(victim)
    code, _, err = cli(capfd, "run", scenario(tmp_path), "--out", tmp_path / "out", "--no-plots",
                       "--record", tmp_path / "replay.html")
    assert code == 0, err
    assert victim.read_text() == "precious\n" and not (tmp_path / "replay.html").is_symlink()


# ====================================================================== 7. the Python API
@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """A loaded tiny scenario and the pieces of a run, shared by the API cases."""
    path = scenario(tmp_path_factory.mktemp("api"))
    s = blf_pin.load_scenario(path)
    return {"s": s, "robot": s.robot, "ctrl": s.make_controller(), "path": path}


_DEFAULT = object()


def _sim(ctx, **kw):
    """simulate() on the tiny scenario's pieces, some replaced: the plant and the Controller are
    built here from dt, the law (`controller`), reference, bound and observer, as a user would."""
    s = ctx["s"]
    args = {"duration": 0.01, "q0": s.q0, "dq0": s.dq0}
    args.update(kw)
    dt = args.pop("dt", 0.001)
    plant = args.pop("plant", _DEFAULT)
    law = args.pop("controller", ctx["ctrl"])
    reference, bound = args.pop("reference", s.reference), args.pop("bound", s.bound)
    observer = args.pop("observer", None)
    ctrl = blf_pin.Controller(s.robot, law, reference, bound, dt, observer)
    if plant is _DEFAULT:
        plant = blf_pin.PinocchioPlant(s.robot, dt, s.disturbance)
    return blf_pin.simulate(plant, ctrl, **args)


def _sin(*a):
    return blf_pin.Sinusoid(*a)


V, T = ValueError, TypeError
API = {  # a call that must raise a blf-pin error which is also the given builtin
    "run_none": (lambda c: blf_pin.run(None), T),
    "run_a_path": (lambda c: blf_pin.run(str(c["path"])), T),
    "run_unknown_barrier": (lambda c: blf_pin.run(c["s"], barrier="nope"), V),
    "make_barrier_unknown": (lambda c: blf_pin.make_barrier("nope"), V),
    "make_barrier_none": (lambda c: blf_pin.make_barrier(None), T),
    "simulate_dt_0": (lambda c: _sim(c, dt=0.0), V),
    "simulate_dt_negative": (lambda c: _sim(c, dt=-1e-3), V),
    "simulate_dt_nan": (lambda c: _sim(c, dt=math.nan), V),
    "simulate_dt_text": (lambda c: _sim(c, dt="1ms"), T),
    "simulate_duration_negative": (lambda c: _sim(c, duration=-1.0), V),
    "simulate_duration_0": (lambda c: _sim(c, duration=0.0), V),
    "simulate_duration_inf": (lambda c: _sim(c, duration=math.inf), V),
    "simulate_steps_overflow": (lambda c: _sim(c, duration=1e300, dt=1e-10), V),
    "simulate_dt_above_duration": (lambda c: _sim(c, duration=0.01, dt=0.1), V),
    "simulate_not_whole_steps": (lambda c: _sim(c, duration=0.01, dt=0.003), V),
    "simulate_plant_none": (lambda c: _sim(c, plant=None), T),
    "simulate_q0_wrong_size": (lambda c: _sim(c, q0=[0.0] * 3), V),
    "simulate_q0_nan": (lambda c: _sim(c, q0=[math.nan, 0.0]), V),
    "simulate_dq0_text": (lambda c: _sim(c, dq0="still"), T),
    "simulate_controller_none": (lambda c: _sim(c, controller=None), T),
    "simulate_controller_3_joints": (lambda c: _sim(c, controller=blf_pin.BLFController([1.0] * 3, [20.0] * 3)), V),
    "simulate_reference_3_joints": (lambda c: _sim(c, reference=_sin(0.0, [0.1] * 3, 1.0, 0.0)), V),
    "simulate_bound_a_number": (lambda c: _sim(c, bound=0.2), T),
    "simulate_callback_not_callable": (lambda c: _sim(c, callbacks=[42]), T),
    "simulate_observer_3_joints": (lambda c: _sim(c, observer=blf_pin.NonlinearObserver([20.0] * 3)), V),
    "controller_k1_negative": (lambda c: blf_pin.BLFController([-1.0, 1.0], [20.0, 20.0]), V),
    "controller_k1_nan": (lambda c: blf_pin.BLFController([math.nan, 1.0], [20.0, 20.0]), V),
    "controller_k1_zero": (lambda c: blf_pin.BLFController([0.0, 1.0], [20.0, 20.0]), V),
    "controller_K2_inf": (lambda c: blf_pin.BLFController([1.0, 1.0], [20.0, math.inf]), V),
    "controller_lengths_differ": (lambda c: blf_pin.BLFController([1.0, 1.0], [20.0] * 3), V),
    "controller_k1_matrix": (lambda c: blf_pin.BLFController(np.eye(2), [20.0, 20.0]), V),
    "controller_k1_text": (lambda c: blf_pin.BLFController("fast", [20.0, 20.0]), T),
    "controller_k1_none": (lambda c: blf_pin.BLFController(None, [20.0, 20.0]), T),
    "controller_barrier_name": (lambda c: blf_pin.BLFController([1.0, 1.0], [20.0, 20.0], "log"), T),
    "sinusoid_shapes_differ": (lambda c: _sin(0.0, [1.0, 2.0, 3.0], [1.0, 2.0], 0.0), V),
    "sinusoid_amplitude_nan": (lambda c: _sin(0.0, math.nan, 1.0, 0.0), V),
    "sinusoid_frequency_inf": (lambda c: _sin(0.0, 1.0, math.inf, 0.0), V),
    "sinusoid_offset_nan": (lambda c: _sin(math.nan, 1.0, 1.0, 0.0), V),
    "sinusoid_phase_text": (lambda c: _sin(0.0, 1.0, 1.0, "late"), T),
    "sinusoid_offset_none": (lambda c: _sin(None, 1.0, 1.0, 0.0), T),
    "bound_X1_negative": (lambda c: blf_pin.Bound(_sin(0.2, 0.0, 0.0, 0.0), -0.1, 0.0), V),
    "bound_X1_wrong_size": (lambda c: blf_pin.Bound(_sin([0.2, 0.2], 0.0, 0.0, 0.0), [0.1] * 3, 0.0), V),
    "bound_center_nan": (lambda c: blf_pin.Bound(_sin(0.2, 0.0, 0.0, 0.0), 0.1, math.nan), V),
    "bound_k_c_a_number": (lambda c: blf_pin.Bound(0.2, 0.1, 0.0), T),
    "disturbance_not_a_signal": (lambda c: blf_pin.Disturbance(torque=[1.0, 2.0]), T),
    "observer_kf_negative": (lambda c: blf_pin.NonlinearObserver([-20.0, 20.0]), V),
    "momentum_observer_kf_nan": (lambda c: __import__("blf_pin.observer").observer.MomentumObserver([math.nan]), V),
    "mass_matrix_3_values": (lambda c: c["robot"].mass_matrix([0.0, 0.0, 0.0]), V),
    "mass_matrix_none": (lambda c: c["robot"].mass_matrix(None), T),
    "mass_matrix_text": (lambda c: c["robot"].mass_matrix("ab"), T),
    "forward_dynamics_tau_size": (lambda c: c["robot"].forward_dynamics([0.0, 0.0], [0.0, 0.0], [1.0]), V),
    "inverse_dynamics_matrix": (lambda c: c["robot"].inverse_dynamics(np.zeros((2, 2)), [0.0, 0.0], [0.0, 0.0]), V),
    "coriolis_dq_none": (lambda c: c["robot"].coriolis_matrix([0.0, 0.0], None), T),
    "gravity_torque_list_of_text": (lambda c: c["robot"].gravity_torque(["a", "b"]), T),
    "nonlinear_effects_size": (lambda c: c["robot"].nonlinear_effects(np.zeros(5), np.zeros(5)), V),
    "momentum_size": (lambda c: c["robot"].momentum([0.0], [0.0]), V),
    "dynamics_terms_size": (lambda c: c["robot"].dynamics_terms(np.zeros(3), np.zeros(3)), V),
    "from_urdf_none": (lambda c: blf_pin.RobotModel.from_urdf(None), T),
    "from_urdf_number": (lambda c: blf_pin.RobotModel.from_urdf(42), T),
    "load_robot_lock_twice": (lambda c: blf_pin.load_robot(urdf=TWO_LINK, locked_joints=["joint1", "joint1"]), V),
    "load_robot_lock_text": (lambda c: blf_pin.load_robot(urdf=TWO_LINK, locked_joints="joint1"), T),
    "load_robot_neither": (lambda c: blf_pin.load_robot(), V),
    "compare_none": (lambda c: blf_pin.run_comparison(None), T),
    "compare_unknown_barrier": (lambda c: blf_pin.run_comparison(c["s"], ["nope"]), V),
    "compare_barriers_a_string": (lambda c: blf_pin.run_comparison(c["s"], "log"), T),
    "compare_workers_0": (lambda c: blf_pin.run_comparison(c["s"], ["log"], workers=0), V),
}


@pytest.mark.parametrize("case", list(API))
def test_the_python_api_raises_the_packages_errors(api, case):
    call, builtin = API[case]
    with pytest.raises(BlfError) as info:
        call(api)
    assert isinstance(info.value, builtin), type(info.value).__mro__
    assert "\n" not in str(info.value) and str(info.value)


class _ReprRaises:
    def __repr__(self):
        raise RuntimeError("a user's __repr__ that fails")


def _nested(depth: int) -> list:
    value: list = []
    for _ in range(depth):
        value = [value]
    return value


@pytest.mark.parametrize("value, shown", [
    (list(range(10**6)) + ["x"], "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16..."),
    (_nested(5000), "[[[[[[[[[...]]]]]]]]]"),  # a full repr would recurse 5000 deep
    ([_ReprRaises(), 1.0], "[<_ReprRaises>, 1.0]"),  # its repr is never called
])
def test_an_arguments_value_is_shown_in_bounded_time_and_size(value, shown):
    # the Python API's argument checks show a value with blf_pin.text.show (as the loader does):
    # at most 60 characters, without building a full repr (no recursion, no user __repr__)
    with pytest.raises(InputTypeError) as info:
        blf_pin.BLFController(value, [20.0, 20.0])
    assert str(info.value) == f"BLFController.k1: expected numbers, got {shown}"
    assert len(shown) <= 60


@pytest.mark.parametrize("change, message", [
    ({"samples": -10**5000}, "<sweep>: samples: expected a positive whole number of draws, got <an integer of "
                             "5001 digits>"),
    ({"samples": 10**5000}, "<sweep>: samples: <an integer of 5001 digits> draws of nothing: no axis of vary is "
                            "uniform or normal"),
    ({"vary": {"controller.K2": {"grid": [_nested(3000)]}}},
     "<sweep>: vary.controller.K2.grid[0]: expected a number, text, true/false, null or a list of numbers (per "
     "joint), got [[[[[[[[[...]]]]]]]]]"),
])
def test_a_sweep_mapping_of_the_python_api_is_shown_bounded(change, message):
    # a sweep given as a mapping never went through the YAML loader's bounds: an integer past
    # Python's int-string limit and a 3000-deep list are shown, not a ValueError / RecursionError
    from blf_pin.study import sweep_from_dict

    data = {"version": 1, "name": "t", "scenario": str(SCENARIOS / "paper_case2.yaml"),
            "vary": {"controller.K2": {"grid": [10.0, 20.0]}}, "samples": None, **change}
    with pytest.raises(ScenarioError) as info:
        sweep_from_dict(data)
    assert str(info.value) == message


def test_load_sweep_of_a_mapping_is_a_type_error():
    with pytest.raises(InputTypeError) as info:
        blf_pin.load_sweep({"version": 1})
    assert str(info.value) == ("load_sweep: expected the path of a sweep file, got {'version': 1} (blf_pin.sweep "
                               "takes a mapping too)")


def test_the_error_classes_are_also_the_builtins():
    from blf_pin.exceptions import ConstraintBreach, InputTypeError, Interrupted

    assert issubclass(ScenarioError, ValueError) and issubclass(ModelError, ValueError)
    assert issubclass(InputTypeError, TypeError) and issubclass(InputTypeError, ScenarioError)
    for cls in (SimulationError, ConstraintBreach, Interrupted):
        assert issubclass(cls, RuntimeError) and issubclass(cls, BlfError)
    error = InputTypeError("expected a Scenario, got NoneType", key="run")
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is InputTypeError and str(back) == str(error)


def test_valid_arguments_in_other_forms_are_accepted(api):
    robot = api["robot"]
    np.testing.assert_array_equal(robot.mass_matrix([0.1, 0.2]), robot.mass_matrix(np.array([0.1, 0.2])))
    np.testing.assert_array_equal(robot.mass_matrix(np.array([0, 0])), robot.mass_matrix(np.zeros(2)))
    r = _sim(api, q0=[-0.08, 0.05], dq0=[0, 0])
    assert r.steps == 11 and r.failure is None


_junk = st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.floats(allow_nan=True, allow_infinity=True),
                  st.integers(-3, 3), st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
                  st.lists(st.text(max_size=2), max_size=3), st.just([[1.0, 2.0]]), st.just({}))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(k1=_junk, K2=_junk, amplitude=_junk, X1=_junk, q=_junk)
def test_any_argument_is_accepted_or_refused_with_the_packages_error(api, k1, K2, amplitude, X1, q):
    calls = [lambda: blf_pin.BLFController(k1, K2), lambda: blf_pin.Sinusoid(0.0, amplitude, 1.0, 0.0),
             lambda: blf_pin.Bound(blf_pin.Sinusoid.constant(0.2, 2), X1, 0.0),
             lambda: api["robot"].forward_dynamics(q, q, q)]
    for call in calls:
        try:
            call()
        except BlfError as error:
            assert isinstance(error, (ValueError, TypeError)) and "\n" not in str(error)


# ====================================================================== 8. no noise
def test_an_overflowing_run_prints_no_numpy_warning(tmp_path):
    done = blf("run", scenario(tmp_path, **{"robot.gravity": [0.0, 0.0, -1e308]}), "--out", tmp_path / "out")
    assert done.returncode == 1
    assert_one_line(done.stderr, "run failed")
    assert "RuntimeWarning" not in done.stderr and "overflow" not in done.stderr


def test_an_overflowing_compare_prints_no_numpy_warning(tmp_path, capfd):
    code, _, err = cli(capfd, "compare", scenario(tmp_path, **{"controller.K2": 1e150}), "--out", tmp_path / "c",
                       "--barriers", "quadratic", "--jobs", "1")
    assert code == 1
    assert_one_line(err, "run failed")


@pytest.mark.parametrize("where", ["out", "scenario", "urdf", "record"])
def test_a_newline_in_a_path_stays_on_one_line(tmp_path, capfd, where):
    (tmp_path / "file").write_text("x")
    weird = "bad\nname"
    args = ["run", scenario(tmp_path), "--out", tmp_path / "out"]
    if where == "out":
        args[3] = tmp_path / "file" / weird
    elif where == "scenario":
        args[1] = tmp_path / f"{weird}.yaml"
    elif where == "urdf":
        # relative (to the scenario's folder): a long temporary path would be cut from the message
        args[1] = scenario(tmp_path, **{"robot.urdf": f"{weird}.urdf"})
    else:
        args += ["--record", tmp_path / "file" / f"{weird}.html"]
    code, _, err = cli(capfd, *args)
    line = assert_bad_input(code, err)
    assert "bad\\nname" in line


def test_a_newline_in_a_key_stays_on_one_line(tmp_path, capfd):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**TINY, "contr\noller": {"k1": 1}}))
    code, _, err = cli(capfd, "check", path)
    assert "contr\\noller" in assert_bad_input(code, err)


def test_a_newline_in_a_joint_name_stays_on_one_line(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(j=('name="joint2"', 'name="joint&#10;2"'), m=(_LINK2_MASS, '<mass value="-1"/>')))
    code, _, err = cli(capfd, "check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert_bad_input(code, err, "mass -1")
    urdf.write_text(_urdf(a=(_AXIS, '<axis xyz="0 0 0"/>')).replace('name="joint1"', 'name="joint&#10;1"'))
    code, _, err = cli(capfd, "check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert "joint\\n1" in assert_bad_input(code, err)


def test_warnings_with_newlines_stay_on_their_lines(tmp_path, capfd):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(v=("</inertial>\n    <visual>", '</inertial>\n    <visual><geometry><mesh '
                                                         'filename="nowhere&#10;mesh.stl"/></geometry></visual>\n'
                                                         "    <visual>")))
    code, _, err = cli(capfd, "check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: ") and "nowhere\\nmesh.stl" in lines[0]


def test_pinocchio_prints_nothing_beside_the_one_line(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_urdf(j=('name="joint2"', 'name="joint1"')))
    done = blf("check", scenario(tmp_path, **{"robot.urdf": str(urdf)}))
    assert done.returncode == 2
    assert_one_line(done.stderr, "not unique")
    assert "Error:" not in done.stderr and ".cpp" not in done.stderr


def test_the_fuzzed_scenario_never_leaks_a_warning_or_traceback(tmp_path, capfd):
    # a few hundred values of a tiny run's keys: every outcome is 0, 1 or 2 with at most one line
    import random

    rng = random.Random(8)
    values = [0.0, -1.0, 1e308, -1e308, 1e-308, 1e300, float("inf"), 5, "x", None, [], {}, [1e308, 1e308]]
    keys = ["duration", "dt", "controller.k1", "controller.K2", "observer.kf", "initial.dq", "constraint.X1",
            "reference.amplitude", "reference.frequency", "disturbance.torque", "robot.gravity"]
    for i in range(40):
        changes = {rng.choice(keys): rng.choice(values) for _ in range(2)}
        changes = {k: v for k, v in changes.items() if v is not None}
        out = tmp_path / f"o{i}"
        try:
            path = scenario(tmp_path, f"f{i}.yaml", **changes)
        except (TypeError, AttributeError):  # a dotted key under a value that is not a mapping
            continue
        code, _, err = cli(capfd, "run", path, "--out", out, "--no-plots")
        assert code in (0, 1, 2), (changes, err)
        if code:
            assert_one_line(err)
        if code == 1:
            assert_consistent(out)
        if code == 2:
            assert not out.exists()
        assert "Traceback" not in err and "Warning" not in err
