"""Issue 13's CLI wiring end to end: DataLOG --rate-hz, one-joint protocols (a synthetic
knee-only session and the real two-channel GON.h5), angles to OpenSim .mot, reference holds.

Ground truth: the synthetic session's truth CSVs, an analytic DataLOG made here, and for
GON.h5 the holds its library test reads (extended at 2.5 s, 75 deg at 17 s).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

GON_H5 = Path("/work/shared/samples/opensignals/GON.h5")
RATE = 1000
GAIN, OFFSET = 1.04, 3.0       # what the DataLOG channel reads: GAIN * angle + OFFSET (deg)


def _knee_deg(t):
    """Still at 0 deg for 2 s, up to 60 deg, still 2 s, then a slow swing and back to 30."""
    return np.interp(t, [0, 2, 4, 6, 10, 12], [0, 0, 60, 60, 20, 30])


def _datalog(path: Path, *, rate_line: bool, k_values: int | None = None) -> np.ndarray:
    t = np.arange(12 * RATE) / RATE
    # smooth the corners (a real knee is not a ramp): a 1 s moving average
    knee = np.convolve(_knee_deg(t), np.ones(RATE) / RATE, mode="same")
    knee[: RATE // 2], knee[-RATE // 2:] = knee[RATE // 2], knee[-RATE // 2 - 1]
    emg = np.round(0.3 * np.sin(2 * np.pi * 47 * t), 4)
    head = ["File Name: knee.log"] + (["Sample rate: 1000 Hz"] if rate_line else []) + [
        f"Channel 1: 'RF', {t.size} values, engineering units: mV, no filters.",
        f"Channel 5: 'FX', {k_values or t.size} values, engineering units: deg, no filters.",
        ""]
    rows = [f"{a:.4f}\t{GAIN * b + OFFSET:.3f}" for a, b in zip(emg, knee, strict=True)]
    path.write_bytes(("\r\n".join(head + rows) + "\r\n").encode("latin-1"))
    return knee


PROTOCOL = ('[montage]\nknee = "FX"\n[[event]]\njoint = "knee"\nangle_deg = 0\ntime_s = 1.0\n'
            '[[event]]\njoint = "knee"\nangle_deg = 60\ntime_s = 5.0\n')


def test_a_datalog_reaches_angles_with_rate_hz_or_its_header(tmp_path, capsys):
    log = tmp_path / "knee.txt"
    knee = _datalog(log, rate_line=False)
    (tmp_path / "p.toml").write_text(PROTOCOL)
    cal = tmp_path / "cal.json"
    # without a rate: refused, naming --rate-hz; with it: calibrated, in degrees
    code, _, err = run(["calibrate", str(log), "--protocol", str(tmp_path / "p.toml"), "-o",
                        str(cal)], capsys)
    assert code == 2 and "--rate-hz" in err and err.count("\n") == 1 and not cal.exists()
    code, out, err = run(["ingest", str(log), "--rate-hz", "1000", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["devices"][0]["sampling_rate_hz"] == 1000.0
    code, out, err = run(["calibrate", str(log), "--rate-hz", "1000", "--protocol",
                          str(tmp_path / "p.toml"), "-o", str(cal)], capsys)
    assert code == 0, err
    assert "deg/deg" in out and "counts" not in out            # the channel's own units
    fit = json.loads(cal.read_text())["joints"]["knee"]
    assert list(json.loads(cal.read_text())["joints"]) == ["knee"]
    assert fit["gain_counts_per_deg"] == pytest.approx(GAIN, rel=1e-3)
    assert fit["offset_counts"] == pytest.approx(OFFSET, abs=0.01)
    angles = tmp_path / "a.csv"
    code, _, err = run(["angles", str(log), "--rate-hz", "1000", "--calibration", str(cal),
                        "-o", str(angles), "--suggest-cutoff"], capsys)
    assert code == 0, err
    frame = pd.read_csv(angles)
    assert list(frame.columns) == ["time_s", "knee_flexion_deg"]
    truth = np.interp(frame["time_s"], np.arange(knee.size) / RATE, knee)
    assert np.abs(frame["knee_flexion_deg"] - truth)[25:-25].max() < 0.1
    # a file that states its rate needs no --rate-hz; the same one given is accepted
    stated = tmp_path / "stated.txt"
    _datalog(stated, rate_line=True)
    for extra in ([], ["--rate-hz", "1000"]):
        code, _, err = run(["angles", str(stated), *extra, "--calibration", str(cal), "-o",
                            str(tmp_path / "b.csv")], capsys)
        assert code == 0, err
    assert (tmp_path / "b.csv").read_text().splitlines()[1:] == \
        angles.read_text().splitlines()[1:]


@pytest.mark.parametrize("case", ["counts", "two rates"])
def test_datalog_refusals_are_one_line_and_write_nothing(tmp_path, capsys, case):
    log = tmp_path / "bad.txt"
    if case == "counts":
        _datalog(log, rate_line=True, k_values=11999)           # one value short of the rows
        extra, what = [], "channel 'FX': header says 11999 values"
    else:
        _datalog(log, rate_line=True)
        extra, what = ["--rate-hz", "500"], "--rate-hz says 500 Hz"
    (tmp_path / "p.toml").write_text(PROTOCOL)
    for cmd in (["ingest", str(log), *extra, "-o", str(tmp_path / "out.csv")],
                ["calibrate", str(log), *extra, "--protocol", str(tmp_path / "p.toml"), "-o",
                 str(tmp_path / "out.json")]):
        code, _, err = run(cmd, capsys)
        assert code == 2 and err.count("\n") == 1 and what in err, err
        assert err.startswith(f"error: {log}: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.txt", "p.toml"]


@pytest.fixture(scope="module")
def knee_session(tmp_path_factory) -> Path:
    from gonioflow.cli import main

    root = tmp_path_factory.mktemp("ks") / "session"
    with pytest.raises(SystemExit) as exc:
        main(["synth", "session", "--joints", "knee", "--repetitions", "1", "--seed", "4",
              "-o", str(root)])
    assert exc.value.code == 0
    return root


def test_knee_session_calibrate_angles_mot_reference(knee_session, tmp_path, capsys):
    s = knee_session
    assert json.loads((s / "session.json").read_text())["joints"] == ["knee"]
    cal = tmp_path / "cal.json"
    code, out, err = run(["calibrate", str(s / "calibration.txt"), "--protocol",
                          str(s / "calibration_protocol.toml"), "-o", str(cal)], capsys)
    assert code == 0, err
    assert out.startswith("knee ") and "counts/deg" in out
    angles = tmp_path / "heel.csv"
    code, out, err = run(["angles", str(s / "06_heel_slide.txt"), "--calibration", str(cal),
                          "-o", str(angles), "--suggest-cutoff", "--derivatives"], capsys)
    assert code == 0, err
    assert "knee_flexion_deg: Winter's residual analysis" in out and "hip" not in out
    frame = pd.read_csv(angles)
    truth = pd.read_csv(s / "06_heel_slide_truth.csv")
    expected = np.interp(frame["time_s"], truth["time_s"], truth["knee_flexion_deg"])
    assert np.abs(frame["knee_flexion_deg"] - expected)[25:-25].max() < 1.5
    # the OpenSim motion: knee_angle_l = -knee flexion, the file's own rows
    mot = tmp_path / "heel.mot"
    code, out, err = run(["angles", str(s / "06_heel_slide.txt"), "--calibration", str(cal),
                          "-o", str(mot), "--side", "left"], capsys)
    assert code == 0, err
    lines = mot.read_text().splitlines()
    body = lines[lines.index("endheader") + 1:]
    assert body[0].split("\t") == ["time", "knee_angle_l"] and len(body) - 1 == len(frame)
    values = np.array([[float(v) for v in r.split("\t")] for r in body[1:]])
    np.testing.assert_allclose(values[:, 1], -frame["knee_flexion_deg"], atol=2e-6)
    code, _, err = run(["angles", str(s / "06_heel_slide.txt"), "--calibration", str(cal),
                        "-o", str(tmp_path / "x.csv"), "--side", "left"], capsys)
    assert code == 2 and "--side" in err and not (tmp_path / "x.csv").exists()
    # the reference holds the hip and the ankle, and says so
    ref = tmp_path / "ref.csv"
    code, out, err = run(["reference", str(angles), "--posture", "reclined", "--hold",
                          "ankle=-5", "-o", str(ref)], capsys)
    assert code == 0, err
    assert "held: hip at 15 deg (reclined rest pose), ankle at -5 deg (--hold)" in out
    side = json.loads((tmp_path / "ref.json").read_text())
    assert side["provenance"]["held_joints"] == {
        "hip": {"angle_deg": 15.0, "from": "reclined rest pose"},
        "ankle": {"angle_deg": -5.0, "from": "--hold"}}
    q = pd.read_csv(ref)
    t0, t1 = side["phases_s"]["follow"]
    follow = q[(q["time_s"] >= t0) & (q["time_s"] <= t1)]
    # reclined (backrest 165): hip = q1 + 15, ankle = q3 - 90 (docs/references.md)
    np.testing.assert_allclose(np.degrees(follow["q1_rad"]) + 15.0, 15.0, atol=1e-9)
    np.testing.assert_allclose(np.degrees(follow["q3_rad"]) - 90.0, -5.0, atol=1e-9)
    # a hold outside the range of motion: one line, nothing written
    code, _, err = run(["reference", str(angles), "--posture", "reclined", "--hold",
                        "ankle=40", "-o", str(tmp_path / "r2.csv")], capsys)
    assert code == 2 and err.count("\n") == 1 and "outside its range of motion" in err
    assert "--hold ankle=40" in err and not (tmp_path / "r2.csv").exists()
    code, _, err = run(["reference", str(angles), "--posture", "reclined", "--hold",
                        "knee=10", "-o", str(tmp_path / "r2.csv")], capsys)
    assert code == 2 and "the knee was measured" in err


def test_a_knee_sessions_replay_report_draws_its_demonstration(knee_session, tmp_path, capsys):
    """The replay of a knee-only reference finds the knee-only Angles CSV it was built from:
    the overlay draws it on the knee, the repetitions are found in it (not in the reference),
    the held hip and ankle have none."""
    s = knee_session
    cal, angles, ref = tmp_path / "cal.json", tmp_path / "heel.csv", tmp_path / "ref.csv"
    assert run(["calibrate", str(s / "calibration.txt"), "--protocol",
                str(s / "calibration_protocol.toml"), "-o", str(cal)], capsys)[0] == 0
    assert run(["angles", str(s / "06_heel_slide.txt"), "--calibration", str(cal), "-o",
                str(angles)], capsys)[0] == 0
    assert run(["reference", str(angles), "--posture", "reclined", "-o", str(ref)],
               capsys)[0] == 0
    code, _, err = run(["replay", str(ref), "-o", str(tmp_path / "rp"),
                        "--friction-compensation"], capsys)
    assert code in (0, 1), err
    report = (tmp_path / "rp" / "report.html").read_text()
    assert "the recorded demonstration (heel.csv" in report and "could not be used" not in report
    reps = json.loads((tmp_path / "rp" / "scores.json").read_text())["repetitions"]
    assert reps["source"] == "demonstration" and reps["file"] == "heel.csv" and reps["rows"]
    truth = pd.read_csv(s / "06_heel_slide_truth.csv")["knee_flexion_deg"]
    for row in reps["rows"]:
        assert "hip_flexion_range_deg" not in row and "ankle_dorsiflexion_range_deg" not in row
        assert 0 < row["knee_flexion_range_deg"] <= np.ptp(truth) + 1.5  # within the recording


def test_a_protocol_joint_with_no_channel_is_refused(knee_session, tmp_path, capsys):
    text = (knee_session / "calibration_protocol.toml").read_text()
    bad = tmp_path / "p.toml"
    bad.write_text(text.replace('[montage]\nknee = "knee_fe"', "[montage]\n"))
    out = tmp_path / "cal.json"
    code, _, err = run(["calibrate", str(knee_session / "calibration.txt"), "--protocol",
                        str(bad), "-o", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1 and not out.exists()
    assert err.startswith(f"error: {bad}: ") and "no channel for the knee" in err


def test_synth_joints_refusals(tmp_path, capsys):
    code, _, err = run(["synth", "session", "--joints", "knee,elbow", "-o",
                        str(tmp_path / "s")], capsys)
    assert code == 2 and "--joints" in err and not (tmp_path / "s").exists()
    code, _, err = run(["synth", "heel_slide", "--joints", "knee", "-o",
                        str(tmp_path / "h.txt")], capsys)
    assert code == 2 and "is for a session" in err


@pytest.mark.skipif(not GON_H5.is_file(), reason="the shared samples are not here")
def test_real_two_channel_recording_through_a_one_joint_protocol(tmp_path, capsys):
    """GON.h5: a standing knee swung faster than the robot's 1.5 rad/s (issue 12's case)."""
    protocol = tmp_path / "gon.toml"
    protocol.write_text(
        '[second_axis]\nknee = "PORT1_CHN1"\n'
        '[[event]]\njoint = "knee"\nangle_deg = 0\ntime_s = 2.5\nsecond_axis_deg = 0\n'
        '[[event]]\njoint = "knee"\nangle_deg = 75\ntime_s = 17.0\n')
    cal = tmp_path / "cal.json"
    code, out, err = run(["calibrate", str(GON_H5), "--protocol", str(protocol), "-o",
                          str(cal)], capsys)
    assert code == 0, err
    assert list(json.loads(cal.read_text())["joints"]) == ["knee"]
    angles = tmp_path / "gon.csv"
    code, _, err = run(["angles", str(GON_H5), "--calibration", str(cal), "-o", str(angles),
                        "--suggest-cutoff"], capsys)
    assert code == 0, err
    frame = pd.read_csv(angles)
    assert list(frame.columns) == ["time_s", "knee_flexion_deg", "knee_second_axis_deg"]
    at = lambda t: float(np.interp(t, frame["time_s"], frame["knee_flexion_deg"]))  # noqa
    assert at(2.5) == pytest.approx(0, abs=0.5) and at(17.0) == pytest.approx(75, abs=0.5)
    # the knee moves at up to ~1.8 rad/s: at speed 1 the reference would lag: refused
    ref = tmp_path / "ref.csv"
    code, _, err = run(["reference", str(angles), "--posture", "standing", "-o", str(ref)],
                       capsys)
    assert code == 2 and err.count("\n") == 1 and not ref.exists()
    assert "the knee strays" in err and "limit is 1.5 rad/s" in err
    speed = float(err.split("--speed ")[1].split(" ")[0])
    assert 0.3 < speed < 1.0
    code, out, err = run(["reference", str(angles), "--posture", "standing", "--speed", "auto",
                          "--on-rom-violation", "clamp", "-o", str(ref)], capsys)
    assert code == 0, err
    side = json.loads((tmp_path / "ref.json").read_text())
    assert side["speed"] <= 1.0 and side["deviation"]["knee"]["max_deg"] <= 5.0
    assert set(side["provenance"]["held_joints"]) == {"hip", "ankle"}


@pytest.mark.skipif(not GON_H5.is_file(), reason="the shared samples are not here")
def test_run_refuses_the_lagging_reference_too(tmp_path, capsys):
    """``run`` builds its reference with the same tolerance: refused, with the --speed."""
    protocol = tmp_path / "gon.toml"
    protocol.write_text('[[event]]\njoint = "knee"\nangle_deg = 0\ntime_s = 2.5\n'
                        '[[event]]\njoint = "knee"\nangle_deg = 75\ntime_s = 17.0\n')
    cal = tmp_path / "cal.json"
    assert run(["calibrate", str(GON_H5), "--protocol", str(protocol), "-o", str(cal)],
               capsys)[0] == 0
    out = tmp_path / "run"
    code, _, err = run(["run", str(GON_H5), "--calibration", str(cal), "--posture",
                        "standing", "-o", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1 and "the knee strays" in err, err
    assert "--speed " in err and not (out / "ref.csv").exists()
    assert not (out / "replay").exists()
