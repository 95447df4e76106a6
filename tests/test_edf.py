"""EDF/EDF+ reader: the OpenSignals export against an independent decoding, synthetic files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gonioflow.errors import InputError
from gonioflow.ingest import parse_recording, read_recording
from gonioflow.ingest.edf import edf_physical_values, parse_edf

SAMPLES = Path(__file__).resolve().parents[1].parent / "shared" / "samples" / "opensignals"
EDF_SAMPLE = SAMPLES / "supine_1min.edf"

needs_sample = pytest.mark.skipif(not EDF_SAMPLE.is_file(), reason="supine_1min.edf not available")


# ---------------------------------------------------------------- the real export


@needs_sample
def test_supine_header_facts() -> None:
    data = EDF_SAMPLE.read_bytes()
    # independent reading of the fixed header
    assert data[236:244].strip() == b"60"
    assert data[244:252].strip() == b"1"
    assert data[252:256].strip() == b"2"
    rec = read_recording(EDF_SAMPLE)
    assert rec.format == "edf+"
    assert rec.header["n_records"] == 60
    assert rec.header["record_duration_s"] == 1.0
    assert rec.header["reserved"] == "EDF+C"
    assert (rec.date, rec.time) == ("16.03.20", "19.15.24")
    assert len(rec.devices) == 1
    dev = rec.devices[0]
    assert dev.name == "00:07:80:4D:2E:AD"
    assert dev.family == "biosignalsplux"
    assert dev.metadata["firmware version"] == 773
    assert dev.sampling_rate_hz == 1000.0
    assert dev.n_rows == 60000
    assert dev.nseq is None
    np.testing.assert_array_equal(dev.sample_index, np.arange(60000))
    assert dev.duration_s == 60.0
    (ch,) = dev.channels
    assert (ch.number, ch.label, ch.sensor, ch.resolution_bits, ch.units) == (
        1, "ECG", "ECG", None, "edf-digital"
    )
    assert ch.special["physical_dimension"] == "mV"
    assert (ch.special["physical_min"], ch.special["physical_max"]) == (-1.47, 1.47)
    assert (ch.special["digital_min"], ch.special["digital_max"]) == (0, 32767)


@needs_sample
def test_supine_samples_match_independent_decoding() -> None:
    data = EDF_SAMPLE.read_bytes()
    ns = int(data[252:256])
    header_bytes = 256 * (ns + 1)
    spr = [int(data[256 + 216 * ns + 8 * i : 256 + 216 * ns + 8 * (i + 1)]) for i in range(ns)]
    assert spr == [1000, 57]
    raw = np.frombuffer(data, dtype="<i2", offset=header_bytes).reshape(60, sum(spr))
    expected = raw[:, : spr[0]].reshape(-1).astype(np.int64)
    dev = parse_edf(data, source="supine_1min.edf").devices[0]
    assert dev.samples.dtype == np.int64
    assert dev.samples.shape == (60000, 1)
    np.testing.assert_array_equal(dev.samples[:, 0], expected)
    # the annotation signal holds only the time-keeping TALs "+<r>\x14\x14": no events
    for r in range(60):
        assert raw[r, spr[0]:].tobytes().startswith(b"+%d\x14\x14\x00" % r)


@needs_sample
def test_supine_flagged_as_rescaled_and_dated_at_export() -> None:
    rec = read_recording(EDF_SAMPLE)
    assert rec.rescaled is True
    assert rec.events == []
    text = " ".join(rec.notes)
    assert "calibration" in text
    assert "0..32767" in text
    assert "export date" in text


@needs_sample
def test_supine_physical_conversion() -> None:
    dev = read_recording(EDF_SAMPLE).devices[0]
    ch = dev.channels[0]
    mv = edf_physical_values(ch, dev.samples[:, 0])
    np.testing.assert_allclose(edf_physical_values(ch, np.array([0, 32767])), [-1.47, 1.47])
    assert mv.min() >= -1.47
    assert mv.max() <= 1.47


# ---------------------------------------------------------------- synthetic files


def field(text: str, width: int) -> bytes:
    return text.ljust(width)[:width].encode("ascii")


def make_edf(
    signals: list[dict],
    records: list[list[np.ndarray | bytes]],
    *,
    duration: str = "1",
    n_records: str | None = None,
    reserved: str = "EDF+C",
    recording: str = "Startdate X X X X",
    header_bytes: str | None = None,
) -> bytes:
    """EDF bytes. Each signal: label, transducer, spr, and optional pmin/pmax/dmin/dmax/prefilter.

    ``records[r][i]`` is signal i's data in record r: int16 values or annotation bytes.
    """
    ns = len(signals)
    head = (
        field("0", 8) + field("X X X X", 80) + field(recording, 80) + field("01.02.24", 8)
        + field("10.11.12", 8) + field(header_bytes or str(256 * (ns + 1)), 8)
        + field(reserved, 44) + field(n_records or str(len(records)), 8)
        + field(duration, 8) + field(str(ns), 4)
    )

    def col(key: str, width: int, default: str) -> bytes:
        return b"".join(field(str(s.get(key, default)), width) for s in signals)

    head += (
        col("label", 16, "") + col("transducer", 80, "") + col("dim", 8, "uV")
        + col("pmin", 8, "-100") + col("pmax", 8, "100") + col("dmin", 8, "-32768")
        + col("dmax", 8, "32767") + col("prefilter", 80, "") + col("spr", 8, "1")
        + col("reserved", 32, "")
    )
    body = b""
    for rec in records:
        for sig, part in zip(signals, rec, strict=True):
            if isinstance(part, bytes):
                assert len(part) <= 2 * sig["spr"]
                body += part.ljust(2 * sig["spr"], b"\x00")
            else:
                arr = np.asarray(part, dtype="<i2")
                assert arr.size == sig["spr"]
                body += arr.tobytes()
    return head + body


ANN = {"label": "EDF Annotations", "spr": 30, "pmin": "-1", "pmax": "1"}


def two_record_file(**kwargs) -> bytes:
    signals = [{"label": "GON1", "spr": 3}, {"label": "GON2", "spr": 3}]
    records = [[[1, 2, 3], [10, 20, 30]], [[4, 5, 6], [40, 50, 60]]]
    return make_edf(signals, records, **kwargs)


def test_synthetic_two_signals_via_dispatch() -> None:
    rec = parse_recording(two_record_file(), source="x.edf")
    assert rec.format == "edf+"
    dev = rec.devices[0]
    assert dev.name == "edf"
    assert dev.family == "edf"
    assert dev.sampling_rate_hz == 3.0
    assert [c.label for c in dev.channels] == ["GON1", "GON2"]
    assert [c.number for c in dev.channels] == [1, 2]
    assert dev.samples.tolist() == [[1, 10], [2, 20], [3, 30], [4, 40], [5, 50], [6, 60]]
    assert dev.sample_index.tolist() == [0, 1, 2, 3, 4, 5]
    assert (rec.date, rec.time) == ("01.02.24", "10.11.12")
    # not an OpenSignals export: no claim about the export date
    assert not any("export date" in n for n in rec.notes)
    assert any("edf-digital" in n or "EDF digital" in n for n in rec.notes)


def test_record_duration_sets_rate() -> None:
    dev = parse_edf(two_record_file(duration="0.5"), source="x.edf").devices[0]
    assert dev.sampling_rate_hz == 6.0


def test_annotations_become_events() -> None:
    signals = [{"label": "GON", "spr": 2}, ANN]
    records = [
        [[1, 2], b"+0\x14\x14\x00+0.5\x150.25\x14button\x14\x00"],
        [[3, 4], b"+1\x14\x14\x00+1.5\x14start\x14second\x14\x00"],
    ]
    rec = parse_edf(make_edf(signals, records), source="x.edf")
    assert [(e.time_s, e.end_s, e.label, e.source) for e in rec.events] == [
        (0.5, 0.75, "button", "annotation"),
        (1.5, None, "start", "annotation"),
        (1.5, None, "second", "annotation"),
    ]
    assert rec.devices[0].samples[:, 0].tolist() == [1, 2, 3, 4]
    assert len(rec.devices[0].channels) == 1  # the annotation signal is not a channel


def test_edf_plus_d_places_records_at_their_onsets() -> None:
    signals = [{"label": "GON", "spr": 2}, ANN]
    records = [[[1, 2], b"+0\x14\x14\x00"], [[3, 4], b"+3\x14\x14\x00"]]
    dev = parse_edf(make_edf(signals, records, reserved="EDF+D"), source="x.edf").devices[0]
    assert dev.sample_index.tolist() == [0, 1, 6, 7]
    assert [(g.after_row, g.dropped) for g in dev.gaps] == [(1, 4)]


def test_edf_plus_d_overlap_is_refused() -> None:
    signals = [{"label": "GON", "spr": 2}, ANN]
    records = [[[1, 2], b"+0\x14\x14\x00"], [[3, 4], b"+0.5\x14\x14\x00"]]
    with pytest.raises(InputError, match="overlaps"):
        parse_edf(make_edf(signals, records, reserved="EDF+D"), source="x.edf")


def test_devices_grouped_by_transducer_mac() -> None:
    signals = [
        {"label": "A", "spr": 2, "transducer": "00:07:80:00:00:01,773", "prefilter": "3,16"},
        {"label": "B", "spr": 4, "transducer": "00:07:80:00:00:02,773", "prefilter": "1,16"},
    ]
    records = [[[1, 2], [5, 6, 7, 8]]]
    rec = parse_edf(
        make_edf(signals, records, recording="Startdate X PluxFile X ['channeller']"),
        source="x.edf",
    )
    assert [(d.name, d.sampling_rate_hz, d.n_rows) for d in rec.devices] == [
        ("00:07:80:00:00:01", 2.0, 2), ("00:07:80:00:00:02", 4.0, 4),
    ]
    assert [d.family for d in rec.devices] == ["channeller", "channeller"]
    assert [d.channels[0].number for d in rec.devices] == [3, 1]
    assert any("export date" in n for n in rec.notes)


def test_different_rates_in_one_device_are_refused() -> None:
    signals = [{"label": "A", "spr": 2}, {"label": "B", "spr": 4}]
    with pytest.raises(InputError, match="EDF signals at different rates are not supported"):
        parse_edf(make_edf(signals, [[[1, 2], [1, 2, 3, 4]]]), source="x.edf")


def test_unknown_record_count_is_computed_from_size() -> None:
    rec = parse_edf(two_record_file(n_records="-1"), source="x.edf")
    assert rec.header["n_records"] == 2
    assert rec.devices[0].n_rows == 6
    assert any("-1" in n for n in rec.notes)


def test_unknown_record_count_with_partial_record_is_refused() -> None:
    with pytest.raises(InputError, match="truncated"):
        parse_edf(two_record_file(n_records="-1")[:-2], source="x.edf")


def test_truncated_file_is_refused() -> None:
    data = two_record_file()
    with pytest.raises(InputError, match="truncated") as info:
        parse_edf(data[:-1], source="x.edf")
    assert info.value.where == "data record 2"
    with pytest.raises(InputError, match="truncated"):
        parse_recording(data[:600], source="x.edf")  # inside the signal headers


def test_trailing_bytes_are_noted() -> None:
    rec = parse_edf(two_record_file() + b"\x00\x00\x00", source="x.edf")
    assert rec.devices[0].n_rows == 6
    assert any("3 bytes after the last data record" in n for n in rec.notes)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_records": "two"}, "number of data records 'two' is not an integer"),
        ({"duration": "x"}, "record duration 'x' is not a number"),
        ({"duration": "0"}, "record duration 0.0 s must be > 0"),
        ({"header_bytes": "700"}, "number of header bytes 700 does not match"),
        ({"n_records": "0"}, "no data records"),
        ({"n_records": "-5"}, "must be >= 0"),
    ],
)
def test_bad_header_numbers_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        parse_edf(two_record_file(**kwargs), source="x.edf")


@pytest.mark.parametrize(
    ("signal", "message"),
    [
        ({"spr": "x"}, "samples per record 'x' is not an integer"),
        ({"spr": "0"}, "samples per record 0 must be >= 1"),
        ({"spr": 1, "dmin": "10", "dmax": "10"}, "digital range 10..10"),
        ({"spr": 1, "pmin": "5", "pmax": "5"}, "physical minimum equals maximum"),
        ({"spr": 1, "pmax": "high"}, "physical max 'high' is not a number"),
    ],
)
def test_bad_signal_header_numbers_are_refused(signal: dict, message: str) -> None:
    sig = {"label": "GON", **signal}
    data = make_edf([sig], [])[:]  # header only; the refusal comes before the records
    data = data[:236] + field("1", 8) + data[244:] + b"\x00\x00"
    with pytest.raises(InputError, match=message) as info:
        parse_edf(data, source="x.edf")
    assert info.value.where == "signal 1 (GON)"


def test_short_or_non_ascii_header_is_refused() -> None:
    with pytest.raises(InputError, match="shorter than the 256-byte EDF header"):
        parse_edf(b"0       " + b" " * 100, source="x.edf")
    data = bytearray(two_record_file())
    data[10] = 0xE9
    with pytest.raises(InputError, match="not ASCII"):
        parse_edf(bytes(data), source="x.edf")


def test_only_annotations_is_refused() -> None:
    with pytest.raises(InputError, match="without ordinary signals"):
        parse_edf(make_edf([ANN], [[b"+0\x14\x14\x00"]]), source="x.edf")


def test_malformed_annotation_is_refused() -> None:
    signals = [{"label": "GON", "spr": 2}, ANN]
    with pytest.raises(InputError, match="malformed annotation") as info:
        parse_edf(make_edf(signals, [[[1, 2], b"zero\x14\x14\x00"]]), source="x.edf")
    assert info.value.where == "data record 1, annotation signal 1"


def test_values_outside_digital_range_are_noted() -> None:
    signals = [{"label": "GON", "spr": 2, "dmin": "0", "dmax": "100"}]
    rec = parse_edf(make_edf(signals, [[[50, 200]]]), source="x.edf")
    assert rec.devices[0].samples[:, 0].tolist() == [50, 200]
    assert any("1 values outside the digital range 0..100" in n for n in rec.notes)


def test_non_contiguous_onsets_in_edf_plus_c_are_noted() -> None:
    signals = [{"label": "GON", "spr": 2}, ANN]
    records = [[[1, 2], b"+0\x14\x14\x00"], [[3, 4], b"+5\x14\x14\x00"]]
    rec = parse_edf(make_edf(signals, records, reserved="EDF+C"), source="x.edf")
    assert rec.devices[0].sample_index.tolist() == [0, 1, 2, 3]
    assert any("not contiguous (from data record 2)" in n for n in rec.notes)
