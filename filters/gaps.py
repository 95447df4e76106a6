"""Dropped samples: fill short gaps before filtering, refuse (or split at) long ones.

A device's rows carry a sample number (:attr:`gonioflow.recording.Device.sample_index`); where
samples were dropped the numbers jump. Filters need a uniform grid, so :func:`fill_gaps` puts the
rows back on one and fills the missing rows of each *short* gap (``<= max_gap_s``, 20 ms by
default), reporting each one. A longer gap is refused (:class:`LongGapError`, with its time),
unless the caller asks to split the recording there (``split=True``): inventing a tenth of a second
of joint motion is not something a filter stage should do quietly.

Interpolation
-------------
Each gap is filled from a **local least-squares cubic**: a polynomial of degree 3 fitted to the
``W = max(n_missing, 10)`` real samples on each side of the gap (fewer where the segment ends
sooner; degree ``min(3, points - 1)`` when very few are left), evaluated at the missing samples.
Why not the alternatives:

- linear interpolation between the two neighbours is off by up to ``h^2 / 8 max|x''|`` (h = gap +
  one sample): 0.07 deg for a 30 deg, 1 Hz movement across a 20 ms gap; it also carries the
  full noise of the two end samples;
- a cubic spline or PCHIP through the raw samples takes its end slopes from one-sample differences,
  which at 1 kHz are dominated by noise (noise sigma becomes sigma * 1000 deg/s of slope), and the
  fill then wanders by several sigma;
- the least-squares cubic follows curvature (error ``O(W^4 x'''')``: below 1e-3 deg for a
  30 deg movement below 2 Hz across a 20 ms gap, a hundredth of linear interpolation's) and
  averages the noise of 2W samples instead of two (fill error about 0.6 of the noise sigma,
  RMS, against 0.8 for linear).

The filled values are a smooth estimate, not data: each gap is reported in ``GapFill.filled``.

Times
-----
Times are ``sample number / fs_hz``, the time base of ``Device.time_s``. A gap's ``time_s`` is the
time of its *first missing* sample and its ``duration_s`` is ``n_missing / fs_hz`` (20 missing
samples at 1 kHz: 0.020 s, the default limit, allowed).

Examples
--------
>>> import numpy as np
>>> idx = np.array([0, 1, 2, 5, 6, 7])                      # samples 3 and 4 were dropped
>>> out = fill_gaps(idx, np.array([0.0, 1, 2, 5, 6, 7]), fs_hz=1000)
>>> out.segments[0].x.round(9).tolist(), out.filled[0].n_samples, out.filled[0].time_s
([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 2, 0.003)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from gonioflow.filters import _validate
from gonioflow.filters.errors import FilterInputError, LongGapError

#: Real samples used on each side of a gap, at the least.
MIN_SIDE_SAMPLES = 10


@dataclass(frozen=True)
class Segment:
    """A stretch of recording on a uniform grid (short gaps filled).

    Parameters
    ----------
    start_index : int
        Sample number of the first row (time ``start_index / fs_hz``).
    x : ndarray of float64, shape (n,) or (n, k)
        The samples, one row per sample number from ``start_index`` on.
    """

    start_index: int
    x: np.ndarray

    @property
    def n_samples(self) -> int:
        """Number of rows."""
        return int(self.x.shape[0])

    def time_s(self, fs_hz: float) -> np.ndarray:
        """Time of each row, ``(start_index + i) / fs_hz``."""
        return (self.start_index + np.arange(self.n_samples)) / float(fs_hz)


@dataclass(frozen=True)
class FilledGap:
    """A short gap that was interpolated.

    Parameters
    ----------
    time_s : float
        Time of the first missing sample.
    duration_s : float
        ``n_samples / fs_hz``.
    n_samples : int
        Samples filled.
    """

    time_s: float
    duration_s: float
    n_samples: int


@dataclass
class GapFill:
    """What :func:`fill_gaps` made.

    Parameters
    ----------
    segments : list of Segment
        One segment, or one per stretch between long gaps when ``split=True``.
    filled : list of FilledGap
        Short gaps filled, in time order.
    split_at_s : list of float
        Times of the first missing sample of each long gap the recording was split at.
    """

    segments: list[Segment]
    filled: list[FilledGap] = field(default_factory=list)
    split_at_s: list[float] = field(default_factory=list)


def max_gap_samples(max_gap_s: float, fs_hz: float) -> int:
    """The most missing samples a gap may have to be filled: ``floor(max_gap_s * fs_hz)``.

    Examples
    --------
    >>> max_gap_samples(0.02, 1000), max_gap_samples(0.02, 50)
    (20, 1)
    """
    return int(math.floor(max_gap_s * fs_hz + 1e-9))


def fill_gaps(
    sample_index: np.ndarray, x: np.ndarray, *, fs_hz: float, max_gap_s: float = 0.02,
    split: bool = False,
) -> GapFill:
    """Put samples on a uniform grid, interpolating short gaps; refuse or split at long ones.

    Parameters
    ----------
    sample_index : array_like of int, shape (n,)
        Sample number of each row, strictly increasing (as ``Device.sample_index``).
    x : array_like, shape (n,) or (n, k)
        The samples (counts or calibrated values), one row per entry of ``sample_index``.
    fs_hz : float
        Sampling rate.
    max_gap_s : float
        Longest gap (``n_missing / fs_hz``) to interpolate; 0 fills nothing.
    split : bool
        At a gap longer than ``max_gap_s``: False (default) refuses, True splits the recording
        there into separate segments.

    Returns
    -------
    GapFill

    Raises
    ------
    LongGapError
        The first gap longer than ``max_gap_s`` when ``split`` is False (``time_s``,
        ``duration_s`` and ``n_samples`` name it).
    FilterInputError
        Sample numbers not integers or not strictly increasing (the row is named), shapes that
        do not match, non-finite samples, a bad rate or limit.

    Examples
    --------
    >>> import numpy as np
    >>> idx = np.array([0, 1, 2, 103, 104, 105])                # 100 samples (0.1 s) dropped
    >>> try:
    ...     fill_gaps(idx, np.zeros(6), fs_hz=1000)
    ... except LongGapError as err:
    ...     print(err.time_s, err.duration_s)
    0.003 0.1
    >>> out = fill_gaps(idx, np.zeros(6), fs_hz=1000, split=True)
    >>> [(s.start_index, s.n_samples) for s in out.segments], out.split_at_s
    ([(0, 3), (103, 3)], [0.003])
    """
    fs_hz = _validate.positive_rate(fs_hz, "fs_hz")
    if isinstance(max_gap_s, bool) or not isinstance(max_gap_s, Real):
        raise FilterInputError(f"max_gap_s must be a number of seconds, got {max_gap_s!r}")
    if not math.isfinite(max_gap_s) or max_gap_s < 0:
        raise FilterInputError(f"max_gap_s must be finite and >= 0, got {max_gap_s!r}")
    idx = np.asarray(sample_index)
    if idx.ndim != 1 or idx.dtype.kind not in "iu":
        raise FilterInputError(
            f"sample_index must be a 1-D array of integers, got dtype {idx.dtype}, "
            f"shape {idx.shape}"
        )
    idx = idx.astype(np.int64)
    arr = _validate.signal(x)
    if arr.ndim > 2 or arr.shape[0] != idx.shape[0]:
        raise FilterInputError(
            f"x must have shape (n,) or (n, k) with n = len(sample_index) = {idx.shape[0]}, "
            f"got {arr.shape}"
        )
    if idx.size == 0:
        return GapFill(segments=[])
    steps = np.diff(idx)
    bad = np.flatnonzero(steps < 1)
    if bad.size:
        row = int(bad[0]) + 1
        raise FilterInputError(
            f"sample_index must increase strictly: row {row} has {idx[row]} after {idx[row - 1]}"
        )
    limit = max_gap_samples(float(max_gap_s), fs_hz)
    gap_rows = np.flatnonzero(steps > 1)          # gap after row i
    long_rows = gap_rows[steps[gap_rows] - 1 > limit]
    if long_rows.size and not split:
        i = int(long_rows[0])
        n_missing = int(steps[i] - 1)
        t0 = float((idx[i] + 1) / fs_hz)
        raise LongGapError(
            f"gap of {n_missing} dropped samples ({n_missing / fs_hz:.3f} s) at t = {t0:.3f} s "
            f"(after row {i}, t = {idx[i] / fs_hz:.3f} s) is longer than max_gap_s = "
            f"{float(max_gap_s):.3f} s: refusing to invent it; pass split=True to split the "
            "recording there (or raise max_gap_s knowingly)",
            time_s=t0, duration_s=n_missing / fs_hz, n_samples=n_missing,
        )
    bounds = [0, *(int(i) + 1 for i in long_rows), idx.size]
    segments: list[Segment] = []
    filled: list[FilledGap] = []
    for r0, r1 in zip(bounds[:-1], bounds[1:], strict=True):
        seg, seg_filled = _fill_segment(idx[r0:r1], arr[r0:r1], fs_hz)
        segments.append(seg)
        filled.extend(seg_filled)
    split_at = [float((idx[int(i)] + 1) / fs_hz) for i in long_rows]
    return GapFill(segments=segments, filled=filled, split_at_s=split_at)


def _fill_segment(
    idx: np.ndarray, arr: np.ndarray, fs_hz: float
) -> tuple[Segment, list[FilledGap]]:
    """One segment without long gaps: put rows on the grid and fill every gap."""
    start = int(idx[0])
    n = int(idx[-1] - start + 1)
    out = np.empty((n, *arr.shape[1:]))
    pos = idx - start
    out[pos] = arr
    filled: list[FilledGap] = []
    steps = np.diff(idx)
    for i in np.flatnonzero(steps > 1):
        i = int(i)
        n_missing = int(steps[i] - 1)
        side = max(n_missing, MIN_SIDE_SAMPLES)
        lo = max(0, i - side + 1)
        hi = min(idx.size, i + 1 + side)
        missing = np.arange(idx[i] + 1, idx[i + 1])
        out[missing - start] = _local_cubic(idx[lo:hi], arr[lo:hi], missing)
        filled.append(FilledGap(float((idx[i] + 1) / fs_hz), n_missing / fs_hz, n_missing))
    return Segment(start_index=start, x=out), filled


def _local_cubic(t: np.ndarray, y: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Least-squares polynomial (degree <= 3) through (t, y), evaluated at t_new.

    Times are centred and scaled to about [-1, 1] so the fit is well conditioned.
    """
    degree = min(3, t.size - 1)
    centre = 0.5 * (float(t_new[0]) + float(t_new[-1]))
    scale = max(float(t[-1] - t[0]) / 2.0, 1.0)
    u = (t - centre) / scale
    u_new = (t_new - centre) / scale
    vander = np.vander(u, degree + 1)
    coef, *_ = np.linalg.lstsq(vander, y.reshape(y.shape[0], -1), rcond=None)
    fit = np.vander(u_new, degree + 1) @ coef
    return fit.reshape((t_new.size, *y.shape[1:]))
