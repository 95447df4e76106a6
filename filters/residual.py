"""Winter's residual analysis: a diagnostic to suggest a low-pass cutoff from the data.

Winter (*Biomechanics and Motor Control of Human Movement*, chapter 2): filter the signal at a
range of cutoffs and plot the RMS of the residual ``x - lowpass(x, fc)`` against ``fc``.

- At high cutoffs only noise is being removed: for white noise of standard deviation sigma the
  residual falls along a nearly straight line (``sigma sqrt(1 - 2 fc / fs)``); extended back to
  ``fc = 0``, that line's intercept ``a`` is the noise's share of the residual, about sigma: the
  **noise floor**.
- At low cutoffs the filter also removes signal and the residual rises above the line.
- The **suggested cutoff** is where the residual curve comes down to the intercept ``a``
  (linear interpolation between the cutoffs tried): below it the filter distorts the signal by
  more than the noise it leaves; above it lets more noise through than signal it keeps.

Choices here: the filter is :func:`gonioflow.filters.lowpass` with the same ``order`` (default 5)
and ``winter_correction`` as the caller will use, so the suggestion is in its ``cutoff_hz``
convention (Winter's own examples use a 2nd-order filter: pass ``order=2`` to reproduce them).
The default cutoffs run from 0.5 Hz in 0.25 Hz steps to ``min(25 Hz, 0.4 fs)``; the line is
fitted (least squares) to the cutoffs in the upper half of that range (``tail_start_hz`` to
change it). This is a diagnostic: it assumes the noise is white and the signal's power is below
the tail; look at the curve (``cutoffs_hz``, ``rms_residual``) before trusting the number.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> t = np.arange(0, 20, 1 / 1000)
>>> x = 20 * np.sin(2 * np.pi * 1.0 * t) + rng.normal(0, 0.5, t.size)
>>> res = residual_analysis(x, fs_hz=1000)
>>> round(res.noise_floor, 1), 1.0 < res.suggested_cutoff_hz < 4.0
(0.5, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gonioflow.filters import _validate
from gonioflow.filters.butterworth import lowpass, lowpass_min_samples
from gonioflow.filters.errors import FilterInputError


@dataclass(frozen=True)
class ResidualAnalysis:
    """The residual curve and what Winter's method reads from it.

    Parameters
    ----------
    cutoffs_hz : ndarray
        Cutoffs tried, increasing.
    rms_residual : ndarray
        RMS of ``x - lowpass(x, cutoff)`` at each, in x's units.
    noise_floor : float
        Intercept at 0 Hz of the line fitted to the tail (about the noise's standard deviation).
    suggested_cutoff_hz : float or None
        Where the residual comes down to ``noise_floor``; None when it does not within the
        cutoffs tried (``note`` says why).
    tail_start_hz : float
        The line was fitted to the cutoffs at or above this.
    tail_slope : float
        Slope of the line (x-units per Hz; negative for white noise).
    note : str
        Empty, or why no cutoff is suggested.
    """

    cutoffs_hz: np.ndarray
    rms_residual: np.ndarray
    noise_floor: float
    suggested_cutoff_hz: float | None
    tail_start_hz: float
    tail_slope: float
    note: str = ""


def default_cutoffs_hz(fs_hz: float) -> np.ndarray:
    """0.5 Hz to ``min(25, 0.4 fs_hz)`` Hz in steps of 0.25 Hz.

    Examples
    --------
    >>> c = default_cutoffs_hz(50.0)
    >>> float(c[0]), float(c[-1]), c.size
    (0.5, 20.0, 79)
    """
    top = min(25.0, 0.4 * float(fs_hz))
    return np.arange(0.5, top + 1e-9, 0.25)


def residual_analysis(
    x: np.ndarray, *, fs_hz: float, cutoffs_hz: np.ndarray | None = None, order: int = 5,
    winter_correction: bool = False, tail_start_hz: float | None = None,
) -> ResidualAnalysis:
    """Winter's residual analysis of one channel (see the module documentation).

    Parameters
    ----------
    x : array_like, shape (n,)
        One channel, uniformly sampled (pass ``x[:, i]`` for channel i).
    fs_hz : float
        Sampling rate.
    cutoffs_hz : array_like, optional
        Cutoffs to try (at least 4, increasing, each below Nyquist); default
        :func:`default_cutoffs_hz`, from the lowest cutoff the signal is long enough for (the
        low-pass pads ``3 fs / cutoff`` samples at each end).
    order, winter_correction
        The low-pass's, as :func:`gonioflow.filters.lowpass`.
    tail_start_hz : float, optional
        Fit the noise line to cutoffs >= this (at least 2 of them); default the middle of the
        range.

    Returns
    -------
    ResidualAnalysis

    Raises
    ------
    FilterInputError
        x not 1-D, too short for the lowest cutoff's filter, non-finite; bad cutoffs.

    Examples
    --------
    >>> import numpy as np
    >>> noise = np.random.default_rng(1).normal(0, 0.2, 2000)   # 20 s at 100 Hz, no signal
    >>> res = residual_analysis(noise, fs_hz=100, cutoffs_hz=np.arange(1.0, 31.0, 1.0))
    >>> round(res.noise_floor, 1), res.tail_slope < 0, res.suggested_cutoff_hz
    (0.2, True, None)
    >>> res.note.startswith("the residual is already at or below the noise floor")
    True
    """
    fs = _validate.positive_rate(fs_hz, "fs_hz")
    arr = _validate.signal(x)
    if arr.ndim != 1:
        raise FilterInputError(
            f"residual_analysis takes one channel (1-D), got shape {arr.shape}; pass x[:, i]"
        )
    if cutoffs_hz is None:  # the default grid, from the lowest cutoff this signal is long for
        cut = default_cutoffs_hz(fs)
        cut = cut[[lowpass_min_samples(fs_hz=fs, cutoff_hz=float(c), order=order) <= arr.size
                   for c in cut]]
        if cut.size < 4:
            raise FilterInputError(f"recording too short for residual analysis: {arr.size} "
                                   f"samples ({arr.size / fs:.3f} s)")
    else:
        cut = np.asarray(cutoffs_hz, dtype=float)
    if cut.ndim != 1 or cut.size < 4 or not np.all(np.diff(cut) > 0):
        raise FilterInputError("cutoffs_hz must be at least 4 increasing frequencies")
    for c in (cut[0], cut[-1]):
        _validate.cutoff(float(c), fs)
    rms = np.empty(cut.size)
    for i, c in enumerate(cut):
        smooth = lowpass(arr, fs_hz=fs, cutoff_hz=float(c), order=order,
                         winter_correction=winter_correction)
        rms[i] = np.sqrt(np.mean((arr - smooth) ** 2))
    start = 0.5 * (cut[0] + cut[-1]) if tail_start_hz is None else float(tail_start_hz)
    tail = cut >= start - 1e-12
    if tail.sum() < 2:
        raise FilterInputError(
            f"tail_start_hz = {start:g} Hz leaves fewer than 2 cutoffs to fit the noise line"
        )
    slope, intercept = np.polyfit(cut[tail], rms[tail], 1)
    suggested, note = _crossing(cut, rms, float(intercept))
    return ResidualAnalysis(
        cutoffs_hz=cut, rms_residual=rms, noise_floor=float(intercept),
        suggested_cutoff_hz=suggested, tail_start_hz=start, tail_slope=float(slope), note=note,
    )


def _crossing(cut: np.ndarray, rms: np.ndarray, level: float) -> tuple[float | None, str]:
    """The first cutoff where rms comes down to ``level`` (interpolated), or None and why."""
    if rms[0] <= level:
        return None, (
            f"the residual is already at or below the noise floor ({level:.4g}) at the lowest "
            f"cutoff tried ({cut[0]:g} Hz): try lower cutoffs"
        )
    below = np.flatnonzero(rms <= level)
    if below.size == 0:
        return None, (
            "the residual never comes down to the noise line's intercept within the cutoffs "
            "tried: the tail is not noise-dominated (try higher cutoffs)"
        )
    i = int(below[0])
    c0, c1, r0, r1 = cut[i - 1], cut[i], rms[i - 1], rms[i]
    return float(c0 + (r0 - level) * (c1 - c0) / (r0 - r1)), ""
