"""Events: rising edges against a plain loop, annotation sidecars, and read_recording's pickup."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import opensignals_text, plux_header
from hypothesis import given
from hypothesis import strategies as st

from gonioflow.errors import InputError
from gonioflow.ingest import read_recording
from gonioflow.ingest.events import parse_annotations, rising_edges


@given(st.lists(st.integers(0, 1), max_size=200))
def test_rising_edges_match_a_plain_loop(bits):
    line = np.array(bits, dtype=np.int64)
    expected = [i for i in range(1, len(bits)) if bits[i] == 1 and bits[i - 1] == 0]
    assert rising_edges(line).tolist() == expected


def test_annotations_parse_with_any_separator_and_comments():
    text = ("# MAC\tCHANNEL\tID\tSTART\tEND\n"
            "00:07:80:00:00:01\t1\t3\t12.5\t12.7\n"
            "00:07:80:00:00:01, 1, 1, 2.0, 2.0\n\n"
            "00:07:80:00:00:01;2;7;5.25;6\n")
    events = parse_annotations(text, source="a_EventsAnnotation.txt")
    assert [(e.time_s, e.end_s, e.label) for e in events] == [
        (2.0, 2.0, "1:1"), (5.25, 6.0, "2:7"), (12.5, 12.7, "1:3")]
    assert {e.source for e in events} == {"annotation"}


@pytest.mark.parametrize("text, what", [
    ("AA\t1\t2\t3\n", "4 fields, expected 5"),
    ("AA\t1\t2\t3\t4\nAA\t1\t2\tx\t4\n", "not a number"),
    ("AA\t1\t2\t5\t4\n", "not valid"),
])
def test_bad_annotations_are_refused_with_their_line(text, what):
    with pytest.raises(InputError, match=what) as exc:
        parse_annotations(text, source="s.txt")
    assert "line" in str(exc.value)


def test_sidecar_beside_a_recording_is_read(tmp_path):
    head = {"AA": plux_header("AA", labels=("k",))}
    rows = [[i, int(i == 5), 100] for i in range(10)]
    (tmp_path / "rec.txt").write_bytes(opensignals_text(head, rows))
    (tmp_path / "rec_EventsAnnotation.txt").write_text("AA\t1\t1\t0.002\t0.004\n")
    rec = read_recording(tmp_path / "rec.txt")
    assert [(e.source, e.time_s) for e in rec.events] == [("annotation", 0.002), ("DI", 0.005)]
    assert any("rec_EventsAnnotation.txt" in n for n in rec.notes)
