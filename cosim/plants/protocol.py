"""The contract of a plant block, as the loop, the fault block and the runner use it.

:class:`Plant` is what ``cosim.sim.loop.fly`` flies and ``cosim.runs.runner`` builds a run from;
:class:`LockstepModel` is the open-loop model the loop drives with the airframe's positions.
Both are ``runtime_checkable`` protocols: ``isinstance(plant, Plant)`` says that every member is
there (Python checks presence, not signatures; tests/test_protocols.py checks the signatures of
the shipped plants too). Values crossing the contract are absolute, SI and radians; the signal
orders are :mod:`cosim.plants.interface`'s.
"""

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from cosim.plants.actuators import SurfaceLimits, TrimPoint


@runtime_checkable
class Plant(Protocol):
    """A fixed-step plant: trim, then (set_inputs, step, read_outputs)* inside a ``with`` block.

    A failure of the plant during a run (not a bug) is raised as
    :class:`cosim.infra.errors.PlantFailure`; a surface it does not have as
    :class:`cosim.infra.errors.UnknownSurfaceError`.
    """

    #: Frames per second; one :meth:`step` advances 1 / rate_hz seconds.
    rate_hz: int

    def __enter__(self): ...

    def __exit__(self, *exc): ...

    def trim(self, mass_kg=None, vtas_mps=None, altitude_m=None, fpa_rad=None) -> TrimPoint:
        """Trim at the flight condition (time back to 0) and return the trim point."""

    def set_inputs(self, u: Sequence[float]) -> None:
        """Absolute commands in COMMAND_NAMES order, acting from the next :meth:`step`."""

    def step(self) -> None:
        """Advance one frame."""

    def outputs(self, out: np.ndarray = None) -> np.ndarray:
        """Outputs in OUTPUT_NAMES order, into ``out`` when given."""

    def read_outputs(self, out: np.ndarray) -> Sequence[float]:
        """:meth:`outputs` into ``out``, also returned as floats (the loop reads floats)."""

    def surface_limits(self, surface: str) -> SurfaceLimits:
        """Travel, rate and lag of ``surface``."""

    def set_stuck(self, surface: str, stuck: bool) -> None:
        """Freeze ``surface`` where it is, or release it (fault hook)."""

    def set_effectiveness(self, surface: str, k: float) -> None:
        """Aerodynamic effectiveness of ``surface``, 1 nominal (fault hook)."""

    def set_damage(self, fraction: float) -> None:
        """Airframe damage, 0 nominal (fault hook)."""

    def airframe_info(self) -> dict:
        """What the plant is, for run manifests."""


@runtime_checkable
class LockstepModel(Protocol):
    """A model driven open loop by given positions (the loop's lock-step prediction)."""

    def replay(self, positions: np.ndarray, changes=()) -> np.ndarray:
        """Outputs (OUTPUT_NAMES columns) at frames 0 .. N of the frames driven by ``positions`` (N,
        3), with the ``(frame, hook, args)`` aerodynamic fault changes applied at their frames."""
