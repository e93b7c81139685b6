"""Feasibility before the run (issue 9.3): the torque the reference alone needs vs the effort."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import SCENARIOS, closed_form_C, closed_form_G, closed_form_M

import blf_pin
from blf_pin import Sinusoid, load_scenario, run
from blf_pin.feasibility import check_scenario, reference_torque
from blf_pin.signals import Disturbance

SECTION6_REF = Sinusoid([0.5, -0.1], [0.4, 0.3], [1.0, 2.0], 0.0)
SECTION6_DIST = Disturbance(M0=Sinusoid(0.0, 0.3, 1.0, [0.0, math.pi / 2]),
                            C0=Sinusoid(0.0, 0.3, 0.5, [math.pi / 2, 0.0]), torque=Sinusoid.constant([1.5, -0.8]))


def test_reference_torque_is_the_closed_form_inverse_dynamics_plus_the_disturbance_bound(two_link):
    # ID along x_d = M0 x_d'' + C0 x_d' + G0 with the 2-link closed form (1e-10: Pinocchio's
    # rounding), the bound |M0 a| + |C0 b| + |d| along x_d, per joint, and ID - f.
    t = np.linspace(0.0, 10.0, 201)
    R = SECTION6_REF.sample(t)
    need = reference_torque(two_link, t, R, SECTION6_DIST)
    a, b, d = (s.sample(t).value for s in (SECTION6_DIST.M0, SECTION6_DIST.C0, SECTION6_DIST.torque))
    for k in range(len(t)):
        x, v, acc = R.value[k], R.d1[k], R.d2[k]
        M, C = closed_form_M(x), closed_form_C(x, v)
        np.testing.assert_allclose(need.inverse_dynamics[k], M @ acc + C @ v + closed_form_G(x), rtol=0, atol=1e-10)
        bound = np.abs(M @ a[k]) + np.abs(C @ b[k]) + np.abs(d[k])
        np.testing.assert_allclose(need.disturbance[k], bound, rtol=0, atol=1e-10)
        f = M @ a[k] + C @ b[k] + d[k]
        np.testing.assert_allclose(need.tracking[k], need.inverse_dynamics[k] - f, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(need.need, np.abs(need.inverse_dynamics) + need.disturbance)
    np.testing.assert_array_equal(need.effort, [200.0, 200.0])  # two_link.urdf's effort limits
    assert need.excess() is None


def test_excess_names_joint_time_and_ratio():
    t = np.arange(0, 5001) * 1e-3
    model = load_scenario(SCENARIOS / "paper_case2.yaml").robot
    need = reference_torque(model, t, SECTION6_REF.sample(t), SECTION6_DIST, effort=np.array([5.0, 1.0]))
    ex = need.excess()
    assert ex is not None
    ratio = need.need / np.array([5.0, 1.0])
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    assert (ex.joint, ex.t, ex.ratio) == (j, t[k], ratio[k, j])
    assert ex.ratio > 1 and ex.need == pytest.approx(ex.ratio * ex.effort)
    first = np.flatnonzero((ratio > 1).any(axis=1))[0]
    assert ex.t_first == t[first]
    line = ex.describe(model.joint_names)
    assert model.joint_names[ex.joint] in line and f"{ex.ratio:.3g}" in line and "\n" not in line


def test_the_check_against_the_closed_loop_under_clipping(two_link):
    # DESIGN.md section 6's run under |tau| <= effort (clip), 3 s. (9.5, 2.5) N m: the
    # reference fits and q stays inside. (9.5, 1) N m: joint 2 cannot hold the arm against
    # gravity and the 0.8 N m load, the check names it, and q leaves its range: no controller
    # keeps a bound the actuators cannot hold. (4.5, 2.5) N m: exact tracking is impossible at
    # t = 0 (|ID - f| > 4.5 on joint 1) and the check says so, yet q, lagging x_d, stays inside:
    # the check is about tracking, not a verdict on the bound.
    t = np.arange(0, 3001) * 1e-3
    R = SECTION6_REF.sample(t)
    outcome = {}
    for effort in ((9.5, 2.5), (9.5, 1.0), (4.5, 2.5)):
        need = reference_torque(two_link, t, R, SECTION6_DIST, effort=np.array(effort))
        s = load_scenario(SCENARIOS / "joint_limits_2link.yaml").replace(
            {"actuators": {"effort": list(effort), "saturation": "clip"}}, duration=3.0)
        r = run(s)  # the shipped section-6 scenario, clipped
        outcome[effort] = (need.excess(), need.excess(exact=True), r.completed)
        # the scenario-level check (a 2001-point grid, the scenario's effort) finds the same
        for mine, full in zip(check_scenario(s), outcome[effort][:2], strict=True):
            assert (mine is None) == (full is None)
            if full is not None:
                assert mine.joint == full.joint and mine.ratio == pytest.approx(full.ratio, rel=1e-3)
    assert outcome[(9.5, 2.5)] == (None, None, True)
    bound, exact, completed = outcome[(9.5, 1.0)]
    assert bound.joint == 1 and exact.joint == 1 and exact.ratio > 1.5 and not completed
    bound, exact, completed = outcome[(4.5, 2.5)]
    assert exact.joint == 0 and exact.t_first == 0.0 and exact.ratio <= bound.ratio and completed


@pytest.fixture(scope="module")
def panda():
    return blf_pin.load_robot(example="panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])


def test_panda_reference_of_the_shipped_scenario_fits_its_effort_limits(panda):
    s = load_scenario(SCENARIOS / "panda_tracking.yaml")
    t = np.arange(0, 10001) * 1e-3
    need = reference_torque(panda, t, s.reference.sample(t), s.disturbance)
    np.testing.assert_array_equal(need.effort, [87.0] * 4 + [12.0] * 3)
    assert need.excess() is None
    assert 0.2 < need.ratio.max() < 0.4  # measured 0.28 (joint 6, 12 N m): a real margin, not zero
    # RNEA along x_d agrees with M0 x_d'' + C0 x_d' + G0 from the model's separate terms
    R = s.reference.sample(t[::500])
    for k in range(len(R.value)):
        x, v, acc = R.value[k], R.d1[k], R.d2[k]
        direct = panda.mass_matrix(x) @ acc + panda.coriolis_matrix(x, v) @ v + panda.gravity_torque(x)
        np.testing.assert_allclose(need.inverse_dynamics[500 * k], direct, rtol=0, atol=1e-9)


def test_panda_fast_shoulder_reference_is_named_infeasible(panda):
    # The same posture with shoulder and elbow swinging 0.8 rad at 7 rad/s: the inertial and
    # Coriolis torque alone exceed panda_joint2's 87 N m (measured 1.26 x), and the check names
    # it and a time; the other joints still fit.
    s = load_scenario(SCENARIOS / "panda_tracking.yaml")
    fast = Sinusoid(s.reference.offset, [0.3, 0.8, 0.3, 0.8, 0.3, 0.3, 0.3], [0.6, 7.0, 0.7, 7.0, 0.9, 0.8, 1.0],
                    s.reference.phase)
    t = np.arange(0, 2001) * 1e-3
    need = reference_torque(panda, t, fast.sample(t), s.disturbance)
    ex = need.excess()
    assert ex is not None and panda.joint_names[ex.joint] == "panda_joint2"
    assert ex.effort == 87.0 and 1.1 < ex.ratio < 1.4
    assert np.delete(need.ratio, 1, axis=1).max() < 1.0
    assert "panda_joint2" in ex.describe(panda.joint_names)
