"""Scenario files: TOML -> frozen dataclasses, validated key by key.

A scenario says what to fly (initial condition, FPA reference), with which controller, which faults
to inject and how to judge the run (thresholds on metrics). The schema, with every key, type, unit
and default, is documented in ``scenarios/README.md``. Any problem is a :class:`ScenarioError`
naming the file, the dotted key and the reason, e.g.
``scenarios/x.toml: faults[0].rate_deg_s: must be > 0``.

Angles in the file are in degrees (``*_deg``), as users write them; everything downstream converts
with :mod:`cosim.units`. Times are seconds from the start of the run.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

from cosim import PROJECT_ROOT
from cosim.errors import ScenarioError, read_toml
from cosim.metrics import METRIC_NAMES
from cosim.provenance import hash_object

#: Surfaces a fault or an actuator override may name (mirrors the plant contract's SURFACES).
SURFACES = ("elevator", "stabilizer")
FAULT_KINDS = ("jam", "runaway", "hardover", "loss_of_effectiveness", "airframe_damage")
GAINS = ("paper", "synthesized")
PREFILTERS = ("second_order", "first_order", "none")
TURBULENCE_KINDS = ("milspec", "tustin")
NOISE_SIGNALS = ("q_rad_s", "vtas_mps", "theta_rad")   # the measured outputs of the paper's y (Section 4)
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
DEFAULT_PREFILTER_TAU_S = 2.0
_TIME_EPS_S = 1e-9                # tolerance when comparing times that are sums of decimal inputs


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
class FpaStep:
    """From ``time_s`` on, the raw FPA command is ``fpa_deg`` (absolute flight-path angle)."""
    time_s: float
    fpa_deg: float


@dataclass(frozen=True)
class ReferenceSpec:
    """The FPA command series and its prefilter.

    ``initial_fpa_deg`` (copied from ``[initial]``) is the command before the first step and the
    prefilter's rest state at t = 0. The airspeed command is the trim airspeed.
    """
    fpa: tuple[FpaStep, ...]
    prefilter: str = "second_order"
    prefilter_tau_s: float = DEFAULT_PREFILTER_TAU_S
    initial_fpa_deg: float = 0.0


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

    def positive(self, name, default=_REQUIRED, allow_zero=False):
        value = self.get(name, float, default)
        if value is not None and (value < 0.0 or (value == 0.0 and not allow_zero)):
            raise self.error(name, "must be >= 0" if allow_zero else "must be > 0")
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
    if not name.strip():
        raise sc.error("name", "must not be empty")
    verifies = sc.get("verifies", str)
    if not verifies.strip() or "\n" in verifies.strip():
        raise sc.error("verifies", "must be one non-empty line")
    duration_s = sc.positive("duration_s")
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
                           duration_s, initial.fpa_deg)
    actuators = _actuators(_Table(source, "actuators", top.get("actuators", dict, {}), overridden))
    engine = _Table(source, "engine", top.get("engine", dict, {}), overridden)
    engine_lag_s = engine.positive("lag_s", None)
    engine.finish()
    faults = _faults(top, source, overridden, duration_s, dict(actuators))
    turbulence = None
    if top.has("turbulence"):
        turbulence = _turbulence(_Table(source, "turbulence", top.get("turbulence", dict), overridden))
    noise = _noise(_Table(source, "noise", top.get("noise", dict, {}), overridden))
    thresholds = _thresholds(_Table(source, "thresholds", top.get("thresholds", dict, {}), overridden))
    top.finish()
    return Scenario(source=source, name=name, verifies=verifies.strip(), duration_s=duration_s,
                    expect=expect, expect_reason=expect_reason, airframe=airframe, timing=timing,
                    initial=initial, controller=controller, reference=reference, faults=faults,
                    actuators=actuators, turbulence=turbulence, noise=noise, thresholds=thresholds,
                    overrides=applied, engine_lag_s=engine_lag_s)


def _timing(t, duration_s):
    plant = t.get("plant_rate_hz", int, 120)
    ctrl = t.get("controller_rate_hz", int, 120)
    if plant <= 0:
        raise t.error("plant_rate_hz", "must be > 0")
    if ctrl <= 0:
        raise t.error("controller_rate_hz", "must be > 0")
    if plant % ctrl:
        raise t.error("controller_rate_hz", f"must divide plant_rate_hz ({plant}); {ctrl} does not")
    steps = duration_s * ctrl
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ScenarioError(t.source, t._display("scenario.duration_s"),
                            f"must be a whole number of controller periods (1/{ctrl} s)")
    t.finish()
    return Timing(plant, ctrl)


def _initial(t):
    mass = t.positive("mass_kg", DESIGN_MASS_KG)
    vtas = t.positive("vtas_mps", DESIGN_VTAS_MPS)
    altitude = t.positive("altitude_m", DESIGN_ALTITUDE_M)
    fpa = t.get("fpa_deg", float, 0.0)
    if abs(fpa) >= 30.0:
        raise t.error("fpa_deg", "must be within (-30, 30) degrees for a transport trim")
    t.finish()
    return Initial(mass, vtas, altitude, fpa)


def _controller(t, source):
    artifact = t.get("artifact", str, None)
    if artifact is not None:
        if t.has("gains"):
            raise t.error("gains", "give either gains or artifact (the artifact carries its gains)")
        path = Path(artifact) if Path(artifact).is_absolute() else PROJECT_ROOT / artifact
        if not path.is_file():
            raise t.error("artifact", f"no such design artifact {path}")
        gains = None
    else:
        gains = t.choice("gains", GAINS, "paper")
    rho = t.positive("rho", PAPER_RHO, allow_zero=True)
    delta = t.positive("delta", DEFAULT_DELTA)
    adaptive = t.get("adaptive_rho", bool, False)
    if adaptive and t.has("rho"):
        raise t.error("rho", "not used with adaptive_rho = true (the gain comes from (47), (50))")
    t.finish()
    return ControllerSpec(gains=gains, rho=rho, delta=delta, adaptive_rho=adaptive, artifact=artifact)


def _reference(t, duration_s, initial_fpa_deg):
    from cosim.references import paper_fpa_series

    prefilter = t.choice("prefilter", PREFILTERS, "second_order")
    if prefilter == "none":
        if t.has("prefilter_tau_s"):
            raise t.error("prefilter_tau_s", "not used with prefilter = 'none'")
        tau = None
    else:
        tau = t.positive("prefilter_tau_s", DEFAULT_PREFILTER_TAU_S)
    items = t.get("fpa", list, None)
    if items is None:
        steps = paper_fpa_series(duration_s, base_deg=initial_fpa_deg)
    else:
        steps = []
        for i, item in enumerate(items):
            s = _Table(t.source, f"reference.fpa[{i}]", item, t.overridden)
            time_s = s.get("time_s", float)
            fpa_deg = s.get("fpa_deg", float)
            if time_s < 0.0:
                raise s.error("time_s", "must be >= 0")
            if time_s >= duration_s:
                raise s.error("time_s", f"must be < scenario.duration_s ({duration_s:g})")
            if steps and time_s <= steps[-1].time_s:
                raise s.error("time_s", f"must be later than reference.fpa[{i - 1}].time_s")
            if abs(fpa_deg) >= 30.0:
                raise s.error("fpa_deg", "must be within (-30, 30) degrees")
            s.finish()
            steps.append(FpaStep(time_s, fpa_deg))
    t.finish()
    return ReferenceSpec(fpa=tuple(steps), prefilter=prefilter,
                         prefilter_tau_s=tau, initial_fpa_deg=initial_fpa_deg)


def _actuators(t):
    out = []
    for surface in list(t.table):
        if surface not in SURFACES:
            t.seen.add(surface)
            raise t.error(surface, f"unknown surface; known: {', '.join(SURFACES)}")
        s = _Table(t.source, f"actuators.{surface}", t.get(surface, dict), t.overridden)
        ov = ActuatorOverride(rate_limit_deg_s=s.positive("rate_limit_deg_s", None),
                              # > 0: on the JSBSim airframe a zero lag freezes the surface (measured)
                              lag_s=s.positive("lag_s", None),
                              min_deg=s.get("min_deg", float, None),
                              max_deg=s.get("max_deg", float, None))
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
            params["position_deg"] = f.get("position_deg", float, None)
        elif kind == "runaway":
            params["rate_deg_s"] = f.positive("rate_deg_s")
            params["target_deg"] = f.get("target_deg", float, None)
            params["stop"] = f.choice("stop", STOPS, None)
            if (params["target_deg"] is None) == (params["stop"] is None):
                raise f.error("target_deg", "a runaway needs exactly one of target_deg or stop = 'max'|'min'")
        elif kind == "hardover":
            params["stop"] = f.choice("stop", STOPS)
        elif kind == "loss_of_effectiveness":
            k = f.get("effectiveness", float)
            if not 0.0 < k < 1.0:
                raise f.error("effectiveness", f"must be in (0, 1) (1 is nominal), not {k:g}")
            params["effectiveness"] = k
        elif kind == "airframe_damage":
            frac = f.get("damage_fraction", float, DEFAULT_DAMAGE_FRACTION)
            if not 0.0 < frac < 1.0:
                raise f.error("damage_fraction", f"must be in (0, 1), not {frac:g}")
            params["damage_fraction"] = frac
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
    seed = t.get("seed", int)
    if seed < 0:
        raise t.error("seed", "must be >= 0")
    wind = t.positive("wind_speed_mps", None, allow_zero=True)
    severity = t.get("severity", int, None)
    if (wind is None) == (severity is None):
        raise t.error("wind_speed_mps", "give exactly one of wind_speed_mps or severity")
    if severity is not None and not 1 <= severity <= 7:
        raise t.error("severity", f"must be 1..7 (MIL-F-8785C probability-of-exceedance index), not {severity}")
    t.finish()
    return TurbulenceSpec(kind=kind, seed=seed, wind_speed_mps=wind, severity=severity)


def _noise(t):
    seed = t.get("seed", int, 0)
    if seed < 0:
        raise t.error("seed", "must be >= 0")
    stds = {name: t.positive(name, 0.0, allow_zero=True) for name in NOISE_SIGNALS}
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
