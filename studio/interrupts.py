"""Ctrl-C honoured inside solvers that would swallow it.

CasADi's IPOPT interface catches a KeyboardInterrupt raised while it runs: with Python's
default handler the solve simply carries on, so a first Ctrl-C is lost. :func:`interruptible`
wraps such a call: during it, SIGINT goes to a handler that records the request and raises
KeyboardInterrupt, which makes IPOPT stop at its next iteration (CasADi calls back into Python
there); when the call returns, :class:`KeyboardInterrupt` is raised. CasADi's warning about the
exception it caught is dropped, so the command prints only its own one line.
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
    raise KeyboardInterrupt


def _ours_to_replace(current) -> bool:
    """Only Python's default SIGINT handler is replaced (not SIG_IGN, nor a user's own handler)."""
    return current is signal.default_int_handler or current is _handler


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
