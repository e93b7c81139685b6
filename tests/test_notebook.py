"""docs/notebook.py, the issue's "done when": it runs, and does what it says in under 15 lines."""

from __future__ import annotations

import ast
import inspect
import runpy

import pytest
from matplotlib.figure import Figure
from reference import ROOT

import blf_pin
from blf_pin import BlfWarning

NOTEBOOK = ROOT / "docs" / "notebook.py"
HAS_OVERRIDES = "overrides" in inspect.signature(blf_pin.load_scenario).parameters and hasattr(blf_pin.Scenario,
                                                                                                 "replace")


def test_the_notebook_is_under_15_lines_of_code():
    tree = ast.parse(NOTEBOOK.read_text(encoding="utf-8"))
    statements = [node for node in tree.body if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant))]
    lines = {n for node in statements for n in range(node.lineno, node.end_lineno + 1)}
    assert len(lines) < 15


@pytest.mark.skipif(not HAS_OVERRIDES, reason="needs the scenario API of issue 12.1 (load_scenario(overrides=...), "
                                               "Scenario.replace), developed on another branch")
def test_the_notebook_runs_and_sees_the_warning_for_the_bad_gain(monkeypatch):
    monkeypatch.chdir(ROOT)
    with pytest.warns(BlfWarning) as record:
        ns = runpy.run_path(str(NOTEBOOK), run_name="__main__")
    messages = [str(w.message) for w in record]
    assert any("K2" in m and "diverges above 2" in m for m in messages)  # the loader's: dt K2 / lambda_min > 2
    assert any("constraint breached at t = 0.075 s" in m for m in messages)  # the run's
    stiff, rippled = ns["runs"]["K2 = 40"], ns["runs"]["k_c ripple 0.02"]
    assert stiff.status == "breached" and stiff.steps == 76
    assert rippled.status == "completed" and rippled.constraint_satisfied
    assert ns["case2"].K2.tolist() == [20.0, 20.0] and ns["stiff"].K2.tolist() == [40.0, 40.0]  # a copy changed
    df = ns["frames"]["k_c ripple 0.02"]
    assert df.shape == (20001, 18) and df["kq"]["joint2"].iloc[0] == pytest.approx(0.10)  # 0.24 + 0.02 sin 0 - 0.14
    assert df["kq"]["joint1"].max() == pytest.approx(0.12, abs=1e-6)  # 0.24 + 0.02 - 0.14
    assert set(ns["figures"]) >= {"tracking", "position_error", "velocity_error", "torque"}
    assert isinstance(ns["breach"], Figure) and "BREACHED" in ns["breach"].get_label()
