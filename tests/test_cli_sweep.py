"""gonioflow sweep end to end: executors agree, resume after Ctrl-C, worst cases, refusals."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from helpers import demand_pct_of_limit, short_reference_csv

from gonioflow.cli import main
from gonioflow.cli.files import read_reference
from gonioflow.replay import SimPlant, Supervisor, replay, scores
from gonioflow.studies.sweep import SweepCase, SweepSettings, case_models

FAST = ["--foot-link-m", "0.3278", "--friction-compensation"]
GRID = ["--heights", "1.44:1.85:0.1", "--masses", "50,85,100"]


@pytest.fixture(scope="module")
def refs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("refs")
    return [short_reference_csv(folder, name="bend"),
            short_reference_csv(folder, name="slow", seconds=2.5)]


def _sweep(args, capsys=None):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", *map(str, args)])
    out = capsys.readouterr() if capsys is not None else None
    return exc.value.code, out


def test_serial_process_and_dask_give_identical_tables(refs, tmp_path, capsys):
    pytest.importorskip("distributed")
    tables = {}
    for name, extra in [("serial", ["--executor", "serial"]),
                        ("process", ["--executor", "process", "--workers", "2"]),
                        ("dask", ["--dask-local", "2"])]:
        code, out = _sweep([*refs, "-o", tmp_path / name, *GRID, *FAST, "--chunk-size", "4",
                            *extra], capsys)
        assert code == 0, out.err
        assert "safe: every case of 2 exercises" in out.out
        tables[name] = (tmp_path / name / "sweep.csv").read_bytes()
    assert tables["serial"] == tables["process"] == tables["dask"]
    table = pd.read_csv(tmp_path / "serial" / "sweep.csv")
    assert len(table) == 2 * 5 * 3 and list(table["case_id"]) == list(range(30))
    assert set(table["status"]) == {"completed"}
    # the chunk size groups cases differently (arrays or floats): the same numbers
    code, _ = _sweep([*refs, "-o", tmp_path / "chunk", *GRID, *FAST, "--chunk-size", "15",
                      "--executor", "serial"], capsys)
    other = pd.read_csv(tmp_path / "chunk" / "sweep.csv")
    num = table.select_dtypes("number").columns
    np.testing.assert_allclose(other[num].to_numpy(float), table[num].to_numpy(float),
                               rtol=1e-12, atol=1e-12)
    for f in ("sweep.parquet", "summary.json", "report.html", "bend_torque_pct_of_limit.png"):
        assert (tmp_path / "serial" / f).is_file()
    parquet = pd.read_parquet(tmp_path / "serial" / "sweep.parquet")
    assert list(parquet.columns) == list(table.columns)
    assert np.array_equal(parquet[num].to_numpy(float), table[num].to_numpy(float),
                          equal_nan=True)                       # CSV floats are exact too
    text = [c for c in table.columns if c not in num]
    assert parquet[text].fillna("").astype(str).equals(table[text].fillna("").astype(str))


def test_resume_after_ctrl_c_gives_the_uninterrupted_table(refs, tmp_path, capsys):
    args = [*map(str, refs), *GRID, "--masses", "50:100:10", *FAST, "--chunk-size", "2"]
    code, _ = _sweep([*args, "-o", tmp_path / "whole", "--executor", "serial"], capsys)
    assert code == 0
    out = tmp_path / "cut"
    cmd = [sys.executable, "-m", "gonioflow.cli", "sweep", *args, "-o", str(out),
           "--executor", "process", "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)                      # Ctrl-C: the whole process group
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted:" in stderr and "--resume" in stderr and "Traceback" not in stderr
    stored = results.read_text().count("\n")
    assert 3 <= stored < 30 and not (out / "sweep.csv").exists()
    code, res = _sweep([*args, "-o", out, "--resume", "--executor", "serial"], capsys)
    assert code == 0, res.err
    assert f"{sum(len(json.loads(x)['rows']) for x in results.read_text().splitlines()[:stored])}"\
        " cases stored already" in res.out
    assert (out / "sweep.csv").read_bytes() == (tmp_path / "whole" / "sweep.csv").read_bytes()
    code, res = _sweep([*args, "-o", out, "--resume"], capsys)     # finished: nothing to do
    assert code == 0 and "finished already" in res.out


def test_worst_cases_agree_with_replaying_them_alone(refs, tmp_path, capsys):
    out = tmp_path / "w"
    code, _ = _sweep([refs[0], "-o", out, *GRID, *FAST, "--kp", "100,150",
                      "--model-mass-error", "-0.2,0.2", "--executor", "serial"], capsys)
    assert code in (0, 1)                                   # 1: not safe, outputs written
    summary = json.loads((out / "summary.json").read_text())
    table = pd.read_csv(out / "sweep.csv").set_index("case_id")
    ref, _ = read_reference(refs[0], dt_s=0.02)
    settings = SweepSettings(friction_compensation=True, foot_link_m=0.3278)
    checked = 0
    for joint, motor in summary["exercises"]["bend"]["all"]["motors"].items():
        for key, column in (("worst_torque_peak", "torque_peak_pct_of_limit"),
                            ("worst_normalized_ise", "normalized_ise_deg2")):
            w = motor[key]
            row = table.loc[w["case_id"]]
            case = SweepCase(int(w["case_id"]), "bend", row["height_m"], row["mass_kg"],
                             row["sex"], row["kp_per_s2"], row["td_s"], row["model_mass_error"])
            plant, ctrl = case_models(case, settings)
            res = replay(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2, plant=SimPlant(plant),
                         controller=ctrl, supervisor=Supervisor(ref.position_limits_rad))
            js = scores(res, position_limits_rad=ref.position_limits_rad)["joints"][joint]
            alone = (demand_pct_of_limit(res, ctrl, ref.ddq_rad_s2)[["hip", "knee", "ankle"].index(
                joint)] if column.startswith("torque") else js[column])
            assert w[column] == pytest.approx(alone, rel=1e-9)
            # and it is the worst of the table: no other case of the set beats it
            assert alone == pytest.approx(table[f"{joint}_{column}"].max(), rel=1e-9)
            checked += 1
    assert checked == 6


def test_bundled_session_sweep_records_refusals_and_is_not_safe(tmp_path, capsys):
    code, out = _sweep(["-o", tmp_path / "s", "--heights", "1.7", "--masses", "70",
                        "--executor", "serial", "--fivebar"], capsys)
    assert code == 1                                   # NOT safe: outputs written, exit 1
    assert out.out.strip().splitlines()[-1].startswith("NOT safe")
    table = pd.read_csv(tmp_path / "s" / "sweep.csv").set_index("exercise")
    assert len(table) == 6
    failed = table[table["status"] == "failed"]
    assert sorted(failed.index) == ["resisted_hamstring_flexion",
                                    "resisted_quadriceps_extension", "unilateral_leg_press"]
    assert failed["failure"].iloc[1:].str.startswith("reference refused: ").all()
    press = failed.loc["unilateral_leg_press", "failure"]
    assert press.startswith("five-bar: ")
    # the same refusal as gonioflow fivebar gives for this subject's leg, from the file
    ref = tmp_path / "s" / "references" / "02_unilateral_leg_press_ref.csv"
    with pytest.raises(SystemExit) as exc:
        main(["fivebar", str(ref), "--check", "--thigh-m", str(1.7 * 0.2405),
              "--leg-m", str(1.7 * 0.252)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert press.removeprefix("five-bar: ").split(" (t = ")[0] in err
    assert (tmp_path / "s" / "references" / "06_heel_slide_ref.csv").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("extra, message", [
    (["--heights", "1.9:1.5:0.1"], "stops before it starts"),
    (["--masses", "x"], "not a number"),
    (["--sex", "other"], "sexes"),
    (["--workers", "0"], "--workers: must be >= 1"),
    (["--executor", "dask"], "needs --scheduler"),
    (["--scheduler", "tcp://x:1", "--dask-local", "2"], "not both"),
    (["--path-tolerance-deg", "0"], "--path-tolerance-deg"),
    (["--foot-link-m", "-1"], "--foot-link-m"),
    (["--foot-link-m", "table1"], "--foot-link-m"),
    (["--chunk-size", "0"], "--chunk-size"),
    (["--connect-timeout-s", "0"], "--connect-timeout-s"),
    (["--connect-timeout-s", "nan"], "--connect-timeout-s"),
])
def test_bad_options_are_one_line_refusals(refs, tmp_path, capsys, extra, message):
    code, out = _sweep([refs[0], "-o", tmp_path / "x", *extra], capsys)
    assert code == 2
    assert out.err.startswith("error: ") and message in out.err
    assert len(out.err.strip().splitlines()) == 1 and not (tmp_path / "x").exists()


def test_existing_sweep_missing_reference_and_unreachable_scheduler(refs, tmp_path, capsys):
    one = ["--heights", "1.7", "--masses", "70", *FAST, "--executor", "serial"]
    assert _sweep([refs[0], "-o", tmp_path / "a", *one], capsys)[0] == 0
    code, out = _sweep([refs[0], "-o", tmp_path / "a", *one], capsys)
    assert code == 2 and "a sweep is already here" in out.err
    code, out = _sweep([tmp_path / "nope.csv", "-o", tmp_path / "b", *one], capsys)
    assert code == 2 and "nope.csv" in out.err and not (tmp_path / "b").exists()
    pytest.importorskip("distributed")
    code, out = _sweep([refs[0], "-o", tmp_path / "c", "--heights", "1.7", "--masses", "70",
                        "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                        "--connect-timeout-s", "0.5"], capsys)
    assert code == 2 and "127.0.0.1" in out.err and len(out.err.strip().splitlines()) == 1
    assert "within 0.5 s" in out.err  # the connect timeout ended the wait (not a hang)


def test_resume_refuses_a_changed_sidecar_or_gonioflow(refs, tmp_path, capsys):
    import shutil

    folder = tmp_path / "in"
    folder.mkdir()
    for suffix in (".csv", ".json"):
        shutil.copy(refs[0].with_suffix(suffix), folder / f"bend_ref{suffix}")
    ref = folder / "bend_ref.csv"
    one = ["--heights", "1.6,1.7", "--masses", "70", *FAST, "--executor", "serial",
           "--chunk-size", "1"]
    out = tmp_path / "s"
    assert _sweep([ref, "-o", out, *one], capsys)[0] == 0
    lines = (out / "results.jsonl").read_text().splitlines(keepends=True)
    (out / "results.jsonl").write_text(lines[0])                    # as if interrupted
    original = ref.with_suffix(".json").read_text()
    side = json.loads(original)
    side["limits"]["position_rad"]["q2"][0] += 1e-4  # narrower: a wider range is refused
    ref.with_suffix(".json").write_text(json.dumps(side))
    code, res = _sweep([ref, "-o", out, *one, "--resume"], capsys)
    assert code == 2 and "exercises[0].position_limits_rad[1][0] differs" in res.err
    ref.with_suffix(".json").write_text(original)
    definition = json.loads((out / "sweep.json").read_text())
    assert definition["gonioflow_version"] and definition["table_schema_version"] == 4
    definition["gonioflow_version"] = "0.0.1"
    (out / "sweep.json").write_text(json.dumps(definition))
    code, res = _sweep([ref, "-o", out, *one, "--resume"], capsys)
    assert code == 2 and "gonioflow_version differs" in res.err


def test_a_finished_sweep_resumed_keeps_its_exit_code_and_rebuilds_lost_outputs(
        tmp_path, capsys):
    out = tmp_path / "s"
    args = ["-o", out, "--heights", "1.7", "--masses", "70", "--executor", "serial"]
    assert _sweep(args, capsys)[0] == 1                            # NOT safe
    stamp = {p.name: p.stat().st_mtime_ns for p in (out / "references").iterdir()}
    code, res = _sweep(args, capsys)                               # refused, nothing rebuilt
    assert code == 2 and "already here" in res.err
    assert {p.name: p.stat().st_mtime_ns for p in (out / "references").iterdir()} == stamp
    code, res = _sweep([*args, "--resume"], capsys)
    assert code == 1 and "finished already" in res.out and "NOT safe" in res.out
    table = (out / "sweep.csv").read_bytes()
    (out / "summary.json").unlink()                                # as if cut short
    code, res = _sweep([*args, "--resume"], capsys)
    assert code == 1 and (out / "summary.json").is_file()
    assert (out / "sweep.csv").read_bytes() == table


def test_outputs_never_overwrite_inputs_and_bad_schedulers_write_nothing(refs, tmp_path,
                                                                          capsys):
    import shutil

    folder = tmp_path / "x"
    folder.mkdir()
    for suffix in (".csv", ".json"):
        shutil.copy(refs[0].with_suffix(suffix), folder / f"summary{suffix}")
    before = (folder / "summary.json").read_bytes()
    code, res = _sweep([folder / "summary.csv", "-o", folder, "--heights", "1.7", "--masses",
                        "70", "--executor", "serial"], capsys)
    assert code == 2 and "refusing to overwrite" in res.err
    assert (folder / "summary.json").read_bytes() == before
    assert not (folder / "sweep.json").exists()
    pytest.importorskip("distributed")
    code, res = _sweep([refs[0], "-o", tmp_path / "d", "--scheduler", "not an address"],
                       capsys)
    assert code == 2 and res.err.startswith("error: --scheduler")
    assert not (tmp_path / "d").exists()


def test_a_tampered_store_is_rejected_and_rerun_on_resume(refs, tmp_path, capsys):
    """Issue 14's attack: a hand-appended empty task and an edited torque are not trusted."""
    out = tmp_path / "t"
    args = [refs[0], "-o", out, "--heights", "1.5,1.7", "--masses", "60,80", *FAST,
            "--chunk-size", "2", "--executor", "serial"]
    assert _sweep(args, capsys)[0] == 0
    table = (out / "sweep.csv").read_bytes()
    results = out / "results.jsonl"
    lines = results.read_text().splitlines(keepends=True)
    assert len(lines) == 2
    edited = json.loads(lines[0])
    edited["rows"][0]["knee_torque_max_nm"] = 1.0                  # a hand-edited torque
    results.write_text(json.dumps(edited) + "\n" + lines[1] + '{"task": 2, "rows": []}\n')
    for name in ("summary.json", "report.html", "sweep.csv"):
        (out / name).unlink()                                       # as if never finished
    code, res = _sweep([*args, "--resume"], capsys)
    assert code == 0, res.err
    assert "2 stored task record(s) rejected" in res.err and "checksum" in res.err
    assert (out / "sweep.csv").read_bytes() == table               # the edit did not survive
    assert len(results.read_text().splitlines()) == 2


@pytest.fixture(scope="module")
def session_refs(tmp_path_factory):
    """The bundled session's references within Table 4's range (exercises 1, 2, 3, 6)."""
    from gonioflow.cli.files import bundled_session
    from gonioflow.cli.outputs import write_reference
    from gonioflow.ingest import read_recording
    from gonioflow.pipeline import angles_stage, reference_stage
    from gonioflow.synth import exercise

    folder = tmp_path_factory.mktemp("session_refs")
    _, cal, exercises = bundled_session()
    out = []
    for path in exercises:
        if not path.stem.startswith(("01", "02", "03", "06")):
            continue
        angles = angles_stage(read_recording(path), cal, cal_source="calibration.json")
        ref = reference_stage(angles.csv_text, source=path.name,
                              posture=exercise(path.stem.split("_", 1)[1]).posture)
        write_reference(ref, folder / f"{path.stem}_ref.csv", quiet=True)
        out.append(folder / f"{path.stem}_ref.csv")
    assert len(out) == 4
    return out


def test_design_range_corners_are_safe_with_friction_compensation(session_refs, tmp_path,
                                                                  capsys):
    # the issue's criterion, on the bundled session's references in Table 4's range; the
    # foot link is Table 1's 0.3278 m (passed here: another branch makes it the default)
    corners = ["--heights", "1.44,1.85", "--masses", "50,85", "--executor", "serial"]
    code, out = _sweep([*session_refs, "-o", tmp_path / "fc", *corners, *FAST], capsys)
    assert code == 0, out.err
    table = pd.read_csv(tmp_path / "fc" / "sweep.csv")
    assert len(table) == 16 and table["safe"].all() and (table["violations_count"] == 0).all()
    assert (table["ticks"] == table["reference_ticks"]).all()
    # the paper's law on the same cases: whole references replayed, the lag flagged
    code, out = _sweep([*session_refs, "-o", tmp_path / "paper", *corners, "--foot-link-m",
                        "0.3278"], capsys)
    assert code == 1 and "NOT safe" in out.out + out.err
    table = pd.read_csv(tmp_path / "paper" / "sweep.csv")
    assert (table["status"] == "completed").all() and not table["safe"].all()
    assert (table["ticks"] == table["reference_ticks"]).all()
    assert table["violation_kinds"].dropna().str.contains("tracking").all()
