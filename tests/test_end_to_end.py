"""End to end: the observer over the whole run, the strict initial bound, --realtime pacing, and
the README's headline figures (parsed from README.md, so the text cannot drift from the code).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS, cli
from reference_law import continuous_loop, read_scenario

README = (ROOT / "README.md").read_text(encoding="utf-8")
URDF = str(ROOT / "urdf" / "two_link.urdf")


def _write(tmp_path, data: dict, name: str = "scenario.yaml"):
    data = dict(data, robot={"urdf": URDF})
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


_cli = cli


# ---------------------------------------------------------------- the observer
def test_observer_error_is_bounded_after_the_first_second(paper_results):
    # Eq. 30 filters f at the rate kf = 20 1/s; f of case 2 is M0 a(t) at 1 rad/s plus C0 b(t)
    # at 0.5 rad/s. A first-order filter lags a sinusoid of frequency w by |1 - kf/(kf + jw)|
    # = w / sqrt(kf^2 + w^2) = 5.0 % of its amplitude at 1 rad/s; its start transient is
    # e^(-kf t) = 2e-9 of it at 1 s, and eq. 30's M0' q' bias is small once q' is (after the
    # transient). So at every sample from t = 1 s on, |f - f_hat| <= 1.3 x 5 % of max |f|
    # (30 % for the bias and the C0 part's phase). Measured: 5.05 % and 5.2 % (joints 1, 2).
    # With the sign of kf M0 q' flipped, the error is 0.11 N m (100 %) at 1 s.
    r = paper_results[2]
    late = r.t >= 1.0
    amp = np.max(np.abs(r.f[late]), axis=0)
    err = np.abs(r.f[late] - r.fhat[late])
    worst = np.max(err, axis=0)
    assert np.all(worst <= 1.3 * (1.0 / math.hypot(20.0, 1.0)) * amp), worst / amp
    assert np.all(worst > 0.02 * amp)  # a lag of a real filter, not an exact copy of f


# ---------------------------------------------------------------- |e1(0)| < k_q(0), strictly
def _on_the_bound() -> dict:
    # x_d(0) = 0 exactly (phase 0), k_q = k_c - X1 = 0.25 - 0.125 = 0.125 exactly (binary
    # fractions): q0 = +-0.125 puts |e1(0)| exactly on k_q(0).
    return {"name": "on_the_bound", "duration": 0.1, "dt": 0.001,
            "reference": {"amplitude": 0.125, "frequency": 1.0},
            "constraint": {"k_c": 0.25},
            "controller": {"k1": 1.8, "K2": 20.0}}


@pytest.mark.parametrize("q0", [[0.125, 0.0], [0.0, -0.125]])
def test_initial_error_on_the_bound_is_refused(tmp_path, capsys, q0):
    data = _on_the_bound()
    data["initial"] = {"q": q0}
    path = _write(tmp_path, data)
    out = tmp_path / "out"
    for command in (["check", path], ["run", path, "--out", out, "--no-plots"]):
        code, _, err = _cli(command, capsys)
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "initial.q" in lines[0] and "Traceback" not in err
    assert not out.exists()


def test_initial_error_just_inside_the_bound_runs(tmp_path, capsys):
    # the largest double below k_q(0) is feasible (the check is strict, not padded)
    data = _on_the_bound()
    data["initial"] = {"q": [math.nextafter(0.125, 0.0), 0.0]}
    code, _, err = _cli(["check", _write(tmp_path, data)], capsys)
    assert code == 0, err


# ---------------------------------------------------------------- --realtime
@pytest.mark.serial
def test_realtime_factor_paces_the_run(tmp_path, capsys):
    # 6 s of simulated time at 4x real time: 1.5 s of wall time, within 10 %. As fast as it
    # can, the run takes 0.3-0.6 s (50-100 us/step on this machine), and at 1x it would take
    # 6 s: each is outside the window. The loop's wall time (metrics.json) includes the sleeps
    # and excludes the viewer's start-up.
    pytest.importorskip("meshcat")
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    data["duration"] = 6.0
    out = tmp_path / "run"
    code, stdout, err = _cli(["run", _write(tmp_path, data), "--view", "--realtime", "4", "--no-plots",
                              "--out", out], capsys)
    assert code == 0, err
    assert "viewer: http://127.0.0.1:" in stdout
    wall = json.loads((out / "metrics.json").read_text())["wall_time_s"]
    assert 0.9 * 1.5 <= wall <= 1.1 * 1.5, wall


# ---------------------------------------------------------------- the README's figures
def _number(text: str) -> float:
    return float(text.strip().lstrip("~"))


def _readme_case_rows() -> dict[int, list[str]]:
    rows = {}
    for line in README.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[0] in ("1", "2", "3"):
            rows[int(cells[0])] = cells
    assert sorted(rows) == [1, 2, 3], "the README's table of the paper's cases"
    return rows


def _close_to_printed(measured: float, printed: str, rel: float = 0.03) -> bool:
    """Within 3 % of the printed figure, or within half a unit of its last printed digit."""
    value = _number(printed)
    mantissa = printed.strip().lstrip("~").split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(printed.split("e")[1]) if "e" in printed else 0
    half_unit = 0.5 * 10.0 ** (exponent - decimals)
    return abs(measured - value) <= max(rel * abs(value), half_unit)


@pytest.mark.parametrize("case", [1, 2, 3])
def test_readme_case_table(paper_results, case):
    cells = _readme_case_rows()[case]
    joints = paper_results[case].metrics()["joints"]
    columns = {5: "max_e1_over_kq", 6: "rms_e1_after_transient", 7: "rms_e2", 8: "max_abs_tau"}
    for col, key in columns.items():
        printed = [p.strip() for p in cells[col].split(",")]
        measured = [j[key] for j in joints]
        if len(printed) == 1 and printed[0].startswith("~"):  # case 3's "~1e-9": the order of magnitude
            assert all(_number(printed[0]) / 3 < m < 3 * _number(printed[0]) for m in measured), (key, measured)
            continue
        assert len(printed) == 2, cells[col]
        for p, m in zip(printed, measured):
            assert _close_to_printed(m, p), f"case {case} {key}: README says {p}, the run gives {m:.4g}"


def test_readme_text_figures(paper_results):
    text = " ".join(README.split())
    times = int(re.search(r"tracks about (\d+) times more precisely", text).group(1))
    m1, m2 = paper_results[1].metrics()["joints"], paper_results[2].metrics()["joints"]
    ratios = [a["rms_e1_after_transient"] / b["rms_e1_after_transient"] for a, b in zip(m1, m2)]
    assert all(abs(x - times) <= 0.5 for x in ratios), ratios  # "about": rounds to it (measured 19.0, 18.9)
    # case 3's torques: "35.2 N m on joint 1 in the first steps"
    peak = float(re.search(r"([\d.]+) N m on joint 1 in the first steps", text).group(1))
    tau = np.abs(paper_results[3].tau[:, 0])
    assert _close_to_printed(float(tau.max()), f"{peak}") and int(np.argmax(tau)) < 10


def test_readme_zero_order_hold_gaps(paper_results):
    # "The zero-order-hold run agrees with the continuous-time closed loop ... to 1.3e-4, 1.0e-4
    # and 2.8e-4 rad for cases 1-3 (within the first 0.1 s ...)": against the continuous loop
    # of tests/reference_law.py (its own law, DOP853 at rtol 1e-10), at every step of [0, 0.1] s.
    text = " ".join(README.split())
    m = re.search(r"continuous-time closed loop \(scipy DOP853, rtol 1e-10\) to ([\d.e-]+), ([\d.e-]+) and "
                  r"([\d.e-]+) rad for cases 1-3 \(within the first 0\.1 s", text)
    assert m, "the README's sentence on the zero-order hold"
    t = np.arange(101) * 1e-3
    for case, printed in zip((1, 2, 3), m.groups()):
        q = continuous_loop(read_scenario(SCENARIOS / f"paper_case{case}.yaml"), t)
        gap = float(np.max(np.abs(paper_results[case].q[:101] - q)))
        assert _close_to_printed(gap, printed, rel=0.05), f"case {case}: README says {printed}, measured {gap:.3g}"
