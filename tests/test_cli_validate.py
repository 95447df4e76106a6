"""``gonioflow validate-model``: the Table 5 table, its JSON, the plots, and the refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli as run

from gonioflow.sim.validation import run_table5


def test_table_beside_the_papers(capsys):
    code, out, err = run(["validate-model", "--duration-s", "3"], capsys)
    assert code == 0, err
    rows = {line.split()[0]: line for line in out.splitlines()
            if line[:2].rstrip() in ("A1", "A2", "A3", "B1", "B2", "B3", "C1", "C2", "C3",
                                      "D", "E")}
    assert len(rows) == 11
    for name, row in rows.items():
        ours, paper = row.split("|")
        expected = "held" if name[0] in "AC" else "fell"
        assert ours.split()[-1] == expected and paper.split()[-1] == expected
        assert "differs" not in row
    assert "8683" in rows["B1"] and "2004" in rows["B2"] and "454.2" in rows["E"]
    assert rows["C3"].split()[2] == "(0,-90,90)*"
    assert "Table 5 prints C3 from (-90,0,90)" in out
    assert "11 of 11 outcomes match Table 5" in out
    assert "hold 3 s" in out or "for 3 s" in out
    assert "controller compute time per tick" in out


def test_json_has_stable_keys_and_the_same_numbers(capsys):
    code, out, _ = run(["validate-model", "--duration-s", "2", "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert sorted(doc) == ["all_match", "controller_model", "duration_s", "fall_threshold_deg",
                           "hold_tolerance_deg", "outcomes_matching_paper", "parameters",
                           "substeps", "trials", "ts_s"]
    assert doc["all_match"] is True and doc["outcomes_matching_paper"] == 11
    assert doc["duration_s"] == 2.0 and doc["ts_s"] == 0.02 and doc["substeps"] == 4
    assert doc["parameters"]["lengths_m"] == [0.4607, 0.4755, 0.3278]
    assert doc["parameters"]["torque_limits_nm"] == [768.458, 371.377, 102.689]
    trials = {t["trial"]: t for t in doc["trials"]}
    assert list(trials) == ["A1", "A2", "A3", "B1", "B2", "B3", "C1", "C2", "C3", "D", "E"]
    assert sorted(trials["A1"]) == ["backrest_deg", "compute_mean_us", "initial_deg",
                                    "ise_deg2", "matches_paper", "max_abs_error_deg", "mode",
                                    "mode_label", "outcome", "paper", "saturated", "trial"]
    direct = {r.trial.name: r for r in run_table5(duration_s=2.0)}
    for name, t in trials.items():
        np.testing.assert_allclose(t["ise_deg2"], direct[name].ise_deg2, rtol=1e-12, atol=0)
        assert t["outcome"] == direct[name].outcome
    assert trials["C3"]["initial_deg"] == [0.0, -90.0, 90.0]
    assert trials["C3"]["paper"]["initial_deg"] == [-90.0, 0.0, 90.0]


def test_plots_per_trial(tmp_path, capsys):
    out_dir = tmp_path / "plots"
    code, out, err = run(["validate-model", "--duration-s", "1", "-o", str(out_dir)], capsys)
    assert code == 0, err
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted(f"{n}.png" for n in ("A1", "A2", "A3", "B1", "B2", "B3", "C1", "C2",
                                                 "C3", "D", "E"))
    assert all((out_dir / n).read_bytes()[:4] == b"\x89PNG" for n in names)
    assert f"11 plots written to {out_dir}" in out


def test_an_outcome_that_differs_exits_1(capsys):
    # 0.1 s is too short for anything to fall 10 degrees: B, D and E only drift
    code, out, err = run(["validate-model", "--duration-s", "0.1"], capsys)
    assert code == 1
    assert err.strip() == "error: 5 of 11 outcomes differ from Table 5"
    assert "6 of 11 outcomes match Table 5" in out
    assert sum("<- differs" in line for line in out.splitlines()) == 5


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "0.01", "1e9"])
def test_bad_duration_is_refused_in_one_line(value, capsys):
    code, out, err = run(["validate-model", "--duration-s", value], capsys)
    assert code == 2 and out == ""
    assert err.startswith("error: --duration-s: must be a number of seconds")
    assert len(err.strip().splitlines()) == 1


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "plots"
    target.write_text("not a folder")
    code, out, err = run(["validate-model", "-o", str(target)], capsys)
    assert code == 2 and out == ""
    assert err.strip() == f"error: {target}: exists and is not a folder"
    assert target.read_text() == "not a folder"


def test_help(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0 and "validate-model" in out
    code, out, _ = run(["validate-model", "--help"], capsys)
    assert code == 0
    for option in ("--duration-s", "--json", "--output"):
        assert option in out
