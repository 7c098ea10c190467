"""The nightly suite end to end on the real airframe: thresholds, expected failures, baseline
acceptance, golden-series regression, a changed time grid and an interrupted night.

Night 1 is the session's shared short night (tests/conftest.py, ``short_night``: five 6 s scenarios
on two workers); this file adds two short nights of its own. Budget: about a minute beside the
shared night.
"""

import shutil
import signal
import sqlite3
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from processes import signal_when
from test_nightly_helpers import GENEROUS, cosim, summary, write_scenario

from cosim.infra.units import RAD_PER_DEG
from cosim.nightly.history import History
from cosim.nightly.junit import read_verdicts

# Not in `make test-fast` (issue 22): the real short night.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def night1(short_night, tmp_path_factory):
    """Night 1: two clean cases, one broken threshold, an expected failure and an unexpected pass.

    The shared night, read as it is; its history is copied here, so the baseline accepted below and
    the nights after it write this module's copy, and the baseline goes to this module's own folder
    (not the committed baselines/: the test accepts its own).
    """
    root = tmp_path_factory.mktemp("nightly")
    history = root / "history.sqlite"
    shutil.copy(short_night["history"], history)
    return {**short_night, "root": root, "history": history, "base_root": root / "baselines"}


def test_broken_threshold_fails_the_night_with_the_reason_in_summary(night1):
    assert night1["proc"].returncode == 1, night1["proc"].stderr
    data, by_name = summary(night1["out"])
    assert data["exit_status"] == 1
    broken = by_name["broken"]
    assert broken["status"] == "fail"
    assert any("fpa_max_error_deg" in r for r in broken["reasons"])
    assert broken["run_status"] == "ok"  # it flew; only the threshold failed
    assert (
        night1["out"] / broken["run_dir"] / "timeseries.parquet"
    ).exists()  # data kept for inspection
    assert by_name["clean_a"]["status"] == "pass" and not by_name["clean_a"]["reasons"]
    assert by_name["clean_a"]["metrics"]["fpa_max_error_deg"] < GENEROUS["fpa_max_error_deg"]


def test_expected_failure_passes_and_unexpected_pass_is_reported_fixed(night1):
    _, by_name = summary(night1["out"])
    assert by_name["known_limit"]["status"] == "xfail"
    assert by_name["maybe_fixed"]["status"] == "fixed?"
    assert "fixed" in by_name["maybe_fixed"]["notes"][0]


def test_history_has_one_row_per_scenario_and_a_complete_night(night1):
    with History(night1["history"]) as h:
        (night,) = h.nights()
        assert (
            night["state"] == "complete" and night["git_revision"] and night["packages"]["jsbsim"]
        )
        rows = h.results(night["id"])
    assert sorted(r["name"] for r in rows) == [
        "broken",
        "clean_a",
        "clean_b",
        "known_limit",
        "maybe_fixed",
    ]
    assert all(r["scenario_hash"] and r["metrics"] for r in rows)


def test_index_links_each_report_and_shows_validity_and_coverage(night1):
    text = (night1["out"] / "index.html").read_text(encoding="utf-8")
    data, by_name = summary(night1["out"])
    for name, item in by_name.items():
        assert name in text
        assert item["report"] and f'href="{item["report"]}"' in text
        assert (night1["out"] / item["report"]).exists()
        assert item["validity"]["signals"]["fpa"]["max_abs_error"] is not None
        assert item["coverage"]["lambda_max"] == pytest.approx(
            0.0, abs=1e-15
        )  # no fault flown: K = 0
    assert 'id="validity"' in text and 'id="coverage"' in text and "data:image/png;base64," in text


@pytest.fixture(scope="module")
def accepted(night1):
    proc = cosim(
        "baseline",
        "accept",
        night1["out"],
        "--reason",
        "first night of the test",
        "--history",
        night1["history"],
        "--baseline-root",
        night1["base_root"],
    )
    return {**night1, "accept": proc, "baseline": night1["base_root"] / "default"}


def test_baseline_accept_is_recorded_with_when_and_why(accepted):
    assert accepted["accept"].returncode == 0, accepted["accept"].stderr
    with History(accepted["history"]) as h:
        (b,) = h.baselines("default")
    assert b["reason"] == "first night of the test" and b["accepted_at"]
    # expected-failure cases are not promoted; every case that flew and should pass is
    assert sorted(b["scenarios"]) == ["broken", "clean_a", "clean_b"]
    assert (accepted["baseline"] / "golden" / "clean_a.parquet").exists()


@pytest.fixture(scope="module")
def night2(accepted):
    """Night 2 against the baseline, after tampering with two golden series."""
    gold = accepted["baseline"] / "golden"
    a = pd.read_parquet(gold / "clean_a.parquet")
    shift_from = 3.0
    a.loc[a["time_s"] >= shift_from, "plant.fpa_rad"] += np.float32(
        0.2 * RAD_PER_DEG
    )  # 10x the 0.02 deg tube
    a.to_parquet(gold / "clean_a.parquet", index=False)
    b = pd.read_parquet(gold / "clean_b.parquet")
    b.iloc[:-1].to_parquet(gold / "clean_b.parquet", index=False)  # one sample fewer: another grid
    scen2 = accepted["root"] / "scenarios2"
    scen2.mkdir()
    for name in ("clean_a", "clean_b"):
        shutil.copy(accepted["scen"] / f"{name}.toml", scen2 / f"{name}.toml")
    proc = cosim(
        "nightly",
        scen2,
        "--out",
        accepted["root"] / "night2",
        "--history",
        accepted["history"],
        "--baseline",
        "default",
        "--baseline-root",
        accepted["base_root"],
        "--workers",
        2,
    )
    return {
        **accepted,
        "scen2": scen2,
        "out2": accepted["root"] / "night2",
        "proc2": proc,
        "shift_from": shift_from,
        "first_shifted": float(a.loc[a["time_s"] >= shift_from, "time_s"].iloc[0]),
    }


def test_golden_regression_and_changed_grid_are_caught(night2):
    assert night2["proc2"].returncode == 1, night2["proc2"].stderr
    _, by_name = summary(night2["out2"])
    a, b = by_name["clean_a"], by_name["clean_b"]
    assert a["status"] == "regressed"
    fpa = [c for c in a["golden"]["columns"] if c["column"] == "plant.fpa_rad"][0]
    assert fpa["first_exit_time_s"] == night2["first_shifted"]
    assert b["status"] == "fail" and "time grid changed" in b["reasons"][0]
    # the untampered columns of clean_a still match the golden run: the flight is reproducible
    others = [c for c in a["golden"]["columns"] if c["column"] != "plant.fpa_rad"]
    assert others and all(c["passed"] for c in others)


def test_second_night_reports_what_changed_and_trends_span_both(night2):
    data, _ = summary(night2["out2"])
    changes = data["changes"]
    assert changes["previous"]["id"] == 1
    assert sorted(changes["scenarios_removed"]) == ["broken", "known_limit", "maybe_fixed"]
    assert changes["scenarios_changed"] == []  # same files, same hashes
    with History(night2["history"]) as h:
        assert {r["night_id"] for r in h.trends()} == {1, 2}


def test_interrupted_night_is_partial_and_left_out_of_trends(night2):
    out3 = night2["root"] / "night3"
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "nightly",
        str(night2["scen2"]),
        "--out",
        str(out3),
        "--history",
        str(night2["history"]),
        "--baseline-root",
        str(night2["base_root"]),
        "--workers",
        "1",
    ]

    def first_result_recorded(proc):
        with sqlite3.connect(night2["history"], timeout=30) as db:
            return db.execute("SELECT COUNT(*) FROM results WHERE night_id = 3").fetchone()[0] >= 1

    # Ctrl-C while the second scenario flies; 300 s guards against a hung child, not a timing
    # assertion.
    _, returncode = signal_when(
        cmd,
        first_result_recorded,
        sig=signal.SIGINT,
        within_s=300,
        poll_s=0.05,
        exit_within_s=120,
        what="the first result of the night to interrupt",
        stderr=subprocess.DEVNULL,
    )
    assert returncode != 0
    with History(night2["history"]) as h:
        night = h.night(3)
        assert night["state"] == "partial" and "interrupted after 1 of 2" in night["note"]
        assert len(h.results(3)) == 1  # its one row is kept, marked
        assert 3 not in {r["night_id"] for r in h.trends()}
    data, _ = summary(out3)
    assert data["night"]["state"] == "partial" and data["exit_status"] == 1
    assert "PARTIAL NIGHT" in (out3 / "index.html").read_text(encoding="utf-8")
    # The CI files say so too: the one result recorded, the night partial, the job failed.
    assert len(read_verdicts(out3 / "junit.xml")) == 1
    assert 'name="night.state" value="partial"' in (out3 / "junit.xml").read_text(encoding="utf-8")
    answer = (out3 / "summary.md").read_text(encoding="utf-8").splitlines()[0]
    assert answer.startswith("## cosim nightly: **failed** (exit status 1) — night partial: ")
    assert "interrupted after 1 of 2" in answer


def test_bad_input_is_exit_2_and_writes_nothing(tmp_path):
    scen = tmp_path / "scenarios"
    write_scenario(scen, "ok_case", GENEROUS)
    (scen / "bad.toml").write_text('[scenario]\nname = "bad"\nverifies = "x"\nduration_s = -1.0\n')
    proc = cosim("nightly", scen, "--out", tmp_path / "out", "--history", tmp_path / "h.sqlite")
    assert proc.returncode == 2
    assert "bad.toml" in proc.stderr and "duration_s" in proc.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "h.sqlite").exists()
    (scen / "bad.toml").unlink()
    missing = cosim(
        "nightly",
        scen,
        "--out",
        tmp_path / "out",
        "--history",
        tmp_path / "h.sqlite",
        "--baseline",
        "never_accepted",
    )
    assert missing.returncode == 2 and "never_accepted" in missing.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "h.sqlite").exists()
    accept = cosim("baseline", "accept", tmp_path, "--history", tmp_path / "h.sqlite")
    assert accept.returncode == 2 and "summary.json" in accept.stderr
