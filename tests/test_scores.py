"""Replay scores against hand-computed values on constructed signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.replay.scores import (
    iae_deg_s,
    ise_deg2_s,
    joint_scores,
    lag_s,
    max_abs_error_deg,
    rms_error_deg,
    scores,
    timing,
)
from gonioflow.sim import ComputedTorqueController, NukawaModel
from gonioflow.sim.validation import normalized_ise_deg2


def test_constant_error():
    t = np.linspace(0, 2, 101)
    e = np.full(101, -3.0)
    assert ise_deg2_s(t, e) == pytest.approx(18.0)     # 9 deg^2 * 2 s
    assert iae_deg_s(t, e) == pytest.approx(6.0)       # 3 deg * 2 s
    assert rms_error_deg(e) == pytest.approx(3.0)
    assert max_abs_error_deg(e) == 3.0


def test_triangle_error_by_hand():
    # e = 0, 2, 0, -2, 0 at t = 0..4 s: trapezoids of e^2 = 0,4,0,4,0 -> 2+2+2+2 = 8
    t = np.arange(5.0)
    e = np.array([0.0, 2.0, 0.0, -2.0, 0.0])
    assert ise_deg2_s(t, e) == 8.0
    assert iae_deg_s(t, e) == 4.0
    assert rms_error_deg(e) == pytest.approx(math.sqrt(8 / 5))
    assert max_abs_error_deg(e) == 2.0
    s = joint_scores(t, e, np.zeros(5), np.zeros(5), np.zeros(5, bool), dt_s=1.0,
                     torque_limit_nm=1.0)
    assert s["normalized_ise_deg2"] == 2.0           # 8 deg^2 s / 4 s
    assert s["normalized_ise_deg2"] == float(normalized_ise_deg2(t, e))


def test_uneven_ramp_error():
    # e = t on [0, 1] at 0.5 s steps: trapezoid of t^2 = 0.25*(0+0.25)+0.25*(0.25+1) = 0.375
    t = np.array([0.0, 0.5, 1.0])
    assert ise_deg2_s(t, t) == pytest.approx(0.375)
    assert iae_deg_s(t, t) == pytest.approx(0.5)


@pytest.mark.parametrize("delay_s", [0.0, 0.1, 0.24, -0.06])
def test_lag_of_a_delayed_signal_whole_samples(delay_s):
    t = np.arange(0, 10, 0.02)
    desired = 30 * np.sin(2 * np.pi * t / 4) + 5 * np.sin(2 * np.pi * t / 1.3)
    actual = 30 * np.sin(2 * np.pi * (t - delay_s) / 4) + 5 * np.sin(2 * np.pi * (t - delay_s)
                                                                     / 1.3)
    assert lag_s(desired, actual, 0.02) == pytest.approx(delay_s, abs=0.002)  # 1/10 sample


def test_lag_of_a_fractional_delay_within_a_tenth_of_a_sample():
    t = np.arange(0, 10, 0.02)
    desired = 20 * (1 - np.cos(2 * np.pi * t / 5))
    actual = 20 * (1 - np.cos(2 * np.pi * (t - 0.031) / 5))
    assert lag_s(desired, actual, 0.02) == pytest.approx(0.031, abs=0.002)


def test_lag_is_none_without_motion():
    assert lag_s(np.full(100, 12.0), np.linspace(0, 1, 100), 0.02) is None
    assert lag_s(np.full(100, 12.0) + np.linspace(0, 0.4, 100), np.zeros(100), 0.02) is None


def test_timing_by_hand():
    c = [1.0, 2.0, 3.0, 4.0]
    got = timing(c, 2.5)
    assert got["mean_s"] == 2.5 and got["sd_s"] == pytest.approx(math.sqrt(5 / 3))
    assert got["p50_s"] == 2.5 and got["p99_s"] == pytest.approx(3.97)  # 3 + 0.97 * (4 - 3)
    assert got["max_s"] == 4.0 and got["deadline_misses"] == 2 and got["ticks"] == 4


def test_torque_and_rom_scores():
    s = joint_scores([0.0, 1.0, 2.0], [10.0, 20.0, 30.0], [11.0, 19.0, 33.0],
                     [-40.0, 20.0, 80.0], [False, False, True], dt_s=1.0,
                     torque_limit_nm=80.0, rom_deg=(0.0, 35.0))
    assert s["torque_max_nm"] == 80.0 and s["torque_min_nm"] == -40.0
    assert s["torque_max_pct_of_limit"] == 100.0 and s["torque_min_pct_of_limit"] == -50.0
    assert s["saturated_ticks"] == 1
    assert s["angle_min_deg"] == 11.0 and s["angle_max_deg"] == 33.0
    assert s["rom_headroom_min_deg"] == 11.0 and s["rom_headroom_max_deg"] == 2.0
    none = joint_scores([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 2.0], [False, False],
                        dt_s=1.0, torque_limit_nm=math.inf)
    assert none["torque_limit_nm"] is None and none["torque_max_pct_of_limit"] is None
    assert none["rom_min_deg"] is None


JOINT_KEYS = {
    "ise_deg2_s", "normalized_ise_deg2", "iae_deg_s", "rms_error_deg", "max_abs_error_deg",
    "lag_s", "torque_max_nm", "torque_min_nm", "torque_limit_nm", "torque_max_pct_of_limit",
    "torque_min_pct_of_limit", "saturated_ticks", "angle_min_deg", "angle_max_deg",
    "rom_min_deg", "rom_max_deg", "rom_headroom_min_deg", "rom_headroom_max_deg"}
TOP_KEYS = {"schema", "schema_version", "completed", "stop", "ts_s", "ticks",
            "reference_ticks", "duration_s", "joints", "saturated_ticks_any_motor",
            "controller_time"}
TIMING_KEYS = {"ticks", "mean_s", "sd_s", "p50_s", "p99_s", "max_s", "deadline_s",
               "deadline_misses"}


def test_scores_of_a_replay_have_the_documented_keys_and_are_json_ready():
    import json

    m = NukawaModel.table1()
    q = np.tile(np.radians([0.0, -90.0, 90.0]), (51, 1))
    r = replay(np.arange(51) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
               controller=ComputedTorqueController(m), supervisor=Supervisor(None))
    s = scores(r, position_limits_rad=[(-1.0, 2.0), (-2.5, 0.1), (0.5, 2.0)])
    assert set(s) == TOP_KEYS and set(s["controller_time"]) == TIMING_KEYS
    assert all(set(s["joints"][j]) == JOINT_KEYS for j in ("hip", "knee", "ankle"))
    assert s["ticks"] == 51 and s["duration_s"] == pytest.approx(1.0)
    assert s["joints"]["knee"]["rom_max_deg"] == pytest.approx(math.degrees(0.1))
    assert s["joints"]["knee"]["lag_s"] is None  # a hold: nothing to correlate
    assert s["controller_time"]["deadline_misses"] == 0
    json.dumps(s, allow_nan=False)
