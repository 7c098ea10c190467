"""A damaged baseline is refused whole before a night flies (issue 24, class 4).

Each case copies the committed baseline, damages one thing and runs ``cosim nightly`` on a copy of
``nominal.toml`` against it through the real CLI: exit 2, one line naming the file and key, no night
folder, no history, the baseline's bytes unchanged and nothing left in the temporary directory.
Nothing flies, so the file takes seconds.
"""

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from reliability_helpers import assert_refused, run_cli, snapshot

from cosim import PROJECT_ROOT
from cosim.nightly.baseline import BASELINE_ROOT, load_baseline
from cosim.nightly.judge import compare_golden

COMMITTED = BASELINE_ROOT / "default"


def _edit_json(folder, change):
    path = folder / "baseline.json"
    data = json.loads(path.read_text(encoding="utf-8"))
    change(data["scenarios"]["nominal"])
    path.write_text(json.dumps(data, allow_nan=True), encoding="utf-8")


def _edit_golden(folder, change):
    path = folder / "golden" / "nominal.parquet"
    table = change(pd.read_parquet(path))
    table.to_parquet(path, index=False)


def _strip_to_time(folder):
    _edit_golden(folder, lambda t: t[["time_s"]])


def _drop_one_column(folder):
    _edit_golden(folder, lambda t: t.drop(columns=["plant.q_rad_s"]))


def _nan_value(folder):
    def change(t):
        t.loc[10, "plant.fpa_rad"] = np.nan
        return t

    _edit_golden(folder, change)


def _truncated(folder):
    path = folder / "golden" / "nominal.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _outside(folder):
    shutil.copy(folder / "golden" / "nominal.parquet", folder.parent / "elsewhere.parquet")
    _edit_json(folder, lambda e: e.update(golden="../elsewhere.parquet"))


def _absolute(folder):
    _edit_json(folder, lambda e: e.update(golden=str(folder / "golden" / "nominal.parquet")))


def _metric(value):
    return lambda folder: _edit_json(folder, lambda e: e["metrics"].update(fpa_max_error_deg=value))


def _tube(value):
    return lambda folder: _edit_json(folder, lambda e: e["tubes"].update({"plant.fpa_rad": value}))


def _tolerance(key, value):
    return lambda folder: _edit_json(
        folder, lambda e: e["tolerances"]["default"].update({key: value})
    )


def _no_tube(folder):
    _edit_json(folder, lambda e: e["tubes"].pop("plant.altitude_m"))


CASES = {
    "golden stripped to time_s": (_strip_to_time, ["nominal.parquet", "plant.fpa_rad"]),
    "golden without one column": (_drop_one_column, ["nominal.parquet", "plant.q_rad_s"]),
    "NaN golden value": (_nan_value, ["plant.fpa_rad", "non-finite"]),
    "truncated golden file": (_truncated, ["nominal.parquet", "unreadable"]),
    "golden path outside the folder": (_outside, ["scenarios.nominal.golden", "inside"]),
    "absolute golden path": (_absolute, ["scenarios.nominal.golden", "inside"]),
    "NaN metric": (_metric(float("nan")), ["baseline.json", "NaN"]),
    "infinite metric": (_metric(float("inf")), ["baseline.json", "Infinity"]),
    "string metric": (_metric("0.5"), ["scenarios.nominal.metrics.fpa_max_error_deg"]),
    "list metric": (_metric([1.0]), ["scenarios.nominal.metrics.fpa_max_error_deg"]),
    "string tube": (_tube("0.1"), ["scenarios.nominal.tubes.plant.fpa_rad"]),
    "list tube": (_tube([0.1]), ["scenarios.nominal.tubes.plant.fpa_rad"]),
    "NaN tube": (_tube(float("nan")), ["baseline.json", "NaN"]),
    "negative tube": (_tube(-1.0), ["scenarios.nominal.tubes.plant.fpa_rad"]),
    "boolean tube": (_tube(True), ["scenarios.nominal.tubes.plant.fpa_rad"]),
    "golden column without a tube": (_no_tube, ["scenarios.nominal.tubes.plant.altitude_m"]),
    "string tolerance": (_tolerance("rel", "5%"), ["scenarios.nominal.tolerances.default.rel"]),
    "NaN tolerance": (_tolerance("abs", float("nan")), ["baseline.json", "NaN"]),
    "unknown better": (_tolerance("better", "up"), ["scenarios.nominal.tolerances.default.better"]),
}


@pytest.mark.slow  # 19 nightly processes refused at load, ~15 s: not in make test-fast
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_damaged_baseline_is_refused_before_anything_flies(case, tmp_path):
    damage, words = CASES[case]
    scen = tmp_path / "scenarios"
    scen.mkdir()
    shutil.copy(PROJECT_ROOT / "scenarios" / "nominal.toml", scen / "nominal.toml")
    root = tmp_path / "baselines"
    shutil.copytree(COMMITTED, root / "default")
    damage(root / "default")
    before = snapshot(tmp_path)
    out, history, tmp = tmp_path / "night", tmp_path / "h.sqlite", tmp_path / "tmp"
    proc = run_cli(
        "nightly", scen, "--out", out, "--history", history, "--baseline-root", root, tmpdir=tmp
    )
    assert_refused(proc, *words)
    assert not out.exists() and not history.exists()
    assert list(tmp.iterdir()) == []
    after = snapshot(tmp_path)
    del after["tmp"]
    assert after == before


def test_the_committed_baseline_is_whole():
    baseline = load_baseline(COMMITTED)
    assert set(baseline["golden_tables"]) == set(baseline["scenarios"])


def test_a_tube_for_a_column_the_golden_lacks_fails_the_comparison():
    golden = pd.DataFrame({"time_s": [0.0, 1.0], "plant.fpa_rad": [0.0, 0.0]})
    result = compare_golden(golden, golden, {"plant.fpa_rad": 1.0, "plant.q_rad_s": 1.0})
    missing = [c for c in result["columns"] if c["column"] == "plant.q_rad_s"]
    assert missing and not missing[0]["passed"]
