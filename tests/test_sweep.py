"""blf-pin sweep: expansion, infeasible rows, agreement with single runs, resume, backends, bad files.

Every sweep here runs paper case 2 for 1-2 s (0.05-0.3 s a run), a handful of runs each.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS, cli

from blf_pin.cli import main
from blf_pin.overrides import apply_overrides
from blf_pin.study import load_sweep, run_sweep, sweep_from_dict
from blf_pin.study.table import read_table

URDF = str(ROOT / "urdf" / "two_link.urdf")
SWEEPS = ROOT / "sweeps"


def _base(tmp_path: Path, duration: float = 1.0, **changes) -> Path:
    """Paper case 2, shortened, as a scenario file in tmp_path."""
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    data["robot"] = {"urdf": URDF}
    data["duration"] = duration
    data = apply_overrides(data, changes)
    path = tmp_path / "base.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _sweep_file(tmp_path: Path, vary: dict, name="s.yaml", **top) -> Path:
    data = {"version": 1, "name": "t", "scenario": "base.yaml", "vary": vary, **top}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


_cli = cli


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _equal_tables(a, b, *, pandas=False):
    """Same rows, cell by cell (nan equal to nan); wall time is the only column allowed to differ.
    With `pandas`, b is a DataFrame's records, where a missing value (None) is nan. Floats to
    1e-12 relative: the batched engine's numpy calls (SIMD sin/exp, BLAS) may round the last bit
    differently when a run shares its batch with other runs (chunks of another size)."""
    assert len(a) == len(b)

    def nan(x):
        return isinstance(x, float) and math.isnan(x) or (pandas and x is None)

    def close(x, y):
        return isinstance(x, float) and isinstance(y, float) and abs(x - y) <= 1e-12 * abs(x)

    for ra, rb in zip(_without_wall_time(a), _without_wall_time(b)):
        assert ra.keys() == rb.keys()
        for k in ra:
            x, y = ra[k], rb[k]
            assert x == y or (nan(x) and nan(y)) or close(x, y), (ra["run"], k, x, y)


# ====================================================================== expansion
def test_grid_axes_form_the_cartesian_product_in_file_order(tmp_path):
    _base(tmp_path)
    s = sweep_from_dict({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0, 2.0]},
                                                           "controller.K2": {"grid": [10, 20, 30]}}},
                        base_dir=tmp_path)
    runs = list(s.runs())
    assert s.size == 6 and s.shape == "grid 2 x 3" and s.columns == ("controller.k1", "controller.K2")
    assert [r.run for r in runs] == list(range(6))
    assert [tuple(r.overrides.values()) for r in runs] == [(1.0, 10), (1.0, 20), (1.0, 30),
                                                           (2.0, 10), (2.0, 20), (2.0, 30)]
    for r in runs:  # the grid point's values are the run's
        assert s.point_values(r.point) == r.overrides
    assert [r.run for r in s.runs(skip={0, 4})] == [1, 2, 3, 5]


def test_draws_are_reproducible_common_to_grid_points_and_independent_per_axis(tmp_path):
    _base(tmp_path)
    vary = {"initial.q": {"uniform": {"low": [-0.1, 0.05], "high": [0.1, 0.09]}},
            "disturbance.torque.offset": {"normal": {"mean": 0.2, "std": 0.5}},
            "controller.barrier": {"grid": ["improved_log", "quadratic"]}}
    s = sweep_from_dict({"scenario": "base.yaml", "samples": 2000, "seed": 7, "vary": vary}, base_dir=tmp_path)
    assert s.size == 4000 and s.shape == "grid 2 x 2000 draws"
    runs = list(s.runs())
    again = list(sweep_from_dict({"scenario": "base.yaml", "samples": 2000, "seed": 7, "vary": vary},
                                 base_dir=tmp_path).runs())
    assert [r.overrides for r in runs] == [r.overrides for r in again]  # same seed: the same draws
    other = list(sweep_from_dict({"scenario": "base.yaml", "samples": 2000, "seed": 8, "vary": vary},
                                 base_dir=tmp_path).runs())
    assert runs[0].overrides["initial.q"] != other[0].overrides["initial.q"]
    # the same draws at both grid points (run id = point * samples + draw)
    for i in (0, 1, 1999):
        a, b = runs[i].overrides, runs[2000 + i].overrides
        assert a["initial.q"] == b["initial.q"] and a["disturbance.torque.offset"] == b["disturbance.torque.offset"]
        assert (a["controller.barrier"], b["controller.barrier"]) == ("improved_log", "quadratic")
    # each joint of a list is drawn within its own bounds
    q = np.array([r.overrides["initial.q"] for r in runs[:2000]])
    assert np.all(q[:, 0] >= -0.1) and np.all(q[:, 0] < 0.1) and np.all(q[:, 1] >= 0.05) and np.all(q[:, 1] < 0.09)
    assert q[:, 0].min() < -0.09 and q[:, 0].max() > 0.09  # spread over the range, not a constant
    # 2000 normal draws: the sample mean is within 4 standard errors (4 * 0.5 / sqrt(2000) = 0.045)
    d = np.array([r.overrides["disturbance.torque.offset"] for r in runs[:2000]])
    assert abs(d.mean() - 0.2) < 0.045 and abs(d.std() - 0.5) < 0.05
    # adding an axis leaves the other axes' draws as they were
    more = dict(vary, **{"controller.k1": {"uniform": {"low": 1.0, "high": 2.0}}})
    extended = list(sweep_from_dict({"scenario": "base.yaml", "samples": 2000, "seed": 7, "vary": more},
                                    base_dir=tmp_path).runs())
    assert [r.overrides["initial.q"] for r in extended] == [r.overrides["initial.q"] for r in runs]


def test_per_joint_lists_become_one_column_per_joint(tmp_path):
    _base(tmp_path)
    s = sweep_from_dict({"scenario": "base.yaml", "samples": 3, "seed": 1,
                         "vary": {"initial.q": {"uniform": {"low": [-0.05, 0.06], "high": 0.08}},
                                  "controller.k1": {"grid": [[1.0, 2.0], [3.0, 4.0]]}}}, base_dir=tmp_path)
    assert s.columns == ("initial.q_1", "initial.q_2", "controller.k1_1", "controller.k1_2")
    run = list(s.runs())[4]
    cells = s.cells(run.overrides)
    assert [cells["controller.k1_1"], cells["controller.k1_2"]] == [3.0, 4.0]
    assert [cells["initial.q_1"], cells["initial.q_2"]] == run.overrides["initial.q"]


# ====================================================================== rows
def test_an_infeasible_run_is_a_row_with_its_reason(tmp_path, capsys):
    _base(tmp_path)
    path = _sweep_file(tmp_path, {"initial.q": {"grid": [[-0.08, 0.05], [-0.08, -0.2]]}})
    code, out, err = _cli(["sweep", path, "--out", tmp_path / "o", "--jobs", "1", "--no-plots"], capsys)
    assert code == 0, err  # an infeasible draw is a result, not a failure
    rows = read_table(tmp_path / "o" / "sweep.csv", _header(path))
    assert [r["feasible"] for r in rows] == [True, False]
    assert rows[0]["reason"] is None and rows[0]["constraint_satisfied"] is True and rows[0]["steps"] == 1001
    reason = rows[1]["reason"]
    assert reason.startswith("initial.q: |e1(0)|") and "joint2" in reason and "base.yaml" not in reason
    assert rows[1]["constraint_satisfied"] is None and rows[1]["max_abs_tau_1"] is None
    assert [rows[1]["initial.q_1"], rows[1]["initial.q_2"]] == [-0.08, -0.2]
    assert "1 infeasible" in out and "|e1(0)|" in out


def _header(path):
    import warnings

    from blf_pin.exceptions import BlfWarning
    from blf_pin.study.table import columns

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        s = load_sweep(path)
    return columns(s.columns, len(s.joint_names))


def test_rows_equal_single_blf_pin_runs_of_the_resolved_scenarios(tmp_path, capsys):
    """Each row's metrics are those of `blf-pin run` on the run's resolved scenario (metrics.json),
    including a run of the quadratic law that breaches (and runs on) and one that goes non-finite."""
    base = _base(tmp_path, observer=None, **{"controller.K2": 5.0, "disturbance.torque.offset": 2.0})
    path = _sweep_file(tmp_path, {"controller.barrier": {"grid": ["improved_log", "quadratic"]},
                                  "controller.K2": {"grid": [5.0, 1000.0]}}, metric="min_margin")
    code, out, err = _cli(["sweep", path, "--out", tmp_path / "o", "--jobs", "1"], capsys)
    assert code == 1  # the quadratic law with K2 = 1000 goes non-finite: a failed run
    rows = read_table(tmp_path / "o" / "sweep.csv", _header(path))
    assert "run 3 failed: a value stopped being finite" in err
    by = {(r["controller.barrier"], r["controller.K2"]): r for r in rows}
    assert by[("improved_log", 5.0)]["constraint_satisfied"] is True
    assert by[("quadratic", 5.0)]["constraint_satisfied"] is False and by[("quadratic", 5.0)]["completed"] is True
    assert by[("quadratic", 1000.0)]["failure"].startswith("a value stopped being finite")
    raw = yaml.safe_load(base.read_text())
    for r in rows:
        single = tmp_path / f"single{r['run']}"
        scenario = apply_overrides(raw, {"controller.barrier": r["controller.barrier"],
                                         "controller.K2": r["controller.K2"]})
        spath = tmp_path / f"run{r['run']}.yaml"
        spath.write_text(yaml.safe_dump(scenario), encoding="utf-8")
        code, _, _ = _cli(["run", spath, "--out", single, "--no-plots"], capsys)
        m = json.loads((single / "metrics.json").read_text())
        assert code == (1 if r["failure"] or not r["constraint_satisfied"] and r["controller.barrier"] != "quadratic"
                        else 0)
        assert r["constraint_satisfied"] == m["constraint_satisfied"] and r["steps"] == m["steps"]
        assert r["completed"] == m["completed"]
        assert r["breach_t"] == (m["breach"] and m["breach"]["t"])
        assert r["breach_joint"] == (m["breach"] and m["breach"]["joint"])
        if r["failure"]:
            # the batched engine (the default) sums in another order; this run's last steps grow to
            # |e1| ~ 1e263, where two orderings of the same sums differ in the leading digits. Its
            # step, failure and breach are compared above; tests/test_batch.py compares a run that
            # stops being finite deterministically to 1e-9.
            continue
        for j, joint in enumerate(m["joints"]):
            for key in ("max_abs_e1", "max_e1_over_kq", "rms_e1", "rms_e1_after_transient", "rms_e2", "max_abs_tau",
                        "tau_squared_integral", "rms_f_minus_fhat_after_transient"):
                # the same resolved scenario through the batched engine (blf_pin.batch): sums in
                # another order and C0 b by RNEA polarisation, 1e-9 (~1e-13 measured); the CSV keeps
                # repr() (round-trip exact)
                expected = joint[key]
                got = r[f"{key}_{j + 1}"]
                if expected is None:  # none (t < transient), or nan: metrics.json writes both as null
                    assert got is None or math.isnan(got), (r["run"], key)
                elif isinstance(expected, str):  # metrics.json writes inf as "inf"
                    assert got == float(expected), (r["run"], key)
                else:
                    assert got == pytest.approx(expected, rel=1e-9, abs=1e-300), (r["run"], key)


def test_the_python_api_returns_the_table_of_sweep_csv(tmp_path):
    import blf_pin

    _base(tmp_path)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 3.0]}, "controller.K2": {"grid": [10, 30]}},
                       metric="rms_e2")
    table = blf_pin.sweep(path, out=tmp_path / "o", jobs=1)
    header = _header(path)
    assert list(table.columns) == header and len(table) == 4
    rows = read_table(tmp_path / "o" / "sweep.csv", header)
    _equal_tables(rows, table.to_dict("records"), pandas=True)
    assert table["feasible"].all() and table["constraint_satisfied"].all()
    # larger gains track better (a closed-loop property the table must show): rms e2 falls with K2
    assert table.loc[3, "rms_e2"] < table.loc[2, "rms_e2"] and table.loc[1, "rms_e2"] < table.loc[0, "rms_e2"]
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert "| controller.k1 = 3, controller.K2 = 30 | 1 | 1 | 1 of 1 | 0 | 0 |" in summary
    assert (tmp_path / "o" / "heatmap_rms_e2.png").stat().st_size > 10_000
    # in memory (no folder) the same table
    _equal_tables(rows, blf_pin.sweep(path, jobs=1).to_dict("records"), pandas=True)


# ====================================================================== backends
def test_processes_and_a_dask_local_cluster_give_the_same_table(tmp_path):
    pytest.importorskip("distributed")
    _base(tmp_path)
    data = {"scenario": "base.yaml", "samples": 4, "seed": 3,
            "vary": {"initial.q": {"uniform": {"low": [-0.1, 0.0], "high": [0.1, 0.09]}},
                     "controller.barrier": {"grid": ["improved_log", "quadratic"]}}}
    s = sweep_from_dict(data, base_dir=tmp_path)
    serial = run_sweep(s, jobs=1).rows
    assert any(not r["feasible"] for r in serial) and any(r["feasible"] for r in serial)  # both kinds of row
    processes = run_sweep(s, jobs=2, chunk_size=1)
    assert processes.backend == "2 local processes"
    _equal_tables(serial, processes.rows)
    dask = run_sweep(s, dask="local:2", chunk_size=3, out=tmp_path / "d")
    assert dask.backend == "a Dask LocalCluster of 2 workers on 127.0.0.1"
    _equal_tables(serial, dask.rows)
    _equal_tables(serial, read_table(tmp_path / "d" / "sweep.csv", dask.header))
    # --dask ADDRESS: a scheduler already running (here with two worker threads in this process)
    import dask
    import distributed

    with dask.config.set({"temporary-directory": str(tmp_path)}), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://", host="127.0.0.1",
            dashboard_address=None) as cluster:
        remote = run_sweep(s, dask=cluster.scheduler_address, chunk_size=2)
    assert remote.backend == f"the Dask scheduler at {cluster.scheduler_address}"
    _equal_tables(serial, remote.rows)


def test_a_chunk_builds_the_robot_once(tmp_path, monkeypatch):
    from blf_pin.model import RobotModel
    from blf_pin.study.engine import Base, Chunk, run_chunk

    _base(tmp_path)
    s = sweep_from_dict({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0, 2.0, 3.0]}}},
                        base_dir=tmp_path)
    calls = []
    real = RobotModel.from_urdf.__func__

    def counting(cls, *args, **kwargs):
        calls.append(args)
        return real(cls, *args, **kwargs)

    monkeypatch.setattr(RobotModel, "from_urdf", classmethod(counting))
    base = Base(s.base, s.base_dir, s.base_file, s.transient)
    rows = run_chunk(Chunk(base, tuple((r.run, r.overrides) for r in s.runs())))
    assert len(calls) == 1 and [r["feasible"] for r in rows] == [True] * 3
    run_chunk(Chunk(base, ((0, {"controller.k1": 1.0}),)))
    assert len(calls) == 2  # a new chunk (e.g. on another worker) builds its own


# ====================================================================== resume
def _start(args, tmp_path):
    """`blf-pin ARGS` in its own process group (as a shell runs it: Ctrl-C reaches every process)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "blf_pin", *map(str, args)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_rows(csv_path: Path, rows: int, proc, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if csv_path.exists() and csv_path.read_text().count("\n") >= rows + 1:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the sweep ended before {rows} rows: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no rows in time")


def test_a_killed_sweep_resumes_to_the_complete_table(tmp_path, capsys):
    _base(tmp_path, duration=1.0)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0, 3.0]},
                                  "controller.K2": {"grid": [10, 15, 20, 25]}})
    out = tmp_path / "o"
    proc = _start(["sweep", path, "--out", out, "--jobs", "1", "--chunk", "1", "--no-plots"], tmp_path)
    _wait_rows(out / "sweep.csv", 3, proc)
    proc.kill()  # SIGKILL: nothing is cleaned up, as in a crash
    proc.communicate()
    header = _header(path)
    partial = read_table(out / "sweep.csv", header)
    assert 3 <= len(partial) < 12
    # a crash in the middle of writing a row leaves half a line: resume drops it
    with open(out / "sweep.csv", "a") as fh:
        fh.write("999,1.0,10,tr")
    code, stdout, err = _cli(["sweep", path, "--out", out, "--jobs", "1", "--no-plots", "--resume"], capsys)
    assert code == 0, err
    assert f"{12 - len(partial)} runs in" in stdout
    rows = read_table(out / "sweep.csv", header)
    assert [r["run"] for r in rows] == list(range(12))  # complete, sorted, no duplicates
    _equal_tables(rows[:len(partial)], sorted(partial, key=lambda r: r["run"]))
    fresh = run_sweep(load_sweep(path), jobs=1).rows
    _equal_tables(rows, fresh)
    # resuming a complete sweep runs nothing and keeps the table
    code, stdout, _ = _cli(["sweep", path, "--out", out, "--resume", "--no-plots"], capsys)
    assert code == 0 and "nothing left to run" in stdout
    assert len(read_table(out / "sweep.csv", header)) == 12


@pytest.mark.serial
@pytest.mark.parametrize("backend", [["--jobs", "2"], ["--dask", "local:2"]], ids=["processes", "dask"])
def test_ctrl_c_exits_130_keeping_finished_chunks_without_tracebacks(tmp_path, backend):
    if backend[0] == "--dask":
        pytest.importorskip("distributed")
    _base(tmp_path, duration=2.0)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0, 3.0]},
                                  "controller.K2": {"grid": [10, 20, 30, 40]}})
    out = tmp_path / "o"
    proc = _start(["sweep", path, "--out", out, *backend, "--chunk", "1", "--no-plots"], tmp_path)
    _wait_rows(out / "sweep.csv", 2, proc)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the main process and its workers
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    rows = read_table(out / "sweep.csv", _header(path))
    assert 2 <= len(rows) < 12 and len({r["run"] for r in rows}) == len(rows)
    assert "Traceback" not in stderr and f"interrupted: {len(rows)} of 12 runs" in stderr
    assert not (out / "summary.md").exists()  # written when the sweep completes


def test_resume_refuses_a_changed_sweep_and_a_table_is_never_overwritten(tmp_path, capsys):
    _base(tmp_path)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0]}})
    out = tmp_path / "o"
    assert _cli(["sweep", path, "--out", out, "--jobs", "1", "--no-plots"], capsys)[0] == 0
    before = (out / "sweep.csv").read_bytes()
    code, _, err = _cli(["sweep", path, "--out", out, "--jobs", "1"], capsys)
    assert code == 2 and "exists: add --resume" in err and err.count("\n") == 1
    _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.5]}})  # the same file, another grid
    code, _, err = _cli(["sweep", path, "--out", out, "--resume"], capsys)
    assert code == 2 and "changed since the table was started" in err and err.count("\n") == 1
    _base(tmp_path, **{"controller.K2": 25.0})  # the base scenario changed
    _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0]}})
    code, _, err = _cli(["sweep", path, "--out", out, "--resume"], capsys)
    assert code == 2 and "changed since" in err
    assert (out / "sweep.csv").read_bytes() == before


def test_save_runs_writes_each_runs_files(tmp_path, capsys):
    _base(tmp_path)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0]}, "initial.q": {"grid": [[-0.08, -0.2]]}})
    path2 = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0]}}, name="s2.yaml")
    code, _, err = _cli(["sweep", path2, "--out", tmp_path / "o", "--jobs", "1", "--save-runs", "--no-plots"], capsys)
    assert code == 0, err
    rows = read_table(tmp_path / "o" / "sweep.csv", _header(path2))
    for r in rows:
        folder = tmp_path / "o" / "runs" / str(r["run"])
        m = json.loads((folder / "metrics.json").read_text())
        assert m["sweep_run"] == r["run"] and m["joints"][0]["rms_e2"] == r["rms_e2_1"]
        assert yaml.safe_load((folder / "scenario.yaml").read_text())["controller"]["k1"] == [r["controller.k1"]] * 2
        assert (folder / "trajectory.csv").read_text().count("\n") == 1002
    # an infeasible run has no files
    code, _, _ = _cli(["sweep", path, "--out", tmp_path / "p", "--jobs", "1", "--save-runs", "--no-plots"], capsys)
    assert code == 0 and not (tmp_path / "p" / "runs").exists()


# ====================================================================== shipped sweeps
def test_the_shipped_sweeps_load_and_the_monte_carlo_runs_with_fewer_samples(tmp_path):
    gains = load_sweep(SWEEPS / "case2_gains.yaml")
    assert gains.size == 12 and gains.shape == "grid 4 x 3"
    mc = load_sweep(SWEEPS / "case2_monte_carlo.yaml")
    assert mc.size == 2000 and mc.seed == 7 and mc.columns[:3] == ("initial.q_1", "initial.q_2",
                                                                   "disturbance.torque.offset")
    data = yaml.safe_load((SWEEPS / "case2_monte_carlo.yaml").read_text())
    data["samples"] = 4
    data["scenario"] = str(_base(tmp_path, duration=1.5))
    o = run_sweep(sweep_from_dict(data), jobs=1, out=tmp_path / "o")
    assert len(o.rows) == 8 and o.complete
    # the first 4 draws of the shipped sweep, under both barriers
    first = [r.overrides for r in mc.runs() if r.sample is not None and r.sample < 4]
    assert [[r["initial.q_1"], r["initial.q_2"]] for r in o.rows] == [f["initial.q"] for f in first]
    assert {p.name for p in o.written} >= {"sweep.csv", "sweep.json", "summary.md", "histograms.png", "draws.png"}
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert f"infeasible: {len(o.infeasible)};" in summary


# ====================================================================== bad input
BAD = [
    ({"vary": {"controller.k1": {"grid": [1.0]}}, "scenari": "x"}, "scenari: unknown key; did you mean 'scenario'?"),
    ({"vary": {"controller.k1": {"grid": [1.0]}}, "scenario": None}, "scenario: expected the path"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0]}}, "version": 2}, "version: this blf-pin"),
    ({"scenario": "missing.yaml", "vary": {"controller.k1": {"grid": [1.0]}}}, "scenario: "),
    ({"scenario": "base.yaml", "vary": {}}, "vary: expected a mapping"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": [1.0, 2.0]}}, "vary.controller.k1: expected one of"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": []}}}, "vary.controller.k1.grid: expected a non-empty"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0, [1, 2]]}}}, "mixes lists"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0, 1.0]}}}, "vary.controller.k1.grid[1]: 1.0 is given twice"),
    ({"scenario": "base.yaml", "vary": {"controller.k11": {"grid": [1.0]}}},
     "vary.controller.k11: grid value 1.0: controller.k11: unknown key; did you mean 'k1'?"),
    ({"scenario": "base.yaml", "vary": {"controller.barrier": {"grid": ["improved_lgo"]}}},
     "vary.controller.barrier: grid value 'improved_lgo': controller.barrier: unknown barrier"),
    ({"scenario": "base.yaml", "vary": {"initial.q": {"grid": [[0.0, 0.1, 0.2]]}}}, "initial.q: expected 2 values"),
    ({"scenario": "base.yaml", "vary": {"controller.K2.x": {"grid": [1.0]}}}, "vary.controller.K2.x: cannot set"),
    ({"scenario": "base.yaml", "vary": {"robot.urdf": {"grid": ["a.urdf"]}}}, "vary.robot.urdf: a sweep keeps"),
    ({"scenario": "base.yaml", "vary": {"controller": {"grid": [1]}, "controller.k1": {"grid": [1]}}},
     "vary.controller.k1: overlaps vary.controller"),
    ({"scenario": "base.yaml", "vary": {"initial.q": {"uniform": {"low": [0.1, 0.0], "high": [0.0, 0.1]}}},
      "samples": 3, "seed": 1}, "vary.initial.q.uniform: low must not exceed high, got low = 0.1 > high = 0 (entry 0)"),
    ({"scenario": "base.yaml", "vary": {"initial.q": {"uniform": {"low": [0.1, 0.0], "high": [0.2]}}},
      "samples": 3, "seed": 1}, "low has 2 values and high 1"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"normal": {"mean": 1.0, "std": -1}}}, "samples": 3,
      "seed": 1}, "vary.controller.k1.normal.std: must be >= 0"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"normal": {"mean": 1.0}}}, "samples": 3, "seed": 1},
     "vary.controller.k1.normal: expected {mean: ..., std: ...}"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"normal": {"mean": 1.0, "std": 0.1}}}, "seed": 1},
     "samples: missing (required with the random axis vary.controller.k1)"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"normal": {"mean": 1.0, "std": 0.1}}}, "samples": 3},
     "seed: missing"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0]}}, "samples": 3}, "samples: 3 draws of nothing"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0]}}, "samples": True}, "samples: expected a positive"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0]}}, "metric": "rms_e3"},
     "metric: unknown metric 'rms_e3'; did you mean 'rms_e2'?"),
    ({"scenario": "base.yaml", "vary": {"controller.k1": {"grid": [1.0]}}, "transient": -1}, "transient: expected a time"),
    ("vary: [unclosed", "malformed YAML"),
    ("!!python/object:os.system {}", "YAML tag"),
]


@pytest.mark.parametrize("data, message", BAD, ids=[m[:40] for _, m in BAD])
def test_a_bad_sweep_file_exits_2_with_one_line(tmp_path, capsys, data, message):
    _base(tmp_path)
    path = tmp_path / "bad.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    code, out, err = _cli(["sweep", path, "--out", tmp_path / "o"], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"blf-pin: error: {path}") and "Traceback" not in err
    assert message in err, err
    assert not (tmp_path / "o").exists()  # nothing written


def test_a_bad_base_scenario_and_bad_options_exit_2(tmp_path, capsys):
    _base(tmp_path, **{"controller.K2": -1.0})
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0]}})
    code, _, err = _cli(["sweep", path], capsys)
    assert code == 2 and "scenario: the base scenario is not valid" in err and "controller.K2: must be > 0" in err
    _base(tmp_path)
    code, _, err = _cli(["sweep", path, "--out", tmp_path / "o", "--dask", "local:0"], capsys)
    assert code == 2 and "--dask: expected local:N" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as stop:
        main(["sweep", str(path), "--jobs", "0"])
    assert stop.value.code == 2 and "expected a positive integer" in capsys.readouterr().err


# ====================================================================== extras and progress
def test_missing_extras_are_one_line_errors(tmp_path, capsys, monkeypatch):
    import blf_pin

    _base(tmp_path)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0]}})
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed: import raises ImportError
    code, _, err = _cli(["sweep", path, "--out", tmp_path / "o", "--dask", "local:2"], capsys)
    assert code == 2 and err == "blf-pin: error: --dask needs dask and distributed: pip install 'blf-pin[dask]'\n"
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(blf_pin.study.MissingExtra) as info:
        blf_pin.sweep(path, jobs=1)
    assert str(info.value) == "blf_pin.sweep needs pandas: pip install 'blf-pin[pandas]'"


@pytest.mark.serial
def test_progress_is_a_tqdm_bar_on_a_terminal_and_plain_lines_otherwise(tmp_path, capsys):
    import fcntl
    import pty
    import struct
    import termios

    _base(tmp_path)
    path = _sweep_file(tmp_path, {"controller.k1": {"grid": [1.0, 2.0]},
                                  "initial.q": {"grid": [[-0.08, 0.05], [-0.08, -0.2]]}})
    code, _, err = _cli(["sweep", path, "--out", tmp_path / "o", "--jobs", "1", "--no-plots"], capsys)
    assert code == 0 and "t: 4/4 runs, 0 breached, 2 infeasible, 0 failed" in err  # stderr is not a terminal
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a 100-column terminal
    proc = subprocess.Popen([sys.executable, "-m", "blf_pin", "sweep", str(path), "--out", str(tmp_path / "p"),
                             "--jobs", "1", "--no-plots"], stdout=subprocess.PIPE, stderr=follower, cwd=tmp_path)
    os.close(follower)
    seen = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the terminal closed: the process ended
            break
        if not chunk:
            break
        seen += chunk
    proc.communicate(timeout=60)
    os.close(leader)
    text = seen.decode("utf-8", "replace")
    assert proc.returncode == 0
    assert "4/4" in text and "infeasible=2" in text and "run/s" in text and "t: 4/4 runs" not in text


def test_scenario_warnings_go_to_the_rows_and_the_base_ones_are_printed_once(tmp_path, capsys):
    _base(tmp_path, **{"observer.kf": 0.4})  # eq. 37 wants kf > 1/2: a warning of the base
    path = _sweep_file(tmp_path, {"controller.K2": {"grid": [0.4, 20.0]}})  # K2 <= 1/2: a warning of run 0
    code, _, err = _cli(["sweep", path, "--out", tmp_path / "o", "--jobs", "1", "--no-plots"], capsys)
    assert code == 0, err
    rows = read_table(tmp_path / "o" / "sweep.csv", _header(path))
    assert "controller.K2" in rows[0]["warnings"] and "eq. 37" in rows[0]["warnings"]
    assert "controller.K2" not in (rows[1]["warnings"] or "")
    assert "observer.kf" in rows[1]["warnings"]  # the base's warning holds for every run
    warned = [line for line in err.splitlines() if "warning" in line.lower()]
    assert len(warned) == 1 and warned[0].startswith("warning: base scenario: ") and "observer.kf" in warned[0]


@pytest.mark.parametrize("kind", ["uniform", "normal"])
@pytest.mark.parametrize("width", [None, 3])
def test_draws_taken_a_block_at_a_time_are_the_one_shot_draws(kind, width):
    # A sweep of 10^5 runs holds 4,096 draws at a time (issue 11's bounded memory); the runs'
    # values must be those of one array drawn at once from the same seed, to the bit.
    from blf_pin.study.spec import Axis

    a, b = ([-1.0, 0.0, 2.0], [1.0, 0.5, 3.0]) if width else (-1.0, 1.0)
    axis = Axis("initial.q" if width else "controller.k1", kind, a=a, b=b, width=width)
    rng = np.random.default_rng([7, zlib.crc32(axis.key.encode("utf-8"))])
    shape = (10_000,) if width is None else (10_000, width)
    one_shot = (rng.uniform(a, b, size=shape) if kind == "uniform" else rng.normal(a, b, size=shape)).tolist()
    assert axis.draw(7, 10_000) == one_shot
    assert [v for blk in axis.draws(7, 10_000, block=333) for v in blk] == one_shot


def test_the_runs_of_a_sweep_of_many_samples_repeat_the_draws_at_each_grid_point():
    from blf_pin.study.spec import _BLOCK

    n = _BLOCK + 17  # across a block boundary
    sw = sweep_from_dict({"version": 1, "name": "blocks", "scenario": str(SCENARIOS / "paper_case2.yaml"),
                          "samples": n, "seed": 3,
                          "vary": {"controller.k1": {"uniform": {"low": 1.0, "high": 2.0}},
                                   "controller.K2": {"grid": [10, 20]}}}, base_dir=SCENARIOS)
    runs = list(sw.runs())
    k1 = [r.overrides["controller.k1"] for r in runs]
    assert len(runs) == 2 * n and [r.run for r in runs] == list(range(2 * n))
    assert k1[:n] == k1[n:] == sw.random_axes[0].draw(3, n)
