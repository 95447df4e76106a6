"""build_reference end to end: synth exercises, ROM policies, speed, rest poses, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.joints import ANGLE_COLUMNS, JOINTS
from gonioflow.synth import EXERCISES, synth_exercise
from gonioflow.trajectories.limits import KinematicLimits
from gonioflow.trajectories.reference import DeviationError, ReferenceBuildError, build_reference
from gonioflow.trajectories.rom import RomLimits, RomViolationError

DT = 0.02


def _angles_50hz(ex, seed=0):
    """The synth truth at 50 Hz (already smooth): an independent, known demonstration."""
    s = synth_exercise(ex, seed=seed, repetitions=1)
    t = np.arange(0, s.truth["time_s"].iloc[-1], DT)
    a = np.stack([np.interp(t, s.truth["time_s"], s.truth[ANGLE_COLUMNS[j]]) for j in JOINTS], 1)
    return t, a


def _fd_within(q, lim):
    v = np.abs(np.diff(q, axis=0)) / DT
    a = np.abs(np.diff(q, 2, axis=0)) / DT ** 2
    j = np.abs(np.diff(q, 3, axis=0)) / DT ** 3
    tol = 1 + 1e-6
    return (np.all(v <= lim.velocity_rad_s * tol) and np.all(a <= lim.acceleration_rad_s2 * tol)
            and np.all(j <= lim.jerk_rad_s3 * tol))


@pytest.mark.parametrize("ex", [e for e in EXERCISES if e.number not in (4, 5)],
                         ids=lambda e: e.slug)
def test_exercises_inside_the_rom_follow_the_demonstration(ex):
    t, a = _angles_50hz(ex)
    ref = build_reference(t, a, posture=ex.posture)
    assert ref.verification["ok"] and _fd_within(ref.q_rad, KinematicLimits())
    # the followed part is the demonstration mapped to robot joints, here by the formulas of
    # domain.md section 3 written out (hip = q1 + 180 - b, knee = -q2, ankle = q3 - 90)
    b = ex.backrest_deg
    q_expected = np.radians(np.stack([a[:, 0] - (180 - b), -a[:, 1], a[:, 2] + 90], 1))
    got = ref.q_rad[slice(*_follow_rows(ref))]
    assert np.degrees(np.abs(got - q_expected[: got.shape[0]])).max() < 0.5
    # starts and ends at rest at the posture's neutral pose
    assert np.all(ref.dq_rad_s[[0, -1]] == 0) and np.all(ref.ddq_rad_s2[[0, -1]] == 0)
    np.testing.assert_allclose(ref.q_rad[0], ref.q_rad[-1])


def _follow_rows(ref):
    start, stop = ref.sidecar["phases_s"]["follow"]
    return int(round(start / DT)), int(round(stop / DT)) + 1


def test_table6_ankle_beyond_rom_is_refused_by_default_and_scaled_on_request():
    ex = EXERCISES[3]  # resisted quadriceps extension: ankle to 40 deg of dorsiflexion
    t, a = _angles_50hz(ex)
    with pytest.raises(RomViolationError) as exc:
        build_reference(t, a, posture="sitting")
    v = exc.value.report.violations
    assert {x.joint for x in v} == {"ankle"} and max(x.worst_deg for x in v) > 39
    ref = build_reference(t, a, posture="sitting", rom_policy="scale")
    ankle_deg = np.degrees(ref.q_rad[:, 2]) - 90
    assert ankle_deg.max() <= 12.0 and ref.verification["position"]["ok"]
    assert ref.sidecar["rom"]["policy"] == "scale" and ref.sidecar["rom"]["violations"]


@pytest.mark.parametrize("policy", ["clamp", "scale"])
def test_policies_keep_a_tight_patient_limit(policy):
    # a patient whose hip may flex 30 deg, against a straight leg raise to 50 deg
    ex = EXERCISES[0]
    t, a = _angles_50hz(ex)
    rom = RomLimits({"hip": -22, "knee": -1, "ankle": -54}, {"hip": 30, "knee": 134,
                    "ankle": 12}, source="patient")
    # clamping's exit from the plateau is too abrupt for the jerk limit at full speed (the
    # follower strays 19 deg from the clamped angles): auto slows it until it follows
    ref = build_reference(t, a, posture="supine", rom_limits=rom, rom_policy=policy,
                          speed="auto")
    hip = np.degrees(ref.q_rad[:, 0])  # supine: hip flexion = q1
    assert hip.max() <= 30.0 + 1e-7 and _fd_within(ref.q_rad, KinematicLimits())
    assert hip.max() > 25.0  # it still goes most of the way
    assert ref.deviation["ok"] and ref.deviation["hip"]["max_deg"] <= 5.0
    # measured against the angles as the policy left them: from the input it is the clamp's
    assert ref.sidecar["deviation_from_input"]["hip"]["max_deg"] > 15.0


def test_scale_cannot_help_a_start_beyond_the_limit():
    ex = EXERCISES[5]  # the heel slide starts with the knee flexed beyond 40 deg
    t, a = _angles_50hz(ex)
    rom = RomLimits({"hip": -22, "knee": -1, "ankle": -54}, {"hip": 122, "knee": 40,
                    "ankle": 12}, source="patient")
    with pytest.raises(RomViolationError, match="start"):
        build_reference(t, a, posture="reclined", rom_limits=rom, rom_policy="scale")


def test_warn_keeps_the_violation_and_says_so():
    ex = EXERCISES[3]
    t, a = _angles_50hz(ex)
    ref = build_reference(t, a, posture="sitting", rom_policy="warn")
    assert np.degrees(ref.q_rad[:, 2]).max() - 90 > 35
    assert ref.verification["position"]["enforced"] is False
    assert ref.sidecar["rom"]["violations"]


def test_speed_scales_time_before_the_limits():
    ex = EXERCISES[0]
    t, a = _angles_50hz(ex)
    slow = build_reference(t, a, posture="supine", speed=0.5)
    normal = build_reference(t, a, posture="supine")
    f_slow = np.diff(slow.sidecar["phases_s"]["follow"])[0]
    f_normal = np.diff(normal.sidecar["phases_s"]["follow"])[0]
    assert f_slow == pytest.approx(2 * f_normal, abs=2 * DT)
    rows = slice(*_follow_rows(normal))
    peak = np.abs(normal.dq_rad_s[rows]).max()
    assert np.abs(slow.dq_rad_s[slice(*_follow_rows(slow))]).max() == pytest.approx(peak / 2,
                                                                                   rel=0.05)
    # three times faster the limits bite: the reference lags (and overshoots the straight knee):
    # refused for the lag, with a slower speed that was built and follows
    with pytest.raises(DeviationError) as exc:
        build_reference(t, a, posture="supine", speed=3.0)
    assert 1.0 < exc.value.suggested_speed < 3.0
    ok = build_reference(t, a, posture="supine", speed=exc.value.suggested_speed)
    assert ok.deviation["ok"]
    # beyond the tolerance on purpose, the overshoot is refused; clamping aims inside
    with pytest.raises(ReferenceBuildError, match="q2 leaves the range of motion"):
        build_reference(t, a, posture="supine", speed=3.0, max_deviation_deg=np.inf)
    fast = build_reference(t, a, posture="supine", speed=3.0, rom_policy="clamp",
                           max_deviation_deg=np.inf)
    assert fast.verification["ok"] and _fd_within(fast.q_rad, KinematicLimits())


def test_tight_limits_bite_and_the_deviation_is_reported():
    ex = EXERCISES[1]
    t, a = _angles_50hz(ex)
    lim = KinematicLimits(np.full(3, 0.5), np.full(3, 1.0), np.full(3, 5.0))
    ref = build_reference(t, a, posture="supine", limits=lim, max_deviation_deg=np.inf)
    assert _fd_within(ref.q_rad, lim)
    hip = ref.deviation["hip"]
    assert hip["max_deg"] > 1.0 and hip["spans_beyond_threshold"]


def test_a_speed_that_leaves_too_few_samples_to_smooth_names_the_speed():
    t, a = _angles_50hz(EXERCISES[0])
    with pytest.raises(ReferenceBuildError, match=r"cannot smooth the angles \(at --speed 20 "
                       r"the exercise lasts 0\.\d\d s: a slower --speed\): recording too short"):
        build_reference(t[:500], a[:500], posture="supine", speed=20.0)


def test_start_pose_and_refusals():
    t, a = _angles_50hz(EXERCISES[0])
    ref = build_reference(t, a, posture="supine", start_pose_deg=(10.0, 5.0, 0.0))
    np.testing.assert_allclose(np.degrees(ref.q_rad[0]), [10.0, -5.0, 90.0], atol=1e-9)
    # the pose the user gave, and the joint outside Table 4's range (hip -22..122 deg) named
    with pytest.raises(ReferenceBuildError, match=r"the --start-pose \(hip 130\.0, .* outside "
                       r"the range of motion \(hip 130\.0 deg not in -22\.0\.\.122\.0\): give "
                       r"a --start-pose inside it"):
        build_reference(t, a, posture="supine", start_pose_deg=(130.0, 0.0, 0.0))
    with pytest.raises(ReferenceBuildError, match="not evenly spaced") as exc:
        tt = t.copy()
        tt[100:] += 0.5
        build_reference(tt, a, posture="supine")
    assert exc.value.time_s == pytest.approx(tt[99])
    with pytest.raises(ReferenceBuildError, match="unknown posture"):
        build_reference(t, a, posture="prone")
    with pytest.raises(ReferenceBuildError, match="speed"):
        build_reference(t, a, posture="supine", speed=0.0)


def test_other_input_rates_are_resampled_to_50_hz():
    t, a = _angles_50hz(EXERCISES[2])
    t100 = np.arange(0, t[-1], 0.01)
    a100 = np.stack([np.interp(t100, t, a[:, k]) for k in range(3)], 1)
    ref = build_reference(t100, a100, posture="sitting")
    assert ref.sidecar["rate_hz"] == 50.0 and ref.verification["ok"]
    assert np.allclose(np.diff(ref.time_s), DT)


# ---- the reference follows its demonstration within a tolerance, or says at what speed it would

SWING_S = np.arange(0, 4, DT)
#: knee 5..65 deg once a second: peak velocity 30 deg * 2 pi / s = 3.29 rad/s (limit 1.5)
SWING_KNEE = 35 - 30 * np.cos(2 * np.pi * SWING_S)
SWING = np.stack([0 * SWING_S, SWING_KNEE, 0 * SWING_S], axis=1)


def _strays_deg(ref, speed):
    """Independent: |knee of the followed rows - the swing at the scaled time|, deg, and the
    demonstration's own time of each row (supine: knee flexion = -q2)."""
    t0, t1 = ref.sidecar["phases_s"]["follow"]
    rows = slice(int(round(t0 / DT)), int(round(t1 / DT)) + 1)
    t_in = (ref.time_s[rows] - t0) * speed
    knee = 35 - 30 * np.cos(2 * np.pi * t_in)
    return np.abs(-np.degrees(ref.q_rad[rows, 1]) - knee), t_in


def test_a_lagging_reference_is_refused_with_the_speed_that_follows():
    with pytest.raises(DeviationError) as exc:
        build_reference(SWING_S, SWING, posture="supine")
    e = exc.value
    assert (e.joint, e.quantity, e.limit, e.speed) == ("knee", "velocity", 1.5, 1.0)
    assert e.needed == pytest.approx(np.radians(30) * 2 * np.pi, rel=0.02)
    assert e.max_deviation_deg == 5.0 and e.deviation_deg > 30
    assert "the knee strays" in str(e) and f"--speed {e.suggested_speed:g}" in str(e)
    # what the refusal says, checked independently at speed 1: where it first strays 5 deg
    lagging = build_reference(SWING_S, SWING, posture="supine", max_deviation_deg=np.inf,
                              rom_policy="warn")  # its overshoot past the straight knee too
    d, t_in = _strays_deg(lagging, 1.0)
    assert d.max() == pytest.approx(e.deviation_deg, abs=0.3)
    assert e.time_s == pytest.approx(t_in[np.argmax(d > 5.0)], abs=2 * DT)
    assert lagging.deviation["max_deviation_deg"] is None    # any accepted, its lag reported
    assert lagging.deviation["knee"]["max_deg"] == pytest.approx(e.deviation_deg, abs=0.01)
    # the suggested speed follows (its deviation measured here), two digits, the next one not
    s = e.suggested_speed
    assert s == round(s, 2) and 0.45 <= s < 1.0      # at 0.45 the velocity is within the limit
    ok = build_reference(SWING_S, SWING, posture="supine", speed=s)
    assert _strays_deg(ok, s)[0].max() <= 5.0 + 0.2  # the smoothing's share
    with pytest.raises(DeviationError):
        build_reference(SWING_S, SWING, posture="supine", speed=round(s + 0.01, 2))


def test_speed_auto_picks_the_fastest_that_follows_and_says_so():
    ref = build_reference(SWING_S, SWING, posture="supine", speed="auto")
    s = ref.sidecar["speed"]
    assert ref.sidecar["speed_requested"] == "auto" and s < 1.0
    tried = ref.sidecar["speed_search"]
    assert tried[0]["speed"] == 1.0 and tried[0]["max_deviation_deg"] > 5.0
    assert all(t["speed"] <= s or t.get("max_deviation_deg", 99) > 5.0 for t in tried)
    assert _strays_deg(ref, s)[0].max() <= 5.2
    # an exercise that follows at 1 is played at 1
    slow = np.stack([0 * SWING_S, 35 - 30 * np.cos(np.pi * SWING_S / 4), 0 * SWING_S], axis=1)
    same = build_reference(SWING_S, slow, posture="supine", speed="auto")
    assert same.sidecar["speed"] == 1.0 and [t["speed"] for t in same.sidecar["speed_search"]] \
        == [1.0]


def test_the_approach_and_return_are_not_deviation():
    # a knee held at 80 deg: approach from straight and return take over a second each, far
    # from the demonstration, and the reference follows it
    held = np.stack([0 * SWING_S, 80 + 2 * np.sin(np.pi * SWING_S / 4), 0 * SWING_S], axis=1)
    ref = build_reference(SWING_S, held, posture="supine")
    assert ref.sidecar["phases_s"]["approach"][1] > 0.8
    assert ref.deviation["knee"]["max_deg"] < 0.2 and ref.deviation["ok"]
    assert ref.sidecar["speed_requested"] == 1.0


def test_deviation_tolerance_and_speed_are_checked():
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ReferenceBuildError, match="tolerance"):
            build_reference(SWING_S, SWING, posture="supine", max_deviation_deg=bad)
    with pytest.raises(ReferenceBuildError, match="number or 'auto'"):
        build_reference(SWING_S, SWING, posture="supine", speed="fast")
    # a wider tolerance accepts more lag: the suggestion is then faster
    with pytest.raises(DeviationError) as wide:
        build_reference(SWING_S, SWING, posture="supine", max_deviation_deg=20.0)
    with pytest.raises(DeviationError) as narrow:
        build_reference(SWING_S, SWING, posture="supine")
    assert wide.value.suggested_speed >= narrow.value.suggested_speed
