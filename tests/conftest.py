"""Shared fixtures."""

from __future__ import annotations

import os

import pytest

# The suite pins the numpy path's results bit for bit (and compares runs of this process with
# CLI subprocesses, which inherit this): it runs that path unless BLF_PIN_FAST=1 is given.
# tests/test_fast.py runs the compiled path (blf_pin.fast) against it, always.
os.environ.setdefault("BLF_PIN_FAST", "0")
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
