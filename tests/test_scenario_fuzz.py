"""No traceback for a user's mistake: random edits of valid scenarios either load or raise
ScenarioError/ModelError (the CLI's exit 2), never anything else."""

from __future__ import annotations

import copy

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import ROOT, SCENARIOS

from blf_pin.exceptions import ModelError, ScenarioError
from blf_pin.scenario import scenario_from_dict

BASES = {}
for name in ("paper_case2", "example_unconstrained", "planar3_meshes"):
    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    BASES[name] = data

# values a user might type by mistake
junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-10, 10), max_size=4), st.lists(st.text(max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=6), st.floats(-5, 5), max_size=3),
    st.just({}), st.just([]), st.just({"offset": "x"}), st.just({"amplitude": [1, 2, 3]}),
)


def _paths(d, prefix=()):
    """Every key path of a nested mapping."""
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.sampled_from(sorted(BASES)), data=st.data())
def test_random_edits_load_or_raise_a_user_error(base, data):
    scenario = copy.deepcopy(BASES[base])
    paths = sorted(_paths(scenario), key=str)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        target = scenario
        for k in path[:-1]:
            if not isinstance(target, dict) or k not in target:
                break
            target = target[k]
        else:
            if isinstance(target, dict):
                if data.draw(st.booleans()):
                    target[path[-1]] = data.draw(junk)
                else:
                    target.pop(path[-1], None)
    try:
        scenario_from_dict(scenario, base_dir=SCENARIOS, file=f"{base}.yaml")
    except (ScenarioError, ModelError) as error:
        message = str(error)
        assert "\n" not in message and message.startswith(f"{base}.yaml")


def test_the_fuzz_bases_are_valid():
    for name, data in BASES.items():
        scenario_from_dict(copy.deepcopy(data), base_dir=SCENARIOS, file=name)
    assert (ROOT / "urdf" / "planar3.urdf").exists()


@settings(max_examples=300, deadline=None)
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=200)))
def test_any_file_content_loads_or_raises_a_user_error(tmp_path_factory, text):
    from blf_pin.scenario import load_scenario

    path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except (ScenarioError, ModelError) as error:
        assert "\n" not in str(error) and str(path) in str(error)


# Edits that are certainly wrong, and the key the one-line message must name. The random
# edits above only check the form of the errors (a validator that accepted everything would
# pass them); these must be refused.
_NUMERIC = ["duration", "dt", "initial.q", "initial.dq", "reference.offset", "reference.amplitude",
            "reference.frequency", "reference.phase", "constraint.k_c.offset", "constraint.k_c.amplitude",
            "constraint.k_c.frequency", "constraint.k_c.phase", "constraint.X1", "controller.k1", "controller.K2",
            "observer.kf", "disturbance.M0.amplitude", "disturbance.C0.frequency"]
_WRONG = [(key, bad, key) for key in _NUMERIC for bad in ("x", None, float("nan"))] + [
    ("dt", 0.0, "dt"), ("dt", -1e-3, "dt"), ("dt", 0.0015, "dt"), ("duration", -1.0, "duration"),
    ("controller.k1", 0.0, "controller.k1"), ("controller.K2", -1.0, "controller.K2"),
    ("observer.kf", 0.0, "observer.kf"), ("constraint.X1", -0.1, "constraint.X1"),
    ("constraint.k_c.offset", 0.1, "constraint.k_c"),  # k_q = k_c - X1 < 0
    ("constraint.k_c.amplitude", 0.2, "constraint.k_c"),  # k_q < 0 at t = 2.1 s
    ("initial.q", [0.5, 0.0], "initial.q"),  # |e1(0)| > k_q(0)
    ("controller.barrier", "improvedlog", "controller.barrier"), ("observer.type", "x", "observer.type"),
    ("robot.urdf", "nope.urdf", "robot.urdf"), ("reference.amplitude", [0.14, 0.14, 0.1], "reference.amplitude"),
    ("unknown_key", 1, "unknown_key"), ("controller.K3", 1.0, "controller.K3"),
]


@pytest.mark.parametrize(("key", "bad", "named"), _WRONG, ids=[f"{k}={b!r}" for k, b, _ in _WRONG])
def test_wrong_values_are_refused_naming_the_key(key, bad, named):
    data = copy.deepcopy(BASES["paper_case2"])
    target = data
    *parents, last = key.split(".")
    for k in parents:
        target = target[k]
    target[last] = bad
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, base_dir=SCENARIOS, file="paper_case2.yaml")
    message = str(info.value)
    assert "\n" not in message and message.startswith("paper_case2.yaml") and named in message, message
    if key not in ("unknown_key", "controller.K3") and isinstance(bad, str | float) and bad == bad and named == key:
        assert str(bad) in message, message  # and the value at fault (a key unknown has none to name)
