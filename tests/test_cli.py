"""The command line: files written, exit codes, one-line errors for every kind of bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS

from blf_pin.cli import main

URDF = str(ROOT / "urdf" / "two_link.urdf")


def _case2(**changes) -> dict:
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    data["robot"] = {"urdf": URDF}
    for key, value in changes.items():
        target = data
        *parents, last = key.split(".")
        for p in parents:
            target = target[p]
        if value is _DELETE:
            del target[last]
        else:
            target[last] = value
    return data


_DELETE = object()


def _write(tmp_path: Path, data, name="s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


def _run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_the_contract_files(tmp_path, capsys):
    out = tmp_path / "case1"
    code, stdout, err = _run(["run", SCENARIOS / "paper_case1.yaml", "--out", out], capsys)
    assert code == 0, err
    assert "constraint satisfied" in stdout and "joint2" in stdout
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[:3] == ["t", "q_1", "q_2"]
    assert header == ["t"] + [f"{s}_{j}" for s in ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat")
                              for j in (1, 2)]
    assert len(rows) == 1 + 20001
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(20.0)
    m = json.loads((out / "metrics.json").read_text())
    for key in ("scenario", "steps", "wall_time_s", "realtime_factor", "constraint_satisfied", "joints"):
        assert key in m
    assert m["steps"] == 20001 and m["constraint_satisfied"] is True
    assert [j["name"] for j in m["joints"]] == ["joint1", "joint2"]
    for j in m["joints"]:
        assert {"max_abs_e1", "max_e1_over_kq", "rms_e1", "max_abs_tau"} <= set(j)
    resolved = yaml.safe_load((out / "scenario.yaml").read_text())
    assert resolved["controller"]["K2"] == [20.0, 20.0]
    for fig in ("tracking.png", "position_error.png", "velocity_error.png", "torque.png"):
        assert (out / fig).stat().st_size > 10_000
    assert not (out / "disturbance.png").exists()  # case 1 has no observer


def test_unconstrained_kq_is_inf_in_the_csv(tmp_path, capsys):
    out = tmp_path / "u"
    code, _, err = _run(["run", SCENARIOS / "example_unconstrained.yaml", "--out", out, "--no-plots"], capsys)
    assert code == 0, err
    with open(out / "trajectory.csv") as fh:
        reader = csv.DictReader(fh)
        row = next(reader)
    assert row["kq_1"] == "inf" and float(row["kq_2"]) > 0
    assert not list(out.glob("*.png"))


def test_check_validates_without_running(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(["check", SCENARIOS / "paper_case3.yaml"], capsys)
    assert code == 0 and "ok" in out
    assert not (tmp_path / "runs").exists()


BAD = {
    "malformed_yaml": ("name: x\nrobot: {urdf: a\n  dt: [\n", "line"),
    "unknown_top_key": (dict(_case2(), controler={"k1": 1}), "controler"),
    "misspelt_gain": (_case2(controller={"k1": 1.8, "K3": 20.0}), "did you mean 'K2'"),
    "wrong_length": (_case2(**{"initial.q": [0.1, 0.2, 0.3]}), "initial.q"),
    "zero_dt": (_case2(dt=0.0), "dt"),
    "negative_duration": (_case2(duration=-1.0), "duration"),
    "nan_dt": (_case2(dt=float("nan")), "dt"),
    "inf_duration": (_case2(duration=float("inf")), "duration"),
    "dt_not_dividing_duration": (_case2(dt=0.003), "not a whole number of steps"),
    "run_too_long_for_memory": (_case2(duration=1e6), "GB of memory"),
    "kq_nonpositive": (_case2(**{"constraint.k_c": 0.12}), "constraint.k_c"),
    "xd_beyond_X1": (_case2(**{"constraint.X1": [0.1, 0.14]}), "constraint.X1"),
    "e1_at_start_outside": (_case2(**{"initial.q": [-0.08, -0.2]}), "initial.q"),
    "missing_urdf": (_case2(robot={"urdf": "nowhere/arm.urdf"}), "robot.urdf"),
    "python_tag": ("name: !!python/object/apply:os.system ['echo pwned']\n", "not allowed"),
    "string_gain": (_case2(controller={"k1": "fast", "K2": 20.0}), "controller.k1"),
    "unknown_barrier": (_case2(controller={"k1": 1.8, "K2": 20.0, "barrier": "imporved_log"}), "improved_log"),
    "negative_kf": (_case2(observer={"kf": -1.0}), "observer.kf"),
    "unknown_joint": (_case2(**{"initial.q": {"joint1": 0.0, "joint3": 0.0}}), "joints are: joint1, joint2"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_exits_2_with_one_line_naming_the_key(tmp_path, capsys, case):
    data, needle = BAD[case]
    path = _write(tmp_path, data)
    out = tmp_path / "out"
    code, stdout, err = _run(["run", path, "--out", out], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0] and needle in lines[0]
    assert "Traceback" not in err
    assert not out.exists()  # nothing half-written


def test_missing_scenario_file(tmp_path, capsys):
    code, _, err = _run(["run", tmp_path / "none.yaml"], capsys)
    assert code == 2 and "file not found" in err


def test_bad_option_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run"])
    assert exc.value.code == 2


def test_gains_breaking_eq37_run_with_a_warning(tmp_path, capsys):
    data = _case2(controller={"k1": 1.8, "K2": 0.4}, duration=0.5)
    code, _, err = _run(["run", _write(tmp_path, data), "--out", tmp_path / "o", "--no-plots"], capsys)
    assert "warning" in err and "K2 > 1/2" in err
    assert code in (0, 1)  # it runs; whether the weak loop keeps the bound is the physics' call


def test_sampled_data_warning(tmp_path, capsys):
    data = _case2(dt=0.002, duration=0.1)
    code, _, err = _run(["check", _write(tmp_path, data)], capsys)
    assert code == 0 and "dt K2 / lambda_min(M0(q0))" in err and "diverges above 2" in err


def test_breach_in_discrete_time_exits_1_and_keeps_what_was_computed(tmp_path, capsys):
    # dt K2 / lambda_min(M0) = 10 (> 2): the zero-order-hold loop diverges and the bound breaks.
    data = _case2(dt=0.01)
    out = tmp_path / "breach"
    code, stdout, err = _run(["run", _write(tmp_path, data), "--out", out, "--no-plots"], capsys)
    assert code == 1
    assert "constraint breached at t =" in err and "joint" in err and "k_q" in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["constraint_satisfied"] is False and m["completed"] is False
    assert m["breach"]["abs_e1"] >= m["breach"]["k_q"]
    rows = (out / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == m["steps"] == m["breach"]["step"] + 1


def test_console_script_has_no_traceback(tmp_path):
    path = _write(tmp_path, _case2(controller={"k1": 1.8}))
    proc = subprocess.run([sys.executable, "-m", "blf_pin", "check", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "controller.K2" in proc.stderr and "Traceback" not in proc.stderr


def test_every_exported_name_resolves():
    import blf_pin

    for name in blf_pin.__all__:
        assert getattr(blf_pin, name) is not None, name


@pytest.mark.serial
def test_ctrl_c_keeps_what_was_computed(tmp_path):
    # A real SIGINT to a real run: the files hold every step up to the interrupt; exit 130.
    import signal
    import time

    data = _case2(duration=400.0)  # 400,001 steps: ~20 s, long enough to be interrupted
    path = _write(tmp_path, data)
    out = tmp_path / "stopped"
    proc = subprocess.Popen([sys.executable, "-m", "blf_pin", "run", str(path), "--out", str(out), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "simulating" in proc.stdout.readline()  # printed just before the loop starts
    time.sleep(3.0)  # past the signals sampled before the loop (~1 s for 400,001 steps on a loaded machine)
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted at t =" in err
    assert "INTERRUPTED at t =" in stdout and "constraint satisfied" not in stdout  # the summary line
    m = json.loads((out / "metrics.json").read_text())
    assert m["completed"] is False and 0 < m["steps"] < 400_001
    assert m["status"] == "interrupted" and m["constraint_satisfied"] is None
    rows = (out / "trajectory.csv").read_text().count("\n") - 1
    assert rows == m["steps"]


@pytest.mark.parametrize("name", ["paper_case2", "panda_tracking", "example_unconstrained"])
def test_the_resolved_scenario_reruns_to_the_same_result(tmp_path, name):
    from blf_pin import load_scenario, run
    from blf_pin.scenario import dump_resolved

    s = load_scenario(SCENARIOS / f"{name}.yaml")
    again = tmp_path / "resolved.yaml"
    again.write_text(dump_resolved(s))
    s2 = load_scenario(again)
    assert s2.resolved == s.resolved
    short = {"duration": 0.5}
    from blf_pin.scenario import read_yaml, scenario_from_dict

    r1 = run(scenario_from_dict({**read_yaml(SCENARIOS / f"{name}.yaml"), **short}, base_dir=SCENARIOS))
    r2 = run(scenario_from_dict({**read_yaml(again), **short}, base_dir=tmp_path))
    np.testing.assert_array_equal(r1.q, r2.q)


def test_a_resolved_scenario_checks_its_joints(tmp_path, capsys):
    data = _case2(joints=["shoulder", "elbow"])
    code, _, err = _run(["check", _write(tmp_path, data)], capsys)
    assert code == 2 and "joints" in err and "joint1" in err


def test_unwritable_output_folder_is_a_bad_input_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, stdout, err = _run(["run", SCENARIOS / "paper_case1.yaml", "--out", blocker / "sub", "--no-plots"], capsys)
    assert code == 2 and "--out" in err and "cannot create the folder" in err
    assert "simulating" not in stdout  # refused before any simulation
