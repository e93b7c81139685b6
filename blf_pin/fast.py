"""The compiled step (issue 13): the law, barrier, observer, RK4 glue and logging as array kernels.

Every kernel below is a plain Python function over numpy arrays (explicit loops over joints);
with numba installed (the `blf-pin[fast]` extra) each is compiled once with `cache=True` (the
machine code is kept in __pycache__, so only the first run on a machine pays the compile time)
and a closed-loop step becomes a few kernel calls around the Pinocchio calls, which stay in
Python (blf_pin.model):

    controller (blf_pin.component): CRBA + RNEA (model.dynamics_terms), then `ctrl_step`:
        errors, barrier terms, alpha, alpha' (eqs. 21-25), eq. 33, the eq. 30 observer
    plant (blf_pin.plant): `plant_begin`, then per RK4 stage ABA [+ the gravity-free ABA of
        a C0 b(t) disturbance] + `plant_stage` (the last one `plant_finish`)
    logging (blf_pin.simulate): `log_lumped`, one row of every signal

Without numba (or with BLF_PIN_FAST=0 in the environment, or `use(False)`) the package runs
its numpy path (blf_pin.controller, barrier, observer, plant), which gives the paper cases'
results bit for bit as before; the compiled path agrees with it to rounding (tests: 1e-12
over whole runs of paper case 2 and the Panda). It applies to the built-in barriers
(ImprovedLog, Log, Tan, Quadratic, exactly those classes) and observers (none,
NonlinearObserver); any other barrier or observer class, a plant with an extra torque and
any plant other than PinocchioPlant run the numpy path.

The kernels read and write rows of one workspace array per object ((rows, n), the row
indices below), so that a call passes few arguments (a numba call costs ~0.15 us per
argument on top of ~0.3 us).
"""

from __future__ import annotations

import importlib.util
import math
import os
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .component import Controller
    from .plant import PinocchioPlant


def _numba_present() -> bool:
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # e.g. sys.modules["numba"] = None
        return False


AVAILABLE: bool = _numba_present()  # numba is imported (and the kernels compiled) on first use only
FEATURE = "the compiled step (blf_pin.fast.use(True))"
INSTALL_HINT = f"{FEATURE} needs numba: pip install 'blf-pin[fast]'"  # str(MissingExtra(FEATURE, "numba", "fast"))
_enabled: bool = AVAILABLE and os.environ.get("BLF_PIN_FAST", "1") != "0"
_KERNELS: list[str] = []  # module functions compiled by _compile, helpers first
_compiled = False


def use(flag: bool) -> bool:
    """Switch the compiled path on or off for controllers and plants made from now on; returns
    the previous setting. Switching on without numba raises MissingExtra (one line: install it)."""
    global _enabled
    if flag and not AVAILABLE:
        from .exceptions import MissingExtra

        raise MissingExtra(FEATURE, "numba", "fast")
    previous, _enabled = _enabled, bool(flag)
    return previous


def enabled() -> bool:
    """Whether controllers and plants made now take the compiled path (when eligible)."""
    return _enabled


def _jit(f: Callable) -> Callable:
    """Mark f as a kernel: a plain function until _compile replaces it by numba's dispatcher."""
    _KERNELS.append(f.__name__)
    return f


def _compile() -> bool:
    """Import numba and make every kernel a dispatcher (compiled on its first call, or loaded from
    the cache); False when numba cannot be imported (the numpy path is then taken)."""
    global _compiled, AVAILABLE, _enabled
    if not _compiled:
        try:
            import numba
        except ImportError:
            AVAILABLE = _enabled = False
            return False
        g = globals()
        for name in _KERNELS:
            g[name] = numba.njit(cache=True, nogil=True, error_model="numpy")(g[name])
        _compiled = True
    return True


# ---------------------------------------------------------------- controller workspace rows
# The first nine rows are blf_pin.controller.LawBuffers in its field order.
E1, DE1, ALPHA, DALPHA, E2, PHI, TAU, W1, W2 = range(9)
XD, KQ, DKQ, FHAT = 9, 10, 11, 12
K1, K2, KF, DECAY, GAIN, DELTA, WBASE = 13, 14, 15, 16, 17, 18, 19
SCAL = 20  # [SCAL, 0] u2max of the last step, [SCAL, 1] barrier code, [SCAL, 2] observer code
CTRL_ROWS = 21


def workspace(n: int) -> np.ndarray:
    """The controller's workspace (CTRL_ROWS, max(n, 3)), NaN; its buffers are w[row, :n]."""
    return np.full((CTRL_ROWS, max(n, 3)), np.nan)


# series coefficients of h and h' (blf_pin.barrier): S_h = -sum x^(n-2) / (n (n-1)), n = 2..21
_SH = np.array([-1.0 / (m * (m - 1.0)) for m in range(2, 22)])
_SDH = np.array([-(2.0 * m - 1.0) / (m * (m - 1.0)) for m in range(2, 22)])
_PI = math.pi


@_jit
def _improved(e: float, k: float, sh: np.ndarray, sdh: np.ndarray) -> tuple[float, float, float, float]:
    """u, phi, h(u), h'(u) of the paper's barrier (eq. 1, 18; DESIGN.md section 1)."""
    u = e / k
    x = u * u
    phi = e / (1.0 - x)
    if x < 0.09:  # |u| < 0.3: the series (Horner), as blf_pin.barrier
        s0 = sh[19]
        s1 = sdh[19]
        for m in range(18, -1, -1):
            s0 = s0 * x + sh[m]
            s1 = s1 * x + sdh[m]
        return u, phi, u * x * s0, x * s1
    lg = math.log1p(-x)
    return u, phi, -(1.0 - x) * lg / u - u, ((1.0 + x) * lg + x) / x


@_jit
def _tan(e: float, k: float) -> tuple[float, float, float, float]:
    """u, phi, g, g' of the tangent barrier (blf_pin.barrier.Tan)."""
    u = e / k
    c = math.cos(0.5 * _PI * u * u)
    phi = e / (c * c)
    if abs(u) < 0.3:
        y2 = (_PI * u * u) ** 2
        g = u * y2 * (-1.0 / 6.0 + y2 * (1.0 / 120.0 + y2 * (-1.0 / 5040.0 + y2 * (1.0 / 362880.0
                                                                                  - y2 / 39916800.0))))
        dg = y2 * (-5.0 / 6.0 + y2 * (9.0 / 120.0 + y2 * (-13.0 / 5040.0 + y2 * (17.0 / 362880.0
                                                                               - y2 * 21.0 / 39916800.0))))
        return u, phi, g, dg
    y = _PI * u * u
    return u, phi, math.sin(y) / (_PI * u) - u, 2.0 * math.cos(y) - math.sin(y) / y - 1.0


@_jit
def ctrl_step(w: np.ndarray, sig: np.ndarray, i: int, q: np.ndarray, dq: np.ndarray, M: np.ndarray,
              nle: np.ndarray) -> float:
    """One controller step into the rows of w; returns max u^2 (NaN if any value is).

    sig[i] holds x_d, x_d', x_d'', k_q, k_q', k_q'' (n each) at t. Eqs. 21-25 and 33 as
    blf_pin.controller.BLFController.virtual_into / torque_into; the eq. 30 observer as
    blf_pin.observer.NonlinearObserver (estimate, then advance with the applied torque).
    """
    n = q.shape[0]
    bar = int(w[SCAL, 1])
    obs = int(w[SCAL, 2])
    u2max = -1.0
    for j in range(n):
        xd, dxd, ddxd = sig[i, j], sig[i, n + j], sig[i, 2 * n + j]
        kq, dkq, ddkq = sig[i, 3 * n + j], sig[i, 4 * n + j], sig[i, 5 * n + j]
        e1 = q[j] - xd
        de1 = dq[j] - dxd
        if bar == 0:
            u, phi, B, dB = _improved(e1, kq, _SH, _SDH)
        elif bar == 1:
            u = e1 / kq
            phi = u / (kq * (1.0 - u * u))
            B, dB = -u, -1.0
        elif bar == 2:
            u, phi, B, dB = _tan(e1, kq)
        else:
            u = e1 / kq
            phi, B, dB = e1, 0.0, 0.0
        x = u * u
        if x > u2max or x != x:  # NaN propagates (a non-finite state is a stop)
            if not u2max != u2max:
                u2max = x
        k1 = w[K1, j]
        alpha = dxd - k1 * e1 - dkq * B
        du = (de1 - u * dkq) / kq
        w[E1, j] = e1
        w[DE1, j] = de1
        w[ALPHA, j] = alpha
        w[DALPHA, j] = ddxd - k1 * de1 - ddkq * B - dkq * dB * du
        w[E2, j] = dq[j] - alpha
        w[PHI, j] = phi
        w[XD, j] = xd
        w[KQ, j] = kq
        w[DKQ, j] = dkq
    for j in range(n):
        s = 0.0
        p = 0.0
        for m in range(n):
            s += M[j, m] * w[DALPHA, m]
            p += M[j, m] * dq[m]
        fhat = 0.0
        if obs == 1:
            kfp = w[KF, j] * p
            w[WBASE, j] = kfp - nle[j]
            fhat = w[DELTA, j] + kfp
        w[FHAT, j] = fhat
        w[TAU, j] = s + nle[j] - w[K2, j] * w[E2, j] - w[PHI, j] - fhat
    if obs == 1:
        for j in range(n):
            w[DELTA, j] = w[DECAY, j] * w[DELTA, j] - w[GAIN, j] * (w[TAU, j] + w[WBASE, j])
    w[SCAL, 0] = u2max
    return u2max


# ---------------------------------------------------------------- plant workspace rows
# y = (q, q') at the start of the step; the stage state (qs, vs); the stage's ABA inputs
# vs - b/2, b/2 and u = tau + d; the RK4 slopes K of the four stages.
PY_Q, PY_V, PS_Q, PS_V, PS_W, PS_BH, P_U, P_TAU, P_DDQ0 = range(9)
P_KQ = 9  # 9..12: K_q of stages 1-4; 13..16: K_v
P_KV = 13
P_SCAL = 17  # [P_SCAL, 0..3] RK4 weights dt/6 (1, 2, 2, 1); [P_SCAL, 4] dt; [P_SCAL, 5] 1 with C0 b(t)
PLANT_ROWS = 18
_PLANT_WIDTH = 6
# signal rows of the plant: a, b, d (n each) at t + m dt / 2; stage s uses m = _STAGE_ROW[s]
_STAGE_ROW = np.array([0, 1, 1, 2])


@_jit
def _stage_inputs(w: np.ndarray, sig: np.ndarray, r: int, n: int) -> None:
    """ABA inputs of a stage at signal row r: vs - b/2, b/2, tau + d."""
    for j in range(n):
        bh = 0.5 * sig[r, n + j]
        w[PS_BH, j] = bh
        w[PS_W, j] = w[PS_V, j] - bh
        w[P_U, j] = w[P_TAU, j] + sig[r, 2 * n + j]


@_jit
def plant_begin(w: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, sig: np.ndarray, i: int) -> None:
    """Start a step at (q, q') with tau held: stage 1's state and ABA inputs."""
    n = q.shape[0]
    for j in range(n):
        w[PY_Q, j] = q[j]
        w[PY_V, j] = dq[j]
        w[PS_Q, j] = q[j]
        w[PS_V, j] = dq[j]
        w[P_TAU, j] = tau[j]
    _stage_inputs(w, sig, 2 * i, n)


@_jit
def plant_stage(w: np.ndarray, sig: np.ndarray, i: int, s: int, r1: np.ndarray, r2: np.ndarray) -> None:
    """Stage s (0..2): slope K_s from q'' = r1 - r2 + a (r1 = ABA(qs, vs - b/2, tau + d),
    r2 = the gravity-free ABA at (qs, b/2, 0); r1 + a without C0 b), then stage s + 1's state
    y + h K_s and its ABA inputs."""
    n = r1.shape[0]
    r = 2 * i + _STAGE_ROW[s]
    h = w[P_SCAL, 4] * (0.5 if s < 2 else 1.0)
    with_b = w[P_SCAL, 5] != 0.0
    for j in range(n):
        kv = (r1[j] - r2[j] if with_b else r1[j]) + sig[r, j]
        if s == 0:
            w[P_DDQ0, j] = kv
        w[P_KQ + s, j] = w[PS_V, j]
        w[P_KV + s, j] = kv
    for j in range(n):
        w[PS_Q, j] = w[PY_Q, j] + h * w[P_KQ + s, j]
        w[PS_V, j] = w[PY_V, j] + h * w[P_KV + s, j]
    _stage_inputs(w, sig, 2 * i + _STAGE_ROW[s + 1], n)


@_jit
def plant_finish(w: np.ndarray, sig: np.ndarray, i: int, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Stage 4's slope, then y + dt/6 (K1 + 2 K2 + 2 K3 + K4): the new (q, q') in a new array."""
    n = r1.shape[0]
    r = 2 * i + 2
    with_b = w[P_SCAL, 5] != 0.0
    y = np.empty(2 * n)
    for j in range(n):
        w[P_KQ + 3, j] = w[PS_V, j]
        w[P_KV + 3, j] = (r1[j] - r2[j] if with_b else r1[j]) + sig[r, j]
    for j in range(n):
        sq = 0.0
        sv = 0.0
        for s in range(4):
            sq += w[P_SCAL, s] * w[P_KQ + s, j]
            sv += w[P_SCAL, s] * w[P_KV + s, j]
        y[j] = w[PY_Q, j] + sq
        y[n + j] = w[PY_V, j] + sv
    return y


# ---------------------------------------------------------------- logging
# columns of a log row, in blf_pin.result.SIGNALS order (e1 is computed after the run)
LOG_SIGNALS = ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat")


@_jit
def log_lumped(log: np.ndarray, k: int, q: np.ndarray, dq: np.ndarray, cw: np.ndarray, M: np.ndarray,
               nle: np.ndarray, ddq: np.ndarray) -> None:
    """Row k of the log; f = M0 q'' + C0 q' + G0 - tau with the nominal model (any plant)."""
    n = q.shape[0]
    for j in range(n):
        s = 0.0
        for m in range(n):
            s += M[j, m] * ddq[m]
        log[k, 0, j] = q[j]
        log[k, 1, j] = dq[j]
        log[k, 2, j] = cw[XD, j]
        log[k, 4, j] = cw[E2, j]
        log[k, 5, j] = cw[KQ, j]
        log[k, 6, j] = cw[TAU, j]
        log[k, 7, j] = s + nle[j] - cw[TAU, j]
        log[k, 8, j] = cw[FHAT, j]


# ---------------------------------------------------------------- signal grids
class Grid:
    """Signal rows of a fixed-step loop as one array per chunk of steps (blf_pin.signals.SignalTable
    with the same tabulated times, so the same bits): `at(t)` -> (chunk, i), where the rows of
    the step at t are chunk[s i .. s i + s] (s = substeps); absent signals are zeros."""

    def __init__(self, sample: Callable[[np.ndarray], tuple[np.ndarray | None, ...]], dt: float, n: int,
                 substeps: int = 1) -> None:
        from .signals import _CHUNK, _FIRST_CHUNK, _ON_GRID

        self._sample, self._dt, self._n, self._s = sample, float(dt), n, int(substeps)
        self._inv, self._h = 1.0 / self._dt, self._dt / substeps
        self._first, self._most, self._tol = _FIRST_CHUNK, _CHUNK, _ON_GRID
        self._base, self._len = 0, 0
        self._chunk = np.zeros((0, 0))

    def at(self, t: float) -> tuple[np.ndarray, int]:
        k = round(t * self._inv)
        i = k - self._base
        if 0 <= i < self._len and t == k * self._dt:
            return self._chunk, i
        if abs(t - k * self._dt) > self._tol * self._dt or k < 0:  # off the grid: at t itself
            return self._stack(t + self._h * np.arange(self._s + 1)), 0
        if not 0 <= i < self._len:  # the chunk of steps k, k + 1, ...
            self._base, self._len, i = k, min(self._most, max(self._first, k)), 0
            self._chunk = self._stack(np.arange(self._s * k, self._s * (k + self._len) + 1) * self._h)
        return self._chunk, i

    def _stack(self, times: np.ndarray) -> np.ndarray:
        parts = self._sample(times)
        out = np.zeros((times.size, len(parts) * self._n))
        for m, a in enumerate(parts):
            if a is not None:
                out[:, m * self._n:(m + 1) * self._n] = a
        return out


# ---------------------------------------------------------------- the objects' fast steps
def controller_code(ctrl: Controller) -> tuple[int, int] | None:
    """(barrier code, observer code) when the compiled path can run this controller, else None."""
    from .barrier import ImprovedLog, Log, Quadratic, Tan
    from .component import Controller
    from .controller import BLFController
    from .observer import NonlinearObserver

    if not _enabled or type(ctrl) is not Controller or type(ctrl.law) is not BLFController:
        return None
    b = {ImprovedLog: 0, Log: 1, Tan: 2, Quadratic: 3}.get(type(ctrl.law.barrier))  # exactly these classes
    if b is None:
        return None
    obs = ctrl.observer
    if obs is not None and type(obs) is not NonlinearObserver:
        return None
    return b, (0 if obs is None else 1)


class FastController:
    """The compiled step of a blf_pin.component.Controller, on its workspace `w` (CTRL_ROWS, n)."""

    def __init__(self, ctrl: Controller, codes: tuple[int, int]) -> None:
        self.ctrl = ctrl
        w = self.w = ctrl._w
        w[K1, :ctrl.n], w[K2, :ctrl.n] = ctrl.law.k1, ctrl.law.K2
        w[SCAL] = 0.0
        w[SCAL, 1], w[SCAL, 2] = codes
        self.grid = Grid(ctrl._sample, ctrl.dt, ctrl.n)
        from .model import DynamicsTerms

        calls = ctrl.model.bound_calls()
        self.crba, self.nle, self.terms = calls.mass_matrix, calls.nonlinear_effects, DynamicsTerms
        self.tau = w[TAU, :ctrl.n]

    def reset(self) -> None:
        """After the observer's reset: its state becomes a view of the workspace (kept current)."""
        obs: Any = self.ctrl.observer  # a NonlinearObserver (controller_code)
        w, n = self.w, self.ctrl.n
        if obs is not None:
            decay = np.exp(-obs.kf * self.ctrl.dt)  # as NonlinearObserver.advance
            w[KF, :n], w[DECAY, :n], w[GAIN, :n], w[DELTA, :n] = obs.kf, decay, 1.0 - decay, obs.delta
            obs.delta = w[DELTA, :n]

    def step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        sig, i = self.grid.at(t)
        M, nle = self.crba(q), self.nle(q, dq)
        ctrl = self.ctrl
        ctrl.terms = self.terms(M, nle, None)
        ctrl._u2max = ctrl_step(self.w, sig, i, q, dq, M, nle)
        return self.tau


def for_controller(ctrl: Controller) -> FastController | None:
    """The compiled step of `ctrl`, or None (numba missing or off, or a barrier/observer of its own)."""
    codes = controller_code(ctrl)
    return None if codes is None or not _compile() else FastController(ctrl, codes)


def for_plant(plant: PinocchioPlant) -> FastPlant | None:
    """The compiled RK4 step of `plant`, or None (numba missing or off, a subclass, an extra torque)."""
    from .plant import PinocchioPlant

    if not _enabled or type(plant) is not PinocchioPlant or plant.extra_torque is not None or not _compile():
        return None
    return FastPlant(plant)


class FastPlant:
    """The compiled RK4 step of a blf_pin.plant.PinocchioPlant: the same stages at the same signal
    times; a C0 b(t) disturbance enters each stage as ABA(qs, vs - b/2, tau + d) minus the
    gravity-free ABA at (qs, b/2, 0) (RobotModel.velocity_product_acceleration) instead of a
    Coriolis matrix, equal to rounding (DESIGN.md section 8)."""

    def __init__(self, plant: PinocchioPlant) -> None:
        n = plant.n
        self.plant = plant
        self.w = w = np.zeros((PLANT_ROWS, max(n, _PLANT_WIDTH)))
        w[P_SCAL, :4] = np.array([1.0, 2.0, 2.0, 1.0]) * (plant.dt / 6.0)  # as PinocchioPlant's weights
        w[P_SCAL, 4] = plant.dt
        self.has_b = plant.disturbance.C0 is not None
        w[P_SCAL, 5] = 1.0 if self.has_b else 0.0
        self.grid = Grid(plant._sample, plant.dt, n, 2)
        calls = plant.model.bound_calls()
        self.forward, self.product = calls.forward_dynamics, calls.velocity_product_acceleration
        self.stage_q, self.stage_w, self.half_b = w[PS_Q, :n], w[PS_W, :n], w[PS_BH, :n]
        self.u, self.ddq0 = w[P_U, :n], w[P_DDQ0, :n]
        self.t = math.nan  # start of the last step

    def step(self, t: float, tau: np.ndarray) -> np.ndarray:
        plant, w = self.plant, self.w
        sig, i = self.grid.at(t)
        q, dq = plant._q, plant._dq
        plant_begin(w, q, dq, tau, sig, i)
        forward, qs, ws, u = self.forward, self.stage_q, self.stage_w, self.u
        if self.has_b:
            product, bh = self.product, self.half_b
            plant_stage(w, sig, i, 0, forward(qs, ws, u), product(qs, bh))
            plant_stage(w, sig, i, 1, forward(qs, ws, u), product(qs, bh))
            plant_stage(w, sig, i, 2, forward(qs, ws, u), product(qs, bh))
            y = plant_finish(w, sig, i, forward(qs, ws, u), product(qs, bh))
        else:  # ws is vs here (b = 0)
            r = forward(qs, ws, u)
            plant_stage(w, sig, i, 0, r, r)
            r = forward(qs, ws, u)
            plant_stage(w, sig, i, 1, r, r)
            r = forward(qs, ws, u)
            plant_stage(w, sig, i, 2, r, r)
            r = forward(qs, ws, u)
            y = plant_finish(w, sig, i, r, r)
        n = plant.n
        self.t, plant._q0_last = t, q
        plant._y, plant._q, plant._dq = y, y[:n], y[n:]
        return self.ddq0

    def disturbance_torque(self, M: np.ndarray | None) -> np.ndarray:
        """f = M a + C b + d at the start of the last step (the numpy path's formula), a new array."""
        plant, n = self.plant, self.plant.n
        sig, i = self.grid.at(self.t)
        a, b, d = (sig[2 * i, m * n:(m + 1) * n] for m in range(3))
        q0, dq0 = plant._q0_last, self.w[PY_V, :n]
        f = d.copy()
        if self.has_b:
            f = np.dot(plant.model.coriolis_matrix(q0, dq0), b) + d
        if M is None:
            M = plant.model.mass_matrix(q0)
        return f + np.dot(M, a)


def logger(res: Any, plant: Any, ctrl: Controller) -> Any:
    """log(k, q, dq, ddq): row k of every signal in one compiled call, or None (the numpy logging).

    The result's arrays become views of one block (N, 9, n) for the run; `log.close()` makes
    them contiguous arrays again. f is the lumped f = M0 q'' + C0 q' + G0 - tau of the nominal
    model at the step's start (for a compiled PinocchioPlant on the controller's model it is
    the formula to rounding); a numpy-path PinocchioPlant on the controller's model (e.g. with
    an extra torque) keeps the numpy logging of its own formula.
    """
    from .component import Controller

    if not _enabled or type(ctrl) is not Controller or not _compile():
        return None
    exact = getattr(plant, "disturbance_torque", None) is not None and getattr(plant, "model", None) is ctrl.model
    if exact and not isinstance(getattr(plant, "_fast", None), FastPlant):
        return None
    block = np.full((res.t.size, len(LOG_SIGNALS), ctrl.n), np.nan)
    names = [name for name in LOG_SIGNALS if name != "e1"]
    for name in names:
        setattr(res, name, block[:, LOG_SIGNALS.index(name)])
    cw, kernel = ctrl._w, log_lumped

    def log(k: int, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
        terms: Any = ctrl.terms  # set by the step just taken
        kernel(block, k, q, dq, cw, terms.M, terms.nle, ddq)

    def close() -> None:
        for name in names:
            setattr(res, name, np.ascontiguousarray(getattr(res, name)))

    log.close = close  # type: ignore[attr-defined]
    return log


def compile_all(n: int = 2) -> float:
    """Compile (or load from the cache) every kernel for n joints; returns the seconds it took."""
    t0 = time.perf_counter()
    if AVAILABLE and _compile():
        w, pw, sig = workspace(n), np.zeros((PLANT_ROWS, max(n, _PLANT_WIDTH))), np.zeros((3, 6 * n))
        x, M, log = np.zeros(n), np.eye(n), np.zeros((1, 9, n))
        w[SCAL] = 0.0
        ctrl_step(w, sig, 0, x, x, M, x)
        plant_begin(pw, x, x, x, sig, 0)
        plant_stage(pw, sig, 0, 0, x, x)
        plant_finish(pw, sig, 0, x, x)
        log_lumped(log, 0, x, x, w, M, x, x)
    return time.perf_counter() - t0


def prepare() -> str | None:
    """Compile (or load from numba's cache) the kernels now, when the compiled path is on, so that
    a run's first step does not; a line saying how long it took when they were compiled anew
    (not loaded), else None. `blf-pin run` calls it before it starts the loop."""
    if not _enabled:
        return None
    before = _cache_misses()  # numba's counts are per process: only misses of this call count
    seconds = compile_all()
    if _cache_misses() == before:
        return None
    return f"compiled the step's kernels in {seconds:.1f} s (numba; cached for later runs)"


def _cache_misses() -> int:
    """Kernels numba has compiled anew (not loaded from its cache) in this process so far."""
    return sum(sum(k.stats.cache_misses.values()) for k in kernels().values() if hasattr(k, "stats"))


def kernels() -> dict[str, Any]:
    """The kernels by name (numba's dispatchers once compiled; `.py_func` is the Python source)."""
    return {f.__name__: f for f in (ctrl_step, plant_begin, plant_stage, plant_finish, log_lumped)}
