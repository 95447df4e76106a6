"""Calibration protocol TOML: parsing, round trip, refusals."""

from __future__ import annotations

import tomllib

import pytest

from gonioflow.calibrate.protocol import Protocol, ProtocolEvent, format_protocol, parse_protocol
from gonioflow.errors import InputError


def test_round_trip_with_montage_and_times():
    p = Protocol((ProtocolEvent("hip", 0.0), ProtocolEvent("hip", 92.5, 12.25),
                  ProtocolEvent("ankle", -30.0)), {"hip": 'odd "label"', "ankle": "a5"})
    text = format_protocol(p)
    assert tomllib.loads(text)["event"][1] == {"joint": "hip", "angle_deg": 92.5, "time_s": 12.25}
    assert parse_protocol(text, source="x.toml") == p


@pytest.mark.parametrize("text, what", [
    ("[[event]]\njoint = 'hip'\n", "angle_deg must be a number"),
    ("[[event]]\njoint = 'elbow'\nangle_deg = 3\n", "joint 'elbow' is not one of"),
    ("[[event]]\njoint = 'hip'\nangle_deg = nan\n", "must be finite"),
    ("[[event]]\njoint = 'hip'\nangle_deg = 1\ntime_s = -2\n", "negative"),
    ("[montage]\nelbow = 'x'\n[[event]]\njoint = 'hip'\nangle_deg = 1\n", "unknown joint"),
    ("[montage]\nhip = 'x'\n", "no [[event]]"),
    ("[[event]\n", "invalid TOML"),
    ("[[event]]\njoint = 'hip'\nangle = 3\nangle_deg = 1\n", "unknown keys angle"),
])
def test_refusals(text, what):
    with pytest.raises(InputError, match=what.replace("[", r"\[")) as exc:
        parse_protocol(text, source="p.toml")
    assert str(exc.value).startswith("p.toml: ")
