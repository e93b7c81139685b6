"""Shared fixtures."""

from __future__ import annotations

import pytest
from reference import SCENARIOS, TWO_LINK

# The first seconds of the paper's cases: the transient, where |e1|/k_q, e2, tau, the
# observer's error and RK4's local errors are all largest (tests/test_reference_law.py).
TRANSIENT = 2.0  # [s]


@pytest.fixture(scope="session")
def two_link():
    from blf_pin.model import RobotModel

    return RobotModel.from_urdf(TWO_LINK)


@pytest.fixture(scope="session")
def paper_results():
    """The three paper cases, simulated once per test session."""
    from blf_pin import load_scenario, run

    return {k: run(load_scenario(SCENARIOS / f"paper_case{k}.yaml")) for k in (1, 2, 3)}


@pytest.fixture(scope="session")
def paper_transients():
    """The three paper cases' first TRANSIENT seconds, as (scenario mapping, result): cheap enough
    to run once per mutant in `make mutate`."""
    from reference_law import read_scenario

    from blf_pin import run
    from blf_pin.scenario import scenario_from_dict

    out = {}
    for k in (1, 2, 3):
        data = read_scenario(SCENARIOS / f"paper_case{k}.yaml")
        data["duration"] = TRANSIENT
        out[k] = data, run(scenario_from_dict(data, base_dir=SCENARIOS))
    return out
