"""Where the linear design model stops describing the aeroplane.

A run's table holds the airframe's response (``plant.*``) and the lock-step linear prediction
(``linear.*``): the paper's linear model driven by the same surface positions and EPR from the same
start, so the gap between them is model error and nonlinearity alone. This module finds when that
gap first leaves a stated tolerance band, by how much, and the flight condition then; and, over a
sweep of FPA-step amplitudes or fault magnitudes, the amplitude at which the prediction error
exceeds a stated bound (the validity envelope). Flying that sweep is orchestration:
:mod:`cosim.runs.sweep`.

Every function here is a pure function of tables and numbers.
"""

import math

import numpy as np

from cosim.analysis.metrics import POSITION_SATURATION_TOL_RAD, RATE_SATURATION_FRACTION
from cosim.infra.units import DEG_PER_RAD, RAD_PER_DEG
from cosim.plants.interface import SURFACES

#: Signals compared, as (airframe column, lock-step linear column, unit label for degrees-scaled
# output).
SIGNALS = {
    "fpa": ("plant.fpa_rad", "linear.fpa_rad"),
    "q": ("plant.q_rad_s", "linear.q_rad_s"),
    "vtas": ("plant.vtas_mps", "linear.vtas_mps"),
    "alpha": ("plant.alpha_rad", "linear.alpha_rad"),
}

#: The stated tolerance bands (column units) inside which the linear model "describes the
# aeroplane". : FPA: 10 % of the paper's 3 deg command step (Section 4.1), i.e. 0.3 deg; alpha the
# same 0.3 deg (the : FPA and alpha errors are of one size in a short-period response); q: 0.5
# deg/s,
# about a tenth of the : peak pitch rate of a prefiltered 3 deg step; airspeed: 1 m/s, about 1 % of
# the 92.6 m/s design speed.
DEFAULT_BANDS = {
    "fpa": 0.3 * RAD_PER_DEG,
    "q": 0.5 * RAD_PER_DEG,
    "vtas": 1.0,
    "alpha": 0.3 * RAD_PER_DEG,
}

#: Default bound for the sweep's envelope: the maximum FPA prediction error, in degrees (same 10 %
# of 3 deg).
DEFAULT_BOUND_DEG = 0.3

#: Saturation is judged as the run's metrics judge it (one report cannot contradict itself):
# rate-saturated : at RATE_SATURATION_FRACTION of the rate limit, position-saturated within
# POSITION_SATURATION_TOL_RAD of a stop.


def _angle(signal):
    return signal in ("fpa", "q", "alpha")


def _to_report_units(signal, value):
    """Degrees (or deg/s) for angles, SI otherwise; None stays None."""
    if value is None or not math.isfinite(value):
        return value
    return value * DEG_PER_RAD if _angle(signal) else value


def surface_rates(table, surface):
    """The surface's rate, rad/s: backward difference of ``plant.<surface>_rad`` over ``time_s``."""
    pos = np.asarray(table[f"plant.{surface}_rad"], dtype=float)
    t = np.asarray(table["time_s"], dtype=float)
    rate = np.zeros_like(pos)
    if pos.size > 1:
        rate[1:] = np.diff(pos) / np.diff(t)
    return rate


def flight_condition(table, index, limits=None, window_s=1.0):
    """The flight condition at row ``index``: deviations from trim (the first row) and saturation.

    Parameters
    ----------
    table : pandas.DataFrame
        A run table (``plant.*`` absolute values, radians).
    index : int
        Row.
    limits : dict, optional
        surface -> object or dict with ``min_rad``, ``max_rad``, ``rate_limit_rad_s``. Without it,
        saturation is not judged (reported as None).
    window_s : float
        Saturation is also reported over the ``window_s`` seconds before the moment.

    Returns
    -------
    dict
        ``time_s``, ``dV_mps``, ``dh_m``, ``dalpha_deg``, ``depr``, and per surface
        ``position_deg``, ``rate_deg_s``, ``rate_saturated``, ``position_saturated`` (at the moment)
        and the same two ``..._in_window``.
    """
    t = np.asarray(table["time_s"], dtype=float)
    cond = {"time_s": float(t[index])}
    for key, column, scale in (
        ("dV_mps", "plant.vtas_mps", 1.0),
        ("dh_m", "plant.altitude_m", 1.0),
        ("dalpha_deg", "plant.alpha_rad", DEG_PER_RAD),
        ("depr", "plant.epr", 1.0),
    ):
        if column in table:
            values = np.asarray(table[column], dtype=float)
            cond[key] = float((values[index] - values[0]) * scale)
    window = (t >= t[index] - window_s) & (t <= t[index])
    for surface in SURFACES:
        column = f"plant.{surface}_rad"
        if column not in table:
            continue
        pos = np.asarray(table[column], dtype=float)
        rate = surface_rates(table, surface)
        info = {
            "position_deg": float(pos[index] * DEG_PER_RAD),
            "rate_deg_s": float(rate[index] * DEG_PER_RAD),
            "rate_saturated": None,
            "position_saturated": None,
            "rate_saturated_in_window": None,
            "position_saturated_in_window": None,
        }
        lim = (limits or {}).get(surface)
        if lim is not None:
            get = (lambda k: lim[k]) if isinstance(lim, dict) else (lambda k: getattr(lim, k))
            lo, hi, rate_limit = (
                float(get("min_rad")),
                float(get("max_rad")),
                float(get("rate_limit_rad_s")),
            )
            margin = POSITION_SATURATION_TOL_RAD
            at_rate = np.abs(rate) >= RATE_SATURATION_FRACTION * rate_limit
            at_stop = (pos <= lo + margin) | (pos >= hi - margin)
            info.update(
                rate_saturated=bool(at_rate[index]),
                position_saturated=bool(at_stop[index]),
                rate_saturated_in_window=bool(at_rate[window].any()),
                position_saturated_in_window=bool(at_stop[window].any()),
            )
        cond[surface] = info
    return cond


def signal_departure(table, signal, band):
    """Where one signal first leaves the band around its lock-step linear prediction.

    Returns None when the table does not record the signal's pair, else ``{signal, band,
    first_exit_index, first_exit_time_s, error_at_exit, max_abs_error, time_of_max_s, rms_error}``
    (column units; exit fields None when it never leaves). A non-finite airframe value counts as
    outside the band.
    """
    plant_col, linear_col = SIGNALS[signal]
    if plant_col not in table or linear_col not in table:
        return None
    t = np.asarray(table["time_s"], dtype=float)
    err = np.asarray(table[plant_col], dtype=float) - np.asarray(table[linear_col], dtype=float)
    outside = ~(np.abs(err) <= band)
    finite = np.isfinite(err)
    first = int(np.argmax(outside)) if outside.any() else None
    i_max = int(np.nanargmax(np.abs(np.where(finite, err, np.nan)))) if finite.any() else None
    return {
        "signal": signal,
        "band": float(band),
        "first_exit_index": first,
        "first_exit_time_s": None if first is None else float(t[first]),
        "error_at_exit": None if first is None else float(err[first]),
        "max_abs_error": None if i_max is None else float(abs(err[i_max])),
        "time_of_max_s": None if i_max is None else float(t[i_max]),
        "rms_error": float(np.sqrt(np.mean(err[finite] ** 2))) if finite.any() else None,
    }


def departure(table, bands=None, limits=None):
    """The linearization-validity summary of one run.

    Parameters
    ----------
    table : pandas.DataFrame
        Run table with ``time_s``, ``plant.*`` and ``linear.*`` columns.
    bands : dict, optional
        signal -> band half-width in column units (default :data:`DEFAULT_BANDS`).
    limits : dict, optional
        Surface limits for the saturation flags (see :func:`flight_condition`).

    Returns
    -------
    dict
        ``signals``: per recorded signal its departure (in report units: deg, deg/s, m/s),
        ``first``: the earliest exit over all signals (signal, time, error) or None, and
        ``condition``: the flight condition at that moment (None when the response never leaves its
        bands).
    """
    bands = dict(DEFAULT_BANDS, **(bands or {}))
    signals, first = {}, None
    for signal in SIGNALS:
        dep = signal_departure(table, signal, bands[signal])
        if dep is None:
            continue
        if dep["first_exit_index"] is not None and (
            first is None or dep["first_exit_index"] < first["first_exit_index"]
        ):
            first = dep
        signals[signal] = _report_units(dep)
    if "fpa" not in signals:
        raise KeyError(
            "run table has no plant.fpa_rad / linear.fpa_rad pair: no lock-step prediction recorded"
        )
    condition = (
        None if first is None else flight_condition(table, first["first_exit_index"], limits)
    )
    return {
        "signals": signals,
        "first": None if first is None else _report_units(first),
        "condition": condition,
        "units": {"fpa": "deg", "q": "deg/s", "vtas": "m/s", "alpha": "deg"},
    }


def _report_units(dep):
    out = dict(dep)
    for key in ("band", "error_at_exit", "max_abs_error", "rms_error"):
        out[key] = _to_report_units(dep["signal"], dep[key])
    return out


def prediction_error_deg(table):
    """Max and RMS of |plant.fpa - linear.fpa| over a run, degrees (NaN when the run produced
    none)."""
    dep = signal_departure(table, "fpa", math.inf)
    if dep is None or dep["max_abs_error"] is None:
        return math.nan, math.nan
    return dep["max_abs_error"] * DEG_PER_RAD, dep["rms_error"] * DEG_PER_RAD


def validity_envelope(amplitudes, errors, bound):
    """The amplitude at which the prediction error first exceeds ``bound``.

    ``amplitudes`` are taken in the order given, which is the order of increasing severity: FPA
    steps 0.5 -> 10 deg, a runaway target 1 -> 3 deg, an effectiveness 0.9 -> 0.3. Between the last
    point inside the bound and the first outside, the crossing is interpolated linearly. A
    non-finite error (a diverged run) counts as outside.

    Returns
    -------
    dict
        ``envelope`` (amplitude, or None when no point exceeds the bound), ``kind``: ``"crossed"``,
        ``"below_range"`` (the least severe point already exceeds it; envelope = that amplitude as a
        bound) or ``"above_range"`` (never exceeded; valid at least up to ``at_least``, the last
        point).
    """
    a = np.asarray(amplitudes, dtype=float)
    e = np.asarray(errors, dtype=float)
    outside = ~(e <= bound)
    if not outside.any():
        return {
            "envelope": None,
            "kind": "above_range",
            "at_least": float(a[-1]),
            "bound": float(bound),
        }
    i = int(np.argmax(outside))
    if i == 0:
        return {"envelope": float(a[0]), "kind": "below_range", "bound": float(bound)}
    if np.isfinite(e[i]):
        frac = (bound - e[i - 1]) / (e[i] - e[i - 1])
        crossing = a[i - 1] + frac * (a[i] - a[i - 1])
    else:
        crossing = a[
            i
        ]  # a diverged point: the crossing lies between a[i-1] and a[i]; report the upper end
    return {
        "envelope": float(crossing),
        "kind": "crossed",
        "between": [float(a[i - 1]), float(a[i])],
        "bound": float(bound),
    }
