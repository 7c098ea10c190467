"""The numpy replacements of scipy.signal (issue 22) against scipy.signal itself.

``cosim.analysis.spectral`` (detrend, Hann periodogram, find_peaks), the lock-step replay's
first-order recursion and the zero-order hold used to come from ``scipy.signal``; importing it cost
a run 1-1.7 s. These tests import it to show the replacements give SciPy's results: bit for bit
(detrend, peaks, recursion, ZOH) or to the last few bits (the periodogram, whose FFT path differs:
only its largest bin and that bin's size are used, as a frequency and a prominence floor).
"""

import numpy as np
import pytest
from scipy import signal

from cosim.analysis import spectral
from cosim.infra.discretize import zoh
from cosim.plants.linear_plant import _first_order_modes

RATE_HZ = 120.0


def _signals(seed, count):
    """Noise, quantized noise (flat tops), drifting sines and clipped sines (long flat tops)."""
    rng = np.random.default_rng(seed)
    for trial in range(count):
        n = int(rng.integers(3, 2500))
        t = np.arange(n) / RATE_HZ
        kind = trial % 4
        if kind == 0:
            x = rng.normal(size=n)
        elif kind == 1:
            x = np.round(rng.normal(size=n), 1)
        elif kind == 2:
            x = np.sin(2 * np.pi * rng.uniform(0.05, 5) * t) + 0.01 * rng.normal(size=n) + 0.3 * t
        else:
            x = np.clip(np.sin(2 * np.pi * 0.7 * t) * rng.uniform(0.5, 3), -1, 1)
        yield x, float(rng.uniform(1, 40)), float(rng.choice([0.0, 0.01, 0.5, 2.0]))


def test_detrend_is_scipys_bit_for_bit():
    for x, _, _ in _signals(1, 200):
        assert np.array_equal(spectral.detrend_linear(x), signal.detrend(x, type="linear"))


def test_the_periodogram_is_scipys_to_round_off():
    for x, _, _ in _signals(2, 200):
        f, p = signal.periodogram(x, fs=RATE_HZ, window="hann", detrend=False, scaling="spectrum")
        f2, p2 = spectral.hann_periodogram(x, RATE_HZ)
        assert np.array_equal(f, f2)
        np.testing.assert_allclose(p2, p, rtol=1e-9, atol=1e-13 * p.max())


def test_a_sine_at_a_bin_centre_reads_half_its_amplitude_squared():
    t = np.arange(1200) / RATE_HZ
    f, p = spectral.hann_periodogram(0.7 * np.sin(2 * np.pi * 3.0 * t), RATE_HZ)
    i = int(np.argmax(p))
    assert f[i] == pytest.approx(3.0)
    assert p[i] == pytest.approx(0.7**2 / 2, rel=1e-9)


def test_peaks_are_scipys_with_distance_and_prominence():
    for x, distance, prominence in _signals(3, 400):
        for y in (x, -x):
            expected = signal.find_peaks(y, distance=distance, prominence=prominence)[0]
            assert np.array_equal(spectral.find_peaks(y, distance, prominence), expected)


def test_peaks_of_a_long_noisy_signal_are_scipys():
    x = np.random.default_rng(4).normal(size=72_000)  # a 600 s flight's worth of samples
    expected = signal.find_peaks(x, distance=3.3, prominence=0.5)[0]
    assert np.array_equal(spectral.find_peaks(x, 3.3, 0.5), expected)


def test_flat_tops_count_once_at_their_middle_and_not_at_the_ends():
    x = np.array([0, 1, 1, 1, 0, 2, 2, 0, 3, 3], dtype=float)
    assert spectral.find_peaks(x, 1, 0.0).tolist() == [2, 5]
    assert signal.find_peaks(x, distance=1)[0].tolist() == [2, 5]


def test_a_distance_below_one_sample_is_refused():
    with pytest.raises(ValueError):
        spectral.find_peaks(np.zeros(5), 0.5, 0.0)


def test_the_modal_recursion_is_lfilters_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(100):
        pole = complex(*rng.uniform(-1, 1, 2)) * rng.uniform(0.5, 0.999)
        inputs = (
            rng.normal(size=int(rng.integers(1, 3000))) * complex(*rng.normal(size=2))
        ).astype(complex)
        initial = pole * complex(*rng.normal(size=2))
        expected = signal.lfilter([1.0], [1.0, -pole], inputs, zi=[initial])[0]
        assert np.array_equal(np.asarray(_first_order_modes(pole, inputs, initial)), expected)


def test_the_zero_order_hold_is_cont2discretes_bit_for_bit():
    rng = np.random.default_rng(6)
    for n, m in ((4, 3), (5, 2), (13, 3), (1, 1)):
        a, b = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        phi, gam, _, _, _ = signal.cont2discrete(
            (a, b, np.zeros((0, n)), np.zeros((0, m))), 1 / 120, method="zoh"
        )
        computed = zoh(a, b, 1 / 120)  # computed and kept in the (session's) disk cache
        read = zoh(a, b, 1 / 120)  # read back from it
        for phi2, gam2 in (computed, read):
            assert np.array_equal(phi2, phi) and np.array_equal(gam2, gam)
        # The same layout too (what a product's bits may depend on).
        assert [x.strides for x in computed] == [x.strides for x in read]


def test_a_cached_zero_order_hold_is_recomputed_when_unreadable(monkeypatch, tmp_path):
    from cosim.infra import discretize

    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    a, b = np.array([[0.0, 1.0], [-2.0, -0.5]]), np.array([[0.0], [1.0]])
    expected = zoh(a, b, 0.01)
    (entry,) = (tmp_path / "zoh").glob("*.npy")
    entry.write_bytes(b"not an array")
    again = zoh(a, b, 0.01)
    assert all(np.array_equal(x, y) for x, y in zip(again, expected))
    np.save(entry, np.zeros((3, 3)))  # another shape: not this discretization's
    assert all(np.array_equal(x, y) for x, y in zip(zoh(a, b, 0.01), expected))
    monkeypatch.setenv("COSIM_DESIGN_CACHE", "off")
    assert discretize._path(a, b, 0.01) is None
