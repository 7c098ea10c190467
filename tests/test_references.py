"""FPA reference: the prefilter's step response against the continuous filter's, and the paper's
series."""

import math

import numpy as np
import pytest

from cosim.config.scenario import FpaStep, ReferenceSpec
from cosim.infra.units import RAD_PER_DEG
from cosim.sim.references import (
    FpaReference,
    paper_fpa_series,
    peak_rate_per_unit_step,
    reference_series,
)

TAU = 2.0
STEP_RAD = 3.0 * RAD_PER_DEG


def spec(kind="second_order", tau=TAU, steps=(FpaStep(1.0, 3.0),), initial=0.0):
    return ReferenceSpec(
        fpa=tuple(steps), prefilter=kind, prefilter_tau_s=tau, initial_fpa_deg=initial
    )


@pytest.mark.parametrize("rate_hz", [120, 60, 10])
def test_second_order_step_matches_the_continuous_response_at_every_sample(rate_hz):
    dt = 1.0 / rate_hz
    n = int(30.0 * rate_hz)
    y = reference_series(spec(), dt, n)
    t = np.arange(n) * dt
    after = t >= 1.0 - 1e-9
    s = t[after] - 1.0
    exact = STEP_RAD * (
        1.0 - (1.0 + s / TAU) * np.exp(-s / TAU)
    )  # step response of 1/(tau s + 1)^2
    # Exact ZOH discretization: only float round-off separates the two (1e-12 rad is ~1e-10 deg).
    np.testing.assert_allclose(y[after], exact, atol=1e-12)
    assert np.all(y[~after] == 0.0)  # at rest at the initial FPA before the step


def test_second_order_has_no_overshoot_unit_gain_and_the_stated_peak_rate():
    dt = 1.0 / 120.0
    y = reference_series(spec(), dt, int(60.0 / dt))
    assert np.all(np.diff(y) >= 0.0)  # monotonic: critically damped, no overshoot
    assert y.max() <= STEP_RAD
    assert y[-1] == pytest.approx(STEP_RAD, rel=1e-9)  # 29.5 tau after the step: e^-29.5 ~ 1e-13
    peak = np.max(np.diff(y)) / dt
    # A one-sample difference quotient is the mean rate over dt, within O(dt^2) of the peak here.
    assert peak == pytest.approx(STEP_RAD * peak_rate_per_unit_step("second_order", TAU), rel=1e-4)
    assert peak_rate_per_unit_step("second_order", TAU) == pytest.approx(1.0 / (math.e * TAU))


def test_first_order_and_none():
    dt = 1.0 / 120.0
    n = int(10.0 / dt)
    t = np.arange(n) * dt
    y = reference_series(spec("first_order"), dt, n)
    s = t[t >= 1.0 - 1e-9] - 1.0
    np.testing.assert_allclose(y[t >= 1.0 - 1e-9], STEP_RAD * (1.0 - np.exp(-s / TAU)), atol=1e-12)
    raw = reference_series(
        ReferenceSpec(fpa=(FpaStep(1.0, 3.0),), prefilter="none", prefilter_tau_s=None), dt, n
    )
    assert np.all(raw[t < 1.0 - 1e-9] == 0.0) and np.all(raw[t >= 1.0 - 1e-9] == STEP_RAD)


def test_sampling_rate_does_not_change_the_filtered_command():
    # Exact discretization: the 60 Hz samples are the 120 Hz samples at the common instants.
    s = spec(steps=(FpaStep(0.5, 3.0), FpaStep(4.0, 0.0), FpaStep(6.0, -1.0)))
    fast = reference_series(s, 1 / 120, 1200)
    slow = reference_series(s, 1 / 60, 600)
    np.testing.assert_allclose(fast[::2], slow, atol=1e-12)


def test_starts_at_rest_at_the_initial_fpa_and_series_steps_are_absolute():
    s = spec(steps=(FpaStep(2.0, 4.0),), initial=1.0)
    ref = FpaReference(s, 1 / 120)
    first = [ref.step(k / 120) for k in range(240)]
    assert all(v == pytest.approx(1.0 * RAD_PER_DEG, abs=1e-15) for v in first)
    later = [ref.step(k / 120) for k in range(240, 120 * 40)]
    assert later[-1] == pytest.approx(4.0 * RAD_PER_DEG, rel=1e-6)  # absolute 4 deg, not 1 + 4
    assert ref.raw() == 4.0 * RAD_PER_DEG
    ref.reset()
    assert ref.step(0.0) == pytest.approx(1.0 * RAD_PER_DEG)


def test_step_calls_equal_reference_series():
    s = spec(steps=(FpaStep(1.0, 3.0), FpaStep(3.0, 0.0)))
    ref = FpaReference(s, 1 / 60)
    by_call = np.array([ref.step(k / 60) for k in range(300)])
    np.testing.assert_array_equal(by_call, reference_series(s, 1 / 60, 300))


def test_paper_series_alternates_three_degree_climbs_and_level_flight():
    steps = paper_fpa_series(60.0)
    assert [s.fpa_deg for s in steps] == [3.0, 0.0, 3.0, 0.0]
    assert [s.time_s for s in steps] == [5.0, 25.0, 35.0, 55.0]
    assert all(s.time_s < 60.0 for s in steps)
    assert [s.fpa_deg for s in paper_fpa_series(30.0, base_deg=1.0)] == [4.0, 1.0]
