"""The accepted baseline: metric values and golden time series per scenario, committed with the
code.

Layout (default ``baselines/<NAME>/`` at the project root, in the repository, so a fresh clone's
nightly
has a reference to regress against; the history stays in ``reports/``)::

    baseline.json               {name, accepted_at, reason, git_revision, packages, golden_format,
    scenarios} golden/<scenario>.parquet   time_s and the golden columns at the golden rows of that
    night

Each scenario entry holds ``scenario_hash``, ``scenario_file`` (the file's name), ``metrics``
(flattened), ``tolerances`` (per-metric, editable), ``tubes`` (golden column -> tube half-width),
``golden`` (the file, relative to the baseline folder) and ``golden_every``. Nothing in the folder
names a path of the machine that accepted it. The folder is replaced atomically; every acceptance is
also recorded in the local history with when and why.

Golden rows: every ``GOLDEN_EVERY``-th row of the run's table from the first, plus the last row.
Time is ``k / rate_hz`` from an integer counter, so tonight's table taken at the same rows has
bitwise the same times when its grid is unchanged; a grid of another rate, start or length (the last
row moves) differs.
"""

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from cosim import PROJECT_ROOT
from cosim.infra.errors import InputError
from cosim.infra.outputs import (
    MARKER_KEY,
    atomic_path,
    check_output_dir,
    child_folder,
    output_folder,
    write_json_atomic,
)
from cosim.nightly.history import History, numeric_metrics, utc_now
from cosim.nightly.judge import DEFAULT_TOLERANCE, DEFAULT_TUBES

BASELINE_FILE = "baseline.json"

#: Where baselines live: in the repository, beside the code whose flight they record.
BASELINE_ROOT = PROJECT_ROOT / "baselines"

#: Keep every 4th row (30 Hz of the 120 Hz controller grid). Measured on the shipped scenarios: for
#: five pairs of flights that differ (stab_runaway vs its rho0 and long variants, elev_jam vs
#: slow_stab, long_climb vs slow_engine, nominal vs loe), every tube exit seen at 120 Hz is seen at
#: 30 Hz too, at most 3 rows (25 ms) later, including one where q left its tube in only 0.7 % of the
#: rows. A quarter of the rows keeps the committed files a quarter of the size.
GOLDEN_EVERY = 4

#: Golden columns are stored as float32 (time_s stays float64 for the exact grid match). float32
# keeps : 24 bits: half an ulp is at most 6e-8 relative, i.e. ~5e-4 m at 8 km altitude (tube 0.5 m),
#: ~8e-6 m/s at 250 m/s (tube 0.05 m/s), ~1e-8 rad on angles under 0.5 rad (tubes 3.5e-4 rad and :
# up): the rounding is three or more orders of magnitude below every tube.
GOLDEN_DTYPE = "float32"

#: zstd compresses these smooth float columns ~15 % better than parquet's default snappy (measured).
GOLDEN_COMPRESSION = "zstd"

GOLDEN_FORMAT = (
    f"every {GOLDEN_EVERY}th row of the run's table from the first, plus the last row; "
    f"time_s float64, golden columns {GOLDEN_DTYPE}; compared at exactly those rows"
)


def baseline_dir(name, root=None):
    """Where baseline ``name`` lives: ``<root or BASELINE_ROOT>/<name>``.

    Raises InputError when ``name`` is not a plain folder name directly inside the root (``..``,
    ``a/b``, a name whose folder a link puts elsewhere): a baseline is never written outside it.
    """
    root = Path(os.path.abspath(root)) if root is not None else BASELINE_ROOT
    folder = child_folder(root, name)
    if folder is None:
        raise InputError(
            name, "--name", f"must be a plain folder name inside the baseline root {root}"
        )
    return folder


def check_baseline_out(name, root=None, force=False):
    """Check, before anything is written, that a baseline may be written as ``name`` in ``root``.

    The folder's rule is the run folder's (:func:`cosim.infra.outputs.check_output_dir`): missing
    or empty, or a baseline folder holding only what its baseline.json lists, is (re)built and
    replaced in one step; anything else is refused unless ``force`` (then baseline.json and the
    golden files are written into it, each atomically, and every other file is kept). Returns
    ``(folder, mode)``.
    """
    folder = baseline_dir(name, root)
    mode = check_output_dir(folder, "baseline", force=force, option="--baseline-root/--name")
    golden = folder / "golden"
    if (
        mode == "forced"
        and os.path.lexists(golden)
        and (golden.is_symlink() or not golden.is_dir())
    ):
        raise InputError(golden, "--force", "is not a folder: the golden files cannot go there")
    return folder, mode


def golden_rows(n_rows, every):
    """Indices of the golden rows of an ``n_rows`` table: every ``every``-th from 0, and the
    last."""
    rows = np.arange(0, n_rows, max(int(every), 1))
    if n_rows and rows[-1] != n_rows - 1:
        rows = np.append(rows, n_rows - 1)
    return rows


def at_golden_rows(table, entry):
    """``table`` taken at the golden rows of baseline ``entry`` (its ``golden_every``, default
    1)."""
    return table.iloc[golden_rows(len(table), entry.get("golden_every", 1))].reset_index(drop=True)


def _refuse_constant(name):
    raise ValueError(f"{name} is not a JSON number (strict JSON: write null for a missing value)")


def _read_json(path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=_refuse_constant)
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise InputError(path, "", f"unreadable baseline: {exc}") from exc


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _finite_number(value):
    return _is_number(value) and math.isfinite(value)


#: The keys a per-metric tolerance may set, and what each must be.
_TOLERANCE_KEYS = {"rel": "a finite number >= 0", "abs": "a finite number >= 0", "better": None}
_BETTER = ("lower", "higher", "either")


def _check_tolerances(path, key, tolerances):
    if not isinstance(tolerances, dict):
        raise InputError(path, key, "must be a table of per-metric tolerances")
    for metric, tol in tolerances.items():
        where = f"{key}.{metric}"
        if not isinstance(tol, dict):
            raise InputError(path, where, "must be a table with rel, abs and/or better")
        for name, value in tol.items():
            if name not in _TOLERANCE_KEYS:
                raise InputError(path, f"{where}.{name}", "unknown key (rel, abs, better)")
            if name == "better":
                if value not in _BETTER:
                    raise InputError(path, f"{where}.better", f"must be one of {_BETTER}")
            elif not (_finite_number(value) and value >= 0):
                raise InputError(
                    path, f"{where}.{name}", f"must be {_TOLERANCE_KEYS[name]}, not {value!r}"
                )


def _inside(folder, relative):
    """``folder / relative`` when that names an entry inside ``folder`` (links resolved), else
    None."""
    if Path(relative).is_absolute() or "\\" in relative:
        return None
    path = Path(folder) / relative
    root = os.path.realpath(folder)
    real = os.path.realpath(path)
    return path if os.path.commonpath([root, real]) == root and real != root else None


def _read_golden(folder, path, name):
    """The golden series file, read whole and checked: ``time_s`` and numeric, finite columns."""
    try:
        table = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises its own types for a damaged file; all are refusals
        raise InputError(path, "", f"golden series of {name!r} is unreadable: {exc}") from None
    if "time_s" not in table.columns or len(table) == 0:
        raise InputError(path, "time_s", f"golden series of {name!r} has no time_s rows")
    for column in table.columns:
        values = table[column]
        if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
            raise InputError(path, column, f"golden column of {name!r} is not numeric")
        if not np.isfinite(values.to_numpy(dtype=float)).all():
            raise InputError(
                path, column, f"golden column of {name!r} holds non-finite values (NaN or inf)"
            )
    if not (np.diff(table["time_s"].to_numpy(dtype=float)) > 0).all():
        raise InputError(path, "time_s", f"golden series of {name!r}: time is not increasing")
    return table


def _check_entry(folder, path, name, entry):
    """One scenario's entry of baseline.json, its golden file read whole; returns the table.

    Every check a night would otherwise meet after flying (or never): a golden file inside the
    folder and readable, every golden column the harness records present in it (a column left out
    would never be compared, and the scenario would pass on the rest), tubes for exactly those
    columns, finite metric values and typed tolerances.
    """
    key = f"scenarios.{name}"
    if not isinstance(entry, dict):
        raise InputError(path, key, "not a table")
    if not isinstance(entry.get("golden"), str) or not entry["golden"]:
        raise InputError(path, f"{key}.golden", "no golden series named for this scenario")
    golden_path = _inside(folder, entry["golden"])
    if golden_path is None:
        raise InputError(
            path, f"{key}.golden", f"{entry['golden']!r} is not a file inside the baseline folder"
        )
    if not golden_path.is_file():
        raise InputError(
            golden_path, "", f"golden series of {name!r} named in the baseline is missing"
        )
    every = entry.get("golden_every", 1)
    if not isinstance(every, int) or isinstance(every, bool) or every < 1:
        raise InputError(path, f"{key}.golden_every", "must be an integer >= 1")
    if not isinstance(entry.get("scenario_hash"), str):
        raise InputError(path, f"{key}.scenario_hash", "must be the scenario's hash (a string)")
    metrics = entry.get("metrics", {})
    if not isinstance(metrics, dict):
        raise InputError(path, f"{key}.metrics", "must be a table of metric values")
    for metric, value in metrics.items():
        if value is not None and not _finite_number(value):
            raise InputError(
                path,
                f"{key}.metrics.{metric}",
                f"must be a finite number (or null: not compared), not {value!r}",
            )
    _check_tolerances(path, f"{key}.tolerances", entry.get("tolerances", {}))
    table = _read_golden(folder, golden_path, name)
    columns = [c for c in table.columns if c != "time_s"]
    missing = [c for c in DEFAULT_TUBES if c not in columns]
    if missing:
        raise InputError(
            golden_path,
            missing[0],
            f"golden series of {name!r} lacks the recorded column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)}: it would never be compared",
        )
    tubes = entry.get("tubes", DEFAULT_TUBES)
    if not isinstance(tubes, dict):
        raise InputError(path, f"{key}.tubes", "must be a table of column -> tube half-width")
    for column in columns:
        if column not in tubes:
            raise InputError(path, f"{key}.tubes.{column}", "golden column without a tube")
    for column, tube in tubes.items():
        if column not in columns:
            raise InputError(
                path, f"{key}.tubes.{column}", "tube for a column the golden series lacks"
            )
        if not (_finite_number(tube) and tube >= 0):
            raise InputError(
                path, f"{key}.tubes.{column}", f"must be a finite number >= 0, not {tube!r}"
            )
    return table


def load_baseline(folder):
    """The baseline in ``folder`` as a dict, or None when it has never been accepted.

    The whole baseline is checked here, before a night flies anything (:func:`_check_entry`); its
    golden series are read once and kept (``golden_tables``). Raises InputError naming the file,
    key and reason when anything in it is malformed: a damaged baseline is bad input, never a
    silent pass.
    """
    path = Path(folder) / BASELINE_FILE
    if not os.path.lexists(path):
        return None
    if not path.is_file():
        raise InputError(path, "", "is not a file")
    data = _read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("scenarios"), dict):
        raise InputError(path, "scenarios", "missing or not a table")
    tables = {
        name: _check_entry(folder, path, name, entry) for name, entry in data["scenarios"].items()
    }
    data["folder"] = str(Path(folder))
    data["golden_tables"] = tables
    return data


def golden_table(baseline, name):
    """The golden series of scenario ``name`` (DataFrame, as checked by :func:`load_baseline`), or
    None when the baseline does not list it."""
    if name not in baseline["scenarios"]:
        return None
    return baseline["golden_tables"][name]


def _read_summary(night_dir):
    path = Path(night_dir) / "summary.json"
    if not path.exists():
        raise InputError(night_dir, "summary.json", "not a nightly output folder (no summary.json)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(path, "", f"not valid JSON: {exc}") from exc


def _write_golden(table, path):
    """The golden columns of a run's table at the golden rows, float32, into ``path``
    (atomically)."""
    columns = [c for c in DEFAULT_TUBES if c in table.columns]
    golden = table.iloc[golden_rows(len(table), GOLDEN_EVERY)][["time_s"] + columns].reset_index(
        drop=True
    )
    golden = golden.astype({c: GOLDEN_DTYPE for c in columns})
    with atomic_path(path) as tmp:
        golden.to_parquet(tmp, index=False, compression=GOLDEN_COMPRESSION)
    return columns


def _finite_or_none(metrics):
    """Strict-JSON metrics: NaN and infinity become None (never compared, see compare_metrics)."""
    return {k: (v if math.isfinite(v) else None) for k, v in metrics.items()}


def _promote(item, night_dir, folder):
    """One scenario's baseline entry from its run folder; writes its golden series into
    ``folder``."""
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


def is_baseline(folder):
    """True when ``folder`` holds a baseline.json of the harness (whatever else it holds)."""
    data = _main_json_or_none(Path(folder) / BASELINE_FILE)
    return isinstance(data, dict) and isinstance(data.get("scenarios"), dict)


def _main_json_or_none(path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _old_entries(folder):
    """The previous baseline's entries whose golden file is present (a broken one is not
    carried)."""
    path = Path(folder) / BASELINE_FILE
    if not path.exists():
        return {}
    data = _read_json(path)
    scenarios = data.get("scenarios") if isinstance(data, dict) else None
    if not isinstance(scenarios, dict):
        return {}
    return {
        name: entry
        for name, entry in scenarios.items()
        if isinstance(entry, dict)
        and isinstance(entry.get("golden"), str)
        and Path(entry["golden"]).parent == Path("golden")  # copied to the same name, inside
        and _inside(folder, entry["golden"]) is not None
        and (Path(folder) / entry["golden"]).is_file()
    }


def accept(
    night_dir,
    name="default",
    reason=None,
    history_path="reports/history.sqlite",
    root=None,
    force=False,
):
    """Promote a night's results to baseline ``name`` and record it in the history.

    The new baseline describes the scenarios of that night, nothing else:

    - a scenario that flew to the end (run status ``ok``) and is expected to pass is promoted;
    - one that is expected to pass but did not fly to the end keeps its previous entry, if any
      (it is still the reference its fix must meet);
    - one marked ``expect = "fail"`` has no entry (it is never compared, and flipping ``expect``
      changes its hash, which resets the comparison anyway);
    - a scenario of the previous baseline that is not in the night is dropped with its golden file.

    The folder is rebuilt from scratch and replaced in one step (:func:`check_baseline_out`; with
    ``force``, a folder that is not a baseline's is written into, file by file). Returns
    ``{folder, accepted_at, promoted, kept, skipped, dropped}``.
    """
    night_dir = Path(night_dir)
    summary = _read_summary(night_dir)
    night = summary.get("night", {})
    if night.get("state") != "complete":
        raise InputError(
            night_dir / "summary.json",
            "night.state",
            "only a complete night can become the baseline (this one is partial)",
        )
    folder, mode = check_baseline_out(name, root, force=force)
    old = _old_entries(folder) if mode != "forced" or is_baseline(folder) else {}
    tonight = {item["name"] for item in summary["scenarios"]}
    scenarios, promoted, kept, skipped = {}, [], [], []
    with output_folder(folder, "baseline", mode) as tmp:
        (tmp / "golden").mkdir(exist_ok=True)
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
        write_json_atomic(
            tmp / BASELINE_FILE,
            {
                "name": name,
                "accepted_at": accepted_at,
                "reason": reason,
                "git_revision": night.get("git_revision"),
                "night_started_at": night.get("started_at"),
                "packages": night.get("packages"),
                "golden_format": GOLDEN_FORMAT,
                "scenarios": scenarios,
                MARKER_KEY: {"kind": "baseline"},
            },
        )
    with History(history_path) as history:
        history.record_baseline(
            name,
            reason,
            night_dir.resolve(),
            night.get("id"),
            night.get("git_revision"),
            folder.resolve(),
            promoted,
        )
    return {
        "folder": str(folder),
        "accepted_at": accepted_at,
        "promoted": promoted,
        "kept": kept,
        "skipped": skipped,
        "dropped": sorted(set(old) - tonight),
    }
