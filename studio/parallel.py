"""Independent work split over forked copies of this process.

For loops over thousands of small numpy problems (the verification's 10 x 10 to 30 x 30
eigenproblems and norms at every check point): threads cannot speed these up, since they hold
the GIL between LAPACK calls that each take microseconds, and a process pool would have to
pickle the design. A forked child has the design already; only its results travel back.

>>> fork_map(lambda x: x * x, [1, 2, 3, 4], workers=2)
[1, 4, 9, 16]
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Callable, Sequence

#: Environment variable that caps the workers of :func:`usable_workers` (``1``: never fork).
WORKERS_ENV = "STUDIO_PARALLEL_WORKERS"


def count_from_env(name: str, default: int | None = None, what: str = "workers") -> int | None:
    """The whole number ``>= 1`` in environment variable ``name``; ``default`` when it is unset or
    blank. Anything else is a :class:`~studio.errors.StudioInputError` naming the variable and
    its value (the studio's variables that count threads and processes share this rule)."""
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        from studio.errors import StudioInputError

        raise StudioInputError(f"${name}={text!r}: the number of {what} must be a whole number, at least 1")
    return n


def usable_workers(limit: int | None = None) -> int:
    """Processors this process may use for :func:`fork_map`: its CPU affinity, capped by
    ``limit`` and by ``$STUDIO_PARALLEL_WORKERS``; 1 inside a daemonic process (a Dask or pool
    worker, whose siblings already use the other processors) or where ``fork`` does not exist."""
    if not hasattr(os, "fork") or multiprocessing.current_process().daemon:
        return 1
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    cap = count_from_env(WORKERS_ENV)
    if cap is not None:
        n = min(n, cap)
    if limit is not None:
        n = min(n, int(limit))
    return max(1, n)


def fork_map(fn: Callable, items: Sequence, workers: int | None = None) -> list:
    """``[fn(x) for x in items]``, the items split into contiguous chunks, the first computed
    here and each other one in a forked child.

    ``fn`` may be any callable (it is never pickled); its results must pickle. An exception in a
    child is raised here (as itself when it pickles). ``workers`` defaults to
    :func:`usable_workers`; with one worker, or fewer than two items, nothing is forked. The
    results equal the serial loop's: the same code runs on the same data.
    """
    items = list(items)
    workers = usable_workers() if workers is None else max(1, int(workers))
    workers = min(workers, len(items))
    if workers <= 1:
        return [fn(x) for x in items]
    bounds = [round(k * len(items) / workers) for k in range(workers + 1)]
    chunks = [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
    sys.stdout.flush()
    sys.stderr.flush()
    children: list[tuple[int, int]] = []
    try:
        for chunk in chunks[1:]:
            children.append(_fork_child(fn, chunk))
        results = [fn(x) for x in chunks[0]]
        while children:
            results.extend(_collect(*children.pop(0)))
        return results
    finally:
        for pid, fd in children:  # an exception here (a Ctrl-C included): end the children at once
            _end_child(pid, fd)


def _fork_child(fn: Callable, chunk: list) -> tuple[int, int]:
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: compute, send, and leave without running any exit handler
        status = 1  # whatever happens, a child never returns into the parent's code
        try:
            os.close(read_fd)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent ends it on a Ctrl-C
            try:
                payload = pickle.dumps(("ok", [fn(x) for x in chunk]), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as exc:
                payload = _pickled_error(exc)
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(payload)
            status = 0
        finally:
            os._exit(status)
    os.close(write_fd)
    return pid, read_fd


def _pickled_error(exc: Exception) -> bytes:
    try:
        return pickle.dumps(("error", exc), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:
        return pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


def _end_child(pid: int, fd: int | None) -> None:
    steps = ([lambda: os.close(fd)] if fd is not None else []) + [lambda: os.kill(pid, signal.SIGKILL),
                                                                  lambda: os.waitpid(pid, 0)]
    for step in steps:
        try:
            step()
        except (OSError, ChildProcessError):  # already closed, ended or reaped
            pass


def _collect(pid: int, fd: int) -> list:
    """The child's results (or its exception, raised); the child is reaped whatever happens."""
    reaped = False
    try:
        with os.fdopen(fd, "rb") as pipe:
            data = pipe.read()
        _, status = os.waitpid(pid, 0)
        reaped = True
    finally:
        if not reaped:  # interrupted while waiting: the child must not outlive this
            _end_child(pid, None)
    if not data:
        raise RuntimeError(f"a forked worker (pid {pid}) ended without a result (wait status {status})")
    kind, value = pickle.loads(data)
    if kind == "error":
        raise value
    return value
