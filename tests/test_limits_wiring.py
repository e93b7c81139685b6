"""Issue 9 wired in: the scenario keys (constraint lower/upper/limits, actuators), the
Controller's side selection and actuator stage, the CSV and metrics, `check`, `run` and
`compare --saturation`. The math itself is tested in test_limits.py / test_saturation.py."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import yaml
from reference import SCENARIOS

from blf_pin import Controller, ScenarioError, load_scenario, run, scenario_from_dict
from blf_pin.cli import main
from blf_pin.compare import run_comparison, write_comparison
from blf_pin.exceptions import BlfWarning, ConstraintBreach
from blf_pin.output import write_csv
from blf_pin.safe_yaml import read_yaml
from blf_pin.scenario import dump_resolved


def _raw(name: str) -> dict:
    return read_yaml(SCENARIOS / name)  # the package's reader (PyYAML reads 1.0e8 as text)


def _load(data: dict, **overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        return scenario_from_dict(data, base_dir=SCENARIOS, file="s.yaml", overrides=overrides or None)


def _error(data: dict, **overrides) -> str:
    with pytest.raises(ScenarioError) as info:
        _load(data, **overrides)
    return str(info.value)


# ---------------------------------------------------------------- the loader
def test_asymmetric_form_resolves_to_lower_and_upper_and_reruns_identically():
    s = _load(_raw("joint_limits_2link.yaml"), duration=1.0)
    assert s.resolved["constraint"]["lower"]["offset"] == [-0.2, -0.6]
    assert s.resolved["constraint"]["upper"]["offset"] == [1.0, 0.3]
    again = _load(yaml.safe_load(dump_resolved(s)))
    a, b = run(s), run(again)
    np.testing.assert_array_equal(a.q, b.q)  # the resolved scenario is the same run, bit for bit
    np.testing.assert_array_equal(a.kq, np.where(a.e1 > 0, a.kb, a.ka))


def test_limits_urdf_takes_the_urdf_range_less_the_margin():
    s = _load(_raw("panda_limits.yaml"), duration=0.01)
    lower = np.array([j.lower for j in s.robot.joints]) + 0.02
    upper = np.array([j.upper for j in s.robot.joints]) - 0.02
    np.testing.assert_array_equal(s.limits.lower.offset, lower)
    np.testing.assert_array_equal(s.limits.upper.offset, upper)
    assert s.resolved["constraint"]["lower"]["offset"] == lower.tolist()  # explicit numbers: re-runs alike


def test_one_sided_limit_leaves_the_other_side_unbounded():
    data = _raw("joint_limits_2link.yaml")
    data["constraint"] = {"upper": [1.0, 0.3]}
    s = _load(data, duration=0.5)
    assert np.all(s.limits.lower.offset == -math.inf)
    r = run(s)
    assert r.completed and np.all(r.ka == math.inf)
    # where e1 <= 0 the law is the unconstrained one (k = inf): |e1| < kq still holds
    assert np.all(np.abs(r.e1) < r.kq)


@pytest.mark.parametrize("constraint, key, words", [
    ({"lower": -0.2, "k_c": 1.0}, "constraint.k_c", "excludes k_c"),
    ({"upper": 1.0, "center": 0.0}, "constraint.center", "excludes center"),
    ({"limits": "urdf", "lower": -0.2}, "constraint.lower", "give one or the other"),
    ({"lower": -0.2, "margin": 0.1}, "constraint.margin", "goes with from_urdf: true or limits: urdf"),
    ({"limits": "urdf", "margin": 3.2}, "constraint.margin", "leaves no range for joint"),
    ({"limits": "file"}, "constraint.limits", "known: urdf"),
    ({"k_c": 0.3, "margin": 0.1}, "constraint.margin", "goes with from_urdf"),
])
def test_bad_constraint_forms_name_the_key(constraint, key, words):
    data = _raw("joint_limits_2link.yaml")
    data["constraint"] = constraint
    if "k_c" in constraint or "center" in constraint:
        data["reference"] = {"amplitude": 0.1, "frequency": 1.0}
        data["initial"] = {"q": [0.0, 0.0]}
    if "limits" in constraint:  # the two-link URDF's limits are +-pi
        data["reference"] = {"amplitude": 0.1, "frequency": 1.0}
        data["initial"] = {"q": [0.0, 0.0]}
    message = _error(data)
    assert f"s.yaml: {key}:" in message and words in message, message


def test_reference_or_initial_position_outside_the_limits_is_refused_naming_joint_time_and_values():
    data = _raw("joint_limits_2link.yaml")
    data["constraint"] = {"lower": [-0.2, -0.6], "upper": [0.85, 0.3]}  # x_d1 reaches 0.9
    data["initial"] = {"q": [0.8, 0.25]}
    message = _error(data)
    # the first time on the 1 ms grid: 0.5 + 0.4 sin t > 0.85 from t = asin(0.875) = 1.0654 s
    assert "s.yaml: reference: joint joint1: reference x_d = 0.850109 at t = 1.066 s" in message
    assert "(lower, upper) = (-0.2, 0.85)" in message
    data["constraint"] = {"lower": [-0.2, -0.6], "upper": [1.0, 0.3]}
    data["initial"] = {"q": [0.9, 0.3]}
    message = _error(data)
    assert "s.yaml: initial.q: joint joint2: initial position q(0) = 0.3 at t = 0 s" in message


@pytest.mark.parametrize("actuators, key, words", [
    ({"effort": 10.0, "compensation": "auxiliary"}, "actuators.compensation", "needs saturation: clip"),
    ({"effort": 10.0, "saturation": "clip", "K_xi": 5.0}, "actuators.K_xi", "goes with compensation: auxiliary"),
    ({"effort": "urdff"}, "actuators.effort", "known: urdf"),
    ({"effort": -1.0}, "actuators.effort", "must be > 0"),
    ({"saturation": "clamp"}, "actuators.saturation", "known: none, clip"),
])
def test_bad_actuators_name_the_key(actuators, key, words):
    data = _raw("paper_case3_saturated.yaml")
    data["actuators"] = actuators
    message = _error(data)
    assert f"s.yaml: {key}" in message and words in message, message


def test_a_compensation_gain_that_raises_the_command_is_warned():
    data = _raw("paper_case3_saturated.yaml")
    data["actuators"] = {"effort": 15.0, "saturation": "clip", "compensation": "auxiliary", "K_xi": 2000.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        s = scenario_from_dict(data, base_dir=SCENARIOS, file="s.yaml")
    assert any("actuators.K_xi = 2000" in w and "raises the command" in w for w in s.warnings)


# ---------------------------------------------------------------- the closed loop
def test_paper_case2_written_as_lower_and_upper_is_the_symmetric_run():
    # Case 2: x_d1 = 0.14 sin t, k_q1 = 0.1 + 0.05 cos t, so x_d1 -+ k_q1 = -+0.1 + A sin(t + p)
    # (one sinusoid each; joint 2 likewise): the asymmetric loader form gives k_a = k_b = k_q up
    # to rounding and blf_pin.run reproduces the paper's run (1e-10 rad over 10 s: the rounding
    # of (x_d + k_q) - x_d, amplified by a stable loop, as in test_limits.py).
    base = _raw("paper_case2.yaml")
    sym = _load(base, duration=10.0)

    def side(sign):  # x_d + sign k_q = sign 0.1 + a sin t + b cos t, as offset + A sin(t + phase)
        a = np.array([0.14, sign * 0.05])
        b = np.array([sign * 0.05, 0.14])
        return {"offset": sign * 0.1, "amplitude": np.hypot(a, b).tolist(), "frequency": 1.0,
                "phase": np.arctan2(b, a).tolist()}

    data = dict(base, constraint={"lower": side(-1.0), "upper": side(1.0)})
    asym = _load(data, duration=10.0)
    a, b = run(asym), run(sym)
    assert a.completed and b.completed
    np.testing.assert_allclose(a.ka, b.kq, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.kb, b.kq, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-8)


def test_a_breach_of_an_asymmetric_limit_names_the_limit_crossed():
    # joint 2 with 1 N m cannot hold the arm against gravity and the load (test_feasibility.py):
    # q leaves through its lower limit; the message says which limit, q and the limit's value
    s = _load(_raw("joint_limits_2link.yaml"), duration=3.0,
              **{"actuators": {"effort": [9.5, 1.0], "saturation": "clip"}})
    r = run(s)
    breach = r.failure
    assert isinstance(breach, ConstraintBreach) and breach.joint == "joint2"
    side, q, value = breach.limit
    assert side == "lower" and q <= value == pytest.approx(-0.6, abs=1e-12)
    assert f"joint joint2 has q = {q:.6g} <= lower = -0.6" in str(breach)
    assert np.all(np.abs(r.tau[:-1]) <= [9.5, 1.0])  # the breach step's own tau is the barrier's NaN
    m = r.metrics()
    assert m["breach"]["limit"] == "lower" and not m["constraint_satisfied"]


def test_controller_component_clips_and_keeps_the_command():
    s = _load(_raw("paper_case3_saturated.yaml"))
    ctrl = Controller.from_scenario(s)
    ctrl.reset(s.q0, s.dq0)
    tau = ctrl.step(0.0, s.q0, s.dq0)
    assert np.abs(ctrl.last.tau_cmd).max() > 30.0  # the law asks 35 N m at t = 0
    np.testing.assert_array_equal(tau, np.clip(ctrl.last.tau_cmd, -15.0, 15.0))
    np.testing.assert_array_equal(ctrl.last.tau, tau)
    assert np.all(ctrl.last.xi == 0.0)  # no compensation


def test_paper_case3_saturated_applies_at_most_15_nm():
    r = run(_load(_raw("paper_case3_saturated.yaml")))
    assert r.completed and r.constraint_satisfied
    assert np.abs(r.tau).max() == 15.0  # reached, never exceeded
    assert np.abs(r.tau_cmd).max() > 35.0
    joints = r.metrics()["joints"]
    assert joints[0]["saturated_fraction"] == pytest.approx(np.mean(r.tau_cmd[:, 0] != r.tau[:, 0]))
    assert 0.0 < joints[0]["saturated_fraction"] < 0.01  # the first ~30 ms of 20 s
    assert joints[0]["max_abs_tau_cmd"] > 35.0 and joints[0]["max_abs_tau_over_effort"] == 1.0


# ---------------------------------------------------------------- files and commands
def test_csv_columns_keep_the_paper_form_and_add_the_optional_groups(tmp_path):
    def header(name, **overrides):
        r = run(_load(_raw(name), duration=0.01, **overrides))
        write_csv(r, tmp_path / "t.csv")
        return (tmp_path / "t.csv").read_text().splitlines()[0].split(",")

    signals = ["q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat"]
    assert header("paper_case2.yaml") == ["t"] + [f"{s}_{j}" for s in signals for j in (1, 2)]
    asym = header("joint_limits_2link.yaml")
    assert asym[asym.index("kq_2") + 1:asym.index("kq_2") + 5] == ["ka_1", "ka_2", "kb_1", "kb_2"]
    sat = header("paper_case3_saturated.yaml")
    assert sat[-4:] == ["fhat_1", "fhat_2", "tau_cmd_1", "tau_cmd_2"] and "ka_1" not in sat
    both = header("joint_limits_2link.yaml", **{"actuators": {"effort": 9.0, "saturation": "clip"}})
    assert len(both) == 1 + 2 * 12 and both[-2:] == ["tau_cmd_1", "tau_cmd_2"]


def _write(tmp_path, data):
    path = tmp_path / "s.yaml"
    data = dict(data, robot={"urdf": str((SCENARIOS / data["robot"]["urdf"]).resolve())})
    path.write_text(yaml.safe_dump(data))
    return path


def test_check_names_an_infeasible_reference_and_run_warns(tmp_path, capsys):
    data = _raw("joint_limits_2link.yaml")
    data["actuators"] = {"effort": [9.5, 1.0], "saturation": "clip"}
    data["duration"] = 3.0
    path = _write(tmp_path, data)
    assert main(["check", str(path)]) == 0
    out, err = capsys.readouterr()
    assert "ok:" in out
    lines = [line for line in err.splitlines() if "actuators.effort" in line]
    assert len(lines) == 2, err
    assert "joint joint2: the reference needs" in lines[0] and "x its effort limit 1 N m" in lines[0]
    assert "infeasible reference: joint joint2: exact tracking needs" in lines[1] and "at t = 0 s" in lines[1]
    ratio = float(lines[1].split("s, ")[1].split(" x ")[0])
    assert 1.5 < ratio < 3.0  # measured 2.04 (test_feasibility.py)
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plots"])
    out, err = capsys.readouterr()
    assert code == 1 and "infeasible reference" in err and "q = " in err and "<= lower = -0.6" in err
    # a feasible scenario says nothing
    assert main(["check", str(SCENARIOS / "joint_limits_2link.yaml")]) == 0
    assert "actuators" not in capsys.readouterr().err


def test_bad_limits_exit_2_with_one_line(tmp_path, capsys):
    data = _raw("joint_limits_2link.yaml")
    data["constraint"] = {"lower": [-0.2, -0.6], "upper": [0.85, 0.3]}
    data["initial"] = {"q": [0.8, 0.25]}
    code = main(["check", str(_write(tmp_path, data))])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "reference: joint joint1" in err


def test_compare_saturation_handling_on_one_scenario(tmp_path):
    s = _load(_raw("paper_case3_saturated.yaml"), duration=0.5)
    c = run_comparison(s, saturation=(), out=tmp_path, plots=False, workers=1)
    write_comparison(c, tmp_path, plots=False)
    assert c.barriers == ("none", "clip", "auxiliary") and c.saturation
    rows = {r.saturation: r for r in c.summary()}
    assert rows["none"].max_abs_tau > 35.0 and rows["none"].max_abs_tau_cmd is None
    for mode in ("clip", "auxiliary"):
        assert rows[mode].max_abs_tau == 15.0 and rows[mode].max_abs_tau_cmd > 35.0
        assert rows[mode].saturated_fraction > 0.0
    # the compensation changes the run (xi feeds the command), clip alone is the scenario itself
    np.testing.assert_array_equal(c.result("clip").q, run(s).q)
    assert np.abs(c.result("auxiliary").q - c.result("clip").q).max() > 1e-4
    text = (tmp_path / "comparison.md").read_text()
    assert "# Comparison of saturation handling" in text and "| saturation |" in text
    assert (tmp_path / "auxiliary" / "trajectory.csv").is_file()
    resolved = yaml.safe_load((tmp_path / "auxiliary" / "scenario.yaml").read_text())
    assert resolved["actuators"]["compensation"] == "auxiliary"
    # barriers x modes: labels barrier-mode
    c2 = run_comparison(s, ["improved_log", "tan"], saturation=["clip"], workers=1, plots=False)
    assert c2.barriers == ("improved_log-clip", "tan-clip")


def test_compare_in_worker_processes_runs_the_scenario_as_replaced_not_as_the_file():
    # workers re-validate the parent's input mapping (overrides included), not the file alone
    s = load_scenario(SCENARIOS / "joint_limits_2link.yaml").replace(
        {"actuators": {"effort": [4.5, 2.5], "saturation": "clip"}}, duration=0.2)
    c = run_comparison(s, saturation=["none", "clip"], workers=2, plots=False)
    assert np.abs(c.result("none").tau).max(axis=0)[0] > 4.5
    assert np.abs(c.result("clip").tau).max(axis=0).tolist() == [4.5, 2.5]
    assert c.result("clip").steps == 201
