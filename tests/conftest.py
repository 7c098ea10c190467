"""Fixtures shared by several test modules."""

import os
import sys

import dask
import pytest
from distributed import LocalCluster

from test_nightly_helpers import fly_short_night


@pytest.fixture(scope="session")
def dask_cluster():
    """A real Dask cluster on loopback: a scheduler and two single-thread worker processes.

    A loss is recorded at the first worker death (the scheduler default re-runs a task up to 3
    times), and a worker gets one task per thread, so a death takes as few bystanders as Dask allows.
    """
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=":0") as cluster:   # any free port: no clash with others
            yield cluster


@pytest.fixture(scope="session")
def short_night(tmp_path_factory):
    """One real short night with a validity sweep (:func:`test_nightly_helpers.fly_short_night`), flown
    once for every module that reads it: test_nightly_cli, test_browser_reports, test_history_corruption
    and test_validity_sweep. A night costs a minute or more, most of it its reports and index, so each
    of those files flying its own cost several minutes.

    Read only: a test that changes the history or a baseline works on its own copy (the history is
    copied with ``shutil.copy``, the night folder is only read).
    """
    return fly_short_night(tmp_path_factory.mktemp("short_night"))


# ----------------------------------------------------------------------------------------------
# Interpreter exit after FMUs were loaded

def pytest_sessionfinish(session, exitstatus):
    session.config.cosim_exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process without the interpreter's teardown once FMUs were loaded into it.

    The FMU tests load a dozen different pythonfmu and pythonfmu3 FMUs (each a native library that
    embeds calls back into this interpreter) into one process. Measured on 17 Dec 2026: the tests
    all pass, but the process then aborts in the interpreter's teardown ("corrupted double-linked
    list", exit 134) in 3 of 12 runs of tests/test_fmu_controller.py with tests/test_fmu_export.py,
    and in 0 of 8 runs without the tests that load several FMUs; `cosim run` flying an exported FMU
    exited 0 in 5 of 5. So after the results are reported, the process exits with pytest's own
    status and skips the teardown in which those libraries corrupt the heap. Every result and the
    exit status are pytest's; only the teardown is skipped.
    """
    if "fmpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(getattr(config, "cosim_exit_status", 0))
