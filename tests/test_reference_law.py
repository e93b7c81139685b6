"""The package's closed loop against an independent sampled-data reference (tests/reference_law.py).

The reference writes the law, alpha', the barrier's h and h', eq. 33 and eq. 30's observer
again from DESIGN.md section 1 (none of the package's functions), holds tau over each 1 ms
step like the package and integrates the closed-form plant over each step by DOP853 at
rtol = atol = 1e-12. Both loops then compute the same sampled-data system; the only
difference left is the package's RK4 truncation, whose local error tests/test_integrator.py
bounds by 1e-7 of the step's increment (absolute: 2e-12 rad and 3.3e-9 rad/s at case 3's
first step, rounding after 0.1 s). A wrong law (a term of alpha' dropped, the observer's
kf M0 q' with the wrong sign) moves q by 1e-5..1e-1 rad within 2 s; a second-order
integrator by 7e-9..1e-8 rad.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from conftest import TRANSIENT
from reference import SCENARIOS
from reference_law import V1, dh, dV1_dk, h, read_scenario, sampled_data_loop

from blf_pin import run
from blf_pin.scenario import scenario_from_dict

# 2 s (conftest.TRANSIENT): the transient, where |u| (up to 0.9), e2, tau and the observer's error are largest,
# every term of the law is exercised, and a wrong law or integrator shows (the gaps of the
# mutants below peak between 0.02 and 1.8 s); after it e1 is ~1e-3 of its start and a wrong
# term has little left to act on. 20 s would cost 10x for no more discrimination.
HORIZON = TRANSIENT
# Tolerances from RK4's local error (module docstring), carried by a contracting loop (k1 > 0,
# K2 > 1/2, kf > 1/2: an error is not amplified over the run):
#   q:   the local errors in q sum to < 1e-11 rad over the transient: 1e-10 rad. Measured
#        1.0e-13, 1.0e-13, 4.3e-12 (cases 1-3, over 20 s), 2.4e-14 (fast_bound);
#        RK4 weights (1, 1, 1, 1)/4: 1.0e-8, 9.9e-9, 7.0e-9.
#   dq:  case 3's first step alone is off by 3.3e-9 rad/s (1.7e-8 of its increment): 1e-7.
#   tau: eq. 33 moves by at most (K2 + k1 M0 + ...) ~ 50 N m s/rad per rad/s of q': 5e-6 N m
#        (measured 1e-7 at case 3's first step).
#   f_hat: kf M0 ~ 6 N m s/rad per rad/s: 1e-6 N m (measured 3.5e-9).
#   f:   the disturbance at (t_k, q_k, q'_k), a smooth function of the state: 1e-9 N m.
#   e1, e2, k_q (as logged): those of q, q' (e2 = q' - alpha, alpha moves by k1 dq), and
#        the bound's samples to rounding (relative: 1e-15).
TOL = {"q": 1e-10, "dq": 1e-7, "tau": 5e-6, "fhat": 1e-6, "f": 1e-9, "e1": 1e-10, "e2": 1e-7, "kq": 1e-15}


def fast_bound() -> dict:
    """Paper case 2 with a bound 4 times faster, joint 2's narrowest (u = -0.82) at t = 0 where k_q'' is largest."""
    data = read_scenario(SCENARIOS / "paper_case2.yaml")
    data["name"] = "fast_bound"
    data["duration"] = HORIZON
    data["constraint"]["k_c"] = {"offset": 0.29, "amplitude": 0.04, "frequency": 4.0, "phase": [math.pi / 2, -math.pi / 2]}
    return data


@pytest.fixture(scope="module")
def fast_bound_run():
    data = fast_bound()
    return data, run(scenario_from_dict(data, base_dir=SCENARIOS))


def _mp_h(u):
    u = mpmath.mpf(u)
    return (1 - u * u) * (-mpmath.log(1 - u * u)) / u - u


def _mp_dh(u):
    u = mpmath.mpf(u)
    return ((1 + u * u) * mpmath.log(1 - u * u) + u * u) / (u * u)


def test_reference_barrier_functions_against_mpmath():
    # The reference's series (|u| < 0.5) and log1p forms against 50-digit evaluations of the
    # closed forms (which cancel in double precision, not at 50 digits). 1e-14 relative: the
    # log1p forms just above 0.5 lose a factor ~7 to cancellation (7 eps = 1.6e-15); at 0.99,
    # u^2 rounded to an ulp moves 1 - u^2 by 1e-14 of itself (closer to 1 the input, not the
    # formula, limits the accuracy).
    with mpmath.workdps(50):
        _barrier_against_mpmath()
    assert h(0.0) == 0.0 and dh(0.0) == 0.0
    assert V1(0.05, math.inf)[0] == 0.5 * 0.05**2 and dV1_dk(0.05, math.inf)[0] == 0.0


def _barrier_against_mpmath() -> None:
    for u in (1e-8, -1e-4, 3e-3, 0.1, -0.3, 0.4999, 0.5, -0.5001, 0.7, 0.9, -0.95, 0.99):
        assert h(u) == pytest.approx(float(_mp_h(u)), rel=1e-14, abs=0)
        assert dh(u) == pytest.approx(float(_mp_dh(u)), rel=1e-14, abs=0)
        k = 0.1
        e = mpmath.mpf(u) * k
        V = k * k / 2 * mpmath.log(k * k / (k * k - e * e))
        dVdk = mpmath.diff(lambda kk, e=e: kk * kk / 2 * mpmath.log(kk * kk / (kk * kk - e * e)), k)
        assert V1(float(e), k)[0] == pytest.approx(float(V), rel=1e-14, abs=0)
        assert dV1_dk(float(e), k)[0] == pytest.approx(float(dVdk), rel=1e-13, abs=0)


def _compare(r, ref, label: str) -> None:
    n = len(ref.t)
    assert r.completed and r.failure is None and r.steps == n
    for name, tol in TOL.items():
        gap = np.abs(getattr(r, name)[:n] - getattr(ref, name))
        if name == "kq":  # relative: case 3's k_q is 1e8
            gap = gap / np.abs(ref.kq)
        k = int(np.argmax(np.max(gap, axis=1)))
        assert gap.max() <= tol, f"{label}: {name} differs by {gap.max():.3g} at t = {ref.t[k]:.4g} s (tolerance {tol:g})"


@pytest.mark.parametrize("case", [1, 2, 3])
def test_paper_cases_are_the_reference_loop(paper_transients, case):
    data, r = paper_transients[case]
    assert r.t[-1] == HORIZON
    _compare(r, sampled_data_loop(data), f"case {case}")


def test_fast_bound_is_the_reference_loop(fast_bound_run):
    # A bound that moves fast while |u| is large, so that alpha's k_q' h(u), and alpha''s
    # k_q'' h(u) and k_q' h'(u) u' terms are large along the run (checked here, so that the
    # comparison keeps testing them if the scenario is edited).
    data, r = fast_bound_run
    assert r.completed and r.constraint_satisfied
    ref = sampled_data_loop(data)
    assert np.max(np.abs(ref.kq1_term)) > 0.05  # rad/s^2 (measured 0.093)
    assert np.max(np.abs(ref.kq2_term)) > 0.05  # (measured 0.237)
    _compare(r, ref, "fast_bound")


@pytest.mark.parametrize("case", [2, 3, "fast_bound"])
def test_the_compiled_path_is_the_reference_loop_too(case):
    # The suite runs the numpy path (tests/conftest.py); with numba, `blf-pin run` takes the
    # compiled one (blf_pin.fast). It is held to the same independent reference and tolerances.
    import os

    from blf_pin import fast

    if not fast.AVAILABLE:
        pytest.skip("numba is not installed (blf-pin[fast]): there is no compiled path to test")
    if os.environ.get("MUTANT_UNDER_TEST"):
        pytest.skip("make mutate mutates the numpy path; the compiled one is not what is tested there")
    data = fast_bound() if case == "fast_bound" else read_scenario(SCENARIOS / f"paper_case{case}.yaml")
    data["duration"] = HORIZON
    previous = fast.use(True)
    try:
        r = run(scenario_from_dict(data, base_dir=SCENARIOS))
    finally:
        fast.use(previous)
    _compare(r, sampled_data_loop(data), f"case {case}, compiled")
