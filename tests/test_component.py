"""The controller component (blf_pin.Controller): a user's own loop reproduces `run` bit for
bit; `last` is a fixed read-only view; inputs are checked; the law allocates nothing."""

from __future__ import annotations

import time
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest
from reference import SCENARIOS

from blf_pin import BLFController, Controller, ModelError, PinocchioPlant, SimulationError, load_scenario, run
from blf_pin.barrier import Barrier, BarrierTerms
from blf_pin.controller import LawBuffers
from blf_pin.observer import NonlinearObserver


def _user_loop(scenario, plant_robot, steps):
    """A user's 1 kHz loop: the component, and an RK4 plant written here around
    RobotModel.forward_dynamics with the scenario's disturbance f = M0 a + C0 b + d.

    It is the same plant as blf-pin's, so it uses the same floating-point operations: stage
    times j dt/2, stage states y + h k, and y + (dt/6)(1, 2, 2, 1) @ (k1; k2; k3; k4).
    """
    dist, n, dt = scenario.disturbance, scenario.n, scenario.dt

    def qdd(j, q, v, tau):  # at t = j dt / 2
        t = j * (0.5 * dt)
        u = tau
        if dist.C0 is not None:
            u = u + plant_robot.coriolis_matrix(q, v) @ dist.C0(t)
        if dist.torque is not None:
            u = u + dist.torque(t)
        a = plant_robot.forward_dynamics(q, v, u)
        return a + dist.M0(t) if dist.M0 is not None else a

    ctrl = Controller.from_scenario(scenario)
    ctrl.reset(scenario.q0, scenario.dq0)
    y = np.concatenate([scenario.q0, scenario.dq0])
    w = np.array([1.0, 2.0, 2.0, 1.0]) * (dt / 6.0)
    log = {name: [] for name in ("q", "dq", "tau", "e2", "fhat", "kq")}
    for k in range(steps + 1):
        q, v = y[:n], y[n:]
        tau = ctrl.step(k * dt, q, v)
        for name, value in (("q", q), ("dq", v), ("tau", tau), ("e2", ctrl.last.e2), ("fhat", ctrl.last.f_hat),
                            ("kq", ctrl.last.kq)):
            log[name].append(value.copy())
        k1 = np.concatenate([v, qdd(2 * k, q, v, tau)])
        ys = y + 0.5 * dt * k1
        k2 = np.concatenate([ys[n:], qdd(2 * k + 1, ys[:n], ys[n:], tau)])
        ys = y + 0.5 * dt * k2
        k3 = np.concatenate([ys[n:], qdd(2 * k + 1, ys[:n], ys[n:], tau)])
        ys = y + dt * k3
        k4 = np.concatenate([ys[n:], qdd(2 * k + 2, ys[:n], ys[n:], tau)])
        y = y + w @ np.array([k1, k2, k3, k4])
    return {name: np.array(values) for name, values in log.items()}


def _protocol_loop(scenario, plant, steps):
    """The same loop around any blf_pin.Plant (here the package's own PinocchioPlant)."""
    ctrl = Controller.from_scenario(scenario)
    plant.reset(scenario.q0, scenario.dq0)
    ctrl.reset(plant.q, plant.dq)
    log = {name: [] for name in ("q", "dq", "tau", "e2", "fhat", "kq")}
    for k in range(steps + 1):
        q, v = plant.q.copy(), plant.dq.copy()
        tau = ctrl.step(k * scenario.dt, q, v)
        for name, value in (("q", q), ("dq", v), ("tau", tau), ("e2", ctrl.last.e2), ("fhat", ctrl.last.f_hat),
                            ("kq", ctrl.last.kq)):
            log[name].append(value.copy())
        plant.step(k * scenario.dt, tau)
    return {name: np.array(values) for name, values in log.items()}


@pytest.fixture(params=[False, True], ids=["numpy", "compiled"])
def compiled(request):
    """Both paths of the controller and the plant: numpy, and blf_pin.fast when numba is there."""
    from blf_pin import fast

    if request.param and not fast.AVAILABLE:
        pytest.skip(fast.INSTALL_HINT)
    previous = fast.use(request.param)
    yield request.param
    fast.use(previous)


@pytest.mark.parametrize(("name", "duration"), [("paper_case2", 20.0), ("panda_tracking", 3.0)])
def test_a_user_loop_reproduces_run_bit_for_bit(name, duration, compiled):
    # Paper case 2 has M0 a(t) and C0 b(t) disturbances and the observer; the Panda an M0 and
    # a direct torque disturbance, 7 joints. The plant's robot is loaded separately (its own
    # Pinocchio data): nothing is shared with the run but the scenario file.
    s = replace(load_scenario(SCENARIOS / f"{name}.yaml"), duration=duration)
    plant_robot = load_scenario(SCENARIOS / f"{name}.yaml").robot
    r = run(s)
    assert r.completed
    mine = _user_loop(s, plant_robot, r.steps - 1)
    theirs = _protocol_loop(s, PinocchioPlant(plant_robot, s.dt, s.disturbance), r.steps - 1)
    for key in ("q", "dq", "tau", "e2", "fhat", "kq"):
        assert np.array_equal(theirs[key], getattr(r, key)), key
        if compiled:
            # the compiled plant (blf_pin.fast) orders its arithmetic otherwise (C0 b(t) by
            # another product): the RK4 written here then agrees to rounding, measured at most
            # 5e-15 relative to each signal's size (tau of the Panda); 1e-12 here
            scale = max(1.0, np.abs(getattr(r, key)).max())
            np.testing.assert_allclose(mine[key], getattr(r, key), rtol=0, atol=1e-12 * scale)
        else:
            assert np.array_equal(mine[key], getattr(r, key)), key


@pytest.fixture(scope="module")
def case2():
    return load_scenario(SCENARIOS / "paper_case2.yaml")


@pytest.fixture(scope="module")
def mid_state(case2):
    """(t, q, q') at t = 3 s of case 2: inside the bound, past the transient."""
    r = run(replace(case2, duration=3.0))
    return float(r.t[-1]), r.q[-1].copy(), r.dq[-1].copy()


def test_last_is_one_read_only_view_of_the_buffers(case2, mid_state):
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    ctrl.reset(q, dq)
    last = ctrl.last
    arrays = {name: getattr(last, name) for name in last.NAMES if name != "u2max"}
    tau = ctrl.step(t, q, dq)
    first = last.as_dict()
    tau2 = ctrl.step(t + case2.dt, q + 1e-4, dq)
    assert ctrl.last is last
    for name, a in arrays.items():
        assert getattr(last, name) is a, name  # the same array object, changed in place
        assert not a.flags.writeable
    assert not np.array_equal(last.e1, first["e1"]) and np.array_equal(last.tau, tau2)
    assert np.array_equal(first["tau"], tau) and tau is not tau2  # step returns a new array
    with pytest.raises(ValueError):
        last.e1[0] = 0.0
    with pytest.raises(AttributeError):
        last.e1 = np.zeros(2)


def test_last_holds_the_laws_values(case2, mid_state):
    # The component and the law's API (BLFController.virtual, and eq. 33 by RNEA, an
    # independent route to the torque) agree: bit for bit for the shared implementation,
    # 1e-12 N m for RNEA against M0 alpha' + C0 q' + G0 (rounding of two products).
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    ctrl.reset(q, dq)
    tau = ctrl.step(t, q, dq)
    ref = case2.reference.sample(np.array([t]))
    kq, dkq, ddkq = case2.bound.sample_kq(np.array([t]))
    v = ctrl.law.virtual(q, dq, ref.value[0], ref.d1[0], ref.d2[0], kq[0], dkq[0], ddkq[0])
    last = ctrl.last
    for name in ("e1", "de1", "alpha", "dalpha", "e2", "phi"):
        assert np.array_equal(getattr(last, name), getattr(v, name)), name
    assert last.u2max == v.u2max < 1.0
    assert np.array_equal(last.xd, ref.value[0]) and np.array_equal(last.kq, kq[0]) and np.array_equal(last.dkq, dkq[0])
    obs = NonlinearObserver(case2.kf)
    obs.reset(case2.robot.dynamics_terms(q, dq, False), dq)
    f_hat = obs.estimate(case2.robot.dynamics_terms(q, dq, False), dq)
    assert np.array_equal(last.f_hat, f_hat)
    np.testing.assert_allclose(tau, ctrl.law.torque(case2.robot, q, dq, v, f_hat), rtol=0, atol=1e-12)
    assert np.array_equal(last.tau, tau)


def test_the_observer_advances_once_per_step_with_the_returned_torque(case2, mid_state):
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    ctrl.reset(q, dq)
    obs = NonlinearObserver(case2.kf)
    obs.reset(case2.robot.dynamics_terms(q, dq, False), dq)
    rng = np.random.default_rng(4)
    for k in range(5):
        qk, dqk = q + rng.normal(0, 1e-3, 2), dq + rng.normal(0, 1e-2, 2)
        tau = ctrl.step(t + k * case2.dt, qk, dqk)
        assert np.array_equal(ctrl.last.f_hat, obs.estimate(case2.robot.dynamics_terms(qk, dqk, False), dqk))
        obs.advance(tau, case2.dt)


def test_step_checks_its_inputs(case2, mid_state):
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    with pytest.raises(ModelError, match=r"reset\(q0, dq0\) first"):
        ctrl.step(t, q, dq)
    ctrl.reset(q, dq)
    with pytest.raises(ModelError, match=r"q has shape \(3,\), expected \(2,\) for joints joint1, joint2"):
        ctrl.step(t, np.zeros(3), dq)
    with pytest.raises(ModelError, match=r"dq has shape \(2, 1\)"):
        ctrl.step(t, q, dq[:, None])
    with pytest.raises(ModelError, match="not an array"):
        ctrl.step(t, q, ["a", "b"])
    with pytest.raises(ModelError, match="not a finite time"):
        ctrl.step(float("nan"), q, dq)
    with pytest.raises(ModelError, match="not a finite time"):
        ctrl.step("0.1", q, dq)
    bad = dq.copy()
    bad[1] = np.nan
    with pytest.raises(SimulationError, match="dq of joint joint2 is nan"):
        ctrl.step(t, q, bad)
    with pytest.raises(SimulationError, match="q of joint joint1 is inf"):
        ctrl.step(t, np.array([np.inf, 0.0]), dq)
    # none of the refused calls advanced the observer: the next step is that of a fresh controller
    fresh = Controller.from_scenario(case2)
    fresh.reset(q, dq)
    assert np.array_equal(ctrl.step(t, list(q), tuple(dq)), fresh.step(t, q, dq))
    # huge but finite values (their product overflows) are not refused
    with np.errstate(all="ignore"):
        ctrl.step(t, np.array([1e200, 0.0]), np.array([1e200, 0.0]))


def test_times_on_and_off_the_control_grid(case2, mid_state):
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    ctrl.reset(q, dq)
    dt = case2.dt
    ctrl.step(1.5 * dt, q, dq)  # off the grid: evaluated at t itself
    assert np.array_equal(ctrl.last.xd, case2.reference(1.5 * dt))
    ctrl.step(7 * dt * (1 + 1e-12), q, dq)  # a loop's accumulated t += dt: the grid's row
    assert np.array_equal(ctrl.last.xd, case2.reference.sample(np.arange(8) * dt).value[7])
    with np.errstate(all="ignore"):  # x_d(-dt) is far from q: the bound is breached there
        ctrl.step(-dt, q, dq)  # before the grid
    assert np.array_equal(ctrl.last.kq, case2.bound.sample_kq(np.array([-dt]))[0][0])


def test_from_scenario_and_construction_errors(case2):
    assert Controller.from_scenario(case2, "quadratic").barrier.name == "quadratic"
    ctrl = Controller.from_scenario(case2)
    assert ctrl.dt == case2.dt and ctrl.joint_names == case2.joint_names and ctrl.model is case2.robot
    with pytest.raises(ModelError, match="law k1 has 3 joints"):
        Controller(case2.robot, BLFController(np.ones(3), np.ones(3)), case2.reference, case2.bound, case2.dt)
    with pytest.raises(ModelError, match="observer kf has 1 joints"):
        Controller(case2.robot, ctrl.law, case2.reference, case2.bound, case2.dt, NonlinearObserver(np.ones(1)))
    with pytest.raises(ValueError, match="Controller.dt: must be > 0"):  # the package's error, also a ValueError
        Controller(case2.robot, ctrl.law, case2.reference, case2.bound, 0)
    with pytest.raises(TypeError, match="Controller.bound: expected a Bound"):
        Controller(case2.robot, ctrl.law, case2.reference, 0.2, case2.dt)


@pytest.mark.serial
def test_a_step_costs_well_under_the_control_period(case2, mid_state):
    # ~30 us on this machine (README); 250 us (a quarter of the 1 ms period) leaves room
    # for a machine loaded 5-fold and still fails a step that became 10x slower.
    t, q, dq = mid_state
    ctrl = Controller.from_scenario(case2)
    ctrl.reset(q, dq)
    costs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(200):
            ctrl.step(t + i * case2.dt, q, dq)
        costs.append((time.perf_counter() - t0) / 200)
    assert min(costs) < 0.25 * case2.dt


class _Fixed(Barrier):
    """A pluggable barrier whose terms are computed once (so that only the law's own work is
    measured below); phi = e, B = -u/2 as any barrier of the form B = g(u)."""

    def __init__(self, e, k):
        u = e / k
        self._terms = BarrierTerms(u, e.copy(), -0.5 * u, np.full_like(u, -0.5), float((u * u).max()))

    def terms(self, e, k):
        return self._terms


def _law_inputs(rng, shape):
    n = shape[-1]
    e1 = rng.uniform(-0.1, 0.1, shape)
    kq = rng.uniform(0.2, 0.3, shape)
    dq, dxd, ddxd, dkq, ddkq, nle, f_hat = (rng.normal(size=shape) for _ in range(7))
    A = rng.normal(size=(*shape[:-1], n, n))
    M = A @ np.swapaxes(A, -1, -2) + np.eye(n)
    out = LawBuffers.full(shape)
    out.e1[...] = e1
    np.subtract(dq, dxd, out.de1)
    return out, (dq, dxd, ddxd, kq, dkq, ddkq), (M, nle, f_hat)


def test_the_law_allocates_nothing():
    # One run of n = 4000 "joints" (the law is elementwise, n is only a length here): one
    # temporary array would be 32 kB, so the traced peak must stay below 4 kB (argument
    # tuples and the like) over the law's own work (the barrier's terms computed once).
    rng = np.random.default_rng(1)
    out, sig, dyn = _law_inputs(rng, (4000,))
    n = out.e1.size
    law = BLFController(rng.uniform(1, 3, n), rng.uniform(10, 30, n), _Fixed(out.e1, sig[3]))
    law.virtual_into(out, *sig)  # warm-up
    law.torque_into(out, *dyn)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        for _ in range(5):
            law.virtual_into(out, *sig)
            law.torque_into(out, *dyn)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak < 4096


def test_the_law_runs_over_a_batch_axis():
    # B = 500 runs in (B, n) buffers, per-joint gains: each run is the single-run law (the
    # same code with B = 1, not a copy), bit for bit elementwise; M0 alpha' (a batched
    # product) to 1e-12, since it may sum in another order.
    rng = np.random.default_rng(2)
    B, n = 500, 2
    out, sig, dyn = _law_inputs(rng, (B, n))
    law = BLFController(np.array([1.8, 2.5]), np.array([20.0, 30.0]), _Fixed(out.e1, sig[3]))
    law.virtual_into(out, *sig)
    law.torque_into(out, *dyn)
    for b in (0, 377, B - 1):
        single = BLFController(law.k1, law.K2, _Fixed(out.e1[b], sig[3][b]))
        ref = LawBuffers(out.e1[b].copy(), out.de1[b].copy(), *(np.empty(n) for _ in range(7)))
        assert single.virtual_into(ref, *(a[b] for a in sig)) < 1.0
        for name in ("alpha", "dalpha", "e2", "phi"):
            assert np.array_equal(getattr(ref, name), getattr(out, name)[b]), name
        np.testing.assert_allclose(single.torque_into(ref, *(a[b] for a in dyn)), out.tau[b], rtol=0, atol=1e-12)


def test_the_readme_loop_runs_and_says_what_the_readme_says(capsys, monkeypatch):
    # The README's example of a user's own loop, as printed there, from the repository root.
    import re

    from reference import ROOT

    text = (ROOT / "README.md").read_text()
    section = text[text.index("## The controller in your own loop"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(ROOT)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    ratio = float(re.search(r"max \|e1\|/k_q = ([0-9.]+)", out).group(1))
    assert ratio == pytest.approx(0.9, abs=5e-4)  # joint 2 starts at 90 % of its bound and stays below
    f_hat, f = (np.array([float(x) for x in v.split()]) for v in re.findall(r"= \[([^\]]*)\]", out))
    assert np.max(np.abs(f_hat - f)) < 0.002  # "within 0.002 N m of the unknown torque"


def test_a_run_leaves_no_work_for_the_garbage_collector(compiled):
    # No per-step object churn in the hot loop (TEAM.md): every object a step makes is freed
    # within the step, and the signal tables are lists of array views (not GC-tracked), so
    # Python's collector never runs mid-run. A table of per-step tuples made it run 78 times
    # on the Panda's 10 s, once a full collection of ~90,000 objects (0.1 s of a 1.8 s run).
    import gc

    s = replace(load_scenario(SCENARIOS / "panda_tracking.yaml"), duration=3.0)
    run(replace(s, duration=0.01))  # imports and first-call caches
    collections = []

    def count(phase, info):
        if phase == "start":
            collections.append(info["generation"])

    gc.collect()
    gc.callbacks.append(count)
    try:
        r = run(s)
    finally:
        gc.callbacks.remove(count)
    assert r.completed and collections == []
