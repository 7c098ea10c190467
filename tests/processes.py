"""Start a real command, wait until it reaches a given point, then signal it (no tests of its own).

The kill and interrupt tests (worker death, a killed write, an interrupted night) all need the same
steps: start the command, poll until it is where the test wants it (its workers flying, its partial
folder written, its first result recorded), send it a signal there, and reap it, killing it on any
failure so a failed test leaves no process behind.
"""

import signal
import subprocess
import time

from cosim import PROJECT_ROOT


def signal_when(
    cmd,
    ready,
    *,
    within_s,
    what,
    sig=signal.SIGKILL,
    exit_within_s=10.0,
    poll_s=0.1,
    cwd=PROJECT_ROOT,
    env=None,
    stdout=subprocess.DEVNULL,
    stderr=subprocess.PIPE,
):
    """Start ``cmd``; poll ``ready(proc)`` every ``poll_s`` seconds until it returns a truthy value,
    then send ``sig`` at once and wait up to ``exit_within_s`` seconds for the process to end.

    Fails (AssertionError naming ``what``) when the process ends before it is ready, or is not ready
    within ``within_s`` seconds: both bound a hang or a run that went past the point, neither is a
    timing assertion. Returns ``(ready's value at the signal, the exit status)``. The pipes are not
    read after the signal: the workers of a killed parent inherited them and may still hold them
    open, and waiting for those would hide how long they outlive it.

    The command starts with SIGINT at its default action: a shell without job control starts its
    background jobs with SIGINT ignored, Python then installs no KeyboardInterrupt handler, and a
    Ctrl-C test run from such a job would see its night fly on to the end.
    """
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdout=stdout, stderr=stderr, text=True, preexec_fn=_default_sigint
    )
    try:
        deadline = time.monotonic() + within_s
        while not (value := ready(proc)):
            if proc.poll() is not None:
                err = proc.stderr.read() if proc.stderr is not None else ""
                raise AssertionError(
                    f"{what}: the command ended first (exit {proc.returncode}): {err}"
                )
            assert time.monotonic() < deadline, f"{what}: not reached within {within_s} s"
            time.sleep(poll_s)
        proc.send_signal(sig)
        try:
            proc.wait(timeout=exit_within_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"{what}: the command did not end within {exit_within_s} s of the signal; "
                f"{_where(proc)}"
            ) from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return value, proc.returncode


def _where(proc):
    """What a process that did not end is doing: its state, the kernel function it waits in (e.g.
    ``pipe_write``: its stderr pipe is full), its children and what it wrote to stderr so far."""
    import fcntl
    import os

    def read(name):
        try:
            with open(f"/proc/{proc.pid}/{name}", encoding="ascii", errors="replace") as fh:
                return fh.read().strip()
        except OSError as exc:
            return f"({exc})"

    state = next((line for line in read("status").splitlines() if line.startswith("State")), "")
    err = ""
    if proc.stderr is not None:
        fd = proc.stderr.fileno()
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_NONBLOCK)
        try:
            err = os.read(fd, 1 << 16).decode(errors="replace")
        except (BlockingIOError, OSError):
            pass
    return (
        f"{state}; waiting in {read('wchan')!r}; children {read(f'task/{proc.pid}/children')!r}; "
        f"stderr so far ({len(err)} chars): {err[-2000:]!r}"
    )


def _default_sigint():
    """In the child, before exec: SIGINT back to its default action (see :func:`signal_when`)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
