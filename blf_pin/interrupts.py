"""Ctrl-C and SIGTERM: one way to stop, and short sections that finish before stopping.

Under `handle_signals()` (the command line) SIGINT raises KeyboardInterrupt and SIGTERM
raises `Terminated`, a KeyboardInterrupt, in the main thread: a run stops at its next step
and keeps what it computed, whichever signal stopped it. `deferred()` holds both back over a
short critical section (writing a run's data files, swapping the output folder) and raises
the interrupt when the section ends, so that no signal leaves half a set of files.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C is (the command line then exits 143 instead of 130)."""


def _interrupt(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


class SignalHandler:
    """The handler of SIGINT and SIGTERM: raises, or remembers the signal while deferred."""

    def __init__(self) -> None:
        self.depth = 0  # nesting of deferred() sections
        self.pending: int | None = None  # the signal received inside them
        self.received: int | None = None  # the first signal received at all

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signum
        if self.depth:
            if self.pending is None:
                self.pending = signum
            return
        raise _interrupt(signum)


@contextmanager
def handle_signals() -> Iterator[SignalHandler | None]:
    """SIGINT raises KeyboardInterrupt and SIGTERM `Terminated` inside the block (main thread
    only: elsewhere it yields None and changes nothing); the previous handlers come back after."""
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    handler = SignalHandler()
    previous = [signal.signal(s, handler) for s in _SIGNALS]
    try:
        yield handler
    finally:
        for s, p in zip(_SIGNALS, previous):
            signal.signal(s, p)


class Deferral:
    """What `deferred(raise_at_end=False)` yields: the signal held back, if one came."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def interrupt(self) -> KeyboardInterrupt | None:
        """The interrupt the held signal stands for (KeyboardInterrupt or Terminated), or None."""
        return None if self.signal is None else _interrupt(self.signal)


@contextmanager
def deferred(raise_at_end: bool = True) -> Iterator[Deferral]:
    """Hold SIGINT and SIGTERM back until the block ends, then raise the interrupt (or, with
    `raise_at_end=False`, leave it in the yielded `Deferral` for the caller to act on).

    Outside `handle_signals()`, in the main thread and with Python's default Ctrl-C handler,
    SIGINT is held back the same way for the block (SIGTERM keeps its default action).
    """
    held = Deferral()
    handler = signal.getsignal(signal.SIGINT)
    installed = None
    if not isinstance(handler, SignalHandler):
        if threading.current_thread() is not threading.main_thread() or handler is not signal.default_int_handler:
            yield held
            return
        handler = installed = SignalHandler()
        signal.signal(signal.SIGINT, installed)
    handler.depth += 1
    try:
        yield held
    finally:
        handler.depth -= 1
        if installed is not None:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if handler.depth == 0 and handler.pending is not None:  # reached only when the block did not raise
        held.signal, handler.pending = handler.pending, None
        if raise_at_end:
            raise _interrupt(held.signal)


def last_signal() -> int | None:
    """The first SIGINT or SIGTERM received under the current `handle_signals()`, or None."""
    handler = signal.getsignal(signal.SIGINT)
    return handler.received if isinstance(handler, SignalHandler) else None
