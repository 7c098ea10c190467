"""A PI flight-path-angle law with a pitch-rate damper and a PI autothrottle, as a cosim controller.

A controller for ``[controller] kind = "python"`` is any class with the members of the Controller
protocol (``cosim/controllers/protocol.py``): ``rate_hz``, ``input_names``, ``diagnostic_names``
and ``new_context(inputs0)``. The context holds one flight's state (here the two integrators), so
the same controller object flies the airframe, its fault-free twin and the linear twin in turn.

With ``signals = "deviation"`` (the default) every input arrives minus its trim value and every
command is a deviation from the trim command: returning zeros holds the trim.
"""

import math


class PIPitchAirspeed:
    """Elevator from the FPA error (PI) and pitch rate (damper); EPR from the airspeed error (PI).

    Parameters
    ----------
    rate_hz : int
        The controller rate (the scenario's ``timing.controller_rate_hz``), given by the harness.
    k_fpa, ki_fpa : float
        Elevator per FPA error (rad/rad) and per its integral (rad/(rad s)).
    k_q : float
        Elevator per pitch rate (rad per rad/s), the damper.
    k_vtas, ki_vtas : float
        EPR per airspeed error (1/(m/s)) and per its integral (1/m).
    elevator_limit_deg : float
        The elevator command deviation is clipped to +/- this (deg).
    """

    #: Read each tick, in this order (deviations from trim; the errors are reference - measured).
    input_names = ("q_rad_s", "fpa_error_rad", "vtas_error_mps")
    #: Recorded per tick as ctrl.<name> in timeseries.parquet.
    diagnostic_names = ("int_fpa_error_rad_s", "int_vtas_error_m")

    def __init__(
        self,
        rate_hz,
        k_fpa=3.0,
        ki_fpa=0.3,
        k_q=3.0,
        k_vtas=0.05,
        ki_vtas=0.01,
        elevator_limit_deg=15.0,
    ):
        self.rate_hz = rate_hz
        self.gains = (k_fpa, ki_fpa, k_q, k_vtas, ki_vtas)
        self.elevator_limit_rad = math.radians(elevator_limit_deg)

    def new_context(self, inputs0):
        return _Flight(self)


class _Flight:
    """One flight's state: the integrals of the FPA and airspeed errors."""

    def __init__(self, law):
        self.law = law
        self.dt_s = 1.0 / law.rate_hz
        self.int_fpa = 0.0
        self.int_vtas = 0.0

    def step(self, t_s, inputs):
        q, fpa_error, vtas_error = inputs
        k_fpa, ki_fpa, k_q, k_vtas, ki_vtas = self.law.gains
        # A negative (trailing-edge-up) elevator pitches the nose up (B_p[q, elevator] < 0 in
        # aircraft/b747_ftc/design_model.toml), so a positive FPA error asks for less elevator.
        elevator = -(k_fpa * fpa_error + ki_fpa * self.int_fpa) + k_q * q
        limit = self.law.elevator_limit_rad
        elevator = min(max(elevator, -limit), limit)
        epr = k_vtas * vtas_error + ki_vtas * self.int_vtas
        stabilizer = 0.0  # the trim stabilizer is left where the trim put it
        # Forward Euler: the commands use the integrals up to the previous tick.
        self.int_fpa += fpa_error * self.dt_s
        self.int_vtas += vtas_error * self.dt_s
        return [elevator, stabilizer, epr, self.int_fpa, self.int_vtas]

    def close(self):
        pass
