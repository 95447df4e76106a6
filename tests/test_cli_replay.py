"""`gonioflow replay` on a reference made by `gonioflow reference`: outputs, stops, refusals."""

from __future__ import annotations

import base64
import hashlib
import json
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from helpers import heel_slide_reference_csv
from helpers import run_cli as run

OUTPUTS = {"trace.csv", "scores.json", "report.html", "angles.png", "error.png", "torque.png",
           "velocity.png", "leg.png", "overlay.png", "thumbnail.png"}
TRACE = (["time_s"] + [f"q{k}_d_rad" for k in (1, 2, 3)] + [f"q{k}_rad" for k in (1, 2, 3)]
         + [f"dq{k}_d_rad_s" for k in (1, 2, 3)] + [f"dq{k}_rad_s" for k in (1, 2, 3)]
         + [f"tau{k}_nm" for k in (1, 2, 3)] + [f"sat{k}" for k in (1, 2, 3)]
         + ["controller_time_s"])




@pytest.fixture(scope="module")
def ref_csv(tmp_path_factory):
    return heel_slide_reference_csv(tmp_path_factory.mktemp("ref"))


class _Checker(HTMLParser):
    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.images = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(tag)


def test_writes_every_file_and_a_self_contained_report(ref_csv, tmp_path, capsys):
    out = tmp_path / "replay"
    code, text, err = run(["replay", str(ref_csv), "-o", str(out), "--friction-compensation"],
                          capsys)
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == OUTPUTS
    ref = pd.read_csv(ref_csv)
    trace = pd.read_csv(out / "trace.csv")
    assert list(trace.columns) == TRACE and len(trace) == len(ref)
    np.testing.assert_array_equal(trace["time_s"], ref["time_s"])
    np.testing.assert_array_equal(trace[["q1_d_rad", "q2_d_rad", "q3_d_rad"]].to_numpy(),
                                  ref[["q1_rad", "q2_rad", "q3_rad"]].to_numpy())
    assert set(np.unique(trace[["sat1", "sat2", "sat3"]])) <= {0, 1}
    s = json.loads((out / "scores.json").read_text())
    assert s["completed"] is True and s["stop"] is None and s["ticks"] == len(ref)
    # independent of the scores module: the knee's normalized ISE from the trace by hand
    e = np.degrees(trace["q2_d_rad"] - trace["q2_rad"]).to_numpy()
    t = trace["time_s"].to_numpy()
    by_hand = np.sum((e[1:] ** 2 + e[:-1] ** 2) / 2 * np.diff(t)) / (t[-1] - t[0])
    assert s["joints"]["knee"]["normalized_ise_deg2"] == pytest.approx(by_hand, rel=1e-12)
    assert s["joints"]["knee"]["normalized_ise_deg2"] < 1.0
    assert s["inputs"]["reference"]["sha256"] == hashlib.sha256(ref_csv.read_bytes()).hexdigest()
    assert s["inputs"]["reference"]["provenance"]["input"] == "heel_slide.csv"
    assert s["inputs"]["controller"]["friction_compensation"] is True
    page = (out / "report.html").read_text()
    checker = _Checker()
    checker.feed(page)
    assert checker.errors == [] and checker.stack == []
    assert len(checker.images) == 6  # the overlay, four time plots and the stick figure
    for src in checker.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Scores per joint" in page and "Normalized ISE (deg²)" in page
    assert "Controller time per tick" in page and "heel_slide.csv" in page
    assert s["verdict"]["status"] == "safe"  # the heel slide tracked, compensated
    assert '<div class="banner safe" id="verdict"><p>SAFE: ' in page and "normalized ISE" in text


def test_a_violation_replays_the_whole_reference_writes_the_evidence_and_exits_1(
        ref_csv, tmp_path, capsys):
    out = tmp_path / "whole"
    code, text, err = run(["replay", str(ref_csv), "-o", str(out), "--path-tolerance-deg",
                           "0.2"], capsys)
    assert code == 1
    lines = err.strip().splitlines()
    assert lines[0].startswith("verdict: NOT safe: ") and "tracking" in lines[0]
    assert all(line.startswith("advice: ") for line in lines[1:]) and len(lines) > 1
    assert {p.name for p in out.iterdir()} == OUTPUTS
    s = json.loads((out / "scores.json").read_text())
    assert s["completed"] is True and s["stop"] is None
    assert s["ticks"] == s["reference_ticks"]
    v = s["verdict"]
    assert v["status"] == "not_safe" and v["safe"] is False
    trace = pd.read_csv(out / "trace.csv")
    assert len(trace) == s["reference_ticks"]
    e = np.degrees(np.abs(trace[["q1_d_rad", "q2_d_rad", "q3_d_rad"]].to_numpy()
                          - trace[["q1_rad", "q2_rad", "q3_rad"]].to_numpy()))
    # every tick over the tolerance is in a tracking violation of its joint, no other is
    inside = np.zeros_like(e, dtype=bool)
    for x in v["violations"]:
        assert set(x) >= {"kind", "joint", "start_s", "end_s", "worst", "limit", "unit"}
        if x["kind"] == "tracking":
            j = ["hip", "knee", "ankle"].index(x["joint"])
            inside[x["start_tick"]:x["end_tick"] + 1, j] = True
            assert x["limit"] == 0.2 and x["unit"] == "deg"
            assert x["start_s"] == pytest.approx(trace["time_s"].iloc[x["start_tick"]])
    np.testing.assert_array_equal(inside, e > 0.2)


def test_a_safety_stop_writes_the_evidence_and_exits_1(ref_csv, tmp_path, capsys):
    out = tmp_path / "stopped"
    code, text, err = run(["replay", str(ref_csv), "-o", str(out), "--path-tolerance-deg",
                           "0.2", "--stop-on-violation"], capsys)
    assert code == 1
    lines = err.strip().splitlines()
    assert lines[0].startswith("verdict: aborted: stopped at t = ")
    assert "tracking error" in lines[0] and "at t = " in lines[0]
    assert any("--stop-on-violation" in line for line in lines[1:])
    assert {p.name for p in out.iterdir()} == OUTPUTS
    s = json.loads((out / "scores.json").read_text())
    assert s["completed"] is False and s["stop"]["reason"] == "tracking"
    assert s["verdict"]["status"] == "aborted" and s["verdict"]["safe"] is False
    trace = pd.read_csv(out / "trace.csv")
    assert len(trace) == s["stop"]["tick"] + 1 == s["ticks"] < s["reference_ticks"]
    assert trace["time_s"].iloc[-1] == pytest.approx(s["stop"]["time_s"])
    e = np.degrees(np.abs(trace[["q1_d_rad", "q2_d_rad", "q3_d_rad"]].to_numpy()
                          - trace[["q1_rad", "q2_rad", "q3_rad"]].to_numpy())).max(axis=1)
    assert e[-1] > 0.2 and np.all(e[:-1] <= 0.2)
    assert "STOPPED" in (out / "report.html").read_text()


def _refused(argv, out, capsys):
    code, _, err = run(argv, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert not out.exists() or not any(out.iterdir())
    return lines[0]


def test_missing_sidecar_is_refused(ref_csv, tmp_path, capsys):
    lone = tmp_path / "lone.csv"
    lone.write_bytes(ref_csv.read_bytes())
    out = tmp_path / "o"
    line = _refused(["replay", str(lone), "-o", str(out)], out, capsys)
    assert "lone.json" in line and "sidecar" in line


def _copy(ref_csv, tmp_path, text):
    path = tmp_path / "r.csv"
    path.write_text(text)
    (tmp_path / "r.json").write_text(ref_csv.with_suffix(".json").read_text())
    return path


def test_bad_csvs_are_refused(ref_csv, tmp_path, capsys):
    text = ref_csv.read_text()
    out = tmp_path / "o"
    missing = _copy(ref_csv, tmp_path, text.replace("ddq3_rad_s2", "other"))
    assert "missing column(s) ddq3_rad_s2" in _refused(["replay", str(missing), "-o",
                                                        str(out)], out, capsys)
    lines = text.splitlines()
    lines[3], lines[4] = lines[4], lines[3]
    back = _copy(ref_csv, tmp_path, "\n".join(lines) + "\n")
    assert "strictly increase" in _refused(["replay", str(back), "-o", str(out)], out, capsys)
    frame = pd.read_csv(ref_csv)
    frame["time_s"] = frame["time_s"] * 0.5
    fast = _copy(ref_csv, tmp_path, frame.to_csv(index=False, float_format="%.17g"))
    assert "0.02 s apart" in _refused(["replay", str(fast), "-o", str(out)], out, capsys)


def test_a_reference_edited_or_cut_since_it_was_verified_is_refused(ref_csv, tmp_path, capsys):
    """One sample of the knee moved by 0.3 rad (a hand edit) or the file cut mid-exercise:
    refused (replay and fivebar read it alike), the edited sample's line and the limit named;
    the file as written replays."""
    frame = pd.read_csv(ref_csv)
    out = tmp_path / "o"
    row = 100
    spiked = frame.copy()
    spiked.loc[row, "q2_rad"] += 0.3
    path = _copy(ref_csv, tmp_path, spiked.to_csv(index=False, float_format="%.17g"))
    # independent: the step into the edited sample, from the file's own numbers
    q2 = spiked["q2_rad"].to_numpy()
    v = abs(q2[row] - q2[row - 1]) / 0.02
    for command in (["replay", str(path), "-o", str(out)],
                    ["fivebar", str(path), "-o", str(out / "f.csv")]):
        line = _refused(command, out, capsys)
        assert f"q2's velocity is {v:.4g} rad/s there, over the 1.5 rad/s" in line, line
        assert line.endswith(f"(build it again), line {row + 2}"), line
    cut = _copy(ref_csv, tmp_path, frame.iloc[:200].to_csv(index=False, float_format="%.17g"))
    end = json.loads(ref_csv.with_suffix(".json").read_text())["phases_s"]["return"][1]
    line = _refused(["replay", str(cut), "-o", str(out)], out, capsys)
    assert f"its samples last {frame['time_s'][199]:.2f} s, short of the {end:.2f} s its " \
           "sidecar's phases_s run to" in line, line
    # a file written with fewer digits (9 decimals, as gonioflow once wrote it): its rounding
    # puts a jerk a few parts per million over the limit, not an edit: read as before
    rounded = _copy(ref_csv, tmp_path, frame.to_csv(index=False, float_format="%.9f"))
    code, _, err = run(["replay", str(rounded), "-o", str(tmp_path / "r9"),
                        "--friction-compensation"], capsys)
    assert code == 0, err
    whole = _copy(ref_csv, tmp_path, ref_csv.read_text())
    code, _, err = run(["replay", str(whole), "-o", str(tmp_path / "ok"),
                        "--friction-compensation"], capsys)
    assert code == 0, err


def test_a_sidecar_without_limits_is_refused(ref_csv, tmp_path, capsys):
    path = _copy(ref_csv, tmp_path, ref_csv.read_text())
    side = json.loads((tmp_path / "r.json").read_text())
    del side["limits"]["position_rad"]["q2"]
    (tmp_path / "r.json").write_text(json.dumps(side))
    out = tmp_path / "o"
    assert "position_rad.q2" in _refused(["replay", str(path), "-o", str(out)], out, capsys)
    (tmp_path / "r.json").write_text("{not json")
    assert "not JSON" in _refused(["replay", str(path), "-o", str(out)], out, capsys)


@pytest.mark.parametrize("opts, word", [
    (["--kp", "-1"], "--kp"), (["--td-s", "nan"], "--td-s"),
    (["--path-tolerance-deg", "0"], "--path-tolerance-deg"),
    (["--rom-margin-deg", "-2"], "--rom-margin-deg"),
    (["--max-saturated-s", "inf"], "--max-saturated-s"),
    (["--model-mass-error", "-1"], "--model-mass-error"),
    (["--subject-height-m", "1.7"], "--subject-mass-kg"),
    (["--sex", "female"], "--sex"),
    (["--subject-height-m", "170", "--subject-mass-kg", "70"], "centimetres"),
    # the option at fault named, in words (not the model's parameter mass_kg)
    (["--subject-height-m", "1.7", "--subject-mass-kg", "0"],
     "error: --subject-mass-kg: must be finite and > 0 kg, got 0"),
    (["--subject-height-m", "1.7", "--subject-mass-kg", "1000"],
     "error: --subject-mass-kg: 1000 is not a person's mass in kilograms"),
    (["--kp", "abc"], "--kp"),
    (["--foot-link-m", "0.3278"], "--foot-link-m"),
    (["--subject-height-m", "1.7", "--subject-mass-kg", "70", "--foot-link-m", "0"],
     "--foot-link-m"),
    (["--subject-height-m", "1.7", "--subject-mass-kg", "70", "--foot-link-m", "table1"],
     "--foot-link-m"),
])
def test_bad_options_are_refused_in_one_line(ref_csv, tmp_path, capsys, opts, word):
    out = tmp_path / "o"
    assert word in _refused(["replay", str(ref_csv), "-o", str(out), *opts], out, capsys)


def test_output_that_is_a_file_is_refused(ref_csv, tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("x")
    code, _, err = run(["replay", str(ref_csv), "-o", str(out)], capsys)
    assert code == 2 and "exists and is not a folder" in err and out.read_text() == "x"


def test_overwriting_the_input_is_refused(ref_csv, tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    trace = d / "trace.csv"
    trace.write_bytes(ref_csv.read_bytes())
    (d / "trace.json").write_text(ref_csv.with_suffix(".json").read_text())
    code, _, err = run(["replay", str(trace), "-o", str(d)], capsys)
    assert code == 2 and "refusing to overwrite" in err
    assert trace.read_bytes() == ref_csv.read_bytes()


def test_subject_plant_and_model_error_are_used_and_recorded(ref_csv, tmp_path, capsys):
    out = tmp_path / "subject"
    code, _, err = run(["replay", str(ref_csv), "-o", str(out), "--subject-height-m", "1.7",
                        "--subject-mass-kg", "70", "--sex", "female", "--model-mass-error",
                        "0.2", "--path-tolerance-deg", "90", "--max-saturated-s", "10"],
                       capsys)
    assert code == 0, err
    s = json.loads((out / "scores.json").read_text())
    plant, ctrl = s["inputs"]["plant"], s["inputs"]["controller"]["model"]
    assert plant["lengths_m"] == pytest.approx([0.4233, 0.4369, 0.3278])  # the robot's foot
    assert ctrl["subject_masses_kg"] == pytest.approx([1.2 * m for m in
                                                       plant["subject_masses_kg"]])
    assert plant["substeps_per_tick"] >= 4


def test_default_foot_link_tracks_and_table3s_foot_drifts(ref_csv, tmp_path, capsys):
    subject = ["--subject-height-m", "1.7", "--subject-mass-kg", "70",
               "--friction-compensation"]
    short = tmp_path / "short"
    code, _, _ = run(["replay", str(ref_csv), "-o", str(short), *subject,
                      "--foot-link-m", "table3"], capsys)
    s = json.loads((short / "scores.json").read_text())
    assert code == 1 and s["completed"]                        # Table 3's 7 cm foot drifts
    assert ("tracking", "ankle") in {(v["kind"], v["joint"]) for v in s["verdict"]["violations"]}
    assert s["inputs"]["plant"]["lengths_m"][2] == pytest.approx(1.7 * 0.0425, abs=1e-15)
    long = tmp_path / "long"
    code, _, err = run(["replay", str(ref_csv), "-o", str(long), *subject], capsys)
    assert code == 0, err
    s = json.loads((long / "scores.json").read_text())
    assert s["inputs"]["plant"]["lengths_m"][2] == 0.3278       # the robot's foot link
    assert s["inputs"]["plant"]["lengths_m"][:2] == pytest.approx([1.7 * 0.2405, 1.7 * 0.252])
    assert max(j["max_abs_error_deg"] for j in s["joints"].values()) < 5
