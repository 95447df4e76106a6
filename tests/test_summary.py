"""The ingest summary: keys and values checked against the recording they describe."""

from __future__ import annotations

import json

import numpy as np
from helpers import sample

from gonioflow.ingest import read_recording
from gonioflow.ingest.summary import format_summary, summarize


def test_summary_of_a_real_file_agrees_with_the_recording():
    rec = read_recording(sample("signal_sample_single_hub_cACC_2017_1_20.txt"))
    s = json.loads(json.dumps(summarize(rec)))  # JSON-ready
    assert set(s) == {"schema", "file", "format", "date", "time", "rescaled", "duration_s",
                      "devices", "events", "notes"}
    (d,) = s["devices"]
    assert d["n_samples"] == rec.devices[0].n_rows == 30450
    assert [c["number"] for c in d["channels"]] == [4, 6, 7]
    assert d["duration_s"] == np.round(30450 / 1000, 6)
    text = format_summary(s)
    assert "channeller" in text and "PORT6_CHN1" in text and "gaps: none" in text
