"""Sequence counters (nSeq): unwrap them into sample indices, so gaps stay gaps.

biosignalsplux text files count on past 65535 (a counter that does not increase is refused);
its HDF5 files store nSeq as uint16 and wrap at 65536; BITalino's counter is 4 bits and wraps
15 -> 0. Each step between rows is read modulo the counter's width: a step of k means k - 1
dropped samples. On a 16-bit counter a repeated value or a step of more than half the period is
refused (a duplicated row or a counter going backwards is far likelier than 32,768 lost
samples). On BITalino's 4-bit counter nothing can tell: a repeat reads as a full cycle lost
(15 dropped), and a gap of 16 samples or more cannot be seen at all (16 ms at 1 kHz).

Examples
--------
>>> import numpy as np
>>> sample_index_from_nseq(np.array([14, 15, 0, 2, 3]), bits=4).tolist()
[0, 1, 2, 4, 5]
"""

from __future__ import annotations

import numpy as np

from gonioflow.errors import GonioflowError

MAX_STEP = 1 << 31  # a jump of more samples than this in a counting counter is not a gap


class CounterError(GonioflowError, ValueError):
    """A counter that cannot be a sequence of samples; ``row`` is where it goes wrong."""

    def __init__(self, message: str, row: int) -> None:
        super().__init__(message)
        self.row = row


def sample_index_from_nseq(nseq: np.ndarray, *, bits: int | None) -> np.ndarray:
    """Sample index of each row since the first, following the counter.

    Parameters
    ----------
    nseq : ndarray of int
        The counter as written, one value per row.
    bits : int or None
        Counter width where it wraps (4 on BITalino, 16 in biosignalsplux HDF5 files).
        None: the counter never wraps (biosignalsplux text files) and must strictly increase.

    Returns
    -------
    ndarray of int64
        0 for the first row; each later row adds the counter's step.

    Raises
    ------
    CounterError
        A ValueError whose ``row`` (0-based, into ``nseq``) is where it goes wrong: a counting
        counter that does not increase or jumps implausibly far; a 16-bit counter that repeats
        a value or steps back by up to half its period (read as going backwards, not as 32,768
        or more lost samples).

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
    # The steps are computed, checked and summed in the output's own memory: a recording's
    # counter is a row of millions, and each temporary of that size is memory at the peak.
    out = np.empty(nseq.size, dtype=np.int64)
    out[0] = 0
    steps = out[1:]
    np.subtract(nseq[1:], nseq[:-1], out=steps)
    if bits is None:
        if steps.size and (steps.min() <= 0 or steps.max() > MAX_STEP):
            row = int(np.flatnonzero((steps <= 0) | (steps > MAX_STEP))[0]) + 1
            how = "does not increase" if steps[row - 1] <= 0 else "jumps implausibly far"
            raise CounterError(f"nSeq {how} ({int(nseq[row - 1])} then {int(nseq[row])})", row)
    else:
        period = 1 << bits
        steps -= 1  # (steps - 1) % period + 1: a step of 1..period
        steps %= period
        steps += 1
        if bits >= 16 and steps.size and steps.max() > period // 2:
            row = int(np.flatnonzero(steps > period // 2)[0]) + 1
            what = "repeats" if steps[row - 1] == period else "goes backwards"
            raise CounterError(f"nSeq {what} ({int(nseq[row - 1])} then {int(nseq[row])})",
                               row)
    np.cumsum(steps, out=steps)
    return out


def counter_bits(family: str, *, wraps_16_bit: bool) -> int | None:
    """Width of a device's counter.

    BITalino counters are 4 bits. biosignalsplux counters wrap at 16 bits where the container
    stores them as uint16 (HDF5), and count on in text files.

    Examples
    --------
    >>> counter_bits("bitalino_rev", wraps_16_bit=False)
    4
    >>> counter_bits("biosignalsplux", wraps_16_bit=False) is None
    True
    >>> counter_bits("biosignalsplux", wraps_16_bit=True)
    16
    """
    if family.lower().startswith("bitalino"):
        return 4
    return 16 if wraps_16_bit else None
