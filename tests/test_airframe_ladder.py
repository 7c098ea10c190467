"""The airframe's assumption-ladder switches (issue 14, part 1), on the real JSBSim airframe.

Each rung of the ladder, and the full airframe with one effect removed, must trim to the same point
and linearize there to the same A_p, B_p; away from trim each switch must change what it claims and
nothing else. With every switch off the plant flies bit-for-bit the plain airframe.

Budget: a few seconds (a trim and a linearization cost ~40 ms each).
"""

import math

import numpy as np
import pytest

from cosim.analysis.linearize import linearize_plant
from cosim.infra.errors import InputError
from cosim.infra.units import RAD_PER_DEG
from cosim.plants.jsbsim_plant import LADDER_EFFECTS, LADDER_SWITCHES, JSBSimPlant, ladder_switches

# Not in `make test-fast` (issue 22): flies every rung of the airframe ladder.
pytestmark = pytest.mark.slow

#: The switched airframe's A, B equal the full airframe's to this (absolute, SI/rad). At trim every
#: switched term equals the original one to the last bit, so the entries differ only by round-off in
#: the forces (~1e-13 m/s^2) divided by the linearizer's 2 h (2e-3): measured <= 6e-11. A real
# change : of a derivative would show at >= 1e-6 (the smallest nonzero entries are ~4e-4); the
# linearizer's : own h-versus-h/2 band is 1e-5.
AB_ATOL = 1e-9

ORDER = list(LADDER_EFFECTS)
REMOVABLE = [e for e in ORDER if LADDER_EFFECTS[e]]
# the cumulative ladder on the airframe: rung "top" has every effect after it removed
RUNGS = {
    f"rung {top}": ORDER[i + 1 :] for i, top in enumerate(ORDER) if i >= ORDER.index("rigid_body")
}
ONE_AT_A_TIME = {f"full minus {e}": [e] for e in REMOVABLE}
COMBINATIONS = {**RUNGS, **ONE_AT_A_TIME, "every switch": REMOVABLE}


def _trimmed(ladder=None, **kwargs):
    plant = JSBSimPlant(ladder=ladder, **kwargs)
    trim = plant.trim()
    x0 = np.array([0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
    u0 = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
    return plant, trim, x0, u0


@pytest.fixture(scope="module")
def full():
    plant, trim, _, _ = _trimmed()
    with plant:
        return trim, linearize_plant(plant)


def _fly(plant, trim, frames=600):
    """Varying commands about trim (elevator +-2 deg, stabilizer +-1 deg, EPR +-0.02); outputs per
    frame."""
    rows = [plant.outputs().copy()]
    for i in range(frames):
        plant.set_inputs(
            [
                2.0 * RAD_PER_DEG * math.sin(i / 30.0),
                trim.stabilizer_rad + RAD_PER_DEG * math.sin(i / 50.0),
                trim.epr + 0.02 * math.sin(i / 70.0),
            ]
        )
        plant.step()
        rows.append(plant.outputs().copy())
    return np.array(rows)


def test_with_every_switch_off_the_plant_flies_bit_for_bit_the_plain_airframe():
    plain, trim, _, _ = _trimmed()
    with plain:
        expected = _fly(plain, trim)
    switched_off, trim_off, _, _ = _trimmed(ladder={})
    with switched_off:
        flown = _fly(switched_off, trim_off)
        assert switched_off.airframe_info()["ladder"]["switches"] == dict.fromkeys(
            LADDER_SWITCHES, False
        )
    assert trim_off == trim
    assert flown.tobytes() == expected.tobytes()


@pytest.mark.parametrize("removed", list(COMBINATIONS.values()), ids=list(COMBINATIONS))
def test_every_combination_trims_and_linearizes_like_the_full_airframe(full, removed):
    full_trim, full_lin = full
    plant, trim, _, _ = _trimmed(ladder=ladder_switches(removed))
    with plant:
        assert trim == full_trim  # the trim is the full airframe's, bit for bit
        lin = linearize_plant(plant)
    assert lin.consistent
    assert np.max(np.abs(lin.A - full_lin.A)) <= AB_ATOL
    assert np.max(np.abs(lin.B - full_lin.B)) <= AB_ATOL


def test_switches_hold_at_the_trim_for_a_few_seconds():
    plant, trim, _, u0 = _trimmed(ladder=ladder_switches(REMOVABLE))
    with plant:
        y0 = plant.outputs().copy()
        for _ in range(360):
            plant.set_inputs(u0)
            plant.step()
        y = plant.outputs()
    assert abs(y[2] - y0[2]) < 1e-4 * RAD_PER_DEG  # alpha
    assert abs(y[1] - y0[1]) < 1e-3  # airspeed (m/s)


def _at_altitude(plant, x0, u0, altitude_m):
    plant.state_derivatives(x0, u0, altitude_m=altitude_m)
    return plant["aero/coefficient/CLwb"], plant["forces/fbx-external-lbs"], plant["aero/mach-used"]


@pytest.mark.parametrize(
    "ladder",
    [None, {"air_held": True}, {"thrust_lapse_held": True}],
    ids=["full", "air_held", "thrust_lapse_held"],
)
def test_atmosphere_switches_hold_the_trim_air_and_thrust_500_m_up(ladder):
    plant, trim, x0, u0 = _trimmed(ladder=ladder)
    with plant:
        lift0, thrust0, mach0 = _at_altitude(plant, x0, u0, trim.altitude_m)
        rho0, delta0 = plant["atmosphere/rho-slugs_ft3"], plant["atmosphere/delta"]
        lift1, thrust1, mach1 = _at_altitude(plant, x0, u0, trim.altitude_m + 500.0)
        rho1, delta1 = plant["atmosphere/rho-slugs_ft3"], plant["atmosphere/delta"]
    air_held = bool(ladder and ladder.get("air_held"))
    lapse_held = bool(ladder and ladder.get("thrust_lapse_held"))
    assert rho1 / rho0 < 0.96 and delta1 / delta0 < 0.95  # the atmosphere itself changes
    # same state, same surfaces: the lift follows the density unless the air is held
    assert lift1 / lift0 == pytest.approx(1.0 if air_held else rho1 / rho0, rel=1e-12)
    if air_held:
        assert mach1 == pytest.approx(mach0, rel=1e-12)
    else:
        assert mach1 > mach0 + 1e-3  # the air is colder up there: the speed of sound falls
    # the thrust follows the pressure ratio unless its lapse is held
    assert thrust1 / thrust0 == pytest.approx(1.0 if lapse_held else delta1 / delta0, rel=1e-12)


def _coefficients(plant, x0, u0, dalpha_deg):
    plant.state_derivatives(x0 + [0.0, 0.0, dalpha_deg * RAD_PER_DEG, 0.0], u0)
    qs = plant["aero/qbar-used-psf"] * plant["metrics/Sw-sqft"]
    return np.array([plant["aero/cl-wb"], plant["aero/coefficient/CD"] / qs])


def test_aero_linear_is_the_tangent_of_the_tables_at_trim():
    h = 0.5  # deg, for the full airframe's slopes at trim
    plant, trim, x0, u0 = _trimmed()
    with plant:
        c0 = _coefficients(plant, x0, u0, 0.0)
        up, down = _coefficients(plant, x0, u0, h), _coefficients(plant, x0, u0, -h)
        slope = (up - down) / (2 * h)  # [CL, CD] per deg
        curvature = (up - 2 * c0 + down) / h**2
        table = {d: _coefficients(plant, x0, u0, d) for d in (4.0, 7.0)}
    linear_plant, _, _, _ = _trimmed(ladder={"aero_linear": True})
    with linear_plant:
        assert _coefficients(linear_plant, x0, u0, 0.0) == pytest.approx(c0, rel=1e-12)
        linear = {d: _coefficients(linear_plant, x0, u0, d) for d in (4.0, 7.0)}
    for d in (4.0, 7.0):
        assert linear[d] == pytest.approx(c0 + slope * d, rel=1e-9)
    # 4 deg up (alpha 9 deg) the lift table is still straight; the drag polar's curvature is missing
    assert linear[4.0][0] == pytest.approx(table[4.0][0], rel=1e-12)
    assert table[4.0][1] - linear[4.0][1] == pytest.approx(0.5 * curvature[1] * 4.0**2, rel=1e-6)
    assert table[4.0][1] - linear[4.0][1] > 0.01
    # 7 deg up (alpha 12 deg) the lift table has broken (stall begins at 10 deg); the tangent has
    # not
    assert linear[7.0][0] - table[7.0][0] > 0.01


def _faulted(deviation_only):
    """Linearizations and trim-state derivatives: nominal, 50 % stabilizer effectiveness, 10 %
    damage."""
    plant, _, x0, u0 = _trimmed(ladder={"fault_deviation_only": deviation_only})
    with plant:
        out = {"nominal": (plant.state_derivatives(x0, u0)[0], linearize_plant(plant))}
        plant.set_effectiveness("stabilizer", 0.5)
        out["loe"] = (plant.state_derivatives(x0, u0)[0], linearize_plant(plant))
        plant.set_effectiveness("stabilizer", 1.0)
        plant.set_damage(0.1)
        out["damage"] = (plant.state_derivatives(x0, u0)[0], linearize_plant(plant))
    return out


def test_fault_deviation_only_removes_the_trim_share_of_the_faults():
    airframe, paper = _faulted(False), _faulted(True)
    for model in (airframe, paper):
        (_, nominal), (_, loe) = model["nominal"], model["loe"]
        # both halve the stabilizer's control derivatives (the paper's B_p column) ...
        assert loe.B[:3, 1] == pytest.approx(0.5 * nominal.B[:3, 1], rel=1e-8)
        assert np.max(np.abs(loe.B[:, [0, 2]] - nominal.B[:, [0, 2]])) <= AB_ATOL
    # ... and damage weakens the alpha and q derivatives alike (Cm_q by exactly 10 %)
    for model in (airframe, paper):
        assert model["damage"][1].A[0, 0] == pytest.approx(
            0.9 * model["nominal"][1].A[0, 0], rel=1e-9
        )
    weakened = [
        m["damage"][1].A[:, [0, 2]] - m["nominal"][1].A[:, [0, 2]] for m in (airframe, paper)
    ]
    assert np.max(np.abs(weakened[0] - weakened[1])) <= 1e-6
    # the paper's faults: no step at trim, and the loss of effectiveness leaves A as it was
    base = paper["nominal"][0]
    assert np.max(np.abs(paper["loe"][0] - base)) < 1e-9
    assert np.max(np.abs(paper["damage"][0] - base)) < 1e-9
    assert np.max(np.abs(paper["loe"][1].A - paper["nominal"][1].A)) <= AB_ATOL
    assert (
        np.max(np.abs(paper["damage"][1].A[:, 1] - paper["nominal"][1].A[:, 1])) <= 1e-9
    )  # d/dV: trim lift kept
    # the airframe's: half the trimmed stabilizer's nose-up moment goes, damage takes lift at trim
    base = airframe["nominal"][0]
    assert airframe["loe"][0][0] - base[0] < -0.01  # qdot (rad/s^2)
    assert airframe["damage"][0][2] - base[2] > 1e-3  # alphadot (rad/s): lift lost
    assert np.max(np.abs(airframe["loe"][1].A - airframe["nominal"][1].A)) > 1e-4


def _step_response(ladder, command):
    plant, trim, _, u0 = _trimmed(ladder=ladder)
    with plant:
        u = u0 + command
        plant.set_inputs(u)
        plant.step()
        plant.step()  # a command reaches the position one frame later
        return plant.outputs()[6:9] - u


def test_no_actuator_lag_and_no_actuator_limits_pass_the_commands():
    # elevator 0.2 deg (inside its 37 deg/s rate per frame), stabilizer +6 deg to +4 deg, past its
    # +3 deg stop
    command = np.array([0.2 * RAD_PER_DEG, 6.0 * RAD_PER_DEG, 0.05])
    lagged = _step_response(None, command)
    assert np.all(np.abs(lagged) > 0.1 * command)  # lag (and the stabilizer's 1 deg/s rate limit)
    no_lag = _step_response({"no_actuator_lag": True}, command)
    assert no_lag[0] == 0.0 and no_lag[2] == 0.0  # elevator and EPR follow at once
    assert no_lag[1] < -5.0 * RAD_PER_DEG  # the stabilizer still rate limited
    free = _step_response({"no_actuator_lag": True, "no_actuator_limits": True}, command)
    assert np.all(free == 0.0)  # past the stop, faster than the rate limit


def test_unlagged_surface_sticks_and_a_zero_lag_no_longer_freezes_it():
    plant, trim, _, u0 = _trimmed(ladder={"no_actuator_lag": True})
    with plant:
        plant.set_stuck("elevator", True)
        for _ in range(12):
            plant.set_inputs(u0 + [RAD_PER_DEG, 0.0, 0.0])
            plant.step()
        assert plant.outputs()[6] == trim.elevator_rad
        assert plant.surface_limits("stabilizer").max_rad == pytest.approx(3.0 * RAD_PER_DEG)
    # an actuator lag of 0 means no lag (JSBSim's lag filter at zero bandwidth held the surface
    # still); 0.2 deg is inside the elevator's 37 deg/s rate limit per frame
    plant, trim, _, u0 = _trimmed(actuators={"elevator": {"lag_s": 0.0}})
    with plant:
        for _ in range(2):
            plant.set_inputs(u0 + [0.2 * RAD_PER_DEG, 0.0, 0.0])
            plant.step()
        assert plant.outputs()[6] == 0.2 * RAD_PER_DEG


def test_each_trim_is_the_full_airframes_and_refreshes_the_trim_values():
    plant, _, _, _ = _trimmed(ladder={"air_held": True, "aero_linear": True})
    with plant:
        high = plant.trim(altitude_m=1500.0)
        rho_trim = plant["cosim/trim/rho-slugs_ft3"]
        assert rho_trim == plant["atmosphere/rho-slugs_ft3"]
        assert plant["cosim/ladder/air-held"] == 1.0
        assert (
            plant.airframe_info()["ladder"]["trim_values"]["cosim/trim/rho-slugs_ft3"] == rho_trim
        )
    plain = JSBSimPlant()  # the same two trims (a trim starts from the last)
    with plain:
        plain.trim()
        assert plain.trim(altitude_m=1500.0) == high
        assert "ladder" not in plain.airframe_info()


def test_bad_ladder_input_is_one_line():
    with pytest.raises(InputError, match="ladder: density_held: unknown switch"):
        JSBSimPlant(ladder={"density_held": True})
    with pytest.raises(InputError, match="ladder: air_held: must be true or false"):
        JSBSimPlant(ladder={"air_held": 1})
    with pytest.raises(InputError, match="ladder: rigid_body: is the JSBSim airframe itself"):
        ladder_switches(["rigid_body"])
    with pytest.raises(InputError, match="ladder: weather: unknown effect"):
        ladder_switches(["weather"])
    # the uncalibrated variant shares the thrust and actuator switches, not the aerodynamic ones
    with pytest.raises(
        InputError, match="b747_ftc_uncalibrated has no switch cosim/ladder/aero-linear"
    ):
        JSBSimPlant(aircraft="b747_ftc_uncalibrated", ladder={"aero_linear": True})
    with JSBSimPlant(aircraft="b747_ftc_uncalibrated", ladder={"thrust_lapse_held": True}) as plant:
        plant.trim()
        assert plant["cosim/ladder/thrust-lapse-held"] == 1.0
