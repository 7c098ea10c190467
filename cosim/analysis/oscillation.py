"""Sustained oscillations in a sampled signal: amplitude, frequency and growth, measured over
windows.

Pure functions of numpy arrays; nothing here knows about runs, surfaces or units (the caller passes
a signal in its own unit and gets amplitudes back in that unit).

The measure looks at the *end* of a signal, over windows of the last ``WINDOW_LADDER_S`` seconds
(20 s, 40 s, 80 s, ... up to the whole signal). In each window:

1. the window is detrended (a straight line removed: a drifting trim is not an oscillation);
2. the dominant frequency ``f0`` is the highest bin of a Hann-windowed periodogram in the band
   from ``n_cycles / window`` (so ``n_cycles`` cycles fit in the window) to the Nyquist rate;
3. the extrema of the detrended window are found (:func:`cosim.analysis.spectral.find_peaks`,
   SciPy's ``find_peaks`` rule without importing ``scipy.signal``) at least ~0.6 of a half period of
   ``f0`` apart and with a prominence of at least the amplitude ``f0`` has in the
   periodogram times ``PROMINENCE_FRACTION`` (so jitter riding on a larger swing is not an
   extremum), and never below ``min_amplitude`` (so round-off is not an oscillation); consecutive
   maxima or minima keep the more extreme;
4. the last ``n_cycles`` cycles (``2 n_cycles`` half swings between alternating extrema) are a
   *sustained oscillation* when they reach the end of the window (the last extremum within two
   half periods of it), their half periods agree within ``PERIOD_TOLERANCE`` of their median, and
   their swings within a factor ``1 / SWING_RATIO_MIN`` of each other.

A transient is told apart by step 4: a step response (a second-order mode of damping ratio
ζ ≥ 0.1 loses at least 90 % of its amplitude over four cycles, exp(-2π·0.1·4) = 0.08) has fewer
than ``2 n_cycles`` swings above the floor, or swings that shrink by more than the allowed factor;
manoeuvres commanded at irregular times do not have a consistent period.

Of the windows in which a sustained oscillation is found, the one with the largest amplitude is
reported. The lowest frequency that can be seen is about ``n_cycles + 1`` cycles over the length of
the signal (``2 n_cycles + 1`` extrema must fit, the last with a descent after it: 0.02 Hz, the
phugoid band, needs ~250 s of flight; a 60 s flight sees 0.08 Hz and faster); the highest is the
Nyquist rate (an oscillation at half the sampling rate alternates sample by sample and is still
found).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.analysis.spectral import detrend_linear, find_peaks, hann_periodogram

#: Cycles a sustained oscillation must show, consistent in period and swing. Four: a damped
#: transient with ζ ≥ 0.1 cannot keep its swing within SWING_RATIO_MIN over them (see above), and a
#: flight's commanded manoeuvres (four FPA steps in the paper series) are fewer and irregular.
N_CYCLES = 4
#: Window lengths (s) tried, from the end of the signal; the whole signal is tried too. 20 s holds
#: four cycles of anything at 0.2 Hz or faster; each doubling halves the lowest frequency seen.
WINDOW_LADDER_S = (20.0, 40.0, 80.0, 160.0, 320.0)
#: Periods must agree within 30 % of their median: a limit cycle banging between stops keeps
#: its period within a few per cent; manoeuvre-driven extrema (steps 10-20 s apart) do not.
PERIOD_TOLERANCE = 0.3
#: Smallest swing over the largest among the last N_CYCLES cycles: 1/3 admits growth or decay up to
#: ~35 % a cycle (3 = 1.35^3.5) and rejects a mode damped by ζ ≥ 0.1 (0.73 per half swing, 0.11 over
#: seven half swings).
SWING_RATIO_MIN = 1.0 / 3.0
#: An extremum's prominence must reach this fraction of the periodogram amplitude of f0 (a sine of
#: amplitude A has extrema of prominence 2 A; jitter riding on it far less). A half rather than one:
#: the last extremum before the window's end has only the descent left in the window as its base.
PROMINENCE_FRACTION = 0.5
#: Extrema closer than this fraction of a half period of the periodogram's peak are one extremum:
#: the extrema of a sustained oscillation are a half period apart, 0.6 leaves room for the
#: periodogram's frequency resolution and for an uneven (rate-limited, sawtooth-like) waveform.
PEAK_DISTANCE_FRACTION = 0.6


@dataclass(frozen=True)
class Oscillation:
    """A sustained oscillation found at the end of a signal.

    ``amplitude``: half the median peak-to-peak swing of the last cycles (the signal's unit);
    ``freq_hz``: the inverse of the median period; ``growth``: the fractional change of
    the swing per cycle fitted over the last cycles (0 = sustained, 0.1 = growing 10 % a cycle,
    negative = decaying); ``window_s``: the window it was found in; ``cycles``: cycles used.
    """

    amplitude: float
    freq_hz: float
    growth: float
    window_s: float
    cycles: int


def _alternating_extrema(y, distance, prominence):
    """Indices of alternating maxima and minima of ``y`` (consecutive same-kind: the more
    extreme)."""
    hi = find_peaks(y, distance, prominence)
    lo = find_peaks(-y, distance, prominence)
    idx = np.concatenate([hi, lo])
    kind = np.concatenate([np.ones(hi.size), -np.ones(lo.size)])
    order = np.argsort(idx, kind="stable")
    out, out_kind = [], []
    for i, k in zip(idx[order], kind[order]):
        if out and out_kind[-1] == k:
            if k * y[i] > k * y[out[-1]]:
                out[-1] = i
            continue
        out.append(int(i))
        out_kind.append(k)
    return np.asarray(out, dtype=int)


def _dominant(y, rate_hz, f_low_hz):
    """(frequency, amplitude) of the largest periodogram bin at or above ``f_low_hz``."""
    f, p = hann_periodogram(y, rate_hz)
    band = f >= f_low_hz
    if not band.any():
        return None, 0.0
    i = int(np.argmax(np.where(band, p, -np.inf)))
    # "spectrum" scaling: a sine of amplitude A at a bin centre reads A^2 / 2 (one-sided).
    return float(f[i]), float(np.sqrt(2.0 * p[i]))


def window_oscillation(x, rate_hz, min_amplitude, n_cycles=N_CYCLES):
    """The sustained oscillation at the end of one window, or None.

    Parameters
    ----------
    x : array_like
        The window's samples, uniformly spaced at ``rate_hz``, all finite.
    rate_hz : float
        Sampling rate (Hz); the Nyquist rate ``rate_hz / 2`` is the highest frequency searched.
    min_amplitude : float
        Amplitude (signal unit) below which nothing is an oscillation: the extrema's prominence
        floor is twice it.
    n_cycles : int
        Cycles required, consistent in period and swing (see the module docstring).

    Returns
    -------
    Oscillation or None
    """
    y = detrend_linear(x)
    span_s = y.size / rate_hz
    f0, a0 = _dominant(y, rate_hz, n_cycles / span_s)
    if f0 is None or f0 <= 0.0:
        return None
    half = rate_hz / (2.0 * f0)
    ext = _alternating_extrema(
        y,
        max(1.0, PEAK_DISTANCE_FRACTION * half),
        max(2.0 * min_amplitude, PROMINENCE_FRACTION * a0),
    )
    if ext.size < 2 * n_cycles + 1:
        return None
    ext = ext[-(2 * n_cycles + 1) :]
    # Full periods (maximum to maximum, minimum to minimum): a limit cycle between rate-limited
    # stops may rise and fall at different speeds, so its half periods differ.
    periods = (ext[2:] - ext[:-2]) / rate_hz
    swings = np.abs(np.diff(y[ext]))
    period = float(np.median(periods))
    if (y.size - 1 - ext[-1]) / rate_hz > period:
        return None  # it has stopped before the end of the window
    if np.max(np.abs(periods - period)) > PERIOD_TOLERANCE * period:
        return None
    if swings.min() < SWING_RATIO_MIN * swings.max() or np.median(swings) < 2.0 * min_amplitude:
        return None
    cycle_index = np.arange(swings.size) / 2.0  # a half swing is half a cycle
    slope = np.polyfit(cycle_index, np.log(swings), 1)[0]
    return Oscillation(
        amplitude=float(np.median(swings) / 2.0),
        freq_hz=1.0 / period,
        growth=float(np.expm1(slope)),
        window_s=float(span_s),
        cycles=n_cycles,
    )


def sustained_oscillation(x, rate_hz, min_amplitude, n_cycles=N_CYCLES, windows_s=WINDOW_LADDER_S):
    """The largest sustained oscillation at the end of ``x`` over the windows tried, or None.

    Parameters
    ----------
    x : array_like
        Samples uniformly spaced at ``rate_hz`` (a run's table is: one row per controller tick).
        Non-finite samples end the signal (a diverged run's tail) and are dropped from the end;
        a signal with non-finite samples elsewhere is measured after its last one.
    rate_hz : float
        Sampling rate (Hz).
    min_amplitude : float
        See :func:`window_oscillation`.
    n_cycles : int
    windows_s : sequence of float
        Window lengths (s) from the end; the whole signal is tried as well.

    Returns
    -------
    Oscillation or None
        None when no window holds a sustained oscillation (or the signal is too short).
    """
    x = np.asarray(x, dtype=float)
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        finite = np.isfinite(x)
        last = np.nonzero(finite)[0]
        if not last.size:
            return None
        x = x[: last[-1] + 1]
        bad = np.nonzero(~np.isfinite(x))[0]
        if bad.size:
            x = x[bad[-1] + 1 :]
    total_s = x.size / rate_hz
    lengths = sorted({w for w in windows_s if w < total_s} | {total_s})
    best = None
    for w in lengths:
        n = int(round(w * rate_hz))
        if n < 4 * n_cycles + 2:  # fewer than two samples per half swing
            continue
        found = window_oscillation(x[-n:], rate_hz, min_amplitude, n_cycles)
        if found is not None and (best is None or found.amplitude > best.amplitude):
            best = found
    return best
