"""The linear twin plant: exact discretization, the actuator model, the fault hooks, altitude."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.plants.actuators import DEFAULT_ACTUATORS
from cosim.plants.linear_plant import OUTPUT_NAMES, LinearPlant

RATE_HZ = 120
TRIM = SimpleNamespace(
    mass_kg=263000.0,
    vtas_mps=92.6,
    altitude_m=600.0,
    alpha_rad=0.07,
    theta_rad=0.07,
    fpa_rad=0.0,
    elevator_rad=0.0,
    stabilizer_rad=0.01,
    epr=1.2,
)
OUT = {n: i for i, n in enumerate(OUTPUT_NAMES)}


@pytest.fixture(scope="module")
def design():
    from cosim.design import build_design

    return build_design("paper").data


def _limits(rate_deg_s=10.0, lag_s=0.0, lo_deg=-20.0, hi_deg=20.0):
    lim = type(DEFAULT_ACTUATORS["elevator"])
    one = lim(math.radians(lo_deg), math.radians(hi_deg), math.radians(rate_deg_s), lag_s)
    return {"elevator": one, "stabilizer": one}


def _continuous(design, x0, u_dev, t_end, A=None, B=None):
    A = np.asarray(design["A_p"]) if A is None else A
    B = np.asarray(design["B_p"]) if B is None else B
    sol = solve_ivp(lambda t, x: A @ x + B @ u_dev, (0, t_end), x0, rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_trim_is_an_equilibrium(design):
    plant = LinearPlant(design, TRIM, RATE_HZ)
    plant.set_inputs([TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr])
    for _ in range(600):
        plant.step()
    out = plant.outputs()
    expected = [
        0.0,
        TRIM.vtas_mps,
        TRIM.alpha_rad,
        TRIM.theta_rad,
        0.0,
        TRIM.altitude_m,
        TRIM.elevator_rad,
        TRIM.stabilizer_rad,
        TRIM.epr,
    ]
    np.testing.assert_allclose(out, expected, atol=1e-12)  # exact zeros stay zero (round-off only)
    assert plant.time_s == 5.0  # 600 / 120 from the integer counter


def test_lockstep_matches_continuous_model_with_held_positions(design):
    """step_with_positions is the exact ZOH discretization of x' = A_p x + B_p u."""
    plant = LinearPlant(design, TRIM, RATE_HZ)
    pos = np.array([TRIM.elevator_rad + 0.01, TRIM.stabilizer_rad - 0.005, TRIM.epr + 0.02])
    for _ in range(RATE_HZ):  # 1 s
        plant.step_with_positions(pos)
    expected = _continuous(
        design, np.zeros(4), pos - [TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr], 1.0
    )
    x = plant.state_deviation()
    # expm vs RK45 at rtol 1e-11: agreement to 1e-9 on deviations of O(1e-2 .. 1) is integrator
    # error only.
    np.testing.assert_allclose(x, expected, atol=1e-9, rtol=0)
    assert np.abs(x).max() > 1e-3


def test_rate_limit_then_clip(design):
    """A large step command moves the surface at the rate limit and stops at the position limit."""
    plant = LinearPlant(
        design, TRIM, RATE_HZ, surface_limits=_limits(rate_deg_s=10.0, hi_deg=3.0), epr_lag_s=0.0
    )
    plant.set_inputs([TRIM.elevator_rad, math.radians(30.0), TRIM.epr])
    positions = []
    for _ in range(RATE_HZ):
        plant.step()
        positions.append(plant.outputs()[OUT["stabilizer_rad"]])
    positions = np.degrees(positions)
    rates = np.diff(positions) * RATE_HZ
    moving = positions[1:] < 3.0 - 1e-9
    np.testing.assert_allclose(rates[moving], 10.0, rtol=1e-9)  # exactly the limit per frame
    assert positions[-1] == pytest.approx(3.0, abs=1e-12)  # clipped at the stop
    assert positions.max() <= 3.0 + 1e-12


def test_lag_approaches_first_order_response(design):
    lag_s = 0.2
    plant = LinearPlant(
        design, TRIM, RATE_HZ, surface_limits=_limits(rate_deg_s=1000.0, lag_s=lag_s), epr_lag_s=0.0
    )
    step = 0.01
    plant.set_inputs([TRIM.elevator_rad + step, TRIM.stabilizer_rad, TRIM.epr])
    for _ in range(int(lag_s * RATE_HZ)):  # one time constant
        plant.step()
    moved = plant.outputs()[OUT["elevator_rad"]] - TRIM.elevator_rad
    # JSBSim's Tustin lag responds to a step like 1 - exp(-(t - dt/2)/tau) (its half-frame delay),
    # to O((dt/tau)^2) ~ 2e-3 of the step at 120 Hz, tau 0.2 s.
    expected = 1.0 - math.exp(-(lag_s - 0.5 / RATE_HZ) / lag_s)
    assert moved / step == pytest.approx(expected, abs=2e-3)


def test_stuck_surface_does_not_move(design):
    plant = LinearPlant(design, TRIM, RATE_HZ, surface_limits=_limits(), epr_lag_s=0.0)
    plant.set_inputs([TRIM.elevator_rad + 0.02, TRIM.stabilizer_rad, TRIM.epr])
    for _ in range(6):
        plant.step()
    held = plant.outputs()[OUT["elevator_rad"]]
    plant.set_stuck("elevator", True)
    plant.set_inputs([TRIM.elevator_rad - 0.1, TRIM.stabilizer_rad + 0.05, TRIM.epr])
    for _ in range(60):
        plant.step()
    out = plant.outputs()
    assert out[OUT["elevator_rad"]] == held
    assert out[OUT["stabilizer_rad"]] > TRIM.stabilizer_rad + 0.04  # the other surface still moves
    plant.set_stuck("elevator", False)
    plant.step()
    assert plant.outputs()[OUT["elevator_rad"]] < held  # released, it moves again


def test_effectiveness_scales_the_control_column(design):
    pos = np.array([TRIM.elevator_rad + 0.02, TRIM.stabilizer_rad, TRIM.epr])
    plant = LinearPlant(design, TRIM, RATE_HZ)
    plant.set_effectiveness("elevator", 0.25)
    for _ in range(RATE_HZ):
        plant.step_with_positions(pos)
    B = np.asarray(design["B_p"], float).copy()
    B[:, 0] *= 0.25
    expected = _continuous(
        design, np.zeros(4), pos - [TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr], 1.0, B=B
    )
    np.testing.assert_allclose(plant.state_deviation(), expected, atol=1e-9, rtol=0)  # as above


def test_damage_adds_scaled_A_delta(design):
    pos = np.array([TRIM.elevator_rad, TRIM.stabilizer_rad + 0.01, TRIM.epr])
    plant = LinearPlant(design, TRIM, RATE_HZ)
    plant.set_damage(0.05)  # half the paper's 10 % change
    for _ in range(RATE_HZ):
        plant.step_with_positions(pos)
    A = np.asarray(design["A_p"], float) + 0.5 * np.asarray(design["A_delta"], float)[1:, 1:]
    expected = _continuous(
        design, np.zeros(4), pos - [TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr], 1.0, A=A
    )
    np.testing.assert_allclose(plant.state_deviation(), expected, atol=1e-9, rtol=0)  # as above


def test_altitude_integrates_climb(design):
    """h' = V sin(gamma): hold a pitch-up surface deflection and compare with the integral."""
    plant = LinearPlant(design, TRIM, RATE_HZ)
    pos = np.array([TRIM.elevator_rad - 0.005, TRIM.stabilizer_rad, TRIM.epr + 0.05])
    hdot = []
    for _ in range(10 * RATE_HZ):
        out = plant.outputs()
        hdot.append(out[OUT["vtas_mps"]] * math.sin(out[OUT["fpa_rad"]]))
        plant.step_with_positions(pos)
    climbed = plant.outputs()[OUT["altitude_m"]] - TRIM.altitude_m
    # Left Riemann sum vs the plant's trapezoid: they differ by O(dt * max|h''| * T) ~ centimetres.
    assert climbed == pytest.approx(np.sum(hdot) / RATE_HZ, abs=0.1)
    assert abs(climbed) > 1.0


def test_unknown_surface_refused(design):
    """One error type for "no such surface", still a KeyError for callers that caught that."""
    from cosim.infra.errors import UnknownSurfaceError

    plant = LinearPlant(design, TRIM, RATE_HZ)
    for call in (
        lambda: plant.set_stuck("rudder", True),
        lambda: plant.set_effectiveness("rudder", 0.5),
        lambda: plant.surface_limits("rudder"),
        lambda: LinearPlant(
            design, TRIM, RATE_HZ, actuators={"aileron": {"rate_limit_deg_s": 5.0}}
        ),
    ):
        with pytest.raises(UnknownSurfaceError, match="rudder|aileron") as caught:
            call()
        assert isinstance(caught.value, KeyError) and isinstance(caught.value, ValueError)
        assert not str(caught.value).startswith("'")  # the message itself, not KeyError's repr


def test_scenario_overrides_replace_defaults(design):
    plant = LinearPlant(
        design, TRIM, RATE_HZ, actuators={"stabilizer": {"rate_limit_deg_s": 2.0, "max_deg": 2.5}}
    )
    lim = plant.surface_limits("stabilizer")
    assert lim.rate_limit_rad_s == pytest.approx(math.radians(2.0))
    assert lim.max_rad == pytest.approx(math.radians(2.5))
    assert plant.surface_limits("elevator") == DEFAULT_ACTUATORS["elevator"]


def test_replay_equals_frame_by_frame(design):
    """replay (modal filters, changes applied at their frame) = step_with_positions frame by
    frame."""
    rng = np.random.default_rng(5)
    trim_u = np.array([TRIM.elevator_rad, TRIM.stabilizer_rad, TRIM.epr])
    positions = trim_u + np.cumsum(rng.normal(0.0, 2e-4, size=(600, 3)), axis=0)
    changes = [(150, "set_effectiveness", ("elevator", 0.4)), (400, "set_damage", (0.1,))]
    fast = LinearPlant(design, TRIM, RATE_HZ).replay(positions, changes)
    slow_plant = LinearPlant(design, TRIM, RATE_HZ)
    slow = [slow_plant.outputs().copy()]
    for k, pos in enumerate(positions):
        for frame, hook, args in changes:
            if frame == k:
                getattr(slow_plant, hook)(*args)
        slow_plant.step_with_positions(pos)
        slow.append(slow_plant.outputs().copy())
    slow = np.array(slow)
    # Round-off of the modal form against the recursion (see test_loop.LOCKSTEP_ATOL): angles and
    # rates to 1e-12, airspeed to 1e-10 m/s, altitude to 1e-9 m.
    np.testing.assert_allclose(fast[:, [0, 2, 3, 4]], slow[:, [0, 2, 3, 4]], atol=1e-12, rtol=0)
    np.testing.assert_allclose(fast[:, 1], slow[:, 1], atol=1e-10, rtol=0)
    np.testing.assert_allclose(fast[:, 5], slow[:, 5], atol=1e-9, rtol=0)
    assert np.ptp(fast[:, 4]) > 1e-3  # the inputs really moved it
