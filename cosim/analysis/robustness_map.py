"""The issue 20 map's verdicts, read off campaign results by the criteria committed in
docs/robustness.md ("The map on the axes that matter") before the map was flown.

A run holds its fault on its seed when it flew to the end, its fault-free twin flew to the end, no
default limit was broken (every ``threshold.<name>.pass`` whose ``source`` is ``default``), and its
``fpa_max_dev_from_nominal_deg`` is within the fault's limit: 0.5° for the stabilizer runaway,
``max(0.5°, the LQR baseline's on the same seed)`` for the elevator jam. A configuration holds when
it holds both faults on every seed.
"""

import math

import numpy as np
import pandas as pd

#: The acceptance limit of the paper cases (issue 4): max |FPA - fault-free FPA|, deg.
DEV_LIMIT_DEG = 0.5
METRIC = "fpa_max_dev_from_nominal_deg"
FAULTS = ("stab_runaway", "elev_jam")


def default_limits_met(table):
    """Per run: every default limit met (``threshold.*.pass`` of the rows whose ``source`` is
    ``default``); a run without such columns (lost before metrics) counts as not met."""
    ok = np.ones(len(table), dtype=bool)
    found = np.zeros(len(table), dtype=bool)
    for col in table.columns:
        if col.startswith("threshold.") and col.endswith(".source"):
            name = col[: -len(".source")]
            is_default = (table[col] == "default").to_numpy()
            passed = table[f"{name}.pass"].fillna(False).astype(bool).to_numpy()
            ok &= ~is_default | passed
            found |= is_default
    return ok & found


def holds(table, limits_deg):
    """Per run: whether it holds its fault by the committed criteria.

    Parameters
    ----------
    table : DataFrame
        Campaign rows (``status``, ``twins.nominal.status``, the metric, the thresholds).
    limits_deg : Series or float
        The deviation limit per row (deg).
    """
    flown = (table["status"] == "ok").to_numpy()
    twin = (table.get("twins.nominal.status", pd.Series(["ok"] * len(table))) == "ok").to_numpy()
    dev = pd.to_numeric(table[METRIC], errors="coerce").to_numpy()
    limit = np.broadcast_to(np.asarray(limits_deg, dtype=float), dev.shape)
    within = np.where(np.isfinite(dev), dev <= limit, False)
    return flown & twin & default_limits_met(table) & within


def jam_limits(table, seed_key, baseline):
    """The jam's limit per row: ``max(0.5, the LQR baseline's deviation on the row's seed)``.

    ``baseline`` maps a seed to the LQR baseline's ``fpa_max_dev_from_nominal_deg`` (a seed the
    baseline did not fly, or lost, gives 0.5)."""

    def limit(seed):
        v = baseline.get(seed)
        return DEV_LIMIT_DEG if v is None or not math.isfinite(v) else max(DEV_LIMIT_DEG, v)

    return table[seed_key].map(limit).astype(float)


def why(row):
    """The first criterion a run misses, in words (empty when it holds)."""
    if row["status"] != "ok":
        return f"lost: {row.get('reason', '')}"
    if row.get("twins.nominal.status", "ok") != "ok":
        return "fault-free twin lost"
    broken = [
        col[len("threshold.") : -len(".source")]
        for col in row.index
        if col.startswith("threshold.")
        and col.endswith(".source")
        and row[col] == "default"
        and not bool(row.get(col[: -len(".source")] + ".pass", False))
    ]
    if broken:
        return "default limit: " + ", ".join(broken)
    return f"deviation {row[METRIC]:.2f} deg above the limit"


def configuration_table(runs, keys, seed_key):
    """Per configuration (the values of ``keys``) and fault: seeds held, worst deviation of the
    runs flown to the end; and whether the configuration holds (both faults on every seed).

    Parameters
    ----------
    runs : DataFrame
        Rows of both faults with columns ``fault``, ``holds``, the ``keys``, ``seed_key`` and the
        metric.
    """
    out = []
    for config, group in runs.groupby(list(keys), dropna=False, sort=True):
        config = config if isinstance(config, tuple) else (config,)
        row = dict(zip(keys, config))
        n_seeds = group[seed_key].nunique()
        all_hold = True
        for fault in FAULTS:
            g = group[group["fault"] == fault]
            held = int(g["holds"].sum())
            flown = g[g["status"] == "ok"]
            row[f"{fault}_held"] = held
            row[f"{fault}_flown"] = len(flown)
            row[f"{fault}_worst_dev_deg"] = (
                float(pd.to_numeric(flown[METRIC]).max()) if len(flown) else math.nan
            )
            all_hold &= len(g) == n_seeds and held == n_seeds
        row["seeds"] = n_seeds
        row["holds"] = bool(all_hold)
        out.append(row)
    return pd.DataFrame(out)


def axis_table(runs, axis):
    """Per value of ``axis``: runs, runs flown to the end, runs holding their fault, per fault."""
    rows = []
    for value, group in runs.groupby(axis, dropna=False, sort=True):
        row = {"axis": axis, "value": value}
        for fault in FAULTS:
            g = group[group["fault"] == fault]
            row[f"{fault}_runs"] = len(g)
            row[f"{fault}_flown"] = int((g["status"] == "ok").sum())
            row[f"{fault}_held"] = int(g["holds"].sum())
        rows.append(row)
    return pd.DataFrame(rows)
