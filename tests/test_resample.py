"""Resampling: band-limited signals against their analytic values at the output times.

The reference is the analytic signal evaluated at ``t_out`` (not another resampler). Edges
excluded: ``resample_edge_s`` at each end, the anti-aliasing filters' half-length (0.52 s for
1000 -> 50 Hz, asserted below to stay under 0.6 s); inside, the error bound is 1e-3 for signals of
total amplitude about 1 (the filters' passband ripple is about 1e-4 per stage).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gonioflow.filters import FilterInputError, resample
from gonioflow.filters.resample import resample_edge_s

RATES = [
    (1000.0, 50.0),     # integer ratio (default)
    (1000.0, 60.0),     # 3/50
    (1000.0, 48.0),     # 6/125
    (1000.0, 47.3),     # 473/10000
    (999.87, 50.0),     # a measured rate: not a small rational
    (1000.0, math.pi),  # irrational
    (50.0, 1000.0),     # upsampling
    (100.0, 120.0),     # 6/5 up
    (1000.0, 500.0),
]


def band_limited(b_hz):
    """Three sinusoids inside the passband 0 .. 0.8 B (amplitudes 0.3 each, offset 1)."""
    freqs = [0.11 * b_hz, 0.43 * b_hz, 0.79 * b_hz]

    def f(t):
        return 1.0 + sum(0.3 * np.sin(2 * np.pi * q * t + i) for i, q in enumerate(freqs))
    return f


@pytest.mark.parametrize(("fs_in", "fs_out"), RATES)
def test_band_limited_signal_matches_analytic_values(fs_in, fs_out):
    edge = resample_edge_s(fs_in_hz=fs_in, fs_out_hz=fs_out)   # 8 s at pi Hz out
    duration = max(30.0, 6 * edge)
    t = np.arange(0, duration, 1 / fs_in)
    f = band_limited(min(fs_in, fs_out) / 2)
    t_out, y = resample(f(t), fs_in_hz=fs_in, fs_out_hz=fs_out)
    inside = (t_out >= edge) & (t_out <= t[-1] - edge)
    assert inside.sum() > 0.5 * t_out.size
    assert np.abs(y[inside] - f(t_out[inside])).max() < 1e-3


@pytest.mark.parametrize(("fs_in", "fs_out"), RATES)
def test_output_times_start_at_zero_and_stop_at_or_before_the_last_input(fs_in, fs_out):
    n = 12_345
    t_out, y = resample(np.zeros(n), fs_in_hz=fs_in, fs_out_hz=fs_out)
    last_in = (n - 1) / fs_in
    assert t_out[0] == 0.0
    np.testing.assert_array_equal(t_out, np.arange(t_out.size) / fs_out)
    assert t_out[-1] <= last_in + 1e-12
    assert t_out[-1] + 1 / fs_out > last_in
    assert y.shape == t_out.shape


def test_default_edge_is_short():
    assert resample_edge_s(fs_in_hz=1000, fs_out_hz=50) < 0.6


@pytest.mark.parametrize(("fs_in", "fs_out"), [(1000.0, 50.0), (1000.0, 48.0), (999.87, 50.0)])
def test_a_ramp_is_kept_exactly_even_at_the_ends(fs_in, fs_out):
    # a linear-phase FIR of unit DC gain keeps a line, and the odd extension of a line is the
    # same line: a misalignment of the output times or too short a padding would show here.
    # Tolerance: the polyphase branches' DC gains are 1 to about 1e-5 (passband ripple), so
    # 5e-4 on a line reaching 38; a shift of one input sample would be 7e-3.
    t = np.arange(0, 5, 1 / fs_in)
    t_out, y = resample(3.0 + 7.0 * t, fs_in_hz=fs_in, fs_out_hz=fs_out)
    np.testing.assert_allclose(y, 3.0 + 7.0 * t_out, rtol=0, atol=5e-4)


@pytest.mark.parametrize(("fs_out", "freqs"), [
    (50.0, [25.5, 30.0, 40.0, 100.0, 333.0, 499.0]),
    (48.0, [24.5, 26.0, 47.0, 480.0]),
    (60.0, [30.5, 45.0, 59.0, 120.0]),
])
def test_no_aliasing_above_the_new_nyquist(fs_out, freqs):
    # components above fs_out / 2 must come out at least 80 dB down (amplitude 1 -> < 1e-4)
    fs_in = 1000.0
    t = np.arange(0, 20, 1 / fs_in)
    edge = resample_edge_s(fs_in_hz=fs_in, fs_out_hz=fs_out)
    for f_hz in freqs:
        t_out, y = resample(np.sin(2 * np.pi * f_hz * t + 0.7), fs_in_hz=fs_in, fs_out_hz=fs_out)
        inside = (t_out >= edge) & (t_out <= t[-1] - edge)
        assert np.abs(y[inside]).max() < 1e-4, f_hz


def test_channels_and_axis():
    fs_in = 1000.0
    t = np.arange(0, 6, 1 / fs_in)
    x = np.column_stack([np.sin(2 * np.pi * 1.3 * t), 5 + np.cos(2 * np.pi * 0.4 * t)])
    t_out, y = resample(x, fs_in_hz=fs_in, fs_out_hz=60)
    for c in range(2):
        _, yc = resample(x[:, c], fs_in_hz=fs_in, fs_out_hz=60)
        np.testing.assert_allclose(y[:, c], yc, rtol=0, atol=1e-12)
    _, y_t = resample(x.T, fs_in_hz=fs_in, fs_out_hz=60, axis=1)
    np.testing.assert_allclose(y_t, y.T, rtol=0, atol=1e-12)
    assert y.shape == (t_out.size, 2)


def test_equal_rates_give_a_copy_and_short_signals_work():
    x = np.arange(10.0)
    t_out, y = resample(x, fs_in_hz=100, fs_out_hz=100)
    np.testing.assert_array_equal(y, x)
    assert y is not x
    np.testing.assert_allclose(t_out, np.arange(10) / 100)
    t1, y1 = resample(np.array([4.0]), fs_in_hz=1000)
    assert t1.tolist() == [0.0] and y1 == pytest.approx([4.0])
    t2, y2 = resample(np.full(30, 2.5), fs_in_hz=1000)        # shorter than the filters
    assert t2.tolist() == [0.0, 0.02] and np.allclose(y2, 2.5)


@pytest.mark.parametrize("fs_out", [0.0, -50.0, float("nan"), float("inf")])
def test_refuses_bad_output_rate(fs_out):
    with pytest.raises(FilterInputError, match="fs_out_hz"):
        resample(np.zeros(100), fs_in_hz=1000, fs_out_hz=fs_out)


def test_refusals():
    with pytest.raises(FilterInputError, match="fs_in_hz"):
        resample(np.zeros(100), fs_in_hz=0)
    with pytest.raises(FilterInputError, match="no samples"):
        resample(np.zeros(0), fs_in_hz=1000)
    with pytest.raises(FilterInputError, match="index 3"):
        resample(np.array([0, 1, 2, np.nan, 4.0]), fs_in_hz=1000)
