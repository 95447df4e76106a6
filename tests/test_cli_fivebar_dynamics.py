"""`gonioflow fivebar --dynamics`, `--paper-example` and `--check` without FILE (the design range).

Checked against what the CLI does not compute: Newton-Euler (formulation b, its own code) with
accelerations differenced from the written rates; the statics of a straight leg by virtual
work with a finite-difference Jacobian of the forward kinematics; the reach bound of chain 2.
"""

from __future__ import annotations

import math
from importlib.resources import files

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from gonioflow.angles_csv import format_angles_csv
from gonioflow.sim.fivebar_model import FiveBarModel
from gonioflow.sim.fivebar_newton_euler import newton_euler_inverse_dynamics
from gonioflow.trajectories import fivebar as fb

SHIPPED = (files("gonioflow.trajectories") / "fivebar_default.toml").read_text()


def knee_motion(n=601, dt=0.01):
    """Hip 20..40 deg, knee 40..100 deg (backrest 180), exact rates and accelerations."""
    t = np.arange(n) * dt
    w = 2 * np.pi / 6.0

    def cyc(mid, amp):
        return mid - amp * np.cos(w * t), amp * w * np.sin(w * t), amp * w * w * np.cos(w * t)

    (h, dh, ah), (k, dk, ak) = cyc(30.0, 10.0), cyc(70.0, 30.0)
    return pd.DataFrame({"time_s": t, "hip_flexion_deg": h, "knee_flexion_deg": k,
                         "ankle_dorsiflexion_deg": 0 * t, "hip_flexion_dps": dh,
                         "knee_flexion_dps": dk, "ankle_dorsiflexion_dps": 0 * t,
                         "hip_flexion_dps2": ah, "knee_flexion_dps2": ak,
                         "ankle_dorsiflexion_dps2": 0 * t})


def assert_refused(argv, capsys, out_dir, *fragments):
    code, text, err = run(argv, capsys)
    assert code == 2, (text, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, err
    assert not any(out_dir.iterdir())
    return err


@pytest.fixture()
def dirs(tmp_path):
    inp, out = tmp_path / "in", tmp_path / "out"
    inp.mkdir()
    out.mkdir()
    (inp / "knee.csv").write_text(format_angles_csv(knee_motion()))
    return inp, out


def test_free_knee_torques_agree_with_newton_euler(dirs, capsys):
    inp, out = dirs
    code, text, err = run(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180",
                           "--dynamics", "--subject-mass-kg", "80", "-o", str(out / "d.csv")],
                          capsys)
    assert code == 0, err
    df = pd.read_csv(out / "d.csv")
    assert list(df.columns)[-4:] == ["tau1_nm", "tau2_nm", "dq3_rad_s", "dq4_rad_s"]
    assert "acceleration columns" in text and "80 kg" in text
    model = FiveBarModel.table2(fb.PAPER_THIGH_M, fb.PAPER_LEG_M, 80.0)
    t = df["time_s"].to_numpy()
    q = df[["q1_rad", "q2_rad"]].to_numpy()
    dq = df[["dq1_rad_s", "dq2_rad_s"]].to_numpy()
    ddq = np.gradient(dq, t, axis=0)  # second order inside
    inner = slice(5, -5, 10)
    tau = newton_euler_inverse_dynamics(model, q[inner], dq[inner], ddq[inner])
    got = df[["tau1_nm", "tau2_nm"]].to_numpy()[inner]
    assert np.abs(got - tau).max() < 2e-3 * np.abs(tau).max()
    assert np.abs(tau).max() > 10.0  # holding a leg, not nothing
    # the passive rates are those of the written Q3, Q4
    for j in (3, 4):
        fd = np.gradient(np.unwrap(df[f"q{j}_rad"].to_numpy()), t)
        assert np.abs(df[f"dq{j}_rad_s"].to_numpy()[5:-5] - fd[5:-5]).max() < 1e-3


def test_dynamics_plot_and_csv(dirs, capsys):
    inp, out = dirs
    code, text, err = run(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180",
                           "--dynamics", "--plot", str(out / "d.png")], capsys)
    assert code == 0, err
    assert (out / "d.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.iterdir()) == ["d.png"]


def statics_torque(model, q, geo, rho1):
    """tau = Je^T f n: massless links, the straight leg held against gravity at the heel."""
    (mt, ml), (ct, cl) = model.segment_masses_kg, model.segment_centroids_m
    lt = geo.thigh_m
    d = geo.thigh_m + geo.leg_m
    f = model.g * (mt * ct + ml * (lt + cl)) * np.cos(rho1) / d
    n = np.stack([-np.sin(rho1), np.cos(rho1)], -1)
    h = 1e-6
    branch = 1  # the shipped modes' (FiveBarModel.branch)
    jac = np.zeros((len(q), 2, 2))
    for j in range(2):
        step = np.zeros(2)
        step[j] = h
        a = fb.forward_kinematics(*(q + step).T, geo, branch=branch)
        b = fb.forward_kinematics(*(q - step).T, geo, branch=branch)
        jac[:, 0, j] = (a[0] - b[0]) / (2 * h)
        jac[:, 1, j] = (a[1] - b[1]) / (2 * h)
    return np.einsum("nij,ni->nj", jac, f[:, None] * n)


def test_paper_example_is_the_statics_of_the_held_leg(tmp_path, capsys):
    geo_file = tmp_path / "light.toml"
    geo_file.write_text(SHIPPED.replace("# link_masses_kg = [0.06877, 0.05575, 0.06877, "
                                        "0.04765]", "link_masses_kg = [0, 0, 0, 0]"))
    out = tmp_path / "ex"
    code, text, err = run(["fivebar", "--paper-example", "--geometry", str(geo_file),
                           "--duration-s", "400", "-o", str(out)], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["paper_example.csv", "paper_example.png"]
    df = pd.read_csv(out / "paper_example.csv")
    rho1 = df["rho1_rad"].to_numpy()
    assert np.degrees(rho1[[0, -1]]) == pytest.approx([116.0, 180.0])
    geo = fb.geometry_from_dict({"device": {"l1_m": 0.6119, "l2_m": 0.4679, "l3_m": 0.6119,
                                            "l4_m": 0.3419, "l5_m": 1.125, "x_m": 0.45,
                                            "mode_chain1": 1, "mode_chain2": -1}})
    model = FiveBarModel.table2(0.458, 0.386, 70.0)
    q = df[["q1_rad", "q2_rad"]].to_numpy()
    # the written Q1, Q2 put the heel on the straight leg at rho1
    x, y, _, _ = fb.forward_kinematics(q[:, 0], q[:, 1], geo, branch=1)
    np.testing.assert_allclose(x, geo.l6_m + 0.844 * np.cos(rho1), atol=1e-7)
    np.testing.assert_allclose(y, 0.844 * np.sin(rho1), atol=1e-7)
    sel = slice(0, None, 500)
    expect = statics_torque(model, q[sel], geo, rho1[sel])
    got = df[["tau1_nm", "tau2_nm"]].to_numpy()[sel]
    assert np.abs(got - expect).max() < 1e-3
    assert np.abs(got[:, 0]).max() > 50.0


def test_paper_example_with_the_shipped_links_prints_its_torques(tmp_path, capsys):
    code, text, err = run(["fivebar", "--paper-example", "-o", str(tmp_path / "ex")], capsys)
    assert code == 0, err
    df = pd.read_csv(tmp_path / "ex" / "paper_example.csv")
    assert len(df) == 501 and df["time_s"].iloc[-1] == pytest.approx(10.0)
    i = int(np.argmax(df["tau1_nm"].abs()))
    assert f"max |tau| {abs(df['tau1_nm'].iloc[i]):.2f}" in text
    assert "knee locked straight" in text and "70 kg" in text


def test_locked_knee_of_a_file_agrees_with_the_paper_example(tmp_path, capsys):
    # the paper's motion as an Angles CSV (hip 64 -> 0 deg, cosine ease, exact derivatives):
    # fivebar FILE --dynamics --knee locked gives the example's torques
    t = np.linspace(0.0, 10.0, 501)
    w = np.pi / 10.0
    rho1 = 116.0 + 64.0 * (1 - np.cos(w * t)) / 2
    frame = pd.DataFrame({"time_s": t, "hip_flexion_deg": 180.0 - rho1,
                          "knee_flexion_deg": 0 * t, "ankle_dorsiflexion_deg": 0 * t,
                          "hip_flexion_dps": -32.0 * w * np.sin(w * t),
                          "knee_flexion_dps": 0 * t, "ankle_dorsiflexion_dps": 0 * t,
                          "hip_flexion_dps2": -32.0 * w * w * np.cos(w * t),
                          "knee_flexion_dps2": 0 * t, "ankle_dorsiflexion_dps2": 0 * t})
    (tmp_path / "p.csv").write_text(format_angles_csv(frame))
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = run(["fivebar", str(tmp_path / "p.csv"), "--backrest-deg", "180",
                        "--dynamics", "--knee", "locked", "-o", str(out / "p_fb.csv")], capsys)
    assert code == 0, err
    code, _, err = run(["fivebar", "--paper-example", "-o", str(out / "ex")], capsys)
    assert code == 0, err
    a = pd.read_csv(out / "p_fb.csv")
    b = pd.read_csv(out / "ex" / "paper_example.csv")
    np.testing.assert_allclose(a[["tau1_nm", "tau2_nm"]], b[["tau1_nm", "tau2_nm"]], atol=1e-4)
    # the free knee refuses the straight knee, saying what to do
    empty = tmp_path / "empty"
    empty.mkdir()
    err = assert_refused(["fivebar", str(tmp_path / "p.csv"), "--backrest-deg", "180",
                          "--dynamics", "-o", str(empty / "x.csv")], capsys, empty,
                         "use --knee locked", ", t = ")
    assert "from straight" in err or "the leg cannot reach the heel" in err


def test_dynamics_refusals(dirs, capsys):
    inp, out = dirs
    assert_refused(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180", "--dynamics",
                    "--knee", "locked", "-o", str(out / "x.csv")], capsys, out,
                   "--knee locked needs a fixed knee")
    assert_refused(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180", "--knee",
                    "locked", "-o", str(out / "x.csv")], capsys, out, "are for --dynamics")
    assert_refused(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180", "--dynamics",
                    "--subject-mass-kg", "nan", "-o", str(out / "x.csv")], capsys, out,
                   "--subject-mass-kg: must be finite")
    bad = inp / "bad.toml"
    bad.write_text(SHIPPED.replace("torque_limits_nm = [inf, inf]", "torque_limits_nm = [1]"))
    assert_refused(["fivebar", str(inp / "knee.csv"), "--backrest-deg", "180", "--dynamics",
                    "--geometry", str(bad), "-o", str(out / "x.csv")], capsys, out,
                   str(bad), "torque_limits_nm must be 2 numbers")
    assert_refused(["fivebar", "--paper-example", str(inp / "knee.csv"), "-o", str(out)],
                   capsys, out, "--paper-example: runs on its own")
    assert_refused(["fivebar", "--paper-example"], capsys, out, "give -o DIR")
    assert_refused(["fivebar", "--paper-example", "--duration-s", "-1", "-o", str(out / "e")],
                   capsys, out, "--duration-s")
    # a subject the Nukawa plant would refuse: a million kilograms (tau1 528,021 N m before)
    assert_refused(["fivebar", "--paper-example", "--subject-mass-kg", "1e6", "-o",
                    str(out / "e")], capsys, out,
                   "--subject-mass-kg: 1e+06 is not a person's mass in kilograms")
    # a million seconds (50 million rows): refused before any memory is taken, not killed
    assert_refused(["fivebar", "--paper-example", "--duration-s", "1e6", "-o", str(out / "e")],
                   capsys, out, "--duration-s: must be a duration above 0 s and at most 3600 s")
    assert_refused(["fivebar"], capsys, out, "give FILE")


def test_design_range_reports_table_i_and_the_reach_bound(capsys):
    code, text, err = run(["fivebar", "--check", "--no-search"], capsys)
    assert code == 1, err  # not every subject is served
    rows = [line.split() for line in text.splitlines() if line[:1] == "0"]
    assert len(rows) == 18
    reach = 0.4679 + 0.3419  # L2 + L4: chain 2's reach above its base
    for thigh, leg, exercise, served, *_ in rows:
        raised = (float(thigh) + float(leg)) * math.sin(math.radians(64.0))
        if exercise == "example" and raised > reach:
            assert served == "no"  # the heel would be above what chain 2 reaches
        if exercise == "heel_slide":
            assert served == "yes"
    assert {float(r[0]) for r in rows} == {0.416, 0.4645, 0.513}
    assert {float(r[1]) for r in rows} == {0.342, 0.4035, 0.465}
    served = sum(r[3] == "yes" for r in rows)
    assert f"served: {served} of 18" in text and served < 18
    assert "L2 + L4 = 0.8098 m" in text and "search:" not in text


def test_design_range_search_finds_no_geometry_for_the_whole_range(capsys):
    code, text, err = run(["fivebar", "--check"], capsys)
    assert code == 1, err
    assert "search: L5 0.5-1.8 m, x -0.2-0.9 m" in text and "(2484 geometries)" in text
    assert "no L5 and x serve the whole range" in text
