"""Local worker processes with one pipe each, and no thread in this process.

`concurrent.futures.ProcessPoolExecutor` reads every result through one queue in a manager
thread, and this process holds that queue's writing end too: a worker killed while it sends
a result (as stopping a comparison or a sweep kills them) leaves the thread waiting for the
rest of the message forever, and the interpreter waits for the thread at exit (the command
hung after SIGTERM, about one time in six). Here each worker has its own pipe, this process
closes the worker's end after the start, and the main thread waits on the pipes itself: a
dead worker is an end of file on its pipe, never a wait, and stopping is killing the workers.

    with WorkerPool(2) as pool:
        for item, value, error in pool.map_unordered(fn, items):
            ...  # error: the exception fn raised in the worker, or WorkerDied

A worker takes the next item only when it has sent its result (one item in flight per
worker), so neither side ever blocks writing to a full pipe. `fn`, the items and the
results are pickled: module-level functions and plain data.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import pickle
import signal
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection, wait
from typing import Any, cast


class WorkerDied(RuntimeError):
    """A worker process ended (killed, out of memory, os._exit) before it sent its result."""


def _serve(conn: Connection, parent: int) -> None:
    """The worker: run each (fn, item) received and send back (True, value) or (False, error).

    It starts with SIGINT and SIGTERM blocked (WorkerPool._start): Ctrl-C is the parent's to
    handle (a terminal sends it to the whole process group) and SIGTERM ends the worker at once
    (the parent sends it to stop the work), without the parent's Python handlers a fork
    inherits, which would print a traceback from every worker. The worker dies with its
    parent, even one killed by SIGKILL (Linux: PR_SET_PDEATHSIG)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP)
    with contextlib.suppress(AttributeError, OSError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        fn, item = message
        try:
            reply = (True, fn(item))
        except BaseException as error:  # noqa: BLE001 - the caller decides what an error means
            reply = (False, error)
        try:
            data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as error:  # noqa: BLE001 - e.g. an exception that does not pickle
            data = pickle.dumps((False, RuntimeError(f"{type(error).__name__}: {error} (sending {reply[1]!r:.200})")))
        try:
            conn.send_bytes(data)
        except (BrokenPipeError, OSError):
            return


class WorkerPool:
    """`workers` processes started on the first `map_unordered`; `stop()` kills them now."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"expected at least one worker, got {workers}")
        self.workers = workers
        self._processes: list[multiprocessing.process.BaseProcess] = []
        self._conns: list[Connection] = []

    def _start(self) -> None:
        ctx = multiprocessing.get_context()
        for _ in range(self.workers):
            ours, theirs = ctx.Pipe(duplex=True)
            process = ctx.Process(target=_serve, args=(theirs, os.getpid()), daemon=True)
            held = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)  # until the worker has its own handlers
            try:
                process.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)  # a signal that came meanwhile: now
            theirs.close()  # the worker's end lives only in the worker: its death is our end of file
            self._processes.append(process)
            self._conns.append(ours)

    def map_unordered(self, fn: Callable[[Any], Any],
                      items: Iterable[Any]) -> Iterator[tuple[Any, Any, BaseException | None]]:
        """(item, value, None) or (item, None, error) for each item, as each finishes; items are
        taken lazily, one per idle worker."""
        if not self._processes:
            self._start()
        todo = iter(items)
        busy: dict[Connection, Any] = {}  # connection -> its item
        idle = list(self._conns)
        retry: list[Any] = []  # items whose idle worker had died when they were sent
        exhausted = False
        while True:
            while idle and (retry or not exhausted):
                item = retry.pop() if retry else next(todo, _END)
                if item is _END:
                    exhausted = True
                    break
                conn = idle.pop()
                try:
                    conn.send((fn, item))
                except OSError:  # the worker died while idle: the item goes to another one
                    self._conns.remove(conn)
                    conn.close()
                    retry.append(item)
                    if not self._conns:
                        for rest in retry + list(todo):
                            yield rest, None, WorkerDied("no worker process is left")
                        return
                    continue
                busy[conn] = item
            if not busy:
                return
            for ready in wait(list(busy)):
                conn = cast(Connection, ready)  # wait returns the objects it was given (typed: any waitable)
                item = busy.pop(conn)
                try:
                    ok, value = conn.recv()
                except (EOFError, OSError):
                    self._conns.remove(conn)
                    conn.close()
                    yield item, None, WorkerDied("a worker process ended before it sent its result")
                    if not self._conns:  # every worker died: the rest cannot run
                        for rest in list(busy.values()) + list(todo):
                            yield rest, None, WorkerDied("no worker process is left")
                        return
                    continue
                idle.append(conn)
                yield (item, value, None) if ok else (item, None, value)

    def close(self) -> None:
        """Let the workers end (they are idle between items), then reap them."""
        for conn in self._conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for process in self._processes:
            process.join(2.0)
        self.stop()

    def stop(self) -> None:
        """End every worker now: SIGTERM, then SIGKILL after 1 s; close the pipes."""
        for process in self._processes:
            if process.is_alive():
                process.terminate()
        for process in self._processes:
            process.join(1.0)
            if process.is_alive():
                process.kill()
                process.join(1.0)
        for conn in self._conns:
            conn.close()
        self._processes, self._conns = [], []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is None:
            self.close()
        else:
            self.stop()


_END = object()
_STOP = {signal.SIGINT, signal.SIGTERM}
