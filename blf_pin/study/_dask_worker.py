"""Preloaded into the worker processes of the LocalCluster that `--dask local` starts.

Ctrl-C reaches every process of the terminal's group: the workers ignore it and the main
process closes the cluster (instead of each worker printing a KeyboardInterrupt traceback).
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker) -> None:  # noqa: ARG001 (the Dask preload hook)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
