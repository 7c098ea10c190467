"""The ``[controller]`` table: one model per controller kind, chosen by ``kind``.

``kind`` defaults to ``"ism_uio"`` (the paper's law), so every scenario written before the other
kinds existed flies unchanged. The kinds' files (a state-space system, a Python class, an FMU) are
read and checked by the loader (:mod:`cosim.config.controller_specs`), which knows the scenario's
folder; what one table can check alone is checked here.
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from cosim import PROJECT_ROOT
from cosim.config.fields import Flag, Number, Table, Text, bounded, fail
from cosim.config.names import COMMAND_NAMES, MEASURED_SIGNALS, SIGNAL_NAMES  # noqa: F401
from cosim.infra.errors import ScenarioError
from cosim.infra.files import read_json

CONTROLLER_KINDS = ("ism_uio", "statespace", "python", "fmu")

# The paper's worked example (seed paper, Section 4.1): "the modulation gain is chosen as rho = 2".
PAPER_RHO = 2.0
# The paper smooths with delta = 0.01 (Section 4.1). With 120 Hz sampling, JSBSim's one-frame input
# delay and the airframe's actuator lags and rate limits, the smoothed sigma loop needs a wider
# boundary layer. The default is the shared flight configuration's 0.25, chosen from the recorded
# sweep campaigns/config_study*.toml by criteria stated before it was read (scenarios/README.md).
DEFAULT_DELTA = 0.25

Signal = Literal[SIGNAL_NAMES]
Command = Literal[COMMAND_NAMES]
Convention = Literal["deviation", "absolute"]
#: A matrix as TOML writes it: rows of numbers.
Matrix = list[list[Number]]


class _InputFilter(Table):
    """What every kind shares: the harness's first-order low-pass on the measured signals the
    controller reads (cosim/sim/loop.py ``_input_filter``), after the sensor noise."""

    input_filter_hz: bounded("controller.input_filter_hz") | None = Field(
        None,
        description="cutoff (Hz) of a first-order low-pass on the measured signals the controller "
        "reads, "
        "after the sensor noise; at most controller_rate_hz / 2; absent: no filter",
    )
    input_filter_signals: list[Literal[MEASURED_SIGNALS]] | None = Field(
        None,
        min_length=1,
        description="the measured signals the filter acts on (default: every one the "
        "controller reads); each must be one it reads",
    )

    airspeed: Literal["air_data", "complementary"] | None = Field(
        None,
        description="the airspeed the controller reads as vtas_mps: the air data (default) or a "
        "complementary filter of air data (low frequency) and inertial acceleration (high)",
    )
    airspeed_filter_tau_s: bounded("controller.airspeed_filter_tau_s") | None = Field(
        None, description="time constant of the complementary airspeed filter (default 10 s)"
    )

    @model_validator(mode="after")
    def _airspeed(self):
        if self.airspeed_filter_tau_s is not None and self.airspeed != "complementary":
            fail(
                'needs airspeed = "complementary" (the filter it is the time constant of)',
                "airspeed_filter_tau_s",
            )
        return self

    @model_validator(mode="after")
    def _filter_signals(self):
        names = self.input_filter_signals
        if names is not None:
            if self.input_filter_hz is None:
                fail(
                    "needs input_filter_hz (the cutoff of the filter it selects signals for)",
                    "input_filter_signals",
                )
            if len(set(names)) != len(names):
                fail("names a signal twice", "input_filter_signals")
        return self


class IsmUioTable(_InputFilter):
    """``kind = "ism_uio"``: the paper's law, its gains and smoothing."""

    kind: Literal["ism_uio"] = "ism_uio"
    gains: Literal["paper", "synthesized", "lqr"] | None = Field(
        None,
        description="default 'paper'; 'lqr': F from the paper's (42) with its Q and R; "
        "not with artifact",
    )
    rho: bounded("controller.rho") = PAPER_RHO
    delta: bounded("controller.delta") = DEFAULT_DELTA
    adaptive_rho: Flag = False
    artifact: Text | None = Field(None, description="a design artifact (JSON) from `cosim design`")
    allocation_weights: list[bounded("controller.allocation_weights")] | None = Field(
        None,
        min_length=2,
        max_length=2,
        description="[w_elevator, w_stabilizer]: the fixed allocation on the input-weighted B (u = "
        "W^1/2 u~)",
    )
    gain_bound: bounded("controller.gain_bound") | None = Field(
        None,
        description="bound on the spectral norm ||F||_2 of the synthesized state-feedback gain "
        "(design "
        "coordinates, rad of virtual control per unit of design state); gains = 'synthesized' only",
    )

    gamma_slack: bounded("controller.gamma_slack") | None = Field(
        None,
        description="synthesized gains: the multiple of the smallest feasible gamma_2 the "
        "synthesis is solved at (default 1.05)",
    )
    airspeed_gain_bound: bounded("controller.airspeed_gain_bound") | None = Field(
        None,
        description="synthesized gains: bound on the airspeed feed-through |(F + GCA) H e_V| (rad "
        "of virtual control per m/s), an LMI of the synthesis",
    )
    autothrottle: Literal["paper", "matched"] | None = Field(
        None,
        description="the speed loop's PI: the paper's Kp 0.6, Ki 0.9 (default) or designed for "
        "the engine lag flown ([engine] lag_s)",
    )
    allocation: Literal["fixed", "split"] | None = Field(
        None,
        description="the paper's fixed allocation (default) or the frequency split: the "
        "stabilizer takes the slow part of its command, the elevator the fast part",
    )
    allocation_split_tau_s: bounded("controller.allocation_split_tau_s") | None = Field(
        None, description="time constant of the frequency split (default 10 s)"
    )
    rho_authority: bounded("controller.rho_authority") | None = Field(
        None,
        description="rho as this fraction of the largest rho whose sliding term stays within every "
        "surface's travel from trim; with adaptive_rho, the cap of the adaptive gain",
    )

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
        if self.artifact is not None and self.allocation_weights is not None:
            fail(
                "give the weights to `cosim design --allocation-weights`; the artifact carries "
                "them",
                "allocation_weights",
            )
        if self.artifact is not None and self.gain_bound is not None:
            fail(
                "give the bound to `cosim design --gain-bound`; the artifact carries its gains",
                "gain_bound",
            )
        if self.gain_bound is not None and (self.gains or "paper") == "paper":
            # cosim.design.pipeline.GAIN_BOUND_REFUSAL says the same (the design layer sits above
            # this one).
            fail(
                'needs gains = "synthesized": the bound is a constraint of the LMI synthesis, and '
                "the "
                "paper's printed F is not synthesized",
                "gain_bound",
            )
        weighted = self.allocation_weights is not None and list(self.allocation_weights) != [
            1.0,
            1.0,
        ]
        if weighted and (self.gains or "paper") == "paper":
            # cosim.design.weights.PAPER_REFUSAL says the same (the design layer sits above this
            # one).
            fail(
                'needs gains = "synthesized": the paper\'s printed F was designed for the '
                "unweighted "
                "allocation (W = I) and is not a design for a weighted one",
                "allocation_weights",
            )
        synth_only = ("gamma_slack", "airspeed_gain_bound")
        for key in synth_only:
            if getattr(self, key) is not None and (self.gains or "paper") != "synthesized":
                fail('needs gains = "synthesized": it is an option of the LMI synthesis', key)
        if self.allocation_split_tau_s is not None and self.allocation != "split":
            fail('needs allocation = "split"', "allocation_split_tau_s")
        for key in (*synth_only, "autothrottle", "allocation"):
            if getattr(self, key) is not None and self.artifact is not None:
                fail("give it to `cosim design`; the artifact carries its design", key)
        if self.rho_authority is not None and "rho" in self.model_fields_set:
            fail("give rho or rho_authority (which sizes rho), not both", "rho_authority")
        if self.adaptive_rho and "rho" in self.model_fields_set:
            fail("not used with adaptive_rho = true (the gain comes from (47), (50))", "rho")
        return self


class _External(_InputFilter):
    """What the kinds other than the paper's law share."""

    signals: Convention = Field(
        "deviation", description="inputs and commands as deviations from trim, or absolute"
    )


class StateSpaceTable(_External):
    """``kind = "statespace"``: a linear system, inline matrices, a file or a Python function."""

    kind: Literal["statespace"]
    inputs: list[Signal] | None = Field(
        None, description="signal names, in the order of B's columns"
    )
    outputs: list[Command] | None = Field(
        None, description="command names, in the order of C's rows"
    )
    system: Text | None = Field(
        None,
        description="'file.toml', 'file.npz' (relative to the scenario) "
        "or 'module:function' returning a control system",
    )
    time: Literal["continuous", "discrete"] | None = Field(None, description="default 'continuous'")
    dt_s: Number | None = Field(
        None, gt=0.0, description="sampling period of a discrete system given inline"
    )
    A: Matrix | None = None
    B: Matrix | None = None
    C: Matrix | None = None
    D: Matrix | None = None
    x0: list[Number] | None = Field(None, description="initial state (default zero)")

    @model_validator(mode="after")
    def _one_source(self):
        inline = [k for k in "ABCD" if getattr(self, k) is not None]
        if self.system is not None and inline:
            fail("give either system or the matrices, not both", inline[0])
        if self.system is None:
            if self.D is None:
                fail("give system, or at least D (and A, B, C for a dynamic controller)", "D")
            for key in ("inputs", "outputs"):
                if getattr(self, key) is None:
                    fail("required with inline matrices: the signal names, in order", key)
            if self.dt_s is not None and self.time != "discrete":
                fail("only for time = 'discrete'", "dt_s")
        elif self.dt_s is not None:
            fail("a system file or function carries its own dt", "dt_s")
        for key in ("inputs", "outputs"):
            names = getattr(self, key)
            if names is not None and len(set(names)) != len(names):
                fail("names a signal twice", key)
        if self.outputs is not None and sorted(self.outputs) != sorted(COMMAND_NAMES):
            fail(f"must name each command once: {', '.join(COMMAND_NAMES)}", "outputs")
        return self


class PythonTable(_External):
    """``kind = "python"``: a class implementing the Controller protocol."""

    kind: Literal["python"]
    class_: Text = Field(
        alias="class", description="'module:Class' (the scenario's folder is on the path)"
    )
    options: dict[str, Any] = Field(
        default_factory=dict, description="keyword arguments of the constructor"
    )

    model_config = Table.model_config | {"populate_by_name": True}

    @field_validator("options")
    @classmethod
    def _recordable(cls, options):
        # The options are recorded in the run's manifest.json: a TOML date or time has no JSON
        # form, so it is refused here, before the class is constructed or anything flies.
        for path, value in _leaves(options):
            if isinstance(value, (datetime.date, datetime.time)):
                fail(
                    f"is a TOML {type(value).__name__} ({value}); options are recorded in the "
                    "run's manifest.json, which has no date or time type: give it as a string",
                    *path,
                )
        return options


def _leaves(value, path=()):
    """``(key path, value)`` of every leaf of nested tables and arrays (TOML's values)."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, path + (str(key),))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _leaves(item, path + (str(i),))
    else:
        yield path, value


class FmuTable(_External):
    """``kind = "fmu"``: an FMI 2.0 or 3.0 co-simulation FMU, stepped once per controller period."""

    kind: Literal["fmu"]
    fmu: Text = Field(description="the .fmu file, relative to the scenario")
    inputs: dict[str, Signal | list[Signal]] = Field(
        description="FMU input variable = a signal, or a list for an array"
    )
    outputs: dict[Command, Text] = Field(
        description="command = FMU output variable, 'name' or 'name[i]' (0-based)"
    )
    parameters: dict[str, Any] = Field(
        default_factory=dict, description="FMU parameters by name; arrays as nested lists"
    )

    @model_validator(mode="after")
    def _all_commands(self):
        if not self.inputs:
            fail("map at least one FMU input variable to a signal", "inputs")
        missing = [c for c in COMMAND_NAMES if c not in self.outputs]
        if missing:
            fail(f"map every command to an FMU output; missing: {', '.join(missing)}", "outputs")
        return self


def _kind(value):
    if isinstance(value, dict):
        kind = value.get("kind", "ism_uio")
        return kind if kind in CONTROLLER_KINDS else None
    return getattr(value, "kind", None)


#: The ``[controller]`` table, chosen by its ``kind`` (default "ism_uio").
ControllerTable = Annotated[
    Union[
        Annotated[IsmUioTable, Tag("ism_uio")],
        Annotated[StateSpaceTable, Tag("statespace")],
        Annotated[PythonTable, Tag("python")],
        Annotated[FmuTable, Tag("fmu")],
    ],
    Discriminator(
        _kind,
        custom_error_type="union_kind",
        custom_error_message=f"kind must be one of {', '.join(CONTROLLER_KINDS)}",
        custom_error_context={"expected": ", ".join(CONTROLLER_KINDS)},
    ),
]


#: What IsmUioController.from_design reads from an artifact: matrices, and the autothrottle gains.
_ARTIFACT_MATRICES = ("A", "C", "A0", "L", "H", "F", "G", "L_r", "B2")


def check_artifact(path):
    """The design artifact must be a readable JSON object with the matrices the controller reads."""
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
    if not (
        isinstance(gains, dict)
        and all(isinstance(gains.get(k), (int, float)) for k in ("Kp", "Ki"))
    ):
        fail(f"design artifact {path}: no autothrottle Kp and Ki")
