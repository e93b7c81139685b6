"""Eq. 28 along the logged runs: dV1/dt = sum(-k1 phi e1 + phi e2) at every step.

Everything is computed from the run's logged arrays (q, q', e1, e2, k_q, tau) and the
scenario's signals, with the barrier's V1, phi and dV1/dk of tests/reference_law.py (dV1/dk
by a series with terms of one sign: the closed form of eq. 19 cancels to a relative error
eps / u^2, which made the former 1e-9 check flaky).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import closed_form_M
from reference_law import V1, Setup, dV1_dk, h_array

EPS = np.finfo(float).eps


def _signals(data: dict, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_d' and k_q' on the grid t from the scenario's own numbers (each (len(t), 2))."""
    s = Setup.read(data)
    return s.xd.sample(t)[1], s.kc.sample(t)[1]


def _terms(data: dict, r):
    """phi, the identity's right side W = sum(-k1 phi e1 + phi e2), and its rounding bound per step."""
    k1 = np.array(Setup.read(data).k1)
    dxd, dkq = _signals(data, r.t)
    e1, e2, kq, dq = r.e1, r.e2, r.kq, r.dq
    u = np.where(np.isfinite(kq), e1 / kq, 0.0)
    phi = e1 / (1.0 - u * u)
    B = h_array(u)
    W = np.sum(phi * (-k1 * e1 + e2), axis=1)
    # e2 = q' - (x_d' - k1 e1 - k_q' B) is formed from terms of these sizes, then -k1 e1 + e2:
    # each addition rounds by eps of its operands; 8 eps covers the handful of them.
    size = np.abs(dq) + np.abs(dxd) + 2 * np.abs(k1 * e1) + np.abs(dkq * B) + np.abs(e2)
    W_round = 8 * EPS * np.sum(np.abs(phi) * size, axis=1)
    return phi, W, W_round, dxd, dkq


CASES = [1, 2, 3]


@pytest.mark.parametrize("case", CASES)
def test_eq28_holds_to_rounding_at_every_step(paper_transients, case):
    # The chain rule, dV1/dt = sum(dV1/de1 e1' + dV1/dk k_q'), with dV1/de1 = phi and e1' =
    # q' - x_d', against eq. 28 from the logged e2: an identity of alpha (it holds iff alpha
    # = x_d' - k1 e1 - k_q' h(u)), so equal to rounding at every step (of the first 2 s, where
    # u, phi and k_q' h(u) are largest).
    data, r = paper_transients[case]
    assert r.completed and r.failure is None
    phi, W, W_round, dxd, dkq = _terms(data, r)
    dVdk = dV1_dk(r.e1, r.kq)
    chain = np.sum(phi * (r.dq - dxd) + dVdk * dkq, axis=1)
    tol = W_round + 8 * EPS * np.sum(np.abs(phi * (r.dq - dxd)) + np.abs(dVdk * dkq), axis=1)
    gap = np.abs(chain - W)
    k = int(np.argmax(gap / tol))
    assert np.all(gap <= tol), f"step {k}: chain rule {chain[k]!r} against eq. 28 {W[k]!r}"
    if case == 2:  # the k_q' term is really there (case 2's bound moves): up to 1.3e-2 of 6e-2
        assert np.max(np.abs(dVdk * dkq)) > 1e-3


@pytest.mark.parametrize("case", CASES)
def test_eq28_by_finite_differences_along_the_run(paper_transients, case):
    # dV1/dt by the central difference of the logged V1, against eq. 28 at the same step.
    # Inside a step the state is smooth (tau held, f smooth), but tau switches at each t_k,
    # so q'' and V1'' jump there while q, q', V1 and V1' = W are continuous. Taylor on each
    # side of t_k:
    #   (V_{k+1} - V_{k-1}) / 2h = W_k + (h/4) [V1'']_k + (h^2/12)(V1'''(xi+) + V1'''(xi-)),
    # with the jump [V1'']_k = sum_j phi_j [q'']_j = phi . M0(q_k)^-1 (tau_k - tau_{k-1}) (only
    # the torque jumps). The first term is the zero-order hold's and is computed exactly (the
    # closed-form M0, the logged torques); it reaches 1.2e-2 at the first steps, where tau
    # changes most. V1''' is estimated from eq. 28's own samples, whose second difference is
    # h [V1'']_k + (h^2/2)(V1'''(t_k+) + V1'''(t_k-)) + O(h^3); taking twice the largest such
    # estimate over the neighbouring steps covers the O(h^3) remainder (the estimate matches
    # the residual to a factor 1.0-1.3). Plus rounding: V1 to a few ulps, over 2h.
    data, r = paper_transients[case]
    assert r.completed and r.failure is None
    dt = r.t[1] - r.t[0]
    phi, W, W_round, _, _ = _terms(data, r)
    V = np.sum(V1(r.e1, r.kq), axis=1)
    fd = (V[2:] - V[:-2]) / (2 * dt)
    Minv = np.linalg.inv(np.array([closed_form_M(q) for q in r.q[1:-1]]))
    jump = np.sum(phi[1:-1] * np.einsum("kij,kj->ki", Minv, r.tau[1:-1] - r.tau[:-2]), axis=1)
    V3 = np.abs((W[2:] - 2 * W[1:-1] + W[:-2]) / dt**2 - jump / dt)
    padded = np.pad(V3, 1, mode="edge")
    V3_near = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
    tol = dt**2 / 6 * 2 * V3_near + 8 * EPS * np.maximum(V[2:], V[:-2]) / (2 * dt) + W_round[1:-1]
    residual = np.abs(fd - W[1:-1] - dt / 4 * jump)
    k = int(np.argmax(residual / tol))
    assert np.all(residual <= tol), (f"step {k + 1} (t = {r.t[k + 1]:.4g} s): dV1/dt by finite differences "
                                     f"{fd[k]!r} against eq. 28 {W[k + 1]!r} (hold term {dt / 4 * jump[k]:.3g})")
    # the hold term is real: without it the check fails at the first steps
    assert np.any(np.abs(fd - W[1:-1]) > tol)


def test_bound_samples_are_finite():
    # The reference's V1 and dV1/dk take k = inf (unconstrained) and k = 1e8 (case 3).
    assert V1(np.array([0.08]), np.array([1e8]))[0] == pytest.approx(0.5 * 0.08**2, rel=1e-15)
    assert dV1_dk(np.array([0.08]), np.array([1e8]))[0] == pytest.approx(-1e8 * 0.5 * (0.08e-8) ** 4, rel=1e-12)
    assert math.isfinite(V1(np.array([0.08]), np.array([np.inf]))[0])
