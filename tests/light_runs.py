"""The light run functions of tests/test_campaign_machinery.py (no tests of its own).

A campaign worker imports the module of the run function it is sent; this one imports only what the
functions need: 0.7-1.7 s, against 2.9-4.9 s for the test module with pandas and pytest, which every
spawned worker imported before (three timings each of a fresh interpreter's import, on this 2-core
machine at load 3-4).
"""

import os
import signal

from cosim.campaign.worker import base_row
from cosim.config.scenario import load_scenario
from cosim.infra.parallel import worker_id

#: The grid point at which :func:`light_run_crashing` kills its worker.
CRASH_AT = {"faults[0].rate_deg_s": 0.5, "faults[0].start_s": 5.0}


def light_run(task):
    """A deterministic row from the varied values (a stand-in for the flight, for these tests
    only)."""
    v = task["values"]
    dev = v["faults[0].rate_deg_s"] * v["faults[0].start_s"] / 10.0
    scenario = load_scenario(task["scenario"], {**task["overrides"], **v})
    return {
        **base_row(task),
        "status": "ok",
        "scenario_hash": scenario.hash,
        "fpa_max_dev_from_nominal_deg": dev,
        "threshold.fpa_max_dev_from_nominal_deg.pass": dev <= 1.0,
        "wall_s": 0.0,
        "cpu_s": 0.0,
        "worker": worker_id(),
    }


def light_run_crashing(task):
    """As light_run, but the worker process is SIGKILLed at one point of the grid."""
    if task["values"] == CRASH_AT:
        os.kill(os.getpid(), signal.SIGKILL)
    return light_run(task)
