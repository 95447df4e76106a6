"""End to end: synth session -> calibrate from the protocol -> 50 Hz angles against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.angles_csv import ANGLE_NAMES, derivative_columns
from gonioflow.calibrate import calibrate_recording, parse_protocol
from gonioflow.errors import InputError
from gonioflow.filters.conditioning import angles_frame
from gonioflow.joints import JOINTS
from gonioflow.recording import Recording
from gonioflow.synth import EXERCISES, synth_calibration, synth_exercise

EDGE_S = 0.5


def _calibration(seed):
    c = synth_calibration(seed=seed)
    return c, calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_angles_follow_the_truth_on_every_exercise(seed):
    c, cal = _calibration(seed)
    for joint in JOINTS:  # gains within 0.5 % of the true gains
        assert cal.joints[joint].gain_counts_per_deg == pytest.approx(
            c.info["joints"][joint]["gain_counts_per_deg"], rel=0.005)
    for ex in EXERCISES:
        s = synth_exercise(ex, seed=seed, repetitions=2, drop=3)
        out = angles_frame(s.recording, cal).frame
        t = out["time_s"].to_numpy()
        assert np.allclose(np.diff(t), 0.02)
        keep = (t >= t[0] + EDGE_S) & (t <= t[-1] - EDGE_S)
        for name in ANGLE_NAMES:
            truth = np.interp(t, s.truth["time_s"], s.truth[name])
            err = (out[name].to_numpy() - truth)[keep]
            rms, worst = np.sqrt(np.mean(err ** 2)), np.max(np.abs(err))
            assert rms < 0.5 and worst < 1.5, (seed, ex.slug, name, rms, worst)


def test_first_output_sample_is_at_the_first_input_time():
    _, cal = _calibration(4)
    s = synth_exercise("heel_slide", seed=4, repetitions=1)
    out = angles_frame(s.recording, cal, rate_hz=60.0).frame
    assert out["time_s"].iloc[0] == s.recording.devices[0].time_s[0] == 0.0
    assert np.allclose(np.diff(out["time_s"]), 1 / 60.0)


@pytest.mark.parametrize("method", ["filtered", "kalman"])
def test_derivative_columns_agree_with_the_truth_velocity(method):
    _, cal = _calibration(6)
    s = synth_exercise("unilateral_leg_press", seed=6, repetitions=1)
    out = angles_frame(s.recording, cal, with_derivatives=True, method=method).frame
    t = out["time_s"].to_numpy()
    keep = (t >= t[0] + EDGE_S) & (t <= t[-1] - EDGE_S)
    for name in ANGLE_NAMES:
        vel_col = derivative_columns(name)[0]
        # independent: the truth differentiated by central differences at 1 kHz
        tt = s.truth["time_s"].to_numpy()
        truth_vel = np.interp(t, tt, np.gradient(s.truth[name].to_numpy(), tt))
        err = (out[vel_col].to_numpy() - truth_vel)[keep]
        peak = np.max(np.abs(truth_vel[keep]))
        # a few deg/s against peaks of tens of deg/s: noise through the 6 Hz smoothing
        assert np.sqrt(np.mean(err ** 2)) < max(1.5, 0.05 * peak), (name, method)


def test_long_gap_refused_unless_split():
    _, cal = _calibration(7)
    s = synth_exercise("heel_slide", seed=7, repetitions=1)
    dev = s.recording.devices[0]
    keep = np.ones(dev.n_rows, bool)
    keep[3000:3050] = False  # 50 ms dropped
    from dataclasses import replace

    cut = replace(dev, samples=dev.samples[keep], sample_index=dev.sample_index[keep],
                  nseq=None, digital={k: v[keep] for k, v in dev.digital.items()})
    rec = Recording([cut], "opensignals-txt", "gap.txt")
    with pytest.raises(InputError, match=r"a gap of 50 ms .*--split-gaps") as exc:
        angles_frame(rec, cal)
    assert "t = " in str(exc.value)
    res = angles_frame(rec, cal, split_gaps=True)
    assert len(res.report["split_at_s"]) == 1
    t = res.frame["time_s"].to_numpy()
    assert np.max(np.diff(t)) > 0.04  # the output jumps over the gap


def test_cutoff_at_or_above_nyquist_and_a_too_short_recording_are_refused():
    _, cal = _calibration(8)
    s = synth_exercise("heel_slide", seed=8, repetitions=1)
    with pytest.raises(InputError, match="below the output's Nyquist"):
        angles_frame(s.recording, cal, cutoff_hz=25.0)
    dev = s.recording.devices[0]
    from dataclasses import replace

    short = replace(dev, samples=dev.samples[:300], sample_index=dev.sample_index[:300],
                    digital={k: v[:300] for k, v in dev.digital.items()})
    with pytest.raises(InputError, match="too short|at least"):
        angles_frame(Recording([short], "opensignals-txt", "short.txt"), cal)
