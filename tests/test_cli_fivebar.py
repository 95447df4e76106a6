"""`gonioflow fivebar`: the CSV, --check, --plot, and the one-line refusals that write nothing."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from gonioflow.angles_csv import format_angles_csv
from gonioflow.cli.files import load_geometry
from gonioflow.synth import exercise, synth_exercise
from gonioflow.trajectories import fivebar as fb

DEVICE = {"l1_m": 0.6119, "l2_m": 0.4679, "l3_m": 0.6119, "l4_m": 0.3419, "l5_m": 1.125,
          "x_m": 0.45, "mode_chain1": 1, "mode_chain2": -1}




def paper_angles(n=321, duration_s=32.0):
    """The paper's example motion as anatomical angles: knee straight, hip 0 -> 64 deg."""
    t = np.linspace(0.0, duration_s, n)
    return pd.DataFrame({"time_s": t, "hip_flexion_deg": 64.0 * t / duration_s,
                         "knee_flexion_deg": np.zeros(n), "ankle_dorsiflexion_deg": np.zeros(n)})


def sidecar_doc(backrest_deg: float, dt_s: float) -> dict:
    """A reference sidecar with what every reader asks of one: the period, the backrest and
    Table 4's range of motion at that backrest, in robot joint angles."""
    from gonioflow.trajectories.reference import robot_position_limits_rad
    from gonioflow.trajectories.rom import table4_limits

    lo, hi = robot_position_limits_rad(table4_limits(), backrest_deg=backrest_deg)
    return {"dt_s": dt_s, "backrest_deg": backrest_deg,
            "limits": {"position_rad": {f"q{k + 1}": [float(lo[k]), float(hi[k])]
                                        for k in range(3)}}}


def write_reference(path, angles: pd.DataFrame, backrest_deg=180.0, sidecar=True):
    """A Reference CSV (robot joint space, all its columns) and its sidecar, written by hand."""
    t = angles["time_s"].to_numpy()
    q1 = np.radians(angles["hip_flexion_deg"].to_numpy() - (180.0 - backrest_deg))
    q2 = -np.radians(angles["knee_flexion_deg"].to_numpy())
    q3 = np.radians(angles["ankle_dorsiflexion_deg"].to_numpy() + 90.0)
    frame = pd.DataFrame({"time_s": t, "q1_rad": q1, "q2_rad": q2, "q3_rad": q3})
    for k, q in enumerate((q1, q2, q3), start=1):
        frame[f"dq{k}_rad_s"] = np.gradient(q, t)
    for k in (1, 2, 3):
        frame[f"ddq{k}_rad_s2"] = np.gradient(frame[f"dq{k}_rad_s"].to_numpy(), t)
    path.write_text(frame.to_csv(index=False, float_format="%.12f"))
    if sidecar:
        path.with_suffix(".json").write_text(json.dumps(
            sidecar_doc(backrest_deg, float(np.median(np.diff(t))))))
    return path


def write_toml(path, device=None, subject=None):
    lines = ["[device]"] + [f"{k} = {v}" for k, v in (device or DEVICE).items()]
    if subject:
        lines += ["[subject]"] + [f"{k} = {v}" for k, v in subject.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture()
def dirs(tmp_path):
    inp, out = tmp_path / "in", tmp_path / "out"
    inp.mkdir()
    out.mkdir()
    (inp / "paper.csv").write_text(format_angles_csv(paper_angles()))
    ex = exercise("heel_slide")
    truth = synth_exercise(ex, seed=4, repetitions=1).truth.iloc[::20]
    (inp / "heel.csv").write_text(format_angles_csv(truth[["time_s", "hip_flexion_deg",
                                                           "knee_flexion_deg",
                                                           "ankle_dorsiflexion_deg"]]))
    sit = synth_exercise(exercise("assisted_knee_extension"), seed=4, repetitions=1)
    (inp / "sit.csv").write_text(format_angles_csv(sit.truth.iloc[::20, :4]))
    write_reference(inp / "ref.csv", paper_angles())
    return inp, out


def test_angles_csv_becomes_a_fivebar_csv(dirs, capsys):
    inp, out = dirs
    code, text, err = run(["fivebar", str(inp / "heel.csv"), "--backrest-deg", "165", "-o",
                           str(out / "fb.csv")], capsys)
    assert code == 0, err
    df = pd.read_csv(out / "fb.csv")
    assert tuple(df.columns) == fb.OUTPUT_COLUMNS
    src = pd.read_csv(inp / "heel.csv")
    assert len(df) == len(src) and np.allclose(df["time_s"], src["time_s"])
    geo = load_geometry(None)
    rho = fb.rho_from_anatomical(src["hip_flexion_deg"], src["knee_flexion_deg"],
                                 backrest_deg=165.0)
    xe, ye = fb.heel_position(*rho, geo)
    assert np.max(np.abs(df["xe_m"] - xe)) < 1e-8 and np.max(np.abs(df["ye_m"] - ye)) < 1e-8
    # the written Q1, Q2 put the heel where it should be (FK), in the default modes
    q = df[["q1_rad", "q2_rad", "q3_rad", "q4_rad"]].to_numpy()
    x2, y2, _, _ = fb.forward_kinematics(q[:, 0], q[:, 1], geo, branch=fb.assembly_branch(q))
    assert np.max(np.hypot(x2 - xe, y2 - ye)) < 1e-7
    assert (df["q3_rad"] > 0).all() and (df["q4_rad"] < 0).all()
    assert df[["boundary_margin_chain1_m", "boundary_margin_chain2_m"]].min().min() >= 0.01
    assert df["parallel_margin_rad"].min() >= math.radians(5.0)
    assert (df["condition_number"] >= 1.0).all()
    assert f"{len(df)} rows written" in text and "finite differences" in text


def test_reference_and_angles_of_one_motion_agree(dirs, capsys):
    inp, out = dirs
    assert run(["fivebar", str(inp / "ref.csv"), "-o", str(out / "a.csv")], capsys)[0] == 0
    code, text, err = run(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "-o",
                           str(out / "b.csv")], capsys)
    assert code == 0, err
    a, b = pd.read_csv(out / "a.csv"), pd.read_csv(out / "b.csv")
    assert np.allclose(a.to_numpy(), b.to_numpy(), atol=1e-6, rtol=1e-6)
    assert a["dq1_rad_s"].abs().max() > 0.01  # the device moves
    # the paper's example: the leg from lying (heel at (x, 0)) to 64 deg of hip flexion
    assert a["xe_m"].iloc[0] == pytest.approx(0.45) and a["ye_m"].iloc[0] == pytest.approx(0.0)
    assert a["ye_m"].iloc[-1] == pytest.approx(0.844 * math.sin(math.radians(64.0)), abs=1e-6)


def test_subject_options_change_the_heel(dirs, capsys):
    inp, out = dirs
    code, _, err = run(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180",
                        "--thigh-m", "0.42", "--leg-m", "0.35", "-o", str(out / "s.csv")], capsys)
    assert code == 0, err
    df = pd.read_csv(out / "s.csv")
    hip_x = 0.45 + 0.42 + 0.35
    assert np.allclose(np.hypot(df["xe_m"] - hip_x, df["ye_m"]), 0.77, atol=1e-8)


def test_subject_in_the_geometry_file(dirs, capsys):
    inp, out = dirs
    geo = write_toml(inp / "g.toml", subject={"thigh_m": 0.42, "leg_m": 0.35})
    code, _, err = run(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "--geometry",
                        str(geo), "-o", str(out / "s.csv")], capsys)
    assert code == 0, err
    df = pd.read_csv(out / "s.csv")
    assert df["ye_m"].iloc[-1] == pytest.approx(0.77 * math.sin(math.radians(64.0)), abs=1e-6)


def test_check_reports_and_writes_nothing(dirs, capsys):
    inp, out = dirs
    before = sorted(p.name for p in inp.iterdir())
    code, text, err = run(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180",
                           "--check"], capsys)
    assert code == 0, err
    assert "reachable, 321 samples" in text and "parallel margin: 13.30 deg" in text
    assert "boundary margin: chain 1" in text and "condition number: max" in text
    assert sorted(p.name for p in inp.iterdir()) == before and not any(out.iterdir())


def test_plot_writes_a_png(dirs, capsys):
    inp, out = dirs
    code, text, err = run(["fivebar", str(inp / "heel.csv"), "--backrest-deg", "165", "--plot",
                           str(out / "fb.png")], capsys)
    assert code == 0, err
    assert (out / "fb.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fb.png").stat().st_size > 10_000 and "plot written" in text
    assert sorted(p.name for p in out.iterdir()) == ["fb.png"]


# --------------------------------------------------------------------------------------------
# Refusals: exit 2, one line, nothing written
# --------------------------------------------------------------------------------------------


def assert_refused(argv, capsys, out_dir, *fragments):
    code, text, err = run(argv, capsys)
    assert code == 2, (text, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, err
    assert not any(out_dir.iterdir())
    return err


def expected_time(geo, frame, **kwargs):
    rho = fb.rho_from_anatomical(frame["hip_flexion_deg"], frame["knee_flexion_deg"])
    xe, ye = fb.heel_position(*rho, geo)
    t = frame["time_s"].to_numpy()
    with pytest.raises(fb.FiveBarError) as exc:
        fb.solve_trajectory(t, xe, ye, 0 * t, 0 * t, geo, **kwargs)
    return exc.value


def test_unreachable_heel_is_refused_with_its_time(dirs, capsys):
    inp, out = dirs
    geo = load_geometry(None).with_subject(thigh_m=0.513, leg_m=0.465)  # a 1.90 m subject
    err_lib = expected_time(geo, paper_angles(), min_margin_m=0.0)
    assert err_lib.kind == "unreachable" and 0 < err_lib.time_s < 32.0
    args = ["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "--thigh-m", "0.513",
            "--leg-m", "0.465", "-o", str(out / "x.csv"), "--plot", str(out / "x.png")]
    assert_refused(args + ["--min-margin-m", "0"], capsys, out, "out of reach of chain 2",
                   f"t = {err_lib.time_s:.3f} s")
    near = expected_time(geo, paper_angles())
    assert near.kind == "boundary" and near.time_s < err_lib.time_s
    assert_refused(args, capsys, out, "workspace boundary of chain 2", f"t = {near.time_s:.3f} s")


def test_parallel_singularity_is_refused_with_its_time(dirs, capsys):
    inp, out = dirs
    toml = write_toml(inp / "paper_mode.toml", {**DEVICE, "mode_chain1": -1, "mode_chain2": -1})
    geo = load_geometry(toml)
    err_lib = expected_time(geo, paper_angles())
    assert err_lib.kind == "parallel"
    assert_refused(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "--geometry",
                    str(toml), "-o", str(out / "x.csv")], capsys, out, "parallel singularity",
                   f"t = {err_lib.time_s:.3f} s")


def test_sitting_exercise_is_refused_clearly_over_a_bed(dirs, capsys):
    inp, out = dirs
    from importlib.resources import files

    shipped = (files("gonioflow.trajectories") / "fivebar_default.toml").read_text()
    bed = inp / "bed.toml"
    bed.write_text(shipped.replace("min_heel_y_m = -1.0", "min_heel_y_m = -0.05"))
    assert_refused(["fivebar", str(inp / "sit.csv"), "--backrest-deg", "90", "--geometry",
                    str(bed), "-o", str(out / "x.csv")], capsys, out, "below its rest height",
                   "sitting", "t = 0.000 s")


@pytest.mark.parametrize("value", ["0.0", "-0.3", "nan", "inf"])
@pytest.mark.parametrize("key", ["l1_m", "l4_m", "l5_m"])
def test_bad_geometry_lengths_are_refused(dirs, capsys, key, value):
    inp, out = dirs
    toml = write_toml(inp / "bad.toml", {**DEVICE, key: value})
    assert_refused(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "--geometry",
                    str(toml), "-o", str(out / "x.csv")], capsys, out, str(toml), key)


@pytest.mark.parametrize("content, what", [
    ("[device\nl1_m = 1", "not valid TOML"),
    ("[device]\nl1_m = 0.6\n", "lacks l2_m"),
    ("[subject]\nthigh_m = 0.0\n[device]\n" + "\n".join(f"{k} = {v}" for k, v in DEVICE.items()),
     "thigh_m must be a length above 0 m"),
])
def test_bad_geometry_files_are_refused(dirs, capsys, content, what):
    inp, out = dirs
    (inp / "bad.toml").write_text(content)
    assert_refused(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", "--geometry",
                    str(inp / "bad.toml"), "-o", str(out / "x.csv")], capsys, out, what)


def _angles_text(rows):
    head = "time_s,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg\n"
    return head + "".join(",".join(map(str, r)) + "\n" for r in rows)


@pytest.mark.parametrize("text, what", [
    ("time_s,hip_flexion_deg,ankle_dorsiflexion_deg\n0,1,2\n1,1,2\n",
     "missing column(s) knee_flexion_deg"),
    (_angles_text([[0.0, 1, 2, 0], [0.02, 1, 2, 0], [0.02, 1, 2, 0]]),
     "time_s does not strictly increase, line 4"),
    (_angles_text([[0.0, 1, 2, 0], [0.04, 1, 2, 0], [0.02, 1, 2, 0]]),
     "time_s does not strictly increase, line 4"),
    (_angles_text([[0.0, 1, 2, 0], [0.02, "nan", 2, 0], [0.04, 1, 2, 0]]),
     "non-finite or non-numeric value 'nan' in hip_flexion_deg, line 3"),
])
def test_bad_angles_csv_is_refused(dirs, capsys, text, what):
    inp, out = dirs
    (inp / "bad.csv").write_text(text)
    assert_refused(["fivebar", str(inp / "bad.csv"), "--backrest-deg", "180", "-o",
                    str(out / "x.csv")], capsys, out, what)


def test_bad_reference_inputs_are_refused(dirs, capsys):
    inp, out = dirs
    write_reference(inp / "lone.csv", paper_angles(), sidecar=False)
    assert_refused(["fivebar", str(inp / "lone.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "lone.json: no such file: the reference's sidecar")
    side = sidecar_doc(180.0, 0.1)
    (inp / "lone.json").write_text(json.dumps({k: v for k, v in side.items()
                                               if k != "backrest_deg"}))
    assert_refused(["fivebar", str(inp / "lone.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "lone.json: has no backrest_deg")
    (inp / "lone.json").write_text(json.dumps(side | {"backrest_deg": 200}))
    assert_refused(["fivebar", str(inp / "lone.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "backrest_deg must be a number in 0..180 deg")
    text = (inp / "ref.csv").read_text().splitlines()
    cells = text[5].split(",")
    cells[1] = "nan"
    (inp / "nan.csv").write_text("\n".join(text[:5] + [",".join(cells)] + text[6:]) + "\n")
    (inp / "nan.json").write_text(json.dumps(side))
    assert_refused(["fivebar", str(inp / "nan.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "in q1_rad, line 6")
    (inp / "rep.csv").write_text("\n".join(text[:3] + [text[2]] + text[3:]) + "\n")
    (inp / "rep.json").write_text(json.dumps(side))
    assert_refused(["fivebar", str(inp / "rep.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "time_s does not strictly increase, line 4")
    # a last row cut short (a copy interrupted): refused, as replay refuses it
    (inp / "cut.csv").write_text("\n".join(text[:-1] + [text[-1][:12]]) + "\n")
    (inp / "cut.json").write_text(json.dumps(side))
    assert_refused(["fivebar", str(inp / "cut.csv"), "-o", str(out / "x.csv")], capsys, out,
                   f"non-finite or non-numeric value in q1_rad, line {len(text)}")
    assert_refused(["fivebar", str(inp / "ref.csv"), "--backrest-deg", "180", "-o",
                    str(out / "x.csv")], capsys, out, "--backrest-deg is for an Angles CSV")


@pytest.mark.parametrize("extra, what", [
    (["--check", "-o", "OUT/x.csv"], "--check only reports"),
    ([], "nothing to do"),
    (["-o", "OUT/x.txt"], "must be a .csv file"),
    (["--plot", "OUT/x.jpg"], "must be a .png file"),
    (["-o", "OUT/x.csv", "--thigh-m", "0"], "--thigh-m: must be a length above 0 m"),
    (["-o", "OUT/x.csv", "--min-parallel-deg", "95"], "--min-parallel-deg: must be in 0..90"),
    (["-o", "OUT/x.csv", "--min-margin-m", "-1"], "--min-margin-m: must be a finite distance"),
])
def test_bad_options_are_refused(dirs, capsys, extra, what):
    inp, out = dirs
    extra = [e.replace("OUT", str(out)) for e in extra]
    assert_refused(["fivebar", str(inp / "paper.csv"), "--backrest-deg", "180", *extra], capsys,
                   out, what)


def test_angles_csv_needs_the_backrest(dirs, capsys):
    inp, out = dirs
    assert_refused(["fivebar", str(inp / "heel.csv"), "-o", str(out / "x.csv")], capsys, out,
                   "give --backrest-deg")


def test_output_over_an_input_is_refused(dirs, capsys):
    inp, out = dirs
    before = (inp / "ref.csv").read_bytes()
    assert_refused(["fivebar", str(inp / "ref.csv"), "-o", str(inp / "ref.csv")], capsys, out,
                   "refusing to overwrite it")
    assert (inp / "ref.csv").read_bytes() == before


def test_missing_input_is_refused(dirs, capsys):
    inp, out = dirs
    assert_refused(["fivebar", str(inp / "none.csv"), "--backrest-deg", "180", "-o",
                    str(out / "x.csv")], capsys, out, "no such file")


def test_reference_with_an_approach_to_the_heel_slide(dirs, capsys):
    # a Reference starts with the leg lying straight and moves to the exercise's start pose:
    # the default geometry takes that move; one inside domain note 5's ranges does not
    inp, out = dirs
    ex = exercise("heel_slide")
    t = np.arange(0.0, 3.0, 0.02)
    s = np.clip(t / 1.5, 0.0, 1.0)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    q1, q2 = ex.q_rest_deg[0] * shape, ex.q_rest_deg[1] * shape  # robot deg, backrest 165
    angles = pd.DataFrame({"time_s": t, "hip_flexion_deg": q1 + 15.0, "knee_flexion_deg": -q2,
                           "ankle_dorsiflexion_deg": 0 * t})
    write_reference(inp / "approach.csv", angles, backrest_deg=165.0)
    code, text, err = run(["fivebar", str(inp / "approach.csv"), "-o", str(out / "a.csv")],
                          capsys)
    assert code == 0, err
    df = pd.read_csv(out / "a.csv")
    assert df["ye_m"].abs().max() < 0.05 and df["parallel_margin_rad"].min() > math.radians(20)
    (out / "a.csv").unlink()
    old = write_toml(inp / "old.toml", {**DEVICE, "l5_m": 0.7, "x_m": 0.225, "mode_chain2": 1})
    assert_refused(["fivebar", str(inp / "approach.csv"), "--geometry", str(old), "-o",
                    str(out / "a.csv")], capsys, out, "parallel singularity")
