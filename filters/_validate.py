"""Argument checks shared by the filters stage; every refusal is a :class:`FilterInputError`.

Examples
--------
>>> positive_rate(1000, "fs_hz")
1000.0
>>> try:
...     cutoff(25.0, 50.0)
... except FilterInputError as err:
...     print(str(err)[:56])
cutoff_hz = 25 Hz is at or above the Nyquist frequency 2
>>> import numpy as np
>>> try:
...     signal(np.array([[1.0, 2.0], [np.nan, 3.0]]))
... except FilterInputError as err:
...     print(str(err)[:47])
x has a non-finite sample (nan) at index (1, 0)
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from gonioflow.filters.errors import FilterInputError


def positive_rate(value: object, name: str) -> float:
    """A finite rate > 0 in hertz, as float; refuse anything else."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise FilterInputError(f"{name} must be a number of hertz, got {value!r}")
    out = float(value)
    if not math.isfinite(out) or out <= 0:
        raise FilterInputError(f"{name} must be finite and > 0 Hz, got {out!r}")
    return out


def cutoff(cutoff_hz: object, fs_hz: float, name: str = "cutoff_hz") -> float:
    """A cutoff strictly between 0 and the Nyquist frequency ``fs_hz / 2``."""
    if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, Real):
        raise FilterInputError(f"{name} must be a number of hertz, got {cutoff_hz!r}")
    out = float(cutoff_hz)
    nyquist = fs_hz / 2.0
    if not math.isfinite(out) or out <= 0:
        raise FilterInputError(f"{name} must be finite and > 0 Hz, got {out!r}")
    if out >= nyquist:
        raise FilterInputError(
            f"{name} = {out:g} Hz is at or above the Nyquist frequency {nyquist:g} Hz "
            f"(half of fs_hz = {fs_hz:g} Hz): a low-pass there does nothing a sampled signal "
            "can show; choose a lower cutoff"
        )
    return out


def filter_order(order: object) -> int:
    """A filter order: an integer >= 1."""
    if isinstance(order, bool) or not isinstance(order, Integral):
        raise FilterInputError(f"order must be an integer >= 1, got {order!r}")
    if order < 1:
        raise FilterInputError(f"order must be an integer >= 1, got {order}")
    return int(order)


def signal(x: object, name: str = "x", axis: int | None = None) -> np.ndarray:
    """``x`` as a float64 array of real, finite numbers with at least one dimension.

    With ``axis`` given, also check that the axis exists. A non-finite value is refused with its
    index (row, and column where ``x`` has more than one dimension).
    """
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise FilterInputError(
            f"{name} must hold real numbers, got an array of dtype {arr.dtype}"
        )
    if arr.ndim == 0:
        raise FilterInputError(f"{name} must be an array of samples, got a scalar")
    if axis is not None and not -arr.ndim <= axis < arr.ndim:
        raise FilterInputError(f"axis {axis} is out of range for {name} of shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    finite = np.isfinite(arr)
    if not finite.all():
        bad = tuple(int(i) for i in np.unravel_index(int(np.argmin(finite.ravel())), arr.shape))
        value = arr[bad]
        where = f"index {bad[0]}" if arr.ndim == 1 else f"index {bad}"
        raise FilterInputError(
            f"{name} has a non-finite sample ({value}) at {where}: filters need finite "
            "samples (fill or cut the bad stretch first)"
        )
    return arr
