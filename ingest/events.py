"""Events: rising edges of digital inputs, and OpenSignals' ``_EventsAnnotation.txt`` sidecar.

The push button of the calibration protocol is wired to the hub's digital port: pressing it takes
DI from 0 to 1, and each rising edge is one event. A line already high in the first row is not an
event (nothing rose). On BITalino the inputs are I1 and I2; outputs (O1, O2) give no events.

The annotation sidecar has one row per annotation: ``MAC, CHANNEL, ID, START, END`` (seconds),
separated by tabs, commas or semicolons; lines starting with ``#`` are comments.

Examples
--------
>>> import numpy as np
>>> rising_edges(np.array([1, 0, 0, 1, 1, 0, 1])).tolist()
[3, 6]
"""

from __future__ import annotations

import re

import numpy as np

from gonioflow.errors import InputError
from gonioflow.recording import Device, Event, Recording

INPUT_LINES = ("DI", "I1", "I2")


def rising_edges(line: np.ndarray) -> np.ndarray:
    """Row indices where a digital line goes from 0 (or below 1) to 1 or above.

    Examples
    --------
    >>> rising_edges(np.array([0, 1, 1, 0, 1])).tolist()
    [1, 4]
    """
    high = np.asarray(line) > 0
    return np.flatnonzero(high[1:] & ~high[:-1]) + 1


def digital_events(device: Device) -> list[Event]:
    """One event per rising edge of each of the device's digital inputs, in time order.

    Examples
    --------
    >>> from gonioflow.recording import Channel
    >>> dev = Device("d", "biosignalsplux", 1000.0, [], np.zeros((4, 0)), np.arange(4),
    ...              digital={"DI": np.array([0, 1, 0, 1])})
    >>> [(e.time_s, e.source, e.row) for e in digital_events(dev)]
    [(0.001, 'DI', 1), (0.003, 'DI', 3)]
    """
    index, rate_hz = device.sample_index, float(device.sampling_rate_hz)
    events = [  # the time of the edge rows only (device.time_s is one float per row)
        Event(float(index[i] / rate_hz), device.name, line, int(i))
        for line in INPUT_LINES
        if line in device.digital
        for i in rising_edges(device.digital[line])
    ]
    return sorted(events, key=lambda e: (e.time_s, e.source))


def recording_events(devices: list[Device]) -> list[Event]:
    """Every device's digital-input events, in time order (then by device).

    Examples
    --------
    >>> a = Device("a", "biosignalsplux", 1000.0, [], np.zeros((3, 0)), np.arange(3),
    ...            digital={"DI": np.array([0, 0, 1])})
    >>> b = Device("b", "biosignalsplux", 1000.0, [], np.zeros((3, 0)), np.arange(3),
    ...            digital={"DI": np.array([0, 1, 1])})
    >>> [(e.device, e.row) for e in recording_events([a, b])]
    [('b', 1), ('a', 2)]
    """
    return sorted((e for dev in devices for e in digital_events(dev)),
                  key=lambda e: (e.time_s, e.device))


def opensignals_recording(devices: list[Device], *, format: str, source: str, meta: dict,
                          notes: list[str], header: dict) -> Recording:
    """A Recording of OpenSignals devices, with their digital-input events.

    Date and time come from ``meta`` (the first device's settings), as written.

    Examples
    --------
    >>> dev = Device("a", "biosignalsplux", 1000.0, [], np.zeros((2, 0)), np.arange(2),
    ...              digital={"DI": np.array([0, 1])})
    >>> rec = opensignals_recording([dev], format="opensignals-txt", source="x.txt",
    ...                             meta={"date": "2026-1-2", "time": 9}, notes=[], header={})
    >>> rec.date, rec.time, len(rec.events)
    ('2026-1-2', '9', 1)
    """
    def text(value: object) -> str | None:
        return None if value is None else str(value)

    return Recording(devices=devices, format=format, source=source, date=text(meta.get("date")),
                     time=text(meta.get("time")), events=recording_events(devices), notes=notes,
                     header=header)


def parse_annotations(text: str, *, source: str) -> list[Event]:
    """Events from the text of an ``<name>_EventsAnnotation.txt`` sidecar.

    Parameters
    ----------
    text : str
        The sidecar's content.
    source : str
        Its path, for messages.

    Returns
    -------
    list of Event
        One per row, with ``source="annotation"``, label ``"<CHANNEL>:<ID>"``, start and end.

    Raises
    ------
    InputError
        A row without five fields, or a START/END that is not a number or ends before it starts.

    Examples
    --------
    >>> ev = parse_annotations("# MAC\\tCHANNEL\\tID\\tSTART\\tEND\\nAA\\t1\\t2\\t3.5\\t3.7\\n",
    ...                        source="x_EventsAnnotation.txt")
    >>> (ev[0].device, ev[0].label, ev[0].time_s, ev[0].end_s)
    ('AA', '1:2', 3.5, 3.7)
    """
    events = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in re.split(r"[\t,;]", line) if f.strip()]
        if len(fields) != 5:
            raise InputError(
                source, f"annotation row has {len(fields)} fields, expected 5 "
                "(MAC, CHANNEL, ID, START, END)", f"line {number}"
            )
        mac, channel, ident, start, end = fields
        try:
            start_s, end_s = float(start), float(end)
        except ValueError:
            if number == 1:  # a header row without '#'
                continue
            raise InputError(source, "annotation START/END is not a number",
                             f"line {number}") from None
        if not (np.isfinite(start_s) and np.isfinite(end_s)) or end_s < start_s or start_s < 0:
            raise InputError(source, f"annotation interval {start_s}..{end_s} s is not valid",
                             f"line {number}")
        events.append(Event(start_s, mac, "annotation", None, f"{channel}:{ident}", end_s))
    return sorted(events, key=lambda e: e.time_s)
