"""Montage detection from the held values."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.calibrate.holds import Hold
from gonioflow.calibrate.montage import MontageError, detect_montage

G = np.full(3, 200.0)
LABELS = ["a", "b", "c"]


def h(*raw):
    return Hold(0.0, np.array(raw, dtype=float), np.zeros(len(raw)), (0.0, 0.0))


def test_largest_change_wins():
    holds = {"hip": [h(0, 0, 0), h(18000, 400, 0)], "knee": [h(0, 0, 0), h(0, 100, 17000)]}
    assert detect_montage(LABELS, holds, gains_counts_per_deg=G) == {"hip": "a", "knee": "c"}


def test_candidates_restrict_the_choice():
    holds = {"hip": [h(0, 0, 0), h(18000, 8000, 0)]}
    assert detect_montage(LABELS, holds, gains_counts_per_deg=G) == {"hip": "a"}
    assert detect_montage(LABELS, holds, gains_counts_per_deg=G, candidates=[1, 2]) == {"hip": "b"}


@pytest.mark.parametrize("holds, what", [
    ({"hip": [h(0, 0, 0), h(9000, 6000, 0)]}, "ambiguous"),
    ({"hip": [h(0, 0, 0), h(500, 0, 0)]}, "no channel moved"),
    ({"hip": [h(0, 0, 0), h(18000, 0, 0)], "knee": [h(0, 0, 0), h(18000, 0, 0)]},
     "would both be channel a"),
])
def test_refusals_name_the_candidates(holds, what):
    with pytest.raises(MontageError, match=what):
        detect_montage(LABELS, holds, gains_counts_per_deg=G)
