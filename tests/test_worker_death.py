"""Worker processes die with the process that started them, even when it is killed with SIGKILL.

A real ``python -m cosim nightly`` and ``campaign`` are started with two workers on two shipped
scenarios shortened to 20 s; once both workers are flying, the parent gets ``kill -9``, and every
process it had started must be gone within :data:`GONE_WITHIN_S`. Budget: a few seconds per command
(the parents die long before their flights end).
"""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from processes import signal_when
from shortened import copy_shortened

from cosim import PROJECT_ROOT
from cosim.infra.parallel import PARENT_POLL_S, WorkerPool

# Not in `make test-fast` (issue 22): kills real campaigns and nights.
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not os.path.isdir("/proc"), reason="finds the workers through /proc"),
]

#: The kernel sends PDEATHSIG's SIGKILL as the parent exits, and a ~215 MB worker is torn down in
# well : under a second even on this loaded 2-core machine; 5 s is that with a wide margin. A worker
# that : does not die flies on to the end of its 20 s flight and writes its folder: far longer than
# this.
GONE_WITHIN_S = 5.0

#: How long the workers may take to start, import the flight code and begin flying (~1-3 s when the
#: machine is idle; other test suites share its two cores).
START_WITHIN_S = 120.0


def _stat(pid):
    """(parent pid, state, start time in clock ticks) of ``pid``, or None when it has gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), fields[0], int(fields[19])  # stat fields 4, 3 and 22


def _children(pid):
    """``{child pid: start time}`` of the live children of ``pid``."""
    found = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            stat = _stat(int(name))
            if stat is not None and stat[0] == pid and stat[1] != "Z":
                found[int(name)] = stat[2]
    return found


def _alive(pid, start_time):
    """True while the very process (same start time: not a reused pid) runs; a zombie has ended."""
    stat = _stat(pid)
    return stat is not None and stat[2] == start_time and stat[1] != "Z"


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read()
    except OSError:
        return b""


def _flying_workers(pid):
    """The children of ``pid`` that are its pool's workers (forked: the parent's command line;
    spawned: multiprocessing's) with the JSBSim library loaded."""
    flying, parent = [], _cmdline(pid)
    for child in _children(pid):
        cmdline = _cmdline(child)
        try:
            with open(f"/proc/{child}/maps", encoding="ascii", errors="replace") as fh:
                maps = fh.read()
        except OSError:
            continue
        worker = cmdline == parent or b"multiprocessing.spawn" in cmdline
        if worker and "jsbsim" in maps.lower():
            flying.append(child)
    return flying


def _survivors(started, within_s):
    """The processes of ``started`` (``{pid: start time}``) still running ``within_s`` seconds from
    now
    (they are killed then, so a failure leaves nothing behind)."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline and any(_alive(p, t) for p, t in started.items()):
        time.sleep(0.05)
    survivors = [p for p, t in started.items() if _alive(p, t)]
    for pid in survivors:
        os.kill(pid, signal.SIGKILL)
    return survivors


def _kill_parent_and_watch(cmd, workers=2):
    """Start ``cmd``, wait until ``workers`` of its workers fly, kill -9 it; return the processes it
    had
    started and those of them that still run ``GONE_WITHIN_S`` later."""

    def flying(proc):  # the workers and multiprocessing's resource tracker, once enough workers fly
        return len(_flying_workers(proc.pid)) >= workers and _children(proc.pid)

    started, _ = signal_when(cmd, flying, within_s=START_WITHIN_S, what="the workers start flying")
    return started, _survivors(started, GONE_WITHIN_S)


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    return copy_shortened(
        ["nominal", "stab_runaway"], tmp_path_factory.mktemp("worker_death"), 20.0
    )


def test_nightly_workers_die_with_a_killed_night(scenarios, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "nightly",
        str(scenarios),
        "--out",
        str(tmp_path / "night"),
        "--history",
        str(tmp_path / "history.sqlite"),
        "--workers",
        "2",
    ]
    started, survivors = _kill_parent_and_watch(cmd)
    assert len(started) >= 2
    assert survivors == [], (
        f"still running {GONE_WITHIN_S} s after the night was killed: {survivors}"
    )
    # No run folder completed after the kill. A worker killed while it wrote may leave its
    # writer-marked temporary (.<name>.cosim-<host>-<pid>.<rand>.partial, cleaned by the next run):
    # not a finished run.
    finished = [
        p
        for p in (tmp_path / "night" / "runs").glob("*/metrics.json")
        if not p.parent.name.startswith(".")
    ]
    assert not finished


def test_campaign_workers_die_with_a_killed_campaign(scenarios, tmp_path):
    campaign = tmp_path / "short.toml"
    campaign.write_text(
        f'name = "short"\ndescription = "two runs, to be killed"\n'
        f'scenario = "{scenarios / "stab_runaway.toml"}"\nkeep_time_series = false\n\n'
        '[parameters]\n"controller.delta" = [0.2, 0.25]\n',
        encoding="utf-8",
    )
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "campaign",
        str(campaign),
        "--out",
        str(tmp_path / "camp"),
        "--workers",
        "2",
        "--no-progress",
    ]
    started, survivors = _kill_parent_and_watch(cmd)
    assert len(started) >= 2
    assert survivors == [], (
        f"still running {GONE_WITHIN_S} s after the campaign was killed: {survivors}"
    )


#: A parent that starts its pool from a helper thread (which ends once the workers are up), prints
#: the workers' pids, runs two long tasks on them and waits.
HELPER_THREAD_PARENT = """
import threading, time
from cosim.infra.parallel import WorkerPool
made = []
def make():
    pool = WorkerPool(2)
    for slot in pool._slots:
        slot.wait_ready()   # the workers' start-up is done while this thread still runs
    made.append(pool)
maker = threading.Thread(target=make)
maker.start(); maker.join()
print(" ".join(str(slot.pid) for slot in made[0]._slots), flush=True)
for outcome in made[0].map(time.sleep, [600, 600]):
    pass
"""


def test_workers_started_from_a_helper_thread_die_with_their_parent():
    """PDEATHSIG would fire when the helper thread that started them ends (it waits until they are
    up, so they are still its children then), so these workers watch their parent's pid: the very
    processes it started must outlive the thread, and still die soon after the parent."""

    def outliving_the_thread(proc):
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) == 2, "the parent did not report its two workers"
        workers = {pid: _stat(pid)[2] for pid in pids}
        time.sleep(
            2.0
        )  # the helper thread ended; PDEATHSIG, had it been set, would have fired by now
        assert all(_alive(p, t) for p, t in workers.items())
        started = _children(proc.pid)
        assert set(workers) <= set(started)
        return started

    started, _ = signal_when(
        [sys.executable, "-c", HELPER_THREAD_PARENT],
        outliving_the_thread,
        within_s=START_WITHIN_S,
        what="the parent reports its workers",
        stdout=subprocess.PIPE,
        stderr=None,
        env=dict(os.environ, PYTHONPATH=str(PROJECT_ROOT)),
    )
    # The poll interval plus the same teardown margin as above.
    assert _survivors(started, PARENT_POLL_S + GONE_WITHIN_S) == []


def test_a_pool_made_in_a_thread_that_ended_still_runs_its_tasks_on_the_same_workers():
    """In process: the workers of a pool built in a finished helper thread are alive and answer
    (not replaced by fresh ones, which the pool would do silently for a worker that died idle)."""
    made = []

    def make():
        pool = WorkerPool(1)
        for slot in pool._slots:
            slot.wait_ready()  # the worker's start-up is done while this thread still runs
        made.append(pool)

    maker = threading.Thread(target=make)
    maker.start()
    maker.join()
    first = made[0]._slots[0].worker
    time.sleep(1.0)  # PDEATHSIG, had it been set, would have fired at the thread's end
    outcomes = list(made[0].map(abs, [-3, -4]))
    assert sorted(o.value for o in outcomes) == [3, 4]
    assert {o.worker for o in outcomes} == {first} and not any(o.lost_worker for o in outcomes)


def _campaign_file(folder, scenario, deltas):
    path = folder / "short.toml"
    path.write_text(
        f'name = "short"\ndescription = "runs to be killed"\nscenario = "{scenario}"\n'
        f'keep_time_series = false\n\n[parameters]\n"controller.delta" = {list(deltas)!r}\n',
        encoding="utf-8",
    )
    return path


def _ours_on_scheduler(dask_scheduler):
    """Run on the scheduler: the campaign's task keys it still holds, and its client ids."""
    keys = [str(k) for k in dask_scheduler.tasks if str(k).startswith("cosim-run-")]
    processing = [k for k in keys if dask_scheduler.tasks[k].state == "processing"]
    return {"keys": keys, "processing": processing, "clients": sorted(dask_scheduler.clients)}


def test_a_killed_campaign_leaves_nothing_of_its_own_on_a_dask_cluster(
    scenarios, dask_cluster, tmp_path
):
    """The campaign starts no cluster of its own (``--scheduler`` connects to a running one), so
    there are no processes of ours to kill there. What is ours is its client and its tasks: once it
    is killed the scheduler must drop both (the client's connection closes with the process), and
    the
    cluster's own workers must live on."""
    from distributed import Client

    campaign = _campaign_file(tmp_path, scenarios / "nominal.toml", [0.15, 0.2, 0.25, 0.3])
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "campaign",
        str(campaign),
        "--out",
        str(tmp_path / "camp"),
        "--scheduler",
        dask_cluster.scheduler_address,
        "--no-progress",
    ]
    with Client(dask_cluster.scheduler_address, timeout=30) as client:
        before = set(client.run_on_scheduler(_ours_on_scheduler)["clients"])
        signal_when(
            cmd,
            lambda proc: client.run_on_scheduler(_ours_on_scheduler)["processing"],
            poll_s=0.2,
            within_s=START_WITHIN_S,
            what="the campaign's runs start on the cluster",
        )
        # The scheduler sees the closed connection at once and forgets the client's tasks; the bound
        # is the same teardown margin as for the local workers.
        deadline = time.monotonic() + GONE_WITHIN_S
        while time.monotonic() < deadline:
            left = client.run_on_scheduler(_ours_on_scheduler)
            if not left["keys"] and set(left["clients"]) <= before:
                break
            time.sleep(0.1)
        assert left["keys"] == [] and set(left["clients"]) <= before, left
        assert len(client.scheduler_info()["workers"]) == 2  # the cluster is not ours to stop
        # A run already executing on a Dask worker thread cannot be interrupted: it flies to its end
        # and its result is dropped. Wait for that here, so later tests get idle workers.
        deadline = time.monotonic() + START_WITHIN_S
        while any(client.run(lambda dask_worker: len(dask_worker.state.executing)).values()):
            assert time.monotonic() < deadline
            time.sleep(0.5)
