"""Campaign files: parse, validate up front, and expand into runs (a grid or a seeded sample).

A campaign file (TOML) names a base scenario and the scenario keys to vary::

    name = "runaway_envelope"
    scenario = "../scenarios/stabilizer_runaway.toml"   # relative to this file
    keep_time_series = false                            # keep each run's time series on disk

    [overrides]                                         # applied to every run
    duration_s = 20.0

    [parameters]                                        # scenario keys, as `cosim run` overrides them
    "faults[0].rate_deg_s" = [0.5, 1.0, 2.0, 4.0]       # a list of values
    "faults[0].start_s" = { min = 2.0, max = 8.0, num = 4 }   # grid: evenly spaced, ends included

    [sampler]                                           # optional; default kind = "grid"
    kind = "sobol"                                      # "grid" | "random" | "lhs" | "sobol"
    n = 64
    seed = 7

    [report]
    x = "faults[0].start_s"
    y = "faults[0].rate_deg_s"
    metric = "fpa_max_dev_from_nominal_deg"

With a sampler, a parameter is either a list (each sample picks one of the values, equally likely) or
``{ min, max }`` (uniform on the interval; ``integer = true`` for whole numbers such as seeds).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim import __version__
from cosim.infra.errors import ScenarioError, read_toml
from cosim.infra.provenance import hash_object

SAMPLERS = ("grid", "random", "lhs", "sobol")
_TOP_KEYS = {"name", "description", "scenario", "keep_time_series", "overrides", "parameters",
             "sampler", "report"}
_RUN_ID_CHARS = 16


@dataclass(frozen=True)
class Parameter:
    """One varied scenario key.

    ``values`` holds the explicit values (a list in the file, or the grid points of a range);
    ``low``/``high`` hold a sampler's interval (``values`` is then empty).
    """

    key: str
    values: tuple = ()
    low: float | None = None
    high: float | None = None
    integer: bool = False

    def corners(self):
        """The extreme values: used to validate the key and its range before anything runs."""
        if self.values:
            numeric = [v for v in self.values if isinstance(v, (int, float)) and not isinstance(v, bool)]
            if len(numeric) == len(self.values):
                return tuple(dict.fromkeys((min(numeric), max(numeric))))
            return tuple(dict.fromkeys(self.values))
        return tuple(dict.fromkeys((self._cast(self.low), self._cast(self.high))))

    def from_unit(self, u):
        """Map a sample ``u`` in [0, 1) to a value of this parameter."""
        if self.values:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.integer:
            span = int(self.high) - int(self.low) + 1
            return int(self.low) + min(int(u * span), span - 1)
        return float(self.low + u * (self.high - self.low))

    def _cast(self, value):
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Run:
    """One run of a campaign: the varied values, and the id derived from them."""

    run_id: str
    values: dict


@dataclass(frozen=True)
class Campaign:
    """A parsed, validated campaign.

    Attributes
    ----------
    source : Path
        The campaign file.
    scenario_path : Path
        The base scenario (absolute).
    overrides : dict
        Fixed overrides applied to every run (dotted scenario keys).
    parameters : tuple of Parameter
        The varied keys, in file order.
    sampler, n, seed : str, int or None, int or None
        How points are chosen; ``n`` and ``seed`` are None for a grid.
    keep_time_series : bool
        Keep each run's time series in its run folder.
    report : dict
        ``x``, ``y`` (parameter keys or None) and ``metric`` for the envelope figures.
    campaign_hash : str
        Hash of what every run shares besides its varied values (the base scenario's parsed TOML, the
        fixed overrides, the cosim version). Completed runs are reused on a rerun only when it matches.
    runs : tuple of Run
        Every run, in a deterministic order (grid: the first parameter varies slowest).
    """

    source: Path
    name: str
    description: str
    scenario_path: Path
    overrides: dict
    parameters: tuple
    sampler: str
    n: int | None
    seed: int | None
    keep_time_series: bool
    report: dict
    campaign_hash: str
    runs: tuple

    @property
    def keys(self):
        return tuple(p.key for p in self.parameters)

    def as_dict(self):
        """JSON-ready description, for the campaign manifest."""
        return {"source": str(self.source), "name": self.name, "description": self.description,
                "scenario": str(self.scenario_path), "overrides": self.overrides,
                "parameters": {p.key: ({"values": list(p.values)} if p.values else
                                       {"min": p.low, "max": p.high, "integer": p.integer})
                               for p in self.parameters},
                "sampler": {"kind": self.sampler, "n": self.n, "seed": self.seed},
                "keep_time_series": self.keep_time_series, "report": self.report,
                "campaign_hash": self.campaign_hash, "runs": len(self.runs)}


def run_id(values):
    """Stable id of a run: a hash of its varied values (key -> value)."""
    return hash_object({k: _plain(v) for k, v in values.items()})[:_RUN_ID_CHARS]


def load_campaign(path, overrides=None, validate=True):
    """Read and validate a campaign file.

    Parameters
    ----------
    path : str or Path
        The campaign TOML file.
    overrides : dict, optional
        Extra fixed scenario overrides applied on top of the file's ``[overrides]`` (used by tests to
        shorten runs).
    validate : bool
        Load the base scenario with the overrides at the corners of the parameter space and at every
        run's point, so a bad key or an out-of-range value is refused before anything runs.

    Raises
    ------
    ScenarioError
        Naming the campaign file, the key (``parameters."faults[0].rate_deg_s"`` etc.) and the reason.
    """
    source = Path(path)
    data = read_toml(source, ScenarioError, missing="campaign file not found")

    def fail(key, reason):
        raise ScenarioError(source, key, reason)

    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        fail(unknown[0], f"unknown key (expected one of {', '.join(sorted(_TOP_KEYS))})")
    if not isinstance(data.get("scenario"), str) or not data["scenario"]:
        fail("scenario", "required: the base scenario file, relative to the campaign file")
    scenario_path = (source.parent / data["scenario"]).resolve()
    if not scenario_path.is_file():
        fail("scenario", f"base scenario {scenario_path} does not exist")
    name = data.get("name", source.stem)
    if not isinstance(name, str):
        fail("name", "must be a string")
    description = data.get("description", "")
    keep = data.get("keep_time_series", False)
    if not isinstance(keep, bool):
        fail("keep_time_series", "must be true or false")

    fixed = data.get("overrides", {})
    if not isinstance(fixed, dict):
        fail("overrides", "must be a table of scenario keys")
    fixed = {**_flatten_overrides(fixed), **dict(overrides or {})}

    sampler_table = data.get("sampler", {})
    if not isinstance(sampler_table, dict):
        fail("sampler", "must be a table with kind, n, seed")
    sampler, n, seed = _parse_sampler(sampler_table, fail)

    params_table = data.get("parameters")
    if not isinstance(params_table, dict) or not params_table:
        fail("parameters", "required: at least one scenario key to vary")
    parameters = tuple(_parse_parameter(key, spec, sampler, fail) for key, spec in params_table.items())
    for p in parameters:
        if p.key in fixed:
            fail(f'parameters."{p.key}"', "is also fixed in [overrides]; vary it or fix it, not both")

    report = _parse_report(data.get("report", {}), parameters, fail)

    runs = _expand(parameters, sampler, n, seed)
    if validate:
        _validate_points(source, scenario_path, fixed, parameters, runs)
    campaign_hash = _base_hash(source, scenario_path, fixed)
    return Campaign(source=source, name=name, description=str(description), scenario_path=scenario_path,
                    overrides=fixed, parameters=parameters, sampler=sampler, n=n, seed=seed,
                    keep_time_series=keep, report=report, campaign_hash=campaign_hash, runs=runs)


def _flatten_overrides(table, prefix=""):
    """``{"initial": {"mass_kg": 1}}`` and ``{"initial.mass_kg": 1}`` both give dotted keys."""
    flat = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten_overrides(value, dotted + "."))
        else:
            flat[dotted] = value
    return flat


def _parse_sampler(table, fail):
    unknown = sorted(set(table) - {"kind", "n", "seed"})
    if unknown:
        fail(f"sampler.{unknown[0]}", "unknown key (expected kind, n, seed)")
    kind = table.get("kind", "grid")
    if kind not in SAMPLERS:
        fail("sampler.kind", f"{kind!r} is not one of {', '.join(SAMPLERS)}")
    if kind == "grid":
        if "n" in table or "seed" in table:
            fail("sampler", "a grid takes every combination of the values; n and seed are for samplers")
        return kind, None, None
    n, seed = table.get("n"), table.get("seed")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        fail("sampler.n", "required: the number of runs, an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail("sampler.seed", "required: an integer >= 0, so the sample can be drawn again")
    if kind == "sobol" and n & (n - 1):
        fail("sampler.n", f"{n} is not a power of 2; a Sobol sample keeps its balance only at 2^m points")
    return kind, n, seed


def _parse_parameter(key, spec, sampler, fail):
    where = f'parameters."{key}"'
    if isinstance(spec, list):
        if not spec:
            fail(where, "empty list of values")
        if len({repr(_plain(v)) for v in spec}) != len(spec):
            fail(where, "repeated values")
        for v in spec:
            if not isinstance(v, (int, float, str, bool)):
                fail(where, f"{v!r}: values must be numbers, strings or booleans")
        return Parameter(key, values=tuple(spec))
    if not isinstance(spec, dict):
        fail(where, "must be a list of values or a table {min, max[, num]}")
    allowed = {"min", "max", "num", "integer"}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        fail(f"{where}.{unknown[0]}", "unknown key (expected min, max, num, integer)")
    low, high = spec.get("min"), spec.get("max")
    for name, value in (("min", low), ("max", high)):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            fail(f"{where}.{name}", "required: a finite number")
    if low > high:
        fail(where, f"min {low} > max {high}")
    integer = spec.get("integer", False)
    if not isinstance(integer, bool):
        fail(f"{where}.integer", "must be true or false")
    if integer and (low != int(low) or high != int(high)):
        fail(where, "integer = true needs whole-number min and max")
    if sampler == "grid":
        num = spec.get("num")
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            fail(f"{where}.num", "required for a grid range: the number of points, an integer >= 1")
        if num > 1 and low == high:
            fail(where, "min == max with num > 1 would repeat one value")
        points = np.linspace(low, high, num)
        # 12 significant digits: 0.3 rather than linspace's 0.30000000000000004 in names and hashes.
        values = (tuple(dict.fromkeys(int(round(v)) for v in points)) if integer
                  else tuple(float(f"{v:.12g}") for v in points))
        if len(values) != num:
            fail(where, f"num = {num} integer points do not fit between {low} and {high}")
        return Parameter(key, values=values, integer=integer)
    if "num" in spec:
        fail(f"{where}.num", f"num is for a grid; the {sampler} sampler draws n points in [min, max]")
    return Parameter(key, low=float(low), high=float(high), integer=integer)


def _parse_report(table, parameters, fail):
    if not isinstance(table, dict):
        fail("report", "must be a table with x, y, metric")
    unknown = sorted(set(table) - {"x", "y", "metric"})
    if unknown:
        fail(f"report.{unknown[0]}", "unknown key (expected x, y, metric)")
    keys = [p.key for p in parameters]
    x = table.get("x", keys[0])
    y = table.get("y", keys[1] if len(keys) > 1 else None)
    for name, value in (("x", x), ("y", y)):
        if value is not None and value not in keys:
            fail(f"report.{name}", f"{value!r} is not one of the parameters")
    metric = table.get("metric", "fpa_max_dev_from_nominal_deg")
    if not isinstance(metric, str):
        fail("report.metric", "must be a metric name")
    return {"x": x, "y": y, "metric": metric}


def _validate_points(source, scenario_path, fixed, parameters, runs):
    """Load the base scenario with the overrides at the corners of the space, then at every run.

    The corners first (every parameter at its low end, each parameter in turn at each of its
    extremes, all at their high ends), so a range that is bad at an end is named by that end even
    where no sample falls on it; then every run's point, so no run that would be refused is flown.
    A bad key or value is re-raised naming the campaign file and the parameter (or fixed override)
    the scenario's error names, else the point.
    """
    from cosim.config.scenario import load_scenario

    low = {p.key: p.corners()[0] for p in parameters}
    trials = [low] + [dict(low, **{p.key: c}) for p in parameters for c in p.corners()[1:]]
    trials.append({p.key: p.corners()[-1] for p in parameters})
    trials += [run.values for run in runs]
    for trial in trials:
        try:
            load_scenario(scenario_path, {**fixed, **trial})
        except ScenarioError as exc:
            key = exc.key.removesuffix(" (override)")
            if not key:       # the base scenario file itself (unreadable, not TOML)
                raise ScenarioError(source, "scenario", f"base scenario {exc.source}: {exc.reason}") from None
            if key in trial:
                raise ScenarioError(source, f'parameters."{key}"', f"value {trial[key]!r}: {exc.reason}") from None
            if key in fixed:
                raise ScenarioError(source, f'overrides."{key}"', f"{fixed[key]!r}: {exc.reason}") from None
            raise ScenarioError(source, "parameters", f"at {trial}: {exc.key}: {exc.reason}") from None


def _base_hash(source, scenario_path, fixed):
    """What every run shares: the base scenario's content as parsed TOML (comments and layout do not
    count), the fixed overrides and the cosim version."""
    try:
        raw = read_toml(scenario_path, ScenarioError)
    except ScenarioError as exc:
        raise ScenarioError(source, "scenario", f"base scenario {exc.source}: {exc.reason}") from None
    return hash_object({"scenario": raw, "overrides": {k: _plain(v) for k, v in fixed.items()},
                        "cosim": __version__})


def _expand(parameters, sampler, n, seed):
    """All runs of the campaign, with their ids; duplicate points (possible with integer or listed
    parameters under a sampler) are kept once."""
    if sampler == "grid":
        points = [dict(zip((p.key for p in parameters), combo))
                  for combo in itertools.product(*(p.values for p in parameters))]
    else:
        unit = _unit_sample(len(parameters), sampler, n, seed)
        points = [{p.key: p.from_unit(u[j]) for j, p in enumerate(parameters)} for u in unit]
    runs = {}
    for values in points:
        values = {k: _plain(v) for k, v in values.items()}
        runs.setdefault(run_id(values), values)
    return tuple(Run(rid, values) for rid, values in runs.items())


def _unit_sample(d, sampler, n, seed):
    """``n`` points in the unit cube [0, 1)^d, reproducible from ``seed``."""
    from scipy.stats import qmc

    if sampler == "random":
        return np.random.default_rng(seed).random((n, d))
    engine = qmc.LatinHypercube(d, rng=seed) if sampler == "lhs" else qmc.Sobol(d, scramble=True, rng=seed)
    return engine.random(n)


def _plain(value):
    """numpy scalars -> Python scalars, so hashes and parquet columns do not depend on the type."""
    if isinstance(value, np.generic):
        return value.item()
    return value
