"""Shared fixtures."""

from __future__ import annotations

import pytest
from reference import SCENARIOS, TWO_LINK


@pytest.fixture(scope="session")
def two_link():
    from blf_pin.model import RobotModel

    return RobotModel.from_urdf(TWO_LINK)


@pytest.fixture(scope="session")
def paper_results():
    """The three paper cases, simulated once per test session."""
    from blf_pin import load_scenario, run

    return {k: run(load_scenario(SCENARIOS / f"paper_case{k}.yaml")) for k in (1, 2, 3)}
