"""The JSON Schema (issue 12.7): generated from the format's one description, shipped, and in
agreement with the loader on the shipped scenarios and on bad files."""

from __future__ import annotations

import copy
import json
import warnings

import jsonschema
import pytest
from reference import ROOT, SCENARIOS

from blf_pin import BlfWarning, ScenarioError, scenario_from_dict
from blf_pin.safe_yaml import parse_yaml, read_yaml
from blf_pin.scenario import dump_resolved, load_scenario
from blf_pin.schema import BEGIN, END, json_schema, main, readme_table, schema_text

SHIPPED = sorted(SCENARIOS.glob("*.yaml"))
SCHEMA_FILE = ROOT / "schema" / "scenario.schema.json"
HEADER = "# yaml-language-server: $schema=../schema/scenario.schema.json"


@pytest.fixture(scope="module")
def validator():
    schema = json.loads(SCHEMA_FILE.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_the_shipped_schema_is_the_generated_one():
    assert SCHEMA_FILE.read_text() == schema_text(), "run `make schema`"
    assert json.loads(SCHEMA_FILE.read_text()) == json_schema()
    assert main(["--check"]) == 0


def test_the_readme_table_is_the_generated_one():
    text = (ROOT / "README.md").read_text()
    assert f"{BEGIN}\n{readme_table()}{END}" in text, "run `make schema`"
    # every key of the description is in the table, nested ones by their dotted names
    for key in ("`controller.K2`", "`constraint.from_urdf`", "`initial.q`", "`<signal>.frequency`"):
        assert key in readme_table()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_names_the_schema_and_validates(path, validator):
    first = path.read_text().splitlines()[0]
    assert first == HEADER
    assert (path.parent / first.split("$schema=")[1]).resolve() == SCHEMA_FILE.resolve()
    validator.validate(read_yaml(path))


@pytest.mark.parametrize("name", ["paper_case2", "panda_tracking", "any_arm"])
def test_resolved_scenarios_validate_too(name, validator):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        s = load_scenario(SCENARIOS / f"{name}.yaml")
    validator.validate(parse_yaml(dump_resolved(s)))


def _case2():
    data = read_yaml(SCENARIOS / "paper_case2.yaml")
    data["robot"]["urdf"] = str(ROOT / "urdf" / "two_link.urdf")
    return data


def _with(path: str, value):
    data = _case2()
    *parents, last = path.split(".")
    target = data
    for p in parents:
        target = target.setdefault(p, {})
    if value is _DROP:
        target.pop(last)
    else:
        target[last] = value
    return data


_DROP = object()

BAD = {
    "version_true": _with("version", True),
    "version_2": _with("version", 2),
    "initial_list": _with("initial", []),
    "description_number": _with("description", 5),
    "unknown_top_key": _with("controler", {"k1": 1.0}),
    "unknown_nested_key": _with("controller.K3", 1.0),
    "negative_duration": _with("duration", -1.0),
    "zero_dt": _with("dt", 0),
    "missing_k1": _with("controller.k1", _DROP),
    "missing_robot": _with("robot", _DROP),
    "unknown_barrier": _with("controller.barrier", "nope"),
    "urdf_and_example": _with("robot.example", "ur5"),
    "margin_without_from_urdf": _with("constraint.margin", 0.1),
    "empty_compare_list": _with("compare.barriers", []),
    "negative_scale_by_inertia": _with("controller.K2", {"scale_by_inertia": -1.0}),
    "reference_text": _with("reference", "sine"),
    "name_with_slash": _with("name", "a/b"),
    "name_with_newline": _with("name", "a\nb"),
    "gravity_of_two": _with("robot.gravity", [0.0, -9.81]),
    "from_urdf_text": _with("constraint.from_urdf", "yes"),
    "negative_X1": _with("constraint.X1", -0.1),
    "kf_zero": _with("observer.kf", 0.0),
    "observer_type_unknown": _with("observer.type", "kalman"),
    "signal_unknown_key": _with("disturbance.M0.amplitud", 0.3),
}


@pytest.mark.parametrize("case", list(BAD))
def test_schema_and_loader_both_refuse_bad_files(case, validator):
    data = BAD[case]
    assert not validator.is_valid(data), case
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS, file="bad.yaml")
    assert "\n" not in str(info.value) and str(info.value).startswith("bad.yaml: ")


GOOD = {
    "k1_default_entry": _with("controller.k1", {"default": 1.8, "joint2": 2.5}),
    "scale_by_inertia": _with("controller.K2", {"scale_by_inertia": 400.0}),
    "observer_null": _with("observer", None),
    "initial_null": _with("initial", None),
    "k_c_map_with_default_inf": _with("constraint.k_c", {"joint1": 0.3}),
    "description_multiline": _with("description", "two\nlines"),
}


@pytest.mark.parametrize("case", list(GOOD))
def test_schema_and_loader_both_accept_good_variants(case, validator):
    data = GOOD[case]
    validator.validate(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS, file="good.yaml")


# ------------------------------------------------------------------ generated agreement
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_JUNK = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 3), st.floats(-1.0, 1.0), st.floats(0.01, 50.0),
    st.just(float("inf")), st.text(max_size=6), st.lists(st.floats(0.01, 1.0), min_size=1, max_size=3),
    st.just({}), st.just([]), st.just({"default": 0.5}), st.just({"joint1": 0.2}), st.just({"scale_by_inertia": 300}),
    st.just({"offset": 0.1, "amplitude": 0.05}), st.sampled_from(["log", "tan", "improved_log", "nonlinear"]),
)
_PATHS = ["duration", "dt", "name", "description", "version", "initial", "initial.q", "initial.dq", "reference",
          "reference.offset", "reference.amplitude", "constraint", "constraint.k_c", "constraint.X1",
          "constraint.center", "constraint.from_urdf", "controller.k1", "controller.K2", "controller.barrier",
          "observer", "observer.kf", "observer.type", "disturbance", "disturbance.M0", "disturbance.torque",
          "compare", "compare.barriers", "robot.gravity", "joints", "unknown"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.sampled_from(_PATHS), _JUNK), min_size=1, max_size=3))
def test_what_the_loader_accepts_the_schema_accepts(edits, validator):
    """The schema is the looser of the two (it cannot know the robot), never the stricter."""
    from blf_pin.overrides import apply_overrides

    try:
        data = apply_overrides(_case2(), dict(edits))
    except ScenarioError:
        return
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BlfWarning)
            scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS, file="f.yaml")
    except ScenarioError as error:
        assert "\n" not in str(error)
        return
    assert validator.is_valid(data), (edits, [e.message for e in validator.iter_errors(data)][:3])
