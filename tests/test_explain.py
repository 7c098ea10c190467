"""``cosim explain``: the assumption ladder flown on real runs, with answers known in advance.

Each known answer is a flight built so that one assumption of the paper's linear model is the one
that breaks (issue 14, section 4). The rungs are real JSBSim and linear flights; nothing is mocked.
"""

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from shortened import copy_shortened

from cosim.cli import main as cli_main
from cosim.config.scenario import load_scenario, scenario_from_dict
from cosim.explain.explanation import explain_run
from cosim.explain.ladder import EFFECTS
from cosim.infra.outputs import is_output
from cosim.runs.runner import run_scenario

# Not in `make test-fast` (issue 22): the explain ladder's 17 flights per run.
pytestmark = pytest.mark.slow

GAP_SIGNALS = ("fpa", "alpha", "vtas", "elevator", "stabilizer")


def _scenario_file(folder, name, body):
    path = Path(folder) / f"{name}.toml"
    path.write_text(f'[scenario]\nname = "{name}"\n' + body, encoding="utf-8")
    return path


def _run(tmp_path, path):
    scenario = load_scenario(path)
    run_dir = tmp_path / "runs" / scenario.name
    run_scenario(scenario, out_dir=run_dir, progress=False, write_report=False)
    return run_dir


def _effect(view, name):
    return next(e for e in view["effects"] if e["name"] == name)


# ---------------------------------------------------------------------------------------------
# Known answers


def test_small_step_every_effect_is_small(tmp_path):
    """A 0.5 deg FPA step stays where the linearization holds: every effect's gap is below 0.05 deg
    in both views, and the shares of each view add up to one."""
    path = _scenario_file(
        tmp_path,
        "small_step",
        """
verifies = "a 0.5 deg step, inside the linear range"
duration_s = 30.0
[actuators.stabilizer]
rate_limit_deg_s = 15.0
[[reference.fpa]]
time_s = 5.0
fpa_deg = 0.5
""",
    )
    explain = explain_run(_run(tmp_path, path), workers=1, write_report=False)
    for view in ("closed_loop", "lock_step"):
        effects = explain[view]["effects"]
        assert [e["name"] for e in effects] == list(
            EFFECTS if view == "closed_loop" else EFFECTS[2:]
        )
        for e in effects:
            assert e["fpa_max_gap_deg"] < 0.05, (view, e)
        assert math.isclose(sum(e["share"] for e in effects), 1.0, rel_tol=1e-12)
    # No fault: the fault model's rung is the rung below it, bit for bit.
    assert _effect(explain["closed_loop"], "fault_model")["fpa_max_gap_deg"] == 0.0
    assert explain["lock_step"]["drive_error_deg"] == 0.0


def test_stabilizer_rate_limit_carries_the_closed_loop_gap(tmp_path):
    """elev_jam_slow_stab: the elevator jammed, the B747's 1 deg/s stabilizer alone rides its rate
    limit through the 3 deg climb and back (every rung stays in the envelope over these 30 s). The
    design model has no limits, so actuator_limits carries most of the closed-loop gap. Flown on two
    local worker processes (the parallel path)."""
    copy_shortened(["elev_jam_slow_stab"], tmp_path / "sc", 30.0)
    explain = explain_run(
        _run(tmp_path, tmp_path / "sc" / "elev_jam_slow_stab.toml"), workers=2, write_report=False
    )
    closed = explain["closed_loop"]
    assert [r["status"] for r in closed["rungs"]] == ["ok"] * 7
    assert closed["dominant"] == "actuator_limits"
    assert _effect(closed, "actuator_limits")["share"] > 0.5
    assert explain["timing"]["executor"] == {"kind": "local", "workers": 2}


def test_loss_of_effectiveness_is_the_fault_model_in_lock_step(tmp_path):
    """The airframe's loss of effectiveness scales the stabilizer's whole moment, trim share
    included; the paper's scales the deviation only: fault_model carries most of the lock-step
    gap."""
    copy_shortened(["loe"], tmp_path / "sc", 25.0)
    explain = explain_run(
        _run(tmp_path, tmp_path / "sc" / "loe.toml"), workers=1, write_report=False
    )
    lock = explain["lock_step"]
    assert lock["dominant"] == "fault_model"
    assert _effect(lock, "fault_model")["share"] > 0.5
    assert lock["one_at_a_time_dominant"] == "fault_model"
    assert lock["not_applicable"] == ["actuator_dynamics", "actuator_limits"]


def test_long_climb_is_the_atmosphere(tmp_path):
    """A long 3 deg climb (~250 m in 90 s) leaves the trim density and thrust lapse behind:
    atmosphere dominates both views."""
    copy_shortened(["long_climb"], tmp_path / "sc", 90.0)
    explain = explain_run(
        _run(tmp_path, tmp_path / "sc" / "long_climb.toml"), workers=1, write_report=False
    )
    for view in ("closed_loop", "lock_step"):
        assert explain[view]["dominant"] == "atmosphere", view
        assert _effect(explain[view], "atmosphere")["share"] > 0.5


# ---------------------------------------------------------------------------------------------
# The parts


@pytest.fixture(scope="module")
def loe_run(tmp_path_factory):
    """A short loe run folder with its report, explained once (read-only for the tests below)."""
    tmp = tmp_path_factory.mktemp("explain_loe")
    copy_shortened(["loe"], tmp / "sc", 20.0)
    scenario = load_scenario(tmp / "sc" / "loe.toml")
    run_dir = tmp / "runs" / "loe"
    run_scenario(scenario, out_dir=run_dir, progress=False)
    pristine = tmp / "pristine"
    shutil.copytree(run_dir, pristine)
    explain = explain_run(run_dir, workers=1, horizon_s=2.5)
    return {"dir": run_dir, "pristine": pristine, "explain": explain, "scenario": scenario}


def test_outputs_and_their_provenance(loe_run):
    run_dir, explain = loe_run["dir"], loe_run["explain"]
    assert json.loads((run_dir / "explain.json").read_text()) == json.loads(json.dumps(explain))
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert {"explain.json", "explain.parquet", "report.html"} <= set(
        manifest["cosim_output"]["files"]
    )
    assert is_output(run_dir, "run")  # a later run may still replace the folder
    assert explain["scenario_hash"] == manifest["scenario_hash"] == loe_run["scenario"].hash
    assert explain["provenance"]["git_revision"] and explain["provenance"]["packages"]
    for view in ("closed_loop", "lock_step"):
        for e in explain[view]["effects"] + explain[view]["one_at_a_time"]:
            for signal in GAP_SIGNALS:
                unit = "mps" if signal == "vtas" else "deg"
                assert f"{signal}_max_gap_{unit}" in e and f"{signal}_rms_gap_{unit}" in e
        for rung in explain[view]["rungs"]:
            assert rung["status"] == "ok"
            if rung.get("trim_error") is not None:
                assert rung["trim_error"] < 1e-9  # every switch is the original at trim
    series = pd.read_parquet(run_dir / "explain.parquet")
    assert len(series) == len(pd.read_parquet(run_dir / "timeseries.parquet"))
    for rung in ("design_model", *EFFECTS):
        assert f"closed_loop.{rung}.fpa_rad" in series
    assert "reinitialized.fpa_rad" in series and "lock_step_without.fault_model.fpa_rad" in series
    assert 'id="explain"' in (run_dir / "report.html").read_text(encoding="utf-8")


def test_rungs_end_at_the_run(loe_run):
    """The closed-loop linear rung with the airframe's actuators is the run's linear_cl twin; the
    lock-step JSBSim rungs move the surfaces exactly as the airframe did."""
    run_dir = loe_run["dir"]
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    series = pd.read_parquet(run_dir / "explain.parquet")
    np.testing.assert_array_equal(
        series["closed_loop.actuator_limits.fpa_rad"], table["linear_cl.fpa_rad"]
    )
    for rung in ("rigid_body", "atmosphere", "aero_nonlinearity"):
        np.testing.assert_array_equal(
            series[f"lock_step.{rung}.stabilizer_rad"], table["plant.stabilizer_rad"]
        )
    # Removing the fault model from the airframe leaves the fault-free part untouched before onset
    # (15 s).
    before = table["time_s"] < 15.0
    np.testing.assert_array_equal(
        series["closed_loop_without.fault_model.fpa_rad"][before], table["plant.fpa_rad"][before]
    )


def test_reinitialized_prediction(loe_run):
    """Restarted every 2.5 s its gap resets; restarted never (H = the run) it is the open-loop
    lock-step prediction itself."""
    from cosim.design.artifact import load_artifact
    from cosim.explain.reinit import reinitialized_prediction
    from cosim.plants.actuators import TrimPoint

    run_dir, explain = loe_run["dir"], loe_run["explain"]
    reinit = explain["reinitialized"]
    assert reinit["horizon_s"] == 2.5 and reinit["segments"] == 8
    assert reinit["fpa_max_gap_deg"] < reinit["open_loop"]["fpa_max_gap_deg"]
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    scenario = scenario_from_dict(manifest["scenario"])
    whole, segments = reinitialized_prediction(
        scenario,
        table,
        load_artifact(run_dir / "design.json"),
        TrimPoint(**manifest["trim"]),
        scenario.duration_s,
    )
    assert segments == 1
    np.testing.assert_allclose(whole["fpa_rad"], table["linear.fpa_rad"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(whole["vtas_mps"], table["linear.vtas_mps"], rtol=0, atol=1e-10)


def test_manifest_scenario_rebuilds_every_shipped_scenario():
    from cosim import PROJECT_ROOT

    for path in sorted(
        (PROJECT_ROOT / "scenarios").rglob("*.toml")
    ):  # the realistic ones: a profile
        scenario = load_scenario(path)
        rebuilt = scenario_from_dict(json.loads(json.dumps(scenario.as_dict())))
        assert rebuilt == scenario and rebuilt.hash == scenario.hash, path.name


# ---------------------------------------------------------------------------------------------
# Bad input: one line, exit 2, nothing written


def _listing(folder):
    return {p.name: p.read_bytes() for p in Path(folder).iterdir()}


def _copy_run(loe_run, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(loe_run["pristine"], folder)
    return folder


@pytest.mark.parametrize(
    "damage, message",
    [
        ("no_folder", "is not a folder"),
        ("a_file", "is not a folder"),
        ("no_manifest", "is not a run folder"),
        ("binary_manifest", "cannot be read as JSON"),
        ("no_design", "the run's design is missing"),
        ("edited_scenario", "scenario_hash"),
        ("other_airframe_files", "other airframe files"),
        ("foreign_explain", "is not the harness's"),
    ],
)
def test_bad_run_folders(loe_run, tmp_path, capsys, damage, message):
    folder = _copy_run(loe_run, tmp_path)
    manifest_path = folder / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    if damage == "no_folder":
        folder = tmp_path / "missing"
    elif damage == "a_file":
        folder = manifest_path
    elif damage == "no_manifest":
        manifest_path.unlink()
    elif damage == "binary_manifest":
        manifest_path.write_bytes(b"\x00\xff\x89PNG")
    elif damage == "no_design":
        (folder / "design.json").unlink()
    elif damage == "edited_scenario":
        manifest["scenario"]["initial"]["mass_kg"] = 250000.0
        manifest_path.write_text(json.dumps(manifest))
    elif damage == "other_airframe_files":
        manifest["airframe_info"]["files"]["aerodynamics.xml"] = "0" * 64
        manifest_path.write_text(json.dumps(manifest))
    elif damage == "foreign_explain":
        (folder / "explain.json").write_text("{}")
    before = _listing(folder) if folder.is_dir() else None
    assert cli_main(["explain", str(folder), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    if before is not None:
        assert _listing(folder) == before


def test_a_read_only_run_folder_is_refused(loe_run, tmp_path, capsys):
    folder = _copy_run(loe_run, tmp_path)
    before = _listing(folder)
    mode = folder.stat().st_mode
    folder.chmod(0o555)
    try:
        assert cli_main(["explain", str(folder)]) == 2
    finally:
        folder.chmod(mode)
    err = capsys.readouterr().err.strip()
    assert "is read-only" in err and "\n" not in err
    assert _listing(folder) == before


def test_bad_horizon_writes_nothing(loe_run, tmp_path, capsys):
    folder = _copy_run(loe_run, tmp_path)
    before = _listing(folder)
    for horizon in ("0", "-1", "nan", "1e9", "0.001"):
        assert cli_main(["explain", str(folder), "--horizon", horizon]) == 2
        assert "--horizon" in capsys.readouterr().err
    assert _listing(folder) == before


def test_an_airframe_without_switches_is_refused(tmp_path, capsys):
    path = _scenario_file(
        tmp_path,
        "uncalibrated",
        """
verifies = "the uncalibrated airframe has no ladder"
duration_s = 5.0
airframe = "b747_ftc_uncalibrated"
""",
    )
    out = tmp_path / "out"
    assert cli_main(["run", str(path), "--explain", "--out", str(out)]) == 2
    assert "no assumption-ladder switches" in capsys.readouterr().err
    assert not out.exists()
    # A finished run of that airframe: explain refuses it, one line, and writes nothing.
    assert cli_main(["run", str(path), "--out", str(out), "--no-report"]) in (0, 1)
    capsys.readouterr()
    before = _listing(out)
    assert cli_main(["explain", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "b747_ftc_uncalibrated" in err and "\n" not in err
    assert _listing(out) == before


def test_run_explain_in_one_go(tmp_path, capsys):
    copy_shortened(["stab_runaway"], tmp_path / "sc", 25.0)
    out = tmp_path / "run"
    status = cli_main(
        [
            "run",
            str(tmp_path / "sc" / "stab_runaway.toml"),
            "--out",
            str(out),
            "--explain",
            "--workers",
            "1",
            "--horizon",
            "3",
        ]
    )
    text = capsys.readouterr().out
    assert status in (0, 1)
    assert "closed loop: total FPA gap" in text and "re-initialized every 3 s" in text
    explain = json.loads((out / "explain.json").read_text())
    assert explain["reinitialized"]["horizon_s"] == 3.0
    assert 'id="explain"' in (out / "report.html").read_text(encoding="utf-8")
    assert is_output(out, "run")


def test_explain_on_dask(loe_run, tmp_path, dask_cluster):
    """The same rungs flown on a real loopback Dask cluster give the same numbers."""
    folder = _copy_run(loe_run, tmp_path)
    explain = explain_run(
        folder, scheduler=dask_cluster.scheduler_address, horizon_s=2.5, write_report=False
    )
    assert explain["timing"]["executor"]["kind"] == "dask"
    local = loe_run["explain"]
    for view in ("closed_loop", "lock_step"):
        assert explain[view]["effects"] == local[view]["effects"]
        assert explain[view]["one_at_a_time"] == local[view]["one_at_a_time"]


def test_nightly_explain_puts_each_dominant_effect_in_the_index(tmp_path):
    """A night with --explain: each run folder gets its explanation, the index its dominant effects;
    a scenario whose airframe has no ladder keeps its verdict and says why it was not explained."""
    scen = copy_shortened(["loe"], tmp_path / "sc", 20.0)
    _scenario_file(
        scen,
        "uncalibrated",
        """
verifies = "the uncalibrated airframe flies; it has no ladder"
duration_s = 5.0
airframe = "b747_ftc_uncalibrated"
""",
    )
    out = tmp_path / "night"
    status = cli_main(
        [
            "nightly",
            str(scen),
            "--out",
            str(out),
            "--history",
            str(tmp_path / "h.sqlite"),
            "--workers",
            "2",
            "--baseline-root",
            str(tmp_path / "no_baselines"),
            "--explain",
        ]
    )
    assert status in (0, 1)
    summary = json.loads((out / "summary.json").read_text())
    entries = {e["name"]: e for e in summary["scenarios"]}
    loe = entries["loe"]["explain"]
    assert loe["lock_step"]["dominant"] == "fault_model" and loe["lock_step"]["share"] > 0.5
    written = json.loads((out / "runs" / "loe" / "explain.json").read_text())
    assert written["lock_step"]["dominant"] == "fault_model"
    assert "no assumption-ladder switches" in entries["uncalibrated"]["explain"]["error"]
    assert entries["uncalibrated"]["run_status"] == "ok"
    assert (out / "runs" / "uncalibrated" / "report.html").exists()
    assert is_output(out / "runs" / "uncalibrated", "run")
    index = (out / "index.html").read_text(encoding="utf-8")
    assert "Dominant effect (closed loop / lock-step)" in index and "fault_model (" in index
    assert "runs/loe/report.html#explain" in index


def test_explained_report_opens_in_a_browser(loe_run, tmp_path):
    """The spliced report opens in headless Chromium with the section's three figures loaded beside
    the run's own, and its tables."""
    from test_browser_reports import render

    before = render(loe_run["pristine"] / "report.html", tmp_path)
    after = render(loe_run["dir"] / "report.html", tmp_path)
    assert after["images"] == before["images"] + 3
    assert after["loaded"] == after["images"] == after["data_images"]
    assert after["tables"] > before["tables"]


def test_ladder_flies_the_runs_input_filter(tmp_path):
    """A run whose controller reads filtered inputs: its closed-loop rungs read them filtered too,
    so
    the linear rung with the airframe's actuators is still the run's linear_cl twin, bit for bit."""
    path = _scenario_file(
        tmp_path,
        "filtered",
        """
verifies = "the ladder flies the run's input filter"
duration_s = 10.0
[controller]
input_filter_hz = 20.0
[actuators.stabilizer]
rate_limit_deg_s = 15.0
[[reference.fpa]]
time_s = 2.0
fpa_deg = 1.0
""",
    )
    run_dir = _run(tmp_path, path)
    explain_run(run_dir, workers=1, write_report=False)
    table = pd.read_parquet(run_dir / "timeseries.parquet")
    series = pd.read_parquet(run_dir / "explain.parquet")
    assert any(c.startswith("filt.") for c in table.columns)
    np.testing.assert_array_equal(
        series["closed_loop.actuator_limits.fpa_rad"], table["linear_cl.fpa_rad"]
    )


def test_the_default_workers_are_two_forked_ones_on_two_cpus_and_one_in_a_worker(monkeypatch):
    import concurrent.futures
    import multiprocessing

    from cosim.commands import explain as explain_command
    from cosim.infra import parallel

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(parallel, "START_METHOD", "fork")
    assert explain_command.default_workers() == 2
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert explain_command.default_workers() == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(parallel, "START_METHOD", "spawn")
    assert explain_command.default_workers() == 1
    # in a pool's worker process: in itself (a worker starts no pool of its own)
    with concurrent.futures.ProcessPoolExecutor(1, multiprocessing.get_context("fork")) as pool:
        assert pool.submit(explain_command.default_workers).result() == 1
