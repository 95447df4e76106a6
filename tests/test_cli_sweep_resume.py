"""``gonioflow sweep --resume`` alone resumes the stored sweep (issue 12, item 9)."""

from __future__ import annotations

import json

import pytest
from helpers import short_reference_csv

from gonioflow.cli import main

SMALL = ["--heights", "1.5,1.7", "--masses", "60,80", "--kp", "120,150",
         "--foot-link-m", "0.3278", "--friction-compensation", "--chunk-size", "1"]


def _sweep(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", *map(str, args)])
    return exc.value.code, capsys.readouterr()


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return short_reference_csv(tmp_path_factory.mktemp("refs"), name="bend")


def _cut(out, keep):
    """An interrupted sweep: the first ``keep`` stored tasks, no table, summary or report."""
    results = out / "results.jsonl"
    results.write_text("".join(results.read_text().splitlines(keepends=True)[:keep]))
    for name in ("sweep.csv", "sweep.parquet", "summary.json", "report.html"):
        (out / name).unlink()


def test_resume_alone_takes_the_stored_definition(ref, tmp_path, capsys):
    whole = tmp_path / "whole"
    code, res = _sweep([ref, "-o", whole, *SMALL, "--executor", "serial"], capsys)
    assert code == 0, res.err
    out = tmp_path / "cut"
    code, _ = _sweep([ref, "-o", out, *SMALL, "--executor", "serial"], capsys)
    _cut(out, 3)
    # nothing but the folder: the references, axes, settings and chunking are the stored ones
    code, res = _sweep(["-o", out, "--resume", "--executor", "serial"], capsys)
    assert code == 0, res.err
    assert "8 cases in 8 tasks" in res.out and "3 cases stored already" in res.out
    assert (out / "sweep.csv").read_bytes() == (whole / "sweep.csv").read_bytes()
    stored = json.loads((out / "sweep.json").read_text())
    assert stored["axes"]["kp"] == [120.0, 150.0] and stored["chunk_size"] == 1


def test_axes_given_with_resume_must_be_the_stored_ones(ref, tmp_path, capsys):
    out = tmp_path / "s"
    code, _ = _sweep([ref, "-o", out, *SMALL, "--executor", "serial"], capsys)
    _cut(out, 2)
    for extra, option in [(["--heights", "1.5,1.8"], "--heights"), (["--kp", "150"], "--kp"),
                          (["--sex", "male"], "--sex")]:
        code, res = _sweep(["-o", out, "--resume", *extra], capsys)
        assert code == 2 and res.err.count("\n") == 1, res.err
        assert res.err.startswith(f"error: {option}: differs from the sweep stored in"), res.err
    assert not (out / "sweep.csv").exists()           # nothing was run
    # the same axes given again are accepted; a changed setting is the store's refusal
    code, res = _sweep(["-o", out, "--resume", "--path-tolerance-deg", "3"], capsys)
    assert code == 2 and "--resume needs the same sweep" in res.err
    code, res = _sweep(["-o", out, "--resume", "--heights", "1.5,1.7", "--kp", "120,150",
                        "--executor", "serial"], capsys)
    assert code == 0, res.err
    assert "2 cases stored already" in res.out


def test_resume_alone_without_a_stored_sweep_is_refused(tmp_path, capsys):
    code, res = _sweep(["-o", tmp_path / "none", "--resume"], capsys)
    assert code == 2 and "no sweep to resume here" in res.err


@pytest.mark.parametrize("field", ["heights_m", "kp"])
def test_a_stored_axis_that_is_not_numbers_is_a_one_line_refusal(ref, tmp_path, capsys, field):
    """Found by replacing each value of a sweep.json: "x" was an internal error (ValueError)."""
    out = tmp_path / "s"
    code, res = _sweep([ref, "-o", out, "--heights", "1.7", "--masses", "70", "--executor",
                        "serial"], capsys)
    assert code in (0, 1), res.err
    doc = json.loads((out / "sweep.json").read_text())
    doc["axes"][field] = "x"
    (out / "sweep.json").write_text(json.dumps(doc))
    code, res = _sweep(["-o", out, "--resume", "--executor", "serial"], capsys)
    assert code == 2 and len(res.err.strip().splitlines()) == 1, res.err
    assert "its axes are not a sweep's" in res.err and f"{field} must be" in res.err
    assert "internal error" not in res.err
