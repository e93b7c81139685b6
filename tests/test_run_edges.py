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
    BLFController,
    ConstraintBreach,
    InputTypeError,
    Interrupted,
    NonlinearObserver,
    ScenarioError,
    SimulationError,
    run,
)
from blf_pin.barrier import make_barrier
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


@pytest.mark.parametrize(("make", "error", "message"), [
    (lambda: NonlinearObserver(np.array([20.0, -1.0])), ScenarioError,
     "NonlinearObserver.kf: must be finite and > 0, got -1.0 (entry 1)"),
    (lambda: MomentumObserver(np.array([20.0, -1.0])), ScenarioError,
     "MomentumObserver.kf: must be finite and > 0, got -1.0 (entry 1)"),
    (lambda: BLFController([-1.0, 1.0], [20.0, 20.0]), ScenarioError,
     "BLFController.k1: must be finite and > 0, got -1.0 (entry 0)"),
    (lambda: BLFController([1.0, 1.0], [20.0, "x"]), InputTypeError, "BLFController.K2: expected numbers, got "),
    (lambda: BLFController([1.0, 1.0], [20.0, 20.0], barrier="log"), InputTypeError,
     "BLFController.barrier: expected a Barrier (e.g. blf_pin.make_barrier('improved_log')), got str"),
    (lambda: make_barrier("nope"), ScenarioError,
     "barrier: unknown barrier 'nope'; known: improved_log, log, tan, quadratic"),
    (lambda: make_barrier(3), InputTypeError, "barrier: unknown barrier 3; known: improved_log, log, tan, quadratic"),
    (lambda: make_barrier(["x"]), InputTypeError, "barrier: unknown barrier ['x']; known: "),
], ids=["nonlinear_kf", "momentum_kf", "k1", "K2", "barrier_object", "barrier_name", "barrier_int", "barrier_list"])
def test_wrong_parts_are_refused_naming_the_argument(make, error, message):
    with pytest.raises(error) as info:
        make()
    assert type(info.value) is error and str(info.value).startswith(message), str(info.value)


def test_eq33_for_many_runs_at_once_is_eq33_of_each():
    # BLFController.torque_into takes (B, n) buffers and (B, n, n) mass matrices (DESIGN.md
    # section 8): each row must be the single-run torque at its own state
    from blf_pin.controller import LawBuffers

    s = _case2(duration=0.05)
    ctrl, model = s.make_controller(), s.robot
    rng = np.random.default_rng(3)
    B = 4
    rows = []
    for _ in range(B):
        q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1, 1, 2)
        v = ctrl.virtual(q, dq, q + rng.uniform(-0.05, 0.05, 2), rng.normal(size=2), rng.normal(size=2),
                         np.array([0.1, 0.12]), np.array([0.05, -0.02]), np.array([0.01, 0.03]))
        terms = model.dynamics_terms(q, dq, coriolis=False)
        fhat = rng.normal(size=2)
        rows.append((v, terms.M.copy(), terms.nle.copy(), fhat, ctrl.torque_from_terms(terms.M, terms.nle, v, fhat)))
        u2 = ((v.e1 / np.array([0.1, 0.12])) ** 2).max()
        assert v.u2max == pytest.approx(u2, rel=1e-15)
    out = LawBuffers.full((B, 2))
    assert all(a.shape == (B, 2) and np.isnan(a).all() for a in out)
    for i, (v, *_) in enumerate(rows):
        for name in ("e1", "de1", "alpha", "dalpha", "e2", "phi"):
            getattr(out, name)[i] = getattr(v, name)
    tau = ctrl.torque_into(out, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                           np.array([r[3] for r in rows]))
    np.testing.assert_allclose(tau, [r[4] for r in rows], rtol=0, atol=1e-12)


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


def test_the_controllers_step_refuses_what_it_cannot_use_by_name():
    from blf_pin import Controller, ModelError

    s = _case2(duration=0.05)
    ctrl = Controller.from_scenario(s)
    with pytest.raises(ModelError) as info:
        ctrl.step(0.0, s.q0, s.dq0)
    assert str(info.value) == "Controller.step: call reset(q0, dq0) first"
    ctrl.reset(s.q0, s.dq0)
    cases = [
        ((np.nan, s.q0, s.dq0), ModelError, "Controller.step: t = nan is not a finite time [s]"),
        ((0.0, np.zeros(3), s.dq0), ModelError,
         "Controller.step: q has shape (3,), expected (2,) for joints joint1, joint2"),
        ((0.0, s.q0, [0.0]), ModelError, "Controller.step: dq has shape (1,), expected (2,) for joints joint1, joint2"),
        ((0.0, s.q0, "still"), ModelError, "Controller.step: dq = 'still' is not an array of 2 numbers"),
        ((0.0, np.array([0.0, np.inf]), s.dq0), SimulationError, "Controller.step: q of joint joint2 is inf at t = 0 s"),
    ]
    for args, error, message in cases:
        with pytest.raises(error) as info:
            ctrl.step(*args)
        assert str(info.value) == message
    tau = ctrl.step(0.0, [float(x) for x in s.q0], list(s.dq0))  # lists are taken as arrays
    assert tau.shape == (2,) and np.isfinite(tau).all()


def test_the_controllers_last_values_by_name():
    from blf_pin import Controller

    s = _case2(duration=0.05)
    ctrl = Controller.from_scenario(s)
    ctrl.reset(s.q0, s.dq0)
    tau = ctrl.step(0.0, s.q0, s.dq0)
    last = ctrl.last
    d = last.as_dict()
    assert list(d) == list(last.NAMES)
    np.testing.assert_array_equal(d["tau"], tau)
    np.testing.assert_array_equal(d["e1"], s.q0 - s.reference.sample(np.array([0.0])).value[0])
    assert d["u2max"] == last.u2max == pytest.approx(0.81, rel=1e-12)  # joint 2: (0.09 / 0.1)^2
    d["tau"][0] = 1e9  # a copy
    assert last.tau[0] == tau[0]
    assert repr(last) == (f"StepValues(e1={last.e1!r}, kq={last.kq!r}, tau={last.tau!r}, u2max={last.u2max!r})")


@pytest.mark.parametrize("parts", [(), ("M0",), ("C0",), ("torque",), ("M0", "C0", "torque")])
def test_the_logged_disturbance_is_the_formula_at_each_step(parts):
    # f = M0(q) a(t) + C0(q, q') b(t) + d(t) at (t_k, q_k, q'_k), each part alone and together
    # (tests/reference_law.py's closed form), and 0 without any
    from reference_law import Setup, arm_terms

    data = read_scenario(SCENARIOS / "paper_case2.yaml")
    data["duration"] = 0.2
    dist = {"M0": data["disturbance"]["M0"], "C0": data["disturbance"]["C0"],
            "torque": {"offset": [0.5, -0.2], "amplitude": 0.1, "frequency": 3.0}}
    data["disturbance"] = {k: dist[k] for k in parts} if parts else None
    r = run(scenario_from_dict(data, base_dir=SCENARIOS))
    assert r.completed
    setup = Setup.read(dict(data, disturbance=data["disturbance"] or {}))
    expected = np.array([setup.disturbance(t, *arm_terms(*q, *dq)[:2], *dq) for t, q, dq in zip(r.t, r.q, r.dq)])
    np.testing.assert_allclose(r.f, expected, rtol=0, atol=1e-12)
    if not parts:
        assert np.all(r.f == 0.0)
