"""`gonioflow demo` on the bundled session: it runs, and its angles match the bundled truth."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gonioflow.cli import main
from gonioflow.cli.files import bundled_session_dir


@pytest.fixture(scope="module")
def demo(demo_run):
    """The demo, run once for the session (conftest): its folder, exit code and printed output."""
    return demo_run


def test_demo_writes_calibration_and_angles_that_match_the_truth(demo):
    out, code, text = demo
    assert code == 0
    assert f"demo output in {out.resolve()}" in text
    session = bundled_session_dir()
    truth_cal = json.loads((session / "calibration_truth.json").read_text())
    cal = json.loads((out / "calibration.json").read_text())
    for joint, t in truth_cal["joints"].items():
        assert cal["joints"][joint]["gain_counts_per_deg"] == pytest.approx(
            t["gain_counts_per_deg"], rel=0.005)
    exercises = sorted(session.glob("0*_truth.csv"))
    assert len(exercises) == 6
    for truth_path in exercises:
        stem = truth_path.name.removesuffix("_truth.csv")
        angles = pd.read_csv(out / f"{stem}_angles.csv")
        truth = pd.read_csv(truth_path)
        t = angles["time_s"].to_numpy()
        keep = (t > 0.5) & (t < t[-1] - 0.5)
        for col in ("hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg"):
            err = angles[col].to_numpy()[keep] - np.interp(t[keep], truth["time_s"], truth[col])
            assert np.max(np.abs(err)) < 1.5, (stem, col)
        assert (out / f"{stem}_angles.png").read_bytes()[:4] == b"\x89PNG"


def test_demo_references_and_refusals(demo):
    out, _, text = demo
    # exercises 4 and 5 take the ankle to 40 deg of dorsiflexion: refused under the default
    # policy, then built with --on-rom-violation warn for Table 6, the excess in the sidecar
    assert text.count("reference refused: 2 range-of-motion violation(s)") == 2
    assert text.count("built with --on-rom-violation warn for Table 6") == 2
    for stem in ("04_resisted_quadriceps_extension", "05_resisted_hamstring_flexion"):
        side = json.loads((out / f"{stem}_ref.json").read_text())
        assert side["rom"]["policy"] == "warn" and len(side["rom"]["violations"]) == 2
    for stem in ("01_straight_leg_raise", "03_assisted_knee_extension", "06_heel_slide"):
        side = json.loads((out / f"{stem}_ref.json").read_text())
        assert side["verification"]["ok"] and side["rom"]["violations"] == []
        assert (out / f"{stem}_fivebar.csv").is_file()
    assert "five-bar refused" in text  # the leg press is out of the device's reach


STEMS = ("01_straight_leg_raise", "02_unilateral_leg_press", "03_assisted_knee_extension",
         "04_resisted_quadriceps_extension", "05_resisted_hamstring_flexion", "06_heel_slide")


def test_demo_replays_both_ways_and_shows_both_verdicts(demo):
    import re

    out, code, text = demo
    assert code == 0
    index = out / "index.html"
    assert f"index of the reports: {index.resolve()}" in text
    html = index.read_text()
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    links = set(re.findall(r'href="([^"]+/report\.html)"', html))
    written = {p.relative_to(out).as_posix() for p in out.glob("*_replay*/report.html")}
    assert links == written and len(written) == 12  # six exercises, two ways each
    assert "replay: the paper&#x27;s law" in html or "replay: the paper's law" in html
    assert "replay: --friction-compensation" in html
    for stem in STEMS:
        paper = json.loads((out / f"{stem}_replay" / "scores.json").read_text())
        fc = json.loads((out / f"{stem}_replay_fc" / "scores.json").read_text())
        assert paper["inputs"]["controller"]["friction_compensation"] is False
        assert fc["inputs"]["controller"]["friction_compensation"] is True
        for s in (paper, fc):  # the whole reference, with a verdict
            assert s["completed"] and s["ticks"] == s["reference_ticks"]
            assert s["verdict"]["status"] in ("safe", "not_safe")
        # the index row shows both verdicts, in this order
        row = re.search(rf"<strong>{stem}</strong>(.*?)</tr>", html, flags=re.S).group(1)
        shown = re.findall(r'<span class="status [a-z]+">(SAFE|NOT SAFE)</span>', row)
        word = {"safe": "SAFE", "not_safe": "NOT SAFE"}
        assert shown == [word[paper["verdict"]["status"]], word[fc["verdict"]["status"]]]
        stages = re.search(r'<span class="paper">([^<]*)</span>', row).group(1)
        assert f"replay {paper['verdict']['status'].replace('_', ' ')}" in stages
        assert "_" not in stages  # words, not the statuses' keys
    # the paper's law trails the heel slide (lag, friction named); compensation tracks it
    heel = json.loads((out / "06_heel_slide_replay" / "scores.json").read_text())["verdict"]
    assert heel["diagnosis"][0]["kind"] == "lag" and "--friction-compensation" in heel["advice"][0]
    assert json.loads((out / "06_heel_slide_replay_fc" / "scores.json").read_text())[
        "verdict"]["safe"]
    # exercises 4 and 5: their ankle past the range of motion, flagged, with either law
    for stem in STEMS[3:5]:
        for way in ("replay", "replay_fc"):
            v = json.loads((out / f"{stem}_{way}" / "scores.json").read_text())["verdict"]
            rom = [d for d in v["diagnosis"] if d["kind"] == "rom"]
            assert rom and rom[0]["joint"] == "ankle" and rom[0]["reference_beyond"]


def test_demo_writes_table6_of_the_papers_order_and_puts_it_in_the_index(demo):
    from gonioflow.joints import JOINTS
    from gonioflow.replay.table6 import paper_row

    out, _, text = demo
    table = pd.read_csv(out / "table6.csv")
    assert list(table["exercise"]) == [1, 2, 3, 4, 5, 6]
    assert table["completed"].all() and table["as_in_paper"].all()
    assert not table["friction_compensation"].any()      # the paper's law, never compensated
    for i in (3, 4):  # the excess flagged in the row's verdict, not dropped
        assert table["verdict"][i] == "not_safe" and "rom (ankle)" in table["status"][i]
    # of the paper's order: ours over the paper's (Table 6 as typed in replay.table6, checked
    # against the seed text in test_table6), from each replay's own scores.json
    ise, peak = [], []
    for i, stem in enumerate(STEMS):
        scores = json.loads((out / f"{stem}_replay" / "scores.json").read_text())
        for j, joint in enumerate(JOINTS):
            r_ise = scores["joints"][joint]["normalized_ise_deg2"] / paper_row(i + 1)[
                "normalized_ise_deg2"][j]
            r_peak = scores["joints"][joint]["torque_max_nm"] / paper_row(i + 1)[
                "torque_max_nm"][j]
            assert table[f"normalized_ise_{joint}_ratio"][i] == pytest.approx(r_ise)
            assert table[f"torque_max_{joint}_ratio"][i] == pytest.approx(r_peak)
            ise.append(r_ise)
            peak.append(r_peak)
    ise, peak = np.array(ise), np.array(peak)
    # docs/replay.md names the cells outside: none for the ISE (the straight leg raise's hip
    # is closest, 0.10), the leg press's ankle for the maximum torque (2.6)
    assert np.count_nonzero((ise >= 0.1) & (ise <= 10)) >= 16, ise.round(2)
    assert np.count_nonzero((peak >= 0.5) & (peak <= 2)) >= 16, peak.round(2)
    md = (out / "table6.md").read_text()
    assert md.count("\n| ") == 1 + 6 and "| 6 | 06_heel_slide_replay | 165 (165) |" in md
    assert "; x" in md  # the ratios in the cells
    html = (out / "index.html").read_text()
    assert html.index("<h2>Table 6") > html.index("</table>")  # below the stage table
    assert html.count('<table class="table6">') == 1 and 'class="not-replayed"' not in html
    assert "its control law (no friction compensation)" in html


def test_demo_takes_the_replay_options(tmp_path, capsys):
    # one shared option set: --help lists the subject, gains, supervision and stop options
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--help"])
    text = capsys.readouterr().out
    assert exc.value.code == 0
    for option in ("--subject-height-m", "--subject-mass-kg", "--sex", "--foot-link-m", "--kp",
                   "--td-s", "--model-mass-error", "--path-tolerance-deg", "--rom-margin-deg",
                   "--max-saturated-s", "--stop-on-violation"):
        assert option in text, option
    assert "--friction-compensation" in text  # named: the demo replays both ways
    with pytest.raises(SystemExit) as exc:
        main(["demo", "-o", str(tmp_path / "d"), "--kp", "-1"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: --kp") and not (tmp_path / "d").exists()


def test_demo_workers_option(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--help"])
    assert "--workers" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["demo", "-o", str(tmp_path / "d"), "--workers", "0"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "--workers" in err and not (tmp_path / "d").exists()


def test_demo_prints_each_exercise_together_in_the_exercises_order(demo):
    """The exercises run in worker processes (one per CPU); their lines come out in order."""
    out, code, text = demo
    stems = [line.split(":")[0] for line in text.splitlines()
             if line.startswith("0") and "rows at 50 Hz" in line]
    assert stems == [f"{p.stem}.txt" for p in sorted(bundled_session_dir().glob("0*.txt"))
                     if not p.stem.endswith("truth")] and len(stems) == 6
    # each exercise's lines are together: its reference and replays before the next one's
    lines = text.splitlines()
    starts = [next(i for i, line in enumerate(lines) if line.startswith(s)) for s in stems]
    for stem, k, end in zip(stems, starts, [*starts[1:], len(lines)], strict=True):
        block = "\n".join(lines[k:end])
        stem = stem.removesuffix(".txt")
        assert f"{stem}_ref.csv" in block and f"{stem}_replay_fc" in block, stem


def test_demo_reports_draw_the_recorded_demonstration(demo):
    """The demo writes its files as a set: each report still finds its reference's angles."""
    out = demo[0]
    for stem in ("01_straight_leg_raise", "06_heel_slide"):
        page = (out / f"{stem}_replay" / "report.html").read_text()
        assert f"the recorded demonstration ({stem}_angles.csv" in page, stem
        assert "no recorded demonstration" not in page
        assert "NOT SAFE: NOT safe" not in page and "SAFE: safe" not in page
