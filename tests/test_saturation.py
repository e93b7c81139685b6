"""Actuator limits (issue 9.2, DESIGN.md section 7, docs/saturation.md): clip and anti-windup."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from asym_oracle import SECTION6_Q0, section6_law
from reference import SCENARIOS, closed_form_C, closed_form_M
from scipy.integrate import solve_ivp
from zoh import zoh_run

from blf_pin import BLFController, Sinusoid, load_scenario, run
from blf_pin.component import Controller
from blf_pin.exceptions import BlfWarning
from blf_pin.limits import JointLimits, select_side
from blf_pin.plant import PinocchioPlant
from blf_pin.saturation import AuxiliaryAntiWindup, clip_torque
from blf_pin.signals import Disturbance
from blf_pin.simulate import simulate


def test_clip_is_elementwise_and_infinite_effort_is_no_limit():
    tau = np.array([[20.0, -3.0, -50.0], [-15.0, 2.0, 7.0]])
    out = clip_torque(tau, np.array([15.0, np.inf, 5.0]))
    np.testing.assert_array_equal(out, [[15.0, -3.0, -5.0], [-15.0, 2.0, 5.0]])
    np.testing.assert_array_equal(clip_torque(tau, np.full(3, np.inf)), tau)


def test_anti_windup_state_advances_exactly_over_a_hold():
    # xi' = -K_xi xi + M^-1 Delta with M and Delta held: the exponential step equals a fine RK4
    # integration of the same ODE (1e-13: RK4's error at 1000 substeps), also for K_xi dt << 1
    # where expm1 keeps (1 - e^-K dt)/K = dt (1 - K dt / 2 + ...) accurate.
    M = np.array([[0.36, 0.05], [0.05, 0.041]])
    delta = np.array([-2.0, 0.7])
    for K, dt in ((np.array([20.0, 5.0]), 1e-3), (np.array([1e-9, 3.0]), 1e-3), (np.array([200.0, 50.0]), 0.05)):
        aw = AuxiliaryAntiWindup(K)
        aw.reset()
        aw.xi = np.array([0.3, -0.1])
        aw._active = True
        x = aw.xi.copy()
        a = np.linalg.solve(M, delta)
        h = dt / 1000
        for _ in range(1000):
            k1 = -K * x + a
            k2 = -K * (x + h / 2 * k1) + a
            k3 = -K * (x + h / 2 * k2) + a
            k4 = -K * (x + h * k3) + a
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        aw.advance(M, delta, dt)
        np.testing.assert_allclose(aw.xi, x, rtol=1e-12, atol=1e-13)
    with pytest.raises(ValueError, match="positive"):
        AuxiliaryAntiWindup(np.array([1.0, 0.0]))


def test_compensation_changes_nothing_while_nothing_saturates():
    # Delta = 0 at every step: xi stays 0 and the run (blf_pin.run) is bit for bit the plain
    # one, and the unclipped one.
    s = load_scenario(SCENARIOS / "paper_case2.yaml").replace(duration=2.0)
    free = run(s)
    plain = run(s.replace({"actuators": {"effort": 50.0, "saturation": "clip"}}))
    comp = run(s.replace({"actuators": {"effort": 50.0, "saturation": "clip", "compensation": "auxiliary"}}))
    assert np.abs(plain.tau_cmd).max() < 50.0
    for name in ("q", "dq", "tau", "tau_cmd", "fhat"):
        np.testing.assert_array_equal(getattr(comp, name), getattr(plain, name))
    for name in ("q", "dq", "tau", "fhat"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(free, name))
    np.testing.assert_array_equal(plain.tau_cmd, plain.tau)
    assert free.tau_cmd is None  # no actuator stage: no tau_cmd columns (the paper's CSV)
    aw = AuxiliaryAntiWindup(np.full(2, 20.0))
    assert not aw.active
    aw.advance(np.eye(2), np.array([0.0, -1.0]), 1e-3)
    assert aw.active and aw.xi[1] < 0.0


def _random_saturated_state(rng):
    """t, q, q' near the section-6 reference and an f_hat, xi (the law then saturates)."""
    t = rng.uniform(0, 10)
    q = np.array([0.5, -0.1]) + rng.uniform(-0.15, 0.15, 2)
    return t, q, rng.normal(scale=2.0, size=2), rng.normal(size=2), rng.normal(scale=0.5, size=2)


def test_compensated_velocity_error_obeys_the_unsaturated_dynamics(two_link):
    # docs/saturation.md: with tau = clip(tau_cmd) and xi' = -K_xi xi + M0^-1 (tau - tau_cmd),
    # M0 z' = -K2 z - phi + (f - f_hat) exactly for z = e2 - xi, saturated or not. Here q''
    # is the plant's (Pinocchio ABA with tau + f), M0 the closed form of tests/reference.py;
    # 1e-9 relative to the torques involved (rounding of ABA and of the solve).
    ref = Sinusoid([0.5, -0.1], [0.4, 0.3], [1.0, 2.0], 0.0)
    lim = JointLimits.constant([-0.2, -0.6], [1.0, 0.3])
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]))
    effort = np.array([3.0, 1.0])
    rng = np.random.default_rng(1)
    saturated = 0
    for _ in range(40):
        t, q, dq, fhat, xi = _random_saturated_state(rng)
        tt = np.array([t])
        R = ref.sample(tt)
        sides = lim.sample_k(tt, R)
        v = ctrl.virtual(q, dq, R.value[0], R.d1[0], R.d2[0], *select_side(q - R.value[0], sides.a[0], sides.b[0]))
        aw = AuxiliaryAntiWindup(np.array([20.0, 5.0]))
        aw.xi, aw._active = xi, True
        terms = two_link.dynamics_terms(q, dq, False)
        tau_cmd = ctrl.torque_from_terms(terms.M, terms.nle, v, fhat) + aw.correction(terms.M, ctrl.K2)
        tau = clip_torque(tau_cmd, effort)
        saturated += bool(np.any(tau != tau_cmd))
        f = np.array([0.4 * math.sin(t), -0.3]) + closed_form_C(q, dq) @ np.array([0.2, 0.1])
        ddq = np.array(two_link.forward_dynamics(q, dq, tau + f))
        dz = ddq - v.dalpha - aw.rate(terms.M, tau - tau_cmd)
        z = aw.compensated_error(v.e2)
        lhs = closed_form_M(q) @ dz
        rhs = -ctrl.K2 * z - v.phi + (f - fhat)
        scale = np.abs(tau_cmd).max() + np.abs(rhs).max()
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * scale)
    assert saturated > 30


@pytest.fixture(scope="module")
def saturated_oracle():
    """The section-6 loop with |tau| <= (4.5, 2.5) N m (joint 1 saturates 14% of the first 3 s, q
    stays inside) and the compensation (K_xi = 20 1/s), in continuous time."""
    law = section6_law(effort=[4.5, 2.5], K_xi=[20.0, 20.0])
    y0 = np.concatenate([SECTION6_Q0, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    dense = solve_ivp(law.rhs, (0.0, 3.0), y0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    assert dense.success
    return law, dense


def test_augmented_lyapunov_derivative_along_saturated_trajectories(saturated_oracle):
    # V = V1 + 1/2 z^T M0 z along the oracle's saturated, compensated closed loop: its central
    # difference (h = 1e-5) equals sum(-k1 phi e1 + phi xi) - z^T K2 z + z^T (f - f_hat)
    # + 1/2 z^T M0' z with M0' = C0 + C0^T (closed form), to 1e-6 relative (FD truncation,
    # solver rtol 1e-11), at 60 instants, saturated or not.
    law, dense = saturated_oracle
    h = 1e-5

    def V(tt):
        y = dense.sol(tt)
        q, dq, delta, xi = y[0:2], y[2:4], y[4:6], y[6:8]
        alpha, _, e2, *_ = law.control(tt, q, dq, delta, xi)
        xd = law.ref(tt)[0]
        lo, up = law.lower(tt)[0], law.upper(tt)[0]
        total = 0.0
        for i in range(2):
            e = q[i] - xd[i]
            k = up[i] - xd[i] if e > 0 else xd[i] - lo[i]
            total += 0.5 * k * k * math.log(k * k / (k * k - e * e))
        z = e2 - xi
        return total + 0.5 * z @ closed_form_M(q) @ z

    checked = 0
    for tt in np.linspace(0.01, 2.99, 60):
        y = dense.sol(tt)
        q, dq, delta, xi = y[0:2], y[2:4], y[4:6], y[6:8]
        alpha, _, e2, phi, fhat, tau_cmd, tau, M, C, G = law.control(tt, q, dq, delta, xi)
        checked += bool(np.any(tau != tau_cmd))
        e1 = q - np.array(law.ref(tt)[0])
        z = e2 - xi
        f = law.disturbance(tt, q, dq)
        formula = (np.sum(-law.k1 * phi * e1 + phi * xi) - z @ (law.K2 * z) + z @ (f - fhat)
                   + 0.5 * z @ (C + C.T) @ z)
        assert (V(tt + h) - V(tt - h)) / (2 * h) == pytest.approx(formula, rel=1e-6, abs=1e-8)
    assert checked >= 6  # instants with a joint saturated (the rest: xi decaying, same identity)


def test_the_package_compensation_reproduces_the_oracle_within_the_hold_error(saturated_oracle):
    # The ZOH loop with the package's clip and AuxiliaryAntiWindup against the oracle's
    # continuous equations over 3 s with joint 1 saturating: the differences in q and xi are
    # the hold's (they shrink by 1.6x or more each time dt halves; the first step, where the
    # command drops from -7.3 to 0 N m within a millisecond, dominates xi's) and q's is below
    # 3e-3 rad at 1 ms (measured 2.8e-3) and 4e-4 rad at 0.25 ms.
    law, dense = saturated_oracle
    ref = Sinusoid([0.5, -0.1], [0.4, 0.3], [1.0, 2.0], 0.0)
    dist = Disturbance(M0=Sinusoid(0.0, 0.3, 1.0, [0.0, math.pi / 2]), C0=Sinusoid(0.0, 0.3, 0.5, [math.pi / 2, 0.0]),
                       torque=Sinusoid.constant([1.5, -0.8]))
    errors = []
    # the package: scenarios/joint_limits_2link.yaml (this loop) clipped and compensated, the
    # Controller component and PinocchioPlant composed by blf_pin.simulate; xi read from
    # Controller.last after every step
    base = load_scenario(SCENARIOS / "joint_limits_2link.yaml")
    assert np.array_equal(base.reference.offset, ref.offset)
    assert np.array_equal(base.disturbance.torque.offset, dist.torque.offset)
    for dt in (1e-3, 5e-4, 2.5e-4):
        s = base.replace({"actuators": {"effort": [4.5, 2.5], "saturation": "clip", "compensation": "auxiliary",
                                        "K_xi": 20.0}}, dt=dt, duration=3.0)
        ctrl = Controller.from_scenario(s)
        xi = np.empty((int(round(3.0 / dt)) + 1, 2))

        def keep(k, *_, ctrl=ctrl, xi=xi):
            xi[k] = ctrl.last.xi

        r = simulate(PinocchioPlant(s.robot, dt, s.disturbance), ctrl, q0=s.q0, dq0=s.dq0, duration=3.0,
                     callbacks=[keep])
        assert r.completed and np.abs(r.tau).max(axis=0).tolist() == [4.5, 2.5]
        y = dense.sol(r.t)
        errors.append((np.abs(r.q - y[0:2].T).max(), np.abs(xi - y[6:8].T).max()))
    errors = np.array(errors)
    assert errors[0, 0] < 3e-3 and errors[2, 0] < 4e-4
    assert np.all(errors[:-1] / errors[1:] > 1.6)


# ---------------------------------------------------------------- the paper's case 3 at 15 N m
def _case(case: int, effort, *, antiwindup=None, observer_gets_command=False, duration=10.0):
    with warnings.catch_warnings():  # case 3 warns of its K2 dt / lambda_min(M0) = 1.61 (known, < 2)
        warnings.simplefilter("ignore", BlfWarning)
        s = load_scenario(SCENARIOS / f"paper_case{case}.yaml")
    return zoh_run(s.robot, s.make_controller(), s.reference, s.q0, s.dq0, duration=duration, dt=s.dt, bound=s.bound,
                   observer=s.make_observer(), disturbance=s.disturbance,
                   effort=None if effort is None else np.full(2, float(effort)), antiwindup=antiwindup,
                   observer_gets_command=observer_gets_command)


def _run_case(case: int, effort, mode: str = "clip", duration=10.0):
    """blf_pin.run of the paper's case with |tau| <= effort: mode none (no limit), clip or auxiliary."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BlfWarning)
        s = load_scenario(SCENARIOS / f"paper_case{case}.yaml")
        if mode != "none":
            s = s.replace({"actuators": {"effort": float(effort), "saturation": "clip",
                                         "compensation": "auxiliary" if mode == "auxiliary" else "none"}})
        return run(s.replace(duration=duration))


def _summary(r):
    if r.tau_cmd is None:  # blf_pin.run without an actuator stage: the command is applied
        r.tau_cmd = r.tau
    sat = r.tau_cmd != r.tau
    late = r.t >= 5.0
    return dict(max_e1=np.abs(r.e1).max(axis=0), max_e1_over_kq=np.abs(r.e1 / r.kq).max(axis=0),
                rms_e1=np.sqrt((r.e1 ** 2).mean(axis=0)),
                rms_e1_late=np.sqrt((r.e1[late] ** 2).mean(axis=0)) if late.any() else None,
                max_tau=np.abs(r.tau).max(axis=0), max_tau_cmd=np.abs(r.tau_cmd).max(axis=0),
                saturated_fraction=sat.mean(axis=0),
                last_saturated=float(r.t[sat.any(axis=1)].max()) if sat.any() else None)


@pytest.fixture(scope="module")
def case3_15():
    # blf_pin.run; the shipped scenarios/paper_case3_saturated.yaml is case 3 with this clip
    return {name: _summary(_run_case(3, 15.0, name)) for name in ("none", "clip", "auxiliary")}


def test_case3_at_15_nm_clip_and_compensation(case3_15):
    # The paper's case 3 asks 35 / 23 N m at t = 0. With |tau| <= 15 N m the applied torque
    # never exceeds 15; the saturation lasts the first ~30 ms only, so clipping alone costs
    # little (max |e1| of joint 1 +2%, the same tracking after 5 s), and the compensation
    # leaves saturation sooner but carries the saturation's velocity deficit xi into the
    # position loop (the phi^T xi term): larger transient, the same tracking after 5 s.
    none, clip, aux = case3_15["none"], case3_15["clip"], case3_15["auxiliary"]
    for name, r in case3_15.items():
        print(name, {k: (np.round(v, 6).tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()})
    assert none["max_tau"][0] > 30.0 and none["saturated_fraction"].max() == 0.0
    for r in (clip, aux):
        assert r["max_tau"].max() == 15.0  # never above, and reached
        assert r["last_saturated"] < 0.05
        np.testing.assert_allclose(r["rms_e1_late"], none["rms_e1_late"], rtol=0.02)  # saturation forgotten
    assert 1.0 < clip["max_e1"][0] / none["max_e1"][0] < 1.05
    assert aux["saturated_fraction"][0] < clip["saturated_fraction"][0]
    assert aux["max_e1"][0] > clip["max_e1"][0] and aux["rms_e1"][0] > clip["rms_e1"][0]


def test_observer_fed_the_command_winds_up_and_fed_the_applied_torque_does_not():
    # The eq. 30 observer fed tau_cmd instead of the applied tau estimates f + (tau - tau_cmd):
    # under |tau| <= 8 N m its f_hat then pushes the command further past the limit (windup).
    # Fed the applied torque it does not: the command stays near the unsaturated law's.
    applied = _summary(_case(3, 8.0, duration=2.0))
    command = _summary(_case(3, 8.0, observer_gets_command=True, duration=2.0))
    assert command["max_tau_cmd"][0] > 3 * applied["max_tau_cmd"][0]
    assert command["last_saturated"] > 2 * applied["last_saturated"]
    assert command["max_e1"][0] > applied["max_e1"][0]


def test_case2_at_8_nm_what_clip_and_compensation_do_to_the_bound():
    # The constrained case 2 (k_q(0) = 0.15 / 0.1 rad) asks 13.6 N m at t = 0. With |tau| <= 8
    # the bound still holds, but the saturated start uses more of it on joint 1: max |e1|/k_q
    # 0.54 unsaturated, 0.62 clipped, 0.84 with the compensation (its phi^T xi term at work).
    runs = {name: _summary(_run_case(2, 8.0, name, duration=3.0)) for name in ("none", "clip", "auxiliary")}
    for name, r in runs.items():
        print(name, {k: (np.round(v, 4).tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()})
    ratio = {name: r["max_e1_over_kq"][0] for name, r in runs.items()}
    assert ratio["none"] < ratio["clip"] < ratio["auxiliary"] < 1.0
    np.testing.assert_allclose([ratio["none"], ratio["clip"], ratio["auxiliary"]], [0.54, 0.62, 0.84], atol=0.01)
    assert runs["clip"]["max_tau"].max() == 8.0 and runs["auxiliary"]["max_tau"].max() == 8.0
