"""Campaign files: parse (validated by cosim.config.campaign_models), validate up front, and expand
into runs (a grid or a seeded sample).

A campaign file (TOML) names a base scenario and the scenario keys to vary::

    name = "runaway_envelope"
    scenario = "../scenarios/stabilizer_runaway.toml"   # relative to this file
    keep_time_series = false                            # keep each run's time series on disk

    [overrides]                                         # applied to every run
    duration_s = 20.0

    [parameters]                                        # scenario keys, as `cosim run` overrides
    them "faults[0].rate_deg_s" = [0.5, 1.0, 2.0, 4.0]       # a list of values "faults[0].start_s"
    = { min = 2.0, max = 8.0, num = 4 }   # grid: evenly spaced, ends included

    [sampler]                                           # optional; default kind = "grid"
    kind = "sobol"                                      # "grid" | "random" | "lhs" | "sobol"
    n = 64
    seed = 7

    [report]
    x = "faults[0].start_s"
    y = "faults[0].rate_deg_s"
    metric = "fpa_max_dev_from_nominal_deg"

With a sampler, a parameter is either a list (each sample picks one of the values, equally likely)
or ``{ min, max }`` (uniform on the interval; ``integer = true`` for whole numbers such as seeds).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from cosim import __version__
from cosim.config.campaign_models import (
    REQUIRED,
    UNION_TAGS,
    UNKNOWN_KEY,
    CampaignFile,
    RangeTable,
)  # noqa: F401
from cosim.config.schema import first_error
from cosim.infra.errors import ScenarioError
from cosim.infra.files import read_toml
from cosim.infra.provenance import hash_object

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
        if self.values and any(isinstance(v, list) for v in self.values):
            return tuple(self.values)  # list-valued: every value is a corner
        if self.values:
            numeric = [
                v for v in self.values if isinstance(v, (int, float)) and not isinstance(v, bool)
            ]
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
        Hash of what every run shares besides its varied values (the base scenario's parsed TOML,
        the fixed overrides, the cosim version). Completed runs are reused on a rerun only when it
        matches.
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
        return {
            "source": str(self.source),
            "name": self.name,
            "description": self.description,
            "scenario": str(self.scenario_path),
            "overrides": self.overrides,
            "parameters": {
                p.key: (
                    {"values": list(p.values)}
                    if p.values
                    else {"min": p.low, "max": p.high, "integer": p.integer}
                )
                for p in self.parameters
            },
            "sampler": {"kind": self.sampler, "n": self.n, "seed": self.seed},
            "keep_time_series": self.keep_time_series,
            "report": self.report,
            "campaign_hash": self.campaign_hash,
            "runs": len(self.runs),
        }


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
        Extra fixed scenario overrides applied on top of the file's ``[overrides]`` (used by tests
        to shorten runs).
    validate : bool
        Load the base scenario with the overrides at the corners of the parameter space and at every
        run's point, so a bad key or an out-of-range value is refused before anything runs.

    Raises
    ------
    ScenarioError
        Naming the campaign file, the key (``parameters."faults[0].rate_deg_s"`` etc.) and the
        reason.
    """
    source = Path(path)
    data = read_toml(source, ScenarioError, missing="campaign file not found")
    try:
        f = CampaignFile.model_validate(data, context={"folder": source.parent})
    except ValidationError as exc:
        raise ScenarioError(
            source, *first_error(exc, UNION_TAGS, UNKNOWN_KEY, required=REQUIRED)
        ) from None
    scenario_path = (source.parent / f.scenario).resolve()
    fixed = {**_flatten_overrides(f.overrides), **dict(overrides or {})}
    sampler, n, seed = f.sampler.kind, f.sampler.n, f.sampler.seed
    parameters = tuple(_parameter(source, key, spec) for key, spec in f.parameters.items())
    for p in parameters:
        if p.key in fixed:
            raise ScenarioError(
                source,
                f'parameters."{p.key}"',
                "is also fixed in [overrides]; vary it or fix it, not both",
            )
    keys = [p.key for p in parameters]
    report = {
        "x": f.report.x or keys[0],
        "y": f.report.y or (keys[1] if len(keys) > 1 else None),
        "metric": f.report.metric,
    }
    runs = _expand(parameters, sampler, n, seed)
    if validate:
        _validate_points(source, scenario_path, fixed, parameters, runs)
    campaign_hash = _base_hash(source, scenario_path, fixed)
    return Campaign(
        source=source,
        name=source.stem if f.name is None else f.name,
        description=f.description,
        scenario_path=scenario_path,
        overrides=fixed,
        parameters=parameters,
        sampler=sampler,
        n=n,
        seed=seed,
        keep_time_series=f.keep_time_series,
        report=report,
        campaign_hash=campaign_hash,
        runs=runs,
    )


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


def _parameter(source, key, spec):
    """A validated parameter table as a :class:`Parameter`; a grid range becomes its points."""
    if not isinstance(spec, RangeTable):
        return Parameter(key, values=tuple(spec))
    low, high, integer = spec.min, spec.max, spec.integer
    if spec.num is None:
        return Parameter(key, low=float(low), high=float(high), integer=integer)
    points = np.linspace(low, high, spec.num)
    # 12 significant digits: 0.3 rather than linspace's 0.30000000000000004 in names and hashes.
    values = (
        tuple(dict.fromkeys(int(round(v)) for v in points))
        if integer
        else tuple(float(f"{v:.12g}") for v in points)
    )
    if len(values) != spec.num:
        raise ScenarioError(
            source,
            f'parameters."{key}"',
            f"num = {spec.num} integer points do not fit between {low} and {high}",
        )
    return Parameter(key, values=values, integer=integer)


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
            if not key:  # the base scenario file itself (unreadable, not TOML)
                raise ScenarioError(
                    source, "scenario", f"base scenario {exc.source}: {exc.reason}"
                ) from None
            if key in trial:
                raise ScenarioError(
                    source, f'parameters."{key}"', f"value {trial[key]!r}: {exc.reason}"
                ) from None
            if key in fixed:
                raise ScenarioError(
                    source, f'overrides."{key}"', f"{fixed[key]!r}: {exc.reason}"
                ) from None
            raise ScenarioError(
                source, "parameters", f"at {trial}: {exc.key}: {exc.reason}"
            ) from None


def _base_hash(source, scenario_path, fixed):
    """What every run shares: the base scenario's content as parsed TOML (comments and layout do not
    count), the fixed overrides and the cosim version."""
    try:
        raw = read_toml(scenario_path, ScenarioError)
    except ScenarioError as exc:
        raise ScenarioError(
            source, "scenario", f"base scenario {exc.source}: {exc.reason}"
        ) from None
    return hash_object(
        {
            "scenario": raw,
            "overrides": {k: _plain(v) for k, v in fixed.items()},
            "cosim": __version__,
        }
    )


def _expand(parameters, sampler, n, seed):
    """All runs of the campaign, with their ids; duplicate points (possible with integer or listed
    parameters under a sampler) are kept once."""
    if sampler == "grid":
        points = [
            dict(zip((p.key for p in parameters), combo))
            for combo in itertools.product(*(p.values for p in parameters))
        ]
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
    engine = (
        qmc.LatinHypercube(d, rng=seed)
        if sampler == "lhs"
        else qmc.Sobol(d, scramble=True, rng=seed)
    )
    return engine.random(n)


def _plain(value):
    """numpy scalars -> Python scalars, so hashes and parquet columns do not depend on the type."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
