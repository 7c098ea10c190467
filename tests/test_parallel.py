"""cosim.infra.parallel: every task yields one outcome; a raising task or a dying worker is a
failure, not a crash.

Budget: ~10 s (worker processes are spawned, which costs about a second each on this machine).
"""

import os
import signal
import sys
import time

import pytest

from cosim.infra.executors import map_tasks
from cosim.infra.parallel import TaskOutcome, WorkerPool


def square(x):
    return x * x


def misbehave(task):
    """Test task: ("ok", v) returns v*v; ("raise", _) raises; ("exit", _) kills its own process."""
    kind, value = task
    if kind == "raise":
        raise ValueError(f"bad value {value}")
    if kind == "exit":
        os._exit(3)
    if kind == "exit0":
        os._exit(0)
    if kind == "sigkill":
        os.kill(os.getpid(), signal.SIGKILL)
    if kind == "sys.exit":
        sys.exit(0)
    if kind == "keyboard":
        raise KeyboardInterrupt
    return value * value, os.getpid()


def test_all_tasks_yield_one_outcome_each():
    outcomes = list(map_tasks(square, range(7), workers=2))
    assert sorted(o.index for o in outcomes) == list(range(7))
    assert all(isinstance(o, TaskOutcome) and o.ok for o in outcomes)
    assert {o.index: o.value for o in outcomes} == {i: i * i for i in range(7)}
    assert all(o.worker.rsplit(":", 1)[1].isdigit() for o in outcomes)
    # Two workers, so at most two distinct worker processes ran the tasks.
    assert 1 <= len({o.worker for o in outcomes}) <= 2


def test_a_pool_started_before_its_tasks_runs_them_once_on_its_own_workers():
    pool = WorkerPool(2)  # the workers start now; the tasks are made afterwards
    tasks = [("ok", v) for v in range(5)]
    outcomes = list(pool.map(misbehave, tasks))
    assert sorted(o.value[0] for o in outcomes) == [v * v for v in range(5)]
    assert len({o.value[1] for o in outcomes}) <= 2 and os.getpid() not in {
        o.value[1] for o in outcomes
    }
    with pytest.raises(RuntimeError, match="closed"):
        list(pool.map(misbehave, tasks))  # a pool maps once: its workers have exited


def test_raise_and_worker_death_are_recorded_and_the_rest_goes_on():
    tasks = [("ok", 1), ("raise", 2), ("exit", 3), ("ok", 4), ("sigkill", 5), ("ok", 6), ("ok", 7)]
    outcomes = {o.index: o for o in map_tasks(misbehave, tasks, workers=2)}
    assert sorted(outcomes) == list(range(len(tasks)))
    for i, (kind, value) in enumerate(tasks):
        o = outcomes[i]
        assert o.task == tasks[i]
        if kind == "ok":
            assert o.ok and o.value[0] == value * value and not o.lost_worker
        elif kind == "raise":
            assert not o.ok and not o.lost_worker
            assert o.error == "ValueError: bad value 2" and "Traceback" in o.detail
        else:
            assert not o.ok and o.lost_worker
            assert "worker lost" in o.error and o.worker in o.error
    # The dead workers were replaced: the tasks after them ran in processes other than the dead
    # ones.
    dead = {outcomes[2].worker, outcomes[4].worker}
    assert all(outcomes[i].worker not in dead for i in (5, 6))
    assert outcomes[2].error.endswith("(exit status 3)")
    assert outcomes[4].error.endswith("(killed by SIGKILL)")


def test_a_worker_ending_mid_task_with_status_0_or_a_base_exception_is_a_failed_task():
    """A task's ``os._exit(0)`` is a lost worker (status 0 is no result); its ``sys.exit(0)`` or
    ``KeyboardInterrupt`` (a worker ignores SIGINT: user code's) is a failed task, and the map goes
    on instead of ending in the parent."""
    tasks = [("exit0", 1), ("sys.exit", 2), ("keyboard", 3), ("ok", 4)]
    outcomes = {o.index: o for o in map_tasks(misbehave, tasks, workers=2)}
    assert outcomes[0].lost_worker and outcomes[0].error.endswith("(exit status 0)")
    assert not outcomes[1].ok and not outcomes[1].lost_worker
    assert outcomes[1].error == "SystemExit(0) raised by code the task ran (not a signal)"
    assert not outcomes[2].ok and outcomes[2].error.startswith("KeyboardInterrupt()")
    assert outcomes[3].ok and outcomes[3].value[0] == 16


def test_tasks_are_consumed_lazily():
    consumed = []

    def tasks():
        for i in range(6):
            consumed.append(i)
            yield i

    stream = map_tasks(square, tasks(), workers=2)
    first = next(stream)
    # At most `workers` tasks are in flight, plus the one refill after the first result at most.
    assert len(consumed) <= 3
    assert first.ok
    rest = list(stream)
    assert len(rest) == 5 and len(consumed) == 6


def test_closing_early_stops_the_workers():
    stream = map_tasks(misbehave, [("ok", i) for i in range(10)], workers=2)
    first = next(stream)
    pid = first.value[1]
    stream.close()
    # The worker is SIGKILLed at once and reaped by its executor's thread shortly after; poll for
    # that (up to 10 s, generous for a loaded machine) instead of asserting a time.
    for _ in range(200):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    raise AssertionError(f"worker {pid} still exists 10 s after the stream was closed")


def test_no_keyboard_interrupt_is_a_signal_off_the_main_thread_or_where_sigint_is_ignored():
    """cosim.infra.interrupts: Python raises a signal's KeyboardInterrupt in the main thread only
    (a Dask worker's task threads never see one), and nowhere SIGINT is ignored (a pool worker, a
    contained run's child): there every KeyboardInterrupt is user code's."""
    import threading

    from cosim.infra import interrupts

    seen = []
    thread = threading.Thread(target=lambda: seen.append(interrupts.signalled(KeyboardInterrupt())))
    thread.start()
    thread.join()
    assert seen == [False]
    saved = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        interrupts.install()
        assert interrupts.signalled(interrupts.SignalInterrupt())
        assert not interrupts.signalled(KeyboardInterrupt())
        interrupts.install_worker()
        assert not interrupts.signalled(interrupts.SignalInterrupt())
        assert interrupts.raised_by_code(SystemExit(0)) and not interrupts.raised_by_code(
            ValueError()
        )
    finally:
        signal.signal(signal.SIGINT, saved)
