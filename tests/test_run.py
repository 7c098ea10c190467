"""The main job on the real JSBSim airframe: issue 4's acceptance, the run folder, bad input,
divergence and interruption.

The settings the acceptance figures depend on are pinned here as scenario overrides (the shipped
files carry the same values), each with its reason; the measured grid behind them is in
docs/runtime.md.
"""

import contextlib
import io
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from cosim import PROJECT_ROOT
from cosim.analysis.metrics import compute_metrics
from cosim.config.scenario import load_scenario
from cosim.infra.outcomes import RunStatus
from cosim.infra.units import DEG_PER_RAD, RAD_PER_DEG
from cosim.runs.runner import TwinCache, fly_scenario, run_scenario

# Not in `make test-fast` (issue 22): the issue-4 acceptance: full 60 s flights of the paper cases.
pytestmark = pytest.mark.slow

SCEN = PROJECT_ROOT / "scenarios"

# The paper cases' shared flight configuration (the shipped files carry the same values; chosen from
# campaigns/config_study*.toml, scenarios/README.md): a 15 deg/s stabilizer, which the fixed
# allocation (~0.91 of the effort on the stabilizer) needs to hold the elevator jam, and delta =
# 0.25: at 0.15 the closed-loop linear twin and at 0.1 the airframe lose the sampled sigma loop
# (actuator lags, JSBSim's one-frame delay).
SHARED = {"controller.delta": 0.25, "actuators.stabilizer.rate_limit_deg_s": 15.0}


def _fly(name, overrides):
    scenario = load_scenario(SCEN / f"{name}.toml", overrides=overrides)
    with contextlib.redirect_stdout(io.StringIO()):  # JSBSim's start-up banner
        flown = fly_scenario(scenario, progress=False)
    metrics = compute_metrics(
        flown.table, scenario, flown.outcome.as_dict(), surface_limits=flown.surface_limits
    )
    return scenario, flown, metrics


@pytest.fixture(scope="module")
def runaway(tmp_path_factory):
    """stab_runaway flown and written once (its folder is checked below too)."""
    scenario = load_scenario(SCEN / "stab_runaway.toml", overrides=SHARED)
    out = tmp_path_factory.mktemp("runs") / "stab_runaway"
    with contextlib.redirect_stdout(io.StringIO()):
        result = run_scenario(scenario, out, progress=False)
    table = pd.read_parquet(out / "timeseries.parquet")
    return scenario, result, table


def test_stab_runaway_stays_close_to_nominal(runaway):
    scenario, result, table = runaway
    assert result.status == "ok", result.reason
    assert result.metrics["twins"]["nominal"]["status"] == "ok"
    dev = result.metrics["fpa_max_dev_from_nominal_deg"]
    assert dev < 0.5  # issue 4 acceptance
    # The metric is recomputable from the time series.
    recomputed = np.nanmax(np.abs(table["plant.fpa_rad"] - table["nominal.fpa_rad"])) * DEG_PER_RAD
    assert dev == pytest.approx(recomputed, rel=1e-12)


def test_runaway_surface_moves_at_its_rate_to_its_stop(runaway):
    scenario, result, table = runaway
    fault = scenario.faults[0]
    limits = json.loads((result.run_dir / "manifest.json").read_text())["surface_limits"][
        "stabilizer"
    ]
    t = table["time_s"].to_numpy()
    stab = table["plant.stabilizer_rad"].to_numpy()
    start = stab[np.searchsorted(t, fault.start_s)]
    travel_s = (limits["max_rad"] - start) / (fault.rate_deg_s * RAD_PER_DEG)
    assert travel_s > 2.0  # a real run, not a step
    # Mid-travel (clear of the lag's start-up and of the stop) the surface moves at the runaway
    # rate.
    mid = (t > fault.start_s + 1.0) & (t < fault.start_s + travel_s - 1.0)
    slope_deg_s = np.polyfit(t[mid], stab[mid], 1)[0] * DEG_PER_RAD
    # The command ramps at exactly 1 deg/s; behind a 0.1 s lag the position ramps at the same rate
    # after ~0.5 s; 1 % covers the lag's residual curvature over the fitted window.
    assert slope_deg_s == pytest.approx(fault.rate_deg_s, rel=0.01)
    # It reaches the +3 deg stop (one lag time constant after the command) and stays there.
    after = t > fault.start_s + travel_s + 1.0
    assert np.all(
        np.abs(stab[after] - limits["max_rad"]) < 1e-6
    )  # clipped exactly; 1e-6 rad round-off


def test_linear_law_alone_deviates_at_least_twice_as_much(runaway):
    _, result, _ = runaway
    _, flown, metrics = _fly("stab_runaway_rho0", SHARED)
    dev_rho0 = metrics["fpa_max_dev_from_nominal_deg"]
    assert dev_rho0 >= 2.0 * result.metrics["fpa_max_dev_from_nominal_deg"]  # issue 4 acceptance


def test_elevator_jam_stays_close_to_nominal_and_put():
    scenario, flown, metrics = _fly("elev_jam", SHARED)
    assert flown.outcome.status is RunStatus.OK, flown.outcome.reason
    assert metrics["fpa_max_dev_from_nominal_deg"] < 0.5  # issue 4 acceptance
    table = flown.table
    fault = scenario.faults[0]
    t = table["time_s"].to_numpy()
    elev = table["plant.elevator_rad"].to_numpy()
    target = fault.position_deg * RAD_PER_DEG
    reached = np.flatnonzero((t >= fault.start_s) & (np.abs(elev - target) < 0.01 * RAD_PER_DEG))
    assert reached.size, "the elevator never reached its jam position"
    held = elev[reached[0] + 1 :]
    assert held.size > 120 * 30  # held for over 30 s of the 60 s run
    assert np.ptp(held) == 0.0  # JSBSim fail_stuck: not a hair of motion
    # Meanwhile the stabilizer works: the fault-tolerant action the paper's Figure 2 shows.
    assert np.ptp(table["plant.stabilizer_rad"].to_numpy()[reached[0] :]) > 0.5 * RAD_PER_DEG


def test_long_climb_sags_below_the_linear_prediction():
    """Measured, not tuned: the airframe's FPA settles below the command in a long climb while the
    closed-loop linear model flies it; the figures are printed for the README."""
    _, flown, metrics = _fly("long_climb", {**SHARED, "scenario.duration_s": 60.0})
    table = flown.table
    steady = (table["time_s"] > 25.0) & (table["time_s"] <= 60.0)
    sag_air = (
        float(np.mean(table["ref.fpa_rad"][steady] - table["plant.fpa_rad"][steady])) * DEG_PER_RAD
    )
    sag_lin = (
        float(np.mean(table["ref.fpa_rad"][steady] - table["linear_cl.fpa_rad"][steady]))
        * DEG_PER_RAD
    )
    climb_m = float(table["plant.altitude_m"].iloc[-1] - table["plant.altitude_m"].iloc[0])
    print(
        f"long climb: sag airframe {sag_air:.3f} deg, linear {sag_lin:.3f} deg, climb "
        f"{climb_m:.0f} m"
    )
    assert climb_m > 150.0  # it really climbed
    # 0.05 deg is well above the recorded round-off and the linear twin's mean tracking error on
    # its own model (~0.02 deg); the airframe's sag is measured at several times that.
    assert sag_air > sag_lin + 0.05


def test_a_stabilizer_too_slow_for_the_allocation_is_named_in_the_summary(tmp_path):
    # The airframe's own 1 deg/s stabilizer under the paper's fixed allocation (which gives the
    # stabilizer ~0.91 of the effort): the fault-free flight rides the rate limit from the start.
    text = (
        (SCEN / "nominal.toml")
        .read_text()
        .replace("rate_limit_deg_s = 15.0", "rate_limit_deg_s = 1.0")
    )
    path = tmp_path / "slow_stab.toml"
    path.write_text(text)
    run = _cli(path, "--out", tmp_path / "out")
    assert "warning: stabilizer at its rate limit (1 deg/s)" in run.stdout, run.stdout + run.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert len(metrics["warnings"]) == 1 and metrics["stabilizer_rate_saturation_fraction"] > 0.5
    assert "warning:" in (tmp_path / "out" / "report.html").read_text()


def test_a_reused_fault_free_twin_is_the_same_flight_flown_again():
    base = PROJECT_ROOT / "campaigns" / "base" / "stabilizer_runaway.toml"
    first = load_scenario(
        base, {"scenario.duration_s": 8.0, "faults[0].rate_deg_s": 1.0, "faults[0].start_s": 2.0}
    )
    other = load_scenario(
        base, {"scenario.duration_s": 8.0, "faults[0].rate_deg_s": 4.0, "faults[0].start_s": 3.0}
    )
    longer = load_scenario(
        base, {"scenario.duration_s": 9.0, "faults[0].rate_deg_s": 4.0, "faults[0].start_s": 3.0}
    )
    twins = TwinCache(max_entries=1)
    with contextlib.redirect_stdout(io.StringIO()):
        fresh = fly_scenario(other, progress=False)
        assert fresh.twin_reused is False  # no cache: the twin is flown
        assert fly_scenario(first, progress=False, twins=twins).twin_reused is False
        reused = fly_scenario(other, progress=False, twins=twins)  # another fault, same twin
        not_reused = fly_scenario(longer, progress=False, twins=twins)
        assert len(twins) == 1  # the oldest twin made room
        evicted = fly_scenario(
            first, progress=False, twins=twins
        )  # its twin was dropped for longer's
    assert (
        reused.twin_reused is True
        and not_reused.twin_reused is False
        and evicted.twin_reused is False
    )
    pd.testing.assert_frame_equal(reused.table, fresh.table, check_exact=True)
    assert reused.trim_twin == fresh.trim_twin
    assert reused.twins["nominal"] == fresh.twins["nominal"]


def test_run_folder_contents(runaway):
    _, result, table = runaway
    run_dir = result.run_dir
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "design.json",
        "manifest.json",
        "metrics.json",
        "report.html",
        "timeseries.parquet",
    ]
    for col in (
        "time_s",
        "ref.fpa_rad",
        "plant.fpa_rad",
        "plant.q_rad_s",
        "plant.vtas_mps",
        "plant.alpha_rad",
        "plant.theta_rad",
        "plant.altitude_m",
        "cmd.elevator_rad",
        "cmd.stabilizer_rad",
        "cmd.epr",
        "plant.elevator_rad",
        "plant.stabilizer_rad",
        "plant.epr",
        "ctrl.sigma",
        "obs.error_norm",
        "linear.fpa_rad",
        "linear_cl.fpa_rad",
        "nominal.fpa_rad",
        "fault.active",
    ):
        assert col in table.columns, col
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["scenario"]["name"] == "stab_runaway"
    assert manifest["scenario"]["controller"]["delta"] == 0.25
    assert len(manifest["scenario_hash"]) == 64
    assert manifest["packages"]["jsbsim"]
    assert manifest["design"]["hash"] and manifest["airframe_info"]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "ok" and "fpa_max_error_deg" in metrics
    assert not list(run_dir.parent.glob(".*partial"))


def _cli(*args, cwd=PROJECT_ROOT):
    return subprocess.run(
        [sys.executable, "-m", "cosim", "run", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _scenario_text(extra_fault=""):
    text = (SCEN / "stab_runaway.toml").read_text()
    return text + extra_fault


def test_bad_input_exits_2_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    missing = _cli(tmp_path / "nope.toml", "--out", out)
    assert missing.returncode == 2 and "nope.toml" in missing.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(
        _scenario_text().replace("duration_s = 60.0", "duration_s = 60.0\ncolour = 'red'")
    )
    unknown = _cli(bad, "--out", out)
    assert unknown.returncode == 2
    assert (
        "bad.toml" in unknown.stderr
        and "colour" in unknown.stderr
        and "unknown key" in unknown.stderr
    )
    assert len(unknown.stderr.strip().splitlines()) == 1  # one line, no traceback
    # A fault the airframe cannot apply is refused before the run (here: beyond the elevator's
    # stop).
    beyond = tmp_path / "beyond.toml"
    beyond.write_text(
        _scenario_text(
            '\n[[faults]]\nsurface = "elevator"\nkind = "jam"\nstart_s = 20.0\n'
            "position_deg = 40.0\n"
        )
    )
    refused = _cli(beyond, "--out", out)
    assert refused.returncode == 2, refused.stderr
    assert "faults[1].position_deg" in refused.stderr
    # An initial condition the airframe cannot be trimmed at (55 m/s: inside the loader's bounds,
    # below the 263 t airframe's stall speed; the trim fails, measured).
    untrimmable = _cli(SCEN / "stab_runaway.toml", "--out", out, "--set", "initial.vtas_mps=55")
    assert untrimmable.returncode == 2
    assert "TrimError" in untrimmable.stderr
    assert not out.exists()
    assert not list(tmp_path.glob(".*partial"))


def test_diverged_run_keeps_its_folder_and_exits_1(tmp_path):
    """An elevator hardover to its trailing-edge-down stop at 2 s dives the airframe: the run stops
    with status "diverged", its reason and time, and keeps the data up to that moment."""
    hard = tmp_path / "hardover.toml"
    hard.write_text(
        _scenario_text()
        .replace('name = "stab_runaway"', 'name = "hardover"')
        .replace("duration_s = 60.0", "duration_s = 30.0")
        .split("[[reference.fpa]]")[0]
        + '[[faults]]\nsurface = "elevator"\nkind = "hardover"\nstart_s = 2.0\nstop = "max"\n'
    )
    out = tmp_path / "run"
    done = _cli(hard, "--out", out, "--no-report")
    assert done.returncode == 1, done.stderr
    assert "diverged" in done.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and "t = " in metrics["reason"]
    table = pd.read_parquet(out / "timeseries.parquet")
    assert 2.0 < table["time_s"].iloc[-1] < 30.0
    assert table["time_s"].iloc[-1] == pytest.approx(metrics["status_time_s"])
    assert np.isfinite(table["plant.fpa_rad"]).all()
    assert not (out / "report.html").exists()  # --no-report


def test_interrupted_run_leaves_no_folder(tmp_path, monkeypatch):
    import cosim.sim.loop

    calls = {"n": 0}
    real_compile = cosim.sim.loop.Monitor.compile

    def interrupt_midway(self):
        check = real_compile(self)  # the check the loop asks every tick

        def interrupting(outputs, commands):
            calls["n"] += 1
            if calls["n"] == 2000:  # ~17 s into the first flight: a real Ctrl-C
                os.kill(os.getpid(), signal.SIGINT)
            return check(outputs, commands)

        return interrupting

    monkeypatch.setattr(cosim.sim.loop.Monitor, "compile", interrupt_midway)
    scenario = load_scenario(SCEN / "stab_runaway.toml", overrides=SHARED)
    runs = tmp_path / "runs"
    with pytest.raises(KeyboardInterrupt), contextlib.redirect_stdout(io.StringIO()):
        run_scenario(scenario, runs / "stab_runaway", progress=False)
    assert not runs.exists() or list(runs.iterdir()) == []


def test_interrupt_while_writing_leaves_no_folder(tmp_path, monkeypatch):
    import cosim.report.run_report

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.report.run_report, "write_run_report", interrupted)
    short = tmp_path / "short.toml"
    short.write_text(
        _scenario_text()
        .replace("duration_s = 60.0", "duration_s = 4.0")
        .split("[[reference.fpa]]")[0]
    )
    scenario = load_scenario(short, overrides=SHARED)
    runs = tmp_path / "runs"
    with pytest.raises(KeyboardInterrupt), contextlib.redirect_stdout(io.StringIO()):
        run_scenario(scenario, runs / "short", progress=False)
    assert list(runs.iterdir()) == []  # neither the folder nor a .partial


def test_same_scenario_same_numbers(tmp_path):
    """Two runs of one scenario (with seeded sensor noise) give identical tables: what nightly
    baselines and campaign resumes rely on."""
    short = tmp_path / "short.toml"
    short.write_text(
        _scenario_text()
        .replace("duration_s = 60.0", "duration_s = 8.0")
        .split("[[reference.fpa]]")[0]
        + "[[reference.fpa]]\ntime_s = 1.0\nfpa_deg = 3.0\n"
        + "[noise]\nseed = 3\nq_rad_s = 0.0005\nvtas_mps = 0.05\ntheta_rad = 0.0005\n"
    )
    scenario = load_scenario(short, overrides=SHARED)
    tables = []
    for _ in range(2):
        with contextlib.redirect_stdout(io.StringIO()):
            tables.append(fly_scenario(scenario, progress=False).table)
    pd.testing.assert_frame_equal(tables[0], tables[1], check_exact=True)
    assert (tables[0]["meas.vtas_mps"] != tables[0]["plant.vtas_mps"]).all()  # the noise was on


def test_design_artifact_file_flies_like_build_design(tmp_path):
    """controller.artifact: the saved JSON design flies exactly as the in-process one."""
    from cosim.design import build_design
    from cosim.design.artifact import save_artifact

    save_artifact(build_design("paper"), tmp_path / "design.json")
    base = (
        _scenario_text()
        .replace("duration_s = 60.0", "duration_s = 6.0")
        .split("[[reference.fpa]]")[0]
    )
    base += "[[reference.fpa]]\ntime_s = 1.0\nfpa_deg = 3.0\n"
    by_gains = tmp_path / "gains.toml"
    by_gains.write_text(base)
    by_file = tmp_path / "file.toml"
    by_file.write_text(base.replace('gains = "paper"', f'artifact = "{tmp_path / "design.json"}"'))
    tables = []
    for path in (by_gains, by_file):
        with contextlib.redirect_stdout(io.StringIO()):
            flown = fly_scenario(load_scenario(path, overrides=SHARED), progress=False)
        tables.append(flown.table)
    assert flown.design_source == str(tmp_path / "design.json")
    # JSON keeps every float's repr, so the two designs are bit-identical and so are the flights.
    pd.testing.assert_frame_equal(tables[0], tables[1], check_exact=True)
