"""The project's JSBSim B747 airframe, flown: trim, hold, actuators, fault hooks, bad input.

Budget: the whole file runs in a few seconds (JSBSim steps this airframe at >100k steps/s).
"""

import math

import numpy as np
import pytest

from cosim.infra.errors import InputError, TrimError
from cosim.infra.units import RAD_PER_DEG
from cosim.plants import actuators as act
from cosim.plants.jsbsim_plant import INTEGRATORS, OUTPUT_NAMES, JSBSimPlant

# Not in `make test-fast` (issue 22): 60 s airframe flights and trims.
pytestmark = pytest.mark.slow

IDX = {name: i for i, name in enumerate(OUTPUT_NAMES)}
RATE_HZ = 120
DT = 1.0 / RATE_HZ


def _trimmed(**kwargs):
    plant = JSBSimPlant(rate_hz=RATE_HZ, **kwargs)
    trim = plant.trim()
    return plant, trim, np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])


def _fly(plant, u, seconds):
    """Hold command u for `seconds`; return the outputs after every step."""
    rows = []
    for _ in range(int(round(seconds * RATE_HZ))):
        plant.set_inputs(u)
        plant.step()
        rows.append(plant.outputs())
    return np.array(rows)


def test_trim_at_design_point_lands_on_the_stabilizer():
    plant, trim, _ = _trimmed()
    with plant:
        assert trim.mass_kg == pytest.approx(263000.0, abs=1.0)  # set through the point mass
        assert trim.vtas_mps == pytest.approx(92.6, abs=1e-6)
        assert trim.altitude_m == pytest.approx(600.0, abs=1e-3)
        assert abs(trim.fpa_rad) < 1e-9  # level trim asked for
        assert trim.elevator_rad == 0.0  # pitch trim is on the stabilizer
        lim = plant.surface_limits("stabilizer")
        assert lim.min_rad < trim.stabilizer_rad < lim.max_rad
        assert 0.0 < trim.alpha_rad < 12.0 * RAD_PER_DEG  # attached flow, below the stall break
        # issue 3: thrust fraction within 3 points of the paper's 25.6 %
        assert abs(trim.thrust_fraction - 0.256) <= 0.03
        # JSBSim issue #1440: after the hand-over the public command path carries the trim
        assert plant["fcs/trim-mode"] == 0
        assert plant["fcs/epr-cmd"] == pytest.approx(trim.epr, abs=1e-12)
        assert plant["fcs/stabilizer-cmd-rad"] == pytest.approx(trim.stabilizer_rad, abs=1e-12)


def test_trim_holds_for_60_s_hands_off():
    plant, trim, u = _trimmed()
    with plant:
        y0 = plant.outputs()
        rows = _fly(plant, u, 60.0)
        assert plant.time_s == 60.0  # integer step counter
        drift = np.abs(rows - y0)
        # issue 3's hold tolerances, over the whole 60 s, not only at the end
        assert drift[:, IDX["alpha_rad"]].max() < 0.01 * RAD_PER_DEG
        assert drift[:, IDX["vtas_mps"]].max() < 0.05
        assert drift[:, IDX["altitude_m"]].max() < 1.0
        # the EPR delivered through the FCS path stays at the trimmed value (JSBSim issue #1440)
        assert drift[:, IDX["epr"]].max() < 1e-12


def test_failed_trim_says_what_did_not_converge():
    with JSBSimPlant() as plant:
        with pytest.raises(TrimError) as info:
            plant.trim(vtas_mps=45.0)  # far below the stall speed at 263 t
        message = str(info.value)
        assert "did not converge" in message and "wdot" in message and "udot" in message


def test_elevator_lag_time_constant_measured_in_flight():
    plant, trim, u = _trimmed()
    with plant:
        step = (
            0.1 * RAD_PER_DEG
        )  # small: the lag's initial rate (1.5 deg/s) stays below the rate limit
        u[0] += step
        rows = _fly(plant, u, 0.5)
        response = (rows[:, IDX["elevator_rad"]] - trim.elevator_rad) / step
        t = DT * np.arange(1, len(rows) + 1)
        t63 = t[np.argmax(response >= 1.0 - math.exp(-1.0))]
        tau = plant.surface_limits("elevator").lag_s
        # JSBSim's lag is a Tustin (bilinear) filter: a command step between samples comes out as
        # the continuous lag delayed by dt/2; the crossing time is resolved to one step.
        assert abs(t63 - (tau + DT / 2)) <= DT
        assert response[-1] == pytest.approx(1.0, abs=1e-3)  # 7.5 time constants


def test_stabilizer_rate_limit_measured_in_flight():
    plant, trim, u = _trimmed()
    with plant:
        u[1] = trim.stabilizer_rad + 2.0 * RAD_PER_DEG
        rows = _fly(plant, u, 3.0)
        pos = np.concatenate([[trim.stabilizer_rad], rows[:, IDX["stabilizer_rad"]]])
        rate = np.diff(pos) / DT
        limit = plant.surface_limits("stabilizer").rate_limit_rad_s
        assert rate.max() <= limit * (1 + 1e-9)  # never faster than the limit
        # during the ramp (after the 0.1 s lag has built up) it moves at the limit
        assert np.median(rate[30:200]) == pytest.approx(limit, rel=1e-6)


def test_elevator_position_limit_measured_in_flight():
    plant, trim, u = _trimmed()
    with plant:
        u[0] = 30.0 * RAD_PER_DEG  # beyond the +17 deg stop
        rows = _fly(plant, u, 1.5)
        pos = rows[:, IDX["elevator_rad"]]
        lim = plant.surface_limits("elevator")
        assert pos.max() <= lim.max_rad + 1e-12
        assert pos[-1] == pytest.approx(lim.max_rad, abs=1e-9)


@pytest.mark.parametrize("epr_lag_s", [None, 1.5])  # the default, and a scenario's [engine] lag_s
def test_engine_lag_measured_in_flight(epr_lag_s):
    plant, trim, u = _trimmed(epr_lag_s=epr_lag_s)
    expected_lag_s = act.EPR_LAG_S if epr_lag_s is None else epr_lag_s
    with plant:
        step = 0.02
        u[2] += step
        rows = _fly(plant, u, 4.0)
        response = (rows[:, IDX["epr"]] - trim.epr) / step
        t = DT * np.arange(1, len(rows) + 1)
        t63 = t[np.argmax(response >= 1.0 - math.exp(-1.0))]
        assert abs(t63 - (expected_lag_s + DT / 2)) <= DT  # same Tustin-lag reasoning
        assert (
            plant.airframe_info()["epr"]["lag_s"] == expected_lag_s
        )  # the manifest says what flew


def test_actuator_overrides_are_applied_before_trim():
    overrides = {"stabilizer": {"rate_limit_deg_s": 0.5, "max_deg": 2.0, "lag_s": 0.2}}
    plant, trim, u = _trimmed(actuators=overrides)
    with plant:
        lim = plant.surface_limits("stabilizer")
        assert lim.rate_limit_rad_s == pytest.approx(0.5 * RAD_PER_DEG)
        assert lim.max_rad == pytest.approx(2.0 * RAD_PER_DEG) and lim.lag_s == 0.2
        u[1] = 10.0 * RAD_PER_DEG
        rows = _fly(plant, u, 12.0)
        pos = np.concatenate([[trim.stabilizer_rad], rows[:, IDX["stabilizer_rad"]]])
        assert np.diff(pos).max() / DT <= lim.rate_limit_rad_s * (1 + 1e-9)
        assert pos.max() <= lim.max_rad + 1e-12


def test_stuck_surface_freezes_and_releases():
    plant, trim, u = _trimmed()
    with plant:
        plant.set_stuck("elevator", True)
        u[0] += 2.0 * RAD_PER_DEG
        rows = _fly(plant, u, 1.0)
        assert np.abs(rows[:, IDX["elevator_rad"]] - trim.elevator_rad).max() == 0.0
        plant.set_stuck("elevator", False)
        rows = _fly(plant, u, 1.0)
        assert rows[-1, IDX["elevator_rad"]] == pytest.approx(u[0], abs=1e-4)


def _elevator_and_stiffness(plant, trim):
    """(dqdot/d elevator, dqdot/dq, dqdot/dalpha) by central differences at the trim state."""
    x0 = np.array([0.0, trim.vtas_mps, trim.alpha_rad, trim.theta_rad])
    u0 = np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr])
    h = 1e-3

    def qdot(x, u):
        return plant.state_derivatives(x, u)[0][0]

    de = (qdot(x0, u0 + [h, 0, 0]) - qdot(x0, u0 - [h, 0, 0])) / (2 * h)
    dq = (qdot(x0 + [h, 0, 0, 0], u0) - qdot(x0 - [h, 0, 0, 0], u0)) / (2 * h)
    da = (qdot(x0 + [0, 0, h, 0], u0) - qdot(x0 - [0, 0, h, 0], u0)) / (2 * h)
    return np.array([de, dq, da])


def test_loss_of_effectiveness_and_damage_scale_the_aerodynamics():
    plant, trim, _ = _trimmed()
    with plant:
        nominal = _elevator_and_stiffness(plant, trim)
        plant.set_effectiveness("elevator", 0.5)
        halved = _elevator_and_stiffness(plant, trim)
        # a loss of effectiveness scales the surface's aerodynamic terms, nothing else
        assert halved[0] == pytest.approx(0.5 * nominal[0], rel=1e-6)
        assert halved[1:] == pytest.approx(nominal[1:], rel=1e-9)
        plant.set_effectiveness("elevator", 1.0)
        plant.set_damage(0.1)
        damaged = _elevator_and_stiffness(plant, trim)
        # the paper's 10 % damage: pitch damping and stiffness 10 % weaker (A^delta q-row ~ +11 %)
        assert damaged[1:] == pytest.approx(0.9 * nominal[1:], rel=1e-6)
        assert damaged[0] == pytest.approx(nominal[0], rel=1e-9)


def test_stabilizer_effectiveness_upsets_the_trim_in_flight():
    plant, trim, u = _trimmed()
    with plant:
        plant.set_effectiveness("stabilizer", 0.5)
        rows = _fly(plant, u, 3.0)
        # the trimmed stabilizer (-2 deg, nose up) loses half its moment: the nose drops
        assert rows[-1, IDX["theta_rad"]] < trim.theta_rad - 0.5 * RAD_PER_DEG


def test_bad_inputs_are_typed_errors():
    with pytest.raises(InputError):
        JSBSimPlant(aircraft="no_such_airframe")
    with pytest.raises(InputError):
        JSBSimPlant(actuators={"aileron": {"lag_s": 0.1}})
    with pytest.raises(InputError):
        JSBSimPlant(actuators={"elevator": {"rate_limit_deg_s": -1.0}})
    with JSBSimPlant() as plant:
        with pytest.raises(InputError):
            plant.trim(mass_kg=100000.0)  # below the empty mass
        with pytest.raises(ValueError):
            plant.set_effectiveness("rudder", 0.5)


def test_airframe_info_records_integrators_and_files():
    with JSBSimPlant() as plant:
        plant.trim()
        info = plant.airframe_info()
        for prop, (code, _) in INTEGRATORS.items():
            assert plant[prop] == code  # JSBSim really uses them
    assert set(info["integrators"].values()) == {"Adams-Bashforth 4", "Buss 1"}
    assert "aerodynamics.xml" in info["files"] and len(info["files"]["aerodynamics.xml"]) == 64
    assert info["flap_deg"] == 20.0 and info["gear"] == "up"


def test_uncalibrated_variant_flies_with_the_same_surfaces():
    plant, trim, u = _trimmed(aircraft="b747_ftc_uncalibrated")
    with plant:
        assert trim.elevator_rad == 0.0
        assert plant.surface_limits("stabilizer") == act.DEFAULT_ACTUATORS["stabilizer"]
        y0 = plant.outputs()
        rows = _fly(plant, u, 10.0)
        assert abs(rows[-1, IDX["vtas_mps"]] - y0[IDX["vtas_mps"]]) < 0.05  # it trims too


def test_turbulence_is_seeded_and_disturbs():
    def fly(seed):
        plant, trim, u = _trimmed(turbulence={"kind": "milspec", "severity": 3, "seed": seed})
        with plant:
            return _fly(plant, u, 5.0)[:, IDX["alpha_rad"]], trim

    a, trim = fly(1)
    b, _ = fly(1)
    c, _ = fly(2)
    assert np.array_equal(a, b)  # a seed reproduces a run exactly
    assert not np.array_equal(a, c)
    assert np.abs(a - trim.alpha_rad).max() > 0.05 * RAD_PER_DEG  # moderate turbulence is felt
    with pytest.raises(InputError):
        JSBSimPlant(turbulence={"kind": "gusty", "severity": 3})
