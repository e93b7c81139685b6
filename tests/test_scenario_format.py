"""The scenario format's rough edges (issue 12.6) and its declarative description (STYLE.md):
per-joint defaults, a map's `default` entry, hand-set ranges beside URDF limits, messages."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from reference import ROOT, SCENARIOS

from blf_pin import BlfWarning, ScenarioError, scenario_from_dict
from blf_pin.overrides import DELETE
from blf_pin.safe_yaml import read_yaml
from blf_pin.scenario import load_scenario
from blf_pin.scenario_format import SCENARIO
from blf_pin.spec import Ctx, Number, PerJoint, Section

CASE2 = SCENARIOS / "paper_case2.yaml"


def _load(path=CASE2, **overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        return load_scenario(path, overrides=overrides)


# ------------------------------------------------------------- joints left out take the default
def test_joints_left_out_of_a_map_take_the_keys_default():
    base = _load()
    x_d0 = base.reference.sample(np.array([0.0])).value[0]
    s = _load(**{"initial.q": {"joint1": -0.05}, "initial.dq": {"joint2": 0.1}})
    assert s.q0.tolist() == [-0.05, x_d0[1]]  # q defaults to x_d(0)
    assert s.dq0.tolist() == [0.0, 0.1]  # dq defaults to 0
    s = _load(**{"reference.amplitude": {"joint1": 0.1}, "initial.q": DELETE})
    np.testing.assert_array_equal(s.reference.amplitude, [0.1, 0.0])
    s = _load(**{"constraint.X1": {"joint2": 0.18}, "initial.q": DELETE})
    np.testing.assert_array_equal(s.bound.X1, [0.14, 0.18])  # joint1: |offset - c| + |amplitude|
    s = _load(**{"constraint.k_c": {"joint1": 0.3}})
    assert s.bound.k_c.offset.tolist() == [0.3, np.inf]  # k_c defaults to .inf
    s = _load(**{"disturbance.torque": {"joint2": 0.5}})
    assert s.disturbance.torque.offset.tolist() == [0.0, 0.5]


def test_a_default_entry_sets_the_joints_left_out():
    s = _load(**{"controller.k1": {"default": 1.8, "joint2": 5.0}, "controller.K2": {"default": 15.0}})
    assert s.k1.tolist() == [1.8, 5.0] and s.K2.tolist() == [15.0, 15.0]
    assert s.resolved["controller"]["k1"] == [1.8, 5.0]  # resolved: one value per joint
    with pytest.raises(ScenarioError, match=r"controller.k1.default: must be > 0, got -1"):
        _load(**{"controller.k1": {"default": -1, "joint2": 5.0}})


def test_a_key_without_default_says_so():
    with pytest.raises(ScenarioError) as info:
        _load(**{"controller.k1": {"joint2": 5.0}})
    assert re.search(r"controller.k1: missing joints joint1: this key has no default; give every joint, "
                     r"a 'default' entry", str(info.value))


def test_a_joint_named_default_is_that_joint():
    ctx = Ctx("f.yaml", ("default", "elbow"))
    vec = PerJoint(Number())
    assert vec.read(ctx, "k", {"default": 1.0, "elbow": 2.0}).tolist() == [1.0, 2.0]
    with pytest.raises(ScenarioError, match="missing joints elbow"):
        vec.read(ctx, "k", {"default": 1.0})


def test_unknown_joints_and_keys_are_suggested():
    with pytest.raises(ScenarioError, match=r"initial.q.jiont2: unknown joint; did you mean 'joint2'\? "
                                            r"joints are: joint1, joint2 \(or 'default' for the others\)"):
        _load(**{"initial.q": {"joint1": 0.0, "jiont2": 0.0}})
    with pytest.raises(ScenarioError, match=r"reference.amplitud: unknown key; did you mean 'amplitude'\?"):
        _load(**{"reference.amplitud": 0.1})
    with pytest.raises(ScenarioError, match=r"controller.K2.scale_by_inertai: unknown key; did you mean "
                                            r"'scale_by_inertia'\?"):
        _load(**{"controller.K2": {"scale_by_inertai": 100.0}})
    with pytest.raises(ScenarioError, match=r"controller.K2: mixes keys of different forms"):
        _load(**{"controller.K2": {"joint1": 20.0, "scale_by_inertia": 100.0}})


# ------------------------------------------------------------- from_urdf beside hand-set ranges
def _planar3_with_continuous_joint(tmp_path):
    text = (ROOT / "urdf" / "planar3.urdf").read_text()
    head, tail = text.split('<joint name="joint3" type="revolute">')
    tail = re.sub(r"<limit [^>]*/>", '<limit effort="10" velocity="5"/>', tail, count=1)
    (tmp_path / "arm.urdf").write_text(head + '<joint name="joint3" type="continuous">' + tail)
    data = read_yaml(SCENARIOS / "planar3_meshes.yaml")
    data["robot"] = {"urdf": "arm.urdf"}
    data["duration"] = 1.0
    return data


def test_from_urdf_needs_a_hand_set_range_for_joints_without_limits(tmp_path):
    data = _planar3_with_continuous_joint(tmp_path)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, base_dir=tmp_path, file="arm.yaml")
    assert "constraint.from_urdf: joints ['joint3'] have no finite URDF limits" in str(info.value)
    assert "k_c: {joint3: 1.0}" in str(info.value)  # says how


def test_from_urdf_with_a_hand_set_range_for_the_continuous_joint(tmp_path):
    data = _planar3_with_continuous_joint(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        s = scenario_from_dict(data, base_dir=tmp_path, file="arm.yaml", overrides={"constraint.k_c": {"joint3": 1.5}})
        # joints 1, 2 keep the URDF range [-2.5, 2.5] less the margin 0.5; joint 3 is hand-set about c = 0
        assert s.bound.k_c.offset.tolist() == [2.0, 2.0, 1.5] and s.bound.center.tolist() == [0.0, 0.0, 0.0]
        s = s.replace({"constraint.center": {"joint3": 0.2}, "constraint.k_c": {"joint3": 1.5, "joint1": 1.6}})
        assert s.bound.k_c.offset.tolist() == [1.6, 2.0, 1.5] and s.bound.center.tolist() == [0.0, 0.0, 0.2]
        # a time-varying k_c keeps the same per-joint defaults for its offset
        s = s.replace({"constraint.k_c": {"offset": {"joint3": 1.5}, "amplitude": 0.05, "frequency": 1.0},
                       "constraint.center": DELETE})
        assert s.bound.k_c.offset.tolist() == [2.0, 2.0, 1.5] and s.bound.k_c.amplitude.tolist() == [0.05] * 3


def test_shipped_from_urdf_scenarios_are_unchanged_by_the_new_keys():
    s = _load(SCENARIOS / "planar3_meshes.yaml")
    assert s.bound.k_c.offset.tolist() == [2.0, 2.0, 2.0]
    with pytest.raises(ScenarioError, match="constraint.margin: margin 2.6 leaves no range for joint joint1"):
        _load(SCENARIOS / "planar3_meshes.yaml", **{"constraint.margin": 2.6})
    with pytest.raises(ScenarioError, match="constraint.margin: margin goes with from_urdf: true"):
        _load(**{"constraint.margin": 0.1})


# ------------------------------------------------------------- the description itself
def test_every_key_has_a_doc_and_sections_a_builder():
    from blf_pin import scenario

    def walk(section: Section, prefix=""):
        for key in section.by_name.values():
            yield prefix + key.name, key
            if isinstance(key.type, Section):
                yield from walk(key.type, prefix + key.name + ".")

    keys = dict(walk(SCENARIO))
    assert all(k.doc for k in keys.values())
    # every top-level key reaches the resolved scenario (or is checked only: joints)
    s = _load()
    assert list(s.resolved) == [k for k in SCENARIO.by_name]
    assert len(scenario.BUILDERS) >= 10


def test_a_new_section_is_a_description_and_a_builder():
    """What the module docstring promises another developer, done on a toy section."""
    from blf_pin.spec import Key

    toy = Section([Key("effort", PerJoint(Number(gt=0)), "torque limit", "N m", default=5.0),
                   Key("mode", PerJoint(Number()), "unused", default=0.0)])
    ctx = Ctx("t.yaml", ("a", "b"))
    values = toy.read(ctx, "actuators", {"effort": {"b": 7.0}})
    assert values["effort"].tolist() == [5.0, 7.0] and values["mode"].tolist() == [0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"t.yaml: actuators.efort: unknown key; did you mean 'effort'\?"):
        toy.read(ctx, "actuators", {"efort": 1.0})
    schema = toy.schema()
    assert schema["properties"]["effort"]["default"] == 5.0 and schema["additionalProperties"] is False
