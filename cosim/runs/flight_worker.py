"""The setup of a local worker process that flies runs (a campaign's, explain's, a night's):
what it imports once, how many threads its numerical libraries take, where JSBSim's banner goes.
"""

import os

#: Thread pools of numerical libraries, one thread each in a campaign worker: the campaign's
#: parallelism is one process per core, and a second layer of threads would only oversubscribe.
_THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "ARROW_NUM_THREADS",
)


def setup_flight_worker():
    """Initializer of a local flight worker process (runs before numpy is imported there).

    - one thread per numerical library (unless the user set the variable);
    - standard output (file descriptor 1) to the null device: JSBSim prints a start-up banner from
      C++ each time an airframe is built, which would scroll the progress bar away once per run; a
      run's results go to its row and folder, never to stdout. Standard error is left alone;
    - the flight code imported once here (numpy, pyarrow, jsbsim, the scenario models), so a
      worker's first run costs what every other run costs and the pool is ready when it says so.
      Neither pandas (a flight's table is numpy columns, :mod:`cosim.sim.flight_table`) nor
      scipy.linalg (the discretizations come from their disk cache, :mod:`cosim.infra.discretize`;
      a first discretization imports it then) is needed.
      The design code (cvxpy, python-control) is not needed: the parent builds each design once
      and sends it with the runs (:func:`cosim.campaign.worker.designs_for`).
    """
    for name in _THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    from cosim.runs.assemble import import_flight_code

    import_flight_code()
