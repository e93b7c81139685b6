"""Where chunks of runs execute: this process, local processes, or a Dask cluster.

Every backend has one method that matters,

    execute(chunks: Iterable[Chunk]) -> Iterator[(Chunk, rows)]

which runs `engine.run_chunk` on each chunk and yields each chunk with its rows as soon as
it finishes (in any order). It takes chunks lazily and keeps at most one (Processes) or two
(Dask) per worker in flight, so a sweep of 10^5 runs is never listed at once. `close(abort=True)` (Ctrl-C or an
error) drops the chunks not finished; what was yielded has been written by then.

- `Serial`: this process, one chunk after another (jobs = 1, and the reference).
- `Processes(jobs)`: `blf_pin.workers.WorkerPool`; workers ignore Ctrl-C (the main process stops
  them), so an interrupted sweep prints no worker tracebacks.
- `Dask(address)`: a distributed scheduler at ADDRESS, or `Dask(None, workers=N)`, a
  LocalCluster of N single-threaded worker processes on 127.0.0.1 without a dashboard.
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from typing import Any, Protocol

from ..exceptions import BlfError, MissingExtra, ScenarioError  # MissingExtra: also importable from here
from ..workers import WorkerDied, WorkerPool
from .engine import Chunk, run_chunk, warm_up

Rows = list[dict[str, Any]]


class WorkerLost(BlfError):
    """A worker process died (killed, out of memory): its chunk's runs are not in the table."""


class Backend(Protocol):
    workers: int
    description: str

    def execute(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, Rows]]: ...

    def close(self, abort: bool = False) -> None: ...


class Serial:
    """Chunks in this process, in order."""

    workers = 1
    description = "this process"

    def execute(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, Rows]]:
        for chunk in chunks:
            yield chunk, run_chunk(chunk)

    def close(self, abort: bool = False) -> None:
        pass


class Processes:
    """Chunks in `jobs` local worker processes (blf_pin.workers: a killed worker never hangs us)."""

    def __init__(self, jobs: int) -> None:
        self.workers = jobs
        self.description = f"{jobs} local processes"
        self._pool: WorkerPool | None = None

    def execute(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, Rows]]:
        self._pool = pool = WorkerPool(self.workers)
        for chunk, rows, error in pool.map_unordered(run_chunk, chunks):
            if isinstance(error, WorkerDied):
                raise WorkerLost(f"a worker process died while running runs {_span(chunk)}; the table keeps "
                                 "the chunks that finished (--resume runs the rest)") from None
            if error is not None:
                raise error
            yield chunk, rows

    def close(self, abort: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if abort:
            pool.stop()  # the chunks running too
        else:
            pool.close()


class Dask:
    """Chunks as tasks of a Dask distributed scheduler (`address`), or of a LocalCluster."""

    def __init__(self, address: str | None, workers: int | None = None) -> None:
        distributed = _import_distributed()
        self._cluster = None
        self._scratch: str | None = None
        if address is None:
            n = workers or os.cpu_count() or 1
            self._scratch = tempfile.mkdtemp(prefix="blf-pin-dask-")  # not a shared /tmp/dask-scratch-space
            atexit.register(shutil.rmtree, self._scratch, True)  # a worker closing late may write in it again
            import dask

            try:
                with dask.config.set({"temporary-directory": self._scratch}):
                    self._cluster = distributed.LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        # no dashboard; the scheduler's HTTP routes (health) on a free loopback port
                        dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                        worker_dashboard_address=None, silence_logs=logging.CRITICAL, local_directory=self._scratch,
                        preload=["blf_pin.study._dask_worker"])  # workers ignore Ctrl-C: this process stops them
            except Exception as error:  # e.g. a script without `if __name__ == "__main__":` (spawned workers)
                raise BlfError(f"cannot start a Dask LocalCluster ({error}); a script that runs a sweep on "
                               "dask='local' must do so under `if __name__ == \"__main__\":`") from None
            self._client = distributed.Client(self._cluster)
            self.description = f"a Dask LocalCluster of {n} workers on 127.0.0.1"
        else:
            try:
                self._client = distributed.Client(address, timeout=20)
            except (OSError, TimeoutError, ValueError) as error:
                raise ScenarioError(f"cannot reach a Dask scheduler at {address!r}: {error}".splitlines()[0],
                                    key="--dask") from None
            self.description = f"the Dask scheduler at {address}"
        self.workers = max(1, sum(w.get("nthreads", 1) for w in
                                  self._client.scheduler_info().get("workers", {}).values()))
        self._futures: dict[Any, Chunk] = {}
        try:  # import blf-pin on every worker now, so that the sweep's clock measures runs
            self._client.run(warm_up)
        except Exception as error:  # e.g. blf-pin not installed on a worker
            self.close()
            raise ScenarioError(f"the Dask workers cannot run blf-pin: {error}".splitlines()[0], key="--dask") \
                from None

    def execute(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, Rows]]:
        distributed = _import_distributed()
        pending = self._futures
        todo = iter(chunks)
        flow = distributed.as_completed()

        def refill() -> None:
            while len(pending) < 2 * self.workers:
                chunk = next(todo, None)
                if chunk is None:
                    return
                future = self._client.submit(run_chunk, chunk, pure=False)
                pending[future] = chunk
                flow.add(future)

        refill()
        for future in flow:
            chunk = pending.pop(future)
            yield chunk, future.result()
            refill()

    def close(self, abort: bool = False) -> None:
        if abort and self._futures:
            self._client.cancel(list(self._futures))
        self._futures.clear()
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise MissingExtra("--dask", "dask and distributed", "dask") from None
    return distributed


def parse_dask(text: str) -> tuple[str | None, int | None]:
    """--dask ADDRESS | local | local:N -> (address or None for a LocalCluster, N)."""
    if text == "local":
        return None, None
    if text.startswith("local:"):
        n = text[len("local:"):]
        if not n.isdigit() or int(n) < 1:
            raise ScenarioError(f"expected local:N with N a positive number of workers, got {text!r}", key="--dask")
        return None, int(n)
    if not text or any(c.isspace() for c in text):
        raise ScenarioError(f"expected a scheduler address (tcp://host:port) or local[:N], got {text!r}",
                            key="--dask")
    return text, None


def check_dask(text: str) -> None:
    """Refuse a malformed --dask or a missing dask extra (before a sweep writes anything)."""
    parse_dask(text)
    _import_distributed()


def make_backend(jobs: int | None = None, dask: str | None = None) -> Backend:
    """The backend for --jobs N / --dask ADDRESS|local[:N] (jobs = 1 and no Dask: this process)."""
    if dask is not None:
        address, n = parse_dask(dask)
        return Dask(address, n or jobs)
    jobs = jobs or os.cpu_count() or 1
    return Serial() if jobs == 1 else Processes(jobs)


def _span(chunk: Chunk) -> str:
    ids = chunk.ids
    return f"{ids[0]}-{ids[-1]}" if len(ids) > 1 else str(ids[0])
