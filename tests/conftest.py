"""Fixtures shared by several test modules."""

import os
import sys
from pathlib import Path

import dask
import pytest
from distributed import LocalCluster
from test_nightly_helpers import fly_short_night


@pytest.fixture(scope="session")
def dask_cluster():
    """A real Dask cluster on loopback: a scheduler and two single-thread worker processes.

    A loss is recorded at the first worker death (the scheduler default re-runs a task up to 3
    times), and a worker gets one task per thread, so a death takes as few bystanders as Dask
    allows.
    """
    with dask.config.set(
        {
            "distributed.scheduler.allowed-failures": 0,
            "distributed.scheduler.worker-saturation": 1.0,
        }
    ):
        with LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=":0",
        ) as cluster:  # any free port: no clash with others
            yield cluster


@pytest.fixture(scope="session")
def short_night(tmp_path_factory):
    """One real short night with a validity sweep (:func:`test_nightly_helpers.fly_short_night`),
    flown once for every module that reads it: test_nightly_cli, test_browser_reports,
    test_history_corruption and test_validity_sweep. A night costs a minute or more, most of it its
    reports and index, so each of those files flying its own cost several minutes.

    Read only: a test that changes the history or a baseline works on its own copy (the history is
    copied with ``shutil.copy``, the night folder is only read).
    """
    return fly_short_night(tmp_path_factory.mktemp("short_night"))


# ----------------------------------------------------------------------------------------------
# Running in parallel (pytest-xdist, `make test`)


@pytest.fixture(scope="session", autouse=True)
def _design_cache(tmp_path_factory):
    """Each test process (each xdist worker) keeps designs cached by their design hash in a folder
    of its own, and so does every command it starts (the variable is inherited): the suite never
    reads or writes the checkout's ``.cache/``, and a test that builds a design builds it in its
    session, not in some earlier one."""
    folder = tmp_path_factory.mktemp("design_cache")
    old = os.environ.get("COSIM_CACHE_DIR")
    os.environ["COSIM_CACHE_DIR"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("COSIM_CACHE_DIR", None)
    else:
        os.environ["COSIM_CACHE_DIR"] = old


TESTS = Path(__file__).resolve().parent


def _shared_fixtures(item):
    """The fixtures of ``item`` that outlive a test and are defined in tests/ (an expensive set-up
    shared by several tests: a night, a cluster, a module's flights), as ``(scope, name)`` pairs;
    the autouse ones of this file (``_design_cache``) aside."""
    shared = []
    for name, defs in item._fixtureinfo.name2fixturedefs.items():
        fixture = defs[-1]
        if fixture.scope == "function" or name.startswith("_"):
            continue
        if Path(fixture.func.__code__.co_filename).resolve().parent == TESTS:
            shared.append((fixture.scope, name))
    return shared


#: A test that uses one of these is ``slow`` (``make test-fast`` leaves it out) wherever it is: a
#: real night (a minute or more) and a real Dask cluster (seconds to start, campaigns on it).
SLOW_FIXTURES = {"short_night", "dask_cluster"}


@pytest.hookimpl(tryfirst=True)  # before ``-m "not slow"`` deselects
def pytest_collection_modifyitems(config, items):
    """Mark ``slow`` every test using a fixture of ``SLOW_FIXTURES``.

    Keep the tests that share an expensive fixture on one xdist worker (``--dist loadgroup``), so
    it is set up once, not once per worker: every test using a session fixture of this file
    (``short_night``, ``dask_cluster``) or of its module goes to that fixture's group, and the
    tests of a module that share a module-scope fixture go to the module's group (to the session
    fixture's group when any of that module's tests uses one). Tests that share nothing are spread
    one by one. Without xdist the marks change nothing."""
    module_group = {}
    for item in items:
        if SLOW_FIXTURES & set(item.fixturenames):
            item.add_marker(pytest.mark.slow)
    for item in items:
        for scope, name in _shared_fixtures(item):
            if scope != "module":
                module_group.setdefault(item.module.__name__, name)
    for item in items:
        if any(m.name == "xdist_group" for m in item.iter_markers()):
            continue  # a test module chose its group itself
        shared = _shared_fixtures(item)
        if not shared:
            continue
        sessions = [name for scope, name in shared if scope != "module"]
        group = sessions[0] if sessions else module_group.get(item.module.__name__)
        item.add_marker(pytest.mark.xdist_group(group or item.module.__name__))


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
