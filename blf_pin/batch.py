"""Many runs at once (DESIGN.md section 8): B scenarios that share robot, dt, duration and
barrier, simulated in one loop over a leading batch axis.

    summaries = simulate_batch(scenarios, transient=5.0)   # one RunSummary per scenario

Each step is the single run's (blf_pin.simulate with blf_pin.component.Controller and
blf_pin.plant.PinocchioPlant), on (B, n) arrays:

- signals x_d, k_q (and the disturbance's a, b, d) per run: offset + amplitude sin(w t + phase)
  with each run's parameters as rows (one row when every run has the same signal);
- the law: the same `BLFController.virtual_into` / `torque_from_id_into` with k1, K2 (B, n),
  where C0 q' + G0 + M0 alpha' is one RNEA per run; the observer: the same
  `NonlinearObserver.reset_from / estimate_from / advance` with M0 q' = RNEA(q, q', q') - nle;
- the plant: RK4 with Pinocchio's ABA for all runs per stage (blf_pin.model.BatchDynamics).
  C0(q, q') b(t) = c(q'; b) with c the symmetric bilinear velocity term of RNEA: at the start
  of the step by polarisation, (RNEA(q, q' + b, 0) - RNEA(q, q' - b, 0)) / 4 (it is also the
  logged f), and at the other RK4 stages folded into ABA: c(v, v) - c(v, b) = c(w, w) -
  c(b/2, b/2) with w = v - b/2, so q'' = a + ABA(q, w, tau + d + c(b/2, b/2)), one gravity-free
  RNEA per stage instead of two.

No trajectory is kept: each run's metrics (those of SimResult.metrics and compare.summarize)
are accumulated as it goes, one step behind (a step's row is added once the next step showed
it finite), and a run that breaches the bound (under a barrier that enforces it) or stops
being finite is taken out of the batch at that step with its metrics up to there, as a
single run stops. Results equal single runs to rounding (~1e-13 relative on paper case 2).

Not batched (`unsupported` says why; the sweep runs those one by one): the momentum observer
(it needs C0 itself), and plants other than the scenario's Pinocchio formula plant.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .barrier import make_barrier, u2max_per_run
from .controller import BLFController, LawBuffers
from .observer import NonlinearObserver
from .signals import Sinusoid

if TYPE_CHECKING:
    from .model import RobotModel
    from .scenario import Scenario

SETTLE_FRACTION = 0.05  # as blf_pin.compare: "within 5 %" of k_q(0) and of |e1(0)|
# scenario attributes that, when set, mean a plant or sensing stage the batch does not model
_PLANT_STAGES = ("plant", "sensing", "friction", "mismatch", "actuators", "limits", "saturation")


def unsupported(scenario: Scenario) -> str | None:
    """Why `scenario` cannot run in a batch (None if it can)."""
    if scenario.kf is not None and scenario.observer_type != "nonlinear":
        return f"observer type {scenario.observer_type!r} (the batch has the eq. 30 observer only)"
    for name in _PLANT_STAGES:
        if getattr(scenario, name, None) not in (None, (), {}):
            return f"scenario.{name} is set (the batch simulates the formula Pinocchio plant only)"
    return None


def batch_key(scenario: Scenario) -> tuple:
    """Scenarios with equal keys can share a batch: the same robot model (its URDF text, locked
    joints, gravity, armature), dt, duration, barrier, observer on or off."""
    r = scenario.robot
    robot = (r.source, r.urdf_xml, tuple(sorted(r.locked.items())), tuple(r.gravity), tuple(r.armature))
    return (robot, scenario.dt, scenario.duration, scenario.barrier, scenario.kf is None)


@dataclass
class JointSummary:
    """One joint's metrics (the names of SimResult.metrics' joints and compare.Row)."""

    max_abs_e1: float | None
    max_e1_over_kq: float | None
    rms_e1: float | None
    rms_e1_after_transient: float | None
    rms_e2: float | None
    max_abs_tau: float | None
    tau_squared_integral: float
    rms_f_minus_fhat_after_transient: float | None
    max_abs_tau_over_effort: float | None
    min_margin: float | None
    t_within_5pct_kq0: float | None
    t_within_5pct_e1_0: float | None
    bound_held: bool
    # the rms values of blf_pin.compare.summarize, whose `all` row the table shows: over every
    # logged step, non-finite ones included (nan then), where SimResult.metrics skips those
    rms_e1_after_transient_all: float | None = None
    rms_e2_all: float | None = None


@dataclass
class RunSummary:
    """What a single run's result gives the sweep table, without its trajectory."""

    steps: int  # logged steps (t = 0 included)
    planned_steps: int
    completed: bool
    constraint_satisfied: bool
    breach: dict[str, Any] | None  # t, step, joint, e1, k_q of the first breach
    failure: str | None  # why the run stopped early other than by a breach
    stopped_at: float | None  # [s], the last logged t of a run that did not complete
    joints: list[JointSummary] = field(default_factory=list)
    wall_time_s: float = 0.0  # the batch's wall time / its runs


class _Signal:
    """Sinusoids of B runs as (B, n) rows (or one row shared by all): value, d1, d2 at t,
    by the same operations as Sinusoid.sample."""

    def __init__(self, signals: Sequence[Sinusoid | None], n: int, minus: np.ndarray | None = None) -> None:
        zero = np.zeros(n)
        rows = [(zero, zero, zero, zero) if s is None else (s.offset, s.amplitude, s.frequency, s.phase)
                for s in signals]
        P = np.array(rows, dtype=float)  # (B, 4, n)
        if minus is not None:
            minus = np.broadcast_to(np.asarray(minus, dtype=float), (len(rows), n))
            P = np.concatenate([P, minus[:, None, :]], axis=1)
        self.shared = bool((P == P[:1]).all() | (np.isnan(P) & np.isnan(P[:1])).all())
        self._P = P[:1] if self.shared else P
        self._set()
        self.minus = minus is not None

    def _set(self) -> None:
        P = self._P
        self.offset, a, self.w, self.phase = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
        self.a = a
        self.aw = a * self.w  # Sinusoid.sample: a * w * c, -a * w * w * s
        self.maww = -a * self.w * self.w
        self.X1 = P[:, 4] if P.shape[1] > 4 else None

    def take(self, keep: np.ndarray) -> None:
        if not self.shared:
            self._P = self._P[keep]
            self._set()

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = self.w * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        value = self.offset + self.a * s
        if self.X1 is not None:  # k_q = k_c - X1
            value = value - self.X1
        return value, self.aw * c, self.maww * s


def simulate_batch(scenarios: Sequence[Scenario], *, transient: float = 5.0, threads: int = 1,
                   barrier: str | None = None) -> list[RunSummary]:
    """Simulate the scenarios (one batch key: robot, dt, duration, barrier, observer on/off)
    together; each run's metrics in the scenarios' order. `threads`: OpenMP threads of the
    Pinocchio calls (1 is fastest on a loaded 2-core machine; see README)."""
    if not scenarios:
        return []
    keys = {batch_key(s) for s in scenarios}
    if len(keys) > 1:
        raise ValueError("simulate_batch: the scenarios do not share robot, dt, duration, barrier and observer")
    for s in scenarios:
        why = unsupported(s)
        if why is not None:
            raise ValueError(f"simulate_batch: {s.name}: {why}")
    from .model import BatchDynamics

    s0 = scenarios[0]
    dyn = BatchDynamics(s0.robot, threads), BatchDynamics(s0.robot, threads, gravity=False)
    with np.errstate(all="ignore"):
        return _Batch(scenarios, dyn, transient, barrier or s0.barrier).run()


class _Batch:
    """The loop of simulate_batch; arrays are (Ba, n) over the Ba runs still going."""

    _pending: tuple[np.ndarray, ...] | None  # the last row (its step _pending_k), summed at the next commit

    def __init__(self, scenarios: Sequence[Scenario], dyn: Any, transient: float, barrier: str) -> None:
        s0 = scenarios[0]
        self.robot: RobotModel = s0.robot
        self.B, self.n = len(scenarios), s0.n
        self.dt = s0.dt
        self.steps = int(round(s0.duration / s0.dt))
        self.transient = transient
        self.dyn, self.dyn0 = dyn  # with gravity, without (for M0 x and C0 b, no G0 to cancel)
        self.joint_names = s0.joint_names
        self.effort = np.array([j.effort for j in self.robot.joints], dtype=float)
        self.law = BLFController.for_batch(np.array([s.k1 for s in scenarios]), np.array([s.K2 for s in scenarios]),
                                 make_barrier(barrier))
        self.enforce = self.law.barrier.constrains
        self.observer = None if s0.kf is None else NonlinearObserver.for_batch(np.array([s.kf for s in scenarios]))
        n = self.n
        self.ref = _Signal([s.reference for s in scenarios], n)
        self.bound = _Signal([s.bound.k_c for s in scenarios], n, minus=np.array([s.bound.X1 for s in scenarios]))
        d = [s.disturbance for s in scenarios]
        self.dist = [None if all(getattr(x, part) is None for x in d) else _Signal([getattr(x, part) for x in d], n)
                     for part in ("M0", "C0", "torque")]
        self.q = np.array([s.q0 for s in scenarios], dtype=float)
        self.dq = np.array([s.dq0 for s in scenarios], dtype=float)
        self.ids = np.arange(self.B)  # the active rows' indices into scenarios
        self.out: list[RunSummary | None] = [None] * self.B

    # ------------------------------------------------------------- batch arrays
    def _alloc(self, Ba: int) -> None:
        n = self.n
        self.buf = LawBuffers.full((Ba, n))
        a, b = self.dist[0] is not None, self.dist[1] is not None
        # the step's RNEA columns: with gravity C0 q' + G0 and C0 q' + G0 + M0 alpha' (eq. 33);
        # without, M0 q' (observer), M0 a (f) and RNEA(q, q' +- b, 0) (C0 b by polarisation)
        self.Q = np.empty((2, Ba, n))
        self.V = np.empty((2, Ba, n))
        self.A = np.zeros((2, Ba, n))
        self.R = np.empty((2, Ba, n))
        self.cols = (["p"] if self.observer is not None else []) + (["a"] if a else []) + (["bp", "bm"] if b else [])
        m = max(1, len(self.cols))
        self.Q0 = np.empty((m, Ba, n))
        self.V0 = np.zeros((m, Ba, n))
        self.A0 = np.zeros((m, Ba, n))
        self.R0 = np.empty((m, Ba, n))
        self.Qs = np.empty((2, Ba, n))  # stages 2-4: polarisation columns
        self.Vs = np.empty((2, Ba, n))
        self.Zs = np.zeros((2, Ba, n))
        self.Rs = np.empty((2, Ba, n))
        self.ddq = np.empty((Ba, n))

    def _rnea(self, Q, V, A, R, dyn=None) -> None:
        m, Ba, n = Q.shape
        shape = (m * Ba, n)
        (dyn or self.dyn).rnea_into(Q.reshape(shape), V.reshape(shape), A.reshape(shape), R.reshape(shape))

    def _cbb(self, q: np.ndarray, hb: np.ndarray) -> np.ndarray:
        """c(q; hb, hb) = C0(q, hb) hb = RNEA(q, hb, 0) without gravity, per row [N m]."""
        Qs, Vs = self.Qs[:1], self.Vs[:1]
        Qs[0] = q
        Vs[0] = hb
        self._rnea(Qs, Vs, self.Zs[:1], self.Rs[:1], self.dyn0)
        return self.Rs[0].copy()

    def _take(self, keep: np.ndarray) -> None:
        """Keep the batch rows `keep` (the others stopped)."""
        self.ids = self.ids[keep]
        self.q, self.dq = self.q[keep], self.dq[keep]
        law = self.law
        law.k1, law.K2 = law.k1[keep], law.K2[keep]
        for sig in (self.ref, self.bound, *self.dist):
            if sig is not None:
                sig.take(keep)
        obs = self.observer
        if obs is not None:
            obs.kf, obs.delta, obs._dt = obs.kf[keep], obs.delta[keep], -1.0
        for name in self._acc_names:
            setattr(self, name, getattr(self, name)[keep])
        self._alloc(len(self.ids))

    # ------------------------------------------------------------- the loop
    def run(self) -> list[RunSummary]:
        wall0 = time.perf_counter()
        dt, steps = self.dt, self.steps
        self._alloc(self.B)
        dyn, law, obs = self.dyn, self.law, self.observer
        # reset: the observer's delta(0) from M0(q0) q'0
        if obs is not None:
            p0 = np.empty_like(self.q)
            self.dyn0.rnea_into(self.q, np.zeros_like(self.q), self.dq, p0)  # M0(q0) q'0
            obs.reset_from(p0)
        self._init_acc()
        col = {c: i for i, c in enumerate(self.cols)}
        weights = (dt / 6.0, 2.0 * (dt / 6.0), 2.0 * (dt / 6.0), dt / 6.0)  # as PinocchioPlant
        half = 0.5 * dt
        dist_a, dist_b, dist_d = self.dist
        rows_next = None
        for k in range(steps + 1):
            t = k * dt
            q, dq, buf = self.q, self.dq, self.buf
            xd, dxd, ddxd = self.ref.at(t)
            kq, dkq, ddkq = self.bound.at(t)
            kq = np.broadcast_to(kq, q.shape)
            np.subtract(q, xd, buf.e1)
            np.subtract(dq, dxd, buf.de1)
            law.virtual_into(buf, dq, dxd, ddxd, kq, dkq, ddkq)
            # disturbance rows at t, t + dt/2, t + dt (the last is the next step's first)
            rows = rows_next if rows_next is not None else [None if s is None else s.at(t)[0] for s in self.dist]
            rows_half = [None if s is None else s.at(t + half)[0] for s in self.dist]
            rows_next = [None if s is None else s.at(t + dt)[0] for s in self.dist]
            # two RNEA calls: the law's terms; the observer's M0 q', f's M0 a and C0 b
            Q, V, A, R = self.Q, self.V, self.A, self.R
            Q[:] = q
            V[:] = dq
            A[1] = buf.dalpha
            self._rnea(Q, V, A, R)
            nle = R[0]
            a0, b0, d0 = rows
            R0 = self.R0
            if self.cols:
                Q0, V0, A0 = self.Q0, self.V0, self.A0
                Q0[:] = q
                if obs is not None:
                    A0[col["p"]] = dq
                if dist_a is not None:
                    A0[col["a"]] = a0
                if b0 is not None:  # (dist_b is not None)
                    np.add(dq, b0, V0[col["bp"]])
                    np.subtract(dq, b0, V0[col["bm"]])
                self._rnea(Q0, V0, A0, R0, self.dyn0)
            f_hat = None
            if obs is not None:
                f_hat = obs.estimate_from(R0[col["p"]], nle)
            tau = law.torque_from_id_into(buf, R[1], f_hat)
            if obs is not None:
                obs.advance(tau, dt)
            # the plant: RK4 with ABA, f = M a + C b + d at every stage
            u0 = tau
            if dist_b is not None:
                u0 = u0 + (R0[col["bp"]] - R0[col["bm"]]) * 0.25
            if dist_d is not None:
                u0 = u0 + d0
            f = u0 - tau
            if dist_a is not None:
                f = f + R0[col["a"]]
            ddq = dyn.aba_into(q, dq, u0, self.ddq)
            if dist_a is not None:
                ddq = ddq + a0
            Kq, Kv = [dq], [ddq]
            for h, j in ((half, 1), (half, 1), (dt, 2)):
                qs = q + h * Kq[-1]
                vs = dq + h * Kv[-1]
                ra, rb, rd = rows_half if j == 1 else rows_next
                u, w = tau, vs
                if rb is not None:  # C(q, v) b = c(v, b): M q'' + c(w, w) + G = tau + c(b/2, b/2), w = v - b/2
                    u, w = u + self._cbb(qs, 0.5 * rb), vs - 0.5 * rb
                if rd is not None:
                    u = u + rd
                acc = dyn.aba_into(qs, w, u, np.empty_like(qs))
                if ra is not None:
                    acc += ra
                Kq.append(vs)
                Kv.append(acc)
            w0, w1, w2, w3 = weights
            q_new = q + (w0 * Kq[0] + w1 * Kq[1] + w2 * Kq[2] + w3 * Kq[3])
            dq_new = dq + (w0 * Kv[0] + w1 * Kv[1] + w2 * Kv[2] + w3 * Kv[3])
            # this step's row: kept pending until the next step shows whether it ends the run
            e1 = buf.e1
            fd = f - f_hat if f_hat is not None else f
            row = (e1.copy(), np.array(kq), buf.e2.copy(), tau.copy(), fd, q, dq)
            u2 = u2max_per_run(e1 / kq)
            bad = ~(u2 < 1.0)
            self.q, self.dq = q_new, dq_new
            if bad.any() or k == steps:
                ended = self._check(k, row, bad)
                if ended.any():
                    keep = ~ended
                    self._commit(k, row)  # the ended runs' rows were summed in _finish
                    self._pending = tuple(r[keep] for r in row)
                    rows_next = [r if r is None or len(r) == 1 else r[keep] for r in rows_next]
                    self._take(keep)
                    if not len(self.ids):
                        break
                    continue
            self._commit(k, row)
        if len(self.ids):
            for i in range(len(self.ids)):  # completed: the last row is pending
                self._finish(i, steps, [self._pending_row(i)], None)
        wall = (time.perf_counter() - wall0) / self.B
        out = []
        for s in self.out:
            assert s is not None  # every run of the batch has ended by now (_finish)
            s.wall_time_s = wall
            out.append(s)
        return out

    # ------------------------------------------------------------- metrics
    _acc_names = ("max_abs_e1", "max_ratio", "sum_e1", "sum_e1_after", "sum_e2", "max_abs_tau", "sum_tau2",
                  "sum_fd_after", "min_margin", "held", "out_kq", "out_e0", "thr_kq", "thr_e0", "e0", "kq0",
                  "breach")

    def _init_acc(self) -> None:
        B, n = self.B, self.n
        z = lambda v: np.full((B, n), v)  # noqa: E731
        self.max_abs_e1, self.max_ratio, self.max_abs_tau = z(-np.inf), z(-np.inf), z(-np.inf)
        self.sum_e1, self.sum_e1_after, self.sum_e2, self.sum_tau2, self.sum_fd_after = (z(0.0) for _ in range(5))
        self.min_margin = z(np.inf)
        self.held = np.ones((B, n), dtype=bool)
        self.out_kq = np.full((B, n), -1)
        self.out_e0 = np.full((B, n), -1)
        self.thr_kq = self.thr_e0 = self.e0 = self.kq0 = z(np.nan)
        self.breach = np.full(B, None, dtype=object)
        self._count = 0  # committed rows (the same for every active run)
        self._count_after = 0
        self._pending = None
        self._pending_k = -1

    def _commit(self, k: int, row: tuple, keep: np.ndarray | None = None) -> None:
        """Add the pending row (step k - 1) to every active run's sums; `row` (step k) pends."""
        if k == 0:
            e1, kq = row[0], row[1]
            self.e0 = np.abs(e1)
            self.kq0 = np.array(kq)
            self.thr_kq = SETTLE_FRACTION * self.kq0
            self.thr_e0 = SETTLE_FRACTION * self.e0
        p = self._pending
        if p is not None:
            e1, kq, e2, tau, fd = p[:5]
            kp = self._pending_k
            a = np.abs(e1)
            np.maximum(self.max_abs_e1, a, out=self.max_abs_e1)
            np.maximum(self.max_ratio, a / kq, out=self.max_ratio)
            self.sum_e1 += e1 * e1
            self.sum_e2 += e2 * e2
            np.maximum(self.max_abs_tau, np.abs(tau), out=self.max_abs_tau)
            self.sum_tau2 += tau * tau
            if kp * self.dt >= self.transient:
                self.sum_e1_after += e1 * e1
                self.sum_fd_after += fd * fd
                self._count_after += 1
            np.minimum(self.min_margin, kq - a, out=self.min_margin)
            self.held &= a < kq
            np.putmask(self.out_kq, ~(a <= self.thr_kq), kp)
            np.putmask(self.out_e0, ~(a <= self.thr_e0), kp)
            self._count += 1
        self._pending, self._pending_k = row, k

    def _pending_row(self, i: int) -> tuple:
        assert self._pending is not None  # (called only while a row pends)
        return tuple(r[i] for r in self._pending)

    def _check(self, k: int, row: tuple, bad: np.ndarray) -> np.ndarray:
        """Step k's breaches and non-finite runs (simulate's checks, in its order); finishes the
        runs that end here and returns their mask."""
        e1, kq, tau, dq = row[0], row[1], row[3], row[6]
        finite_ratio = np.isfinite(np.abs(e1) / kq).all(axis=1)
        breach = bad & finite_ratio
        ended = bad & ~finite_ratio  # non-finite state
        for i in np.flatnonzero(breach & (self.breach == None)):  # noqa: E711 (object array)
            ratio = np.abs(e1[i]) / kq[i]
            jb = int(np.argmax(ratio))
            self.breach[i] = {"t": k * self.dt, "step": k, "joint": self.joint_names[jb], "e1": float(e1[i, jb]),
                              "k_q": float(kq[i, jb])}
        by_breach = breach if self.enforce else np.zeros_like(breach)
        if k == self.steps:
            ended |= ~np.isfinite(tau.sum(axis=1) + dq.sum(axis=1)) & ~by_breach
        for i in np.flatnonzero(ended | by_breach).tolist():
            tail = ([self._pending_row(i)] if self._pending is not None else []) + [tuple(r[i] for r in row)]
            self._finish(i, k, tail, None if by_breach[i] else self._non_finite(k, tail))
        return ended | by_breach

    def _non_finite(self, k: int, tail: list[tuple]) -> str:
        """The message of simulate._raise_non_finite for rows k - 1, k."""
        for offset, r in zip(range(len(tail) - 1, -1, -1), tail):
            i = k - offset
            if i < 0:
                continue
            finite = np.isfinite(r[3]) & np.isfinite(r[5]) & np.isfinite(r[6])
            if not finite.all():
                joint = self.joint_names[int(np.argmin(finite))]
                return f"a value stopped being finite at t = {i * self.dt:.6g} s (step {i}), joint {joint}"
        return f"a value stopped being finite at t = {k * self.dt:.6g} s (step {k})"

    def _finish(self, i: int, k: int, tail: list[tuple], failure: str | None) -> None:
        """Run i (batch row) ends with step k: its sums plus the uncommitted rows `tail`."""
        dt, n = self.dt, self.n
        steps = k + 1
        planned = self.steps + 1
        breach = self.breach[i]
        failed = failure is not None or (self.enforce and breach is not None)
        completed = not failed and steps == planned
        count, count_after = self._count, self._count_after
        joints = []
        t_last_rows = [k - len(tail) + 1 + j for j in range(len(tail))]
        for j in range(n):
            mx_e1, mx_ratio, mx_tau = self.max_abs_e1[i, j], self.max_ratio[i, j], self.max_abs_tau[i, j]
            s_e1, s_e2, s_e1a, s_fda = self.sum_e1[i, j], self.sum_e2[i, j], self.sum_e1_after[i, j], \
                self.sum_fd_after[i, j]
            c_e1 = c_e2 = count
            c_a = c_fd = count_after
            raw_e1a, raw_e2, raw_a = s_e1a, s_e2, count_after  # unfiltered (compare.summarize)
            s_tau2 = self.sum_tau2[i, j]
            mn = self.min_margin[i, j]
            held = bool(self.held[i, j])
            o_kq, o_e0 = int(self.out_kq[i, j]), int(self.out_e0[i, j])
            for kk, r in zip(t_last_rows, tail):
                e1, kq, e2, tau, fd = (x[j] for x in r[:5])  # numpy scalars: IEEE division
                a = abs(e1)
                after = kk * dt >= self.transient
                raw_e2 += e2 * e2
                if after:
                    raw_e1a += e1 * e1
                    raw_a += 1
                if math.isfinite(a):
                    mx_e1 = max(mx_e1, a)
                    s_e1 += e1 * e1
                    c_e1 += 1
                    if after:
                        s_e1a += e1 * e1
                        c_a += 1
                ratio = a / kq
                if math.isfinite(ratio):
                    mx_ratio = max(mx_ratio, ratio)
                if math.isfinite(e2):
                    s_e2 += e2 * e2
                    c_e2 += 1
                if math.isfinite(tau):
                    mx_tau = max(mx_tau, abs(tau))
                if kk < k:
                    s_tau2 += tau * tau
                if after and math.isfinite(fd):
                    s_fda += fd * fd
                    c_fd += 1
                m = kq - a
                if math.isfinite(m):
                    mn = min(mn, m)
                held = held and a < kq
                if not (a <= self.thr_kq[i, j]):
                    o_kq = kk
                if not (a <= self.thr_e0[i, j]):
                    o_e0 = kk
            effort = float(self.effort[j])
            max_tau = mx_tau if math.isfinite(mx_tau) else None
            kq0, e0 = float(self.kq0[i, j]), float(self.e0[i, j])

            def settle(last_out: int) -> float | None:
                if last_out < 0:
                    return 0.0
                return (last_out + 1) * dt if last_out + 1 < steps else None

            joints.append(JointSummary(
                max_abs_e1=mx_e1 if math.isfinite(mx_e1) else None,
                max_e1_over_kq=mx_ratio if math.isfinite(mx_ratio) else None,
                rms_e1=math.sqrt(s_e1 / c_e1) if c_e1 else None,
                rms_e1_after_transient=(math.sqrt(s_e1a / c_a) if c_a else None)
                if (steps - 1) * dt >= self.transient else None,
                rms_e2=math.sqrt(s_e2 / c_e2) if c_e2 else None,
                max_abs_tau=max_tau,
                tau_squared_integral=float(s_tau2 * dt) if steps > 1 else 0.0,
                rms_f_minus_fhat_after_transient=(math.sqrt(s_fda / c_fd) if c_fd else None)
                if (steps - 1) * dt >= self.transient else None,
                max_abs_tau_over_effort=(max_tau / effort if max_tau is not None else None)
                if math.isfinite(effort) else None,
                min_margin=mn if math.isfinite(mn) else None,
                t_within_5pct_kq0=settle(o_kq) if completed and math.isfinite(kq0) else None,
                t_within_5pct_e1_0=settle(o_e0) if completed and e0 > 0 else None,
                bound_held=held,
                rms_e1_after_transient_all=float(np.sqrt(raw_e1a / raw_a)) if raw_a else None,
                rms_e2_all=float(np.sqrt(raw_e2 / steps)),
            ))
        satisfied = breach is None and all(js.bound_held for js in joints)
        run = int(self.ids[i])
        self.out[run] = RunSummary(
            steps=steps, planned_steps=planned, completed=completed, constraint_satisfied=satisfied,
            breach=breach, failure=failure, stopped_at=None if completed else k * dt, joints=joints)
