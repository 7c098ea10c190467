"""Flight-path-angle references: the paper's series of 3-degree commands and a command prefilter.

The seed paper (Section 4.1) flies "a series of 3-deg flight path angle (FPA) commands ... to
increase the altitude" at constant airspeed. An unfiltered 3-degree step asks the controller for
about 20 degrees of stabilizer at once (through the feedforward L_r r_2 and the sigma integral), so
the raw step series passes through a prefilter before the controller sees it:

- ``second_order`` (default): critically damped, H(s) = 1 / (tau s + 1)^2 — no overshoot, continuous
  rate; a step of size A reaches 0.59 A at t = 2 tau and its rate peaks at A / (e tau) at t = tau.
- ``first_order``: H(s) = 1 / (tau s + 1).
- ``none``: the raw steps.

Both filters are discretized exactly (zero-order hold) at the controller period, so the filtered
reference is the continuous filter's response to the sampled step series, without discretization
error. The airspeed command is the trim airspeed (held constant, as in the paper).

The command series itself (the types and the paper's series) is data: :mod:`cosim.config.reference`.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.config.reference import FpaStep, ReferenceSpec, paper_fpa_series  # noqa: F401 (re-exported)
from cosim.infra.units import RAD_PER_DEG
from cosim.infra.units import TIME_EPS_S as _TIME_EPS_S


def prefilter_matrices(kind, tau_s, dt_s):
    """Exact zero-order-hold discretization of the prefilter.

    Returns
    -------
    (Ad, Bd) : ndarray (n, n), ndarray (n,)
        ``x[k+1] = Ad x[k] + Bd u[k]``, output ``y[k] = x[k][0]``; unit DC gain. ``n`` is 2 for
        ``second_order``, 1 for ``first_order``, 0 for ``none``.
    """
    if kind == "none":
        return np.zeros((0, 0)), np.zeros(0)
    if kind == "first_order":
        a = np.array([[-1.0 / tau_s]])
        b = np.array([1.0 / tau_s])
    elif kind == "second_order":
        a = np.array([[0.0, 1.0], [-1.0 / tau_s**2, -2.0 / tau_s]])
        b = np.array([0.0, 1.0 / tau_s**2])
    else:
        raise ValueError(f"unknown prefilter {kind!r}")
    from cosim.infra.discretize import zoh

    ad, bd = zoh(a, b.reshape(-1, 1), dt_s)
    return ad, bd[:, 0]


class FpaReference:
    """The prefiltered FPA command, one sample per controller step.

    Parameters
    ----------
    spec : cosim.config.reference.ReferenceSpec
        Steps (absolute FPA, degrees), prefilter kind and time constant, initial FPA.
    dt_s : float
        Controller period, seconds.

    ``step(t_s)`` returns the filtered command at ``t_s`` (radians, absolute) and advances the
    filter by one period with the raw command held at its value at ``t_s``. Call it once per
    controller step with increasing ``t_s``; the filter starts at rest at the initial FPA.
    """

    def __init__(self, spec, dt_s):
        self.dt_s = float(dt_s)
        self.kind = spec.prefilter
        self._times = [s.time_s for s in spec.fpa]
        self._values_rad = [s.fpa_deg * RAD_PER_DEG for s in spec.fpa]
        self._initial_rad = spec.initial_fpa_deg * RAD_PER_DEG
        ad, bd = prefilter_matrices(spec.prefilter, spec.prefilter_tau_s, self.dt_s)
        # Scalars, not arrays: this runs every controller step and a 2-state update is cheaper so.
        self._ad = ad.tolist()
        self._bd = bd.tolist()
        self.reset()

    def reset(self):
        """Back to rest at the initial FPA, before the first step."""
        self._next = 0
        self._raw = self._initial_rad
        self._x0 = self._initial_rad
        self._x1 = 0.0

    def raw(self):
        """The unfiltered command (radians) as of the last ``step`` call."""
        return self._raw

    def step(self, t_s):
        """Filtered FPA command at ``t_s`` (radians, absolute); advances the filter one period."""
        while self._next < len(self._times) and self._times[self._next] <= t_s + _TIME_EPS_S:
            self._raw = self._values_rad[self._next]
            self._next += 1
        u = self._raw
        if self.kind == "none":
            return u
        y = self._x0
        if self.kind == "first_order":
            self._x0 = self._ad[0][0] * y + self._bd[0] * u
        else:
            (a00, a01), (a10, a11) = self._ad
            x1 = self._x1
            self._x0 = a00 * y + a01 * x1 + self._bd[0] * u
            self._x1 = a10 * y + a11 * x1 + self._bd[1] * u
        return y


def reference_series(spec, dt_s, n_steps):
    """The filtered command over ``n_steps`` controller steps, as an array (radians); for reports
    and tests. Equal to calling ``FpaReference.step(k * dt_s)`` for k = 0 .. n_steps - 1."""
    ref = FpaReference(spec, dt_s)
    return np.array([ref.step(k * dt_s) for k in range(n_steps)])


def peak_rate_per_unit_step(kind, tau_s):
    """Largest rate of the filtered response to a unit step (1/s): 1/(e tau) for ``second_order``,
    1/tau for ``first_order``, infinite for ``none``."""
    if kind == "second_order":
        return 1.0 / (math.e * tau_s)
    if kind == "first_order":
        return 1.0 / tau_s
    return math.inf
