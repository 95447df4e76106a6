"""Derivatives of noisy analytic signals against their analytic derivatives, both methods.

Error bounds, derived here rather than fitted: for x = A sin(2 pi f0 t) + white noise (sigma) at
fs, each method is a zero-phase linear smoother of amplitude response G(f) followed by exact
differentiation (the differentiator's own error is below 1e-6 at these frequencies), so the k-th
derivative's error has

- a bias of ``|1 - G(f0)| A (2 pi f0)^k`` (the smoother's loss at f0), and
- a noise part of standard deviation ``sigma sqrt((2 / fs) int_0^(fs/2) G(f)^2 (2 pi f)^(2k) df)``

with G the two-pass Butterworth ``1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^(2N))`` for
"filtered", and ``1 / (1 + (f / fc)^8)`` (the constant-jerk Wiener smoother) for "kalman". The
tests check the RMS error within 1 s of neither end against bias + noise: between 0.85 and 1.15
times the prediction for noisy signals (20 noise realisations, as 20 channels).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.integrate import quad

from gonioflow.filters import FilterInputError, derivatives
from gonioflow.filters._kalman import kalman_rts
from gonioflow.filters.derivatives import constant_jerk_model, kalman_settings, noise_std

A, F0 = 30.0, 0.8
W0 = 2 * np.pi * F0


def truth(t):
    return [A * W0 * np.cos(W0 * t), -A * W0**2 * np.sin(W0 * t), -A * W0**3 * np.cos(W0 * t)]


def gain(method, fs, fc=6.0, order=5):
    if method == "filtered":
        return lambda f: 1 / (1 + (np.tan(np.pi * f / fs) / np.tan(np.pi * fc / fs)) ** (2 * order))
    return lambda f: 1 / (1 + (f / fc) ** 8)


def predicted(method, fs, sigma, k):
    g = gain(method, fs)
    noise = sigma * math.sqrt(
        2 / fs * quad(lambda f: g(f) ** 2 * (2 * np.pi * f) ** (2 * k), 0, fs / 2,
                      limit=200, points=[6.0])[0])
    bias = abs(1 - g(F0)) * A * W0**k
    return bias, noise


@pytest.mark.parametrize("method", ["filtered", "kalman"])
@pytest.mark.parametrize("fs", [1000.0, 200.0])
def test_noisy_sinusoid_within_derived_bounds(method, fs):
    sigma = 0.1
    t = np.arange(0, 12, 1 / fs)
    rng = np.random.default_rng(2)
    x = A * np.sin(W0 * t)[:, None] + rng.normal(0, sigma, (t.size, 20))
    out = derivatives(x, fs, method=method)
    mid = (t >= 1) & (t <= t[-1] - 1)
    for k, (d, true) in enumerate(zip(out, truth(t), strict=True), start=1):
        assert d.shape == x.shape
        rms = np.sqrt(np.mean((d[mid] - true[mid, None]) ** 2))
        bias, noise = predicted(method, fs, sigma, k)
        assert 0.85 * noise < rms < bias + 1.15 * noise, (k, rms, bias, noise)


@pytest.mark.parametrize("method", ["filtered", "kalman"])
def test_noise_free_sinusoid_error_is_the_smoothers_bias(method):
    fs = 1000.0
    t = np.arange(0, 12, 1 / fs)
    out = derivatives(A * np.sin(W0 * t), fs, method=method)
    # 2 s from the ends here: at this precision the end padding's transient still shows at 1 s
    mid = (t >= 2) & (t <= t[-1] - 2)
    for k, (d, true) in enumerate(zip(out, truth(t), strict=True), start=1):
        bias, _ = predicted(method, fs, 0.0, k)
        # plus 1e-5 of the amplitude: the differentiator (< 1e-6 here) and what is left 2 s in
        # of the end padding's transient
        assert np.abs(d[mid] - true[mid]).max() < 1.05 * bias + 1e-5 * A * W0**k


@pytest.mark.parametrize("method", ["filtered", "kalman"])
def test_rest_to_rest_movement_is_right_up_to_the_ends(method):
    # minimum-jerk move 0 -> 40 deg in 2 s between 1 s rests: both ends are at rest, where
    # the end handling of either method is exact (module docs, "Ends")
    fs = 200.0
    t = np.arange(0, 4, 1 / fs)
    s = np.clip(t - 1, 0, 2) / 2
    x = 40 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v_true = 40 * (30 * s**2 - 60 * s**3 + 30 * s**4) / 2
    v, a, j = derivatives(x, fs, method=method)
    assert np.abs(v - v_true).max() < 0.01 * np.abs(v_true).max()
    assert np.abs(v[:20]).max() < 1e-3 and np.abs(v[-20:]).max() < 1e-3


def test_polynomials_are_differentiated_exactly_without_the_lowpass():
    fs = 50.0
    t = np.arange(0, 3, 1 / fs)
    v, a, j = derivatives(2 + 3 * t - t**2 + 0.5 * t**3, fs, cutoff_hz=None)
    np.testing.assert_allclose(v, 3 - 2 * t + 1.5 * t**2, atol=1e-8)
    np.testing.assert_allclose(a, -2 + 3 * t, atol=1e-7)
    np.testing.assert_allclose(j, 3.0, atol=1e-6)


def test_the_differentiator_is_accurate_at_50_hz_where_np_gradient_is_not():
    # 3 Hz at 50 Hz (0.06 fs): documented relative error of the 9-point differentiator < 1e-4
    # for velocity, 4e-5 jerk at 0.06 fs (see savgol response); np.gradient is ~1.2 % off
    fs, f = 50.0, 3.0
    t = np.arange(0, 10, 1 / fs)
    w = 2 * np.pi * f
    v, a, j = derivatives(np.sin(w * t), fs, cutoff_hz=None)
    mid = slice(10, -10)
    assert np.abs(v[mid] - w * np.cos(w * t[mid])).max() < 1e-4 * w
    assert np.abs(j[mid] + w**3 * np.cos(w * t[mid])).max() < 2e-3 * w**3
    grad = np.gradient(np.sin(w * t), 1 / fs)
    assert np.abs(grad[mid] - w * np.cos(w * t[mid])).max() > 1e-2 * w


def test_channels_match_one_by_one():
    rng = np.random.default_rng(8)
    t = np.arange(0, 3, 1 / 100)
    x = np.column_stack([np.sin(t), np.cos(2 * t)]) + rng.normal(0, 0.01, (t.size, 2))
    for method in ("filtered", "kalman"):
        both = derivatives(x, 100.0, method=method)
        for c in range(2):
            one = derivatives(x[:, c], 100.0, method=method)
            for d_both, d_one in zip(both, one, strict=True):
                np.testing.assert_allclose(d_both[:, c], d_one, rtol=1e-8, atol=1e-9)


# ---- the Kalman method against filterpy ------------------------------------------------------

def test_constant_jerk_q_is_filterpys_continuous_white_noise():
    for h, q in [(0.01, 3.0), (0.377, 0.377)]:
        _, ours = constant_jerk_model(h, q)
        np.testing.assert_allclose(ours, Q_continuous_white_noise(4, dt=h, spectral_density=q),
                                   rtol=1e-13)


def _filterpy(y, f, q, r, x0, p0):
    kf = KalmanFilter(dim_x=4, dim_z=1)
    kf.F, kf.Q, kf.H, kf.R = f, q, np.array([[1.0, 0, 0, 0]]), np.array([[r]])
    kf.x, kf.P = x0.reshape(4, 1).copy(), p0.copy()
    mu, cov, _, _ = kf.batch_filter(y)
    xs, _, _, _ = kf.rts_smoother(mu, cov)
    return mu.reshape(-1, 4), xs.reshape(-1, 4)


def test_fast_smoother_equals_filterpy_including_its_steady_state_part():
    fs, n = 100.0, 3000
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    y = 30 * np.sin(2 * np.pi * t) + rng.normal(0, 0.3, n)
    r = 0.09
    f, q = constant_jerk_model(1 / fs, r / fs * (2 * np.pi * 6) ** 8)
    x0 = np.array([y[0], 0, 0, 0.0])
    p0 = np.diag([100.0, 1e4, 1e6, 1e8])
    mu, xs = _filterpy(y, f, q, r, x0, p0)
    res = kalman_rts(y[:, None], f, q, np.array([1.0, 0, 0, 0]), r, x0[:, None], p0)
    assert res.n_transient < n // 2            # most samples went the fast, steady-state way
    for j in range(4):
        scale = np.abs(xs[:, j]).max()
        np.testing.assert_allclose(res.x_filter[j, :, 0], mu[:, j], rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(res.x_smooth[j, :, 0], xs[:, j], rtol=0, atol=1e-10 * scale)


def test_derivatives_kalman_equals_filterpy_in_physical_units():
    # the same model as derivatives(method="kalman") builds, in physical units, through filterpy
    fs, n = 100.0, 1500
    rng = np.random.default_rng(1)
    t = np.arange(n) / fs
    y = 20 + 10 * np.sin(2 * np.pi * 0.7 * t) + rng.normal(0, 0.05, n)
    s = kalman_settings(y, fs)
    r, q, fc = float(s.measurement_noise[0]), float(s.process_noise[0]), float(s.cutoff_hz[0])
    assert fc == 6.0 and q == pytest.approx(r / fs * (2 * np.pi * 6.0) ** 8, rel=1e-12)
    sigma, omega = math.sqrt(r), 2 * np.pi * fc
    spread = min(10 * max(np.ptp((y - y[0]) / sigma), 1.0), 1e4)    # the documented prior
    scale = np.diag([sigma * omega**d for d in range(4)])
    p0 = scale @ (spread**2 * np.eye(4)) @ scale
    f, qm = constant_jerk_model(1 / fs, q)
    _, xs = _filterpy(y, f, qm, r, np.array([y[0], 0, 0, 0.0]), p0)
    ours = derivatives(y, fs, method="kalman")
    for d in range(3):
        np.testing.assert_allclose(ours[d], xs[:, d + 1], rtol=0,
                                   atol=1e-7 * np.abs(xs[:, d + 1]).max())


def test_steady_state_smoother_is_half_gain_at_cutoff():
    # documented: gain 1/(1 + (f/fc)^8), a half at fc, zero phase; measured on a sinusoid
    for fs in (1000.0, 50.0):
        t = np.arange(0, 20, 1 / fs)
        x = np.sin(2 * np.pi * 6.0 * t)
        v, _, _ = derivatives(x, fs, method="kalman", measurement_noise=1e-4)
        mid = (t > 3) & (t < 17)
        basis = np.column_stack([np.cos(2 * np.pi * 6 * t[mid]), np.sin(2 * np.pi * 6 * t[mid])])
        (c, s_), *_ = np.linalg.lstsq(basis, v[mid], rcond=None)
        assert c / (2 * np.pi * 6) == pytest.approx(0.5, abs=2e-3)     # in phase with x'
        assert abs(s_) < 1e-3 * abs(c)


def test_noise_is_estimated_from_the_data_and_settings_are_consistent():
    rng = np.random.default_rng(6)
    t = np.arange(0, 20, 1 / 1000)
    x = np.column_stack([40 * np.sin(t), 10 * np.cos(3 * t)]) + rng.normal(0, [0.2, 0.05],
                                                                           (t.size, 2))
    np.testing.assert_allclose(noise_std(x), [0.2, 0.05], rtol=0.03)
    s = kalman_settings(x, 1000.0, cutoff_hz=4.0)
    np.testing.assert_allclose(s.cutoff_hz, 4.0)
    # process_noise given instead: the cutoff follows from q / (R dt)
    s2 = kalman_settings(x, 1000.0, process_noise=s.process_noise, measurement_noise=0.04)
    np.testing.assert_allclose(s2.cutoff_hz, 4.0 * (s.measurement_noise / 0.04) ** 0.125)
    assert not s2.estimated and s.estimated


# ---- refusals ---------------------------------------------------------------------------------

def test_refusals():
    x = np.zeros(2000)
    with pytest.raises(FilterInputError, match="unknown derivative method 'spline'"):
        derivatives(x, 1000, method="spline")
    with pytest.raises(FilterInputError, match="unknown option.*window.*known: cutoff_hz"):
        derivatives(x, 1000, window=9)
    with pytest.raises(FilterInputError, match="unknown option.*order"):
        derivatives(x, 1000, method="kalman", order=5)
    with pytest.raises(FilterInputError, match="not both"):
        derivatives(x, 1000, method="kalman", cutoff_hz=5.0, process_noise=1.0)
    with pytest.raises(FilterInputError, match="Nyquist"):
        derivatives(x, 10, method="kalman", cutoff_hz=6.0)
    with pytest.raises(FilterInputError, match="Nyquist"):
        derivatives(x, 10, cutoff_hz=6.0)
    with pytest.raises(FilterInputError, match="too short"):
        derivatives(np.zeros(100), 1000)
    with pytest.raises(FilterInputError, match="at least 9"):
        derivatives(np.zeros(5), 1000, cutoff_hz=None)
    with pytest.raises(FilterInputError, match="shape"):
        derivatives(np.zeros((10, 2, 2)), 1000)
    with pytest.raises(FilterInputError, match="index 7"):
        derivatives(np.r_[np.zeros(7), np.nan, np.zeros(1000)], 1000, method="kalman")
    with pytest.raises(FilterInputError, match="measurement_noise"):
        derivatives(x, 1000, method="kalman", measurement_noise=-1.0)
    with pytest.raises(FilterInputError, match="fs_hz"):
        derivatives(x, 0)
