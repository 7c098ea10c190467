"""The campaign file's schema as typed models (pydantic v2), in the style of
:mod:`cosim.config.models`: frozen tables, unknown keys refused, rules as validators.

A parameter is a list of values or a range table; which one is chosen by the value's TOML type
(the tags ``<list>`` and ``<range>``, which pydantic puts in an error's location, are dropped from
the key a message names).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    Discriminator,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    Tag,
    WrapValidator,
    field_validator,
    model_validator,
)

from cosim.config.models import Flag, Integer, Number, Table, Text, fail

SAMPLERS = ("grid", "random", "lhs", "sobol")
#: The union tags of a parameter (dropped from the dotted key of an error).
UNION_TAGS = frozenset({"<list>", "<range>"})


def _scalars(values, handler):
    """A parameter's listed values: numbers, strings, booleans or lists of numbers (the values of
    a list-valued key such as ``controller.allocation_weights``), at least one, none repeated."""
    if isinstance(values, list):
        if not values:
            fail("empty list of values")
        for v in values:
            if isinstance(v, list) and v and all(_is_number(x) for x in v):
                continue
            if isinstance(v, (dict, list)) or not isinstance(v, (int, float, str, bool)):
                fail(f"{v!r}: values must be numbers, strings, booleans or lists of numbers")
        if len({repr(v) for v in values}) != len(values):
            fail("repeated values")
    return handler(values)


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


Values = Annotated[
    list[Union[StrictBool, StrictInt, StrictFloat, StrictStr, list[Union[StrictInt, StrictFloat]]]],
    WrapValidator(_scalars),
]


class RangeTable(Table):
    """``{ min, max[, num][, integer] }``: a grid's evenly spaced points, or a sampler's
    interval."""

    min: Number
    max: Number
    num: Integer | None = Field(
        None, ge=1, description="grid only: the number of points, ends included"
    )
    integer: Flag = False

    @model_validator(mode="after")
    def _ordered(self):
        if self.min > self.max:
            fail(f"min {self.min} > max {self.max}")
        if self.integer and (self.min != int(self.min) or self.max != int(self.max)):
            fail("integer = true needs whole-number min and max")
        return self


def _parameter_tag(value):
    if isinstance(value, list):
        return "<list>"
    if isinstance(value, dict):
        return "<range>"
    return None


Parameter = Annotated[
    Union[Annotated[Values, Tag("<list>")], Annotated[RangeTable, Tag("<range>")]],
    Discriminator(
        _parameter_tag,
        custom_error_type="cosim",
        custom_error_message="{reason}",
        custom_error_context={"reason": "must be a list of values or a table {min, max[, num]}"},
    ),
]


class SamplerTable(Table):
    """``[sampler]``: a grid (every combination) or a seeded sample of ``n`` points."""

    kind: Literal["grid", "random", "lhs", "sobol"] = "grid"
    n: Integer | None = Field(None, ge=1, description="samplers only: the number of runs")
    seed: Integer | None = Field(
        None, ge=0, description="samplers only: so the sample can be drawn again"
    )

    @model_validator(mode="after")
    def _sized(self):
        if self.kind == "grid":
            if self.n is not None or self.seed is not None:
                fail("a grid takes every combination of the values; n and seed are for samplers")
            return self
        if self.n is None:
            fail("required: the number of runs, an integer >= 1", "n")
        if self.seed is None:
            fail("required: an integer >= 0, so the sample can be drawn again", "seed")
        if self.kind == "sobol" and self.n & (self.n - 1):
            fail(
                f"{self.n} is not a power of 2; a Sobol sample keeps its balance only at 2^m "
                "points",
                "n",
            )
        return self


class ReportTable(Table):
    """``[report]``: the parameters on the envelope figures' axes and the metric they show."""

    x: Text | None = None
    y: Text | None = None
    metric: Text = "fpa_max_dev_from_nominal_deg"


class CampaignFile(Table):
    """A campaign file. ``scenario`` is checked against the folder given as validation context."""

    scenario: Text = Field(description="the base scenario file, relative to the campaign file")
    name: Text | None = None
    description: Text = ""
    keep_time_series: Flag = False
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="scenario keys fixed for every run"
    )
    sampler: SamplerTable = Field(default_factory=SamplerTable)
    parameters: dict[str, Parameter] = Field(min_length=1, description="scenario keys to vary")
    report: ReportTable = Field(default_factory=ReportTable)

    @field_validator("scenario")
    @classmethod
    def _exists(cls, scenario, info):
        if not scenario:
            fail("required: the base scenario file, relative to the campaign file")
        folder = (info.context or {}).get("folder")
        if folder is not None and not (Path(folder) / scenario).resolve().is_file():
            fail(f"base scenario {(Path(folder) / scenario).resolve()} does not exist")
        return scenario

    @model_validator(mode="after")
    def _ranges_fit_the_sampler(self):
        grid = self.sampler.kind == "grid"
        for key, spec in self.parameters.items():
            if not isinstance(spec, RangeTable):
                continue
            if grid and spec.num is None:
                fail(
                    "required for a grid range: the number of points, an integer >= 1",
                    "parameters",
                    key,
                    "num",
                )
            if grid and spec.num > 1 and spec.min == spec.max:
                fail("min == max with num > 1 would repeat one value", "parameters", key)
            if not grid and spec.num is not None:
                fail(
                    f"num is for a grid; the {self.sampler.kind} sampler draws n points in [min, "
                    "max]",
                    "parameters",
                    key,
                    "num",
                )
        for axis in ("x", "y"):
            value = getattr(self.report, axis)
            if value is not None and value not in self.parameters:
                fail(f"{value!r} is not one of the parameters", "report", axis)
        return self


#: What is said of a key a table does not know.
UNKNOWN_KEY = {
    "": "unknown key (expected one of description, keep_time_series, name, overrides, "
    "parameters, report, sampler, scenario)",
    "sampler": "unknown key (expected kind, n, seed)",
    "report": "unknown key (expected x, y, metric)",
}
#: What is said of a required key that is missing (or an empty table).
REQUIRED = {
    "scenario": "required: the base scenario file, relative to the campaign file",
    "parameters": "required: at least one scenario key to vary",
}
