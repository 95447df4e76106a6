"""Sequence counters (nSeq): unwrap them into sample indices, so gaps stay gaps.

biosignalsplux text files count on past 65535; its HDF5 files store nSeq as uint16 and wrap at
65536; BITalino's counter is 4 bits and wraps 15 -> 0. Each step between rows is read modulo the
counter's width: a step of k means k - 1 dropped samples. A step of 0 (the counter repeated)
reads as a full cycle lost (``2**bits - 1`` dropped), the only reading a wrapping counter allows;
a gap of ``2**bits`` samples or more cannot be seen in a wrapping counter at all (16 samples on a
BITalino: 16 ms at 1 kHz).

Examples
--------
>>> import numpy as np
>>> sample_index_from_nseq(np.array([14, 15, 0, 2, 3]), bits=4).tolist()
[0, 1, 2, 4, 5]
"""

from __future__ import annotations

import numpy as np


def sample_index_from_nseq(nseq: np.ndarray, *, bits: int | None) -> np.ndarray:
    """Sample index of each row since the first, following the counter.

    Parameters
    ----------
    nseq : ndarray of int
        The counter as written, one value per row.
    bits : int or None
        Counter width where it wraps (4, 16). None: the counter never wraps (it must increase).

    Returns
    -------
    ndarray of int64
        0 for the first row; each later row adds the counter's step.

    Raises
    ------
    ValueError
        With ``bits=None``, if the counter does not strictly increase (message names the row).

    Examples
    --------
    >>> sample_index_from_nseq(np.array([65534, 65535, 0, 1]), bits=16).tolist()
    [0, 1, 2, 3]
    >>> sample_index_from_nseq(np.array([10, 11, 13]), bits=None).tolist()
    [0, 1, 3]
    """
    nseq = np.asarray(nseq, dtype=np.int64)
    if nseq.size == 0:
        return np.zeros(0, dtype=np.int64)
    steps = np.diff(nseq)
    if bits is None:
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            raise ValueError(f"nSeq does not increase at row {int(bad[0]) + 1}")
    else:
        period = 1 << bits
        steps = (steps - 1) % period + 1
    out = np.empty(nseq.size, dtype=np.int64)
    out[0] = 0
    np.cumsum(steps, out=out[1:])
    return out


def counter_bits(family: str, nseq: np.ndarray) -> int | None:
    """Width of a device's counter, from its family and values.

    BITalino counters are 4 bits. A counter that goes past 65535 (biosignalsplux text files)
    does not wrap: None. Otherwise 16 bits.

    Examples
    --------
    >>> counter_bits("bitalino_rev", np.array([0, 1]))
    4
    >>> counter_bits("biosignalsplux", np.array([65535, 65536])) is None
    True
    """
    if family.lower().startswith("bitalino"):
        return 4
    if nseq.size and int(np.max(nseq)) > 0xFFFF:
        return None
    return 16
