"""Butterworth low-pass: zero-phase (offline), causal and streaming (online), one design.

The convention, exactly
-----------------------
- **Design.** ``order`` (default 5) is the order of *one pass*: ``scipy.signal.butter(order,
  f_d, fs=fs_hz, output="sos")``, a digital Butterworth made by the bilinear transform with
  pre-warping, in second-order sections (``ceil(order / 2)`` sections; an odd order has one
  first-order section). One pass has ``|H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_d / fs))^(2
  order))``: it is -3.01 dB at the design frequency ``f_d``.
- **Zero phase** (:func:`lowpass`) runs that filter forward and backward (``sosfiltfilt``): the
  response is ``|H(f)|^2`` (the square of one pass's magnitude), with zero phase. Its effective
  order is ``2 * order`` (10 by default: the roll-off of a 10th-order filter), and at the design
  frequency it is **-6.02 dB**, not -3 dB. Its -3 dB point falls lower, at ``f3`` with
  ``tan(pi f3 / fs) = C * tan(pi f_d / fs)``, ``C = (2^(1/2) - 1)^(1/(2 order))``: at 1000 Hz
  with the defaults (order 5, 6 Hz), ``C = 0.9156`` and ``f3 = 5.494 Hz``.
- **Winter's correction** (``winter_correction=True``; Winter, *Biomechanics and Motor Control of
  Human Movement*, for a filter of order N run in n passes ``C = (2^(1/n) - 1)^(1/(2N))``) divides
  the pre-warped design frequency by ``C``: ``tan(pi f_d / fs) = tan(pi cutoff_hz / fs) / C``.
  The two-pass response is then -3.01 dB at ``cutoff_hz`` itself (f_d = 6.553 Hz at 1000 Hz
  for the 6 Hz default). Without the correction (the default, and what Kinetics Toolkit, pyomeca
  and a plain ``filtfilt`` do), ``cutoff_hz`` is the design frequency: -6 dB there.
- **Causal** (:func:`causal_lowpass`, :class:`StreamingLowpass`): one forward pass of the same
  sections (``sosfilt``), -3.01 dB at ``cutoff_hz``, with the phase lag of one Butterworth pass
  (86 ms of group delay at low frequency for the defaults, see :func:`causal_lowpass`). Winter's
  correction does not apply to one pass (C = 1).

Padding of the zero-phase filter
--------------------------------
``sosfiltfilt`` extends each end with an odd extension (``2 x[0] - x[k:0:-1]``: keeps the value
and the slope at the end, so sloped ends are not bent toward a constant) and starts each pass in
the steady state of the first padded value. The extension here is ``padlen = max(scipy's default
3 * (2 * n_sections + 1 - n_first_order), ceil(3 * fs_hz / cutoff_hz))`` samples: three periods of
the cutoff, long enough for the filter's transient to die out before the recording starts (with
scipy's default of 18 samples a 6 Hz filter at 1 kHz bends a 0.7 Hz, 30 deg sinusoid by 0.35 deg at
the ends; with three periods by 0.04 deg). ``sosfiltfilt`` needs more samples than ``padlen``, so a
recording must have at least ``padlen + 1`` samples (501 at 1000 Hz, 26 at 50 Hz for 6 Hz):
shorter ones are refused (:func:`lowpass_min_samples`). Outputs within about half a second of
each end still carry the extension's error (of the order shown above) and are less trustworthy
than the middle.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 4, 1 / 1000)
>>> x = 20 + 30 * np.sin(2 * np.pi * 0.5 * t) + 0.5 * np.sin(2 * np.pi * 60 * t)
>>> y = lowpass(x, fs_hz=1000)
>>> bool(np.abs(y - (20 + 30 * np.sin(2 * np.pi * 0.5 * t)))[1000:3000].max() < 1e-3)
True
>>> round(half_power_hz(fs_hz=1000, cutoff_hz=6.0, order=5), 3)
5.494
>>> round(half_power_hz(fs_hz=1000, cutoff_hz=6.0, order=5, winter_correction=True), 3)
6.0
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal as sps

from gonioflow.filters import _validate
from gonioflow.filters.errors import FilterInputError

#: The initial state options of the causal filters: zero (None), the first sample, or values.
InitialValue = None | str | float | np.ndarray


def winter_factor(order: int, n_passes: int = 2) -> float:
    """Winter's correction factor ``C = (2^(1/n_passes) - 1)^(1/(2 order))``.

    A Butterworth of ``order`` run ``n_passes`` times has its -3 dB point where the pre-warped
    frequency is ``C`` times the design one; dividing the design's pre-warped frequency by ``C``
    puts the -3 dB point back at the intended cutoff.

    Examples
    --------
    >>> round(winter_factor(2), 3), round(winter_factor(5), 4), winter_factor(5, n_passes=1)
    (0.802, 0.9156, 1.0)
    """
    order = _validate.filter_order(order)
    if isinstance(n_passes, bool) or not isinstance(n_passes, int) or n_passes < 1:
        raise FilterInputError(f"n_passes must be an integer >= 1, got {n_passes!r}")
    return float((2.0 ** (1.0 / n_passes) - 1.0) ** (1.0 / (2 * order)))


def design_cutoff_hz(
    *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5, zero_phase: bool = True,
    winter_correction: bool = False,
) -> float:
    """The frequency handed to ``scipy.signal.butter`` (where one pass is -3 dB).

    ``cutoff_hz`` itself, unless ``winter_correction`` (then the pre-warped frequency divided
    by Winter's ``C`` for 2 passes if ``zero_phase``, else 1 pass: no change).

    Examples
    --------
    >>> round(design_cutoff_hz(fs_hz=1000, cutoff_hz=6.0, winter_correction=True), 3)
    6.553
    """
    fs_hz = _validate.positive_rate(fs_hz, "fs_hz")
    cutoff_hz = _validate.cutoff(cutoff_hz, fs_hz)
    order = _validate.filter_order(order)
    if not winter_correction:
        return cutoff_hz
    c = winter_factor(order, 2 if zero_phase else 1)
    design = fs_hz / math.pi * math.atan(math.tan(math.pi * cutoff_hz / fs_hz) / c)
    if not design < fs_hz / 2.0 * (1.0 - 1e-9):
        raise FilterInputError(
            f"cutoff_hz = {cutoff_hz:g} Hz is too close to the Nyquist frequency "
            f"{fs_hz / 2:g} Hz for Winter's correction (the corrected design frequency reaches it)"
        )
    return design


def half_power_hz(
    *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5, zero_phase: bool = True,
    winter_correction: bool = False,
) -> float:
    """Where the response (two passes if ``zero_phase``, else one) is -3.01 dB (half power).

    Examples
    --------
    >>> round(half_power_hz(fs_hz=50, cutoff_hz=6.0, order=2), 1)   # the notes' 4.9 Hz
    4.9
    >>> half_power_hz(fs_hz=1000, cutoff_hz=6.0, zero_phase=False)
    6.0
    """
    design = design_cutoff_hz(
        fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order, zero_phase=zero_phase,
        winter_correction=winter_correction,
    )
    c = winter_factor(order, 2 if zero_phase else 1)
    return float(fs_hz / math.pi * math.atan(c * math.tan(math.pi * design / fs_hz)))


def lowpass_sos(
    *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5, zero_phase: bool = True,
    winter_correction: bool = False,
) -> np.ndarray:
    """The second-order sections of one pass of the Butterworth low-pass.

    Parameters
    ----------
    fs_hz : float
        Sampling rate.
    cutoff_hz : float
        The cutoff, 0 < cutoff_hz < fs_hz / 2. Without Winter's correction it is the design
        frequency (one pass -3 dB, two passes -6 dB there); with it, the frequency where the
        two-pass response is -3 dB.
    order : int
        Order of one pass (>= 1).
    zero_phase : bool
        Whether the sections are meant to run twice (forward and backward). It only matters with
        ``winter_correction``: the correction is for the number of passes (one pass needs none).
    winter_correction : bool
        Apply Winter's dual-pass correction (see the module's documentation).

    Returns
    -------
    ndarray, shape (ceil(order / 2), 6)
        ``scipy.signal`` SOS layout: ``[b0, b1, b2, 1, a1, a2]`` per section.

    Raises
    ------
    FilterInputError
        A rate <= 0, a cutoff <= 0 or at or above Nyquist, an order < 1.

    Examples
    --------
    >>> lowpass_sos(fs_hz=1000).shape
    (3, 6)
    """
    design = design_cutoff_hz(
        fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order, zero_phase=zero_phase,
        winter_correction=winter_correction,
    )
    return sps.butter(int(order), design, btype="low", fs=float(fs_hz), output="sos")


def lowpass_padlen(*, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5) -> int:
    """Samples of odd extension :func:`lowpass` adds at each end (see the module docs).

    Examples
    --------
    >>> lowpass_padlen(fs_hz=1000), lowpass_padlen(fs_hz=50)
    (500, 25)
    """
    sos = lowpass_sos(fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order)
    first_order = int(min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    scipy_default = 3 * (2 * len(sos) + 1 - first_order)
    return max(scipy_default, math.ceil(3.0 * float(fs_hz) / float(cutoff_hz) - 1e-9))


def lowpass_min_samples(*, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5) -> int:
    """The fewest samples :func:`lowpass` accepts: ``lowpass_padlen(...) + 1``.

    Examples
    --------
    >>> lowpass_min_samples(fs_hz=1000)
    501
    """
    return lowpass_padlen(fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order) + 1


def lowpass(
    x: np.ndarray, *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5,
    winter_correction: bool = False, axis: int = 0,
) -> np.ndarray:
    """Zero-phase Butterworth low-pass (forward-backward ``sosfiltfilt``).

    Parameters
    ----------
    x : array_like
        Samples, any shape; filtered along ``axis``. Integers (raw counts) are accepted.
    fs_hz, cutoff_hz, order, winter_correction
        As :func:`lowpass_sos`. Without the correction the response is -6.02 dB at
        ``cutoff_hz`` and -3.01 dB at :func:`half_power_hz`; with it, -3.01 dB at ``cutoff_hz``.
    axis : int
        The time axis.

    Returns
    -------
    ndarray of float64, the shape of ``x``

    Raises
    ------
    FilterInputError
        Bad rate, cutoff or order; non-finite samples (the first one's index is named); fewer
        samples along ``axis`` than :func:`lowpass_min_samples` (the odd-extension padding of
        :func:`lowpass_padlen` samples needs more than that many).

    Examples
    --------
    >>> import numpy as np
    >>> y = lowpass(np.ones((600, 2)), fs_hz=1000)
    >>> y.shape, bool(np.allclose(y, 1.0))
    ((600, 2), True)
    """
    fs_hz = _validate.positive_rate(fs_hz, "fs_hz")
    sos = lowpass_sos(
        fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order, winter_correction=winter_correction
    )
    arr = _validate.signal(x, axis=axis)
    padlen = lowpass_padlen(fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order)
    n = arr.shape[axis]
    if n <= padlen:
        raise FilterInputError(
            f"recording too short for the filter: {n} samples ({n / fs_hz:.3f} s) along axis "
            f"{axis}; the zero-phase order-{order} {float(cutoff_hz):g} Hz low-pass at "
            f"{fs_hz:g} Hz needs at least {padlen + 1} samples ({(padlen + 1) / fs_hz:.3f} s), "
            f"since it pads each end with an odd extension of {padlen} samples "
            "(three periods of the cutoff)"
        )
    # filtering along the last, contiguous axis is markedly faster than along axis 0
    moved = np.ascontiguousarray(np.moveaxis(arr, axis, -1))
    out = sps.sosfiltfilt(sos, moved, axis=-1, padtype="odd", padlen=padlen)
    return np.moveaxis(out, -1, axis)


def _causal_sos(fs_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    return lowpass_sos(fs_hz=fs_hz, cutoff_hz=cutoff_hz, order=order, zero_phase=False)


def _initial_state(
    sos: np.ndarray, initial_value: InitialValue, first_row: np.ndarray | None, n_channels: int
) -> np.ndarray | None:
    """The sosfilt state (n_sections, 2, n_channels) for an ``initial_value`` option.

    None: zeros. "first": steady state at ``first_row`` (None when no sample has come yet: the
    caller waits). A number or per-channel array: steady state at that value.
    """
    n_sections = sos.shape[0]
    if initial_value is None:
        return np.zeros((n_sections, 2, n_channels))
    if isinstance(initial_value, str):
        if initial_value != "first":
            raise FilterInputError(
                f"initial_value must be None (zero state), 'first' (steady state at the first "
                f"sample) or a value per channel, got {initial_value!r}"
            )
        if first_row is None:
            return None
        value = first_row
    else:
        value = np.asarray(initial_value)
        if value.dtype.kind not in "biuf" or value.ndim > 1:
            raise FilterInputError(
                f"initial_value must be a number or one number per channel, got {initial_value!r}"
            )
        value = value.astype(np.float64)
        if value.ndim == 1 and value.shape[0] not in (1, n_channels):
            raise FilterInputError(
                f"initial_value has {value.shape[0]} values for {n_channels} channel(s)"
            )
        if not np.isfinite(value).all():
            raise FilterInputError(f"initial_value must be finite, got {initial_value!r}")
    value = np.broadcast_to(np.asarray(value, dtype=np.float64), (n_channels,))
    return sps.sosfilt_zi(sos)[:, :, None] * value[None, None, :]


def _as_rows(arr: np.ndarray) -> np.ndarray:
    """A (n,) or (n, ...) array as C-contiguous (n, k) float64."""
    k = int(np.prod(arr.shape[1:], dtype=np.int64))
    return np.ascontiguousarray(arr.reshape(arr.shape[0], k), dtype=np.float64)


def _run(sos: np.ndarray, rows: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The one code path of the causal filters: ``sosfilt`` along axis 0 of (n, k) rows."""
    if rows.shape[0] == 0:
        return rows.copy(), zi
    return sps.sosfilt(sos, rows, axis=0, zi=zi)


def causal_lowpass(
    x: np.ndarray, *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5, axis: int = 0,
    initial_value: InitialValue = "first",
) -> np.ndarray:
    """One forward pass of the Butterworth low-pass (causal: each output uses past input only).

    The response is -3.01 dB at ``cutoff_hz`` and lags: the group delay near 0 Hz of a
    Butterworth of order N is ``sum_k sin((2k - 1) pi / (2N)) / (2 pi f_c)`` (k = 1..N), 0.086 s
    for the defaults (5th order, 6 Hz), more near the cutoff.

    Parameters
    ----------
    x : array_like
        Samples, any shape; filtered along ``axis``.
    fs_hz, cutoff_hz, order
        As :func:`lowpass_sos` (one pass; no Winter correction).
    axis : int
        The time axis.
    initial_value : None, "first", float or array of one value per channel
        The filter's starting state. ``"first"`` (default): steady state at the first sample,
        ``sosfilt_zi(sos) * x[0]``: a constant input gives a constant output from the first
        sample on. None (scipy's ``sosfilt`` default): zero state, as if the input had been 0
        forever: **a signal with an offset then starts from 0 and rises to the offset with the
        step response (about 13 % overshoot for order 5)**, which is wrong for angles that sit
        tens of degrees from 0. Or the resting value per channel.

    Returns
    -------
    ndarray of float64, the shape of ``x``

    Raises
    ------
    FilterInputError
        Bad rate, cutoff, order or initial value; non-finite samples.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.full(5, 40.0)
    >>> causal_lowpass(x, fs_hz=1000, initial_value="first").round(9).tolist()
    [40.0, 40.0, 40.0, 40.0, 40.0]
    >>> bool(causal_lowpass(x, fs_hz=1000, initial_value=None)[-1] < 1.0)  # zero state
    True
    """
    fs_hz = _validate.positive_rate(fs_hz, "fs_hz")
    sos = _causal_sos(fs_hz, cutoff_hz, order)
    arr = _validate.signal(x, axis=axis)
    moved = np.moveaxis(arr, axis, 0)
    rows = _as_rows(moved)
    first = rows[0] if rows.shape[0] else None
    zi = _initial_state(sos, initial_value, first, rows.shape[1])
    if zi is None:  # "first" and no samples at all
        zi = np.zeros((sos.shape[0], 2, rows.shape[1]))
    out, _ = _run(sos, rows, zi)
    return np.moveaxis(out.reshape(moved.shape), 0, axis)


class StreamingLowpass:
    """The causal low-pass with persistent state, for samples that arrive in chunks.

    Feeding a signal in chunks of any sizes (empty chunks included) gives exactly, bit for bit,
    :func:`causal_lowpass` of the whole signal with the same ``initial_value``: both run the
    same ``sosfilt`` code path, and the state carried between chunks is ``sosfilt``'s own.

    Parameters
    ----------
    fs_hz, cutoff_hz, order
        As :func:`causal_lowpass`.
    n_channels : int
        Channels per sample. Chunks are (n,) when there is one channel, or (n, n_channels).
    initial_value : None, "first", float or array
        As :func:`causal_lowpass`: None starts from zero state (scipy's default; wrong for a
        signal with an offset, see there), "first" in the steady state of the first sample of
        the first non-empty chunk.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.linspace(30.0, 40.0, 50)
    >>> f = StreamingLowpass(fs_hz=1000, initial_value="first")
    >>> y = np.concatenate([f.process(x[:7]), f.process(x[7:7]), f.process(x[7:])])
    >>> bool(np.array_equal(y, causal_lowpass(x, fs_hz=1000, initial_value="first")))
    True
    """

    def __init__(
        self, *, fs_hz: float, cutoff_hz: float = 6.0, order: int = 5, n_channels: int = 1,
        initial_value: InitialValue = "first",
    ) -> None:
        self.fs_hz = _validate.positive_rate(fs_hz, "fs_hz")
        self.sos = _causal_sos(self.fs_hz, cutoff_hz, order)
        self.cutoff_hz = float(cutoff_hz)
        self.order = int(order)
        if isinstance(n_channels, bool) or not isinstance(n_channels, int) or n_channels < 1:
            raise FilterInputError(f"n_channels must be an integer >= 1, got {n_channels!r}")
        self.n_channels = n_channels
        self.initial_value = initial_value
        # check the option now (a bad one should fail at construction, not at the first chunk)
        _initial_state(self.sos, initial_value, np.zeros(n_channels), n_channels)
        self.reset()

    def reset(self) -> None:
        """Forget every sample seen: back to the initial state (or waiting for a first sample)."""
        self._zi = _initial_state(self.sos, self.initial_value, None, self.n_channels)

    @property
    def state(self) -> np.ndarray | None:
        """A copy of the filter state, shape (n_sections, 2, n_channels) (None: none yet)."""
        return None if self._zi is None else self._zi.copy()

    def process(self, chunk: np.ndarray) -> np.ndarray:
        """Filter the next samples; returns an array of the chunk's shape.

        Raises
        ------
        FilterInputError
            A chunk of the wrong shape or with non-finite samples; the state is then left as it
            was (the chunk is not consumed).
        """
        arr = _validate.signal(chunk, name="chunk")
        if arr.ndim == 1 and self.n_channels == 1:
            rows = arr.reshape(-1, 1)
        elif arr.ndim == 2 and arr.shape[1] == self.n_channels:
            rows = arr
        else:
            want = "(n,) or (n, 1)" if self.n_channels == 1 else f"(n, {self.n_channels})"
            raise FilterInputError(f"chunk must have shape {want}, got {arr.shape}")
        rows = _as_rows(rows)
        if rows.shape[0] == 0:
            return np.zeros(arr.shape)
        zi = self._zi
        if zi is None:
            zi = _initial_state(self.sos, self.initial_value, rows[0], self.n_channels)
        out, zf = _run(self.sos, rows, zi)
        self._zi = zf
        return out.reshape(arr.shape)
