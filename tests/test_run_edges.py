"""`run` at its edges, in process: runs that stop being finite name their first bad step and
joint, a breach stops an enforcing barrier unless asked otherwise, callbacks see every step,
and the observers' errors name their class (issue 14's mutation testing found these untested).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import SCENARIOS
from reference_law import read_scenario

from blf_pin import (
    ConstraintBreach,
    InputTypeError,
    Interrupted,
    NonlinearObserver,
    ScenarioError,
    SimulationError,
    run,
)
from blf_pin.observer import MomentumObserver
from blf_pin.scenario import scenario_from_dict


def _case2(**changes):
    data = read_scenario(SCENARIOS / "paper_case2.yaml")
    for key, value in changes.items():
        target = data
        *parents, last = key.split(".")
        for k in parents:
            target = target.setdefault(k, {})
        target[last] = value
    return scenario_from_dict(data, base_dir=SCENARIOS)


# Runs that stop being finite, each from a different cause: the gravity torque overflows at
# step 0 (tau is not finite while q and q' are), a huge initial velocity of joint 2, and the
# zero-order-hold loop diverging at dt = 10 ms (dt K2 / lambda_min(M0) = 10.7 > 2) without a
# barrier to stop it at its breach.
NOT_FINITE = {
    "gravity_1e308": (dict(**{"robot.gravity": [0.0, -1e308, 0.0], "duration": 0.05}), {}),
    "dq2_1e200": (dict(**{"initial.dq": [0.0, 1e200], "duration": 0.05}), {}),
    "diverging": (dict(dt=0.01, duration=2.0), dict(barrier="quadratic", stop_on_breach=False)),
}


@pytest.mark.parametrize("case", list(NOT_FINITE))
def test_a_run_that_stops_being_finite_names_its_first_bad_step_and_joint(case):
    changes, options = NOT_FINITE[case]
    s = _case2(**changes)
    r = run(s, **options)
    assert isinstance(r.failure, SimulationError) and not r.completed
    finite = np.isfinite(r.tau) & np.isfinite(r.q) & np.isfinite(r.dq)
    bad = int(np.argmin(finite.all(axis=1)))
    assert not finite[bad].all() and finite[:bad].all()
    joint = r.joint_names[int(np.argmin(finite[bad]))]
    message = str(r.failure)
    assert r.failure.step == bad and r.failure.t == pytest.approx(bad * s.dt, abs=1e-15)
    assert f"t = {bad * s.dt:.6g} s (step {bad}), joint {joint}" in message, message
    assert bad <= r.steps - 1 <= bad + 1  # found at that step or the next (through q)
    if case == "gravity_1e308":  # tau overflows at step 0 while q and q' are still finite
        assert bad == 0 and np.isfinite(r.q[0]).all() and np.isfinite(r.dq[0]).all()


def test_a_breach_stops_an_enforcing_barrier_unless_asked_to_go_on():
    # improved_log on the diverging loop breaches at t = 0.02 s: run stops there by default,
    # keeping every step up to it; with stop_on_breach=False it records the breach and goes on.
    s = _case2(dt=0.01, duration=2.0)
    r = run(s)
    assert isinstance(r.failure, ConstraintBreach)
    assert r.failure.step == r.steps - 1 and r.failure.t == pytest.approx(0.02)
    assert r.name == s.name == "paper_case2"
    on = run(s, stop_on_breach=False)
    assert on.first_breach is not None and on.first_breach.step == r.failure.step
    assert on.steps > r.steps


def test_callbacks_see_every_step():
    s = _case2(duration=0.05)
    seen = []
    r = run(s, callbacks=[lambda k, t, q, xd, e1, kq: seen.append((k, t, q.copy(), e1.copy()))])
    assert [k for k, *_ in seen] == list(range(r.steps))
    np.testing.assert_array_equal([t for _, t, *_ in seen], r.t)
    np.testing.assert_array_equal([q for *_, q, _ in seen], r.q)
    np.testing.assert_array_equal([e for *_, e in seen], r.e1)


def test_run_of_something_else_names_what_it_expects():
    with pytest.raises(InputTypeError, match="expected a Scenario"):
        run("scenarios/paper_case2.yaml")


@pytest.mark.parametrize("cls", [NonlinearObserver, MomentumObserver])
def test_an_observer_gain_that_is_not_positive_is_refused_by_name(cls):
    with pytest.raises(ScenarioError, match=f"{cls.__name__}.kf"):
        cls(np.array([20.0, -1.0]))


def test_the_result_carries_the_runs_constants():
    # what metrics and figures read from the result: dt (the effort integral), the bound's
    # centre and X1 (the tracking figure's c +- k_c), the URDF's effort limits (tau / effort)
    import xml.etree.ElementTree as ET

    s = _case2(duration=0.05)
    r = run(s)
    assert r.dt == s.dt and r.name == "paper_case2"
    np.testing.assert_array_equal(r.center, [0.0, 0.0])
    np.testing.assert_array_equal(r.X1, [0.14, 0.14])
    tree = ET.parse(SCENARIOS.parent / "urdf" / "two_link.urdf")
    efforts = {j.get("name"): float(j.find("limit").get("effort")) for j in tree.iter("joint")
               if j.find("limit") is not None}
    np.testing.assert_array_equal(r.effort, [efforts[name] for name in r.joint_names])
    m = r.metrics()
    assert m["joints"][0]["tau_squared_integral"] == pytest.approx(np.sum(r.tau[:-1, 0] ** 2) * 0.001, rel=1e-12)


def test_simulate_defaults_and_a_barrier_that_does_not_enforce():
    # simulate() (the lower-level API) stops at a breach by default and names nothing; the
    # quadratic law never stops at a breach, whatever stop_on_breach says (it does not enforce
    # the bound): it records the first and runs on
    from blf_pin import Controller, PinocchioPlant, simulate

    s = _case2(dt=0.01, duration=0.3)
    r = simulate(PinocchioPlant(s.robot, s.dt, s.disturbance), Controller.from_scenario(s), q0=s.q0, dq0=s.dq0,
                 duration=s.duration)
    assert isinstance(r.failure, ConstraintBreach) and r.name == ""
    quad = run(s, barrier="quadratic")
    assert quad.first_breach is not None and not isinstance(quad.failure, ConstraintBreach)
    assert quad.steps > quad.first_breach.step + 1


@pytest.mark.parametrize("case", list(NOT_FINITE))
def test_a_run_that_stops_being_finite_warns_nothing(case):
    # overflow and invalid operations inside the loop are expected there and reported as one
    # SimulationError: no numpy RuntimeWarning escapes
    import warnings

    changes, options = NOT_FINITE[case]
    s = _case2(**changes)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = run(s, **options)
    assert isinstance(r.failure, SimulationError)


def test_ctrl_c_during_a_run_keeps_every_step_up_to_it():
    # a KeyboardInterrupt from inside the loop (here from a callback at step 10) ends the run
    # with Interrupted(t, step) and keeps steps 0..10; callbacks are closed either way
    s = _case2(duration=0.05)
    closed = []

    class Stop:
        def __call__(self, k, t, q, xd, e1, kq):
            if k == 10:
                raise KeyboardInterrupt

        def close(self):
            closed.append(True)

    r = run(s, callbacks=[Stop()])
    assert isinstance(r.failure, Interrupted)
    assert r.failure.step == 10 and r.failure.t == pytest.approx(0.01) and "t = 0.01 s (step 10)" in str(r.failure)
    assert r.steps == 11 and np.isfinite(r.q).all() and closed == [True]
    assert 0.0 < r.wall_time_s < 60.0


def test_a_breach_names_the_joint_and_by_how_much():
    s = _case2(dt=0.01, duration=2.0)
    r = run(s)
    k = r.failure.step
    ratio = np.abs(r.e1[k]) / r.kq[k]
    j = int(np.argmax(ratio))
    assert ratio[j] >= 1.0 and r.failure.joint == r.joint_names[j] == "joint2"  # joint 1 is inside (0.48)
    assert r.failure.e1 == pytest.approx(r.e1[k, j], rel=1e-12) and r.failure.k_q == pytest.approx(r.kq[k, j])
