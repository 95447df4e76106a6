"""What is inside a recording, as a dict with stable keys (``ingest --json``) or as text.

Keys of :func:`summarize` (schema ``gonioflow.ingest.summary/1``):

- ``schema``, ``file``, ``format``, ``date``, ``time`` (as written), ``rescaled``, ``duration_s``
- ``devices``: list, in file position order, of ``name``, ``family``, ``position``,
  ``sampling_rate_hz``, ``n_samples``, ``duration_s``, ``nseq_bits``, ``digital`` (line names),
  ``channels`` (list of ``number``, ``label``, ``sensor``, ``resolution_bits``, ``units``,
  ``sampling_rate_hz``), ``gaps`` (``count``, ``dropped_samples``, ``positions``: list of
  ``after_row``, ``time_s``, ``dropped``)
- ``events``: list of ``time_s``, ``device``, ``source``, ``row``, ``label``, ``end_s``
- ``notes``: list of strings

Examples
--------
>>> import numpy as np
>>> from gonioflow.recording import Channel, Device, Recording
>>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(1, "knee", "GONIO", 16)],
...              np.zeros((3, 1), dtype=np.int64), np.array([0, 1, 4]))
>>> s = summarize(Recording([dev], "opensignals-txt", "x.txt"))
>>> s["devices"][0]["gaps"]["dropped_samples"]
2
"""

from __future__ import annotations

from typing import Any

from gonioflow.recording import Recording

SUMMARY_SCHEMA = "gonioflow.ingest.summary/1"


def summarize(rec: Recording) -> dict[str, Any]:
    """A JSON-ready dict describing a recording (keys in the module docstring).

    Examples
    --------
    >>> import json
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device, Event, Recording
    >>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(1, "knee", "GONIO", 16)],
    ...              np.zeros((2000, 1), dtype=np.int64), np.arange(2000))
    >>> s = summarize(Recording([dev], "opensignals-txt", "x.txt",
    ...                         events=[Event(1.25, "AA", "DI", row=1250)]))
    >>> s["schema"], s["duration_s"], s["devices"][0]["channels"][0]["sampling_rate_hz"]
    ('gonioflow.ingest.summary/1', 2.0, 1000.0)
    >>> s["events"][0]["time_s"], s["events"][0]["source"], json.loads(json.dumps(s)) == s
    (1.25, 'DI', True)
    """
    return {
        "schema": SUMMARY_SCHEMA,
        "file": rec.source,
        "format": rec.format,
        "date": rec.date,
        "time": rec.time,
        "rescaled": rec.rescaled,
        "duration_s": round(rec.duration_s, 6),
        "devices": [
            {
                "name": d.name,
                "family": d.family,
                "position": d.position,
                "sampling_rate_hz": d.sampling_rate_hz,
                "n_samples": d.n_rows,
                "duration_s": round(d.duration_s, 6),
                "nseq_bits": d.nseq_bits,
                "digital": list(d.digital),
                "channels": [
                    {
                        "number": c.number,
                        "label": c.label,
                        "sensor": c.sensor,
                        "resolution_bits": c.resolution_bits,
                        "units": c.units,
                        "sampling_rate_hz": c.sampling_rate_hz or d.sampling_rate_hz,
                    }
                    for c in d.channels
                ],
                "gaps": {
                    "count": len(d.gaps),
                    "dropped_samples": d.dropped_samples,
                    "positions": [
                        {"after_row": g.after_row, "time_s": round(g.time_s, 6),
                         "dropped": g.dropped}
                        for g in d.gaps
                    ],
                },
            }
            for d in rec.devices
        ],
        "events": [
            {"time_s": round(e.time_s, 6), "device": e.device, "source": e.source, "row": e.row,
             "label": e.label, "end_s": e.end_s}
            for e in rec.events
        ],
        "notes": list(rec.notes),
    }


def format_summary(summary: dict[str, Any], *, max_items: int = 10) -> str:
    """The summary as text for a person: one block per device, then events and notes.

    Examples
    --------
    >>> print(format_summary({"file": "x.txt", "format": "opensignals-txt", "date": None,
    ...     "time": None, "rescaled": False, "duration_s": 1.0, "devices": [], "events": [],
    ...     "notes": []}).splitlines()[0])
    x.txt: opensignals-txt, 0 device(s), 1.000 s
    """
    lines = [
        f"{summary['file']}: {summary['format']}, {len(summary['devices'])} device(s), "
        f"{summary['duration_s']:.3f} s"
        + (f", recorded {summary['date']} {summary['time']}" if summary["date"] else "")
    ]
    if summary["rescaled"]:
        lines.append("  values are RESCALED by the export: not raw ADC counts")
    for d in summary["devices"]:
        lines.append(
            f"  device {d['name']} ({d['family']}, position {d['position']}): "
            f"{d['sampling_rate_hz']:g} Hz, {d['n_samples']} samples, {d['duration_s']:.3f} s"
        )
        for c in d["channels"]:
            res = f"{c['resolution_bits']}-bit" if c["resolution_bits"] else c["units"]
            rate = (f", {c['sampling_rate_hz']:g} Hz"
                    if c["sampling_rate_hz"] != d["sampling_rate_hz"] else "")
            lines.append(f"    ch {c['number']:>2}  {c['label']:<16} {c['sensor']:<10} {res}{rate}")
        if d["digital"]:
            lines.append(f"    digital: {', '.join(d['digital'])}")
        g = d["gaps"]
        if g["count"]:
            shown = ", ".join(
                f"{p['dropped']} after t = {p['time_s']:.3f} s" for p in g["positions"][:max_items]
            )
            more = f" (+{g['count'] - max_items} more)" if g["count"] > max_items else ""
            lines.append(f"    gaps: {g['count']} ({g['dropped_samples']} samples dropped): "
                         f"{shown}{more}")
        else:
            lines.append("    gaps: none")
    ev = summary["events"]
    lines.append(f"  events: {len(ev)}")
    for e in ev[:max_items]:
        label = f" {e['label']}" if e["label"] else ""
        lines.append(f"    t = {e['time_s']:.3f} s  {e['source']}{label}  ({e['device']})")
    if len(ev) > max_items:
        lines.append(f"    ... {len(ev) - max_items} more (--json lists all)")
    for note in summary["notes"]:
        lines.append(f"  note: {note}")
    return "\n".join(lines)
