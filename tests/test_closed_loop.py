"""Closed-loop properties of the paper's three cases, and the ZOH run against the exact loop."""

from __future__ import annotations

import numpy as np
import pytest
from reference import SCENARIOS
from scipy.integrate import solve_ivp

from blf_pin import load_scenario


@pytest.mark.parametrize("case", [1, 2, 3])
def test_paper_cases_complete_with_the_bound_held(paper_results, case):
    r = paper_results[case]
    assert r.completed and r.failure is None
    assert r.steps == 20001
    assert r.constraint_satisfied
    assert np.max(r.e1_over_kq) < 1.0
    assert np.all(np.isfinite(r.tau))


@pytest.mark.parametrize("case", [1, 2])
def test_bound_is_tight_but_held_at_the_start(paper_results, case):
    # joint 2 starts at e1 = -0.09 against k_q = 0.1 (DESIGN.md section 2): 90% of the bound,
    # and the barrier keeps it from growing.
    r = paper_results[case]
    assert r.e1_over_kq[0, 1] == pytest.approx(0.9, abs=1e-12)
    assert np.max(r.e1_over_kq[:, 1]) <= 0.9 + 1e-9


@pytest.mark.parametrize(("case", "ratio"), [(1, 0.05), (2, 0.02), (3, 0.02)])
def test_errors_converge(paper_results, case, ratio):
    # Cases 2 and 3 compensate the disturbance and e1 shrinks 50-fold; case 1 does not, and
    # e1 settles in a small residual set (~3% of the initial error, "fluctuates a little").
    r = paper_results[case]
    late = r.t >= 15.0
    early = r.t <= 1.0
    assert np.max(np.abs(r.e1[late])) < ratio * np.max(np.abs(r.e1[early]))
    assert np.max(np.abs(r.e2[late])) < 0.05 * np.max(np.abs(r.e2[early]))


def test_case2_tracks_better_than_case1(paper_results):
    # The paper's claim (section 4.2): case 2 (observer on) tracks more precisely after the
    # transient, and its velocity error is much smaller.
    m1, m2 = paper_results[1].metrics(), paper_results[2].metrics()
    for j in range(2):
        assert m2["joints"][j]["rms_e1_after_transient"] < m1["joints"][j]["rms_e1_after_transient"]
    late = paper_results[1].t >= 5.0
    assert np.sqrt(np.mean(paper_results[2].e2[late] ** 2)) < 0.2 * np.sqrt(np.mean(paper_results[1].e2[late] ** 2))


def test_observer_tracks_the_paper_disturbance(paper_results):
    # Eq. 30 is a first-order filter of f at rate kf: for f at 1 rad/s it lags by ~omega / kf
    # = 5% of the amplitude. 7.5% leaves room for the M0' q' bias; a broken observer is off
    # by 100%.
    r = paper_results[2]
    late = r.t >= 5.0
    err = np.max(np.abs(r.f[late] - r.fhat[late]), axis=0)
    amp = np.max(np.abs(r.f[late]), axis=0)
    assert np.all(err < 0.075 * amp)


def _continuous_loop(s, t_end):
    """The same controller and observer in continuous time (no hold), by DOP853."""
    model, ctrl = s.robot, s.make_controller()
    n = s.n
    kf = s.kf
    dist = s.disturbance

    def rhs(t, y):
        q, dq, delta = y[:n], y[n:2 * n], y[2 * n:]
        tt = np.array([t])
        r = s.reference.sample(tt)
        kq, dkq, ddkq = (a[0] for a in s.bound.sample_kq(tt))
        v = ctrl.virtual(q, dq, r.value[0], r.d1[0], r.d2[0], kq, dkq, ddkq)
        Mdq = model.mass_matrix(q) @ dq
        fhat = delta + kf * Mdq if kf is not None else None
        tau = ctrl.torque(model, q, dq, v, fhat)
        f = np.zeros(n)
        if dist.M0 is not None:
            f = f + model.mass_matrix(q) @ dist.M0(t)
        if dist.C0 is not None:
            f = f + model.coriolis_matrix(q, dq) @ dist.C0(t)
        ddq = np.linalg.solve(model.mass_matrix(q), tau + f - model.nonlinear_effects(q, dq))
        ddelta = -kf * delta - kf * (tau - model.nonlinear_effects(q, dq) + kf * Mdq) if kf is not None else 0 * q
        return np.concatenate([dq, ddq, ddelta])

    delta0 = -kf * (model.mass_matrix(s.q0) @ s.dq0) if kf is not None else np.zeros(n)
    y0 = np.concatenate([s.q0, s.dq0, delta0])
    t_eval = np.arange(0.0, t_end + 1e-12, 0.01)
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    assert sol.success
    return sol.t, sol.y[:n].T


@pytest.mark.parametrize("case", [1, 2, 3])
def test_zoh_run_reproduces_the_continuous_loop(paper_results, case):
    # The 1 ms zero-order hold differs from the continuous-time loop by O(dt): the issue's
    # criterion is max |q - q_exact| of order 1e-4 rad. Measured over 6 s: 1.3e-4, 1.0e-4,
    # 2.8e-4 for cases 1-3, all within the first 0.1 s, and below 1.3e-5 after 3 s; so 2 s
    # (the transient) is checked here, against 5e-4, the "order 1e-4" bound.
    s = load_scenario(SCENARIOS / f"paper_case{case}.yaml")
    t, q_exact = _continuous_loop(s, 2.0)
    r = paper_results[case]
    idx = np.rint(t / s.dt).astype(int)
    gap = np.max(np.abs(r.q[idx] - q_exact))
    assert gap < 5e-4
    # and it is a real O(dt) discretisation gap, not an identical computation
    assert gap > 1e-8


def test_signal_rows_listed_by_chunks_give_the_same_run(monkeypatch):
    # The controller and the plant tabulate signal rows a chunk of steps at a time (to bound
    # memory on long runs); chunk boundaries every 7 steps must not change a single bit.
    from blf_pin import run, signals
    from blf_pin.scenario import read_yaml, scenario_from_dict

    data = read_yaml(SCENARIOS / "paper_case2.yaml")
    data["duration"] = 0.5
    data["disturbance"]["torque"] = {"offset": 0.1, "amplitude": 0.2, "frequency": 3.0}  # every kind of half-step row
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    whole = run(s)
    monkeypatch.setattr(signals, "_CHUNK", 7)
    chunked = run(s)
    for name in ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name))


def test_the_barrier_is_what_holds_the_bound():
    # Cases 1 and 2 hold their bound with the same maxima under `quadratic` (no barrier), so
    # the tests above cannot tell the barrier from none. Here they can: case 2's arm and bound,
    # an unmodelled (2.5, 1.0) N m load and no observer (scenarios/barrier_vs_quadratic.yaml):
    # without a barrier e1 settles near d / (k1 K2) ~ 0.07 rad and the bound k_q1 = 0.1 +
    # 0.05 cos t narrows below it at t = 2.275 s; with the paper's barrier, the same gains
    # keep |e1| < k_q (measured 0.967 of it at most over 10 s). 2.5 s covers the first breach.
    from reference_law import read_scenario

    from blf_pin import run
    from blf_pin.scenario import scenario_from_dict

    data = read_scenario(SCENARIOS / "barrier_vs_quadratic.yaml")
    data["duration"] = 2.5
    s = scenario_from_dict(data, base_dir=SCENARIOS)
    none = run(s, barrier="quadratic", stop_on_breach=False)
    assert none.completed and none.first_breach is not None
    assert none.first_breach.joint == "joint1" and none.first_breach.t == pytest.approx(2.275, abs=0.01)
    assert np.max(none.e1_over_kq[:, 0]) > 1.05  # beyond the bound, not a rounding-level crossing
    held = run(s)
    assert held.completed and held.failure is None and held.constraint_satisfied
    assert np.max(held.e1_over_kq[:, 0]) < 0.99  # measured 0.941 over these 2.5 s
    # the barrier pushed back: by t = 2.5 s joint 1's error is 0.012 rad (17 % of k_q) smaller
    assert np.max(np.abs(held.e1[:, 0] - none.e1[:, 0])) > 0.005

