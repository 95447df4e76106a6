"""One validator per file kind, used wherever the kind is read (issue 14, item 6).

Each test takes a valid file made by the commands from the bundled session, puts in one of the
impossible values the issue lists, and checks that the command reading it refuses it with one
``error:`` line (exit 2) naming the problem, where before it produced numbers (or invalid JSON).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli, session_files


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return session_files(tmp_path_factory.mktemp("valid"))


def _refused(code, err, *needles):
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for needle in needles:
        assert needle in lines[0], err
    assert not re.search(r"\d{17}", err), err  # numbers rounded


# ---- Calibration JSON


def _angles_with_cal(files, tmp_path, capsys, edit):
    doc = json.loads(files["cal"].read_text())
    edit(doc)
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(doc))
    return run_cli(["angles", str(files["rec"]), "--calibration", str(cal), "-o",
                    str(tmp_path / "a.csv")], capsys)


def test_an_offset_of_1e300_is_refused(files, tmp_path, capsys):
    def edit(doc):
        doc["joints"]["hip"]["offset_counts"] = 1e300

    code, _, err = _angles_with_cal(files, tmp_path, capsys, edit)
    _refused(code, err, "offset_counts 1e+300 is implausible", "joints.hip.offset_counts")
    assert not (tmp_path / "a.csv").exists()


def test_two_joints_on_one_channel_are_refused_by_angles(files, tmp_path, capsys):
    def edit(doc):
        doc["joints"]["ankle"]["channel"] = doc["joints"]["knee"]["channel"]
        doc["joints"]["ankle"]["channel_number"] = doc["joints"]["knee"]["channel_number"]
        doc["joints"]["ankle"]["gain_counts_per_deg"] = doc["joints"]["knee"][
            "gain_counts_per_deg"]

    code, _, err = _angles_with_cal(files, tmp_path, capsys, edit)
    _refused(code, err, "joint ankle and joint knee are on one channel")


@pytest.mark.parametrize("bits", [-1, "abc", [16], 2e9, 2_000_000_000, True, 13])
def test_a_resolution_outside_the_supported_set_is_refused(files, tmp_path, capsys, bits):
    def edit(doc):
        for c in doc["recording"]["channels"]:
            c["resolution_bits"] = bits

    code, _, err = _angles_with_cal(files, tmp_path, capsys, edit)
    _refused(code, err, "resolution_bits must be one of 6, 8, 10, 12, 16, 24")


def test_the_written_calibration_passes_its_own_validator(files):
    from gonioflow.calibrate import Calibration

    cal = Calibration.from_dict(json.loads(files["cal"].read_text()), source="cal.json")
    assert set(cal.joints) == {"hip", "knee", "ankle"}


# ---- Angles CSV


def test_a_knee_of_1e308_deg_is_refused_by_fivebar_and_reference(files, tmp_path, capsys):
    frame = pd.read_csv(files["angles"])
    frame.loc[5, "knee_flexion_deg"] = 1e308
    bad = tmp_path / "a.csv"
    frame.to_csv(bad, index=False)
    code, _, err = run_cli(["fivebar", str(bad), "--backrest-deg", "165", "-o",
                            str(tmp_path / "f.csv")], capsys)
    _refused(code, err, "knee_flexion_deg is 1e+308 deg, beyond +-360 deg", "line 7")
    code, _, err = run_cli(["reference", str(bad), "--posture", "reclined", "-o",
                            str(tmp_path / "r.csv")], capsys)
    _refused(code, err, "beyond +-360 deg")


def test_time_in_milliseconds_is_refused_saying_so(files, tmp_path, capsys):
    frame = pd.read_csv(files["angles"])
    frame["time_s"] *= 1000.0
    bad = tmp_path / "ms.csv"
    frame.to_csv(bad, index=False)
    code, _, err = run_cli(["reference", str(bad), "--posture", "reclined", "-o",
                            str(tmp_path / "r.csv")], capsys)
    _refused(code, err, "look like milliseconds")
    assert not (tmp_path / "r.csv").exists()


# ---- Reference CSV and sidecar, in replay


def _replay(files, tmp_path, capsys, *, csv=None, sidecar=None):
    frame = pd.read_csv(files["ref"]).iloc[:60].copy()
    side = json.loads(files["ref"].with_suffix(".json").read_text())
    if csv is not None:
        csv(frame)
    if sidecar is not None:
        sidecar(side)
    ref = tmp_path / "ref.csv"
    frame.to_csv(ref, index=False, float_format="%.17g")
    ref.with_suffix(".json").write_text(json.dumps(side))
    return run_cli(["replay", str(ref), "-o", str(tmp_path / "out")], capsys)


def test_q2_of_1e308_rad_is_refused_not_scored(files, tmp_path, capsys):
    def csv(frame):
        frame.loc[10, "q2_rad"] = 1e308

    code, _, err = _replay(files, tmp_path, capsys, csv=csv)
    _refused(code, err, "q2_rad is 1e+308 rad: implausible")
    assert not (tmp_path / "out").exists()


def test_a_desired_trajectory_past_the_sidecars_rom_is_refused(files, tmp_path, capsys):
    def csv(frame):
        side = json.loads(files["ref"].with_suffix(".json").read_text())
        hi = side["limits"]["position_rad"]["q1"][1]
        frame.loc[20, "q1_rad"] = hi + math.radians(3.0)

    code, _, err = _replay(files, tmp_path, capsys, csv=csv)
    _refused(code, err, "leaves the sidecar's range of motion", "t = ")


def test_limits_widened_to_100_rad_are_refused(files, tmp_path, capsys):
    def sidecar(side):
        side["limits"]["position_rad"]["q2"] = [-100.0, 100.0]

    code, _, err = _replay(files, tmp_path, capsys, sidecar=sidecar)
    _refused(code, err, "limits.position_rad.q2", "implausible")


def test_limits_wider_than_table4_are_refused(files, tmp_path, capsys):
    def sidecar(side):
        side["limits"]["position_rad"]["q1"][1] += math.radians(20.0)

    code, _, err = _replay(files, tmp_path, capsys, sidecar=sidecar)
    _refused(code, err, "is wider than Table 4", "backrest 165 deg")


def test_a_patient_limits_file_named_by_the_sidecar_allows_a_wider_range(files, tmp_path,
                                                                         capsys):
    patient = tmp_path / "pat.toml"
    patient.write_text("[rom.knee]\nmin_deg = -3.0\nmax_deg = 150.0\n")
    ref = tmp_path / "p.csv"
    code, _, err = run_cli(["reference", str(files["angles"]), "--posture", "reclined",
                            "--limits", str(patient), "-o", str(ref)], capsys)
    assert code == 0, err
    lo = json.loads(ref.with_suffix(".json").read_text())["limits"]["position_rad"]["q2"][0]
    assert math.degrees(lo) == pytest.approx(-150.0)  # wider than Table 4's knee (134 deg)
    code, _, err = run_cli(["replay", str(ref), "-o", str(tmp_path / "out")], capsys)
    assert code in (0, 1), err
    patient.unlink()
    code, _, err = run_cli(["replay", str(ref), "-o", str(tmp_path / "out2")], capsys)
    _refused(code, err, "patient limits file", "not found")


@pytest.mark.parametrize("backrest", [500, -10, "165", None, float("nan")])
def test_a_sidecar_backrest_outside_0_180_is_refused(files, tmp_path, capsys, backrest):
    def sidecar(side):
        side["backrest_deg"] = backrest

    code, _, err = _replay(files, tmp_path, capsys, sidecar=sidecar)
    _refused(code, err, "backrest_deg must be a number in 0..180 deg")


@pytest.mark.parametrize("phases, message", [
    (True, "phases_s must map each phase to [start_s, end_s], got True"),
    ([0, 1], "phases_s must map each phase to"),
    ({"follow": True}, "phases_s.follow must be [start_s, end_s], got True"),
    ({"follow": [1.0]}, "phases_s.follow must be [start_s, end_s]"),
    ({"follow": ["a", 2]}, "phases_s.follow must be [start_s, end_s]"),
    ({"follow": [3.0, 1.0]}, "phases_s.follow must be finite times with 0 <= start <= end"),
    ({"approach": [-1.0, 1.0]}, "phases_s.approach must be finite times"),
])
def test_a_sidecar_with_malformed_phases_is_refused(files, tmp_path, capsys, phases, message):
    """Found by the random fuzz harness: phases_s = true crashed the report (AttributeError)."""
    def sidecar(side):
        side["phases_s"] = phases

    code, _, err = _replay(files, tmp_path, capsys, sidecar=sidecar)
    _refused(code, err, message, "key phases_s")
    assert not (tmp_path / "out").exists()


def test_one_backrest_check_for_every_command(files, tmp_path, capsys):
    from gonioflow.trajectories.posture import backrest_problem

    assert backrest_problem(180) is None and backrest_problem(0.0) is None
    assert backrest_problem(180.0001) and backrest_problem(True)
    code, _, err = run_cli(["fivebar", str(files["angles"]), "--backrest-deg", "500", "-o",
                            str(tmp_path / "f.csv")], capsys)
    _refused(code, err, "backrest_deg must be a number in 0..180 deg, not 500")
    code, _, err = run_cli(["reference", str(files["angles"]), "--backrest-deg", "500", "-o",
                            str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "0..180" in err


# ---- strict JSON out


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_every_json_written_by_a_replay_is_strict(files, tmp_path, capsys):
    code, _, err = run_cli(["replay", str(files["ref"]), "-o", str(tmp_path / "out")], capsys)
    assert code in (0, 1), err
    _strict((tmp_path / "out" / "scores.json").read_text())
    _strict(files["ref"].with_suffix(".json").read_text())
    _strict(files["cal"].read_text())


def test_strict_dumps_turns_non_finite_into_null():
    from gonioflow.jsonio import dumps

    assert _strict(dumps({"a": np.float64("inf"), "b": [np.nan]})) == {"a": None, "b": [None]}
