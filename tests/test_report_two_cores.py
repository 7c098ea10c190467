"""The run report drawn on two cores (a forked child draws every other figure) is the page drawn in
one process, byte for byte, and leaves no process behind, whatever the child does."""

import os
import signal
import threading

import pytest

from cosim.analysis.metrics import compute_metrics
from cosim.report import two_cores
from cosim.report.run_report import render_run_report
from tests.test_report import LIMITS, manifest_for, scenario, synthetic_table  # noqa: F401


@pytest.fixture
def forks(monkeypatch):
    """Count this process's forks, on any machine: two CPUs and no other thread, as
    ``two_cores`` asks before it forks."""
    monkeypatch.setattr(two_cores, "_cpus", lambda: 2)
    monkeypatch.setattr(two_cores, "_only_thread", lambda: True)
    monkeypatch.delenv(two_cores.SERIAL_ENV, raising=False)
    count = []
    real_fork = os.fork

    def fork():
        pid = real_fork()
        if pid:
            count.append(pid)
        return pid

    monkeypatch.setattr(two_cores.os, "fork", fork)
    return count


def _zombies_of(pids):
    """Those of ``pids`` still in the process table (not reaped)."""
    return [pid for pid in pids if os.path.exists(f"/proc/{pid}")]


@pytest.mark.slow  # two full run reports drawn
def test_the_page_drawn_on_two_cores_is_the_page_drawn_in_one(forks, monkeypatch, scenario):  # noqa: F811
    table = synthetic_table(duration_s=12.0)
    status = {"status": "ok", "reason": "", "time_s": 12.0}
    metrics = compute_metrics(table, scenario, status, LIMITS)
    forked = render_run_report(table, metrics, manifest_for(scenario))
    assert len(forks) == 1
    assert _zombies_of(forks) == []  # the child was reaped
    monkeypatch.setenv(two_cores.SERIAL_ENV, "1")
    serial = render_run_report(table, metrics, manifest_for(scenario))
    assert len(forks) == 1  # drawn here
    assert forked == serial
    assert forked.count("data:image/png;base64,") == 7
    assert "could not be drawn" not in forked


def test_parts_come_back_in_order_and_what_a_dead_child_owed_is_drawn_here(forks):
    parent = os.getpid()

    def part(i):
        def make():
            if i == 3 and os.getpid() != parent:
                os._exit(9)  # the child dies before it sends anything
            return f"<p>{i} {'here' if os.getpid() == parent else 'child'}</p>"

        return make

    out = two_cores.draw_all([part(i) for i in range(6)])
    assert len(forks) == 1 and _zombies_of(forks) == []
    assert [s.split()[0] for s in out] == [f"<p>{i}" for i in range(6)]
    assert all("here" in s for s in out)  # the child's share (1, 3, 5) drawn again here
    out = two_cores.draw_all([part(i) for i in (0, 1, 2)])  # no death: its share comes back
    assert out == ["<p>0 here</p>", "<p>1 child</p>", "<p>2 here</p>"]
    assert _zombies_of(forks) == []


def test_with_another_thread_alive_it_draws_in_this_process(monkeypatch):
    monkeypatch.setattr(two_cores, "_cpus", lambda: 2)
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not two_cores._can_fork()
        parent = os.getpid()
        assert two_cores.draw_all([lambda: str(os.getpid())] * 4) == [str(parent)] * 4
    finally:
        stop.set()
        thread.join()


_CTRL_C_AT_FORK = []


def _ctrl_c_at_fork():
    if _CTRL_C_AT_FORK:
        _CTRL_C_AT_FORK.clear()
        os.kill(os.getpid(), signal.SIGINT)


os.register_at_fork(after_in_parent=_ctrl_c_at_fork)


def test_a_ctrl_c_while_the_report_forks_is_raised_and_the_child_reaped(forks, monkeypatch):
    # A Ctrl-C in the instant after the fork, while Python runs its at-fork hooks in the parent,
    # where an exception a signal handler raises is printed and dropped: it must not be lost.
    from cosim.infra import interrupts

    # Another thread alive, as under pytest-xdist or after a synthesis (the solver's thread): the
    # kernel may hand it the signal, so blocking SIGINT in this thread alone would not hold it.
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    previous = signal.signal(signal.SIGINT, interrupts._on_sigint)
    try:
        _CTRL_C_AT_FORK.append(True)
        with pytest.raises(interrupts.SignalInterrupt):
            two_cores.draw_all([lambda: "<p>a</p>", lambda: "<p>b</p>"])
    finally:
        _CTRL_C_AT_FORK.clear()
        signal.signal(signal.SIGINT, previous)
        stop.set()
        other.join()
    assert len(forks) == 1 and _zombies_of(forks) == []
