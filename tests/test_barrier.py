"""The barrier functions: series against high precision, Theorem 1, limits, derivatives."""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from blf_pin.barrier import BARRIERS, ImprovedLog, Log, dh, h, make_barrier

mp.mp.dps = 80  # the closed form loses ~2 log10(1/u) digits: 80 leaves > 40 at u = 1e-8
U = np.concatenate([np.logspace(-8, np.log10(0.999), 400)])
U = np.concatenate([U, -U])


def _h_ref(u):
    u = mp.mpf(u)
    x = u * u
    return (1 - x) * (-mp.log(1 - x)) / u - u


def _dh_ref(u):
    u = mp.mpf(u)
    x = u * u
    return ((1 + x) * mp.log(1 - x) + x) / x


def test_h_and_dh_match_high_precision():
    # 1e-13 relative: the series (|u| < 0.1) is accurate to ~1e-16, the closed form loses at
    # most ~200 eps to cancellation at |u| = 0.1.
    ref = np.array([float(_h_ref(u)) for u in U])
    dref = np.array([float(_dh_ref(u)) for u in U])
    np.testing.assert_allclose(h(U), ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(dh(U), dref, rtol=1e-13, atol=0)


def test_closed_form_of_eq24_cancels_catastrophically_where_the_series_does_not():
    # DESIGN.md: at u = 1e-4 the printed form gives the wrong sign; h(u) ~ -u^3/2 < 0.
    u = 1e-4
    k, e = 1.0, 1e-4
    printed = (k**2 - e**2) / k**2 * (k / e * np.log(k**2 / (k**2 - e**2)) - k * e / (k**2 - e**2))
    ref = float(_h_ref(u))
    assert ref < 0 and printed > 0  # the printed form has the wrong sign
    assert h(np.array([u]))[0] == pytest.approx(ref, rel=1e-14)


def test_h_at_zero_and_odd():
    np.testing.assert_array_equal(h(np.array([0.0])), [0.0])
    np.testing.assert_array_equal(dh(np.array([0.0])), [0.0])
    np.testing.assert_allclose(h(-U), -h(U), rtol=0, atol=0)


@settings(max_examples=300, deadline=None)
@given(k=st.floats(1e-3, 1e3), frac=st.floats(-0.9999, 0.9999))
def test_theorem1_bounds(k, frac):
    # e^2/2 <= V1 <= k^2 e^2 / (2 (k^2 - e^2)); 1e-12 relative slack for rounding.
    e = frac * k
    assume(abs(e) > 1e-150)  # e^2 must not be subnormal, where relative precision is lost
    V = ImprovedLog().value(np.array([e]), np.array([k]))[0]
    lower = e * e / 2
    upper = k * k * e * e / (2 * (k * k - e * e))
    assert lower * (1 - 1e-12) <= V <= upper * (1 + 1e-12) + 1e-300


def test_improved_log_tends_to_quadratic_as_k_grows():
    e = np.array([0.3, -0.05, 1e-6])
    for k in (1e2, 1e4, 1e8):
        V = ImprovedLog().value(e, np.full(3, k))
        # V = e^2/2 (1 + u^2/2 + ...): relative gap ~ (e/k)^2 / 2
        np.testing.assert_allclose(V, e * e / 2, rtol=(0.3 / k) ** 2)
    V_inf = ImprovedLog().value(e, np.full(3, np.inf))
    np.testing.assert_array_equal(V_inf, e * e / 2)


@pytest.mark.parametrize("name", list(BARRIERS))
@pytest.mark.parametrize("k", [0.1, 1e8, np.inf])
def test_every_barrier_finite_for_large_and_infinite_k(name, k):
    b = make_barrier(name)
    e = np.array([0.05, -0.02, 0.0, 1e-9])
    kk = np.full(4, k)
    for value in (b.value(e, kk), *b.terms(e, kk)):
        assert np.all(np.isfinite(value))


@pytest.mark.parametrize("name", list(BARRIERS))
def test_phi_and_B_are_the_partial_derivatives(name):
    # phi = dV/de and B phi = dV/dk, by central differences (step 1e-6 relative:
    # truncation ~1e-12, rounding ~1e-10 relative to V).
    b = make_barrier(name)
    rng = np.random.default_rng(7)
    k = rng.uniform(0.05, 2.0, 50)
    e = rng.uniform(-0.95, 0.95, 50) * k
    he, hk = 1e-6 * k, 1e-6 * k
    dVde = (b.value(e + he, k) - b.value(e - he, k)) / (2 * he)
    dVdk = (b.value(e, k + hk) - b.value(e, k - hk)) / (2 * hk)
    scale = np.abs(dVde) + 1e-12
    np.testing.assert_allclose(b.phi(e, k), dVde, atol=1e-6 * scale.max(), rtol=1e-5)
    np.testing.assert_allclose(b.dV_dk(e, k), dVdk, atol=1e-6 * np.abs(dVdk).max() + 1e-12, rtol=1e-5)


@pytest.mark.parametrize("name", list(BARRIERS))
def test_B_partials_match_finite_differences(name):
    b = make_barrier(name)
    rng = np.random.default_rng(11)
    k = rng.uniform(0.05, 2.0, 50)
    e = rng.uniform(-0.9, 0.9, 50) * k
    step = 1e-6 * k
    B_e, B_k = b.partials(e, k)
    fd_e = (b.terms(e + step, k).B - b.terms(e - step, k).B) / (2 * step)
    fd_k = (b.terms(e, k + step).B - b.terms(e, k - step).B) / (2 * step)
    np.testing.assert_allclose(B_e, fd_e, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(B_k, fd_k, rtol=1e-5, atol=1e-8)


def test_log_barrier_degenerates_as_k_grows():
    # The paper's point (section 4.3): the traditional log barrier's V and phi vanish at
    # k = 1e8, so it no longer is a Lyapunov function of e; the improved one stays e^2/2.
    e = np.array([0.05])
    k = np.array([1e8])
    assert Log().value(e, k)[0] < 1e-18
    assert Log().phi(e, k)[0] < 1e-17
    assert ImprovedLog().value(e, k)[0] == pytest.approx(0.05**2 / 2, rel=1e-12)
    assert ImprovedLog().phi(e, k)[0] == pytest.approx(0.05, rel=1e-12)


def test_improved_log_with_infinite_k_is_quadratic():
    e = np.linspace(-1, 1, 21)
    inf = np.full(21, np.inf)
    a, q = make_barrier("improved_log"), make_barrier("quadratic")
    np.testing.assert_array_equal(a.value(e, inf), q.value(e, inf))
    for x, y in zip(a.terms(e, inf), q.terms(e, inf)):
        np.testing.assert_array_equal(x, y)


def test_tan_barrier_B_and_its_derivative_match_high_precision():
    # Both sides of the series switch at |u| = 0.3: B = sin(pi u^2)/(pi u) - u ~ -pi^2 u^5 / 6
    # cancels like h(u); 1e-13 relative (measured worst 9e-15, just above the switch).
    from blf_pin.barrier import Tan

    def g(u):
        u = mp.mpf(u)
        return mp.sin(mp.pi * u * u) / (mp.pi * u) - u

    def dg(u):
        y = mp.pi * mp.mpf(u) ** 2
        return 2 * mp.cos(y) - mp.sin(y) / y - 1

    np.testing.assert_allclose(Tan().g(U), [float(g(u)) for u in U], rtol=1e-13, atol=0)
    np.testing.assert_allclose(Tan().dg(U), [float(dg(u)) for u in U], rtol=1e-13, atol=0)


_DEFINITIONS = {  # V(e, k) as defined (DESIGN.md section 1, README's table), in mpmath
    "improved_log": lambda e, k: k * k / 2 * mp.log(k * k / (k * k - e * e)),
    "log": lambda e, k: mp.log(k * k / (k * k - e * e)) / 2,
    "tan": lambda e, k: k * k / mp.pi * mp.tan(mp.pi * e * e / (2 * k * k)),
    "quadratic": lambda e, k: e * e / 2,
}


@pytest.mark.parametrize("name", list(BARRIERS))
def test_barrier_values_match_their_definitions_in_high_precision(name):
    # Each V(e, k) against its definition at 80 digits, for |u| from 1e-8 to 0.999 (k = 0.1):
    # 1e-14 relative. The small-u branches (improved_log's -log(1 - x)/x series below x = 1e-4,
    # tan's tan(y)/y = 1 below y = 1e-8) truncate below 1e-16; near u = 0.999 the conditioning
    # of 1 - u^2 limits the agreement to ~1e-15, and that of tan(y) near y = pi/2 (condition
    # y / (sin y cos y) ~ 500 at u = 0.999) tan's to 2e-13.
    rtol = 2e-13 if name == "tan" else 1e-14
    b = make_barrier(name)
    k = np.full(U.size, 0.1)
    e = U * 0.1
    ref = np.array([float(_DEFINITIONS[name](mp.mpf(x), mp.mpf(0.1))) for x in e])
    np.testing.assert_allclose(b.value(e, k), ref, rtol=rtol, atol=0)


@pytest.mark.parametrize("name", list(BARRIERS))
def test_barrier_functions_return_float_arrays_shaped_like_their_input(name):
    # Per joint, whatever the input's dtype (a YAML list of integers becomes an int array):
    # V, phi, B = g(u) and g'(u) are float arrays of the input's shape.
    b = make_barrier(name)
    e, k = np.array([1, -2, 0]), np.array([4, 4, 4])
    zero = np.zeros(3, dtype=int)
    for out in (b.value(e, k), b.phi(e, k), b.g(zero), b.dg(zero), *b.terms(e.astype(float), k.astype(float))[:4]):
        assert isinstance(out, np.ndarray) and out.shape == (3,) and out.dtype == float, (out, type(out))
    assert repr(b) == f"{type(b).__name__}()"


# ------------------------------------------------- survivors of `make mutate` (docs/mutation.md)
def test_tan_series_below_the_switch_is_exact_to_its_truncation():
    # Just below |u| = 0.3 the tangent barrier's B = g(u) and g'(u) come from their series in
    # y = pi u^2 to y^10; each is checked against mpmath to twice its first omitted term
    # (u y^12 / 13! for g, 25 y^12 / 13! for g') plus a few ulps of rounding: each
    # coefficient kept is then pinned (a wrong 8th-order coefficient shows at ~2e-14 there).
    from blf_pin.barrier import Tan

    u = np.linspace(0.28, 0.29999, 25)
    u = np.concatenate([u, -u])
    g, dg = Tan().g(u), Tan().dg(u)
    for ui, gi, dgi in zip(u, g, dg):
        x = mp.mpf(ui)
        y = mp.pi * x * x
        g_ref = mp.sin(y) / (mp.pi * x) - x
        dg_ref = 2 * mp.cos(y) - mp.sin(y) / y - 1
        g_tol = 2 * abs(x * y**12 / mp.factorial(13) / g_ref) + 4 * 2.0**-52
        dg_tol = 2 * abs(25 * y**12 / mp.factorial(13) / dg_ref) + 4 * 2.0**-52
        assert abs((gi - g_ref) / g_ref) <= g_tol, (ui, float((gi - g_ref) / g_ref), float(g_tol))
        assert abs((dgi - dg_ref) / dg_ref) <= dg_tol, (ui, float((dgi - dg_ref) / dg_ref), float(dg_tol))


def test_float32_inputs_are_computed_in_double_precision():
    # h, h' and the quadratic V of float32 values equal those of the same values in float64:
    # the conversion is exact and the same double operations follow (float32 arithmetic would
    # differ by ~1e-7 relative)
    from blf_pin.barrier import Quadratic

    u32 = np.array([0.05, -0.2, 0.31, 0.7, -0.95], dtype=np.float32)
    u64 = u32.astype(np.float64)
    for f in (h, dh):
        out = f(u32)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, f(u64))
    v = Quadratic().value(u32, np.float32(1.0))
    assert v.dtype == np.float64
    np.testing.assert_array_equal(v, 0.5 * u64**2)


def test_u2max_per_run_is_each_rows_largest_u_squared():
    # the batched simulator's breach test (blf_pin.batch): one max_j u_j^2 per run, NaN for a
    # run whose state is not finite, against a plain loop over the rows
    from blf_pin.barrier import u2max_per_run

    u = np.array([[0.5, -0.9, 0.1], [-0.2, 0.0, 0.3], [0.4, np.nan, 0.0], [1.5, 0.2, -0.1]])
    out = u2max_per_run(u)
    assert out.shape == (4,)
    expected = [max(x * x for x in row) if all(np.isfinite(row)) else np.nan for row in u.tolist()]
    np.testing.assert_array_equal(out, expected)


def test_an_unknown_barrier_is_named_in_at_most_60_characters():
    name = "x" * 100
    with pytest.raises(ValueError) as info:
        make_barrier(name)
    assert str(info.value) == "barrier: unknown barrier '" + "x" * 59 + "; known: improved_log, log, tan, quadratic"
