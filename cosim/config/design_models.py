"""The design-model file's schema (aircraft/<name>/design_model.toml) as typed models, in the style
of :mod:`cosim.config.models`: every table and key named, matrices rectangular, non-empty and
finite.

The shapes that depend on one another (A_p square, B_p's rows, Q n x n, ...) and the weights'
definiteness are checked by :func:`cosim.design.model.load_design_model`, which knows the
dimensions.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import Field, WithJsonSchema, WrapValidator

from cosim.config.models import Integer, Number, Table, Text, fail


def _rectangular(value, handler):
    """A matrix: a list of equally long rows of finite numbers (a single list is one row)."""
    rows = (
        value
        if isinstance(value, list) and value and all(isinstance(r, list) for r in value)
        else [value]
    )
    if not all(
        isinstance(r, list)
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in r)
        for r in rows
    ):
        fail("must be a list of rows of numbers")
    if not rows[0] or len({len(r) for r in rows}) != 1:
        fail(f"must be a non-empty matrix, got rows of lengths {[len(r) for r in rows]}")
    if not all(math.isfinite(x) for r in rows for x in r):
        fail("contains a non-finite number")
    return handler(value)


_MATRIX_SCHEMA = {
    "type": "array",
    "items": {"anyOf": [{"type": "number"}, {"type": "array", "items": {"type": "number"}}]},
}
#: A matrix (list of rows) or a vector (one row), as the file writes it.
Matrix = Annotated[Any, WrapValidator(_rectangular), WithJsonSchema(_MATRIX_SCHEMA)]
Names = list[Text]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)]


class PlantTable(Table):
    """``[plant]``: the linear airframe, x_p = [q, V_tas, alpha, theta]."""

    state_names: Names
    input_names: Names
    A_p: Matrix
    B_p: Matrix
    C_p: Matrix
    surface_inputs: Names
    engine_input: Text


class AutothrottleTable(Table):
    """``[autothrottle]``: delta_epr = Kp (r1 - C1 x_p) + Ki x_r."""

    Kp: Number
    Ki: Number
    C_1: Matrix


class AugmentedTable(Table):
    """``[augmented]``: the plant (62) with the autothrottle's integrator."""

    state_names: Names
    output_names: Names
    C_c: Matrix
    l: Integer = Field(description="number of sliding channels, 1 <= l < number of surfaces")


class DamageTable(Table):
    A_delta: Matrix


class ObserverTable(Table):
    E: Matrix
    x0_obs: Matrix


class LqrTable(Table):
    Q: Matrix
    R: Matrix


class IsmTable(Table):
    rho: Positive
    delta: Positive


class DesignModelFile(Table):
    """A design-model file. ``printed`` holds the paper's figures, compared against, never used."""

    operating_point: dict[str, Number]
    plant: PlantTable
    autothrottle: AutothrottleTable
    augmented: AugmentedTable
    damage: DamageTable
    observer: ObserverTable
    lqr: LqrTable
    ism: IsmTable
    printed: dict[str, Any] = Field(default_factory=dict)
