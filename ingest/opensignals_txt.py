"""OpenSignals text files (.txt): one or several devices side by side.

Layout (checked on real files)::

    # OpenSignals Text File Format            (newer BITalino files: "... Format. Version 1")
    # {"<device>": {...header...}, ...}       (one JSON object, one key per device)
    # EndOfHeader
    <tab-separated integers, usually with a trailing tab>

Each device's columns stand side by side in ``position`` order. biosignalsplux-style devices
(biosignalsplux, channeller, ...) write ``nSeq, DI, <one per analog channel>``; BITalino writes
``nSeq, I1, I2, O1, O2, A1..A6``. Columns are mapped through the header's ``column`` list (analog
column names are user-edited labels: never parsed). ``resolution`` has one entry per analog channel
on biosignalsplux and one per column on BITalino.

The data rows are read by a vectorised numpy tokenizer (:mod:`gonioflow.ingest._tokenize`) when
they are in its strict grammar (digits, one tab between values, a trailing tab allowed, LF or CRLF
line ends), as real files are. Any other body goes to pandas' C tokenizer, which reads what it
always read; only when that pass finds a problem does a line-by-line pass run, to name the first
bad line. So the refusals and their lines do not depend on the fast path.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from gonioflow.errors import InputError
from gonioflow.ingest._tokenize import int_rows
from gonioflow.ingest.events import opensignals_recording
from gonioflow.ingest.nseq import CounterError, counter_bits, sample_index_from_nseq
from gonioflow.recording import Channel, Device, Recording

DIGITAL_COLUMNS = ("DI", "I1", "I2", "O1", "O2")
BITALINO_DIGITAL = ("I1", "I2", "O1", "O2")
BITALINO_ANALOG_RESOLUTIONS = (6, 10)
SUPPORTED_ANALOG_RESOLUTIONS = (6, 8, 10, 12, 16, 24)
_NOT_SPACE = re.compile(rb"[^ \t\n\r\x0b\x0c]")  # what bytes.isspace() refuses


@dataclass
class _Layout:
    """Where one device's columns are in the file and what they hold."""

    name: str
    family: str
    rate_hz: float
    first_col: int
    columns: list[str]
    nseq_col: int
    digital_cols: dict[str, int]
    analog_cols: list[int]
    channels: list[Channel]
    position: int
    meta: dict


def parse_opensignals_txt(
    data: bytes, *, source: str, allow_truncated: bool = False
) -> Recording:
    """Parse the bytes of an OpenSignals text file into a :class:`Recording`.

    Parameters
    ----------
    data : bytes
        The whole file.
    source : str
        Its path or name, for messages and metadata.
    allow_truncated : bool
        Keep the complete rows when the last row is cut short (the recording was interrupted),
        instead of refusing the file. The number of rows dropped goes into ``notes``.

    Returns
    -------
    Recording

    Raises
    ------
    InputError
        On anything malformed; the message names the line.

    Examples
    --------
    >>> text = ('# OpenSignals Text File Format\\n# {"AA": {"sensor": ["GONIO"], "label": ["knee"],'
    ...         ' "column": ["nSeq", "DI", "knee"], "channels": [1], "sampling rate": 1000,'
    ...         ' "resolution": [16], "device": "biosignalsplux", "position": 0}}\\n'
    ...         '# EndOfHeader\\n0\\t0\\t32768\\t\\n1\\t1\\t32800\\t\\n')
    >>> rec = parse_opensignals_txt(text.encode(), source="x.txt")
    >>> rec.devices[0].samples[:, 0].tolist(), [e.row for e in rec.events]
    ([32768, 32800], [1])
    """
    header, start, body_line = _split_header(data, source)
    layouts = _layouts(header, source)
    n_cols = sum(len(lay.columns) for lay in layouts)
    notes: list[str] = []

    stop, dropped = _handle_truncation(data, start, n_cols, body_line, source, allow_truncated)
    if dropped:
        notes.append(f"{dropped} truncated last row dropped (--allow-truncated)")
    if stop <= start or _NOT_SPACE.search(data, start, stop) is None:  # (no copy of the body)
        raise InputError(source, "header only: no data rows", f"line {body_line}")

    values = _parse_rows(data, start, stop, n_cols, body_line, source)
    devices = [_device(lay, values, body_line, source) for lay in layouts]
    return opensignals_recording(devices, format="opensignals-txt", source=source,
                                 meta=layouts[0].meta, notes=notes, header=header)


def _split_header(data: bytes, source: str) -> tuple[dict, int, int]:
    """The parsed JSON header, the body's offset, and the 1-based line number of the first row."""
    marker = data.find(b"# EndOfHeader")
    if marker < 0:
        raise InputError(source, "missing '# EndOfHeader' line (not a complete OpenSignals header)")
    end = data.find(b"\n", marker)
    end = len(data) if end < 0 else end + 1
    try:
        head_lines = data[:marker].decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise InputError(source, "header is not valid UTF-8 text", "line 1") from exc
    json_line = None
    for number, line in enumerate(head_lines, start=1):
        if line.lstrip("# ").startswith(("{", "[")):
            json_line = (number, line.lstrip("#").strip())
            break
    if json_line is None:
        raise InputError(source, "no JSON header line ('# {...}') before '# EndOfHeader'")
    number, text = json_line
    try:
        header = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except _DuplicateKeyError as exc:
        raise InputError(source, f"JSON header names {exc} twice", f"line {number}") from None
    except json.JSONDecodeError as exc:
        raise InputError(source, f"invalid JSON header ({exc.msg} at column {exc.pos + 3})",
                         f"line {number}") from exc
    except RecursionError:
        raise InputError(source, "invalid JSON header (nested too deeply)",
                         f"line {number}") from None
    if not isinstance(header, dict) or not header or not all(
        isinstance(v, dict) for v in header.values()
    ):
        raise InputError(source, "JSON header must map each device to its settings",
                         f"line {number}")
    body_line = data[:end].count(b"\n") + 1
    return header, end, body_line


class _DuplicateKeyError(ValueError):
    pass


def _no_duplicate_keys(pairs: list[tuple[str, object]]) -> dict:
    keys = [k for k, _ in pairs]
    for k in keys:
        if keys.count(k) > 1:
            raise _DuplicateKeyError(repr(k))
    return dict(pairs)


def _layouts(header: dict, source: str) -> list[_Layout]:
    """Column layout of every device, in position order."""
    items = list(header.items())
    order = sorted(range(len(items)), key=lambda i: (_position(items[i][1], i), i))
    layouts = []
    first_col = 0
    for i in order:
        name, meta = items[i]
        lay = _layout(str(name), meta, first_col, _position(meta, i), source)
        layouts.append(lay)
        first_col += len(lay.columns)
    rates = {lay.rate_hz for lay in layouts}
    if len(rates) > 1:
        raise InputError(source, "devices side by side at different sampling rates ("
                         + ", ".join(f"{lay.name} {lay.rate_hz:g} Hz" for lay in layouts)
                         + "): their rows cannot share one time axis")
    return layouts


def _position(meta: dict, default: int) -> int:
    value = meta.get("position", default)
    return value if isinstance(value, int) and not isinstance(value, bool) else default


def _layout(name: str, meta: dict, first_col: int, position: int, source: str) -> _Layout:
    where = f"device {name}"
    family = meta.get("device", "unknown")
    if not isinstance(family, str) or not family:
        raise InputError(source, f"device family {family!r} is not a name", where)
    columns = meta.get("column")
    if not isinstance(columns, list) or not columns or "nSeq" not in columns:
        raise InputError(source, "unknown device layout: no 'column' list with nSeq", where)
    columns = [str(c) for c in columns]
    rate = meta.get("sampling rate")
    if isinstance(rate, bool) or not isinstance(rate, int | float | str):
        raise InputError(source, f"sampling rate {rate!r} is not a number", where)
    try:
        rate_hz = float(rate)
    except (TypeError, ValueError):
        raise InputError(source, f"sampling rate {rate!r} is not a number", where) from None
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(source, f"sampling rate {rate!r} must be > 0", where)

    # The digital columns sit at fixed places (a user may label an analog channel "DI").
    fixed = BITALINO_DIGITAL if family.lower().startswith("bitalino") else ("DI",)
    if columns[0] == "nSeq" and tuple(columns[1 : 1 + len(fixed)]) == fixed:
        digital_cols = {c: 1 + k for k, c in enumerate(fixed)}
        analog_cols = list(range(1 + len(fixed), len(columns)))
    else:
        digital_cols = {c: j for j, c in enumerate(columns) if c in DIGITAL_COLUMNS}
        analog_cols = [j for j, c in enumerate(columns)
                       if c != "nSeq" and c not in DIGITAL_COLUMNS]
    n_analog = len(analog_cols)
    sensors = meta.get("sensor", [])
    labels = meta.get("label", [])
    numbers = meta.get("channels", [])
    for key, lst in (("sensor", sensors), ("label", labels), ("channels", numbers)):
        if not isinstance(lst, list) or len(lst) != n_analog:
            raise InputError(
                source,
                f"unknown device layout: {n_analog} analog columns but '{key}' lists "
                f"{len(lst) if isinstance(lst, list) else 'none'}",
                where,
            )
    resolution = meta.get("resolution", [])
    if not isinstance(resolution, list):
        raise InputError(source, "unknown device layout: 'resolution' is not a list", where)
    if len(resolution) == len(columns):  # BITalino: one per column
        analog_res = [resolution[j] for j in analog_cols]
    elif len(resolution) == n_analog:  # biosignalsplux: one per analog channel
        analog_res = resolution
    else:
        raise InputError(
            source,
            f"unknown device layout: {len(resolution)} resolutions for {len(columns)} columns "
            f"({n_analog} analog)",
            where,
        )
    specials = meta.get("special", [])
    if not isinstance(specials, list) or len(specials) != n_analog:
        specials = [{}] * n_analog
    supported = (BITALINO_ANALOG_RESOLUTIONS if family.lower().startswith("bitalino")
                 else SUPPORTED_ANALOG_RESOLUTIONS)
    channels = []
    for k in range(n_analog):
        label, sensor, number, res = labels[k], sensors[k], numbers[k], analog_res[k]
        if not isinstance(label, str) or not label:
            raise InputError(source, f"channel label {label!r} is not a name", where)
        if not isinstance(sensor, str) or not sensor:
            raise InputError(source, f"sensor {sensor!r} is not a name", f"{where}, {label}")
        if isinstance(res, bool) or not isinstance(res, int) or res not in supported:
            raise InputError(
                source,
                f"unsupported resolution {res!r} bits for a {family} (supported: "
                f"{', '.join(map(str, supported))})",
                f"{where}, channel {label}",
            )
        if isinstance(number, bool) or not isinstance(number, int) or number < 1:
            raise InputError(source, f"channel number {number!r} is not a positive integer",
                             f"{where}, channel {label}")
        special = specials[k] if isinstance(specials[k], dict) else {}
        channels.append(Channel(number, label, sensor, res, special=special))
    for what, values in (("label", [c.label for c in channels]),
                         ("channel number", [c.number for c in channels])):
        dupes = sorted({str(v) for v in values if values.count(v) > 1})
        if dupes:
            raise InputError(source, f"duplicate {what} {', '.join(dupes)}: channels must be "
                             "told apart", where)
    return _Layout(
        name=name, family=family, rate_hz=rate_hz, first_col=first_col, columns=columns,
        nseq_col=columns.index("nSeq"), digital_cols=digital_cols, analog_cols=analog_cols,
        channels=channels, position=position, meta=meta,
    )


def _handle_truncation(
    data: bytes, start: int, n_cols: int, body_line: int, source: str, allow: bool
) -> tuple[int, int]:
    """Where the rows end, and how many rows were dropped.

    A last row cut short (the file ends inside a row, without its newline) is refused, or
    dropped when allowed.
    """
    if len(data) <= start or data.endswith(b"\n"):
        return len(data), 0
    tail_from = max(start, data.rfind(b"\n", start, len(data) - 1) - 4096)
    body = data[tail_from:]  # the last rows are enough to judge the last one
    trimmed = body.rstrip(b" \r\n")
    if not trimmed:
        return len(data), 0
    cut = trimmed.rfind(b"\n") + 1
    last = trimmed[cut:]
    fields = [f for f in last.replace(b"\r", b"").split(b"\t") if f.strip()]
    prev_end = trimmed.rfind(b"\n", 0, max(cut - 1, 0))
    previous = trimmed[prev_end + 1 : max(cut - 1, 0)].rstrip(b"\r")
    trailing_tab_style = previous.endswith(b"\t")
    complete = len(fields) == n_cols and (last.endswith(b"\t") or not trailing_tab_style)
    if complete:
        return len(data), 0
    line = body_line + data[start : tail_from + cut].count(b"\n")
    if not allow:
        raise InputError(
            source,
            f"last row is truncated ({len(fields)} of {n_cols} values, no end of line); "
            "--allow-truncated keeps the complete rows",
            f"line {line}",
        )
    return tail_from + cut, 1


CHUNK_BYTES = 2_000_000  # rows are tokenized in chunks of about this size, in threads


def _parse_rows(
    data: bytes, start: int, stop: int, n_cols: int, body_line: int, source: str
) -> np.ndarray:
    """All data rows as an int64 array of shape (n_cols, n_rows); refuses the first bad line.

    Column-major, so that each channel is contiguous in memory (range checks and the
    per-channel arrays of :class:`Device` read it at full speed). Rows in the strict grammar of
    :func:`~gonioflow.ingest._tokenize.int_rows` are read by it (numpy, vectorised: a third
    of the time of one ``numpy.loadtxt`` pass on a recorder's rows, ``bench/ingest.py``); any
    other body by :func:`_parse_rows_general`, which accepts and refuses exactly what this
    reader always did.
    """
    while stop > start and data[stop - 1] in b" \t\r\n":  # blank lines at the end: not rows
        stop -= 1
    values = int_rows(data, start, stop, n_cols)
    if values is None:
        values = _parse_rows_general(data, start, stop, n_cols, body_line, source)
    return values


def _parse_rows_general(
    data: bytes, start: int, stop: int, n_cols: int, body_line: int, source: str
) -> np.ndarray:
    """The rows of ``data[start:stop]`` (no blank lines at its end) by pandas' C tokenizer.

    The rows are cut at line ends into chunks tokenized by pandas' C parser in threads (it
    releases the GIL); each chunk is copied into the output as soon as it is parsed, so memory
    stays near the output's size. A chunk that fails sends the whole body to :func:`_diagnose`,
    which names the first bad line of the file.
    """
    size = stop - start
    n_chunks = max(1, min(size // CHUNK_BYTES, 256))
    cuts = [start]
    for k in range(1, n_chunks):
        nl = data.find(b"\n", max(cuts[-1], start + size * k // n_chunks), stop)
        if nl < 0 or nl + 1 >= stop:
            break
        cuts.append(nl + 1)
    cuts.append(stop)
    spans = list(zip(cuts[:-1], cuts[1:], strict=True))
    # every chunk but the last ends with a line end: its row count is its count of line ends
    counts = [data.count(b"\n", a, b) for a, b in spans]
    if not data.endswith(b"\n", start, stop):
        counts[-1] += 1
    out = np.empty((n_cols, sum(counts)), dtype=np.int64)

    def parse(span: tuple[int, int]):
        return _read_chunk(data[span[0] : span[1]], n_cols)

    row = 0
    clean = True
    from concurrent.futures import ThreadPoolExecutor  # this path only: not on every ingest

    with ThreadPoolExecutor(min(os.cpu_count() or 1, 4, len(spans))) as pool:
        for frame, count in zip(pool.map(parse, spans), counts, strict=True):
            if frame is None or len(frame) != count:
                clean = False
                continue
            if clean:
                for j in range(n_cols):
                    out[j, row : row + count] = frame[j].to_numpy()
            row += count
            del frame
    if not clean:
        _diagnose(data[start:stop], n_cols, body_line, source)
        raise InputError(source, "data rows could not be parsed as integers")
    return out


def _read_chunk(part: bytes, n_cols: int):
    """One chunk of rows as a DataFrame of int64 columns 0..n_cols-1, or None if it is not clean.

    Only digits, tabs and line ends may appear (pandas alone would take "1e3", "5.0" or "+5"
    for integers). Column ``n_cols`` catches the empty field after the trailing tab; a value
    there, a missing value (NaN), a blank line or a number beyond int64 makes the chunk unclean.
    """
    import pandas as pd

    buf = np.frombuffer(part, dtype=np.uint8)
    if np.any(buf > 57) or np.any((buf < 48) & (buf != 9) & (buf != 10) & (buf != 13)):
        return None
    try:
        frame = pd.read_csv(
            io.BytesIO(part), sep="\t", header=None, names=list(range(n_cols + 1)),
            dtype={j: np.int64 for j in range(n_cols)}, quoting=csv.QUOTE_NONE,
            skip_blank_lines=False, engine="c",
        )
    except (ValueError, pd.errors.ParserError, OverflowError):
        return None
    if frame[n_cols].notna().any():
        return None
    return frame


def _diagnose(body: bytes, n_cols: int, body_line: int, source: str) -> None:
    """Walk the rows one by one and raise on the first bad one."""
    lines = body.split(b"\n")
    last_content = max((i for i, raw in enumerate(lines) if raw.strip()), default=-1)
    for offset, raw in enumerate(lines):
        number = body_line + offset
        text = raw.rstrip(b"\r")
        if not text.strip():
            if offset < last_content:
                raise InputError(source, "blank line between data rows", f"line {number}")
            continue
        fields = text.split(b"\t")
        if fields and fields[-1] == b"":
            fields = fields[:-1]
        if len(fields) != n_cols:
            raise InputError(
                source, f"row has {len(fields)} columns, expected {n_cols}", f"line {number}"
            )
        for col, token in enumerate(fields, start=1):
            where = f"line {number}, column {col}"
            shown = token.decode("utf-8", "replace")[:20]
            if token.startswith(b"-") and token[1:].isdigit():
                raise InputError(source, f"negative value {shown!r} (raw samples are unsigned)",
                                 where)
            if not (token.isdigit() and token.isascii()):
                raise InputError(source, f"non-integer value {shown!r}", where)
            if len(token.lstrip(b"0")) > 18:
                raise InputError(source, f"value {shown!r} is too large for a sample", where)


def _rows(block: np.ndarray, cols: list[int]) -> np.ndarray:
    """``block[cols]`` transposed to (n_rows, n_cols): a view when the columns are adjacent."""
    if cols and cols == list(range(cols[0], cols[-1] + 1)):
        return block[cols[0] : cols[-1] + 1].T
    return block[cols].T


def _device(lay: _Layout, values: np.ndarray, body_line: int, source: str) -> Device:
    """Cut one device's columns out of the row array and check their ranges."""
    block = values[lay.first_col : lay.first_col + len(lay.columns)]
    where = f"device {lay.name}"

    def check(col: int, lo: int, hi: int, what: str) -> None:
        column = block[col]
        if column.size and lo <= column.min() and column.max() <= hi:  # (no temporaries)
            return
        bad = np.flatnonzero((column < lo) | (column > hi))
        if bad.size:
            row = int(bad[0])
            raise InputError(
                source,
                f"{what} value {int(column[row])} outside {lo}..{hi}",
                f"{where}, line {body_line + row}",
            )

    nseq = block[lay.nseq_col]
    bits = counter_bits(lay.family, wraps_16_bit=False)
    check(lay.nseq_col, 0, (1 << bits) - 1 if bits else np.iinfo(np.int64).max, "nSeq")
    for line, col in lay.digital_cols.items():
        check(col, 0, 1, line)
    for ch, col in zip(lay.channels, lay.analog_cols, strict=True):
        check(col, 0, ch.adc_max, f"channel {ch.label} ({ch.resolution_bits}-bit ADC)")
    try:
        index = sample_index_from_nseq(nseq, bits=bits)
    except CounterError as exc:
        raise InputError(source, str(exc), f"{where}, line {body_line + exc.row}") from None
    meta = {k: v for k, v in lay.meta.items() if k not in ("column", "label", "sensor")}
    return Device(
        name=lay.name,
        family=lay.family,
        sampling_rate_hz=lay.rate_hz,
        channels=lay.channels,
        samples=_rows(block, lay.analog_cols),
        sample_index=index,
        nseq=nseq,
        nseq_bits=bits,
        digital={line: block[col] for line, col in lay.digital_cols.items()},
        position=lay.position,
        metadata=meta,
    )
