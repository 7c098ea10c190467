"""A forked child that reports to its parent through a pipe: the contained run
(:mod:`cosim.runs.contained`) and the report's second core (:mod:`cosim.report.two_cores`).

The fork itself is where a Ctrl-C could be lost (:func:`cosim.infra.interrupts.hold_sigint`), so
both go through :func:`fork_reporting`: it defers SIGINT across the fork, and the caller releases
it first thing inside the ``try`` that kills the child on an interrupt.
"""

import os
import signal
import sys

from cosim.infra import interrupts


def usable_cpus():
    """The CPUs this process may run on (its affinity where the system tells it, else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def fork_reporting(child):
    """Fork a child that runs ``child(write_fd)`` and ends by ``os._exit``.

    Returns
    -------
    (pid, read_fd, held)
        In the parent: the child's pid, the pipe's read end (the caller closes it) and what
        :func:`cosim.infra.interrupts.release_sigint` needs; call it inside the ``try`` whose
        ``except BaseException`` ends the child (:func:`reap` with ``kill=True``).
    """
    read_fd, write_fd = os.pipe()
    for stream in (sys.stdout, sys.stderr):  # the child must not write the parent's buffers again
        stream.flush()
    held = interrupts.hold_sigint()  # a Ctrl-C during the fork is raised by the caller, not lost
    try:
        pid = os.fork()
    except BaseException:
        interrupts.release_sigint(held)
        os.close(read_fd)
        os.close(write_fd)
        raise
    if pid == 0:  # the child: never returns
        os.close(read_fd)
        try:
            child(write_fd)
        finally:
            os._exit(0)
    os.close(write_fd)
    return pid, read_fd, held


def read_to_end(fd):
    """Every byte the child writes to ``fd`` until it closes it (ends)."""
    chunks = []
    while chunk := os.read(fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)


def reap(pid, kill=False):
    """Wait for the child ``pid`` (SIGKILLed first with ``kill``); a child already gone is fine."""
    if kill:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass
