"""`gonioflow calibrate`: from a protocol, through the wizard's prompts, and its refusals."""

from __future__ import annotations

import json
import tomllib

import pytest
from click.testing import CliRunner
from helpers import run_cli as run

from gonioflow.cli import cli
from gonioflow.synth import session_files


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("session")
    for name, content in session_files(seed=4, repetitions=1, drop=0).items():
        (root / name).write_bytes(content)
    return root




def test_with_protocol_writes_the_calibration_json(session, tmp_path, capsys):
    out = tmp_path / "cal.json"
    code, text, err = run(["calibrate", str(session / "calibration.txt"), "--protocol",
                           str(session / "calibration_protocol.toml"), "-o", str(out)], capsys)
    assert code == 0, err
    cal = json.loads(out.read_text())
    truth = json.loads((session / "calibration_truth.json").read_text())
    assert cal["schema"] == "gonioflow.calibration" and cal["schema_version"] == 1
    assert cal["recording"]["file"] == "calibration.txt" and len(cal["recording"]["sha256"]) == 64
    assert [c["label"] for c in cal["recording"]["channels"]][:3] == ["hip_fe", "hip_aa",
                                                                     "knee_fe"]
    for joint in ("hip", "knee", "ankle"):
        got = cal["joints"][joint]["gain_counts_per_deg"]
        assert got == pytest.approx(truth["joints"][joint]["gain_counts_per_deg"], rel=0.005)
        assert len(cal["joints"][joint]["points"]) == 2
    assert "knee" in text and "counts/deg" in text


def test_wizard_driven_by_its_prompts(session, tmp_path):
    truth = json.loads((session / "calibration_truth.json").read_text())
    presses = truth["presses"]
    answers = []
    for p in presses:  # joint, then angle, for each event
        answers += [p["joint"], str(p["angle_deg"])]
    answers += ["y", "y"]  # accept the proposed montage, save
    out, saved = tmp_path / "wiz.json", tmp_path / "answers.toml"
    result = CliRunner().invoke(cli, ["calibrate", str(session / "calibration.txt"), "-o",
                                      str(out), "--save-protocol", str(saved)],
                                input="\n".join(answers) + "\n")
    assert result.exit_code == 0, result.output
    assert "6 events" in result.output and "proposed montage: hip = hip_fe" in result.output
    assert "Save the calibration" in result.output
    cal = json.loads(out.read_text())
    assert cal["joints"]["ankle"]["gain_counts_per_deg"] == pytest.approx(
        truth["joints"]["ankle"]["gain_counts_per_deg"], rel=0.005)
    kept = tomllib.loads(saved.read_text())
    assert [(e["joint"], e["angle_deg"]) for e in kept["event"]] == [
        (p["joint"], float(p["angle_deg"])) for p in presses]
    assert kept["montage"] == {"hip": "hip_fe", "knee": "knee_fe", "ankle": "ankle_fe"}


def test_wizard_declined_montage_and_save_writes_nothing(session, tmp_path):
    answers = ["hip", "0", "hip", "90", "knee", "0", "knee", "90", "ankle", "0", "ankle", "-30",
               "n", "hip_fe", "knee_fe", "ankle_fe", "n"]
    out = tmp_path / "no.json"
    result = CliRunner().invoke(cli, ["calibrate", str(session / "calibration.txt"), "-o",
                                      str(out)], input="\n".join(answers) + "\n")
    assert result.exit_code == 0, result.output
    assert "calibration not saved" in result.output and not out.exists()


def test_wizard_warns_on_a_mistyped_angle(session, tmp_path):
    # the hip's end of range typed as 45 instead of ~90: the gain comes out about twice nominal
    answers = ["hip", "0", "hip", "45", "knee", "0", "knee", "90", "ankle", "0", "ankle", "-30",
               "y", "y"]
    result = CliRunner().invoke(cli, ["calibrate", str(session / "calibration.txt"), "-o",
                                      str(tmp_path / "w.json")], input="\n".join(answers) + "\n")
    assert result.exit_code == 0
    assert "warning: hip: gain" in result.output and "wrong angle typed" in result.output


def test_refusals_exit_2_and_write_nothing(session, tmp_path, capsys):
    short = tmp_path / "short.toml"
    text = (session / "calibration_protocol.toml").read_text()
    short.write_text(text[: text.rindex("[[event]]")])
    out = tmp_path / "cal.json"
    cases = [
        (["--protocol", str(short)], "protocol lists 5 button presses but the recording has 6"),
        (["--protocol", str(tmp_path / "none.toml")], "no such file"),
        (["--protocol", str(session / "calibration_protocol.toml"), "--max-motion-deg", "0"],
         "must be finite numbers > 0"),
        (["--protocol", str(session / "calibration_protocol.toml"), "--max-motion-deg", "nan"],
         "must be finite numbers > 0"),
        (["--protocol", str(session / "calibration_protocol.toml"), "--save-protocol",
          str(out)], "must be a .toml file"),
        (["--protocol", str(session / "calibration_protocol.toml"), "--save-protocol",
          str(tmp_path)], "must be a .toml file"),
    ]
    for extra, what in cases:
        code, _, err = run(["calibrate", str(session / "calibration.txt"), "-o", str(out),
                            *extra], capsys)
        assert code == 2 and what in err and err.count("\n") == 1, err
        assert not out.exists()
    # an exercise recording has no button presses: the wizard cannot start
    code, _, err = run(["calibrate", str(session / "01_straight_leg_raise.txt"), "-o", str(out)],
                       capsys)
    assert code == 2 and "no button events" in err and not out.exists()


def test_wizard_offers_the_protocols_answers(session, tmp_path):
    # every question answered with Enter: the protocol's joints and angles are the defaults
    truth = json.loads((session / "calibration_truth.json").read_text())
    out = tmp_path / "w.json"
    result = CliRunner().invoke(cli, ["calibrate", str(session / "calibration.txt"), "--protocol",
                                      str(session / "calibration_protocol.toml"), "--wizard",
                                      "-o", str(out)], input="\n" * 20)
    assert result.exit_code == 0, result.output
    ends = [p["angle_deg"] for p in truth["presses"] if p["angle_deg"] != 0]
    assert all(f"[{float(a)}]" in result.output for a in ends)  # offered as defaults
    assert "none: at the starting pose" in result.output  # the neutral holds
    cal = json.loads(out.read_text())
    for joint in ("hip", "knee", "ankle"):
        assert cal["joints"][joint]["gain_counts_per_deg"] == pytest.approx(
            truth["joints"][joint]["gain_counts_per_deg"], rel=0.005)


def test_a_wizard_without_answers_is_a_refusal_not_a_ctrl_c(session, tmp_path):
    """No --protocol and standard input closed (a script): exit 2 with what to do, not the
    'aborted' of a Ctrl-C (130); nothing written."""
    import subprocess
    import sys

    out = tmp_path / "c.json"
    done = subprocess.run([sys.executable, "-m", "gonioflow.cli", "calibrate",
                           str(session / "calibration.txt"), "-o", str(out)],
                          stdin=subprocess.DEVNULL, capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last == (f"error: {session / 'calibration.txt'}: the wizard's questions got no "
                    "answer (standard input ended): give --protocol P.toml, or run it in a "
                    "terminal")
    assert not out.exists()
    # every answer but the last (save?): refused the same way, nothing saved
    presses = json.loads((session / "calibration_truth.json").read_text())["presses"]
    answers = [x for p in presses for x in (p["joint"], str(p["angle_deg"]))] + ["y"]
    done = subprocess.run([sys.executable, "-m", "gonioflow.cli", "calibrate",
                           str(session / "calibration.txt"), "-o", str(out)],
                          input="\n".join(answers) + "\n", capture_output=True, text=True)
    assert done.returncode == 2 and "Save the calibration" in done.stdout, done.stderr
    assert done.stderr.strip().splitlines()[-1] == last and not out.exists()


def test_a_recording_without_a_goniometer_is_refused_naming_its_sensors(tmp_path, capsys):
    """An ECG (a named sensor that is not a goniometer) is never taken for a joint: refused
    with its channels and sensors, whatever the protocol says (it fitted 'degrees' before)."""
    from helpers import opensignals_text, plux_header

    head = {"AA": plux_header("AA", labels=("CH1",), sensor="ECG")}
    rows = [[i, int(i % 1000 < 5), 30000 + (i % 7)] for i in range(8000)]
    path = tmp_path / "ecg.txt"
    path.write_bytes(opensignals_text(head, rows))
    protocol = tmp_path / "p.toml"
    protocol.write_text('[[event]]\njoint = "knee"\nangle_deg = 0\ntime_s = 1.0\n'
                        '[[event]]\njoint = "knee"\nangle_deg = 60\ntime_s = 5.0\n')
    code, _, err = run(["calibrate", str(path), "--protocol", str(protocol), "-o",
                        str(tmp_path / "c.json")], capsys)
    assert code == 2 and err == (f"error: {path}: has no goniometer channel (sensor GONIO, a "
                                 "channel in degrees, or a RAW one) to calibrate; its "
                                 "channels: CH1 (ECG)\n")
    assert not (tmp_path / "c.json").exists()


def test_ctrl_c_at_a_question_with_piped_answers_is_an_abort(session, tmp_path):
    """A real SIGINT while the wizard waits on a pipe that is still open: exit 130 'aborted'
    (the end of the answers is a refusal, exit 2; an interrupt is not)."""
    import os
    import select
    import signal
    import subprocess
    import sys

    out = tmp_path / "c.json"
    proc = subprocess.Popen([sys.executable, "-m", "gonioflow.cli", "calibrate",
                             str(session / "calibration.txt"), "-o", str(out)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    seen = b""
    try:
        while b"joint" not in seen.split(b"\n")[-1]:  # its first question, waiting on stdin
            ready, _, _ = select.select([proc.stdout], [], [], 60)  # a hang guard only
            assert ready, seen
            chunk = os.read(proc.stdout.fileno(), 4096)
            assert chunk, seen
            seen += chunk
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.decode().strip().splitlines()[-1] == "error: aborted" and not out.exists()
