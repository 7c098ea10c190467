"""Campaigns flying the JSBSim airframe: local pool vs a real Dask cluster row by row, a killed
worker recorded, a resume that recomputes nothing done, Ctrl-C on the command line.

A 2 x 2 stabilizer-runaway grid on the shipped base scenario, shortened to a few seconds of flight
so the file stays within its budget. Budget: ~60 s on 2 cores.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest

from cosim import PROJECT_ROOT
from cosim.campaign.flights import run_campaign
from cosim.campaign.worker import execute_run, make_task, without_execution_columns
from cosim.config.campaign import load_campaign

# Not in `make test-fast` (issue 22): real campaigns on local worker pools.
pytestmark = pytest.mark.slow

BASE = PROJECT_ROOT / "campaigns" / "base" / "stabilizer_runaway.toml"
DURATION_S = 6.0  # long enough for a runaway started at 1-3 s to move the stabilizer
CRASH_AT = {"faults[0].rate_deg_s": 1.0, "faults[0].start_s": 1.0}
#: What building a design imports; a campaign worker flies the design its parent built, without
# these.


def crashing_flight(task):
    """The real run, except that the worker process is SIGKILLed at one point of the grid."""
    if task["values"] == CRASH_AT:
        os.kill(os.getpid(), signal.SIGKILL)
    return execute_run(task)


def flight_noting_design_loads(task):
    """The real run; its row also counts the designs its worker loaded or built itself
    (``assemble.load_design`` calls): none when it flies the design the parent sent. Workers
    fork from the parent, so what modules they hold says nothing of what they did."""
    from cosim.runs import assemble

    loads = []
    real = assemble.load_design
    assemble.load_design = lambda scenario: loads.append(scenario) or real(scenario)
    try:
        row = execute_run(task)
    finally:
        assemble.load_design = real
    row["designs_loaded_in_worker"] = len(loads)
    return row


def small_campaign(tmp_path, keep=False):
    path = tmp_path / "small.toml"
    path.write_text(
        textwrap.dedent(f"""
        name = "small_runaway"
        scenario = "{BASE}"
        keep_time_series = {str(keep).lower()}
        [overrides]
        "scenario.duration_s" = {DURATION_S}
        [parameters]
        "faults[0].rate_deg_s" = [0.5, 1.0]
        "faults[0].start_s" = [1.0, 3.0]
    """),
        encoding="utf-8",
    )
    return path


@pytest.fixture(scope="module")
def local_result(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    campaign = load_campaign(small_campaign(tmp, keep=True))
    return campaign, run_campaign(campaign, tmp / "out", workers=2, progress=False)


def test_local_campaign_rows_hold_parameters_status_and_metrics(local_result):
    campaign, result = local_result
    table = result.table
    assert result.executed == 4 and len(table) == 4
    assert list(table["run_id"]) == [r.run_id for r in campaign.runs]
    for run, (_, row) in zip(campaign.runs, table.iterrows()):
        assert {k: row[k] for k in campaign.keys} == run.values
    assert set(table["status"]) <= {"ok", "diverged", "failed"}
    flown = table[table["status"] != "failed"]
    assert len(flown) >= 1, table[["status", "reason"]]
    assert np.all(np.isfinite(flown["fpa_max_dev_from_nominal_deg"].astype(float)))
    assert (flown["fpa_max_dev_from_nominal_deg"].astype(float) >= 0).all()
    assert table["worker"].str.match(r"^[^:]+:\d+$").all()
    # keep_time_series = true keeps each run's folder with its time series.
    for rid in table["run_id"][table["status"] != "failed"]:
        assert (result.out_dir / "runs" / rid / "timeseries.parquet").is_file()
    text = (result.out_dir / "report.html").read_text()
    assert "data:image/png;base64," in text


def test_dask_cluster_gives_the_same_rows(local_result, dask_cluster, tmp_path):
    campaign, local = local_result
    remote = run_campaign(
        campaign,
        tmp_path / "dask",
        scheduler=dask_cluster.scheduler_address,
        progress=False,
        write_report=False,
    )
    assert remote.executed == 4
    # Same code, same inputs, same JSBSim build: the flights are bit-identical wherever they ran.
    pd.testing.assert_frame_equal(
        without_execution_columns(local.table),
        without_execution_columns(remote.table),
        check_exact=True,
    )


def test_workers_fly_the_design_built_once_in_the_parent(local_result, tmp_path):
    campaign, reference = local_result
    result = run_campaign(
        campaign,
        tmp_path / "out",
        workers=1,
        progress=False,
        write_report=False,
        run_fn=flight_noting_design_loads,
    )
    assert list(result.table["designs_loaded_in_worker"]) == [0] * 4
    rows = without_execution_columns(result.table).drop(columns=["designs_loaded_in_worker"])
    pd.testing.assert_frame_equal(
        rows, without_execution_columns(reference.table), check_exact=True
    )
    # The campaign records the one design its runs flew, as each run's manifest names it.
    kept = json.loads(
        (reference.out_dir / "runs" / campaign.runs[0].run_id / "manifest.json").read_text()
    )
    recorded = json.loads((result.out_dir / "campaign.json").read_text())["designs"]
    assert recorded == [
        {"source": kept["design"]["source"], "hash": kept["design"]["hash"], "gains": "paper"}
    ]
    # A task without a design (as before this was built in the parent) gives the same row.
    alone = execute_run(make_task(campaign, campaign.runs[0], tmp_path / "alone", design=None))
    for key in ("status", "fpa_max_dev_from_nominal_deg", "fpa_rms_error_deg", "scenario_hash"):
        assert alone[key] == reference.table.iloc[0][key]


def test_killed_worker_recorded_then_resume_recomputes_only_the_lost(local_result, tmp_path):
    campaign, reference = local_result
    campaign = load_campaign(small_campaign(tmp_path))  # time series not kept this time
    out = tmp_path / "out"
    first = run_campaign(
        campaign, out, workers=2, progress=False, write_report=False, run_fn=crashing_flight
    )
    assert len(first.table) == 4
    lost = first.table[first.table["worker_lost"]]
    assert len(lost) == 1 and {k: lost.iloc[0][k] for k in CRASH_AT} == CRASH_AT
    assert lost.iloc[0]["status"] == "failed" and "worker lost" in lost.iloc[0]["reason"]
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())

    executed = []
    resumed = run_campaign(
        campaign, out, workers=2, progress=False, write_report=False, on_outcome=executed.append
    )
    assert resumed.skipped == 3 and resumed.executed == 1 and len(executed) == 1
    assert executed[0].task["values"] == CRASH_AT
    # The recomputed run equals the same run of the uninterrupted local campaign.
    pd.testing.assert_frame_equal(
        without_execution_columns(resumed.table),
        without_execution_columns(reference.table),
        check_exact=True,
    )
    assert run_campaign(campaign, out, workers=2, progress=False, write_report=False).executed == 0


def test_ctrl_c_keeps_finished_runs_readable(tmp_path):
    path = small_campaign(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim",
            "campaign",
            str(path),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
        ],
        cwd=PROJECT_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # Wait (up to 120 s: one worker's start-up and first flight on a loaded machine) for a
        # result.
        for _ in range(1200):
            if (out / "results").is_dir() and any((out / "results").glob("*.json")):
                break
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    table = pd.read_parquet(out / "results.parquet")
    if proc.returncode == 130:
        assert 1 <= len(table) < 4 and "interrupted" in stderr
        assert json.loads((out / "campaign.json").read_text())["state"] == "interrupted"
    else:
        assert proc.returncode in (0, 1) and len(table) == 4  # it finished before the signal landed
    assert table["status"].isin(["ok", "diverged", "failed"]).all()


def test_runs_that_cannot_trim_are_recorded_and_not_repeated(tmp_path):
    # 52 and 55 m/s are inside the loader's bounds (>= 50 m/s) and below the 263 t airframe's stall
    # speed: the trim fails (TrimError) in the worker, before any flight, which makes this the cheap
    # way to crash real runs.
    path = tmp_path / "slow.toml"
    path.write_text(
        textwrap.dedent(f"""
        scenario = "{BASE}"
        [overrides]
        "scenario.duration_s" = {DURATION_S}
        "faults[0].start_s" = 1.0
        [parameters]
        "initial.vtas_mps" = [52.0, 55.0]
    """),
        encoding="utf-8",
    )
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "cosim",
        "campaign",
        str(path),
        "--out",
        str(out),
        "--workers",
        "2",
        "--no-progress",
    ]
    first = subprocess.run(command, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=180)
    assert first.returncode == 1, first.stderr  # some runs failed to run
    assert "2 run now, 2 failed" in first.stdout
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["status"]) == ["failed", "failed"] and not table["worker_lost"].any()
    # Per run, the trim failure names the base scenario file and its initial keys.
    named = table["reason"].str.contains(f"{BASE}: initial: cannot trim at", regex=False)
    assert table["reason"].str.startswith("TrimError: ").all() and named.all(), list(
        table["reason"]
    )
    report = (out / "report.html").read_text()
    assert "<h2>Failed runs</h2>" in report and "TrimError" in report
    again = subprocess.run(command, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=180)
    assert again.returncode == 1 and "2 already done, 0 run now" in again.stdout
