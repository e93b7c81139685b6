"""Exceptions of blf-pin: one base class, one subclass per kind of failure.

Each is also the matching builtin, so that callers can catch either: bad input is a
`ValueError` (`ScenarioError`, `ModelError`; `InputTypeError`, an input of the wrong type, is
also a `TypeError`), a run that failed is a `RuntimeError` (`SimulationError` and its
subclasses). The command line maps them to exit codes (DESIGN.md section 4): bad input is
exit 2, a failed run exit 1. Nothing in the package prints; messages are one line.
"""

from __future__ import annotations


class BlfError(Exception):
    """Base class of every error blf-pin raises on purpose."""

    def __reduce__(self):
        # The subclasses take keyword-only arguments, which the default Exception pickling
        # (cls(*args)) cannot pass: rebuild from args and attributes instead, so that errors
        # cross process boundaries (blf_pin.compare runs each barrier in its own process).
        return _restore, (type(self), self.args, self.__dict__)


def _restore(cls: type[BlfError], args: tuple, state: dict) -> BlfError:
    error = cls.__new__(cls)
    Exception.__init__(error, *args)
    error.__dict__.update(state)
    return error


class ScenarioError(BlfError, ValueError):
    """Invalid input: a scenario file or value, a command-line option or an argument of the
    Python API. The message names where (file, key or argument) and the value."""

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        where = ": ".join(part for part in (file, key) if part)
        super().__init__(f"{where}: {message}" if where else message)


class InputTypeError(ScenarioError, TypeError):
    """An input of the wrong type (e.g. `run(None)`, a gain given as text)."""


class ModelError(BlfError, ValueError):
    """A robot model cannot be built or used (missing URDF, unsupported joint, ...)."""


class SimulationError(BlfError, RuntimeError):
    """A run stopped early: a state or torque stopped being finite."""

    def __init__(self, message: str, *, t: float, step: int):
        self.t = t
        self.step = step
        super().__init__(message)


class ConstraintBreach(SimulationError):
    """|e1_j| >= k_q,j at a control step: the barrier's bound was breached in discrete time."""

    def __init__(self, *, t: float, step: int, joint: str, e1: float, k_q: float,
                 limit: tuple[str, float, float] | None = None):
        self.joint = joint
        self.e1 = e1
        self.k_q = k_q
        self.limit = limit  # asymmetric bounds: ("lower" or "upper", q, the limit) [rad]
        if limit is None:
            what = f"|e1| = {abs(e1):.6g} >= k_q = {k_q:.6g}"
        else:
            side, q, value = limit
            what = f"q = {q:.6g} {'<=' if side == 'lower' else '>='} {side} = {value:.6g}"
        super().__init__(
            f"constraint breached at t = {t:.6g} s (step {step}): joint {joint} has "
            f"{what} (by {abs(e1) - k_q:.3g})",
            t=t,
            step=step,
        )


class Interrupted(SimulationError):
    """The user stopped the run (Ctrl-C, SIGTERM); the result holds every step up to then."""


class MissingExtra(BlfError, ImportError):
    """An optional dependency is not installed. One line, the same for every extra:

        <feature> needs <package>: pip install 'blf-pin[<extra>]'

    prefixed with file and key (as ScenarioError) when a scenario asked for the feature.
    The command line maps it to exit code 2 (bad input for this installation).
    """

    def __init__(self, feature: str, package: str, extra: str, *, file: str | None = None,
                 key: str | None = None):
        self.feature = feature
        self.package = package
        self.extra = extra
        self.file = file
        self.key = key
        where = ": ".join(part for part in (file, key) if part)
        message = f"{feature} needs {package}: pip install 'blf-pin[{extra}]'"
        super().__init__(f"{where}: {message}" if where else message, name=package)


MissingDependency = MissingExtra  # the earlier name (blf-pin 0.x): the same class


class BlfWarning(UserWarning):
    """A problem that does not prevent a run (e.g. gains outside eq. 37's sufficient condition).

    Emitted with warnings.warn; the scenario keeps its own in `scenario.warnings`, a run's
    result in `result.warnings`.
    """


def printable(text: str) -> str:
    """`text` on one line: newlines and other control characters escaped as in Python strings."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
