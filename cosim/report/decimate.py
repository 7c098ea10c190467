"""Series thinned to what a figure's pixels can show, every extremum kept.

A 600 s run at 120 Hz is 72 000 samples a line; its panel is a few hundred pixels wide. Drawing
every sample (and placing a "best" legend, which tests every vertex) costs time for nothing a
reader can see. :func:`plot_indices` keeps, in each bucket of samples (one bucket per pixel
column), the first and last sample, the lowest and the highest, so the drawn line passes through
every local extreme and covers exactly the band the full series covers in that column: peaks,
steps, a single-sample spike and a chatter band look as they do at full resolution. A bucket
holding a non-finite sample keeps it, so a gap in the line stays a gap.
"""

import numpy as np

#: Buckets per pixel column of the axes (each keeps up to four samples).
BUCKETS_PER_PIXEL = 1


def plot_indices(values, buckets):
    """Indices of ``values`` to draw with ``buckets`` buckets (sorted, unique).

    Parameters
    ----------
    values : ndarray (N,)
        The series as it will be drawn (after any unit scaling).
    buckets : int
        Number of buckets, e.g. the axes' width in pixels times :data:`BUCKETS_PER_PIXEL`.

    Returns
    -------
    ndarray of int or slice
        ``slice(None)`` when ``N`` is at most four samples a bucket (nothing to gain).
    """
    values = np.asarray(values, dtype=float)
    n = values.size
    buckets = max(int(buckets), 1)
    if n <= 4 * buckets:
        return slice(None)
    size = -(-n // buckets)  # samples a bucket (the last one may hold fewer)
    rows = -(-n // size)
    padded = np.full(rows * size, np.nan)
    padded[:n] = values
    grid = padded.reshape(rows, size)
    finite = np.isfinite(grid)
    start = np.arange(rows) * size
    low = np.argmin(np.where(finite, grid, np.inf), axis=1)
    high = np.argmax(np.where(finite, grid, -np.inf), axis=1)
    keep = [start, start + low, start + high, np.minimum(start + size, n) - 1]
    gaps = ~finite
    gaps[-1, n - start[-1] :] = False  # the padding is no gap
    has_gap = gaps.any(axis=1)
    if has_gap.any():
        keep.append((start + np.argmax(gaps, axis=1))[has_gap])
    return np.unique(np.concatenate(keep))


def buckets_for(ax, dpi):
    """Buckets for a line in ``ax``: its width in pixels at ``dpi`` (the PNG's resolution) times
    :data:`BUCKETS_PER_PIXEL`."""
    width_px = ax.get_position().width * ax.figure.get_figwidth() * dpi
    return int(np.ceil(width_px * BUCKETS_PER_PIXEL))


def plot(ax, t, y, *args, dpi, **kwargs):
    """``ax.plot(t, y, ...)`` of the samples :func:`plot_indices` keeps at ``ax``'s width."""
    y = np.asarray(y, dtype=float)
    keep = plot_indices(y, buckets_for(ax, dpi))
    return ax.plot(np.asarray(t, dtype=float)[keep], y[keep], *args, **kwargs)
