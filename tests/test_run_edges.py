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


# ------------------------------------------------- survivors of `make mutate` (docs/mutation.md)
def test_run_of_something_else_says_what_it_got_under_the_run_key():
    with pytest.raises(InputTypeError) as info:
        run("scenarios/paper_case2.yaml")
    assert info.value.key == "run"
    assert str(info.value) == "run: expected a Scenario (blf_pin.load_scenario(path)), got str"


def test_a_torque_that_overflows_on_one_joint_names_that_joint():
    # K2 = 1.7e308 on joint 2 with |e2(0)| = 2 rad/s: K2 e2 overflows on joint 2 only at step 0,
    # while tau_1, q and q' stay finite: the first bad value is joint 2's (the row's other
    # entries are finite, so naming joint 1 would be wrong)
    s = _case2(**{"controller.K2": [20.0, 1.7e308], "initial.dq": [0.0, 2.0], "duration": 0.05})
    r = run(s)
    assert isinstance(r.failure, SimulationError)
    assert np.isfinite(r.tau[0, 0]) and not np.isfinite(r.tau[0, 1])
    assert np.isfinite(r.q[0]).all() and np.isfinite(r.dq[0]).all()
    assert "(step 0), joint joint2" in str(r.failure) and r.failure.step == 0


class _Recording:
    """A plant that delegates to another and keeps the q'' each step returns (for the lumped f);
    everything else (model, disturbance_torque) is the wrapped plant's."""

    def __init__(self, plant):
        self.plant, self.ddq = plant, []

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def reset(self, q0, dq0):
        self.plant.reset(q0, dq0)

    @property
    def q(self):
        return self.plant.q

    @property
    def dq(self):
        return self.plant.dq

    def step(self, t, tau):
        ddq = self.plant.step(t, tau)
        self.ddq.append(np.array(ddq, dtype=float))
        return ddq


def _nominal_f(r, ddq):
    """f = M0(q) q'' + C0(q, q') q' + G0(q) - tau of the nominal arm, in closed form
    (tests/reference_law.py), at every logged row."""
    from reference_law import arm_terms

    out = []
    for q, dq, a, tau in zip(r.q, r.dq, ddq, r.tau):
        (m11, m12, m22), (c11, c12, c21, c22), (g1, g2) = arm_terms(*q, *dq)
        out.append([m11 * a[0] + m12 * a[1] + c11 * dq[0] + c12 * dq[1] + g1 - tau[0],
                    m12 * a[0] + m22 * a[1] + c21 * dq[0] + c22 * dq[1] + g2 - tau[1]])
    return np.array(out)


@pytest.mark.parametrize("sensing", [None, {"noise": {"q": 1e-4, "dq": 1e-3}, "seed": 4}], ids=["exact", "sensed"])
def test_a_plant_on_another_model_logs_the_lumped_f_of_the_nominal_model(sensing):
    # paper_case2_mismatch: the plant is a heavier arm with a payload and friction, on a model
    # of its own; its disturbance_torque() knows only the friction. The logged f must be the
    # lumped f of the nominal model at the true state (module docstring of blf_pin.simulate),
    # which carries the mismatch; with sensing too (the controller's terms are at the measured
    # state there, so f comes from the nominal inverse dynamics at the true one)
    from blf_pin import Controller, simulate
    from blf_pin.scenario import scenario_from_dict

    data = read_scenario(SCENARIOS / "paper_case2_mismatch.yaml")
    data.update(duration=0.3, sensing=sensing)
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    plant = _Recording(s.make_plant())
    assert plant.model is not s.robot
    r = simulate(plant, Controller.from_scenario(s), q0=s.q0, dq0=s.dq0, duration=s.duration,
                 sensing=s.make_sensing())
    assert r.completed and len(plant.ddq) == r.steps
    expected = _nominal_f(r, plant.ddq)
    # closed form against Pinocchio: rounding of O(10 N m) terms
    np.testing.assert_allclose(r.f, expected, rtol=0, atol=1e-10)
    # the mismatch is what f carries: far from the friction alone (what the plant's own
    # disturbance_torque() would give: the mismatch scenario has no formula disturbance)
    friction = np.array([plant.extra_torque(q, dq) for q, dq in zip(r.q, r.dq)])
    assert np.abs(expected - friction).max() > 0.1


def _sensed_case2(**changes):
    # joint 1's bound widened to k_c = 0.7 (k_q ~ 0.56-0.61) while joint 2 keeps k_q(0) = 0.1:
    # the joint that leaves is the one with the largest |e1| / k_q, not the largest |e1| k_q
    data = read_scenario(SCENARIOS / "paper_case2.yaml")
    data["constraint"]["k_c"]["offset"] = [0.7, 0.24]
    for key, value in changes.items():
        data[key] = value
    return scenario_from_dict(data, base_dir=SCENARIOS)


def test_a_measured_error_past_the_bound_says_when_where_and_by_how_much():
    s = _sensed_case2(duration=1.0, sensing={"noise": {"q": 0.01}, "seed": 3})
    r = run(s)
    failure = r.failure
    assert type(failure) is SimulationError
    k = r.steps - 1
    assert failure.step == k and failure.t == pytest.approx(k * s.dt, abs=1e-15)
    # the true error is inside on both joints at that step; only the measured one left
    assert (np.abs(r.e1[k]) / r.kq[k]).max() < 1.0
    message = str(failure)
    head = f"at t = {k * s.dt:.6g} s (step {k}) the measured error of joint joint2 left the bound (|e1| = "
    assert message.startswith(head), message
    tail = (f" >= k_q = {r.kq[k, 1]:.6g} as measured, {abs(r.e1[k, 1]):.6g} true): the barrier is not "
            "defined there; the sensing noise or delay is too large for this bound")
    assert message.endswith(tail), message
    measured = float(message[len(head):-len(tail)])
    # it left: |e1| >= k_q as measured, and by at most 6 sigma of the noise (0.01 rad)
    assert r.kq[k, 1] <= measured <= abs(r.e1[k, 1]) + 0.06


def test_a_true_breach_under_sensing_is_a_breach_not_a_sensing_failure():
    # the quadratic law on the diverging loop (dt = 10 ms) crosses the bound gradually; with
    # 1 nrad of noise the measured and true errors leave together: that is a breach of the true
    # state, recorded as such (stop_on_breach=False: the law does not enforce the bound)
    s = _case2(dt=0.01, duration=0.3, sensing={"noise": {"q": 1e-9}, "seed": 1})
    r = run(s, barrier="quadratic", stop_on_breach=False)
    breach = r.first_breach
    assert isinstance(breach, ConstraintBreach)
    assert r.failure is None or "measured error" not in str(r.failure)  # (it may diverge later)
    k = breach.step
    ratio = np.abs(r.e1[k]) / r.kq[k]
    assert 1.0 <= ratio.max() < 2.0 ** 0.5  # a first crossing: u^2 in [1, 2)
    assert (np.abs(r.e1[:k]) / r.kq[:k]).max() < 1.0


@pytest.mark.parametrize(("torque", "side", "limit"), [(-0.8, "lower", -0.6), (3.0, "upper", 0.3)])
def test_a_breach_of_an_asymmetric_limit_names_the_side_and_its_value(torque, side, limit):
    # scenarios/joint_limits_2link.yaml with 1 N m on joint 2 and a constant load on it that
    # pushes it out through one limit or the other ([-0.6, 0.3] rad in the file)
    from blf_pin.scenario import scenario_from_dict

    data = read_scenario(SCENARIOS / "joint_limits_2link.yaml")
    data.update(duration=3.0, actuators={"effort": [9.5, 1.0], "saturation": "clip"})
    data["disturbance"]["torque"] = [1.5, torque]
    r = run(scenario_from_dict(data, base_dir=SCENARIOS))
    breach = r.failure
    assert isinstance(breach, ConstraintBreach) and breach.joint == "joint2"
    k = breach.step
    crossed, q, value = breach.limit
    assert crossed == side and value == pytest.approx(limit, abs=1e-12)
    assert q == pytest.approx(r.q[k, 1], abs=1e-15)
    assert (q >= value) if side == "upper" else (q <= value)


@pytest.mark.parametrize("dtype", [np.float32, np.int64])
def test_the_controllers_step_takes_arrays_of_other_dtypes_as_their_values(dtype):
    # an ndarray of the right shape but another dtype is converted, not used as it is: the
    # torque equals the one at the same values in float64 (exactly: the conversion is exact)
    from blf_pin import Controller

    # (joint 2's k_c widened to 0.5 + 0.05 sin t: q = 0 is inside its bound at t = 0, x_d = (0, 0.14))
    s = _case2(duration=0.05, **{"constraint.k_c.offset": [0.24, 0.5]})
    q = np.array([-0.08, 0.05]).astype(dtype) if dtype is np.float32 else np.array([0, 0], dtype=dtype)
    dq = np.array([0.5, -0.25]).astype(dtype) if dtype is np.float32 else np.array([1, -1], dtype=dtype)
    taus = []
    for qq, vv in ((q, dq), (q.astype(float), dq.astype(float))):
        ctrl = Controller.from_scenario(s)
        ctrl.reset(s.q0, s.dq0)
        taus.append(ctrl.step(0.0, qq, vv).copy())
        assert ctrl.last.e1.dtype == np.float64
    assert np.isfinite(taus[0]).all()
    np.testing.assert_array_equal(taus[0], taus[1])


def test_the_anti_windup_state_in_last_is_the_exact_hold_of_its_ode():
    # paper case 3 clipped at 15 N m with the auxiliary compensation (K_xi = 20 1/s): after each
    # step, last.xi is xi at the next step of xi' = -K_xi xi + M0(q_k)^-1 (tau_k - tau_cmd_k),
    # solved exactly over the hold (docs/saturation.md), with M0 in closed form (tests/reference.py)
    from reference import closed_form_M

    from blf_pin import Controller, PinocchioPlant

    data = read_scenario(SCENARIOS / "paper_case3_saturated.yaml")
    data.update(duration=0.3, actuators={"effort": 15.0, "saturation": "clip", "compensation": "auxiliary",
                                         "K_xi": 20.0})
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    ctrl, plant = Controller.from_scenario(s), PinocchioPlant(s.robot, s.dt, s.disturbance)
    plant.reset(s.q0, s.dq0)
    ctrl.reset(plant.q, plant.dq)
    decay = np.exp(-20.0 * s.dt)
    xi = np.zeros(2)
    saturated = 0
    for k in range(300):
        q = plant.q.copy()
        tau = ctrl.step(k * s.dt, q, plant.dq).copy()
        delta = tau - ctrl.last.tau_cmd
        saturated += bool(np.any(delta != 0.0))
        xi = decay * xi + (1.0 - decay) / 20.0 * np.linalg.solve(closed_form_M(q), delta)
        # the closed-form M0 against Pinocchio's, and the order of operations: rounding
        np.testing.assert_allclose(ctrl.last.xi, xi, rtol=1e-12, atol=1e-15)
        plant.step(k * s.dt, tau)
    assert saturated > 10 and np.abs(xi).max() > 1e-3  # the clip was active: xi is not trivially 0


def test_simulate_refuses_what_it_cannot_run_by_name():
    # each refusal of simulate(), word for word: the argument (key), what was expected, the value
    from blf_pin import Controller, ModelError, PinocchioPlant, simulate

    s = _case2(duration=0.05)
    ctrl, law = Controller.from_scenario(s), s.make_controller()
    plant = PinocchioPlant(s.robot, s.dt, s.disturbance)
    renamed = _Recording(plant)
    renamed.joint_names = ("a", "b")

    class NoDt:
        def reset(self, q0, dq0): ...

        def step(self, t, tau): ...

    def call(**changes):
        args = dict(plant=plant, controller=ctrl, q0=s.q0, dq0=s.dq0, duration=0.05)
        args.update(changes)
        return simulate(args.pop("plant"), args.pop("controller"), **args)

    cases = [
        (dict(controller=None), InputTypeError,
         "controller: expected a Controller (blf_pin.Controller.from_scenario(scenario)), got NoneType"),
        (dict(controller=law), InputTypeError,
         "controller: expected a Controller (blf_pin.Controller.from_scenario(scenario)), got BLFController"),
        (dict(plant=None), InputTypeError, "plant: expected a plant (reset, step, q, dq, dt: blf_pin.Plant), got NoneType"),
        (dict(plant=NoDt()), InputTypeError, "plant: expected a plant (reset, step, q, dq, dt: blf_pin.Plant), got NoDt"),
        (dict(q0=[0.0, 0.0, 0.0]), ScenarioError, "q0: expected 2 values (one per joint), got shape (3,)"),
        (dict(dq0=[0.0, np.inf]), ScenarioError, "dq0: must be finite, got inf (entry 1)"),
        (dict(dq0=[0.0, 0.0, 0.0]), ScenarioError, "dq0: expected 2 values (one per joint), got shape (3,)"),
        (dict(q0=[-0.08, 0.05], dq0=[-1.0, 0.0]), None, None),  # q0, dq0 may be negative
        (dict(duration=0.0), ScenarioError, "duration: must be > 0, got 0.0"),
        (dict(duration=0.0005), ScenarioError, "dt: must not exceed duration = 0.0005 s, got 0.001"),
        (dict(duration=1e8), ScenarioError, "duration: duration / dt = 1e+11 steps is more than any run can log"),
        (dict(duration=0.0105), ScenarioError, "dt: duration = 0.0105 s is not a whole number of steps of 0.001 s"),
        (dict(duration=0.01 * (1 + 1e-8)), ScenarioError,
         "dt: duration = 0.01 s is not a whole number of steps of 0.001 s"),
        (dict(duration=0.01 * (1 + 1e-12)), None, None),  # a whole number of steps to rounding (q0 < 0 too)
        (dict(callbacks="cb"), InputTypeError, "callbacks: expected a sequence of callables cb(step, t, q, x_d, e1, k_q)"),
        (dict(callbacks=[print, 42]), InputTypeError,
         "callbacks: expected a sequence of callables cb(step, t, q, x_d, e1, k_q)"),
        (dict(sensing=object()), InputTypeError, "sensing: expected a Sensing (reset, measure), got object"),
        (dict(sensing=NoDt()), InputTypeError, "sensing: expected a Sensing (reset, measure), got NoDt"),  # no measure
        (dict(plant=PinocchioPlant(s.robot, 0.002, s.disturbance)), ModelError,
         "simulate: the plant's dt = 0.002 s differs from the controller's dt = 0.001 s"),
        (dict(plant=renamed), ModelError,
         "simulate: the plant's joints (a, b) differ from the controller's model (joint1, joint2)"),
    ]
    for changes, error, message in cases:
        if error is None:
            r = call(**changes)
            assert r.steps >= 1, changes
            continue
        with pytest.raises(error) as info:
            call(**changes)
        assert type(info.value) is error and str(info.value) == message, (changes, str(info.value))


def test_the_controller_refuses_parts_that_do_not_fit_by_name():
    # Controller(...)'s refusals word for word: each part's kind, then each size against the model's
    from blf_pin import Bound, Controller, ModelError, Sinusoid

    s = _case2(duration=0.05)
    law, ref, bound, dt = s.make_controller(), s.reference, s.bound, s.dt
    names = f"the model {s.robot.name!r} has 2 (joint1, joint2)"

    class Mute:  # an observer without advance
        def reset(self, terms, dq0): ...

        def estimate(self, terms, dq): ...

    cases = [
        ((None, law, ref, bound, dt), InputTypeError, "Controller.model: expected a RobotModel, got NoneType"),
        ((s.robot, "law", ref, bound, dt), InputTypeError, "Controller.law: expected a BLFController, got str"),
        ((s.robot, law, 0.1, bound, dt), InputTypeError, "Controller.reference: expected a Sinusoid, got float"),
        ((s.robot, law, ref, None, dt), InputTypeError, "Controller.bound: expected a Bound, got NoneType"),
        ((s.robot, law, ref, bound, dt, Mute()), InputTypeError,
         "Controller.observer: expected an observer (reset, estimate, advance), got Mute"),
        ((s.robot, law, ref, bound, "1ms"), InputTypeError, "Controller.dt: expected a number, got '1ms'"),
        ((s.robot, law, ref, bound, -0.001), ScenarioError, "Controller.dt: must be > 0, got -0.001"),
        ((s.robot, BLFController([1.0] * 3, [20.0] * 3), ref, bound, dt), ModelError,
         f"Controller: law k1 has 3 joints, {names}"),
        ((s.robot, law, Sinusoid(0.0, [0.1] * 3, 1.0, 0.0), bound, dt), ModelError,
         f"Controller: reference has 3 joints, {names}"),
        ((s.robot, law, ref, Bound(Sinusoid.constant(0.3, 3), 0.1, 0.0), dt), ModelError,
         f"Controller: bound k_c has 3 joints, {names}"),
        ((s.robot, law, ref, bound, dt, NonlinearObserver([20.0] * 3)), ModelError,
         f"Controller: observer kf has 3 joints, {names}"),
    ]
    for args, error, message in cases:
        with pytest.raises(error) as info:
            Controller(*args)
        assert type(info.value) is error and str(info.value) == message, (message, str(info.value))
    ctrl = Controller(s.robot, law, ref, bound, 0.001, NonlinearObserver([20.0, 20.0]))  # all parts fit
    assert ctrl.dt == 0.001 and ctrl.n == 2 and ctrl.joint_names == ("joint1", "joint2")


def test_the_plant_refuses_what_it_cannot_use_by_name():
    from blf_pin import Disturbance, ModelError, PinocchioPlant, Sinusoid

    s = _case2(duration=0.05)
    three = Sinusoid.constant(np.ones(3))
    cases = [
        (lambda: PinocchioPlant(s.robot, 0.0), ScenarioError, "PinocchioPlant.dt: must be > 0, got 0.0"),
        (lambda: PinocchioPlant(s.robot, 1e-3, extra_torque=3.0), ModelError,
         "PinocchioPlant: extra_torque = 3.0 must be a function (q, dq) -> torque"),
        *((lambda name=name: PinocchioPlant(s.robot, 1e-3, Disturbance(**{name: three})), ModelError,
           f"PinocchioPlant: disturbance {name} has 3 joints, the model 2") for name in ("M0", "C0", "torque")),
        (lambda: PinocchioPlant(s.robot, 1e-3).step(0.0, np.zeros(2)), ModelError,
         "PinocchioPlant.step: call reset(q0, dq0) first"),
    ]
    plant = PinocchioPlant(s.robot, 1e-3, s.disturbance)
    cases += [
        (lambda: plant.reset(np.zeros(3), np.zeros(2)), ModelError,
         "PinocchioPlant.reset: q0 has shape (3,), the model has 2 joints"),
        (lambda: plant.reset(np.zeros(2), [0.0]), ModelError,
         "PinocchioPlant.reset: dq0 has shape (1,), the model has 2 joints"),
        (lambda: (plant.reset(s.q0, s.dq0), plant.step(np.nan, np.zeros(2))), ModelError,
         "PinocchioPlant.step: t = nan s is not finite"),
        (lambda: plant.step(0.0, np.zeros(1)), ModelError, "PinocchioPlant.step: tau has shape (1,), the model has 2 joints"),
        (lambda: plant.step(0.0, [[0.0, 0.0]]), ModelError,
         "PinocchioPlant.step: tau has shape (1, 2), the model has 2 joints"),
    ]
    for make, error, message in cases:
        with pytest.raises(error) as info:
            make()
        assert type(info.value) is error and str(info.value) == message, (message, str(info.value))


def test_ctrl_c_in_the_first_plant_step_keeps_an_empty_result():
    # a KeyboardInterrupt before any step was completed (here from the plant's first step):
    # Interrupted at t = 0 and a result of no rows, not a TypeError from the bookkeeping
    from blf_pin import Controller, PinocchioPlant, simulate

    s = _case2(duration=0.05)

    class Stopped(_Recording):
        def step(self, t, tau):
            raise KeyboardInterrupt

    r = simulate(Stopped(PinocchioPlant(s.robot, s.dt, s.disturbance)), Controller.from_scenario(s), q0=s.q0,
                 dq0=s.dq0, duration=s.duration)
    assert isinstance(r.failure, Interrupted) and r.failure.t == 0.0
    assert r.steps == 0 and r.q.shape == (0, 2)


def test_callbacks_see_each_steps_reference_and_bound():
    # cb(step, t, q, x_d, e1, k_q): x_d = 0.14 (sin t, cos t) and k_q = k_c - X1 =
    # (0.1 + 0.05 cos t, 0.1 + 0.05 sin t) of paper_case2.yaml, written out here (rounding of sin)
    s = _case2(duration=0.05)
    seen = []
    r = run(s, callbacks=[lambda k, t, q, xd, e1, kq: seen.append((t, xd.copy(), kq.copy()))])
    assert len(seen) == r.steps
    for t, xd, kq in seen:
        np.testing.assert_allclose(xd, [0.14 * np.sin(t), 0.14 * np.cos(t)], rtol=0, atol=1e-15)
        np.testing.assert_allclose(kq, [0.1 + 0.05 * np.cos(t), 0.1 + 0.05 * np.sin(t)], rtol=0, atol=1e-15)


def test_a_torque_that_stops_being_finite_at_the_last_step_is_found_there():
    # the last step's torque is checked on its own (no later q would show it): a plant whose
    # joint 2 velocity jumps to 1e200 rad/s (finite) after its first step makes C0 q' q' and so
    # tau_1 overflow at the last step of a one-step run while q_1 stays inside the bound
    from blf_pin import Controller, PinocchioPlant, simulate

    s = _case2(duration=0.001)

    class Kicked(_Recording):
        @property
        def dq(self):
            return self.plant.dq + (np.array([0.0, 1e200]) if self.ddq else 0.0)

    r = simulate(Kicked(PinocchioPlant(s.robot, s.dt, s.disturbance)), Controller.from_scenario(s), q0=s.q0,
                 dq0=s.dq0, duration=s.duration)
    assert type(r.failure) is SimulationError and r.steps == 2
    assert np.isfinite(r.q).all() and np.isfinite(r.tau[0]).all() and not np.isfinite(r.tau[1]).all()
    joint = r.joint_names[int(np.argmin(np.isfinite(r.tau[1])))]
    assert r.failure.step == 1 and r.failure.t == pytest.approx(0.001, abs=1e-15)
    assert str(r.failure) == f"a value stopped being finite at t = 0.001 s (step 1), joint {joint}"


def test_the_controllers_reset_refuses_what_it_cannot_use_by_name():
    from blf_pin import Controller, ModelError

    s = _case2(duration=0.05)
    ctrl = Controller.from_scenario(s)
    cases = [
        ((np.zeros(3), s.dq0), ModelError, "Controller.reset: q0 has shape (3,), expected (2,) for joints joint1, joint2"),
        ((s.q0, [0.0]), ModelError, "Controller.reset: dq0 has shape (1,), expected (2,) for joints joint1, joint2"),
        (("here", s.dq0), ModelError, "Controller.reset: q0 = 'here' is not an array of 2 numbers"),
        ((s.q0, [0.0, np.nan]), SimulationError, "Controller.reset: dq of joint joint2 is nan at t = 0 s"),
        (([np.inf, 0.0], s.dq0), SimulationError, "Controller.reset: q of joint joint1 is inf at t = 0 s"),
    ]
    for args, error, message in cases:
        with pytest.raises(error) as info:
            ctrl.reset(*args)
        assert type(info.value) is error and str(info.value) == message, (message, str(info.value))
        if error is SimulationError:
            assert info.value.t == 0.0 and info.value.step == 0
    ctrl.reset([-0.08, 0.05], [0, 0])  # lists (of ints too) are taken as arrays
    assert np.isfinite(ctrl.step(0.0, s.q0, s.dq0)).all()
