"""`gonioflow replay REF.csv --device fivebar`: the bundled heel slide on the five-bar device.

The reference is made from the bundled session's heel slide (exercise 6, its ground-truth
angles) by `gonioflow reference` with the approach from the exercise's first pose (a bent
knee: the free-knee device cannot hold a straight one). Checked against what the command does
not compute: the heel by the kinematics module from the Reference CSV's own columns, and the
closed loop re-run tick by tick on FiveBarPlant with the law written here.
"""

from __future__ import annotations

import json
import math
from importlib.resources import files

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from gonioflow.angles_csv import format_angles_csv
from gonioflow.cli.files import bundled_session_dir
from gonioflow.sim.fivebar_model import FiveBarModel, heel_from_leg
from gonioflow.sim.fivebar_plant import FiveBarPlant
from gonioflow.trajectories import fivebar as fb

SHIPPED = (files("gonioflow.trajectories") / "fivebar_default.toml").read_text()
FILES = ["joints.png", "margins.png", "report.html", "scores.json", "torque.png", "trace.csv"]


@pytest.fixture(scope="module")
def heel_ref(tmp_path_factory):
    """The heel slide's Reference CSV (and sidecar), from the bundled ground truth."""
    folder = tmp_path_factory.mktemp("heel")
    truth = pd.read_csv(bundled_session_dir() / "06_heel_slide_truth.csv")
    t = np.arange(0.0, truth["time_s"].iloc[-1], 0.02)  # 50 Hz (the truth has dropped rows)
    angles = pd.DataFrame({c: np.interp(t, truth["time_s"], truth[c]) if c != "time_s" else t
                           for c in truth.columns[:4]})
    (folder / "angles.csv").write_text(format_angles_csv(angles))
    first = angles.iloc[0]
    pose = f"{first['hip_flexion_deg']:.3f},{first['knee_flexion_deg']:.3f}," \
           f"{first['ankle_dorsiflexion_deg']:.3f}"
    from gonioflow.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["reference", str(folder / "angles.csv"), "--posture", "reclined", "--start-pose",
              pose, "-o", str(folder / "ref.csv")])
    assert exc.value.code == 0
    return folder / "ref.csv"


def test_heel_slide_replays_safely_and_tracks(heel_ref, tmp_path, capsys):
    out = tmp_path / "rep"
    code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "-o", str(out)],
                          capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == FILES
    doc = json.loads((out / "scores.json").read_text())
    v = doc["verdict"]
    assert v["status"] == "safe" and v["safe"] is True and v["violations"] == []
    assert set(v) == {"status", "safe", "summary", "violations", "advice"}
    assert doc["device"] == "fivebar" and doc["completed"] is True
    assert doc["model"]["friction_nms_rad"] == [0.0, 0.0]  # the shipped TOML's: stated
    assert "verdict: safe" in text
    # the shipped geometry has no torque limits: the verdict says so, not "no saturation"
    assert "no torque limit to check" in v["summary"] and "saturation" not in v["summary"]
    assert "--friction-compensation adds nothing" not in text
    code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "-o",
                           str(tmp_path / "fc"), "--friction-compensation"], capsys)
    assert code == 0 and "note: --friction-compensation adds nothing here: the device's " \
        "friction is 0" in text
    geo = tmp_path / "limited.toml"  # limits it never reaches: then "no saturation" is said
    geo.write_text(SHIPPED.replace("torque_limits_nm = [inf, inf]",
                                   "torque_limits_nm = [1000.0, 1000.0]"))
    code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "--geometry",
                           str(geo), "-o", str(tmp_path / "lim")], capsys)
    assert code == 0 and "margins kept, no saturation over 0.2 s" in text, err
    ref = pd.read_csv(heel_ref)
    trace = pd.read_csv(out / "trace.csv")
    assert len(trace) == len(ref) - 1
    # the desired Q1, Q2 are the device's IK of the reference's heel (the kinematics module)
    rho1, rho2 = np.pi - ref["q1_rad"].to_numpy(), -ref["q2_rad"].to_numpy()
    geo = fb.geometry_from_dict(__import__("tomllib").loads(SHIPPED))
    xe, ye = fb.heel_position(rho1, rho2, geo)
    q_ik = fb.inverse_kinematics(xe, ye, geo)
    k = len(trace)
    dq1 = np.angle(np.exp(1j * (trace["q1_ref_rad"] - q_ik[:k, 0])))
    dq2 = np.angle(np.exp(1j * (trace["q2_ref_rad"] - q_ik[:k, 1])))
    assert np.abs(dq1).max() < 1e-8 and np.abs(dq2).max() < 1e-8
    # the leg's desired flexion is the reference's (backrest 165: hip = q1 + 15 deg)
    np.testing.assert_allclose(trace["hip_flexion_ref_deg"],
                               np.degrees(ref["q1_rad"][:k]) + 15.0, atol=1e-6)
    np.testing.assert_allclose(trace["knee_flexion_ref_deg"], -np.degrees(ref["q2_rad"][:k]),
                               atol=1e-6)
    # and it is tracked: well inside the 10 deg tolerance, the knee moving 40 deg
    err_hip = trace["hip_flexion_ref_deg"] - trace["hip_flexion_deg"]
    err_knee = trace["knee_flexion_ref_deg"] - trace["knee_flexion_deg"]
    assert np.abs(err_hip).max() < 1.0 and np.abs(err_knee).max() < 1.0
    assert np.ptp(trace["knee_flexion_deg"]) > 30.0
    assert trace["knee_margin_deg"].min() > 30.0 and trace["parallel_margin_deg"].min() > 20.0
    html = (out / "report.html").read_text()
    assert html.index('id="verdict"') < html.index("<img")


def test_the_replay_is_the_law_on_the_plant_with_the_toml_friction(heel_ref, tmp_path,
                                                                     capsys):
    geo = tmp_path / "fr.toml"
    geo.write_text(SHIPPED.replace("friction_nms_rad = [0.0, 0.0]",
                                   "friction_nms_rad = [1.5, 0.5]"))
    out = tmp_path / "rep"
    code, _, err = run(["replay", str(heel_ref), "--device", "fivebar", "--geometry", str(geo),
                        "--friction-compensation", "--kp", "100", "-o", str(out)], capsys)
    assert code == 0, err
    assert "adds nothing" not in _  # friction there: compensated
    trace = pd.read_csv(out / "trace.csv")
    model = FiveBarModel.table2(0.458, 0.386, 70.0, friction_nms_rad=(1.5, 0.5))
    # the reference's accelerations on the device, from the Reference CSV's own columns
    ref = pd.read_csv(heel_ref)
    r = ref.to_numpy()
    cols = {c: ref[c].to_numpy() for c in ref.columns}
    heel = heel_from_leg(np.pi - cols["q1_rad"], -cols["q2_rad"], -cols["dq1_rad_s"],
                         -cols["dq2_rad_s"], -cols["ddq1_rad_s2"], -cols["ddq2_rad_s2"],
                         model.geometry)
    q, dq, ddq = model.actuated_from_heel(*heel)
    assert r.shape[0] == q.shape[0]
    plant = FiveBarPlant(model, q[0], dq[0])
    s = plant.state.copy()
    kp, kd = 100.0, 100.0 * 0.1
    for k in range(len(trace)):
        u = ddq[k] + kp * (q[k] - s[:2]) + kd * (dq[k] - s[2:])
        tau = model.mass_matrix(s[:2]) @ u + model.bias(s[:2], s[2:]) \
            + np.array(model.friction_nms_rad) * s[2:]
        assert trace["tau1_nm"][k] == pytest.approx(tau[0], abs=1e-6)
        assert trace["tau2_nm"][k] == pytest.approx(tau[1], abs=1e-6)
        assert trace["q1_rad"][k] == pytest.approx(s[0], abs=1e-8)
        s = plant.step(tau)


def test_torque_limits_from_the_toml_make_it_not_safe(heel_ref, tmp_path, capsys):
    geo = tmp_path / "weak.toml"
    geo.write_text(SHIPPED.replace("torque_limits_nm = [inf, inf]",
                                   "torque_limits_nm = [38.5, 38.5]"))
    out = tmp_path / "rep"
    code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "--geometry",
                           str(geo), "-o", str(out)], capsys)
    assert code == 1, (text, err)
    assert sorted(p.name for p in out.iterdir()) == FILES  # the evidence is written
    doc = json.loads((out / "scores.json").read_text())
    v = doc["verdict"]
    assert v["status"] == "not_safe" and not v["safe"]
    sat = [x for x in v["violations"] if x["kind"] == "saturation"]
    assert sat and {x["joint"] for x in sat} == {"Q1"} and sat[0]["limit"] == 38.5
    assert all(x["end_s"] - x["start_s"] >= 0.2 - 0.02 - 1e-9 for x in sat)
    assert all(x["worst"] > 38.5 and x["unit"] == "N m" for x in sat)
    assert any("torque_limits_nm" in a for a in v["advice"])
    trace = pd.read_csv(out / "trace.csv")
    assert trace["tau1_nm"].abs().max() <= 38.5 + 1e-9
    assert trace["saturated1"].sum() > 0 and trace["tau1_requested_nm"].abs().max() > 38.5
    # a saturated run is a violation where it lasts over --max-saturated-s (0.2 s)
    runs = np.diff(np.concatenate([[0], trace["saturated1"].to_numpy(), [0]]))
    longest = (np.flatnonzero(runs == -1) - np.flatnonzero(runs == 1)).max() * 0.02
    assert longest > 0.2
    assert "not safe" in text and "saturation" in text
    html = (out / "report.html").read_text()
    assert "banner unsafe" in html


def test_too_weak_to_hold_the_leg_is_aborted(heel_ref, tmp_path, capsys):
    # 30 N m cannot hold the leg (37 N m at the start): it falls into a singularity
    geo = tmp_path / "weaker.toml"
    geo.write_text(SHIPPED.replace("torque_limits_nm = [inf, inf]",
                                   "torque_limits_nm = [30.0, 30.0]"))
    out = tmp_path / "rep"
    code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "--geometry",
                           str(geo), "-o", str(out)], capsys)
    assert code == 1, (text, err)
    doc = json.loads((out / "scores.json").read_text())
    assert doc["verdict"]["status"] == "aborted" and doc["completed"] is False
    assert doc["verdict"]["violations"][-1]["kind"] in ("singularity", "tracking",
                                                       "knee_margin", "saturation")
    assert any(x["kind"] == "singularity" for x in doc["verdict"]["violations"])
    assert doc["stop"]["time_s"] < 10.0 and "singular" in doc["stop"]["reason"]


def assert_refused(argv, capsys, out_dir, *fragments):
    code, text, err = run(argv, capsys)
    assert code == 2, (text, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, err
    assert not out_dir.exists() or not any(out_dir.iterdir())
    return err


def test_a_straight_knee_is_refused_with_its_time(tmp_path, capsys):
    # a reference that starts lying straight (the default approach): the free knee refuses
    t = np.arange(0.0, 1.0, 0.02)
    frame = pd.DataFrame({"time_s": t, "hip_flexion_deg": 20.0 * t,
                          "knee_flexion_deg": 30.0 * t, "ankle_dorsiflexion_deg": 0 * t})
    (tmp_path / "a.csv").write_text(format_angles_csv(frame))
    from gonioflow.cli import main

    with pytest.raises(SystemExit):
        main(["reference", str(tmp_path / "a.csv"), "--posture", "supine", "--speed", "auto",
              "-o", str(tmp_path / "ref.csv")])  # the ramp starts moving: slowed to follow
    out = tmp_path / "rep"
    assert_refused(["replay", str(tmp_path / "ref.csv"), "--device", "fivebar", "-o", str(out)],
                   capsys, out, "ref.csv", "from straight", "t = 0.000 s", "bent-knee")


def test_an_unreachable_heel_is_refused(heel_ref, tmp_path, capsys):
    geo = tmp_path / "short.toml"
    # Q2's axis 0.375 m from the heel lying straight: the slide brings the heel within
    # L2 - L4 = 0.126 m of it, inside chain 2's workspace
    geo.write_text(SHIPPED.replace("x_m = 0.45", "x_m = 0.75"))
    out = tmp_path / "rep"
    err = assert_refused(["replay", str(heel_ref), "--device", "fivebar", "--geometry", str(geo),
                          "-o", str(out)], capsys, out, str(heel_ref), "t = ")
    assert "reach" in err or "boundary" in err or "branch" in err


@pytest.mark.parametrize("extra, what", [
    (["--realtime"], "--realtime"),
    (["--plant", "tcp://127.0.0.1:9"], "--plant"),
    (["--subject-height-m", "1.7", "--subject-mass-kg", "70", "--foot-link-m", "0.2"],
     "--foot-link-m"),
])
def test_options_the_device_does_not_take(heel_ref, tmp_path, capsys, extra, what):
    out = tmp_path / "rep"
    assert_refused(["replay", str(heel_ref), "--device", "fivebar", "-o", str(out), *extra],
                   capsys, out, what)


def test_geometry_needs_the_fivebar_device(heel_ref, tmp_path, capsys):
    out = tmp_path / "rep"
    assert_refused(["replay", str(heel_ref), "--geometry", "x.toml", "-o", str(out)], capsys,
                   out, "--geometry", "--device fivebar")


def test_nonfinite_reference_is_refused(heel_ref, tmp_path, capsys):
    lines = heel_ref.read_text().splitlines()
    cells = lines[3].split(",")
    cells[1] = "nan"
    lines[3] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    bad.with_suffix(".json").write_text(heel_ref.with_suffix(".json").read_text())
    out = tmp_path / "rep"
    assert_refused(["replay", str(bad), "--device", "fivebar", "-o", str(out)], capsys, out,
                   "bad.csv")


def test_mass_error_of_the_controller_leaves_a_larger_error(heel_ref, tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run(["replay", str(heel_ref), "--device", "fivebar", "-o", str(a)], capsys)[0] == 0
    code, _, err = run(["replay", str(heel_ref), "--device", "fivebar", "--model-mass-error",
                        "0.3", "-o", str(b)], capsys)
    assert code == 0, err
    sa = json.loads((a / "scores.json").read_text())["scores"]
    sb = json.loads((b / "scores.json").read_text())["scores"]
    assert sb["ise_knee_deg2"] > sa["ise_knee_deg2"] and math.isfinite(sb["ise_knee_deg2"])


def test_the_devices_subject_is_its_mass_alone(heel_ref, tmp_path, capsys):
    """--device fivebar: the leg's lengths are the geometry's, so --subject-mass-kg alone
    sets the subject (De Leva's shares of it); the Nukawa replay still needs the height."""
    code, _, err = run(["replay", str(heel_ref), "--device", "fivebar", "-o",
                        str(tmp_path / "m80"), "--subject-mass-kg", "80"], capsys)
    assert code == 0, err
    model = json.loads((tmp_path / "m80" / "scores.json").read_text())["model"]
    # independent: De Leva's average thigh and shank shares (14.47 %, 4.57 %) of 80 kg
    assert model["segment_masses_kg"] == pytest.approx([0.1447 * 80, 0.0457 * 80])
    code, _, err = run(["replay", str(heel_ref), "-o", str(tmp_path / "n"),
                        "--subject-mass-kg", "80"], capsys)
    assert code == 2 and "give both --subject-height-m and --subject-mass-kg" in err
    code, _, err = run(["replay", str(heel_ref), "--device", "fivebar", "-o",
                        str(tmp_path / "h"), "--subject-height-m", "1.7"], capsys)
    assert code == 2 and err.startswith("error: --subject-height-m: is not used by the "
                                        "five-bar device") and "--subject-mass-kg alone" in err


@pytest.mark.parametrize("suffix", [".parquet", ".mat"])
def test_every_reference_format_replays_on_the_device(heel_ref, tmp_path, capsys, suffix):
    """A reference written in another of gonioflow reference's formats replays on the five-bar
    device to the same trace as its CSV (replay reads every format; it refused all but CSV)."""
    from gonioflow.cli.files import read_reference
    from gonioflow.reference_io import reference_bytes, sidecar_path

    ref, _ = read_reference(heel_ref)
    other = tmp_path / f"heel_ref{suffix}"
    other.write_bytes(reference_bytes(ref, suffix))
    sidecar_path(other).write_text(heel_ref.with_suffix(".json").read_text())
    traces = []
    for path, name in ((heel_ref, "csv"), (other, "other")):
        code, _, err = run(["replay", str(path), "--device", "fivebar", "-o",
                            str(tmp_path / name)], capsys)
        assert code == 0, err
        traces.append((tmp_path / name / "trace.csv").read_text())
    assert traces[0] == traces[1]
