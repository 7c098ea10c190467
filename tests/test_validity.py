"""Linearization validity on constructed tables: band exits, flight condition, envelope (pure)."""

import math

import numpy as np
import pandas as pd
import pytest

from cosim.analysis.validity import DEFAULT_BANDS, departure, flight_condition, validity_envelope
from cosim.infra.units import DEG_PER_RAD, RAD_PER_DEG

RATE_HZ = 120


def _run(n=1200, drift_from_s=5.0, drift_rate_deg_s=0.1):
    t = np.arange(n) / RATE_HZ
    linear = 0.02 * np.sin(t)
    plant = linear + np.where(
        t > drift_from_s, (t - drift_from_s) * drift_rate_deg_s * RAD_PER_DEG, 0.0
    )
    stab = np.minimum(t, 4.0) * 0.5 * RAD_PER_DEG  # moves at 0.5 deg/s until it stops at 2 deg
    return pd.DataFrame(
        {
            "time_s": t,
            "plant.fpa_rad": plant,
            "linear.fpa_rad": linear,
            "plant.vtas_mps": 92.6 + 0.2 * t,
            "plant.altitude_m": 600.0 + 3.0 * t,
            "plant.alpha_rad": 0.05 + 0.001 * t,
            "plant.epr": 1.2 + 0.01 * t,
            "plant.stabilizer_rad": stab,
            "plant.elevator_rad": np.zeros(n),
        }
    )


def test_first_exit_time_and_size_match_the_construction():
    table = _run()
    result = departure(table)
    fpa = result["signals"]["fpa"]
    band_deg = DEFAULT_BANDS["fpa"] * DEG_PER_RAD
    # the error grows at 0.1 deg/s from 5 s, so it crosses the band at 5 s + band / 0.1 deg/s
    expected = 5.0 + band_deg / 0.1
    assert fpa["first_exit_time_s"] == pytest.approx(
        expected, abs=1.5 / RATE_HZ
    )  # within one sample (+rounding)
    assert fpa["error_at_exit"] > band_deg
    assert result["first"]["signal"] == "fpa"
    cond = result["condition"]
    assert cond["dV_mps"] == pytest.approx(0.2 * cond["time_s"], rel=1e-9)  # linear ramps: exact
    assert cond["dh_m"] == pytest.approx(3.0 * cond["time_s"], rel=1e-9)


def test_never_leaving_the_band_gives_no_condition():
    result = departure(_run(drift_rate_deg_s=0.0))
    assert result["first"] is None and result["condition"] is None
    assert result["signals"]["fpa"]["max_abs_error"] == pytest.approx(0.0, abs=1e-12)


def test_missing_lock_step_prediction_is_refused():
    with pytest.raises(KeyError):
        departure(_run().drop(columns=["linear.fpa_rad"]))


def test_saturation_flags_follow_the_limits():
    table = _run()
    limits = {
        "stabilizer": {
            "min_rad": -2.0 * RAD_PER_DEG,
            "max_rad": 2.0 * RAD_PER_DEG,
            "rate_limit_rad_s": 0.5 * RAD_PER_DEG,
        },
        "elevator": {"min_rad": -0.3, "max_rad": 0.3, "rate_limit_rad_s": 0.7},
    }
    moving = flight_condition(table, int(2.0 * RATE_HZ), limits)["stabilizer"]
    assert moving["rate_saturated"] and not moving["position_saturated"]
    stopped = flight_condition(table, int(6.0 * RATE_HZ), limits)["stabilizer"]
    assert stopped["position_saturated"] and not stopped["rate_saturated"]
    assert stopped["rate_saturated_in_window"] is False  # it stopped 2 s before
    assert flight_condition(table, 10, None)["stabilizer"]["rate_saturated"] is None


def test_envelope_interpolates_between_the_last_inside_and_first_outside_points():
    env = validity_envelope([0.5, 1, 2, 4], [0.05, 0.1, 0.2, 0.6], 0.4)
    assert env["kind"] == "crossed" and env["between"] == [2.0, 4.0]
    assert env["envelope"] == pytest.approx(3.0)  # 0.2 -> 0.6 over 2 -> 4 crosses 0.4 at 3
    assert validity_envelope([1, 2], [0.1, 0.2], 0.4)["kind"] == "above_range"
    assert validity_envelope([1, 2], [0.5, 0.6], 0.4)["kind"] == "below_range"
    diverged = validity_envelope([1, 2, 3], [0.1, math.nan, 0.2], 0.4)
    assert diverged["envelope"] == 2.0  # a diverged run is outside the bound


def test_envelope_follows_the_order_of_severity_for_a_decreasing_parameter():
    # effectiveness swept 0.9 -> 0.3: a smaller value is the larger fault
    env = validity_envelope([0.9, 0.7, 0.5, 0.3], [0.05, 0.1, 0.5, 0.9], 0.3)
    assert env["between"] == [0.7, 0.5] and env["envelope"] == pytest.approx(
        0.6
    )  # 0.1 -> 0.5 crosses 0.3 halfway
