"""Where campaign runs execute: a local spawn process pool, or a Dask distributed cluster.

Both stream :class:`cosim.infra.parallel.TaskOutcome` objects in completion order, and both report a run
whose worker died as ``ok=False, lost_worker=True`` with a reason naming the loss. They differ in who
decides that a loss is final:

- Local pool: the run on a dying worker process is recorded at once (locally a death is almost always
  the run's own doing: a segfault, ``os._exit``, the out-of-memory killer). Other runs go on.
- Dask: the scheduler re-runs a task whose worker died on another worker, up to its
  ``distributed.scheduler.allowed-failures`` (default 3); past that the task errs with ``KilledWorker``,
  which is recorded as the loss. Start the scheduler with
  ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0`` to record a loss at the first death, as locally.

Either way a rerun of the campaign into the same folder runs lost runs again.

Processes: the local pool's workers die with the campaign, even on ``kill -9`` (see
:mod:`cosim.infra.parallel`). With ``--scheduler`` the campaign starts no cluster of its own, only a client:
when the campaign ends, however, the scheduler drops the client and forgets its tasks; a run already
executing on a Dask worker thread cannot be interrupted and flies to its end, its result dropped.
"""

from __future__ import annotations

import math
import os
import uuid
from concurrent.futures import CancelledError

from cosim.infra.errors import InputError
from cosim.infra.parallel import TaskOutcome, WorkerPool, pool_size


class LocalExecutor:
    """``workers`` spawned worker processes on this machine (default: one per core)."""

    def __init__(self, workers=None):
        self.workers = pool_size(workers)
        self._pool = None

    def describe(self):
        return {"kind": "local", "workers": self.workers}

    def start(self, n_tasks):
        """Start the worker processes for ``n_tasks`` runs now; :meth:`map` then uses them."""
        if self._pool is None:
            self._pool = WorkerPool(pool_size(self.workers, n_tasks), initializer=setup_local_worker)

    def map(self, fn, tasks):
        self.start(len(tasks))
        pool, self._pool = self._pool, None
        yield from pool.map(fn, tasks)

    def close(self):
        if self._pool is not None:   # started, never mapped (the tasks could not be made)
            self._pool.kill()
            self._pool = None


class DaskExecutor:
    """Tasks submitted to a running Dask scheduler at ``address`` (``tcp://host:port``).

    Each run is one ``client.submit(fn, task, pure=False)``; results are taken ``as_completed``.
    On an interrupt the outstanding tasks are cancelled.
    """

    def __init__(self, address, timeout_s=30.0):
        from distributed import Client

        self.address = address
        try:
            self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError("--scheduler", address, f"cannot connect to a Dask scheduler: {exc}") from None

    def describe(self):
        info = self.client.scheduler_info()
        return {"kind": "dask", "scheduler": self.address, "workers": len(info.get("workers", {}))}

    def start(self, n_tasks):
        """Nothing to start: the cluster's workers are running already."""

    def map(self, fn, tasks):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        batch = uuid.uuid4().hex[:8]
        index_of = {}
        for index, task in enumerate(tasks):
            name = task.get("run_id", index) if isinstance(task, dict) else index
            future = self.client.submit(fn, task, pure=False, key=f"cosim-run-{name}-{batch}")
            index_of[future] = index
        try:
            for future in as_completed(list(index_of)):
                index = index_of.pop(future)
                task = tasks[index]
                # result() also covers a future that finished, lost its data with a dying worker and
                # is being recomputed (status "lost"): it blocks until the recomputation ends.
                try:
                    outcome = TaskOutcome(index, task, True, future.result())
                except KilledWorker as exc:
                    outcome = TaskOutcome(index, task, False, None, f"worker lost: {exc}", None, True,
                                          _last_worker(exc), math.nan)
                except (Exception, CancelledError) as exc:   # the task itself raised, or was cancelled
                    outcome = TaskOutcome(index, task, False, None, f"{type(exc).__name__}: {exc}",
                                          wall_s=math.nan)
                future.release()
                yield outcome
        finally:
            if index_of:
                self.client.cancel(list(index_of))

    def close(self):
        self.client.close()


#: Thread pools of numerical libraries, one thread each in a campaign worker: the campaign's
#: parallelism is one process per core, and a second layer of threads would only oversubscribe.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "ARROW_NUM_THREADS")


def setup_local_worker():
    """Initializer of a local campaign worker process (runs before numpy is imported there).

    - one thread per numerical library (unless the user set the variable);
    - standard output (file descriptor 1) to the null device: JSBSim prints a start-up banner from
      C++ each time an airframe is built, which would scroll the progress bar away once per run; a
      run's results go to its row and folder, never to stdout. Standard error is left alone;
    - the flight code imported once here (numpy, scipy, pandas, pyarrow, jsbsim: ~0.9 s), so a
      worker's first run costs what every other run costs and the pool is ready when it says so.
      The design code (cvxpy, python-control) is not needed: the parent builds each design once
      and sends it with the runs (:func:`cosim.campaign.worker.designs_for`).
    """
    for name in _THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    import pandas  # noqa: F401 - the flight's table; imported at a run's first table otherwise
    import scipy.signal  # noqa: F401 - the lock-step replay's lfilter, imported at a run's first replay
    import cosim.design.artifact  # noqa: F401
    import cosim.sim.faults  # noqa: F401
    import cosim.analysis.metrics  # noqa: F401
    import cosim.plants.jsbsim_plant  # noqa: F401
    import cosim.sim.references  # noqa: F401
    import cosim.runs.runner  # noqa: F401
    import cosim.config.scenario  # noqa: F401


def _last_worker(exc):
    worker = getattr(exc, "last_worker", None)
    return str(getattr(worker, "address", worker or ""))


def make_executor(workers=None, scheduler=None):
    """The Dask executor when ``scheduler`` gives an address, else the local pool."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)
