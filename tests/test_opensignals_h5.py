"""OpenSignals HDF5 reader: real files against their TXT twins and h5py, synthetic refusals."""

from __future__ import annotations

import io
from pathlib import Path

import h5py
import numpy as np
import pytest

from gonioflow.errors import InputError
from gonioflow.ingest import parse_recording, read_recording
from gonioflow.ingest.opensignals_h5 import NO_DEVICES, parse_opensignals_h5, parse_special

SAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "samples" / "opensignals"


def sample(name: str) -> Path:
    path = SAMPLES / name
    if not path.is_file():
        pytest.skip(f"sample {path} not available")
    return path


def assert_same_recording(h5rec, txtrec) -> None:
    """The H5 and TXT readings of one recording agree sample for sample."""
    assert [d.name for d in h5rec.devices] == [d.name for d in txtrec.devices]
    for a, b in zip(h5rec.devices, txtrec.devices, strict=True):
        assert a.family == b.family
        assert a.sampling_rate_hz == b.sampling_rate_hz
        assert a.position == b.position
        assert [(c.number, c.label, c.sensor, c.resolution_bits, c.units) for c in a.channels] == [
            (c.number, c.label, c.sensor, c.resolution_bits, c.units) for c in b.channels
        ]
        assert a.samples.dtype == np.int64
        assert a.samples.shape == b.samples.shape
        np.testing.assert_array_equal(a.samples, b.samples)
        np.testing.assert_array_equal(a.sample_index, b.sample_index)
        np.testing.assert_array_equal(a.time_s, b.time_s)
        assert a.digital.keys() == b.digital.keys() == {"DI"}
        np.testing.assert_array_equal(a.digital["DI"], b.digital["DI"])
        # nSeq itself may differ (H5 wraps at 65535, TXT counts on) but agrees modulo 2**16
        np.testing.assert_array_equal(a.nseq % 65536, b.nseq % 65536)
        assert a.gaps == b.gaps
    assert h5rec.events == txtrec.events
    assert h5rec.date == txtrec.date


# ---------------------------------------------------------------- real files


def test_sync_cable_light_h5_equals_txt() -> None:
    h5rec = read_recording(sample("sync_cable_light.h5"))
    txtrec = read_recording(sample("sync_cable_light.txt"))
    assert h5rec.format == "opensignals-h5"
    assert txtrec.format == "opensignals-txt"
    assert [d.name for d in h5rec.devices] == ["00:07:80:4D:2E:AD", "00:07:80:D8:A8:82"]
    assert_same_recording(h5rec, txtrec)
    # the recording has dropped samples and DI edges: the comparison above is not vacuous
    assert len(h5rec.gaps) > 0
    assert len(h5rec.events) > 0
    assert all(e.source == "DI" for e in h5rec.events)
    # the files disagree on the start time; each is kept as written
    assert h5rec.time == "15:28:36.90"
    assert txtrec.time == "15:28:36.301"
    assert any("position" in note for note in h5rec.notes)


def test_ecg_sample_h5_equals_txt() -> None:
    h5rec = parse_recording(sample("ecg_sample.h5").read_bytes(), source="ecg_sample.h5")
    txtrec = read_recording(sample("ecg_sample.txt"))
    assert_same_recording(h5rec, txtrec)
    assert h5rec.time == txtrec.time == "14:50:32.316"
    dev = h5rec.devices[0]
    assert (dev.sampling_rate_hz, dev.n_rows) == (200.0, 2370)
    assert dev.channels[0].sensor == "ECG"


def test_gon_h5_against_h5py() -> None:
    path = sample("GON.h5")
    rec = read_recording(path)
    assert len(rec.devices) == 1
    dev = rec.devices[0]
    with h5py.File(path, "r") as f:
        (name,) = list(f.keys())
        group = f[name]
        ch1 = group["raw/channel_1"][:, 0].astype(np.int64)
        ch2 = group["raw/channel_2"][:, 0].astype(np.int64)
        nseq = group["raw/nSeq"][:, 0].astype(np.int64)
        di = group["digital/digital_1"][:, 0].astype(np.int64)
    assert dev.name == name
    assert dev.family == "channeller"
    assert dev.sampling_rate_hz == 1000.0
    assert dev.n_rows == 29100
    assert [(c.number, c.label, c.sensor, c.resolution_bits) for c in dev.channels] == [
        (1, "PORT1_CHN1", "GONIO", 16),
        (2, "PORT2_CHN1", "GONIO", 16),
    ]
    assert dev.channels[0].special == {"SpO2": [80, 20, 5, 4, 3, 3]}
    np.testing.assert_array_equal(dev.samples[:, 0], ch1)
    np.testing.assert_array_equal(dev.samples[:, 1], ch2)
    np.testing.assert_array_equal(dev.digital["DI"], di)
    np.testing.assert_array_equal(dev.nseq, nseq)
    # independent unwrap of the 16-bit counter
    steps = (np.diff(nseq) - 1) % 65536 + 1
    np.testing.assert_array_equal(dev.sample_index, np.concatenate([[0], np.cumsum(steps)]))
    assert dev.nseq_bits == 16
    assert rec.date == "2018-7-4"
    assert rec.header["/"] == {"md5TXT": "13f3f0417ddfeef87a46294dd0ee586f"}
    # metadata is plain Python
    assert dev.metadata["channels"] == [1, 2]
    assert type(dev.metadata["nsamples"]) is int
    assert type(dev.metadata["sampling rate"]) is int


# ---------------------------------------------------------------- synthetic files


def make_h5(devices: dict[str, dict], root_attrs: dict | None = None) -> bytes:
    """An OpenSignals-like HDF5 file; groups are created in the dict's order.

    Each device spec: attrs (group attributes), nseq, channels {n: values}, di (optional),
    labels {n: label}, specials {n: str}.
    """
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.attrs.update(root_attrs or {})
        for name, spec in devices.items():
            g = f.create_group(name)
            attrs = {"device": "biosignalsplux", "sampling rate": 1000, "date": "2024-1-2",
                     "time": "10:0:0.5"}
            attrs["channels"] = list(spec["channels"])
            attrs["resolution"] = [16] * len(spec["channels"])
            attrs.update(spec.get("attrs", {}))
            g.attrs.update(attrs)
            g.create_dataset("raw/nSeq", data=np.asarray(spec["nseq"], "u2").reshape(-1, 1))
            for n, values in spec["channels"].items():
                ds = g.create_dataset(f"raw/channel_{n}",
                                      data=np.asarray(values, spec.get("dtype", "u2"))
                                      .reshape(-1, 1))
                ds.attrs["label"] = spec.get("labels", {}).get(n, f"CH{n}")
                ds.attrs["sensor"] = "GONIO"
                ds.attrs["special"] = spec.get("specials", {}).get(n, "{}")
            if "di" in spec:
                g.create_dataset("digital/digital_1",
                                 data=np.asarray(spec["di"], "u2").reshape(-1, 1))
    return buf.getvalue()


def simple(n: int = 4, **extra) -> dict:
    spec = {"nseq": list(range(n)), "channels": {1: [32768 + i for i in range(n)]},
            "di": [0] * n}
    spec.update(extra)
    return spec


def test_synthetic_roundtrip_via_read_recording(tmp_path: Path) -> None:
    path = tmp_path / "rec.h5"
    path.write_bytes(make_h5({"AA": simple(4, labels={1: "knee"}, di=[0, 1, 1, 0])}))
    rec = read_recording(path)
    dev = rec.devices[0]
    assert rec.format == "opensignals-h5"
    assert (rec.date, rec.time) == ("2024-1-2", "10:0:0.5")
    assert dev.channels[0].label == "knee"
    assert dev.samples[:, 0].tolist() == [32768, 32769, 32770, 32771]
    assert [(e.row, e.source, e.time_s) for e in rec.events] == [(1, "DI", 0.001)]
    assert rec.header == {"AA": dev.metadata}
    assert rec.notes == []


def test_not_hdf5_is_refused() -> None:
    junk = b"\x89HDF\r\n\x1a\n" + bytes(200)
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        parse_recording(junk, source="junk.h5")


def test_no_device_groups_is_refused() -> None:
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.create_dataset("data", data=np.arange(5))
        f.create_group("AA").create_dataset("raw/nSeq", data=np.arange(5, dtype="u2"))  # no chans
    with pytest.raises(InputError) as info:
        parse_opensignals_h5(buf.getvalue(), source="x.h5")
    assert info.value.what == NO_DEVICES


def test_rate_zero_is_refused() -> None:
    data = make_h5({"AA": simple(attrs={"sampling rate": 0})})
    with pytest.raises(InputError, match="sampling rate 0 must be > 0") as info:
        parse_opensignals_h5(data, source="x.h5")
    assert info.value.where == "device AA"


def test_unsupported_resolution_is_refused() -> None:
    data = make_h5({"AA": simple(attrs={"resolution": [14]})})
    with pytest.raises(InputError, match="unsupported resolution 14 bits"):
        parse_opensignals_h5(data, source="x.h5")


def test_mismatched_lengths_are_refused() -> None:
    spec = simple(5)
    spec["channels"] = {1: [1, 2, 3, 4, 5], 2: [1, 2, 3]}
    with pytest.raises(InputError, match="different lengths") as info:
        parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5")
    assert "raw/channel_2 has 3" in info.value.what


def test_di_length_mismatch_is_refused() -> None:
    with pytest.raises(InputError, match="digital/digital_1 has 3"):
        parse_opensignals_h5(make_h5({"AA": simple(4, di=[0, 1, 0])}), source="x.h5")


def test_value_outside_adc_range_is_refused() -> None:
    spec = simple(3, attrs={"resolution": [12]})
    spec["channels"] = {1: [0, 4095, 4096]}
    with pytest.raises(InputError, match=r"value 4096 outside 0\.\.4095") as info:
        parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5")
    assert info.value.where == "device AA, raw/channel_1 row 2"


def test_di_outside_zero_one_is_refused() -> None:
    with pytest.raises(InputError, match="DI value 2 outside 0..1"):
        parse_opensignals_h5(make_h5({"AA": simple(3, di=[0, 2, 0])}), source="x.h5")


def test_missing_listed_channel_is_refused() -> None:
    data = make_h5({"AA": simple(attrs={"channels": [1, 3], "resolution": [16, 16]})})
    with pytest.raises(InputError, match="raw/channel_3 is missing"):
        parse_opensignals_h5(data, source="x.h5")


def test_nseq_wrap_keeps_counting() -> None:
    spec = simple(4, nseq=[65534, 65535, 0, 1])
    dev = parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5").devices[0]
    assert dev.nseq.tolist() == [65534, 65535, 0, 1]
    assert dev.sample_index.tolist() == [0, 1, 2, 3]
    assert dev.gaps == []
    assert dev.nseq_bits == 16


def test_dropped_sample_gap_is_kept() -> None:
    spec = simple(5, nseq=[65533, 65534, 0, 1, 4])  # 65535 lost across the wrap, then 2 and 3
    dev = parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5").devices[0]
    assert dev.sample_index.tolist() == [0, 1, 3, 4, 7]
    assert [(g.after_row, g.dropped) for g in dev.gaps] == [(1, 1), (3, 2)]
    assert dev.dropped_samples == 3
    assert dev.time_s.tolist() == [0.0, 0.001, 0.003, 0.004, 0.007]


def test_position_attribute_orders_devices() -> None:
    data = make_h5({
        "AA": simple(attrs={"position": 1}),
        "BB": simple(attrs={"position": 0}),
    })
    rec = parse_opensignals_h5(data, source="x.h5")
    assert [d.name for d in rec.devices] == ["BB", "AA"]
    assert [d.position for d in rec.devices] == [0, 1]
    assert rec.notes == []


def test_without_position_devices_follow_creation_order() -> None:
    # h5py lists groups alphabetically (AA first); the writer created ZZ first
    data = make_h5({"ZZ": simple(), "AA": simple()})
    with h5py.File(io.BytesIO(data), "r") as f:
        assert list(f.keys()) == ["AA", "ZZ"]
    rec = parse_opensignals_h5(data, source="x.h5")
    assert [d.name for d in rec.devices] == ["ZZ", "AA"]
    assert [d.position for d in rec.devices] == [0, 1]
    assert any("no 'position' attribute" in n for n in rec.notes)


def test_noncontiguous_channels_follow_channels_attribute() -> None:
    spec = {"nseq": [0, 1], "channels": {4: [10, 11], 6: [20, 21], 7: [30, 31]}, "di": [0, 0],
            "labels": {4: "PORT4_CHN1", 6: "PORT6_CHN1", 7: "PORT7_CHN1"},
            "attrs": {"device": "channeller"}}
    dev = parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5").devices[0]
    assert [c.number for c in dev.channels] == [4, 6, 7]
    assert [c.label for c in dev.channels] == ["PORT4_CHN1", "PORT6_CHN1", "PORT7_CHN1"]
    assert dev.samples.tolist() == [[10, 20, 30], [11, 21, 31]]


def test_uint32_24_bit_channel() -> None:
    spec = simple(2, attrs={"resolution": [24]}, dtype="u4")
    spec["channels"] = {1: [0, (1 << 24) - 1]}
    dev = parse_opensignals_h5(make_h5({"AA": spec}), source="x.h5").devices[0]
    assert dev.samples.dtype == np.int64
    assert dev.samples[:, 0].tolist() == [0, 16777215]


def test_two_devices_events_sorted_by_time() -> None:
    data = make_h5({
        "AA": simple(4, di=[0, 0, 0, 1]),
        "BB": simple(4, di=[0, 1, 0, 0]),
    })
    rec = parse_opensignals_h5(data, source="x.h5")
    assert [(e.device, e.row) for e in rec.events] == [("BB", 1), ("AA", 3)]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("{u'SpO2': [80, 20, 5, 4, 3, 3]}", {"SpO2": [80, 20, 5, 4, 3, 3]}),
        ("{}", {}),
        ('{"a": 1}', {"a": 1}),
        ('{"on": true}', {"on": True}),
        (b"{u'x': u'y'}", {"x": "y"}),
        ("[1, 2]", {}),
        ("__import__('os')", {}),
        ("", {}),
        (None, {}),
    ],
)
def test_parse_special(text, expected) -> None:
    assert parse_special(text) == expected
