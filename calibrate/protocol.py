"""The calibration protocol: which joint was held at which angle at each button press.

A protocol is TOML::

    [montage]                 # optional: joint -> channel label
    hip = "hip_fe"
    knee = "knee_fe"
    ankle = "ankle_fe"

    [[event]]                 # one per button press, in recording order
    joint = "hip"             # hip, knee or ankle
    angle_deg = 0.0           # anatomical angle, clinical signs (flexion, dorsiflexion +)

    [[event]]
    joint = "hip"
    angle_deg = 90.0
    time_s = 12.5             # optional: where no button was used, the time of the hold

Examples
--------
>>> p = parse_protocol('[[event]]\\njoint = "knee"\\nangle_deg = 0\\n'
...                    '[[event]]\\njoint = "knee"\\nangle_deg = 90\\n', source="p.toml")
>>> [(e.joint, e.angle_deg) for e in p.events], p.montage
([('knee', 0.0), ('knee', 90.0)], None)
>>> parse_protocol(format_protocol(p), source="again.toml") == p
True
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass

from gonioflow.errors import InputError
from gonioflow.joints import JOINTS


@dataclass(frozen=True)
class ProtocolEvent:
    """One button press of the protocol: joint, angle read, and optionally its time."""

    joint: str
    angle_deg: float
    time_s: float | None = None


@dataclass(frozen=True)
class Protocol:
    """A calibration protocol: optional montage (joint -> channel label) and events in order."""

    events: tuple[ProtocolEvent, ...]
    montage: dict[str, str] | None = None


def parse_protocol(text: str, *, source: str) -> Protocol:
    """Parse and check a protocol's TOML text.

    Parameters
    ----------
    text : str
        The TOML.
    source : str
        Its file name, for messages.

    Returns
    -------
    Protocol

    Raises
    ------
    InputError
        Invalid TOML, no events, an unknown joint, a missing or non-finite angle or time, a
        montage naming an unknown joint.

    Examples
    --------
    >>> p = parse_protocol('[montage]\\nknee = "knee_fe"\\n'
    ...                    '[[event]]\\njoint = "knee"\\nangle_deg = 90\\ntime_s = 12.5\\n',
    ...                    source="p.toml")
    >>> p.montage, p.events
    ({'knee': 'knee_fe'}, (ProtocolEvent(joint='knee', angle_deg=90.0, time_s=12.5),))
    >>> parse_protocol('[[event]]\\njoint = "elbow"\\nangle_deg = 0\\n', source="p.toml")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: p.toml: joint 'elbow' is not one of hip, knee, ankle, event 1
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, f"invalid TOML ({exc})") from None
    unknown = set(data) - {"montage", "event"}
    if unknown:
        raise InputError(source, f"unknown protocol keys: {', '.join(sorted(unknown))} "
                         "(expected [montage] and [[event]])")
    montage = data.get("montage")
    if montage is not None:
        if not isinstance(montage, dict):
            raise InputError(source, "[montage] must map joints to channel labels")
        for joint, label in montage.items():
            if joint not in JOINTS:
                raise InputError(source, f"[montage] names unknown joint {joint!r} "
                                 f"(joints: {', '.join(JOINTS)})")
            if not isinstance(label, str) or not label:
                raise InputError(source, f"[montage] {joint} must be a channel label string")
        montage = dict(montage)
    raw_events = data.get("event", [])
    if not isinstance(raw_events, list) or not raw_events:
        raise InputError(source, "no [[event]] entries: one is needed per button press")
    events = []
    for number, ev in enumerate(raw_events, start=1):
        where = f"event {number}"
        if not isinstance(ev, dict):
            raise InputError(source, "each [[event]] must be a table", where)
        extra = set(ev) - {"joint", "angle_deg", "time_s"}
        if extra:
            raise InputError(source, f"unknown keys {', '.join(sorted(extra))} "
                             "(expected joint, angle_deg, time_s)", where)
        joint = ev.get("joint")
        if joint not in JOINTS:
            raise InputError(source, f"joint {joint!r} is not one of {', '.join(JOINTS)}", where)
        angle = _number(ev.get("angle_deg"), "angle_deg", source, where)
        if abs(angle) > 180:
            raise InputError(source, f"angle_deg {angle:g} is not a joint angle (-180..180)",
                             where)
        time_s = ev.get("time_s")
        if time_s is not None:
            time_s = _number(time_s, "time_s", source, where)
            if time_s < 0:
                raise InputError(source, f"time_s {time_s} is negative", where)
        events.append(ProtocolEvent(joint, angle, time_s))
    return Protocol(tuple(events), montage)


def _number(value: object, key: str, source: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, f"{key} must be a number, got {value!r}", where)
    if not math.isfinite(value):
        raise InputError(source, f"{key} must be finite, got {value!r}", where)
    return float(value)


def format_protocol(protocol: Protocol) -> str:
    """The protocol as TOML text that :func:`parse_protocol` reads back to the same protocol.

    Examples
    --------
    >>> p = Protocol((ProtocolEvent("hip", 90.0, time_s=12.5),), {"hip": "hip_fe"})
    >>> print(format_protocol(p), end="")
    # gonioflow calibration protocol: one [[event]] per button press, in order.
    <BLANKLINE>
    [montage]
    hip = "hip_fe"
    <BLANKLINE>
    [[event]]
    joint = "hip"
    angle_deg = 90.0
    time_s = 12.5
    """
    lines = ["# gonioflow calibration protocol: one [[event]] per button press, in order.", ""]
    if protocol.montage:
        lines.append("[montage]")
        lines += [f"{joint} = {json.dumps(label)}" for joint, label in protocol.montage.items()]
        lines.append("")
    for ev in protocol.events:
        lines += ["[[event]]", f'joint = "{ev.joint}"', f"angle_deg = {ev.angle_deg!r}"]
        if ev.time_s is not None:
            lines.append(f"time_s = {ev.time_s!r}")
        lines.append("")
    return "\n".join(lines)
