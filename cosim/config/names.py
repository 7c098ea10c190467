"""The signal and metric names the input files and every layer share, defined once.

A scenario file names surfaces (faults, actuator overrides), measured signals (``[noise]``) and
metrics (``[thresholds]``), and its loader estimates a run's memory from the recorder's layout; the
plants, the loop, the controller and the metrics use the same names. The configuration layer sits
below all of them (``[tool.importlinter]`` in pyproject.toml), so the names live here and the blocks
import them: :mod:`cosim.plants.interface` re-exports the plant contract's names from this module.
"""

#: What ``plant.outputs()`` returns, in this order: absolute values, SI and radians.
OUTPUT_NAMES = (
    "q_rad_s",
    "vtas_mps",
    "alpha_rad",
    "theta_rad",
    "fpa_rad",
    "altitude_m",
    "elevator_rad",
    "stabilizer_rad",
    "epr",
)
#: The commands: what every controller returns and ``plant.set_inputs(u)`` takes, in this order
#: (absolute values).
COMMAND_NAMES = ("elevator_cmd_rad", "stabilizer_cmd_rad", "epr_cmd")
#: The loop's columns of those commands (``cmd.*``: sent to the actuators, ``ctrl.*``: the
#: controller's), in COMMAND_NAMES order.
COMMAND_COLUMNS = ("elevator_rad", "stabilizer_rad", "epr")
#: The pitch surfaces a fault or an actuator override may name.
SURFACES = ("elevator", "stabilizer")

#: What a controller may read, by name: measured outputs (each with its own optional noise and
#: bias), the references, and the tracking errors ``fpa_error_rad = fpa_ref - fpa``,
#: ``vtas_error_mps = vtas_ref - vtas`` (of the measured values).
SIGNAL_NAMES = (
    "q_rad_s",
    "vtas_mps",
    "alpha_rad",
    "theta_rad",
    "fpa_rad",
    "altitude_m",
    "fpa_ref_rad",
    "vtas_ref_mps",
    "fpa_error_rad",
    "vtas_error_mps",
)
#: The measured signals (plant outputs of the same name, plus their noise): the ``[noise]`` keys.
MEASURED_SIGNALS = SIGNAL_NAMES[:6]
#: What the paper's law reads: the measured outputs of the paper's y (Section 4).
PAPER_MEASURED = ("q_rad_s", "vtas_mps", "theta_rad")
#: The observer's states (``obs.*``): the design model's x_r and plant states.
OBS_NAMES = ("x_r", "q_rad_s", "vtas_mps", "alpha_rad", "theta_rad")
#: The outputs of the lock-step linear model (``linear.*``).
LINEAR_NAMES = ("q_rad_s", "vtas_mps", "alpha_rad", "theta_rad", "fpa_rad", "altitude_m")

# ----------------------------------------------------------------------------------------------
# Metric names (their definitions and default limits: cosim.analysis.metrics)

RUN_METRICS = (
    "fpa_max_error_deg",  # max |plant.fpa - ref.fpa|
    "fpa_rms_error_deg",  # rms (plant.fpa - ref.fpa)
    "fpa_end_sag_deg",  # mean (ref.fpa - plant.fpa) over the last END_WINDOW_S
    "fpa_max_dev_from_nominal_deg",  # max |plant.fpa - nominal.fpa| (fault-free twin)
    "fpa_rms_dev_from_nominal_deg",
    "vtas_max_dev_mps",  # max |plant.vtas - airspeed command (trim airspeed)|
    "altitude_change_m",  # last - first plant.altitude_m
    "max_abs_sigma",  # max |ctrl.sigma|
    "obs_error_norm_final",  # obs.error_norm at the last row
    "lin_vs_nonlin_fpa_rms_deg",  # rms (plant.fpa - linear.fpa), lock-step linear model
    "lin_vs_nonlin_fpa_max_deg",
    "lin_cl_vs_nonlin_fpa_rms_deg",  # rms (plant.fpa - linear_cl.fpa), closed-loop linear model
    "lin_cl_vs_nonlin_fpa_max_deg",
)
SURFACE_METRICS = (
    "rate_saturation_fraction",
    "position_saturation_fraction",
    "chatter_reversals_per_s",
    "chatter_peak_reversals_per_s",
    "cmd_chatter_reversals_per_s",
    "cmd_chatter_peak_reversals_per_s",
    "max_rate_deg_s",
)
#: Signals measured for sustained oscillations -> the unit of the amplitude (the limits:
#: ``cosim.analysis.metrics.OSC_SIGNALS``).
OSC_SIGNAL_UNITS = {
    "fpa_error": "deg",
    "q": "deg_s",
    **{name: "deg" for s in SURFACES for name in (s, f"{s}_cmd")},
}

_PLANT_OSC_METRICS = tuple(
    name
    for sig, unit in OSC_SIGNAL_UNITS.items()
    for name in (f"{sig}_osc_amplitude_{unit}", f"{sig}_osc_freq_hz", f"{sig}_osc_growth")
)
_AUTHORITY_METRICS = tuple(
    f"{s}_cmd_beyond_travel_{m}" for s in SURFACES for m in ("fraction", "max_deg")
)
#: The oscillation and authority metrics, on the airframe and (``nominal_``) on the fault-free twin.
HEALTH_METRICS = tuple(
    p + m for p in ("", "nominal_") for m in _PLANT_OSC_METRICS + _AUTHORITY_METRICS
)

#: Every metric name a scenario's [thresholds] may use.
METRIC_NAMES = (
    RUN_METRICS + tuple(f"{s}_{m}" for s in SURFACES for m in SURFACE_METRICS) + HEALTH_METRICS
)
