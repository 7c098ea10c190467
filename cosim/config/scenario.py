"""Scenario files: TOML -> validated by the typed tables of cosim.config.models -> frozen records.

A scenario says what to fly (initial condition, FPA reference), with which controller, which faults
to inject and how to judge the run (thresholds on metrics). The schema, with every key, type, unit
and default, is documented in ``scenarios/README.md``. Any problem is a :class:`ScenarioError`
naming the file, the dotted key and the reason, e.g.
``scenarios/x.toml: faults[0].rate_deg_s: must be > 0``.

Angles in the file are in degrees (``*_deg``), as users write them; everything downstream converts
with :mod:`cosim.infra.units`. Times are seconds from the start of the run.
"""

from __future__ import annotations

import copy
import numbers
import os
import re
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path

from pydantic import ValidationError

from cosim import PROJECT_ROOT
from cosim.config import models
from cosim.config.controller_specs import (  # noqa: F401  (re-exported)
    WHERE_FIELDS,
    ControllerSpec,
    FmuSpec,
    PythonSpec,
    StateSpaceSpec,
    build_spec,
)
from cosim.config.fields import record_of
from cosim.config.models import (  # noqa: F401  (the names the rest of the code imports from here)
    BOUNDS,
    DEFAULT_DAMAGE_FRACTION,
    DEFAULT_DELTA,
    DEFAULT_PREFILTER_TAU_S,
    DESIGN_ALTITUDE_M,
    DESIGN_MASS_KG,
    DESIGN_VTAS_MPS,
    FAULT_KINDS,
    GAINS,
    MEASURED_SIGNALS,
    NOISE_BIASES,
    PAPER_RHO,
    PREFILTERS,
    PROFILE_TABLES,
    STOPS,
    SURFACES,
    TURBULENCE_KINDS,
    Bound,
)
from cosim.config.reference import FpaStep, ReferenceSpec, paper_fpa_series  # noqa: F401  (re-exported)
from cosim.config.schema import first_error
from cosim.infra.errors import ScenarioError
from cosim.infra.files import read_toml
from cosim.infra.provenance import hash_file, hash_object

#: Where ``[scenario] profile = "<name>"`` is found: ``profiles/<name>.toml`` at the project root.
PROFILES_DIR = PROJECT_ROOT / "profiles"


def _set_fields(spec) -> dict:
    """A record's fields that are not None, as a dict."""
    return {k: v for k, v in asdict(spec).items() if v is not None}


def _plant_steps_per_control(timing) -> int:
    return timing.plant_rate_hz // timing.controller_rate_hz


# The records the rest of the code reads, generated from the tables of cosim.config.models (one
# typed model per table: a key added to a table is in its record).

Timing = record_of(
    "Timing",
    __name__,
    [models.TimingTable],
    namespace={
        "plant_steps_per_control": property(lambda t: t.plant_rate_hz // t.controller_rate_hz)
    },
    doc="Integer rates (Hz): the plant (JSBSim) steps at ``plant_rate_hz``, the controller at a "
    "divisor of it; ``plant_steps_per_control`` plant frames per controller tick.",
)
Initial = record_of(
    "Initial",
    __name__,
    [models.InitialTable],
    doc="The trim condition the run starts from (defaults: the paper's design point).",
)
FaultSpec = record_of(
    "FaultSpec",
    __name__,
    [models.JamFault, models.RunawayFault, models.HardoverFault]
    + [models.LossOfEffectivenessFault, models.AirframeDamageFault],
    first=("kind", "start_s", "surface"),  # FaultSpec("jam", 1.0, "elevator", ...)
    extra=[
        ("index", int, field(default=0, compare=False)),  # position in the file's [[faults]]
        ("source", str, field(default="", compare=False)),  # the scenario file, for FaultHooks
    ],
    doc="One fault. Positions are absolute surface angles in degrees; unused parameters are None.",
)
ActuatorOverride = record_of(
    "ActuatorOverride",
    __name__,
    [models.ActuatorTable],
    namespace={"as_overrides": _set_fields},
    doc="Overrides of one surface's actuator model; None keeps the airframe's default. "
    "``as_overrides()``: the set keys only, as the plants' ``actuators=`` argument expects them.",
)
TurbulenceSpec = record_of(
    "TurbulenceSpec",
    __name__,
    [models.TurbulenceTable],
    namespace={"as_plant_dict": _set_fields},
    doc="JSBSim turbulence: a model, its strength (a severity index), a seed. "
    "``as_plant_dict()``: the set keys only, as the airframe's ``turbulence=`` argument takes "
    "them.",
)


def _noise_enabled(noise) -> bool:
    """True when a measurement differs from the plant output: any noise or any bias."""
    return any(getattr(noise, name) > 0.0 for name in MEASURED_SIGNALS) or noise.biased


def _noise_biased(noise) -> bool:
    return any(getattr(noise, name) != 0.0 for name in NOISE_BIASES)


NoiseSpec = record_of(
    "NoiseSpec",
    __name__,
    [models.NoiseTable],
    drop=("scale",),  # applied at load: the scaled standard deviations are what flies
    namespace={"enabled": property(_noise_enabled), "biased": property(_noise_biased)},
    doc="Sensor errors per measured signal (SI/rad): seeded Gaussian noise (one standard deviation "
    "each) and a constant bias (``bias_<signal>``, either sign), both added where the measurement "
    "is taken; ``enabled``: any of them set.",
)


@dataclass(frozen=True)
class ProfileRef:
    """The flight profile a scenario was merged with (``[scenario] profile``): its name, its file
    (relative to the project root) and the file's SHA-256, recorded in the run's manifest."""

    name: str
    path: str
    sha256: str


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
    controller: ControllerSpec | StateSpaceSpec | PythonSpec | FmuSpec
    reference: ReferenceSpec
    faults: tuple[FaultSpec, ...]
    actuators: tuple[tuple[str, ActuatorOverride], ...]
    turbulence: TurbulenceSpec | None
    noise: NoiseSpec
    thresholds: tuple[tuple[str, float], ...]
    overrides: tuple[tuple[str, object], ...] = ()
    #: ``[engine] lag_s``: the EPR lag (s) both plants fly; None keeps the airframe's default.
    engine_lag_s: float | None = None
    #: The profile whose tables sit below the file's (the values above are the merged ones), or
    # None.
    profile: ProfileRef | None = None

    @property
    def n_control_steps(self) -> int:
        """Number of controller steps in the run (``duration_s`` is a whole number of them)."""
        return round(self.duration_s * self.timing.controller_rate_hz)

    def actuator_overrides(self) -> dict:
        """``{surface: {key: value}}`` for the plants' ``actuators=`` argument (only set keys)."""
        return {surface: ov.as_overrides() for surface, ov in self.actuators}

    def threshold_map(self) -> dict:
        return dict(self.thresholds)

    @property
    def design_gains(self) -> str | None:
        """The gain set of the design flown: the paper's law's, or "paper" for the other kinds
        (their runs use the design for the paper's linear model only: the twins and the lock-step
        prediction)."""
        return self.controller.gains if self.controller.kind == "ism_uio" else "paper"

    @property
    def allocation_weights(self) -> tuple | None:
        """The paper's law's allocation weights, or None (W = I)."""
        return getattr(self.controller, "allocation_weights", None)

    @property
    def gain_bound(self) -> float | None:
        """The paper's law's bound on ``||F||_2`` of the synthesized gains, or None (unbounded)."""
        return getattr(self.controller, "gain_bound", None)

    @property
    def design_options(self) -> dict:
        """The paper's law's design options (issue 20) that are set, as ``build_design`` keywords;
        the engine lag is added when an autothrottle choice is made (the speed loop is designed
        and judged on the engine flown)."""
        c = self.controller
        out = {
            key: getattr(c, key)
            for key in ("gamma_slack", "airspeed_gain_bound", "autothrottle", "allocation")
            if getattr(c, key, None) is not None
        }
        if getattr(c, "allocation_split_tau_s", None) is not None:
            out["split_tau_s"] = c.allocation_split_tau_s
        if out.get("autothrottle") is not None:
            from cosim.config.fields import DEFAULT_ENGINE_LAG_S

            out["engine_lag_s"] = (
                DEFAULT_ENGINE_LAG_S if self.engine_lag_s is None else self.engine_lag_s
            )
        return out

    @property
    def input_filter_hz(self) -> float | None:
        """Cutoff (Hz) of the low-pass on the controller's measured inputs, or None (no filter)."""
        return getattr(self.controller, "input_filter_hz", None)

    @property
    def input_filter_signals(self) -> tuple | None:
        """The measured signals the input filter acts on, or None (every one the controller
        reads)."""
        return getattr(self.controller, "input_filter_signals", None)

    def artifact_path(self) -> Path | None:
        """The design artifact's path (relative paths are relative to the project root), or None."""
        if getattr(self.controller, "artifact", None) is None:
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
        """SHA-256 of the parsed content (without ``source``, the override list and the profile,
        which
        only say where the values came from: a profile's values are in the merged tables)."""
        d = self.as_dict()
        d.pop("source")
        d.pop("overrides")
        d.pop("profile")
        # Keys added after baselines were accepted are left out at their default, so a scenario that
        # does not use them keeps its hash (and its baseline and history).
        for key in WHERE_FIELDS:
            d["controller"].pop(key, None)
        for table, key, default in _LATER_DEFAULTS:
            if d[table].get(key, default) == default:
                d[table].pop(key, None)
        return hash_object(d)


#: (table, key, default) of the keys :attr:`Scenario.hash` leaves out at their default.
_LATER_DEFAULTS = (
    ("controller", "kind", "ism_uio"),
    ("controller", "allocation_weights", None),
    ("noise", "alpha_rad", 0.0),
    ("noise", "fpa_rad", 0.0),
    ("noise", "altitude_m", 0.0),
    *(("noise", name, 0.0) for name in NOISE_BIASES),
    ("controller", "gain_bound", None),
    ("controller", "input_filter_hz", None),
    ("controller", "input_filter_signals", None),
    # issue 20: design options and the airspeed source
    ("controller", "gamma_slack", None),
    ("controller", "airspeed_gain_bound", None),
    ("controller", "autothrottle", None),
    ("controller", "rho_authority", None),
    ("controller", "allocation", None),
    ("controller", "allocation_split_tau_s", None),
    ("controller", "airspeed", None),
    ("controller", "airspeed_filter_tau_s", None),
    ("noise", "along_track_accel_mps2", 0.0),
    ("noise", "bias_along_track_accel_mps2", 0.0),
)


def scenario_from_dict(d, source=None) -> Scenario:
    """The :class:`Scenario` whose :meth:`Scenario.as_dict` is ``d`` (a run's ``manifest.json``).

    The inverse of ``as_dict``: what a finished run flew, rebuilt without its scenario file (which
    may have changed or moved since). Nothing is re-validated here: the caller compares the result's
    :attr:`Scenario.hash` with the hash the run recorded.

    Parameters
    ----------
    d : dict
        ``Scenario.as_dict()`` output, e.g. ``manifest["scenario"]``.
    source : str, optional
        The ``source`` to give it (default: ``d["source"]``), named by errors about the scenario.

    Raises
    ------
    KeyError, TypeError, ValueError
        ``d`` is not the shape ``as_dict`` writes.
    """
    from cosim.config.controller_specs import _tuples

    source = str(d["source"] if source is None else source)
    c = dict(d["controller"])
    spec_class = {
        "ism_uio": ControllerSpec,
        "statespace": StateSpaceSpec,
        "python": PythonSpec,
        "fmu": FmuSpec,
    }[c.get("kind", "ism_uio")]
    controller = spec_class(**{k: _tuples(v) for k, v in c.items()})
    ref = d["reference"]
    reference = ReferenceSpec(
        fpa=tuple(FpaStep(**step) for step in ref["fpa"]),
        prefilter=ref["prefilter"],
        prefilter_tau_s=ref["prefilter_tau_s"],
        initial_fpa_deg=ref["initial_fpa_deg"],
    )
    faults = tuple(
        FaultSpec(**fault, index=i, source=source) for i, fault in enumerate(d["faults"])
    )
    actuators = tuple(sorted((s, ActuatorOverride(**ov)) for s, ov in d["actuators"].items()))
    turbulence = None if d["turbulence"] is None else TurbulenceSpec(**d["turbulence"])
    return Scenario(
        source=source,
        name=d["name"],
        verifies=d["verifies"],
        duration_s=d["duration_s"],
        expect=d["expect"],
        expect_reason=d["expect_reason"],
        airframe=d["airframe"],
        timing=Timing(**d["timing"]),
        initial=Initial(**d["initial"]),
        controller=controller,
        reference=reference,
        faults=faults,
        actuators=actuators,
        turbulence=turbulence,
        noise=NoiseSpec(**d["noise"]),
        thresholds=tuple(d["thresholds"].items()),
        overrides=tuple((k, v) for k, v in d["overrides"].items()),
        engine_lag_s=d["engine_lag_s"],
        profile=None if d.get("profile") is None else ProfileRef(**d["profile"]),
    )


# ----------------------------------------------------------------------------------------------
# Loading


#: Joins the scenario keys one override (a campaign parameter) sets to the same value.
LINK = "+"


def load_scenario(path, overrides=None) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    overrides : mapping of str to value, optional
        Dotted scenario keys and their values, applied before validation and validated like file
        keys, e.g. ``{"faults[0].rate_deg_s": 2.0, "initial.mass_kg": 250000.0}``; a key
        ``"a+b"`` sets both ``a`` and ``b`` to the value (:data:`LINK`).

    Raises
    ------
    ScenarioError
        Naming the file, the key (marked ``(override)`` when it came from ``overrides``) and the
        reason.
    """
    source = str(path)
    raw = read_toml(path, ScenarioError)
    overridden = set()
    applied = []
    for key, value in dict(overrides or {}).items():
        # "a+b": one value for several keys (a campaign's linked seeds, e.g.
        # "turbulence.seed+noise.seed"); each is applied and validated as if given alone.
        for part in str(key).split(LINK):
            _apply_override(raw, source, part, value)
            overridden.add(part)
            applied.append((part, _plain(value)))
    profile, from_profile = _merge_profile(raw, source, overridden)
    return _build(raw, source, overridden, tuple(applied), profile, from_profile)


def _shown(path):
    """``path`` relative to the project root when it is inside it (as errors and manifests name
    it)."""
    try:
        return Path(path).resolve().relative_to(PROJECT_ROOT.resolve()).as_posix()
    except ValueError:
        return str(path)


def _merge_profile(raw, source, overridden):
    """Put the tables of the profile ``raw["scenario"]["profile"]`` names below the scenario's own.

    A key the scenario (or an override) sets wins over the profile's, key by key; tables merge
    recursively. The profile is validated on its own first, so an error in it names its file.

    Returns
    -------
    (ProfileRef or None, frozenset of str)
        The profile and the dotted keys (tables or values) it supplied, for naming errors.
    """
    table = raw.get("scenario")
    name = table.get("profile") if isinstance(table, dict) else None
    if name is None:
        return None, frozenset()
    key = _display("scenario.profile", overridden)
    if not isinstance(name, str) or not models.PLAIN_NAME.match(name):
        raise ScenarioError(
            source, key, f"must be the name of a profile in profiles/ (a plain name), not {name!r}"
        )
    path = PROFILES_DIR / f"{name}.toml"
    if os.path.lexists(path) and not path.is_file():  # a folder, FIFO or device: read_toml says
        pass
    elif not path.is_file():
        known = sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))
        raise ScenarioError(
            source, key, f"no profile {_shown(path)}; known: {', '.join(known) or 'none'}"
        )
    shown, of = _shown(path), f" (the profile of {source})"
    try:
        data = read_toml(path, ScenarioError)
    except ScenarioError as exc:
        raise ScenarioError(shown, exc.key, exc.reason + of) from None
    try:
        models.ProfileFile.model_validate(data)
    except ValidationError as exc:
        unknown = {
            "": f"not a table a profile holds (profile, {', '.join(PROFILE_TABLES)})",
            **models.UNKNOWN_KEY,
        }
        bad, reason = first_error(exc, models.UNION_TAGS, unknown)
        raise ScenarioError(shown, bad, reason + of) from None
    supplied = set()
    _merge_below(raw, {t: data[t] for t in PROFILE_TABLES if t in data}, "", supplied)
    return ProfileRef(name=name, path=shown, sha256=hash_file(path)), frozenset(supplied)


def _merge_below(node, below, prefix, supplied):
    """Copy into the table ``node`` every key of ``below`` it lacks (recursing into tables both
    have);
    note each copied key's dotted name in ``supplied``."""
    for key, value in below.items():
        name = f"{prefix}.{key}" if prefix else key
        if key not in node:
            node[key] = copy.deepcopy(value)
            supplied.add(name)
        elif isinstance(node[key], dict) and isinstance(value, dict):
            _merge_below(node[key], value, name, supplied)


def _supplied_by(key, supplied):
    """Whether the dotted ``key`` is, or lies in a table, the profile supplied."""
    return any(key == s or key.startswith(s + ".") for s in supplied)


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
                raise ScenarioError(
                    source,
                    f"{key} (override)",
                    f"no {name}[{index}] to override (the file has {count})",
                )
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
    if isinstance(value, (list, tuple)):  # a list-valued key (campaigns sweep them)
        return [_plain(v) for v in value]
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    return value


def _display(key, overridden):
    """``key``, or the override that set it (or a key inside it) marked ``(override)``."""
    for o in sorted(overridden):
        if o == key or o.startswith(key + ".") or o.startswith(key + "["):
            return f"{o} (override)"
    return key


def _build(raw, source, overridden, applied, profile=None, from_profile=frozenset()):
    """Validate the file's tables (merged with its profile's) with
    :class:`cosim.config.models.ScenarioFile`, then build the :class:`Scenario` the rest of the code
    reads. A failing key the profile supplied is named in the profile's file."""
    try:
        f = models.ScenarioFile.model_validate(raw)
    except ValidationError as exc:
        key, reason = first_error(exc, models.UNION_TAGS, models.UNKNOWN_KEY, models.FAULT_PARAMS)
        if profile is not None and _supplied_by(key, from_profile):
            raise ScenarioError(profile.path, key, f"{reason} (the profile of {source})") from None
        raise ScenarioError(source, _display(key, overridden), reason) from None
    sc, c, ref = f.scenario, f.controller, f.reference
    controller = build_spec(c, source, f.timing.controller_rate_hz)
    if ref.fpa is None:
        steps = paper_fpa_series(sc.duration_s, base_deg=f.initial.fpa_deg)
    else:
        steps = [FpaStep(s.time_s, s.fpa_deg) for s in ref.fpa]
    tau = (
        None
        if ref.prefilter == "none"
        else (DEFAULT_PREFILTER_TAU_S if ref.prefilter_tau_s is None else ref.prefilter_tau_s)
    )
    reference = ReferenceSpec(
        fpa=tuple(steps),
        prefilter=ref.prefilter,
        prefilter_tau_s=tau,
        initial_fpa_deg=f.initial.fpa_deg,
    )
    faults = tuple(
        FaultSpec(**fault.model_dump(), index=i, source=source) for i, fault in enumerate(f.faults)
    )
    actuators = tuple(
        sorted((s, ActuatorOverride(**ov.model_dump())) for s, ov in f.actuators.items())
    )
    turbulence = (
        None
        if f.turbulence is None or f.turbulence.kind == "none"
        else TurbulenceSpec(**f.turbulence.model_dump())
    )
    noise = f.noise.model_dump()
    scale = noise.pop("scale")
    noise.update(
        {name: noise[name] * scale for name in MEASURED_SIGNALS + ("along_track_accel_mps2",)}
    )
    scenario = Scenario(
        source=source,
        name=sc.name,
        verifies=sc.verifies,
        duration_s=sc.duration_s,
        expect=sc.expect,
        expect_reason=sc.reason,
        airframe=sc.airframe,
        timing=Timing(**f.timing.model_dump()),
        initial=Initial(**f.initial.model_dump()),
        controller=controller,
        reference=reference,
        faults=faults,
        actuators=actuators,
        turbulence=turbulence,
        noise=NoiseSpec(**noise),
        thresholds=tuple(f.thresholds.items()),
        overrides=applied,
        engine_lag_s=f.engine.lag_s,
        profile=profile,
    )
    return scenario
