"""A missing optional dependency is one error, `blf_pin.MissingExtra`, with one message form:
"<feature> needs <package>: pip install 'blf-pin[<extra>]'" (file and key first when a scenario
asked for it), and on the command line one line with exit code 2.

Each case makes the module really unimportable: a fresh interpreter whose first statement is
`sys.modules[name] = None` (what `import name` then does is raise ImportError, as when it is
not installed), before blf_pin is imported. The interpreter runs the Python API's cases and
prints what they raised as JSON, then runs the command line as its own exit code and stderr.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import yaml
from reference import ROOT, SCENARIOS, TWO_LINK

from blf_pin import BlfError, MissingDependency, MissingExtra

_PRELUDE = """\
import json, sys
for name in {modules!r}:
    sys.modules[name] = None  # `import name` raises ImportError, as when it is not installed
import blf_pin
from blf_pin import BlfError, MissingExtra


def caught(thunk):
    try:
        thunk()
    except Exception as e:
        return {{"type": type(e).__name__, "message": str(e), "missing": isinstance(e, MissingExtra),
                 "blf": isinstance(e, BlfError), "import": isinstance(e, ImportError),
                 "extra": getattr(e, "extra", None), "package": getattr(e, "package", None)}}
    return None


def importable(name):
    try:
        __import__(name)
    except ImportError:
        return False
    return True


report = {{"importable": importable({modules[0]!r})}}
"""

_EPILOGUE = """
print(json.dumps(report), flush=True)
from blf_pin.cli import main

sys.exit(main({argv!r}))
"""


def _without(modules: list[str], api: str, argv: list[str]) -> tuple[dict, subprocess.CompletedProcess]:
    """Run `api` (which fills `report`) then `blf-pin argv` with `modules` unimportable."""
    code = _PRELUDE.format(modules=modules) + api + _EPILOGUE.format(argv=[str(a) for a in argv])
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    first = done.stdout.splitlines()[0] if done.stdout else ""
    assert first.startswith("{"), done.stdout + done.stderr
    report = json.loads(first)
    assert report.pop("importable") is False  # the shim works: the module is really missing
    return report, done


def _is_missing_extra(caught: dict | None, message: str, extra: str, package: str) -> None:
    assert caught is not None, "nothing was raised"
    assert caught == {"type": "MissingExtra", "message": message, "missing": True, "blf": True, "import": True,
                      "extra": extra, "package": package}
    assert "\n" not in message and message.endswith(f"pip install 'blf-pin[{extra}]'")


def _one_line_exit_2(done: subprocess.CompletedProcess, line: str) -> None:
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"blf-pin: error: {line}\n"  # one line: no traceback, no warning


def _scenario(tmp_path: Path, name: str = "tiny.yaml", **top) -> Path:
    """Paper case 2, 20 steps, the URDF by absolute path."""
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    data["robot"] = {"urdf": str(TWO_LINK)}
    data["duration"] = 0.02
    data.update(top)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _sweep(tmp_path: Path) -> Path:
    _scenario(tmp_path, "base.yaml")
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"version": 1, "name": "t", "scenario": "base.yaml",
                                    "vary": {"controller.K2": {"grid": [10.0, 20.0]}}}, sort_keys=False))
    return path


# ---------------------------------------------------------------------------- the class
def test_one_class_under_every_name_and_one_message_form():
    assert MissingDependency is MissingExtra
    from blf_pin import study
    from blf_pin.study import backends

    assert study.MissingExtra is MissingExtra and backends.MissingExtra is MissingExtra
    e = MissingExtra("SimResult.to_dataframe", "pandas", "pandas")
    assert str(e) == "SimResult.to_dataframe needs pandas: pip install 'blf-pin[pandas]'"
    assert isinstance(e, BlfError) and isinstance(e, ImportError) and e.name == "pandas"
    at = MissingExtra("the MuJoCo plant", "mujoco", "mujoco", file="a.yaml", key="plant.engine")
    assert str(at) == "a.yaml: plant.engine: the MuJoCo plant needs mujoco: pip install 'blf-pin[mujoco]'"
    back = pickle.loads(pickle.dumps(at))  # crosses process boundaries (compare, sweep workers)
    assert type(back) is MissingExtra and str(back) == str(at)
    assert (back.feature, back.package, back.extra, back.file, back.key) == \
        ("the MuJoCo plant", "mujoco", "mujoco", "a.yaml", "plant.engine")


# ---------------------------------------------------------------------------- each extra
def test_without_mujoco(tmp_path):
    path = _scenario(tmp_path, plant={"engine": "mujoco"})
    data = yaml.safe_load(path.read_text())
    del data["disturbance"]  # a formula disturbance cannot act on the MuJoCo plant
    path.write_text(yaml.safe_dump(data))
    api = (f"from blf_pin.model import RobotModel\n"
           f"from blf_pin.mujoco_plant import MujocoPlant\n"
           f"report['scenario'] = caught(lambda: blf_pin.load_scenario({str(path)!r}))\n"
           f"report['plant'] = caught(lambda: MujocoPlant(RobotModel.from_urdf({str(TWO_LINK)!r}), 1e-3))\n")
    report, done = _without(["mujoco"], api, ["check", path])
    line = f"{path}: plant.engine: the MuJoCo plant needs mujoco: pip install 'blf-pin[mujoco]'"
    _is_missing_extra(report["scenario"], line, "mujoco", "mujoco")
    _is_missing_extra(report["plant"], "the MuJoCo plant needs mujoco: pip install 'blf-pin[mujoco]'",
                      "mujoco", "mujoco")
    _one_line_exit_2(done, line)
    assert done.stdout.count("\n") == 1  # the report only: check printed nothing about the file


def test_without_pandas_the_api_refuses_and_the_command_line_needs_none(tmp_path):
    sweep = _sweep(tmp_path)
    scenario = _scenario(tmp_path)
    api = (f"r = blf_pin.run(blf_pin.load_scenario({str(scenario)!r}))\n"
           f"report['dataframe'] = caught(r.to_dataframe)\n"
           f"report['sweep'] = caught(lambda: blf_pin.sweep({str(sweep)!r}, jobs=1))\n")
    report, done = _without(["pandas"], api, ["sweep", sweep, "--out", tmp_path / "o", "--jobs", "1", "--no-plots"])
    _is_missing_extra(report["dataframe"], "SimResult.to_dataframe needs pandas: pip install 'blf-pin[pandas]'",
                      "pandas", "pandas")
    _is_missing_extra(report["sweep"], "blf_pin.sweep needs pandas: pip install 'blf-pin[pandas]'",
                      "pandas", "pandas")
    assert done.returncode == 0, done.stderr  # blf-pin sweep writes its table without pandas
    assert len((tmp_path / "o" / "sweep.csv").read_text().splitlines()) == 3  # header + 2 runs


def test_without_dask(tmp_path):
    sweep = _sweep(tmp_path)
    api = (f"from blf_pin.study import load_sweep, run_sweep\n"
           f"report['run_sweep'] = caught(lambda: run_sweep(load_sweep({str(sweep)!r}), "
           f"out={str(tmp_path / 'api')!r}, dask='local:2'))\n")
    report, done = _without(["distributed"], api, ["sweep", sweep, "--out", tmp_path / "o", "--dask", "local:2"])
    line = "--dask needs dask and distributed: pip install 'blf-pin[dask]'"
    _is_missing_extra(report["run_sweep"], line, "dask", "dask and distributed")
    _one_line_exit_2(done, line)
    assert not (tmp_path / "o").exists() and not (tmp_path / "api").exists()  # refused before writing


def test_without_tqdm_a_bar_asked_for_is_refused_and_the_default_has_none(tmp_path):
    scenario = _scenario(tmp_path)
    api = (f"import io\n"
           f"from blf_pin.progress import ProgressBar\n"
           f"class Tty(io.StringIO):\n"
           f"    def isatty(self):\n"
           f"        return True\n"
           f"s = blf_pin.load_scenario({str(scenario)!r})\n"
           f"report['forced'] = caught(lambda: blf_pin.run(s, progress=True))\n"
           f"report['bar'] = caught(lambda: ProgressBar(10, enabled=True, file=Tty()))\n"
           f"report['terminal'] = ProgressBar(10, file=Tty()).enabled\n"
           f"report['default'] = blf_pin.run(s).completed\n")
    report, done = _without(["tqdm"], api, ["run", scenario, "--out", tmp_path / "o", "--no-plots"])
    message = "the progress bar needs tqdm: pip install 'blf-pin[progress]'"
    _is_missing_extra(report["forced"], message, "progress", "tqdm")
    _is_missing_extra(report["bar"], message, "progress", "tqdm")
    assert report["terminal"] is False and report["default"] is True
    assert done.returncode == 0 and done.stderr == ""  # blf-pin run: no bar, no complaint
    assert (tmp_path / "o" / "trajectory.csv").exists()


def test_without_numba_the_numpy_path_runs_silently_and_use_true_is_refused(tmp_path):
    scenario = _scenario(tmp_path)
    api = ("from blf_pin import fast\n"
           "report['use'] = caught(lambda: fast.use(True))\n"
           "report['enabled'] = fast.enabled()\n")
    report, done = _without(["numba"], api, ["run", scenario, "--out", tmp_path / "o", "--no-plots"])
    _is_missing_extra(report["use"], "the compiled step (blf_pin.fast.use(True)) needs numba: "
                                     "pip install 'blf-pin[fast]'", "fast", "numba")
    assert report["enabled"] is False
    assert done.returncode == 0 and done.stderr == ""

