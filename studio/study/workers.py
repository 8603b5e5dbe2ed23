"""Setting up the worker processes of a local Dask cluster (a Dask *preload* module).

A Ctrl-C in a terminal reaches every process of the foreground group: the client and, with a
local cluster, each of its worker processes, which would die printing their tracebacks. The
workers of a local cluster therefore ignore SIGINT; the client handles the interrupt and closes
the cluster (:func:`studio.study.execute.run_study`), and the stored cases are the resume state.
:data:`PRELOAD` names this module for ``LocalCluster(preload=...)``; it also covers workers
that the nanny restarts after a crash.

A worker imports the study package (the simulator, the metrics, the figures) with this module,
so that a local worker is ready for its first task when it joins: its start overlaps the
client's planning (:func:`~studio.study.execute.run_study` starts the cluster first in a fresh
folder). The workers are spawned (Dask's default), never forked: a fork of the client, whose
Dask threads may hold a lock at that moment, can hang.
"""

from __future__ import annotations

import signal
import threading

#: the module Dask imports in every worker process of a local cluster
PRELOAD = __name__


def ignore_interrupts() -> None:
    """Ignore SIGINT in this process (only possible from its main thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def dask_setup(worker) -> None:
    """Dask calls this in each worker process when it starts."""
    ignore_interrupts()
