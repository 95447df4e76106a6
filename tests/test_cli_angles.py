"""`gonioflow angles` on a synth session: the CSV, the plot, the suggestions and the refusals."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from gonioflow.cli import main
from gonioflow.synth import session_files


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("s")
    for name, content in session_files(seed=9, repetitions=1, drop=2).items():
        (root / name).write_bytes(content)
    with pytest.raises(SystemExit):
        main(["calibrate", str(root / "calibration.txt"), "--protocol",
              str(root / "calibration_protocol.toml"), "-o", str(root / "cal.json")])
    other = tmp_path_factory.mktemp("other")
    for name, content in session_files(seed=10, repetitions=1, drop=0).items():
        (other / name).write_bytes(content)
    return root, other




def test_angles_csv_plot_and_suggestions(session, tmp_path, capsys):
    root, _ = session
    out, png = tmp_path / "a.csv", tmp_path / "a.png"
    code, text, err = run(["angles", str(root / "06_heel_slide.txt"), "--calibration",
                           str(root / "cal.json"), "-o", str(out), "--derivatives", "--plot",
                           str(png), "--suggest-cutoff"], capsys)
    assert code == 0, err
    df = pd.read_csv(out)
    assert list(df.columns[:4]) == ["time_s", "hip_flexion_deg", "knee_flexion_deg",
                                    "ankle_dorsiflexion_deg"]
    assert "knee_flexion_dps3" in df.columns and np.allclose(np.diff(df["time_s"]), 0.02)
    truth = pd.read_csv(root / "06_heel_slide_truth.csv")
    mid = df.iloc[25:-25]
    expected = np.interp(mid["time_s"], truth["time_s"], truth["knee_flexion_deg"])
    assert np.max(np.abs(mid["knee_flexion_deg"] - expected)) < 1.5
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "suggests a cutoff of" in text and "2 gap(s) filled: " in text and " ms at t = " in text


@pytest.mark.parametrize("extra, what", [
    (["--cutoff-hz", "30"], "below the output's Nyquist"),
    (["--cutoff-hz", "0"], "error: --cutoff-hz: must be a finite number > 0, got 0"),
    (["--cutoff-hz", "-1"], "error: --cutoff-hz: must be a finite number > 0, got -1"),
    (["--output-rate-hz", "0"], "error: --output-rate-hz: must be a finite number > 0, got 0"),
    (["--output-rate-hz", "nan"], "--output-rate-hz: must be a finite number > 0"),
    (["--output-rate-hz", "2000"], "no upsampling"),
    (["--max-gap-ms", "nan"], "error: --max-gap-ms: must be a finite number >= 0, got nan"),
    (["--max-gap-ms", "-1"], "error: --max-gap-ms: must be a finite number >= 0, got -1"),
    (["--order", "0"], "error: --order: must be a finite number >= 1, got 0"),
])
def test_bad_settings_are_refused(session, tmp_path, capsys, extra, what):
    root, _ = session
    out = tmp_path / "a.csv"
    code, _, err = run(["angles", str(root / "06_heel_slide.txt"), "--calibration",
                        str(root / "cal.json"), "-o", str(out), *extra], capsys)
    assert code == 2 and what in err and err.count("\n") == 1 and not out.exists()


def test_calibration_of_another_device_is_refused(session, tmp_path, capsys):
    root, other = session
    out = tmp_path / "a.csv"
    code, _, err = run(["angles", str(other / "06_heel_slide.txt"), "--calibration",
                        str(root / "cal.json"), "-o", str(out)], capsys)
    assert code == 2 and "calibration is for device" in err and not out.exists()


def test_not_a_calibration_is_refused(session, tmp_path, capsys):
    root, _ = session
    fake = tmp_path / "fake.json"
    fake.write_text('{"joints": {}}')
    code, _, err = run(["angles", str(root / "06_heel_slide.txt"), "--calibration", str(fake),
                        "-o", str(tmp_path / "a.csv")], capsys)
    assert code == 2 and "not a gonioflow calibration" in err
    assert not (tmp_path / "a.csv").exists()


def test_a_plot_that_cannot_be_written_leaves_no_csv(session, tmp_path, capsys):
    root, _ = session
    (tmp_path / "d.png").mkdir()
    code, _, err = run(["angles", str(root / "06_heel_slide.txt"), "--calibration",
                        str(root / "cal.json"), "-o", str(tmp_path / "ok.csv"), "--plot",
                        str(tmp_path / "d.png")], capsys)
    assert code == 2 and "is a directory" in err and not (tmp_path / "ok.csv").exists()


def test_suggested_cutoff_follows_order_and_winter(session, tmp_path, capsys):
    root, _ = session
    base = ["angles", str(root / "06_heel_slide.txt"), "--calibration", str(root / "cal.json"),
            "--suggest-cutoff"]
    _, plain, _ = run(base, capsys)
    _, other, _ = run([*base, "--order", "2", "--winter"], capsys)
    assert "suggests a cutoff of" in plain and plain != other
