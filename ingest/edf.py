"""EDF and EDF+ files, as OpenSignals exports them (parsed here, no extra dependency).

Layout::

    256-byte fixed header (ASCII): version 8, patient 80, recording 80, startdate 8 (dd.mm.yy),
        starttime 8 (hh.mm.ss), header bytes 8, reserved 44 ("EDF+C"/"EDF+D" on EDF+),
        number of records 8 (-1: unknown), record duration 8 (s), number of signals 4
    256 bytes per signal, field by field for all signals: label 16, transducer 80,
        physical dimension 8, physical min 8, physical max 8, digital min 8, digital max 8,
        prefiltering 80, samples per record 8, reserved 32
    data records: per signal, its samples of the record as int16 little-endian

"EDF Annotations" signals hold TALs (``+onset[\\x15duration]\\x14text\\x14...\\x00``); the first
TAL of each record, with empty text, only keeps time. Annotations with text become events.

Representation. The samples are the stored EDF digital values (int64), ``Channel.units`` is
``"edf-digital"`` and ``resolution_bits`` is None: they are not the ADC's counts. OpenSignals'
export rescales them (to 0..32767 in the sample file) and may lose resolution, so
``Recording.rescaled`` is True and a note says they must not be used for calibration; each
channel's ``special`` holds ``physical_min``, ``physical_max``, ``digital_min``, ``digital_max`` and
``physical_dimension``, and :func:`edf_physical_values` converts. An OpenSignals export also writes
the export date, not the recording date, as the start date; a note says so.

Devices. Signals are grouped by the MAC address at the start of their transducer field
(OpenSignals writes ``"<MAC>,<firmware version>"``); signals without one form a device named
``"edf"``. The family comes from the recording field (``PluxFile X ['biosignalsplux']``), else
``"edf"``. The signals of one device must share one rate. ``sample_index`` is ``arange(n)``, except
on EDF+D (discontinuous) files, where the records' time-keeping onsets place each record.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from gonioflow.errors import InputError
from gonioflow.recording import Channel, Device, Event, Recording

ANNOTATIONS_LABEL = "EDF Annotations"
UNITS = "edf-digital"
FIXED_HEADER_BYTES = 256
SIGNAL_HEADER_BYTES = 256
_SIGNAL_FIELDS = (
    ("label", 16), ("transducer", 80), ("physical_dimension", 8), ("physical_min", 8),
    ("physical_max", 8), ("digital_min", 8), ("digital_max", 8), ("prefiltering", 80),
    ("samples_per_record", 8), ("reserved", 32),
)
_MAC_RE = re.compile(r"^\s*([0-9A-Fa-f]{2}(?::[0-9A-Fa-f]{2}){5})\s*(?:,\s*(.*?))?\s*$")
_FAMILY_LIST_RE = re.compile(r"\[\s*u?'([^']+)'")
_FAMILY_WORD_RE = re.compile(r"\b(biosignalsplux|channeller|bitalino_rev|bitalino|muscleban)\b",
                             re.IGNORECASE)
_CHANNEL_RES_RE = re.compile(r"^\s*(\d+)\s*,\s*(\d+)\s*$")


def parse_edf(data: bytes, *, source: str) -> Recording:
    """Parse the bytes of an EDF or EDF+ file into a :class:`Recording`.

    Parameters
    ----------
    data : bytes
        The whole file.
    source : str
        Its path or name, for messages and metadata.

    Returns
    -------
    Recording
        ``format="edf+"`` (also for plain EDF), ``rescaled=True``; one device per transducer MAC
        address; samples are the stored digital values (see the module docstring). Annotations
        are events with ``source="annotation"``, attached to the first device, timed from the
        first record's onset.

    Raises
    ------
    InputError
        A header field that is not a number or is out of range, a file shorter than its records,
        signals of one device at different rates, a malformed annotation.

    Examples
    --------
    >>> def field(text, width):
    ...     return text.ljust(width).encode()
    >>> head = (field("0", 8) + field("X", 80) + field("X", 80) + field("01.02.24", 8)
    ...         + field("10.00.00", 8) + field("512", 8) + field("", 44) + field("2", 8)
    ...         + field("1", 8) + field("1", 4))
    >>> sig = (field("ECG", 16) + field("", 80) + field("mV", 8) + field("-1", 8) + field("1", 8)
    ...        + field("0", 8) + field("100", 8) + field("", 80) + field("3", 8) + field("", 32))
    >>> body = np.arange(6, dtype="<i2").tobytes()
    >>> rec = parse_edf(head + sig + body, source="x.edf")
    >>> dev = rec.devices[0]
    >>> dev.sampling_rate_hz, dev.samples[:, 0].tolist(), dev.channels[0].units
    (3.0, [0, 1, 2, 3, 4, 5], 'edf-digital')
    """
    if len(data) < FIXED_HEADER_BYTES:
        raise InputError(source, f"file of {len(data)} bytes is shorter than the 256-byte "
                         "EDF header")
    fixed = _ascii(data[:FIXED_HEADER_BYTES], source, "fixed header")
    head = {
        "version": fixed[0:8].strip(),
        "patient": fixed[8:88].strip(),
        "recording": fixed[88:168].strip(),
        "startdate": fixed[168:176].strip(),
        "starttime": fixed[176:184].strip(),
        "reserved": fixed[192:236].strip(),
    }
    header_bytes = _int_field(fixed[184:192], "number of header bytes", "header bytes 184-191",
                              source)
    n_records = _int_field(fixed[236:244], "number of data records", "header bytes 236-243",
                           source)
    duration_s = _float_field(fixed[244:252], "record duration", "header bytes 244-251", source)
    n_signals = _int_field(fixed[252:256], "number of signals", "header bytes 252-255", source)
    if n_signals < 1:
        raise InputError(source, f"number of signals {n_signals} must be >= 1",
                         "header bytes 252-255")
    expected = FIXED_HEADER_BYTES + SIGNAL_HEADER_BYTES * n_signals
    if header_bytes != expected:
        raise InputError(source, f"number of header bytes {header_bytes} does not match "
                         f"{n_signals} signals ({expected})", "header bytes 184-191")
    if len(data) < header_bytes:
        raise InputError(source, f"truncated: {len(data)} bytes, the header alone needs "
                         f"{header_bytes}")
    signals = _signal_headers(data[FIXED_HEADER_BYTES:header_bytes], n_signals, source)
    record_values = sum(s["samples_per_record"] for s in signals)
    record_bytes = 2 * record_values
    notes: list[str] = []
    available = len(data) - header_bytes
    if n_records == -1:
        n_records, rest = divmod(available, record_bytes)
        if rest:
            raise InputError(source, f"truncated: the file ends {rest} bytes into data record "
                             f"{n_records + 1} (records of {record_bytes} bytes)")
        notes.append(f"number of data records not written (-1): {n_records} from the file size")
    elif n_records < 0:
        raise InputError(source, f"number of data records {n_records} must be >= 0 (or -1)",
                         "header bytes 236-243")
    else:
        needed = n_records * record_bytes
        if available < needed:
            raise InputError(
                source,
                f"truncated: {n_records} records of {record_bytes} bytes need {needed} bytes of "
                f"data, the file has {available}",
                f"data record {available // record_bytes + 1}",
            )
        if available > needed:
            notes.append(f"{available - needed} bytes after the last data record were ignored")
    if n_records == 0:
        raise InputError(source, "no data records")

    ordinary = [i for i, s in enumerate(signals) if s["label"] != ANNOTATIONS_LABEL]
    annotation = [i for i, s in enumerate(signals) if s["label"] == ANNOTATIONS_LABEL]
    if not ordinary:
        raise InputError(source, "EDF file without ordinary signals (only annotations)")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(source, f"record duration {duration_s} s must be > 0",
                         "header bytes 244-251")

    values = np.frombuffer(data, dtype="<i2", count=n_records * record_values,
                           offset=header_bytes).reshape(n_records, record_values)
    starts = np.concatenate([[0], np.cumsum([s["samples_per_record"] for s in signals])])

    def column(i: int) -> np.ndarray:
        return values[:, starts[i] : starts[i + 1]]

    onsets, annotations = _annotations(
        [column(i) for i in annotation], n_records, source
    )
    first_onset = onsets[0] if onsets is not None else 0.0
    continuous = not head["reserved"].startswith("EDF+D")
    if not continuous and onsets is None:
        notes.append("EDF+D file without time-keeping annotations: records taken as contiguous")
    if continuous and onsets is not None:
        drift = np.abs(np.asarray(onsets) - first_onset - duration_s * np.arange(n_records))
        if drift.size and float(drift.max()) > 1e-6:
            record = int(np.argmax(drift > 1e-6)) + 1
            notes.append(f"record onsets are not contiguous (from data record {record}) although "
                         f"the file says {head['reserved'] or 'EDF'}: records taken as contiguous")

    devices = _devices(signals, ordinary, column, duration_s, n_records,
                       None if continuous else onsets, _family(head["recording"]), source)
    plux = any(_MAC_RE.match(signals[i]["transducer"]) for i in ordinary) or (
        "pluxfile" in head["recording"].lower()
    )
    notes.extend(_notes(devices, plux, head))
    events = sorted(
        (
            Event(
                time_s=onset - first_onset, device=devices[0].name, source="annotation",
                label=text, end_s=None if dur is None else onset - first_onset + dur,
            )
            for onset, dur, text in annotations
        ),
        key=lambda e: e.time_s,
    )
    header: dict[str, Any] = {
        **head,
        "header_bytes": header_bytes,
        "n_records": n_records,
        "record_duration_s": duration_s,
        "n_signals": n_signals,
        "signals": signals,
    }
    return Recording(
        devices=devices,
        format="edf+",
        source=source,
        date=head["startdate"] or None,
        time=head["starttime"] or None,
        events=events,
        rescaled=True,
        notes=notes,
        header=header,
    )


def edf_physical_values(channel: Channel, values: np.ndarray) -> np.ndarray:
    """Convert EDF digital values of a channel to its physical dimension.

    ``physical = physical_min + (value - digital_min) * (physical_max - physical_min)
    / (digital_max - digital_min)``, with the ranges in ``channel.special``.

    Parameters
    ----------
    channel : Channel
        A channel read by :func:`parse_edf` (``units == "edf-digital"``).
    values : ndarray
        Its digital values.

    Returns
    -------
    ndarray of float64
        Values in ``channel.special["physical_dimension"]``.

    Raises
    ------
    ValueError
        If the channel does not carry EDF ranges.

    Examples
    --------
    >>> ch = Channel(1, "ECG", "ECG", None, units="edf-digital",
    ...              special={"physical_min": -1.0, "physical_max": 1.0,
    ...                       "digital_min": 0, "digital_max": 100})
    >>> edf_physical_values(ch, np.array([0, 50, 100])).tolist()
    [-1.0, 0.0, 1.0]
    """
    sp = channel.special
    try:
        pmin, pmax = float(sp["physical_min"]), float(sp["physical_max"])
        dmin, dmax = float(sp["digital_min"]), float(sp["digital_max"])
    except KeyError:
        raise ValueError(f"channel {channel.label} carries no EDF ranges") from None
    scale = (pmax - pmin) / (dmax - dmin)
    return pmin + (np.asarray(values, dtype=np.float64) - dmin) * scale


def _ascii(raw: bytes, source: str, what: str) -> str:
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise InputError(source, f"EDF {what} is not ASCII text", f"byte {exc.start}") from None


def _int_field(text: str, name: str, where: str, source: str) -> int:
    token = text.strip()
    try:
        return int(token)
    except ValueError:
        raise InputError(source, f"EDF {name} {token!r} is not an integer", where) from None


def _float_field(text: str, name: str, where: str, source: str) -> float:
    token = text.strip()
    try:
        value = float(token)
    except ValueError:
        raise InputError(source, f"EDF {name} {token!r} is not a number", where) from None
    if not math.isfinite(value):
        raise InputError(source, f"EDF {name} {token!r} is not a finite number", where)
    return value


def _signal_headers(raw: bytes, n_signals: int, source: str) -> list[dict[str, Any]]:
    """Each signal's header fields, numbers parsed and checked."""
    text = _ascii(raw, source, "signal header")
    signals: list[dict[str, Any]] = [{} for _ in range(n_signals)]
    offset = 0
    for name, width in _SIGNAL_FIELDS:
        for i in range(n_signals):
            signals[i][name] = text[offset + i * width : offset + (i + 1) * width].strip()
        offset += width * n_signals
    for i, sig in enumerate(signals):
        where = f"signal {i + 1} ({sig['label'] or 'no label'})"
        spr = _int_field(sig["samples_per_record"], "samples per record", where, source)
        if spr < 1:
            raise InputError(source, f"samples per record {spr} must be >= 1", where)
        sig["samples_per_record"] = spr
        if sig["label"] == ANNOTATIONS_LABEL:
            continue
        for key in ("physical_min", "physical_max"):
            sig[key] = _float_field(sig[key], key.replace("_", " "), where, source)
        for key in ("digital_min", "digital_max"):
            sig[key] = _int_field(sig[key], key.replace("_", " "), where, source)
        if not -32768 <= sig["digital_min"] < sig["digital_max"] <= 32767:
            raise InputError(
                source, f"digital range {sig['digital_min']}..{sig['digital_max']} is not an "
                "increasing int16 range", where,
            )
        if sig["physical_min"] == sig["physical_max"]:
            raise InputError(source, f"physical minimum equals maximum ({sig['physical_min']})",
                             where)
    return signals


def _annotations(
    columns: list[np.ndarray], n_records: int, source: str
) -> tuple[list[float] | None, list[tuple[float, float | None, str]]]:
    """Record onsets (from the time-keeping TALs) and the annotations with text."""
    if not columns:
        return None, []
    onsets: list[float] = []
    found: list[tuple[float, float | None, str]] = []
    for r in range(n_records):
        for k, col in enumerate(columns):
            raw = col[r].astype("<i2").tobytes()
            tals = [t for t in raw.split(b"\x00") if t]
            where = f"data record {r + 1}, annotation signal {k + 1}"
            for j, tal in enumerate(tals):
                onset, dur, texts = _tal(tal, source, where)
                if k == 0 and j == 0:
                    onsets.append(onset)  # the time-keeping TAL of the record
                found.extend((onset, dur, t) for t in texts if t)
            if k == 0 and not tals:
                raise InputError(source, "annotation signal without its time-keeping TAL", where)
    return onsets, found


def _tal(tal: bytes, source: str, where: str) -> tuple[float, float | None, list[str]]:
    """One TAL: onset, duration (or None), texts."""
    if not tal.endswith(b"\x14"):
        raise InputError(source, f"malformed annotation {tal[:30]!r} (no closing 0x14)", where)
    parts = tal.split(b"\x14")
    stamp = parts[0].split(b"\x15")
    try:
        onset_text = stamp[0].decode("ascii")
        if onset_text[:1] not in "+-" or not onset_text[1:]:
            raise ValueError
        onset = float(onset_text)
        dur = float(stamp[1].decode("ascii")) if len(stamp) > 1 and stamp[1] else None
        if len(stamp) > 2 or not math.isfinite(onset) or (dur is not None and
                                                           not (math.isfinite(dur) and dur >= 0)):
            raise ValueError
    except (ValueError, UnicodeDecodeError):
        raise InputError(source, f"malformed annotation onset/duration {parts[0][:30]!r}",
                         where) from None
    texts = [p.decode("utf-8", "replace") for p in parts[1:-1]]
    return onset, dur, texts


def _devices(
    signals: list[dict[str, Any]], ordinary: list[int], column: Any, duration_s: float,
    n_records: int, onsets: list[float] | None, family: str, source: str,
) -> list[Device]:
    """Ordinary signals grouped by transducer MAC, in the order they first appear."""
    groups: dict[str, list[int]] = {}
    firmware: dict[str, str] = {}
    for i in ordinary:
        m = _MAC_RE.match(signals[i]["transducer"])
        name = m.group(1) if m else "edf"
        groups.setdefault(name, []).append(i)
        if m and m.group(2):
            firmware.setdefault(name, m.group(2))
    devices = []
    for position, (name, members) in enumerate(groups.items()):
        spr = signals[members[0]]["samples_per_record"]
        for i in members[1:]:
            if signals[i]["samples_per_record"] != spr:
                raise InputError(
                    source,
                    "EDF signals at different rates are not supported "
                    f"({signals[members[0]]['label']}: {spr / duration_s:g} Hz, "
                    f"{signals[i]['label']}: {signals[i]['samples_per_record'] / duration_s:g} Hz)",
                    f"device {name}",
                )
        rate_hz = spr / duration_s
        samples = np.column_stack([column(i).reshape(-1) for i in members]).astype(np.int64)
        numbers = _channel_numbers([signals[i] for i in members])
        channels = [
            Channel(
                number=numbers[k],
                label=signals[i]["label"],
                sensor=signals[i]["label"],
                resolution_bits=None,
                units=UNITS,
                special={
                    "physical_dimension": signals[i]["physical_dimension"],
                    "physical_min": signals[i]["physical_min"],
                    "physical_max": signals[i]["physical_max"],
                    "digital_min": signals[i]["digital_min"],
                    "digital_max": signals[i]["digital_max"],
                    "prefiltering": signals[i]["prefiltering"],
                    "transducer": signals[i]["transducer"],
                    "edf_signal": i + 1,
                },
            )
            for k, i in enumerate(members)
        ]
        meta: dict[str, Any] = {"transducer": signals[members[0]]["transducer"]}
        if name in firmware:
            fw = firmware[name]
            meta["firmware version"] = int(fw) if fw.isdigit() else fw
        devices.append(Device(
            name=name,
            family=family,
            sampling_rate_hz=rate_hz,
            channels=channels,
            samples=np.ascontiguousarray(samples),
            sample_index=_sample_index(onsets, spr, rate_hz, n_records, source, name),
            position=position,
            metadata=meta,
        ))
    return devices


def _channel_numbers(sigs: list[dict[str, Any]]) -> list[int]:
    """Channel numbers from OpenSignals' ``"<channel>,<bits>"`` prefiltering field, else 1..k."""
    found = [_CHANNEL_RES_RE.match(s["prefiltering"]) for s in sigs]
    if all(found):
        numbers = [int(m.group(1)) for m in found if m]
        if len(set(numbers)) == len(numbers):
            return numbers
    return list(range(1, len(sigs) + 1))


def _sample_index(
    onsets: list[float] | None, spr: int, rate_hz: float, n_records: int, source: str, name: str
) -> np.ndarray:
    """arange(n), or on EDF+D each record placed at its time-keeping onset."""
    if onsets is None:
        return np.arange(n_records * spr, dtype=np.int64)
    first = np.rint((np.asarray(onsets) - onsets[0]) * rate_hz).astype(np.int64)
    index = (first[:, None] + np.arange(spr, dtype=np.int64)[None, :]).reshape(-1)
    bad = np.flatnonzero(np.diff(index) <= 0)
    if bad.size:
        record = int(bad[0]) // spr + 2
        raise InputError(source, "EDF+D record overlaps the one before it",
                         f"device {name}, data record {record}")
    return index


def _notes(devices: list[Device], plux: bool, head: dict[str, str]) -> list[str]:
    """What a user must know about the values and the date."""
    notes = []
    for dev in devices:
        for k, ch in enumerate(dev.channels):
            sp = ch.special
            col = dev.samples[:, k]
            outside = int(np.count_nonzero((col < sp["digital_min"]) | (col > sp["digital_max"])))
            if outside:
                notes.append(f"{dev.name} {ch.label}: {outside} values outside the digital range "
                             f"{sp['digital_min']}..{sp['digital_max']}")
    ranges = sorted({f"{c.special['digital_min']}..{c.special['digital_max']}"
                     for d in devices for c in d.channels})
    if plux:
        notes.append(
            "values were rescaled by the OpenSignals EDF export (digital range "
            f"{', '.join(ranges)}), not ADC counts, and may be lossy: do not use them for "
            "calibration (Channel.special holds the physical/digital ranges to convert them)"
        )
        notes.append(
            f"the header's start date/time ({head['startdate']} {head['starttime']}) is the "
            "export date, not the recording date"
        )
    else:
        notes.append(
            "values are EDF digital values (digital range "
            f"{', '.join(ranges)}), not known to be ADC counts; Channel.special holds the "
            "physical/digital ranges to convert them"
        )
    return notes


def _family(recording_field: str) -> str:
    """Device family named in the recording field (``PluxFile X ['biosignalsplux']``)."""
    m = _FAMILY_LIST_RE.search(recording_field) or _FAMILY_WORD_RE.search(recording_field)
    return m.group(1) if m else "edf"
