"""Telling a real interrupt from user code raising one.

A user's controller (or FMU slave, or system function) runs in the harness's process and may raise
``KeyboardInterrupt`` itself; a flight must then fail with its data kept, while a real Ctrl-C must
still stop the harness. :func:`install` replaces Python's SIGINT handler with one that raises
:class:`SignalInterrupt`, a ``KeyboardInterrupt`` like the default handler's, so :func:`signalled`
tells the two apart by the exception itself (no state kept between interrupts).

A process that flies for another (a local pool's worker, the forked child of a contained run:
:mod:`cosim.runs.contained`) calls :func:`install_worker` instead: it ignores SIGINT, since its
parent takes the Ctrl-C and ends it, so no ``KeyboardInterrupt`` there is a signal. Nor is one
raised in any thread but the main one (Python runs signal handlers in the main thread only: a Dask
worker's task threads), whatever the handler.
"""

import signal
import threading


class SignalInterrupt(KeyboardInterrupt):
    """The KeyboardInterrupt a real SIGINT raised (where :func:`install` ran)."""


def _on_sigint(signum, frame):
    raise SignalInterrupt


def install():
    """Raise :class:`SignalInterrupt` on SIGINT (main thread only; idempotent)."""
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _on_sigint)


def install_worker():
    """A worker process's handling: SIGINT ignored (its parent handles Ctrl-C and ends it), so
    every ``KeyboardInterrupt`` here is user code's (:func:`signalled` is False)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Deferred:
    """A SIGINT handler that only notes the signal (it never raises)."""

    def __init__(self):
        self.fired = False

    def __call__(self, signum, frame):
        self.fired = True


def hold_sigint():
    """Defer SIGINT while a process is forked; returns what :func:`release_sigint` needs (None
    where nothing is deferred: not the main thread, or a handler not set from Python).

    Python runs its at-fork hooks in the parent right after ``os.fork()`` (logging's lock release
    is one), and an exception a signal handler raises inside a hook is printed and dropped: a
    Ctrl-C in that instant was lost, and the parent went on waiting for a child it should have
    killed. Blocking the signal is not enough (the kernel hands it to another thread, and the main
    thread still runs the handler in the hook), so the handler itself is swapped for one that only
    notes it.
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGINT)
    if previous is None:
        return None
    deferred = _Deferred()
    signal.signal(signal.SIGINT, deferred)
    return previous, deferred


def release_sigint(held):
    """Undo :func:`hold_sigint` in the parent: the handler back, and a SIGINT that came meanwhile
    raised again now, where the caller handles it (a forked child calls :func:`install_worker`
    instead)."""
    if held is None:
        return
    previous, deferred = held
    signal.signal(signal.SIGINT, previous)
    if deferred.fired:
        signal.raise_signal(signal.SIGINT)


def signalled(exc):
    """True when ``exc`` is a KeyboardInterrupt that a real SIGINT raised: in the main thread,
    SIGINT not ignored (:func:`install_worker`), and, where :func:`install` ran, a
    :class:`SignalInterrupt` (elsewhere every KeyboardInterrupt of the main thread counts as
    real)."""
    if not isinstance(exc, KeyboardInterrupt):
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    handler = signal.getsignal(signal.SIGINT)
    if handler is signal.SIG_IGN:
        return False
    if handler is not _on_sigint:
        return True
    return isinstance(exc, SignalInterrupt)


def raised_by_code(exc):
    """True when ``exc`` ends what user code was doing without being a real interrupt: any
    BaseException that is not an Exception and not :func:`signalled` (``SystemExit``, a
    ``KeyboardInterrupt`` no signal raised, ``BaseException`` itself)."""
    return not isinstance(exc, Exception) and not signalled(exc)


def described(exc):
    """A BaseException user code raised, in words: ``SystemExit(0)``, ``KeyboardInterrupt()``."""
    if isinstance(exc, SystemExit):
        return f"SystemExit({exc.code!r})"
    return f"{type(exc).__name__}({exc})"
