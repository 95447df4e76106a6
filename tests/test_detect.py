"""Format detection by content."""

from __future__ import annotations

import pytest
from helpers import sample

from gonioflow.ingest.detect import detect_format


@pytest.mark.parametrize("name, kind", [
    ("ecg_sample.txt", "opensignals-txt"), ("eda_hot_surface.txt", "opensignals-txt"),
    ("ecg_sample.h5", "opensignals-h5"), ("GON.h5", "opensignals-h5"),
    ("supine_1min.edf", "edf+"),
])
def test_real_files(name, kind):
    assert detect_format(sample(name).read_bytes()[:4096]) == kind


def test_made_up_heads():
    assert detect_format(b"") == "empty"
    assert detect_format(b"\xef\xbb\xbf# OpenSignals Text File Format\n") == "opensignals-txt"
    assert detect_format(b"Biometrics DataLog File V1\x00\x01") == "datalog-binary"
    assert detect_format(b"Channel 1: 'FX', 10 values, engineering units: deg\n") == "datalog-txt"
    assert detect_format(bytes(range(256)) * 4) == "binary"
    assert detect_format(b"time,knee\n0,1\n") == "unknown"
    assert detect_format(bytes(512) + b"\x89HDF\r\n\x1a\n" + bytes(64)) == "opensignals-h5"
