"""The contract of a controller block, as the loop flies it.

Parameters are immutable; what a flight changes lives in a context the controller makes for it
(Drake's "only the Context is modified"), so one controller flies the airframe, its fault-free twin
and the linear twin one after the other. ``runtime_checkable``: ``isinstance(obj, Controller)``
says that every member is there (tests/test_protocols.py checks every kind's signatures too).

A controller reads named signals (:data:`SIGNAL_NAMES`) and returns the three commands
(:data:`COMMAND_NAMES`), in its own convention: deviations from trim or absolute values, as the
scenario's ``controller.signals`` says (:mod:`cosim.controllers.signals` converts). Its named
diagnostics are recorded per tick as ``ctrl.<name>``.

The paper's law implements the same contract and, besides, :class:`ZeroCopyController`: the loop
lays its recording row around the law's result vector, so the commands and the diagnostics are
recorded without a copy (the loop's fast path).
"""

from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from cosim.config.names import (  # noqa: F401  (the contract's names, defined once there)
    COMMAND_NAMES,
    MEASURED_SIGNALS,
    SIGNAL_NAMES,
)


@runtime_checkable
class ControllerContext(Protocol):
    """One flight's state."""

    def step(self, t_s: float, inputs: Sequence[float]) -> Sequence[float]:
        """Inputs at ``t_s`` (``input_names`` order) -> ``[3 commands, *diagnostics]``.

        The commands are held over ``[t_s, t_s + 1/rate_hz)``; the state advances to
        ``t_s + 1/rate_hz``. A failure of the controller raises
        :class:`cosim.infra.errors.ControllerFailure` (the run ends as "failed", data kept).
        """

    def close(self) -> None:
        """Release what the flight holds (an FMU instance); called once, whatever happened."""


@runtime_checkable
class Controller(Protocol):
    """A sampled controller: from tick 0's inputs a context, then one step per controller tick."""

    #: Sampling rate (Hz): the scenario's ``timing.controller_rate_hz``.
    rate_hz: int
    #: The signals it reads each tick (of :data:`SIGNAL_NAMES`), in the order ``step`` takes them.
    input_names: Sequence[str]
    #: Recorded per tick as ``ctrl.<name>``, after the commands in the step's result.
    diagnostic_names: Sequence[str]

    def new_context(self, inputs0: Sequence[float]) -> ControllerContext:
        """A fresh flight, its state at t = 0 set from tick 0's inputs (``input_names`` order)."""


@runtime_checkable
class ZeroCopyController(Controller, Protocol):
    """The loop's fast path (the paper's law): the loop owns the result vector.

    The result vector a step fills is laid out as ``lead`` entries the loop does not record, then
    the groups of :attr:`record_groups` in order, the first being the commands (``ctrl``, the
    loop's COMMAND_COLUMNS).
    """

    @property
    def lead(self) -> int:
        """Entries of the result before the recorded groups."""

    @property
    def record_groups(self) -> Sequence[tuple]:
        """``(prefix, names, internal)`` per group laid over ``result[lead:]``."""

    @property
    def result_size(self) -> int:
        """Entries of the result vector a step fills."""

    @property
    def recorded_attributes(self) -> Sequence[str]:
        """Context attributes the loop records per tick as ``ctrl.<name>`` (after each step)."""

    @property
    def derived_ctrl_names(self) -> Sequence[str]:
        """The ``ctrl.*`` columns :meth:`table_columns` derives, in table order."""

    def flight_context(self, inputs0: Sequence[float], result: np.ndarray = None):
        """A fresh flight whose steps fill ``result`` (a view of the loop's recording row)."""

    def stepper(self, context) -> Callable[..., Sequence[float]]:
        """``step(*inputs) -> commands`` (absolute), advancing ``context`` in place."""

    def table_columns(self, context, column: Callable, trim) -> tuple:
        """Columns derived after the flight: ``(with_ctrl, trailing)`` dicts of name -> array,
        ``column(name)`` giving a recorded column (internal ones too) over the flight's rows."""
