"""The plant protocol and PinocchioPlant: q'' and f against the 2-link closed form, RK4 with
the disturbance and an extra torque at every stage against an independent integration, and
simulate() driving plants that are not the package's own."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from reference import SCENARIOS, TWO_LINK, closed_form_C, closed_form_G, closed_form_M
from scipy.integrate import solve_ivp

from blf_pin import Controller, ModelError, PinocchioPlant, Plant, load_robot, load_scenario, run, simulate
from blf_pin.signals import Disturbance, Sinusoid


@pytest.fixture(scope="module")
def case2():
    return load_scenario(SCENARIOS / "paper_case2.yaml")


def _disturbance():
    """a(t), b(t) of paper eq. 54 and a direct torque d(t), all three kinds of term."""
    return Disturbance(
        M0=Sinusoid(np.zeros(2), np.full(2, 0.3), np.ones(2), np.array([0.0, np.pi / 2])),
        C0=Sinusoid(np.zeros(2), np.full(2, 0.3), np.full(2, 0.5), np.array([np.pi / 2, 0.0])),
        torque=Sinusoid(np.array([0.4, -0.2]), np.array([0.3, 0.1]), np.array([3.0, 2.0]), np.zeros(2)),
    )


def _friction(q, dq):
    """Viscous plus smooth Coulomb friction [N m], opposing motion (tanh over 0.5 rad/s: a
    sharper one makes the 2nd link stiff for RK4 at 1 ms, dt |d f / d q'| / M22 ~ 1)."""
    return -np.array([0.2, 0.1]) * dq - np.array([0.3, 0.1]) * np.tanh(dq / 0.5)


def _f_closed_form(t, q, dq, dist):
    a, b, d = (s(t) for s in (dist.M0, dist.C0, dist.torque))
    return closed_form_M(q) @ a + closed_form_C(q, dq) @ b + d


def test_pinocchio_plant_follows_the_protocol(two_link):
    plant = PinocchioPlant(two_link, 1e-3)
    assert isinstance(plant, Plant)
    assert plant.n == 2 and plant.joint_names == two_link.joint_names and plant.dt == 1e-3


def test_acceleration_and_disturbance_at_the_start_of_the_step(two_link):
    # M q'' + C q' + G = tau + f with the closed form on the left (tests/reference.py, an
    # independent computation): Pinocchio and eq. 51 agree to 1e-10 (test_model), so 1e-9
    # here, for q'' of order 10 rad/s^2; f from the plant to rounding (1e-12 N m).
    dist = _disturbance()
    plant = PinocchioPlant(two_link, 1e-3, dist, _friction)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, dq, tau = rng.uniform(-1.5, 1.5, 2), rng.uniform(-2, 2, 2), rng.uniform(-5, 5, 2)
        t = 1e-3 * rng.integers(0, 20000)
        plant.reset(q, dq)
        ddq = plant.step(t, tau)
        f = _f_closed_form(t, q, dq, dist) + _friction(q, dq)
        residual = closed_form_M(q) @ ddq + closed_form_C(q, dq) @ dq + closed_form_G(q) - tau - f
        assert np.max(np.abs(residual)) < 1e-9
        np.testing.assert_allclose(plant.disturbance_torque(), f, rtol=0, atol=1e-9)
        lumped = two_link.mass_matrix(q) @ ddq + two_link.nonlinear_effects(q, dq) - tau
        np.testing.assert_allclose(plant.disturbance_torque(two_link.mass_matrix(q)), lumped, rtol=0, atol=1e-12)


def test_rk4_with_every_term_at_every_stage_matches_an_exact_integration(two_link):
    # Over 0.5 s with the torque held per 1 ms step, against scipy's DOP853 (rtol 1e-12) on
    # the closed-form dynamics, disturbance and friction. RK4's global error is O(dt^4): the
    # gap measured is 3e-11 rad; the friction frozen at the start of each step instead of
    # evaluated at every stage leaves 6e-4 rad (measured). 1e-9 rad separates the two.
    dist, dt, steps = _disturbance(), 1e-3, 500
    plant = PinocchioPlant(two_link, dt, dist, _friction)
    q0, dq0 = np.array([0.3, -0.4]), np.array([0.5, -1.0])
    plant.reset(q0, dq0)

    def torque(k):
        return np.array([2.0 * np.sin(3 * k * dt), -1.0 + np.cos(5 * k * dt)])

    y = np.concatenate([q0, dq0])
    worst = 0.0
    for k in range(steps):
        tau = torque(k)
        plant.step(k * dt, tau)

        def rhs(t, z, tau=tau):
            q, dq = z[:2], z[2:]
            rest = tau + _f_closed_form(t, q, dq, dist) + _friction(q, dq) - closed_form_C(q, dq) @ dq - closed_form_G(q)
            return np.concatenate([dq, np.linalg.solve(closed_form_M(q), rest)])

        y = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        worst = max(worst, np.max(np.abs(plant.q - y[:2])))
    assert worst < 1e-9


def test_extra_torque_is_called_at_the_four_stages(two_link):
    calls = []

    def extra(q, dq):
        calls.append((q.copy(), dq.copy()))
        return np.zeros(2)

    plant = PinocchioPlant(two_link, 1e-3, extra_torque=extra)
    plant.reset(np.array([0.1, 0.2]), np.array([1.0, -1.0]))
    q_before = plant.q
    plant.step(0.0, np.array([1.0, 2.0]))
    assert len(calls) == 4
    assert np.array_equal(calls[0][0], [0.1, 0.2])  # the first at the start of the step
    assert len({c[1].tobytes() for c in calls}) == 4  # then at three other stage states
    assert np.array_equal(q_before, [0.1, 0.2]) and q_before is not plant.q  # the state is a new array


def test_signals_off_the_half_step_grid_are_evaluated_at_t(two_link):
    # a t within 1e-6 dt of the grid uses the grid's rows, bit for bit; t = 1.25 dt is
    # sampled at t itself: q'' then differs from the grid's neighbours and equals the formula.
    dist = _disturbance()
    plant = PinocchioPlant(two_link, 1e-3, dist)
    q, dq, tau = np.array([0.2, 0.1]), np.array([0.3, 0.4]), np.array([1.0, -1.0])
    results = {}
    for t in (3e-3, 3e-3 * (1 + 1e-12), 1.25e-3):
        plant.reset(q, dq)
        results[t] = plant.step(t, tau), plant.q.copy()
    assert np.array_equal(results[3e-3][0], results[3e-3 * (1 + 1e-12)][0])
    assert np.array_equal(results[3e-3][1], results[3e-3 * (1 + 1e-12)][1])
    lumped = closed_form_M(q) @ results[1.25e-3][0] + closed_form_C(q, dq) @ dq + closed_form_G(q) - tau
    np.testing.assert_allclose(lumped, _f_closed_form(1.25e-3, q, dq, dist), rtol=0, atol=1e-9)


def test_plant_errors(two_link):
    with pytest.raises(ValueError, match="PinocchioPlant.dt: must be > 0"):  # the package's error, a ValueError
        PinocchioPlant(two_link, 0.0)
    with pytest.raises(ModelError, match="extra_torque"):
        PinocchioPlant(two_link, 1e-3, extra_torque=3.0)
    with pytest.raises(ModelError, match="disturbance M0 has 3 joints"):
        PinocchioPlant(two_link, 1e-3, Disturbance(M0=Sinusoid.constant(np.ones(3))))
    plant = PinocchioPlant(two_link, 1e-3)
    with pytest.raises(ModelError, match=r"reset\(q0, dq0\) first"):
        plant.step(0.0, np.zeros(2))
    with pytest.raises(ModelError, match=r"q0 has shape \(3,\)"):
        plant.reset(np.zeros(3), np.zeros(2))
    plant.reset(np.zeros(2), np.zeros(2))
    with pytest.raises(ModelError, match=r"tau has shape \(1,\)"):
        plant.step(0.0, np.zeros(1))
    plant.step(0.0, [0.0, 0.0])  # any sequence of n numbers


class _UserPlant:
    """A plant written by a user against the protocol (RK4 around forward_dynamics, the
    formula disturbance, no disturbance_torque): simulate() logs the lumped f for it."""

    def __init__(self, robot, dt, dist):
        self.robot, self.dt, self.dist = robot, dt, dist
        self.n, self.joint_names = robot.n, robot.joint_names

    def reset(self, q0, dq0):
        self.y = np.concatenate([q0, dq0])

    @property
    def q(self):
        return self.y[:self.n]

    @property
    def dq(self):
        return self.y[self.n:]

    def _qdd(self, j, q, v, tau):
        t = j * (0.5 * self.dt)
        u = tau + self.robot.coriolis_matrix(q, v) @ self.dist.C0(t)
        return self.robot.forward_dynamics(q, v, u) + self.dist.M0(t)

    def step(self, t, tau):
        n, dt, y = self.n, self.dt, self.y
        j = 2 * round(t / dt)
        k1 = np.concatenate([y[n:], self._qdd(j, y[:n], y[n:], tau)])
        ys = y + 0.5 * dt * k1
        k2 = np.concatenate([ys[n:], self._qdd(j + 1, ys[:n], ys[n:], tau)])
        ys = y + 0.5 * dt * k2
        k3 = np.concatenate([ys[n:], self._qdd(j + 1, ys[:n], ys[n:], tau)])
        ys = y + dt * k3
        k4 = np.concatenate([ys[n:], self._qdd(j + 2, ys[:n], ys[n:], tau)])
        self.y = y + (np.array([1.0, 2.0, 2.0, 1.0]) * (dt / 6.0)) @ np.array([k1, k2, k3, k4])
        return k1[n:]


def test_simulate_drives_a_users_plant_and_logs_the_lumped_f(case2):
    # The same dynamics through the protocol: the trajectory bit for bit; f is then the
    # lumped M0 q'' + C0 q' + G0 - tau of the nominal model, equal to the formula run() logs
    # to rounding (1e-12 N m for f of order 1 N m).
    s = replace(case2, duration=2.0)
    r = run(s)
    mine = simulate(_UserPlant(load_robot(urdf=TWO_LINK), s.dt, s.disturbance), Controller.from_scenario(s),
                    q0=s.q0, dq0=s.dq0, duration=s.duration, name="mine")
    assert mine.completed and mine.name == "mine"
    for key in ("q", "dq", "qd", "e1", "e2", "kq", "tau", "fhat"):
        assert np.array_equal(getattr(mine, key), getattr(r, key)), key
    assert not np.array_equal(mine.f, r.f)  # a different route ...
    np.testing.assert_allclose(mine.f, r.f, rtol=0, atol=1e-12)  # ... to the same torque


def test_simulate_refuses_a_plant_that_does_not_match(case2, two_link):
    ctrl = Controller.from_scenario(case2)
    with pytest.raises(ModelError, match="dt = 0.002 s differs"):
        simulate(PinocchioPlant(two_link, 2e-3), ctrl, q0=case2.q0, dq0=case2.dq0, duration=1.0)
    panda = load_scenario(SCENARIOS / "panda_tracking.yaml").robot
    with pytest.raises(ModelError, match=r"plant's joints \(panda_joint1, .*\) differ .* \(joint1, joint2\)"):
        simulate(PinocchioPlant(panda, 1e-3), ctrl, q0=case2.q0, dq0=case2.dq0, duration=1.0)


def test_simulate_drives_the_mujoco_plant():
    # The plant protocol across engines: simulate() with MuJoCo as the plant (no
    # disturbance, 5 s of case 2) is run() on Pinocchio to the rounding of two RK4 codes
    # (measured 1.4e-17 rad; 1e-12 here), and the lumped f it logs is the zero disturbance
    # to rounding (measured 1.1e-14 N m; 1e-10).
    pytest.importorskip("mujoco")
    from blf_pin.mujoco_plant import MujocoPlant
    from blf_pin.scenario import read_yaml, scenario_from_dict

    data = read_yaml(SCENARIOS / "paper_case2.yaml")
    del data["disturbance"]
    data["duration"] = 5.0
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    r = run(s)
    mj = simulate(MujocoPlant(s.robot, s.dt), Controller.from_scenario(s), q0=s.q0, dq0=s.dq0, duration=s.duration)
    assert mj.completed and mj.steps == r.steps
    assert np.abs(mj.q - r.q).max() < 1e-12
    assert np.abs(mj.f).max() < 1e-10 and np.all(r.f == 0.0)
