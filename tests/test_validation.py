"""Table 5: the eleven hold trials, their set-up, normalized ISE, and outcomes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gonioflow.sim import NukawaModel, SimInputError
from gonioflow.sim.validation import (
    TRIALS,
    normalized_ise_deg2,
    outcome,
    run_table5,
    run_trial,
    trial,
)

SUPINE, STANDING, SITTING = (0.0, 0.0, 90.0), (-90.0, 0.0, 90.0), (0.0, -90.0, 90.0)


def test_the_eleven_trials_as_table_5_sets_them_up():
    assert [t.name for t in TRIALS] == ["A1", "A2", "A3", "B1", "B2", "B3", "C1", "C2", "C3",
                                        "D", "E"]
    modes = {"A": "full", "B": "none", "C": "gravity", "D": "coriolis", "E": "inertia"}
    for t in TRIALS:
        assert t.mode == modes[t.name[0]]
        assert t.paper_outcome == ("held" if t.name[0] in "AC" else "fell")
    for family in "ABC":
        assert [trial(f"{family}{i}").initial_deg for i in (1, 2, 3)] == [SUPINE, STANDING,
                                                                          SITTING]
    assert trial("D").initial_deg == trial("E").initial_deg == SUPINE
    # as printed: backrests, and C3's initial position (the same as C2's)
    assert [t.backrest_deg for t in TRIALS] == [180, 90, 90, 180, 90, 90, 90, 90, 90, 90, 90]
    assert trial("C3").paper_initial_deg == STANDING
    assert all(t.paper_initial_deg == t.initial_deg for t in TRIALS if t.name != "C3")
    assert trial("B1").paper_ise_deg2 == (8.683e+03, 361.3, 2.809e+03)
    assert trial("E").paper_ise_deg2 == (8.464e+03, 454.154, 1.488e+03)
    assert trial("c2").name == "C2"
    with pytest.raises(SimInputError):
        trial("F1")


@pytest.fixture(scope="module")
def table5():
    return {r.trial.name: r for r in run_table5(duration_s=3.0)}


def test_a_and_c_hold_far_below_one_square_degree(table5):
    for name in ("A1", "A2", "A3", "C1", "C2", "C3"):
        r = table5[name]
        assert r.outcome == "held" and r.matches_paper
        assert (r.ise_deg2 < 1e-6).all(), (name, r.ise_deg2)  # "far below 1 deg^2"
        assert not r.saturated.any()


def test_b_d_and_e_fall(table5):
    for name in ("B1", "B2", "B3", "D", "E"):
        r = table5[name]
        assert r.outcome == "fell" and r.matches_paper
        assert not r.saturated.any()
    for name in ("B1", "B3", "D", "E"):
        assert table5[name].ise_deg2[0] > 1000  # the hip
    # B2 starts standing, leg hanging: only the horizontal foot drops, so the fall is at the
    # ankle; Table 5 too has B2's hip at 7.3 deg^2 and its ankle at 2004
    b2 = table5["B2"]
    assert b2.ise_deg2[2] > 1000 and b2.ise_deg2[0] < 50


def test_inertia_mode_under_a_hold_is_no_torque(table5):
    np.testing.assert_array_equal(table5["E"].ise_deg2, table5["B1"].ise_deg2)


def test_a_leg_that_falls_and_hangs_scores_about_90_squared():
    r = run_trial(trial("B1"), duration_s=10.0)
    # the thigh ends hanging (-90 deg): the hip error tends to 90 deg, so ISE -> 8100
    assert math.degrees(r.run.q[-1, 0]) == pytest.approx(-90.0, abs=2.0)
    assert 7000 < r.ise_deg2[0] < 9000
    assert r.max_abs_error_deg[0] > 90  # it swings past hanging before friction stops it


def test_a_controller_model_off_by_20_percent():
    model = NukawaModel.table1().scaled(mass=1.2)
    a1 = run_trial(trial("A1"), controller_model=model, duration_s=4.0)
    c1 = run_trial(trial("C1"), controller_model=model, duration_s=4.0)
    # the full law keeps the leg, 1.35 deg off; gravity alone, 20 % too strong, pushes it away
    assert a1.outcome == "drifted" and 1.0 < a1.max_abs_error_deg.max() < 2.0
    assert c1.outcome == "fell" and not c1.matches_paper


def test_normalized_ise_by_hand():
    assert normalized_ise_deg2([0.0, 2.0], [90.0, 90.0]) == pytest.approx(8100.0)
    t = np.linspace(0.0, 4.0, 4001)
    e = np.stack([3.0 * t, np.full_like(t, 2.0)], axis=1)  # (1/T) int (3t)^2 = 3 T^2
    np.testing.assert_allclose(normalized_ise_deg2(t, e), [3 * 4.0 ** 2, 4.0], rtol=1e-6)
    with pytest.raises(SimInputError):
        normalized_ise_deg2([0.0], [1.0])
    with pytest.raises(SimInputError):
        normalized_ise_deg2([0.0, 0.0, 1.0], [1.0, 1.0, 1.0])


def test_outcome_thresholds():
    assert outcome([0.99, 0.0, 0.0]) == "held"
    assert outcome([1.0, 0.0, 0.0]) == "drifted"
    assert outcome([0.0, 10.0, 0.0]) == "drifted"
    assert outcome([0.0, 0.0, 10.01]) == "fell"


def test_to_dict_has_stable_keys(table5):
    d = table5["B2"].to_dict()
    assert d["trial"] == "B2" and d["mode"] == "none" and d["mode_label"] == "0"
    assert d["initial_deg"] == [-90.0, 0.0, 90.0] and d["outcome"] == "fell"
    assert d["paper"] == {"ise_deg2": [7.3, 103.4, 2004.0], "outcome": "fell",
                          "initial_deg": [-90.0, 0.0, 90.0]}
    assert len(d["ise_deg2"]) == 3 and d["saturated"] == [False, False, False]
