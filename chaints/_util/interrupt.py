"""Stopping on a signal: SIGINT (Ctrl-C), SIGTERM and SIGUSR1 (a batch system) end a run cleanly.

A Python exception raised inside a PETSc callback comes back from petsc4py
as ``PETSc.Error`` (code 101), indistinguishable from a failed solve; so the
signal handlers installed by :func:`handling` raise nothing: they record
the signal, and the code that can stop cleanly asks :func:`requested` at
its safe points (the TS post-step of :mod:`chaints.solver.problem`, the task
queue between tasks). A case stopped that way is neither written nor
recorded (status ``"interrupted"``), so a rerun computes it; a command ends
with :class:`~chaints.errors.Interrupted`, exit status 128 + the signal.

A second SIGINT while the first is being honoured, more than
:data:`FORCE_AFTER` seconds after it, raises ``KeyboardInterrupt`` at once
(what Ctrl-C does without these handlers).
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: the signals :func:`handling` turns into a stop request
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1)
#: not a signal: a rank's disk refused a result (full, read-only); the queue stops as
#: for a signal, and the sweep ends with :class:`~chaints.errors.OutputError`
WRITE_REFUSED = 256

_requested: int = 0  # the first signal received, 0 while none
_since = 0.0  # time.monotonic() of that signal
_depth = 0  # nesting of handling()


def requested() -> int:
    """The signal number of the pending stop request, 0 when there is none."""
    return _requested


def pending_for() -> float:
    """Seconds since the stop was requested (0 when none is)."""
    return time.monotonic() - _since if _requested else 0.0


def request(signum: int) -> None:
    """Ask for a stop, as the handler does (e.g. on a message from another rank)."""
    global _requested, _since
    if not _requested:
        _since = time.monotonic()
        _requested = int(signum)


def clear() -> None:
    """Forget a stop request (a new command starts)."""
    global _requested
    _requested = 0


def name(signum: int) -> str:
    """``SIGINT`` for 2, and so on."""
    if signum == WRITE_REFUSED:
        return "a refused write"
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


#: seconds after the first SIGINT from which a second one quits at once: MPICH's mpiexec
#: may deliver one Ctrl-C to a rank twice in quick succession (seen in CI)
FORCE_AFTER = 1.0


def _handler(signum: int, frame: FrameType | None) -> None:
    if _requested and signum == signal.SIGINT and pending_for() > FORCE_AFTER:
        raise KeyboardInterrupt  # a second Ctrl-C: no more waiting for a safe point
    request(signum)


@contextmanager
def handling() -> Iterator[None]:
    """Install the stop handlers for the block (main thread only; nested blocks share them).

    The outermost block clears any earlier request and restores the
    handlers it replaced when it ends. Off the main thread (where Python
    cannot install handlers) it does nothing.
    """
    global _depth
    if _depth or threading.current_thread() is not threading.main_thread():
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
        return
    clear()
    old = {s: signal.signal(s, _handler) for s in SIGNALS}
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        for s, h in old.items():
            signal.signal(s, h)
