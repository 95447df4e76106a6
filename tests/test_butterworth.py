"""Butterworth low-pass: documented magnitude and -3 dB points, zero phase, streaming = batch.

Independent sources: the analytic digital Butterworth magnitude
|H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_d / fs))^(2N)) (bilinear transform with
pre-warping), squared for two passes; and amplitudes/phases measured by least-squares fits of
sinusoids pushed through the filters, not scipy's frequency-response helpers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal as sps

from gonioflow.filters import (
    FilterInputError,
    StreamingLowpass,
    causal_lowpass,
    lowpass,
    lowpass_sos,
)
from gonioflow.filters.butterworth import half_power_hz, lowpass_min_samples

SETTINGS = [(1000.0, 6.0, 5), (50.0, 6.0, 5), (100.0, 10.0, 2), (1000.0, 20.0, 3)]


def analytic_power(f_hz, fs_hz, design_hz, order):
    """One pass of the pre-warped digital Butterworth, |H|^2."""
    ratio = np.tan(np.pi * np.asarray(f_hz) / fs_hz) / math.tan(math.pi * design_hz / fs_hz)
    return 1.0 / (1.0 + ratio ** (2 * order))


def fitted(y, t, f_hz):
    """Amplitude and phase (of sin(2 pi f t + phase)) by least squares."""
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])
    (s, c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(s, c), math.atan2(c, s)


def measured_gain_db(fs_hz, f_hz, filt, duration_s=20.0):
    t = np.arange(0, duration_s, 1 / fs_hz)
    y = filt(np.sin(2 * np.pi * f_hz * t))
    mid = (t > 4) & (t < duration_s - 4)          # away from the ends (padding transients)
    amp, _ = fitted(y[mid], t[mid], f_hz)
    return 20 * math.log10(amp)


@pytest.mark.parametrize(("fs", "fc", "order"), SETTINGS)
def test_sos_matches_analytic_butterworth_magnitude(fs, fc, order):
    sos = lowpass_sos(fs_hz=fs, cutoff_hz=fc, order=order)
    assert sos.shape == (math.ceil(order / 2), 6)
    f = np.linspace(0.01, 0.45 * fs, 400)
    _, h = sps.sosfreqz(sos, worN=f, fs=fs)
    expected = analytic_power(f, fs, fc, order)
    keep = expected > 1e-10        # above -100 dB, where relative comparison is meaningful
    np.testing.assert_allclose(np.abs(h[keep]) ** 2, expected[keep], rtol=1e-6)


@pytest.mark.parametrize(("fs", "fc", "order"), SETTINGS)
def test_zero_phase_is_minus_6_db_at_cutoff_and_minus_3_db_at_documented_point(fs, fc, order):
    def filt(x):
        return lowpass(x, fs_hz=fs, cutoff_hz=fc, order=order)

    # at the cutoff: two passes of a -3.01 dB filter, -6.02 dB
    assert measured_gain_db(fs, fc, filt) == pytest.approx(20 * math.log10(0.5), abs=0.1)
    # the -3 dB point, from the analytic two-pass response solved by hand:
    # (1 + r^(2N))^2 = 2  =>  r = (sqrt(2) - 1)^(1/(2N)) on the pre-warped frequency
    r = (math.sqrt(2) - 1) ** (1 / (2 * order))
    f3 = fs / math.pi * math.atan(r * math.tan(math.pi * fc / fs))
    assert half_power_hz(fs_hz=fs, cutoff_hz=fc, order=order) == pytest.approx(f3, rel=1e-12)
    assert measured_gain_db(fs, f3, filt) == pytest.approx(-10 * math.log10(2), abs=0.1)


def test_default_minus_3_db_point_is_5_49_hz_at_1_khz():
    assert half_power_hz(fs_hz=1000, cutoff_hz=6.0, order=5) == pytest.approx(5.494, abs=5e-4)


@pytest.mark.parametrize(("fs", "fc", "order"), SETTINGS)
def test_winter_correction_puts_minus_3_db_at_cutoff(fs, fc, order):
    def filt(x):
        return lowpass(x, fs_hz=fs, cutoff_hz=fc, order=order, winter_correction=True)

    assert measured_gain_db(fs, fc, filt) == pytest.approx(-10 * math.log10(2), abs=0.1)
    # the design frequency moved up by Winter's factor on the pre-warped frequency
    c = (2 ** 0.5 - 1) ** (1 / (2 * order))
    design = fs / math.pi * math.atan(math.tan(math.pi * fc / fs) / c)
    sos = lowpass_sos(fs_hz=fs, cutoff_hz=fc, order=order, winter_correction=True)
    _, h = sps.sosfreqz(sos, worN=[fc], fs=fs)
    assert abs(h[0]) ** 2 == pytest.approx(analytic_power(fc, fs, design, order), rel=1e-9)


def test_winter_factor_for_second_order_is_winters_0_802():
    # Winter's textbook value for a 2nd-order filter run twice
    fs, fc = 1000.0, 6.0
    sos = lowpass_sos(fs_hz=fs, cutoff_hz=fc, order=2, winter_correction=True)
    plain = lowpass_sos(fs_hz=fs, cutoff_hz=fc / 0.802, order=2)
    np.testing.assert_allclose(sos, plain, rtol=2e-3)


def test_causal_is_minus_3_db_at_cutoff_and_correction_is_no_op_for_one_pass():
    def filt(x):
        return causal_lowpass(x, fs_hz=1000, cutoff_hz=6.0)

    assert measured_gain_db(1000, 6.0, filt) == pytest.approx(-10 * math.log10(2), abs=0.1)
    np.testing.assert_array_equal(
        lowpass_sos(fs_hz=1000, zero_phase=False, winter_correction=True),
        lowpass_sos(fs_hz=1000, zero_phase=False),
    )


@pytest.mark.parametrize("f_hz", [0.5, 2.0, 5.0, 6.0, 9.0])
def test_zero_phase_on_a_sinusoid(f_hz):
    fs = 1000.0
    t = np.arange(0, 20, 1 / fs)
    x = np.sin(2 * np.pi * f_hz * t + 0.3)
    y = lowpass(x, fs_hz=fs)
    mid = (t > 4) & (t < 16)
    _, phase_in = fitted(x[mid], t[mid], f_hz)
    _, phase_out = fitted(y[mid], t[mid], f_hz)
    assert abs(phase_out - phase_in) < 1e-6
    # the causal filter, for contrast, lags
    _, phase_causal = fitted(causal_lowpass(x, fs_hz=fs)[mid], t[mid], f_hz)
    lag = (phase_in - phase_causal) % (2 * np.pi)
    assert 0.1 < lag < 2 * np.pi - 0.1


def test_zero_lag_by_cross_correlation_of_a_broadband_signal():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(size=20000))
    x -= np.polyval(np.polyfit(np.arange(x.size), x, 1), np.arange(x.size))
    y = lowpass(x, fs_hz=1000)
    xc = sps.correlate(y - y.mean(), x - x.mean(), mode="full")
    assert int(np.argmax(xc)) - (x.size - 1) == 0


def test_padding_keeps_the_ends_close_as_documented():
    # module docs: 0.7 Hz, 30 deg sinusoid, 6 Hz at 1 kHz: ends bent by ~0.04 deg with
    # three-period odd padding, versus ~0.35 deg with scipy's default 18 samples
    t = np.arange(0, 10, 1 / 1000)
    x = 30 * np.sin(2 * np.pi * 0.7 * t + 0.4) + 10
    ours = np.abs(lowpass(x, fs_hz=1000) - x)
    scipy_default = np.abs(sps.sosfiltfilt(lowpass_sos(fs_hz=1000), x) - x)
    assert ours.max() < 0.05
    assert scipy_default.max() > 0.3


def test_filters_along_the_given_axis_like_each_column():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2000, 3))
    by_column = np.column_stack([lowpass(x[:, i], fs_hz=1000) for i in range(3)])
    np.testing.assert_allclose(lowpass(x, fs_hz=1000), by_column, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lowpass(x.T, fs_hz=1000, axis=1), by_column.T, rtol=0, atol=1e-12)
    # integer counts are accepted
    counts = np.round(rng.normal(32768, 50, 2000)).astype(np.int64)
    np.testing.assert_allclose(lowpass(counts, fs_hz=1000), lowpass(counts * 1.0, fs_hz=1000))


# ---- refusals -------------------------------------------------------------------------------

@pytest.mark.parametrize("cutoff", [25.0, 30.0, 0.0, -1.0, float("nan")])
def test_refuses_cutoff_at_or_above_nyquist_or_not_positive(cutoff):
    with pytest.raises(FilterInputError, match="cutoff_hz"):
        lowpass(np.zeros(100), fs_hz=50, cutoff_hz=cutoff)
    with pytest.raises(ValueError, match="cutoff_hz"):
        StreamingLowpass(fs_hz=50, cutoff_hz=cutoff)


def test_nyquist_message_names_it():
    with pytest.raises(FilterInputError, match="at or above the Nyquist frequency 25 Hz"):
        lowpass_sos(fs_hz=50, cutoff_hz=25)


@pytest.mark.parametrize("order", [0, -2, 2.5, True])
def test_refuses_bad_order(order):
    with pytest.raises(FilterInputError, match="order"):
        lowpass(np.zeros(1000), fs_hz=1000, order=order)


@pytest.mark.parametrize("fs", [0, -1000, float("inf")])
def test_refuses_bad_rate(fs):
    with pytest.raises(FilterInputError, match="fs_hz"):
        lowpass(np.zeros(1000), fs_hz=fs)


def test_refuses_too_short_and_states_the_minimum():
    assert lowpass_min_samples(fs_hz=1000) == 501
    lowpass(np.zeros(501), fs_hz=1000)          # the minimum is accepted
    with pytest.raises(FilterInputError, match=r"too short.*500 samples.*at least 501 samples"):
        lowpass(np.zeros(500), fs_hz=1000)
    with pytest.raises(FilterInputError, match="at least 26 samples"):
        lowpass(np.zeros((25, 3)), fs_hz=50)
    with pytest.raises(FilterInputError, match="too short"):
        lowpass(np.zeros(0), fs_hz=1000)


def test_refuses_non_finite_and_names_the_first_index():
    x = np.zeros(2000)
    x[1234] = np.nan
    x[1500] = np.inf
    with pytest.raises(FilterInputError, match="at index 1234"):
        lowpass(x, fs_hz=1000)
    x2 = np.zeros((2000, 2))
    x2[77, 1] = np.inf
    with pytest.raises(FilterInputError, match=r"index \(77, 1\)"):
        causal_lowpass(x2, fs_hz=1000)


def test_refuses_non_numeric():
    with pytest.raises(FilterInputError, match="real numbers"):
        lowpass(np.array(["a"] * 1000), fs_hz=1000)
    with pytest.raises(FilterInputError, match="real numbers"):
        lowpass(np.zeros(1000, dtype=complex), fs_hz=1000)


# ---- causal and streaming ---------------------------------------------------------------------

def test_zero_state_starts_from_zero_first_starts_in_steady_state():
    x = np.full(300, 40.0)
    zero = causal_lowpass(x, fs_hz=1000, initial_value=None)
    assert abs(zero[0]) < 1e-3 and zero.max() > 44.0       # rises from 0 and overshoots
    first = causal_lowpass(x, fs_hz=1000, initial_value="first")
    np.testing.assert_allclose(first, 40.0, rtol=1e-12)
    np.testing.assert_array_equal(causal_lowpass(x, fs_hz=1000), first)  # the default
    given_value = causal_lowpass(x, fs_hz=1000, initial_value=40.0)
    np.testing.assert_array_equal(given_value, first)


def test_causal_zero_state_equals_plain_sosfilt():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(3000, 2))
    sos = lowpass_sos(fs_hz=1000, zero_phase=False)
    np.testing.assert_allclose(causal_lowpass(x, fs_hz=1000, initial_value=None),
                               sps.sosfilt(sos, x, axis=0),
                               rtol=1e-12, atol=1e-15)


def _chunked(filt, x, sizes):
    out, i = [], 0
    for s in sizes:
        out.append(filt.process(x[i:i + s]))
        i += s
    out.append(filt.process(x[i:]))
    return np.concatenate(out, axis=0)


@settings(max_examples=150, deadline=None)
@given(
    sizes=st.lists(st.integers(0, 40), max_size=60),
    n_channels=st.sampled_from([1, 3]),
    one_d=st.booleans(),
    initial=st.sampled_from([None, "first", 12.5]),
    seed=st.integers(0, 2**32 - 1),
)
def test_streaming_equals_batch_causal_bit_for_bit(sizes, n_channels, one_d, initial, seed):
    rng = np.random.default_rng(seed)
    n = 700
    x = 30 + rng.normal(0, 5, (n, n_channels))
    if one_d and n_channels == 1:
        x = x[:, 0]
    batch = causal_lowpass(x, fs_hz=1000, initial_value=initial)
    f = StreamingLowpass(fs_hz=1000, n_channels=n_channels, initial_value=initial)
    streamed = _chunked(f, x, sizes)
    assert streamed.shape == x.shape
    assert np.array_equal(streamed, batch)
    # reset gives the same again
    f.reset()
    assert np.array_equal(_chunked(f, x, sizes[::-1]), batch)


def test_streaming_size_one_chunks_and_per_channel_initial_values():
    rng = np.random.default_rng(9)
    x = rng.normal(size=(200, 2)) + [10.0, -20.0]
    f = StreamingLowpass(fs_hz=100, cutoff_hz=10, order=3, n_channels=2,
                         initial_value=[10.0, -20.0])
    streamed = np.concatenate([f.process(x[i:i + 1]) for i in range(200)])
    batch = causal_lowpass(x, fs_hz=100, cutoff_hz=10, order=3, initial_value=[10.0, -20.0])
    assert np.array_equal(streamed, batch)


def test_streaming_refuses_bad_chunks_and_keeps_its_state():
    f = StreamingLowpass(fs_hz=1000, n_channels=2, initial_value="first")
    first = f.process(np.ones((10, 2)))
    state = f.state
    with pytest.raises(FilterInputError, match=r"shape \(n, 2\)"):
        f.process(np.ones((5, 3)))
    with pytest.raises(FilterInputError, match=r"shape \(n, 2\)"):
        f.process(np.ones(5))
    with pytest.raises(FilterInputError, match="index"):
        f.process(np.array([[1.0, np.nan]]))
    assert np.array_equal(f.state, state)
    assert f.process(np.zeros((0, 2))).shape == (0, 2)
    np.testing.assert_allclose(first, 1.0)
    with pytest.raises(FilterInputError, match="initial_value"):
        StreamingLowpass(fs_hz=1000, initial_value="last")
    with pytest.raises(FilterInputError, match="n_channels"):
        StreamingLowpass(fs_hz=1000, n_channels=0)
