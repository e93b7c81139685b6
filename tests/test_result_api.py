"""Results as data: properties, DataFrame, status and repr, run warnings, check=True, --log-every."""

from __future__ import annotations

import json
import math
import sys
import warnings

import numpy as np
import pytest
from reference import SCENARIOS, shipped

import blf_pin
from blf_pin import BlfError, BlfWarning, ConstraintBreach, Interrupted, MissingDependency
from blf_pin.cli import main
from blf_pin.scenario import read_yaml

_case = shipped


def _stop_at(t_stop: float):
    def callback(step, t, q, xd, e1, kq):
        if t >= t_stop:
            raise KeyboardInterrupt

    return callback


@pytest.fixture(scope="module")
def stiff():
    """Case 2 with K2 = 40: dt K2 / lambda_min(M0) = 2.14 > 2, the sampled loop diverges and
    breaches at t = 0.075 s (step 75) on joint 1 (the issue's example)."""
    return _case(controller__K2=40.0, duration=0.2)


# ----------------------------------------------------------------------------- properties and data frame
def test_columns_table_and_ratio_are_properties(paper_results):
    r = paper_results[2]
    assert r.columns[:3] == ["t", "q_1", "q_2"] and len(r.columns) == 1 + 9 * r.n
    assert r.table.shape == (r.steps, len(r.columns))
    np.testing.assert_array_equal(r.table[:, r.columns.index("e1_2")], r.e1[:, 1])
    np.testing.assert_array_equal(r.e1_over_kq, np.abs(r.e1) / r.kq)


def test_dataframe_is_indexed_by_time_with_signal_and_joint_columns(paper_results, tmp_path):
    r = paper_results[2]
    df = r.to_dataframe()
    assert df.index.name == "t" and df.shape == (20001, 18)
    assert list(df.columns.names) == ["signal", "joint"]
    assert list(df["e1"].columns) == ["joint1", "joint2"]
    np.testing.assert_array_equal(df.index.to_numpy(), r.t)
    for s in ("q", "e2", "kq", "tau", "fhat"):
        np.testing.assert_array_equal(df[s].to_numpy(), getattr(r, s))
    assert df.loc[5.0:, ("e1", "joint1")].abs().max() == pytest.approx(np.abs(r.e1[r.t >= 5.0, 0]).max(), rel=0)
    assert df.attrs == {"name": "paper_case2", "dt": 0.001, "status": "completed"}
    flat = r.to_dataframe(flat=True)
    np.testing.assert_array_equal(flat["tau[joint2]"].to_numpy(), r.tau[:, 1])
    # the same numbers as the CSV contract, read back independently (%.12g: 12 significant digits)
    from blf_pin.output import write_csv

    write_csv(r, tmp_path / "t.csv")
    csv = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 1:], df.to_numpy(), rtol=1e-11, atol=1e-300)


def test_missing_pandas_is_a_one_line_blf_error(paper_results, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(MissingDependency) as caught:
        paper_results[2].to_dataframe()
    assert isinstance(caught.value, BlfError) and isinstance(caught.value, ImportError)
    assert "pip install 'blf-pin[pandas]'" in str(caught.value) and "\n" not in str(caught.value)


def test_every_keeps_every_nth_step_and_the_last(paper_results):
    r = paper_results[2]
    d = r.every(7)
    rows = np.r_[np.arange(0, 20001, 7), 20000]
    np.testing.assert_array_equal(d.t, r.t[rows])
    np.testing.assert_array_equal(d.tau, r.tau[rows])
    assert d.steps == rows.size and d.planned_steps == r.planned_steps and d.status == "completed"
    assert repr(d) == "<SimResult 'paper_case2': 2 joints, 2859 rows (every 7th of 20001 steps of 0.001 s), completed>"
    assert r.every(1) is r
    assert r.every(10000).t.tolist() == [0.0, 10.0, 20.0]
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError):
            r.every(bad)


# ----------------------------------------------------------------------------- status, repr, warnings
def test_a_completed_run_says_so_and_warns_nothing():
    s = _case(duration=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BlfWarning)
        r = blf_pin.run(s)
    assert r.status == "completed" and r.warnings == []
    assert repr(r) == "<SimResult 'paper_case2': 2 joints, 501 steps of 0.001 s, completed>"
    assert r.raise_for_failure() is r
    assert blf_pin.run(s, check=True).steps == 501


def test_a_breached_run_warns_says_so_and_can_raise(stiff):
    with pytest.warns(BlfWarning, match=r"run stopped: constraint breached at t = 0.075 s") as record:
        r = blf_pin.run(stiff)
    assert any(w.filename == __file__ for w in record)  # points at the caller's line, not blf_pin
    assert r.status == "breached" and r.steps == 76
    assert repr(r).startswith("<SimResult 'paper_case2': 2 joints, 76/201 steps of 0.001 s, breached at t = 0.075 s "
                              "(joint1: |e1| = 0.153 >= k_q = 0.15)")
    with pytest.raises(ConstraintBreach) as caught:
        r.raise_for_failure()
    assert caught.value is r.failure and caught.value.joint == "joint1"
    m = r.metrics()
    assert m["status"] == "breached" and m["constraint_satisfied"] is False
    with warnings.catch_warnings():
        warnings.simplefilter("error", BlfWarning)  # check=True raises instead of warning
        with pytest.raises(ConstraintBreach, match="t = 0.075"):
            blf_pin.run(stiff, check=True)


def test_an_interrupted_run_warns_and_its_metrics_do_not_claim_the_bound():
    s = _case(duration=1.0)
    with pytest.warns(BlfWarning, match=r"interrupted at t = 0.3 s .*301 of 1001 steps"):
        r = blf_pin.run(s, callbacks=[_stop_at(0.3)])
    assert r.status == "interrupted" and "interrupted at t = 0.3 s" in repr(r)
    assert r.constraint_satisfied  # over the steps it ran...
    m = r.metrics()
    assert m["status"] == "interrupted" and m["constraint_satisfied"] is None  # ...but not known for the run
    with pytest.raises(Interrupted):
        r.raise_for_failure()


def test_a_run_past_a_breach_warns_and_raise_for_failure_raises_the_first_breach():
    # barrier_vs_quadratic under the quadratic law crosses k_q at t = 2.275 s and goes on (README)
    s = _case("barrier_vs_quadratic", duration=3.0)
    with pytest.warns(BlfWarning, match=r"went on past a breach: constraint breached at t = 2.275 s"):
        r = blf_pin.run(s, barrier="quadratic", stop_on_breach=False)
    assert r.status == "completed, bound breached" and r.completed
    assert "completed, bound breached at t = 2.275 s (joint1" in repr(r)
    with pytest.raises(ConstraintBreach):
        r.raise_for_failure()


# ----------------------------------------------------------------------------- command line
def test_log_every_decimates_the_csv_not_the_metrics(paper_results, tmp_path, capsys):
    out = tmp_path / "c1"
    code = main(["run", str(SCENARIOS / "paper_case1.yaml"), "--out", str(out), "--log-every", "100", "--no-plots"])
    stdout = capsys.readouterr().out
    assert code == 0 and "every 100th step: 201 rows" in stdout
    csv = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == 201 and csv[0, 0] == 0.0 and csv[-1, 0] == pytest.approx(20.0)
    np.testing.assert_allclose(np.diff(csv[:, 0]), 0.1, rtol=1e-9)
    m = json.loads((out / "metrics.json").read_text())
    assert m["log_every"] == 100 and m["csv_rows"] == 201 and m["steps"] == 20001
    # the metrics are those of every step: the same as the full run's (a deterministic loop)
    full = paper_results[1].metrics()
    for a, b in zip(m["joints"], full["joints"], strict=True):
        for key in ("max_abs_e1", "rms_e1", "rms_e2", "max_abs_tau", "tau_squared_integral"):
            assert a[key] == b[key], key


def test_log_every_keeps_the_last_step_off_the_stride(tmp_path, capsys):
    data = read_yaml(SCENARIOS / "paper_case2.yaml")
    data.update(duration=0.5, robot={"urdf": str(SCENARIOS.parent / "urdf" / "two_link.urdf")})
    path = tmp_path / "s.yaml"
    import yaml

    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--log-every", "7", "--no-plots"]) == 0
    t = np.loadtxt(tmp_path / "o" / "trajectory.csv", delimiter=",", skiprows=1)[:, 0]
    np.testing.assert_allclose(t, np.r_[np.arange(0, 501, 7), 500] * 1e-3, atol=1e-12)  # 0, 7, ..., 497, 500
    for bad in ("0", "-1", "x"):
        with pytest.raises(SystemExit) as caught:
            main(["run", str(path), "--log-every", bad])
        assert caught.value.code == 2
    capsys.readouterr()


# ----------------------------------------------------------------------------- compare: settling with e1(0) = 0
def test_settling_to_5pct_of_e1_0_is_not_applicable_on_a_joint_that_starts_on_its_reference():
    from blf_pin.compare import TRANSIENT, _cell, notes, run_comparison, summarize

    # joint 2 starts on x_d(0) = 0.14 cos 0: e1_2(0) = 0; joint 1 at e1(0) = -0.08
    s = _case(duration=3.0, initial={"q": [-0.08, 0.14], "dq": [0.0, 0.0]})
    r = blf_pin.run(s)
    j1, j2, every = summarize(r, "improved_log", transient=TRANSIENT)
    assert j2.abs_e1_0 == 0.0 and j2.t_within_5pct_e1_0 is None
    assert _cell(j2, "t_within_5pct_e1_0", ".3f") == "n/a"
    # joint 1 settles (e1 ~ e^(-k1 t) at first: 5% of 0.08 rad in about ln(20) / 1.8 = 1.7 s)
    assert 1.0 < j1.t_within_5pct_e1_0 < 2.5
    assert every.t_within_5pct_e1_0 == j1.t_within_5pct_e1_0  # `all`: the joints where it applies
    assert _cell(every, "t_within_5pct_e1_0", ".3f") == f"{j1.t_within_5pct_e1_0:.3f}"
    c = run_comparison(s, ["improved_log"], workers=1)
    assert any("'n/a' where e1(0) = 0" in line for line in notes(c))
    # a run stopped early is still "never", not "n/a"
    from blf_pin.simulate import run as simulate_run

    stopped = simulate_run(s, callbacks=[_stop_at(0.5)])
    assert _cell(summarize(stopped, "x")[0], "t_within_5pct_e1_0", ".3f") == "never"
    assert math.isfinite(j1.abs_e1_0) and j1.abs_e1_0 == pytest.approx(0.08)
