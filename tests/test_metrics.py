"""Metrics recomputed by hand on tables constructed here, and the chatter measure's
discrimination."""

import json
import math
from collections import namedtuple

import numpy as np
import pandas as pd
import pytest

from cosim.analysis.metrics import (
    CHATTER_PEAK_LIMIT_PER_S,
    METRIC_NAMES,
    chatter_measure,
    compute_metrics,
)
from cosim.config.scenario import load_scenario
from cosim.infra.units import RAD_PER_DEG

Limits = namedtuple("Limits", "min_rad max_rad rate_limit_rad_s lag_s")
LIMITS = {
    "elevator": Limits(-25 * RAD_PER_DEG, 15 * RAD_PER_DEG, 40 * RAD_PER_DEG, 0.05),
    "stabilizer": Limits(-12 * RAD_PER_DEG, 3 * RAD_PER_DEG, 10 * RAD_PER_DEG, 0.1),
}
RATE_HZ = 120


def smooth_flight(duration_s=20.0):
    """A table of a plausible fault-free flight: smooth surfaces, FPA near a filtered 3-deg step."""
    t = np.arange(int(duration_s * RATE_HZ) + 1) / RATE_HZ
    s = np.clip(t - 2.0, 0.0, None)
    ref = 3 * RAD_PER_DEG * (1 - (1 + s / 2.0) * np.exp(-s / 2.0))
    table = pd.DataFrame(
        {
            "time_s": t,
            "ref.fpa_rad": ref,
            "plant.fpa_rad": ref + 0.2 * RAD_PER_DEG * np.sin(2 * np.pi * t / duration_s),
            "nominal.fpa_rad": ref,
            "linear.fpa_rad": ref + 0.1 * RAD_PER_DEG,
            "linear_cl.fpa_rad": ref,
            "plant.vtas_mps": 92.6 + 0.5 * np.sin(t),
            "plant.altitude_m": 600.0 + 4.8 * s,
            "ctrl.sigma": 0.01 * np.cos(t),
            "obs.error_norm": np.exp(-t),
            # A vigorous but smooth stabilizer manoeuvre: the response to the FPA step plus a 0.3
            # Hz, 1.5 deg oscillation (rates up to 2.8 deg/s, well above the chatter rate
            # threshold).
            "plant.stabilizer_rad": -2 * RAD_PER_DEG
            - 1.5 * ref
            + 1.5 * RAD_PER_DEG * np.sin(2 * np.pi * 0.3 * t),
            "plant.elevator_rad": 0.5 * ref,
            "fault.active": t >= 10.0,
        }
    )
    return table


def scenario(tmp_path, thresholds="", expect=""):
    path = tmp_path / "m.toml"
    path.write_text(
        f'[scenario]\nname = "m"\nverifies = "v"\nduration_s = 20.0\n{expect}\n'
        f"[thresholds]\n{thresholds}\n"
    )
    return load_scenario(path)


def test_fpa_metrics_by_hand(tmp_path):
    table = smooth_flight()
    # The table's stabilizer swings +-1.5 deg at 0.3 Hz for all 20 s: a sustained oscillation above
    # the 1 deg default (see test_a_scenario_limit_replaces_the_default); this scenario allows 2
    # deg.
    m = compute_metrics(
        table,
        scenario(tmp_path, "stabilizer_osc_amplitude_deg = 2.0"),
        {"status": "ok"},
        surface_limits=LIMITS,
    )
    # plant - ref = 0.2 deg sin(2 pi t / 20) over exactly one period sampled at 120 Hz:
    # max = 0.2 deg, rms = 0.2 / sqrt(2) deg (the extra sample at t = 20 s adds one zero: n/(n+1)).
    n = len(table)
    assert m["fpa_max_error_deg"] == pytest.approx(0.2, rel=1e-6)
    assert m["fpa_rms_error_deg"] == pytest.approx(
        0.2 / math.sqrt(2) * math.sqrt((n - 1) / n), rel=1e-9
    )
    assert m["fpa_max_dev_from_nominal_deg"] == pytest.approx(0.2, rel=1e-6)
    assert m["lin_vs_nonlin_fpa_rms_deg"] == pytest.approx(
        math.sqrt(np.mean((0.2 * np.sin(2 * np.pi * table.time_s / 20.0) - 0.1) ** 2)), rel=1e-9
    )
    assert m["lin_cl_vs_nonlin_fpa_max_deg"] == pytest.approx(0.2, rel=1e-6)
    # The last 5 s: mean of ref - plant = -0.2 mean(sin) over the last quarter period, by hand.
    t = table.time_s.to_numpy()
    last = t >= 15.0
    assert m["fpa_end_sag_deg"] == pytest.approx(
        -0.2 * np.mean(np.sin(2 * np.pi * t[last] / 20.0)), rel=1e-9
    )
    assert m["vtas_max_dev_mps"] == pytest.approx(0.5, rel=1e-4)  # 0.5 sin(t): max near t = pi/2
    assert m["altitude_change_m"] == pytest.approx(4.8 * 18.0)
    assert m["max_abs_sigma"] == pytest.approx(0.01)
    assert m["obs_error_norm_final"] == pytest.approx(math.exp(-20.0))
    assert m["status"] == "ok" and m["passed"] and m["as_expected"]
    json.dumps(m)  # metrics.json is plain JSON
    assert set(METRIC_NAMES) <= set(m)


def test_saturation_fractions_by_hand():
    t = np.arange(1201) / RATE_HZ  # 10 s
    stab = np.where(t < 5.0, -2 * RAD_PER_DEG + 10 * RAD_PER_DEG * t, 3 * RAD_PER_DEG)
    stab = np.minimum(stab, 3 * RAD_PER_DEG)  # ramps at the 10 deg/s limit to the +3 deg stop
    table = pd.DataFrame(
        {"time_s": t, "plant.stabilizer_rad": stab, "plant.elevator_rad": np.zeros_like(t)}
    )
    m = compute_metrics(table, None, None, surface_limits=LIMITS)
    # At 10 deg/s from -2 deg the stop is reached at t = 0.5 s: 60 rate-limited rows of 1200
    # differences, and the rows at the stop are those with t >= 0.5 s.
    assert m["stabilizer_rate_saturation_fraction"] == pytest.approx(60 / 1200)
    assert m["stabilizer_position_saturation_fraction"] == pytest.approx(np.mean(t >= 0.5 - 1e-9))
    assert m["stabilizer_max_rate_deg_s"] == pytest.approx(10.0)
    assert m["elevator_rate_saturation_fraction"] == 0.0
    assert m["elevator_position_saturation_fraction"] == 0.0
    assert (
        m["warnings"] == []
    )  # 5 % of the flight at the rate limit is a manoeuvre, not a rate-bound loop


def test_a_surface_at_its_rate_limit_most_of_the_flight_is_warned_about():
    t = np.arange(1201) / RATE_HZ  # 10 s of a 1.2 Hz triangle at the 10 deg/s limit
    stab = -2 * RAD_PER_DEG + 10 * RAD_PER_DEG * (np.abs((t * 1.2) % 2 - 1) - 0.5) / 1.2 * 2
    table = pd.DataFrame(
        {"time_s": t, "plant.stabilizer_rad": stab, "plant.elevator_rad": np.zeros_like(t)}
    )
    m = compute_metrics(table, None, None, surface_limits=LIMITS)
    assert m["stabilizer_rate_saturation_fraction"] > 0.9
    assert len(m["warnings"]) == 1
    assert m["warnings"][0].startswith("stabilizer at its rate limit (10 deg/s) for ")


def test_without_limits_or_columns_the_metric_is_none_and_its_threshold_fails(tmp_path):
    table = smooth_flight().drop(columns=["nominal.fpa_rad"])
    sc = scenario(
        tmp_path, "fpa_max_dev_from_nominal_deg = 0.5\nstabilizer_rate_saturation_fraction = 0.1"
    )
    m = compute_metrics(table, sc, {"status": "ok"})
    assert m["fpa_max_dev_from_nominal_deg"] is None
    assert m["stabilizer_rate_saturation_fraction"] is None
    assert m["thresholds"]["fpa_max_dev_from_nominal_deg"] == {
        "limit": 0.5,
        "value": None,
        "pass": False,
        "source": "scenario",
    }
    assert not m["passed"]


def test_thresholds_are_upper_limits_and_expected_failures_are_judged(tmp_path):
    table = smooth_flight()
    m = compute_metrics(
        table,
        scenario(tmp_path, "fpa_max_error_deg = 0.3\nmax_abs_sigma = 0.001"),
        {"status": "ok"},
        LIMITS,
    )
    assert m["thresholds"]["fpa_max_error_deg"]["pass"] is True
    assert m["thresholds"]["max_abs_sigma"] == {
        "limit": 0.001,
        "value": pytest.approx(0.01),
        "pass": False,
        "source": "scenario",
    }
    assert not m["passed"] and not m["as_expected"]
    known = compute_metrics(
        table,
        scenario(tmp_path, "max_abs_sigma = 0.001", 'expect = "fail"\nreason = "r"'),
        {"status": "ok"},
        LIMITS,
    )
    assert not known["passed"] and known["as_expected"]
    diverged = compute_metrics(
        table,
        scenario(tmp_path, "fpa_max_error_deg = 0.3"),
        {"status": "diverged", "reason": "alpha above 20 deg", "time_s": 12.5},
        LIMITS,
    )
    assert (diverged["status"], diverged["reason"], diverged["status_time_s"]) == (
        "diverged",
        "alpha above 20 deg",
        12.5,
    )
    assert not diverged["passed"]


def test_chatter_measure_flags_a_20_hz_stabilizer_oscillation_and_not_a_smooth_manoeuvre():
    table = smooth_flight()
    smooth = compute_metrics(table, None, None, LIMITS)
    assert not smooth["chatter"]["stabilizer"]["detected"]
    assert smooth["stabilizer_max_rate_deg_s"] > 2.0  # the threshold does not hide it
    # 0.3 Hz: a reversal every 1.67 s, so at most one in any 1 s window and ~0.6/s on average.
    assert smooth["stabilizer_chatter_peak_reversals_per_s"] <= 1.0
    assert smooth["stabilizer_chatter_reversals_per_s"] == pytest.approx(0.6, abs=0.1)
    t = table.time_s.to_numpy()
    # The symptom of delta = 0.01: a 20 Hz oscillation (amplitude 0.1 deg) over the manoeuvre.
    chattering = table.copy()
    chattering["plant.stabilizer_rad"] += 0.1 * RAD_PER_DEG * np.sin(2 * np.pi * 20.0 * t + 0.3)
    bad = compute_metrics(chattering, None, None, LIMITS)
    assert bad["chatter"]["stabilizer"]["detected"] and not bad["chatter"]["elevator"]["detected"]
    # A sustained f Hz oscillation reverses its rate 2f times a second: 40/s, to within one reversal
    # per window (window edges) and the slow manoeuvre's rate crossings.
    assert bad["stabilizer_chatter_peak_reversals_per_s"] == pytest.approx(40.0, abs=2.0)
    assert bad["stabilizer_chatter_reversals_per_s"] == pytest.approx(40.0, abs=2.0)


def test_chatter_in_a_short_burst_is_caught_by_the_peak_window():
    t = np.arange(60 * RATE_HZ + 1) / RATE_HZ
    pos = np.where((t > 30.0) & (t < 32.0), 0.1 * RAD_PER_DEG * np.sin(2 * np.pi * 20.0 * t), 0.0)
    mean, peak = chatter_measure(t, pos)
    assert peak > CHATTER_PEAK_LIMIT_PER_S  # two seconds of 20 Hz: flagged ...
    assert mean < 2.0  # ... though it averages out over the minute


def test_small_jitter_below_the_rate_threshold_is_not_chatter():
    t = np.arange(10 * RATE_HZ + 1) / RATE_HZ
    # 20 Hz at 0.005 deg: rate amplitude 2 pi 20 0.005 = 0.63 deg/s, below the 1 deg/s threshold.
    pos = 0.005 * RAD_PER_DEG * np.sin(2 * np.pi * 20.0 * t)
    assert chatter_measure(t, pos) == (0.0, 0.0)


def test_nonfinite_rows_are_ignored():
    table = smooth_flight()
    table.loc[len(table) - 10 :, "plant.fpa_rad"] = np.nan  # a diverged run's last rows
    m = compute_metrics(
        table, None, {"status": "diverged", "reason": "non-finite", "time_s": 19.9}, LIMITS
    )
    assert m["fpa_max_error_deg"] == pytest.approx(0.2, rel=1e-3)
    assert math.isfinite(m["fpa_rms_error_deg"])


def test_a_slow_surface_chattering_within_its_rate_limit_is_caught():
    # A 1 deg/s stabilizer cannot exceed 1 deg/s, so a 1 deg/s threshold would never count it: the
    # threshold drops to a tenth of the rate limit. Here it reverses at 0.9 deg/s 40 times a second.
    t = np.arange(10 * RATE_HZ + 1) / RATE_HZ
    rate = np.where(np.sin(2 * np.pi * 20.0 * t) >= 0, 0.9, -0.9) * RAD_PER_DEG
    pos = -2 * RAD_PER_DEG + np.concatenate(([0.0], np.cumsum(rate[:-1]) / RATE_HZ))
    slow = {"stabilizer": Limits(-12 * RAD_PER_DEG, 3 * RAD_PER_DEG, 1.0 * RAD_PER_DEG, 0.1)}
    table = pd.DataFrame({"time_s": t, "plant.stabilizer_rad": pos})
    m = compute_metrics(table, None, None, surface_limits=slow)
    assert m["chatter"]["stabilizer"]["detected"]
    assert m["chatter"]["stabilizer"]["rate_threshold_deg_s"] == pytest.approx(0.1)
    assert m["stabilizer_chatter_peak_reversals_per_s"] == pytest.approx(40.0, abs=2.0)  # 2 x 20 Hz
    assert not compute_metrics(table, None, None)["chatter"]["stabilizer"][
        "detected"
    ]  # 1 deg/s: missed


def test_command_chatter_is_measured_even_where_the_actuator_filters_it():
    table = smooth_flight()
    t = table.time_s.to_numpy()
    table["cmd.stabilizer_rad"] = table["plant.stabilizer_rad"] + 2 * RAD_PER_DEG * np.sign(
        np.sin(2 * np.pi * 20 * t + 0.1)
    )
    table["cmd.elevator_rad"] = table["plant.elevator_rad"]
    m = compute_metrics(table, None, None, LIMITS)
    v = m["chatter"]["stabilizer"]
    assert v["command_detected"] and not v["detected"]
    assert m["stabilizer_cmd_chatter_peak_reversals_per_s"] == pytest.approx(40.0, abs=2.0)
    assert not m["chatter"]["elevator"]["command_detected"]


def test_a_sustained_slow_limit_cycle_is_called_an_oscillation_not_chatter():
    # What the airframe shows at delta = 0.1: a ~1.1 Hz oscillation of the surfaces for the whole
    # run.
    table = smooth_flight()
    t = table.time_s.to_numpy()
    table["plant.elevator_rad"] = 3 * RAD_PER_DEG * np.sin(2 * np.pi * 1.1 * t)
    m = compute_metrics(table, None, None, LIMITS)
    assert not m["chatter"]["elevator"]["detected"]
    # Amplitude and frequency as made, to 1 %: a sine sampled at 120 Hz has its extrema within half
    # a sample (0.004 s of a 0.91 s period) of the true ones.
    assert m["elevator_osc_amplitude_deg"] == pytest.approx(3.0, rel=0.01)
    assert m["elevator_osc_freq_hz"] == pytest.approx(1.1, rel=0.01)
    assert abs(m["elevator_osc_growth"]) < 0.01  # constant amplitude
    assert m["stabilizer_osc_freq_hz"] == pytest.approx(0.3, rel=0.02)  # the 0.3 Hz swing, apart
    assert not m["passed"]
    assert any(r.startswith("elevator oscillates +-3 deg at 1.1 Hz") for r in m["failure_reasons"])
