"""Write a :class:`~gonioflow.recording.Recording` as an OpenSignals text file (.txt).

The layout is the one OpenSignals writes for biosignalsplux-style devices (checked on the real
samples ``sync_cable_light.txt``, ``ecg_sample.txt`` and
``signal_sample_single_hub_cACC_2017_1_20.txt``)::

    # OpenSignals Text File Format
    # {"<device>": {"sensor": [...], "device name": ..., "column": ["nSeq", "DI", ...], ...}}
    # EndOfHeader
    0\t0\t32768\t...\t            (tab-separated integers, a trailing tab, "\\n" line ends)

Header keys, per device, in the order of a 2019 biosignalsplux file: ``sensor``, ``device name``,
``column``, ``sync interval``, ``time``, ``comments``, ``device connection``, ``channels``,
``keywords``, ``mode``, ``digital IO``, ``firmware version``, ``device``, ``position``,
``sampling rate``, ``label``, ``resolution``, ``date``, ``special``. A recording that was itself
read from an OpenSignals text file keeps its own header's keys and order (older files have no
``keywords`` and write ``date`` after ``channels``), so reading and writing such a file gives the
same bytes back.

The keys that describe the data (``sensor``, ``column``, ``channels``, ``device``, ``position``,
``sampling rate``, ``label``, ``resolution``, ``special``) come from the :class:`Device` and its
channels; the rest from ``Device.metadata``, then ``Recording.date``/``time``, then defaults.
nSeq counts on from the device's first nSeq (0 when it has none) following ``sample_index``, as
biosignalsplux text files do (no wrap at 65535): dropped samples are missing rows, and the counter
skips them.

This module does no file I/O: :func:`format_opensignals_txt` returns bytes.

Examples
--------
>>> import numpy as np
>>> from gonioflow.recording import Channel, Device, Recording
>>> dev = Device("00:07:80:00:00:01", "biosignalsplux", 1000.0,
...              [Channel(1, "knee_fe", "GONIO", 16)], np.array([[32768], [32900]]),
...              sample_index=np.array([0, 2]), digital={"DI": np.array([0, 1])})
>>> text = format_opensignals_txt(Recording([dev], "opensignals-txt", "x.txt")).decode()
>>> text.splitlines()[3:]
['0\\t0\\t32768\\t', '2\\t1\\t32900\\t']
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from gonioflow.recording import Device, Recording

FIRST_LINE = "# OpenSignals Text File Format"
END_OF_HEADER = "# EndOfHeader"

#: Header keys of one device, in the order a biosignalsplux text file writes them.
HEADER_KEYS = (
    "sensor", "device name", "column", "sync interval", "time", "comments", "device connection",
    "channels", "keywords", "mode", "digital IO", "firmware version", "device", "position",
    "sampling rate", "label", "resolution", "date", "special",
)

#: Values of the keys that neither the Device nor its metadata give.
HEADER_DEFAULTS: dict[str, Any] = {
    "sync interval": 2,
    "time": "0:0:0.0",
    "comments": "",
    "keywords": "",
    "mode": 0,
    "digital IO": [0, 1],
    "firmware version": 773,
    "date": "1970-1-1",
}

_DERIVED_KEYS = frozenset(
    ("sensor", "column", "channels", "device", "position", "sampling rate", "label",
     "resolution", "special")
)


def format_opensignals_txt(recording: Recording) -> bytes:
    """The bytes of an OpenSignals text file holding ``recording``.

    Parameters
    ----------
    recording : Recording
        One or more biosignalsplux-style devices (columns nSeq, DI, one per analog channel), each
        with integer ADC counts. All devices must have the same number of rows (a text file has
        one row per line, the devices' columns side by side in ``position`` order).

    Returns
    -------
    bytes
        UTF-8 text with "\\n" line ends and a trailing tab on every data row.

    Raises
    ------
    ValueError
        No devices; devices with different row counts; a BITalino device or a digital line other
        than DI; samples that are not integer counts, or outside ``0..2**resolution - 1``; DI
        values other than 0 and 1; a ``sample_index`` that does not increase.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device, Recording
    >>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(1, "hip_fe", "GONIO", 16)],
    ...              np.array([[32768]]), np.array([0]))
    >>> format_opensignals_txt(Recording([dev], "opensignals-txt", "x.txt")).splitlines()[0]
    b'# OpenSignals Text File Format'
    """
    if not recording.devices:
        raise ValueError("a recording without devices cannot be written")
    devices = sorted(recording.devices, key=lambda d: d.position)
    n_rows = devices[0].n_rows
    if any(d.n_rows != n_rows for d in devices):
        raise ValueError("devices have different numbers of rows; a text file needs equal rows")
    original = recording.header if recording.format == "opensignals-txt" else {}
    header = {d.name: _device_header(d, recording, original.get(d.name)) for d in devices}
    blocks = [_device_block(d) for d in devices]
    block = blocks[0] if len(blocks) == 1 else np.hstack(blocks)
    head = f"{FIRST_LINE}\n# {json.dumps(header)}\n{END_OF_HEADER}\n"
    return head.encode("utf-8") + _rows_text(block)


def _device_header(dev: Device, rec: Recording, original: Any) -> dict[str, Any]:
    """One device's header entry: the original keys and order where known, else HEADER_KEYS."""
    family = dev.family.lower()
    if family.startswith("bitalino"):
        raise ValueError(f"device {dev.name}: BITalino layout ({dev.family}) is not written")
    lines = _digital_lines(dev)
    for ch in dev.channels:
        if ch.resolution_bits is None:
            raise ValueError(f"device {dev.name}, channel {ch.label}: no ADC resolution "
                             "(engineering units cannot be written as counts)")
    meta = dev.metadata
    rate: Any = dev.sampling_rate_hz
    written_rate = meta.get("sampling rate")
    if isinstance(written_rate, int | float) and float(written_rate) == float(rate):
        rate = written_rate
    elif float(rate).is_integer():
        rate = int(rate)
    derived = {
        "sensor": [ch.sensor for ch in dev.channels],
        "column": ["nSeq", *lines, *(ch.label for ch in dev.channels)],
        "channels": [ch.number for ch in dev.channels],
        "device": dev.family,
        "position": dev.position,
        "sampling rate": rate,
        "label": [ch.label for ch in dev.channels],
        "resolution": [ch.resolution_bits for ch in dev.channels],
        "special": [dict(ch.special) for ch in dev.channels],
    }
    fallback = {
        **HEADER_DEFAULTS,
        "device name": dev.name,
        "device connection": f"BTH{dev.name}",
        "date": rec.date if rec.date is not None else HEADER_DEFAULTS["date"],
        "time": rec.time if rec.time is not None else HEADER_DEFAULTS["time"],
    }
    if isinstance(original, dict) and original:
        keys = list(original)
        keys += [k for k in HEADER_KEYS if k in _DERIVED_KEYS and k not in keys]
    else:
        keys = list(HEADER_KEYS)
    out: dict[str, Any] = {}
    for key in keys:
        if key in derived:
            out[key] = derived[key]
        elif key in meta:
            out[key] = _jsonable(meta[key])
        elif isinstance(original, dict) and key in original:
            out[key] = original[key]
        else:
            out[key] = fallback.get(key, "")
    return out


def _digital_lines(dev: Device) -> list[str]:
    """The device's digital columns: always DI for biosignalsplux-style devices."""
    other = [line for line in dev.digital if line != "DI"]
    if other:
        raise ValueError(f"device {dev.name}: digital line(s) {', '.join(other)} have no column "
                         "in the biosignalsplux layout (nSeq, DI, channels)")
    return ["DI"]


def _device_block(dev: Device) -> np.ndarray:
    """The device's columns as int64: nSeq, DI, one per analog channel."""
    n = dev.n_rows
    index = np.asarray(dev.sample_index, dtype=np.int64)
    if index.shape != (n,):
        raise ValueError(f"device {dev.name}: sample_index has shape {index.shape}, "
                         f"expected ({n},)")
    if n > 1 and np.any(np.diff(index) <= 0):
        raise ValueError(f"device {dev.name}: sample_index does not increase")
    start = int(dev.nseq[0]) if dev.nseq is not None and len(dev.nseq) else 0
    nseq = start + (index - index[0] if n else index)
    di = dev.digital.get("DI")
    di = np.zeros(n, dtype=np.int64) if di is None else np.asarray(di)
    if di.shape != (n,) or (n and not np.all((di == 0) | (di == 1))):
        raise ValueError(f"device {dev.name}: DI must hold one 0 or 1 per row")
    samples = np.asarray(dev.samples)
    n_ch = len(dev.channels)
    if samples.shape != (n, n_ch):
        raise ValueError(f"device {dev.name}: samples have shape {samples.shape}, "
                         f"expected ({n}, {n_ch})")
    if not np.issubdtype(samples.dtype, np.integer):
        if not np.all(np.isfinite(samples)) or not np.all(samples == np.round(samples)):
            raise ValueError(f"device {dev.name}: samples are not integer ADC counts")
    samples = samples.astype(np.int64)
    for k, ch in enumerate(dev.channels):
        col = samples[:, k]
        bad = np.flatnonzero((col < 0) | (col > ch.adc_max))
        if bad.size:
            raise ValueError(f"device {dev.name}, channel {ch.label}: value {int(col[bad[0]])} "
                             f"at row {int(bad[0])} outside 0..{ch.adc_max}")
    return np.column_stack([nseq, di.astype(np.int64), samples]).astype(np.int64)


def _rows_text(block: np.ndarray) -> bytes:
    """Tab-separated rows, each with a trailing tab and a "\\n"."""
    if block.shape[0] == 0:
        return b""
    fmt = "%d\t" * block.shape[1]
    return ("\n".join(map(fmt.__mod__, map(tuple, block.tolist()))) + "\n").encode("ascii")


def _jsonable(value: Any) -> Any:
    """Metadata values as JSON-native types (HDF5 readers hand numpy scalars and arrays)."""
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return value
