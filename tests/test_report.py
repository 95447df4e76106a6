"""The replay report, the repetitions and the demo index, against independent figures.

The bundled session's synth truth (true repetition boundaries and angles), the trace's own
columns (tracking errors by hand), the posture mapping's formulas written out here, Table 4.
"""

from __future__ import annotations

import io
import json
import re
import shutil
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from gonioflow.cli import main
from gonioflow.demo_index import IndexExercise, IndexReplay, demo_index_html
from gonioflow.replay.report import clinical_rom_deg, leg_png, overlay_figure, report_html

SESSION = Path(__file__).resolve().parents[1] / "data" / "session"
EXERCISES = sorted(p.name[:-len("_truth.json")] for p in SESSION.glob("0*_truth.json"))
STEM = "06_heel_slide"  # reclined: backrest 165 deg
BACKREST = 165.0


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "cal.json"
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(SESSION / "calibration.txt"), "--protocol",
              str(SESSION / "calibration_protocol.toml"), "-o", str(out)])
    assert exc.value.code == 0
    return out


@pytest.fixture(scope="module")
def replayed(cal, tmp_path_factory):
    """angles --repetitions, reference and replay of the heel slide, as a user runs them."""
    root = tmp_path_factory.mktemp("heel")
    angles, ref = root / f"{STEM}_angles.csv", root / f"{STEM}_ref.csv"
    for argv in (["angles", str(SESSION / f"{STEM}.txt"), "--calibration", str(cal), "-o",
                  str(angles), "--repetitions"],
                 ["reference", str(angles), "--posture", "reclined", "-o", str(ref)],
                 ["replay", str(ref), "-o", str(root / "replay"), "--friction-compensation"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0, argv
    return root


def _truth(stem):
    return (json.loads((SESSION / f"{stem}_truth.json").read_text())["repetitions"],
            pd.read_csv(SESSION / f"{stem}_truth.csv"))


@pytest.mark.parametrize("stem", EXERCISES)
def test_angles_repetitions_file_matches_the_synth_truth(stem, cal, tmp_path, capsys):
    out = tmp_path / f"{stem}_angles.csv"
    code, text, err = run(["angles", str(SESSION / f"{stem}.txt"), "--calibration", str(cal),
                           "-o", str(out), "--repetitions"], capsys)
    assert code == 0, err
    reps = pd.read_csv(tmp_path / f"{stem}_angles.reps.csv")
    assert f"2 repetition(s) written to {tmp_path / f'{stem}_angles.reps.csv'}" in text
    true_reps, true_angles = _truth(stem)
    assert len(reps) == len(true_reps) == 2
    assert list(reps["repetition"]) == [1, 2]
    for (_, row), true in zip(reps.iterrows(), true_reps, strict=True):
        assert row["start_s"] == pytest.approx(true["start_s"], abs=0.2)
        assert row["end_s"] == pytest.approx(true["end_s"], abs=0.2)
        assert row["duration_s"] == pytest.approx(row["end_s"] - row["start_s"], abs=1e-5)
        inside = true_angles["time_s"].between(true["start_s"], true["end_s"])
        for column in ("hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg"):
            true_range = float(np.ptp(true_angles.loc[inside, column]))
            if true_range > 5.0:
                got = row[f"{column.removesuffix('_deg')}_range_deg"]
                assert got == pytest.approx(true_range, abs=1.5)


def test_repetitions_need_the_angles_file(cal, tmp_path, capsys):
    code, _, err = run(["angles", str(SESSION / f"{STEM}.txt"), "--calibration", str(cal),
                        "--plot", str(tmp_path / "a.png"), "--repetitions"], capsys)
    assert code == 2 and err.strip().splitlines() == [
        "error: --repetitions: needs -o ANGLES.csv (the repetitions go beside it, in "
        "ANGLES.reps.csv)"]
    assert not any(tmp_path.iterdir())


def _clinical(trace, which):
    """Hip flexion, knee flexion, ankle dorsiflexion (deg) of the trace, the mapping by hand."""
    q = np.degrees(trace[[f"q{k}{which}_rad" for k in (1, 2, 3)]].to_numpy())
    return np.stack([q[:, 0] + (180.0 - BACKREST), -q[:, 1], q[:, 2] - 90.0], axis=1)


def test_scores_carry_the_repetitions_with_tracking_from_the_trace(replayed):
    out = replayed / "replay"
    scores = json.loads((out / "scores.json").read_text())
    side = json.loads((replayed / f"{STEM}_ref.json").read_text())
    reps = scores["repetitions"]
    assert reps["source"] == "demonstration" and reps["file"] == f"{STEM}_angles.csv"
    assert reps["clock"] == "replay" and len(reps["rows"]) == 2
    follow0 = side["phases_s"]["follow"][0]
    assert follow0 > 0.5  # the heel slide starts with an approach move
    true_reps, _ = _truth(STEM)
    trace = pd.read_csv(out / "trace.csv")
    t = trace["time_s"].to_numpy()
    err = _clinical(trace, "_d") - _clinical(trace, "")
    for row, true in zip(reps["rows"], true_reps, strict=True):
        # the demonstration on the replay's clock: the truth shifted by the approach
        assert row["start_s"] == pytest.approx(true["start_s"] + follow0, abs=0.2)
        assert row["end_s"] == pytest.approx(true["end_s"] + follow0, abs=0.2)
        inside = (t >= row["start_s"]) & (t <= row["end_s"])
        for k, joint in enumerate(("hip_flexion", "knee_flexion", "ankle_dorsiflexion")):
            e = err[inside, k]
            assert row[f"{joint}_rms_error_deg"] == pytest.approx(np.sqrt(np.mean(e ** 2)),
                                                                  rel=1e-9, abs=1e-12)
            assert row[f"{joint}_max_abs_error_deg"] == pytest.approx(np.max(np.abs(e)),
                                                                      rel=1e-9, abs=1e-12)
        assert row["knee_flexion_rms_error_deg"] < 1.0


def test_the_demonstration_is_drawn_on_the_replays_clock(replayed):
    """The Angles CSV shifted by the sidecar's offset lies on the reference it was built from."""
    from gonioflow.cli.outputs import read_demonstration

    demo, note, _ = read_demonstration(replayed / f"{STEM}_ref.csv")
    assert note is None and demo.source == f"{STEM}_angles.csv"
    angles = pd.read_csv(replayed / f"{STEM}_angles.csv")
    assert demo.angles_deg == pytest.approx(
        angles[["hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg"]].to_numpy())
    trace = pd.read_csv(replayed / "replay" / "trace.csv")
    desired = _clinical(trace, "_d")
    t = trace["time_s"].to_numpy()
    for k in range(3):
        on_ref = np.interp(demo.time_s, t, desired[:, k])
        # the reference follows the demonstration to well under a degree (its sidecar's
        # deviation); an offset of one sample would show several degrees on the knee
        assert np.max(np.abs(on_ref - demo.angles_deg[:, k])) < 1.0
    knee = np.interp(demo.time_s + 0.1, t, desired[:, 1])
    assert np.max(np.abs(knee - demo.angles_deg[:, 1])) > 2.0  # the check can fail


def test_report_reads_top_to_bottom(replayed):
    out = replayed / "replay"
    page = (out / "report.html").read_text()
    scores = json.loads((out / "scores.json").read_text())
    body = page[page.index("<body>") + len("<body>"):].lstrip()
    word, css = {"safe": ("SAFE", "safe"), "not_safe": ("NOT SAFE", "unsafe")}[
        scores["verdict"]["status"]]
    assert body.startswith(f'<div class="banner {css}" id="verdict"><p>{word}: ')
    order = [page.index(s) for s in ('id="verdict"', "<h1>", 'alt="overlay"',
                                     "<h2>Repetitions</h2>", "<h2>Details</h2>")]
    assert order == sorted(order)
    details = page[page.index("<h2>Details</h2>"):]
    assert "Normalized ISE (deg²)" in details and "<summary>Scores per joint</summary>" in details
    p99_us = scores["controller_time"]["p99_s"] * 1e6
    assert f"<td>Controller time per tick, p99 (µs)</td><td>{p99_us:.4g}</td>" in details
    assert "Kp (1/s²)" in details and "SHA-256" in details
    # the plant model's constants in words and units, not the keys' pieces ('G m s2')
    assert "<td>Model › Kfr (N m s/rad)</td>" in details and "<td>Model › g (m/s²)</td>" in details
    assert "nms per" not in details and "G m s2" not in details and "Rom " not in details
    assert 'alt="angles"' in details  # the robot joint angles stay, folded
    for href in re.findall(r'<a href="([^"]+)"', page):
        assert (out / href).is_file(), href
    assert f'href="../{STEM}_angles.csv"' in page and f'href="../{STEM}_ref.csv"' in page
    assert "recorded demonstration (06_heel_slide_angles.csv, put on the replay" in page


def test_repetition_cells_are_labelled_with_their_joint_and_quantity(replayed):
    """Each repetition value sits under its joint's group heading, and its card label (a
    phone's view) names the joint and the quantity with its unit."""
    from gonioflow.pages import fmt

    out = replayed / "replay"
    page = (out / "report.html").read_text()
    rows = json.loads((out / "scores.json").read_text())["repetitions"]["rows"]
    table = page[page.index("<h2>Repetitions</h2>"):page.index("<h2>The leg</h2>")]
    assert table.count("<th colspan=\"4\">") == 3
    for key, label in (("knee_flexion_rms_error_deg", "Knee flexion RMS error (deg)"),
                       ("hip_flexion_range_deg", "Hip flexion range (deg)"),
                       ("ankle_dorsiflexion_peak_velocity_dps",
                        "Ankle dorsiflexion peak speed (deg/s)"),
                       ("duration_s", "Duration (s)")):
        cells = re.findall(rf'<td data-label="{re.escape(label)}">([^<]*)</td>', table)
        assert cells == [fmt(row[key]) for row in rows], key


def test_a_table_refuses_groups_that_do_not_cover_its_columns():
    from gonioflow.pages import table

    for groups in ([("a", 2)], [("a", 1), ("b", 2), ("c", 1)], [("a", 0), ("b", 3)],
                   [("", 2)]):
        with pytest.raises(ValueError, match="the table has 3"):
            table(["x", "y", "z"], [[1, 2, 3]], groups=groups)
    # no heading over any column: one heading row, not an empty second one
    plain = table(["x", "y"], [[1, 2]], groups=[("", 1), ("", 1)], labels=True)
    assert plain == table(["x", "y"], [[1, 2]], labels=True) and "<tr></tr>" not in plain
    # a heading None reads "-" in the heading and in the card label alike
    assert '<th>-</th>' in table([None], [[1]]) and 'data-label="-"' in table(
        [None], [[1]], labels=True)


def test_a_leg_of_no_length_is_still_drawn():
    m, r = _result()
    with pytest.warns(UserWarning, match="singular"):  # matplotlib widens the empty limits
        png = leg_png(r, (0.0, 0.0, 0.0))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_the_demonstration_the_caption_says_so(replayed, tmp_path, capsys):
    for name in (f"{STEM}_ref.csv", f"{STEM}_ref.json"):
        shutil.copy(replayed / name, tmp_path / name)
    code, _, err = run(["replay", str(tmp_path / f"{STEM}_ref.csv"), "-o", str(tmp_path / "r"),
                        "--friction-compensation"], capsys)
    assert code == 0, err
    page = (tmp_path / "r" / "report.html").read_text()
    assert ("no recorded demonstration (06_heel_slide_angles.csv was not found beside the "
            "reference)") in page
    reps = json.loads((tmp_path / "r" / "scores.json").read_text())["repetitions"]
    assert reps["source"] == "reference" and len(reps["rows"]) == 2
    # an edited Angles CSV is not the demonstration
    text = (replayed / f"{STEM}_angles.csv").read_text()
    (tmp_path / f"{STEM}_angles.csv").write_text(text.replace("\n", "\n", 1) + "\n")
    code, _, err = run(["replay", str(tmp_path / f"{STEM}_ref.csv"), "-o", str(tmp_path / "s"),
                        "--friction-compensation"], capsys)
    assert code == 0, err
    assert "(SHA-256 differs)" in (tmp_path / "s" / "report.html").read_text()


def test_clinical_range_of_motion_is_table4(replayed):
    from gonioflow.trajectories.rom import table4_limits

    scores = json.loads((replayed / "replay" / "scores.json").read_text())
    limits = table4_limits()
    got = clinical_rom_deg(scores, BACKREST)
    for j in ("hip", "knee", "ankle"):
        assert got[j] == pytest.approx((limits.min_deg[j], limits.max_deg[j]), abs=1e-9)


SCORES = {"completed": True, "stop": None, "ticks": 2, "duration_s": 0.02, "ts_s": 0.02,
          "joints": {j: {"lag_s": None} for j in ("hip", "knee", "ankle")},
          "controller_time": {"mean_s": 1e-5}}
VERDICT = {"status": "not_safe", "safe": False, "summary": "the knee lags <its> reference",
           "violations": [{"kind": "tracking", "joint": "knee", "start_s": 3.0, "end_s": 3.5,
                           "worst": 12.04, "limit": 10.0, "unit": "deg"},
                          {"kind": "deadline", "joint": None, "start_s": 4.0, "end_s": 4.0,
                           "worst": 0.03, "limit": 0.02, "unit": "s"}],
           "advice": ["raise Kp or slow the exercise (--speed 0.5)"], "diagnosis": ["x"]}


def test_the_banner_renders_the_verdict_schema():
    page = report_html(SCORES | {"verdict": VERDICT}, {})
    banner = page[page.index('<div class="banner'):page.index("</div>")]
    assert banner.startswith('<div class="banner unsafe" id="verdict"><p>NOT SAFE: the knee '
                             "lags &lt;its&gt; reference</p>")
    assert ("<li>knee tracking error: worst 12.04 deg against the limit 10 deg, "
            "t = 3.00-3.50 s</li>") in banner
    assert "<li>controller deadline: worst 0.03 s against the limit 0.02 s, t = 4.00 s</li>" \
        in banner
    assert "What to do:</p><ul><li>raise Kp or slow the exercise (--speed 0.5)</li>" in banner


def test_the_banner_falls_back_on_stop_and_completed():
    stop = {"reason": "rom", "joint": "ankle", "time_s": 1.25, "value": 14.0, "limit": 12.0,
            "unit": "deg", "message": "ankle left its range"}
    page = report_html(SCORES | {"completed": False, "stop": stop}, {})
    assert '<div class="banner stop" id="verdict"><p>STOPPED: stopped by the safety ' \
           "supervisor: ankle left its range</p>" in page
    assert "<li>ankle range of motion: worst 14 deg against the limit 12 deg, t = 1.25 s</li>" \
        in page
    assert '<div class="banner ok" id="verdict"><p>COMPLETED' in report_html(SCORES, {})


def test_the_index_shows_each_verdict_and_a_summary():
    bad = IndexReplay("replay (paper's law)", "a_replay/report.html",
                      SCORES | {"verdict": VERDICT}, "a_replay/thumbnail.png")
    good = IndexReplay("replay", "b_replay/report.html",
                       SCORES | {"verdict": {"status": "safe", "safe": True, "summary": "ok"}})
    html = demo_index_html([IndexExercise("a", {"replay": ("written", "")}, {}, [bad, good]),
                            IndexExercise("b", {"reference": ("refused", "ankle; hint")})])
    body = html[html.index("<body>") + len("<body>"):].lstrip()
    assert body.startswith('<div class="banner unsafe" id="verdict"><p>2 exercises: 1 replayed '
                           "(2 replays: 1 safe, 1 not safe or stopped); 1 refused before a "
                           "replay</p>")
    assert "<li>b: the reference was refused (ankle)</li>" in body
    assert '<span class="status unsafe">NOT SAFE</span>' in body
    assert '<span class="status safe">SAFE</span>' in body
    assert '<img src="a_replay/thumbnail.png"' in body


def _result():
    from gonioflow.replay import SimPlant, replay
    from gonioflow.sim import ComputedTorqueController, NukawaModel

    m = NukawaModel.table1()
    t = np.arange(151) * 0.02
    q = np.stack([np.radians(30 * np.sin(t)), np.radians(-40 * np.sin(t) ** 2) + 0 * t,
                  0 * t + np.pi / 2], 1)
    dq = np.gradient(q, 0.02, axis=0)
    return m, replay(t, q, dq, np.gradient(dq, 0.02, axis=0), plant=SimPlant(m),
                     controller=ComputedTorqueController(m))


def test_overlay_titles_by_file_name_and_legend_off_the_data():
    from gonioflow.plotting import pyplot

    _, r = _result()
    fig = overlay_figure(r, backrest_deg=180.0, name="/very/long/absolute/path/to/x_ref.csv",
                         rom_deg={"hip": (-22.0, 122.0), "knee": (-1.0, 134.0),
                                  "ankle": (-54.0, 12.0)})
    try:
        fig.canvas.draw()
        assert fig.get_suptitle() == "x_ref.csv: clinical angles and motor torques"
        titles = [ax.get_title() for ax in fig.axes]
        assert titles[0].startswith("hip flexion (deg)") and "ROM -22..122 deg" in titles[0]
        assert [ax.get_legend() for ax in fig.axes] == [None] * 6
        (legend,) = fig.legends
        box = legend.get_window_extent()
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent()), ax.get_title()
    finally:
        pyplot().close(fig)


def test_the_leg_drawing_is_large():
    m, r = _result()
    png = leg_png(r, m.lengths_m)
    width, height = struct.unpack(">II", png[16:24])
    # six instants, three a row: each panel at least 300 px wide, 250 px high
    assert width / 3 >= 300 and height / 2 >= 250


def _leg_pose(r, q_deg):
    """The replay ``r`` with every tick, desired and actual, at the robot angles ``q_deg``."""
    from dataclasses import replace

    q = np.tile(np.radians(q_deg), (len(r.time_s), 1))
    return replace(r, q=q, q_ref=q)


def _spine_lines(dark: np.ndarray, min_run: int) -> list[int]:
    """Rows of ``dark`` (a boolean image) holding a dark run of ``min_run`` pixels or more,
    consecutive rows merged (a spine drawn over two rows is one line)."""
    padded = np.pad(dark, ((0, 0), (1, 1))).astype(np.int8)
    runs = []
    for row in padded:
        edges = np.flatnonzero(np.diff(row))
        runs.append(int(np.max(edges[1::2] - edges[::2], initial=0)))
    rows = np.flatnonzero(np.array(runs) >= min_run)
    return [int(g[0]) for g in np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1) if len(g)]


def test_the_leg_panels_are_as_tall_as_the_leg_at_equal_scales():
    """A flat leg (a heel slide's) gets flat panels, not bands of white; an upright one tall
    panels; at the same width. Each panel's frame, measured in the picture, is as high over
    its width as the leg's extent (plus the 5 % margin): equal scales."""
    import matplotlib.image

    m, r = _result()
    l1, l2, l3 = m.lengths_m
    pad = 0.05 * (l1 + l2 + l3)
    poses = {  # robot angles (deg), and the leg's extent x by y (m) from its geometry
        "flat": ([0.0, 0.0, 90.0], (l1 + l2, l3)),          # thigh, shank along x, foot up
        "upright": ([90.0, -90.0, 90.0], (l2, l1 + l3)),    # thigh up, shank along x, foot up
    }
    sizes = {}
    for name, (q_deg, (ex, ey)) in poses.items():
        png = leg_png(_leg_pose(r, q_deg), m.lengths_m)
        sizes[name] = struct.unpack(">II", png[16:24])
        rgb = matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]
        dark = np.all(rgb < 0.3, axis=2)
        rows = _spine_lines(dark, 200)         # top and bottom frame lines, two rows of panels
        cols = _spine_lines(dark.T, 100)       # left and right frame lines, three panels
        assert len(rows) == 4 and len(cols) == 6, (name, rows, cols)
        box_h = [rows[1] - rows[0], rows[3] - rows[2]]
        box_w = [cols[1] - cols[0], cols[3] - cols[2], cols[5] - cols[4]]
        aspect = (ey + 2 * pad) / (ex + 2 * pad)
        for h in box_h:
            for w in box_w:
                assert h / w == pytest.approx(aspect, rel=0.03), name
            assert h >= 100  # the flat leg: about 1.2 in at 90 dpi, readable
        # no bands of white: at most 1 in between the rows' frames, and the frames take all
        # of the height but the title, the legend and that gap (2.5 in at 90 dpi)
        assert rows[2] - rows[1] <= 90, (name, rows)
        assert sizes[name][1] - sum(box_h) <= 2.5 * 90, (name, sizes[name], box_h)
    assert sizes["flat"][0] == sizes["upright"][0] >= 900
    assert sizes["flat"][1] < 0.7 * sizes["upright"][1]


def test_detail_plots_drawn_on_one_figure_equal_each_drawn_alone():
    """plot_pngs draws its plots one after the other on one figure: no artist of the plot
    before (lines, saturation lines, the stop's line, the legend) is left in the next one."""
    from dataclasses import replace

    from gonioflow.replay import SafetyStop
    from gonioflow.replay.report import DETAIL_PLOTS, _example_replay, plot_pngs

    r = _example_replay(60)
    stopped = replace(r, stop=SafetyStop("tracking", 40, 0.8, "knee", 12.0, 10.0, "deg"))
    together = plot_pngs(stopped, name="x_ref.csv")  # the stop's line in every plot
    for key in DETAIL_PLOTS:
        alone = plot_pngs(stopped, name="x_ref.csv", plots=[key])
        assert list(alone) == [key] and alone[key] == together[key], key
    # a different figure for the stopped replay (its line and title), not the same bytes
    assert plot_pngs(stopped, plots=["angles"])["angles"] != plot_pngs(r, plots=["angles"])[
        "angles"]
    with pytest.raises(ValueError, match="unknown plot"):
        plot_pngs(r, plots=["speed"])


def test_plots_on_reused_figures_equal_plots_on_new_ones(monkeypatch):
    """overlay, leg, thumbnail and detail plots are drawn on figures made once per process
    (plotting.panels): what was drawn before on them (another replay, a stop, violations, the
    range of motion, fewer instants) leaves nothing in the next picture."""
    from dataclasses import replace

    from gonioflow import plotting
    from gonioflow.replay import SafetyStop
    from gonioflow.replay.report import overlay_png, plot_pngs, thumbnail_png

    m, r = _result()
    other = replace(r, stop=SafetyStop("tracking", 40, 0.8, "knee", 12.0, 10.0, "deg"))
    rom = {"hip": (-22.0, 122.0), "knee": (-1.0, 134.0), "ankle": (-54.0, 12.0)}
    violation = [{"kind": "rom", "joint": "knee", "start_s": 0.5, "end_s": 1.0}]
    fresh_overlay = plotting.png_bytes(overlay_figure(r, backrest_deg=180.0, name="a_ref.csv"),
                                       dpi=90)
    monkeypatch.setattr(plotting, "_REUSED", {})  # the first of each below on a new figure
    first = {"leg": leg_png(r, m.lengths_m), "thumbnail": thumbnail_png(r, backrest_deg=180.0),
             "angles": plot_pngs(r, plots=["angles"])["angles"],
             "overlay": overlay_png(r, backrest_deg=180.0, name="a_ref.csv")}
    assert first["overlay"] == fresh_overlay  # reused (not pyplot's) = pyplot's new figure
    # other pictures on the same figures
    overlay_png(other, backrest_deg=None, rom_deg=rom, violations=violation, name="b_ref.csv")
    leg_png(other, m.lengths_m, instants=4, name="b_ref.csv")  # 2 x 2 panels: another figure
    leg_png(other, m.lengths_m, instants=5, name="b_ref.csv")  # 2 x 3, one panel hidden
    leg_png(_leg_pose(r, [0.0, 0.0, 90.0]), m.lengths_m)  # a flat leg: the figure resized
    thumbnail_png(other, backrest_deg=None, joint="ankle")
    plot_pngs(other, plots=["torque"])
    again = {"leg": leg_png(r, m.lengths_m), "thumbnail": thumbnail_png(r, backrest_deg=180.0),
             "angles": plot_pngs(r, plots=["angles"])["angles"],
             "overlay": overlay_png(r, backrest_deg=180.0, name="a_ref.csv")}
    for key, png in first.items():
        assert again[key] == png, key
    assert overlay_png(other, backrest_deg=180.0, name="a_ref.csv") != first["overlay"]
    # once saved, a reused figure keeps none of the replay's data
    assert all(not ax.lines and not ax.collections and not ax.patches
               for fig, _ in plotting._REUSED.values() for ax in fig.axes)
