"""Ctrl-C honoured inside solvers that would swallow it.

CasADi's IPOPT interface catches a KeyboardInterrupt raised while it runs: with Python's
default handler the solve simply carries on, so a first Ctrl-C is lost. :func:`interruptible`
wraps such a call: during it, SIGINT goes to a handler that records the request and raises
KeyboardInterrupt, which makes IPOPT stop at its next iteration (CasADi calls back into Python
there); when the call returns, :class:`KeyboardInterrupt` is raised. CasADi's warning about the
exception it caught is dropped, so the command prints only its own one line.

A KeyboardInterrupt can be lost elsewhere too: some numerical libraries swallow one raised while
they import, and one raised inside Python code that CasADi runs from C is caught there; the
interpreter then either carries on, or kills itself with SIGINT when the command ends (status
-2, no message). :func:`command` makes one Ctrl-C stop a command all the same: its handler
records the request and raises KeyboardInterrupt; :func:`requested` tells the command line that
a Ctrl-C came even if nothing raised; and a watchdog ends the process (the one line, status
130) if the command is still running :data:`GRACE_S` seconds after the Ctrl-C.
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading


class _Request:
    """Whether SIGINT arrived while a wrapped call ran."""

    seen = False


def _handler(signum, frame):
    _Request.seen = True
    _record_request()
    raise KeyboardInterrupt


#: seconds after a Ctrl-C by which a command that has neither stopped nor said it is stopping
#: (:func:`acknowledge`) is ended by the watchdog
GRACE_S = 3.0


class _Command:
    """The running command: its label (``"studio simulate"``), when a Ctrl-C came, whether the
    one line was said."""

    active = False
    label = "studio"
    requested_at: float | None = None
    said = False
    timer: threading.Timer | None = None
    lock = threading.Lock()


def name_command(label: str) -> None:
    """The label of the one line (``"studio simulate"``), once the command is known."""
    _Command.label = label


def say_interrupted(label: str | None = None) -> None:
    """Print the one line ``<label>: interrupted`` on stderr, once per command."""
    with _Command.lock:
        if not _Command.said:
            _Command.said = True
            print(f"{label or _Command.label}: interrupted", file=sys.stderr, flush=True)


def _watchdog() -> None:
    say_interrupted()
    exit_now(130)


def exit_now(code: int) -> None:
    """End the process with ``code`` now: the exit functions run, the interpreter's own
    finalisation (which would turn a swallowed KeyboardInterrupt into death by SIGINT) does not."""
    import atexit
    import os

    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def _record_request() -> None:
    if _Command.active and _Command.requested_at is None:
        import time

        _Command.requested_at = time.monotonic()
        _Command.timer = threading.Timer(GRACE_S, _watchdog)
        _Command.timer.daemon = True
        _Command.timer.start()


def _command_handler(signum, frame):
    _record_request()
    raise KeyboardInterrupt


def acknowledge() -> None:
    """The KeyboardInterrupt reached code that stops the command in order (closing a cluster,
    say): the watchdog is not needed."""
    if _Command.timer is not None:
        _Command.timer.cancel()


def requested() -> bool:
    """True once a Ctrl-C came during the current :func:`command` (even if a library swallowed
    the KeyboardInterrupt it raised)."""
    return _Command.requested_at is not None


@contextlib.contextmanager
def command(label: str = "studio"):
    """The SIGINT handling of one command (the CLI's ``main``), see the module docstring.
    Outside the main thread, or where SIGINT is ignored or handled by someone else, nothing
    changes."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or previous is not signal.default_int_handler:
        yield
        return
    _Command.label, _Command.requested_at, _Command.said, _Command.active = label, None, False, True
    signal.signal(signal.SIGINT, _command_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _Command.active = False
        if _Command.timer is not None:
            _Command.timer.cancel()
            _Command.timer = None


def _ours_to_replace(current) -> bool:
    """Only Python's default SIGINT handler (or ours) is replaced, not SIG_IGN nor a user's own."""
    return current is signal.default_int_handler or current is _handler or current is _command_handler


@contextlib.contextmanager
def interruptible():
    """Run the body (a solver call) so that one Ctrl-C stops it and raises KeyboardInterrupt.

    Outside the main thread, or where SIGINT is ignored or handled by someone else, the body
    runs as it is. The solver's own stderr output is held back until it returns and passed on
    unless the call was interrupted.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if not _ours_to_replace(previous):
        yield
        return
    outer = previous is _handler
    if not outer:
        _Request.seen = False
        signal.signal(signal.SIGINT, _handler)
    stderr, held = sys.stderr, io.StringIO()
    sys.stderr = held
    try:
        yield
    finally:
        sys.stderr = stderr
        if not outer:
            signal.signal(signal.SIGINT, previous)
        if not _Request.seen:
            stderr.write(held.getvalue())
    if _Request.seen and not outer:
        raise KeyboardInterrupt


def interrupted() -> bool:
    """True if SIGINT arrived during the current (or last) :func:`interruptible` call."""
    return _Request.seen
