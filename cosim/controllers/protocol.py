"""The contract of a controller block, as the loop flies it.

Parameters are immutable; what a flight changes lives in a context the loop owns and hands to the
controller's stepper (Drake's "only the Context is modified"). ``runtime_checkable``:
``isinstance(controller, Controller)`` says that every member is there (tests/test_protocols.py
checks the ISM/UIO controller's signatures too).

The result vector a step fills is ``[x_next (nx + 1), u (3), sigma (l), x_hat (n), v_l (l)]``
(``nx = n + l + 1``): the loop lays its recording row around it, so the commands and the named
diagnostics (``ctrl.sigma*``, the estimate behind ``obs.*``) are recorded without a copy.
"""

from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np


@runtime_checkable
class ControllerContext(Protocol):
    """One flight's state and scratch."""

    #: View of the state (see Controller.state_names).
    state: np.ndarray
    #: The last step's result vector.
    result: np.ndarray
    #: The modulation gain the last step used.
    rho: float


@runtime_checkable
class Controller(Protocol):
    """A sampled controller: from the first measurement an initial state, then per tick a step
    from (t, state, measurements, reference) to commands and named diagnostics."""

    #: Sampling rate (Hz).
    rate_hz: int
    #: "fixed", "adaptive" (rho changes per step: recorded per tick) or "linear".
    mode: str
    #: Fixed modulation gain (recorded as a constant unless adaptive).
    rho: float
    #: Design state dimension (size of the estimate x_hat) and number of sliding surfaces.
    n: int
    l: int
    #: Design coordinates of the physical state, x_d = T_x x_phys (for ``obs.*``).
    T_x: np.ndarray

    @property
    def state_names(self) -> Sequence[str]:
        """Names of the state entries (``x_r`` among them: the autothrottle integrator)."""

    @property
    def result_size(self) -> int:
        """Entries of the result vector a step fills."""

    def initial_state(self, y_meas: Sequence[float]) -> np.ndarray:
        """State at t = 0 from the first measurement (absolute [q, V_tas, theta])."""

    def step(self, t_s: float, x: np.ndarray, y_meas: Sequence[float], fpa_ref_rad: float):
        """Pure step: ``(x_next, out)``, ``out`` with ``u`` (commands), ``sigma``, ``x_hat``, ``rho``."""

    def new_context(self, x: np.ndarray = None, result: np.ndarray = None) -> ControllerContext:
        """A fresh context for one flight (state ``x``, results into ``result`` when given)."""

    def stepper(self, context: ControllerContext) -> Callable[[float, float, float, float], Sequence[float]]:
        """``step(q, vtas, theta, fpa_ref) -> commands`` advancing ``context`` in place."""
