"""The verdict: each cause (lag, saturation, range of motion) shown by a replay built for it."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.pipeline import replay_stage, torque_demand_nm
from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.replay.setup import ReplaySettings
from gonioflow.replay.verdict import LAG_EXPLAINED_MIN, lag_fit, verdict
from gonioflow.sim import ComputedTorqueController, NukawaModel
from gonioflow.trajectories.reference import Reference

TS = 0.02
Q0 = np.radians([0.0, -60.0, 90.0])


def _knee_wave(amplitude_deg=40.0, w_rad_s=3.0, seconds=8.0, limits=None):
    """The knee swinging about Q0 (a sine), the other joints held; exact derivatives."""
    t = np.arange(int(round(seconds / TS)) + 1) * TS
    a = np.radians(amplitude_deg)
    q = np.tile(Q0, (t.size, 1))
    dq = np.zeros_like(q)
    ddq = np.zeros_like(q)
    q[:, 1] += a * np.sin(w_rad_s * t)
    dq[:, 1] = a * w_rad_s * np.cos(w_rad_s * t)
    ddq[:, 1] = -a * w_rad_s ** 2 * np.sin(w_rad_s * t)
    return Reference(t, q, dq, ddq, position_limits_rad=limits)


def test_lag_fit_recovers_a_known_delay_and_refuses_nothing_to_fit():
    t = np.arange(0, 10, TS)
    for delay in (0.05, 0.12, 0.3):
        e = np.sin(t) - np.sin(t - delay)          # a signal trailing sin(t) by `delay`
        d, share, _ = lag_fit(e, np.cos(t), TS)
        assert d == pytest.approx(delay, rel=0.05) and share > 0.99
    assert lag_fit(np.zeros(50), np.ones(50), TS) is None
    assert lag_fit(np.ones(50), np.zeros(50), TS) is None
    noise = np.random.default_rng(0).normal(size=t.size)
    assert lag_fit(noise, np.cos(t), TS)[1] < LAG_EXPLAINED_MIN  # noise is not a lag


def test_the_papers_law_lags_by_the_friction_time_and_the_verdict_says_so():
    ref = _knee_wave()
    done = replay_stage(ref, ReplaySettings(), reference_info={"file": "wave.csv"})
    v = done.verdict
    assert v["status"] == "not_safe" and not v["safe"]
    assert done.result.completed and done.result.n_ticks == ref.time_s.size
    assert {x["kind"] for x in v["violations"]} == {"tracking"}
    lag = [d for d in v["diagnosis"] if d["joint"] == "knee"][0]
    assert lag["kind"] == "lag" and lag["explained"] >= LAG_EXPLAINED_MIN
    # independent: the linearized error law M (e'' + Kd e' + Kp e) = kfr qd gives, for the
    # knee alone moving, e = (M^-1 kfr)_22 / Kp * qd in the steady state
    m = NukawaModel.table1()
    theory = np.linalg.solve(m.mass_matrix(Q0), np.diag(m.kfr))[1, 1] / 150.0
    assert lag["delay_s"] == pytest.approx(theory, rel=0.25)
    assert lag["expected_friction_lag_s"] == pytest.approx(theory, rel=0.25)
    assert lag["friction_compensation"] is False
    text = v["advice"][0]
    assert f"lags {lag['delay_s']:.2f} s behind on the knee" in text
    assert "does not compensate the joints' viscous friction" in text
    assert "try --friction-compensation" in text
    assert "cause: lag" in v["summary"]
    # the named improvement: the same reference with friction compensation is safe
    fixed = replay_stage(ref, ReplaySettings(friction_compensation=True),
                         reference_info={"file": "wave.csv"})
    assert fixed.verdict["status"] == "safe" and fixed.verdict["violations"] == []


def test_a_tracking_error_that_is_no_lag_is_not_called_one():
    # a controller model three times too light on a hold: the leg sags, the reference
    # does not move, so no delay explains the error
    t = np.arange(101) * TS
    q = np.tile(Q0, (t.size, 1))
    plant = NukawaModel.table1()
    ctrl = ComputedTorqueController(plant.scaled(mass=1 / 3))
    sup = Supervisor(None, path_tolerance_deg=2.0)
    r = replay(t, q, 0 * q, 0 * q, plant=SimPlant(plant), controller=ctrl, supervisor=sup)
    v = verdict(r, sup, controller=ctrl, plant=plant)
    assert v["violations"] and {d["kind"] for d in v["diagnosis"]} == {"tracking"}
    assert all("is not a lag" in a for a in v["advice"])


def test_a_torque_demand_over_a_motor_limit_names_the_motor_and_by_how_much():
    # a hold whose gravity torque at the hip exceeds a 300 N m motor: saturated all along
    t = np.arange(51) * TS
    q = np.tile(Q0, (t.size, 1))
    ref = Reference(t, q, 0 * q, 0 * q)
    plant = NukawaModel.table1()
    limits = (300.0, 371.377, 102.689)
    ctrl = ComputedTorqueController(plant, torque_limits_nm=limits)
    sup = Supervisor(None, path_tolerance_deg=1e6)
    r = replay(t, q, 0 * q, 0 * q, plant=SimPlant(plant), controller=ctrl, supervisor=sup)
    demand = torque_demand_nm(r, ref, ctrl)
    v = verdict(r, sup, controller=ctrl, plant=plant, tau_demand_nm=demand)
    sat = [d for d in v["diagnosis"] if d["kind"] == "saturation"]
    assert [d["joint"] for d in sat] == ["hip"]
    d = sat[0]
    # independent: at the first tick (at rest, on the reference) the law asks for gravity
    g_hip = float(plant.gravity(Q0)[0])
    assert g_hip > 300.0 and demand[0, 0] == pytest.approx(g_hip, rel=1e-9)
    assert d["torque_limit_nm"] == 300.0
    # then the leg sags and the PD term asks for more still
    assert d["demand_max_nm"] >= g_hip and d["demand_max_nm"] == np.nanmax(np.abs(demand[:, 0]))
    assert d["excess_pct"] == pytest.approx(100 * (d["demand_max_nm"] - 300) / 300)
    assert d["saturated_s_max"] == pytest.approx(t.size * TS)
    text = [a for a in v["advice"] if a.startswith("the hip motor")][0]
    assert "at its 300 N m saturation" in text and f"{d['demand_max_nm']:.0f} N m" in text
    sats = [x for x in v["violations"] if x["kind"] == "saturation"]
    assert sats[0]["joint"] == "hip" and sats[0]["start_s"] == 0.0 and sats[0]["unit"] == "s"


def test_a_reference_past_the_range_of_motion_is_flagged_as_the_references():
    limits = ((-0.5, 0.5), (np.radians(-80.0), np.radians(-50.0)), (1.0, 2.2))
    ref = _knee_wave(amplitude_deg=30.0, w_rad_s=1.0, limits=limits)  # -90..-30 deg
    done = replay_stage(ref, ReplaySettings(friction_compensation=True),
                        reference_info={"file": "wave.csv"})
    v = done.verdict
    rom = [d for d in v["diagnosis"] if d["kind"] == "rom"]
    assert [d["joint"] for d in rom] == ["knee"] and rom[0]["reference_beyond"] is True
    # independent: the worst knee angle past -50 deg + 5 deg margin, from the trace
    q_knee = np.degrees(done.result.q[:, 1])
    above, below = q_knee.max() - (-45.0), (-85.0) - q_knee.min()
    assert rom[0]["worst_deg"] == pytest.approx(q_knee.max() if above >= below else q_knee.min())
    assert rom[0]["excess_deg"] == pytest.approx(max(above, below))
    text = [a for a in v["advice"] if "knee (q2) reaches" in a][0]  # no backrest: robot q
    assert "the reference itself goes there" in text and "(robot q2) plus" in text
    ticks = [(x["start_tick"], x["end_tick"]) for x in v["violations"] if x["kind"] == "rom"]
    outside = (q_knee > -45.0) | (q_knee < -85.0)
    inside = np.zeros_like(outside)
    for a, b in ticks:
        inside[a:b + 1] = True
    np.testing.assert_array_equal(inside, outside)


def test_a_robot_that_overshoots_a_reference_inside_its_range():
    t = np.arange(101) * TS
    q = np.tile(Q0, (t.size, 1))
    limits = [(v - np.radians(0.5), v + np.radians(0.5)) for v in Q0]
    plant = NukawaModel.table1()
    ctrl = ComputedTorqueController(plant.scaled(mass=1 / 3))
    sup = Supervisor(limits, rom_margin_deg=1.0, path_tolerance_deg=1e6)
    r = replay(t, q, 0 * q, 0 * q, plant=SimPlant(plant), controller=ctrl, supervisor=sup)
    v = verdict(r, sup, controller=ctrl, plant=plant)
    rom = [d for d in v["diagnosis"] if d["kind"] == "rom"]
    assert rom and all(d["reference_beyond"] is False for d in rom)
    assert any("the robot overshoots it" in a for a in v["advice"])


def test_stop_on_violation_gives_an_aborted_verdict_covering_the_part_replayed():
    ref = _knee_wave()
    done = replay_stage(ref, ReplaySettings(stop_on_violation=True),
                        reference_info={"file": "wave.csv"})
    v = done.verdict
    assert v["status"] == "aborted" and not v["safe"] and v["stop_on_violation"]
    assert done.result.n_ticks < ref.time_s.size
    assert v["replayed_s"] == pytest.approx(done.result.time_s[-1])
    assert v["violations"][-1]["end_tick"] == done.result.stop.tick
    assert "--stop-on-violation" in v["advice"][-1]


def test_the_verdict_block_has_the_agreed_keys():
    done = replay_stage(_knee_wave(seconds=1.0, amplitude_deg=1.0),
                        ReplaySettings(friction_compensation=True),
                        reference_info={"file": "wave.csv"})
    v = done.scores["verdict"]
    assert {"status", "safe", "summary", "violations", "advice", "diagnosis"} <= set(v)
    assert v == {**v, "status": "safe", "safe": True, "violations": [], "advice": [],
                 "diagnosis": []}
    assert v["summary"].startswith("safe: ")


def test_every_diagnosis_key_reads_as_words_in_the_report():
    """The report's Diagnosis (folded) names each key of a real lag, saturation and range of
    motion diagnosis in words with its unit, never as the key itself."""
    import re

    from gonioflow.replay.report import _diagnosis_text

    lag = replay_stage(_knee_wave(), ReplaySettings(), reference_info={"file": "w.csv"})
    limits = ((-0.5, 0.5), (np.radians(-80.0), np.radians(-50.0)), (1.0, 2.2))
    rom = replay_stage(_knee_wave(amplitude_deg=30.0, w_rad_s=1.0, limits=limits),
                       ReplaySettings(friction_compensation=True), reference_info={"file": "w"})
    t = np.arange(51) * TS
    q = np.tile(Q0, (t.size, 1))
    plant = NukawaModel.table1()
    ctrl = ComputedTorqueController(plant, torque_limits_nm=(300.0, 371.377, 102.689))
    sup = Supervisor(None, path_tolerance_deg=1e6)
    r = replay(t, q, 0 * q, 0 * q, plant=SimPlant(plant), controller=ctrl, supervisor=sup)
    sat = verdict(r, sup, controller=ctrl, plant=plant,
                  tau_demand_nm=torque_demand_nm(r, Reference(t, q, 0 * q, 0 * q), ctrl))
    items = [*lag.verdict["diagnosis"], *rom.verdict["diagnosis"], *sat["diagnosis"]]
    assert {d["kind"] for d in items} == {"lag", "rom", "saturation"}
    for d in items:
        text = _diagnosis_text(d)
        names = [part.split(": ")[0] for part in text.split("; ")]
        assert len(names) == len(d) and all("_" not in n for n in names), names
        for key, name in zip(d, names, strict=True):
            unit = re.search(r"_(deg|s|nm|pct)$", key)
            if unit:  # the unit in words: deg, s, N m, %
                assert {"deg": "deg", "s": "s)", "nm": "N m", "pct": "%"}[unit[1]] in name, key


def test_the_range_of_motion_advice_speaks_in_clinical_angles_given_the_backrest():
    """With the reference's backrest the advice names the clinical angle and Table 4-style
    limits (knee flexion, its sign the robot's q2 flipped), the robot's angle in brackets."""
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    limits = ((-0.5, 0.5), (np.radians(-80.0), np.radians(-50.0)), (1.0, 2.2))
    ref = _knee_wave(amplitude_deg=30.0, w_rad_s=1.0, limits=limits)  # q2 -90..-30 deg
    done = replay_stage(ref, ReplaySettings(friction_compensation=True),
                        reference_info={"file": "wave.csv"})
    sup_v = done.verdict
    rom = [d for d in sup_v["diagnosis"] if d["kind"] == "rom"][0]
    # independent: the posture mapping by hand (knee flexion = -q2), at a 165 deg backrest
    v = verdict(done.result, Supervisor(limits), controller=ComputedTorqueController(
        NukawaModel.table1(), friction_compensation=True), backrest_deg=165.0)
    text = [a for a in v["advice"] if "knee flexion reaches" in a][0]
    worst = -rom["worst_deg"]
    assert f"knee flexion reaches {worst:.1f} deg" in text
    assert "range of motion 50.0..80.0 deg plus the 5 deg margin" in text
    assert f"(robot q2 {rom['worst_deg']:.1f} deg)" in text
    assert robot_to_anatomical_deg(0.0, rom["worst_deg"], 90.0, backrest_deg=165.0)[1] == worst


def test_each_joints_clinical_angle_in_the_advice():
    """The posture mapping written out by hand (docs/references.md): hip flexion = q1 + (180 -
    backrest), knee flexion = -q2, ankle dorsiflexion = q3 - 90, for the three joints."""
    from gonioflow.replay.verdict import _clinical_deg

    assert _clinical_deg("hip", 10.0, 165.0) == pytest.approx(25.0)
    assert _clinical_deg("hip", 10.0, 90.0) == pytest.approx(100.0)
    assert _clinical_deg("knee", -100.0, 165.0) == pytest.approx(100.0)
    assert _clinical_deg("ankle", 130.0, 165.0) == pytest.approx(40.0)
    assert _clinical_deg("ankle", 36.0, 90.0) == pytest.approx(-54.0)
