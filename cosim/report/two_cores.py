"""Draw a report's figures on two cores: half in a forked child, half here (issue 22).

A run report's six figures cost ~0.2 s each to draw (matplotlib's Agg: ticks, text, lines; no one
hot spot), and the run has finished flying, so the machine's second core is idle. A fork shares
the imported matplotlib and the run's table copy-on-write; the child draws every other figure and
sends the PNG bytes back through a pipe, then ``os._exit``s (nothing of the parent runs there).

The same page either way: a figure is drawn from the same table by the same code, so its PNG bytes
do not depend on the process that drew it (a test compares both paths). Serial where a fork is not
safe or buys nothing: no ``os.fork``, not the main thread, other threads alive (a fork copies only
the calling thread, and a lock another thread held would stay held in the child), one CPU, or
``COSIM_REPORT_SERIAL`` set. If the child ends without its figures, they are drawn here.
"""

from __future__ import annotations

import os
import pickle
import threading

#: Set (to anything non-empty) to draw every figure in this process.
SERIAL_ENV = "COSIM_REPORT_SERIAL"


def draw_all(makers):
    """Call every maker of ``makers``, in order, on up to two cores.

    Parameters
    ----------
    makers : sequence of callables
        Each draws one figure or section and returns its HTML (str), catching its own errors.

    Returns
    -------
    list of str
        One HTML fragment per maker, in the makers' order.
    """
    makers = list(makers)
    if not _can_fork() or len(makers) < 2:
        return [make() for make in makers]
    theirs = list(range(1, len(makers), 2))
    from cosim.infra import forking, interrupts

    parent = os.getpid()
    child_makers = [makers[i] for i in theirs]
    pid, read_fd, held = forking.fork_reporting(lambda fd: _child(parent, fd, child_makers))
    try:
        try:
            interrupts.release_sigint(held)  # a Ctrl-C during the fork is raised here
            out = {i: makers[i]() for i in range(0, len(makers), 2)}
            received = forking.read_to_end(read_fd)
        finally:
            os.close(read_fd)
    except BaseException:  # an interrupt here: the child goes with it
        forking.reap(pid, kill=True)
        raise
    forking.reap(pid)
    try:
        drawn = pickle.loads(received) if received else None
    except Exception:
        drawn = None
    complete = isinstance(drawn, list) and len(drawn) == len(theirs)
    if not (complete and all(isinstance(h, str) for h in drawn)):
        drawn = [makers[i]() for i in theirs]  # the child ended without them: draw them here
    out.update(zip(theirs, drawn))
    return [out[i] for i in range(len(makers))]


def _can_fork():
    if os.environ.get(SERIAL_ENV) or not hasattr(os, "fork"):
        return False
    return _only_thread() and _cpus() >= 2


def _only_thread():
    return threading.current_thread() is threading.main_thread() and threading.active_count() == 1


def _cpus():
    from cosim.infra.forking import usable_cpus

    return usable_cpus()


def _child(parent, fd, makers):
    """Draw ``makers`` and send their HTML; always ``os._exit``."""
    try:
        from cosim.infra import interrupts
        from cosim.infra.parallel import _die_with_parent

        _die_with_parent(parent, True)  # forked from the main thread (see _can_fork)
        interrupts.install_worker()  # a Ctrl-C is the parent's to handle
        view = memoryview(pickle.dumps([make() for make in makers], pickle.HIGHEST_PROTOCOL))
        while view:
            view = view[os.write(fd, view) :]
    except BaseException:  # the parent draws what did not arrive
        pass
    finally:
        os._exit(0)
