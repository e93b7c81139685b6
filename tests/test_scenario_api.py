"""Scenarios that compose (issue 12.1) and warnings as warnings (12.2): overrides, replace and
scenario_from_dict go through the same validation as a file, with the same results."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from reference import SCENARIOS

import blf_pin
from blf_pin import BlfWarning, ScenarioError, apply_overrides, load_scenario, scenario_from_dict
from blf_pin.cli import main
from blf_pin.safe_yaml import read_yaml

CASE2 = SCENARIOS / "paper_case2.yaml"


def _edited_file(tmp_path: Path, changes: dict) -> Path:
    """paper_case2.yaml edited by hand (no apply_overrides), in the scenarios folder's place."""
    data = yaml.safe_load(CASE2.read_text())
    for key, value in changes.items():
        target = data
        *parents, last = key.split(".")
        for p in parents:
            target = target.setdefault(p, {})
        target[last] = value
    data["robot"]["urdf"] = str((SCENARIOS / data["robot"]["urdf"]).resolve())
    path = tmp_path / "paper_case2.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _quiet(f, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        return f(*args, **kwargs)


CHANGES = [
    {"controller.K2": 40.0},
    {"duration": 5.0, "controller.k1": {"joint1": 2.5, "joint2": 1.0}},
    {"controller.k1.joint2": 3.0},  # one entry of a per-joint map that did not exist
    {"constraint.k_c.offset": 0.3, "observer": None},
    {"disturbance.torque.offset": [0.5, -0.2], "initial.q": [0.0, 0.1]},
]


@pytest.mark.parametrize("changes", CHANGES, ids=lambda c: ",".join(c))
def test_overrides_replace_and_an_edited_file_agree(tmp_path, changes):
    base = _quiet(load_scenario, CASE2)
    if "controller.k1.joint2" in changes:  # only a map can take one joint's entry
        base = _quiet(base.replace, {"controller.k1": {"joint1": 1.8, "joint2": 1.8}})
        changes = {"controller.k1": {"joint1": 1.8, "joint2": 3.0}, **changes}
    edited = _quiet(load_scenario, _edited_file(tmp_path, {k: v for k, v in changes.items()
                                                           if k != "controller.k1.joint2"}))
    by_load = _quiet(load_scenario, CASE2, overrides=changes)
    by_replace = _quiet(base.replace, changes)
    for s in (by_load, by_replace):
        r, e = dict(s.resolved), dict(edited.resolved)
        assert r.pop("robot") == e.pop("robot")  # the edited file names the URDF absolutely
        assert r == e
        assert [w.split(": ", 1)[1] for w in s.warnings] == [w.split(": ", 1)[1] for w in edited.warnings]
        np.testing.assert_array_equal(s.K2, edited.K2)
        np.testing.assert_array_equal(s.k1, edited.k1)


def test_replace_takes_top_level_keywords_and_keeps_earlier_overrides():
    s = _quiet(load_scenario, CASE2, overrides={"controller.K2": 30.0})
    short = _quiet(s.replace, duration=5.0)
    assert short.duration == 5.0 and short.K2.tolist() == [30.0, 30.0]
    assert s.duration == 20.0  # the original is unchanged (frozen)
    again = _quiet(short.replace, **{"controller.K2": 25.0})
    assert again.K2.tolist() == [25.0, 25.0] and again.duration == 5.0
    assert again.path == s.path == CASE2 and again.name == "paper_case2"


def test_replace_resolves_relative_paths_from_the_original_folder(tmp_path, monkeypatch):
    s = _quiet(load_scenario, CASE2)
    monkeypatch.chdir(tmp_path)  # robot.urdf is ../urdf/two_link.urdf relative to the file
    assert _quiet(s.replace, duration=1.0).robot.n == 2


def test_errors_are_those_of_the_edited_file(tmp_path):
    s = _quiet(load_scenario, CASE2)
    for changes, needle in [({"controller.K2": -1.0}, "controller.K2: must be > 0, got -1.0"),
                            ({"controller.K3": 1.0}, "controller.K3: unknown key; did you mean 'K2'?"),
                            ({"dt": 0.003}, "not a whole number of steps"),
                            ({"initial.q": [0.5, 0.5]}, "initial.q: |e1(0)|")]:
        with pytest.raises(ScenarioError) as by_replace:
            s.replace(changes)
        with pytest.raises(ScenarioError) as by_file:
            load_scenario(_edited_file(tmp_path, changes))
        assert needle in str(by_replace.value)
        assert str(by_replace.value).replace(str(CASE2), "F") == str(by_file.value).replace(
            str(tmp_path / "paper_case2.yaml"), "F")


def test_an_override_through_a_number_is_an_error_naming_the_key():
    with pytest.raises(ScenarioError, match=r"paper_case2.yaml: controller.K2.x: cannot set this key"):
        load_scenario(CASE2, overrides={"controller.K2.x": 1.0})


def test_a_bad_gain_warns_as_blfwarning_pointing_at_the_caller():
    with pytest.warns(BlfWarning, match="diverges above 2") as record:
        s = load_scenario(CASE2, overrides={"controller.K2": 40.0})
    assert [str(w.message) for w in record if w.category is BlfWarning] == list(s.warnings)
    assert all(Path(w.filename).name == Path(__file__).name for w in record)  # stacklevel: this line
    with pytest.warns(BlfWarning, match="eq. 37 needs K2 > 1/2") as record:
        s.replace({"controller.K2": 0.4})
    assert all(Path(w.filename).name == Path(__file__).name for w in record)
    with pytest.warns(BlfWarning) as record:
        scenario_from_dict(read_yaml(CASE2), base_dir=SCENARIOS, overrides={"observer.kf": 0.3})
    assert any("observer.kf" in str(w.message) for w in record)
    assert all(Path(w.filename).name == Path(__file__).name for w in record)


def test_warnings_can_be_made_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error", BlfWarning)
        with pytest.raises(BlfWarning):
            load_scenario(CASE2, overrides={"controller.K2": 40.0})
        load_scenario(CASE2)  # no warning, no error


def test_the_suggested_scale_by_inertia_passes_the_check():
    s = _quiet(load_scenario, CASE2, overrides={"controller.K2": 40.0})
    (warning,) = s.warnings
    w = float(warning.split("scale_by_inertia: ")[1].split("}")[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", BlfWarning)
        fixed = s.replace({"controller.K2": {"scale_by_inertia": w}})
    ratio = blf_pin.scenario.sampled_data_ratio(fixed.robot, fixed.q0, fixed.K2, fixed.dt)[0]
    assert 0.5 * 1.5 < ratio < 1.5  # passes, yet not needlessly far below the limit (0.9 of it)


def test_the_cli_prints_each_warning_once_without_python_formatting(tmp_path, capsys):
    path = _edited_file(tmp_path, {"controller.K2": 0.4, "observer.kf": 0.3})
    assert main(["check", str(path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith(f"warning: {path}: ") for line in err), err
    assert "controller.K2: eq. 37" in err[0] and "observer.kf" in err[1]
    assert not any("BlfWarning" in line or "warnings.warn" in line for line in err)


def test_scenario_from_dict_and_apply_overrides_are_exported():
    data = read_yaml(CASE2)
    changed = apply_overrides(data, {"controller.K2": 35.0})
    assert changed["controller"]["K2"] == 35.0 and data["controller"]["K2"] == 20.0
    s = _quiet(scenario_from_dict, changed, base_dir=SCENARIOS, file="x.yaml")
    assert s.K2.tolist() == [35.0, 35.0] and s.file == "x.yaml" and s.raw == changed
    assert {"scenario_from_dict", "apply_overrides", "BlfWarning"} <= set(blf_pin.__all__)


def test_replace_needs_a_scenario_made_by_the_loader():
    import dataclasses

    s = _quiet(load_scenario, CASE2)
    bare = dataclasses.replace(s, raw=None)
    with pytest.raises(ScenarioError, match="not made by the loader"):
        bare.replace(duration=1.0)
