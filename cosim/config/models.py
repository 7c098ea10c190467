"""The scenario file's schema as typed models (pydantic v2): one class per TOML table.

Each model is frozen and refuses unknown keys; numeric keys carry their physical bounds as field
constraints (so the published JSON Schema names them) and a bound's reason is part of the message a
value outside it gets. Rules that need more than one key are model validators. Nothing here builds
the parsed :class:`cosim.config.scenario.Scenario`: the loader turns a validated
:class:`ScenarioFile` into it, so the rest of the code sees the same dataclasses as before.

A rule that fails raises :func:`fail` with the path (relative to the model) of the key it blames;
:mod:`cosim.config.schema` turns the first error into ``file: dotted.key: reason``.

Adding a fault kind is adding a class with ``kind: Literal["name"]`` to :data:`Fault`; the
``[controller]`` table's kinds will be a union on ``kind`` built the same way.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, WrapValidator, field_validator, model_validator
from pydantic_core import PydanticCustomError

from cosim import PROJECT_ROOT
from cosim.config.names import MEAS_NAMES, METRIC_NAMES, SURFACES
from cosim.config.reference import DEFAULT_PREFILTER_TAU_S, PREFILTERS
from cosim.infra.errors import ScenarioError, read_json
from cosim.infra.units import TIME_EPS_S as _TIME_EPS_S

FAULT_KINDS = ("jam", "runaway", "hardover", "loss_of_effectiveness", "airframe_damage")
GAINS = ("paper", "synthesized")
TURBULENCE_KINDS = ("milspec", "tustin")
NOISE_SIGNALS = MEAS_NAMES          # the measured outputs of the paper's y (Section 4)
STOPS = ("max", "min")

# Defaults of the paper's worked example (seed paper, Section 4 and 4.1).
DESIGN_MASS_KG = 263000.0
DESIGN_VTAS_MPS = 92.6
DESIGN_ALTITUDE_M = 600.0
PAPER_RHO = 2.0                   # Section 4.1: "the modulation gain is chosen as rho = 2"
# The paper smooths with delta = 0.01 (Section 4.1). With 120 Hz sampling, JSBSim's one-frame input
# delay and the airframe's actuator lags and rate limits, the smoothed sigma loop needs a wider
# boundary layer. The default is the shared flight configuration's 0.25, chosen from the recorded
# sweep campaigns/config_study*.toml by criteria stated before it was read (scenarios/README.md).
DEFAULT_DELTA = 0.25
DEFAULT_DAMAGE_FRACTION = 0.1     # Section 4: "a 10% change in the aerodynamic coefficients" (A^delta)

#: A scenario name names its run folder: a plain file name, nothing a path could read differently.
_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}$")
_NAME_RULE = ("must be a plain name of up to 100 letters, digits, '_', '-' and '.', not starting "
              "with '.' (it names the run folder)")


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
        return f"must be in {left}{self.low:g}, {self.high:g}{right}{unit} ({self.reason}), not {value:g}"


#: The physical bounds of the numeric keys (scenarios/README.md, "Bounds", lists them). Rate-dependent
#: bounds (lags, prefilter) are checked against the scenario's own rates in the loader.
BOUNDS = {
    # The plant period must be small against the airframe's fastest dynamics, the elevator's 1/15 s
    # lag: 60 Hz is a quarter of it (JSBSim's default is 120 Hz). Above 1200 Hz (10x the default)
    # nothing in the airframe is resolved better while a run's time and memory grow with the rate.
    "timing.plant_rate_hz": Bound(60, 1200, "Hz", "a period a quarter of the elevator's 1/15 s lag or "
                                  "less; at most 10x JSBSim's default 120 Hz"),
    # A sampled law acts like its continuous design when sampled ~10x faster than the loop it closes:
    # the elevator actuator's 15 rad/s (2.4 Hz) bandwidth gives 25 Hz.
    "timing.controller_rate_hz": Bound(25, 1200, "Hz", "about 10x the elevator actuator's 15 rad/s "
                                       "(2.4 Hz) bandwidth; at most the plant rate's bound"),
    # B747-400: operating empty mass 178,756 kg (394,100 lb), maximum take-off mass 396,893 kg
    # (875,000 lb), Boeing 747-400 Airplane Characteristics for Airport Planning; the design point
    # is 263 t. The airframe's own empty mass (172.4 t) is below that range.
    "initial.mass_kg": Bound(178756.0, 396893.0, "kg", "B747-400 operating empty mass 394,100 lb to "
                             "maximum take-off mass 875,000 lb"),
    # 50 m/s (97 kt) is below a B747's stall speed at any mass, even with landing flaps (the clean
    # airframe at 263 t does not trim at 52, 55 or 60 m/s, measured); the mass-dependent stall is the
    # trim's to find. 180 m/s is the harness monitor's vtas_max_mps (cosim/sim/loop.py Monitor, ~350 kt
    # TAS, near the B747-400's VMO of 365 KCAS at low altitude): a run above it is stopped at once.
    "initial.vtas_mps": Bound(50.0, 180.0, "m/s", "below 50 m/s no B747 mass can fly; the run monitor "
                              "stops a flight at 180 m/s", high_open=True),
    # 30 m is the monitor's altitude_min_m (ground contact; a run below it is stopped at once); the
    # B747-400's service ceiling is 45,100 ft (13,747 m).
    "initial.altitude_m": Bound(30.0, 13747.0, "m", "the run monitor stops a flight below 30 m; the "
                                "B747-400's ceiling is 45,100 ft", low_open=True),
    # A transport climbs at a few degrees (the paper's steps are 3 deg; a B747 at full thrust and light
    # weight ~10 deg) and descends at ~3 deg on a glide slope; 15 deg covers both with margin.
    "initial.fpa_deg": Bound(-15.0, 15.0, "deg", "beyond any transport's climb or descent angle"),
    "reference.fpa.fpa_deg": Bound(-15.0, 15.0, "deg", "beyond any transport's climb or descent angle"),
    # The paper uses rho = 2 and delta = 0.01 (Section 4.1). Plausibility bounds: ten times the paper's
    # rho; delta from a tenth of the paper's (which is already unstable on the airframe,
    # nominal_paper_delta.toml) to 40x the shared configuration's 0.25 (the sliding term is then a
    # weak linear gain rho/delta).
    "controller.rho": Bound(0.0, 20.0, "", "0 flies the linear law; 10x the paper's rho = 2"),
    "controller.delta": Bound(1e-3, 10.0, "", "a tenth of the paper's 0.01 to 40x the default 0.25"),
    # Above 20 s (the length of the paper's FPA steps, Section 4.1) a prefiltered step never settles.
    "reference.prefilter_tau_s": Bound(0.0, 20.0, "s", "at most the 20 s length of the paper's FPA "
                                       "steps", low_open=True),
    # Surface actuators. 0.1 deg/s is a tenth of the airframe's jackscrew-like 1 deg/s stabilizer:
    # slower, the surface barely moves in a run, which is a jam (a fault kind). 100 deg/s is above
    # transport power control units (30-40 deg/s, cosim/plants/actuators.py) and most fighters'.
    "actuators.rate_limit_deg_s": Bound(0.1, 100.0, "deg/s", "slower is a jam (a fault kind); faster "
                                        "than any aircraft surface actuator of this class"),
    # A lag longer than 1 s (10x the stabilizer's 0.1 s, 15x the elevator's 1/15 s) is no longer a
    # hydraulic actuator; the lower bound (half a plant period) is checked in the loader.
    "actuators.lag_s": Bound(0.0, 1.0, "s", "10x the airframe's stabilizer lag", low_open=True),
    # The airframe's travel is -20..+17 deg (elevator) and -12..+3 deg (stabilizer); no tail surface
    # of a transport travels beyond +-30 deg.
    "actuators.travel_deg": Bound(-30.0, 30.0, "deg", "no transport tail surface travels beyond 30 deg"),
    # 14 CFR 33.73(b): an engine must go from flight idle to 95 % of take-off thrust in 5 s, i.e. a
    # first-order lag of ~1.7 s; 5 s (95 % in 15 s) allows a badly degraded engine, not more.
    "engine.lag_s": Bound(0.0, 5.0, "s", "3x the ~1.7 s lag of 14 CFR 33.73(b)'s 5 s spool-up",
                          low_open=True),
    # Runaway rates: below 0.01 deg/s the surface moves under 1 deg in 100 s, indistinguishable from a
    # jam (a fault kind); above the actuator bound no actuator follows it.
    "faults.rate_deg_s": Bound(0.01, 100.0, "deg/s", "slower is a jam; faster than any surface actuator"),
    "faults.position_deg": Bound(-30.0, 30.0, "deg", "no transport tail surface travels beyond 30 deg"),
    "faults.effectiveness": Bound(0.0, 1.0, "", "1 is nominal, 0 is no surface", True, True),
    # The airframe scales the lift-curve slope, Cm_alpha and Cm_q terms: 10 % (the paper's A^delta)
    # removes 4.6 % of the trimmed lift (aircraft/b747_ftc/README.md); 50 % is five times the paper's.
    "faults.damage_fraction": Bound(0.0, 0.5, "", "up to 5x the paper's 10 % change", low_open=True),
    # MIL-F-8785C: wind speed at 20 ft of 15 / 30 / 45 kt for light / moderate / severe turbulence;
    # 25 m/s (49 kt) is above severe.
    "turbulence.wind_speed_mps": Bound(0.0, 25.0, "m/s", "above MIL-F-8785C's severe 45 kt at 20 ft"),
    "turbulence.severity": Bound(1, 7, "", "MIL-F-8785C probability-of-exceedance index"),
    # JSBSim stores the turbulence seed in an int property.
    "seed.turbulence": Bound(0, 2**31 - 1, "", "JSBSim reads the seed as a 32-bit int"),
    # Sensor noise standard deviations: a rate gyro's noise is ~0.01 deg/s, an air-data airspeed's a
    # fraction of a m/s; the bounds are far above (0.1 rad = 5.7 deg is twice the paper's 3 deg step)
    # and mark a failed sensor, not noise.
    "noise.q_rad_s": Bound(0.0, 0.1, "rad/s", "above it the signal is a failed sensor, not noise"),
    "noise.vtas_mps": Bound(0.0, 10.0, "m/s", "above it the signal is a failed sensor, not noise"),
    "noise.theta_rad": Bound(0.0, 0.1, "rad", "above it the signal is a failed sensor, not noise"),
    # A B747-400 flies ~15 h on full tanks (range ~13,450 km at ~900 km/h); a run longer than the
    # aeroplane can fly is not a flight (fuel is frozen in the harness). Memory is checked as well.
    "scenario.duration_s": Bound(0.0, 54000.0, "s", "15 h, a B747-400's endurance", low_open=True),
}


# ----------------------------------------------------------------------------------------------
# Field types


def fail(reason, *at):
    """Raise a rule's failure: ``reason`` in words, ``at`` the key it blames relative to the model."""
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
    limits = {("gt" if bound.low_open else "ge"): bound.low, ("lt" if bound.high_open else "le"): bound.high}

    def check(value, handler):
        try:
            return handler(value)
        except ValidationError as exc:
            if exc.errors()[0]["type"] in _BOUND_ERRORS:
                fail(bound.check(value))
            raise

    unit = f" ({bound.unit})" if bound.unit else ""
    return Annotated[int if integer else float,
                     Field(strict=True, allow_inf_nan=False, description=f"{bound.reason}{unit}", **limits),
                     WrapValidator(check)]


class Table(BaseModel):
    """One TOML table: frozen, unknown keys refused, TOML's types taken as they are."""
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


# ----------------------------------------------------------------------------------------------
# Tables


class ScenarioTable(Table):
    """``[scenario]``: what the run is and how it is judged."""
    name: Text = Field(description=_NAME_RULE)
    verifies: Text = Field(description="one line: what the run shows")
    duration_s: bounded("scenario.duration_s")
    expect: Literal["pass", "fail"] = "pass"
    reason: Text | None = Field(None, description="required when expect = 'fail': which limit the case shows")
    airframe: Text = Field("b747_ftc", description="a folder under aircraft/")

    @field_validator("name")
    @classmethod
    def _plain_name(cls, name):
        if not _NAME.match(name):
            fail(f"{_NAME_RULE}, not {name!r}")
        return name

    @field_validator("verifies")
    @classmethod
    def _one_line(cls, verifies):
        if not verifies.strip() or "\n" in verifies.strip():
            fail("must be one non-empty line")
        return verifies.strip()

    @field_validator("airframe")
    @classmethod
    def _airframe_exists(cls, airframe):
        if not (PROJECT_ROOT / "aircraft" / airframe).is_dir():
            fail(f"no such airframe folder aircraft/{airframe}")
        return airframe

    @model_validator(mode="after")
    def _reason_with_fail(self):
        if self.expect == "fail" and not (self.reason or "").strip():
            fail("required when expect = 'fail': say which limit the case shows", "reason")
        if self.expect == "pass" and self.reason is not None:
            fail("only for expect = 'fail'", "reason")
        return self


class TimingTable(Table):
    """``[timing]``: integer rates; the controller's divides the plant's."""
    plant_rate_hz: bounded("timing.plant_rate_hz", integer=True) = 120
    controller_rate_hz: bounded("timing.controller_rate_hz", integer=True) = 120

    @field_validator("controller_rate_hz", mode="wrap")
    @classmethod
    def _divides(cls, value, handler, info):
        # Before the bound, as the message a non-divisor gets says the more useful thing.
        plant = info.data.get("plant_rate_hz")
        if isinstance(value, int) and not isinstance(value, bool) and value > 0 and plant and plant % value:
            fail(f"must divide plant_rate_hz ({plant}); {value} does not")
        return handler(value)


class InitialTable(Table):
    """``[initial]``: the trim condition (defaults: the paper's design point)."""
    mass_kg: bounded("initial.mass_kg") = DESIGN_MASS_KG
    vtas_mps: bounded("initial.vtas_mps") = DESIGN_VTAS_MPS
    altitude_m: bounded("initial.altitude_m") = DESIGN_ALTITUDE_M
    fpa_deg: bounded("initial.fpa_deg") = 0.0


class ControllerTable(Table):
    """``[controller]``: the ISM/UIO law's gains and smoothing (today the only controller kind)."""
    gains: Literal["paper", "synthesized"] | None = Field(None, description="default 'paper'; not with artifact")
    rho: bounded("controller.rho") = PAPER_RHO
    delta: bounded("controller.delta") = DEFAULT_DELTA
    adaptive_rho: Flag = False
    artifact: Text | None = Field(None, description="a design artifact (JSON) from `cosim design`")

    @field_validator("artifact")
    @classmethod
    def _readable_artifact(cls, artifact):
        path = Path(artifact) if Path(artifact).is_absolute() else PROJECT_ROOT / artifact
        check_artifact(path)
        return artifact

    @model_validator(mode="after")
    def _exclusive(self):
        if self.artifact is not None and "gains" in self.model_fields_set:
            fail("give either gains or artifact (the artifact carries its gains)", "gains")
        if self.adaptive_rho and "rho" in self.model_fields_set:
            fail("not used with adaptive_rho = true (the gain comes from (47), (50))", "rho")
        return self


class FpaStepTable(Table):
    """``[[reference.fpa]]``: from ``time_s`` on, the FPA command is ``fpa_deg``."""
    time_s: Number = Field(ge=0.0)
    fpa_deg: bounded("reference.fpa.fpa_deg")


class ReferenceTable(Table):
    """``[reference]``: the FPA series (default: the paper's) and its prefilter."""
    prefilter: Literal["second_order", "first_order", "none"] = "second_order"
    prefilter_tau_s: bounded("reference.prefilter_tau_s") | None = None
    fpa: list[FpaStepTable] | None = Field(None, description="default: the paper's 3-deg steps")

    @model_validator(mode="after")
    def _consistent(self):
        if self.prefilter == "none" and self.prefilter_tau_s is not None:
            fail("not used with prefilter = 'none'", "prefilter_tau_s")
        for i, step in enumerate(self.fpa or ()):
            if i and step.time_s <= self.fpa[i - 1].time_s:
                fail(f"must be later than reference.fpa[{i - 1}].time_s", "fpa", i, "time_s")
        return self


class ActuatorTable(Table):
    """``[actuators.<surface>]``: overrides of one surface's actuator; unset keys keep the airframe's."""
    rate_limit_deg_s: bounded("actuators.rate_limit_deg_s") | None = None
    # > 0: on the JSBSim airframe a zero lag freezes the surface (measured)
    lag_s: bounded("actuators.lag_s") | None = None
    min_deg: bounded("actuators.travel_deg") | None = None
    max_deg: bounded("actuators.travel_deg") | None = None

    @model_validator(mode="after")
    def _ordered(self):
        if self.min_deg is not None and self.max_deg is not None and self.min_deg >= self.max_deg:
            fail(f"must be > min_deg ({self.min_deg:g})", "max_deg")
        return self


class EngineTable(Table):
    """``[engine]``: the EPR lag both plants fly."""
    lag_s: bounded("engine.lag_s") | None = None


class _FaultBase(Table):
    """What every fault has: when it starts and (optionally) ends, seconds from the run's start."""
    start_s: Number = Field(ge=0.0)
    end_s: Number | None = None

    @model_validator(mode="after")
    def _ends_after_start(self):
        if self.end_s is not None and self.end_s <= self.start_s:
            fail(f"must be after start_s ({self.start_s:g})", "end_s")
        return self


Surface = Literal["elevator", "stabilizer"]
Stop = Literal["max", "min"]


class JamFault(_FaultBase):
    """The surface stays at ``position_deg`` (default: where it is at ``start_s``)."""
    kind: Literal["jam"]
    surface: Surface
    position_deg: bounded("faults.position_deg") | None = None


class RunawayFault(_FaultBase):
    """The surface moves at ``rate_deg_s`` towards ``target_deg`` or a ``stop``."""
    kind: Literal["runaway"]
    surface: Surface
    rate_deg_s: bounded("faults.rate_deg_s")
    target_deg: bounded("faults.position_deg") | None = None
    stop: Stop | None = None

    @model_validator(mode="after")
    def _one_end(self):
        if (self.target_deg is None) == (self.stop is None):
            fail("a runaway needs exactly one of target_deg or stop = 'max'|'min'", "target_deg")
        return self


class HardoverFault(_FaultBase):
    """The surface goes to a stop at its rate limit."""
    kind: Literal["hardover"]
    surface: Surface
    stop: Stop


class LossOfEffectivenessFault(_FaultBase):
    """The surface's deflection acts at ``effectiveness`` times its nominal effect."""
    kind: Literal["loss_of_effectiveness"]
    surface: Surface
    effectiveness: bounded("faults.effectiveness")


class AirframeDamageFault(_FaultBase):
    """The aerodynamic coefficients change by ``damage_fraction`` (the paper's A^delta)."""
    kind: Literal["airframe_damage"]
    damage_fraction: bounded("faults.damage_fraction") = DEFAULT_DAMAGE_FRACTION


#: One ``[[faults]]`` entry, chosen by its ``kind``.
Fault = Annotated[Union[JamFault, RunawayFault, HardoverFault, LossOfEffectivenessFault, AirframeDamageFault],
                  Field(discriminator="kind")]
#: The keys any fault kind takes besides kind/start/end, so a key of another kind is named as such.
FAULT_PARAMS = ("surface", "rate_deg_s", "target_deg", "position_deg", "effectiveness", "damage_fraction", "stop")
#: Faults of one channel may not overlap in time (they would fight over the same command or hook).
_FAULT_CHANNEL = {"jam": "command", "runaway": "command", "hardover": "command",
                  "loss_of_effectiveness": "effectiveness", "airframe_damage": "damage"}


class TurbulenceTable(Table):
    """``[turbulence]``: JSBSim's turbulence model, one strength, a seed."""
    kind: Literal["milspec", "tustin"]
    seed: bounded("seed.turbulence", integer=True)
    wind_speed_mps: bounded("turbulence.wind_speed_mps") | None = None
    severity: bounded("turbulence.severity", integer=True) | None = None

    @model_validator(mode="after")
    def _one_strength(self):
        if (self.wind_speed_mps is None) == (self.severity is None):
            fail("give exactly one of wind_speed_mps or severity", "wind_speed_mps")
        return self


class NoiseTable(Table):
    """``[noise]``: Gaussian sensor noise, one standard deviation per measured signal, seeded."""
    seed: Integer = Field(0, ge=0)
    q_rad_s: bounded("noise.q_rad_s") = 0.0
    vtas_mps: bounded("noise.vtas_mps") = 0.0
    theta_rad: bounded("noise.theta_rad") = 0.0


Metric = Literal[METRIC_NAMES]


class ScenarioFile(Table):
    """A scenario file. The rules between tables are checked after every table is valid."""
    scenario: ScenarioTable
    timing: TimingTable = Field(default_factory=TimingTable)
    initial: InitialTable = Field(default_factory=InitialTable)
    controller: ControllerTable = Field(default_factory=ControllerTable)
    reference: ReferenceTable = Field(default_factory=ReferenceTable)
    actuators: dict[Surface, ActuatorTable] = Field(default_factory=dict)
    engine: EngineTable = Field(default_factory=EngineTable)
    faults: list[Fault] = Field(default_factory=list)
    turbulence: TurbulenceTable | None = None
    noise: NoiseTable = Field(default_factory=NoiseTable)
    thresholds: dict[Metric, Number] = Field(default_factory=dict, description="metric name = limit")

    @model_validator(mode="after")
    def _across_tables(self):
        _check_timing(self)
        _check_reference(self)
        _check_lags(self)
        _check_faults(self)
        return self


#: What is said of a key a table does not know, by table (default "unknown key").
UNKNOWN_KEY = {"actuators": f"unknown surface; known: {', '.join(SURFACES)}",
               "thresholds": "unknown metric (see scenarios/README.md for the list)"}
#: The discriminators' values, which pydantic puts in an error's location.
UNION_TAGS = frozenset(FAULT_KINDS)


# ----------------------------------------------------------------------------------------------
# Rules across tables


def _check_timing(f):
    steps = f.scenario.duration_s * f.timing.controller_rate_hz
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        fail(f"must be a whole number of controller periods (1/{f.timing.controller_rate_hz} s)",
             "scenario", "duration_s")


def _check_reference(f):
    ref, duration_s, rate_hz = f.reference, f.scenario.duration_s, f.timing.controller_rate_hz
    tau = DEFAULT_PREFILTER_TAU_S if ref.prefilter_tau_s is None else ref.prefilter_tau_s
    period_s = 1.0 / rate_hz
    if ref.prefilter != "none" and tau < period_s:
        # The prefilter is discretized at the controller rate; a tau below one period is no
        # filter (and exp(-dt/tau) underflows to 0 for a tiny tau).
        fail(f"must be >= one controller period 1/{rate_hz} s = {period_s:.4g} s (a shorter filter is "
             f"not resolved; use prefilter = 'none'), not {tau:g}", "reference", "prefilter_tau_s")
    for i, step in enumerate(ref.fpa or ()):
        if step.time_s >= duration_s:
            fail(f"must be < scenario.duration_s ({duration_s:g})", "reference", "fpa", i, "time_s")


def _check_lags(f):
    """JSBSim's actuator lag is a Tustin filter with pole (2 - dt/tau) / (2 + dt/tau): below half a
    plant period the pole is negative and the surface rings at the Nyquist rate instead of lagging."""
    rate_hz = f.timing.plant_rate_hz
    low_s = 0.5 / rate_hz
    lags = [(("actuators", s, "lag_s"), ov.lag_s) for s, ov in f.actuators.items()]
    for at, lag_s in lags + [(("engine", "lag_s"), f.engine.lag_s)]:
        if lag_s is not None and lag_s < low_s:
            fail(f"must be >= half a plant period, 1/(2 x {rate_hz} Hz) = {low_s:.4g} s "
                 f"(JSBSim's Tustin lag rings below it), not {lag_s:g}", *at)


def _check_faults(f):
    duration_s = f.scenario.duration_s
    for i, fault in enumerate(f.faults):
        if fault.start_s >= duration_s:
            fail(f"must be < scenario.duration_s ({duration_s:g})", "faults", i, "start_s")
        if fault.end_s is not None and fault.end_s > duration_s + _TIME_EPS_S:
            fail(f"must be <= scenario.duration_s ({duration_s:g})", "faults", i, "end_s")
        _check_against_overrides(fault, i, f.actuators)
        for j, other in enumerate(f.faults[:i]):
            if _overlap(fault, other):
                fail(f"overlaps faults[{j}] on the same {getattr(fault, 'surface', None) or 'airframe'} "
                     f"{_FAULT_CHANNEL[fault.kind]} channel", "faults", i, "start_s")


def _check_against_overrides(fault, i, actuators):
    """Positions beyond limits the scenario itself sets are refused here; beyond the airframe's
    default limits they are refused by ``FaultHooks.validate`` before the run."""
    ov = actuators.get(getattr(fault, "surface", None))
    if ov is None:
        return
    for name in ("target_deg", "position_deg"):
        value = getattr(fault, name, None)
        if value is None:
            continue
        if ov.min_deg is not None and value < ov.min_deg:
            fail(f"{value:g} deg is below actuators.{fault.surface}.min_deg ({ov.min_deg:g})", "faults", i, name)
        if ov.max_deg is not None and value > ov.max_deg:
            fail(f"{value:g} deg is above actuators.{fault.surface}.max_deg ({ov.max_deg:g})", "faults", i, name)


def _overlap(a, b):
    if _FAULT_CHANNEL[a.kind] != _FAULT_CHANNEL[b.kind] or getattr(a, "surface", None) != getattr(b, "surface", None):
        return False
    a_end = math.inf if a.end_s is None else a.end_s
    b_end = math.inf if b.end_s is None else b.end_s
    return a.start_s < b_end and b.start_s < a_end


#: What Controller.from_design reads from an artifact: matrices, and the autothrottle gains.
_ARTIFACT_MATRICES = ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")


def check_artifact(path):
    """The design artifact must be a readable JSON object with the matrices the controller reads."""
    import numpy as np

    if not path.exists():
        fail(f"no such design artifact {path}")
    try:
        data = read_json(path, ScenarioError)
    except ScenarioError as exc:
        fail(f"design artifact {path}: {exc.reason}")
    if not isinstance(data, dict):
        fail(f"design artifact {path}: not a JSON object")
    for key in _ARTIFACT_MATRICES:
        if key not in data:
            fail(f"design artifact {path}: no {key!r} matrix")
        try:
            matrix = np.array(data[key], dtype=float)
        except (TypeError, ValueError):
            fail(f"design artifact {path}: {key!r} is not a numeric matrix")
        if matrix.ndim not in (1, 2) or not np.isfinite(matrix).all():
            fail(f"design artifact {path}: {key!r} is not a finite matrix")
    gains = data.get("autothrottle")
    if not (isinstance(gains, dict) and all(isinstance(gains.get(k), (int, float)) for k in ("Kp", "Ki"))):
        fail(f"design artifact {path}: no autothrottle Kp and Ki")
