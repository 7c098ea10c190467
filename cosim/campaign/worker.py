"""One campaign run, executed in a worker process (local pool or Dask worker).

The task is a plain dict, so it pickles anywhere; the worker builds its own scenario and airframe
(JSBSim's ``FGFDMExec`` cannot be pickled) and returns one result row, also a plain dict.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

from cosim.infra.outcomes import RunStatus
from cosim.infra.parallel import worker_id

#: Row columns every result has, besides the varied parameters and the metrics.
BASE_COLUMNS = ("run_id", "status", "reason", "worker_lost")
#: Columns that say how a run was executed rather than what it computed (differ between executors).
EXECUTION_COLUMNS = ("wall_s", "cpu_s", "worker")


def without_execution_columns(table):
    """A results table without the columns that may differ between executors (timing, worker)."""
    return table.drop(columns=list(EXECUTION_COLUMNS)).reset_index(drop=True)


def make_task(campaign, run, out_dir, design=None):
    """The picklable task for one run of ``campaign`` (a spec.Campaign) writing under ``out_dir``.

    ``design`` is the run's design as :func:`cosim.runs.assemble.load_design` returns it, built once
    in the parent for every run that flies it (see :func:`designs_for`); None lets the worker load
    it.
    """
    return {
        "run_id": run.run_id,
        "values": dict(run.values),
        "scenario": str(campaign.scenario_path),
        "overrides": dict(campaign.overrides),
        "run_dir": str(Path(out_dir).resolve() / "runs" / run.run_id),
        "keep_time_series": campaign.keep_time_series,
        "campaign_hash": campaign.campaign_hash,
        "design": design,
    }


def designs_for(campaign, runs):
    """``run_id -> design`` (the :class:`~cosim.runs.assemble.Design` of
    :func:`cosim.runs.assemble.load_design`) for ``runs``, each distinct design built once.

    Workers then need neither the design code nor its imports (cvxpy, python-control: ~1 s per
    worker process). A run whose scenario or design cannot be loaded here gets None, and its worker
    fails it with the reason, as it would have anyway.
    """
    from cosim.config.scenario import load_scenario
    from cosim.runs.assemble import design_key, load_design

    built, out = {}, {}
    for run in runs:
        try:
            scenario = load_scenario(campaign.scenario_path, {**campaign.overrides, **run.values})
            key = design_key(scenario)
            if key not in built:
                built[key] = load_design(scenario)
            out[run.run_id] = built[key]
        except Exception:  # the worker meets the same error and records it in the run's row
            out[run.run_id] = None
    return out


def execute_run(task):
    """Fly one run; return its row. Never raises for a failing run: the failure is in the row.

    Returns
    -------
    dict
        ``run_id``, each varied value under its scenario key, ``status`` and ``reason`` (from the
        run, or ``RunStatus.FAILED`` and the exception when the run could not be flown; plain text),
        ``worker_lost`` (False here), ``scenario_hash`` (the run's scenario as parsed, defaults
        included), every metric flattened (:func:`metrics_columns`), ``wall_s`` (wall-clock seconds
        of this run in this worker) and ``worker`` (``hostname:pid``).
    """
    started, cpu_started = time.perf_counter(), time.process_time()
    row = base_row(task)
    run_dir = Path(task["run_dir"])
    try:
        from cosim.config.scenario import load_scenario
        from cosim.runs.runner import fly_and_score, run_scenario, worker_twins

        scenario = load_scenario(task["scenario"], {**task["overrides"], **task["values"]})
        row["scenario_hash"] = scenario.hash
        if run_dir.exists():
            shutil.rmtree(run_dir)  # a leftover of an interrupted attempt
        design, twins = task.get("design"), worker_twins()
        if task["keep_time_series"]:  # the campaign has its own bar: none per run
            result = run_scenario(
                scenario, run_dir, progress=False, write_report=False, design=design, twins=twins
            )
            status, reason, metrics = result.status, result.reason, result.metrics
        else:  # only the row is kept: no run folder to write and delete
            flown, metrics = fly_and_score(scenario, progress=False, design=design, twins=twins)
            status, reason = flown.outcome.status, flown.outcome.reason
        row["status"] = str(status)
        row["reason"] = "" if reason is None else str(reason)
        metrics = {k: v for k, v in (metrics or {}).items() if k not in ("status", "reason")}
        row.update(metrics_columns(metrics))  # status and reason are the run's, already in the row
    except Exception as exc:  # a crashed run is a recorded result; the campaign goes on
        row["status"] = RunStatus.FAILED.value
        row["reason"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - started
    row["cpu_s"] = time.process_time() - cpu_started
    row["worker"] = worker_id()
    return row


def base_row(task):
    """The columns a row has before its run: the id and the varied values."""
    return {
        "run_id": task["run_id"],
        # a list-valued key's value as JSON text, so it fits a parquet column and groups
        **{k: json.dumps(v) if isinstance(v, list) else v for k, v in task["values"].items()},
        "status": "",
        "reason": "",
        "worker_lost": False,
    }


def failure_row(task, reason, worker="", wall_s=math.nan, worker_lost=False):
    """The row of a run that produced no result of its own (worker lost, task not executable)."""
    row = base_row(task)
    row.update(
        status=RunStatus.FAILED.value,
        reason=reason,
        worker_lost=bool(worker_lost),
        wall_s=float(wall_s),
        cpu_s=math.nan,
        worker=worker,
    )
    return row


def metrics_columns(metrics, prefix=""):
    """Nested metrics (as in ``metrics.json``) -> flat ``{dotted.name: scalar}``, every value kept:
    the metric columns of a campaign's ``results.parquet`` (the nightly's trend keeps the numbers
    only: :func:`cosim.nightly.history.numeric_metrics`).

    The ``thresholds`` table becomes ``threshold.<name>.<field>`` (e.g.
    ``threshold.fpa_rmse_deg.pass``); lists and other non-scalars become JSON text so every value
    fits a parquet column.
    """
    flat = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if not prefix and key == "thresholds":
            name = "threshold"
        if isinstance(value, dict):
            flat.update(metrics_columns(value, name + "."))
        elif value is None or isinstance(value, (bool, int, float, str)):
            flat[name] = value
        elif hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
            flat[name] = value.item()  # a numpy scalar
        else:
            flat[name] = json.dumps(value, default=str)
    return flat
