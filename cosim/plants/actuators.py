"""Actuator and engine-lag figures of the project's B747 airframe (no jsbsim import).

The JSBSim airframe (``aircraft/b747_ftc/flight_control.xml``) reads its defaults from properties
that :class:`cosim.plants.jsbsim_plant.JSBSimPlant` sets from this module, and the linear plant uses
the same numbers, so both plants share one actuator model, in JSBSim FGActuator's order: command ->
first-order lag -> rate limit -> position clip. Angles in radians, rates in rad/s, time constants in
seconds.
"""

from dataclasses import asdict, dataclass

from cosim.infra.units import RAD_PER_DEG
from cosim.plants.interface import SURFACES  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class SurfaceLimits:
    """Position limits (rad), rate limit (rad/s) and first-order lag time constant (s) of a surface.

    Sign convention: positive deflection is trailing edge down (airplane nose down).
    """

    min_rad: float
    max_rad: float
    rate_limit_rad_s: float
    lag_s: float

    def to_dict(self):
        return asdict(self)


@dataclass(frozen=True)
class TrimPoint:
    """A trimmed flight condition: absolute values, SI and radians.

    ``thrust_fraction`` is the trimmed thrust over the maximum (EPR_MAX) thrust at the same flight
    condition; the seed paper quotes 25.6 % at its design point.
    """

    mass_kg: float
    vtas_mps: float
    altitude_m: float
    alpha_rad: float
    theta_rad: float
    fpa_rad: float
    elevator_rad: float
    stabilizer_rad: float
    epr: float
    thrust_fraction: float

    def to_dict(self):
        return asdict(self)


DEFAULT_ACTUATORS = {
    # Elevator: -20 deg (TE up) .. +17 deg (TE down), the B747 elevator travel as commonly quoted
    # (about 20 deg up / 17 deg down); not checked against a primary Boeing document in this
    # project. 37 deg/s and a 1/15 s lag (15 rad/s bandwidth) are justified as typical of the
    # hydraulic power control units of large transports (rates 30-40 deg/s); they are engineering
    # choices, not B747 data.
    "elevator": SurfaceLimits(
        min_rad=-20.0 * RAD_PER_DEG,
        max_rad=17.0 * RAD_PER_DEG,
        rate_limit_rad_s=37.0 * RAD_PER_DEG,
        lag_s=1.0 / 15.0,
    ),
    # Stabilizer: -12 deg .. +3 deg, B747-400 Maintenance Manual 27-41-00, Figure 501 (stabilizer
    # trim units: 0 units = +3 deg, 15 units = -12 deg, 1 unit = 1 deg). The jackscrew is slow: the
    # B747-400's trim rate is 0.25 deg/s below 220 kt and 0.10 deg/s above 230 kt (B747-400
    # Maintenance Manual 22-22-00, Fig. 5, "Stabilizer Trim Rate Schedule"), which
    # profiles/b747_realistic.toml flies. The seed paper uses the stabilizer as a primary pitch
    # control (the fixed allocation sends ~0.9 of the virtual control to it), so this default is 1.0
    # deg/s, 4x the trim rate: an engineering choice that keeps a slow jackscrew-like surface the
    # paper's allocation can still be studied on, with a 0.1 s lag (also a choice: the manual bounds
    # only the start and reversal, within 1 s, MM 27-41-06). Scenarios can override all four values.
    "stabilizer": SurfaceLimits(
        min_rad=-12.0 * RAD_PER_DEG,
        max_rad=3.0 * RAD_PER_DEG,
        rate_limit_rad_s=1.0 * RAD_PER_DEG,
        lag_s=0.1,
    ),
}

#: First-order engine lag from EPR command to EPR (s), small perturbations about mid-range power. An
#: engineering choice, not engine data. It was 1.5 s; with it the paper's PI autothrottle (Kp 0.6, :
# Ki 0.9, designed on a model with instantaneous EPR) is not damped: measured on long_climb (110 s),
#: the airspeed oscillation grows at 1.5 s (the linear twin stalls at 95 s) and still grows slowly
# at : 1.0 s, while 0.75 s and 0.5 s hold it at 0.001-0.002 m/s peak-to-peak (scenarios/README.md, :
# "Choosing the flight configuration"). 0.5 s keeps a factor of ~2 from that ~0.9 s boundary. The :
# FPA sag of the long climb (0.46 deg) is the same at every lag tried. A slower engine is a limit :
# of the paper's autothrottle, not of its sliding-mode law.
EPR_LAG_S = 0.5

#: EPR range. Idle is taken as EPR 1.0 (no net thrust in the project's thrust law); EPR_MAX is the
# EPR : at which the thrust law gives the rated sea-level static thrust (see
# aircraft/b747_ftc/README.md).
EPR_MIN = 1.0

#: Rated sea-level static thrust of the four engines (N): 4 x 54,750 lbf, the take-off rating of the
#: P&W JT9D-7R4G2 (FAA type certificate data sheet of the JT9D series) fitted to late
# B747-200/-300s.
RATED_THRUST_N = 4 * 54750.0 * 4.4482216152605

#: Thrust per unit EPR at sea level (N), T = THRUST_PER_EPR_N * (p/p0) * (EPR - 1). Calibrated so
# that : dVdot/dEPR at the design point equals the paper's B_p (5.7071 m/s^2 per unit EPR); see the
# README.
THRUST_PER_EPR_N = 1618572.0

EPR_MAX = EPR_MIN + RATED_THRUST_N / THRUST_PER_EPR_N


def with_overrides(limits, overrides):
    """Return ``limits`` with scenario overrides applied.

    Parameters
    ----------
    limits : SurfaceLimits
    overrides : mapping or None
        Any of ``rate_limit_deg_s``, ``lag_s``, ``min_deg``, ``max_deg``.
    """
    if not overrides:
        return limits
    known = {"rate_limit_deg_s", "lag_s", "min_deg", "max_deg"}
    unknown = set(overrides) - known
    if unknown:
        raise ValueError(
            f"unknown actuator override(s): {sorted(unknown)}; expected {sorted(known)}"
        )
    values = asdict(limits)
    if "rate_limit_deg_s" in overrides:
        values["rate_limit_rad_s"] = float(overrides["rate_limit_deg_s"]) * RAD_PER_DEG
    if "lag_s" in overrides:
        values["lag_s"] = float(overrides["lag_s"])
    if "min_deg" in overrides:
        values["min_rad"] = float(overrides["min_deg"]) * RAD_PER_DEG
    if "max_deg" in overrides:
        values["max_rad"] = float(overrides["max_deg"]) * RAD_PER_DEG
    result = SurfaceLimits(**values)
    if not result.min_rad < result.max_rad:
        raise ValueError("actuator min must be below max")
    if result.rate_limit_rad_s <= 0.0 or result.lag_s < 0.0:
        raise ValueError("actuator rate limit must be > 0 and lag >= 0")
    return result
