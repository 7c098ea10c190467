"""Signal conventions: the loop speaks absolute values; a controller may speak deviations from trim.

With ``controller.signals = "deviation"`` (the default) a controller's inputs arrive minus their
trim values and its commands are deviations from the trim surface positions and EPR; with
``"absolute"`` both are the plant's own values. :func:`input_offsets` and :func:`command_offsets`
give what is subtracted and added; :class:`DeviationController` applies them around any
:class:`~cosim.controllers.protocol.Controller` (the state-space kind folds them into its matrices
instead, which is cheaper per step).
"""

from dataclasses import dataclass

import numpy as np

from cosim.controllers.protocol import COMMAND_NAMES, SIGNAL_NAMES
from cosim.infra.errors import ControllerFailure

SIGNAL_CONVENTIONS = ("deviation", "absolute")


def input_offsets(input_names, trim, vtas_ref_mps=None):
    """Trim value of each input signal (what "deviation" subtracts), in ``input_names`` order.

    q is 0 at trim (steady flight); the references' trim values are the trim FPA and airspeed; the
    tracking errors are deviations already (offset 0). ``vtas_ref_mps`` is unused: the airspeed
    reference's deviation is from trim airspeed whatever the command.
    """
    trim_of = {
        "q_rad_s": 0.0,
        "vtas_mps": trim.vtas_mps,
        "alpha_rad": trim.alpha_rad,
        "theta_rad": trim.theta_rad,
        "fpa_rad": trim.fpa_rad,
        "altitude_m": trim.altitude_m,
        "fpa_ref_rad": trim.fpa_rad,
        "vtas_ref_mps": trim.vtas_mps,
        "fpa_error_rad": 0.0,
        "vtas_error_mps": 0.0,
    }
    unknown = [name for name in input_names if name not in SIGNAL_NAMES]
    if unknown:
        raise ValueError(
            f"unknown controller input signal(s) {unknown}; known: {', '.join(SIGNAL_NAMES)}"
        )
    return np.array([float(trim_of[name]) for name in input_names])


def command_offsets(trim):
    """Trim value of each command (what "deviation" adds back), in COMMAND_NAMES order."""
    return np.array([trim.elevator_rad, trim.stabilizer_rad, trim.epr], dtype=float)


@dataclass(frozen=True, eq=False)
class DeviationController:
    """``inner`` (which speaks deviations from ``trim``) as the loop sees it: absolute values."""

    inner: object
    trim: object

    @property
    def rate_hz(self):
        return self.inner.rate_hz

    @property
    def input_names(self):
        return tuple(self.inner.input_names)

    @property
    def diagnostic_names(self):
        return tuple(getattr(self.inner, "diagnostic_names", ()))

    def new_context(self, inputs0):
        x_off = input_offsets(self.input_names, self.trim).tolist()
        u_off = command_offsets(self.trim).tolist()
        inner = self.inner.new_context([v - o for v, o in zip(inputs0, x_off)])
        return _DeviationContext(inner, x_off, u_off)


class _DeviationContext:
    __slots__ = ("inner", "x_off", "u_off")

    def __init__(self, inner, x_off, u_off):
        self.inner, self.x_off, self.u_off = inner, x_off, u_off

    def step(self, t_s, inputs):
        res = self.inner.step(t_s, [v - o for v, o in zip(inputs, self.x_off)])
        try:
            if isinstance(res, (str, bytes, dict)):  # iterable, but not a row of numbers
                raise TypeError(f"a {type(res).__name__}")
            out = list(res)
            if len(out) >= len(COMMAND_NAMES):
                for i, o in enumerate(self.u_off):
                    out[i] = out[i] + o
        except TypeError as exc:  # None, a nested list, a string: a failed flight, data kept
            raise ControllerFailure(
                f"the controller's step returned {res!r:.80}, not a list of numbers "
                f"(3 commands, deviations from trim, then its diagnostics): {exc}"
            ) from None
        return out  # a short result is the loop's to refuse, with the controller named

    def close(self):
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()
