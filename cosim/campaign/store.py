"""Resumable campaign results: one JSON file per finished run, merged atomically into
results.parquet.

Layout of a campaign folder::

    campaign.json        the campaign as parsed, provenance, state ("running", "complete",
    "interrupted") results/<run_id>.json  one row per finished run (written atomically as the run
    finishes) results.parquet      every current row, in campaign order (rewritten atomically)
    runs/<run_id>/       a run's own folder, kept only with keep_time_series = true report.html
    envelope figures

A row counts as done on a rerun when its file exists with the same ``campaign_hash`` (and, checked
by the caller, the same per-run ``scenario_hash``); a row whose worker was lost is run again (the
loss says nothing about the run itself).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from cosim.infra.outputs import atomic_path, write_json_atomic


class ResultStore:
    """The results of one campaign folder.

    Parameters
    ----------
    out_dir : str or Path
        The campaign folder (created if missing).
    campaign_hash : str
        Rows recorded under another hash are stale: not reused, not merged.
    """

    def __init__(self, out_dir, campaign_hash):
        self.out_dir = Path(out_dir)
        self.results_dir = self.out_dir / "results"
        self.campaign_hash = campaign_hash
        self._cache = None  # run_id -> row; read from disk once, then kept up to date by record()

    @property
    def parquet_path(self):
        return self.out_dir / "results.parquet"

    def done(self):
        """``run_id -> row`` of every run that need not run again."""
        return {rid: row for rid, row in self._rows().items() if not row.get("worker_lost")}

    def forget(self, run_id):
        """Leave a stale row out of the results until its run records a new one."""
        self._rows().pop(run_id, None)

    def record(self, row):
        """Store one finished run's row (atomic; replaces an earlier attempt of the same run)."""
        row = {**row, "campaign_hash": self.campaign_hash}
        write_json_atomic(self.results_dir / f"{row['run_id']}.json", row)
        self._rows()[row["run_id"]] = row

    def merge(self, run_ids):
        """Write ``results.parquet`` with the current rows of ``run_ids`` (in that order); return
        the table.

        Runs without a row yet are left out, so the file is complete as far as it goes at any
        moment.
        """
        found = self._rows()
        rows = [found[rid] for rid in run_ids if rid in found]
        table = pd.DataFrame(rows)
        if not table.empty:
            table = table.drop(columns=["campaign_hash"])
        _write_parquet_atomic(table, self.parquet_path)
        return table

    def _rows(self):
        if self._cache is None:
            self._cache = {}
            paths = sorted(self.results_dir.glob("*.json")) if self.results_dir.is_dir() else []
            for path in paths:
                try:
                    row = json.loads(path.read_text(encoding="utf-8"))
                except (OSError, json.JSONDecodeError):
                    continue  # not ours or unreadable: the run is simply not done
                if (
                    isinstance(row, dict)
                    and row.get("campaign_hash") == self.campaign_hash
                    and "run_id" in row
                ):
                    self._cache[row["run_id"]] = row
        return self._cache


def _write_parquet_atomic(table, path):
    with atomic_path(path) as tmp:
        _consistent_columns(table).to_parquet(tmp, index=False)


def _consistent_columns(table):
    """A column whose values mix kinds (numbers and text, say) is stored as text, so parquet takes
    it."""
    table = table.copy()
    for name in table.columns:
        if table[name].dtype != object:
            continue
        values = table[name].dropna()
        kinds = {
            bool if isinstance(v, bool) else float if isinstance(v, (int, float)) else type(v)
            for v in values
        }
        if len(kinds) > 1:
            table[name] = table[name].map(
                lambda v: v if v is None or (isinstance(v, float) and v != v) else str(v)
            )
    return table
