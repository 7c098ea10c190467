"""The scenario file's schema as typed models (pydantic v2): one class per TOML table.

Each model is frozen and refuses unknown keys; numeric keys carry their physical bounds as field
constraints (so the published JSON Schema names them) and a bound's reason is part of the message a
value outside it gets. Rules that need more than one key are model validators. Nothing here builds
the parsed :class:`cosim.config.scenario.Scenario`: the loader turns a validated
:class:`ScenarioFile` into it, so the rest of the code sees the same dataclasses as before.

A rule that fails raises :func:`fail` with the path (relative to the model) of the key it blames;
:mod:`cosim.config.schema` turns the first error into ``file: dotted.key: reason``.

Adding a fault kind is adding a class with ``kind: Literal["name"]`` to :data:`Fault`; the
``[controller]`` table's kinds are a union on ``kind`` built the same way
(:mod:`cosim.config.controller_models`).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal, Union

from pydantic import Field, field_validator, model_validator

from cosim import PROJECT_ROOT
from cosim.config.names import MEASURED_SIGNALS, METRIC_NAMES, SURFACES
from cosim.config.reference import DEFAULT_PREFILTER_TAU_S, PREFILTERS  # noqa: F401  (PREFILTERS re-exported)
from cosim.infra.units import TIME_EPS_S as _TIME_EPS_S

FAULT_KINDS = ("jam", "runaway", "hardover", "loss_of_effectiveness", "airframe_damage")
GAINS = ("paper", "synthesized")
TURBULENCE_KINDS = ("milspec", "tustin")
#: The ``[noise]`` keys of each measured signal's constant bias, in MEASURED_SIGNALS order.
NOISE_BIASES = tuple(f"bias_{name}" for name in MEASURED_SIGNALS)
STOPS = ("max", "min")

# Defaults of the paper's worked example (seed paper, Section 4 and 4.1).
DESIGN_MASS_KG = 263000.0
DESIGN_VTAS_MPS = 92.6
DESIGN_ALTITUDE_M = 600.0
DEFAULT_DAMAGE_FRACTION = 0.1  # Section 4: "a 10% change in the aerodynamic coefficients" (A^delta)

#: A scenario name names its run folder: a plain file name, nothing a path could read differently.
_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}$")
PLAIN_NAME = _NAME  # also the rule for a profile's name (it names a file in profiles/)
_NAME_RULE = (
    "must be a plain name of up to 100 letters, digits, '_', '-' and '.', not starting "
    "with '.' (it names the run folder)"
)


from cosim.config.controller_models import (  # noqa: E402,F401  (re-exported)
    CONTROLLER_KINDS,
    DEFAULT_DELTA,
    PAPER_RHO,
    ControllerTable,
    IsmUioTable,
    check_artifact,
)
from cosim.config.fields import (  # noqa: E402,F401  (re-exported: the loaders import them from here)
    BOUNDS,
    Bound,
    Flag,
    Integer,
    Number,
    Table,
    Text,
    bounded,
    fail,
)

# ----------------------------------------------------------------------------------------------
# Tables


class ScenarioTable(Table):
    """``[scenario]``: what the run is and how it is judged."""

    name: Text = Field(description=_NAME_RULE)
    verifies: Text = Field(description="one line: what the run shows")
    duration_s: bounded("scenario.duration_s")
    expect: Literal["pass", "fail"] = "pass"
    reason: Text | None = Field(
        None, description="required when expect = 'fail': which limit the case shows"
    )
    airframe: Text = Field("b747_ftc", description="a folder under aircraft/")
    profile: Text | None = Field(
        None,
        description="a flight profile, profiles/<name>.toml: its tables sit "
        "below this file's (a key of this file wins, key by key)",
    )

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
        if (
            isinstance(value, int)
            and not isinstance(value, bool)
            and value > 0
            and plant
            and plant % value
        ):
            fail(f"must divide plant_rate_hz ({plant}); {value} does not")
        return handler(value)


class InitialTable(Table):
    """``[initial]``: the trim condition (defaults: the paper's design point)."""

    mass_kg: bounded("initial.mass_kg") = DESIGN_MASS_KG
    vtas_mps: bounded("initial.vtas_mps") = DESIGN_VTAS_MPS
    altitude_m: bounded("initial.altitude_m") = DESIGN_ALTITUDE_M
    fpa_deg: bounded("initial.fpa_deg") = 0.0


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
    """``[actuators.<surface>]``: overrides of one surface's actuator; unset keys keep the
    airframe's."""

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
Fault = Annotated[
    Union[JamFault, RunawayFault, HardoverFault, LossOfEffectivenessFault, AirframeDamageFault],
    Field(discriminator="kind"),
]
#: The keys any fault kind takes besides kind/start/end, so a key of another kind is named as such.
FAULT_PARAMS = (
    "surface",
    "rate_deg_s",
    "target_deg",
    "position_deg",
    "effectiveness",
    "damage_fraction",
    "stop",
)
#: Faults of one channel may not overlap in time (they would fight over the same command or hook).
_FAULT_CHANNEL = {
    "jam": "command",
    "runaway": "command",
    "hardover": "command",
    "loss_of_effectiveness": "effectiveness",
    "airframe_damage": "damage",
}


class TurbulenceTable(Table):
    """``[turbulence]``: JSBSim's turbulence model, one strength, a seed; ``kind = "none"`` flies
    still air (how a scenario turns off a profile's turbulence, or a campaign sweeps it)."""

    kind: Literal["milspec", "tustin", "none"]
    seed: bounded("seed.turbulence", integer=True) | None = None
    wind_speed_mps: bounded("turbulence.wind_speed_mps") | None = None
    severity: bounded("turbulence.severity", integer=True) | None = None

    @model_validator(mode="after")
    def _one_strength(self):
        # Refused rather than flown: with a wind speed the plant must write severity 0, and jsbsim
        # 1.3.3's FGWinds switches its MIL-F-8785C models off at severity 0 (measured: vertical gust
        # sigma 0.000 m/s at 7.7 m/s), so the run would fly still air while saying it flew
        # turbulence.
        if self.kind == "none":
            return self
        if self.seed is None:
            fail("missing (a given seed reproduces the gusts exactly)", "seed")
        if self.wind_speed_mps is not None:
            fail(
                "flies no turbulence on jsbsim 1.3.3 (its MIL-F-8785C models are off at severity "
                "0, which "
                "a wind speed alone sets); give severity instead (3 light, 4 moderate, 6 severe)",
                "wind_speed_mps",
            )
        if self.severity is None:
            fail("give severity (1-7; 3 light, 4 moderate, 6 severe)", "severity")
        return self


class NoiseTable(Table):
    """``[noise]``: Gaussian sensor noise, one standard deviation per measured signal, seeded."""

    seed: Integer = Field(0, ge=0)
    #: Multiplies every standard deviation below (not the biases): a noise level a campaign can
    # sweep. : The scaled values are what flies, is recorded and is hashed; the factor itself is not
    # kept.
    scale: bounded("noise.scale") = 1.0
    q_rad_s: bounded("noise.q_rad_s") = 0.0
    vtas_mps: bounded("noise.vtas_mps") = 0.0
    theta_rad: bounded("noise.theta_rad") = 0.0
    alpha_rad: bounded("noise.alpha_rad") = 0.0
    fpa_rad: bounded("noise.fpa_rad") = 0.0
    altitude_m: bounded("noise.altitude_m") = 0.0
    # A constant offset added to each measured signal where its noise is drawn (same units).
    bias_q_rad_s: bounded("noise.bias_q_rad_s") = 0.0
    bias_vtas_mps: bounded("noise.bias_vtas_mps") = 0.0
    bias_alpha_rad: bounded("noise.bias_alpha_rad") = 0.0
    bias_theta_rad: bounded("noise.bias_theta_rad") = 0.0
    bias_fpa_rad: bounded("noise.bias_fpa_rad") = 0.0
    bias_altitude_m: bounded("noise.bias_altitude_m") = 0.0
    # The inertial along-track acceleration the complementary airspeed filter integrates
    # ([controller] airspeed = "complementary"): noise per controller sample and bias (m/s^2).
    along_track_accel_mps2: bounded("noise.along_track_accel_mps2") = 0.0
    bias_along_track_accel_mps2: bounded("noise.bias_along_track_accel_mps2") = 0.0

    @model_validator(mode="after")
    def _scaled_within_bounds(self):
        for name in MEASURED_SIGNALS:
            reason = BOUNDS[f"noise.{name}"].check(getattr(self, name) * self.scale)
            if reason is not None:
                fail(
                    f"scales noise.{name} = {getattr(self, name):g} beyond its bound: it {reason}",
                    "scale",
                )
        return self


Metric = Literal[METRIC_NAMES]


class ScenarioFile(Table):
    """A scenario file. The rules between tables are checked after every table is valid."""

    scenario: ScenarioTable
    timing: TimingTable = Field(default_factory=TimingTable)
    initial: InitialTable = Field(default_factory=InitialTable)
    controller: ControllerTable = Field(default_factory=IsmUioTable)
    reference: ReferenceTable = Field(default_factory=ReferenceTable)
    actuators: dict[Surface, ActuatorTable] = Field(default_factory=dict)
    engine: EngineTable = Field(default_factory=EngineTable)
    faults: list[Fault] = Field(default_factory=list)
    turbulence: TurbulenceTable | None = None
    noise: NoiseTable = Field(default_factory=NoiseTable)
    thresholds: dict[Metric, Number] = Field(
        default_factory=dict, description="metric name = limit"
    )

    @model_validator(mode="after")
    def _across_tables(self):
        _check_timing(self)
        _check_reference(self)
        _check_lags(self)
        _check_input_filter(self)
        _check_faults(self)
        return self


class ProfileTable(Table):
    """``[profile]`` of a profile file: what it is (the sources are comments beside each value)."""

    description: Text = Field(description="one line: what the profile models")

    @field_validator("description")
    @classmethod
    def _one_line(cls, description):
        if not description.strip() or "\n" in description.strip():
            fail("must be one non-empty line")
        return description.strip()


class ProfileFile(Table):
    """A flight profile (``profiles/<name>.toml``): the tables a scenario's ``[scenario] profile``
    puts below its own. Each table is validated as the scenario's table of the same name; the rules
    across tables (lags against the plant rate, faults against the travel) are checked once
    merged."""

    profile: ProfileTable
    actuators: dict[Surface, ActuatorTable] = Field(default_factory=dict)
    engine: EngineTable | None = None
    turbulence: TurbulenceTable | None = None
    noise: NoiseTable | None = None


#: The tables a profile may hold besides ``[profile]`` (ProfileFile's fields).
PROFILE_TABLES = ("actuators", "engine", "turbulence", "noise")


#: What is said of a key a table does not know, by table (default "unknown key").
UNKNOWN_KEY = {
    "actuators": f"unknown surface; known: {', '.join(SURFACES)}",
    "thresholds": "unknown metric (see scenarios/README.md for the list)",
}
#: The discriminators' values, which pydantic puts in an error's location.
UNION_TAGS = frozenset(FAULT_KINDS) | frozenset(CONTROLLER_KINDS)


# ----------------------------------------------------------------------------------------------
# Rules across tables


def _check_timing(f):
    steps = f.scenario.duration_s * f.timing.controller_rate_hz
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        fail(
            f"must be a whole number of controller periods (1/{f.timing.controller_rate_hz} s)",
            "scenario",
            "duration_s",
        )


def _check_reference(f):
    ref, duration_s, rate_hz = f.reference, f.scenario.duration_s, f.timing.controller_rate_hz
    tau = DEFAULT_PREFILTER_TAU_S if ref.prefilter_tau_s is None else ref.prefilter_tau_s
    period_s = 1.0 / rate_hz
    if ref.prefilter != "none" and tau < period_s:
        # The prefilter is discretized at the controller rate; a tau below one period is no
        # filter (and exp(-dt/tau) underflows to 0 for a tiny tau).
        fail(
            f"must be >= one controller period 1/{rate_hz} s = {period_s:.4g} s (a shorter filter "
            "is "
            f"not resolved; use prefilter = 'none'), not {tau:g}",
            "reference",
            "prefilter_tau_s",
        )
    for i, step in enumerate(ref.fpa or ()):
        if step.time_s >= duration_s:
            fail(f"must be < scenario.duration_s ({duration_s:g})", "reference", "fpa", i, "time_s")


def _check_lags(f):
    """JSBSim's actuator lag is a Tustin filter with pole (2 - dt/tau) / (2 + dt/tau): below half a
    plant period the pole is negative and the surface rings at the Nyquist rate instead of
    lagging."""
    rate_hz = f.timing.plant_rate_hz
    low_s = 0.5 / rate_hz
    lags = [(("actuators", s, "lag_s"), ov.lag_s) for s, ov in f.actuators.items()]
    for at, lag_s in lags + [(("engine", "lag_s"), f.engine.lag_s)]:
        if lag_s is not None and lag_s < low_s:
            fail(
                f"must be >= half a plant period, 1/(2 x {rate_hz} Hz) = {low_s:.4g} s "
                f"(JSBSim's Tustin lag rings below it), not {lag_s:g}",
                *at,
            )


def _check_input_filter(f):
    """The measurement filter is sampled at the controller rate: a cutoff above its Nyquist
    frequency is not a low-pass of the sampled signal (the discrete pole exp(-2 pi f_c T) is then
    below
    exp(-pi) = 0.04, the filter all but the identity)."""
    cutoff_hz, rate_hz = f.controller.input_filter_hz, f.timing.controller_rate_hz
    if cutoff_hz is not None and cutoff_hz > 0.5 * rate_hz:
        fail(
            f"must be <= the Nyquist frequency of the controller rate, {rate_hz} Hz / 2 = "
            f"{0.5 * rate_hz:g} Hz, "
            f"not {cutoff_hz:g}",
            "controller",
            "input_filter_hz",
        )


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
                fail(
                    f"overlaps faults[{j}] on the same "
                    f"{getattr(fault, 'surface', None) or 'airframe'} "
                    f"{_FAULT_CHANNEL[fault.kind]} channel",
                    "faults",
                    i,
                    "start_s",
                )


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
            fail(
                f"{value:g} deg is below actuators.{fault.surface}.min_deg ({ov.min_deg:g})",
                "faults",
                i,
                name,
            )
        if ov.max_deg is not None and value > ov.max_deg:
            fail(
                f"{value:g} deg is above actuators.{fault.surface}.max_deg ({ov.max_deg:g})",
                "faults",
                i,
                name,
            )


def _overlap(a, b):
    if _FAULT_CHANNEL[a.kind] != _FAULT_CHANNEL[b.kind] or getattr(a, "surface", None) != getattr(
        b, "surface", None
    ):
        return False
    a_end = math.inf if a.end_s is None else a.end_s
    b_end = math.inf if b.end_s is None else b.end_s
    return a.start_s < b_end and b.start_s < a_end
