"""Where tasks execute: a local process pool, or a Dask distributed cluster (campaign runs,
explain's rungs, the night's scenarios, the validity sweep's points).

Both stream :class:`cosim.infra.parallel.TaskOutcome` objects in completion order, and both report a
run whose worker died as ``ok=False, lost_worker=True`` with a reason naming the loss. They differ
in who decides that a loss is final:

- Local pool: the run on a dying worker process is recorded at once (locally a death is almost
  always the run's own doing: a segfault, ``os._exit``, the out-of-memory killer). Other runs go on.
- Dask: the scheduler re-runs a task whose worker died on another worker, up to its
  ``distributed.scheduler.allowed-failures`` (default 3); past that the task errs with
  ``KilledWorker``, which is recorded as the loss. Start the scheduler with
  ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0`` to record a loss at the first death, as
  locally.

Processes: the local pool's workers die with their parent, even on ``kill -9`` (see
:mod:`cosim.infra.parallel`). With ``--scheduler`` no cluster of its own is started, only a client:
when the parent ends, the scheduler drops the client and forgets its tasks; a task already executing
on a Dask worker thread cannot be interrupted and runs to its end, its result dropped.
"""

from __future__ import annotations

import math
import uuid
from concurrent.futures import CancelledError

from cosim.infra.errors import InputError
from cosim.infra.parallel import TaskOutcome, WorkerPool, pool_size


class LocalExecutor:
    """``workers`` worker processes on this machine (default: one per core), each set up by
    ``initializer()`` when it starts (e.g. :func:`cosim.runs.flight_worker.setup_flight_worker`)."""

    def __init__(self, workers=None, initializer=None):
        self.workers = pool_size(workers)
        self.initializer = initializer
        self._pool = None

    def describe(self):
        return {"kind": "local", "workers": self.workers}

    def start(self, n_tasks):
        """Start the worker processes for ``n_tasks`` runs now; :meth:`map` then uses them."""
        if self._pool is None:
            self._pool = WorkerPool(pool_size(self.workers, n_tasks), initializer=self.initializer)

    def map(self, fn, tasks):
        self.start(len(tasks) if hasattr(tasks, "__len__") else None)
        pool, self._pool = self._pool, None
        yield from pool.map(fn, tasks)

    def close(self):
        if self._pool is not None:  # started, never mapped (the tasks could not be made)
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
        _refuse_if_nothing_listens(address)
        try:
            self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(
                "--scheduler", address, f"cannot connect to a Dask scheduler: {exc}"
            ) from None

    def describe(self):
        info = self.client.scheduler_info()
        return {"kind": "dask", "scheduler": self.address, "workers": len(info.get("workers", {}))}

    def start(self, n_tasks):
        """Nothing to start: the cluster's workers are running already."""

    def map(self, fn, tasks):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        tasks = list(tasks)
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
                    outcome = TaskOutcome(
                        index,
                        task,
                        False,
                        None,
                        f"worker lost: {exc}",
                        None,
                        True,
                        _last_worker(exc),
                        math.nan,
                    )
                except (
                    Exception,
                    CancelledError,
                ) as exc:  # the task itself raised, or was cancelled
                    outcome = TaskOutcome(
                        index, task, False, None, f"{type(exc).__name__}: {exc}", wall_s=math.nan
                    )
                future.release()
                yield outcome
        finally:
            if index_of:
                self.client.cancel(list(index_of))

    def close(self):
        self.client.close()


#: How long a TCP connection to the scheduler's port may take before it counts as no answer (s).
PROBE_TIMEOUT_S = 5.0


def _refuse_if_nothing_listens(address):
    """Refuse a ``tcp://`` address at once when its port refuses connections (a typo, a cluster
    not started): Dask's client retries a refused connection for its whole timeout (30 s), which
    tolerates a scheduler still starting but makes a wrong address a half-minute wait. A port that
    accepts, or another scheme, is left to the client."""
    import socket

    from distributed.comm import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        return  # the client names what is wrong with it
    try:
        socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S).close()
    except ConnectionRefusedError:
        raise InputError(
            "--scheduler",
            address,
            f"cannot connect to a Dask scheduler: nothing listens at {host}:{port}",
        ) from None
    except OSError:
        return  # unreachable for now, or slow: the client waits its timeout and says so


def _last_worker(exc):
    worker = getattr(exc, "last_worker", None)
    return str(getattr(worker, "address", worker or ""))


def make_executor(workers=None, scheduler=None, initializer=None):
    """The Dask executor when ``scheduler`` gives an address, else the local pool of ``workers``
    processes set up by ``initializer`` (a Dask worker is the cluster's: it sets itself up)."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers, initializer=initializer)


def map_tasks(fn, tasks, workers=None, scheduler=None, initializer=None):
    """Run ``fn(task)`` for every task on the local pool (``tasks`` consumed lazily, at most
    ``workers`` in flight) or the Dask cluster at ``scheduler``; yield
    :class:`~cosim.infra.parallel.TaskOutcome` objects in completion order.

    The one parallel API of the harness: campaigns, explain's ladder, the nightly and the validity
    sweep all map their tasks through it. Closing the generator early kills the local workers (or
    cancels the cluster's outstanding tasks).
    """
    executor = make_executor(workers, scheduler, initializer)
    try:
        yield from executor.map(fn, tasks)
    finally:
        executor.close()
