"""apply_overrides: dotted keys set into a copy of a raw scenario mapping."""

from __future__ import annotations

import pytest

from blf_pin.exceptions import ScenarioError
from blf_pin.overrides import DELETE, MAX_DEPTH, MAX_NODES, apply_overrides

RAW = {
    "robot": {"example": "double_pendulum"},
    "duration": 10.0,
    "controller": {"barrier": "improved_log", "k1": {"joint1": 1.8, "joint2": 2.0}, "K2": 20},
    "initial": None,
}


def test_sets_top_level_nested_and_per_joint_keys_in_a_copy():
    out = apply_overrides(RAW, {"duration": 5.0, "controller.K2": 40, "controller.k1.joint2": 3.5,
                                "initial.q": [0.1, 0.2], "disturbance.torque.offset": 1.0})
    assert out["duration"] == 5.0
    assert out["controller"] == {"barrier": "improved_log", "k1": {"joint1": 1.8, "joint2": 3.5}, "K2": 40}
    assert out["initial"] == {"q": [0.1, 0.2]}  # null intermediate -> a new mapping
    assert out["disturbance"] == {"torque": {"offset": 1.0}}  # missing intermediates created
    # the input is untouched, down to its nested maps
    assert RAW["duration"] == 10.0 and RAW["controller"]["K2"] == 20
    assert RAW["controller"]["k1"] == {"joint1": 1.8, "joint2": 2.0} and RAW["initial"] is None
    assert "disturbance" not in RAW


def test_no_overrides_is_a_deep_copy():
    out = apply_overrides(RAW, None)
    assert out == RAW and out is not RAW and out["controller"]["k1"] is not RAW["controller"]["k1"]


def test_a_value_set_is_copied_and_replaces_rather_than_merges():
    value = {"K2": 7}
    out = apply_overrides(RAW, {"controller": value})
    assert out["controller"] == {"K2": 7}
    out["controller"]["K2"] = 8
    assert value == {"K2": 7}


def test_overrides_apply_in_order():
    out = apply_overrides(RAW, {"controller": {"k1": 1.0}, "controller.K2": 3})
    assert out["controller"] == {"k1": 1.0, "K2": 3}


@pytest.mark.parametrize("key", ["controller.K2.x", "duration.x", "controller.barrier.y.z"])
def test_setting_through_a_non_mapping_names_the_key(key):
    with pytest.raises(ScenarioError) as info:
        apply_overrides(RAW, {key: 1}, file="f.yaml")
    message = str(info.value)
    assert message.startswith(f"f.yaml: {key}: ") and "not a mapping" in message
    assert info.value.key == key


@pytest.mark.parametrize("key", ["", ".", "controller.", ".K2", "a..b", "controller. K2"])
def test_malformed_keys_are_refused(key):
    with pytest.raises(ScenarioError, match="malformed override key") as info:
        apply_overrides(RAW, {key: 1}, file="f.yaml")
    assert repr(key) in str(info.value)


def test_a_key_that_is_not_text_is_refused():
    with pytest.raises(ScenarioError, match="must be text"):
        apply_overrides(RAW, {3: 1})


def test_control_characters_in_a_key_are_escaped():
    with pytest.raises(ScenarioError) as info:
        apply_overrides(RAW, {"duration.a\nb\x00": 1}, file="f.yaml")
    message = str(info.value)
    assert "\n" not in message and "\x00" not in message and "a\\nb\\x00" in message


def test_values_are_not_validated_here():
    out = apply_overrides(RAW, {"controller.K2": "not a number", "nonsense": [1]})
    assert out["controller"]["K2"] == "not a number" and out["nonsense"] == [1]


def test_bad_arguments():
    with pytest.raises(ScenarioError, match="top level"):
        apply_overrides([1, 2], {})  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="overrides must be a mapping"):
        apply_overrides(RAW, ["controller.K2"])  # type: ignore[arg-type]


def test_shared_parts_are_copied_apart_and_cycles_depth_and_bombs_are_refused():
    shared = {"k": 1.0}  # what a YAML alias gives: one object in two places
    out = apply_overrides({"a": shared, "b": shared}, {"a.k": 2.0})
    assert out == {"a": {"k": 2.0}, "b": {"k": 1.0}} and shared == {"k": 1.0}
    bomb: list = [0.0] * 10
    for _ in range(8):
        bomb = [bomb] * 10  # 10^9 leaves if expanded
    with pytest.raises(ScenarioError, match=f"more than {MAX_NODES} values"):
        apply_overrides({"a": bomb}, {})
    loop: list = []
    loop.append(loop)
    with pytest.raises(ScenarioError, match="contains itself"):
        apply_overrides({"a": loop}, {})
    deep: list = []
    for _ in range(MAX_DEPTH + 5):
        deep = [deep]
    with pytest.raises(ScenarioError, match="nested deeper"):
        apply_overrides({"a": deep}, {})
    with pytest.raises(ScenarioError, match="nested deeper"):
        apply_overrides({}, {"a": deep})


def test_delete_removes_a_key_and_a_missing_one_is_no_error():
    out = apply_overrides(RAW, {"controller.barrier": DELETE, "observer.kf": DELETE, "initial": DELETE})
    assert out["controller"] == {"k1": {"joint1": 1.8, "joint2": 2.0}, "K2": 20} and "initial" not in out
    assert "observer" not in out  # nothing to remove: nothing created
    assert RAW["controller"]["barrier"] == "improved_log"
