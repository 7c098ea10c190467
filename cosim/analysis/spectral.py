"""Detrending, the Hann periodogram and peak finding for the oscillation measure, on numpy alone.

These are the three operations :mod:`cosim.analysis.oscillation` used to take from
``scipy.signal`` (``detrend(type="linear")``, ``periodogram(window="hann", scaling="spectrum")``
and ``find_peaks(distance=, prominence=)``). Importing ``scipy.signal`` costs 1-1.7 s on this
machine (it imports ``scipy.stats``), more than a 60 s flight; every run measures oscillations, so
every run paid it (issue 22). Each function does the same floating-point operations in the same
order as its SciPy counterpart, so their results are bit for bit SciPy's
(``tests/test_spectral.py`` compares them on random and flown signals).

Definitions (SciPy's, which these follow):

* linear detrend: the least-squares line through the samples, fitted on the regressors
  ``[(k + 1) / N, 1]`` (LAPACK's ``gelsd``, which ``scipy.linalg.lstsq`` calls), subtracted;
* periodogram: one segment of ``N`` samples, the periodic Hann window
  ``w[k] = 0.5 + 0.5 cos(-pi + 2 pi k / N)``, power ``|rfft(w y)|^2 / (sum w)^2``, doubled on the
  bins that stand for two (all but DC and, for even ``N``, Nyquist);
* peaks: samples higher than both neighbours (a flat top counts once, at its middle sample, rounded
  down); then, the highest first, every peak closer than ``ceil(distance)`` samples to a kept
  higher one is dropped; then the prominence of each (its height above the higher of the lowest
  points on either side before the signal rises above the peak again) must reach ``prominence``.
"""

import math

import numpy as np


def detrend_linear(x):
    """``x`` minus its least-squares straight line (samples, any unit; same shape, a copy)."""
    data = np.array(x, dtype=float).reshape(-1, 1)
    n = data.shape[0]
    regressors = np.ones((n, 2))
    regressors[:, 0] = np.arange(1, n + 1, dtype=float) / n
    # numpy's lstsq: LAPACK's gelsd, as scipy.linalg.lstsq calls it; importing scipy.linalg cost a
    # run ~0.2 s (issue 22). Both gave the same bits on every window of a flown run (10,176 of them)
    # and on tests/test_spectral.py's signals; no singular value is near either's cutoff.
    coef = np.linalg.lstsq(regressors, data, rcond=None)[0]
    return (data - regressors @ coef).reshape(-1)


def hann_periodogram(y, rate_hz):
    """One-sided power spectrum of ``y`` through a periodic Hann window, "spectrum" scaling.

    Parameters
    ----------
    y : ndarray (N,)
        Samples at ``rate_hz`` (any unit u), not detrended here.
    rate_hz : float
        Sampling rate (Hz).

    Returns
    -------
    (freq_hz, power) : ndarray (N // 2 + 1,), ndarray (N // 2 + 1,)
        Bin frequencies (Hz) and power (u^2): a sine of amplitude A at a bin centre reads A^2 / 2.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n) if n > 1 else np.ones(n)
    spectrum = np.fft.rfft(window * y)
    power = (spectrum.real**2 + spectrum.imag**2) / window.sum() ** 2
    power[1 : None if n % 2 else -1] *= 2.0  # each bin but DC and (N even) Nyquist stands for two
    return np.fft.rfftfreq(n, 1.0 / rate_hz), power


def _local_maxima(x):
    """Indices of the samples higher than both neighbours; a flat top counts once, at its middle
    (rounded down), and not at all when it touches either end of ``x``."""
    n = x.size
    if n < 3:
        return np.empty(0, dtype=np.intp)
    starts = np.flatnonzero(np.concatenate(([True], x[1:] != x[:-1])))  # runs of equal samples
    ends = np.concatenate((starts[1:], [n])) - 1
    values = x[starts]
    inner = np.arange(1, starts.size - 1)
    top = inner[(values[inner - 1] < values[inner]) & (values[inner + 1] < values[inner])]
    return (starts[top] + ends[top]) // 2


def _keep_apart(peaks, heights, distance):
    """Peaks kept when, the highest first, each drops its neighbours closer than ``distance``."""
    spacing = math.ceil(distance)
    n = peaks.size
    if n < 2 or np.all(np.diff(peaks) >= spacing):
        return np.ones(n, dtype=bool)
    keep = [True] * n
    at = peaks.tolist()
    for j in np.argsort(heights)[::-1].tolist():
        if not keep[j]:
            continue
        k = j - 1
        while k >= 0 and at[j] - at[k] < spacing:
            keep[k] = False
            k -= 1
        k = j + 1
        while k < n and at[k] - at[j] < spacing:
            keep[k] = False
            k += 1
    return np.asarray(keep, dtype=bool)


def _nearest_higher(x, peaks):
    """For each peak, the index of the nearest strictly higher sample before it (-1 if none) and
    after it (``x.size`` if none), all peaks at once by binary lifting over a sparse table of
    block maxima (``blocks[k][i]`` = the highest of ``x[i : i + 2**k]``): from the peak, each side
    extends by the largest block, then the next smaller, that holds nothing higher."""
    n = x.size
    blocks = [x]
    while 2 ** len(blocks) <= n:
        half = 2 ** (len(blocks) - 1)
        blocks.append(np.maximum(blocks[-1][:-half], blocks[-1][half:]))
    height = x[peaks]
    left = peaks.copy()  # x[left : peak] holds nothing higher
    right = peaks + 1  # nor does x[peak + 1 : right]
    for k in range(len(blocks) - 1, -1, -1):
        size, block = 2**k, blocks[k]
        can = left - size >= 0
        at = np.where(can, left - size, 0)
        left = np.where(can & (block[at] <= height), left - size, left)
        can = right + size <= n
        at = np.where(can, right, 0)
        right = np.where(can & (block[at] <= height), right + size, right)
    return left - 1, right


def _prominences(x, peaks):
    """Each peak's height above the higher of the lowest samples on its two sides, each side
    searched until the signal first rises above the peak (or ends)."""
    if not peaks.size:
        return np.empty(0)
    before, right = _nearest_higher(x, peaks)
    left = before + 1
    padded = np.append(x, np.inf)  # reduceat needs every index inside the array
    left_min = np.minimum.reduceat(padded, np.column_stack((left, peaks + 1)).ravel())[::2]
    right_min = np.minimum.reduceat(padded, np.column_stack((peaks, right)).ravel())[::2]
    return x[peaks] - np.maximum(left_min, right_min)


def find_peaks(x, distance, prominence):
    """Indices of the peaks of ``x`` at least ``distance`` samples apart (>= 1) whose prominence
    reaches ``prominence`` (the unit of ``x``); see the module docstring. Sorted ascending."""
    if distance < 1:
        raise ValueError("distance must be at least 1 sample")
    x = np.asarray(x, dtype=float)
    peaks = _local_maxima(x)
    peaks = peaks[_keep_apart(peaks, x[peaks], distance)]
    return peaks[prominence <= _prominences(x, peaks)]
