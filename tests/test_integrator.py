"""The plant integrator on its own: every logged step against the exact flow of its held torque.

The simulator holds tau_k over [t_k, t_k + dt) and integrates M0 q'' + C0 q' + G0 = tau_k + f
over the step. Here each step of a finished run is re-integrated from the package's own
(q_k, q'_k), with the package's logged tau_k and the disturbance re-evaluated continuously,
by scipy's DOP853 on the closed-form 2-link dynamics (tests/reference_law.py); the package's
(q_{k+1}, q'_{k+1}) must be that exact flow up to RK4's local error. The controller does not
enter: a wrong law leaves this test passing, a wrong integrator fails it.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import SCENARIOS, closed_form_C, closed_form_G, closed_form_M
from reference_law import Setup, arm_rhs_batch, arm_terms, exact_steps

from blf_pin import run
from blf_pin.scenario import scenario_from_dict

# RK4's local error over a step of length h is O(h^5); relative to the step's increment
# |y_{k+1} - y_k| = O(h |y'|) it is O((h lam)^4) / 120, lam the fastest rate at which the
# plant's vector field changes along the step. The fastest here is case 3's first step (the
# arm at rest receives 35 N m: q'' ~ 1e3 rad/s^2, q' reaches 1 rad/s within the step), lam of a
# few tens of 1/s: (1e-3 * 60)^4 / 120 ~ 1e-7. So per step and per component kind (q, q'):
#     |package - exact| <= 1e-7 |increment| + 1e-14,
# the floor being rounding of O(1) values over a step (~50 ulps; DOP853's own error is
# checked below to be < 1e-15). Measured: at most 1.7e-8 relative (case 3, steps 0-1),
# 3e-13 relative as the median, i.e. absolute 2e-12 rad and 3.3e-9 rad/s at case 3's first
# step and rounding (1e-16) after 0.1 s. A second-order scheme (RK4 weights (1, 1, 1, 1)/4)
# is off by 1e-7..1.7e-4 relative at every step.
REL_LOCAL = 1e-7
FLOOR = 1e-14


def fast_motion(dt: float, duration: float) -> dict:
    """A 2-link scenario with fast, steady motion (errors of RK4 spread over the whole run)."""
    return {
        "name": "fast_motion", "robot": {"urdf": "../urdf/two_link.urdf"}, "duration": duration, "dt": dt,
        "reference": {"amplitude": [0.8, 1.2], "frequency": [2.0, 3.0]},
        "constraint": {"k_c": 2.0},
        "controller": {"k1": 5.0, "K2": 10.0},
        "observer": {"kf": 20.0},
        "disturbance": {"torque": [0.8, -0.4], "M0": {"amplitude": 0.3, "frequency": 1.0},
                        "C0": {"amplitude": 0.3, "frequency": 0.5, "phase": [1.5707963267948966, 0.0]}},
    }


def local_errors(data: dict, r) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Package minus exact flow at every step (q, q'), and the steps' increments, each (steps, 2)."""
    dt = float(data["dt"])
    q1, dq1 = exact_steps(data, r.t[:-1], r.q[:-1], r.dq[:-1], r.tau[:-1], dt)
    return r.q[1:] - q1, r.dq[1:] - dq1, r.q[1:] - r.q[:-1], r.dq[1:] - r.dq[:-1]


def test_reference_arm_is_the_closed_form():
    # The float and batch forms of tests/reference_law.py are tests/reference.py's closed form
    # (1e-13: rounding of entries up to ~10 in different operation orders).
    rng = np.random.default_rng(14)
    q, dq, tau = rng.uniform(-3, 3, (50, 2)), rng.uniform(-5, 5, (50, 2)), rng.uniform(-20, 20, (50, 2))
    setup = Setup.read(fast_motion(1e-3, 1.0))
    t = rng.uniform(0, 20, 50)
    batch = arm_rhs_batch(setup, t, q, dq, tau)
    for i in range(50):
        m, c, g = arm_terms(*q[i], *dq[i])
        M, C, G = closed_form_M(q[i]), closed_form_C(q[i], dq[i]), closed_form_G(q[i])
        np.testing.assert_allclose([[m[0], m[1]], [m[1], m[2]]], M, rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.reshape(c, (2, 2)), C, rtol=0, atol=1e-13)
        np.testing.assert_allclose(g, G, rtol=0, atol=1e-13)
        a = 0.3 * np.sin(1.0 * t[i] + np.zeros(2))
        b = 0.3 * np.sin(0.5 * t[i] + np.array([np.pi / 2, 0.0]))
        f = M @ a + C @ b + np.array([0.8, -0.4])
        ddq = np.linalg.solve(M, tau[i] + f - C @ dq[i] - G)
        np.testing.assert_allclose(batch[i], ddq, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("case", [1, 2, 3])
def test_every_step_is_the_exact_flow_of_its_held_torque(paper_transients, case):
    # the first 2 s (conftest.TRANSIENT) hold every large local error: after 0.1 s they are at
    # rounding (measured over the whole 20 s: 1e-16 rad, 8e-15 rad/s)
    data, r = paper_transients[case]
    assert r.completed and r.failure is None
    eq, edq, inc_q, inc_dq = local_errors(data, r)
    # the reference is converged: forcing DOP853 to four sub-steps per step moves its result
    # by less than a tenth of the tolerance (checked on the transient's first 300 steps)
    sl, dt = slice(0, 300), float(data["dt"])
    q4, dq4 = exact_steps(data, r.t[sl], r.q[sl], r.dq[sl], r.tau[sl], dt, max_step=dt / 4)
    for moved, inc in ((r.q[1:301] - q4 - eq[sl], inc_q[sl]), (r.dq[1:301] - dq4 - edq[sl], inc_dq[sl])):
        assert np.all(np.abs(moved) <= 0.1 * (REL_LOCAL * np.max(np.abs(inc), axis=1, keepdims=True) + FLOOR))
    for err, inc, what in ((eq, inc_q, "q"), (edq, inc_dq, "dq")):
        scale = REL_LOCAL * np.max(np.abs(inc), axis=1, keepdims=True) + FLOOR
        ratio = np.abs(err) / scale
        k = int(np.argmax(np.max(ratio, axis=1)))
        assert ratio.max() <= 1.0, (f"{what}: step {k} (t = {r.t[k]:.4g} s) is off the exact flow by {err[k]} "
                                    f"(increment {inc[k]})")


def test_the_plant_integrator_is_fourth_order():
    # Global error of the plant integration alone over a fixed window: the sum over its steps
    # of the local errors (each step restarts from the package's state, so the controller and
    # the loop's sensitivity do not enter). For a method of order p, (T/h) steps of local error
    # C h^(p+1) sum to C T h^p: RK4 divides it by 2^4 = 16 per halving of dt. The band 15-17:
    # the O(h^6) term of the local error changes the ratio by O(h lam) ~ 1 %, and the closed
    # loops at 2, 1 and 0.5 ms pass through states that differ by O(dt) ~ 1e-3 relative
    # (measured: 15.95-16.01 for q and q'). Orders 2, 3, 5 would give 4, 8, 32.
    # t >= 0.2 s: after the start, whose first steps receive the largest torque jump; dt above
    # 0.5 ms: at 0.25 ms the local errors reach rounding (2e-16) and the ratio drifts (16.8).
    sums, first = [], []
    for dt in (2e-3, 1e-3, 5e-4):
        data = fast_motion(dt, 1.0)
        r = run(scenario_from_dict(data, base_dir=SCENARIOS))
        assert r.completed
        eq, edq, _, _ = local_errors(data, r)
        window = r.t[:-1] >= 0.2
        sums.append(np.array([np.abs(eq[window]).sum(), np.abs(edq[window]).sum()]))
        first.append(np.abs(edq[0]).max())
    for coarse, fine in zip(sums, sums[1:]):
        ratio = coarse / fine
        assert np.all((15.0 < ratio) & (ratio < 17.0)), ratio
    # and the local error itself is O(h^5): the first step starts from the same state with the
    # same torque at every dt (tau_0 depends on the state at t = 0 only), ratio 2^5 = 32
    # (measured 32.0 and 32.0; band 30-34 for the O(h^6) term)
    for coarse, fine in zip(first, first[1:]):
        assert 30.0 < coarse / fine < 34.0, coarse / fine
