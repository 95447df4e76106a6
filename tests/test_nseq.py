"""nSeq unwrapping: gaps of known size inserted into wrapped counters are recovered exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gonioflow.ingest.nseq import CounterError, counter_bits, sample_index_from_nseq


@settings(max_examples=300, deadline=None)
@given(
    bits=st.sampled_from([4, 16]),
    start=st.integers(0, 65535),
    steps=st.lists(st.integers(1, 15), min_size=0, max_size=300),
)
def test_wrapped_counter_with_gaps_gives_true_index(bits, start, steps):
    # ground truth: sample numbers with gaps (each step below 2**bits and, on 16 bits, below
    # half the period: the counter's limits)
    truth = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    nseq = (start + truth) % (1 << bits)
    np.testing.assert_array_equal(sample_index_from_nseq(nseq, bits=bits), truth)


@settings(max_examples=100, deadline=None)
@given(start=st.integers(0, 10**6), steps=st.lists(st.integers(1, 5000), max_size=200))
def test_counting_counter_gives_true_index(start, steps):
    truth = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    np.testing.assert_array_equal(sample_index_from_nseq(start + truth, bits=None), truth)


def test_repeated_value_of_a_4bit_counter_is_a_full_cycle_lost():
    # 3 -> 3 on a 4-bit counter: the only reading is that 16 samples passed
    assert sample_index_from_nseq(np.array([2, 3, 3, 4]), bits=4).tolist() == [0, 1, 17, 18]


@pytest.mark.parametrize("nseq, bits, row, what", [
    ([5, 6, 6], None, 2, "does not increase (6 then 6)"),
    ([5, 6, 3], None, 2, "does not increase (6 then 3)"),
    ([0, 1, 2**40], None, 2, "jumps implausibly far"),
    ([7, 8, 8, 9], 16, 2, "repeats (8 then 8)"),
    ([7, 8, 3], 16, 2, "goes backwards (8 then 3)"),
])
def test_impossible_counters_are_refused_at_their_row(nseq, bits, row, what):
    with pytest.raises(CounterError, match=what.replace("(", r"\(").replace(")", r"\)")) as exc:
        sample_index_from_nseq(np.array(nseq), bits=bits)
    assert exc.value.row == row


def test_empty_and_counter_width():
    assert sample_index_from_nseq(np.array([], dtype=np.int64), bits=16).size == 0
    assert counter_bits("bitalino", wraps_16_bit=False) == 4
    assert counter_bits("biosignalsplux", wraps_16_bit=True) == 16
    assert counter_bits("channeller", wraps_16_bit=False) is None
