"""Resampling to another rate (50 Hz by default) without aliasing, on the original time base.

Method
------
The ratio ``fs_out_hz / fs_in_hz`` is taken exactly from the two floats
(``fractions.Fraction``) and reduced with ``limit_denominator(10000)``; when that equals the exact
ratio to 1e-12 (any rates written as integers or simple decimals: 1000 -> 50 is 1/20,
1000 -> 60 is 3/50, 1000 -> 48 is 6/125) the signal goes through polyphase FIR resampling
(``scipy.signal.resample_poly`` with a filter designed here, not its default):

- the band kept is ``B = min(fs_in_hz, fs_out_hz) / 2`` (the new Nyquist when downsampling);
- Kaiser-window FIR, **passband 0 .. 0.8 B** flat to about 1e-4, **stopband from B on**
  attenuated by **80 dB** or more: nothing above the new Nyquist folds back above -80 dB, and
  content between 0.8 B and B (20 to 25 Hz for 50 Hz out) is partly attenuated;
- large decimations (``fs_in / fs_out >= 8``) go in two stages: an integer decimation to at least
  4 times the output rate with a short filter (passband 0.8 B, stopband from the intermediate
  rate minus B, so nothing folds into 0 .. B), then the sharp filter above: the same response at
  a fifth of the cost (1000 -> 50 Hz: 5 then 4);
- the filters are linear-phase and resample_poly aligns them: output sample j is the filtered
  signal at exactly ``j / fs_out_hz``, and output 0 is at the first input time.

Other ratios (a measured rate such as 999.87 Hz, or 1000 -> pi Hz) first go polyphase to an
intermediate rate of at least ``32 B`` with the same band-B filter, then a cubic spline (not-a-knot)
through that 16-times-oversampled band-limited signal gives the values at the exact output times
(spline error below 2e-5 of the amplitude in the passband).

Ends
----
Each end is extended before filtering by an odd extension (``2 x[0] - x[k:0:-1]``: value and slope
kept, as in :func:`gonioflow.filters.lowpass`) as long as the filters' half-length, constant beyond
that. Outputs within :func:`resample_edge_s` of either end (0.52 s for 1000 -> 50 Hz) depend on
that extension and are less accurate than the rest.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 3, 1 / 1000)
>>> t_out, y = resample(10 + np.sin(2 * np.pi * 2 * t), fs_in_hz=1000)
>>> t_out[:3].tolist(), float(t_out[-1]), y.shape
([0.0, 0.02, 0.04], 2.98, (150,))
>>> bool(np.abs(y - (10 + np.sin(2 * np.pi * 2 * t_out)))[40:-40].max() < 1e-3)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy import signal as sps
from scipy.interpolate import make_interp_spline

from gonioflow.filters import _validate
from gonioflow.filters.errors import FilterInputError

STOPBAND_DB = 80.0
PASSBAND_FRACTION = 0.8
MAX_TERM = 10_000
OVERSAMPLE_BAND = 32.0


@dataclass(frozen=True)
class _Stage:
    up: int
    down: int
    h: np.ndarray        # FIR at rate up * rate_in
    rate_in_hz: float

    @property
    def half_len_in_s(self) -> float:
        """Half the filter length, in seconds."""
        return (self.h.size - 1) / 2.0 / (self.up * self.rate_in_hz)


def _fir(rate_hz: float, pass_hz: float, stop_hz: float) -> np.ndarray:
    """Odd-length Kaiser low-pass at ``rate_hz``: flat to ``pass_hz``, -80 dB from ``stop_hz``."""
    stop_hz = min(stop_hz, rate_hz / 2.0)
    width = (stop_hz - pass_hz) / (rate_hz / 2.0)
    numtaps, beta = sps.kaiserord(STOPBAND_DB, width)
    numtaps |= 1
    return sps.firwin(numtaps, 0.5 * (pass_hz + stop_hz), window=("kaiser", beta), fs=rate_hz)


def _stages(fs_in: float, ratio: Fraction, band_hz: float) -> list[_Stage]:
    """Polyphase stages from fs_in to fs_in * ratio keeping 0 .. band_hz (see module docs)."""
    fs_target = fs_in * ratio.numerator / ratio.denominator
    pass_hz = PASSBAND_FRACTION * band_hz
    stages: list[_Stage] = []
    rate = fs_in
    rest = ratio
    if fs_in / fs_target >= 8.0:
        d1 = int(math.floor(fs_in / (4.0 * fs_target)))
        mid = fs_in / d1
        stages.append(_Stage(1, d1, _fir(fs_in, pass_hz, mid - band_hz), fs_in))
        rate = mid
        rest = ratio * d1
    up, down = rest.numerator, rest.denominator
    if up != 1 or down != 1 or band_hz < 0.5 * rate * (1 - 1e-12):
        stages.append(_Stage(up, down, _fir(rate * up, pass_hz, band_hz), rate))
    return stages


def _plan(fs_in: float, fs_out: float) -> tuple[Fraction | None, Fraction, float]:
    """(exact ratio or None, ratio to the polyphase rate, band) for fs_in -> fs_out."""
    exact = Fraction(fs_out) / Fraction(fs_in)
    approx = exact.limit_denominator(MAX_TERM)
    band = min(fs_in, fs_out) / 2.0
    if approx.numerator <= MAX_TERM and abs(approx - exact) <= exact * Fraction(1, 10**12):
        return approx, approx, band
    if fs_in >= OVERSAMPLE_BAND * band:
        mid = Fraction(1, int(math.floor(fs_in / (OVERSAMPLE_BAND * band))))
    else:
        mid = Fraction(int(math.ceil(OVERSAMPLE_BAND * band / fs_in)), 1)
    return None, mid, band


def _pad_need_s(stages: list[_Stage]) -> float:
    return sum(s.half_len_in_s for s in stages)


def resample_edge_s(*, fs_in_hz: float, fs_out_hz: float = 50.0) -> float:
    """How far from each end the output depends on the end extension (filters' half-length).

    Examples
    --------
    >>> round(resample_edge_s(fs_in_hz=1000, fs_out_hz=50), 2)
    0.52
    """
    fs_in = _validate.positive_rate(fs_in_hz, "fs_in_hz")
    fs_out = _validate.positive_rate(fs_out_hz, "fs_out_hz")
    if fs_in == fs_out:
        return 0.0
    _, ratio, band = _plan(fs_in, fs_out)
    return _pad_need_s(_stages(fs_in, ratio, band))


def _extend(rows: np.ndarray, need: int, left: int, right: int) -> np.ndarray:
    """Odd extension of ``need`` samples at each end of the last axis, then constant.

    Fewer than ``need`` where the signal is short; constant out to ``left`` / ``right`` samples.
    """
    n = rows.shape[-1]
    k = min(need, n - 1)
    out = np.empty((*rows.shape[:-1], left + n + right))
    out[..., left:left + n] = rows
    if k:
        out[..., left - k:left] = 2.0 * rows[..., :1] - rows[..., k:0:-1]
        out[..., left + n:left + n + k] = 2.0 * rows[..., -1:] - rows[..., -2:-k - 2:-1]
    out[..., :left - k] = out[..., left - k:left - k + 1]
    out[..., left + n + k:] = out[..., left + n + k - 1:left + n + k]
    return out


def _apply(stage: _Stage, y: np.ndarray) -> np.ndarray:
    """Run one polyphase stage along the last axis (a 1:1 stage is a plain linear-phase FIR)."""
    if stage.up == stage.down == 1:   # resample_poly would skip the filter
        half = (stage.h.size - 1) // 2
        full = sps.upfirdn(stage.h, y, 1, 1, axis=-1)
        return full[..., half:half + y.shape[-1]]
    return sps.resample_poly(y, stage.up, stage.down, axis=-1, window=stage.h, padtype="constant")


def resample(
    x: np.ndarray, *, fs_in_hz: float, fs_out_hz: float = 50.0, axis: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Resample along ``axis`` to ``fs_out_hz``, anti-aliased, on the input's time base.

    Parameters
    ----------
    x : array_like
        Samples, any shape, uniformly spaced at ``fs_in_hz`` along ``axis`` (fill gaps first:
        :func:`gonioflow.filters.fill_gaps`).
    fs_in_hz : float
        Input rate.
    fs_out_hz : float
        Output rate (> 0; any value, integer and non-integer ratios alike).
    axis : int
        The time axis.

    Returns
    -------
    t_out_s : ndarray, shape (m,)
        ``j / fs_out_hz`` for j = 0 .. m - 1: 0 is the first input time (add the recording's own
        start time), and the last is at or before the last input time ``(n - 1) / fs_in_hz``.
    y : ndarray of float64
        The resampled signal, ``x``'s shape with m along ``axis``. Equal rates return a copy.

    Raises
    ------
    FilterInputError
        A rate <= 0, no samples, non-finite samples.

    Examples
    --------
    >>> import numpy as np
    >>> t_out, y = resample(np.zeros((1000, 3)), fs_in_hz=1000, fs_out_hz=60)
    >>> y.shape, float(t_out[-1])
    ((60, 3), 0.9833333333333333)
    """
    fs_in = _validate.positive_rate(fs_in_hz, "fs_in_hz")
    fs_out = _validate.positive_rate(fs_out_hz, "fs_out_hz")
    arr = _validate.signal(x, axis=axis)
    n = arr.shape[axis]
    if n == 0:
        raise FilterInputError("no samples to resample")
    moved = np.moveaxis(arr, axis, -1)
    exact, ratio, band = _plan(fs_in, fs_out)
    if fs_in == fs_out:
        return np.arange(n) / fs_in, np.array(arr, dtype=np.float64)
    if exact is not None:
        n_out = (n - 1) * exact.numerator // exact.denominator + 1
    else:
        n_out = int(math.floor((n - 1) * fs_out / fs_in * (1 + 1e-12))) + 1
    t_out = np.arange(n_out) / fs_out

    stages = _stages(fs_in, ratio, band)
    need = int(math.ceil(_pad_need_s(stages) * fs_in)) + 1
    # left padding a multiple of every stage's decimation, so t = 0 falls on the output grid
    align = 1
    r = Fraction(1)
    for s in stages:
        r = r * Fraction(s.up, s.down)
        align = math.lcm(align, r.denominator)
    left = -(-need // align) * align
    # time on the last, contiguous axis: polyphase filtering is faster that way
    y = _extend(moved.reshape(-1, n), need, left, need + align)
    for s in stages:
        y = _apply(s, y)
    if exact is not None:
        k0 = left * exact.numerator // exact.denominator
        out = y[:, k0:k0 + n_out]
    else:
        rate = fs_in * ratio.numerator / ratio.denominator
        t_mid = np.arange(y.shape[-1]) / rate - left / fs_in
        out = make_interp_spline(t_mid, y, k=3, axis=-1)(t_out)
    out = out.reshape((*moved.shape[:-1], n_out))
    return t_out, np.moveaxis(out, -1, axis)
