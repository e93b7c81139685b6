"""Shared fixtures."""

from __future__ import annotations

import os

import pytest

# The suite pins the numpy path's results bit for bit (and compares runs of this process with
# CLI subprocesses, which inherit this): it runs that path unless BLF_PIN_FAST=1 is given.
# tests/test_fast.py runs the compiled path (blf_pin.fast) against it, always.
os.environ.setdefault("BLF_PIN_FAST", "0")
from reference import SCENARIOS, TWO_LINK

# The first seconds of the paper's cases: the transient, where |e1|/k_q, e2, tau, the
# observer's error and RK4's local errors are all largest (tests/test_reference_law.py).
TRANSIENT = 2.0  # [s]


def pytest_collection_modifyitems(config, items):
    """`make test` runs the suite on 2 pytest-xdist workers (--dist loadgroup): the tests that
    time the wall clock or a signal's latency (marked serial) share one group, so no two of
    them run at once and each has a core beside at most one other test."""
    for item in items:
        if item.get_closest_marker("serial") is not None:
            item.add_marker(pytest.mark.xdist_group("serial"))


@pytest.fixture(scope="session")
def two_link():
    from blf_pin.model import RobotModel

    return RobotModel.from_urdf(TWO_LINK)


@pytest.fixture(scope="session")
def paper_results():
    """The three paper cases, simulated once per test session."""
    from blf_pin import load_scenario, run

    return {k: run(load_scenario(SCENARIOS / f"paper_case{k}.yaml")) for k in (1, 2, 3)}


class _Transients(dict):
    """case -> (scenario mapping, result of its first TRANSIENT seconds), run when first asked for."""

    def __missing__(self, case: int):
        from reference_law import read_scenario

        from blf_pin import run
        from blf_pin.scenario import scenario_from_dict

        data = read_scenario(SCENARIOS / f"paper_case{case}.yaml")
        data["duration"] = TRANSIENT
        self[case] = data, run(scenario_from_dict(data, base_dir=SCENARIOS))
        return self[case]


def _per_test_under_mutation(fixture_name: str, config) -> str:
    """mutmut (make mutate) runs a mutant against the tests that called the mutated function,
    as recorded once per test: a fixture shared by the session would be recorded against the
    first test that uses it only. So under mutmut each test computes its own."""
    return "function" if os.environ.get("MUTANT_UNDER_TEST") else "session"


@pytest.fixture(scope=_per_test_under_mutation)
def paper_transients():
    """The three paper cases' first TRANSIENT seconds, as (scenario mapping, result), each case
    run when a test first asks for it: cheap enough to run again for each mutant."""
    return _Transients()
