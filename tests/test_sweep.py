"""Sweep cases, tasks and rows: axes, grouping, failures, and rows against single replays."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from helpers import demand_pct_of_limit

from gonioflow.replay import SimPlant, Supervisor, replay, scores
from gonioflow.sim import NukawaModel
from gonioflow.studies.sweep import (
    JOINT_KEYS,
    SweepAxes,
    SweepCase,
    SweepError,
    SweepSettings,
    SweepTask,
    build_cases,
    case_models,
    parse_axis,
    plan_tasks,
    run_task,
)
from gonioflow.trajectories.reference import Reference


def test_parse_axis_ranges_lists_and_refusals():
    assert parse_axis("1.44:1.85:0.01", name="h") == tuple(
        round(1.44 + 0.01 * i, 2) for i in range(42))
    assert parse_axis("50:100:2", name="m")[-1] == 100.0
    assert len(parse_axis("50:100:2", name="m")) == 26
    assert parse_axis("0.1", name="td") == (0.1,)
    assert parse_axis("-0.2:0.2:0.1", name="e") == (-0.2, -0.1, 0.0, 0.1, 0.2)
    for bad, match in [("1:2", "start:stop:step"), ("2:1:0.1", "stops before"),
                       ("a,b", "not a number"), ("1,1", "repeats"), ("", "no finite"),
                       ("1:nan:1", "finite"), ("0:1e9:1", "at most")]:
        with pytest.raises(SweepError, match=match):
            parse_axis(bad, name="x")


def test_axes_refuse_what_is_not_a_sweep():
    with pytest.raises(SweepError, match="heights_m"):
        SweepAxes(heights_m=(0.0,))
    with pytest.raises(SweepError, match="sexes"):
        SweepAxes(sexes=("other",))
    with pytest.raises(SweepError, match="fraction"):
        SweepAxes(model_mass_error=(20.0,))
    with pytest.raises(SweepError, match="model_mass_error"):
        SweepAxes(model_mass_error=(-1.0,))
    for bad in (("x",), (None,), ([1.7],)):  # a ValueError or TypeError before (internal error)
        with pytest.raises(SweepError, match="heights_m must be one or more finite values"):
            SweepAxes(heights_m=bad)
    # a subject no case could be built for (centimetres, grams): refused before any runs
    with pytest.raises(SweepError, match="17 is not a person's height in metres.*centimetres"):
        SweepAxes(heights_m=(1.6, 17.0))
    with pytest.raises(SweepError, match="5 is not a person's mass in kilograms"):
        SweepAxes(masses_kg=(5.0, 60.0))
    assert SweepAxes(heights_m=(0.5, 2.99), masses_kg=(10.0, 499.0)).heights_m == (0.5, 2.99)


def test_cases_are_the_product_of_the_axes_in_a_fixed_order():
    axes = SweepAxes(heights_m=(1.5, 1.6), masses_kg=(60, 80, 90), sexes=("male", "female"),
                     kp=(100, 150), td_s=(0.1,), model_mass_error=(-0.1, 0.1))
    cases = build_cases(axes, ["a", "b"])
    assert len(cases) == 2 * 2 * 3 * 2 * 2 * 1 * 2
    assert [c.case_id for c in cases] == list(range(len(cases)))
    combos = {(c.exercise, c.height_m, c.mass_kg, c.sex, c.kp, c.td_s, c.model_mass_error)
              for c in cases}
    assert len(combos) == len(cases)
    assert cases[0] == SweepCase(0, "a", 1.5, 60.0, "male", 100.0, 0.1, -0.1)
    assert cases[1].model_mass_error == 0.1 and cases[2].kp == 150.0
    assert [c.in_design_range for c in cases[::8]] == [True, True, False] * 4
    with pytest.raises(SweepError, match="distinct"):
        build_cases(axes, ["a", "a"])


def test_tasks_group_one_exercise_and_do_not_depend_on_anything_else():
    refs = {n: "x" for n in "ab"}
    cases = build_cases(SweepAxes(heights_m=(1.5, 1.6, 1.7), masses_kg=(60, 70, 80, 90, 100)),
                        ["a", "b"])
    tasks = plan_tasks(cases, refs, SweepSettings(), chunk_size=4)
    assert sorted(len(t.cases) for t in tasks) == [3, 3] + [4] * 6   # 15 -> 4 near-equal parts
    assert [i for t in tasks for i in t.case_ids] == list(range(30))
    assert all(len({c.exercise for c in t.cases}) == 1 for t in tasks)
    with pytest.raises(SweepError, match="no reference"):
        plan_tasks(cases, {"a": refs["a"]}, SweepSettings())


def _hold_reference(seconds: float = 0.6):
    t = np.arange(0, seconds + 1e-9, 0.02)
    q = np.radians([10.0, -60.0, 80.0]) + 0.15 * np.sin(2 * np.pi * t / seconds)[:, None]
    dq = 0.15 * 2 * np.pi / seconds * np.cos(2 * np.pi * t / seconds)[:, None] * np.ones(3)
    ddq = -0.15 * (2 * np.pi / seconds) ** 2 * np.sin(2 * np.pi * t / seconds)[:, None] * np.ones(3)
    limits = ((-0.5, 1.0), (-2.0, 0.1), (0.5, 2.2))
    return Reference(t, q, dq, ddq, position_limits_rad=limits)


def test_rows_agree_with_single_replays_of_each_case():
    ref = _hold_reference()
    settings = SweepSettings(friction_compensation=True, foot_link_m=0.3278)
    cases = build_cases(SweepAxes(heights_m=(1.44, 1.85), masses_kg=(50, 100), kp=(60, 150),
                                  model_mass_error=(0.0, 0.3)), ["wave"])
    rows = run_task(SweepTask(ref, tuple(cases), settings))
    assert {r["status"] for r in rows} >= {"completed"}
    saturating = 0
    for case, row in zip(cases, rows, strict=True):
        plant, ctrl = case_models(case, settings)
        assert ctrl.kp[0] == case.kp and ctrl.friction_compensation
        factor = 1 + case.model_mass_error
        assert ctrl.model.masses_kg[1] == pytest.approx(plant.masses_kg[1] * factor)
        res = replay(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2, plant=SimPlant(plant),
                     controller=ctrl, supervisor=Supervisor(ref.position_limits_rad))
        sc = scores(res, position_limits_rad=ref.position_limits_rad)
        assert row["status"] == ("completed" if res.completed else "stopped")
        assert row["ticks"] == res.n_ticks
        for j in ("hip", "knee", "ankle"):
            js = sc["joints"][j]
            for key in ("normalized_ise_deg2", "torque_max_nm", "angle_min_deg",
                        "rom_headroom_max_deg", "saturated_ticks"):
                assert row[f"{j}_{key}"] == pytest.approx(js[key], rel=1e-9, abs=1e-12)
        demand = demand_pct_of_limit(res, ctrl, ref.ddq_rad_s2)
        for i, j in enumerate(("hip", "knee", "ankle")):
            assert row[f"{j}_torque_peak_pct_of_limit"] == pytest.approx(demand[i], rel=1e-9)
            applied = max(abs(row[f"{j}_torque_max_nm"]), abs(row[f"{j}_torque_min_nm"]))
            if row[f"{j}_saturated_ticks"]:           # asked for more than the motor gives
                assert demand[i] > 100 and applied == row[f"{j}_torque_limit_nm"]
            else:
                assert demand[i] == pytest.approx(100 * applied / row[f"{j}_torque_limit_nm"])
        saturating += row["saturated_ticks_any_motor"] > 0
    assert saturating                                   # the check above saw both kinds


def test_failures_are_rows_with_their_reason():
    refused = run_task(SweepTask("reference refused: ROM",
                                 (SweepCase(0, "x", 1.7, 70.0), SweepCase(1, "x", 1.8, 70.0))))
    assert [r["status"] for r in refused] == ["failed", "failed"]
    assert refused[0]["failure"] == "reference refused: ROM"
    assert all(math.isnan(refused[0][f"knee_{k}"]) for k in JOINT_KEYS)
    # a subject that is not a person fails alone; the other case of the task runs
    rows = run_task(SweepTask(_hold_reference(), (SweepCase(0, "wave", 1.7, 70.0),
                                                  SweepCase(1, "wave", 3.5, 70.0))))
    assert rows[0]["status"] in ("completed", "stopped")
    assert rows[1]["status"] == "failed" and rows[1]["failure"].startswith("model:")


def test_design_range_warnings_do_not_leak():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        case_models(SweepCase(0, "x", 1.9, 99.0), SweepSettings())


def test_settings_refusals():
    with pytest.raises(SweepError, match="path_tolerance_deg"):
        SweepSettings(path_tolerance_deg=0.0)
    with pytest.raises(SweepError, match="foot_link_m"):
        SweepSettings(foot_link_m=-1.0)
    with pytest.raises(SweepError, match="torque_limits_nm"):
        SweepSettings(torque_limits_nm=(1.0, 0.0, 1.0))
    with pytest.raises(SweepError, match="foot_link_m"):
        SweepSettings(foot_link_m="table1")
    assert SweepSettings(foot_link_m="table3").foot_link_m == "table3"
    # the default foot link is the robot's; Table 3's is a choice (domain.md section 6)
    assert NukawaModel.from_subject(height_m=1.7, mass_kg=70).lengths_m[2] == 0.3278
    assert case_models(SweepCase(0, "x", 1.7, 70.0), SweepSettings())[0].lengths_m[2] == 0.3278
    short = case_models(SweepCase(0, "x", 1.7, 70.0), SweepSettings(foot_link_m="table3"))[0]
    assert short.lengths_m[2] == pytest.approx(1.7 * 0.0425, abs=1e-15)


def test_a_case_out_of_range_from_its_first_tick_is_a_row_and_the_task_goes_on():
    ref = _hold_reference()
    outside = Reference(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2,  # q1 starts
                        position_limits_rad=((0.5, 1.0), (-2.0, 0.1), (0.5, 2.2)))  # below 0.5
    rows = run_task(SweepTask(outside, (SweepCase(0, "wave", 1.7, 70.0),
                                        SweepCase(1, "wave", 3.5, 70.0))))
    # the whole reference is replayed; its violation starts at the first tick
    assert rows[0]["status"] == "completed" and rows[0]["safe"] is False
    assert rows[0]["ticks"] == ref.time_s.size and rows[0]["first_violation_s"] == 0.0
    assert rows[0]["violation_kinds"].startswith("rom:hip")
    assert math.isfinite(rows[0]["hip_normalized_ise_deg2"])
    assert rows[1]["status"] == "failed" and rows[1]["reference_ticks"] == ref.time_s.size
    assert rows[1]["safe"] is False


def test_too_many_cases_are_refused_before_they_are_built():
    axes = SweepAxes(heights_m=parse_axis("1.44:1.85:0.0001", name="h"),
                     masses_kg=parse_axis("50:100:0.01", name="m"))
    with pytest.raises(SweepError, match="more than 1000000"):
        build_cases(axes, ["a"])
