"""Telling a real interrupt from user code raising one.

A user's controller (or FMU slave, or system function) runs in the harness's process and may raise
``KeyboardInterrupt`` itself; a flight must then fail with its data kept, while a real Ctrl-C must
still stop the harness. :func:`install` replaces Python's SIGINT handler with one that raises
:class:`SignalInterrupt`, a ``KeyboardInterrupt`` like the default handler's, so :func:`signalled`
tells the two apart by the exception itself (no state kept between interrupts).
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


def signalled(exc):
    """True when ``exc`` is a KeyboardInterrupt that a real SIGINT raised (where :func:`install`
    ran; elsewhere every KeyboardInterrupt counts as real)."""
    if not isinstance(exc, KeyboardInterrupt):
        return False
    if signal.getsignal(signal.SIGINT) is not _on_sigint:
        return True
    return isinstance(exc, SignalInterrupt)
