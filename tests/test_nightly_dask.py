"""``cosim nightly --scheduler``: a night flown on a real Dask cluster (loopback LocalCluster, two
worker processes) judges, records and writes what the same night flown on the local pool does, with
every time series bit for bit the same."""

import json
from pathlib import Path

import pandas as pd
from test_nightly_helpers import BROKEN, GENEROUS, cosim, summary, write_scenario

#: What a night's summary entry says of a scenario that does not depend on where it flew (the run
#: folder's path and the report's are relative to the night's folder, so equal too).
VERDICT_KEYS = ("status", "reasons", "run_status", "run_reason", "scenario_hash", "metrics")


def _night(scen, out, history, *where):
    proc = cosim(
        "nightly",
        scen,
        "--out",
        out,
        "--history",
        history,
        "--baseline-root",
        out.parent / "no_baselines",
        *where,
    )
    return proc


def test_a_night_on_dask_equals_the_night_on_the_local_pool(tmp_path, dask_cluster):
    scen = tmp_path / "scenarios"
    write_scenario(scen, "clean", GENEROUS)
    write_scenario(scen, "broken", BROKEN)
    write_scenario(
        scen,
        "runaway",
        GENEROUS,
        faults='\n[[faults]]\nkind = "runaway"\nsurface = "stabilizer"\nstart_s = 2.0\n'
        'rate_deg_s = 0.5\nstop = "max"\n',
    )
    local = _night(scen, tmp_path / "local", tmp_path / "local.sqlite", "--workers", "2")
    dask = _night(
        scen,
        tmp_path / "dask",
        tmp_path / "dask.sqlite",
        "--scheduler",
        dask_cluster.scheduler_address,
    )
    # broken fails its threshold: exit status 1 for both, the same summary line
    assert local.returncode == dask.returncode == 1, (local.stderr[-2000:], dask.stderr[-2000:])
    (local_summary, local_by_name), (dask_summary, dask_by_name) = (
        summary(tmp_path / "local"),
        summary(tmp_path / "dask"),
    )
    assert set(local_by_name) == set(dask_by_name) == {"clean", "broken", "runaway"}
    assert local_summary["counts"] == dask_summary["counts"]
    assert local_by_name["broken"]["status"] != local_by_name["clean"]["status"]
    for name, entry in local_by_name.items():
        for key in VERDICT_KEYS:
            assert entry[key] == dask_by_name[name][key], (name, key)
        local_run = tmp_path / "local" / entry["run_dir"]
        dask_run = tmp_path / "dask" / dask_by_name[name]["run_dir"]
        pd.testing.assert_frame_equal(
            pd.read_parquet(local_run / "timeseries.parquet"),
            pd.read_parquet(dask_run / "timeseries.parquet"),
            check_exact=True,
        )
        assert json.loads((local_run / "metrics.json").read_text()) == json.loads(
            (dask_run / "metrics.json").read_text()
        )


def test_a_bad_scheduler_address_is_one_line_and_writes_nothing(tmp_path):
    scen = tmp_path / "scenarios"
    write_scenario(scen, "clean", GENEROUS)
    out = tmp_path / "night"
    proc = _night(scen, out, tmp_path / "h.sqlite", "--scheduler", "tcp://127.0.0.1:9")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0] and "Dask scheduler" in lines[0]
    assert not out.exists() and not Path(tmp_path / "h.sqlite").exists()
