"""Table 6 layout: the paper's rows, the DataFrame, the renderers and `gonioflow table6`."""

from __future__ import annotations

import copy
import json
import math
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
from helpers import heel_slide_reference_csv
from helpers import run_cli as run

from gonioflow.cli import main
from gonioflow.joints import JOINTS
from gonioflow.replay.table6 import (
    PAPER_TABLE6,
    QUANTITIES,
    ReplayedExercise,
    column_name,
    exercise_from_name,
    paper_row,
    scores_problem,
    table6_frame,
    table6_html,
    table6_markdown,
)

SEED = Path(__file__).resolve().parents[1].parent / "shared" / "seeds" / "000_a3c145cad6e7f04b.txt"

# Table 6 of the seed text (lines 317-322), typed again here from the paper: exercise:
# backrest, ISE normalized, maximum torque, minimum torque, maximum angle, minimum angle
TABLE6_TYPED = {
    1: (180, (19.6, 8.5, 5.2), (727.6, 278.6, 64.4), (-113.8, -85.1, -51.5),
        (50.1, -0.3, 68.7), (2.8, -15.6, 59.4)),
    2: (180, (41.6, 92.3, 7.9), (424.7, 181.0, 19.9), (-131.9, -1.1, -37.0),
        (101.0, -8.8, 81.0), (38.0, -57.2, 65.1)),
    3: (90, (2.7, 30.3, 31.4), (491.4, 207.1, 71.8), (211.4, 20.6, -10.0),
        (5.0, -17.9, 78.3), (-5.1, -70.7, 52.7)),
    4: (90, (2.2, 25.8, 42.1), (453.3, 170.2, 74.6), (212.3, 55.9, -34.1),
        (4.1, -29.9, 130.0), (-4.4, -63.8, 82.7)),
    5: (90, (2.3, 24.2, 33.1), (433.5, 142.1, 69.8), (259.7, 62.9, -40.3),
        (13.9, -29.9, 130.0), (6.2, -62.6, 82.7)),
    6: (165, (5.7, 37.4, 21.2), (477.2, 176.4, 75.4), (153.1, 15.2, 2.4),
        (46.5, -57.7, 83.3), (24.9, -101.8, 69.6)),
}

# domain.md section 2: backrest and q1, q2, q3 ranges (min .. max), deg
DOMAIN_RANGES = {
    1: (180, [(2.8, 50.1), (-15.6, -0.3), (59.4, 68.7)]),
    2: (180, [(38.0, 101.0), (-57.2, -8.8), (65.1, 81.0)]),
    3: (90, [(-5.1, 5.0), (-70.7, -17.9), (52.7, 78.3)]),
    4: (90, [(-4.4, 4.1), (-63.8, -29.9), (82.7, 130.0)]),
    5: (90, [(6.2, 13.9), (-62.6, -29.9), (82.7, 130.0)]),
    6: (165, [(24.9, 46.5), (-101.8, -57.7), (69.6, 83.3)]),
}

KEYS = [key for key, _, _ in QUANTITIES]


def _parse_rows(lines: list[str]) -> dict[int, dict]:
    rows = {}
    for line in lines:
        fields = line.split("\t")
        triples = [tuple(float(v) for v in f.strip("()").split(",")) for f in fields[2:]]
        rows[int(fields[0])] = {"backrest_deg": float(fields[1])} | dict(zip(KEYS, triples,
                                                                              strict=True))
    return rows


def _paper_as_dict() -> dict[int, dict]:
    return {r["exercise"]: {k: v for k, v in r.items() if k != "exercise"} for r in PAPER_TABLE6}


# ---------------------------------------------------------------------------- the paper's rows


def test_paper_rows_equal_the_table_typed_from_the_paper():
    typed = {n: {"backrest_deg": float(b)} | dict(zip(KEYS, triples, strict=True))
             for n, (b, *triples) in TABLE6_TYPED.items()}
    assert _paper_as_dict() == typed
    assert [r["exercise"] for r in PAPER_TABLE6] == [1, 2, 3, 4, 5, 6]
    for row in PAPER_TABLE6:
        assert all(len(row[k]) == 3 and all(isinstance(v, float) for v in row[k]) for k in KEYS)


def test_paper_rows_equal_the_seed_text_at_line_314():
    if not SEED.is_file():
        pytest.skip("the seed text is not available (../shared absent)")
    lines = SEED.read_text(encoding="utf-8").splitlines()
    assert lines[313].startswith("Table 6: Results of the six HIL simulations")
    assert lines[315].startswith("Exercise\tBackrest Angle")
    assert _parse_rows(lines[316:322]) == _paper_as_dict()


def test_paper_rows_match_domain_notes_section_2():
    for number, (backrest, ranges) in DOMAIN_RANGES.items():
        row = paper_row(number)
        assert row["backrest_deg"] == backrest
        for j, (lo, hi) in enumerate(ranges):
            assert (row["angle_min_deg"][j], row["angle_max_deg"][j]) == (lo, hi)
            assert lo < hi
    # the figures domain.md quotes for exercise 1
    assert paper_row(1)["normalized_ise_deg2"] == (19.6, 8.5, 5.2)
    assert paper_row(1)["torque_max_nm"] == (727.6, 278.6, 64.4)
    with pytest.raises(KeyError):
        paper_row(7)


def test_paper_rows_agree_with_the_synth_exercises():
    from gonioflow.synth import EXERCISES

    for ex in EXERCISES:
        row = paper_row(ex.number)
        assert row["backrest_deg"] == ex.backrest_deg
        assert row["angle_min_deg"] == ex.q_min_deg and row["angle_max_deg"] == ex.q_max_deg


# ---------------------------------------------------------------------------- the DataFrame


def _joint(base: float) -> dict:
    return {"normalized_ise_deg2": base, "torque_max_nm": base + 400, "torque_min_nm": base - 100,
            "angle_max_deg": base + 40, "angle_min_deg": base - 40, "lag_s": None}


def _scores(*, completed: bool = True, friction: bool | None = False) -> dict:
    doc = {"schema": "gonioflow.replay.scores", "schema_version": 1, "completed": completed,
           "stop": None, "ts_s": 0.02, "ticks": 501 if completed else 26,
           "reference_ticks": 501, "duration_s": 10.0 if completed else 0.5,
           "joints": {"hip": _joint(1.0), "knee": _joint(2.0), "ankle": _joint(3.0)},
           "inputs": {"reference": {"duration_s": 10.0, "backrest_deg": 90.0}}}
    if friction is not None:
        doc["inputs"]["controller"] = {"friction_compensation": friction}
    if not completed:
        doc["stop"] = {"reason": "tracking", "tick": 25, "time_s": 0.5, "joint": "knee",
                       "message": "knee tracking error 10.35 deg over the path tolerance "
                                  "10 deg, at t = 0.500 s (tick 25)"}
    return doc


def test_frame_puts_the_papers_value_beside_each_of_ours():
    f = table6_frame([ReplayedExercise("03_sit", 3, 90.0, _scores()),
                      ReplayedExercise("mine", None, 120.0, _scores(friction=None))])
    assert len(f) == 2
    assert list(f.columns[:11]) == ["exercise", "label", "completed", "status", "verdict",
                                    "as_in_paper", "replayed_s", "reference_s",
                                    "friction_compensation", "backrest_deg",
                                    "paper_backrest_deg"]
    rest = list(f.columns[11:])
    ratios = [c for c in rest if c.endswith("_ratio")]
    assert len(ratios) == 3 * 3 and len(rest) == 2 * 5 * 3 + 9
    rest = [c for c in rest if not c.endswith("_ratio")]
    for ours, paper in zip(rest[::2], rest[1::2], strict=True):
        assert paper == f"paper_{ours}"
        assert re.search(r"_(deg2|nm|deg)$", ours)
    assert "normalized_ise_hip_deg2" in rest and "angle_min_ankle_deg" in rest
    assert "torque_min_knee_nm" in rest
    r = f.iloc[0]
    assert r["exercise"] == 3 and r["label"] == "03_sit" and r["completed"]
    assert r["status"] == "completed: 10.00 s replayed"
    assert r["backrest_deg"] == 90.0 and r["paper_backrest_deg"] == 90.0
    assert r["friction_compensation"] == False  # noqa: E712 (pandas boolean)
    assert r["as_in_paper"] == True  # noqa: E712
    # ours over the paper's, for the ISE and the torques, from the two columns beside them
    for j, joint in enumerate(JOINTS):
        for key in ("normalized_ise_deg2", "torque_max_nm", "torque_min_nm"):
            stem = key.rsplit("_", 1)[0]
            assert r[f"{stem}_{joint}_ratio"] == pytest.approx(
                r[column_name(key, joint)] / paper_row(3)[key][j], rel=1e-12)
    for j, joint in enumerate(JOINTS):
        base = 1.0 + j
        assert r[f"normalized_ise_{joint}_deg2"] == base
        assert r[f"torque_max_{joint}_nm"] == base + 400
        assert r[f"torque_min_{joint}_nm"] == base - 100
        assert r[f"angle_max_{joint}_deg"] == base + 40
        assert r[f"angle_min_{joint}_deg"] == base - 40
        for key in KEYS:
            assert r[column_name(key, joint, paper=True)] == paper_row(3)[key][j]
    mine = f.iloc[1]
    assert pd.isna(mine["exercise"]) and mine["backrest_deg"] == 120.0
    assert pd.isna(mine["friction_compensation"])
    paper_cols = [c for c in f.columns if c.startswith("paper_")]
    assert mine[paper_cols].isna().all() and mine["torque_max_hip_nm"] == 401.0
    assert str(f["exercise"].dtype) == "Int64"


def test_frame_says_a_stopped_replay_covers_only_part_of_the_exercise():
    f = table6_frame([("06", 6, 165.0, _scores(completed=False))])
    r = f.iloc[0]
    assert not r["completed"]
    assert r["status"].startswith("STOPPED by the safety supervisor: knee tracking error")
    assert "cover only the first 0.50 s of the 10.00 s exercise" in r["status"]
    assert r["replayed_s"] == 0.5 and r["reference_s"] == 10.0
    # its figures are still there (of the part replayed), and the paper's beside them
    assert r["torque_max_hip_nm"] == 401.0 and r["paper_torque_max_hip_nm"] == 477.2
    assert "STOPPED" in table6_markdown(f) and 'class="stopped"' in table6_html(f)


def test_frame_row_for_an_exercise_not_replayed():
    f = table6_frame([ReplayedExercise("04", 4, 90.0, None, note="the reference was refused")])
    r = f.iloc[0]
    assert not r["completed"] and r["status"] == "not replayed: the reference was refused"
    ours = [c for c in f.columns[11:] if not c.startswith("paper_")]
    assert r[ours].isna().all() and r["paper_angle_max_ankle_deg"] == 130.0
    assert "| - (2.2, 25.8, 42.1) |" in table6_markdown(f)


def test_frame_refuses_bad_numbers_and_malformed_scores():
    with pytest.raises(ValueError, match="exercises 1 to 6"):
        table6_frame([("x", 7, 90.0, _scores())])
    with pytest.raises(ValueError, match="exercises 1 to 6"):
        table6_frame([("x", True, 90.0, _scores())])
    bad = _scores()
    del bad["joints"]["knee"]["torque_min_nm"]
    with pytest.raises(ValueError, match=r"joints\.knee\.torque_min_nm"):
        table6_frame([("x", 1, 180.0, bad)])
    assert table6_frame([]).empty


@pytest.mark.parametrize("edit, where", [
    (lambda d: d.pop("completed"), "key completed"),
    (lambda d: d.update(completed="yes"), "key completed"),
    (lambda d: d.update(duration_s=None), "key duration_s"),
    (lambda d: d.update(completed=False), "key stop"),
    (lambda d: d.update(joints=[]), "key joints"),
    (lambda d: d["joints"].pop("ankle"), "key joints.ankle"),
    (lambda d: d["joints"]["hip"].update(angle_max_deg=float("nan")),
     "key joints.hip.angle_max_deg"),
    (lambda d: d["joints"]["hip"].update(torque_max_nm=True), "key joints.hip.torque_max_nm"),
])
def test_scores_problem_names_the_key(edit, where):
    doc = _scores()
    assert scores_problem(doc) is None
    edit(doc)
    problem = scores_problem(doc)
    assert problem is not None and problem[1] == where


def test_exercise_from_name():
    assert [exercise_from_name(n) for n in ("01_a", "06_heel_slide_replay", "00_x", "07_x",
                                            "1_x", "heel_slide", "06heel", "replay")] == [
        1, 6, None, None, None, None, None, None]


# ---------------------------------------------------------------------------- renderers


class _Checker(HTMLParser):
    VOID = {"br", "meta", "img", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.rows, self.text = [], [], 0, []

    def handle_starttag(self, tag, attrs):
        self.rows += tag == "tr"
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def test_markdown_in_the_papers_grouping_with_text_escaped():
    f = table6_frame([("a|b", 1, 180.0, _scores()), ("04", 4, 90.0, None, "refused")])
    lines = table6_markdown(f).splitlines()
    assert lines[0].startswith("Table 6 layout: each cell is ours (the paper's")
    table = [ln for ln in lines if ln.startswith("|")]
    assert len(table) == 2 + 2
    head = [c.strip() for c in table[0].strip("|").split(" | ")]
    assert head == ["Exercise", "Replay", "Backrest Angle (deg)",
                    "ISE Normalized (deg^2; hip, knee, ankle)",
                    "Maximum Torque (N m; hip, knee, ankle)",
                    "Minimum Torque (N m; hip, knee, ankle)",
                    "Maximum Angle (deg; q1, q2, q3)", "Minimum Angle (deg; q1, q2, q3)",
                    "Outcome"]
    row = table[2]
    assert row.startswith("| 1 | a\\|b | 180 (180) | 1.0, 2.0, 3.0 (19.6, 8.5, 5.2; x0.051, "
                          "0.24, 0.58) | ")
    assert "| 401.0, 402.0, 403.0 (727.6, 278.6, 64.4; x0.55, 1.4, 6.3) |" in row
    assert "| -99.0, -98.0, -97.0 (-113.8, -85.1, -51.5; x0.87, 1.2, 1.9) |" in row
    assert "| 41.0, 42.0, 43.0 (50.1, -0.3, 68.7) | -39.0, -38.0, -37.0 (2.8, -15.6, 59.4) |" in row
    # cells split on unescaped pipes only: every row has the heading's cell count
    for line in table:
        assert len(re.split(r"(?<!\\)\|", line)) == len(head) + 2


def test_markdown_figures_small_and_large():
    doc = _scores()
    doc["joints"]["hip"]["normalized_ise_deg2"] = 0.011930348978264031
    doc["joints"]["knee"]["angle_max_deg"] = -0.04
    f = table6_frame([("x", None, 90.0, doc)])
    text = table6_markdown(f)
    assert "| 0.012, 2.0, 3.0 |" in text and "41.0, -0.04, 43.0" in text
    assert "| 90 |" in text  # no paper figure: ours alone


def test_html_table_is_well_formed_and_escaped():
    f = table6_frame([("<script>alert(1)</script>", 6, 165.0, _scores()),
                      ("05 & co", 5, 90.0, None, "refused <ROM>")])
    text = table6_html(f)
    assert "<script>" not in text and "&lt;script&gt;" in text and "&amp; co" in text
    assert "refused &lt;ROM&gt;" in text
    checker = _Checker()
    checker.feed(text)
    assert not checker.errors and not checker.stack
    assert checker.rows == 1 + 2
    assert 'class="completed"' in text and 'class="not-replayed"' in text
    assert '<span class="paper">paper: 477.2, 176.4, 75.4; x0.84, 2.3, 5.3</span>' in text


# ---------------------------------------------------------------------------- the command




@pytest.fixture(scope="module")
def replays(tmp_path_factory):
    """Two real replay folders of the synth heel slide: one completed, one stopped."""
    base = tmp_path_factory.mktemp("t6")
    ref = heel_slide_reference_csv(base)
    done = base / "06_heel_slide_replay"
    stopped = base / "tight_replay"
    # the paper's law (the default): not safe (it lags), the whole reference replayed
    for folder, extra, code in ((done, [], 1),
                                (stopped, ["--path-tolerance-deg", "0.3", "--stop-on-violation"],
                                 1)):
        with pytest.raises(SystemExit) as exc:
            main(["replay", str(ref), "-o", str(folder), *extra])
        assert exc.value.code == code
    return done, stopped


def test_command_on_real_replays(replays, tmp_path, capsys):
    done, stopped = replays
    out = tmp_path / "t6.md"
    code, text, err = run(["table6", str(done), str(stopped), "-o", str(out)], capsys)
    assert code == 0, err
    assert out.read_text() in text and f"written to {out} and {out.with_suffix('.csv')}" in text
    frame = pd.read_csv(out.with_suffix(".csv"))
    assert list(frame["label"]) == ["06_heel_slide_replay", "tight_replay"]
    scores = json.loads((done / "scores.json").read_text())
    first = frame.iloc[0]
    assert first["exercise"] == 6 and first["completed"] and first["backrest_deg"] == 165.0
    assert not first["friction_compensation"] and first["as_in_paper"]
    assert first["verdict"] in ("safe", "not_safe")
    for joint in JOINTS:
        for key in KEYS:
            assert first[column_name(key, joint)] == pytest.approx(
                scores["joints"][joint][key], rel=1e-15)
    assert first["paper_normalized_ise_knee_deg2"] == 37.4
    second = frame.iloc[1]
    assert math.isnan(second["exercise"]) and not second["completed"]
    assert second["status"].startswith("STOPPED by the safety supervisor: knee tracking")
    assert math.isnan(second["paper_torque_max_hip_nm"])
    assert "| 6 | 06_heel_slide_replay | 165 (165) |" in text
    assert "| - | tight_replay | 165 |" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t6.csv", "t6.md"]


def test_command_csv_only_and_the_exercise_number_from_the_reference(replays, tmp_path,
                                                                     capsys):
    done, _ = replays
    # a folder without a number, whose reference file name carries one
    folder = tmp_path / "mine"
    shutil.copytree(done, folder)
    doc = json.loads((folder / "scores.json").read_text())
    doc["inputs"]["reference"]["file"] = "01_straight_leg_raise_ref.csv"
    (folder / "scores.json").write_text(json.dumps(doc))
    # gonioflow run's layout: DIR/replay, the number in DIR's name
    run_dir = tmp_path / "03_assisted_knee_extension" / "replay"
    shutil.copytree(done, run_dir)
    out = tmp_path / "t.csv"
    code, text, err = run(["table6", str(folder), str(run_dir), "-o", str(out)], capsys)
    assert code == 0, err
    frame = pd.read_csv(out)
    assert list(frame["exercise"]) == [1, 3] and list(frame["label"]) == ["mine", "replay"]
    assert list(frame["paper_backrest_deg"]) == [180.0, 90.0]
    assert not out.with_suffix(".md").exists()
    # without -o: only printed
    code, text, _ = run(["table6", str(done)], capsys)
    assert code == 0 and text.count("\n| ") == 2 and "written to" not in text


def test_command_refuses_a_table6_exercise_replayed_with_friction_compensation(tmp_path,
                                                                              capsys):
    ref = heel_slide_reference_csv(tmp_path)
    folder = tmp_path / "06_heel_slide_replay"
    with pytest.raises(SystemExit) as exc:
        main(["replay", str(ref), "-o", str(folder), "--friction-compensation"])
    assert exc.value.code == 0
    _one_line_refusal(["table6", str(folder)], capsys, "scores.json: was replayed with "
                      "friction compensation: Table 6 is the paper's experiment")


def _one_line_refusal(argv, capsys, *expected: str):
    code, out, err = run(argv, capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: "), err
    for piece in expected:
        assert piece in err, err
    return err


def test_command_refusals(replays, tmp_path, capsys):
    done, _ = replays
    out = tmp_path / "out" / "t.csv"
    _one_line_refusal(["table6", str(tmp_path / "nope"), "-o", str(out)], capsys,
                      f"error: {tmp_path / 'nope'}: no such folder")
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_refusal(["table6", str(done), str(empty), "-o", str(out)], capsys,
                      f"error: {empty / 'scores.json'}: no such file: not a replay folder")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _one_line_refusal(["table6", str(a_file)], capsys, "is not a folder")

    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "scores.json").write_text('{"completed": true,\n  "joints": }')
    _one_line_refusal(["table6", str(broken), "-o", str(out)], capsys,
                      f"error: {broken / 'scores.json'}: is not JSON (", ", line 2")
    (broken / "scores.json").write_bytes(b"\xff\xfd")  # not UTF-8 (\xff\xfe: UTF-16)
    _one_line_refusal(["table6", str(broken)], capsys, "is not UTF-8 text")

    good = json.loads((done / "scores.json").read_text())
    cases = [
        (lambda d: d["joints"]["knee"].pop("torque_max_nm"),
         "joints.knee.torque_max_nm must be a finite number, got None, "
         "key joints.knee.torque_max_nm"),
        (lambda d: d.pop("completed"), "has no completed (true or false), key completed"),
        (lambda d: d.update(device="fivebar"),
         "is a replay on the five-bar knee device: Table 6 puts the Nukawa robot's replays "
         "beside the paper's (replay without --device fivebar), key device"),
        (lambda d: d["inputs"]["reference"].update(backrest_deg=None),
         "inputs.reference.backrest_deg must be a number in 0..180 deg, not None"),
        (lambda d: d.pop("inputs"), "has no inputs.reference"),
        (lambda d: d.update(inputs=True), "has no inputs.reference"),  # (was an internal error)
    ]
    for i, (edit, message) in enumerate(cases):
        folder = tmp_path / f"bad{i}"
        folder.mkdir()
        doc = copy.deepcopy(good)
        edit(doc)
        (folder / "scores.json").write_text(json.dumps(doc))
        _one_line_refusal(["table6", str(folder), "-o", str(out)], capsys,
                          f"error: {folder / 'scores.json'}: {message}")

    # names that disagree on the exercise
    folder = tmp_path / "01_replay"
    folder.mkdir()
    doc = copy.deepcopy(good)
    doc["inputs"]["reference"]["file"] = "06_heel_slide_ref.csv"
    (folder / "scores.json").write_text(json.dumps(doc))
    _one_line_refusal(["table6", str(folder), "-o", str(out)], capsys,
                      "which Table 6 exercise is it? the folder name 01_replay says 1, "
                      "the reference 06_heel_slide_ref.csv says 6")

    _one_line_refusal(["table6", str(done), "-o", str(tmp_path / "t.txt")], capsys,
                      "the output must end in .csv or .md")
    (tmp_path / "d.csv").mkdir()
    _one_line_refusal(["table6", str(done), "-o", str(tmp_path / "d.csv")], capsys,
                      "is a directory")
    _one_line_refusal(["table6"], capsys, "error: gonioflow table6: Missing argument")
    assert not (tmp_path / "out").exists()
    assert not (tmp_path / "t.txt").exists()


def test_command_reads_inputs_of_the_wrong_type_as_unknown(replays, tmp_path, capsys):
    """Found by probing the fuzz harness's finding further: inputs.controller = true was an
    internal error (AttributeError). A controller or plant of the wrong type says nothing."""
    done, _ = replays
    good = json.loads((done / "scores.json").read_text())
    for key, value in (("controller", True), ("plant", [1])):
        folder = tmp_path / key / "06_heel_slide_replay"
        folder.mkdir(parents=True)
        doc = copy.deepcopy(good)
        doc["inputs"][key] = value
        (folder / "scores.json").write_text(json.dumps(doc))
        out = tmp_path / key / "t.csv"
        code, _, err = run(["table6", str(folder), "-o", str(out)], capsys)
        assert code == 0, err
        assert len(pd.read_csv(out)) == 1


def test_command_help(capsys):
    code, text, _ = run(["table6", "--help"], capsys)
    assert code == 0 and "Table 6" in text and "STOPPED" in text
    code, text, _ = run(["--help"], capsys)
    assert "table6" in text


def test_the_output_never_replaces_a_file_that_is_not_a_table(tmp_path, capsys):
    from gonioflow.cli import main

    victim = tmp_path / "victim_ref.csv"
    victim.write_text("time_s,q1_rad\n0,0\n")
    with pytest.raises(SystemExit) as exc:
        main(["table6", str(tmp_path), "-o", str(victim)])
    assert exc.value.code == 2
    assert "is not a Table 6 table" in capsys.readouterr().err
    assert victim.read_text() == "time_s,q1_rad\n0,0\n"
    side = tmp_path / "t.csv"                       # -o t.md would write t.csv beside it
    side.write_text("mine\n")
    with pytest.raises(SystemExit) as exc:
        main(["table6", str(tmp_path), "-o", str(tmp_path / "t.md")])
    assert exc.value.code == 2 and side.read_text() == "mine\n"
