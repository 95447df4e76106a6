"""The OpenSignals text reader against real recordings and hand-built files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import opensignals_text, plux_header, sample

from gonioflow.errors import InputError
from gonioflow.ingest import parse_recording, read_recording


def _loadtxt(path):
    """An independent parse of the data rows (numpy's loadtxt) and of the JSON header."""
    lines = path.read_text().splitlines()
    header = json.loads(lines[1][2:])
    data = np.loadtxt(path, dtype=np.int64, comments="#", delimiter="\t",
                      usecols=range(sum(len(d["column"]) for d in header.values())))
    return header, np.atleast_2d(data)


@pytest.mark.parametrize("name", [
    "ecg_sample.txt", "sync_cable_light.txt", "eda_hot_surface.txt",
    "signal_sample_single_hub_cACC_2017_1_20.txt",
])
def test_real_files_match_an_independent_parse(name):
    path = sample(name)
    header, data = _loadtxt(path)
    rec = read_recording(path)
    assert rec.format == "opensignals-txt"
    ordered = sorted(header.items(), key=lambda kv: kv[1]["position"])
    assert [d.name for d in rec.devices] == [k for k, _ in ordered]
    col = 0
    for dev, (_, meta) in zip(rec.devices, ordered, strict=True):
        cols = meta["column"]
        block = data[:, col:col + len(cols)]
        col += len(cols)
        assert dev.family == meta["device"]
        assert dev.sampling_rate_hz == meta["sampling rate"]
        assert [c.label for c in dev.channels] == meta["label"]
        assert [c.sensor for c in dev.channels] == meta["sensor"]
        assert [c.number for c in dev.channels] == meta["channels"]
        analog = [j for j, c in enumerate(cols) if c not in ("nSeq", "DI", "I1", "I2", "O1", "O2")]
        np.testing.assert_array_equal(dev.samples, block[:, analog])
        np.testing.assert_array_equal(dev.nseq, block[:, cols.index("nSeq")])
        if "DI" in cols:
            np.testing.assert_array_equal(dev.digital["DI"], block[:, cols.index("DI")])
        assert dev.n_rows == data.shape[0]


def test_ecg_sample_facts():
    rec = read_recording(sample("ecg_sample.txt"))
    (dev,) = rec.devices
    assert (dev.name, dev.family) == ("00:07:80:3B:46:61", "biosignalsplux")
    assert dev.sampling_rate_hz == 200
    assert dev.channels[0].resolution_bits == 16 and dev.channels[0].sensor == "ECG"
    assert dev.n_rows == 2370
    assert dev.samples[0, 0] == 32452 and dev.samples[-1, 0] == 33192
    assert dev.gaps == [] and rec.events == []
    assert dev.duration_s == pytest.approx(2370 / 200)
    assert rec.date == "2017-1-17" and rec.time == "14:50:32.316"


def test_sync_cable_light_gaps_and_events():
    rec = read_recording(sample("sync_cable_light.txt"))
    a, b = rec.devices
    # Independent count: nSeq steps of the first device (it never wraps in this file).
    steps = np.diff(a.nseq)
    assert len(a.gaps) == int(np.sum(steps > 1)) == 9
    assert a.dropped_samples == int(np.sum(steps - 1)) == 11
    assert len(b.gaps) == 2 and b.dropped_samples == 2
    # Time follows nSeq: the last sample's time is its nSeq distance from the first.
    assert a.time_s[-1] == pytest.approx((a.nseq[-1] - a.nseq[0]) / 1000.0)
    # DI toggles every 2 s: a rising edge about every 4 s on each device, 7 each.
    for dev in (a, b):
        times = [e.time_s for e in rec.events if e.device == dev.name]
        assert len(times) == 7
        assert np.allclose(np.diff(times), 4.0, atol=0.1)
        for e in rec.events:
            if e.device == dev.name:
                assert dev.digital["DI"][e.row] == 1 and dev.digital["DI"][e.row - 1] == 0


def test_bitalino_layout_and_4bit_wrap():
    rec = read_recording(sample("eda_hot_surface.txt"))
    (dev,) = rec.devices
    assert dev.family == "bitalino_rev" and dev.nseq_bits == 4
    assert list(dev.digital) == ["I1", "I2", "O1", "O2"]
    assert [(c.number, c.label, c.resolution_bits) for c in dev.channels] == [(3, "A3", 10)]
    assert dev.nseq.max() == 15
    # 4-bit nSeq wraps 15 -> 0 every 16 rows: no gaps where every step is 1 modulo 16.
    assert np.all(np.diff(dev.nseq) % 16 == 1)
    assert dev.gaps == []
    np.testing.assert_array_equal(dev.sample_index, np.arange(dev.n_rows))


def test_channeller_noncontiguous_channels():
    rec = read_recording(sample("signal_sample_single_hub_cACC_2017_1_20.txt"))
    (dev,) = rec.devices
    assert [c.number for c in dev.channels] == [4, 6, 7]
    assert [c.sensor for c in dev.channels] == ["cACC"] * 3
    assert dev.channels[0].special == {"SpO2": [80, 40, 5, 4, 5, 5]}


def test_sensor_names_are_kept_whole_and_labels_map_by_header_order():
    head = {"AA": plux_header("AA", labels=("knee", "hip"))}
    head["AA"]["sensor"] = ["GONIO", "EDABITREV"]
    rec = parse_recording(opensignals_text(head, [[0, 0, 100, 200], [1, 0, 101, 201]]),
                          source="x.txt")
    dev = rec.devices[0]
    assert [c.sensor for c in dev.channels] == ["GONIO", "EDABITREV"]
    assert dev.samples[:, dev.channel("hip")].tolist() == [200, 201]


def test_two_devices_with_different_channel_counts_side_by_side():
    head = {
        "BB": plux_header("BB", labels=("x",), position=1, resolution=12),
        "AA": plux_header("AA", labels=("p", "q", "r"), position=0),
    }
    rows = [[i, i % 2, 10 + i, 20 + i, 30 + i, i, 0, 4000 + i] for i in range(5)]
    rec = parse_recording(opensignals_text(head, rows), source="two.txt")
    assert [d.name for d in rec.devices] == ["AA", "BB"]  # position order, not key order
    assert rec.devices[0].samples[:, 2].tolist() == [30, 31, 32, 33, 34]
    assert rec.devices[1].samples[:, 0].tolist() == [4000, 4001, 4002, 4003, 4004]
    assert rec.devices[1].channels[0].resolution_bits == 12
    assert [e.row for e in rec.events if e.device == "AA"] == [1, 3]


def test_both_first_line_variants_and_no_trailing_tab():
    head = {"AA": plux_header("AA", labels=("k",))}
    rows = [[0, 0, 5], [1, 0, 6]]
    for first in ("# OpenSignals Text File Format", "# OpenSignals Text File Format. Version 1"):
        for tab in (True, False):
            rec = parse_recording(opensignals_text(head, rows, first_line=first, trailing_tab=tab),
                                  source="x.txt")
            assert rec.devices[0].samples[:, 0].tolist() == [5, 6]


def test_biosignalsplux_counter_past_65535_does_not_wrap_and_gap_is_kept():
    head = {"AA": plux_header("AA", labels=("k",))}
    rows = [[65534, 0, 1], [65535, 0, 2], [65536, 0, 3], [65539, 0, 4]]
    dev = parse_recording(opensignals_text(head, rows), source="x.txt").devices[0]
    assert dev.sample_index.tolist() == [0, 1, 2, 5]
    assert [(g.after_row, g.dropped) for g in dev.gaps] == [(2, 2)]
    assert dev.time_s[-1] == pytest.approx(0.005)


@pytest.mark.parametrize("nseq, what", [
    ([0, 1, 2, 2, 3], "nSeq does not increase (2 then 2), device AA, line 7"),
    ([65534, 65535, 0, 1], "nSeq does not increase (65535 then 0), device AA, line 6"),
    ([998, 999, 0, 1], "nSeq does not increase (999 then 0), device AA, line 6"),
])
def test_text_counter_that_does_not_increase_is_refused(nseq, what):
    # biosignalsplux text files count on: a repeat or a drop back is a duplicated or spliced row
    head = {"AA": plux_header("AA", labels=("k",))}
    rows = [[n, 0, 5] for n in nseq]
    with pytest.raises(InputError) as exc:
        parse_recording(opensignals_text(head, rows), source="x.txt")
    assert str(exc.value) == f"x.txt: {what}"


def test_dataframe_view_has_time_and_named_columns():
    head = {"AA": plux_header("AA", labels=("knee", "hip"))}
    rows = [[0, 0, 32768, 1], [1, 1, 32768, 2], [3, 0, 32768, 3]]
    rec = parse_recording(opensignals_text(head, rows), source="x.txt")
    df = rec.to_dataframe()
    assert list(df.columns) == ["time_s", "AA.knee_counts", "AA.hip_counts", "AA.DI"]
    assert df["time_s"].tolist() == [0.0, 0.001, 0.003]
    deg = rec.to_dataframe(values="deg")
    # mid-scale 32768 is 0.0076 deg by the datasheet formula (0 deg at 32767.5)
    assert deg["AA.knee_deg"].iloc[0] == pytest.approx((3 / 65535 * 32768 - 1.5) / (1.5 * 606e-5))


@pytest.mark.parametrize("body, what, line", [
    ("0\t0\t1\t2\t\n1\t0\t1\t\n2\t0\t1\t2\t\n", "row has 3 columns, expected 4", 5),
    ("0\t0\t1\t2\t\n1\t0\t1\t2\t9\t\n2\t0\t1\t2\t\n", "row has 5 columns, expected 4", 5),
    ("0\t0\t1\t2\t\n1\t0\t1.5\t2\t\n", "non-integer value '1.5'", 5),
    ("0\t0\t1\t2\t\n1\t0\tabc\t2\t\n", "non-integer value 'abc'", 5),
    ("0\t0\t1\t2\t\n1\t0\t-4\t2\t\n", "negative value '-4'", 5),
    ("0\t0\t1\t2\t\n1\t0\t1e3\t2\t\n", "non-integer value '1e3'", 5),
    ("0\t0\t1\t2\t\n1\t0\t5.0\t2\t\n", "non-integer value '5.0'", 5),
    ("0\t0\t1\t2\t\n1\t0\t+5\t2\t\n", "non-integer value '+5'", 5),
    ("0\t0\t1\t2\t\n1\t0\t 7\t2\t\n", "non-integer value ' 7'", 5),
    ("0\t0\t1\t2\t\n1\t0\t99999999999999999999999\t2\t\n", "too large", 5),
    ("0\t0\t1\t2\t\n1\t0\t65536\t2\t\n", "outside 0..65535", 5),
    ("0\t0\t1\t2\t\n1\t2\t5\t2\t\n", "DI value 2 outside 0..1", 5),
    ("0\t0\t1\t2\t\n\n1\t0\t1\t2\t\n", "blank line between data rows", 5),
    ("0\t0\t1\t2\t\n1\t0\t\t2\t\n", "non-integer value ''", 5),
])
def test_bad_rows_are_refused_with_their_line(body, what, line):
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    with pytest.raises(InputError) as exc:
        parse_recording(opensignals_text(head, body), source="bad.txt")
    assert what in str(exc.value)
    assert f"line {line}" in str(exc.value)
    assert str(exc.value).startswith("bad.txt: ")


@pytest.mark.parametrize("tail", ["\n", "\n\n\n", "   \n", "\r\n\r\n"])
def test_blank_lines_at_the_end_are_not_rows(tail):
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    data = opensignals_text(head, [[0, 0, 1, 2], [1, 0, 3, 4]]) + tail.encode()
    assert parse_recording(data, source="x.txt").devices[0].samples.tolist() == [[1, 2], [3, 4]]


def test_crlf_rows_and_an_analog_channel_labelled_like_a_digital_line():
    head = {"AA": plux_header("AA", labels=("DI", "nSeqish"))}
    data = opensignals_text(head, [[0, 1, 10, 20], [1, 0, 11, 21]]).replace(b"\n", b"\r\n")
    dev = parse_recording(data, source="x.txt").devices[0]
    assert [c.label for c in dev.channels] == ["DI", "nSeqish"]
    assert dev.samples.tolist() == [[10, 20], [11, 21]] and dev.digital["DI"].tolist() == [1, 0]


def test_truncated_last_row_refused_then_allowed():
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    data = opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t4\t\n2\t0\t5")
    with pytest.raises(InputError, match=r"last row is truncated.*line 6"):
        parse_recording(data, source="t.txt")
    rec = parse_recording(data, source="t.txt", allow_truncated=True)
    assert rec.devices[0].samples.tolist() == [[1, 2], [3, 4]]
    assert any("1 truncated last row dropped" in n for n in rec.notes)
    # cut inside the last value: all columns there but no trailing tab, unlike every other row
    data = opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t4\t\n2\t0\t5\t6")
    with pytest.raises(InputError, match="truncated"):
        parse_recording(data, source="t.txt")
    # a file that ends without a newline but with a complete row is fine
    data = opensignals_text(head, "0\t0\t1\t2\t\n1\t0\t3\t4\t")
    assert parse_recording(data, source="t.txt").devices[0].n_rows == 2


@pytest.mark.parametrize("mutate, what", [
    (lambda h: h["AA"].update({"sampling rate": 0}), "sampling rate 0 must be > 0"),
    (lambda h: h["AA"].update({"sampling rate": -1000}), "must be > 0"),
    (lambda h: h["AA"].update({"resolution": [14, 16]}), "unsupported resolution 14"),
    (lambda h: h["AA"].update({"column": ["DI", "k", "h"]}), "unknown device layout"),
    (lambda h: h["AA"].update({"label": ["k"]}), "unknown device layout"),
    (lambda h: h["AA"].update({"resolution": [16, 16, 16]}), "unknown device layout"),
    (lambda h: h["AA"].update({"sampling rate": True}), "sampling rate True is not a number"),
    (lambda h: h["AA"].update({"label": ["k", "k"]}), "duplicate label k"),
    (lambda h: h["AA"].update({"channels": [1, 1]}), "duplicate channel number 1"),
    (lambda h: h["AA"].update({"channels": [0, 2]}), "channel number 0 is not a positive"),
    (lambda h: h["AA"].update({"label": ["k", None]}), "channel label None is not a name"),
    (lambda h: h["AA"].update({"device": None}), "device family None is not a name"),
])
def test_bad_headers_are_refused(mutate, what):
    head = {"AA": plux_header("AA", labels=("k", "h"))}
    mutate(head)
    with pytest.raises(InputError, match=what):
        parse_recording(opensignals_text(head, [[0, 0, 1, 2]]), source="h.txt")


def test_bitalino_resolution_devices_at_two_rates_and_duplicate_device_keys():
    bit = {"BB": {"sensor": ["EDA"], "column": ["nSeq", "I1", "I2", "O1", "O2", "A1"],
                  "channels": [1], "sampling rate": 1000, "label": ["A1"], "device": "bitalino_rev",
                  "resolution": [4, 1, 1, 1, 1, 16], "position": 0}}
    with pytest.raises(InputError, match="unsupported resolution 16 bits for a bitalino_rev"):
        parse_recording(opensignals_text(bit, [[0, 0, 0, 0, 0, 5]]), source="b.txt")
    two = {"AA": plux_header("AA", labels=("k",)),
           "BB": plux_header("BB", labels=("k",), rate=500, position=1)}
    with pytest.raises(InputError, match="different sampling rates"):
        parse_recording(opensignals_text(two, [[0, 0, 1, 0, 0, 1]]), source="t.txt")
    text = opensignals_text({"AA": plux_header("AA", labels=("k",))}, [[0, 0, 1]])
    doubled = text.replace(b'# {"AA": ', b'# {"AA": {"x": 1}, "AA": ', 1)
    with pytest.raises(InputError, match="names 'AA' twice"):
        parse_recording(doubled, source="d.txt")


def test_missing_end_of_header_invalid_json_and_header_only():
    good = opensignals_text({"AA": plux_header("AA", labels=("k",))}, [[0, 0, 1]])
    with pytest.raises(InputError, match="missing '# EndOfHeader'"):
        parse_recording(good.replace(b"# EndOfHeader\n", b""), source="x.txt")
    broken = good.replace(b'"sensor"', b'sensor', 1)
    with pytest.raises(InputError, match=r"invalid JSON header.*line 2"):
        parse_recording(broken, source="x.txt")
    as_list = good.replace(b'# {"AA": ', b'# [{"AA": ', 1).replace(b"}}\n# End", b"}}]\n# End")
    with pytest.raises(InputError, match=r"must map each device.*line 2"):
        parse_recording(as_list, source="x.txt")
    header_only = good.split(b"# EndOfHeader\n")[0] + b"# EndOfHeader\n"
    with pytest.raises(InputError, match="header only: no data rows"):
        parse_recording(header_only, source="x.txt")
