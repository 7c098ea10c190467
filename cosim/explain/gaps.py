"""Gaps between two flights of the ladder, each effect's share, and the dominant effect.

A gap is ``|a - b|`` per controller tick over the ticks both flights reached (a rung that stopped
early is compared up to its stop); its max and RMS are in degrees for angles and m/s for airspeed.
An effect's share is its FPA RMS gap over the sum of every effect's FPA RMS gap in the same view, so
the shares of a view add up to 1: a measure of which assumption moves the flight-path angle, the
output the paper's law tracks. The dominant effect is the one with the largest share.
"""

import math

import numpy as np

from cosim.infra.units import DEG_PER_RAD

#: signal -> (name in the gap keys, unit suffix, scale from the signal's unit).
_GAP_SIGNALS = {
    "fpa_rad": ("fpa", "deg", DEG_PER_RAD),
    "alpha_rad": ("alpha", "deg", DEG_PER_RAD),
    "vtas_mps": ("vtas", "mps", 1.0),
    "elevator_rad": ("elevator", "deg", DEG_PER_RAD),
    "stabilizer_rad": ("stabilizer", "deg", DEG_PER_RAD),
}
#: What the shares are taken of.
SHARE_BASIS = "fpa_rms_gap_deg"


def gap_keys(signals=tuple(_GAP_SIGNALS)):
    """The gap keys of ``signals``: ``<name>_max_gap_<unit>``, ``<name>_rms_gap_<unit>`` each."""
    keys = []
    for signal in signals:
        name, unit, _ = _GAP_SIGNALS[signal]
        keys += [f"{name}_max_gap_{unit}", f"{name}_rms_gap_{unit}"]
    return keys


def gaps(a, b, signals=tuple(_GAP_SIGNALS)):
    """Max and RMS of ``|a - b|`` per signal, over the ticks where both are finite.

    Parameters
    ----------
    a, b : mapping of signal name -> ndarray
        Two flights' signals per controller tick (rad, m/s).

    Returns
    -------
    dict
        :func:`gap_keys` -> float (deg or m/s), NaN where the flights share no tick.
    """
    out = {}
    for signal in signals:
        name, unit, scale = _GAP_SIGNALS[signal]
        diff = np.asarray(a[signal], dtype=float) - np.asarray(b[signal], dtype=float)
        diff = np.abs(diff[np.isfinite(diff)]) * scale
        out[f"{name}_max_gap_{unit}"] = float(diff.max()) if diff.size else math.nan
        out[f"{name}_rms_gap_{unit}"] = (
            float(np.sqrt(np.mean(diff * diff))) if diff.size else math.nan
        )
    return out


def with_shares(entries):
    """``entries`` (dicts with :data:`SHARE_BASIS`) with ``share`` set, and the dominant one's name.

    A share is None when the basis is not finite; with no finite basis, or every gap zero, there is
    no dominant effect (None).
    """
    basis = [e[SHARE_BASIS] for e in entries]
    total = sum(v for v in basis if math.isfinite(v))
    for entry, value in zip(entries, basis):
        entry["share"] = value / total if math.isfinite(value) and total > 0.0 else None
    ranked = [e for e in entries if e["share"] is not None]
    dominant = max(ranked, key=lambda e: e["share"])["name"] if ranked else None
    return entries, dominant


def dominant_share(view):
    """``(name, share)`` of a view's dominant effect (``explain.json``'s ``closed_loop`` or
    ``lock_step``), ``(None, None)`` when it has none."""
    name = view.get("dominant")
    share = next((e["share"] for e in view.get("effects", ()) if e["name"] == name), None)
    return name, share
