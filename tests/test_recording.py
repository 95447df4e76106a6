"""The Recording types: time axis, gaps, lookups and the DataFrame view."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.recording import Channel, Device, Recording


def _dev(name, index, values, rate=1000.0):
    return Device(name, "biosignalsplux", rate, [Channel(1, "knee", "GONIO", 16)],
                  np.array(values, dtype=np.int64).reshape(-1, 1), np.array(index),
                  digital={"DI": np.zeros(len(index), dtype=np.int64)})


def test_time_gaps_and_duration():
    dev = _dev("AA", [0, 1, 2, 5, 6, 9], [1, 2, 3, 4, 5, 6], rate=500.0)
    assert dev.time_s.tolist() == [0.0, 0.002, 0.004, 0.01, 0.012, 0.018]
    assert [(g.after_row, g.dropped, g.time_s) for g in dev.gaps] == [(2, 2, 0.004),
                                                                      (4, 2, 0.012)]
    assert dev.dropped_samples == 4
    assert dev.duration_s == pytest.approx(10 / 500.0)
    assert dev.channel("knee") == 0
    with pytest.raises(KeyError):
        dev.channel("hip")


def test_dataframe_adds_a_time_column_for_a_device_with_other_gaps():
    a = _dev("AA", [0, 1, 2], [1, 2, 3])
    b = _dev("BB", [0, 2, 3], [4, 5, 6])
    rec = Recording([a, b], "opensignals-txt", "x.txt")
    df = rec.to_dataframe()
    assert list(df.columns) == ["time_s", "AA.knee_counts", "AA.DI", "BB.time_s",
                                "BB.knee_counts", "BB.DI"]
    assert df["BB.time_s"].tolist() == [0.0, 0.002, 0.003]
    assert rec.device("BB") is b and len(rec.gaps) == 1
    with pytest.raises(KeyError, match="devices: AA, BB"):
        rec.device("CC")


def test_dataframe_refuses_devices_of_different_lengths():
    rec = Recording([_dev("AA", [0, 1], [1, 2]), _dev("BB", [0], [3])], "edf+", "x.edf")
    with pytest.raises(ValueError, match="different numbers of rows"):
        rec.to_dataframe()
