"""What a scenario's ``[reference]`` table says: the FPA command series and its prefilter.

The paper's series of commands is data, so it is built here, beside the types; the signal itself
(the prefiltered command, one sample per controller step) is :mod:`cosim.sim.references`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.infra.units import TIME_EPS_S

PREFILTERS = ("second_order", "first_order", "none")
DEFAULT_PREFILTER_TAU_S = 2.0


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


def paper_fpa_series(
    duration_s, base_deg=0.0, step_deg=3.0, first_s=5.0, climb_s=20.0, level_s=10.0
):
    """The paper's kind of FPA series: climb at ``base + step`` for ``climb_s``, level for
    ``level_s``, repeat.

    Parameters
    ----------
    duration_s : float
        Run length; steps at or after it are left out.
    base_deg, step_deg : float
        Level FPA and the size of each climb command (3 degrees in the paper, Section 4.1), degrees.
    first_s, climb_s, level_s : float
        Time of the first command and the lengths of the climb and level segments, seconds.

    Returns
    -------
    tuple of FpaStep
    """
    steps, t, climbing = [], first_s, True
    while t < duration_s - TIME_EPS_S:
        steps.append(FpaStep(t, base_deg + step_deg if climbing else base_deg))
        t += climb_s if climbing else level_s
        climbing = not climbing
    return tuple(steps)
