"""Held values and motion in the event window, against hand-made signals."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.calibrate.holds import hold_at
from gonioflow.ingest.transfer import nominal_counts_per_deg
from gonioflow.recording import Channel, Device


def _dev(counts):
    counts = np.asarray(counts, dtype=np.int64).reshape(len(counts), -1)
    chans = [Channel(k + 1, f"c{k}", "GONIO", 16) for k in range(counts.shape[1])]
    return Device("AA", "biosignalsplux", 1000.0, chans, counts, np.arange(len(counts)))


def test_median_resists_a_spike_and_motion_measures_a_ramp():
    rng = np.random.default_rng(0)
    n = 3000
    still = 30000 + rng.normal(0, 20, n)
    still[1500] = 65000  # a spike does not move the median
    ramp = 30000 + np.arange(n) * 2.0  # 2 counts per ms
    h = hold_at(_dev(np.column_stack([still, ramp]).round()), 1.5, window_s=0.5)
    assert h.raw_counts[0] == pytest.approx(30000, abs=3)
    # block medians sit at the blocks' centres: from 25 ms to 475 ms into the window
    expected = 2.0 * (500 - 50) / nominal_counts_per_deg(resolution_bits=16)
    assert h.motion_deg[1] == pytest.approx(expected, rel=0.01)
    assert h.motion_deg[0] < 0.2 * expected
    assert h.window_s == (1.25, 1.75)


def test_event_outside_the_recording():
    with pytest.raises(ValueError, match="outside the recording"):
        hold_at(_dev(np.zeros(100)), 5.0)
