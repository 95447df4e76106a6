"""Velocity, acceleration and jerk of a sampled signal, by two independent methods.

``derivatives(x, fs_hz, method="filtered" | "kalman", **options)`` returns ``(velocity,
acceleration, jerk)``, each the shape of ``x`` (1-D, or (n, k) with time along axis 0), in
x-units per second, per second squared and per second cubed. The defaults suit a joint angle
sampled at 50 Hz to 1 kHz, noisy or not, without knowing anything else about it.

``method="filtered"`` (default)
-------------------------------
1. The zero-phase Butterworth low-pass of :func:`gonioflow.filters.lowpass` (options
   ``cutoff_hz=6.0``, ``order=5``, ``winter_correction=False``: -6 dB at 6 Hz, -3 dB at 5.49 Hz
   at 1 kHz; see that module for the convention and the padding). ``cutoff_hz=None`` skips it,
   for a signal that is already low-passed (after :func:`~gonioflow.filters.lowpass` and
   :func:`~gonioflow.filters.resample`, say; filtering again would make four passes).
2. Differentiation by the local interpolating polynomial of degree 8 through 9 samples
   (Savitzky-Golay, window 9, polyorder 8, ``scipy.signal.savgol_filter``): in the interior these
   are the 8th-order central differences, of relative error below 1e-6 (jerk 1e-4) up to 0.02 fs
   and below 2e-4 (jerk 2.1e-3) up to 0.12 fs (6 Hz at 50 Hz), where plain 2nd-order central
   differences (``np.gradient``) are off by 10 % at 0.12 fs. The differentiator does no smoothing
   of its own: the low-pass did that. At the 4 samples nearest each end the same polynomial,
   fitted to the first (last) 9 samples, is differentiated there (``mode="interp"``).

``method="kalman"``
-------------------
A constant-jerk model (state: value, velocity, acceleration, jerk; the jerk's derivative, snap, is
white noise of spectral density ``q``) observed with white noise of variance ``R``, run through a
Kalman filter and a Rauch-Tung-Striebel smoother: filterpy's equations (``KalmanFilter``,
``batch_filter``, ``rts_smoother``), computed by :mod:`gonioflow.filters._kalman`, which gives
filterpy's result to rounding (checked in the tests) at a fraction of its per-sample cost.

Noise settings, and how they follow from the data:

- ``measurement_noise`` (``R``, variance, x-units^2): by default estimated per channel from the
  data by :func:`noise_std` (robust spread of the 4th differences, which remove a smooth signal
  and keep white noise: ``var(diff^4 noise) = 70 sigma^2``).
- ``process_noise`` (``q``, x-units^2 / s^7): by default ``q = R * dt * (2 pi cutoff_hz)^8``. The
  steady-state smoother is then, to the extent that the sampling is fine, the Wiener smoother of
  this model, whose gain is ``1 / (1 + (f / cutoff_hz)^8)``: **-6 dB (a half) at cutoff_hz**,
  as the zero-phase Butterworth at its cutoff, -3 dB at ``0.8956 cutoff_hz``, zero phase. Only
  ``q / R`` shapes the estimates; ``cutoff_hz`` (default 6.0) is the one knob. Giving
  ``process_noise`` instead sets the bandwidth from the data's ``R``:
  ``cutoff = (q / (R dt))^(1/8) / (2 pi)`` (:func:`kalman_settings` reports it).
- Prior: the first sample, zero derivatives, standard deviation ten times the signal's
  peak-to-peak range in each state (time measured in units of ``1 / (2 pi cutoff)``), but at most
  ``1e4 sqrt(R)``: loose, so the data decide from the first samples on. (The cap matters for very
  clean data: a prior variance beyond 1e8 R adds nothing the data do not override, since the
  first cutoff period of samples already carries far more information, but it costs the
  covariance recursion its precision, 1e-16 times the ratio.)

Ends
----
Near the ends both methods know only one side. The low-pass pads with an odd extension, which
keeps value and slope but mirrors the curvature: acceleration and jerk within about half a second
of an end that is not at rest (or at constant velocity) are off by up to the order of the
acceleration there. The Kalman smoother extrapolates its constant-jerk model instead and is
usually better there. Recordings that start and end at rest have accurate ends with either.

Examples
--------
>>> import numpy as np
>>> fs = 1000.0
>>> t = np.arange(0, 6, 1 / fs)
>>> x = 30 * np.sin(2 * np.pi * 0.5 * t)
>>> v, a, j = derivatives(x, fs)
>>> v_true = 30 * np.pi * np.cos(2 * np.pi * 0.5 * t)
>>> bool(np.abs(v - v_true)[1000:-1000].max() < 1e-3)
True
>>> v, a, j = derivatives(x + np.random.default_rng(1).normal(0, 0.1, t.size), fs, method="kalman")
>>> bool(np.sqrt(np.mean((v - v_true)[1000:-1000] ** 2)) < 0.5)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from gonioflow.filters import _validate
from gonioflow.filters._kalman import kalman_rts
from gonioflow.filters.butterworth import lowpass
from gonioflow.filters.errors import FilterInputError

METHODS = ("filtered", "kalman")
FILTERED_OPTIONS: dict[str, Any] = {"cutoff_hz": 6.0, "order": 5, "winter_correction": False}
KALMAN_OPTIONS: dict[str, Any] = {
    "cutoff_hz": 6.0, "measurement_noise": None, "process_noise": None,
}
SG_WINDOW = 9
SG_POLYORDER = 8
#: Differences used to estimate the noise (``var = C(2m, m) sigma^2`` for white noise).
NOISE_DIFF_ORDER = 4
#: Prior standard deviation, in signal ranges ...
PRIOR_RANGES = 10.0
#: ... but at most this many measurement-noise standard deviations (see the module docs).
PRIOR_MAX_STD = 1e4


def derivatives(
    x: np.ndarray, fs_hz: float, method: str = "filtered", **options: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk of ``x`` (see the module documentation for the methods).

    Parameters
    ----------
    x : array_like, shape (n,) or (n, k)
        Uniformly sampled signal (fill gaps first), time along axis 0.
    fs_hz : float
        Sampling rate.
    method : {"filtered", "kalman"}
        Low-pass then polynomial differentiation, or a constant-jerk Kalman + RTS smoother.
    **options
        filtered: ``cutoff_hz`` (6.0; None: no low-pass), ``order`` (5), ``winter_correction``
        (False). kalman: ``cutoff_hz`` (6.0), ``measurement_noise`` (R, variance; one value or one
        per channel; default from the data), ``process_noise`` (q, x-units^2/s^7; one value or
        one per channel; default from ``cutoff_hz`` and R; not together with ``cutoff_hz``).

    Returns
    -------
    velocity, acceleration, jerk : ndarray of float64, each the shape of ``x``

    Raises
    ------
    FilterInputError
        Unknown method or option, bad option values, a cutoff at or above Nyquist, non-finite
        samples, a signal too short (the low-pass's minimum, or 9 samples without it, or 2 for
        the Kalman smoother).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 2, 1 / 50)
    >>> v, a, j = derivatives(t ** 2, 50, cutoff_hz=None)
    >>> bool(np.allclose(v, 2 * t) and np.allclose(a, 2) and np.allclose(j, 0, atol=1e-6))
    True
    """
    fs = _validate.positive_rate(fs_hz, "fs_hz")
    if method not in METHODS:
        raise FilterInputError(
            f"unknown derivative method {method!r}; use one of: {', '.join(METHODS)}"
        )
    arr = _validate.signal(x)
    if arr.ndim > 2:
        raise FilterInputError(f"x must have shape (n,) or (n, k), got {arr.shape}")
    if method == "filtered":
        opts = _options(method, options, FILTERED_OPTIONS)
        return _filtered(arr, fs, **opts)
    opts = _options(method, options, KALMAN_OPTIONS)
    return _kalman(arr, fs, given=set(options), **opts)


def _options(method: str, given: dict[str, Any], known: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise FilterInputError(
            f"unknown option(s) for method {method!r}: {', '.join(unknown)}; "
            f"known: {', '.join(known)}"
        )
    return {**known, **given}


def _filtered(
    arr: np.ndarray, fs: float, *, cutoff_hz: float | None, order: int, winter_correction: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if cutoff_hz is None:
        smooth = arr
    else:
        smooth = lowpass(
            arr, fs_hz=fs, cutoff_hz=cutoff_hz, order=order,
            winter_correction=bool(winter_correction), axis=0,
        )
    if smooth.shape[0] < SG_WINDOW:
        raise FilterInputError(
            f"too short to differentiate: {smooth.shape[0]} samples; the differentiator needs "
            f"at least {SG_WINDOW}"
        )
    dt = 1.0 / fs
    return tuple(  # type: ignore[return-value]
        savgol_filter(smooth, SG_WINDOW, SG_POLYORDER, deriv=k, delta=dt, axis=0, mode="interp")
        for k in (1, 2, 3)
    )


def noise_std(x: np.ndarray) -> np.ndarray:
    """White-noise standard deviation of each channel, from the 4th differences.

    ``1.4826 * median(|d - median(d)|) / sqrt(70)`` with ``d`` the 4th differences along axis 0
    (70 = C(8, 4): the variance gain of the 4th difference on white noise; 1.4826 turns a median
    absolute deviation into a standard deviation for Gaussian noise). A smooth signal contributes
    ``(2 pi f / fs)^4`` of its amplitude to ``d``: nothing at 1 kHz, a little at 50 Hz. Where the
    median is 0 (quantised data at rest) the root mean square of ``d`` is used; where that is 0
    too, ``1e-9`` of the signal's largest magnitude (or 1e-9) is returned, so R is never 0.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, k), n >= 5
        The signal, time along axis 0.

    Returns
    -------
    ndarray, shape () or (k,)

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(20000) / 1000
    >>> round(float(noise_std(10 * np.sin(t) + rng.normal(0, 0.2, t.size))), 2)
    0.2
    """
    arr = _validate.signal(x)
    if arr.shape[0] < NOISE_DIFF_ORDER + 1:
        raise FilterInputError(
            f"too short to estimate noise: {arr.shape[0]} samples; needs {NOISE_DIFF_ORDER + 1}"
        )
    d = np.diff(arr, n=NOISE_DIFF_ORDER, axis=0)
    gain = math.sqrt(math.comb(2 * NOISE_DIFF_ORDER, NOISE_DIFF_ORDER))
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    sigma = 1.482602218505602 * mad / gain
    rms = np.sqrt(np.mean(d * d, axis=0)) / gain
    floor = 1e-9 * np.maximum(np.max(np.abs(arr), axis=0), 1.0)
    return np.where(sigma > 0, sigma, np.where(rms > 0, rms, floor))


@dataclass(frozen=True)
class KalmanSettings:
    """The noise settings the Kalman method uses, per channel.

    Parameters
    ----------
    measurement_noise : ndarray, shape (k,)
        R, variance of the measurement noise (x-units^2).
    process_noise : ndarray, shape (k,)
        q, spectral density of the white snap (x-units^2 / s^7).
    cutoff_hz : ndarray, shape (k,)
        Where the steady-state smoother's gain is 1/2: ``(q / (R dt))^(1/8) / (2 pi)``.
    estimated : bool
        Whether R came from the data.
    """

    measurement_noise: np.ndarray
    process_noise: np.ndarray
    cutoff_hz: np.ndarray
    estimated: bool


def _per_channel(value: Any, k: int, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf" or arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, k)):
        raise FilterInputError(f"{name} must be a number or one number per channel ({k})")
    arr = np.broadcast_to(arr.astype(np.float64).ravel() if arr.ndim else arr, (k,)).copy()
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise FilterInputError(f"{name} must be finite and > 0, got {value!r}")
    return arr


def kalman_settings(x: np.ndarray, fs_hz: float, **options: Any) -> KalmanSettings:
    """The R, q and bandwidth ``derivatives(x, fs_hz, method="kalman", **options)`` uses.

    Examples
    --------
    >>> import numpy as np
    >>> s = kalman_settings(np.random.default_rng(0).normal(0, 0.5, 5000), 1000.0)
    >>> round(float(s.measurement_noise[0]), 2), float(s.cutoff_hz[0])
    (0.25, 6.0)
    """
    fs = _validate.positive_rate(fs_hz, "fs_hz")
    arr = _validate.signal(x)
    opts = _options("kalman", options, KALMAN_OPTIONS)
    rows = arr.reshape(arr.shape[0], -1)
    return _settings(rows, fs, given=set(options), **opts)


def _settings(
    rows: np.ndarray, fs: float, *, given: set[str], cutoff_hz: Any, measurement_noise: Any,
    process_noise: Any,
) -> KalmanSettings:
    k = rows.shape[1]
    dt = 1.0 / fs
    if measurement_noise is None:
        r = noise_std(rows) ** 2
        estimated = True
    else:
        r = _per_channel(measurement_noise, k, "measurement_noise")
        estimated = False
    if process_noise is None:
        if cutoff_hz is None or isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, Real):
            raise FilterInputError(f"cutoff_hz must be a number of hertz, got {cutoff_hz!r}")
        fc = _validate.cutoff(cutoff_hz, fs)
        q = r * dt * (2.0 * math.pi * fc) ** 8
        cut = np.full(k, fc)
    else:
        if "cutoff_hz" in given:
            raise FilterInputError(
                "give either cutoff_hz or process_noise for the Kalman method, not both "
                "(each sets the smoother's bandwidth)"
            )
        q = _per_channel(process_noise, k, "process_noise")
        cut = (q / (r * dt)) ** 0.125 / (2.0 * math.pi)
        if (cut >= fs / 2).any():
            raise FilterInputError(
                f"process_noise {process_noise!r} with R = {r.tolist()} puts the smoother's "
                f"bandwidth at {cut.max():.4g} Hz, at or above the Nyquist frequency {fs / 2:g} Hz"
            )
    return KalmanSettings(measurement_noise=r, process_noise=q, cutoff_hz=cut, estimated=estimated)


def constant_jerk_model(h: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of the constant-jerk model over a step ``h`` with snap spectral density ``q``.

    ``Q_ij = q h^(7-i-j) / ((3-i)! (3-j)! (7-i-j))``: the exact discretisation of continuous
    white snap (filterpy's ``Q_continuous_white_noise(4, h, q)``).

    Examples
    --------
    >>> f, q = constant_jerk_model(0.1, 1.0)
    >>> f[0].round(6).tolist(), float(q[3, 3])
    ([1.0, 0.1, 0.005, 0.000167], 0.1)
    """
    f = np.eye(4)
    q_mat = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            if j > i:
                f[i, j] = h ** (j - i) / math.factorial(j - i)
            p = 7 - i - j
            q_mat[i, j] = q * h**p / (math.factorial(3 - i) * math.factorial(3 - j) * p)
    return f, q_mat


def _kalman(
    arr: np.ndarray, fs: float, *, given: set[str], cutoff_hz: Any, measurement_noise: Any,
    process_noise: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = arr.reshape(arr.shape[0], -1)
    n, k = rows.shape
    if n < 2:
        raise FilterInputError(f"too short for the Kalman smoother: {n} sample(s); needs 2")
    settings = _settings(
        rows, fs, given=given, cutoff_hz=cutoff_hz, measurement_noise=measurement_noise,
        process_noise=process_noise,
    )
    out = np.empty((3, n, k))
    dt = 1.0 / fs
    hrow = np.array([1.0, 0.0, 0.0, 0.0])
    for c in range(k):
        # units: x in sigma, time in 1 / omega_c; then R = 1, q = omega_c dt (see module docs)
        sigma = math.sqrt(settings.measurement_noise[c])
        omega = 2.0 * math.pi * settings.cutoff_hz[c]
        h = omega * dt
        y = (rows[:, c] - rows[0, c]) / sigma
        f, q = constant_jerk_model(h, h)
        spread = min(PRIOR_RANGES * max(float(np.ptp(y)), 1.0), PRIOR_MAX_STD)
        res = kalman_rts(y[:, None], f, q, hrow, 1.0, np.zeros((4, 1)), spread**2 * np.eye(4))
        for d in (1, 2, 3):
            out[d - 1, :, c] = res.x_smooth[d, :, 0] * sigma * omega**d
    shape = arr.shape
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
