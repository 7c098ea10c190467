"""The scenario schema's building blocks: the physical bound of every numeric key, TOML's strict
types, the rule-failure helper and the frozen base table. :mod:`cosim.config.models` builds the
tables from them, :mod:`cosim.config.controller_models` the ``[controller]`` kinds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError, WrapValidator
from pydantic_core import PydanticCustomError


@dataclass(frozen=True)
class Bound:
    """The physical range of a numeric key: ``low <= value <= high`` (strict where ``*_open``),
    with the reason the range is that size (it is part of the error message)."""

    low: float
    high: float
    unit: str
    reason: str
    low_open: bool = False
    high_open: bool = False

    def check(self, value):
        """None when ``value`` is inside, else the sentence saying why not."""
        below = value <= self.low if self.low_open else value < self.low
        above = value >= self.high if self.high_open else value > self.high
        if not (below or above):
            return None
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return (
            f"must be in {left}{self.low:g}, {self.high:g}{right}{unit} ({self.reason}), not "
            f"{value:g}"
        )


#: The physical bounds of the numeric keys (scenarios/README.md, "Bounds", lists them).
# Rate-dependent : bounds (lags, prefilter) are checked against the scenario's own rates in the
# loader.
BOUNDS = {
    # The plant period must be small against the airframe's fastest dynamics, the elevator's 1/15 s
    # lag: 60 Hz is a quarter of it (JSBSim's default is 120 Hz). Above 1200 Hz (10x the default)
    # nothing in the airframe is resolved better while a run's time and memory grow with the rate.
    "timing.plant_rate_hz": Bound(
        60,
        1200,
        "Hz",
        "a period a quarter of the elevator's 1/15 s lag or "
        "less; at most 10x JSBSim's default 120 Hz",
    ),
    # A sampled law acts like its continuous design when sampled ~10x faster than the loop it
    # closes: the elevator actuator's 15 rad/s (2.4 Hz) bandwidth gives 25 Hz.
    "timing.controller_rate_hz": Bound(
        25,
        1200,
        "Hz",
        "about 10x the elevator actuator's 15 rad/s "
        "(2.4 Hz) bandwidth; at most the plant rate's bound",
    ),
    # B747-400: operating empty mass 178,756 kg (394,100 lb), maximum take-off mass 396,893 kg
    # (875,000 lb), Boeing 747-400 Airplane Characteristics for Airport Planning; the design point
    # is 263 t. The airframe's own empty mass (172.4 t) is below that range.
    "initial.mass_kg": Bound(
        178756.0,
        396893.0,
        "kg",
        "B747-400 operating empty mass 394,100 lb to maximum take-off mass 875,000 lb",
    ),
    # 50 m/s (97 kt) is below a B747's stall speed at any mass, even with landing flaps (the clean
    # airframe at 263 t does not trim at 52, 55 or 60 m/s, measured); the mass-dependent stall is
    # the trim's to find. 180 m/s is the harness monitor's vtas_max_mps (cosim/sim/loop.py Monitor,
    # ~350 kt TAS, near the B747-400's VMO of 365 KCAS at low altitude): a run above it is stopped
    # at once.
    "initial.vtas_mps": Bound(
        50.0,
        180.0,
        "m/s",
        "below 50 m/s no B747 mass can fly; the run monitor stops a flight at 180 m/s",
        high_open=True,
    ),
    # 30 m is the monitor's altitude_min_m (ground contact; a run below it is stopped at once); the
    # B747-400's service ceiling is 45,100 ft (13,747 m).
    "initial.altitude_m": Bound(
        30.0,
        13747.0,
        "m",
        "the run monitor stops a flight below 30 m; the B747-400's ceiling is 45,100 ft",
        low_open=True,
    ),
    # A transport climbs at a few degrees (the paper's steps are 3 deg; a B747 at full thrust and
    # light weight ~10 deg) and descends at ~3 deg on a glide slope; 15 deg covers both with margin.
    "initial.fpa_deg": Bound(-15.0, 15.0, "deg", "beyond any transport's climb or descent angle"),
    "reference.fpa.fpa_deg": Bound(
        -15.0, 15.0, "deg", "beyond any transport's climb or descent angle"
    ),
    # The paper uses rho = 2 and delta = 0.01 (Section 4.1). Plausibility bounds: ten times the
    # paper's rho; delta from a tenth of the paper's (which is already unstable on the airframe,
    # nominal_paper_delta.toml) to 40x the shared configuration's 0.25 (the sliding term is then a
    # weak linear gain rho/delta).
    "controller.rho": Bound(0.0, 20.0, "", "0 flies the linear law; 10x the paper's rho = 2"),
    "controller.delta": Bound(
        1e-3, 10.0, "", "a tenth of the paper's 0.01 to 40x the default 0.25"
    ),
    # Above 20 s (the length of the paper's FPA steps, Section 4.1) a prefiltered step never
    # settles.
    "reference.prefilter_tau_s": Bound(
        0.0, 20.0, "s", "at most the 20 s length of the paper's FPA steps", low_open=True
    ),
    # Surface actuators. 0.1 deg/s is a tenth of the airframe's jackscrew-like 1 deg/s stabilizer:
    # slower, the surface barely moves in a run, which is a jam (a fault kind). 100 deg/s is above
    # transport power control units (30-40 deg/s, cosim/plants/actuators.py) and most fighters'.
    "actuators.rate_limit_deg_s": Bound(
        0.1,
        100.0,
        "deg/s",
        "slower is a jam (a fault kind); faster than any aircraft surface actuator of this class",
    ),
    # A lag longer than 1 s (10x the stabilizer's 0.1 s, 15x the elevator's 1/15 s) is no longer a
    # hydraulic actuator; the lower bound (half a plant period) is checked in the loader.
    "actuators.lag_s": Bound(0.0, 1.0, "s", "10x the airframe's stabilizer lag", low_open=True),
    # The airframe's travel is -20..+17 deg (elevator) and -12..+3 deg (stabilizer); no tail surface
    # of a transport travels beyond +-30 deg.
    "actuators.travel_deg": Bound(
        -30.0, 30.0, "deg", "no transport tail surface travels beyond 30 deg"
    ),
    # 14 CFR 33.73(b): an engine must go from flight idle to 95 % of take-off thrust in 5 s, i.e. a
    # first-order lag of ~1.7 s; 5 s (95 % in 15 s) allows a badly degraded engine, not more.
    "engine.lag_s": Bound(
        0.0, 5.0, "s", "3x the ~1.7 s lag of 14 CFR 33.73(b)'s 5 s spool-up", low_open=True
    ),
    # Runaway rates: below 0.01 deg/s the surface moves under 1 deg in 100 s, indistinguishable from
    # a jam (a fault kind); above the actuator bound no actuator follows it.
    "faults.rate_deg_s": Bound(
        0.01, 100.0, "deg/s", "slower is a jam; faster than any surface actuator"
    ),
    "faults.position_deg": Bound(
        -30.0, 30.0, "deg", "no transport tail surface travels beyond 30 deg"
    ),
    "faults.effectiveness": Bound(0.0, 1.0, "", "1 is nominal, 0 is no surface", True, True),
    # The airframe scales the lift-curve slope, Cm_alpha and Cm_q terms: 10 % (the paper's A^delta)
    # removes 4.6 % of the trimmed lift (aircraft/b747_ftc/README.md); 50 % is five times the
    # paper's.
    "faults.damage_fraction": Bound(
        0.0, 0.5, "", "up to 5x the paper's 10 % change", low_open=True
    ),
    # MIL-F-8785C: wind speed at 20 ft of 15 / 30 / 45 kt for light / moderate / severe turbulence;
    # 25 m/s (49 kt) is above severe.
    "turbulence.wind_speed_mps": Bound(
        0.0, 25.0, "m/s", "above MIL-F-8785C's severe 45 kt at 20 ft"
    ),
    "turbulence.severity": Bound(1, 7, "", "MIL-F-8785C probability-of-exceedance index"),
    # JSBSim stores the turbulence seed in an int property.
    "seed.turbulence": Bound(0, 2**31 - 1, "", "JSBSim reads the seed as a 32-bit int"),
    # Sensor noise standard deviations: a rate gyro's noise is ~0.01 deg/s, an air-data airspeed's a
    # fraction of a m/s; the bounds are far above (0.1 rad = 5.7 deg is twice the paper's 3 deg
    # step) and mark a failed sensor, not noise.
    "noise.q_rad_s": Bound(0.0, 0.1, "rad/s", "above it the signal is a failed sensor, not noise"),
    "noise.vtas_mps": Bound(0.0, 10.0, "m/s", "above it the signal is a failed sensor, not noise"),
    "noise.theta_rad": Bound(0.0, 0.1, "rad", "above it the signal is a failed sensor, not noise"),
    "noise.alpha_rad": Bound(0.0, 0.1, "rad", "above it the signal is a failed sensor, not noise"),
    "noise.fpa_rad": Bound(0.0, 0.1, "rad", "above it the signal is a failed sensor, not noise"),
    # A radio or baro-inertial altitude's noise is metres; 100 m is a failed sensor.
    "noise.altitude_m": Bound(0.0, 100.0, "m", "above it the signal is a failed sensor, not noise"),
    # Sensor biases (a constant offset, either sign), bounded like the noise: beyond the bound the
    # sensor has failed. The airspeed's is tied to 14 CFR 25.1323(b), which allows an installed
    # airspeed error of 3 % or 5 kt, whichever is greater (2.8 m/s at the design point's 92.6 m/s);
    # 10 m/s is over 3x it.
    "noise.scale": Bound(
        0.0,
        100.0,
        "",
        "an engineering bound: 100 x any noise figure bounded below is beyond a working sensor",
    ),
    "noise.bias_q_rad_s": Bound(
        -0.1, 0.1, "rad/s", "beyond it the signal is a failed sensor, not a bias"
    ),
    "noise.bias_vtas_mps": Bound(
        -10.0,
        10.0,
        "m/s",
        "over 3x the 3 % or 5 kt installed airspeed error of "
        "14 CFR 25.1323(b): a failed sensor, not a bias",
    ),
    "noise.bias_theta_rad": Bound(
        -0.1, 0.1, "rad", "beyond it the signal is a failed sensor, not a bias"
    ),
    "noise.bias_alpha_rad": Bound(
        -0.1, 0.1, "rad", "beyond it the signal is a failed sensor, not a bias"
    ),
    "noise.bias_fpa_rad": Bound(
        -0.1, 0.1, "rad", "beyond it the signal is a failed sensor, not a bias"
    ),
    "noise.bias_altitude_m": Bound(
        -100.0, 100.0, "m", "beyond it the signal is a failed sensor, not a bias"
    ),
    # Input weights of the paper's fixed allocation (u = W^{1/2} u~): a ratio of 10^6 between the
    # surfaces' weights already leaves one surface doing all the work.
    "controller.allocation_weights": Bound(
        1e-3, 1e3, "", "beyond a 10^6 ratio one surface does all the work", low_open=False
    ),
    # First-order low-pass on the controller's measured inputs (cosim/sim/loop.py). Engineering
    # choice, not a cited figure: below 0.01 Hz (time constant 16 s, a third of the ~51 s phugoid
    # period of the design model, 2 pi / 0.124 rad/s) the controller sees neither the short period
    # nor the phugoid as they happen; the Nyquist frequency of the controller rate (checked in the
    # loader) is the upper limit, and 600 Hz is that of the highest controller rate.
    "controller.input_filter_hz": Bound(
        0.01,
        600.0,
        "Hz",
        "a 16 s time constant, a third of the phugoid "
        "period, hides the aircraft's motion; at most the Nyquist frequency "
        "of the 1200 Hz rate bound",
    ),
    # Bound on the spectral norm of the synthesized state-feedback gain F (cosim/design/lmi.py).
    # Engineering choice: F must stabilize A - B_v F, so a bound near 0 has no solution, and the
    # unbounded synthesis puts ||F||_2 = 35.8 (the paper's printed F: 17.5), so above 1000 the bound
    # never binds.
    "controller.gain_bound": Bound(
        0.0,
        1000.0,
        "",
        "0 leaves no feedback; the unbounded synthesis has "
        "||F||_2 = 35.8, so above 1000 the bound never binds",
        low_open=True,
    ),
    # issue 20 design options. gamma_slack: a multiple of the smallest feasible gamma_2; at 1 the
    # synthesis sits on the boundary of feasibility (ill-conditioned), above 100 the gamma_2 solved
    # at says nothing of robustness (cosim/design/options.py).
    "controller.gamma_slack": Bound(
        1.0,
        100.0,
        "",
        "at 1 the synthesis sits on its feasibility boundary (ill-conditioned); above 100 "
        "gamma_2 is no robustness figure",
        low_open=True,
    ),
    # The airspeed feed-through |(F + GCA) H e_V| (rad of virtual control per m/s): the printed F
    # passes 2.2, so 10 never binds; 0 would leave the estimate's airspeed without feedback.
    "controller.airspeed_gain_bound": Bound(
        0.0,
        10.0,
        "rad/(m/s)",
        "0 removes airspeed feedback; the printed F passes 2.2",
        low_open=True,
    ),
    # rho as a fraction of the largest rho whose sliding term stays within the surfaces' travel.
    "controller.rho_authority": Bound(
        0.0,
        1.0,
        "",
        "a fraction of the largest rho whose sliding term alone stays within every surface's "
        "travel from trim; above 1 it commands beyond a stop",
        low_open=True,
    ),
    # The complementary airspeed filter's time constant. Engineering choice: below 0.5 s it passes
    # the gusts (the Dryden corner L/V is ~5.7 s at the design point, JSBSim's L = 526 m); above
    # 300 s (6 phugoid periods) an accelerometer bias of 0.01 m/s^2 drifts it by 3 m/s.
    "controller.airspeed_filter_tau_s": Bound(
        0.5, 300.0, "s", "below 0.5 s it passes the gusts; above 300 s the inertial drift wins"
    ),
    # The frequency split's time constant: below 0.5 s the stabilizer takes commands faster than a
    # 0.25 deg/s jackscrew follows at a few tenths of a degree; above 300 s (6 phugoid periods) it
    # no longer trims.
    "controller.allocation_split_tau_s": Bound(
        0.5, 300.0, "s", "below 0.5 s the jackscrew cannot follow; above 300 s it no longer trims"
    ),
    # x-axis accelerometer noise: 0.5 m/s^2 (0.05 g) is 40 times the GTM's MIDG (0.0012 g).
    "noise.along_track_accel_mps2": Bound(
        0.0, 0.5, "m/s^2", "40 times the GTM MIDG's 0.0012 g: a failed sensor, not noise"
    ),
    "noise.bias_along_track_accel_mps2": Bound(
        -0.5, 0.5, "m/s^2", "beyond it the signal is a failed sensor, not a bias"
    ),
    # A B747-400 flies ~15 h on full tanks (range ~13,450 km at ~900 km/h); a run longer than the
    # aeroplane can fly is not a flight (fuel is frozen in the harness). Memory is checked as well.
    "scenario.duration_s": Bound(0.0, 54000.0, "s", "15 h, a B747-400's endurance", low_open=True),
}


# ----------------------------------------------------------------------------------------------
# Field types


#: The airframe's default EPR lag (s), cosim.plants.actuators.EPR_LAG_S (this layer sits below the
#: plants; a test keeps the two equal): the engine the speed loop is designed on by default.
DEFAULT_ENGINE_LAG_S = 0.5
#: Time constant (s) of the complementary airspeed filter when a scenario gives none: about twice
#: the Dryden gust corner's L/V (526 m / 92.6 m/s = 5.7 s at the design point; issue 20).
DEFAULT_AIRSPEED_FILTER_TAU_S = 10.0


def fail(reason, *at):
    """Raise a rule's failure: ``reason`` in words, ``at`` the key it blames relative to the
    model."""
    raise PydanticCustomError("cosim", "{reason}", {"reason": reason, "at": at})


#: TOML's types, strictly: an integer is a number, a boolean is neither.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Integer = Annotated[int, Field(strict=True)]
Text = Annotated[str, Field(strict=True)]
Flag = Annotated[bool, Field(strict=True)]

_BOUND_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def bounded(key, integer=False):
    """The type of a numeric key with the physical bound ``BOUNDS[key]``: JSON Schema limits, the
    reason as its description, and the bound's own sentence when a value is outside."""
    bound = BOUNDS[key]
    limits = {
        ("gt" if bound.low_open else "ge"): bound.low,
        ("lt" if bound.high_open else "le"): bound.high,
    }

    def check(value, handler):
        try:
            return handler(value)
        except ValidationError as exc:
            if exc.errors()[0]["type"] in _BOUND_ERRORS:
                fail(bound.check(value))
            raise

    unit = f" ({bound.unit})" if bound.unit else ""
    return Annotated[
        int if integer else float,
        Field(strict=True, allow_inf_nan=False, description=f"{bound.reason}{unit}", **limits),
        WrapValidator(check),
    ]


class Table(BaseModel):
    """One TOML table: frozen, unknown keys refused, TOML's types taken as they are."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


def record_of(name, module, tables, *, first=(), drop=(), extra=(), namespace=None, doc=None):
    """A frozen dataclass generated from the pydantic ``tables``: what the rest of the code reads of
    a validated table, one typed model kept by hand (the table), its record derived from it.

    Parameters
    ----------
    name, module : str
        The record's class name and the module it is bound in (so it pickles by name).
    tables : sequence of Table subclasses
        One table, or the kinds of a discriminated union (their fields merged in order; a field
        that some kind lacks defaults to None).
    first : sequence of str
        Fields that come first, in this order (the record's positional arguments); the others
        follow in table order.
    drop : sequence of str
        Table fields the record does not keep (e.g. a factor applied at load).
    extra : sequence
        ``(name, type, dataclasses.field(...))`` fields the tables do not have (e.g. provenance).
    namespace : dict, optional
        Methods and properties of the record.
    doc : str, optional
        Its docstring.
    """
    import dataclasses

    merged = {}
    for key in first:
        merged[key] = next(t.model_fields[key] for t in tables if key in t.model_fields)
    for table in tables:
        for key, info in table.model_fields.items():
            if key not in drop and key not in merged:
                merged[key] = info
    required, optional = [], []
    for key, info in merged.items():
        in_every = all(key in table.model_fields for table in tables)
        if in_every and info.is_required():
            required.append((key, object))
        else:
            # A kind's own default is in its dump; the record's default for another kind is None.
            default = (
                info.get_default(call_default_factory=True)
                if in_every and not info.is_required()
                else None
            )
            optional.append((key, object, dataclasses.field(default=default)))
    cls = dataclasses.make_dataclass(
        name, required + optional + list(extra), namespace=namespace or {}, frozen=True
    )
    cls.__module__, cls.__doc__ = module, doc
    return cls
