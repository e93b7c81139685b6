"""Exceptions of blf-pin: one base class, one subclass per kind of failure.

The command line maps them to exit codes (DESIGN.md section 4): `ScenarioError` and
`ModelError` are the user's input (exit 2), `ConstraintBreach` and `SimulationError` are a
run that failed (exit 1). Nothing in the package prints; messages are one line.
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


class ScenarioError(BlfError):
    """A scenario file or value is invalid: the message names file, key and value."""

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        where = ": ".join(part for part in (file, key) if part)
        super().__init__(f"{where}: {message}" if where else message)


class ModelError(BlfError):
    """A robot model cannot be built or used (missing URDF, unsupported joint, ...)."""


class SimulationError(BlfError):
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
    """The user stopped the run (Ctrl-C); the result holds every step up to then."""


class BlfWarning(UserWarning):
    """A problem that does not prevent a run (e.g. gains outside eq. 37's sufficient condition).

    Emitted with warnings.warn; the scenario keeps its own in `scenario.warnings`.
    """
