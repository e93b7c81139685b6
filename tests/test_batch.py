"""The batched simulator (blf_pin.batch): its Pinocchio calls, its agreement with single runs
(`blf-pin run` of the same resolved scenarios), and the sweep's batched engine."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from blf_pin.batch import batch_key, simulate_batch, unsupported
from blf_pin.exceptions import BlfWarning
from blf_pin.model import BatchDynamics, load_robot
from blf_pin.scenario import load_scenario
from blf_pin.study.batched import simulate_batched
from blf_pin.study.engine import Base, simulate_single
from blf_pin.study.table import metric_columns

PANDA = dict(example="panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
ROBOTS = [dict(urdf="urdf/two_link.urdf"), PANDA, dict(example="ur5")]


@pytest.fixture(scope="module")
def case2():
    return load_scenario("scenarios/paper_case2.yaml", {"duration": 1.5})


@pytest.mark.parametrize("robot", ROBOTS, ids=["two_link", "panda", "ur5"])
def test_coriolis_by_rnea_polarisation_equals_coriolis_matrix(robot):
    # C(q, v) b = (RNEA(q, v + b, 0) - RNEA(q, v - b, 0)) / 4 (DESIGN.md section 8) against
    # Pinocchio's computeCoriolisMatrix, at random states: equal to rounding (1e-13 of the scale)
    r = load_robot(**robot)
    rng = np.random.default_rng(4)
    q, v, b = rng.uniform(-2, 2, (12, r.n)), rng.normal(size=(12, r.n)), rng.normal(size=(12, r.n))
    got = BatchDynamics(r).coriolis_times(q, v, b)
    want = np.array([r.coriolis_matrix(q[i], v[i]) @ b[i] for i in range(12)])
    assert np.abs(got - want).max() <= 1e-13 * max(1.0, np.abs(want).max())
    assert np.abs(want).max() > 1e-3  # the test is not of zeros


@pytest.mark.parametrize("robot", ROBOTS[:2], ids=["two_link", "panda"])
def test_parallel_rnea_and_aba_equal_one_call_per_row(robot):
    r = load_robot(**robot)
    rng = np.random.default_rng(5)
    q, v, a = rng.uniform(-2, 2, (9, r.n)), rng.normal(size=(9, r.n)), rng.normal(size=(9, r.n))
    d = BatchDynamics(r)
    rnea, aba = d.rnea_into(q, v, a, np.empty_like(q)), d.aba_into(q, v, a, np.empty_like(q))
    for i in range(9):  # the same algorithm on the same numbers: 1e-12 allows a reordered sum
        np.testing.assert_allclose(rnea[i], r.inverse_dynamics(q[i], v[i], a[i]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(aba[i], r.forward_dynamics(q[i], v[i], a[i]), rtol=1e-12, atol=1e-12)


def _same_rows(single: dict, batched: dict) -> None:
    """Every metric column equal, floats to 1e-9 relative (the batch reorders sums and uses the
    RNEA polarisation for C0 b: ~1e-13 measured), None / booleans / texts exactly."""
    for column, a in single.items():
        if column == "wall_time_s":
            continue
        b = batched[column]
        assert type(a) is type(b), (column, a, b)  # plain floats: the table writes them with repr
        if isinstance(a, float):
            if math.isnan(a):
                assert math.isnan(b), column
            else:
                assert b == pytest.approx(a, rel=1e-9, abs=1e-300), column
        else:
            assert a == b, (column, a, b)


OVERRIDES = [
    {},
    {"initial.q": [0.05, 0.12], "disturbance.torque.offset": 0.8},
    {"initial.q": [-0.02, 0.07], "disturbance.torque.offset": -0.4, "controller.k1": 3.0},
    {"controller.K2": 2000.0},  # breaches the bound at step 2 (zero-order hold): stops there
    {"controller.K2": 35.0, "observer.kf": 30.0},
    # a torque of 1e200 N m: q'' overflows in the first step, q is NaN at step 1. (A run that
    # diverges over several steps, e.g. K2 = 1500 under the hold, reaches |q| ~ 1e12 first, where
    # any two orderings of the same sums differ: its metrics agree only to a few digits.)
    {"disturbance.torque.offset": 1e200},
]


def _runs(scenario, overrides, barrier=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        extra = {} if barrier is None else {"controller.barrier": barrier}
        return [(i, scenario.replace({**o, **extra})) for i, o in enumerate(overrides)]


def _compare(runs, transient=0.5):
    assert len({batch_key(s) for _, s in runs}) == 1  # one batch: runs end while the others go on
    base = Base(data={}, base_dir=".", file="t", transient=transient)
    single = dict(simulate_single(runs, base))
    batched = dict(simulate_batched(runs, base))
    assert set(single) == set(batched)
    for r in single:
        assert set(single[r]) == set(batched[r]) >= set(metric_columns(runs[0][1].n)) - {"warnings"}
        _same_rows(single[r], batched[r])
    return single


def test_batched_rows_equal_single_runs_case2_improved_log(case2):
    rows = _compare(_runs(case2, OVERRIDES))
    assert rows[3]["constraint_satisfied"] is False and rows[3]["breach_t"] == pytest.approx(0.002)
    assert rows[3]["steps"] == 3 and rows[3]["completed"] is False
    assert all(rows[i]["completed"] and rows[i]["constraint_satisfied"] for i in (0, 1, 2, 4))
    assert rows[5]["failure"] == "a value stopped being finite at t = 0.001 s (step 1), joint joint1"
    assert rows[5]["steps"] == 2 and rows[5]["max_abs_tau"] > 0 and rows[5]["rms_e2"] != rows[5]["rms_e2"]
    assert rows[1]["rms_f_minus_fhat_after_transient_1"] > 0  # the observer's error is part of it


def test_batched_rows_equal_single_runs_quadratic_with_breach_and_divergence(case2):
    # quadratic: a breach is recorded and the run goes on; q'0 = 1e100 stops at step 1
    overrides = [{}, {"disturbance.torque.offset": 100.0}, {"disturbance.torque.offset": 1e200},
                 {"initial.q": [0.05, 0.12]}]
    rows = _compare(_runs(case2, overrides, barrier="quadratic"))
    assert rows[1]["constraint_satisfied"] is False and rows[1]["completed"] is True
    assert rows[1]["breach_t"] is not None
    assert rows[2]["failure"].startswith("a value stopped being finite") and rows[2]["steps"] == 2
    assert rows[0]["completed"] and rows[3]["completed"]


def test_batched_rows_equal_single_runs_panda():
    s = load_scenario("scenarios/panda_tracking.yaml", {"duration": 0.4})
    _compare(_runs(s, [{}, {"disturbance.torque.offset": 2.0}, {"controller.k1": 5.0}]), transient=0.2)


def test_one_run_batch_is_the_same_functions(case2):
    # B = 1 through the batch equals the single run too (not a separate code path for B > 1)
    _compare(_runs(case2, OVERRIDES[1:2]))


def test_unsupported_runs_fall_back_to_single(case2):
    momentum = case2.replace({"observer.type": "momentum"})
    assert "momentum" in unsupported(momentum)
    with pytest.raises(ValueError, match="momentum"):
        simulate_batch([momentum])
    runs = [(0, momentum), (1, case2)]
    base = Base(data={}, base_dir=".", file="t", transient=0.5)
    got, want = dict(simulate_batched(runs, base)), dict(simulate_single(runs, base))
    _same_rows(want[0], got[0])
    _same_rows(want[1], got[1])


def test_batch_refuses_runs_that_do_not_share_a_key(case2):
    with pytest.raises(ValueError, match="share"):
        simulate_batch([case2, case2.replace(duration=1.0)])
