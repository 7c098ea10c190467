"""The verdict fails what a flight-control engineer fails: slow and growing oscillations, commands
beyond travel, an unhealthy fault-free twin; and still passes a healthy flight.

Real JSBSim flights (issue 11's three cases, two shipped healthy scenarios, the runaway campaign on
the airframe's own stabilizer through cosim.campaign) and synthetic signals of known amplitude,
frequency and growth for cosim.analysis.oscillation. Budget: ~40 s on 2 cores.
"""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal as sp_signal

from cosim import PROJECT_ROOT
from cosim.analysis.metrics import DEFAULT_THRESHOLDS, METRIC_NAMES, compute_metrics
from cosim.analysis.oscillation import sustained_oscillation
from cosim.campaign.flights import run_campaign
from cosim.config.campaign import load_campaign
from cosim.config.scenario import load_scenario
from cosim.nightly.judge import judge
from cosim.report.campaign_report import verdicts
from cosim.runs.runner import fly_and_score

# Not in `make test-fast` (issue 22): full and 130 s flights.
pytestmark = pytest.mark.slow

SCENARIOS = PROJECT_ROOT / "scenarios"
RATE_HZ = 120.0
#: The airframe's own stabilizer is what these cases fly: the [actuators] override removed.
OVERRIDE = "[actuators.stabilizer]\nrate_limit_deg_s = 15.0\n"


def _without_override(text):
    assert OVERRIDE in text  # the shipped file still sets the paper cases' fast stabilizer
    return text.replace(OVERRIDE, "")


def _loe_both_surfaces(tmp_path, start_s):
    """scenarios/loe.toml with the elevator at 50 % effectiveness too, the airframe's stabilizer and
    no
    [thresholds] (issue 11's first case)."""
    text = _without_override((SCENARIOS / "loe.toml").read_text())
    text = text[: text.index("[thresholds]")]
    text = text.replace('name = "loe"', f'name = "loe_both_{start_s:g}"')
    text = text.replace("start_s = 15.0", f"start_s = {start_s}")
    text += (
        f'\n[[faults]]\nsurface = "elevator"\nkind = "loss_of_effectiveness"\nstart_s = {start_s}\n'
        "effectiveness = 0.5\n"
    )
    path = tmp_path / f"loe_both_{start_s:g}.toml"
    path.write_text(text)
    return load_scenario(path)


# -- the oscillation measure on signals of known amplitude, frequency and growth ------------------


def _t(duration_s):
    return np.arange(int(duration_s * RATE_HZ)) / RATE_HZ


@pytest.mark.parametrize("freq_hz, duration_s", [(0.02, 250.0), (0.23, 60.0), (5.0, 60.0)])
def test_a_sine_reads_its_amplitude_and_frequency(freq_hz, duration_s):
    t = _t(duration_s)
    # On a drifting trim (the detrend removes it): 2 deg at freq_hz plus 0.01 deg/s.
    found = sustained_oscillation(
        2.0 * np.sin(2 * np.pi * freq_hz * t + 0.3) + 0.01 * t, RATE_HZ, 0.01
    )
    assert found is not None
    # Frequency to 2 %: extrema are read to the sample (8 ms), 0.8 % of the 5 Hz period's 0.2 s and
    # far less of the slower ones'; amplitude to 1 %: the median over 8 swings of extrema within
    # half a sample of the true ones (a 5 Hz sine moves 0.3 % of its amplitude in 4 ms around a
    # peak).
    assert found.freq_hz == pytest.approx(freq_hz, rel=0.02)
    assert found.amplitude == pytest.approx(2.0, rel=0.01)
    assert abs(found.growth) < 0.01  # constant amplitude: no growth to 1 % a cycle


def test_a_growing_oscillation_reads_its_growth_per_cycle():
    t = _t(60.0)
    rate_per_s = 0.05
    found = sustained_oscillation(
        np.exp(rate_per_s * t) * np.sin(2 * np.pi * 0.48 * t), RATE_HZ, 0.01
    )
    expected = np.expm1(rate_per_s / 0.48)  # e^(0.05 s^-1 x one 2.08 s cycle) - 1 = 11 %
    assert found.growth == pytest.approx(
        expected, abs=0.005
    )  # the fit over 4 cycles, to half a point
    assert found.freq_hz == pytest.approx(0.48, rel=0.01)


def test_an_oscillation_at_the_nyquist_rate_is_found():
    x = np.where(np.arange(1200) % 2, 1.0, -1.0)  # sample-by-sample alternation
    found = sustained_oscillation(x, RATE_HZ, 0.01)
    assert found.freq_hz == pytest.approx(RATE_HZ / 2) and found.amplitude == pytest.approx(1.0)


def test_step_responses_and_a_damped_mode_are_not_sustained_oscillations():
    t = _t(60.0)
    # The paper's FPA series through the short-period mode (omega_n 0.919 rad/s, zeta 0.567, A_p):
    # steps at 5, 25, 35, 50 s, each a transient, not a sustained oscillation.
    command = np.zeros_like(t)
    for start_s, value in ((5.0, 3.0), (25.0, 0.0), (35.0, 3.0), (50.0, 0.0)):
        command[t >= start_s] = value
    mode = sp_signal.lti([0.919**2], [1.0, 2 * 0.567 * 0.919, 0.919**2])
    _, response, _ = sp_signal.lsim(mode, command, t)
    assert sustained_oscillation(response - command, RATE_HZ, 0.01) is None
    assert sustained_oscillation(np.gradient(response, t), RATE_HZ, 0.01) is None
    # A mode damped by zeta = 0.1 at 0.5 Hz after a kick: rings for several cycles, but decays.
    ring = np.exp(-0.1 * 2 * np.pi * 0.5 * t) * np.sin(2 * np.pi * 0.5 * t)
    assert sustained_oscillation(ring, RATE_HZ, 0.01) is None
    assert sustained_oscillation(np.full(1200, 0.3), RATE_HZ, 0.01) is None  # a constant
    assert (
        sustained_oscillation(1e-4 * np.sin(2 * np.pi * t), RATE_HZ, 0.01) is None
    )  # below the floor


def test_new_metric_names_are_threshold_keys_and_a_scenario_limit_replaces_the_default(tmp_path):
    assert set(DEFAULT_THRESHOLDS) <= set(METRIC_NAMES)
    for name in (
        "elevator_osc_amplitude_deg",
        "elevator_osc_freq_hz",
        "elevator_osc_growth",
        "elevator_cmd_osc_amplitude_deg",
        "q_osc_amplitude_deg_s",
        "fpa_error_osc_amplitude_deg",
        "stabilizer_cmd_beyond_travel_fraction",
        "stabilizer_cmd_beyond_travel_max_deg",
        "nominal_elevator_osc_amplitude_deg",
    ):
        assert name in METRIC_NAMES
    text = (SCENARIOS / "stab_runaway.toml").read_text()
    path = tmp_path / "strict.toml"
    path.write_text(
        text.replace("[thresholds]\n", "[thresholds]\nelevator_osc_amplitude_deg = 0.2\n")
    )
    _, m = fly_and_score(load_scenario(path), progress=False)
    # stab_runaway's elevator swings +-0.51 deg at 0.48 Hz: within the 1 deg default, not within
    # 0.2.
    judged = m["thresholds"]["elevator_osc_amplitude_deg"]
    assert judged["source"] == "scenario" and judged["limit"] == 0.2 and not judged["pass"]
    assert m["thresholds"]["stabilizer_osc_amplitude_deg"]["source"] == "default"
    assert not m["passed"]
    assert any(
        r.startswith("elevator oscillates") and "(scenario)" in r for r in m["failure_reasons"]
    )


# -- issue 11's flights ----------------------------------------------------------------------------


def test_loe_on_both_surfaces_with_the_airframe_stabilizer_fails_for_its_limit_cycle(tmp_path):
    _, m = fly_and_score(_loe_both_surfaces(tmp_path, 15.0), progress=False)
    assert m["status"] == "ok" and not m["passed"]  # the old verdict: ok, PASSED
    # The 0.23 Hz limit cycle, banging the elevator between its stops (travel -20..+17 deg).
    assert m["elevator_osc_freq_hz"] == pytest.approx(0.23, abs=0.02)
    assert m["elevator_osc_amplitude_deg"] > 10.0
    assert m["fpa_error_osc_amplitude_deg"] > 1.0 and m["q_osc_amplitude_deg_s"] > 3.0
    assert (
        m["stabilizer_cmd_beyond_travel_fraction"] > 0.5
        and m["stabilizer_cmd_beyond_travel_max_deg"] > 100
    )
    reasons = m["failure_reasons"]
    assert any(
        re.match(r"elevator oscillates \+-\d+(\.\d+)? deg at 0\.2\d* Hz", r) for r in reasons
    )
    assert any(r.startswith("pitch rate q oscillates") for r in reasons)
    assert any(
        r.startswith("stabilizer command beyond its travel (-12 to +3 deg)") for r in reasons
    )
    assert any(r.startswith("fault-free twin: elevator oscillates") for r in reasons)
    assert not m["twin_healthy"]


def test_the_same_fault_later_fails_too(tmp_path):
    # Onset at 50 s: ten seconds of it, two cycles, too few to call sustained; but the commands are
    # beyond travel and the twin limit-cycles, so a worse flight no longer scores better.
    _, m = fly_and_score(_loe_both_surfaces(tmp_path, 50.0), progress=False)
    assert not m["passed"]
    assert m["elevator_cmd_beyond_travel_fraction"] > BEYOND_FRACTION
    assert any(r.startswith("elevator command beyond its travel") for r in m["failure_reasons"])


BEYOND_FRACTION = DEFAULT_THRESHOLDS["elevator_cmd_beyond_travel_fraction"][0]


def test_stab_runaway_flown_130_s_fails_on_the_command_line_for_its_growing_oscillation(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosim",
            "run",
            str(SCENARIOS / "stab_runaway.toml"),
            "--set",
            "scenario.duration_s=130",
            "--out",
            str(out),
            "--no-report",
        ],
        capture_output=True,
        text=True,
        cwd=PROJECT_ROOT,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT)},
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr  # the old code: PASSED, exit 0
    assert "verdict: FAILED" in proc.stdout
    assert re.search(
        r"FAILED: elevator oscillates \+-\d+(\.\d+)? deg at 0\.4\d* Hz, growing \d+ % a cycle",
        proc.stdout,
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and not m["passed"]
    assert m["elevator_osc_freq_hz"] == pytest.approx(0.48, abs=0.02)
    assert m["elevator_osc_growth"] > DEFAULT_THRESHOLDS["elevator_osc_growth"][0]
    assert m["thresholds"]["elevator_osc_growth"] == {
        "limit": 0.05,
        "value": m["elevator_osc_growth"],
        "pass": False,
        "source": "default",
    }
    # The nightly judge takes the run's verdict: its default limits fail the night, although the
    # scenario's own [thresholds] all pass.
    scenario = load_scenario(
        SCENARIOS / "stab_runaway.toml", overrides={"scenario.duration_s": 130.0}
    )
    assert all(m["thresholds"][name]["pass"] for name in scenario.threshold_map())
    night = judge(scenario.name, m["status"], m["reason"], m, scenario.threshold_map())
    assert night.status == "fail"
    assert any(r.startswith("elevator oscillates") for r in night.reasons)


@pytest.mark.parametrize("name", ["stab_runaway", "nominal"])
def test_healthy_shipped_flights_still_pass(name):
    _, m = fly_and_score(load_scenario(SCENARIOS / f"{name}.toml"), progress=False)
    assert m["passed"] and m["failure_reasons"] == [] and m["twin_healthy"]
    assert m["elevator_osc_amplitude_deg"] < DEFAULT_THRESHOLDS["elevator_osc_amplitude_deg"][0]
    assert (
        m["elevator_cmd_beyond_travel_fraction"] == 0.0
        and m["stabilizer_cmd_beyond_travel_fraction"] == 0.0
    )
    assert m["fpa_error_osc_amplitude_deg"] == 0.0  # the FPA steps are transients, not oscillations


def test_runaway_campaign_on_the_airframe_stabilizer_fails_every_row_for_its_limit_cycling_twin(
    tmp_path,
):
    base = tmp_path / "stabilizer_runaway.toml"
    base.write_text(
        _without_override(
            (PROJECT_ROOT / "campaigns" / "base" / "stabilizer_runaway.toml").read_text()
        )
    )
    text = (PROJECT_ROOT / "campaigns" / "runaway_envelope.toml").read_text()
    assert 'scenario = "base/stabilizer_runaway.toml"' in text
    spec = tmp_path / "runaway_envelope.toml"
    spec.write_text(
        text.replace('scenario = "base/stabilizer_runaway.toml"', f'scenario = "{base}"')
    )
    result = run_campaign(load_campaign(spec), tmp_path / "out", workers=2, progress=False)
    table = result.table
    assert len(table) == 16 and (table["status"] == "ok").all()  # the old verdict: 16 of 16 PASS
    assert (verdicts(table) == "fail").all() and not table["passed"].any()
    for text in table["failure_reasons"]:
        reasons = json.loads(text)
        assert any(
            r.startswith("fault-free twin: elevator oscillates") and "Hz" in r for r in reasons
        )
    page = (tmp_path / "out" / "report.html").read_text()
    assert (
        "Runs that failed their verdict" in page and "fault-free twin: elevator oscillates" in page
    )


def test_a_table_without_the_twin_or_limits_is_judged_on_what_it_has():
    # A hand-made table (no nominal.* columns, no surface limits) cannot be judged on the twin or
    # the travel: those defaults are left out rather than failed; its own oscillation is still
    # judged.
    t = _t(30.0)
    import pandas as pd

    table = pd.DataFrame(
        {
            "time_s": t,
            "ref.fpa_rad": 0.0 * t,
            "plant.fpa_rad": 0.0 * t,
            "plant.elevator_rad": np.radians(2.0) * np.sin(2 * np.pi * 0.3 * t),
        }
    )
    m = compute_metrics(table, None, None)
    assert "nominal_elevator_osc_amplitude_deg" not in m["thresholds"]
    assert "elevator_cmd_beyond_travel_fraction" not in m["thresholds"]
    assert m["thresholds"]["elevator_osc_amplitude_deg"]["pass"] is False and not m["passed"]
