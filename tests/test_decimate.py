"""Series thinned to a figure's pixels (cosim/report/decimate.py, issue 22)."""

import numpy as np

from cosim.report.decimate import plot_indices


def test_a_short_series_is_drawn_whole():
    assert plot_indices(np.arange(40.0), 10) == slice(None)


def test_every_bucket_keeps_its_extremes_and_ends():
    rng = np.random.default_rng(0)
    y = rng.normal(size=72_000)
    keep = plot_indices(y, 500)
    assert keep[0] == 0 and keep[-1] == y.size - 1
    assert np.all(np.diff(keep) > 0)
    assert keep.size <= 4 * 500
    size = -(-y.size // 500)
    for start in range(0, y.size, size):
        bucket = y[start : start + size]
        kept = y[keep[(keep >= start) & (keep < start + size)]]
        assert kept.min() == bucket.min() and kept.max() == bucket.max()


def test_a_one_sample_spike_survives():
    y = np.zeros(50_000)
    y[12_345] = 7.0
    keep = plot_indices(y, 300)
    assert 12_345 in keep.tolist()


def test_a_gap_stays_a_gap():
    y = np.sin(np.arange(30_000) / 500.0)
    y[10_000:10_003] = np.nan  # inside one bucket
    y[20_000:] = np.nan  # a diverged tail
    kept = y[plot_indices(y, 200)]
    assert np.isnan(kept).any()
    assert np.nanmax(kept) == np.nanmax(y) and np.nanmin(kept) == np.nanmin(y)
    gap = np.flatnonzero(np.isnan(y[plot_indices(y, 200)]))
    assert gap.size >= 2  # the short gap and the tail
