"""Reference outputs: CSV, Parquet, MAT, JSON read back with independent readers."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.io import loadmat

from gonioflow.errors import InputError
from gonioflow.reference_io import (
    REFERENCE_COLUMNS,
    parse_reference_csv,
    reference_bytes,
    sidecar_path,
)
from gonioflow.trajectories.reference import build_reference


@pytest.fixture(scope="module")
def ref():
    t = np.arange(0, 3, 0.02)
    return build_reference(t, np.stack([5 + 0 * t, 20 + 15 * np.sin(np.pi * t / 3) ** 2,
                                        0 * t], axis=1), posture="supine")


def test_every_format_holds_the_same_numbers(ref):
    expected = np.column_stack([ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2])
    csv = pd.read_csv(io.BytesIO(reference_bytes(ref, ".csv")))
    assert list(csv.columns) == REFERENCE_COLUMNS
    np.testing.assert_allclose(csv.to_numpy(), expected, atol=1e-9)
    pq = pd.read_parquet(io.BytesIO(reference_bytes(ref, ".parquet")))
    np.testing.assert_array_equal(pq.to_numpy(), expected)
    mat = loadmat(io.BytesIO(reference_bytes(ref, ".mat")))
    assert float(mat["Ts"][0, 0]) == 0.02
    np.testing.assert_array_equal(np.column_stack([mat[c][:, 0] for c in REFERENCE_COLUMNS]),
                                  expected)
    doc = json.loads(reference_bytes(ref, ".JSON"))
    assert doc["Ts"] == 0.02 and doc["sidecar"]["backrest_deg"] == 180.0
    np.testing.assert_allclose(doc["columns"]["q2_rad"], ref.q_rad[:, 1], atol=1e-9)


def test_sidecar_names_and_bad_extensions(ref):
    assert sidecar_path(Path("a/ref.mat")) == Path("a/ref.json")
    assert sidecar_path(Path("a/ref.json")) == Path("a/ref.sidecar.json")
    with pytest.raises(InputError, match="unsupported output '.xlsx'"):
        reference_bytes(ref, ".xlsx")


def test_parse_reference_csv_refusals(ref):
    text = reference_bytes(ref, ".csv").decode()
    assert parse_reference_csv(text, source="r.csv").shape == (len(ref.time_s), 10)
    with pytest.raises(InputError, match="missing column"):
        parse_reference_csv(text.replace("q3_rad,", "q4_rad,", 1), source="r.csv")
    lines = text.splitlines()
    lines[3] = lines[2]  # a repeated time: named at its line (the header is line 1)
    with pytest.raises(InputError, match="strictly increase, line 4$"):
        parse_reference_csv("\n".join(lines), source="r.csv")


@pytest.mark.parametrize("suffix, where", [(".csv", "line 4"), (".parquet", "row 3"),
                                           (".json", "row 3")])
def test_a_step_off_the_robots_period_is_named_where_it_first_is(ref, suffix, where):
    """The first sample not 0.02 s after the one before it: at its line (CSV) or row, even when
    a later step is worse."""
    from dataclasses import replace

    from gonioflow.reference_io import parse_reference_file, sidecar_text

    t = ref.time_s.copy()
    t[2:] += 0.01          # the third sample 0.03 s after the second
    t[50:] += 0.05         # a worse step further on
    bad = replace(ref, time_s=t)
    with pytest.raises(InputError, match=rf"found a step of 0\.03 s, {where}$"):
        parse_reference_file(reference_bytes(bad, suffix), suffix, sidecar_text(ref),
                             source=f"r{suffix}", sidecar_source="r.json", dt_s=0.02)
