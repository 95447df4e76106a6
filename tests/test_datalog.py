"""Biometrics DataLOG text exports, built here from known arrays in the documented layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gonioflow.errors import InputError
from gonioflow.ingest import detect_format, read_recording
from gonioflow.ingest.datalog import parse_datalog_txt

RATE = 1000.0
N = 40


def _truth(n: int = N, k: int = 3, seed: int = 7) -> np.ndarray:
    """Smooth joint-angle-like curves (deg) with two decimals, as an export would print them."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    cols = [30 * np.sin(2 * np.pi * (1 + j) * t) + rng.normal(0, 0.5, n) - 10 * j for j in range(k)]
    return np.round(np.column_stack(cols), 2)


def _cell(value: float, decimal: str = ".") -> str:
    if np.isnan(value):
        return ""
    text = f"{value:.2f}"
    return text.replace(".", ",") if decimal == "," else text


def _rows(values: np.ndarray, *, time: np.ndarray | None = None, decimal: str = ".",
          trailing_tab: bool = False, drop_trailing_empty: bool = False) -> list[str]:
    out = []
    for r, row in enumerate(values):
        cells = [_cell(v, decimal) for v in row]
        if drop_trailing_empty:
            while cells and cells[-1] == "":
                cells.pop()
        if time is not None:
            cells.insert(0, f"{time[r]:.4f}")
        out.append("\t".join(cells) + ("\t" if trailing_tab else ""))
    return out


def _channel_line(number: int, name: str, k: int, extra: str = ", engineering units: deg") -> str:
    return f"Channel {number}: '{name}', {k} values{extra}"


def _export(head: list[str], rows: list[str], *, eol: str = "\n", final_eol: bool = True) -> bytes:
    text = eol.join(head + rows) + (eol if final_eol else "")
    return text.encode("utf-8")


def _basic_head(k_values: int = N, rate_line: str = "Sample rate: 1000 Hz") -> list[str]:
    return [
        "Biometrics DataLOG export",
        "Date: 14/03/2024",
        "Time: 10:21:07",
        rate_line,
        _channel_line(5, "FX", k_values),
        _channel_line(6, "FY", k_values, ", engineering units: deg, sensor: SG110"),
        _channel_line(8, "TRIG", k_values, ", engineering units: V, gain: 1000"),
    ]


def _refused(data: bytes, **kw: object) -> InputError:
    with pytest.raises(InputError) as info:
        parse_datalog_txt(data, source="bad.txt", **kw)
    return info.value


# ------------------------------------------------------------------------------------ reading


def test_values_names_units_rates_and_header() -> None:
    truth = _truth()
    rec = parse_datalog_txt(_export(_basic_head(), _rows(truth)), source="a.txt")
    assert rec.format == "datalog-txt" and rec.source == "a.txt"
    assert (rec.date, rec.time) == ("14/03/2024", "10:21:07")
    assert rec.events == [] and rec.notes == []
    (dev,) = rec.devices
    assert (dev.name, dev.family, dev.sampling_rate_hz) == ("datalog", "datalog", 1000.0)
    assert dev.samples.dtype == np.float64 and dev.samples.shape == (N, 3)
    np.testing.assert_array_equal(dev.samples, truth)
    np.testing.assert_array_equal(dev.sample_index, np.arange(N))
    assert dev.nseq is None and dev.gaps == []
    assert [c.number for c in dev.channels] == [5, 6, 8]
    assert [c.label for c in dev.channels] == ["FX", "FY", "TRIG"]
    assert [c.sensor for c in dev.channels] == ["FX", "SG110", "TRIG"]
    assert [c.units for c in dev.channels] == ["deg", "deg", "V"]
    assert all(c.resolution_bits is None and c.sampling_rate_hz is None for c in dev.channels)
    assert dev.channels[2].special == {"gain": "1000"}
    assert rec.header["fields"]["Sample rate"] == "1000 Hz"
    assert [c["values"] for c in rec.header["channels"]] == [N, N, N]
    assert dev.duration_s == pytest.approx(N / 1000.0)


def test_read_recording_dispatches_by_content_whatever_the_extension(tmp_path: Path) -> None:
    truth = _truth()
    data = _export(_basic_head(), _rows(truth))
    assert detect_format(data[:4096]) == "datalog-txt"
    for name in ("session.txt", "session.dat"):
        path = tmp_path / name
        path.write_bytes(data)
        rec = read_recording(path)
        assert rec.format == "datalog-txt" and rec.source == str(path)
        np.testing.assert_array_equal(rec.devices[0].samples, truth)
        assert rec.devices[0].channel("FY") == 1


def test_rate_from_channel_lines_crlf_latin1_degree_sign_and_trailing_tab(tmp_path: Path) -> None:
    truth = _truth(k=2)
    head = [
        "DataLOG file: walk_03.log",
        "Channel 1: 'knee', 40 values, engineering units: \xb0, sample rate: 1000 Hz",
        "Channel 2: 'hip', 40 values, units: degrees, 1000 samples per second",
    ]
    text = "\r\n".join(head + _rows(truth, trailing_tab=True)) + "\r\n"
    path = tmp_path / "walk.dat"
    path.write_bytes(text.encode("latin-1"))
    rec = read_recording(path)
    dev = rec.devices[0]
    assert dev.sampling_rate_hz == 1000.0
    assert [c.units for c in dev.channels] == ["deg", "deg"]
    np.testing.assert_array_equal(dev.samples, truth)
    assert dev.metadata["rate_source"] == "channel lines"


def test_time_column_gives_the_rate_and_column_names_map_by_name() -> None:
    truth = _truth(k=2)
    t = 2.5 + np.arange(N) / 500.0  # 500 Hz, starting at 2.5 s
    head = [
        _channel_line(1, "knee", N),
        _channel_line(2, "ankle", N),
        "Time (s)\tankle\tknee",  # columns in the other order than the channel lines
    ]
    swapped = truth[:, ::-1]
    rec = parse_datalog_txt(_export(head, _rows(swapped, time=t)), source="t.txt")
    dev = rec.devices[0]
    assert dev.sampling_rate_hz == pytest.approx(500.0)
    assert dev.metadata["first_time_s"] == pytest.approx(2.5)
    assert dev.metadata["rate_source"] == "time column"
    assert [c.label for c in dev.channels] == ["knee", "ankle"]
    np.testing.assert_array_equal(dev.samples, truth)


def test_time_column_in_ms_checked_against_header_rate() -> None:
    truth = _truth(k=1)
    t_ms = np.arange(N) * 1.0
    head = ["Sampling rate = 1 kHz", _channel_line(3, "elbow", N), "Time [ms]\telbow"]
    rec = parse_datalog_txt(_export(head, _rows(truth, time=t_ms)), source="ms.txt")
    assert rec.devices[0].sampling_rate_hz == 1000.0
    np.testing.assert_array_equal(rec.devices[0].samples[:, 0], truth[:, 0])


def test_decimal_comma_is_read_and_reported() -> None:
    truth = _truth()
    rec = parse_datalog_txt(
        _export(_basic_head(rate_line="Sample rate: 1000,0 Hz"), _rows(truth, decimal=",")),
        source="c.txt",
    )
    np.testing.assert_array_equal(rec.devices[0].samples, truth)
    assert rec.devices[0].sampling_rate_hz == 1000.0
    assert any("decimal comma" in note for note in rec.notes)


# ------------------------------------------------------------------- channels at a lower rate


def test_lower_rate_channel_packed_at_the_top_is_placed_on_its_own_rows() -> None:
    n, q = 40, 4
    fast = _truth(n=n, k=2)
    slow_own = np.round(np.linspace(-5, 5, n // q), 2)  # 10 values at 250 Hz
    grid = np.full((n, 3), np.nan)
    grid[:, :2] = fast
    grid[: n // q, 2] = slow_own  # the export writes the slow values first, then empty cells
    head = [
        "Sample rate: 1000 Hz",
        _channel_line(1, "knee", n),
        _channel_line(2, "hip", n),
        _channel_line(3, "wrist", n // q, ", engineering units: deg, sample rate: 250 Hz"),
    ]
    rec = parse_datalog_txt(_export(head, _rows(grid)), source="p.txt")
    dev = rec.devices[0]
    assert dev.sampling_rate_hz == 1000.0
    wrist = dev.channels[2]
    assert wrist.sampling_rate_hz == 250.0
    assert dev.channels[0].sampling_rate_hz is None
    np.testing.assert_array_equal(dev.samples[:, :2], fast)
    np.testing.assert_array_equal(dev.samples[::q, 2], slow_own)  # at rows 0, 4, 8, ...
    assert np.isnan(dev.samples[:, 2]).sum() == n - n // q
    assert np.isnan(dev.samples[1::q, 2]).all() and np.isnan(dev.samples[3::q, 2]).all()
    assert "channel 'wrist' recorded at 250 Hz, below the file's 1000 Hz" in rec.notes[0]
    assert dev.metadata["lower_rate_layout"] == {"wrist": "packed"}


def test_lower_rate_channel_rows_may_simply_end_early_and_rate_follows_from_k() -> None:
    n, q = 40, 2
    fast = _truth(n=n, k=1)
    slow_own = np.round(np.arange(n // q) * 0.5, 2)
    grid = np.column_stack([fast[:, 0], np.full(n, np.nan)])
    grid[: n // q, 1] = slow_own
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", n), _channel_line(2, "foot", n // q)]
    rows = _rows(grid, drop_trailing_empty=True)  # no tab at all where the slow channel ended
    rec = parse_datalog_txt(_export(head, rows), source="e.txt")
    dev = rec.devices[0]
    assert dev.channels[1].sampling_rate_hz == 500.0
    np.testing.assert_array_equal(dev.samples[::q, 1], slow_own)
    assert np.isnan(dev.samples[1::q, 1]).all()
    assert rec.notes == [
        "channel 'foot' recorded at 500 Hz, below the file's 1000 Hz "
        "(its 20 values placed every 2 rows, NaN between)"
    ]


def test_lower_rate_channel_held_over_rows_is_kept_as_written() -> None:
    n, q = 40, 5
    fast = _truth(n=n, k=1)
    slow_own = np.round(np.linspace(1, 8, n // q), 2)
    held = np.repeat(slow_own, q)
    head = [
        "Sample rate: 1000 Hz",
        _channel_line(1, "knee", n),
        _channel_line(2, "torso", n // q, ", engineering units: deg, sample rate: 200 Hz"),
    ]
    rec = parse_datalog_txt(_export(head, _rows(np.column_stack([fast[:, 0], held]))),
                            source="h.txt")
    dev = rec.devices[0]
    np.testing.assert_array_equal(dev.samples[:, 1], held)
    np.testing.assert_array_equal(dev.samples[::q, 1], slow_own)
    assert dev.channels[1].sampling_rate_hz == 200.0
    assert rec.notes[0].startswith("channel 'torso' recorded at 200 Hz, below the file's 1000 Hz")
    assert "held" in rec.notes[0]


def test_file_rate_is_the_highest_channel_rate() -> None:
    n = 20
    fast = _truth(n=n, k=1)
    slow = np.full(n, np.nan)
    slow[: n // 10] = [1.0, 2.0]
    head = [
        _channel_line(1, "knee", n, ", engineering units: deg, sample rate: 100 Hz"),
        _channel_line(2, "slow", 2, ", engineering units: deg, sample rate: 10 Hz"),
    ]
    rec = parse_datalog_txt(_export(head, _rows(np.column_stack([fast[:, 0], slow]))),
                            source="r.txt")
    dev = rec.devices[0]
    assert dev.sampling_rate_hz == 100.0 and dev.channels[1].sampling_rate_hz == 10.0
    assert dev.samples[0, 1] == 1.0 and dev.samples[10, 1] == 2.0


# ----------------------------------------------------------------------------------- refusals


def test_refuses_no_data_rows() -> None:
    err = _refused(_export(_basic_head(), []))
    assert "no data rows" in err.what and err.where == "after line 7"


def test_refuses_a_row_with_too_many_columns() -> None:
    rows = _rows(_truth())
    rows[10] += "\t1.00"
    err = _refused(_export(_basic_head(), rows))
    assert err.what == "row has 4 columns, expected 3" and err.where == f"line {7 + 11}"


def test_refuses_a_short_row_missing_a_full_rate_channel() -> None:
    rows = _rows(_truth())
    rows[5] = rows[5].rsplit("\t", 1)[0]
    err = _refused(_export(_basic_head(), rows))
    assert err.what == "row has 2 columns, expected 3" and err.where == f"line {7 + 6}"


def test_refuses_a_non_numeric_value_with_line_and_column() -> None:
    rows = _rows(_truth())
    cells = rows[3].split("\t")
    cells[1] = "12.x"
    rows[3] = "\t".join(cells)
    err = _refused(_export(_basic_head(), rows))
    assert err.what == "non-numeric value '12.x'" and err.where == f"line {7 + 4}, column 2"


def test_refuses_non_finite_values() -> None:
    rows = _rows(_truth())
    rows[0] = "inf\t" + rows[0].split("\t", 1)[1]
    err = _refused(_export(_basic_head(), rows))
    assert "non-finite" in err.what and err.where == "line 8, column 1"


def test_refuses_an_empty_cell_inside_a_full_rate_channel() -> None:
    grid = _truth()
    grid[12, 0] = np.nan
    err = _refused(_export(_basic_head(), _rows(grid)))
    assert "empty value in channel 'FX'" in err.what and err.where == f"line {7 + 13}, column 1"


def test_refuses_channel_lines_that_disagree_with_the_column_count() -> None:
    err = _refused(_export(_basic_head(), _rows(_truth(k=5))))
    assert "3 channel lines but the first data row has 5 values" in err.what
    assert err.where == "line 8"


def test_refuses_rates_that_are_zero_negative_or_not_numbers() -> None:
    for bad in ("0 Hz", "-100", "fast"):
        err = _refused(_export(_basic_head(rate_line=f"Sample rate: {bad}"), _rows(_truth())))
        assert "sampling rate" in err.what and err.where == "line 4"
    head = [_channel_line(1, "knee", N, ", engineering units: deg, sample rate: 0 Hz")]
    err = _refused(_export(head, _rows(_truth(k=1))))
    assert "must be > 0" in err.what and err.where == "line 1"


def test_refuses_a_missing_rate_when_nothing_gives_it() -> None:
    head = [_channel_line(1, "knee", N), _channel_line(2, "hip", N)]
    err = _refused(_export(head, _rows(_truth(k=2))))
    assert err.what.startswith("sampling rate unknown")


def test_refuses_two_disagreeing_file_rates() -> None:
    head = ["Sample rate: 1000 Hz", "Sampling frequency: 500 Hz", _channel_line(1, "knee", N)]
    err = _refused(_export(head, _rows(_truth(k=1))))
    assert "two sampling rates" in err.what and err.where == "line 2"


def test_truncated_last_row_refused_unless_allowed() -> None:
    truth = _truth()
    rows = _rows(truth)
    rows[-1] = rows[-1].rsplit("\t", 1)[0]  # the file ends inside the last row
    data = _export(_basic_head(), rows, final_eol=False)
    err = _refused(data)
    assert "last row is truncated (2 of 3 values" in err.what and err.where == f"line {7 + N}"
    # dropping it leaves 39 rows, which the header's "40 values" no longer fits
    err = _refused(data, allow_truncated=True)
    assert f"header says {N} values but the data has {N - 1} rows" in err.what


def test_allow_truncated_drops_the_row_and_says_so() -> None:
    truth = _truth()
    rows = _rows(truth)
    rows.append("1.25\t3")  # an interrupted 41st row; the header counts the 40 complete ones
    data = _export(_basic_head(), rows, final_eol=False)
    assert "truncated" in _refused(data).what
    rec = parse_datalog_txt(data, source="cut.txt", allow_truncated=True)
    np.testing.assert_array_equal(rec.devices[0].samples, truth)
    assert rec.notes == [f"the last row (line {7 + N + 1}) was truncated and dropped "
                         "(--allow-truncated)"]


def test_a_complete_last_row_without_end_of_line_is_kept() -> None:
    truth = _truth()
    rec = parse_datalog_txt(_export(_basic_head(), _rows(truth), final_eol=False), source="x")
    np.testing.assert_array_equal(rec.devices[0].samples, truth)


def test_refuses_k_values_more_than_rows() -> None:
    err = _refused(_export(_basic_head(k_values=N + 5), _rows(_truth())))
    assert f"header says {N + 5} values but the data has {N} rows" in err.what
    assert err.where == "line 5"


def test_refuses_k_values_that_fit_no_whole_rate_ratio() -> None:
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", N), _channel_line(2, "hip", N - 3)]
    err = _refused(_export(head, _rows(_truth(k=2))))
    assert f"header says {N - 3} values" in err.what and err.where == "line 3"


def test_refuses_a_packed_column_holding_another_count_than_k() -> None:
    n = 40
    grid = np.column_stack([_truth(n=n, k=1)[:, 0], np.full(n, np.nan)])
    grid[:9, 1] = 1.0  # 9 values where the header promises 10 at 250 Hz
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", n),
            _channel_line(2, "wrist", 10, ", sample rate: 250 Hz")]
    err = _refused(_export(head, _rows(grid)))
    assert "header says 10 values but its column holds 9" in err.what and err.where == "line 3"


def test_refuses_a_held_column_that_changes_inside_a_block() -> None:
    n, q = 40, 4
    held = np.repeat(np.arange(n // q, dtype=float), q)
    held[6] = 99.0
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", n),
            _channel_line(2, "torso", n // q, ", sample rate: 250 Hz")]
    err = _refused(_export(head, _rows(np.column_stack([_truth(n=n, k=1)[:, 0], held]))))
    assert "changes within a block of 4 rows" in err.what and err.where == "line 10, column 2"


def test_refuses_channel_rates_above_or_not_dividing_the_file_rate() -> None:
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", N, ", sample rate: 2000 Hz")]
    assert "above the file's 1000 Hz" in _refused(_export(head, _rows(_truth(k=1)))).what
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", N),
            _channel_line(2, "hip", 13, ", sample rate: 300 Hz")]
    assert "divided by a whole number" in _refused(_export(head, _rows(_truth(k=2)))).what


def test_refuses_a_time_column_that_disagrees_with_the_rate() -> None:
    t = np.arange(N) / 1000.0
    t[20:] += 0.005  # five samples missing after row 20
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", N)]
    err = _refused(_export(head, _rows(_truth(k=1), time=t)))
    assert "time column disagrees with 1000 Hz" in err.what
    assert err.where == "line 23, column 1"


def test_refuses_mixed_decimal_separators() -> None:
    rows = _rows(_truth())
    rows[7] = rows[7].replace(".", ",", 1)
    err = _refused(_export(_basic_head(), rows))
    assert "mixed decimal separators" in err.what and err.where == f"line {7 + 8}, column 1"


def test_refuses_blank_lines_inside_the_data_and_duplicate_channels() -> None:
    rows = _rows(_truth())
    rows.insert(10, "")
    err = _refused(_export(_basic_head(), rows))
    assert err.what == "blank line between data rows" and err.where == f"line {7 + 11}"
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", N), _channel_line(1, "hip", N)]
    err = _refused(_export(head, _rows(_truth(k=2))))
    assert "channel 1 is described twice" in err.what and err.where == "line 3"


def test_refuses_text_without_channel_lines() -> None:
    err = _refused(b"Sample rate: 1000 Hz\n1.0\t2.0\n")
    assert "no DataLOG channel lines" in err.what


def test_an_unnamed_extra_first_column_is_a_time_column() -> None:
    truth = _truth(k=2)
    t = np.arange(N) / 200.0
    head = ["Sample rate: 200 Hz", _channel_line(1, "knee", N), _channel_line(2, "hip", N)]
    rec = parse_datalog_txt(_export(head, _rows(truth, time=t)), source="t.txt")
    dev = rec.devices[0]
    assert dev.metadata["time_column"] is True and dev.sampling_rate_hz == 200.0
    np.testing.assert_array_equal(dev.samples, truth)


def test_rows_ending_early_for_a_slow_channel_are_not_a_truncation() -> None:
    n = 40
    grid = np.column_stack([_truth(n=n, k=1)[:, 0], np.full(n, np.nan)])
    grid[:10, 1] = np.arange(10.0)
    head = ["Sample rate: 1000 Hz", _channel_line(1, "knee", n), _channel_line(2, "foot", 10)]
    data = _export(head, _rows(grid, drop_trailing_empty=True), final_eol=False)
    rec = parse_datalog_txt(data, source="e.txt")
    assert rec.devices[0].n_rows == n
    np.testing.assert_array_equal(rec.devices[0].samples[::4, 1], np.arange(10.0))


def test_a_last_row_without_its_trailing_tab_is_truncated() -> None:
    rows = _rows(_truth(), trailing_tab=True)
    rows[-1] = rows[-1][:-1]
    err = _refused(_export(_basic_head(), rows, final_eol=False))
    assert "last row is truncated" in err.what and err.where == f"line {7 + N}"


def test_refuses_a_full_rate_channel_short_of_its_values() -> None:
    grid = _truth()
    grid[-3:, 2] = np.nan
    err = _refused(_export(_basic_head(), _rows(grid)))
    assert f"header says {N} values but its column holds {N - 3}" in err.what
    assert err.where == f"line {7 + N - 2}, column 3"


def test_comma_values_that_could_be_thousands_are_refused(tmp_path):
    # every comma value has three digits after it: 1,234 could be 1.234 or 1234
    text = ("Channel 1: 'FX', 3 values, engineering units: deg, sample rate: 100 Hz\n"
            "1,234\n1,250\n1,300\n")
    path = tmp_path / "t.txt"
    path.write_text(text)
    with pytest.raises(InputError, match="thousands separator"):
        read_recording(path)
    path.write_text(text.replace("1,250", "1,25"))  # another number of decimals: a decimal comma
    assert read_recording(path).devices[0].samples[:, 0].tolist() == [1.234, 1.25, 1.3]
