"""Command line: argument parsing and exit codes only (DESIGN.md section 4).

    blf-pin run SCENARIO [--out DIR] [--no-plots] [--log-every N]
                [--view [--realtime [FACTOR]] [--zmq-url URL] [--keep-open]] [--record FILE.html] [--fps FPS]
    blf-pin check SCENARIO
    blf-pin compare SCENARIO [--barriers B1,B2,...] [--saturation [none,clip,auxiliary]] [--out DIR] [--no-plots]
                    [--jobs N]
    blf-pin sweep SWEEP [--out DIR] [--jobs N] [--dask ADDRESS|local[:N]] [--resume] [--save-runs] [--no-plots]

Exit codes: 0 success, 1 the run failed (breach or non-finite value; what was computed is
written), 2 bad input (one line on stderr naming file, key and value, nothing written),
130 interrupted by Ctrl-C (SIGINT), 143 by SIGTERM (handled as Ctrl-C: what was computed is
written). Every message to stderr is one line.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from . import __version__  # noqa: F401 (re-exported by --version)
from . import fast as _fast
from .exceptions import (
    BlfError,
    ConstraintBreach,
    Interrupted,
    MissingExtra,
    ModelError,
    ScenarioError,
    SimulationError,
    printable,
)
from .interrupts import Terminated, deferred, handle_signals, last_signal

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other bad input
        self.print_usage(sys.stderr)
        sys.stderr.write(f"blf-pin: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="blf-pin", description="Position-constrained tracking of robot arms with an "
                                            "improved time-varying barrier Lyapunov function.")
    p.add_argument("--version", action="version", version=f"blf-pin {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a scenario and write its files")
    run.add_argument("scenario", type=Path, help="scenario YAML file")
    run.add_argument("--out", type=Path, default=None, help="output folder (default runs/<scenario name>)")
    run.add_argument("--no-plots", action="store_true", help="do not draw the figures")
    view = run.add_argument_group("viewer (meshcat)")
    view.add_argument("--view", action="store_true",
                      help="stream the run to a meshcat viewer in the browser (prints its URL)")
    view.add_argument("--realtime", type=_positive, nargs="?", const=1.0, default=None, metavar="FACTOR",
                      help="with --view: pace the run at FACTOR x real time (default 1; without the "
                           "option: as fast as possible)")
    view.add_argument("--zmq-url", default=None, metavar="URL",
                      help="with --view: use the meshcat server already listening at URL (e.g. "
                           "tcp://127.0.0.1:6000) instead of starting one")
    view.add_argument("--keep-open", action="store_true",
                      help="with --view: keep the viewer's server up after the run, until Ctrl-C")
    view.add_argument("--record", type=Path, default=None, metavar="FILE.html",
                      help="write a self-contained replay of the run (plays offline in a browser)")
    view.add_argument("--fps", type=_positive, default=30.0,
                      help="frames per simulated second for --view and --record (default 30)")
    run.add_argument("--log-every", type=_positive_int, default=1, metavar="N",
                     help="keep every N-th step in trajectory.csv (t = 0 and the last step always; the metrics "
                          "and figures use every step)")
    check = sub.add_parser("check", help="validate a scenario without simulating")
    check.add_argument("scenario", type=Path, help="scenario YAML file")
    _add_compare(sub)
    _add_sweep(sub)
    return p


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
    return value


def _add_compare(sub) -> None:
    c = sub.add_parser("compare", help="run a scenario under several barriers and compare them")
    c.add_argument("scenario", type=Path, help="scenario YAML file")
    c.add_argument("--barriers", default=None, help="comma-separated barrier names (default: the scenario's "
                                                    "compare.barriers, else all)")
    c.add_argument("--saturation", nargs="?", const="", default=None, metavar="M1,M2,...",
                   help="compare saturation handling instead: none, clip, auxiliary (clip + anti-windup), with "
                        "the scenario's actuators.effort (default list: the scenario's compare.saturation)")
    c.add_argument("--out", type=Path, default=None, help="output folder (default runs/<scenario name>_compare)")
    c.add_argument("--no-plots", action="store_true", help="do not draw the figures")
    c.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: one per barrier, "
                                                                    "at most the number of cores)")


def _add_sweep(sub) -> None:
    w = sub.add_parser("sweep", help="run a scenario many times with varied values (a sweep file) and tabulate")
    w.add_argument("sweep", type=Path, help="sweep YAML file")
    w.add_argument("--out", type=Path, default=None, help="output folder (default runs/<sweep name>)")
    w.add_argument("--jobs", type=_positive_int, default=None,
                   help="local worker processes (default: one per core; 1: in this process)")
    w.add_argument("--dask", default=None, metavar="ADDRESS|local[:N]",
                   help="run on the Dask scheduler at ADDRESS (tcp://host:port), or on a LocalCluster of N "
                        "workers on 127.0.0.1 (default N: --jobs, else one per core)")
    w.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: skip the runs already in sweep.csv")
    w.add_argument("--save-runs", action="store_true",
                   help="also write each run's own files (trajectory.csv, metrics.json, ...) to OUT/runs/<id>/")
    w.add_argument("--no-plots", action="store_true", help="do not draw the figures")
    w.add_argument("--chunk", type=_positive_int, default=None, metavar="N",
                   help="runs per task (default: up to 8, fewer when the sweep is small)")


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return int(text)


def _fmt(x) -> str:
    if x is None:
        return "-"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def metrics_table(metrics: dict) -> str:
    """A short text table of the per-joint metrics."""
    cols = [("joint", "name"), ("max|e1| [rad]", "max_abs_e1"), ("max|e1|/kq", "max_e1_over_kq"),
            ("rms e1 [rad]", "rms_e1"), (f"rms e1 t>{metrics['transient_s']:g}s", "rms_e1_after_transient"),
            ("rms e2 [rad/s]", "rms_e2"), ("max|tau| [N m]", "max_abs_tau")]
    if any(j.get("max_abs_tau_over_effort") is not None for j in metrics["joints"]):
        cols.append(("max|tau|/effort", "max_abs_tau_over_effort"))
    for head, key in (("max|tau_cmd| [N m]", "max_abs_tau_cmd"), ("saturated", "saturated_fraction"),
                      ("margin to limit [rad]", "min_margin_to_limit")):  # actuator stage, asymmetric limits
        if any(key in j for j in metrics["joints"]):
            cols.append((head, key))
    rows = [[h for h, _ in cols]] + [[_fmt(j.get(k)) for _, k in cols] for j in metrics["joints"]]
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    return "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
                     for r in rows)


def _check_record(record: Path, out: Path) -> Path | None:
    """Check the --record path before the run. Returns its path relative to `out` when it lies
    inside the output folder (it is then written with the run's files, as one set)."""
    from .output import check_output_file

    shown = f"--record {printable(os.fspath(record))}"
    if record.suffix.lower() not in (".html", ".htm"):
        raise ScenarioError(f"{shown}: the replay is an HTML file; name it *.html")
    try:
        if record.is_dir():
            raise ScenarioError(f"{shown}: is a folder; give the replay's file name")
        target, folder = record.resolve(), out.resolve()
    except OSError as error:
        raise ScenarioError(f"{shown}: cannot use this path: {error.strerror or error}") from None
    if target == folder:
        raise ScenarioError(f"{shown}: is the --out folder")
    if folder in target.parents:
        return target.relative_to(folder)
    check_output_file(record, "--record")
    return None


def _save_replay(recorder, path: Path) -> Path:
    """The replay, written under a temporary name beside `path` and renamed to it."""
    from .output import private_folder

    path.parent.mkdir(parents=True, exist_ok=True)
    with private_folder(path.parent, path.name) as tmp:
        os.replace(recorder.save(tmp / path.name), path)
    return path


def _load(path: Path):
    from .exceptions import BlfWarning
    from .scenario import load_scenario

    with warnings.catch_warnings():  # printed below, once each, without Python's formatting
        warnings.simplefilter("ignore", BlfWarning)
        scenario = load_scenario(path)
    for w in scenario.warnings:
        print(f"warning: {printable(w)}", file=sys.stderr)
    return scenario


def _feasibility(s) -> None:
    """Warn (stderr) where the reference needs more torque than the effort limits (blf_pin.feasibility)."""
    from .feasibility import check_scenario, describe_check

    for line in describe_check(s, check_scenario(s)):
        print(f"warning: {s.file}: {line}", file=sys.stderr)


def _cmd_check(args) -> int:
    s = _load(args.scenario)
    _feasibility(s)
    print(f"{args.scenario}: ok: {s.name}, {s.n} joints ({', '.join(s.joint_names)}), "
          f"{round(s.duration / s.dt)} steps of {s.dt:g} s, barrier {s.barrier}, "
          f"observer {'kf = ' + str(s.kf.tolist()) if s.kf is not None else 'off'}")
    return EXIT_OK


def _interrupt_code(error: BaseException | None = None) -> int:
    terminated = isinstance(error, Terminated) or (error is None and last_signal() == signal.SIGTERM)
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


def _cmd_run(args) -> int:
    from .output import Staging, check_output_folder, write_run_data, write_run_figures
    from .progress import progress_callbacks
    from .result import ordinal
    from .scenario import dump_resolved
    from .simulate import run

    s = _load(args.scenario)
    _feasibility(s)
    out = args.out if args.out is not None else Path("runs") / s.name
    for flag, given in (("--realtime", args.realtime is not None), ("--zmq-url", args.zmq_url is not None),
                        ("--keep-open", args.keep_open)):
        if given and not args.view:
            raise ScenarioError(f"{flag} needs --view")
    # every output path is checked before the run: a bad one costs no simulation
    record_in_out = _check_record(args.record, out) if args.record is not None else None
    check_output_folder(out, "--out")
    callbacks: list = []
    viewer = recorder = None
    # --view alone: the run is over in seconds, so keep the page up until Enter (when someone can press it)
    hold = args.view and args.zmq_url is None and args.realtime is None and not args.keep_open and _interactive()
    if args.view or args.record is not None:
        from .viewer import LiveViewer, Recorder

        if args.record is not None:
            recorder = Recorder(s.robot, fps=args.fps)
            callbacks.append(recorder)
        if args.view:
            import numpy as np

            frame = np.vstack([s.q0, s.reference.sample(np.linspace(0.0, s.duration, 200)).value])
            viewer = LiveViewer(s.robot, zmq_url=args.zmq_url, fps=args.fps, realtime=args.realtime,
                                keep_open=args.keep_open or hold, frame=frame)
            callbacks.append(viewer)
            print(f"viewer: {viewer.url}", flush=True)
    compiled = _fast.prepare()  # the compiled step's kernels (issue 13) loaded before the loop starts
    if compiled:
        print(compiled, flush=True)
    steps = round(s.duration / s.dt) + 1
    print(f"{s.name}: simulating {s.duration:g} s ({steps} steps of {s.dt:g} s), {s.n} joints", flush=True)
    result = run(s, callbacks=[*callbacks, *progress_callbacks(steps, name=s.name)])
    stopped: KeyboardInterrupt | None = None  # Ctrl-C or SIGTERM while the files were written
    with Staging(out, option="--out") as stage:
        with deferred(raise_at_end=False) as held:  # the data files are written whole, Ctrl-C or not
            metrics = result.metrics()
            metrics["scenario_file"] = str(args.scenario)
            write_run_data(result, metrics, dump_resolved(s), stage.path, log_every=args.log_every)
        stage.complete = True  # from here on the set is kept whatever happens
        stopped = held.interrupt()
        try:
            if stopped is None and recorder is not None and record_in_out is not None:
                _save_replay(recorder, stage.path / record_in_out)
            if stopped is None and not args.no_plots:
                write_run_figures(result, stage.path, observer=s.kf is not None)
        except KeyboardInterrupt as error:
            stopped = error
    if recorder is not None and record_in_out is None and stopped is None:
        print(f"replay: {_save_replay(recorder, args.record)} ({recorder.frames} frames)")
    rtf = metrics["realtime_factor"]
    print(f"{s.name}: {result.steps} steps in {result.wall_time_s:.3g} s "
          f"({metrics['us_per_step'] or 0:.3g} us/step, {rtf or 0:.3g}x real time), {run_status(result)}")
    print(metrics_table(metrics))
    names = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    rows = f", every {ordinal(args.log_every)} step: {metrics['csv_rows']} rows" if args.log_every > 1 else ""
    print(f"wrote {out}/ ({', '.join(n for n in names if not n.startswith('.'))}{rows})")
    if stopped is not None:
        print(f"blf-pin: interrupted while writing the files; {out}/ holds the data files of all "
              f"{result.steps} steps and the figures drawn before", file=sys.stderr)
        return _interrupt_code(stopped)
    if viewer is not None and args.keep_open and args.zmq_url is None:
        print(f"viewer: still serving {viewer.url}; Ctrl-C to stop", flush=True)
        viewer.wait()
    elif viewer is not None and hold:
        print(f"viewer: still serving {viewer.url}; press Enter (or Ctrl-C) to stop it", flush=True)
        viewer.wait(until_enter=True)
    if isinstance(result.failure, Interrupted):
        code = _interrupt_code()
        by = " by SIGTERM" if code == EXIT_TERMINATED else ""
        print(f"blf-pin: {printable(str(result.failure))}{by}; {out}/ holds every step up to then", file=sys.stderr)
        return code
    if result.failure is not None:
        print(f"blf-pin: run failed: {printable(str(result.failure))}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def run_status(result) -> str:
    """The run summary's last word: what the run did, not only whether the bound held."""
    if isinstance(result.failure, Interrupted):
        return f"INTERRUPTED at t = {result.failure.t:.6g} s (bound held up to then)" if result.constraint_satisfied \
            else f"INTERRUPTED at t = {result.failure.t:.6g} s, CONSTRAINT BREACHED"
    if isinstance(result.failure, ConstraintBreach):
        return "CONSTRAINT BREACHED"
    if result.failure is not None:
        return f"FAILED at t = {result.failure.t:.6g} s (a value stopped being finite)"
    return "constraint satisfied" if result.constraint_satisfied else "CONSTRAINT BREACHED"


def _interactive() -> bool:
    """Whether someone can press Enter: stdin is a terminal."""
    try:
        return sys.stdin is not None and sys.stdin.isatty()
    except (AttributeError, ValueError):
        return False


def _cmd_compare(args) -> int:
    from .compare import notes, parse_barriers, parse_saturation, run_comparison, text_table, write_comparison
    from .output import Staging, check_output_folder

    barriers = parse_barriers(args.barriers) if args.barriers is not None else None
    saturation = None
    if args.saturation is not None:
        saturation = parse_saturation(args.saturation) if args.saturation else ()
    s = _load(args.scenario)
    out = args.out if args.out is not None else Path("runs") / f"{s.name}_compare"
    check_output_folder(out, "--out")
    finished: list[str] = []

    def done(barrier: str, result) -> None:
        finished.append(barrier)
        print(f"{s.name}: {barrier}: {result.steps} of {result.planned_steps} steps", flush=True)

    try:
        # the whole folder is one set: the runs that finished are kept if the comparison is stopped
        with Staging(out, option="--out") as stage:
            c = run_comparison(s, barriers, out=stage.path, plots=not args.no_plots, workers=args.jobs,
                               saturation=saturation, on_done=done)
            stage.complete = True
            written = write_comparison(c, stage.path, plots=not args.no_plots)
    except KeyboardInterrupt as error:
        code = _interrupt_code(error)
        kept = f"kept the runs that finished ({', '.join(finished)}) in {out}/" if finished else \
            "no run had finished"
        print(f"blf-pin: {'terminated by SIGTERM' if code == EXIT_TERMINATED else 'interrupted'}; {kept}",
              file=sys.stderr)
        return code
    what = "runs (barrier x saturation handling)" if c.saturation else "barriers"
    print(f"{s.name}: {len(c.barriers)} {what}, same k1, K2, observer and disturbance")
    print(text_table(c))
    for line in notes(c)[3:]:
        print(line)
    print(f"wrote {out}/ ({', '.join(p.name for p in written)}; {', '.join(b + '/' for b in c.barriers)})")
    if c.failed:  # one line, whatever the number of failed runs
        by_message: dict[str, list[str]] = {}
        for b in c.failed:
            by_message.setdefault(str(c.result(b).failure), []).append(b)
        failures = "; ".join(f"{', '.join(bs)}: {message}" for message, bs in by_message.items())
        print(f"blf-pin: run failed: {printable(failures)}", file=sys.stderr)
    return EXIT_RUN_FAILED if c.failed else EXIT_OK


def _cmd_sweep(args) -> int:
    from .exceptions import BlfWarning
    from .study import load_sweep, run_sweep
    from .study.backends import WorkerLost
    from .study.runner import SweepInterrupted

    with warnings.catch_warnings():  # printed below, once each, without Python's formatting
        warnings.simplefilter("ignore", BlfWarning)
        s = load_sweep(args.sweep)
    for w in s.warnings:
        print(f"warning: base scenario: {w}", file=sys.stderr)
    out = args.out if args.out is not None else Path("runs") / s.name
    print(f"{s.name}: {s.size} runs ({s.shape}) of {s.base_file}", flush=True)
    try:
        o = run_sweep(s, out=out, jobs=args.jobs, dask=args.dask, resume=args.resume, save_runs=args.save_runs,
                      plots=not args.no_plots, progress=True, chunk_size=args.chunk)
    except SweepInterrupted as stop:
        print(f"blf-pin: sweep {stop}; --resume continues it", file=sys.stderr)
        return _interrupt_code()  # 130, or 143 for SIGTERM
    except WorkerLost as error:
        print(f"blf-pin: sweep failed: {error}", file=sys.stderr)
        return EXIT_RUN_FAILED
    feasible = len(o.rows) - len(o.infeasible)
    rate = f", {o.throughput:,.0f} run-steps/s" if o.throughput else ""
    session = f"{o.ran} runs in {o.wall_time_s:.1f} s on {o.backend}{rate}" if o.ran else "nothing left to run"
    print(f"{s.name}: {feasible} of {s.size} runs feasible, {feasible - len(o.breached) - len(o.failed)} kept the "
          f"bound, {len(o.breached)} breached, {len(o.failed)} failed ({session})")
    if o.infeasible:
        reason, k = Counter(r["reason"] for r in o.infeasible).most_common(1)[0]
        print(f"{len(o.infeasible)} infeasible, e.g. ({k}x): {reason}")
    print(f"wrote {out}/ ({', '.join(p.name for p in o.written)})")
    for r in o.failed[:5]:
        print(f"blf-pin: run {r['run']} failed: {r['failure']}", file=sys.stderr)
    return EXIT_RUN_FAILED if o.failed else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; returns the exit code. SIGTERM is handled as Ctrl-C (exit 143)."""
    with handle_signals(), warnings.catch_warnings():
        # numerical noise (overflow in a diverging run) is not for the user: the run's own
        # message says what happened
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            args = _parser().parse_args(argv)
            return {"run": _cmd_run, "check": _cmd_check, "compare": _cmd_compare,
                    "sweep": _cmd_sweep}[args.command](args)
        except (ScenarioError, ModelError, MissingExtra) as error:  # bad input (for this installation)
            _error(f"error: {error}")
            return EXIT_BAD_INPUT
        except SimulationError as error:
            _error(f"run failed: {error}")
            return EXIT_RUN_FAILED
        except BlfError as error:
            _error(f"error: {error}")
            return EXIT_BAD_INPUT
        except KeyboardInterrupt as error:
            code = _interrupt_code(error)
            _error("terminated by SIGTERM" if code == EXIT_TERMINATED else "interrupted")
            return code
        except BrokenPipeError:  # e.g. `blf-pin run ... | head -1`
            sys.stderr.close()
            return EXIT_OK
        except MemoryError:
            _error("error: out of memory")
            return EXIT_RUN_FAILED
        except OSError as error:  # e.g. the disk filled up while writing the files
            _error(f"error: cannot write {error.filename or ''}: {error.strerror or error}")
            return EXIT_RUN_FAILED


def _error(message: str) -> None:
    print(f"blf-pin: {printable(message)}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
