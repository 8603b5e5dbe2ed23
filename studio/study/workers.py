"""Setting up the worker processes of a local Dask cluster (a Dask *preload* module).

A Ctrl-C in a terminal reaches every process of the foreground group: the client and, with a
local cluster, each of its worker processes, which would die printing their tracebacks. The
workers of a local cluster therefore ignore SIGINT; the client handles the interrupt and closes
the cluster (:func:`studio.study.execute.run_study`), and the stored cases are the resume state.
:data:`PRELOAD` names this module for ``LocalCluster(preload=...)``; it also covers workers
that the nanny restarts after a crash.

On Linux the local workers are forked from the client (:func:`start_method`) instead of
spawned: a spawned worker starts a new interpreter and imports NumPy, SciPy, CasADi, pandas
and the studio again (about 2 s of CPU each on the first task, on top of Dask's own start);
a forked one starts with the client's modules already imported, in about 0.2 s. The client
forks from its Dask thread while its main thread waits for the cluster, so no import is in
progress in the parent at the fork. A worker the nanny restarts later is spawned (Dask's
default outside the cluster's start).
"""

from __future__ import annotations

import signal
import sys
import threading

#: the module Dask imports in every worker process of a local cluster
PRELOAD = __name__


def start_method() -> str:
    """How the local cluster starts its worker processes: ``"fork"`` on Linux, where forking
    the client is safe and fast, else ``"spawn"`` (macOS system libraries do not survive a fork;
    Windows has no fork)."""
    return "fork" if sys.platform.startswith("linux") else "spawn"


def ignore_interrupts() -> None:
    """Ignore SIGINT in this process (only possible from its main thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def dask_setup(worker) -> None:
    """Dask calls this in each worker process when it starts."""
    ignore_interrupts()
