"""The `plant:` and `sensing:` scenario sections through the real pipeline (blf_pin.run).

A plant that is not the controller's model (paper case 2 on a heavier arm with a payload and
friction), MuJoCo as the engine of a scenario, and measurement noise and delay: the bound,
the observer against the lumped f, reproducibility, and the one-line errors.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from reference import ROOT, SCENARIOS, TWO_LINK

from blf_pin import Controller, load_scenario, run, simulate
from blf_pin.exceptions import ConstraintBreach, ScenarioError, SimulationError
from blf_pin.friction import Friction
from blf_pin.scenario import dump_resolved, scenario_from_dict


def _case2(*, disturbance: bool = True, **changes):
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    if not disturbance:
        del data["disturbance"]
    data.update(changes)
    return scenario_from_dict(data, base_dir=SCENARIOS, file="paper_case2.yaml")


@pytest.fixture(scope="module")
def mismatch():
    s = load_scenario(SCENARIOS / "paper_case2_mismatch.yaml")
    return s, run(s)


# ---------------------------------------------------------------------------- a plant that is not the model
def test_mismatch_scenario_holds_the_bound(mismatch):
    s, res = mismatch
    assert res.failure is None and res.steps == 20001
    assert (np.abs(res.e1) / res.kq).max() < 1.0
    assert s.disturbance.M0 is None and s.disturbance.C0 is None and s.disturbance.torque is None
    assert s.plant.model is not s.robot  # the controller keeps the nominal arm


def test_logged_f_is_the_plants_difference_from_the_nominal_model(mismatch):
    """f of a logged step, computed independently: the plant's q'' from its own ABA under tau plus
    friction, then M0 q'' + C0 q' + G0 - tau on the nominal model. Rounding only: 1e-10 N m."""
    s, res = mismatch
    plant, friction = s.plant.model, Friction([0.2, 0.1], [0.3, 0.1])
    for k in range(0, res.steps, 997):
        q, dq, tau = res.q[k], res.dq[k], res.tau[k]
        ddq = plant.forward_dynamics(q, dq, tau + friction(q, dq))
        f = s.robot.inverse_dynamics(q, dq, ddq) - tau
        np.testing.assert_allclose(res.f[k], f, rtol=0, atol=1e-10)
    assert np.abs(res.f[res.t > 1.0]).min(axis=0).min() > 1.0  # the mismatch is a real torque (~4-5 N m)


def test_observer_follows_the_mismatch_after_its_transient(mismatch):
    """Eq. 30 gives f_hat' = kf (f - f_hat) + kf M0' q' exactly (continuous time), so per joint
    |f - f_hat| <= max|f'| / kf + max|(M0' q')_j| once e^(-kf t) has decayed (t >= 1 s:
    e^-20 of an initial 6 N m). Both terms are taken from the run itself (finite differences);
    the observer's discrete step (dt kf = 0.02) and the finite differences cost a few percent, so
    the bound gets 10 %. Measured: 0.154 / 0.057 N m against bounds 0.175 / 0.067; f_hat = 0
    would miss by 4-5 N m."""
    s, res = mismatch
    kf, dt, late = s.kf, s.dt, res.t >= 1.0
    df = np.gradient(res.f, dt, axis=0)
    M = np.array([s.robot.mass_matrix(q) for q in res.q])
    dM_dq = np.einsum("kij,kj->ki", np.gradient(M, dt, axis=0), res.dq)
    bound = np.abs(df[late]).max(axis=0) / kf + np.abs(dM_dq[late]).max(axis=0)
    error = np.abs(res.fhat - res.f)[late].max(axis=0)
    assert np.all(error <= 1.1 * bound), (error, bound)
    assert np.all(error < 0.05 * np.abs(res.f[late]).max(axis=0))


def test_without_the_observer_the_mismatch_costs_two_orders_of_tracking(mismatch):
    """Without observer only K2 e2 rejects the ~5 N m mismatch: measured rms e1 (t > 2 s) 0.094 /
    0.050 rad against 4.4e-4 / 3.5e-4 with it (~200x, ~140x); the test asks for 20x."""
    _, res = mismatch
    off = run(load_scenario(SCENARIOS / "paper_case2_mismatch_no_observer.yaml"))
    assert off.failure is None and (np.abs(off.e1) / off.kq).max() < 1.0  # the barrier still holds
    late = res.t > 2.0
    rms_on, rms_off = (np.sqrt(np.mean(r.e1[late] ** 2, axis=0)) for r in (res, off))
    assert np.all(rms_off > 20 * rms_on), (rms_on, rms_off)
    np.testing.assert_array_equal(off.fhat, 0.0)


def test_resolved_mismatch_scenario_reruns_to_the_same_result(mismatch):
    s, res = mismatch
    again = scenario_from_dict(yaml.safe_load(dump_resolved(s)), file="resolved.yaml")
    assert again.resolved["plant"] == s.resolved["plant"]
    np.testing.assert_array_equal(run(again).q, res.q)


def test_plant_without_model_keys_is_the_robot_and_keeps_the_exact_f():
    """plant: {friction} alone: the robot itself with friction; the logged f is the plant's own
    formula f plus friction at the step's true state (PinocchioPlant.disturbance_torque)."""
    s = _case2(duration=2.0, plant={"friction": {"viscous": [0.2, 0.1]}})
    assert s.plant.model is s.robot
    res = run(s)
    assert np.abs(res.q - run(_case2(duration=2.0)).q).max() > 1e-6  # friction acts
    plant = s.make_plant()
    for k in (5, 1234):
        plant.reset(res.q[k], res.dq[k])
        plant.step(k * s.dt, res.tau[k])
        np.testing.assert_allclose(res.f[k], plant.disturbance_torque(), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- MuJoCo through the pipeline
mujoco = pytest.importorskip("mujoco")


def test_mujoco_engine_in_a_scenario_reproduces_the_pinocchio_run():
    """Paper case 2, disturbance off, 20 s: `run` with plant: {engine: mujoco} against `run` on
    Pinocchio. Same ODE, same RK4 at 1 ms, so rounding only (tests/test_mujoco_plant.py explains
    why the loop does not accumulate it): measured 2.8e-17 rad, 4.3e-16 rad/s, 8.4e-15 N m, and
    the lumped f on MuJoCo 1.1e-14 N m where Pinocchio's exact f is 0. Bounds 1e-12 rad,
    1e-11 rad/s, 1e-10 N m; a link 2 0.01 % heavier in MuJoCo (plant.scale) moves q by 1e-6."""
    pin = run(_case2(disturbance=False))
    muj = run(_case2(disturbance=False, plant={"engine": "mujoco"}))
    assert muj.failure is None
    assert np.abs(muj.q - pin.q).max() < 1e-12
    assert np.abs(muj.dq - pin.dq).max() < 1e-11
    assert np.abs(muj.tau - pin.tau).max() < 1e-10
    assert np.abs(muj.f).max() < 1e-10 and np.abs(pin.f).max() == 0.0
    heavier = run(_case2(disturbance=False, duration=5.0,
                         plant={"engine": "mujoco", "scale": {"mass": {"link2": 1.0001}}}))
    assert np.abs(heavier.q - pin.q[:heavier.steps]).max() > 1e-8


def test_panda_mujoco_scenario_holds_its_bounds():
    s = load_scenario(SCENARIOS / "panda_mujoco.yaml", {"duration": 3.0})
    assert s.plant.engine == "mujoco" and s.plant.model is s.robot
    res = run(s)
    assert res.failure is None and (np.abs(res.e1) / res.kq).max() < 1.0


def test_callbacks_receive_the_true_state_on_mujoco_with_noisy_sensing():
    s = _case2(disturbance=False, duration=1.0, plant={"engine": "mujoco"},
               sensing={"noise": {"q": 1e-5, "dq": 1e-4}, "seed": 1})
    seen = []

    def cb(k, t, q, xd, e1, kq):
        seen.append((q.copy(), e1.copy()))

    res = run(s, callbacks=[cb])
    assert res.failure is None and len(seen) == res.steps
    np.testing.assert_array_equal(np.array([q for q, _ in seen]), res.q)
    np.testing.assert_array_equal(np.array([e for _, e in seen]), res.e1)  # the true e1, not the measured


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "blf_pin", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_panda_mujoco_runs_with_view_and_record(tmp_path):
    pytest.importorskip("meshcat")
    replay = tmp_path / "panda.html"
    done = _cli("run", str(SCENARIOS / "panda_mujoco.yaml"), "--out", str(tmp_path / "run"), "--no-plots",
                "--view", "--record", str(replay))
    assert done.returncode == 0, done.stderr
    assert "viewer: http://127.0.0.1:" in done.stdout and "constraint satisfied" in done.stdout
    assert "replay:" in done.stdout and "(301 frames)" in done.stdout  # 10 s at 30 frames per second
    assert replay.stat().st_size > 500_000


# ---------------------------------------------------------------------------- sensing
NOISY = {"noise": {"q": 1e-4, "dq": 1e-3}, "delay_steps": 2, "seed": 7}
SLOW = {"k1": 1.8, "K2": 8.0}  # dt M0^-1 K2 = 0.43 at q0: inside the 2-step delay's limit 0.618


def test_delay_limit_of_the_sampled_velocity_loop_is_what_the_run_shows():
    """Case 2 has dt M0^-1 K2 = 1.07 at q0: stable without delay (limit 2), not with one step
    (limit 1): the loader warns and the run breaches; K2 = 8 (0.43) passes even two steps."""
    with pytest.warns(UserWarning, match=r"sensing.delay_steps = 1: .* exceeds 2 sin\(pi / 6\) = 1; it is 1.07"):
        s = _case2(duration=1.0, sensing={"delay_steps": 1})
    assert isinstance(run(s).failure, ConstraintBreach)
    s = _case2(duration=5.0, controller=SLOW, sensing={"delay_steps": 2})
    assert not any("delay" in w for w in s.warnings)
    assert run(s).failure is None


def test_sensing_is_the_delayed_state_plus_seeded_noise():
    """The controller's torques are those of a Controller fed x_{k-2} + N(0, std) drawn here
    from numpy's Generator with the scenario's seed: the wiring, bit for bit."""
    s = _case2(duration=1.0, controller=SLOW, sensing=NOISY)
    res = run(s)
    assert res.failure is None
    ctrl = Controller.from_scenario(s)
    ctrl.reset(s.q0, s.dq0)
    rng, std = np.random.default_rng(7), np.r_[np.full(2, 1e-4), np.full(2, 1e-3)]
    for k in range(res.steps):
        i = max(k - 2, 0)
        y = np.r_[res.q[i], res.dq[i]] + std * rng.standard_normal(4)
        np.testing.assert_array_equal(ctrl.step(k * s.dt, y[:2], y[2:]), res.tau[k])


def test_sensing_is_reproducible_by_seed_and_f_is_at_the_true_state():
    a, b = (run(_case2(duration=1.0, controller=SLOW, sensing=NOISY)) for _ in range(2))
    c = run(_case2(duration=1.0, controller=SLOW, sensing={**NOISY, "seed": 8}))
    assert a.failure is None
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.abs(a.q - c.q).max() > 1e-7
    plant = _case2(duration=1.0).make_plant()  # the formula f at the true state, not the measured one
    for k in (10, 500):
        plant.reset(a.q[k], a.dq[k])
        plant.step(k * plant.dt, a.tau[k])
        np.testing.assert_allclose(a.f[k], plant.disturbance_torque(), rtol=0, atol=1e-12)


def test_noise_past_the_bound_is_a_clear_failure_not_a_nan():
    """Case 2 starts at |e1| = 0.09 of k_q = 0.1 on joint 2: 1 cm of position noise puts the
    measured error outside the bound while the true one is inside."""
    s = _case2(duration=1.0, sensing={"noise": {"q": 0.01}, "seed": 3})
    res = run(s)
    assert isinstance(res.failure, SimulationError)
    assert "measured error of joint joint2 left the bound" in str(res.failure)
    assert "sensing noise or delay is too large" in str(res.failure)
    assert np.isfinite(res.q).all() and (np.abs(res.e1) / res.kq).max() < 1.0


# ---------------------------------------------------------------------------- errors
def test_missing_mujoco_extra_is_one_line_exit_2(tmp_path):
    """The real failure path: `import mujoco` fails in a fresh interpreter (sys.modules shim)."""
    path = tmp_path / "case2_mujoco.yaml"
    data = yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text())
    del data["disturbance"]
    data["robot"]["urdf"] = str(TWO_LINK)
    data["plant"] = {"engine": "mujoco"}
    path.write_text(yaml.safe_dump(data))
    code = ("import sys; sys.modules['mujoco'] = None; from blf_pin.cli import main; "
            f"sys.exit(main(['run', {str(path)!r}, '--out', {str(tmp_path / 'out')!r}]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr == (f"blf-pin: error: {path}: plant.engine: the MuJoCo plant needs mujoco: "
                           "pip install 'blf-pin[mujoco]'\n")
    assert not (tmp_path / "out").exists()


def _error(**changes) -> str:
    with pytest.raises(ScenarioError) as info:
        _case2(**changes)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_plant_joints_must_match_the_robots(tmp_path):
    other = tmp_path / "renamed.urdf"
    other.write_text(TWO_LINK.read_text().replace('"joint2"', '"elbow"'))
    message = _error(plant={"urdf": str(other)})
    assert message.startswith("paper_case2.yaml: plant.urdf: ")
    assert "['joint1', 'elbow'] do not match the robot's ['joint1', 'joint2']" in message


def test_urdf_mujoco_cannot_compile_is_one_line(tmp_path):
    """A massless link moved by a joint (its child carries mass): Pinocchio and blf-pin's URDF
    checks accept it, MuJoCo does not (as in tests/test_mujoco_plant.py)."""
    bad = tmp_path / "massless_link1.urdf"
    bad.write_text(TWO_LINK.read_text().replace('<mass value="2.0"/>', '<mass value="0"/>').replace(
        'ixx="0.0004" ixy="0" ixz="0" iyy="0.06125" iyz="0" izz="0.06125"',
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'))
    message = _error(disturbance=False, plant={"engine": "mujoco", "urdf": str(bad)})
    assert message.startswith(f"paper_case2.yaml: plant: {bad}: MuJoCo cannot compile this URDF: "
                              "mass and inertia of moving bodies")


def test_formula_disturbance_is_refused_on_mujoco():
    message = _error(plant={"engine": "mujoco"})
    assert message.startswith("paper_case2.yaml: disturbance.M0: a formula disturbance cannot act on the MuJoCo")


@pytest.mark.parametrize("changes, words", [
    ({"plant": {"payload": {"link": "lnk2", "mass": 0.5}}}, "plant.payload: "),
    ({"plant": {"scale": {"mass": {"link2": 0.0}}}}, "plant.scale.mass.link2: "),
    ({"plant": {"scale": {"mass": {"link9": 1.2}}}}, "plant.scale.mass: "),
    ({"plant": {"urdf": "x.urdf", "example": "panda"}}, "plant: give at most one of urdf or example"),
    ({"plant": {"engine": "bullet"}}, "plant.engine: "),
    ({"plant": {"urdf_dynamics": False}}, "plant.urdf_dynamics: urdf_dynamics goes with engine: mujoco"),
    ({"plant": {"friction": {"viscous": -1.0}}}, "plant.friction.viscous: "),
    ({"plant": {"armature": [0.1]}}, "plant.armature: expected 2 values"),
    ({"sensing": {"delay_steps": 1.5}}, "sensing.delay_steps: must be a whole number"),
    ({"sensing": {"noise": {"q": -1e-3}}}, "sensing.noise.q: "),
    ({"sensing": {"nois": {}}}, "sensing.nois: unknown key; did you mean 'noise'?"),
])
def test_bad_plant_and_sensing_keys_are_one_line(changes, words):
    assert words in _error(**changes)


def test_stiff_friction_is_warned_about():
    """c / v_eps = 5e4 N m s/rad on an arm with lambda_min(M) = 0.019 kg m^2 at 1 ms: RK4's
    stability limit (2.785) is passed a thousand times; the default v_eps with c = 0.3 is not."""
    with pytest.warns(UserWarning, match=r"plant.friction: .* = 2.68e\+03 .* diverges above 2.785"):
        _case2(duration=1.0, plant={"friction": {"coulomb": 5.0, "v_eps": 1e-4}})
    assert not _case2(duration=1.0, plant={"friction": {"coulomb": 0.3}}).warnings


def test_simulate_refuses_a_sensing_that_is_not_one():
    s = _case2(duration=0.01)
    with pytest.raises(TypeError, match="sensing: expected a Sensing"):
        simulate(s.make_plant(), Controller.from_scenario(s), q0=s.q0, dq0=s.dq0, duration=0.01, sensing=3)
