"""Campaign machinery on the local pool and a real Dask cluster, with a light run function.

These tests exercise what the campaign does around a run (task shipping, result rows, the store,
resume, worker loss, interrupt) with a cheap deterministic function in place of the flight
(tests/light_runs.py), so that each path is cheap to cover; tests/test_campaign_flight.py does the
same with the JSBSim airframe.

Budget: ~20 s (two spawned local workers per campaign; one Dask LocalCluster on loopback).
"""

import json
import shutil

import pandas as pd
import pytest
from light_runs import CRASH_AT, light_run, light_run_crashing

from cosim import PROJECT_ROOT
from cosim.campaign.flights import run_campaign
from cosim.campaign.worker import without_execution_columns
from cosim.config.campaign import load_campaign

# Not in `make test-fast` (issue 22): real campaigns, locally and on a Dask cluster.
pytestmark = pytest.mark.slow

CAMPAIGN = PROJECT_ROOT / "campaigns" / "runaway_envelope.toml"


@pytest.fixture(scope="module")
def campaign():
    return load_campaign(CAMPAIGN)


@pytest.fixture(scope="module")
def local_light(campaign, tmp_path_factory):
    """The shipped campaign run once on the local pool (two workers, light runs, with its report),
    for
    the tests that only read it or copy its folder."""
    return run_campaign(
        campaign,
        tmp_path_factory.mktemp("local_light") / "c",
        workers=2,
        progress=False,
        run_fn=light_run,
    )


def test_local_and_dask_give_identical_rows(campaign, local_light, dask_cluster, tmp_path):
    local = local_light
    remote = run_campaign(
        campaign,
        tmp_path / "dask",
        scheduler=dask_cluster.scheduler_address,
        progress=False,
        write_report=False,
        run_fn=light_run,
    )
    assert local.executed == remote.executed == len(campaign.runs) == 16
    pd.testing.assert_frame_equal(
        without_execution_columns(local.table), without_execution_columns(remote.table)
    )
    on_disk = pd.read_parquet(tmp_path / "dask" / "results.parquet")
    pd.testing.assert_frame_equal(
        without_execution_columns(on_disk), without_execution_columns(remote.table)
    )
    assert list(local.table["run_id"]) == [r.run_id for r in campaign.runs]
    assert set(campaign.keys) <= set(local.table.columns)
    assert local.table["worker"].nunique() <= 2 and remote.table["worker"].nunique() <= 2


@pytest.mark.parametrize("where", ["local", "dask"])
def test_killed_worker_is_recorded_and_resume_runs_only_that(
    campaign, dask_cluster, tmp_path, where
):
    scheduler = dask_cluster.scheduler_address if where == "dask" else None
    out = tmp_path / where
    seen = []
    first = run_campaign(
        campaign,
        out,
        workers=2,
        scheduler=scheduler,
        progress=False,
        write_report=False,
        run_fn=light_run_crashing,
        on_outcome=seen.append,
    )
    assert first.executed == 16 and len(first.table) == 16, [
        (o.task["run_id"], o.ok, o.error) for o in seen
    ]
    lost = first.table[first.table["worker_lost"]]
    crashed = lost[(lost[list(CRASH_AT)] == pd.Series(CRASH_AT)).all(axis=1)]
    assert len(crashed) == 1 and first.failed == len(lost)
    assert (lost["status"] == "failed").all() and lost["reason"].str.contains("worker lost").all()
    if where == "local":
        assert len(lost) == 1  # the local pool loses only the task of the dead process
    else:
        # Dask may count a task queued on the dying worker as lost with it; at most one per worker
        # thread.
        assert len(lost) <= 2
    assert (first.table[~first.table["worker_lost"]]["status"] == "ok").all()

    again = run_campaign(
        campaign,
        out,
        workers=2,
        scheduler=scheduler,
        progress=False,
        write_report=False,
        run_fn=light_run,
    )
    assert again.skipped == 16 - len(lost) and again.executed == len(lost) and again.failed == 0
    assert (again.table["status"] == "ok").all()
    third = run_campaign(
        campaign, out, workers=2, progress=False, write_report=False, run_fn=light_run
    )
    assert third.executed == 0 and third.skipped == 16


@pytest.mark.parametrize("where", ["local", "dask"])
def test_interrupt_leaves_finished_results_readable(campaign, dask_cluster, tmp_path, where):
    scheduler = dask_cluster.scheduler_address if where == "dask" else None
    seen = []

    def stop_after_three(outcome):
        seen.append(outcome)
        if len(seen) == 3:
            raise KeyboardInterrupt

    out = tmp_path / "c"
    with pytest.raises(KeyboardInterrupt):
        run_campaign(
            campaign,
            out,
            workers=2,
            scheduler=scheduler,
            progress=False,
            write_report=False,
            run_fn=light_run,
            on_outcome=stop_after_three,
        )
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 3 and (table["status"] == "ok").all()
    assert json.loads((out / "campaign.json").read_text())["state"] == "interrupted"
    resumed = run_campaign(
        campaign,
        out,
        workers=2,
        scheduler=scheduler,
        progress=False,
        write_report=False,
        run_fn=light_run,
    )
    assert resumed.skipped == 3 and resumed.executed == 13 and len(resumed.table) == 16
    assert json.loads((out / "campaign.json").read_text())["state"] == "complete"


def test_report_is_self_contained(local_light):
    result = local_light
    text = (result.out_dir / "report.html").read_text()
    assert text.count("data:image/png;base64,") == 2  # metric map and verdict map
    assert "src='http" not in text and 'src="http' not in text
    assert len(result.table) == 16


def test_unreachable_scheduler_is_bad_input():
    from cosim.infra.errors import InputError
    from cosim.infra.executors import DaskExecutor

    # Port 9 (discard) on loopback has no scheduler; 1 s is plenty to be refused there.
    with pytest.raises(InputError) as info:
        DaskExecutor("tcp://127.0.0.1:9", timeout_s=1.0)
    assert info.value.source == "--scheduler" and "cannot connect" in info.value.reason


def test_a_run_whose_scenario_parses_differently_now_is_recomputed(campaign, local_light, tmp_path):
    # The campaign hash follows the base file's text; a changed scenario default (code, not text)
    # shows only in the per-run scenario hash. Make one recorded hash stale, as such a change would.
    out = tmp_path / "c"
    shutil.copytree(local_light.out_dir, out)  # a finished campaign folder, as the harness wrote it
    victim = local_light.table["run_id"].iloc[5]
    path = out / "results" / f"{victim}.json"
    row = json.loads(path.read_text())
    row["scenario_hash"] = "0" * 64
    path.write_text(json.dumps(row))
    executed = []
    again = run_campaign(
        campaign,
        out,
        workers=2,
        progress=False,
        write_report=False,
        run_fn=light_run,
        on_outcome=executed.append,
    )
    assert again.executed == 1 and executed[0].task["run_id"] == victim
    assert again.table.set_index("run_id").loc[victim, "scenario_hash"] != "0" * 64
