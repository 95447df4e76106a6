"""`gonioflow run` on a synth session: every stage's file, the refusals, the supervisor stop."""

from __future__ import annotations

import json

import pytest
from helpers import run_cli as run

from gonioflow.cli import main
from gonioflow.synth import exercise, session_files


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("s")
    for name, content in session_files(seed=4, repetitions=1, drop=0).items():
        (root / name).write_bytes(content)
    with pytest.raises(SystemExit):
        main(["calibrate", str(root / "calibration.txt"), "--protocol",
              str(root / "calibration_protocol.toml"), "-o", str(root / "cal.json")])
    return root




def run_args(root, stem, out, *extra):
    return ["run", str(root / f"{stem}.txt"), "--calibration", str(root / "cal.json"),
            "--posture", exercise(stem.split("_", 1)[1]).posture, "-o", str(out), *extra]


def test_every_intermediate_file_is_written(session, tmp_path, capsys):
    out = tmp_path / "run"
    code, text, err = run(run_args(session, "06_heel_slide", out, "--friction-compensation"),
                          capsys)
    assert code == 0, err
    for name in ("angles.csv", "angles.png", "ref.csv", "ref.json", "fivebar.csv",
                 "replay/trace.csv", "replay/scores.json", "replay/report.html"):
        assert (out / name).is_file(), name
    assert [line[:5] for line in text.splitlines() if line.startswith("[")] == [
        "[1/4]", "[2/4]", "[3/4]", "[4/4]"]
    scores = json.loads((out / "replay" / "scores.json").read_text())
    assert scores["completed"] and scores["inputs"]["controller"]["friction_compensation"]
    assert scores["inputs"]["reference"]["file"] == "ref.csv"
    assert "knee_flexion_dps" in (out / "angles.csv").read_text().splitlines()[0]


def test_a_rom_violation_stops_at_the_reference_with_exit_2(session, tmp_path, capsys):
    out = tmp_path / "run"
    code, text, err = run(run_args(session, "04_resisted_quadriceps_extension", out), capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: ") and "range-of-motion violation(s)" in err
    assert not out.exists()  # the outputs are a set: the angles are not left behind (issue 14)
    # so the refusal names the recording, not the angles file that is not there
    recording = str(session / "04_resisted_quadriceps_extension.txt")
    assert err.startswith(f"error: {recording}: ") and "angles.csv" not in err
    assert "[3/4]" not in text and "[4/4]" not in text


def test_a_refusal_leaves_an_earlier_run_untouched(session, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "angles.csv").write_text("earlier\n")
    (out / "notes.txt").write_text("mine\n")
    code, _, err = run(run_args(session, "04_resisted_quadriceps_extension", out), capsys)
    assert code == 2 and "range-of-motion violation(s)" in err
    assert (out / "angles.csv").read_text() == "earlier\n"
    assert sorted(p.name for p in out.iterdir()) == ["angles.csv", "notes.txt"]


def test_a_replay_that_is_not_safe_keeps_the_outputs_and_exits_1(session, tmp_path, capsys):
    out = tmp_path / "run"  # the paper's law trails the heel slide past the 10 deg tolerance
    code, _, err = run(run_args(session, "06_heel_slide", out), capsys)
    assert code == 1 and "verdict: NOT safe" in err and "--friction-compensation" in err
    assert (out / "replay" / "report.html").is_file()
    s = json.loads((out / "replay" / "scores.json").read_text())
    assert s["completed"] and s["verdict"]["diagnosis"][0]["kind"] == "lag"


def test_run_takes_the_replay_options_stop_and_friction(session, tmp_path, capsys):
    out = tmp_path / "stop"
    code, _, err = run([*run_args(session, "06_heel_slide", out), "--stop-on-violation"], capsys)
    assert code == 1 and "verdict: aborted" in err
    s = json.loads((out / "replay" / "scores.json").read_text())
    assert not s["completed"] and s["stop"]["reason"] == "tracking"
    out = tmp_path / "fc"
    code, text, err = run([*run_args(session, "06_heel_slide", out), "--friction-compensation",
                           "--kp", "200"], capsys)
    assert code == 0, err
    s = json.loads((out / "replay" / "scores.json").read_text())
    assert s["verdict"]["safe"] and s["inputs"]["controller"]["friction_compensation"]
    assert s["inputs"]["controller"]["kp_per_s2"] == 200.0


def test_no_posture_is_refused_before_anything_is_written(session, tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run(["run", str(session / "06_heel_slide.txt"), "--calibration",
                        str(session / "cal.json"), "-o", str(out)], capsys)
    assert code == 2 and "give --posture" in err and not out.exists()


def test_a_file_as_output_is_refused(session, tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("x")
    code, _, err = run(run_args(session, "06_heel_slide", out), capsys)
    assert code == 2 and "is not a folder" in err and out.read_text() == "x"


def test_a_five_bar_refusal_is_a_note_and_the_replay_goes_on(session, tmp_path, capsys):
    out = tmp_path / "run"  # the leg press is out of the five-bar device's reach
    code, text, err = run(run_args(session, "02_unilateral_leg_press", out,
                                   "--friction-compensation"), capsys)
    assert code == 0, err
    assert "  five-bar skipped: " in text and not (out / "fivebar.csv").exists()
    assert (out / "replay" / "report.html").is_file()
