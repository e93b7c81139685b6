"""The compiled step (blf_pin.fast, issue 13) against the numpy path: whole runs agree to
1e-12, the fallbacks are taken where they must be, the package works without numba, and the
polarisation identity the compiled plant relies on holds on three arms."""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
import pytest
from reference import ROOT, SCENARIOS

from blf_pin import BlfWarning, Controller, PinocchioPlant, SimulationError, fast, load_scenario, run, simulate
from blf_pin.barrier import ImprovedLog
from blf_pin.observer import MomentumObserver

pytestmark = pytest.mark.skipif(not fast.AVAILABLE, reason="numba is not installed (blf-pin[fast])")

SIGNALS = ("q", "dq", "qd", "e1", "e2", "kq", "tau", "f", "fhat")


@contextmanager
def path(compiled: bool):
    previous = fast.use(compiled)
    try:
        yield
    finally:
        fast.use(previous)


def both(make):
    """(numpy-path result, compiled-path result) of make() -> SimResult."""
    with path(False):
        plain = make()
    with path(True):
        compiled = make()
    return plain, compiled


def assert_close(plain, compiled, tol=1e-12):
    # 1e-12 of each signal's own scale (at least 1): the two paths differ in the order of a
    # few floating-point sums per step (Horner against a power series, dot products, the
    # polarised C0 b); the closed loop keeps that at ~1e-14, so 1e-12 still fails on any
    # error in a term of the law, the observer, the RK4 stages or the log.
    assert plain.steps == compiled.steps and plain.completed == compiled.completed
    for name in SIGNALS:
        a, b = getattr(plain, name), getattr(compiled, name)
        scale = max(1.0, float(np.max(np.abs(a[np.isfinite(a)]), initial=0.0)))
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), name
        fin = np.isfinite(a)
        assert np.max(np.abs(a[fin] - b[fin]), initial=0.0) <= tol * scale, name


@pytest.mark.parametrize("name", ["paper_case2", "panda_tracking"])
def test_whole_runs_agree_to_1e12(name):
    s = load_scenario(SCENARIOS / f"{name}.yaml")
    plain, compiled = both(lambda: run(s))
    assert plain.completed and compiled.completed
    assert compiled.steps == round(s.duration / s.dt) + 1
    assert_close(plain, compiled)
    # the paths are different code: the compiled run is not the numpy run by accident
    assert not np.array_equal(plain.tau, compiled.tau)


@pytest.mark.filterwarnings("ignore::blf_pin.BlfWarning")  # case 3's known ZOH warning
@pytest.mark.parametrize(("name", "barrier"), [("paper_case1", None), ("paper_case2", "log"),
                                               ("paper_case2", "tan"), ("paper_case3", None),
                                               ("paper_case2", "quadratic")])
def test_every_builtin_barrier_and_no_observer_agree(name, barrier):
    # case 1: no observer; case 3: k_q = 1e8; the other barriers' own formulas (tan's series
    # and closed form, log's phi, the quadratic's zero B)
    s = replace(load_scenario(SCENARIOS / f"{name}.yaml"), duration=4.0)
    plain, compiled = both(lambda: run(s, barrier=barrier, stop_on_breach=False))
    assert_close(plain, compiled)


def test_a_breach_and_a_divergence_end_both_paths_at_the_same_step():
    # the quadratic law breaches the bound of barrier_vs_quadratic (recorded, the run goes on);
    # a stop_on_breach run of it stops there; case 3 with K2 = 100 diverges under the
    # zero-order hold (dt M0^-1 K2 > 2) until a value is not finite
    s = load_scenario(SCENARIOS / "barrier_vs_quadratic.yaml")
    plain, compiled = both(lambda: run(s, barrier="quadratic", stop_on_breach=False))
    assert plain.first_breach is not None and compiled.first_breach.step == plain.first_breach.step
    assert_close(plain, compiled)
    plain, compiled = both(lambda: run(s, barrier="log"))
    assert plain.completed and compiled.completed  # the barrier holds on both paths
    with pytest.warns(BlfWarning):
        s3 = load_scenario(SCENARIOS / "paper_case3.yaml").replace({"controller.K2": 100.0})
    plain, compiled = both(lambda: run(s3))
    assert isinstance(plain.failure, SimulationError) and type(compiled.failure) is type(plain.failure)
    assert compiled.failure.step == plain.failure.step and compiled.steps == plain.steps
    head = slice(0, plain.steps // 2)  # before the growth makes 1e-12 meaningless
    assert np.allclose(compiled.q[head], plain.q[head], rtol=0, atol=1e-12)


def test_controller_and_plant_steps_agree_in_a_user_loop():
    # Controller.step and PinocchioPlant.step on each path, driven by a loop here: every value
    # of `last`, the observer's state and the plant's disturbance_torque agree
    s = load_scenario(SCENARIOS / "paper_case2.yaml")
    out = {}
    for compiled in (False, True):
        with path(compiled):
            ctrl = Controller.from_scenario(s)
            plant = PinocchioPlant(s.robot, s.dt, s.disturbance)
            assert (ctrl._fast is not None) == compiled and (plant._fast is not None) == compiled
        plant.reset(s.q0, s.dq0)
        ctrl.reset(plant.q, plant.dq)
        rows = []
        for k in range(3000):
            q_before = plant.q
            tau = ctrl.step(k * s.dt, plant.q, plant.dq)
            plant.step(k * s.dt, tau)
            assert plant.q is not q_before  # new state arrays every step, on both paths
            rows.append(np.concatenate([ctrl.last.as_dict()[name] for name in ctrl.last.NAMES[:-1]]
                                       + [ctrl.observer.delta, plant.disturbance_torque(), [ctrl.last.u2max]]))
        out[compiled] = np.array(rows)
    scale = np.maximum(1.0, np.abs(out[False]).max(axis=0))
    assert np.all(np.abs(out[True] - out[False]) <= 1e-12 * scale)  # as in assert_close


class MyBarrier(ImprovedLog):
    """A user's barrier: the paper's, with phi doubled (its own class, so the numpy path)."""

    def terms(self, e, k):
        t = super().terms(e, k)
        return t._replace(phi=2.0 * t.phi)


def test_a_users_barrier_and_other_observers_take_the_numpy_path():
    s = replace(load_scenario(SCENARIOS / "paper_case2.yaml"), duration=2.0)
    with path(True):
        ctrl = Controller.from_scenario(s, MyBarrier())
        assert ctrl._fast is None
        mine = simulate(PinocchioPlant(s.robot, s.dt, s.disturbance), ctrl, q0=s.q0, dq0=s.dq0, duration=2.0)
        momentum = Controller(s.robot, s.make_controller(), s.reference, s.bound, s.dt, MomentumObserver(s.kf))
        assert momentum._fast is None
        friction = PinocchioPlant(s.robot, s.dt, s.disturbance, extra_torque=lambda q, dq: -0.1 * dq)
        assert friction._fast is None
    with path(False):
        ref = simulate(PinocchioPlant(s.robot, s.dt, s.disturbance), Controller.from_scenario(s, MyBarrier()),
                       q0=s.q0, dq0=s.dq0, duration=2.0)
    assert mine.completed
    # the barrier is honoured (phi doubled changes the run) ...
    assert not np.allclose(mine.tau, run(s).tau, atol=1e-6)
    # ... by the numpy law (the plant and the log stay compiled): the all-numpy run to 1e-12
    assert_close(ref, mine)


def test_a_plant_that_is_not_the_model_logs_the_lumped_f():
    # a mismatched plant (another model): the compiled controller and the log kernel's lumped
    # f = M0 q'' + C0 q' + G0 - tau against the numpy path
    from blf_pin.model import RobotModel

    s = replace(load_scenario(SCENARIOS / "paper_case2.yaml"), duration=3.0)
    other = RobotModel.from_urdf(ROOT / "urdf" / "two_link.urdf")

    def make():
        return simulate(PinocchioPlant(other, s.dt, s.disturbance), Controller.from_scenario(s), q0=s.q0,
                        dq0=s.dq0, duration=3.0)

    plain, compiled = both(make)
    assert_close(plain, compiled)


@pytest.mark.parametrize("name", ["paper_case2", "panda_tracking", "ur5_tracking"])
def test_polarised_velocity_product(name):
    # DESIGN.md section 8: C0(q, v) b is the symmetric bilinear velocity product, so
    # C0(q, v) b = (RNEA(q, v + b, 0) - RNEA(q, v - b, 0)) / 4 and the compiled plant's
    # ABA(q, v - b/2, tau) - ABA_no_gravity(q, b/2, 0) = ABA(q, v, tau + C0(q, v) b).
    # 1e-12 relative: both sides are a few ulps of products of size |M0^-1| |v| |b|.
    robot = load_scenario(SCENARIOS / f"{name}.yaml").robot
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = robot.neutral() + rng.uniform(-1.5, 1.5, robot.n)
        v, b, tau = rng.normal(size=(3, robot.n))
        Cb = robot.coriolis_matrix(q, v) @ b
        z = np.zeros(robot.n)
        rnea = (robot.inverse_dynamics(q, v + b, z) - robot.inverse_dynamics(q, v - b, z)) / 4
        assert np.allclose(rnea, Cb, rtol=0, atol=1e-12 * max(1.0, np.abs(Cb).max()))
        ref = robot.forward_dynamics(q, v, tau + Cb)
        mine = robot.forward_dynamics(q, v - 0.5 * b, tau) - robot.velocity_product_acceleration(q, 0.5 * b)
        assert np.allclose(mine, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))
    # after set_armature the gravity-free copy follows the model
    robot.set_armature(np.full(robot.n, 0.2))
    assert np.allclose(robot.forward_dynamics(q, v - 0.5 * b, tau) - robot.velocity_product_acceleration(q, 0.5 * b),
                       robot.forward_dynamics(q, v, tau + robot.coriolis_matrix(q, v) @ b), rtol=0, atol=1e-9)


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), **env))


def test_without_numba_the_package_runs_its_numpy_path():
    # numba made unimportable: blf_pin imports, runs case 2 on the numpy path (the same bits as
    # this process's numpy path) and refuses fast.use(True) with one line
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import hashlib, numpy as np\n"
        "from dataclasses import replace\n"
        "from blf_pin import fast, load_scenario, run, MissingExtra\n"
        "assert not fast.AVAILABLE and not fast.enabled()\n"
        f"r = run(replace(load_scenario({str(SCENARIOS / 'paper_case2.yaml')!r}), duration=2.0))\n"
        "print(r.completed, hashlib.sha256(np.ascontiguousarray(r.tau).tobytes() + r.q.tobytes()).hexdigest())\n"
        "try:\n    fast.use(True)\nexcept MissingExtra as e:\n    print(e)\n"
    )
    done = _python(code, BLF_PIN_FAST="1")
    assert done.returncode == 0, done.stderr
    first, message = done.stdout.strip().splitlines()
    completed, digest = first.split()
    with path(False):
        r = run(replace(load_scenario(SCENARIOS / "paper_case2.yaml"), duration=2.0))
    import hashlib

    assert completed == "True"
    assert digest == hashlib.sha256(np.ascontiguousarray(r.tau).tobytes() + r.q.tobytes()).hexdigest()
    assert message == fast.INSTALL_HINT == "the compiled step (blf_pin.fast.use(True)) needs numba: pip install 'blf-pin[fast]'"


def test_the_kernels_as_plain_python_give_the_compiled_run():
    # NUMBA_DISABLE_JIT: the same kernel source runs as Python; a 1 s run of case 2 agrees
    # with the compiled one (same operations, so to rounding of the libm functions)
    code = (
        "import numpy as np\n"
        "from dataclasses import replace\n"
        "from blf_pin import fast, load_scenario, run\n"
        "assert fast.enabled() and not hasattr(fast.ctrl_step, 'py_func')\n"
        f"r = run(replace(load_scenario({str(SCENARIOS / 'paper_case2.yaml')!r}), duration=1.0))\n"
        "np.save('tau.npy', r.tau)\n"
    )
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp,
                              env=dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_DISABLE_JIT="1", BLF_PIN_FAST="1"))
        assert done.returncode == 0, done.stderr
        python_tau = np.load(os.path.join(tmp, "tau.npy"))
    with path(True):
        r = run(replace(load_scenario(SCENARIOS / "paper_case2.yaml"), duration=1.0))
    assert np.max(np.abs(python_tau - r.tau)) <= 1e-12 * np.abs(r.tau).max()


def test_kernels_are_cached_on_disk():
    # cache=True: after a compile the index files of every kernel are in the cache folder
    fast.compile_all()
    for name, kernel in fast.kernels().items():
        cache_dir = kernel._cache._cache_path
        assert any(f.startswith(f"fast.{name}-") and f.endswith(".nbi") for f in os.listdir(cache_dir)), name


def test_use_switches_new_objects_only():
    s = load_scenario(SCENARIOS / "paper_case2.yaml")
    with path(True):
        ctrl = Controller.from_scenario(s)
    with path(False):
        assert ctrl._fast is not None and Controller.from_scenario(s)._fast is None


def test_import_does_not_load_numba_a_compiled_object_does():
    code = ("import sys, blf_pin\nprint('numba' in sys.modules)\n"
            f"blf_pin.Controller.from_scenario(blf_pin.load_scenario({str(SCENARIOS / 'paper_case2.yaml')!r}))\n"
            "print('numba' in sys.modules)\n")
    done = _python(code, BLF_PIN_FAST="1")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "True"]


def test_times_near_the_grid_use_the_grid_rows_on_both_paths():
    # an accumulated t += dt is within 1e-6 dt of the grid: the grid's rows (not re-tabulated
    # per call), the same x_d and k_q as the numpy path, and a call costs what a step does
    s = load_scenario(SCENARIOS / "paper_case2.yaml")
    q, dq = s.q0 + 0.01, s.dq0 + 0.1
    out = {}
    for compiled in (False, True):
        with path(compiled):
            ctrl = Controller.from_scenario(s)
        ctrl.reset(q, dq)
        t, rows = 2.5, []
        for _ in range(3000):
            ctrl.step(t, q, dq)
            rows.append(np.concatenate([ctrl.last.xd, ctrl.last.kq, ctrl.last.dkq]))
            t += s.dt
        out[compiled] = np.array(rows)
    assert np.array_equal(out[True], out[False])
    grid = fast.Grid(lambda times: (times[:, None],), s.dt, 1)
    chunk, i = grid.at(2.5)
    assert grid.at(2.5 + 3 * s.dt + 1e-12) == (chunk, i + 3)  # same chunk object, next rows


def test_prepare_loads_the_kernels_before_a_run():
    # blf-pin run calls prepare() before its loop (a Ctrl-C in the first second then finds the
    # loop running, tests/test_cli.py): nothing to say when the cache was warm or the path is off
    fast.compile_all()
    with path(True):
        assert fast.prepare() is None
    with path(False):
        assert fast.prepare() is None
