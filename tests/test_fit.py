"""Calibration fit: against synth ground truth over several seeds, and every refusal."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gonioflow.calibrate import (
    Protocol,
    ProtocolEvent,
    apply_calibration,
    calibrate_recording,
    parse_protocol,
)
from gonioflow.errors import InputError
from gonioflow.joints import JOINTS
from gonioflow.recording import Channel, Device, Recording
from gonioflow.synth import synth_calibration, synth_exercise


@pytest.mark.parametrize("seed", [0, 1, 2, 11])
def test_gains_and_offsets_match_the_truth(seed):
    c = synth_calibration(seed=seed)
    protocol = parse_protocol(c.protocol_toml, source="p.toml")
    for prot in (protocol, replace(protocol, montage=None)):  # given, and auto-detected
        cal = calibrate_recording(c.recording, prot)
        for joint in JOINTS:
            truth = c.info["joints"][joint]
            jc = cal.joints[joint]
            assert jc.channel == truth["channel"]
            assert jc.gain_counts_per_deg == pytest.approx(truth["gain_counts_per_deg"], rel=0.005)
            # offset within 0.1 deg of the truth
            assert abs(jc.offset_counts - truth["offset_counts"]) / jc.gain_counts_per_deg < 0.1
            assert jc.quality["sign"] == "+" and jc.quality["max_motion_deg"] < 1.0
        assert cal.warnings == ()


def test_calibrated_exercise_angles_follow_the_truth():
    c = synth_calibration(seed=5)
    cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
    ex = synth_exercise("unilateral_leg_press", seed=5, repetitions=1)
    t, _, angles = apply_calibration(ex.recording, cal)
    truth = ex.truth[["hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg"]].to_numpy()
    err = angles - truth
    # unfiltered: sensor noise 0.1 deg RMS plus calibration error; no bias beyond 0.1 deg
    assert np.all(np.sqrt(np.mean(err ** 2, axis=0)) < 0.2)
    assert np.all(np.abs(np.mean(err, axis=0)) < 0.1)


def _hold_recording(levels_counts, *, press_s=(1.0,), moving=None, name="AA"):
    """A 2-channel recording holding each level for 2 s with a button press 1 s into the hold.

    levels_counts: list of (ch0, ch1) levels; moving: index of a hold that ramps instead.
    """
    fs = 1000
    rows, di = [], []
    for k, (a, b) in enumerate(levels_counts):
        n = 2 * fs
        ramp = np.linspace(0, 4000, n) if k == moving else np.zeros(n)
        rows.append(np.column_stack([np.full(n, a) + ramp, np.full(n, b)]))
        d = np.zeros(n, dtype=np.int64)
        for p in press_s:
            d[int(p * fs): int(p * fs) + 200] = 1
        di.append(d)
    samples = np.vstack(rows).astype(np.int64)
    chans = [Channel(1, "hip_fe", "GONIO", 16), Channel(2, "knee_fe", "GONIO", 16)]
    dev = Device(name, "biosignalsplux", float(fs), chans, samples, np.arange(len(samples)),
                 digital={"DI": np.concatenate(di)})
    from gonioflow.ingest.events import digital_events

    return Recording([dev], "opensignals-txt", "cal.txt", events=digital_events(dev))


def _protocol(*pairs, montage=None):
    return Protocol(tuple(ProtocolEvent(j, a) for j, a in pairs), montage)


THREE = {"hip": "hip_fe", "knee": "knee_fe", "ankle": "knee_fe"}


def test_exact_two_point_line_on_a_known_recording():
    # hip channel: 32768 at 0 deg, 32768 + 200*90 at 90 deg -> gain 200, offset 32768
    rec = _hold_recording([(32768, 30000), (32768 + 18000, 30000), (32768, 30000),
                           (32768, 31000), (32768, 30000), (32768, 33000)])
    prot = _protocol(("hip", 0), ("hip", 90), ("knee", 0), ("knee", 10), ("ankle", 0),
                     ("ankle", 30), montage={"hip": "hip_fe", "knee": "knee_fe",
                                             "ankle": "knee_fe"})
    cal = calibrate_recording(rec, prot)
    assert cal.joints["hip"].gain_counts_per_deg == pytest.approx(200.0)
    assert cal.joints["hip"].offset_counts == pytest.approx(32768.0)
    assert cal.joints["knee"].gain_counts_per_deg == pytest.approx(100.0)
    # knee gain 100 counts/deg is about half of nominal: a warning, not a refusal
    assert any("knee: gain" in w and "wrong channel" in w for w in cal.warnings)


def test_three_points_give_least_squares_and_residuals():
    rec = _hold_recording([(32768, 0), (32768 + 9000, 0), (32768 + 18100, 0),
                           (0, 100), (0, 20000), (0, 100), (0, 20000)])
    prot = _protocol(("hip", 0), ("hip", 45), ("hip", 90), ("knee", 0), ("knee", 100),
                     ("ankle", 0), ("ankle", 100), montage={"hip": "hip_fe", "knee": "knee_fe",
                                                            "ankle": "knee_fe"})
    cal = calibrate_recording(rec, prot)
    hip = cal.joints["hip"]
    # numpy's least squares on the same points, as an independent check
    g, o = np.polyfit([0, 45, 90], [32768, 32768 + 9000, 32768 + 18100], 1)
    assert hip.gain_counts_per_deg == pytest.approx(g) and hip.offset_counts == pytest.approx(o)
    assert hip.quality["max_residual_deg"] > 0.1
    assert sum(p.residual_deg for p in hip.points) == pytest.approx(0, abs=1e-9)


def test_negative_gain_is_reported():
    rec = _hold_recording([(40000, 0), (30000, 0), (0, 100), (0, 20000), (0, 100), (0, 20000)])
    prot = _protocol(("hip", 0), ("hip", 50), ("knee", 0), ("knee", 100), ("ankle", 0),
                     ("ankle", 100), montage=THREE)
    cal = calibrate_recording(rec, prot)
    assert cal.joints["hip"].quality["sign"] == "-"
    assert any("negative gain" in w for w in cal.warnings)


GOOD_LEVELS = [(32768, 0), (50000, 0), (0, 100), (0, 20000), (0, 100), (0, 20000)]
GOOD_PAIRS = [("hip", 0), ("hip", 90), ("knee", 0), ("knee", 100), ("ankle", 0), ("ankle", 100)]


@pytest.mark.parametrize("levels, pairs, moving, what", [
    (GOOD_LEVELS, GOOD_PAIRS[:5], None, "protocol lists 5 button presses but the recording has 6"),
    (GOOD_LEVELS + [(1, 1)], GOOD_PAIRS, None, "lists 6 button presses but the recording has 7"),
    (GOOD_LEVELS, [("hip", 0), ("knee", 90)] + GOOD_PAIRS[2:], None,
     "joint hip has 1 calibration point"),
    (GOOD_LEVELS, [("hip", 0), ("hip", 0)] + GOOD_PAIRS[2:], None, "same angle"),
    ([(32768, 0), (32768, 0)] + GOOD_LEVELS[2:], GOOD_PAIRS, None, "same raw value"),
    (GOOD_LEVELS, GOOD_PAIRS, 1, "event 2 (hip at 90 deg): the joint was moving"),
])
def test_refusals(levels, pairs, moving, what):
    rec = _hold_recording(levels, moving=moving)
    with pytest.raises(InputError, match=what.replace("(", r"\(").replace(")", r"\)")) as exc:
        calibrate_recording(rec, _protocol(*pairs, montage=THREE))
    assert str(exc.value).startswith("cal.txt: ")
    if moving is not None:
        assert "t = 3.000 s" in str(exc.value)  # hold 2 starts at 2 s, button 1 s into it


def test_ambiguous_montage_is_refused_with_candidates():
    # both channels change alike at the hip events: no telling them apart
    rec = _hold_recording([(30000, 30000), (40000, 40000), (30000, 30000), (30000, 30000),
                           (30000, 30000), (30000, 30000)])
    with pytest.raises(InputError, match=r"hip channel is ambiguous: candidates") as exc:
        calibrate_recording(rec, _protocol(*GOOD_PAIRS))
    assert "hip_fe 50.4 deg" in str(exc.value) and "knee_fe 50.4 deg" in str(exc.value)


def test_time_s_events_need_no_button():
    rec = _hold_recording(GOOD_LEVELS, press_s=())
    events = tuple(ProtocolEvent(j, a, time_s=2.0 * k + 1.1) for k, (j, a) in enumerate(GOOD_PAIRS))
    cal = calibrate_recording(rec, Protocol(events, THREE))
    assert [p.time_s for p in cal.joints["hip"].points] == [1.1, 3.1]
    assert cal.joints["hip"].gain_counts_per_deg == pytest.approx((50000 - 32768) / 90)


def test_apply_refuses_another_device_and_another_layout():
    rec = _hold_recording(GOOD_LEVELS)
    cal = calibrate_recording(rec, _protocol(*GOOD_PAIRS, montage=THREE))
    other = _hold_recording(GOOD_LEVELS, name="BB")
    with pytest.raises(InputError, match="calibration is for device AA, but cal.txt was recorded "
                                         "with BB"):
        apply_calibration(other, cal, cal_source="cal.json")
    relabelled = _hold_recording(GOOD_LEVELS)
    relabelled.devices[0].channels[1] = Channel(2, "ankle_fe", "GONIO", 16)
    with pytest.raises(InputError, match=r"calibration is for channels \[1:hip_fe, 2:knee_fe\]"):
        apply_calibration(relabelled, cal, cal_source="cal.json")
