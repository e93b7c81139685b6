"""Comparing barriers on one scenario (issue 5): the paper's case 3, what a barrier is for,
the table's metrics and the `compare` command."""

from __future__ import annotations

import csv
import io
import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS, cli

from blf_pin import ConstraintBreach, ScenarioError, SimulationError, load_scenario
from blf_pin.barrier import BARRIERS, ImprovedLog, Log
from blf_pin.compare import csv_text, markdown, run_comparison, settling_time, summarize

URDF = str(ROOT / "urdf" / "two_link.urdf")


def _variant(tmp_path: Path, source: str, name: str | None = None, **changes) -> Path:
    """A copy of scenarios/<source> with top-level keys changed, as a file (workers re-load it)."""
    data = yaml.safe_load((SCENARIOS / source).read_text())
    data["robot"] = {"urdf": URDF}
    data.update(changes)
    if name is not None:
        data["name"] = name
    path = tmp_path / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


_cli = cli


# ---------------------------------------------------------------- pieces
def test_errors_survive_pickling():
    # The runs come back from worker processes: their failures must unpickle as they were.
    for error in (ConstraintBreach(t=1.5, step=1500, joint="joint1", e1=-0.11, k_q=0.1),
                  SimulationError("a value stopped being finite", t=0.08, step=8),
                  ScenarioError("unknown barrier 'x'", key="--barriers")):
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is type(error) and str(back) == str(error) and back.__dict__ == error.__dict__


def test_settling_time_is_enter_and_stay():
    t = np.arange(6.0)
    assert settling_time(t, np.array([1.0, 0.01, 0.5, 0.01, 0.01, 0.01]), 0.05) == 3.0  # left, came back
    assert settling_time(t, np.full(6, 0.01), 0.05) == 0.0  # always inside
    assert settling_time(t, np.array([1.0, 0.01, 0.01, 0.01, 0.01, 0.06]), 0.05) is None  # out at the end
    assert settling_time(t, np.array([1.0, 0.0, 0.0, np.nan, 0.0, 0.0]), 0.05) == 4.0  # NaN is outside


@pytest.mark.parametrize("k", [1e1, 1e2, 1e4, 1e8])
def test_log_barrier_vanishes_as_one_over_k_squared(k):
    # V_log = 1/2 log(1/(1 - u^2)) = e^2/(2 k^2) (1 + u^2/2 + ...), phi_log = e/k^2 (1 + u^2 + ...):
    # k^2 V and k^2 phi tend to the quadratic e^2/2 and e (relative gap < u^2), so V and phi
    # themselves go to 0 as k grows, while the improved barrier (k^2 in front) stays e^2/2.
    e = np.array([0.08, -0.09, 1e-4])
    kk = np.full(3, k)
    rtol = (0.09 / k) ** 2 * 1.01 + 1e-15  # the u^2 gap, and rounding once it is below eps
    np.testing.assert_allclose(k * k * Log().value(e, kk), e * e / 2, rtol=rtol)
    np.testing.assert_allclose(k * k * Log().phi(e, kk), e, rtol=rtol)
    np.testing.assert_allclose(ImprovedLog().value(e, kk), e * e / 2, rtol=rtol)


# ---------------------------------------------------------------- the paper's case 3
@pytest.fixture(scope="module")
def case3():
    s = load_scenario(SCENARIOS / "paper_case3_compare.yaml")
    return s, run_comparison(s, workers=2)


def test_case3_compare_scenario_is_the_papers(case3):
    s, c = case3
    assert c.barriers == ("improved_log", "log")
    # k_q = k_c - X1 = 1e8 - 0.14: the paper's 1e8 to 1.4e-9 relative
    np.testing.assert_allclose(s.bound.sample_kq(np.array([0.0]))[0][0], 1e8, rtol=2e-9)
    assert s.k1.tolist() == [8.0, 8.0] and s.K2.tolist() == [30.0, 30.0] and s.kf.tolist() == [20.0, 20.0]
    for r in c.results:
        assert r.completed and r.constraint_satisfied and r.steps == 20001


def test_log_barrier_degenerates_along_the_case3_run(case3):
    # The paper's section 4.3: at k_q = 1e8 the traditional barrier's V1 and phi are ~0 along
    # the whole run (|e1_j(0)| = 0.08, 0.09 rad are the largest errors: V1 <= (0.08^2 + 0.09^2)
    # / 2 / 1e16 = 7.3e-19 and |phi| <= 0.09 / 1e16 = 9e-18), so it is
    # not a Lyapunov function of e1; the improved one is e1^2/2 and phi = e1 to rounding
    # (their relative gap is u^2 <= 1e-18).
    s, c = case3
    r_log, r_imp = c.result("log"), c.result("improved_log")
    V_log = Log().value(r_log.e1, r_log.kq).sum(axis=1)
    phi_log = Log().phi(r_log.e1, r_log.kq)
    assert np.max(V_log) < 7.5e-19 and np.max(np.abs(phi_log)) < 1e-17
    assert np.max(np.abs(r_log.e1)) > 0.08  # while the error itself is not small
    V_imp = ImprovedLog().value(r_imp.e1, r_imp.kq).sum(axis=1)
    np.testing.assert_allclose(V_imp, 0.5 * np.sum(r_imp.e1**2, axis=1), rtol=1e-15, atol=0)
    np.testing.assert_allclose(ImprovedLog().phi(r_imp.e1, r_imp.kq), r_imp.e1, rtol=1e-15, atol=0)


def test_case3_both_controllers_track_alike(case3):
    # The paper: "similar tracking effects due to the same virtual control law". The laws
    # differ by phi in tau (e1 for improved_log, ~0 for log): at most 0.09 N m of ~35 N m,
    # and e1 differs by 1.4e-4 rad at most (measured), against an initial 0.09 rad.
    _, c = case3
    a, b = c.result("improved_log"), c.result("log")
    assert np.max(np.abs(a.e1 - b.e1)) < 3e-4
    assert np.max(np.abs(a.tau - b.tau)) <= np.max(np.abs(a.e1)) + 0.01
    rows = {r.barrier: r for r in c.summary()}
    for key in ("rms_e1_after_transient", "rms_e2", "max_abs_tau", "tau_squared_integral"):
        assert getattr(rows["log"], key) == pytest.approx(getattr(rows["improved_log"], key), rel=0.05)
    # the settling time to 5% of the initial error is the meaningful one here (0.39 s
    # measured); against 5% of k_q(0) = 5e6 rad it is trivially 0
    for r in rows.values():
        assert r.t_within_5pct_kq0 == 0.0 and 0.2 < r.t_within_5pct_e1_0 < 0.6


def test_improved_log_with_infinite_bound_runs_the_quadratic_law(tmp_path):
    # With k_q = inf, u = 0 exactly: phi = e1 / (1 - 0) = e1 and B = h(0) = 0, so the two
    # closed loops are the same computation, step for step, to the last bit.
    path = _variant(tmp_path, "paper_case3_compare.yaml", name="unbounded", duration=0.3,
                    constraint={"k_c": float("inf")})
    c = run_comparison(load_scenario(path), ["improved_log", "quadratic"], workers=1)
    a, b = c.result("improved_log"), c.result("quadratic")
    assert np.all(np.isinf(a.kq)) and a.completed and b.completed
    for signal in ("q", "dq", "e2", "tau", "fhat"):
        np.testing.assert_array_equal(getattr(a, signal), getattr(b, signal))


# ---------------------------------------------------------------- what a barrier is for
@pytest.fixture(scope="module")
def barrier_point(tmp_path_factory):
    # 4 s covers the quadratic law's first breach (2.3 s) and the bound's narrowest (t = pi).
    path = _variant(tmp_path_factory.mktemp("bq"), "barrier_vs_quadratic.yaml", duration=4.0)
    return run_comparison(load_scenario(path), workers=2)


def test_quadratic_breaches_where_the_barriers_hold(barrier_point):
    c = barrier_point
    assert c.barriers == tuple(BARRIERS)
    quad = c.result("quadratic")
    assert quad.completed  # the unconstrained law runs on past the bound
    assert quad.first_breach is not None and quad.first_breach.joint == "joint1"
    assert 2.0 < quad.first_breach.t < 2.6
    assert np.max(quad.e1_over_kq) > 1.2  # not a rounding-level crossing: 20% beyond
    for name in ("improved_log", "log", "tan"):
        r = c.result(name)
        assert r.completed and r.failure is None and r.constraint_satisfied
        assert np.max(r.e1_over_kq) < 0.99
    rows = {r.barrier: r for r in c.summary()}
    assert rows["quadratic"].bound_held is False and rows["quadratic"].min_margin < -0.01
    assert rows["quadratic"].breach_joint == "joint1" and rows["quadratic"].breach_by >= 0
    assert all(rows[b].bound_held and rows[b].min_margin > 0 for b in ("improved_log", "log", "tan"))


def test_rows_agree_with_the_run_metrics(barrier_point):
    # The table's per-joint numbers are the run's metrics.json ones; `all` aggregates them.
    r = barrier_point.result("tan")
    m = r.metrics(transient=barrier_point.transient)
    rows = summarize(r, "tan", transient=barrier_point.transient)
    assert [x.joint for x in rows] == ["joint1", "joint2", "all"]
    for row, j in zip(rows[:-1], m["joints"], strict=True):
        for key in ("max_e1_over_kq", "rms_e2", "max_abs_tau", "tau_squared_integral"):
            assert getattr(row, key) == pytest.approx(j[key], rel=1e-12)
    total = rows[-1]
    assert total.max_abs_tau == max(j["max_abs_tau"] for j in m["joints"])
    assert total.tau_squared_integral == pytest.approx(sum(j["tau_squared_integral"] for j in m["joints"]), rel=1e-12)
    assert total.rms_e2 == pytest.approx(np.sqrt(np.mean(r.e2**2)), rel=1e-12)
    assert total.min_margin == pytest.approx(np.min(r.kq - np.abs(r.e1)), rel=1e-12)
    text = markdown(barrier_point)
    assert "| quadratic | NO | t=2." in text and "| tan | joint2 | yes |" in text
    lines = csv_text(barrier_point).splitlines()
    assert len(lines) == 1 + 4 * 3


# ---------------------------------------------------------------- the command
def test_compare_command_writes_table_figures_and_each_run(tmp_path, capsys):
    path = _variant(tmp_path, "barrier_vs_quadratic.yaml", duration=3.0)
    out = tmp_path / "cmp"
    code, stdout, err = _cli(["compare", path, "--barriers", "improved_log,quadratic", "--out", out], capsys)
    assert code == 0, err  # a breach by one controller is a result, not a failure
    assert "improved_log" in stdout and "NO" in stdout and "t=2.2" in stdout
    with open(out / "comparison.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["barrier"], r["joint"]) for r in rows] == [
        (b, j) for b in ("improved_log", "quadratic") for j in ("joint1", "joint2", "all")]
    assert {r["bound_held"] for r in rows if r["barrier"] == "quadratic" and r["joint"] != "joint2"} == {"false"}
    assert float(rows[-1]["breach_t"]) == pytest.approx(2.275, abs=0.05)
    assert "# Comparison of barriers" in (out / "comparison.md").read_text()
    for fig in ("compare_e1.png", "compare_e2.png", "compare_tau.png", "comparison.png"):
        assert (out / fig).stat().st_size > 10_000
    for b in ("improved_log", "quadratic"):
        assert (out / b / "torque.png").stat().st_size > 10_000
        assert yaml.safe_load((out / b / "scenario.yaml").read_text())["controller"]["barrier"] == b
        m = json.loads((out / b / "metrics.json").read_text())
        assert m["barrier"] == b and m["steps"] == 3001
        assert len((out / b / "trajectory.csv").read_text().splitlines()) == 1 + 3001
    assert not (out / "log").exists()


def test_compare_uses_the_scenarios_list_unless_the_option_overrides(tmp_path, capsys, monkeypatch):
    path = _variant(tmp_path, "paper_case3_compare.yaml", duration=0.2)
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(["compare", path, "--no-plots"], capsys)
    assert code == 0, err
    default = tmp_path / "runs" / "paper_case3_compare_compare"
    assert sorted(p.name for p in default.iterdir() if p.is_dir()) == ["improved_log", "log"]
    assert not list(default.rglob("*.png"))
    code, _, err = _cli(["compare", path, "--barriers", "tan", "--out", tmp_path / "t", "--no-plots", "--jobs", "1"],
                        capsys)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "t").iterdir() if p.is_dir()) == ["tan"]


@pytest.mark.parametrize(("value", "bad"), [("improved_log,imporved_log", "imporved_log"), ("log,,tan", "''"),
                                            ("log,log", "'log' given more than once")])
def test_bad_barriers_option_exits_2_with_one_line(tmp_path, capsys, value, bad):
    out = tmp_path / "o"
    code, _, err = _cli(["compare", SCENARIOS / "paper_case3_compare.yaml", "--barriers", value, "--out", out],
                        capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--barriers" in lines[0] and bad in lines[0] and "Traceback" not in err
    if "more than once" not in bad:
        assert "known: improved_log, log, tan, quadratic" in lines[0]
    assert not out.exists()


def test_a_run_that_stops_being_finite_fails_the_command(tmp_path, capsys):
    # dt K2 / lambda_min(M0) = 10: the zero-order-hold loop diverges. improved_log stops at its
    # breach (a result); the quadratic law runs on until its state overflows (a failure: exit 1),
    # and the table is still written with both.
    path = _variant(tmp_path, "paper_case2.yaml", name="diverging", dt=0.01, duration=0.5)
    out = tmp_path / "d"
    code, stdout, err = _cli(["compare", path, "--barriers", "improved_log,quadratic", "--out", out, "--no-plots"],
                             capsys)
    assert code == 1
    assert "run failed: quadratic" in err and "finite" in err
    rows = {(r["barrier"], r["joint"]): r for r in csv.DictReader(io.StringIO((out / "comparison.csv").read_text()))}
    assert rows[("quadratic", "all")]["failure"] and not rows[("improved_log", "all")]["failure"]
    assert float(rows[("improved_log", "all")]["stopped_at"]) == pytest.approx(0.02)
    assert "stopped at the breach" in stdout
