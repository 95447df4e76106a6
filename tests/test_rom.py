"""ROM check: limits (Table 4, k SDs, patient TOML), violation spans, and the four policies."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gonioflow.errors import InputError
from gonioflow.joints import JOINTS
from gonioflow.trajectories.rom import (
    JOINT_NAMES,
    RomLimits,
    RomViolationError,
    Violation,
    apply_rom_policy,
    check_rom,
    parse_limits_toml,
    soft_clamp,
    table4_limits,
)

DT = 0.001


def _limits(lo: dict | None = None, hi: dict | None = None, source: str = "test") -> RomLimits:
    base = table4_limits()
    return RomLimits(base.min_deg | (lo or {}), base.max_deg | (hi or {}), source=source)


def _knee_sine():
    """Knee 100 + 50 sin(pi t) on 0..4 s at 1 kHz: peaks of 150 at 0.5 and 2.5 s, troughs of 50.

    With the Table 4 knee max of 134 it is beyond the limit where sin(pi t) > 0.68.
    """
    t = np.arange(4000) * DT
    knee = 100.0 + 50.0 * np.sin(np.pi * t)
    angles = np.column_stack([np.full_like(t, 10.0), knee, np.full_like(t, -5.0)])
    return t, angles


# ---------------------------------------------------------------------------------------------
# Limits


def test_joint_names():
    assert JOINT_NAMES == ("hip", "knee", "ankle") == JOINTS


def test_table4_k0_limits():
    lim = table4_limits()
    assert lim.max_deg == {"hip": 122.0, "knee": 134.0, "ankle": 12.0}
    # hip extension 22 -> -22; knee: "-1 +/- 2" read as 1 deg of hyperextension; plantar 54 -> -54
    assert lim.min_deg == {"hip": -22.0, "knee": -1.0, "ankle": -54.0}
    assert lim.source == "Table 4 (Berryman Reese 2002), k = 0"


@pytest.mark.parametrize("k, lo, hi", [
    # max = flexion mean - k SD; min = -(extension mean - k SD); knee min = -1 + 2k
    (1.0, {"hip": -14.0, "knee": 1.0, "ankle": -48.0}, {"hip": 110.0, "knee": 125.0, "ankle": 8.0}),
    (2.0, {"hip": -6.0, "knee": 3.0, "ankle": -42.0}, {"hip": 98.0, "knee": 116.0, "ankle": 4.0}),
    (0.5, {"hip": -18.0, "knee": 0.0, "ankle": -51.0},
     {"hip": 116.0, "knee": 129.5, "ankle": 10.0}),
])
def test_table4_k_sd_tightening(k, lo, hi):
    lim = table4_limits(k_sd=k)
    assert lim.min_deg == pytest.approx(lo)
    assert lim.max_deg == pytest.approx(hi)
    assert lim.source == f"Table 4 (Berryman Reese 2002), k = {k:g}"


def test_table4_largest_allowed_k():
    lim = table4_limits(k_sd=6.5)  # the ankle is the first to close: 12 - 26 = -14 > -15
    assert lim.min_deg["ankle"] == pytest.approx(-15.0)
    assert lim.max_deg["ankle"] == pytest.approx(-14.0)


@pytest.mark.parametrize("k, match", [
    (-0.5, ">= 0"), (math.nan, "finite"), (math.inf, "finite"), ("1", "finite"),
    (True, "finite"), (None, "finite"), (6.7, "ankle"), (7.0, "min -12 >= max -16"),
])
def test_table4_bad_k_refused(k, match):
    with pytest.raises(ValueError, match=match):
        table4_limits(k_sd=k)


@pytest.mark.parametrize("lo, hi, match", [
    ({"hip": 0, "knee": 0}, {"hip": 1, "knee": 1, "ankle": 1}, "exactly the joints"),
    ({"hip": 0, "knee": 0, "ankle": 0, "elbow": 0}, {"hip": 1, "knee": 1, "ankle": 1},
     "exactly the joints"),
    ({"hip": 0, "knee": 5, "ankle": 0}, {"hip": 1, "knee": 5, "ankle": 1}, "knee: min_deg 5"),
    ({"hip": 0, "knee": math.nan, "ankle": 0}, {"hip": 1, "knee": 1, "ankle": 1}, "finite"),
    ({"hip": 0, "knee": "0", "ankle": 0}, {"hip": 1, "knee": 1, "ankle": 1}, "finite"),
])
def test_rom_limits_validated(lo, hi, match):
    with pytest.raises(ValueError, match=match):
        RomLimits(lo, hi, source="x")


def test_rom_limits_copy_their_dicts():
    lo = {"hip": 0, "knee": 0, "ankle": 0}
    lim = RomLimits(lo, {"hip": 1, "knee": 1, "ankle": 1}, source="x")
    lo["knee"] = 50
    assert lim.min_deg["knee"] == 0.0


# ---------------------------------------------------------------------------------------------
# Patient limits file


def test_toml_post_op_knee_overrides_only_what_it_says():
    base = table4_limits()
    text = "[rom.knee]\nmax_deg = 90\n\n[rom.ankle]\nmin_deg = -30.5\nmax_deg = 5\n"
    lim = parse_limits_toml(text, source="p.toml", base=base)
    assert lim.max_deg == {"hip": 122.0, "knee": 90.0, "ankle": 5.0}
    assert lim.min_deg == {"hip": -22.0, "knee": -1.0, "ankle": -30.5}
    assert isinstance(lim.max_deg["knee"], float)
    assert lim.source.startswith("patient file p.toml (knee max, ankle min, ankle max)")
    assert base.source in lim.source
    assert base.max_deg["knee"] == 134.0  # the base is not changed


def test_toml_other_top_level_tables_ignored():
    text = ("[limits.knee]\nvelocity_rad_s = 1.0\n[velocity]\nknee = 3\n[jerk]\nx = 'y'\n"
            "[rom.hip]\nmin_deg = 0\n")
    lim = parse_limits_toml(text, source="p.toml", base=table4_limits())
    assert lim.min_deg["hip"] == 0.0
    assert lim.max_deg == table4_limits().max_deg


def test_toml_without_rom_table_keeps_base_and_says_so():
    base = table4_limits(k_sd=1)
    lim = parse_limits_toml("[limits.knee]\njerk_rad_s3 = 40\n", source="p.toml", base=base)
    assert (lim.min_deg, lim.max_deg) == (base.min_deg, base.max_deg)
    assert "p.toml has no [rom] table" in lim.source


@pytest.mark.parametrize("text, match", [
    ("[rom.knee\nmax_deg = 90\n", "invalid TOML"),
    ("[rom.elbow]\nmax_deg = 90\n", r"\[rom.elbow\]: unknown joint"),
    ("[rom.knee]\nmaximum = 90\n", "rom.knee.maximum: unknown key"),
    ("[rom.knee]\nmax_deg = 90\nmin = 0\n", "rom.knee.min: unknown key"),
    ("[rom.knee]\nmax_deg = '90'\n", "rom.knee.max_deg must be a finite number"),
    ("[rom.knee]\nmax_deg = true\n", "rom.knee.max_deg must be a finite number"),
    ("[rom.knee]\nmax_deg = nan\n", "rom.knee.max_deg must be a finite number"),
    ("[rom.knee]\nmin_deg = -inf\n", "rom.knee.min_deg must be a finite number"),
    ("[rom.knee]\nmax_deg = [90]\n", "rom.knee.max_deg must be a finite number"),
    ("[rom.knee]\nmax_deg = 400\n", "beyond"),
    ("[rom.knee]\nmax_deg = -5\n", r"rom.knee: min_deg -1 must be below max_deg -5"),
    ("[rom.hip]\nmin_deg = 30\nmax_deg = 30\n", "rom.hip: min_deg 30 must be below max_deg 30"),
    ("rom = 5\n", "rom must be a table"),
    ("[rom]\nknee = 90\n", "rom.knee must be a table"),
    ("[knee]\nmax_deg = 90\n", r"top-level \[knee\]"),
    ("[ROM.knee]\nmax_deg = 90\n", r"top-level \[ROM\]"),
])
def test_toml_refusals(text, match):
    with pytest.raises(InputError, match=match) as info:
        parse_limits_toml(text, source="p.toml", base=table4_limits())
    assert info.value.file == "p.toml"


# ---------------------------------------------------------------------------------------------
# Check


def test_sine_crossing_knee_max_twice():
    t, a = _knee_sine()
    rep = check_rom(t, a, table4_limits())
    assert rep.policy == "check"
    assert not rep.ok()
    assert [(v.joint, v.side, v.limit_deg) for v in rep.violations] == [("knee", "max", 134.0)] * 2
    theta = math.asin(0.68) / math.pi  # first crossing of 134, s
    crossings = [(theta, 1 - theta), (2 + theta, 3 - theta)]
    for v, (up, down) in zip(rep.violations, crossings, strict=True):
        # first sample beyond is the first one after the up-crossing; last is the last before down
        assert up < v.start_s <= up + DT
        assert down - DT <= v.end_s < down
        assert v.worst_deg == pytest.approx(150.0, abs=1e-9)
        assert v.excess_deg == pytest.approx(16.0, abs=1e-9)


def test_sine_margins_and_observed():
    t, a = _knee_sine()
    rep = check_rom(t, a, table4_limits())
    assert rep.observed_max_deg["knee"] == pytest.approx(150.0)
    assert rep.observed_min_deg["knee"] == pytest.approx(50.0)
    assert rep.margin_max_deg == pytest.approx({"hip": 112.0, "knee": -16.0, "ankle": 17.0})
    assert rep.margin_min_deg == pytest.approx({"hip": 32.0, "knee": 51.0, "ankle": 49.0})


def test_spans_at_edges_both_sides_and_order():
    t = np.arange(10) * 0.5
    a = np.zeros((10, 3))
    a[:2, 2] = [-60.0, -55.0]        # ankle below -54 from the first sample
    a[8:, 0] = [125.0, 130.0]        # hip above 122 up to the last sample
    a[4:6, 1] = [-3.0, -2.0]         # knee below -1 in the middle
    a[6, 1] = -1.0                   # exactly on the limit: not a violation
    rep = check_rom(t, a, table4_limits())
    got = [(v.joint, v.side, v.start_s, v.end_s, v.worst_deg, v.limit_deg) for v in rep.violations]
    assert got == [("ankle", "min", 0.0, 0.5, -60.0, -54.0),
                   ("knee", "min", 2.0, 2.5, -3.0, -1.0),
                   ("hip", "max", 4.0, 4.5, 130.0, 122.0)]


def test_one_sample_violation_has_zero_length_span():
    t = np.array([0.0, 0.01, 0.02])
    a = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 13.0], [0.0, 0.0, 0.0]])
    (v,) = check_rom(t, a, table4_limits()).violations
    assert (v.joint, v.side, v.start_s, v.end_s, v.worst_deg) == ("ankle", "max", 0.01, 0.01, 13.0)


def test_within_limits_is_ok():
    t = np.arange(3) * 0.1
    a = np.array([[0.0, 0.0, 0.0], [122.0, 134.0, 12.0], [-22.0, -1.0, -54.0]])  # on the limits
    rep = check_rom(t, a, table4_limits())
    assert rep.ok()
    assert rep.violations == []
    assert rep.margin_max_deg == {"hip": 0.0, "knee": 0.0, "ankle": 0.0}


def test_report_to_dict_json_and_summary():
    t, a = _knee_sine()
    rep = check_rom(t, a, table4_limits())
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["within_limits"] is False
    assert d["n_violations"] == 2
    assert d["limits_source"] == "Table 4 (Berryman Reese 2002), k = 0"
    assert d["joints"]["knee"]["limit_max_deg"] == 134.0
    assert d["joints"]["knee"]["margin_max_deg"] == pytest.approx(-16.0)
    assert d["violations"][1]["worst_deg"] == pytest.approx(150.0)
    assert d["violations"][1]["side"] == "max"
    lines = rep.summary().splitlines()
    viol = [line for line in lines if "VIOLATION" in line]
    assert len(viol) == 2
    v = rep.violations[1]
    assert viol[1] == (f"  VIOLATION knee max: {v.start_s:.3f} .. {v.end_s:.3f} s, worst 150.0 deg,"
                       " limit 134.0 deg (16.0 deg beyond)")


def test_violation_excess_and_dict():
    v = Violation("ankle", 1.0, 2.0, -60.0, -54.0, "min")
    assert v.excess_deg == 6.0
    assert v.to_dict()["duration_s"] == 1.0


@pytest.mark.parametrize("t, a, match", [
    (np.arange(3.0), np.zeros((3, 2)), "shape"),
    (np.arange(3.0), np.zeros((4, 3)), "shape"),
    (np.array([]), np.zeros((0, 3)), "non-empty"),
    (np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), "increase strictly"),
    (np.array([0.0, np.nan, 2.0]), np.zeros((3, 3)), "time_s is not finite"),
    (np.arange(3.0), np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0]]), "knee_flexion_deg"),
])
def test_bad_input_refused(t, a, match):
    with pytest.raises(ValueError, match=match):
        check_rom(t, a, table4_limits())


# ---------------------------------------------------------------------------------------------
# Policies


def test_refuse_raises_with_report():
    t, a = _knee_sine()
    with pytest.raises(RomViolationError) as info:
        apply_rom_policy(t, a, table4_limits(), "refuse")
    assert isinstance(info.value, ValueError)
    rep = info.value.report
    assert rep.policy == "refuse"
    assert len(rep.violations) == 2
    assert "VIOLATION knee max" in str(info.value)


def test_refuse_without_violation_returns_input():
    t, a = _knee_sine()
    lim = _limits(hi={"knee": 150.0})
    out, rep = apply_rom_policy(t, a, lim, "refuse")
    assert rep.ok() and rep.policy == "refuse"
    assert out.tobytes() == a.tobytes()


def test_warn_leaves_data_bit_identical():
    t, a = _knee_sine()
    before = a.copy()
    out, rep = apply_rom_policy(t, a, table4_limits(), "warn")
    assert out.dtype == a.dtype and out.shape == a.shape
    assert out.tobytes() == before.tobytes()
    assert a.tobytes() == before.tobytes()
    assert rep.policy == "warn"
    assert len(rep.violations) == 2


def test_clamp_sine():
    t, a = _knee_sine()
    lim = table4_limits()
    band = 5.0
    out, rep = apply_rom_policy(t, a, lim, "clamp", band_deg=band)
    assert rep.policy == "clamp"
    assert len(rep.violations) == 2                  # what was found in the input
    assert check_rom(t, out, lim).ok()
    knee_in, knee_out = a[:, 1], out[:, 1]
    assert knee_out.max() <= 134.0
    assert knee_out.max() > 134.0 - 0.01            # held at the limit (asymptotically)
    far = knee_in < 134.0 - band
    assert far.sum() > 1000
    np.testing.assert_array_equal(knee_out[far], knee_in[far])
    # hip and ankle had no violation: untouched
    np.testing.assert_array_equal(out[:, [0, 2]], a[:, [0, 2]])
    # continuous: no step larger than the input's own largest step
    assert np.max(np.abs(np.diff(knee_out))) <= np.max(np.abs(np.diff(knee_in))) + 1e-12
    # the 16 deg excursion is gone, the rest of the movement kept
    assert rep.policy_detail["max_change_deg"]["knee"] == pytest.approx(16.0, abs=0.01)
    assert rep.policy_detail["band_deg"] == band
    assert rep.policy_detail["output_max_deg"]["knee"] <= 134.0


def test_clamp_min_side_and_only_violated_side():
    t = np.arange(101) * 0.01
    ankle = -40.0 - 30.0 * np.sin(np.pi * t)          # -40 down to -70 (limit -54) and back
    a = np.column_stack([np.zeros_like(t), np.zeros_like(t), ankle])
    lim = _limits(hi={"ankle": -38.0})                 # the start (-40) is within 5 of the max
    out, _ = apply_rom_policy(t, a, lim, "clamp")
    assert out[:, 2].min() >= -54.0
    assert check_rom(t, out, lim).ok()
    # the max side was not violated: values near it are left alone
    near_max = ankle > -43.0
    assert near_max.sum() >= 6
    np.testing.assert_array_equal(out[near_max, 2], ankle[near_max])


def test_soft_clamp_is_smooth_at_the_band_edge():
    lo, hi, b = -1.0, 90.0, 5.0
    edge = hi - b
    h = 1e-4
    x = np.array([edge - 2 * h, edge - h, edge, edge + h, edge + 2 * h])
    y = soft_clamp(x, lo, hi, band_deg=b)
    slopes = np.diff(y) / h
    np.testing.assert_allclose(slopes, 1.0, atol=1e-6)        # C1: slope 1 across the edge
    curv = np.diff(y, 2) / h**2
    np.testing.assert_allclose(curv, 0.0, atol=1e-2)           # C2: no curvature jump
    # monotone, never past the limit, asymptotic
    xs = np.linspace(edge, hi + 100, 10001)
    ys = soft_clamp(xs, lo, hi, band_deg=b)
    assert np.all(np.diff(ys) >= 0) and ys.max() <= hi
    assert soft_clamp(np.array([hi]), lo, hi, band_deg=b)[0] < hi


def test_clamp_narrow_limits_bands_meet_in_the_middle():
    t = np.arange(100) * 0.01
    knee = 5.0 + 10.0 * np.sin(2 * np.pi * t)         # -5 .. 15, limits 2 .. 6 (width < 2 band)
    a = np.column_stack([np.zeros_like(t), knee, np.zeros_like(t)])
    lim = _limits(lo={"knee": 2.0}, hi={"knee": 6.0})
    out, _ = apply_rom_policy(t, a, lim, "clamp", band_deg=5.0)
    assert out[:, 1].min() >= 2.0 and out[:, 1].max() <= 6.0
    assert np.all(np.diff(out[:, 1])[np.diff(knee) > 0] >= 0)  # still follows the input's sense


def test_scale_sine_factor():
    t, a = _knee_sine()
    lim = table4_limits()
    out, rep = apply_rom_policy(t, a, lim, "scale")
    start = a[0, 1]                                      # 100
    factor = (134.0 - start) / (150.0 - start)           # 0.68
    assert rep.policy_detail["scale_factor"]["knee"] == pytest.approx(factor, abs=1e-12)
    np.testing.assert_allclose(out[:, 1], start + factor * (a[:, 1] - start), atol=1e-9)
    assert out[:, 1].max() <= 134.0
    assert out[:, 1].max() == pytest.approx(134.0, abs=1e-9)
    np.testing.assert_array_equal(out[:, [0, 2]], a[:, [0, 2]])
    assert rep.policy_detail["scale_factor"]["hip"] == 1.0
    assert check_rom(t, out, lim).ok()
    assert len(rep.violations) == 2 and rep.policy == "scale"


def test_scale_uses_the_tighter_side():
    t = np.arange(5) * 0.1
    ankle = np.array([0.0, -60.0, 0.0, 20.0, 0.0])       # min -54 -> 0.9; max 12 -> 0.6
    a = np.column_stack([np.zeros(5), np.zeros(5), ankle])
    out, rep = apply_rom_policy(t, a, table4_limits(), "scale")
    assert rep.policy_detail["scale_factor"]["ankle"] == pytest.approx(0.6)
    np.testing.assert_allclose(out[:, 2], [0.0, -36.0, 0.0, 12.0, 0.0], atol=1e-12)


def test_scale_refuses_start_outside_limits():
    t = np.arange(3) * 0.1
    a = np.array([[0.0, 140.0, 0.0], [0.0, 120.0, 0.0], [0.0, 100.0, 0.0]])
    with pytest.raises(RomViolationError, match="start pose 140 deg is beyond its max") as info:
        apply_rom_policy(t, a, table4_limits(), "scale")
    assert info.value.report.policy == "scale"
    assert info.value.report.violations[0].start_s == 0.0


def test_scale_refuses_start_on_the_crossed_limit():
    t = np.arange(3) * 0.1
    a = np.array([[0.0, 134.0, 0.0], [0.0, 140.0, 0.0], [0.0, 100.0, 0.0]])
    with pytest.raises(RomViolationError, match="would be 0"):
        apply_rom_policy(t, a, table4_limits(), "scale")


@pytest.mark.parametrize("policy, band, match", [
    ("ignore", 5.0, "unknown ROM policy"), ("Clamp", 5.0, "unknown ROM policy"),
    ("clamp", 0.0, "band_deg"), ("clamp", -1.0, "band_deg"), ("clamp", math.nan, "band_deg"),
    ("clamp", math.inf, "band_deg"),
])
def test_bad_policy_parameters(policy, band, match):
    t, a = _knee_sine()
    with pytest.raises(ValueError, match=match):
        apply_rom_policy(t, a, table4_limits(), policy, band_deg=band)


# ---------------------------------------------------------------------------------------------
# Property: clamp and scale never leave anything beyond the limits


@st.composite
def _case(draw):
    n = draw(st.integers(1, 60))
    a = draw(arrays(np.float64, (n, 3), elements=st.floats(-300, 300, allow_nan=False)))
    lo, hi = {}, {}
    for joint in JOINTS:
        lo[joint] = draw(st.floats(-180, 170))
        hi[joint] = lo[joint] + draw(st.floats(0.01, 200))
    band = draw(st.floats(0.01, 30))
    return np.arange(n) * 0.01, a, RomLimits(lo, hi, source="hypothesis"), band


def _within(out, lim):
    for j, joint in enumerate(JOINTS):
        assert out[:, j].min() >= lim.min_deg[joint]
        assert out[:, j].max() <= lim.max_deg[joint]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_property_clamp_within_limits(case):
    t, a, lim, band = case
    out, _ = apply_rom_policy(t, a, lim, "clamp", band_deg=band)
    _within(out, lim)
    if len(t) > 1:
        assert np.all(np.abs(np.diff(out, axis=0)) <= np.abs(np.diff(a, axis=0)) + 1e-9)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_property_scale_within_limits(case):
    t, a, lim, _ = case
    try:
        out, rep = apply_rom_policy(t, a, lim, "scale")
    except RomViolationError:
        # only when some joint's start pose is beyond, or on, a limit
        assert any(not lim.min_deg[j] < a[0, k] < lim.max_deg[j] for k, j in enumerate(JOINTS))
        return
    _within(out, lim)
    for k, joint in enumerate(JOINTS):
        f = rep.policy_detail["scale_factor"][joint]
        assert 0.0 < f <= 1.0
        np.testing.assert_allclose(out[:, k], a[0, k] + f * (a[:, k] - a[0, k]),
                                   rtol=0, atol=1e-9)
