"""Campaign result store and row flattening: what a rerun reuses, and what the parquet file holds.

Budget: ~1 s (files only).
"""

import pandas as pd

from cosim.campaign.store import ResultStore
from cosim.campaign.worker import metrics_columns


def row(rid, **extra):
    return {"run_id": rid, "x": 1.0, "status": "ok", "reason": "", "worker_lost": False, **extra}


def test_rerun_reuses_only_rows_of_the_same_campaign_hash_and_not_lost_workers(tmp_path):
    store = ResultStore(tmp_path, "hash-a")
    store.record(row("r1"))
    store.record(row("r2", status="failed", reason="worker lost: x", worker_lost=True))
    store.record(row("r3", status="failed", reason="TrimError: no trim"))
    (tmp_path / "results" / "junk.json").write_text("{not json")
    fresh = ResultStore(tmp_path, "hash-a")
    assert set(fresh.done()) == {"r1", "r3"}  # the lost one runs again; a crashed run does not
    assert ResultStore(tmp_path, "hash-b").done() == {}  # another base scenario: nothing reused


def test_merge_writes_rows_in_campaign_order_atomically(tmp_path):
    store = ResultStore(tmp_path, "h")
    store.record(row("b", metric=2.0))
    store.record(row("a", metric="n/a"))  # a column mixing kinds is stored as text
    table = store.merge(["a", "b", "c"])  # "c" has not finished: left out
    on_disk = pd.read_parquet(tmp_path / "results.parquet")
    assert list(on_disk["run_id"]) == ["a", "b"] == list(table["run_id"])
    assert list(on_disk["metric"]) == ["n/a", "2.0"]
    assert "campaign_hash" not in on_disk.columns
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_metrics_columns_name_thresholds_and_keep_scalars():
    flat = metrics_columns(
        {
            "fpa_max_error_deg": 0.5,
            "passed": False,
            "chatter": {"elevator": "none"},
            "thresholds": {"fpa_max_error_deg": {"limit": 1.0, "value": 0.5, "pass": True}},
            "status_time_s": None,
            "series": [1, 2],
        }
    )
    assert flat == {
        "fpa_max_error_deg": 0.5,
        "passed": False,
        "chatter.elevator": "none",
        "threshold.fpa_max_error_deg.limit": 1.0,
        "threshold.fpa_max_error_deg.value": 0.5,
        "threshold.fpa_max_error_deg.pass": True,
        "status_time_s": None,
        "series": "[1, 2]",
    }


def test_results_file_is_readable_by_others(tmp_path):
    store = ResultStore(tmp_path, "h")
    store.record(row("a"))
    store.merge(["a"])
    assert (tmp_path / "results.parquet").stat().st_mode & 0o044 == 0o044
