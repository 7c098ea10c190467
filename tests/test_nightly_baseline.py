"""The committed baseline (baselines/default) is what a fresh clone's nightly regresses against.

CI's short nightly flies the shipped scenarios the baseline lists (the ones expected to pass),
copied as they are; the shipped expected failures are left out because they are never compared with
a baseline, and they are over half of the night's flight time (428 of 778 s flown). That every
shipped scenario expected to pass is in the baseline, with its current hash, is checked without
flying. Then two of them fly again against a tampered copy of the baseline. Budget: 7 flights (470 s
flown) on two workers, about a minute on an idle machine, two to three on a loaded one.
"""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from test_nightly_helpers import cosim, summary

from cosim import PROJECT_ROOT
from cosim.config.scenario import load_scenario
from cosim.nightly.baseline import BASELINE_ROOT, GOLDEN_EVERY, golden_rows, load_baseline
from cosim.nightly.judge import DEFAULT_TUBES, compare_golden
from cosim.nightly.night import discover

# Not in `make test-fast` (issue 22): real nights and baseline acceptances.
pytestmark = pytest.mark.slow

COMMITTED = BASELINE_ROOT / "default"
SCENARIOS = PROJECT_ROOT / "scenarios"


def _committed():
    baseline = load_baseline(COMMITTED)
    assert baseline is not None, (
        "baselines/default is missing: regenerate it (docs/nightly.md, 'Baseline')"
    )
    return baseline


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """CI's short nightly: the shipped scenarios against the committed baseline, outputs in tmp."""
    root = tmp_path_factory.mktemp("shipped")
    scen = root / "scenarios"
    scen.mkdir()
    for entry in _committed()["scenarios"].values():
        shutil.copy(SCENARIOS / entry["scenario_file"], scen / entry["scenario_file"])
    # The LQR scenarios name their controller file relative to themselves (../controllers/).
    shutil.copytree(SCENARIOS.parent / "controllers", root / "controllers")
    proc = cosim(
        "nightly", scen, "--out", root / "night", "--history", root / "h.sqlite", "--workers", 2
    )
    return {"root": root, "out": root / "night", "history": root / "h.sqlite", "proc": proc}


def test_baseline_lists_every_shipped_scenario_expected_to_pass_with_its_current_hash():
    expected_pass = {sc.name: sc.hash for _, sc in discover(SCENARIOS) if sc.expect != "fail"}
    # a new or changed scenario must be accepted into the baseline (docs/nightly.md, "Baseline")
    assert {n: e["scenario_hash"] for n, e in _committed()["scenarios"].items()} == expected_pass


def test_shipped_night_compares_every_passing_scenario_with_its_golden_series(shipped):
    assert shipped["proc"].returncode == 0, shipped["proc"].stderr[-3000:]
    data, by_name = summary(shipped["out"])
    assert set(by_name) == set(_committed()["scenarios"])
    assert data["night"]["baseline"] == "default"
    for name in by_name:
        entry = by_name[name]
        assert entry["status"] == "pass", (name, entry["reasons"])
        assert not entry["notes"], (
            name,
            entry["notes"],
        )  # neither "no baseline" nor "scenario changed"
        assert entry["metric_changes"] and all(
            c["change"] == "same" for c in entry["metric_changes"]
        )
        golden = entry["golden"]
        assert golden["grid_ok"], (name, golden)
        assert sorted(c["column"] for c in golden["columns"]) == sorted(DEFAULT_TUBES)
        assert all(c["passed"] for c in golden["columns"]), (name, golden)
    assert "baseline “default” accepted" in (shipped["out"] / "index.html").read_text(
        encoding="utf-8"
    )


def test_committed_golden_files_are_small_and_at_the_golden_rows(shipped):
    baseline = _committed()
    total_bytes = sum(p.stat().st_size for p in COMMITTED.rglob("*") if p.is_file())
    # The size budget: 30 Hz float32 columns are ~0.1 MB per minute flown; "a few MB" in all.
    assert total_bytes < 3e6, total_bytes
    for name, entry in baseline["scenarios"].items():
        golden = pd.read_parquet(COMMITTED / entry["golden"])
        run = pd.read_parquet(shipped["out"] / "runs" / name / "timeseries.parquet")
        rows = golden_rows(len(run), GOLDEN_EVERY)
        assert entry["golden_every"] == GOLDEN_EVERY
        assert np.array_equal(
            golden["time_s"].to_numpy(), run["time_s"].to_numpy()[rows]
        )  # exact grid
        assert golden["time_s"].dtype == np.float64
        assert all(golden[c].dtype == np.float32 for c in DEFAULT_TUBES)


def test_committed_baseline_names_no_machine_path():
    text = (COMMITTED / "baseline.json").read_text(encoding="utf-8")
    data = json.loads(text)

    def strings(obj):
        if isinstance(obj, dict):
            for v in obj.values():
                yield from strings(v)
        elif isinstance(obj, list):
            for v in obj:
                yield from strings(v)
        elif isinstance(obj, str):
            yield obj

    assert not [s for s in strings(data) if s.startswith("/") or "\\" in s]
    assert str(PROJECT_ROOT) not in text
    assert data["git_revision"] and data["accepted_at"] and data["reason"]


def test_accept_rebuilds_the_folder_and_drops_scenarios_no_longer_flown(shipped, tmp_path):
    root = tmp_path / "baselines"
    shutil.copytree(COMMITTED, root / "default")
    old = json.loads((root / "default" / "baseline.json").read_text(encoding="utf-8"))
    gone = dict(next(iter(old["scenarios"].values())), golden="golden/retired_case.parquet")
    old["scenarios"]["retired_case"] = gone
    shutil.copy(
        root / "default" / next(iter(old["scenarios"].values()))["golden"],
        root / "default" / "golden" / "retired_case.parquet",
    )
    (root / "default" / "baseline.json").write_text(json.dumps(old), encoding="utf-8")
    proc = cosim(
        "baseline",
        "accept",
        shipped["out"],
        "--reason",
        "test",
        "--history",
        tmp_path / "h.sqlite",
        "--baseline-root",
        root,
    )
    assert proc.returncode == 0, proc.stderr
    assert "dropped (not in that night): retired_case" in proc.stdout
    new = load_baseline(root / "default")
    assert "retired_case" not in new["scenarios"]
    assert not (root / "default" / "golden" / "retired_case.parquet").exists()
    assert sorted(p.name for p in root.iterdir()) == ["default"]  # no partial or old folder left
    assert sorted(p.name for p in (root / "default" / "golden").iterdir()) == sorted(
        f"{n}.parquet" for n in new["scenarios"]
    )
    # accepting tonight gives the committed entries again: same scenarios and scenario hashes
    committed = _committed()
    assert {n: e["scenario_hash"] for n, e in new["scenarios"].items()} == {
        n: e["scenario_hash"] for n, e in committed["scenarios"].items()
    }


def test_accept_keeps_the_entry_of_a_run_that_did_not_finish_and_none_for_an_expected_failure(
    shipped, tmp_path
):
    night = tmp_path / "night"
    night.mkdir()
    (night / "runs").symlink_to(shipped["out"] / "runs")
    data = json.loads((shipped["out"] / "summary.json").read_text(encoding="utf-8"))
    by_name = {s["name"]: s for s in data["scenarios"]}
    by_name["nominal"]["run_status"] = "diverged"  # as a night where nominal did not fly to the end
    by_name["loe"]["expect"] = "fail"  # as a night where loe is marked a known limit
    (night / "summary.json").write_text(json.dumps(data), encoding="utf-8")
    root = tmp_path / "baselines"
    shutil.copytree(COMMITTED, root / "default")
    proc = cosim(
        "baseline", "accept", night, "--history", tmp_path / "h.sqlite", "--baseline-root", root
    )
    assert proc.returncode == 0, proc.stderr
    assert "nominal (run status diverged; its earlier entry is kept)" in proc.stdout
    new = load_baseline(root / "default")
    assert (
        "loe" not in new["scenarios"] and not (root / "default" / "golden" / "loe.parquet").exists()
    )
    assert new["scenarios"]["nominal"] == _committed()["scenarios"]["nominal"]
    assert (root / "default" / "golden" / "nominal.parquet").read_bytes() == (
        COMMITTED / "golden" / "nominal.parquet"
    ).read_bytes()


@pytest.fixture(scope="module")
def tampered(tmp_path_factory):
    """A second night: nominal against a copy of the baseline whose FPA golden series is shifted,
    and stab_runaway from a copy of its file with one value changed (runaway 1.0 -> 0.8 deg/s).

    Run from a scratch working directory without --out, so the default output folder is exercised
    too.
    """
    root = tmp_path_factory.mktemp("tampered")
    base_root = root / "baselines"
    shutil.copytree(COMMITTED, base_root / "default")
    golden_path = base_root / "default" / "golden" / "nominal.parquet"
    golden = pd.read_parquet(golden_path)
    shift_from_s = 20.0
    shifted = golden["time_s"] >= shift_from_s
    # twice the 0.02 deg tube: what a code or airframe change that moves the FPA by 0.04 deg looks
    # like
    golden.loc[shifted, "plant.fpa_rad"] += np.float32(2 * DEFAULT_TUBES["plant.fpa_rad"])
    golden.to_parquet(golden_path, index=False)
    scen = root / "scenarios"
    scen.mkdir()
    shutil.copy(SCENARIOS / "nominal.toml", scen / "nominal.toml")
    text = (SCENARIOS / "stab_runaway.toml").read_text(encoding="utf-8")
    changed = text.replace("rate_deg_s = 1.0 ", "rate_deg_s = 0.8 ")
    assert changed != text
    (scen / "stab_runaway.toml").write_text(changed, encoding="utf-8")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")])
        ),
    }
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "nightly",
            str(scen),
            "--history",
            str(root / "h.sqlite"),
            "--baseline-root",
            str(base_root),
            "--workers",
            "2",
        ],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    outs = (
        sorted((root / "reports" / "nightly").glob("*"))
        if (root / "reports" / "nightly").exists()
        else []
    )
    return {
        "root": root,
        "proc": proc,
        "outs": outs,
        "base_root": base_root,
        "first_shifted_s": float(golden.loc[shifted, "time_s"].iloc[0]),
    }


def test_a_golden_series_beyond_its_tube_is_regressed_exit_1(tampered):
    assert tampered["proc"].returncode == 1, tampered["proc"].stderr[-3000:]
    assert len(tampered["outs"]) == 1  # the default --out: one folder under reports/nightly/
    _, by_name = summary(tampered["outs"][0])
    nominal = by_name["nominal"]
    assert nominal["status"] == "regressed"
    columns = {c["column"]: c for c in nominal["golden"]["columns"]}
    assert columns["plant.fpa_rad"]["first_exit_time_s"] == tampered["first_shifted_s"]
    assert any("plant.fpa_rad left the golden tube" in r for r in nominal["reasons"])
    assert all(
        c["passed"] for n, c in columns.items() if n != "plant.fpa_rad"
    )  # the rest still matches


def test_a_changed_scenario_file_resets_its_comparison_only(tampered):
    _, by_name = summary(tampered["outs"][0])
    runaway = by_name["stab_runaway"]
    assert runaway["status"] == "pass", runaway["reasons"]
    assert any("scenario changed since the baseline" in n for n in runaway["notes"])
    assert runaway["golden"] == {} and runaway["metric_changes"] == []
    # the reset matters: the changed flight is outside the golden tube, so compared it would regress
    base = load_baseline(tampered["base_root"] / "default")
    golden = pd.read_parquet(
        tampered["base_root"] / "default" / base["scenarios"]["stab_runaway"]["golden"]
    )
    table = pd.read_parquet(tampered["outs"][0] / runaway["run_dir"] / "timeseries.parquet")
    table = table.iloc[golden_rows(len(table), GOLDEN_EVERY)].reset_index(drop=True)
    assert not all(c["passed"] for c in compare_golden(table, golden)["columns"])
    # the unchanged copy (nominal, from another folder) kept its hash and was compared
    assert (
        load_scenario(tampered["root"] / "scenarios" / "nominal.toml").hash
        == base["scenarios"]["nominal"]["scenario_hash"]
    )
    assert by_name["nominal"]["golden"]["grid_ok"]


def test_a_missing_golden_series_is_bad_input_not_a_pass(tmp_path):
    scen = tmp_path / "scenarios"
    scen.mkdir()
    shutil.copy(SCENARIOS / "nominal.toml", scen / "nominal.toml")
    root = tmp_path / "baselines"
    shutil.copytree(COMMITTED, root / "default")
    (root / "default" / "golden" / "nominal.parquet").unlink()
    out, history = tmp_path / "out", tmp_path / "h.sqlite"
    proc = cosim("nightly", scen, "--out", out, "--history", history, "--baseline-root", root)
    assert proc.returncode == 2 and "nominal.parquet" in proc.stderr and "missing" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not history.exists()
    data = json.loads((root / "default" / "baseline.json").read_text(encoding="utf-8"))
    del data["scenarios"]["nominal"]["golden"]  # listed, but no golden series named at all
    (root / "default" / "baseline.json").write_text(json.dumps(data), encoding="utf-8")
    proc = cosim("nightly", scen, "--out", out, "--history", history, "--baseline-root", root)
    assert proc.returncode == 2 and "scenarios.nominal.golden" in proc.stderr
    assert not out.exists() and not history.exists()
