"""The local worker pool: a picklable function mapped over tasks on worker processes,
streaming the outcomes; and the one per-process cache a worker keeps between its tasks. The harness
maps its tasks through :func:`cosim.infra.executors.map_tasks` (this pool, or a Dask cluster).

Each worker is a one-process ``ProcessPoolExecutor`` (:data:`START_METHOD`), so a worker that dies
(segfault, ``os._exit``, SIGKILL, out of memory) takes down only its own executor: the one task it
was running is reported as a failure naming the lost worker, a fresh worker replaces it and every
other task goes on undisturbed. An exception raised by the function is reported the same way
(``ok=False``) instead of being raised. Nothing here imports jsbsim; the function builds whatever it
needs in the worker (an ``FGFDMExec`` cannot be pickled).

Workers die with the process that started them, however it ends (even ``kill -9``): each asks the
kernel for SIGKILL when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``), or, where that is not
available or would fire too early, watches its parent pid from a thread (see
:func:`_die_with_parent`).

Example
-------
>>> for outcome in WorkerPool(2).map(square, [1, 2, 3]):   # doctest: +SKIP
...     print(outcome.index, outcome.ok, outcome.value)
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class TaskOutcome:
    """What became of one task.

    Attributes
    ----------
    index : int
        Position of the task in the input sequence.
    task : object
        The task itself, as given.
    ok : bool
        True when the function returned; then ``value`` holds its return value.
    value : object
        The function's return value (None when not ok).
    error : str or None
        One line saying why the task failed: the exception (``"ValueError: ..."``) or the worker
        loss.
    detail : str or None
        The worker's traceback text when the function raised.
    lost_worker : bool
        True when the worker process died while running this task.
    worker : str
        ``hostname:pid`` of the worker process that ran (or was running) the task.
    wall_s : float
        Wall-clock seconds from dispatch to outcome, measured in the parent process.
    """

    index: int
    task: Any
    ok: bool
    value: Any = None
    error: str | None = None
    detail: str | None = None
    lost_worker: bool = False
    worker: str = ""
    wall_s: float = 0.0


_PER_PROCESS = {}
_PER_PROCESS_LOCK = threading.Lock()


def _fresh_per_process():
    """In a forked child: start with an empty cache and a lock no parent thread can hold, as a
    spawned worker does."""
    global _PER_PROCESS_LOCK
    _PER_PROCESS.clear()
    _PER_PROCESS_LOCK = threading.Lock()


os.register_at_fork(after_in_child=_fresh_per_process)


def per_process(name, make):
    """The object this process keeps under ``name``, made by ``make()`` at its first use.

    One cache per process for what a worker reuses between its tasks (e.g. the runner's fault-free
    twins): a pool process or a Dask worker keeps it as long as it lives, and the threads of a Dask
    worker share it (made once under a lock).
    """
    with _PER_PROCESS_LOCK:
        if name not in _PER_PROCESS:
            _PER_PROCESS[name] = make()
        return _PER_PROCESS[name]


def worker_id():
    """``hostname:pid`` of the calling process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _call(fn, task):
    """Run in the worker: call ``fn(task)`` and turn an exception into data, and so a
    BaseException user code raised (``sys.exit``, its own ``KeyboardInterrupt``: a worker ignores
    SIGINT, so none is a signal), which would otherwise reach the parent and end its map."""
    from cosim.infra import interrupts

    try:
        return True, fn(task), None, None
    except Exception as exc:  # a failed task is a result, not a crash of the pool
        return False, None, f"{type(exc).__name__}: {exc}", traceback.format_exc()
    except BaseException as exc:
        if not interrupts.raised_by_code(exc):
            raise
        return (
            False,
            None,
            f"{interrupts.described(exc)} raised by code the task ran (not a signal)",
            traceback.format_exc(),
        )


#: How often a worker without PR_SET_PDEATHSIG checks that its parent lives, s: the longest an
# orphan : runs on (a getppid call costs well under a microsecond, so polling is free at this rate).
PARENT_POLL_S = 0.5

_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def _set_pdeathsig():
    """Ask the kernel to SIGKILL this process when its parent dies; True when it took (Linux
    only)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid):
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os.kill(os.getpid(), signal.SIGKILL)  # like PDEATHSIG: no cleanup, no further writes


def _die_with_parent(parent_pid, use_pdeathsig):
    """Make this worker end when ``parent_pid`` (the process that started it) ends.

    PR_SET_PDEATHSIG fires when the *thread* that started the child exits, not the process. A
    ``ProcessPoolExecutor`` (Python 3.11; spawn or fork) starts its process in the thread that calls
    ``submit`` (our :class:`_Slot`), never in its manager thread (that spawns only to replace a
    worker retired by ``max_tasks_per_child``, which is not used here). The parent's main thread
    ends only with the process, so a worker started from it uses PDEATHSIG; one started from another
    thread, which may end while the pool lives on, polls its parent pid instead (as where prctl is
    missing). The parent may also have died before either was in place: then the parent pid is
    already another (the process this one was reparented to), and the worker ends at once.
    """
    if not (use_pdeathsig and _set_pdeathsig()):
        threading.Thread(
            target=_watch_parent, args=(parent_pid,), name="cosim-parent-watch", daemon=True
        ).start()
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGKILL)


def _worker_setup(parent_pid, use_pdeathsig, initializer, initargs):
    _die_with_parent(parent_pid, use_pdeathsig)
    # Ctrl-C is handled by the parent, which stops its workers; a worker that also received the
    # terminal's SIGINT would print a second traceback and could die before the parent decides.
    # So every KeyboardInterrupt in a worker is user code's (cosim.infra.interrupts).
    from cosim.infra import interrupts

    interrupts.install_worker()
    if initializer is not None:
        initializer(*initargs)


def _is_our_child(pid):
    """True when ``pid`` is a live child of this process (guards against a reused pid)."""
    if not os.path.isdir("/proc"):
        return True  # no procfs to ask: trust our own record of the pid
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return int(fields[1]) == os.getpid()  # field 4 of stat: the parent pid
    except (OSError, ValueError, IndexError):
        return False


#: How worker processes start. On Linux they are forked from the process that has already
#: imported what they run (jsbsim, numpy, pandas, the harness): a worker is ready in milliseconds
#: instead of the ~1 s a spawned interpreter spends importing them, which is most of a short
#: campaign or night (issue 22: 16 runs of 0.06 s each against 1 s of start-up). A forked worker
#: uses none of its parent's objects: it runs ``fn(task)`` on what it is sent, builds its own
#: FGFDMExec and ends with ``os._exit`` (multiprocessing's way), so no inherited finalizer, open
#: file or database handle acts in it. Elsewhere (macOS, Windows: fork is unsafe or missing) they
#: are spawned.
START_METHOD = "fork" if sys.platform.startswith("linux") else "spawn"


class _Slot:
    """One worker process and the task it is running."""

    def __init__(self, context, initializer, initargs):
        # The process starts in this thread, at the submit below (see ``_die_with_parent``).
        from_main_thread = threading.current_thread() is threading.main_thread()
        self.executor = cf.ProcessPoolExecutor(
            max_workers=1,
            mp_context=context,
            initializer=_worker_setup,
            initargs=(os.getpid(), from_main_thread, initializer, initargs),
        )
        # Start the process now; its pid lets a loss name the worker (see ``wait_ready``).
        self._pid_future = self.executor.submit(os.getpid)
        self.pid = None
        self.process = None
        self.worker = ""
        self.future = None
        self.index = None
        self.started = 0.0

    def wait_ready(self):
        """Block until the worker process runs; return self."""
        self.pid = self._pid_future.result()
        self.worker = f"{socket.gethostname()}:{self.pid}"
        # The process record, kept here: once the worker dies the executor's management thread
        # may clear its own table before how_ended() reads it (the loss then lost its exit status).
        self.process = (getattr(self.executor, "_processes", None) or {}).get(self.pid)
        return self

    def kill(self):
        """Stop the worker now, without waiting for its task (used on interrupt)."""
        self.executor.shutdown(wait=False, cancel_futures=True)
        if self.pid is not None and _is_our_child(self.pid):
            try:
                os.kill(self.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def how_ended(self):
        """How the worker process ended, in words (``exit status 0``, ``killed by SIGSEGV``), or
        ``""`` when it is not known (the process record is private to ``concurrent.futures``, so
        absent is allowed)."""
        process = self.process
        if process is None:
            return ""
        process.join(1.0)  # it has died: this only reaps it
        # The executor's management thread reaps it too: when it won, our waitpid saw no child and
        # the status appears once that thread has stored it.
        deadline = time.monotonic() + 1.0
        while process.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.005)
        return "" if process.exitcode is None else exit_words(process.exitcode)

    def discard(self):
        """Let go of a worker that has died (its executor is broken)."""
        self.executor.shutdown(wait=False, cancel_futures=True)

    def close(self):
        self.executor.shutdown(wait=True, cancel_futures=True)


class WorkerPool:
    """``workers`` worker processes, started when the pool is made; :meth:`map` runs tasks
    on them, once.

    Making the pool first and mapping later lets the caller prepare its tasks while the workers
    start (a spawned worker takes ~0.5-1 s to import its code, a forked one milliseconds).

    Parameters
    ----------
    workers : int
        Number of worker processes (at least 1).
    initializer, initargs : optional
        Called once in each worker process when it starts.
    """

    def __init__(self, workers, initializer=None, initargs=()):
        self._context = multiprocessing.get_context(START_METHOD)
        self._initializer, self._initargs = initializer, initargs
        self._slots = []
        try:
            for _ in range(max(1, int(workers))):
                self._slots.append(self._new_slot())
        except BaseException:
            self.kill()
            raise

    def _new_slot(self):
        return _Slot(self._context, self._initializer, self._initargs)

    def kill(self):
        """Stop every worker now, without waiting for its task."""
        for slot in self._slots:
            slot.kill()
        self._slots = []

    def close(self):
        """Let the workers finish their task and exit."""
        for slot in self._slots:
            slot.close()
        self._slots = []

    def map(self, fn, tasks):
        """Run ``fn(task)`` for every task; yield :class:`TaskOutcome` objects as they finish.

        See :func:`map_tasks`. The pool is closed when the generator ends (killed when it is closed
        early or raises).
        """
        if not self._slots:
            raise RuntimeError("this WorkerPool has been closed (a pool maps once)")
        slots = self._slots
        pending = iter(enumerate(tasks))
        task_of = {}
        try:
            for slot in slots:
                slot.wait_ready()
            idle = list(slots)
            busy = {}
            exhausted = False
            while True:
                while idle and not exhausted:
                    try:
                        index, task = next(pending)
                    except StopIteration:
                        exhausted = True
                        break
                    slot = idle.pop()
                    slot.index, slot.started = index, time.perf_counter()
                    task_of[index] = task
                    try:
                        slot.future = slot.executor.submit(_call, fn, task)
                    except BrokenProcessPool:
                        # The worker died while idle; replace it and retry this task on the new one.
                        slots.remove(slot)
                        slot.discard()
                        slot = self._new_slot().wait_ready()
                        slots.append(slot)
                        slot.index, slot.started = index, time.perf_counter()
                        slot.future = slot.executor.submit(_call, fn, task)
                    busy[slot.future] = slot
                if not busy:
                    return
                done, _ = cf.wait(list(busy), return_when=cf.FIRST_COMPLETED)
                for future in done:
                    slot = busy.pop(future)
                    task = task_of.pop(slot.index)
                    wall_s = time.perf_counter() - slot.started
                    try:
                        ok, value, error, detail = future.result()
                        outcome = TaskOutcome(
                            slot.index, task, ok, value, error, detail, False, slot.worker, wall_s
                        )
                        idle.append(slot)
                    except BrokenProcessPool:
                        # A worker that ends mid-task is a loss whatever its exit status: user code
                        # calling os._exit(0) there is not a result.
                        how = slot.how_ended()
                        outcome = TaskOutcome(
                            slot.index,
                            task,
                            False,
                            None,
                            f"worker lost: process {slot.worker} died while running this task"
                            + (f" ({how})" if how else ""),
                            None,
                            True,
                            slot.worker,
                            wall_s,
                        )
                        slots.remove(slot)
                        slot.discard()
                        fresh = self._new_slot().wait_ready()
                        slots.append(fresh)
                        idle.append(fresh)
                    except Exception as exc:  # e.g. the task or its result could not be pickled
                        outcome = TaskOutcome(
                            slot.index,
                            task,
                            False,
                            None,
                            f"{type(exc).__name__}: {exc}",
                            traceback.format_exc(),
                            False,
                            slot.worker,
                            wall_s,
                        )
                        idle.append(slot)
                    yield outcome
        except BaseException:
            self.kill()
            raise
        finally:
            self.close()


def exit_words(code):
    """A process's end in words from its exit code as ``multiprocessing`` gives it (negative: the
    signal that killed it): ``exit status 0``, ``killed by SIGSEGV``."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def pool_size(workers, n_tasks=None):
    """Worker processes to start: ``workers`` (default ``os.cpu_count()``), at least 1, and no more
    than ``n_tasks`` when that is known (no idle processes to start for a short list)."""
    workers = max(1, int(workers or os.cpu_count() or 1))
    return workers if n_tasks is None else min(workers, max(1, int(n_tasks)))
