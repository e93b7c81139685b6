"""Asymmetric bounds (issue 9.1, DESIGN.md section 6): k from the side of e1."""

from __future__ import annotations

import math

import numpy as np
import pytest
from asym_oracle import SECTION6_Q0, section6_law
from reference import SCENARIOS
from scipy.integrate import solve_ivp
from zoh import zoh_run

from blf_pin import BLFController, Sinusoid, load_scenario, run
from blf_pin.barrier import BARRIERS, make_barrier
from blf_pin.limits import JointLimits, LimitViolation, select_side
from blf_pin.model import JointInfo
from blf_pin.signals import Samples


class Combination:
    """sum_i c_i s_i(t) of signals, with derivatives (to build lower = x_d - k_q(t))."""

    def __init__(self, *terms):
        self.terms = terms

    def sample(self, t):
        parts = [(c, s.sample(t)) for c, s in self.terms]
        return Samples(*(sum(c * getattr(p, f) for c, p in parts) for f in ("value", "d1", "d2")))


REF = Sinusoid([0.5, -0.1], [0.4, 0.3], [1.0, 2.0], 0.0)
LIMITS = JointLimits(Sinusoid([-0.2, -0.6], [0.05, 0.0], [0.7, 0.0], [0.3, 0.0]),
                     Sinusoid([1.0, 0.3], [0.0, 0.04], [0.0, 1.3], [0.0, 1.0]))


def _state(rng, t, side=None, scale=0.9):
    """A state at time t with e1 on the given side (+1 upper, -1 lower, None either)."""
    tt = np.array([t])
    r = REF.sample(tt)
    sides = LIMITS.sample_k(tt, r)
    sgn = rng.choice([-1.0, 1.0], 2) if side is None else np.full(2, float(side))
    frac = rng.uniform(0.02 * scale, scale, 2)
    e1 = np.where(sgn > 0, frac * sides.kb[0], -frac * sides.ka[0])
    return r, sides, r.value[0] + e1, rng.normal(size=2)


def _virtual(ctrl, t, q, dq):
    tt = np.array([t])
    r = REF.sample(tt)
    s = LIMITS.sample_k(tt, r)
    k = select_side(q - r.value[0], s.a[0], s.b[0])
    return ctrl.virtual(q, dq, r.value[0], r.d1[0], r.d2[0], *k), k


# ---------------------------------------------------------------- the bounds themselves
def test_side_bounds_are_the_distances_to_the_limits_with_their_derivatives():
    t = np.linspace(0.0, 7.0, 29)
    r = REF.sample(t)
    s = LIMITS.sample_k(t, r)
    lo, up = (x.value for x in LIMITS.sample_limits(t))
    np.testing.assert_array_equal(s.ka, r.value - lo)
    np.testing.assert_array_equal(s.kb, up - r.value)
    h = 1e-5  # central differences: truncation ~h^2 |k'''| < 1e-9, rounding ~1e-11
    for side in ("a", "b"):
        plus = getattr(LIMITS.sample_k(t + h, REF.sample(t + h)), side)
        minus = getattr(LIMITS.sample_k(t - h, REF.sample(t - h)), side)
        np.testing.assert_allclose(getattr(s, side)[:, 1], (plus[:, 0] - minus[:, 0]) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(getattr(s, side)[:, 2], (plus[:, 1] - minus[:, 1]) / (2 * h), atol=1e-8)


def test_select_side_takes_upper_for_positive_e1_and_lower_otherwise_with_a_batch_axis():
    a = np.array([[0.3, 0.2], [0.01, 0.02], [0.1, 0.2]])  # (3, n): k_a, k_a', k_a''
    b = np.array([[0.5, 0.7], [-0.03, -0.04], [0.3, 0.4]])
    e1 = np.array([[0.1, -0.1], [-0.0, 0.0], [-1e-300, 1e-300]])  # (B, n); e1 = 0 takes the lower side
    k, dk, ddk = select_side(e1, a, b)
    np.testing.assert_array_equal(k, [[0.5, 0.2], [0.3, 0.2], [0.3, 0.7]])
    np.testing.assert_array_equal(dk, [[-0.03, 0.02], [0.01, 0.02], [0.01, -0.04]])
    np.testing.assert_array_equal(ddk, [[0.3, 0.2], [0.1, 0.2], [0.1, 0.4]])
    # per-run rows (B, 3, n) give the same as the broadcast rows
    kb = select_side(e1, np.broadcast_to(a, (3, 3, 2)), np.broadcast_to(b, (3, 3, 2)))
    for x, y in zip(kb, (k, dk, ddk)):
        np.testing.assert_array_equal(x, y)


def test_an_absent_side_is_infinite_with_zero_derivatives():
    lim = JointLimits(Sinusoid([-np.inf, -0.5], [0.2, 0.0], 1.0, 0.0), Sinusoid([1.0, np.inf], 0.0, 0.0, 0.0))
    t = np.linspace(0, 3, 7)
    s = lim.sample_k(t, REF.sample(t))
    assert np.all(np.isinf(s.a[:, 0, 0])) and np.all(s.a[:, 1:, 0] == 0.0)
    assert np.all(np.isinf(s.b[:, 0, 1])) and np.all(s.b[:, 1:, 1] == 0.0)
    assert np.all(np.isfinite(s.a[:, :, 1])) and np.all(np.isfinite(s.b[:, :, 0]))


def test_check_names_the_first_violation_joint_time_and_values():
    t = np.arange(0, 2001) * 1e-3
    ref = Sinusoid([0.5, -0.1], [0.4, 0.45], [1.0, 2.0], 0.0)  # joint 2 reaches 0.35 > 0.3 near t = pi/4
    lim = JointLimits.constant([-0.2, -0.6], [1.0, 0.3])
    v = lim.check(t, ref.sample(t), [0.6, 0.0])
    assert v is not None and (v.what, v.joint) == ("reference", 1)
    # the first grid time at which -0.1 + 0.45 sin 2t >= 0.3: 2t >= asin(0.4/0.45)
    t_first = math.ceil(math.asin(0.4 / 0.45) / 2 / 1e-3) * 1e-3
    assert v.t == pytest.approx(t_first, abs=1e-12) and v.value >= 0.3 and v.upper == 0.3
    line = v.describe(["shoulder", "elbow"])
    assert "elbow" in line and "0.3" in line and "\n" not in line
    # q(0) outside is reported first, at t = 0
    v0 = lim.check(t, REF.sample(t), [1.0, 0.0])
    assert v0 == LimitViolation("initial position", 0, 0.0, 1.0, -0.2, 1.0)
    assert lim.check(t, REF.sample(t), [0.9, 0.25]) is None
    # a time-varying limit that crosses the reference
    moving = JointLimits(Sinusoid([-0.2, -0.6], 0.0, 0.0, 0.0), Sinusoid([1.0, 0.3], [0.0, 0.25], [0.0, 1.0], [0.0, math.pi]))
    v = moving.check(t, REF.sample(t), [0.6, -0.05])
    assert v is not None and v.joint == 1 and v.what == "reference" and v.value >= v.upper


def test_urdf_limits_with_a_margin():
    panda = load_scenario(SCENARIOS / "panda_tracking.yaml").robot
    lim = JointLimits.from_urdf(panda.joints, 0.05)
    lo, up = (s.value[0] for s in lim.sample_limits(np.array([0.0])))
    np.testing.assert_allclose(lo, [j.lower + 0.05 for j in panda.joints], rtol=0, atol=1e-15)
    np.testing.assert_allclose(up, [j.upper - 0.05 for j in panda.joints], rtol=0, atol=1e-15)
    assert up[3] == pytest.approx(-0.0698 - 0.05)  # panda_joint4's range is [-3.0718, -0.0698]
    free = [JointInfo("a", "revolute", -np.inf, np.inf, 1.0, 1.0), JointInfo("b", "revolute", -1.0, 2.0, 1.0, 1.0)]
    lo, up = (s.value[0] for s in JointLimits.from_urdf(free, [0.0, 0.5]).sample_limits(np.array([0.0])))
    assert lo.tolist() == [-np.inf, -0.5] and up.tolist() == [np.inf, 1.5]
    with pytest.raises(ValueError, match="leaves no range for joint #2"):
        JointLimits.from_urdf(free, 1.5)
    with pytest.raises(ValueError, match="margin must be finite"):
        JointLimits.from_urdf(free, -0.1)


# ---------------------------------------------------------------- the law with the switched k
@pytest.mark.parametrize("name", list(BARRIERS))
def test_eq28_identity_on_both_sides_and_at_the_switch(name):
    # dV1/dt = V_e e1' + V_k k' with k, k' of e1's side, V_e and V_k by central differences
    # of V (relative 1e-6: FD truncation), equals sum(-k1 phi e1 + phi e2) (eq. 28), for e1
    # on either side and for |e1| down to 1e-9 (where the side switches).
    b = make_barrier(name)
    ctrl = BLFController(np.array([1.8, 3.0]), np.array([20.0, 10.0]), b)
    rng = np.random.default_rng(11)
    cases = [(side, 0.9) for side in (1, -1)] * 20 + [(side, 1e-8) for side in (1, -1)] * 5
    for side, scale in cases:
        t = rng.uniform(0, 10)
        r, s, q, dq = _state(rng, t, side, scale)
        v, (k, dk, _) = _virtual(ctrl, t, q, dq)
        assert np.all(np.sign(v.e1) == side)
        he, hk = 1e-7 * k, 1e-7 * k
        dVde = (b.value(v.e1 + he, k) - b.value(v.e1 - he, k)) / (2 * he)
        dVdk = (b.value(v.e1, k + hk) - b.value(v.e1, k - hk)) / (2 * hk)
        chain = np.sum(dVde * v.de1 + dVdk * dk)
        assert chain == pytest.approx(np.sum(ctrl.lyapunov_rate(v)), rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("name", list(BARRIERS))
def test_alpha_dot_matches_finite_differences_on_both_sides(name):
    # Away from e1 = 0 the side is fixed within the FD stencil: Richardson-extrapolated central
    # differences of alpha along (t, q, q') (error ~h^4, rounding ~1e-12) match alpha' to 1e-9.
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]), make_barrier(name))
    rng = np.random.default_rng(3)

    def central(t, q, dq, h):
        return (_virtual(ctrl, t + h, q + h * dq, dq)[0].alpha - _virtual(ctrl, t - h, q - h * dq, dq)[0].alpha) / (2 * h)

    for side in (1, -1) * 15:
        t = rng.uniform(0, 10)
        _, _, q, dq = _state(rng, t, side, 0.85)
        v, _ = _virtual(ctrl, t, q, dq)
        fd = (4 * central(t, q, dq, 5e-5) - central(t, q, dq, 1e-4)) / 3
        np.testing.assert_allclose(v.dalpha, fd, rtol=0, atol=1e-9)


def _through_zero(rng, ctrl):
    """A point where both joints' e1 is exactly 0 with e1' != 0, and alpha along the line."""
    t = rng.uniform(0, 10)
    r = REF.sample(np.array([t]))
    q = r.value[0].copy()
    dq = r.d1[0] + rng.choice([-1, 1], 2) * rng.uniform(0.2, 1.0, 2)  # e1' = dq - x_d' != 0
    return t, q, dq


@pytest.mark.parametrize("name", ["improved_log", "tan", "quadratic"])
def test_alpha_dot_is_continuous_across_the_switch_for_smooth_barriers(name):
    # Along a trajectory crossing e1 = 0 at the centre of the stencil, alpha is C2 (improved:
    # h ~ -u^3/2) so the central differences' h^2 term is the same for h and h/2: Richardson
    # extrapolation across the switch still gives alpha' (both sides agree at e1 = 0) to 1e-9
    # (h^4 and rounding 1e-16/h ~ 1e-12).
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]), make_barrier(name))
    rng = np.random.default_rng(4)

    def central(t, q, dq, h):
        plus, minus = _virtual(ctrl, t + h, q + h * dq, dq)[0], _virtual(ctrl, t - h, q - h * dq, dq)[0]
        assert np.all(np.sign(plus.e1) == -np.sign(minus.e1))  # the stencil straddles the switch
        return (plus.alpha - minus.alpha) / (2 * h)

    for _ in range(15):
        t, q, dq = _through_zero(rng, ctrl)
        v, _ = _virtual(ctrl, t, q, dq)
        fd = (4 * central(t, q, dq, 5e-5) - central(t, q, dq, 1e-4)) / 3
        np.testing.assert_allclose(v.dalpha, fd, rtol=0, atol=1e-9)


def test_log_barrier_alpha_dot_jumps_at_the_switch_by_the_predicted_amount():
    # For log, B = -u: alpha = x_d' - k1 e1 + k' e1 / k has slope -k1 + k'/k on each side, so
    # along the line alpha' jumps by e1' (k_b'/k_b - k_a'/k_a): the one-sided differences
    # (O(h) ~ 1e-4) show the jump, and the central one is the mean of the two sides.
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]), make_barrier("log"))
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(10):
        t, q, dq = _through_zero(rng, ctrl)
        v0, _ = _virtual(ctrl, t, q, dq)
        s = LIMITS.sample_k(np.array([t]), REF.sample(np.array([t])))
        ka, dka, kb, dkb = s.a[0, 0], s.a[0, 1], s.b[0, 0], s.b[0, 1]
        jump = v0.de1 * (dkb / kb - dka / ka)
        fwd = (_virtual(ctrl, t + h, q + h * dq, dq)[0].alpha - v0.alpha) / h
        bwd = (v0.alpha - _virtual(ctrl, t - h, q - h * dq, dq)[0].alpha) / h
        up_first = v0.de1 > 0  # moving from the lower to the upper side
        np.testing.assert_allclose(np.where(up_first, fwd - bwd, bwd - fwd), jump, atol=1e-4)
        assert np.all(np.abs(jump) > 1e-3)  # the jump is real, not rounding


@pytest.mark.parametrize("name", list(BARRIERS))
def test_alpha_and_tau_across_the_switch(two_link, name):
    # At e1 = +-eps (same t, q', f_hat): alpha differs by O(eps) for every barrier. tau does
    # too for improved_log, tan, quadratic, whose tau is even C1 (one-sided slopes d tau / d e1
    # agree to O(eps)); log's tau jumps by M0 (k_b'/k_b - k_a'/k_a) e1' (its alpha' jump).
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]), make_barrier(name))
    rng = np.random.default_rng(6)
    fhat = np.array([0.3, -0.2])
    for _ in range(10):
        t, q0, dq = _through_zero(rng, ctrl)

        def at(eps, t=t, q0=q0, dq=dq):
            q = q0 + eps
            v, _ = _virtual(ctrl, t, q, dq)
            return v.alpha, ctrl.torque(two_link, q, dq, v, fhat)

        for eps in (1e-6, 1e-8):
            (ap, tp), (am, tm) = at(eps), at(-eps)
            np.testing.assert_allclose(ap, am, rtol=0, atol=400 * eps)  # |d alpha / d e1| < 200
            if name != "log":
                np.testing.assert_allclose(tp, tm, rtol=0, atol=4e5 * eps)  # |d tau / d e1| < 2e5
            else:
                s = LIMITS.sample_k(np.array([t]), REF.sample(np.array([t])))
                de1 = dq - REF.sample(np.array([t])).d1[0]
                jump = de1 * (s.b[0, 1] / s.b[0, 0] - s.a[0, 1] / s.a[0, 0])  # alpha'(+) - alpha'(-)
                np.testing.assert_allclose(tp - tm, two_link.mass_matrix(q0) @ jump, rtol=0, atol=4e5 * eps)
                assert np.abs(jump).max() > 1e-2
        if name != "log":
            e = 1e-4
            slope_up = (at(2 * e)[1] - at(e)[1]) / e
            slope_down = (at(-e)[1] - at(-2 * e)[1]) / e
            np.testing.assert_allclose(slope_up, slope_down, rtol=0, atol=1e-2 * np.abs(slope_up).max())


def test_equal_to_the_symmetric_law_when_ka_equals_kb():
    # lower = x_d - k_q(t), upper = x_d + k_q(t) (paper case 2's k_q) gives k_a = k_b = k_q up
    # to the rounding of (x_d + k_q) - x_d: alpha, alpha', phi agree with the symmetric law to 1e-12.
    s = load_scenario(SCENARIOS / "paper_case2.yaml")
    kq_signal = Combination((1.0, s.bound.k_c), (-1.0, Sinusoid.constant(s.bound.X1)))
    lim = JointLimits(Combination((1.0, s.reference), (-1.0, kq_signal)), Combination((1.0, s.reference), (1.0, kq_signal)))
    t = np.linspace(0, 20, 41)
    r = s.reference.sample(t)
    sides = lim.sample_k(t, r)
    kq = s.bound.sample_kq(t)
    for i in range(3):
        np.testing.assert_allclose(sides.a[:, i], kq[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(sides.b[:, i], kq[i], rtol=0, atol=1e-15)
    rng = np.random.default_rng(7)
    for name in BARRIERS:
        ctrl = s.make_controller(name)
        for k in range(len(t)):
            q = r.value[k] + rng.uniform(-0.95, 0.95, 2) * kq[0][k]
            dq = rng.normal(size=2)
            sym = ctrl.virtual(q, dq, r.value[k], r.d1[k], r.d2[k], kq[0][k], kq[1][k], kq[2][k])
            asym = ctrl.virtual(q, dq, r.value[k], r.d1[k], r.d2[k], *select_side(q - r.value[k], sides.a[k], sides.b[k]))
            for field in ("alpha", "dalpha", "phi", "e2"):
                np.testing.assert_allclose(getattr(asym, field), getattr(sym, field), rtol=1e-12, atol=1e-12)


def test_the_symmetric_case_run_through_the_limits_reproduces_paper_case2():
    # The whole closed loop: paper case 2 as lower/upper = x_d -+ k_q(t), in the test's ZOH loop
    # with side selection, against blf_pin.run (the package's own loop), first 10 s: they agree
    # to 1e-10 rad (rounding differences of k_a vs k_q, amplified over 10 s of a stable loop).
    s = load_scenario(SCENARIOS / "paper_case2.yaml")
    kq_signal = Combination((1.0, s.bound.k_c), (-1.0, Sinusoid.constant(s.bound.X1)))
    lim = JointLimits(Combination((1.0, s.reference), (-1.0, kq_signal)), Combination((1.0, s.reference), (1.0, kq_signal)))
    mine = zoh_run(s.robot, s.make_controller(), s.reference, s.q0, s.dq0, duration=10.0, dt=s.dt,
                   limits=lim, observer=s.make_observer(), disturbance=s.disturbance)
    theirs = run(s)
    assert mine.completed and theirs.completed
    np.testing.assert_allclose(mine.q, theirs.q[:10001], rtol=0, atol=1e-10)
    np.testing.assert_allclose(mine.tau, theirs.tau[:10001], rtol=0, atol=1e-8)


def test_equal_to_quadratic_when_both_sides_are_infinite(two_link):
    # k_a = k_b = inf: u = 0, phi = e1, B = 0: the improved law is the quadratic one bit for bit.
    lim = JointLimits.constant([-np.inf, -np.inf], [np.inf, np.inf])
    t = np.linspace(0, 5, 11)
    r = REF.sample(t)
    sides = lim.sample_k(t, r)
    imp = BLFController(np.array([1.8, 2.0]), np.array([20.0, 15.0]))
    quad = BLFController(np.array([1.8, 2.0]), np.array([20.0, 15.0]), make_barrier("quadratic"))
    rng = np.random.default_rng(8)
    for k in range(len(t)):
        q, dq = r.value[k] + rng.normal(scale=0.5, size=2), rng.normal(size=2)
        a = imp.virtual(q, dq, r.value[k], r.d1[k], r.d2[k], *select_side(q - r.value[k], sides.a[k], sides.b[k]))
        b = quad.virtual(q, dq, r.value[k], r.d1[k], r.d2[k], np.full(2, 0.1), np.full(2, 0.3), np.full(2, -0.2))
        for field in ("alpha", "dalpha", "phi", "e2"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        np.testing.assert_array_equal(imp.torque(two_link, q, dq, a), quad.torque(two_link, q, dq, b))


# ---------------------------------------------------------------- closed loop vs the oracle
@pytest.fixture(scope="module")
def section6():
    """DESIGN.md section 6's run: the continuous-time oracle and blf_pin.run of the shipped
    scenarios/joint_limits_2link.yaml (the same run) at 1 and 0.5 ms."""
    s = load_scenario(SCENARIOS / "joint_limits_2link.yaml")
    assert s.limits is not None and np.array_equal(s.q0, SECTION6_Q0)
    zoh = {dt: run(s.replace(dt=dt, duration=duration)) for dt, duration in ((1e-3, 20.0), (5e-4, 10.0))}
    law = section6_law()
    t = zoh[1e-3].t
    sol = law.integrate(SECTION6_Q0, [0.0, 0.0], t, rtol=1e-8, atol=1e-10)  # 5e-10 rad from rtol 1e-10
    return zoh, law, sol, t


def _sign_changes(e):
    return (np.diff(np.sign(e), axis=0) != 0).sum(axis=0)


def test_section6_check_is_reproduced_by_the_oracle(section6):
    # DESIGN.md section 6: q stays inside with 0.080 and 0.043 rad to spare, e1 crosses zero 4
    # and 6 times, RMS e1 after 5 s (8.1e-5, 2.1e-5) rad (quoted to two digits).
    _, _, sol, t = section6
    q = sol.y[:2].T
    margin = np.minimum(q - [-0.2, -0.6], [1.0, 0.3] - q).min(axis=0)
    np.testing.assert_allclose(margin, [0.080, 0.043], atol=1e-3)
    e1 = q - REF.sample(t).value
    assert _sign_changes(e1).tolist() == [4, 6]
    rms = np.sqrt((e1[t >= 5.0] ** 2).mean(axis=0))
    np.testing.assert_allclose(rms, [8.1e-5, 2.1e-5], rtol=0.05)


def test_eq28_holds_along_the_oracle_trajectory(section6):
    # dV1/dt by central differences (h = 1e-5) of V1 = sum k^2/2 log(k^2 / (k^2 - e1^2)) (the
    # oracle's own formula, k of e1's side) along DOP853's dense solution over the first
    # second (large e1, no switch inside a stencil) equals sum(-k1 phi e1 + phi e2) (eq. 28);
    # relative 1e-6: FD truncation h^2 |V1'''| and the solver's rtol 1e-11.
    _, law, _, _ = section6
    y0 = np.concatenate([SECTION6_Q0, [0.0, 0.0], [0.0, 0.0]])
    dense = solve_ivp(law.rhs, (0.0, 1.0), y0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    h = 1e-5

    def V1(tt):
        y, xd = dense.sol(tt), law.ref(tt)[0]
        lo, up = law.lower(tt)[0], law.upper(tt)[0]
        total = 0.0
        for i in range(2):
            e = y[i] - xd[i]
            k = up[i] - xd[i] if e > 0 else xd[i] - lo[i]
            total += 0.5 * k * k * math.log(k * k / (k * k - e * e))
        return total

    for tt in np.linspace(0.05, 0.95, 10):
        y = dense.sol(tt)
        _, _, e2, phi, *_ = law.control(tt, y[0:2], y[2:4], y[4:6], None)
        e1 = y[0:2] - np.array(law.ref(tt)[0])
        eq28 = float(np.sum(-law.k1 * phi * e1 + phi * e2))
        assert (V1(tt + h) - V1(tt - h)) / (2 * h) == pytest.approx(eq28, rel=1e-6, abs=1e-9)


def test_zoh_loop_reproduces_the_continuous_time_oracle_within_the_hold_error(section6):
    # The package's pieces under a 1 ms hold against the oracle (no hold): the difference is
    # the hold's first-order error, so it halves with the step (ratio 2 +- 0.3, first 10 s)
    # and is below 2.5e-4 rad at 1 ms (measured 1.5e-4).
    zoh, _, sol, _ = section6
    q = sol.y[:2].T
    assert np.abs(zoh[1e-3].q - q).max() < 2.5e-4
    err1 = np.abs(zoh[1e-3].q[:10001] - q[:10001]).max()
    err05 = np.abs(zoh[5e-4].q[::2] - q[:10001]).max()
    assert 1.7 < err1 / err05 < 2.3


def test_closed_loop_stays_inside_while_e1_changes_sign_many_times(section6):
    # The 1 ms loop: x_d comes within 0.1 rad of both limits of joint 1 (0.5 +- 0.4 in [-0.2, 1])
    # and e1(0) is 0.8 / 0.875 of k_b; q stays inside (margins as the oracle's, to 1e-3) and,
    # the hold error being as large as e1 itself after 5 s, e1 changes sign 10+ times per joint.
    zoh, _, sol, t = section6
    r = zoh[1e-3]
    assert r.completed
    margin = np.minimum(r.q - r.lower, r.upper - r.q)
    assert margin.min() > 0
    q = sol.y[:2].T
    oracle = np.minimum(q - [-0.2, -0.6], [1.0, 0.3] - q).min(axis=0)
    np.testing.assert_allclose(margin.min(axis=0), oracle, atol=1e-3)
    assert np.all(_sign_changes(r.e1) >= 10)
    # the selected bound is the side of e1: |e1| < kq means inside
    np.testing.assert_array_equal(r.kq, np.where(r.e1 > 0, r.kb, r.ka))
    assert np.all(np.abs(r.e1) < r.kq)


def test_panda_near_its_urdf_limits_never_leaves_them():
    # Four Panda joints track references that come within 0.08-0.1 rad of their URDF limits
    # (margin 0.02), e1(0) up to 0.08 rad towards the nearer limit: q stays inside for 10 s.
    # The shipped scenarios/panda_limits.yaml (limits: urdf), run by blf_pin.run.
    s = load_scenario(SCENARIOS / "panda_limits.yaml")
    model = s.robot
    lim = JointLimits.from_urdf(model.joints, 0.02)
    ref = Sinusoid([2.5, 1.2, 0.0, -2.356, 0.0, 0.45, 2.5], [0.3, 0.45, 0.3, 0.3, 0.3, 0.35, 0.3],
                   [0.6, 0.5, 0.7, 0.5, 0.9, 0.8, 1.0], [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    for side in ("lower", "upper"):  # the scenario's limits are the URDF's less the margin
        np.testing.assert_array_equal(getattr(s.limits, side).offset, getattr(lim, side).offset)
    np.testing.assert_array_equal(s.reference.offset, ref.offset)
    t = np.arange(10001) * 1e-3
    R = ref.sample(t)
    lo, up = (x.value for x in lim.sample_limits(t))
    closest = np.minimum(R.value - lo, up - R.value).min(axis=0)
    assert np.sum(closest < 0.1) == 4
    x0 = R.value[0]
    q0 = x0 + np.where(up[0] - x0 < x0 - lo[0], np.minimum(0.6 * (up[0] - x0), 0.08), -np.minimum(0.6 * (x0 - lo[0]), 0.08))
    assert lim.check(t, R, q0) is None
    np.testing.assert_allclose(s.q0, q0, rtol=0, atol=5e-5)  # the file's q0, to its 4 decimals
    r = run(s)
    assert r.completed and r.constraint_satisfied
    margin = np.minimum(r.q - r.lower, r.upper - r.q)
    assert margin.min() > 0.05
    assert np.all(_sign_changes(r.e1) >= 4)  # both sides' bounds were used on every joint


def test_limits_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="lower has 2 joints and upper 3"):
        JointLimits(Sinusoid.constant([-1.0, -1.0]), Sinusoid.constant([1.0, 1.0, 1.0]))
