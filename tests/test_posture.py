"""Posture mapping: the paper's three postures come out anatomically right, and it inverts."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.trajectories.posture import (
    POSTURE_BACKREST_DEG,
    anatomical_to_robot_deg,
    robot_to_anatomical_deg,
)


@pytest.mark.parametrize("posture, q_deg, anatomical_deg", [
    # Nukawa paper: supine q = (0, 0, 90) at 180; sitting (0, -90, 90) at 90; standing
    # (-90, 0, 90) at 90. Anatomically: lying flat, sitting with hip and knee at 90, standing.
    ("supine", (0, 0, 90), (0, 0, 0)),
    ("sitting", (0, -90, 90), (90, 90, 0)),
    ("standing", (-90, 0, 90), (0, 0, 0)),
])
def test_paper_postures(posture, q_deg, anatomical_deg):
    b = POSTURE_BACKREST_DEG[posture]
    assert robot_to_anatomical_deg(*q_deg, backrest_deg=b) == pytest.approx(anatomical_deg)


def test_round_trip_on_arrays():
    rng = np.random.default_rng(0)
    q = rng.uniform(-120, 130, (3, 50))
    for b in (90.0, 165.0, 180.0):
        back = anatomical_to_robot_deg(*robot_to_anatomical_deg(*q, backrest_deg=b),
                                       backrest_deg=b)
        np.testing.assert_allclose(np.array(back), q, atol=1e-12)
