"""Identities of the control law (eq. 28, analytic alpha'), the observer, the signals."""

from __future__ import annotations

import numpy as np
import pytest
from reference import SCENARIOS

from blf_pin import BLFController, Sinusoid, run
from blf_pin.barrier import BARRIERS, make_barrier
from blf_pin.scenario import scenario_from_dict

# eq. 28 along the logged closed-loop runs, at every step: tests/test_lyapunov.py


@pytest.mark.parametrize("name", list(BARRIERS))
def test_eq28_identity_for_every_barrier(name):
    # For any barrier, dV/de e1' + dV/dk k_q' = sum(-k1 phi e1 + phi e2), with dV/de and
    # dV/dk taken by central differences of V (relative tolerance 1e-6: FD truncation).
    b = make_barrier(name)
    ctrl = BLFController(np.array([1.8, 3.0]), np.array([20.0, 10.0]), b)
    rng = np.random.default_rng(5)
    for _ in range(50):
        kq, dkq, ddkq = rng.uniform(0.05, 0.3, 2), rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.3, 0.3, 2)
        xd, dxd, ddxd = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        q = xd + rng.uniform(-0.9, 0.9, 2) * kq
        dq = rng.normal(size=2)
        v = ctrl.virtual(q, dq, xd, dxd, ddxd, kq, dkq, ddkq)
        he = hk = 1e-7
        dVde = (b.value(v.e1 + he, kq) - b.value(v.e1 - he, kq)) / (2 * he)
        dVdk = (b.value(v.e1, kq + hk) - b.value(v.e1, kq - hk)) / (2 * hk)
        chain = np.sum(dVde * v.de1 + dVdk * dkq)
        eq28 = np.sum(ctrl.lyapunov_rate(v))
        assert chain == pytest.approx(eq28, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("name", list(BARRIERS))
def test_analytic_alpha_dot_matches_finite_difference(name):
    # alpha depends on (t, q); its total derivative along (t, q, q') is alpha'. Central
    # differences at h and h/2 combined by Richardson extrapolation have truncation error
    # ~h^4 |alpha^(5)| (< 1e-12 at h = 1e-4 even near the bound, where h(u)'s derivatives
    # grow) and rounding ~1e-16 / h ~ 1e-12: tolerance 1e-9 (DESIGN.md).
    b = make_barrier(name)
    ref = Sinusoid(0.0, [0.14, 0.14], 1.0, [0.0, np.pi / 2])
    kc = Sinusoid(0.24, 0.05, 1.0, [np.pi / 2, 0.0])
    X1 = np.array([0.14, 0.14])
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 20.0]), b)

    def alpha_at(t, q):
        r = ref.sample(np.array([t]))
        k = kc.sample(np.array([t]))
        v = ctrl.virtual(q, np.zeros(2), r.value[0], r.d1[0], r.d2[0], k.value[0] - X1, k.d1[0], k.d2[0])
        return v

    rng = np.random.default_rng(2)
    hstep = 1e-4

    def central(t, q, dq, step):
        return (alpha_at(t + step, q + step * dq).alpha - alpha_at(t - step, q - step * dq).alpha) / (2 * step)
    for _ in range(40):
        t = rng.uniform(0, 20)
        r = ref.sample(np.array([t]))
        k = kc.sample(np.array([t]))
        kq = k.value[0] - X1
        q = r.value[0] + rng.uniform(-0.8, 0.8, 2) * kq
        dq = rng.normal(size=2)
        v = ctrl.virtual(q, dq, r.value[0], r.d1[0], r.d2[0], kq, k.d1[0], k.d2[0])
        fd = (4.0 * central(t, q, dq, hstep / 2) - central(t, q, dq, hstep)) / 3.0
        np.testing.assert_allclose(v.dalpha, fd, rtol=0, atol=1e-9)


def test_torque_is_eq33(two_link):
    # tau = C0 q' + G0 + M0 alpha' - f_hat - K2 e2 - phi, with C0, G0, M0 from the closed form.
    from reference import closed_form_C, closed_form_G, closed_form_M

    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 25.0]))
    q, dq = np.array([0.1, -0.2]), np.array([0.3, 0.4])
    v = ctrl.virtual(q, dq, np.array([0.12, -0.15]), np.array([0.1, 0.0]), np.array([0.0, -0.1]),
                     np.array([0.1, 0.12]), np.array([0.02, -0.01]), np.array([0.0, 0.03]))
    fhat = np.array([0.05, -0.02])
    tau = ctrl.torque(two_link, q, dq, v, fhat)
    expected = (closed_form_C(q, dq) @ dq + closed_form_G(q) + closed_form_M(q) @ v.dalpha
                - fhat - ctrl.K2 * v.e2 - v.phi)
    np.testing.assert_allclose(tau, expected, atol=1e-12)


@pytest.mark.parametrize("kind", ["nonlinear", "momentum"])
def test_observer_starts_at_zero(two_link, kind):
    # f_hat(0) = 0 from a moving start: eq. 30's delta(0) = -kf M0(q0) q0', and the momentum
    # observer's p(0) = M0(q0) q0'
    from blf_pin.observer import OBSERVERS

    obs = OBSERVERS[kind](np.array([20.0, 20.0]))
    q0, dq0 = np.array([0.1, 0.2]), np.array([0.5, -0.3])
    obs.reset(two_link.dynamics_terms(q0, dq0), dq0)
    np.testing.assert_allclose(obs.estimate(two_link.dynamics_terms(q0, dq0), dq0), 0.0, atol=1e-15)


def test_observer_converges_to_a_constant_disturbance():
    # With f constant and the arm near rest (M0 q' small, so eq. 30's bias driven by M0' q'
    # is small), f_hat -> f at rate kf: after 3 s (60 time constants) the error is what the
    # slowly moving arm leaves, well under 1% of f.
    f = [0.8, -0.4]
    s = scenario_from_dict({
        "name": "constant_disturbance",
        "robot": {"urdf": "../urdf/two_link.urdf"},
        "duration": 3.0, "dt": 0.001,
        "initial": {"q": [0.05, -0.03]},
        "reference": {"offset": [0.0, 0.0], "amplitude": 0.02, "frequency": 0.5},
        "constraint": {"k_c": 0.3},
        "controller": {"k1": 1.8, "K2": 10.0},
        "observer": {"kf": 20.0},
        "disturbance": {"torque": f},
    }, base_dir=SCENARIOS)
    r = run(s)
    assert r.completed
    np.testing.assert_allclose(r.f[-1], f, atol=1e-15)
    np.testing.assert_allclose(r.fhat[-1], f, atol=5e-3)
    err = np.abs(r.fhat - r.f).max(axis=1)
    assert err[-1] < 1e-2 * err[0]


def test_sinusoid_derivatives_and_broadcast():
    s = Sinusoid([0.1, -0.2], 0.3, [1.0, 2.5], [0.0, 0.7])
    t = np.linspace(0.0, 5.0, 11)
    h = 1e-5
    S = s.sample(t)
    np.testing.assert_allclose(S.d1, (s.sample(t + h).value - s.sample(t - h).value) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(S.d2, (s.sample(t + h).d1 - s.sample(t - h).d1) / (2 * h), atol=1e-9)
    assert s.amplitude.tolist() == [0.3, 0.3]
    inf = Sinusoid.constant(np.inf, 2).sample(t)
    assert np.all(np.isinf(inf.value)) and np.all(inf.d1 == 0) and np.all(inf.d2 == 0)


def _fast_motion(observer_type: str, dt: float = 1e-3):
    return scenario_from_dict({
        "name": "fast_motion", "robot": {"urdf": "../urdf/two_link.urdf"}, "duration": 4.0, "dt": dt,
        "reference": {"amplitude": [0.8, 1.2], "frequency": [2.0, 3.0]},
        "constraint": {"k_c": 2.0},
        "controller": {"k1": 5.0, "K2": 10.0},
        "observer": {"type": observer_type, "kf": 20.0},
        "disturbance": {"torque": [0.8, -0.4]},
    }, base_dir=SCENARIOS)


def test_eq30_is_biased_by_configuration_dependent_inertia_and_the_momentum_observer_is_not():
    # DESIGN.md: eq. 30's proof treats M0 as constant; with fast motion of the 2-link arm
    # (q2' up to 3.6 rad/s) its estimate of a constant f is off by ~0.2 N m whatever dt is,
    # while the generalised-momentum observer (r' = kf (f - r) exactly) is off by O(dt) only.
    late = slice(2000, None)  # t >= 2 s at 1 ms
    errors = {}
    for typ in ("nonlinear", "momentum"):
        r = run(_fast_motion(typ))
        assert r.completed
        errors[typ] = np.max(np.abs(r.fhat[late] - r.f[late]))
    assert errors["nonlinear"] > 0.1
    assert errors["momentum"] < 0.01
    # and the momentum observer's residual is the step's: a quarter of dt, a quarter of it
    r = run(_fast_motion("momentum", dt=2.5e-4))
    fine = np.max(np.abs(r.fhat[8000:] - r.f[8000:]))
    assert fine < 0.4 * errors["momentum"]


def test_the_two_routes_to_eq33_agree(two_link):
    # The hot loop forms eq. 33 from the step's M0 and C0 q' + G0; the API from one RNEA call.
    ctrl = BLFController(np.array([1.8, 1.8]), np.array([20.0, 25.0]))
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, dq = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        kq = np.array([0.3, 0.3])
        v = ctrl.virtual(q, dq, q + rng.uniform(-0.2, 0.2, 2), rng.normal(size=2), rng.normal(size=2),
                         kq, np.array([0.05, -0.02]), np.array([0.01, 0.03]))
        fhat = rng.normal(size=2)
        terms = two_link.dynamics_terms(q, dq, coriolis=False)
        np.testing.assert_allclose(ctrl.torque_from_terms(terms.M, terms.nle, v, fhat),
                                   ctrl.torque(two_link, q, dq, v, fhat), rtol=0, atol=1e-12)


# ------------------------------------------------- survivors of `make mutate` (docs/mutation.md)
@pytest.mark.parametrize("name", list(BARRIERS))
def test_virtual_of_float32_inputs_is_the_double_computation(name):
    # inputs of another dtype are computed in float64 (as their exact float64 values), never in
    # their own precision: float32 rounding (~6e-8) would show at every entry
    ctrl = BLFController(np.array([1.8, 3.0]), np.array([20.0, 10.0]), make_barrier(name))
    rng = np.random.default_rng(11)
    kq, dkq, ddkq = rng.uniform(0.05, 0.3, 2), rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.3, 0.3, 2)
    xd, dxd, ddxd = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    args = [xd + rng.uniform(-0.9, 0.9, 2) * kq, rng.normal(size=2), xd, dxd, ddxd, kq, dkq, ddkq]
    args32 = [a.astype(np.float32) for a in args]
    v32 = ctrl.virtual(*args32)
    v64 = ctrl.virtual(*[a.astype(np.float64) for a in args32])
    for field, a, b in zip(v64._fields, v32, v64):
        if field != "u2max":
            assert a.dtype == np.float64, field
        # the same double operations on the same values: equal to the last bit
        np.testing.assert_array_equal(a, b, err_msg=field)


def test_nonlinear_observer_holds_exactly_over_any_step_even_one_second():
    # eq. 30's delta' = -kf delta - kf w with w = tau - C0 q' - G0 + kf M0 q' held over a step
    # of dt, against scipy at tight tolerance; dt = 1 s (a step as long as the observer's
    # first one after reset or construction) must be computed, not taken from a stale cache
    from collections import namedtuple

    from scipy.integrate import solve_ivp

    from blf_pin import NonlinearObserver

    Terms = namedtuple("Terms", "M nle C")
    kf = np.array([2.0, 0.5])
    M = np.array([[2.0, 0.3], [0.3, 0.8]])
    terms, dq, tau = Terms(M, np.array([1.5, -0.4]), None), np.array([0.7, -1.1]), np.array([0.9, 2.0])
    w = tau - terms.nle + kf * (M @ dq)
    for reset in (False, True):
        obs = NonlinearObserver(kf)
        delta0 = np.zeros(2)
        if reset:
            obs.reset(terms, np.array([0.3, 0.2]))
            delta0 = -kf * (M @ np.array([0.3, 0.2]))
        fhat0 = obs.estimate(terms, dq)
        np.testing.assert_allclose(fhat0, delta0 + kf * (M @ dq), rtol=1e-15, atol=1e-15)
        for dt in (1.0, 0.25, 1.0):
            obs.advance(tau, dt)
            exact = solve_ivp(lambda t, d: -kf * d - kf * w, (0.0, dt), delta0, rtol=1e-12, atol=1e-14).y[:, -1]
            # scipy's tolerance (1e-12 relative) on values of order 1
            np.testing.assert_allclose(obs.delta, exact, rtol=1e-10, atol=1e-12)
            delta0 = exact
            obs.estimate(terms, dq)


@pytest.mark.parametrize("kind", ["nonlinear", "momentum"])
def test_an_observer_never_reset_is_one_reset_at_rest(kind):
    # a new observer's state is the one reset at q'0 = 0 (delta = 0, resp. p(0) = 0 and no
    # integral): the same estimates, in float64, along a few held steps
    from collections import namedtuple

    from blf_pin.observer import OBSERVERS

    Terms = namedtuple("Terms", "M nle C")
    rng = np.random.default_rng(2)
    fresh, reset = OBSERVERS[kind](np.array([20.0, 5.0])), OBSERVERS[kind](np.array([20.0, 5.0]))
    A = rng.normal(size=(2, 2))
    reset.reset(Terms(A @ A.T + 2 * np.eye(2), rng.normal(size=2), rng.normal(size=(2, 2))), np.zeros(2))
    for _ in range(5):
        A = rng.normal(size=(2, 2))
        terms = Terms(A @ A.T + 2 * np.eye(2), rng.normal(size=2), rng.normal(size=(2, 2)))
        dq, tau = rng.normal(size=2), rng.normal(size=2)
        a, b = fresh.estimate(terms, dq), reset.estimate(terms, dq)
        assert a.dtype == np.float64 and a.shape == (2,)
        np.testing.assert_array_equal(a, b)  # the same state: the same operations
        fresh.advance(tau, 0.001)
        reset.advance(tau, 0.001)


def test_observers_for_a_batch_are_each_rows_observer():
    # NonlinearObserver.for_batch (the batched simulator's): kf of shape (B, n), each row's
    # estimates and steps those of the single observer with that row's gains; a bad row is
    # refused as a single observer's kf would be
    from blf_pin import NonlinearObserver, ScenarioError

    kf = np.array([[20.0, 5.0], [3.0, 0.5], [1.0, 40.0]])
    batch = NonlinearObserver.for_batch(kf)
    singles = [NonlinearObserver(row) for row in kf]
    rng = np.random.default_rng(8)
    p0 = rng.normal(size=(3, 2))
    batch.reset_from(p0)
    for obs, p in zip(singles, p0):
        obs.reset_from(p)
    for _ in range(4):
        p, nle, tau = rng.normal(size=(3, 2)), rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
        fhat = batch.estimate_from(p, nle)
        assert fhat.shape == (3, 2) and fhat.dtype == np.float64
        for i, obs in enumerate(singles):
            # the same elementwise operations on the same values: the same bits
            np.testing.assert_array_equal(fhat[i], obs.estimate_from(p[i], nle[i]))
        batch.advance(tau, 0.002)
        for i, obs in enumerate(singles):
            obs.advance(tau[i], 0.002)
            np.testing.assert_array_equal(batch.delta[i], obs.delta)
    one = NonlinearObserver.for_batch([20.0, 5.0])  # one run: a batch of one
    assert one.kf.shape == (1, 2) and one.delta.shape == (1, 2)
    with pytest.raises(ScenarioError) as info:
        NonlinearObserver.for_batch([[20.0, 5.0], [3.0, -1.0]])
    assert str(info.value) == "NonlinearObserver.kf: must be finite and > 0, got -1.0 (entry 1)"


def test_eq33_from_the_inverse_dynamics_of_alpha_dot():
    # the batched route (BLFController.torque_from_id_into): given id_tau = C0 q' + G0 + M0 alpha'
    # (one RNEA per run), tau = id_tau - K2 e2 - phi - f_hat, written out here; without an
    # observer f_hat is None and nothing is subtracted
    from reference_law import arm_terms

    from blf_pin.controller import LawBuffers

    ctrl = BLFController(np.array([1.8, 3.0]), np.array([20.0, 10.0]), make_barrier("improved_log"))
    rng = np.random.default_rng(12)
    for _ in range(10):
        kq, dkq, ddkq = rng.uniform(0.05, 0.3, 2), rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.3, 0.3, 2)
        xd, dxd, ddxd = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        q, dq = xd + rng.uniform(-0.9, 0.9, 2) * kq, rng.normal(size=2)
        v = ctrl.virtual(q, dq, xd, dxd, ddxd, kq, dkq, ddkq)
        (m11, m12, m22), (c11, c12, c21, c22), (g1, g2) = arm_terms(*q, *dq)
        id_tau = np.array([m11 * v.dalpha[0] + m12 * v.dalpha[1] + c11 * dq[0] + c12 * dq[1] + g1,
                           m12 * v.dalpha[0] + m22 * v.dalpha[1] + c21 * dq[0] + c22 * dq[1] + g2])
        for f_hat in (rng.normal(size=2), None):
            out = LawBuffers(v.e1, v.de1, v.alpha, v.dalpha, v.e2, v.phi, np.full(2, np.nan), np.empty(2),
                             np.empty(2))
            given = id_tau.copy()
            tau = ctrl.torque_from_id_into(out, given, f_hat)
            expected = id_tau - np.array([20.0, 10.0]) * v.e2 - v.phi - (0.0 if f_hat is None else f_hat)
            assert tau is out.tau
            np.testing.assert_allclose(tau, expected, rtol=1e-14, atol=1e-12)  # rounding of O(10) terms
            np.testing.assert_array_equal(given, id_tau)  # its input left as it was


def test_laws_for_a_batch_are_each_rows_law():
    # BLFController.for_batch: k1, K2 of shape (B, n); virtual_into over (B, n) buffers gives each
    # row the single law's values with that row's gains (and u2max over all rows); a bad row is
    # refused as one law's gains would be
    from blf_pin import ScenarioError
    from blf_pin.controller import LawBuffers

    k1, K2 = np.array([[1.8, 3.0], [0.5, 2.0], [4.0, 1.0]]), np.array([[20.0, 10.0], [5.0, 7.0], [1.0, 30.0]])
    b = make_barrier("tan")  # not the default barrier: the batch must take the one given
    batch = BLFController.for_batch(k1, K2, b)
    assert batch.k1.shape == batch.K2.shape == (3, 2) and batch.barrier is b
    one = BLFController.for_batch([1.8, 3.0], [20.0, 10.0])  # one run: a batch of one
    assert one.k1.shape == one.K2.shape == (1, 2)
    rng = np.random.default_rng(13)
    kq, dkq, ddkq = rng.uniform(0.05, 0.3, (3, 2)), rng.uniform(-0.2, 0.2, (3, 2)), rng.uniform(-0.3, 0.3, (3, 2))
    xd, dxd, ddxd = rng.normal(size=(3, 2)), rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    q, dq = xd + rng.uniform(-0.9, 0.9, (3, 2)) * kq, rng.normal(size=(3, 2))
    out = LawBuffers.full((3, 2))
    np.subtract(q, xd, out.e1)
    np.subtract(dq, dxd, out.de1)
    u2max = batch.virtual_into(out, dq, dxd, ddxd, kq, dkq, ddkq)
    singles = [BLFController(k1[i], K2[i], b).virtual(q[i], dq[i], xd[i], dxd[i], ddxd[i], kq[i], dkq[i], ddkq[i])
               for i in range(3)]
    for i, v in enumerate(singles):
        for name in ("alpha", "dalpha", "e2", "phi"):
            # elementwise the same operations; only the barrier's series/closed-form choice is
            # made over the whole batch, which moves the last bits
            np.testing.assert_allclose(getattr(out, name)[i], getattr(v, name), rtol=1e-13, atol=1e-13)
    assert u2max == pytest.approx(max(v.u2max for v in singles), rel=1e-15)
    for bad_k1, bad_K2, message in [
        ([[1.8, 3.0], [-1.0, 2.0]], K2[:2], "BLFController.k1: must be finite and > 0, got -1.0 (entry 0)"),
        ([[-1.0, 3.0], [1.8, 2.0]], K2[:2], "BLFController.k1: must be finite and > 0, got -1.0 (entry 0)"),
        (k1[:2], [[20.0, 0.0], [5.0, 7.0]], "BLFController.K2: must be finite and > 0, got 0.0 (entry 1)"),
    ]:  # a bad row, the first or another, is refused
        with pytest.raises(ScenarioError) as info:
            BLFController.for_batch(bad_k1, bad_K2)
        assert str(info.value) == message
