"""MuJoCo as the plant engine: the same arm in an independent simulator.

The agreement tests are the strongest check of the package's simulator there is: MuJoCo
reads the URDF with its own compiler, builds its own mass matrix (CRB, sparse LDL) and runs
its own RK4. With no mismatch the two can only differ by rounding.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import yaml
from reference import SCENARIOS, TWO_LINK

from blf_pin import run
from blf_pin.exceptions import MissingExtra, ModelError
from blf_pin.friction import Friction
from blf_pin.mismatch import Mismatch, Payload, plant_model
from blf_pin.model import RobotModel, load_robot
from blf_pin.scenario import scenario_from_dict

mujoco = pytest.importorskip("mujoco")
from blf_pin.mujoco_plant import MujocoPlant  # noqa: E402

READY = np.array([0.08, -0.621, 0.302, -2.107, 0.373, 1.671, 0.927])  # Panda, inside its limits
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
BRANCHED = """<?xml version="1.0"?>
<robot name="branched">
  <link name="base"/>
  <joint name="zz" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <origin xyz="0.1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="aa" type="revolute"><parent link="base"/><child link="l2"/><axis xyz="0 1 0"/>
    <origin xyz="-0.1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 0.1" rpy="0.3 0 0.2"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
  <joint name="mm" type="continuous"><parent link="l2"/><child link="l3"/><axis xyz="1 0 0"/>
    <origin xyz="0 0 0.2"/></joint>
  <link name="l3"><inertial><origin xyz="0 0.1 0"/><mass value="0.5"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
</robot>
"""


def rk4_step(model: RobotModel, q, dq, tau, dt, extra=None):
    """Classical RK4 of q'' = ABA(q, q', tau + extra(q, q')) with tau held: the reference step."""
    def f(y):
        u = tau if extra is None else tau + extra(y[:model.n], y[model.n:])
        return np.concatenate([y[model.n:], model.forward_dynamics(y[:model.n], y[model.n:], u)])
    y = np.concatenate([q, dq])
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[:model.n], y[model.n:]


def _inside(model: RobotModel, rng) -> np.ndarray:
    """A configuration well inside the joint limits (MuJoCo's limit constraints inactive)."""
    lo = np.array([j.lower if np.isfinite(j.lower) else -np.pi for j in model.joints])
    hi = np.array([j.upper if np.isfinite(j.upper) else np.pi for j in model.joints])
    return lo + (hi - lo) * rng.uniform(0.25, 0.75, model.n)


@pytest.fixture(scope="module")
def panda():
    return load_robot(example="panda", locked_joints={FINGERS[0]: 0.02, FINGERS[1]: 0.01})


def _robots(name, two_link, panda, tmp_path):
    if name == "two_link":
        return two_link
    if name == "two_link_mismatched":
        return plant_model(two_link, Mismatch(mass_scale={"link2": 1.3}, armature=[0.01, 0.02],
                                              payloads=(Payload("link2", 0.5, (0.31, 0.0, 0.02), (1e-3, 2e-3, 2e-3)),)))
    if name == "panda":
        return panda
    if name == "ur5":
        return load_robot(example="ur5")
    path = tmp_path / "branched.urdf"
    path.write_text(BRANCHED)
    return RobotModel.from_urdf(path)


# ---------------------------------------------------------------------------- same dynamics
@pytest.mark.parametrize("name", ["two_link", "two_link_mismatched", "panda", "ur5", "branched"])
def test_mujoco_has_pinocchios_mass_matrix_and_acceleration(name, two_link, panda, tmp_path):
    """M(q) and q'' = M^-1 (tau - C q' - G) from MuJoCo equal CRBA and ABA at 20 states.

    The Panda's fingers are locked at 0.02 and 0.01 m (welded where the joint puts them);
    the branched arm's joints are in another order in MuJoCo (mapped by name)."""
    model = _robots(name, two_link, panda, tmp_path)
    plant = MujocoPlant(model, 1e-3, urdf_dynamics=False)
    if name == "branched":
        assert [plant.mj_model.joint(i).name for i in range(3)] != list(model.joint_names)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, dq, tau = _inside(model, rng), rng.uniform(-1, 1, model.n), rng.uniform(-5, 5, model.n)
        plant.reset(q, dq)
        M = model.mass_matrix(q)
        # two factorisations of one matrix: rounding relative to its largest entry
        np.testing.assert_allclose(plant.mass_matrix(), M, rtol=0, atol=1e-12 * np.abs(M).max())
        ddq_ref = np.array(model.forward_dynamics(q, dq, tau))
        ddq = plant.step(0.0, tau)
        # a solve with M (condition number up to ~1e3 on the Panda): 1e-11 relative to |q''|
        np.testing.assert_allclose(ddq, ddq_ref, rtol=0, atol=1e-11 * max(1.0, np.abs(ddq_ref).max()))


def test_step_is_rk4_at_dt_with_the_start_acceleration(two_link):
    """One step: q'' returned at the start, state advanced by classical RK4 (MuJoCo's) with
    tau held and viscous damping b q' at every stage, equal to the reference RK4 with
    extra_torque = -b q' to rounding; a state kept by the caller stays as it was; reset restarts."""
    fr = Friction([0.2, 0.1], 0.0)
    plant = MujocoPlant(two_link, 1e-3, friction=fr)
    q, dq, tau = np.array([-0.08, 0.05]), np.array([0.3, -0.2]), np.array([10.0, 2.0])
    plant.reset(q, dq)
    kept = plant.q
    ddq = plant.step(0.0, tau)
    np.testing.assert_array_equal(kept, q)
    np.testing.assert_allclose(ddq, two_link.forward_dynamics(q, dq, tau + fr(q, dq)), rtol=0, atol=1e-12)
    q1, dq1 = rk4_step(two_link, q, dq, tau, 1e-3, fr)
    np.testing.assert_allclose(plant.q, q1, rtol=0, atol=1e-15)  # |q| ~ 0.1: a few ulps
    np.testing.assert_allclose(plant.dq, dq1, rtol=0, atol=1e-13)  # |q'| ~ 30 after one step
    assert abs(plant.q[0] - q[0]) > 1e-5
    plant.q[0] = 1.0  # the caller's copy: the plant's state is not changed through it
    np.testing.assert_allclose(plant.mj_data.qpos, q1, rtol=0, atol=1e-15)
    plant.reset(q, dq)
    np.testing.assert_array_equal(plant.q, q)
    assert plant.n == 2 and plant.joint_names == ("joint1", "joint2") and plant.dt == 1e-3


# ---------------------------------------------------------------------------- what MuJoCo adds
def test_urdf_dynamics_damping_is_applied_unless_asked_not_to(panda):
    """The Panda URDF has <dynamics damping="0.003">: MuJoCo applies it, the Pinocchio plant does not."""
    dq, tau = np.linspace(-1.0, 1.0, 7), np.linspace(1.0, 3.0, 7)
    for urdf_dynamics, damping in ((True, 0.003), (False, 0.0)):
        plant = MujocoPlant(panda, 1e-3, urdf_dynamics=urdf_dynamics)
        plant.reset(READY, dq)
        ref = np.array(panda.forward_dynamics(READY, dq, tau - damping * dq))
        np.testing.assert_allclose(plant.step(0.0, tau), ref, rtol=0, atol=1e-10)
    assert np.abs(ref - panda.forward_dynamics(READY, dq, tau - 0.003 * dq)).max() > 1e-4  # it matters


def test_coulomb_friction_is_mujocos_frictionloss(two_link):
    """MuJoCo's dry friction: a constraint force within [-c, c] that brings the joint to rest.
    Sliding fast it is -c sign(q'), like tanh Coulomb; at rest it resists the acceleration
    (stiction) where tanh(0 / v_eps) = 0 gives nothing."""
    c = np.array([0.3, 0.1])
    plant = MujocoPlant(two_link, 1e-3, friction=Friction(0.0, c))
    m, d = plant.mj_model, plant.mj_data
    q, tau = np.array([0.3, -0.4]), np.array([1.0, 2.0])
    for dq in ([3.0, 3.0], [-3.0, 3.0], [0.1, -0.1], [0.0, 0.0]):
        plant.reset(q, np.array(dq))
        d.qfrc_applied[:] = tau
        mujoco.mj_forward(m, d)
        force = d.qfrc_constraint.copy()
        assert np.all(np.abs(force) <= c * (1 + 1e-12))
        if abs(dq[0]) == 3.0:
            np.testing.assert_allclose(force, -c * np.sign(dq), rtol=1e-9)
        if dq == [0.0, 0.0]:
            np.testing.assert_allclose(np.abs(force), c, rtol=1e-9)  # gravity pulls both: held at full c
            free = two_link.forward_dynamics(q, np.zeros(2), tau)
            assert np.all(force * free < 0)


def test_mujoco_enforces_joint_limits(panda):
    """Joint 4 pushed (gravity compensated + 20 N m) towards its upper limit -0.0698 rad for
    1 s: MuJoCo's soft limit stops it; the Pinocchio RK4 plant goes on."""
    plant = MujocoPlant(panda, 1e-3, urdf_dynamics=False)
    q0 = np.array([0.0, -0.785, 0.0, -0.3, 0.0, 1.571, 0.785])
    plant.reset(q0, np.zeros(7))
    q, dq = q0.copy(), np.zeros(7)
    push = np.zeros(7)
    push[3] = 20.0
    peak = -np.inf
    for k in range(1000):
        plant.step(k * 1e-3, panda.gravity_torque(plant.q) + push)
        peak = max(peak, plant.q[3])
        q, dq = rk4_step(panda, q, dq, panda.gravity_torque(q) + push, 1e-3)
    upper = panda.joints[3].upper
    # soft constraint (solref 0.02 s): an overshoot at impact (measured 0.061 rad), then it
    # rests 0.003 rad past the limit under the 20 N m push
    assert peak - upper < 0.1
    assert abs(plant.q[3] - upper) < 0.01
    assert q[3] - upper > 0.5


def test_contacts_can_be_switched_on(panda):
    plant = MujocoPlant(panda, 1e-3, contacts=True)
    assert plant.mj_model.ngeom > 0 and not plant.mj_model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert MujocoPlant(panda, 1e-3).mj_model.ngeom == 0


# ---------------------------------------------------------------------------- errors
def test_missing_mujoco_is_one_line(monkeypatch, two_link):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # what `import mujoco` does when it is not installed
    with pytest.raises(MissingExtra) as info:
        MujocoPlant(two_link, 1e-3)
    assert str(info.value) == "the MuJoCo plant needs mujoco: pip install 'blf-pin[mujoco]'"


def test_urdf_mujoco_cannot_compile_is_one_line(tmp_path):
    """A massless link moved by a joint (its child carries mass): Pinocchio and blf-pin's URDF
    checks accept it (M0 stays positive definite), MuJoCo does not."""
    path = tmp_path / "massless_link1.urdf"
    path.write_text(TWO_LINK.read_text().replace('<mass value="2.0"/>', '<mass value="0"/>').replace(
        'ixx="0.0004" ixy="0" ixz="0" iyy="0.06125" iyz="0" izz="0.06125"',
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'))
    robot = RobotModel.from_urdf(path)
    with pytest.raises(ModelError) as info:
        MujocoPlant(robot, 1e-3)
    message = str(info.value)
    assert message.startswith(f"{path}: MuJoCo cannot compile this URDF: mass and inertia of moving bodies")
    assert "\n" not in message


# ---------------------------------------------------------------------------- agreement with blf-pin run
def _without_disturbance(name: str, duration: float | None = None):
    data = yaml.safe_load((SCENARIOS / name).read_text())
    del data["disturbance"]
    if duration is not None:
        data["duration"] = duration
    return scenario_from_dict(data, base_dir=SCENARIOS, file=name)


def on_mujoco(scenario, **plant):
    """The same scenario with MuJoCo as its plant engine (plant: {engine: mujoco, ...})."""
    return scenario.replace({"plant": {"engine": "mujoco", **plant}})


@pytest.fixture(scope="module")
def case2_free():
    scenario = _without_disturbance("paper_case2.yaml")
    return scenario, run(scenario)


def test_case2_each_step_of_run_is_mujocos_step(case2_free):
    """From every logged state of `run` (paper case 2, disturbance off, 20 s), one MuJoCo step
    under the logged held torque lands on the next logged state.

    Both are classical RK4 at 1 ms of the same ODE; they differ only by the rounding of two
    ways to compute M^-1 (tau - h): measured max 4.3e-16 (rad and rad/s); 1e-13 leaves 200x."""
    scenario, res = case2_free
    plant = MujocoPlant(scenario.robot, scenario.dt)
    worst = 0.0
    for k in range(res.steps - 1):
        plant.reset(res.q[k], res.dq[k])
        plant.step(k * scenario.dt, res.tau[k])
        worst = max(worst, np.abs(plant.q - res.q[k + 1]).max(), np.abs(plant.dq - res.dq[k + 1]).max())
    assert worst < 1e-13


def test_case2_closed_loop_on_mujoco_is_run(case2_free):
    """Paper case 2 (disturbance off) run for 20 s through `blf_pin.run` with plant: {engine:
    mujoco} reproduces `run` on Pinocchio.

    Measured: max |q diff| 2.8e-17 rad, |q' diff| 4.3e-16 rad/s (the loop contracts: rounding
    does not accumulate). The bounds are 1e-12 and 1e-11; a link 2 only 0.01 % heavier in
    MuJoCo already moves q by 8.4e-7 rad (checked below over 5 s), so the test would see
    any modelling difference."""
    scenario, res = case2_free
    muj = run(on_mujoco(scenario))
    assert muj.failure is None and muj.steps == res.steps
    assert np.abs(muj.q - res.q).max() < 1e-12
    assert np.abs(muj.dq - res.dq).max() < 1e-11
    short = _without_disturbance("paper_case2.yaml", duration=5.0)
    heavier = run(on_mujoco(short, scale={"mass": {"link2": 1.0001}}))
    assert np.abs(heavier.q - res.q[:heavier.steps]).max() > 1e-8


def test_case2_open_loop_replay_agrees_until_instability_amplifies_rounding(case2_free):
    """The logged torques replayed open loop on MuJoCo: the free arm is unstable (gravity,
    e-folding in 0.6-0.8 s), so rounding differences grow: measured 2.7e-13 rad at 5 s, 1.3e-9 at
    10 s, 5.9e-4 at 20 s. Over the first 5 s the bound is 1e-10 rad (300x the measurement)."""
    scenario, res = case2_free
    plant = MujocoPlant(scenario.robot, scenario.dt)
    plant.reset(res.q[0], res.dq[0])
    steps = int(round(5.0 / scenario.dt))
    worst = 0.0
    for k in range(steps):
        plant.step(k * scenario.dt, res.tau[k])
        worst = max(worst, np.abs(plant.q - res.q[k + 1]).max())
    assert worst < 1e-10


def test_panda_closed_loop_on_mujoco_is_run():
    """The Panda scenario (disturbance off, 3 s) through `run` on MuJoCo, the URDF's joint damping
    ignored (plant.urdf_dynamics: false): measured max |q diff| 4.4e-16 rad, |q' diff| 2.1e-15
    rad/s; bounds 1e-12 and 1e-11. With the damping (0.003 N m s/rad) MuJoCo's arm is another
    arm: the difference is then far above the bound."""
    scenario = _without_disturbance("panda_tracking.yaml", duration=3.0)
    res = run(scenario)
    muj = run(on_mujoco(scenario, urdf_dynamics=False))
    assert np.abs(muj.q - res.q).max() < 1e-12
    assert np.abs(muj.dq - res.dq).max() < 1e-11
    damped = run(on_mujoco(scenario))
    assert np.abs(damped.q - res.q).max() > 1e-9
