"""Dynamics identities of the Pinocchio model and agreement with the 2-link closed form."""

from __future__ import annotations

import numpy as np
import pytest
from reference import TWO_LINK, closed_form_C, closed_form_G, closed_form_M

from blf_pin.exceptions import ModelError
from blf_pin.model import RobotModel, load_robot

RNG = np.random.default_rng(20231)
STATES = [(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-5, 5, 2)) for _ in range(120)]


def test_urdf_matches_paper_eq51_at_random_states(two_link):
    # 1e-10: the closed form and Pinocchio agree to rounding (entries are O(1e-1..1e1)).
    for q, dq in STATES:
        np.testing.assert_allclose(two_link.mass_matrix(q), closed_form_M(q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(two_link.coriolis_matrix(q, dq), closed_form_C(q, dq), rtol=0, atol=1e-10)
        np.testing.assert_allclose(two_link.gravity_torque(q), closed_form_G(q), rtol=0, atol=1e-10)


def test_misprinted_G11_differs_from_the_urdf(two_link):
    # The paper's printed (m1 r2 + m2 l1) g cos q1 is not what the arm has: the test above
    # would fail with it. Here we show the difference is far above rounding.
    from reference import GRAV, L1, M1, M2, R2

    q = np.array([0.3, 0.2])
    printed = (M1 * R2 + M2 * L1) * GRAV * np.cos(q[0]) + M2 * R2 * GRAV * np.cos(q.sum())
    assert abs(printed - two_link.gravity_torque(q)[0]) > 0.1


def test_mass_matrix_symmetric_positive_definite(two_link):
    for q, _ in STATES[:30]:
        M = two_link.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 0


@pytest.mark.parametrize("example", ["ur5", "panda"])
def test_crba_returns_the_whole_symmetric_matrix(example):
    # RobotModel uses pin.crba's result as is, in mass_matrix and in the step's terms: a
    # Pinocchio whose binding left the lower triangle unfilled would give a wrong M0. Exactly
    # symmetric, at random configurations, in both routes.
    # (the Panda's mimic fingers locked: blf-pin refuses mimic joints)
    lock = ["panda_finger_joint1", "panda_finger_joint2"] if example == "panda" else None
    robot = load_robot(example=example, locked_joints=lock)
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, dq = rng.uniform(-1.5, 1.5, robot.n), rng.uniform(-1, 1, robot.n)
        M = robot.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.count_nonzero(np.triu(M, 1)) > robot.n  # coupled joints: the symmetry is not trivial
        np.testing.assert_array_equal(robot.dynamics_terms(q, dq, coriolis=False).M, M)


@pytest.mark.parametrize("robot_args", [dict(urdf=TWO_LINK), dict(example="ur5")], ids=["two_link", "ur5"])
def test_Mdot_minus_2C_is_skew(robot_args):
    robot = load_robot(**robot_args)
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(10):
        q, dq = rng.uniform(-1, 1, robot.n), rng.uniform(-2, 2, robot.n)
        Mdot = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        S = Mdot - 2 * robot.coriolis_matrix(q, dq)
        # central difference error ~ h^2 |M'''| plus rounding 1e-16 / h ~ 1e-10
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-8)


def test_rnea_aba_and_gravity_consistent(two_link):
    z = np.zeros(2)
    for q, dq in STATES[:30]:
        np.testing.assert_allclose(two_link.inverse_dynamics(q, z, z), two_link.gravity_torque(q), atol=1e-12)
        ddq = np.array([0.7, -1.3])
        tau = two_link.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(two_link.forward_dynamics(q, dq, tau), ddq, atol=1e-10)
        np.testing.assert_allclose(two_link.nonlinear_effects(q, dq),
                                   closed_form_C(q, dq) @ dq + closed_form_G(q), atol=1e-10)
        np.testing.assert_allclose(two_link.momentum(q, dq), closed_form_M(q) @ dq, atol=1e-12)


def test_joint_info_from_urdf(two_link):
    assert two_link.joint_names == ("joint1", "joint2")
    assert [j.effort for j in two_link.joints] == [200.0, 200.0]
    assert two_link.joints[0].lower == pytest.approx(-3.14159265)


def test_missing_urdf_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        RobotModel.from_urdf(tmp_path / "nope.urdf")


def test_locked_joints_reduce_the_model():
    panda = load_robot(example="panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert panda.n == 7
    with pytest.raises(ModelError, match="does not exist; joints are"):
        load_robot(example="panda", locked_joints=["panda_fingerjoint1"])


@pytest.mark.parametrize("robot_args", [dict(urdf=TWO_LINK), dict(example="panda", locked_joints=["panda_finger_joint2"])], ids=["two_link", "panda"])
def test_dynamics_terms_are_those_of_the_state_asked_for(robot_args):
    # The hot loop's one-call terms must be M0, C0 q' + G0 and C0 at (q, q'), whatever was
    # computed before (Pinocchio's data is shared: computeAllTerms, for one, leaves data.C stale).
    robot = load_robot(**robot_args)
    rng = np.random.default_rng(17)
    h = 1e-6
    for _ in range(10):
        q, dq = rng.uniform(-1, 1, robot.n), rng.uniform(-3, 3, robot.n)
        robot.coriolis_matrix(q + 0.5, dq - 1.0)  # leave other values in the data
        robot.mass_matrix(q - 0.3)
        M, nle, C = (np.array(x) for x in robot.dynamics_terms(q, dq))
        np.testing.assert_allclose(M, robot.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(nle, C @ dq + robot.gravity_torque(q), atol=1e-10)
        Mdot = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        np.testing.assert_allclose(Mdot, C + C.T, atol=1e-7)  # Pinocchio's C0: M0' = C0 + C0^T
    assert robot.dynamics_terms(q, dq, coriolis=False).C is None
