"""Metrics of one run: pure functions of its time-series table (columns as in issue 4, section 7).

Everything here is recomputable from ``timeseries.parquet``: angles in the table are radians,
metrics that say ``_deg`` are converted with :mod:`cosim.units`. A metric whose columns are missing
(or all non-finite) is ``None``; a threshold on it fails.

Definitions that need a choice (each constant below states it):

- Rate of a surface: finite difference of ``plant.<surface>_rad`` between consecutive rows.
- Rate saturation: rows whose |rate| >= ``RATE_SATURATION_FRACTION`` of the surface's rate limit.
- Position saturation: rows within ``POSITION_SATURATION_TOL_RAD`` of either position limit.
- Chatter: sign reversals of the surface rate, counting only rates above a threshold in magnitude
  (a reversal is a move from above +threshold to below -threshold or back, whatever lies between).
  The threshold is ``CHATTER_RATE_THRESHOLD_RAD_S`` (1 deg/s), or ``CHATTER_RATE_FRACTION_OF_LIMIT`` of
  the surface's rate limit when that is smaller (a rate-limited surface cannot exceed its limit, and a
  slow one chatters within it). ``<surface>_chatter_reversals_per_s`` averages over the run;
  ``<surface>_chatter_peak_reversals_per_s`` is the most reversals in any ``CHATTER_WINDOW_S`` window,
  per second. A sustained oscillation at f Hz scores 2 f; a smooth manoeuvre a few reversals per
  FPA step. Chatter is declared when the peak exceeds ``CHATTER_PEAK_LIMIT_PER_S``. The same measure
  on the command to the actuator (``<surface>_cmd_chatter_*``, 1 deg/s threshold) shows a chattering
  controller even where the actuator filters it out. The measure sees oscillations below half the
  table's sampling rate only.
- Sustained oscillation (a limit cycle slower than chatter): the mean reversal rate over the whole run
  above ``OSCILLATION_MEAN_LIMIT_PER_S``, i.e. an oscillation of 0.5 Hz or more kept up for the run.
- Rate-bound loop (a warning, not a threshold): a surface at its rate limit for more than
  ``RATE_BOUND_WARNING_FRACTION`` of the flight. The design model has no actuator dynamics, so such
  a flight tests the actuator rather than the design.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.plants.interface import SURFACES
from cosim.units import DEG_PER_RAD, RAD_PER_DEG


RATE_SATURATION_FRACTION = 0.95       # a row's mean rate over one sample reaches the limit only when
                                      # the whole sample was rate-limited; 5 % margin for the lag
POSITION_SATURATION_TOL_RAD = 1e-4    # 0.006 deg: the actuators clip exactly, this only absorbs round-off
CHATTER_RATE_THRESHOLD_RAD_S = 1.0 * RAD_PER_DEG   # 1 deg/s: below it a "reversal" is jitter, not motion
CHATTER_RATE_FRACTION_OF_LIMIT = 0.1  # ... but at most a tenth of a slow surface's rate limit
CHATTER_WINDOW_S = 1.0
CHATTER_PEAK_LIMIT_PER_S = 10.0       # 10 reversals in 1 s = a 5 Hz oscillation, far above the airframe's
                                      # short-period mode (~0.2 Hz in A_p) and any commanded manoeuvre
OSCILLATION_MEAN_LIMIT_PER_S = 1.0    # a smooth FPA-step manoeuvre scores ~0.1-0.6 reversals/s over a run
RATE_BOUND_WARNING_FRACTION = 0.1    # the shipped cases that fly as designed stay below 0.002; a
                                      # 1 deg/s stabilizer under the paper's allocation sits at 0.95+
END_WINDOW_S = 5.0                    # window for the end-of-run FPA sag

_RUN_METRICS = (
    "fpa_max_error_deg",              # max |plant.fpa - ref.fpa|
    "fpa_rms_error_deg",              # rms (plant.fpa - ref.fpa)
    "fpa_end_sag_deg",                # mean (ref.fpa - plant.fpa) over the last END_WINDOW_S
    "fpa_max_dev_from_nominal_deg",   # max |plant.fpa - nominal.fpa| (fault-free twin)
    "fpa_rms_dev_from_nominal_deg",
    "vtas_max_dev_mps",               # max |plant.vtas - airspeed command (trim airspeed)|
    "altitude_change_m",              # last - first plant.altitude_m
    "max_abs_sigma",                  # max |ctrl.sigma|
    "obs_error_norm_final",           # obs.error_norm at the last row
    "lin_vs_nonlin_fpa_rms_deg",      # rms (plant.fpa - linear.fpa), lock-step linear model
    "lin_vs_nonlin_fpa_max_deg",
    "lin_cl_vs_nonlin_fpa_rms_deg",   # rms (plant.fpa - linear_cl.fpa), closed-loop linear model
    "lin_cl_vs_nonlin_fpa_max_deg",
)
_SURFACE_METRICS = (
    "rate_saturation_fraction",
    "position_saturation_fraction",
    "chatter_reversals_per_s",
    "chatter_peak_reversals_per_s",
    "cmd_chatter_reversals_per_s",
    "cmd_chatter_peak_reversals_per_s",
    "max_rate_deg_s",
)

#: Every metric name a scenario's [thresholds] may use (scenario.py validates against this).
METRIC_NAMES = _RUN_METRICS + tuple(f"{s}_{m}" for s in SURFACES for m in _SURFACE_METRICS)


def _column(table, name):
    if name not in table.columns:
        return None
    values = np.asarray(table[name], dtype=float)
    return values if np.isfinite(values).any() else None


def _finite_pair(a, b):
    mask = np.isfinite(a) & np.isfinite(b)
    return a[mask], b[mask]


def _max_abs(x):
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _diff_metrics(table, a_name, b_name):
    """(max |a - b|, rms (a - b)) in degrees over rows where both are finite, or (None, None)."""
    a, b = _column(table, a_name), _column(table, b_name)
    if a is None or b is None:
        return None, None
    a, b = _finite_pair(a, b)
    if not a.size:
        return None, None
    d = (a - b) * DEG_PER_RAD
    return _max_abs(d), _rms(d)


def surface_rate(time_s, position_rad):
    """Finite-difference rate (rad/s) between consecutive rows; length n - 1."""
    return np.diff(position_rad) / np.diff(time_s)


def chatter_reversals(time_s, position_rad, threshold_rad_s=CHATTER_RATE_THRESHOLD_RAD_S):
    """Times (s) of the surface-rate sign reversals counted by the chatter measure."""
    rate = surface_rate(time_s, position_rad)
    t_rate = time_s[1:]
    keep = np.isfinite(rate) & (np.abs(rate) > threshold_rad_s)
    signs = np.sign(rate[keep])
    flips = np.nonzero(signs[1:] != signs[:-1])[0] + 1
    return t_rate[keep][flips]


def chatter_measure(time_s, position_rad, threshold_rad_s=CHATTER_RATE_THRESHOLD_RAD_S,
                    window_s=CHATTER_WINDOW_S):
    """(reversals per second over the run, peak reversals per second in any ``window_s`` window)."""
    time_s = np.asarray(time_s, dtype=float)
    position_rad = np.asarray(position_rad, dtype=float)
    if time_s.size < 3:
        return 0.0, 0.0
    events = chatter_reversals(time_s, position_rad, threshold_rad_s)
    span = time_s[-1] - time_s[0]
    mean = float(events.size / span) if span > 0 else 0.0
    if not events.size:
        return mean, 0.0
    # For each event, the number of events in [t_event, t_event + window).
    counts = np.searchsorted(events, events + window_s, side="left") - np.arange(events.size)
    return mean, float(counts.max() / window_s)


def _limit(limits, surface, name):
    if limits is None or surface not in limits:
        return None
    lim = limits[surface]
    value = lim.get(name) if isinstance(lim, dict) else getattr(lim, name, None)
    return None if value is None else float(value)


def chatter_threshold_rad_s(rate_limit_rad_s=None):
    """The rate threshold of the chatter measure for a surface with this rate limit (rad/s)."""
    if rate_limit_rad_s is None:
        return CHATTER_RATE_THRESHOLD_RAD_S
    return min(CHATTER_RATE_THRESHOLD_RAD_S, CHATTER_RATE_FRACTION_OF_LIMIT * rate_limit_rad_s)


def surface_metrics(table, surface, limits=None):
    """The per-surface metrics, keyed ``<surface>_<metric>``.

    ``limits`` maps a surface to an object (or dict) with ``min_rad``, ``max_rad``,
    ``rate_limit_rad_s``, e.g. ``{s: plant.surface_limits(s) for s in SURFACES}``; without it the
    saturation fractions are None.
    """
    out = {f"{surface}_{m}": None for m in _SURFACE_METRICS}
    t, pos = _column(table, "time_s"), _column(table, f"plant.{surface}_rad")
    if t is None or pos is None or t.size < 2:
        return out
    rate = surface_rate(t, pos)
    finite_rate = rate[np.isfinite(rate)]
    out[f"{surface}_max_rate_deg_s"] = (float(np.max(np.abs(finite_rate))) * DEG_PER_RAD
                                        if finite_rate.size else None)
    rate_limit = _limit(limits, surface, "rate_limit_rad_s")
    mean, peak = chatter_measure(t, pos, chatter_threshold_rad_s(rate_limit))
    out[f"{surface}_chatter_reversals_per_s"] = mean
    out[f"{surface}_chatter_peak_reversals_per_s"] = peak
    cmd = _column(table, f"cmd.{surface}_rad")
    if cmd is not None:
        mean, peak = chatter_measure(t, cmd)
        out[f"{surface}_cmd_chatter_reversals_per_s"] = mean
        out[f"{surface}_cmd_chatter_peak_reversals_per_s"] = peak
    if rate_limit is not None and finite_rate.size:
        out[f"{surface}_rate_saturation_fraction"] = float(
            np.mean(np.abs(finite_rate) >= RATE_SATURATION_FRACTION * rate_limit))
    lo, hi = _limit(limits, surface, "min_rad"), _limit(limits, surface, "max_rad")
    finite_pos = pos[np.isfinite(pos)]
    if lo is not None and hi is not None and finite_pos.size:
        at_stop = (finite_pos <= lo + POSITION_SATURATION_TOL_RAD) | (finite_pos >= hi - POSITION_SATURATION_TOL_RAD)
        out[f"{surface}_position_saturation_fraction"] = float(np.mean(at_stop))
    return out


def run_metrics(table, vtas_command_mps=None):
    """The whole-run metrics (see ``_RUN_METRICS`` for each definition)."""
    out = dict.fromkeys(_RUN_METRICS)
    out["fpa_max_error_deg"], out["fpa_rms_error_deg"] = _diff_metrics(table, "plant.fpa_rad", "ref.fpa_rad")
    out["fpa_max_dev_from_nominal_deg"], out["fpa_rms_dev_from_nominal_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "nominal.fpa_rad")
    out["lin_vs_nonlin_fpa_max_deg"], out["lin_vs_nonlin_fpa_rms_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "linear.fpa_rad")
    out["lin_cl_vs_nonlin_fpa_max_deg"], out["lin_cl_vs_nonlin_fpa_rms_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "linear_cl.fpa_rad")

    t = _column(table, "time_s")
    plant_fpa, ref_fpa = _column(table, "plant.fpa_rad"), _column(table, "ref.fpa_rad")
    if t is not None and plant_fpa is not None and ref_fpa is not None:
        ok = np.isfinite(plant_fpa) & np.isfinite(ref_fpa)
        if ok.any():
            t_end = t[ok][-1]
            window = ok & (t >= t_end - END_WINDOW_S)
            out["fpa_end_sag_deg"] = float(np.mean(ref_fpa[window] - plant_fpa[window]) * DEG_PER_RAD)

    vtas = _column(table, "plant.vtas_mps")
    vref = _column(table, "ref.vtas_mps")
    if vtas is not None:
        if vref is None and vtas_command_mps is not None:
            vref = np.full_like(vtas, float(vtas_command_mps))
        if vref is not None:
            out["vtas_max_dev_mps"] = _max_abs(vtas - vref)

    alt = _column(table, "plant.altitude_m")
    if alt is not None:
        finite = alt[np.isfinite(alt)]
        out["altitude_change_m"] = float(finite[-1] - finite[0])
    sigma = _column(table, "ctrl.sigma")
    if sigma is not None:
        out["max_abs_sigma"] = _max_abs(sigma)
    obs = _column(table, "obs.error_norm")
    if obs is not None:
        finite = obs[np.isfinite(obs)]
        out["obs_error_norm_final"] = float(finite[-1])
    return out


def judge_thresholds(values, thresholds):
    """``{name: {"limit", "value", "pass"}}``: a threshold is an upper limit; a missing value fails."""
    judged = {}
    for name, limit in dict(thresholds).items():
        value = values.get(name)
        ok = value is not None and math.isfinite(value) and value <= limit
        judged[name] = {"limit": float(limit), "value": value, "pass": bool(ok)}
    return judged


def chatter_verdict(values, limits=None):
    """Per surface: chatter of the surface (``detected``) and of its command (``command_detected``),
    a sustained slower oscillation of either (``oscillating``), with the numbers behind each verdict."""
    verdict = {}
    for s in SURFACES:
        mean = values.get(f"{s}_chatter_reversals_per_s")
        cmd_mean = values.get(f"{s}_cmd_chatter_reversals_per_s")
        peak = values.get(f"{s}_chatter_peak_reversals_per_s")
        cmd_peak = values.get(f"{s}_cmd_chatter_peak_reversals_per_s")
        threshold = chatter_threshold_rad_s(_limit(limits, s, "rate_limit_rad_s"))
        verdict[s] = {"detected": bool(peak is not None and peak > CHATTER_PEAK_LIMIT_PER_S),
                      "peak_reversals_per_s": peak,
                      "mean_reversals_per_s": mean,
                      "rate_threshold_deg_s": threshold * DEG_PER_RAD,
                      "oscillating": bool((mean is not None and mean > OSCILLATION_MEAN_LIMIT_PER_S)
                                          or (cmd_mean is not None and cmd_mean > OSCILLATION_MEAN_LIMIT_PER_S)),
                      "command_mean_reversals_per_s": cmd_mean,
                      "oscillation_mean_limit_per_s": OSCILLATION_MEAN_LIMIT_PER_S,
                      "command_detected": bool(cmd_peak is not None and cmd_peak > CHATTER_PEAK_LIMIT_PER_S),
                      "command_peak_reversals_per_s": cmd_peak,
                      "command_rate_threshold_deg_s": CHATTER_RATE_THRESHOLD_RAD_S * DEG_PER_RAD,
                      "peak_limit_per_s": CHATTER_PEAK_LIMIT_PER_S,
                      "window_s": CHATTER_WINDOW_S}
    return verdict


def rate_bound_warnings(values, surface_limits=None):
    """One sentence per surface at its rate limit for more than ``RATE_BOUND_WARNING_FRACTION`` of the
    flight (``values``: the surface metrics; ``surface_limits`` as for :func:`compute_metrics`)."""
    out = []
    for s in SURFACES:
        fraction = values.get(f"{s}_rate_saturation_fraction")
        limit = _limit(surface_limits, s, "rate_limit_rad_s")
        if fraction is None or limit is None or fraction <= RATE_BOUND_WARNING_FRACTION:
            continue
        out.append(f"{s} at its rate limit ({limit * DEG_PER_RAD:.3g} deg/s) for {100 * fraction:.0f} % of the "
                   f"flight: the commands ask more than this actuator gives, and the design model has no "
                   f"actuator dynamics (see scenarios/README.md, choosing the flight configuration)")
    return out


def compute_metrics(table, scenario, status=None, surface_limits=None):
    """All metrics of a run, thresholds judged, JSON-ready.

    Parameters
    ----------
    table : pandas.DataFrame
        The run's time series (``time_s``, ``plant.*``, ``ref.*``, ...; radians).
    scenario : cosim.scenario.Scenario or None
        For the thresholds, the expected outcome and the airspeed command (trim airspeed) when the
        table has no ``ref.vtas_mps``.
    status : dict, optional
        ``{"status": "ok"|"diverged"|"failed", "reason": str, "time_s": float}`` from the loop.
    surface_limits : mapping, optional
        Surface -> limits (``min_rad``, ``max_rad``, ``rate_limit_rad_s``) for the saturation fractions.

    Returns
    -------
    dict
        ``status``, ``reason``, ``status_time_s``, every name in ``METRIC_NAMES``, ``chatter``
        (verdict per surface), ``warnings`` (sentences, see :func:`rate_bound_warnings`), ``thresholds`` ({limit, value, pass} each), ``passed`` (status ok and
        every threshold met), ``expect`` and ``as_expected`` (``passed`` matches the scenario's expectation).
    """
    status = dict(status or {"status": "ok"})
    values = run_metrics(table, None if scenario is None else scenario.initial.vtas_mps)
    for s in SURFACES:
        values.update(surface_metrics(table, s, surface_limits))
    thresholds = judge_thresholds(values, {} if scenario is None else scenario.threshold_map())
    passed = status.get("status") == "ok" and all(j["pass"] for j in thresholds.values())
    expect = "pass" if scenario is None else scenario.expect
    t = _column(table, "time_s")
    out = {"status": status.get("status", "ok"), "reason": status.get("reason", ""),
           "status_time_s": status.get("time_s"),
           "duration_flown_s": None if t is None else float(np.nanmax(t))}
    out.update(values)
    out["chatter"] = chatter_verdict(values, surface_limits)
    out["warnings"] = rate_bound_warnings(values, surface_limits)
    out["thresholds"] = thresholds
    out["passed"] = bool(passed)
    out["expect"] = expect
    out["as_expected"] = bool(passed == (expect == "pass"))
    return out
