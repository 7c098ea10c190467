"""Read the issue 20 map (campaigns/map_*.toml, flown into reports/campaigns/<name>/) and print its
tables by the criteria committed in docs/robustness.md: per axis, per configuration, per seed, and
the best configuration beside the LQR baseline on the same seeds.

    python tools/robustness_map.py [--root reports/campaigns] [--json FILE]
"""

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.analysis.robustness_map import (  # noqa: E402
    DEV_LIMIT_DEG,
    METRIC,
    axis_table,
    configuration_table,
    holds,
    jam_limits,
    why,
)

SEED = "turbulence.seed+noise.seed"
AXES = (
    "stage",
    "gains",
    "controller.gamma_slack",
    "rho",
    "controller.delta",
    "controller.airspeed",
    "controller.airspeed_filter_tau_s",
    "controller.allocation",
    "controller.allocation_weights",
)


def load(root):
    """Every map campaign's rows, with ``fault``, ``gains``, ``rho`` columns; and the baseline."""
    frames, baseline = [], {}
    for fault in ("stab_runaway", "elev_jam"):
        base = root / f"map_lqr_baseline_{fault}" / "results.parquet"
        if base.is_file():
            b = pd.read_parquet(base)
            b["fault"] = fault
            baseline[fault] = b
        names = [
            (f"map{stage}_{fault}_{family}_{rho}", family, rho, stage or "1")
            for stage, families in (("", ("lqr", "synth")), ("2", ("lqr_cf",)))
            for family in families
            for rho in ("rho2", "rhoauth")
        ]
        for name, family, rho, stage in names:
            path = root / name / "results.parquet"
            if not path.is_file():
                continue
            t = pd.read_parquet(path)
            t["fault"] = fault
            t["stage"] = stage
            t["gains"] = "synthesized" if family == "synth" else "lqr"
            t["rho"] = "2 (paper)" if rho == "rho2" else "authority"
            if family == "lqr_cf":
                t["controller.airspeed"] = "complementary"
            frames.append(t)
    runs = pd.concat(frames, ignore_index=True).copy() if frames else pd.DataFrame()
    for key, default in (
        ("controller.gamma_slack", "-"),
        ("controller.allocation_weights", "[1.0, 1.0]"),
        ("controller.airspeed_filter_tau_s", 10.0),
    ):
        if key not in runs:
            runs[key] = default
        runs[key] = runs[key].fillna(default)
        if key != "controller.airspeed_filter_tau_s":
            runs[key] = runs[key].astype(str)
    return runs, baseline


def judge(runs, baseline):
    """Add ``limit_deg``, ``holds`` and ``why`` to the rows."""
    jam_base = {}
    if "elev_jam" in baseline:
        b = baseline["elev_jam"]
        flown = b[b["status"] == "ok"]
        jam_base = dict(zip(flown[SEED], pd.to_numeric(flown[METRIC])))
    limit = pd.Series(DEV_LIMIT_DEG, index=runs.index, dtype=float)
    jam = runs["fault"] == "elev_jam"
    limit[jam] = jam_limits(runs[jam], SEED, jam_base)
    runs["limit_deg"] = limit
    runs["holds"] = holds(runs, limit)
    runs["why"] = [("" if h else why(r)) for h, (_, r) in zip(runs["holds"], runs.iterrows())]
    for b in baseline.values():
        b["holds"] = holds(b, DEV_LIMIT_DEG)
    return runs


def kind_of(reason):
    """A reason's kind: a lost run's monitor reason without its numbers, a default limit's first
    broken limit, or the deviation."""
    if reason.startswith("lost: stall"):
        return "lost: stall (alpha above 15 deg)"
    if reason.startswith("lost: alpha"):
        return "lost: alpha below -10 deg"
    if reason.startswith("default limit: "):
        names = reason[len("default limit: ") :].split(", ")
        own = [n for n in names if not n.startswith("nominal_")]
        return "default limit: " + (own[0] if own else "fault-free twin's " + names[0][8:])
    if reason.startswith("deviation"):
        return "deviation above the limit"
    return reason[:60]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT / "reports" / "campaigns")
    parser.add_argument("--json", type=Path, help="write the tables as JSON here")
    args = parser.parse_args(argv)
    runs, baseline = load(args.root)
    if runs.empty:
        print(f"no map results under {args.root}", file=sys.stderr)
        return 2
    runs = judge(runs, baseline)
    axes = [a for a in AXES if a in runs]
    keys = [a for a in axes if a != "stage"]
    # A configuration both stages flew (same keys, same seed) is one flight flown twice
    # (deterministic): kept once, from the first stage.
    runs = runs.drop_duplicates(subset=[*keys, "fault", SEED], keep="first").reset_index(drop=True)
    pd.set_option("display.width", 200, "display.max_rows", 500, "display.max_columns", 50)
    print("== per axis (runs / flown to the end / holding the fault)")
    per_axis = pd.concat([axis_table(runs, a) for a in axes], ignore_index=True)
    print(per_axis.to_string(index=False))
    configs = configuration_table(runs, keys, SEED)
    print("\n== configurations holding both faults on every seed:", int(configs["holds"].sum()))
    best = configs.sort_values(
        ["holds", "stab_runaway_held", "elev_jam_held", "stab_runaway_worst_dev_deg"],
        ascending=[False, False, False, True],
    )
    print(best.head(15).to_string(index=False))
    print("\n== why runs do not hold (first criterion missed), per fault")
    reasons = runs[~runs["holds"]].copy()
    reasons["why_kind"] = reasons["why"].map(kind_of)
    print(reasons.groupby(["fault", "why_kind"]).size().sort_values(ascending=False).to_string())
    print("\n== LQR baseline per seed")
    for fault, b in baseline.items():
        print(fault, b[[SEED, "status", METRIC, "holds"]].to_string(index=False))
    top = best.iloc[0]
    cell = runs
    for k in keys:
        cell = cell[cell[k].astype(str) == str(top[k])]
    print("\n== the best configuration per seed:", {k: top[k] for k in keys})
    print(
        cell[["fault", SEED, "status", METRIC, "limit_deg", "holds", "why"]]
        .sort_values(["fault", SEED])
        .to_string(index=False)
    )
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "per_axis": per_axis.to_dict("records"),
                    "configurations": configs.to_dict("records"),
                    "best": {k: str(top[k]) for k in keys},
                    "best_runs": cell[
                        ["fault", SEED, "status", METRIC, "limit_deg", "holds", "why"]
                    ].to_dict("records"),
                },
                indent=1,
                default=str,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
