"""nSeq unwrapping: gaps of known size inserted into wrapped counters are recovered exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gonioflow.ingest.nseq import counter_bits, sample_index_from_nseq


@settings(max_examples=300, deadline=None)
@given(
    bits=st.sampled_from([4, 16]),
    start=st.integers(0, 65535),
    steps=st.lists(st.integers(1, 15), min_size=0, max_size=300),
)
def test_wrapped_counter_with_gaps_gives_true_index(bits, start, steps):
    # ground truth: sample numbers with gaps (each step < 2**bits, the counter's limit)
    truth = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    nseq = (start + truth) % (1 << bits)
    np.testing.assert_array_equal(sample_index_from_nseq(nseq, bits=bits), truth)


@settings(max_examples=100, deadline=None)
@given(start=st.integers(0, 10**6), steps=st.lists(st.integers(1, 5000), max_size=200))
def test_counting_counter_gives_true_index(start, steps):
    truth = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    np.testing.assert_array_equal(sample_index_from_nseq(start + truth, bits=None), truth)


def test_repeated_value_of_a_wrapping_counter_is_a_full_cycle_lost():
    # 3 -> 3 on a 4-bit counter: the only reading is that 16 samples passed
    assert sample_index_from_nseq(np.array([2, 3, 3, 4]), bits=4).tolist() == [0, 1, 17, 18]


def test_counting_counter_must_increase():
    with pytest.raises(ValueError, match="row 2"):
        sample_index_from_nseq(np.array([5, 6, 6]), bits=None)


def test_empty_and_counter_width():
    assert sample_index_from_nseq(np.array([], dtype=np.int64), bits=16).size == 0
    assert counter_bits("bitalino", np.array([0, 15])) == 4
    assert counter_bits("biosignalsplux", np.array([0, 65535])) == 16
    assert counter_bits("channeller", np.array([0, 70000])) is None
