"""Which kind of recording a file holds, judged by its content (not its extension).

Examples
--------
>>> detect_format(b"# OpenSignals Text File Format\\n# {}\\n# EndOfHeader\\n")
'opensignals-txt'
>>> detect_format(b"\\x89HDF\\r\\n\\x1a\\n" + bytes(100))
'opensignals-h5'
"""

from __future__ import annotations

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
OPENSIGNALS_TXT_MAGIC = b"# OpenSignals Text File Format"
DATALOG_BINARY_MAGIC = b"Biometrics DataLog File"


def detect_format(head: bytes) -> str:
    """Name the format of a file from its first bytes (4 KiB or more is plenty).

    Parameters
    ----------
    head : bytes
        The beginning of the file.

    Returns
    -------
    str
        One of "opensignals-txt", "opensignals-h5", "edf+", "datalog-txt",
        "datalog-binary", "empty", "binary" (unrecognised bytes) or "unknown" (unrecognised text).

    Examples
    --------
    >>> detect_format(b"\\xef\\xbb\\xbf# OpenSignals Text File Format\\n")   # a BOM is skipped
    'opensignals-txt'
    >>> detect_format(b""), detect_format(b"time,angle\\n0,1\\n"), detect_format(b"\\x00\\x01")
    ('empty', 'unknown', 'binary')
    """
    if not head:
        return "empty"
    # HDF5 may carry a user block: the signature sits at 0, 512, 1024, 2048, ...
    for offset in (0, 512, 1024, 2048):
        if head[offset : offset + 8] == HDF5_SIGNATURE:
            return "opensignals-h5"
    body = head.lstrip(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark some editors add
    if body.startswith(OPENSIGNALS_TXT_MAGIC):
        return "opensignals-txt"
    if body.startswith(DATALOG_BINARY_MAGIC):
        return "datalog-binary"
    if _looks_like_edf(head):
        return "edf+"
    if b"\x00" in head[:4096]:
        return "binary"
    try:
        text = body[:4096].decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = body[:4096].decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes every byte
            return "binary"
        if sum(ch.isprintable() or ch in "\t\r\n" for ch in text) < 0.95 * len(text):
            return "binary"
    if _looks_like_datalog(text):
        return "datalog-txt"
    if sum(ch.isprintable() or ch in "\t\r\n" for ch in text) < 0.95 * max(len(text), 1):
        return "binary"
    return "unknown"


def _looks_like_edf(head: bytes) -> bool:
    """EDF: an 8-byte version field "0" then spaces, and an ASCII 256-byte fixed header."""
    if len(head) < 256 or head[:8] != b"0       ":
        return False
    try:
        fixed = head[:256].decode("ascii")
    except UnicodeDecodeError:
        return False
    records = fixed[236:244].strip()  # -1 while a recorder is still writing
    return (records.isdigit() or records == "-1") and fixed[252:256].strip().isdigit()


def _looks_like_datalog(text: str) -> bool:
    """Biometrics DataLOG text export: a header of ``Channel N: 'NAME', K values, ...`` lines."""
    import re

    return re.search(r"^\s*Channel\s+\d+\s*:\s*'[^']*'\s*,\s*\d+\s+values", text, re.M) is not None
