"""The command line: help, version, logging, `ingest` output, and every refusal of bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
from helpers import opensignals_text, plux_header, sample
from helpers import run_cli as run

from gonioflow import __version__


def good_file(tmp_path, name="rec.txt"):
    head = {"AA": plux_header("AA", labels=("knee", "hip"))}
    rows = [[i, int(i in (3, 4, 8)), 30000 + i, 31000 - i] for i in range(10)]
    path = tmp_path / name
    path.write_bytes(opensignals_text(head, rows))
    return path


def test_version_and_help(capsys):
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and __version__ in out
    code, out, _ = run(["--help"], capsys)
    assert code == 0
    for command in ("ingest", "synth", "demo"):
        assert command in out
    code, out, _ = run(["ingest", "--help"], capsys)
    assert code == 0 and "--allow-truncated" in out and "--json" in out


def test_every_commands_help_reads_as_text(capsys):
    """Each command's --help (and plant serve's): exit 0, and no escape left from a format
    string ('%%': click prints help as written)."""
    code, out, _ = run(["--help"], capsys)
    commands = [[line.split()[0]] for line in out.split("Commands:")[1].splitlines()
                if line.strip()]
    assert len(commands) >= 14, commands
    for command in [*commands, ["plant", "serve"]]:
        code, text, err = run([*command, "--help"], capsys)
        assert code == 0, (command, err)
        assert "%%" not in text, command


def test_console_script_runs_as_a_real_process(tmp_path):
    path = good_file(tmp_path)
    exe = [sys.executable, "-m", "gonioflow.cli"]
    done = subprocess.run([*exe, "ingest", str(path), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["devices"][0]["n_samples"] == 10
    bad = subprocess.run([*exe, "ingest", str(tmp_path / "nope.txt")], capture_output=True,
                         text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip() == f"error: {tmp_path / 'nope.txt'}: no such file"
    assert "Traceback" not in bad.stderr


def test_ingest_summary_text_and_json(tmp_path, capsys):
    path = good_file(tmp_path)
    code, out, _ = run(["ingest", str(path)], capsys)
    assert code == 0
    assert "device AA (biosignalsplux" in out and "GONIO" in out and "events: 2" in out
    code, out, _ = run(["ingest", str(path), "--json"], capsys)
    s = json.loads(out)
    assert s["schema"] == "gonioflow.ingest.summary/1"
    assert [e["time_s"] for e in s["events"]] == [0.003, 0.008]
    assert s["devices"][0]["channels"][1] == {
        "number": 2, "label": "hip", "sensor": "GONIO", "resolution_bits": 16,
        "units": "counts", "sampling_rate_hz": 1000.0}


def test_ingest_json_reports_gaps_of_a_real_file(capsys):
    code, out, _ = run(["ingest", str(sample("sync_cable_light.txt")), "--json"], capsys)
    s = json.loads(out)
    gaps = s["devices"][0]["gaps"]
    assert code == 0 and gaps["count"] == 9 and gaps["dropped_samples"] == 11
    assert sum(p["dropped"] for p in gaps["positions"]) == 11


def test_export_csv_and_parquet(tmp_path, capsys):
    path = good_file(tmp_path)
    code, _, _ = run(["ingest", str(path), "-o", str(tmp_path / "out.csv")], capsys)
    assert code == 0
    df = pd.read_csv(tmp_path / "out.csv")
    assert list(df.columns) == ["time_s", "AA.knee_counts", "AA.hip_counts", "AA.DI"]
    assert df["AA.knee_counts"].tolist() == [30000 + i for i in range(10)]
    code, _, err = run(["ingest", str(path), "-o", str(tmp_path / "out.parquet"), "--units",
                        "deg"], capsys)
    assert code == 0 and "no GONIO channel" not in err
    pq = pd.read_parquet(tmp_path / "out.parquet")
    # degrees through the datasheet formula, computed here independently
    expected = (3 / 65535 * np.arange(30000, 30010) - 1.5) / (1.5 * 606e-5)
    np.testing.assert_allclose(pq["AA.knee_deg"], expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "out.parquet", "rec.txt"]
    # --device without -o: refused, it would pick nothing
    code, _, err = run(["ingest", str(path), "--device", "AA"], capsys)
    assert code == 2 and err.startswith("error: --device: picks the device to export")
    # a recording without a goniometer: --units deg converts nothing, and says so
    raw = tmp_path / "raw.txt"
    raw.write_bytes(path.read_bytes().replace(b'"GONIO"', b'"RAW"'))
    code, _, err = run(["ingest", str(raw), "-o", str(tmp_path / "raw.csv"), "--units", "deg"],
                       capsys)
    assert code == 0 and f"note: {raw} has no GONIO channel" in err
    assert "AA.knee_counts" in pd.read_csv(tmp_path / "raw.csv").columns


def test_file_type_is_judged_by_content(tmp_path, capsys):
    path = good_file(tmp_path, "odd_name.dat")
    code, out, _ = run(["ingest", str(path), "--json"], capsys)
    assert code == 0 and json.loads(out)["format"] == "opensignals-txt"


def test_verbosity_flags(tmp_path, capsys):
    path = good_file(tmp_path)
    code, out, err = run(["-v", "ingest", str(path)], capsys)
    assert code == 0 and "device AA" in out and "INFO: " in err and "1 device(s)" in err
    code, out, err = run(["-q", "ingest", str(path)], capsys)
    assert code == 0 and "device AA" in out and "INFO" not in err


def test_output_onto_the_input_is_refused_and_the_input_kept(tmp_path, capsys):
    path = good_file(tmp_path, "recording.csv")  # a recording with a .csv name
    before = path.read_bytes()
    code, _, err = run(["ingest", str(path), "-o", str(path)], capsys)
    assert code == 2 and "refusing to overwrite it" in err
    assert path.read_bytes() == before


def test_usage_errors_and_unwritable_outputs_are_one_line_exit_2(tmp_path, capsys):
    code, _, err = run(["ingest"], capsys)
    assert code == 2 and err.strip() == ("error: gonioflow ingest: Missing argument 'FILE'. "
                                         "(see --help)")
    (tmp_path / "afile").write_text("x")
    code, _, err = run(["ingest", str(good_file(tmp_path)), "-o",
                        str(tmp_path / "afile" / "x.csv")], capsys)
    assert code == 2 and "cannot be written" in err and err.count("\n") == 1


def test_export_one_device_of_two(tmp_path, capsys):
    head = {"AA": plux_header("AA", labels=("k",)),
            "BB": plux_header("BB", labels=("m",), position=1)}
    path = tmp_path / "two.txt"
    path.write_bytes(opensignals_text(head, [[i, 0, 10 + i, i, 0, 20 + i] for i in range(4)]))
    code, _, _ = run(["ingest", str(path), "--device", "BB", "-o", str(tmp_path / "b.csv")],
                     capsys)
    assert code == 0
    df = pd.read_csv(tmp_path / "b.csv")
    assert list(df.columns) == ["time_s", "BB.m_counts", "BB.DI"]
    assert df["BB.m_counts"].tolist() == [20, 21, 22, 23]
    code, _, err = run(["ingest", str(path), "--device", "CC", "-o", str(tmp_path / "c.csv")],
                       capsys)
    assert code == 2 and "no device 'CC'" in err


def _refusals(tmp_path):
    """(name, file content or None for special cases, expected message part)."""
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    good = opensignals_text(head, [[0, 0, 1, 2], [1, 0, 3, 4]])
    rate0 = {"AA": plux_header("AA", labels=("k", "h"), rate=0)}
    res14 = {"AA": plux_header("AA", labels=("k", "h"), resolution=14)}
    layout = {"AA": dict(plux_header("AA", labels=("k", "h")), column=["DI", "k", "h"])}
    rng = np.random.default_rng(3)
    garbage = bytes(rng.integers(0, 256, 3000, dtype=np.uint8))
    return [
        ("empty.txt", b"", "empty file"),
        ("header_only.txt", good.split(b"# EndOfHeader\n")[0] + b"# EndOfHeader\n",
         "header only: no data rows"),
        ("no_end.txt", good.replace(b"# EndOfHeader\n", b""), "missing '# EndOfHeader'"),
        ("bad_json.txt", good.replace(b'{"AA"', b'{AA', 1), "invalid JSON header"),
        ("layout.txt", opensignals_text(layout, [[0, 1, 2]]), "unknown device layout"),
        ("columns.txt", opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t\n"),
         "row has 3 columns, expected 4, line 5"),
        ("nonint.txt", opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3.5\t4\t\n"),
         "non-integer value '3.5', line 5"),
        ("range.txt", opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t70000\t\n"),
         "value 70000 outside 0..65535"),
        ("rate.txt", opensignals_text(rate0, [[0, 0, 1, 2]]), "sampling rate 0 must be > 0"),
        ("res.txt", opensignals_text(res14, [[0, 0, 1, 2]]), "unsupported resolution 14"),
        ("garbage.bin", garbage, "binary content of no known recording format"),
        ("notes.txt", b"hello, these are my notes\nnothing else\n", "unknown file type"),
        ("truncated.txt", opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t4\t\n2\t0\t5"),
         "last row is truncated"),
    ]


def test_every_refusal_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    cases = _refusals(tmp_path)
    h5 = tmp_path / "nogroups.h5"
    with h5py.File(h5, "w") as f:
        f.create_group("something").create_dataset("x", data=np.arange(3))
    (tmp_path / "folder").mkdir()
    special = [
        (tmp_path / "missing.txt", "no such file"),
        (tmp_path / "folder", "is a directory"),
        (h5, "HDF5 file without OpenSignals device groups"),
    ]
    for name, content, _ in cases:
        (tmp_path / name).write_bytes(content)
    targets = [(tmp_path / n, what) for n, _, what in cases] + special
    for path, what in targets:
        out_file = tmp_path / "out" / f"{path.stem}.csv"
        code, out, err = run(["ingest", str(path), "-o", str(out_file)], capsys)
        assert code == 2, (path, err)
        assert err.count("\n") == 1 and err.startswith(f"error: {path}: "), err
        assert what in err, (what, err)
        assert "Traceback" not in err and out == ""
        assert not out_file.exists()
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_allow_truncated_keeps_complete_rows_and_says_so(tmp_path, capsys):
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    path = tmp_path / "cut.txt"
    path.write_bytes(opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t4\t\n2\t0\t5"))
    code, out, _ = run(["ingest", str(path), "--allow-truncated", "-o", str(tmp_path / "o.csv")],
                       capsys)
    assert code == 0 and "1 truncated last row dropped" in out
    assert pd.read_csv(tmp_path / "o.csv")["AA.k_counts"].tolist() == [1, 3]


def test_bad_output_extension_is_refused(tmp_path, capsys):
    path = good_file(tmp_path)
    code, _, err = run(["ingest", str(path), "-o", str(tmp_path / "out.xlsx")], capsys)
    assert code == 2 and "must end in .csv or .parquet" in err
    assert not (tmp_path / "out.xlsx").exists()


def test_help_starts_without_pandas_or_matplotlib():
    """`gonioflow --help` (every command's short help) imports neither heavy library."""
    import subprocess
    import sys

    code = ("import sys\nfrom gonioflow.cli import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\nprint(sorted(m for m in ('pandas', 'matplotlib') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert "Commands:" in out and "sweep" in out and "tune" in out
    assert out.strip().splitlines()[-1] == "[]"


def test_finite_float_options_refuse_nan_and_infinity_in_one_line(capsys):
    # click's FloatRange alone lets "nan" through (every comparison with it is false)
    for value in ("nan", "inf", "0"):
        code, _, err = run(["plant", "serve", "--idle-timeout-s", value], capsys)
        assert code == 2 and err.count("\n") == 1 and "--idle-timeout-s" in err, value


def test_choices_are_the_librarys_postures_and_policies():
    from gonioflow.cli.reference import reference
    from gonioflow.cli.run import run as run_cmd
    from gonioflow.trajectories.posture import POSTURE_BACKREST_DEG
    from gonioflow.trajectories.rom import POLICIES

    for command in (reference, run_cmd):
        params = {p.name: p for p in command.params}
        assert list(params["posture"].type.choices) == list(POSTURE_BACKREST_DEG)
        assert list(params["rom_policy"].type.choices) == list(POLICIES)


def test_replay_and_run_share_the_replay_options_with_the_librarys_defaults():
    from gonioflow.cli.replay import replay
    from gonioflow.cli.run import run as run_cmd
    from gonioflow.replay.setup import ReplaySettings

    lib = ReplaySettings()
    for command in (replay, run_cmd):
        params = {p.name: p for p in command.params}
        assert (params["kp"].default, params["td_s"].default, params["path_tolerance_deg"].default,
                params["rom_margin_deg"].default, params["max_saturated_s"].default) == (
            lib.kp, lib.td_s, lib.path_tolerance_deg, lib.rom_margin_deg, lib.max_saturated_s)
        assert {"subject_height_m", "foot_link_m", "friction_compensation"} <= set(params)
