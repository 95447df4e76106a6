"""gonioflow.ingest: read any supported recording into one :class:`~gonioflow.recording.Recording`.

Formats, told apart by content (not extension): OpenSignals text (.txt), OpenSignals HDF5 (.h5),
OpenSignals EDF+ exports (rescaled, flagged as such), and Biometrics DataLOG text exports.
The parsers take bytes; :func:`read_recording` is the one function here that opens a path, and it
also picks up an ``<name>_EventsAnnotation.txt`` sidecar beside the file.

Examples
--------
>>> from gonioflow.ingest import read_recording          # doctest: +SKIP
>>> rec = read_recording("session/calibration.txt")     # doctest: +SKIP
>>> rec.devices[0].channels[0].sensor                   # doctest: +SKIP
'GONIO'
"""

from __future__ import annotations

import hashlib
import logging
import math
import threading
from pathlib import Path

from gonioflow.errors import InputError
from gonioflow.ingest.detect import detect_format
from gonioflow.ingest.events import digital_events, parse_annotations, rising_edges
from gonioflow.ingest.nseq import sample_index_from_nseq
from gonioflow.ingest.transfer import (
    nominal_counts_per_deg,
    nominal_gonio_counts,
    nominal_gonio_deg,
)
from gonioflow.recording import Recording

log = logging.getLogger("gonioflow.ingest")

__all__ = [
    "detect_format",
    "digital_events",
    "nominal_counts_per_deg",
    "nominal_gonio_counts",
    "nominal_gonio_deg",
    "parse_annotations",
    "parse_recording",
    "read_recording",
    "rising_edges",
    "sample_index_from_nseq",
]


def parse_recording(data: bytes, *, source: str, allow_truncated: bool = False,
                    rate_hz: float | None = None) -> Recording:
    """Parse a recording held in memory, whatever its format.

    Parameters
    ----------
    data : bytes
        The file's content.
    source : str
        Its name, for messages and metadata.
    allow_truncated : bool
        Keep the complete rows of a text recording whose last row is cut short.
    rate_hz : float, optional
        The sampling rate of a file that states none (a DataLOG text export without a rate;
        the CLI's ``--rate-hz``). A file that states a rate keeps it, and is refused when
        ``rate_hz`` differs from it.

    Returns
    -------
    Recording

    Raises
    ------
    InputError
        Unknown or malformed content; a ``rate_hz`` that is not a finite number > 0 or that
        differs from the rate the file states.

    Examples
    --------
    >>> parse_recording(b"", source="x.txt")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: x.txt: empty file
    >>> text = b"Channel 1: 'knee', 2 values, engineering units: deg\\n1.5\\n2.5\\n"
    >>> parse_recording(text, source="k.txt", rate_hz=100.0).devices[0].sampling_rate_hz
    100.0
    """
    if rate_hz is not None and (isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float)
                                or not math.isfinite(rate_hz) or rate_hz <= 0):
        raise InputError(source, f"--rate-hz must be a finite number > 0, got {rate_hz!r}")
    rec = _parse(data, source=source, allow_truncated=allow_truncated, rate_hz=rate_hz)
    if rate_hz is not None and rec.format != "datalog-txt":
        for dev in rec.devices:
            if abs(dev.sampling_rate_hz - rate_hz) > 1e-9 * rate_hz:
                raise InputError(source, f"the file says {dev.sampling_rate_hz:g} Hz (device "
                                 f"{dev.name}) but --rate-hz says {rate_hz:g} Hz: give --rate-hz "
                                 "only for a file that states no rate (or the same rate)")
    return rec


def _parse(data: bytes, *, source: str, allow_truncated: bool, rate_hz: float | None
           ) -> Recording:
    """Dispatch on the detected format (see :func:`parse_recording`)."""
    data = _as_utf8_text(data, source)
    kind = detect_format(data[:4096])
    if kind == "empty" or not data or data.isspace():  # (strip() would copy the file)
        raise InputError(source, "empty file")
    if kind == "opensignals-txt":
        from gonioflow.ingest.opensignals_txt import parse_opensignals_txt

        return parse_opensignals_txt(data, source=source, allow_truncated=allow_truncated)
    if kind == "opensignals-h5":
        from gonioflow.ingest.opensignals_h5 import parse_opensignals_h5

        return parse_opensignals_h5(data, source=source)
    if kind == "edf+":
        from gonioflow.ingest.edf import parse_edf

        return parse_edf(data, source=source)
    if kind == "datalog-txt":
        from gonioflow.ingest.datalog import parse_datalog_txt

        return parse_datalog_txt(data, source=source, allow_truncated=allow_truncated,
                                 rate_hz=rate_hz)
    if kind == "datalog-binary":
        raise InputError(
            source, "Biometrics DataLOG binary (.log) is not read; export it as text from DataLOG"
        )
    if kind == "binary":
        raise InputError(source, "binary content of no known recording format")
    raise InputError(
        source, "unknown file type (not OpenSignals TXT/HDF5/EDF+ nor a DataLOG text export)"
    )


def _as_utf8_text(data: bytes, source: str) -> bytes:
    """A UTF-16 text recording as UTF-8, a CR-only one with "\\n" line ends; others as given.

    HDF5 and EDF+ files (binary) are left alone.
    """
    from gonioflow.ingest.detect import decode_text_bytes, utf16_encoding

    if utf16_encoding(data) is not None:
        return decode_text_bytes(data, source).encode("utf-8")
    head = data[:4096]
    if b"\n" in head or b"\r" not in head or detect_format(head) in (
            "opensignals-h5", "edf+", "datalog-binary", "binary"):
        return data
    if b"\n" not in data:  # old Mac line ends: every line end a lone CR
        return data.replace(b"\r", b"\n")
    return data


def read_recording(path: str | Path, *, allow_truncated: bool = False,
                   rate_hz: float | None = None) -> Recording:
    """Read a recording from a file, and its ``_EventsAnnotation.txt`` sidecar if present.

    Parameters
    ----------
    path : str or Path
        The recording.
    allow_truncated : bool
        Keep the complete rows of a text recording whose last row is cut short.
    rate_hz : float, optional
        The sampling rate of a file that states none (see :func:`parse_recording`).

    Returns
    -------
    Recording
        Its ``events`` hold the digital-input edges and, after them, any sidecar annotations.

    Raises
    ------
    InputError
        Missing path, a directory, unreadable or malformed content.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from gonioflow.synth import synth_exercise
    >>> from gonioflow.ingest.opensignals_txt_writer import format_opensignals_txt
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "heel.dat"   # judged by content
    >>> _ = path.write_bytes(format_opensignals_txt(
    ...     synth_exercise("heel_slide", seed=1, repetitions=1).recording))
    >>> rec = read_recording(path)
    >>> rec.format, rec.devices[0].channels[0].sensor, len(rec.sha256)
    ('opensignals-txt', 'GONIO', 64)
    >>> read_recording(path.with_name("missing.txt"))
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: ...missing.txt: no such file
    """
    path = Path(path)
    source = str(path)
    try:
        path.stat()
    except OSError as exc:
        if exc.errno == 40:  # ELOOP
            raise InputError(source, "is a symlink loop") from None
    if not path.exists():
        raise InputError(source, "no such file")
    if path.is_dir():
        raise InputError(source, "is a directory, not a recording")
    if not path.is_file():
        raise InputError(source, "is not a regular file (a device or a pipe?)")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(source, f"cannot be read ({exc.strerror})") from None
    # hashlib releases the GIL on large buffers: the hash is taken while the bytes are parsed
    digest = hashlib.sha256()
    failed: list[BaseException] = []

    def take_hash() -> None:
        try:
            digest.update(data)
        except BaseException as exc:  # noqa: BLE001 - re-raised below, in this thread
            failed.append(exc)

    hasher = threading.Thread(target=take_hash, name="gonioflow-sha256", daemon=True)
    hasher.start()
    try:
        rec = parse_recording(data, source=source, allow_truncated=allow_truncated,
                              rate_hz=rate_hz)
    finally:
        hasher.join()
    if failed:  # never a recording with the hash of nothing
        raise failed[0]
    rec.sha256 = digest.hexdigest()
    log.info("%s: %s, %d device(s), %d event(s)", source, rec.format, len(rec.devices),
             len(rec.events))
    sidecar = path.with_name(f"{path.stem}_EventsAnnotation.txt")
    if sidecar.is_file():
        try:
            text = sidecar.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise InputError(str(sidecar), f"cannot be read ({exc.strerror})") from None
        rec.events = sorted(rec.events + parse_annotations(text, source=str(sidecar)),
                            key=lambda e: (e.time_s, e.device, e.source))
        rec.notes.append(f"annotations read from {sidecar.name}")
    return rec
