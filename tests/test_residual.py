"""Winter's residual analysis against the analytic residual of a known signal plus white noise.

The analytic residual at cutoff fc, for sum_i A_i sin(2 pi f_i t) + white noise sigma filtered by
the two-pass Butterworth of power response G(f) = 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^(2N))
(amplitude response G for two passes):
    R(fc)^2 = sum_i (A_i^2 / 2) (1 - G(f_i))^2 + sigma^2 (2 / fs) int_0^(fs/2) (1 - G(f))^2 df.
Applying Winter's procedure (line through the upper half, intercept, crossing) to that curve gives
the expected noise floor and cutoff, which the measurement must reproduce.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from gonioflow.filters import FilterInputError, residual_analysis
from gonioflow.filters.residual import _crossing, default_cutoffs_hz

FS = 1000.0
AMPS = [(20.0, 1.0), (5.0, 3.0)]           # (amplitude, frequency in Hz)
SIGMA = 0.5


def power_gain(f, fc, order=5):
    return 1 / (1 + (np.tan(np.pi * f / FS) / np.tan(np.pi * fc / FS)) ** (2 * order))


def analytic_rms(fc):
    signal = sum(a * a / 2 * (1 - power_gain(f, fc)) ** 2 for a, f in AMPS)
    noise = SIGMA**2 * 2 / FS * quad(lambda f: (1 - power_gain(f, fc)) ** 2, 0, FS / 2,
                                     limit=200, points=[fc])[0]
    return np.sqrt(signal + noise)


def winter(cut, rms):
    tail = cut >= 0.5 * (cut[0] + cut[-1])
    slope, intercept = np.polyfit(cut[tail], rms[tail], 1)
    i = int(np.flatnonzero(rms <= intercept)[0])
    c = cut[i - 1] + (rms[i - 1] - intercept) * (cut[i] - cut[i - 1]) / (rms[i - 1] - rms[i])
    return intercept, c


def make_signal(seed=0, duration=60.0):
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration, 1 / FS)
    return sum(a * np.sin(2 * np.pi * f * t + i) for i, (a, f) in enumerate(AMPS)) + rng.normal(
        0, SIGMA, t.size)


def test_curve_floor_and_cutoff_match_the_analytic_expectation():
    res = residual_analysis(make_signal(), fs_hz=FS)
    cut = res.cutoffs_hz
    np.testing.assert_array_equal(cut, default_cutoffs_hz(FS))
    expected = np.array([analytic_rms(c) for c in cut])
    np.testing.assert_allclose(res.rms_residual, expected, rtol=0.03)
    floor, suggested = winter(cut, expected)
    assert res.noise_floor == pytest.approx(floor, rel=0.03)
    assert res.noise_floor == pytest.approx(SIGMA, rel=0.05)      # Winter: intercept ~ sigma
    assert res.suggested_cutoff_hz == pytest.approx(suggested, abs=0.25)
    assert 3.0 < res.suggested_cutoff_hz < 6.0                   # above the highest component
    assert res.tail_slope < 0 and res.note == ""


def test_more_noise_suggests_a_lower_cutoff():
    rng = np.random.default_rng(1)
    base = make_signal(seed=2)
    noisier = base + rng.normal(0, 2.0, base.size)
    low = residual_analysis(noisier, fs_hz=FS).suggested_cutoff_hz
    high = residual_analysis(base, fs_hz=FS).suggested_cutoff_hz
    assert low < high


def test_no_crossing_gives_none_and_says_why():
    cut = np.array([1.0, 2.0, 3.0, 4.0])
    rms = np.array([1.0, 0.8, 0.7, 0.65])
    assert _crossing(cut, rms, 1.2)[0] is None and "lowest cutoff" in _crossing(cut, rms, 1.2)[1]
    assert _crossing(cut, rms, 0.5)[0] is None and "never" in _crossing(cut, rms, 0.5)[1]
    assert _crossing(cut, rms, 0.9)[0] == pytest.approx(1.5)


def test_refusals():
    with pytest.raises(FilterInputError, match="one channel"):
        residual_analysis(np.zeros((5000, 2)), fs_hz=FS)
    with pytest.raises(FilterInputError, match="increasing"):
        residual_analysis(np.zeros(5000), fs_hz=FS, cutoffs_hz=[5, 4, 3, 2])
    with pytest.raises(FilterInputError, match="Nyquist"):
        residual_analysis(np.zeros(5000), fs_hz=50, cutoffs_hz=[1, 5, 10, 25])
    with pytest.raises(FilterInputError, match="too short"):
        residual_analysis(np.zeros(100), fs_hz=FS)  # even 25 Hz needs 121 samples
    # a short signal is analysed from the lowest cutoff it is long enough for (0.5 Hz needs 6 s)
    short = residual_analysis(make_signal(duration=2.0), fs_hz=FS)
    assert short.cutoffs_hz[0] >= 1.5 and short.cutoffs_hz[0] < 2.0
    with pytest.raises(FilterInputError, match="fewer than 2"):
        residual_analysis(make_signal(duration=10.0), fs_hz=FS, tail_start_hz=24.9)
