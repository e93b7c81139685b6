"""Plants that are not the model: mass scale, payload, armature, another URDF; friction,
sensing, and the true lumped disturbance f = M0 q'' + C0 q' + G0 - tau."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from reference import I2, M2, SCENARIOS, TWO_LINK, closed_form_terms

from blf_pin import run
from blf_pin.exceptions import BlfWarning, ModelError
from blf_pin.friction import DEFAULT_V_EPS, Friction
from blf_pin.mismatch import Mismatch, Payload, edit_urdf, lumped_disturbance, plant_model
from blf_pin.model import RobotModel, load_robot
from blf_pin.scenario import scenario_from_dict
from blf_pin.sensing import Sensing

RNG = np.random.default_rng(10)
STATES = [(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2)) for _ in range(40)]


def _terms(model: RobotModel, q, dq):
    return model.mass_matrix(q), np.array(model.nonlinear_effects(q, dq))


# ---------------------------------------------------------------------------- mass scale, payload
def test_scaled_link_matches_the_closed_form(two_link):
    plant = plant_model(two_link, Mismatch(mass_scale={"link2": 1.3}))
    for q, dq in STATES:
        M, h = _terms(plant, q, dq)
        M_ref, h_ref = closed_form_terms(q, dq, m2=1.3 * M2, i2=1.3 * I2)
        # eq. 51 evaluated twice in double precision: agreement to rounding (|M| ~ 0.5, |h| ~ 20)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-11)
    # the nominal model is untouched
    np.testing.assert_allclose(two_link.mass_matrix(STATES[0][0]), closed_form_terms(*STATES[0])[0], atol=1e-12)


def test_payload_is_one_rigid_body_with_its_link(two_link):
    """Point mass 0.5 kg at the tip (com 0.31 m along link 2), then a small body of its own inertia."""
    for inertia in (0.0, 2e-3):
        payload = Payload("link2", 0.5, (0.31, 0.0, 0.0), (inertia, inertia, inertia))
        plant = plant_model(two_link, Mismatch(mass_scale={"link2": 1.3}, payloads=(payload,)))
        for q, dq in STATES:
            M, h = _terms(plant, q, dq)
            M_ref, h_ref = closed_form_terms(q, dq, m2=1.3 * M2, i2=1.3 * I2, payload_mass=0.5,
                                             payload_at=0.31, payload_inertia=inertia)
            np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-11)


def test_edit_urdf_equals_a_hand_edited_file(tmp_path, two_link):
    """scale.mass on link2 gives the model of a URDF whose link 2 was edited by hand."""
    text = TWO_LINK.read_text()
    heavy = text.replace('<mass value="0.85"/>', '<mass value="1.105"/>').replace(
        'ixx="0.00017" ixy="0" ixz="0" iyy="0.02042125" iyz="0" izz="0.02042125"',
        'ixx="0.000221" ixy="0" ixz="0" iyy="0.026547625" iyz="0" izz="0.026547625"')
    assert heavy != text
    path = tmp_path / "two_link_heavy.urdf"
    path.write_text(heavy)
    by_file = plant_model(two_link, urdf=path)
    by_scale = plant_model(two_link, Mismatch(mass_scale={"link2": 1.3}))
    for q, dq in STATES[:10]:
        np.testing.assert_allclose(by_file.mass_matrix(q), by_scale.mass_matrix(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(by_file.nonlinear_effects(q, dq), by_scale.nonlinear_effects(q, dq),
                                   rtol=0, atol=1e-13)
    assert "payload" not in edit_urdf(two_link.urdf_xml, Mismatch(mass_scale={"link2": 1.3}))


def test_armature_enters_crba_aba_and_rnea(two_link):
    a = np.array([0.01, 0.02])
    plant = plant_model(two_link, Mismatch(armature=a))
    by_name = plant_model(two_link, Mismatch(armature={"joint2": 0.02, "joint1": 0.01}))
    np.testing.assert_array_equal(plant.armature, a)
    np.testing.assert_array_equal(by_name.armature, a)
    assert not np.any(two_link.armature)
    tau = np.array([1.5, -0.7])
    for q, dq in STATES:
        M = plant.mass_matrix(q)
        np.testing.assert_allclose(M, two_link.mass_matrix(q) + np.diag(a), rtol=0, atol=1e-14)
        ddq = np.array(plant.forward_dynamics(q, dq, tau))
        # ABA against an independent solve with CRBA + armature; RNEA inverts it
        np.testing.assert_allclose(ddq, np.linalg.solve(M, tau - plant.nonlinear_effects(q, dq)), rtol=1e-11,
                                   atol=1e-10)
        np.testing.assert_allclose(plant.inverse_dynamics(q, dq, ddq), tau, rtol=0, atol=1e-11)


def test_another_robot_as_the_plant_keeps_locks_and_gravity():
    """Panda with fingers locked, gravity along x: the derived plant keeps both; a payload on the hand."""
    robot = load_robot(example="panda", locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
                       gravity=[9.81, 0.0, 0.0])
    plant = plant_model(robot, Mismatch(payloads=(Payload("panda_hand", 1.0, (0.0, 0.0, 0.1)),)))
    assert plant.joint_names == robot.joint_names
    assert plant.locked == robot.locked
    np.testing.assert_array_equal(plant.gravity, [9.81, 0.0, 0.0])
    q = np.array([0.08, -0.621, 0.302, -2.107, 0.373, 1.671, 0.927])
    M0, M = robot.mass_matrix(q), plant.mass_matrix(q)
    assert np.all(np.linalg.eigvalsh(M - M0) > -1e-12)  # a payload only adds inertia (PSD difference)
    # the hand carries 1 kg more: the static torque changes by J^T m g at the payload's centre
    assert np.abs(plant.gravity_torque(q) - robot.gravity_torque(q)).max() > 0.1


@pytest.mark.parametrize("mismatch, words", [
    (Mismatch(mass_scale={"link3": 1.1}), ["'link3'", "does not exist", "did you mean", "link1, link2"]),
    (Mismatch(payloads=(Payload("lnk2", 0.5),)), ["payload", "'lnk2'", "did you mean 'link2'"]),
    (Mismatch(mass_scale={"base_link": 2.0}), ["'base_link'", "no <inertial>"]),
    (Mismatch(armature=[0.1]), ["armature", "2 finite values"]),
    (Mismatch(armature={"joint3": 0.1}), ["armature", "'joint3'", "joint1, joint2"]),
])
def test_bad_mismatch_is_one_clear_line(two_link, mismatch, words):
    with pytest.raises(ModelError) as info:
        plant_model(two_link, mismatch)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_mismatch_values_are_checked():
    with pytest.raises(ModelError, match="mass scale of link 'link2'"):
        Mismatch(mass_scale={"link2": 0.0})
    with pytest.raises(ModelError, match="mass must be"):
        Payload("link2", -1.0)
    with pytest.raises(ModelError, match=r"inertia must be \[ixx, iyy, izz\] >= 0"):
        Payload("link2", 1.0, inertia=(1.0, -0.1, 0.1))  # not positive semi-definite
    with pytest.raises(ModelError, match="com must be"):
        Payload("link2", 1.0, com=(0.0, 1.0))


def test_an_impossible_payload_inertia_is_a_warning_and_its_dynamics_as_written(two_link):
    """(1.0, 0.1, 0.1) kg m^2 breaks the triangle inequality but is positive definite: the plant
    carries it as written (a payload adds a PSD term to M), with one warning naming it."""
    payload = Payload("link2", 1.0, inertia=(1.0, 0.1, 0.1))
    plant = plant_model(two_link, Mismatch(payloads=(payload,)))
    (warning,) = [w for w in plant.warnings if "triangle inequality" in w]
    assert "payload on 'link2'" in warning and "[1.0, 0.1, 0.1]" in warning and "as written" in warning
    # planar arm, axes -y: the payload at link2's origin adds its iyy = 0.1 (and its mass at r = 0) to M[1, 1]
    q = np.array([0.4, -0.3])
    M0, M = two_link.mass_matrix(q), plant.mass_matrix(q)
    np.testing.assert_allclose((M - M0)[1, 1], 0.1, rtol=1e-12)
    # a short run of the formula-free plant works
    data = {**yaml.safe_load((SCENARIOS / "paper_case2.yaml").read_text()), "duration": 0.05,
            "plant": {"payload": {"link": "link2", "mass": 1.0, "inertia": [1.0, 0.1, 0.1]}}}
    with pytest.warns(BlfWarning, match="payload on 'link2'.*triangle inequality"):
        s = scenario_from_dict(data, base_dir=SCENARIOS, file="<payload>")
    assert run(s).completed


def test_plant_joints_must_match_the_robot(two_link):
    with pytest.raises(ModelError) as info:
        plant_model(two_link, example="panda", locked_joints={"panda_finger_joint2": 0.0})  # the mimic finger locked
    message = str(info.value)
    assert "['joint1', 'joint2']" in message and "'panda_joint1'" in message and "\n" not in message
    with pytest.raises(ModelError, match="locked joint 'panda_finger_joint1' does not exist"):
        plant_model(load_robot(example="panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]),
                    urdf=TWO_LINK)


# ---------------------------------------------------------------------------- lumped disturbance
def _formula_acceleration(model, q, dq, tau, a, b):
    """The formula plant (simulate.py): q'' = a + ABA(q, q', tau + C0 b), i.e. f = M0 a + C0 b."""
    return a + model.forward_dynamics(q, dq, tau + model.coriolis_matrix(q, dq) @ b)


def test_lumped_disturbance_of_the_formula_plant_is_eq_54(two_link):
    """f = M0 q'' + C0 q' + G0 - tau equals M0 a(t) + C0 b(t) (paper eq. 54) to rounding."""
    for i, (q, dq) in enumerate(STATES):
        t = 0.37 * i
        a = 0.3 * np.array([np.sin(t), np.cos(t)])
        b = 0.3 * np.array([np.cos(0.5 * t), np.sin(0.5 * t)])
        tau = RNG.uniform(-20, 20, 2)
        ddq = _formula_acceleration(two_link, q, dq, tau, a, b)
        f = lumped_disturbance(two_link, q, dq, ddq, tau)
        formula = two_link.mass_matrix(q) @ a + two_link.coriolis_matrix(q, dq) @ b
        # ABA then RNEA of torques up to ~40 N m: rounding ~1e-14 relative
        np.testing.assert_allclose(f, formula, rtol=0, atol=1e-11)


def test_lumped_disturbance_of_a_heavier_link_is_the_model_difference(two_link):
    """For link 2 30 % heavier, f = (M0 - M_p) q'' + (h0 - h_p) with the plant's q''.

    (The plant obeys M_p q'' + h_p = tau; the nominal form M0 q'' + h0 = tau + f then gives
    f = M0 q'' + h0 - M_p q'' - h_p: a heavier plant makes f oppose its acceleration.)"""
    plant = plant_model(two_link, Mismatch(mass_scale={"link2": 1.3}))
    for q, dq in STATES:
        tau = RNG.uniform(-20, 20, 2)
        ddq = np.array(plant.forward_dynamics(q, dq, tau))
        f = lumped_disturbance(two_link, q, dq, ddq, tau)
        M0, h0 = closed_form_terms(q, dq)
        Mp, hp = closed_form_terms(q, dq, m2=1.3 * M2, i2=1.3 * I2)
        expected = (M0 - Mp) @ ddq + (h0 - hp)
        # |q''| up to ~1e3 rad/s^2 at these states: 1e-12 relative to |M| |q''|
        np.testing.assert_allclose(f, expected, rtol=0, atol=1e-9 * max(1.0, np.abs(ddq).max()))
        assert np.abs(f).max() > 1e-3  # the difference is really there


# ---------------------------------------------------------------------------- friction
def test_friction_opposes_motion_with_the_stated_law():
    fr = Friction([0.2, 0.1], [0.3, 0.1])
    q = np.zeros(2)
    for dq in (np.array([0.5, -0.2]), np.array([-3.0, 1e-4]), np.array([DEFAULT_V_EPS, -DEFAULT_V_EPS])):
        tau = fr(q, dq)
        np.testing.assert_allclose(tau, -(np.array([0.2, 0.1]) * dq + np.array([0.3, 0.1]) * np.tanh(dq / 0.01)),
                                   rtol=1e-15)
        assert np.all(tau * dq < 0)
    np.testing.assert_array_equal(fr(q, np.zeros(2)), [0.0, 0.0])
    # fully developed Coulomb well above v_eps: within 1e-12 of -(b q' + c sign q')
    np.testing.assert_allclose(fr(q, np.array([1.0, -1.0])), [-0.5, 0.2], rtol=0, atol=1e-12)
    # slope at rest = b + c / v_eps (central difference, step 1e-7 of v_eps)
    h = 1e-9
    slope = -(fr(q, np.full(2, h)) - fr(q, np.full(2, -h))) / (2 * h)
    np.testing.assert_allclose(slope, fr.max_slope, rtol=1e-6)
    np.testing.assert_allclose(fr.max_slope, [0.2 + 30.0, 0.1 + 10.0])


def test_friction_checks_its_values():
    assert Friction(0.1, 0.2, n=3).viscous.shape == (3,)
    with pytest.raises(ValueError, match="coulomb has 3 values, expected 2"):
        Friction([0.1, 0.1], [0.1, 0.2, 0.3], n=2)
    with pytest.raises(ValueError, match="viscous must be finite and >= 0"):
        Friction([-0.1, 0.1])
    with pytest.raises(ValueError, match="v_eps"):
        Friction(0.1, 0.1, v_eps=0.0)


# ---------------------------------------------------------------------------- sensing
def _states(k: int, n: int = 2):
    return np.full(n, 0.1 * k), np.full(n, -1.0 * k)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_sensing_delays_by_whole_steps_and_repeats_the_initial_state(delay):
    s = Sensing(2, delay_steps=delay)
    s.reset(*_states(0))
    for k in range(12):
        q, dq = s.measure(*_states(k))
        q_ref, dq_ref = _states(max(k - delay, 0))
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_array_equal(dq, dq_ref)
        q[:] = 99.0  # the caller owns what it got: the buffer is not aliased
    s.reset(*_states(5))
    np.testing.assert_array_equal(s.measure(*_states(6))[0], _states(5 if delay else 6)[0])


def test_sensing_noise_has_the_given_std_and_is_reproducible():
    n, steps = 3, 20000
    std_q, std_dq = np.array([1e-4, 2e-4, 0.0]), 1e-3
    s = Sensing(n, noise_q=std_q, noise_dq=std_dq, delay_steps=1, seed=3)
    q0, dq0 = np.array([0.1, -0.2, 0.3]), np.zeros(n)
    s.reset(q0, dq0)
    w = np.array([np.concatenate(s.measure(q0, dq0)) - np.concatenate([q0, dq0]) for _ in range(steps)])
    sample = w.std(axis=0)
    expected = np.concatenate([std_q, np.full(n, std_dq)])
    # the relative standard error of a std estimate from N samples is 1/sqrt(2N) = 0.5 %: 3 % is 6 sigma
    np.testing.assert_allclose(sample[expected > 0], expected[expected > 0], rtol=0.03)
    assert np.all(w[:, expected == 0] == 0.0)
    assert np.all(np.abs(w.mean(axis=0)) <= 6 * expected / np.sqrt(steps) + 1e-300)
    # reproducible for a seed, different for another
    s.reset(q0, dq0)
    again = np.array([np.concatenate(s.measure(q0, dq0)) - np.concatenate([q0, dq0]) for _ in range(steps)])
    np.testing.assert_array_equal(again, w)
    other = Sensing(n, noise_q=std_q, noise_dq=std_dq, delay_steps=1, seed=4)
    other.reset(q0, dq0)
    assert not np.array_equal(np.concatenate(other.measure(q0, dq0)), np.concatenate([q0, dq0]) + w[0])


def test_sensing_checks_its_values():
    with pytest.raises(ValueError, match="delay_steps"):
        Sensing(2, delay_steps=-1)
    with pytest.raises(ValueError, match="delay_steps"):
        Sensing(2, delay_steps=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="noise q must be one value or 2 values"):
        Sensing(2, noise_q=[1e-4, 1e-4, 1e-4])
    with pytest.raises(ValueError, match="noise dq"):
        Sensing(2, noise_dq=-1.0)
