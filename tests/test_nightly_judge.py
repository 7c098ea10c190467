"""Verdicts of the nightly judge on constructed tables and metrics (pure functions, no flight)."""

import numpy as np
import pandas as pd

from cosim.infra.units import RAD_PER_DEG
from cosim.nightly.judge import PASSING, compare_golden, compare_metrics, judge

RATE_HZ = 120


def _table(n=600, fpa_offset_rad=0.0, rate_hz=RATE_HZ, start=0):
    t = np.arange(start, start + n) / rate_hz  # time from an integer counter, as the loop makes it
    fpa = 0.05 * np.sin(0.5 * t) + fpa_offset_rad
    return pd.DataFrame(
        {"time_s": t, "plant.fpa_rad": fpa, "plant.vtas_mps": 92.6 + 0.1 * np.cos(t)}
    )


def _baseline(table, **metrics):
    return {
        "scenario_hash": "h1",
        "metrics": metrics or {"fpa_max_error_deg": 0.2},
        "tubes": {"plant.fpa_rad": 0.02 * RAD_PER_DEG, "plant.vtas_mps": 0.05},
    }


def test_thresholds_pass_and_a_broken_one_fails_with_its_reason():
    ok = judge("s", "ok", "", {"fpa_max_error_deg": 0.2}, {"fpa_max_error_deg": 0.5})
    assert ok.status == "pass" and ok.passed
    bad = judge("s", "ok", "", {"fpa_max_error_deg": 0.2}, {"fpa_max_error_deg": 0.1})
    assert bad.status == "fail" and not bad.passed
    assert any("fpa_max_error_deg" in r and "0.1" in r for r in bad.reasons)


def test_missing_or_nan_metric_fails_its_threshold():
    assert judge("s", "ok", "", {}, {"fpa_max_error_deg": 0.5}).status == "fail"
    assert (
        judge("s", "ok", "", {"fpa_max_error_deg": float("nan")}, {"fpa_max_error_deg": 0.5}).status
        == "fail"
    )


def test_a_run_that_did_not_finish_fails_even_without_thresholds():
    v = judge("s", "diverged", "stall at 12.3 s", {}, {})
    assert v.status == "fail" and "stall" in v.reasons[0]


def test_expected_failure_passes_the_night_and_an_unexpected_pass_is_fixed():
    xfail = judge("s", "diverged", "lost control", {}, {}, expect="fail")
    assert xfail.status == "xfail" and xfail.passed and not xfail.reasons
    fixed = judge(
        "s", "ok", "", {"fpa_max_error_deg": 0.2}, {"fpa_max_error_deg": 0.5}, expect="fail"
    )
    assert fixed.status == "fixed?" and "fixed" in fixed.notes[0]
    assert "fixed?" in PASSING  # reported, but not a failure of the night


def test_metric_regression_and_improvement_against_baseline():
    table = _table()
    base = _baseline(table, fpa_max_error_deg=0.2)
    # 0.2 -> 0.25 is 25 % worse, beyond the 5 % default tolerance
    worse = judge("s", "ok", "", {"fpa_max_error_deg": 0.25}, {}, scenario_hash="h1", baseline=base)
    assert worse.status == "regressed" and "fpa_max_error_deg" in worse.reasons[0]
    better = judge("s", "ok", "", {"fpa_max_error_deg": 0.1}, {}, scenario_hash="h1", baseline=base)
    assert better.status == "improved"
    # 0.2 -> 0.205 is 2.5 %, inside the 5 % tolerance
    same = judge("s", "ok", "", {"fpa_max_error_deg": 0.205}, {}, scenario_hash="h1", baseline=base)
    assert same.status == "pass"


def test_changed_scenario_hash_skips_the_baseline_with_a_note():
    base = _baseline(_table(), fpa_max_error_deg=0.2)
    v = judge("s", "ok", "", {"fpa_max_error_deg": 0.9}, {}, scenario_hash="other", baseline=base)
    assert v.status == "pass" and "hash" in v.notes[0]


def test_golden_series_inside_tube_passes_and_outside_regresses_at_the_right_time():
    golden = _table()
    same = compare_golden(_table(), golden, {"plant.fpa_rad": 0.02 * RAD_PER_DEG})
    assert same["grid_ok"] and all(c["passed"] for c in same["columns"])
    drifted = _table()
    step_row = 300
    drifted.loc[step_row:, "plant.fpa_rad"] += 0.1 * RAD_PER_DEG  # five times the 0.02 deg tube
    v = judge(
        "s",
        "ok",
        "",
        {"fpa_max_error_deg": 0.2},
        {},
        scenario_hash="h1",
        baseline=_baseline(golden, fpa_max_error_deg=0.2),
        table=drifted,
        golden=golden,
    )
    assert v.status == "regressed"
    fpa = [c for c in v.golden["columns"] if c["column"] == "plant.fpa_rad"][0]
    assert fpa["first_exit_time_s"] == drifted["time_s"].iloc[step_row]
    assert any("plant.fpa_rad" in r for r in v.reasons)


def test_changed_time_grid_is_a_failure_not_a_pass():
    golden = _table(n=600)
    for other in (_table(n=599), _table(n=1200, rate_hz=240), _table(n=600, start=1)):
        v = judge(
            "s",
            "ok",
            "",
            {"fpa_max_error_deg": 0.2},
            {},
            scenario_hash="h1",
            baseline=_baseline(golden, fpa_max_error_deg=0.2),
            table=other,
            golden=golden,
        )
        assert v.status == "fail" and not v.passed
        assert "time grid changed" in v.reasons[0]


def test_nan_in_tonights_series_is_outside_the_tube():
    golden = _table()
    broken = _table()
    broken.loc[10, "plant.fpa_rad"] = np.nan
    result = compare_golden(broken, golden, {"plant.fpa_rad": 1.0})
    assert not result["columns"][0]["passed"]


def test_either_way_metrics_regress_on_any_change():
    changes = compare_metrics({"altitude_change_m": 50.0}, {"altitude_change_m": 100.0})
    assert changes[0]["change"] == "regressed"


def test_the_runs_own_verdict_is_the_nights_default_limits_included():
    # metrics.json as cosim.analysis.metrics writes it: the scenario's thresholds met, a default
    # limit failed.
    metrics = {
        "status": "ok",
        "passed": False,
        "fpa_max_error_deg": 0.2,
        "elevator_osc_growth": 0.08,
        "thresholds": {
            "fpa_max_error_deg": {"limit": 0.5, "value": 0.2, "pass": True, "source": "scenario"},
            "elevator_osc_growth": {
                "limit": 0.05,
                "value": 0.08,
                "pass": False,
                "source": "default",
            },
        },
        "failure_reasons": [
            "elevator oscillates +-6.4 deg at 0.48 Hz, growing 8 % a cycle: above the "
            "5 % a cycle growth limit (default)"
        ],
    }
    v = judge("s", "ok", "", metrics, {"fpa_max_error_deg": 0.5})
    assert v.status == "fail" and v.reasons == metrics["failure_reasons"]
    assert {c["metric"]: c["source"] for c in v.thresholds} == {
        "fpa_max_error_deg": "scenario",
        "elevator_osc_growth": "default",
    }
    # A known limit failing for the default is an expected failure, not news.
    assert judge("s", "ok", "", metrics, {}, expect="fail").status == "xfail"
    # The run status is said once, not twice, when the run's reasons repeat it.
    lost = dict(
        metrics, failure_reasons=["run diverged: stall at 44 s"] + metrics["failure_reasons"]
    )
    v = judge("s", "diverged", "stall at 44 s", lost, {})
    assert v.reasons[0] == "run diverged: stall at 44 s" and len(v.reasons) == 2
