"""Run a campaign: skip what is done, execute the rest, keep results readable at every moment."""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from cosim.campaign.store import ResultStore
from cosim.campaign.worker import designs_for, execute_run, failure_row, make_task
from cosim.infra.errors import InputError
from cosim.infra.executors import make_executor
from cosim.infra.outcomes import RunStatus
from cosim.infra.outputs import (
    MARKER_KEY,
    check_output_dir,
    check_output_file,
    is_output,
    write_json_atomic,
)
from cosim.infra.provenance import hash_object, stamp
from cosim.runs.flight_worker import setup_flight_worker

#: results.parquet is rewritten at most this often while runs complete (and always at the end).
MERGE_INTERVAL_S = 2.0


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign call did.

    ``total`` runs in the campaign, ``skipped`` already done before this call, ``executed`` run by
    this call, ``failed`` rows with status ``RunStatus.FAILED`` in the final table (from this call
    or earlier); ``table`` is the merged results (pandas DataFrame), ``out_dir`` the campaign
    folder.
    """

    out_dir: Path
    total: int
    skipped: int
    executed: int
    failed: int
    table: object


def check_campaign_outputs(campaign, out_dir, force=False):
    """Refuse, before anything is written, a campaign folder the harness may not write.

    ``out_dir`` must be missing, empty or a campaign folder of the harness (``force``: any folder;
    see :func:`cosim.infra.outputs.check_output_dir`). A run's folder ``runs/<run_id>`` is replaced
    by its worker, so one that exists must be a run folder of the harness, ``force`` or not.
    """
    out_dir = Path(out_dir)
    check_output_dir(out_dir, "campaign", force=force)
    for name in ("campaign.json", "results.parquet", "report.html"):
        check_output_file(out_dir / name)
    runs = out_dir / "runs"
    if runs.is_dir():
        for run in campaign.runs:
            run_dir = runs / run.run_id
            if run_dir.exists() and not is_output(run_dir, "run"):
                raise InputError(
                    run_dir,
                    "--out",
                    "is not a run folder of the harness, and this campaign "
                    "would replace it; nothing written",
                )


def run_campaign(
    campaign,
    out_dir,
    workers=None,
    scheduler=None,
    progress=True,
    write_report=True,
    run_fn=execute_run,
    on_outcome=None,
    force=False,
):
    """Execute every run of ``campaign`` not already done in ``out_dir``.

    Parameters
    ----------
    campaign : cosim.config.campaign.Campaign
        From :func:`cosim.config.campaign.load_campaign` (already validated).
    out_dir : str or Path
        The campaign folder; rerunning into the same folder resumes.
    workers : int, optional
        Local worker processes (default: one per core). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler; the runs go to its workers.
    progress : bool
        Show a tqdm bar (runs done, failed, time left).
    write_report : bool
        Write ``report.html`` when every run has a result.
    run_fn : callable
        The picklable function run per task (default :func:`cosim.campaign.worker.execute_run`).
    on_outcome : callable, optional
        Called with each :class:`cosim.infra.parallel.TaskOutcome` in the parent, after its row is
        stored.
    force : bool
        Write into an ``out_dir`` that is not a campaign folder of the harness, keeping every other
        file in it (see :func:`check_campaign_outputs`).

    Returns
    -------
    CampaignResult
    """
    out_dir = Path(out_dir)
    check_campaign_outputs(campaign, out_dir, force=force)
    store = ResultStore(out_dir, campaign.campaign_hash)
    order = [run.run_id for run in campaign.runs]
    done = _still_current(campaign, store)
    pending = [run for run in campaign.runs if run.run_id not in done]
    _check_controllers(campaign, pending)
    # Connect before writing anything, so a bad scheduler address leaves no folder behind.
    executor = (
        make_executor(workers, scheduler, initializer=setup_flight_worker) if pending else None
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = {
        MARKER_KEY: {"kind": "campaign"},
        "campaign": campaign.as_dict(),
        "provenance": stamp(),
        "started_utc": _now(),
        "state": "running",
        "runs_total": len(order),
        "runs_skipped": len(order) - len(pending),
    }
    tally = _Tally()
    state = "interrupted"
    bar = _progress_bar(progress, len(pending), campaign.name)
    try:
        if executor is not None:
            _execute(
                campaign,
                pending,
                executor,
                run_fn,
                out_dir,
                store,
                manifest,
                bar,
                on_outcome,
                tally,
            )
        state = "complete"
    finally:
        if bar is not None:
            bar.close()
        if executor is not None:
            executor.close()
        table = store.merge(order)  # also on an interrupt: every finished run is in the file
        manifest.update(
            state=state,
            finished_utc=_now(),
            runs_executed=tally.executed,
            runs_with_result=len(table),
        )
        write_json_atomic(out_dir / "campaign.json", manifest)
    failed = int((table["status"] == RunStatus.FAILED.value).sum()) if len(table) else 0
    if write_report and len(table) == len(order):
        from cosim.report.campaign_report import write_campaign_report

        write_campaign_report(
            out_dir / "report.html",
            table,
            campaign.as_dict() | {"keys": list(campaign.keys)},
            manifest,
        )
    return CampaignResult(
        out_dir, len(order), len(order) - len(pending), tally.executed, failed, table
    )


@dataclass
class _Tally:
    """Runs executed by this call so far, and how many of them failed (the bar and the manifest)."""

    executed: int = 0
    failed: int = 0


def _execute(campaign, pending, executor, run_fn, out_dir, store, manifest, bar, on_outcome, tally):
    """Build the designs, send the ``pending`` runs to ``executor`` and store each row as it comes.

    ``campaign.json`` is written first (with the executor); results.parquet is merged at most every
    ``MERGE_INTERVAL_S``. Counts into ``tally``, which stays right when an interrupt ends this
    early.
    """
    order = [run.run_id for run in campaign.runs]
    manifest["executor"] = executor.describe()
    write_json_atomic(out_dir / "campaign.json", manifest)
    executor.start(len(pending))  # the workers start while the designs are built here
    designs = designs_for(campaign, pending)
    manifest["designs"] = _design_provenance(designs.values())
    todo = [make_task(campaign, run, out_dir, designs[run.run_id]) for run in pending]
    last_merge = time.monotonic()
    stream = executor.map(run_fn, todo)
    try:
        for outcome in stream:
            row = (
                outcome.value
                if outcome.ok
                else failure_row(
                    outcome.task, outcome.error, outcome.worker, outcome.wall_s, outcome.lost_worker
                )
            )
            store.record(row)
            tally.executed += 1
            tally.failed += row["status"] == RunStatus.FAILED
            if bar is not None:
                bar.set_postfix(done=tally.executed, failed=tally.failed, refresh=False)
                bar.update(1)
            if on_outcome is not None:
                on_outcome(outcome)
            if time.monotonic() - last_merge >= MERGE_INTERVAL_S:
                store.merge(order)
                last_merge = time.monotonic()
    finally:
        stream.close()  # stops the workers now on an interrupt, not when the traceback is freed


def _check_controllers(campaign, runs):
    """A user's class or an FMU loaded and checked once per distinct ``[controller]`` of the runs
    (:func:`cosim.controllers.kinds.prepare_controller`), before anything is written: a controller
    that cannot fly is bad input for the whole campaign, not a failure of each run. The paper's law
    and the state-space kind are checked at load."""
    from cosim.config.scenario import load_scenario
    from cosim.controllers.kinds import prepare_controller

    seen = set()
    for run in runs:
        scenario = load_scenario(campaign.scenario_path, {**campaign.overrides, **run.values})
        spec = scenario.controller
        if spec.kind not in ("python", "fmu"):
            if "controller.kind" not in run.values:
                return  # every run flies this kind
            continue
        if spec not in seen:
            seen.add(spec)
            prepare_controller(spec, None, scenario.timing.controller_rate_hz, scenario.source)


def _design_provenance(designs):
    """Each distinct design the runs fly: where it came from and the hash of its JSON form (as in
    each run's manifest)."""
    seen = {}
    for design in designs:
        if design is not None:
            _, as_json, source = design
            seen.setdefault(
                source,
                {"source": source, "hash": hash_object(as_json), "gains": as_json.get("gains")},
            )
    return list(seen.values())


def _still_current(campaign, store):
    """The recorded rows that still hold: same campaign hash (the store checks) and, for a row that
    carries one, the same hash of its run's scenario as parsed now. The second check catches what
    the base file's text does not show, such as a changed scenario default; it loads each recorded
    run's
    scenario once (about a millisecond each). Stale rows are dropped from the results."""
    from cosim.config.scenario import load_scenario

    current, done = {}, store.done()
    for run in campaign.runs:
        row = done.get(run.run_id)
        if row is None:
            continue
        recorded = row.get("scenario_hash")
        if recorded:  # a run that never got as far as its scenario has no hash: nothing to compare
            scenario = load_scenario(campaign.scenario_path, {**campaign.overrides, **run.values})
            if scenario.hash != recorded:
                store.forget(run.run_id)
                continue
        current[run.run_id] = row
    return current


def _progress_bar(enabled, total, name):
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=name, unit="run", dynamic_ncols=True)


def _now():
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
