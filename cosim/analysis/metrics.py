"""Metrics of one run: pure functions of its time-series table (columns as in issue 4, section 7).

Everything here is recomputable from ``timeseries.parquet``: angles in the table are radians,
metrics that say ``_deg`` are converted with :mod:`cosim.infra.units`. A metric whose columns are
missing (or all non-finite) is ``None``; a threshold on it fails.

Definitions that need a choice (each constant below states it):

- Rate of a surface: finite difference of ``plant.<surface>_rad`` between consecutive rows.
- Rate saturation: rows whose |rate| >= ``RATE_SATURATION_FRACTION`` of the surface's rate limit.
- Position saturation: rows within ``POSITION_SATURATION_TOL_RAD`` of either position limit.
- Chatter: sign reversals of the surface rate, counting only rates above a threshold in magnitude (a
  reversal is a move from above +threshold to below -threshold or back, whatever lies between). The
  threshold is ``CHATTER_RATE_THRESHOLD_RAD_S`` (1 deg/s), or ``CHATTER_RATE_FRACTION_OF_LIMIT`` of
  the surface's rate limit when that is smaller (a rate-limited surface cannot exceed its limit, and
  a slow one chatters within it). ``<surface>_chatter_reversals_per_s`` averages over the run;
  ``<surface>_chatter_peak_reversals_per_s`` is the most reversals in any ``CHATTER_WINDOW_S``
  window, per second. A sustained oscillation at f Hz scores 2 f; a smooth manoeuvre a few reversals
  per FPA step. Chatter is declared when the peak exceeds ``CHATTER_PEAK_LIMIT_PER_S``. The same
  measure on the command to the actuator (``<surface>_cmd_chatter_*``, 1 deg/s threshold) shows a
  chattering controller even where the actuator filters it out. The measure sees oscillations below
  half the table's sampling rate only.
- Sustained oscillation, at any frequency from the phugoid band to the table's Nyquist rate
  (:mod:`cosim.analysis.oscillation`: detrended windows at the end of the run, several cycles of
  consistent period and swing): on the FPA tracking error (``ref.fpa_rad - plant.fpa_rad``), pitch
  rate, each surface and each command, ``<signal>_osc_amplitude_<unit>`` (0 when none is found),
  ``<signal>_osc_freq_hz`` (None when none is found) and ``<signal>_osc_growth`` (fractional growth
  of the swing per cycle; 0 when none is found); the same on the fault-free twin as ``nominal_*``.
- Command authority: ``<surface>_cmd_beyond_travel_fraction``, the fraction of rows whose command
  ``cmd.<surface>_rad`` lies beyond the surface's travel (``min_rad``/``max_rad`` as flown) by more
  than ``POSITION_SATURATION_TOL_RAD``, and ``<surface>_cmd_beyond_travel_max_deg``, the largest
  excess. ``cmd.*`` is what the actuator was told: the controller's command, except while a command
  fault (jam, runaway, hardover) overrides it, when it is the fault's command (which stays within
  travel); ``ctrl.*`` always holds the controller's own command. A loss of effectiveness or
  airframe damage does not touch commands, so there ``cmd.*`` is the controller's.
- Acceptance: every threshold of the scenario, and for each metric the scenario does not limit, the
  default in ``DEFAULT_THRESHOLDS`` (on the airframe and on its fault-free twin); the twin must also
  have flown to the end. ``passed`` is all of it; ``failure_reasons`` says in words what failed.
- Rate-bound loop (a warning, not a threshold): a surface at its rate limit for more than
  ``RATE_BOUND_WARNING_FRACTION`` of the flight. The design model has no actuator dynamics, so such
  a flight tests the actuator rather than the design.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.analysis.oscillation import N_CYCLES, sustained_oscillation
from cosim.config.names import (  # noqa: F401  (HEALTH_METRICS, METRIC_NAMES re-exported)
    HEALTH_METRICS,
    METRIC_NAMES,
    OSC_SIGNAL_UNITS,
    SURFACES,
)
from cosim.config.names import RUN_METRICS as _RUN_METRICS
from cosim.config.names import SURFACE_METRICS as _SURFACE_METRICS
from cosim.infra.units import DEG_PER_RAD, RAD_PER_DEG

RATE_SATURATION_FRACTION = 0.95  # a row's mean rate over one sample reaches the limit only when
# the whole sample was rate-limited; 5 % margin for the lag
POSITION_SATURATION_TOL_RAD = (
    1e-4  # 0.006 deg: the actuators clip exactly, this only absorbs round-off
)
CHATTER_RATE_THRESHOLD_RAD_S = (
    1.0 * RAD_PER_DEG
)  # 1 deg/s: below it a "reversal" is jitter, not motion
CHATTER_RATE_FRACTION_OF_LIMIT = 0.1  # ... but at most a tenth of a slow surface's rate limit
CHATTER_WINDOW_S = 1.0
CHATTER_PEAK_LIMIT_PER_S = (
    10.0  # 10 reversals in 1 s = a 5 Hz oscillation, far above the airframe's
)
# short-period mode (~0.2 Hz in A_p) and any commanded manoeuvre
RATE_BOUND_WARNING_FRACTION = 0.1  # the shipped cases that fly as designed stay below 0.002; a
# 1 deg/s stabilizer under the paper's allocation sits at 0.95+
END_WINDOW_S = 5.0  # window for the end-of-run FPA sag

#: Default amplitude limit of each signal measured for sustained oscillations, in the signal's unit
#: (cosim.config.names.OSC_SIGNAL_UNITS), and why. The detection floor is OSC_FLOOR_FRACTION of it.
_OSC_LIMITS = {
    "fpa_error": (
        0.25,
        "half the 0.5 deg band the paper cases hold the FPA to (fpa_max_dev_from_"
        "nominal_deg); no shipped passing scenario shows one",
    ),
    "q": (
        0.5,
        "at the 0.5 Hz mode of the runaway cases a 1 deg elevator swing moves q by "
        "~0.21 deg/s (measured, campaigns/runaway_envelope.toml 4 deg/s rows); no shipped "
        "passing scenario shows one",
    ),
    **{
        name: (
            1.0,
            "twice the largest in a shipped passing scenario: stab_runaway's elevator and "
            "its command, +-0.51 deg at 0.48 Hz",
        )
        for s in SURFACES
        for name in (s, f"{s}_cmd")
    },
}
#: Oscillations of less than a tenth of their limit are not reported (amplitude 0): measured a tenth
#: of the way to failing, a growing one is seen well before it fails, and the swings below are the
#: decaying ends of manoeuvres rather than a mode of the loop.
OSC_FLOOR_FRACTION = 0.1
#: Default growth limit, per cycle, for every oscillation above its floor: stab_runaway as shipped
#: measures +0.01; +5 % a cycle doubles the swing in 14 cycles (30 s at 0.48 Hz). stab_runaway flown
#: 130 s measures +0.08 and is lost at 151 s.
OSC_GROWTH_LIMIT = 0.05
#: Default limit on the fraction of the flight a command lies beyond travel: every shipped passing
#: scenario measures 0; 1 % (0.6 s of a 60 s flight) leaves a brief demand at a stop unpunished, a
#: controller asking for authority the surface does not have is not.
BEYOND_TRAVEL_FRACTION_LIMIT = 0.01

#: Signals measured for sustained oscillations: name -> (unit of the amplitude, default amplitude
#: limit in that unit, why).
OSC_SIGNALS = {sig: (unit, *_OSC_LIMITS[sig]) for sig, unit in OSC_SIGNAL_UNITS.items()}


def _default_thresholds():
    out = {}
    for prefix, whose in (("", ""), ("nominal_", " (fault-free twin)")):
        for sig, (unit, limit, why) in OSC_SIGNALS.items():
            out[f"{prefix}{sig}_osc_amplitude_{unit}"] = (limit, why + whose)
            out[f"{prefix}{sig}_osc_growth"] = (OSC_GROWTH_LIMIT, "a growing oscillation" + whose)
        for s in SURFACES:
            out[f"{prefix}{s}_cmd_beyond_travel_fraction"] = (
                BEYOND_TRAVEL_FRACTION_LIMIT,
                "command beyond travel" + whose,
            )
    return out


#: Limits judged on every run unless its scenario sets its own for the metric: name -> (limit, why).
DEFAULT_THRESHOLDS = _default_thresholds()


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


def chatter_measure(
    time_s, position_rad, threshold_rad_s=CHATTER_RATE_THRESHOLD_RAD_S, window_s=CHATTER_WINDOW_S
):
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
    out[f"{surface}_max_rate_deg_s"] = (
        float(np.max(np.abs(finite_rate))) * DEG_PER_RAD if finite_rate.size else None
    )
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
            np.mean(np.abs(finite_rate) >= RATE_SATURATION_FRACTION * rate_limit)
        )
    lo, hi = _limit(limits, surface, "min_rad"), _limit(limits, surface, "max_rad")
    finite_pos = pos[np.isfinite(pos)]
    if lo is not None and hi is not None and finite_pos.size:
        at_stop = (finite_pos <= lo + POSITION_SATURATION_TOL_RAD) | (
            finite_pos >= hi - POSITION_SATURATION_TOL_RAD
        )
        out[f"{surface}_position_saturation_fraction"] = float(np.mean(at_stop))
    return out


def _rate_hz(t):
    """Rows per second of the table (its rows are one per controller tick), or None."""
    steps = np.diff(t[np.isfinite(t)])
    steps = steps[steps > 0]
    return float(1.0 / np.median(steps)) if steps.size else None


def oscillation_signal(table, sig, prefix):
    """The signal ``sig`` of :data:`OSC_SIGNALS` in its unit (deg, deg/s), from the airframe's
    columns
    (``prefix`` "") or the fault-free twin's ("nominal_"), or None."""
    block = "nominal" if prefix else "plant"
    if sig == "fpa_error":
        ref, fpa = _column(table, "ref.fpa_rad"), _column(table, f"{block}.fpa_rad")
        return None if ref is None or fpa is None else (ref - fpa) * DEG_PER_RAD
    if sig == "q":
        name = f"{block}.q_rad_s"
    elif sig.endswith("_cmd"):
        surface = sig[: -len("_cmd")]
        name = f"nominal.cmd_{surface}_rad" if prefix else f"cmd.{surface}_rad"
    else:
        name = f"{block}.{sig}_rad"
    x = _column(table, name)
    return None if x is None else x * DEG_PER_RAD


def oscillation_metrics(table, prefix=""):
    """``<prefix><signal>_osc_amplitude_<unit>``, ``_osc_freq_hz``, ``_osc_growth`` for every signal
    of :data:`OSC_SIGNALS` (see :func:`cosim.analysis.oscillation.sustained_oscillation`), and for
    each the window it was found in (``windows``: signal -> s, not a metric). No oscillation:
    amplitude 0, frequency
    None, growth 0; a missing column: all None."""
    out, windows = {}, {}
    t = _column(table, "time_s")
    rate = None if t is None else _rate_hz(t)
    for sig, (unit, limit, _) in OSC_SIGNALS.items():
        keys = (
            f"{prefix}{sig}_osc_amplitude_{unit}",
            f"{prefix}{sig}_osc_freq_hz",
            f"{prefix}{sig}_osc_growth",
        )
        out.update(dict.fromkeys(keys))
        x = oscillation_signal(table, sig, prefix)
        if x is None or rate is None:
            continue
        found = sustained_oscillation(x, rate, OSC_FLOOR_FRACTION * limit)
        if found is None:
            out[keys[0]], out[keys[2]] = 0.0, 0.0
            continue
        out[keys[0]], out[keys[1]], out[keys[2]] = found.amplitude, found.freq_hz, found.growth
        windows[prefix + sig] = found.window_s
    return out, windows


def authority_metrics(table, limits, prefix=""):
    """Per surface, ``<prefix><surface>_cmd_beyond_travel_fraction`` (rows whose command lies beyond
    the travel by more than ``POSITION_SATURATION_TOL_RAD``, over the rows with a finite command)
    and ``_max_deg`` (the largest excess, 0 when none); None without the command or the limits.

    The command is ``cmd.<surface>_rad`` (``nominal.cmd_<surface>_rad`` for the twin): what the
    actuator was told, i.e. the controller's command unless a command fault overrides it (see the
    module docstring)."""
    out = {}
    for s in SURFACES:
        frac, big = (
            f"{prefix}{s}_cmd_beyond_travel_fraction",
            f"{prefix}{s}_cmd_beyond_travel_max_deg",
        )
        out[frac] = out[big] = None
        cmd = _column(table, f"nominal.cmd_{s}_rad" if prefix else f"cmd.{s}_rad")
        lo, hi = _limit(limits, s, "min_rad"), _limit(limits, s, "max_rad")
        if cmd is None or lo is None or hi is None:
            continue
        cmd = cmd[np.isfinite(cmd)]
        excess = np.maximum(cmd - hi, lo - cmd)
        out[frac] = float(np.mean(excess > POSITION_SATURATION_TOL_RAD))
        out[big] = float(max(excess.max(), 0.0) * DEG_PER_RAD)
    return out


def run_metrics(table, vtas_command_mps=None):
    """The whole-run metrics (see ``_RUN_METRICS`` for each definition)."""
    out = dict.fromkeys(_RUN_METRICS)
    out["fpa_max_error_deg"], out["fpa_rms_error_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "ref.fpa_rad"
    )
    out["fpa_max_dev_from_nominal_deg"], out["fpa_rms_dev_from_nominal_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "nominal.fpa_rad"
    )
    out["lin_vs_nonlin_fpa_max_deg"], out["lin_vs_nonlin_fpa_rms_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "linear.fpa_rad"
    )
    out["lin_cl_vs_nonlin_fpa_max_deg"], out["lin_cl_vs_nonlin_fpa_rms_deg"] = _diff_metrics(
        table, "plant.fpa_rad", "linear_cl.fpa_rad"
    )

    t = _column(table, "time_s")
    plant_fpa, ref_fpa = _column(table, "plant.fpa_rad"), _column(table, "ref.fpa_rad")
    if t is not None and plant_fpa is not None and ref_fpa is not None:
        ok = np.isfinite(plant_fpa) & np.isfinite(ref_fpa)
        if ok.any():
            t_end = t[ok][-1]
            window = ok & (t >= t_end - END_WINDOW_S)
            out["fpa_end_sag_deg"] = float(
                np.mean(ref_fpa[window] - plant_fpa[window]) * DEG_PER_RAD
            )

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


def judge_thresholds(values, thresholds, defaults=None):
    """``{name: {"limit", "value", "pass", "source"}}``: a threshold is an upper limit; a missing
    value fails. ``thresholds`` (the scenario's) have ``source`` "scenario"; ``defaults`` (name ->
    limit, or name -> (limit, why)) are judged for the names the scenario does not set, ``source``
    "default", where the run has the metric (a table without the twin's columns or without surface
    limits, as
    in a hand-made test table, cannot be judged on them; a real run always has them)."""
    judged = {}
    limits = {name: (limit, "scenario") for name, limit in dict(thresholds).items()}
    for name, limit in dict(defaults or {}).items():
        if name not in limits and values.get(name) is not None:
            limits[name] = (limit[0] if isinstance(limit, tuple) else limit, "default")
    for name, (limit, source) in limits.items():
        value = values.get(name)
        ok = value is not None and math.isfinite(value) and value <= limit
        judged[name] = {"limit": float(limit), "value": value, "pass": bool(ok), "source": source}
    return judged


def _signal_words(sig):
    """How a reason names an oscillation signal: "FPA tracking error", "pitch rate q", "elevator
    command", ..., with "fault-free twin: " for ``nominal_*``."""
    twin = sig.startswith("nominal_")
    base = sig[len("nominal_") :] if twin else sig
    words = {"fpa_error": "FPA tracking error", "q": "pitch rate q"}.get(
        base, base.replace("_cmd", " command")
    )
    return ("fault-free twin: " if twin else "") + words


def _describe_oscillation(values, sig, unit, windows):
    amp = values.get(f"{sig}_osc_amplitude_{unit}")
    freq = values.get(f"{sig}_osc_freq_hz")
    growth = values.get(f"{sig}_osc_growth")
    shown_unit = "deg/s" if unit == "deg_s" else "deg"
    if amp is None:
        return "not measured"
    if not amp:
        return "no sustained oscillation"
    where = (
        f" over the last {N_CYCLES} cycles (found in the last {windows[sig]:.0f} s)"
        if sig in windows
        else ""
    )
    return (
        f"oscillates +-{amp:.3g} {shown_unit} at {freq:.3g} Hz, "
        f"{'growing' if growth > 0 else 'decaying'} {100 * abs(growth):.0f} % a cycle{where}"
    )


def oscillation_summary(values, windows=None):
    """Signal -> one sentence on its sustained oscillation (amplitude, frequency, growth, window) or
    "no sustained oscillation", for the airframe and the twin; for the report and the CLI."""
    windows = windows or {}
    return {
        p + sig: _describe_oscillation(values, p + sig, unit, windows)
        for p in ("", "nominal_")
        for sig, (unit, _, _) in OSC_SIGNALS.items()
    }


def _limit_words(name, judged, unit):
    limit, source = judged["limit"], judged["source"]
    if name.endswith("_osc_growth"):
        return f"the {100 * limit:g} % a cycle growth limit ({source})"
    return f"the {limit:g} {'deg/s' if unit == 'deg_s' else 'deg'} amplitude limit ({source})"


def _authority_reason(prefix, s, judged, values, limits):
    lo, hi = _limit(limits, s, "min_rad"), _limit(limits, s, "max_rad")
    travel = (
        ""
        if lo is None or hi is None
        else f" ({lo * DEG_PER_RAD:.3g} to {hi * DEG_PER_RAD:+.3g} deg)"
    )
    value = judged["value"]
    excess = values.get(f"{prefix}{s}_cmd_beyond_travel_max_deg")
    by = "" if excess is None else f", by up to {excess:.3g} deg"
    shown = "n/a" if value is None else f"{100 * value:.1f} %"
    return (
        f"{'fault-free twin: ' if prefix else ''}{s} command beyond its travel{travel} for "
        f"{shown} of "
        f"the flight{by}: above the {100 * judged['limit']:g} % limit ({judged['source']})"
    )


def failure_reasons(status, thresholds, values, limits=None, twins=None, windows=None):
    """What failed the run, in words: its status, the fault-free twin's, each threshold missed (an
    oscillation named by signal, amplitude, frequency and growth, one sentence per signal; a command
    excess by surface, fraction and size)."""
    reasons = []
    if status.get("status", "ok") != "ok":
        reasons.append(f"run {status.get('status')}: {status.get('reason', '')}".rstrip(": "))
    nominal = (twins or {}).get("nominal")
    if isinstance(nominal, dict) and nominal.get("status", "ok") != "ok":
        reasons.append(
            f"fault-free twin {nominal.get('status')}: {nominal.get('reason', '')}".rstrip(": ")
        )
    summary = oscillation_summary(values, windows)
    failed = {name: j for name, j in thresholds.items() if not j["pass"]}
    worded = {
        p + n
        for p in ("", "nominal_")
        for sig, (unit, _, _) in OSC_SIGNALS.items()
        for n in (f"{sig}_osc_amplitude_{unit}", f"{sig}_osc_growth")
    }
    worded |= {f"{p}{s}_cmd_beyond_travel_fraction" for p in ("", "nominal_") for s in SURFACES}
    for name, j in failed.items():
        if name not in worded:
            shown = "n/a" if j["value"] is None else f"{j['value']:.4g}"
            reasons.append(
                f"threshold {name} = {shown} exceeds its limit {j['limit']:g} ({j['source']})"
            )
    for prefix in ("", "nominal_"):
        for sig, (unit, _, _) in OSC_SIGNALS.items():
            key = prefix + sig
            names = [n for n in (f"{key}_osc_amplitude_{unit}", f"{key}_osc_growth") if n in failed]
            if names:
                reasons.append(
                    f"{_signal_words(key)} {summary[key]}: above "
                    + " and ".join(_limit_words(n, failed[n], unit) for n in names)
                )
        for s in SURFACES:
            name = f"{prefix}{s}_cmd_beyond_travel_fraction"
            if name in failed:
                reasons.append(_authority_reason(prefix, s, failed[name], values, limits))
    return reasons


def chatter_verdict(values, limits=None):
    """Per surface: chatter of the surface (``detected``) and of its command (``command_detected``),
    with the numbers behind each verdict. (Slower oscillations: :func:`oscillation_metrics`.)"""
    verdict = {}
    for s in SURFACES:
        mean = values.get(f"{s}_chatter_reversals_per_s")
        cmd_mean = values.get(f"{s}_cmd_chatter_reversals_per_s")
        peak = values.get(f"{s}_chatter_peak_reversals_per_s")
        cmd_peak = values.get(f"{s}_cmd_chatter_peak_reversals_per_s")
        threshold = chatter_threshold_rad_s(_limit(limits, s, "rate_limit_rad_s"))
        verdict[s] = {
            "detected": bool(peak is not None and peak > CHATTER_PEAK_LIMIT_PER_S),
            "peak_reversals_per_s": peak,
            "mean_reversals_per_s": mean,
            "rate_threshold_deg_s": threshold * DEG_PER_RAD,
            "command_mean_reversals_per_s": cmd_mean,
            "command_detected": bool(cmd_peak is not None and cmd_peak > CHATTER_PEAK_LIMIT_PER_S),
            "command_peak_reversals_per_s": cmd_peak,
            "command_rate_threshold_deg_s": CHATTER_RATE_THRESHOLD_RAD_S * DEG_PER_RAD,
            "peak_limit_per_s": CHATTER_PEAK_LIMIT_PER_S,
            "window_s": CHATTER_WINDOW_S,
        }
    return verdict


def rate_bound_warnings(values, surface_limits=None):
    """One sentence per surface at its rate limit for more than ``RATE_BOUND_WARNING_FRACTION`` of
    the
    flight (``values``: the surface metrics; ``surface_limits`` as for :func:`compute_metrics`)."""
    out = []
    for s in SURFACES:
        fraction = values.get(f"{s}_rate_saturation_fraction")
        limit = _limit(surface_limits, s, "rate_limit_rad_s")
        if fraction is None or limit is None or fraction <= RATE_BOUND_WARNING_FRACTION:
            continue
        out.append(
            f"{s} at its rate limit ({limit * DEG_PER_RAD:.3g} deg/s) for {100 * fraction:.0f} % "
            "of the "
            f"flight: the commands ask more than this actuator gives, and the design model has no "
            f"actuator dynamics (see scenarios/README.md, choosing the flight configuration)"
        )
    return out


def compute_metrics(table, scenario, status=None, surface_limits=None, twins=None):
    """All metrics of a run, thresholds judged, JSON-ready.

    Parameters
    ----------
    table : pandas.DataFrame
        The run's time series (``time_s``, ``plant.*``, ``ref.*``, ``nominal.*``, ...; radians).
    scenario : cosim.config.scenario.Scenario or None
        For the thresholds, the expected outcome and the airspeed command (trim airspeed) when the
        table has no ``ref.vtas_mps``.
    status : dict, optional
        ``{"status": "ok"|"diverged"|"failed", "reason": str, "time_s": float}`` from the loop.
    surface_limits : mapping, optional
        Surface -> limits (``min_rad``, ``max_rad``, ``rate_limit_rad_s``) as flown, for the
        saturation fractions and the command authority.
    twins : dict, optional
        ``{"nominal": {status, reason, time_s}, ...}``: a fault-free twin that did not fly to the
        end fails the run.

    Returns
    -------
    dict
        ``status``, ``reason``, ``status_time_s``, every name in ``METRIC_NAMES``, ``chatter``
        (verdict per surface), ``oscillation`` (signal -> sentence), ``warnings`` (sentences, see
        :func:`rate_bound_warnings`), ``thresholds`` ({limit, value, pass, source} each, the
        scenario's and the defaults it does not override), ``twin_healthy``, ``failure_reasons``
        (sentences), ``passed`` (status ok, every threshold met, twin healthy), ``expect`` and
        ``as_expected`` (``passed`` matches the scenario's expectation).
    """
    status = dict(status or {"status": "ok"})
    values = run_metrics(table, None if scenario is None else scenario.initial.vtas_mps)
    windows = {}
    for s in SURFACES:
        values.update(surface_metrics(table, s, surface_limits))
    for prefix in ("", "nominal_"):
        osc, found_in = oscillation_metrics(table, prefix)
        values.update(osc)
        windows.update(found_in)
        values.update(authority_metrics(table, surface_limits, prefix))
    thresholds = judge_thresholds(
        values, {} if scenario is None else scenario.threshold_map(), DEFAULT_THRESHOLDS
    )
    reasons = failure_reasons(status, thresholds, values, surface_limits, twins, windows)
    nominal = (twins or {}).get("nominal")
    twin_healthy = not (isinstance(nominal, dict) and nominal.get("status", "ok") != "ok") and all(
        j["pass"] for n, j in thresholds.items() if n.startswith("nominal_")
    )
    passed = (
        status.get("status") == "ok"
        and all(j["pass"] for j in thresholds.values())
        and twin_healthy
    )
    expect = "pass" if scenario is None else scenario.expect
    t = _column(table, "time_s")
    out = {
        "status": status.get("status", "ok"),
        "reason": status.get("reason", ""),
        "status_time_s": status.get("time_s"),
        "duration_flown_s": None if t is None else float(np.nanmax(t)),
    }
    out.update(values)
    out["chatter"] = chatter_verdict(values, surface_limits)
    out["oscillation"] = oscillation_summary(values, windows)
    out["warnings"] = rate_bound_warnings(values, surface_limits)
    out["thresholds"] = thresholds
    out["twin_healthy"] = bool(twin_healthy)
    out["failure_reasons"] = reasons
    out["passed"] = bool(passed)
    out["expect"] = expect
    out["as_expected"] = bool(passed == (expect == "pass"))
    return out
