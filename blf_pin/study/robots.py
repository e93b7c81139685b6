"""Load each robot once per chunk of runs, not once per run.

Validating a run's scenario builds its robot model (Pinocchio parses the URDF: about 3 ms
for the 2-link arm, 450 ms for the Panda with its meshes). Runs of a sweep share their base
scenario's robot, so within `reuse_robots()` the scenario loader's `load_robot` calls are
answered from a cache keyed by their arguments, for the calling thread only (a model holds
Pinocchio data, which two threads must not share). Outside the context nothing changes.

This wraps `blf_pin.scenario.load_robot` (a stopgap until the scenario API takes a model to
reuse, e.g. `Scenario.replace(overrides)` keeping the robot when no robot key changes).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_local = threading.local()
_lock = threading.Lock()


@contextmanager
def reuse_robots() -> Iterator[None]:
    """Within the block, this thread's scenario loads reuse the robots already built."""
    _install()
    outer = getattr(_local, "robots", None)
    if outer is None:
        _local.robots = {}
    try:
        yield
    finally:
        if outer is None:
            _local.robots = None


def _install() -> None:
    from .. import scenario

    with _lock:
        current = getattr(scenario, "load_robot", None)
        if current is None or getattr(current, "_blf_reuse", False):
            return
        real = current

        def load_robot(*args: Any, **kwargs: Any):
            cache = getattr(_local, "robots", None)
            if cache is None:
                return real(*args, **kwargs)
            key = _freeze((args, kwargs))
            if key not in cache:
                cache[key] = real(*args, **kwargs)
            return cache[key]

        load_robot._blf_reuse = True  # type: ignore[attr-defined]
        load_robot.__wrapped__ = real  # type: ignore[attr-defined]
        scenario.load_robot = load_robot


def _freeze(x: Any) -> Any:
    if isinstance(x, dict):
        return tuple(sorted((str(k), _freeze(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return tuple(_freeze(v) for v in x)
    if hasattr(x, "tolist"):
        return _freeze(x.tolist())
    return x if isinstance(x, (str, int, float, bool, type(None))) else repr(x)
