"""Scenario files: TOML -> frozen dataclasses, validated key by key.

A scenario says what to fly (initial condition, FPA reference), with which controller, which faults
to inject and how to judge the run (thresholds on metrics). The schema, with every key, type, unit
and default, is documented in ``scenarios/README.md``. Any problem is a :class:`ScenarioError`
naming the file, the dotted key and the reason, e.g.
``scenarios/x.toml: faults[0].rate_deg_s: must be > 0``.

Angles in the file are in degrees (``*_deg``), as users write them; everything downstream converts
with :mod:`cosim.infra.units`. Times are seconds from the start of the run.
"""

from __future__ import annotations

import math
import numbers
import os
import re
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

from cosim import PROJECT_ROOT
from cosim.infra.errors import ScenarioError, read_json, read_toml
from cosim.config.names import (CMD_NAMES, LINEAR_NAMES, MEAS_NAMES, METRIC_NAMES, OBS_NAMES, OUTPUT_NAMES,
                                SURFACES)
from cosim.config.reference import (DEFAULT_PREFILTER_TAU_S, PREFILTERS, FpaStep, ReferenceSpec,
                                    paper_fpa_series)
from cosim.infra.provenance import hash_object
from cosim.infra.units import TIME_EPS_S as _TIME_EPS_S

FAULT_KINDS = ("jam", "runaway", "hardover", "loss_of_effectiveness", "airframe_damage")
GAINS = ("paper", "synthesized")
TURBULENCE_KINDS = ("milspec", "tustin")
NOISE_SIGNALS = MEAS_NAMES          # the measured outputs of the paper's y (Section 4)
STOPS = ("max", "min")

#: Keys each fault kind accepts besides ``kind``, ``start_s`` and ``end_s``.
_FAULT_PARAMS = {
    "jam": ("surface", "position_deg"),
    "runaway": ("surface", "rate_deg_s", "target_deg", "stop"),
    "hardover": ("surface", "stop"),
    "loss_of_effectiveness": ("surface", "effectiveness"),
    "airframe_damage": ("damage_fraction",),
}
#: Faults of one channel may not overlap in time (they would fight over the same command or hook).
_FAULT_CHANNEL = {"jam": "command", "runaway": "command", "hardover": "command",
                  "loss_of_effectiveness": "effectiveness", "airframe_damage": "damage"}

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

#: A run may take at most this fraction of the machine's physical memory (estimate_run_bytes): the
#: rest is left for the system, other runs and the report.
RUN_MEMORY_FRACTION = 0.5
#: What a run's process holds besides its arrays (imports, three JSBSim instances, the design):
#: measured peak RSS 262 MiB for nominal.toml's 60 s run, whose arrays estimate_run_bytes puts at 18 MiB.
RUN_PROCESS_BYTES = 256 * 2**20

#: A scenario name names its run folder: a plain file name, nothing a path could read differently.
_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}$")
_NAME_RULE = ("must be a plain name of up to 100 letters, digits, '_', '-' and '.', not starting "
              "with '.' (it names the run folder)")


@dataclass(frozen=True)
class Timing:
    """Integer rates: the plant (JSBSim) steps at ``plant_rate_hz``, the controller at a divisor of it."""
    plant_rate_hz: int = 120
    controller_rate_hz: int = 120

    @property
    def plant_steps_per_control(self) -> int:
        return self.plant_rate_hz // self.controller_rate_hz


@dataclass(frozen=True)
class Initial:
    """The trim condition the run starts from (defaults: the paper's design point)."""
    mass_kg: float = DESIGN_MASS_KG
    vtas_mps: float = DESIGN_VTAS_MPS
    altitude_m: float = DESIGN_ALTITUDE_M
    fpa_deg: float = 0.0


@dataclass(frozen=True)
class ControllerSpec:
    """Which gains and which law. ``gains`` is None exactly when a design ``artifact`` is given."""
    gains: str | None = "paper"
    rho: float = PAPER_RHO
    delta: float = DEFAULT_DELTA
    adaptive_rho: bool = False
    artifact: str | None = None


@dataclass(frozen=True)
class FaultSpec:
    """One fault. Positions are absolute surface angles in degrees; unused parameters are None."""
    kind: str
    start_s: float
    surface: str | None = None
    end_s: float | None = None
    rate_deg_s: float | None = None
    target_deg: float | None = None
    position_deg: float | None = None
    effectiveness: float | None = None
    damage_fraction: float | None = None
    stop: str | None = None
    index: int = field(default=0, compare=False)      # position in the file's [[faults]] list
    source: str = field(default="", compare=False)    # the scenario file, for FaultHooks' errors


def _set_fields(spec) -> dict:
    """A dataclass's fields that are not None, as a dict."""
    return {k: v for k, v in asdict(spec).items() if v is not None}


@dataclass(frozen=True)
class ActuatorOverride:
    """Overrides of one surface's actuator model; None keeps the airframe's default."""
    rate_limit_deg_s: float | None = None
    lag_s: float | None = None
    min_deg: float | None = None
    max_deg: float | None = None

    def as_overrides(self) -> dict:
        """The set keys only, as the plants' ``actuators=`` argument expects them."""
        return _set_fields(self)


@dataclass(frozen=True)
class TurbulenceSpec:
    """JSBSim turbulence: a model, its strength (wind speed at 20 ft or a severity index), a seed."""
    kind: str
    seed: int
    wind_speed_mps: float | None = None
    severity: int | None = None

    def as_plant_dict(self) -> dict:
        """The set keys only, as the airframe's ``turbulence=`` argument expects them."""
        return _set_fields(self)


@dataclass(frozen=True)
class NoiseSpec:
    """Gaussian sensor noise, one standard deviation per measured signal (SI/rad), seeded."""
    seed: int = 0
    q_rad_s: float = 0.0
    vtas_mps: float = 0.0
    theta_rad: float = 0.0

    @property
    def enabled(self) -> bool:
        return any(getattr(self, name) > 0.0 for name in NOISE_SIGNALS)


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario. Build with :func:`load_scenario`."""
    source: str
    name: str
    verifies: str
    duration_s: float
    expect: str
    expect_reason: str | None
    airframe: str
    timing: Timing
    initial: Initial
    controller: ControllerSpec
    reference: ReferenceSpec
    faults: tuple[FaultSpec, ...]
    actuators: tuple[tuple[str, ActuatorOverride], ...]
    turbulence: TurbulenceSpec | None
    noise: NoiseSpec
    thresholds: tuple[tuple[str, float], ...]
    overrides: tuple[tuple[str, object], ...] = ()
    #: ``[engine] lag_s``: the EPR lag (s) both plants fly; None keeps the airframe's default.
    engine_lag_s: float | None = None

    @property
    def n_control_steps(self) -> int:
        """Number of controller steps in the run (``duration_s`` is a whole number of them)."""
        return round(self.duration_s * self.timing.controller_rate_hz)

    def actuator_overrides(self) -> dict:
        """``{surface: {key: value}}`` for the plants' ``actuators=`` argument (only set keys)."""
        return {surface: ov.as_overrides() for surface, ov in self.actuators}

    def threshold_map(self) -> dict:
        return dict(self.thresholds)

    def artifact_path(self) -> Path | None:
        """The design artifact's path (relative paths are relative to the project root), or None."""
        if self.controller.artifact is None:
            return None
        path = Path(self.controller.artifact)
        return path if path.is_absolute() else PROJECT_ROOT / path

    def as_dict(self) -> dict:
        """The scenario as parsed, JSON-ready (lists, not tuples)."""
        d = asdict(self)
        for fault in d["faults"]:
            fault.pop("index")
            fault.pop("source")
        d["actuators"] = {surface: ov.as_overrides() for surface, ov in self.actuators}
        d["thresholds"] = dict(self.thresholds)
        d["overrides"] = dict(self.overrides)
        d["turbulence"] = None if self.turbulence is None else self.turbulence.as_plant_dict()
        return d

    @cached_property
    def hash(self) -> str:
        """SHA-256 of the parsed content (without ``source`` and the override list, which only say
        where the values came from)."""
        d = self.as_dict()
        d.pop("source")
        d.pop("overrides")
        return hash_object(d)


# ----------------------------------------------------------------------------------------------
# Loading


def load_scenario(path, overrides=None) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : mapping of str to value, optional
        Dotted scenario keys and their values, applied before validation and validated like file
        keys, e.g. ``{"faults[0].rate_deg_s": 2.0, "initial.mass_kg": 250000.0}``.

    Raises
    ------
    ScenarioError
        Naming the file, the key (marked ``(override)`` when it came from ``overrides``) and the reason.
    """
    source = str(path)
    raw = read_toml(path, ScenarioError)
    overridden = set()
    applied = []
    for key, value in dict(overrides or {}).items():
        _apply_override(raw, source, str(key), value)
        overridden.add(str(key))
        applied.append((str(key), _plain(value)))
    return _build(raw, source, overridden, tuple(applied))


_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _apply_override(raw, source, key, value):
    node = raw
    parts = key.split(".")
    matches = [_PART.match(part) for part in parts]
    if not all(matches):
        raise ScenarioError(source, f"{key} (override)", "not a dotted scenario key")
    for depth, (part, match) in enumerate(zip(parts, matches)):
        name, index = match.group(1), match.group(2)
        last = depth == len(parts) - 1
        if index is not None:
            items = node.get(name)
            if not isinstance(items, list) or int(index) >= len(items):
                count = len(items) if isinstance(items, list) else 0
                raise ScenarioError(source, f"{key} (override)",
                                    f"no {name}[{index}] to override (the file has {count})")
            if last:
                raise ScenarioError(source, f"{key} (override)", "cannot replace a whole list item")
            node = items[int(index)]
        elif last:
            node[name] = _plain(value)
        else:
            child = node.setdefault(name, {})
            if not isinstance(child, dict):
                raise ScenarioError(source, f"{key} (override)", f"{name} is not a table")
            node = child
        if not isinstance(node, dict):
            raise ScenarioError(source, f"{key} (override)", f"{part} is not a table")


def _plain(value):
    """numpy scalars (from campaigns) -> Python scalars, so the parsed scenario is JSON-clean."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    return value


_REQUIRED = object()


class _Table:
    """Reads the keys of one TOML table, checking types; ``finish`` refuses the keys not read."""

    def __init__(self, source, prefix, table, overridden):
        self.source, self.prefix, self.overridden = source, prefix, overridden
        if not isinstance(table, dict):
            raise ScenarioError(source, self._display(prefix), "must be a table")
        self.table, self.seen = table, set()

    def key(self, name):
        return f"{self.prefix}.{name}" if self.prefix else name

    def _display(self, key):
        for o in sorted(self.overridden):
            if o == key or o.startswith(key + ".") or o.startswith(key + "["):
                return f"{o} (override)"
        return key

    def error(self, name, reason):
        return ScenarioError(self.source, self._display(self.key(name)), reason)

    def has(self, name):
        return name in self.table

    def get(self, name, kind, default=_REQUIRED):
        self.seen.add(name)
        if name not in self.table:
            if default is _REQUIRED:
                raise self.error(name, "required key is missing")
            return default
        value = self.table[name]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise self.error(name, f"must be a number, not {_type_name(value)}")
            value = float(value)
            if not math.isfinite(value):
                raise self.error(name, "must be finite")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise self.error(name, f"must be an integer, not {_type_name(value)}")
            value = int(value)
        elif kind is str:
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, not {_type_name(value)}")
        elif kind is bool:
            if not isinstance(value, bool):
                raise self.error(name, f"must be true or false, not {_type_name(value)}")
        elif kind is list:
            if not isinstance(value, list):
                raise self.error(name, f"must be an array of tables, not {_type_name(value)}")
        elif kind is dict:
            if not isinstance(value, dict):
                raise self.error(name, f"must be a table, not {_type_name(value)}")
        return value

    def choice(self, name, choices, default=_REQUIRED):
        value = self.get(name, str, default)
        if value is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(repr(c) for c in choices)}, not {value!r}")
        return value

    def bounded(self, name, bound, default=_REQUIRED, kind=float):
        """``get`` a number and check it against ``bound`` (a :class:`Bound` or a key of BOUNDS)."""
        value = self.get(name, kind, default)
        if value is not None:
            why = (BOUNDS[bound] if isinstance(bound, str) else bound).check(value)
            if why is not None:
                raise self.error(name, why)
        return value

    def finish(self):
        unknown = sorted(set(self.table) - self.seen)
        if unknown:
            name = unknown[0]
            raise self.error(name, "unknown key")


def _type_name(value):
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)


def _build(raw, source, overridden, applied):
    top = _Table(source, "", raw, overridden)
    sc = _Table(source, "scenario", top.get("scenario", dict), overridden)
    name = sc.get("name", str)
    if not _NAME.match(name):
        raise sc.error("name", f"{_NAME_RULE}, not {name!r}")
    verifies = sc.get("verifies", str)
    if not verifies.strip() or "\n" in verifies.strip():
        raise sc.error("verifies", "must be one non-empty line")
    duration_s = sc.bounded("duration_s", "scenario.duration_s")
    expect = sc.choice("expect", ("pass", "fail"), "pass")
    expect_reason = sc.get("reason", str, None)
    if expect == "fail" and not (expect_reason or "").strip():
        raise sc.error("reason", "required when expect = 'fail': say which limit the case shows")
    if expect == "pass" and expect_reason is not None:
        raise sc.error("reason", "only for expect = 'fail'")
    airframe = sc.get("airframe", str, "b747_ftc")
    if not (PROJECT_ROOT / "aircraft" / airframe).is_dir():
        raise sc.error("airframe", f"no such airframe folder aircraft/{airframe}")
    sc.finish()

    timing = _timing(_Table(source, "timing", top.get("timing", dict, {}), overridden), duration_s)
    initial = _initial(_Table(source, "initial", top.get("initial", dict, {}), overridden))
    controller = _controller(_Table(source, "controller", top.get("controller", dict, {}), overridden),
                             source)
    reference = _reference(_Table(source, "reference", top.get("reference", dict, {}), overridden),
                           duration_s, initial.fpa_deg, timing)
    actuators = _actuators(_Table(source, "actuators", top.get("actuators", dict, {}), overridden), timing)
    engine = _Table(source, "engine", top.get("engine", dict, {}), overridden)
    engine_lag_s = engine.bounded("lag_s", "engine.lag_s", None)
    if engine_lag_s is not None:
        _check_lag_resolved(engine, "lag_s", engine_lag_s, timing)
    engine.finish()
    faults = _faults(top, source, overridden, duration_s, dict(actuators))
    turbulence = None
    if top.has("turbulence"):
        turbulence = _turbulence(_Table(source, "turbulence", top.get("turbulence", dict), overridden))
    noise = _noise(_Table(source, "noise", top.get("noise", dict, {}), overridden))
    thresholds = _thresholds(_Table(source, "thresholds", top.get("thresholds", dict, {}), overridden))
    top.finish()
    scenario = Scenario(source=source, name=name, verifies=verifies.strip(), duration_s=duration_s,
                        expect=expect, expect_reason=expect_reason, airframe=airframe, timing=timing,
                        initial=initial, controller=controller, reference=reference, faults=faults,
                        actuators=actuators, turbulence=turbulence, noise=noise, thresholds=thresholds,
                        overrides=applied, engine_lag_s=engine_lag_s)
    _check_memory(sc, scenario)
    return scenario


def _timing(t, duration_s):
    plant = t.bounded("plant_rate_hz", "timing.plant_rate_hz", 120, kind=int)
    ctrl = t.get("controller_rate_hz", int, 120)
    if ctrl <= 0:
        raise t.error("controller_rate_hz", "must be > 0")
    if plant % ctrl:
        raise t.error("controller_rate_hz", f"must divide plant_rate_hz ({plant}); {ctrl} does not")
    t.bounded("controller_rate_hz", "timing.controller_rate_hz", 120, kind=int)
    steps = duration_s * ctrl
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ScenarioError(t.source, t._display("scenario.duration_s"),
                            f"must be a whole number of controller periods (1/{ctrl} s)")
    t.finish()
    return Timing(plant, ctrl)


def _initial(t):
    mass = t.bounded("mass_kg", "initial.mass_kg", DESIGN_MASS_KG)
    vtas = t.bounded("vtas_mps", "initial.vtas_mps", DESIGN_VTAS_MPS)
    altitude = t.bounded("altitude_m", "initial.altitude_m", DESIGN_ALTITUDE_M)
    fpa = t.bounded("fpa_deg", "initial.fpa_deg", 0.0)
    t.finish()
    return Initial(mass, vtas, altitude, fpa)


def _controller(t, source):
    artifact = t.get("artifact", str, None)
    if artifact is not None:
        if t.has("gains"):
            raise t.error("gains", "give either gains or artifact (the artifact carries its gains)")
        path = Path(artifact) if Path(artifact).is_absolute() else PROJECT_ROOT / artifact
        _check_artifact(t, path)
        gains = None
    else:
        gains = t.choice("gains", GAINS, "paper")
    rho = t.bounded("rho", "controller.rho", PAPER_RHO)
    delta = t.bounded("delta", "controller.delta", DEFAULT_DELTA)
    adaptive = t.get("adaptive_rho", bool, False)
    if adaptive and t.has("rho"):
        raise t.error("rho", "not used with adaptive_rho = true (the gain comes from (47), (50))")
    t.finish()
    return ControllerSpec(gains=gains, rho=rho, delta=delta, adaptive_rho=adaptive, artifact=artifact)


def _reference(t, duration_s, initial_fpa_deg, timing):
    prefilter = t.choice("prefilter", PREFILTERS, "second_order")
    if prefilter == "none":
        if t.has("prefilter_tau_s"):
            raise t.error("prefilter_tau_s", "not used with prefilter = 'none'")
        tau = None
    else:
        tau = t.bounded("prefilter_tau_s", "reference.prefilter_tau_s", DEFAULT_PREFILTER_TAU_S)
        period_s = 1.0 / timing.controller_rate_hz
        if tau < period_s:
            # The prefilter is discretized at the controller rate; a tau below one period is no
            # filter (and exp(-dt/tau) underflows to 0 for a tiny tau).
            raise t.error("prefilter_tau_s", f"must be >= one controller period 1/{timing.controller_rate_hz} s "
                          f"= {period_s:.4g} s (a shorter filter is not resolved; use prefilter = 'none'), "
                          f"not {tau:g}")
    items = t.get("fpa", list, None)
    if items is None:
        steps = paper_fpa_series(duration_s, base_deg=initial_fpa_deg)
    else:
        steps = []
        for i, item in enumerate(items):
            s = _Table(t.source, f"reference.fpa[{i}]", item, t.overridden)
            time_s = s.get("time_s", float)
            fpa_deg = s.bounded("fpa_deg", "reference.fpa.fpa_deg")
            if time_s < 0.0:
                raise s.error("time_s", "must be >= 0")
            if time_s >= duration_s:
                raise s.error("time_s", f"must be < scenario.duration_s ({duration_s:g})")
            if steps and time_s <= steps[-1].time_s:
                raise s.error("time_s", f"must be later than reference.fpa[{i - 1}].time_s")
            s.finish()
            steps.append(FpaStep(time_s, fpa_deg))
    t.finish()
    return ReferenceSpec(fpa=tuple(steps), prefilter=prefilter,
                         prefilter_tau_s=tau, initial_fpa_deg=initial_fpa_deg)


def _check_lag_resolved(t, name, lag_s, timing):
    """JSBSim's actuator lag is a Tustin filter with pole (2 - dt/tau) / (2 + dt/tau): below half a
    plant period the pole is negative and the surface rings at the Nyquist rate instead of lagging."""
    low_s = 0.5 / timing.plant_rate_hz
    if lag_s < low_s:
        raise t.error(name, f"must be >= half a plant period, 1/(2 x {timing.plant_rate_hz} Hz) = {low_s:.4g} s "
                      f"(JSBSim's Tustin lag rings below it), not {lag_s:g}")


def _actuators(t, timing):
    out = []
    for surface in list(t.table):
        if surface not in SURFACES:
            t.seen.add(surface)
            raise t.error(surface, f"unknown surface; known: {', '.join(SURFACES)}")
        s = _Table(t.source, f"actuators.{surface}", t.get(surface, dict), t.overridden)
        ov = ActuatorOverride(rate_limit_deg_s=s.bounded("rate_limit_deg_s", "actuators.rate_limit_deg_s", None),
                              # > 0: on the JSBSim airframe a zero lag freezes the surface (measured)
                              lag_s=s.bounded("lag_s", "actuators.lag_s", None),
                              min_deg=s.bounded("min_deg", "actuators.travel_deg", None),
                              max_deg=s.bounded("max_deg", "actuators.travel_deg", None))
        if ov.lag_s is not None:
            _check_lag_resolved(s, "lag_s", ov.lag_s, timing)
        if ov.min_deg is not None and ov.max_deg is not None and ov.min_deg >= ov.max_deg:
            raise s.error("max_deg", f"must be > min_deg ({ov.min_deg:g})")
        s.finish()
        out.append((surface, ov))
    t.finish()
    return tuple(sorted(out))


def _faults(top, source, overridden, duration_s, actuators):
    items = top.get("faults", list, [])
    faults = []
    for i, item in enumerate(items):
        f = _Table(source, f"faults[{i}]", item, overridden)
        kind = f.choice("kind", FAULT_KINDS)
        start_s = f.get("start_s", float)
        if start_s < 0.0:
            raise f.error("start_s", "must be >= 0")
        if start_s >= duration_s:
            raise f.error("start_s", f"must be < scenario.duration_s ({duration_s:g})")
        end_s = f.get("end_s", float, None)
        if end_s is not None:
            if end_s <= start_s:
                raise f.error("end_s", f"must be after start_s ({start_s:g})")
            if end_s > duration_s + _TIME_EPS_S:
                raise f.error("end_s", f"must be <= scenario.duration_s ({duration_s:g})")
        allowed = _FAULT_PARAMS[kind]
        for name in ("surface", "rate_deg_s", "target_deg", "position_deg", "effectiveness",
                     "damage_fraction", "stop"):
            if f.has(name) and name not in allowed:
                f.seen.add(name)
                raise f.error(name, f"not a parameter of a {kind!r} fault")
        params = {}
        if "surface" in allowed:
            params["surface"] = f.choice("surface", SURFACES)
        if kind == "jam":
            params["position_deg"] = f.bounded("position_deg", "faults.position_deg", None)
        elif kind == "runaway":
            params["rate_deg_s"] = f.bounded("rate_deg_s", "faults.rate_deg_s")
            params["target_deg"] = f.bounded("target_deg", "faults.position_deg", None)
            params["stop"] = f.choice("stop", STOPS, None)
            if (params["target_deg"] is None) == (params["stop"] is None):
                raise f.error("target_deg", "a runaway needs exactly one of target_deg or stop = 'max'|'min'")
        elif kind == "hardover":
            params["stop"] = f.choice("stop", STOPS)
        elif kind == "loss_of_effectiveness":
            params["effectiveness"] = f.bounded("effectiveness", "faults.effectiveness")
        elif kind == "airframe_damage":
            params["damage_fraction"] = f.bounded("damage_fraction", "faults.damage_fraction",
                                                  DEFAULT_DAMAGE_FRACTION)
        f.finish()
        spec = FaultSpec(kind=kind, start_s=start_s, end_s=end_s, index=i, source=source, **params)
        _check_against_overrides(f, spec, actuators)
        for other in faults:
            if _overlap(spec, other):
                raise f.error("start_s", f"overlaps faults[{other.index}] on the same "
                              f"{spec.surface or 'airframe'} {_FAULT_CHANNEL[kind]} channel")
        faults.append(spec)
    return tuple(faults)


def _check_against_overrides(f, spec, actuators):
    """Positions beyond limits the scenario itself sets are refused here; beyond the airframe's
    default limits they are refused by ``FaultHooks.validate`` before the run."""
    ov = actuators.get(spec.surface)
    if ov is None:
        return
    for name in ("target_deg", "position_deg"):
        value = getattr(spec, name)
        if value is None:
            continue
        if ov.min_deg is not None and value < ov.min_deg:
            raise f.error(name, f"{value:g} deg is below actuators.{spec.surface}.min_deg ({ov.min_deg:g})")
        if ov.max_deg is not None and value > ov.max_deg:
            raise f.error(name, f"{value:g} deg is above actuators.{spec.surface}.max_deg ({ov.max_deg:g})")


def _overlap(a, b):
    if _FAULT_CHANNEL[a.kind] != _FAULT_CHANNEL[b.kind] or a.surface != b.surface:
        return False
    a_end = math.inf if a.end_s is None else a.end_s
    b_end = math.inf if b.end_s is None else b.end_s
    return a.start_s < b_end and b.start_s < a_end


def _turbulence(t):
    kind = t.choice("kind", TURBULENCE_KINDS)
    seed = t.bounded("seed", "seed.turbulence", kind=int)
    wind = t.bounded("wind_speed_mps", "turbulence.wind_speed_mps", None)
    severity = t.bounded("severity", "turbulence.severity", None, kind=int)
    if (wind is None) == (severity is None):
        raise t.error("wind_speed_mps", "give exactly one of wind_speed_mps or severity")
    t.finish()
    return TurbulenceSpec(kind=kind, seed=seed, wind_speed_mps=wind, severity=severity)


def _noise(t):
    seed = t.get("seed", int, 0)
    if seed < 0:
        raise t.error("seed", "must be >= 0")
    stds = {name: t.bounded(name, f"noise.{name}", 0.0) for name in NOISE_SIGNALS}
    t.finish()
    return NoiseSpec(seed=seed, **stds)


def _thresholds(t):
    out = []
    for name in list(t.table):
        if name not in METRIC_NAMES:
            t.seen.add(name)
            raise t.error(name, "unknown metric (see scenarios/README.md for the list)")
        out.append((name, t.get(name, float)))
    t.finish()
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# Checks that need more than one key


#: What Controller.from_design reads from an artifact: matrices, and the autothrottle gains.
_ARTIFACT_MATRICES = ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")


def _check_artifact(t, path):
    """The design artifact must be a readable JSON object with the matrices the controller reads."""
    import numpy as np

    if not path.exists():
        raise t.error("artifact", f"no such design artifact {path}")
    try:
        data = read_json(path, ScenarioError)
    except ScenarioError as exc:
        raise t.error("artifact", f"design artifact {path}: {exc.reason}") from None
    if not isinstance(data, dict):
        raise t.error("artifact", f"design artifact {path}: not a JSON object")
    for key in _ARTIFACT_MATRICES:
        try:
            matrix = np.array(data[key], dtype=float)
        except KeyError:
            raise t.error("artifact", f"design artifact {path}: no {key!r} matrix") from None
        except (TypeError, ValueError):
            raise t.error("artifact", f"design artifact {path}: {key!r} is not a numeric matrix") from None
        if matrix.ndim not in (1, 2) or not np.isfinite(matrix).all():
            raise t.error("artifact", f"design artifact {path}: {key!r} is not a finite matrix")
    gains = data.get("autothrottle")
    if not (isinstance(gains, dict) and all(isinstance(gains.get(k), (int, float)) for k in ("Kp", "Ki"))):
        raise t.error("artifact", f"design artifact {path}: no autothrottle Kp and Ki")


def estimate_run_bytes(scenario):
    """Memory a run of ``scenario`` needs at its peak (bytes), from the recorder layout of
    ``cosim.sim.loop.fly`` (its signal names: :mod:`cosim.config.names`) and the merged table of ``cosim.runs.runner.fly_scenario``.

    Every recorded value is a float64 (8 bytes). Per controller tick and per flight (three flights:
    airframe, fault-free twin, closed-loop linear twin) the recorder row, the flight's table and the
    table's working arrays; the airframe flight's lock-step replay holds a few arrays per plant frame;
    the merged table gains the twins' columns, and writing it to parquet copies it once. Counted as
    if all were alive at once, so it errs high.
    """
    rows = scenario.n_control_steps + 1
    frames = scenario.n_control_steps * scenario.timing.plant_steps_per_control + 1
    n, l = len(OBS_NAMES), 1          # the design's states and sliding channels (the paper's: 5, 1)
    noisy, faulty = scenario.noise.enabled, bool(scenario.faults)
    adaptive = scenario.controller.adaptive_rho
    n_out, n_cmd, n_meas = len(OUTPUT_NAMES), len(CMD_NAMES), len(MEAS_NAMES)
    # Recorder: next.x_r/eps, ctrl commands, sigma, obs_d, v_l, plant, meas?, cmd?, rho?, fault.active.
    recorder = 2 + n_cmd + l + n + l + n_out + (n_meas if noisy else 0) + (n_cmd if faulty else 0) \
        + (1 if adaptive else 0) + 1
    # Table: time, ref, plant, meas, cmd, ctrl commands and sigma, x_r, rho, fault, obs and obs.err
    # per state, error_norm; its working arrays: the estimate twice, the true state, the error.
    table = 2 + n_out + n_meas + n_cmd + n_cmd + l + 3 + 2 * n + 1
    working = 4 * n
    twin_signals = n_out + 1          # cosim.runs.runner.TWIN_SIGNALS: the outputs and sigma, per twin
    merged = table + len(LINEAR_NAMES) + 2 * twin_signals
    per_row = 3 * (recorder + table + working) + len(LINEAR_NAMES) + merged   # + merged: parquet copy
    # Replay: the frame positions (3), the model states (4), its outputs and the modal filters' work.
    per_frame = 3 + 4 + n_out + 2 * 4
    return 8 * (rows * per_row + frames * per_frame)


def physical_memory_bytes():
    """The machine's physical memory (bytes), or None where the system does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        return None


def _check_memory(sc, scenario):
    """Refuse a run whose memory estimate exceeds RUN_MEMORY_FRACTION of the physical memory."""
    total = physical_memory_bytes()
    if total is None:
        return
    need = RUN_PROCESS_BYTES + estimate_run_bytes(scenario)
    if need > RUN_MEMORY_FRACTION * total:
        raise sc.error("duration_s", f"a run of {scenario.duration_s:g} s at {scenario.timing.plant_rate_hz} Hz "
                       f"needs about {need / 2**30:.3g} GiB, more than {RUN_MEMORY_FRACTION:.0%} of this "
                       f"machine's {total / 2**30:.3g} GiB of memory; shorten the run")
