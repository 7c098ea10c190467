"""The accepted baseline: metric values and golden time series per scenario, committed with the code.

Layout (default ``baselines/<NAME>/`` at the project root, in the repository, so a fresh clone's nightly
has a reference to regress against; the history stays in ``reports/``)::

    baseline.json               {name, accepted_at, reason, git_revision, packages, golden_format, scenarios}
    golden/<scenario>.parquet   time_s and the golden columns at the golden rows of that night

Each scenario entry holds ``scenario_hash``, ``scenario_file`` (the file's name), ``metrics``
(flattened), ``tolerances`` (per-metric, editable), ``tubes`` (golden column -> tube half-width),
``golden`` (the file, relative to the baseline folder) and ``golden_every``. Nothing in the folder names
a path of the machine that accepted it. The folder is replaced atomically; every acceptance is also
recorded in the local history with when and why.

Golden rows: every ``GOLDEN_EVERY``-th row of the run's table from the first, plus the last row. Time is
``k / rate_hz`` from an integer counter, so tonight's table taken at the same rows has bitwise the same
times when its grid is unchanged; a grid of another rate, start or length (the last row moves) differs.
"""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from cosim import PROJECT_ROOT
from cosim.infra.errors import InputError
from cosim.nightly.history import History, numeric_metrics, utc_now
from cosim.nightly.judge import DEFAULT_TOLERANCE, DEFAULT_TUBES
from cosim.infra.outputs import atomic_folder, atomic_path, write_json_atomic

BASELINE_FILE = "baseline.json"

#: Where baselines live: in the repository, beside the code whose flight they record.
BASELINE_ROOT = PROJECT_ROOT / "baselines"

#: Keep every 4th row (30 Hz of the 120 Hz controller grid). Measured on the shipped scenarios: for
#: five pairs of flights that differ (stab_runaway vs its rho0 and long variants, elev_jam vs
#: slow_stab, long_climb vs slow_engine, nominal vs loe), every tube exit seen at 120 Hz is seen at
#: 30 Hz too, at most 3 rows (25 ms) later, including one where q left its tube in only 0.7 % of the
#: rows. A quarter of the rows keeps the committed files a quarter of the size.
GOLDEN_EVERY = 4

#: Golden columns are stored as float32 (time_s stays float64 for the exact grid match). float32 keeps
#: 24 bits: half an ulp is at most 6e-8 relative, i.e. ~5e-4 m at 8 km altitude (tube 0.5 m),
#: ~8e-6 m/s at 250 m/s (tube 0.05 m/s), ~1e-8 rad on angles under 0.5 rad (tubes 3.5e-4 rad and
#: up): the rounding is three or more orders of magnitude below every tube.
GOLDEN_DTYPE = "float32"

#: zstd compresses these smooth float columns ~15 % better than parquet's default snappy (measured).
GOLDEN_COMPRESSION = "zstd"

GOLDEN_FORMAT = (f"every {GOLDEN_EVERY}th row of the run's table from the first, plus the last row; "
                 f"time_s float64, golden columns {GOLDEN_DTYPE}; compared at exactly those rows")


def baseline_dir(name, root=None):
    """Where baseline ``name`` lives: ``<root or BASELINE_ROOT>/<name>``."""
    return (Path(root) if root is not None else BASELINE_ROOT) / name


def golden_rows(n_rows, every):
    """Indices of the golden rows of an ``n_rows`` table: every ``every``-th from 0, and the last."""
    rows = np.arange(0, n_rows, max(int(every), 1))
    if n_rows and rows[-1] != n_rows - 1:
        rows = np.append(rows, n_rows - 1)
    return rows


def at_golden_rows(table, entry):
    """``table`` taken at the golden rows of baseline ``entry`` (its ``golden_every``, default 1)."""
    return table.iloc[golden_rows(len(table), entry.get("golden_every", 1))].reset_index(drop=True)


def _read_json(path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, "", f"unreadable baseline: {exc}") from exc


def load_baseline(folder):
    """The baseline in ``folder`` as a dict, or None when it has never been accepted.

    Raises InputError when it is malformed or when a scenario it lists has no golden series on disk:
    a listed scenario without its golden series would otherwise be judged on metrics alone and pass.
    """
    path = Path(folder) / BASELINE_FILE
    if not path.exists():
        return None
    data = _read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("scenarios"), dict):
        raise InputError(path, "scenarios", "missing or not a table")
    for name, entry in data["scenarios"].items():
        key = f"scenarios.{name}"
        if not isinstance(entry, dict):
            raise InputError(path, key, "not a table")
        if not isinstance(entry.get("golden"), str) or not entry["golden"]:
            raise InputError(path, f"{key}.golden", "no golden series named for this scenario")
        if not (Path(folder) / entry["golden"]).is_file():
            raise InputError(Path(folder) / entry["golden"], "",
                             f"golden series of {name!r} named in the baseline is missing")
        every = entry.get("golden_every", 1)
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            raise InputError(path, f"{key}.golden_every", "must be an integer >= 1")
    data["folder"] = str(Path(folder))
    return data


def golden_table(baseline, name):
    """The golden series of scenario ``name`` (DataFrame), or None when the baseline does not list it."""
    entry = baseline["scenarios"].get(name)
    if entry is None:
        return None
    path = Path(baseline["folder"]) / entry["golden"]
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as exc:     # pyarrow's errors derive from these
        raise InputError(path, "", f"golden series of {name!r} is unreadable: {exc}") from exc


def _read_summary(night_dir):
    path = Path(night_dir) / "summary.json"
    if not path.exists():
        raise InputError(night_dir, "summary.json", "not a nightly output folder (no summary.json)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(path, "", f"not valid JSON: {exc}") from exc


def _write_golden(table, path):
    """The golden columns of a run's table at the golden rows, float32, into ``path`` (atomically)."""
    columns = [c for c in DEFAULT_TUBES if c in table.columns]
    golden = table.iloc[golden_rows(len(table), GOLDEN_EVERY)][["time_s"] + columns].reset_index(drop=True)
    golden = golden.astype({c: GOLDEN_DTYPE for c in columns})
    with atomic_path(path) as tmp:
        golden.to_parquet(tmp, index=False, compression=GOLDEN_COMPRESSION)
    return columns


def _finite_or_none(metrics):
    """Strict-JSON metrics: NaN and infinity become None (never compared, see compare_metrics)."""
    return {k: (v if math.isfinite(v) else None) for k, v in metrics.items()}


def _promote(item, night_dir, folder):
    """One scenario's baseline entry from its run folder; writes its golden series into ``folder``."""
    run_dir = night_dir / item["run_dir"]
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    golden_rel = f"golden/{item['name']}.parquet"
    columns = _write_golden(table, folder / golden_rel)
    metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    return {
        "scenario_hash": item.get("scenario_hash"),
        "scenario_file": Path(item["source"]).name if item.get("source") else None,
        "metrics": _finite_or_none(numeric_metrics(metrics)),
        "tolerances": {"default": dict(DEFAULT_TOLERANCE)},
        "tubes": {c: DEFAULT_TUBES[c] for c in columns},
        "golden": golden_rel,
        "golden_every": GOLDEN_EVERY,
    }


def _old_entries(folder):
    """The previous baseline's entries whose golden file is present (a broken one is not carried)."""
    path = Path(folder) / BASELINE_FILE
    if not path.exists():
        return {}
    scenarios = _read_json(path).get("scenarios")
    if not isinstance(scenarios, dict):
        return {}
    return {name: entry for name, entry in scenarios.items()
            if isinstance(entry, dict) and isinstance(entry.get("golden"), str)
            and (Path(folder) / entry["golden"]).is_file()}


def accept(night_dir, name="default", reason=None, history_path="reports/history.sqlite", root=None):
    """Promote a night's results to baseline ``name`` and record it in the history.

    The new baseline describes the scenarios of that night, nothing else:

    - a scenario that flew to the end (run status ``ok``) and is expected to pass is promoted;
    - one that is expected to pass but did not fly to the end keeps its previous entry, if any
      (it is still the reference its fix must meet);
    - one marked ``expect = "fail"`` has no entry (it is never compared, and flipping ``expect``
      changes its hash, which resets the comparison anyway);
    - a scenario of the previous baseline that is not in the night is dropped with its golden file.

    The folder is rebuilt from scratch and replaced in one step. Returns
    ``{folder, accepted_at, promoted, kept, skipped, dropped}``.
    """
    night_dir = Path(night_dir)
    summary = _read_summary(night_dir)
    night = summary.get("night", {})
    if night.get("state") != "complete":
        raise InputError(night_dir / "summary.json", "night.state",
                         "only a complete night can become the baseline (this one is partial)")
    folder = baseline_dir(name, root)
    old = _old_entries(folder)
    tonight = {item["name"] for item in summary["scenarios"]}
    scenarios, promoted, kept, skipped = {}, [], [], []
    with atomic_folder(folder) as tmp:
        (tmp / "golden").mkdir()
        for item in sorted(summary["scenarios"], key=lambda s: s["name"]):
            if item.get("expect") == "fail":
                skipped.append({"name": item["name"], "why": "expected to fail"})
            elif item.get("run_status") != "ok" or not item.get("run_dir"):
                why = f"run status {item.get('run_status')}"
                if item["name"] in old:
                    entry = old[item["name"]]
                    (tmp / entry["golden"]).parent.mkdir(parents=True, exist_ok=True)
                    (tmp / entry["golden"]).write_bytes((folder / entry["golden"]).read_bytes())
                    scenarios[item["name"]] = entry
                    kept.append(item["name"])
                    why += "; its earlier entry is kept"
                skipped.append({"name": item["name"], "why": why})
            else:
                scenarios[item["name"]] = _promote(item, night_dir, tmp)
                promoted.append(item["name"])
        accepted_at = utc_now()
        write_json_atomic(tmp / BASELINE_FILE, {
            "name": name, "accepted_at": accepted_at, "reason": reason,
            "git_revision": night.get("git_revision"), "night_started_at": night.get("started_at"),
            "packages": night.get("packages"), "golden_format": GOLDEN_FORMAT, "scenarios": scenarios})
    with History(history_path) as history:
        history.record_baseline(name, reason, night_dir.resolve(), night.get("id"), night.get("git_revision"),
                                folder.resolve(), promoted)
    return {"folder": str(folder), "accepted_at": accepted_at, "promoted": promoted, "kept": kept,
            "skipped": skipped, "dropped": sorted(set(old) - tonight)}
