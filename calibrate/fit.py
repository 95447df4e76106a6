"""Two-point (or least-squares) calibration of any of hip, knee and ankle from a recording.

The joints calibrated are those the protocol's events name (one, two or three: a knee-only
session with one twin-axis SG150 is common). Channels may be raw GONIO counts or degrees a
recorder wrote (a DataLOG export); a channel in other units (mV, V) can carry no joint.

Each protocol event is matched, in order, to an event of the recording (DI rising edges, else
the annotation sidecar's events), unless the protocol gives its ``time_s``. At each event the
joint's channel must be still (:mod:`gonioflow.calibrate.holds`); its held raw value and the
angle read give one point. Per joint, two points give the line through them; more give the
least-squares line and its residuals. A joint's second axis (its twin-axis sensor's other
channel, from ``[second_axis]`` or the labels) is calibrated when its events give
``second_axis_deg``: fitted from two or more different angles, else the nominal gain with the
offset from the holds given. Quality figures per joint: the largest motion at its
events, residuals, the gain against PLUX's nominal GONIO gain (a warning beyond +/-25 %: usually
a wrong channel or a mistyped angle) and the sign of the gain (negative: the sensor reads against
the nominal direction, for instance mounted the other way round).

A refusal names the file that is wrong: the protocol (and the line of its event or key) for
what the protocol says, the recording (and the time) for what was recorded.

Examples
--------
>>> from gonioflow.synth import synth_calibration
>>> from gonioflow.calibrate.protocol import parse_protocol
>>> cal_rec = synth_calibration(seed=3)
>>> cal = calibrate_recording(cal_rec.recording,
...                           parse_protocol(cal_rec.protocol_toml, source="p"))
>>> true_gain = cal_rec.info["joints"]["knee"]["gain_counts_per_deg"]
>>> bool(abs(cal.joints["knee"].gain_counts_per_deg / true_gain - 1) < 0.005)
True
"""

from __future__ import annotations

import numpy as np

from gonioflow import __version__
from gonioflow.calibrate.calibration import (
    Calibration,
    CalibrationPoint,
    JointCalibration,
    SecondAxisCalibration,
)
from gonioflow.calibrate.holds import DEFAULT_MAX_MOTION_DEG, DEFAULT_WINDOW_S, Hold, hold_at
from gonioflow.calibrate.montage import (
    MIN_CHANGE_DEG,
    MontageError,
    detect_montage,
    twin_axis_channel,
)
from gonioflow.calibrate.protocol import Protocol
from gonioflow.errors import InputError
from gonioflow.ingest.transfer import channel_nominal_gain
from gonioflow.recording import Device, Recording

GAIN_WARN_FRACTION = 0.25
#: beyond these ratios to the nominal gain the calibration is refused, not just warned about:
#: a factor of two is no sensor tolerance, it is a wrong channel or a wrong angle
GAIN_REFUSE_RATIO = (0.5, 2.0)


def calibration_device(rec: Recording) -> Device:
    """The device a calibration is made for: the recording's only device.

    Raises
    ------
    InputError
        A recording with several devices (not supported yet), without analog channels, with
        rescaled values (an EDF export) or without any channel that holds angles (raw counts or
        degrees).

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device, Recording
    >>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(1, "knee", "GONIO", 16)],
    ...              np.zeros((10, 1), dtype=np.int64), np.arange(10))
    >>> calibration_device(Recording([dev], "opensignals-txt", "c.txt")).name
    'AA'
    >>> calibration_device(Recording([dev, dev], "opensignals-txt", "c.txt"))
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: c.txt: calibration needs a recording of one device, this one has 2
    """
    if len(rec.devices) != 1:
        raise InputError(rec.source, f"calibration needs a recording of one device, this one has "
                         f"{len(rec.devices)}")
    dev = rec.devices[0]
    if not dev.channels:
        raise InputError(rec.source, "the recording has no analog channels")
    if rec.rescaled or not any(ch.units in ("counts", "deg") for ch in dev.channels):
        raise InputError(rec.source, "calibration needs raw ADC counts or degrees; this "
                         "recording holds rescaled or other engineering-unit values")
    if not angle_channels(dev):
        chans = ", ".join(f"{ch.label} ({ch.sensor or 'no sensor'})" for ch in dev.channels)
        raise InputError(rec.source, f"has no goniometer channel (sensor GONIO, a channel in "
                         f"degrees, or a RAW one) to calibrate; its channels: {chans}")
    return dev


#: Sensor names that do not say what is plugged in: without a GONIO channel, such a
#: channel may be a goniometer (a channel named for another sensor never is).
GENERIC_SENSORS = ("RAW", "", "UNKNOWN", "CUSTOM")


def angle_channels(device: Device) -> list[int]:
    """Columns that may carry a joint: GONIO channels (raw counts) and channels in degrees.

    Without either, the raw-count channels of a generic sensor (:data:`GENERIC_SENSORS`);
    none of an ECG, EDA, EMG or any other named sensor.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device
    >>> chans = [Channel(1, "RF", "RF", None, units="mV"), Channel(5, "FX", "FX", None,
    ...          units="deg")]
    >>> angle_channels(Device("datalog", "datalog", 1000.0, chans, np.zeros((1, 2)),
    ...                       np.arange(1)))
    [1]
    """
    gonio = [k for k, ch in enumerate(device.channels)
             if ch.units == "deg" or (ch.units == "counts" and ch.sensor.upper() == "GONIO")]
    # else a sensor that does not say what it is (RAW, none): never an ECG, EDA, EMG, ...
    return gonio or [k for k, ch in enumerate(device.channels) if ch.units == "counts"
                     and ch.sensor.strip().upper() in GENERIC_SENSORS]


def event_times(rec: Recording, device: Device) -> list[float]:
    """Times of the recording's button events: the device's DI edges, else its annotations.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device, Event, Recording
    >>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(1, "knee", "GONIO", 16)],
    ...              np.zeros((10, 1), dtype=np.int64), np.arange(10))
    >>> rec = Recording([dev], "opensignals-txt", "c.txt",
    ...                 events=[Event(0.002, "AA", "annotation", label="a1"),
    ...                         Event(0.005, "AA", "DI", row=5)])
    >>> event_times(rec, dev)          # DI edges win over annotations
    [0.005]
    >>> rec.events = rec.events[:1]    # no DI edge: the annotations are the events
    >>> event_times(rec, dev)
    [0.002]
    """
    digital = [e.time_s for e in rec.events if e.device == device.name and e.source != "annotation"]
    if digital:
        return digital
    return [e.time_s for e in rec.events if e.source == "annotation"]


def nominal_gains(device: Device) -> np.ndarray:
    """Nominal gain of each channel, in its units per degree.

    PLUX's GONIO counts per degree, 1 for a channel in degrees, NaN for one that holds no angle.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device
    >>> dev = Device("AA", "biosignalsplux", 1000.0,
    ...              [Channel(1, "knee", "GONIO", 16), Channel(2, "hip", "GONIO", 12)],
    ...              np.zeros((1, 2), dtype=np.int64), np.arange(1))
    >>> nominal_gains(dev).round(2).tolist()
    [198.57, 12.41]
    """
    return np.array([channel_nominal_gain(ch.units, ch.resolution_bits) or np.nan
                     for ch in device.channels])


def event_holds(rec: Recording, protocol: Protocol, *, window_s: float = DEFAULT_WINDOW_S
                ) -> list[Hold]:
    """The hold at each protocol event, matched in order to the recording's events.

    Raises
    ------
    InputError
        The protocol lists more or fewer button presses than the recording has events
        (names the protocol; a protocol whose every event gives ``time_s`` uses no button), or
        an event's time lies outside the recording (names the protocol's event where it gives
        ``time_s``, else the recording).

    Examples
    --------
    >>> from gonioflow.synth import synth_calibration
    >>> from gonioflow.calibrate.protocol import parse_protocol
    >>> c = synth_calibration(seed=3)
    >>> protocol = parse_protocol(c.protocol_toml, source="p")
    >>> holds = event_holds(c.recording, protocol)
    >>> [h.time_s for h in holds] == [p["time_s"] for p in c.info["presses"]]
    True
    >>> bool(max(float(h.motion_deg.max()) for h in holds) < 0.5)   # every joint held still
    True
    >>> event_holds(c.recording, Protocol(protocol.events[:2], source="p.toml"))
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: p.toml: the protocol lists 2 button presses but the recording ...
    """
    dev = calibration_device(rec)
    recorded = event_times(rec, dev)
    pressed = [k for k, ev in enumerate(protocol.events) if ev.time_s is None]
    if pressed and len(pressed) != len(recorded):  # all events timed: the buttons are not used
        at = protocol.event_where(pressed[len(recorded)] if len(pressed) > len(recorded)
                                  else len(protocol.events) - 1)
        raise InputError(protocol.source, f"the protocol lists {len(pressed)} button presses but "
                         f"the recording has {len(recorded)} events ({rec.source})", at)
    times = iter(recorded)
    holds = []
    for k, ev in enumerate(protocol.events):
        t = ev.time_s if ev.time_s is not None else next(times)
        try:
            holds.append(hold_at(dev, t, window_s=window_s))
        except ValueError as exc:
            if ev.time_s is not None:
                raise InputError(protocol.source, f"{exc} ({rec.source})",
                                 protocol.event_where(k, "time_s")) from None
            raise InputError(rec.source, f"event {k + 1}: {exc}", f"t = {t:.3f} s") from None
    return holds


def calibrate_recording(
    rec: Recording,
    protocol: Protocol,
    *,
    sha256: str | None = None,
    window_s: float = DEFAULT_WINDOW_S,
    max_motion_deg: float = DEFAULT_MAX_MOTION_DEG,
    gain_warn_fraction: float = GAIN_WARN_FRACTION,
) -> Calibration:
    """Calibrate the joints a protocol names (any of hip, knee, ankle) from a recording.

    Parameters
    ----------
    rec : Recording
        The calibration recording (one device; raw counts or degrees).
    protocol : Protocol
        Joint and angle of each button press, in order; optionally the montage and the
        second-axis channels. Its ``source`` is the file refusals about it name.
    sha256 : str, optional
        SHA-256 of the recording's file, kept as provenance.
    window_s : float
        Window centred on each event over which the held value is taken.
    max_motion_deg : float
        An event whose joint moved more than this (nominal degrees, spread of the window's
        50 ms block medians) is refused.
    gain_warn_fraction : float
        Warn when a gain differs from the nominal gain by more than this fraction.

    Returns
    -------
    Calibration
        Of the protocol's joints only.

    Raises
    ------
    InputError
        Naming the protocol (line, event or key): events that do not match the recording's, a
        joint with fewer than two points, two points with the same angle, an ambiguous or
        impossible montage, a montage channel not in the recording or holding no angle, two
        joints on one channel, a joint's channel that did not move between its points, a gain
        below half or above twice the nominal gain, a second axis without a channel.
        Naming the recording (time): a moving joint at an event, points with the same raw value.

    Examples
    --------
    >>> from gonioflow.synth import synth_calibration
    >>> from gonioflow.calibrate.protocol import parse_protocol
    >>> c = synth_calibration(seed=3)
    >>> events = parse_protocol(c.protocol_toml, source="p").events
    >>> cal = calibrate_recording(c.recording, Protocol(events))   # no [montage]: detected
    >>> {joint: jc.channel for joint, jc in cal.joints.items()}, cal.warnings
    ({'hip': 'hip_fe', 'knee': 'knee_fe', 'ankle': 'ankle_fe'}, ())
    >>> from gonioflow.calibrate.protocol import ProtocolEvent
    >>> knee = Protocol(tuple(ProtocolEvent("knee", p["angle_deg"], time_s=p["time_s"])
    ...                       for p in c.info["presses"] if p["joint"] == "knee"))
    >>> list(calibrate_recording(c.recording, knee).joints)   # the knee alone, at given times
    ['knee']
    """
    for name, value in (("window_s", window_s), ("max_motion_deg", max_motion_deg),
                        ("gain_warn_fraction", gain_warn_fraction)):
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise InputError(rec.source, f"{name} must be a finite number > 0, got {value!r}")
    psrc = protocol.source
    dev = calibration_device(rec)
    joints_wanted = protocol.joints
    by_joint: dict[str, list[int]] = {j: [] for j in joints_wanted}
    for k, ev in enumerate(protocol.events):
        by_joint[ev.joint].append(k)
    holds = event_holds(rec, protocol, window_s=window_s)
    for joint, idx in by_joint.items():
        if len(idx) < 2:
            raise InputError(psrc, f"joint {joint} has {len(idx)} calibration point(s) in "
                             "the protocol; two or more are needed", protocol.event_where(idx[0]))
    labels = [ch.label for ch in dev.channels]
    gains = nominal_gains(dev)
    candidates = angle_channels(dev)

    montage = protocol.montage
    if montage is None:
        try:
            montage = detect_montage(
                labels, {j: [holds[k] for k in idx] for j, idx in by_joint.items()},
                gains_counts_per_deg=gains, candidates=candidates)
        except MontageError as exc:
            raise InputError(psrc, f"{exc} (recording {rec.source})", "[montage]") from None
        montage_where = {j: "[montage] (detected)" for j in montage}
    else:
        montage_where = {j: protocol.where("montage", j) for j in montage}
    for joint in joints_wanted:
        label = montage.get(joint)
        if label is None:  # parse_protocol refuses this; a Protocol made in code may not
            raise InputError(psrc, f"[montage] has no channel for the {joint}", "[montage]")
        if label not in labels:
            raise InputError(psrc, f"montage channel {label!r} for the {joint} is not in the "
                             f"recording {rec.source} (channels: {', '.join(labels)})",
                             montage_where[joint])
        if not np.isfinite(gains[labels.index(label)]):
            ch = dev.channels[labels.index(label)]
            raise InputError(psrc, f"montage channel {label!r} for the {joint} holds {ch.units}, "
                             "not an angle (GONIO counts or degrees)", montage_where[joint])
    shared = sorted({montage[j] for j in joints_wanted
                     if [montage[i] for i in joints_wanted].count(montage[j]) > 1})
    if shared:
        first = next(j for j in joints_wanted if montage[j] == shared[0])
        raise InputError(psrc, f"[montage] puts several joints on channel "
                         f"{', '.join(shared)}: each joint needs its own sensor",
                         montage_where[first])
    for joint in joints_wanted:  # the joint's channel must have moved between its points
        col = labels.index(montage[joint])
        raw = np.array([holds[k].raw_counts[col] for k in by_joint[joint]])
        change_deg = float(np.ptp(raw) / gains[col])
        angles = [protocol.events[k].angle_deg for k in by_joint[joint]]
        if change_deg < MIN_CHANGE_DEG and np.ptp(angles) >= MIN_CHANGE_DEG:
            raise InputError(psrc, f"{joint}: channel {montage[joint]} changed by only "
                             f"{change_deg:.1f} deg (nominal) in {rec.source} between the "
                             f"{joint}'s points, which are {np.ptp(angles):g} deg apart: is it "
                             f"the {joint}'s channel?", montage_where[joint])

    joints = {}
    warnings: list[str] = []
    flexion_labels = {montage[j] for j in joints_wanted}
    for joint in joints_wanted:
        col = labels.index(montage[joint])
        idx = by_joint[joint]
        for k in idx:
            motion = float(holds[k].motion_deg[col])
            if motion > max_motion_deg:
                raise InputError(
                    rec.source,
                    f"event {k + 1} ({joint} at {protocol.events[k].angle_deg:g} deg): the joint "
                    f"was moving ({motion:.2f} deg over the {window_s:g} s window, limit "
                    f"{max_motion_deg:g})",
                    f"t = {holds[k].time_s:.3f} s",
                )
        jc = _fit_joint(rec.source, joint, dev, col, idx, holds, protocol, gains[col],
                        gain_warn_fraction, montage_where[joint])
        second = _second_axis(rec, joint, dev, col, idx, holds, protocol, gains,
                              flexion_labels, candidates)
        if second is not None:
            jc = JointCalibration(jc.joint, jc.channel, jc.channel_number,
                                  jc.gain_counts_per_deg, jc.offset_counts, jc.points,
                                  jc.quality, second)
        warnings += jc.quality["warnings"]
        joints[joint] = jc

    recording = {
        "file": _basename(rec.source),
        "sha256": sha256,
        "format": rec.format,
        "date": rec.date,
        "time": rec.time,
        "device": {"name": dev.name, "family": dev.family,
                   "sampling_rate_hz": dev.sampling_rate_hz},
        "channels": channel_layout(dev),
    }
    settings = {"window_s": window_s, "max_motion_deg": max_motion_deg,
                "gain_warn_fraction": gain_warn_fraction, "gonioflow_version": __version__}
    return Calibration(joints, recording, settings, tuple(warnings))


def _second_axis(rec: Recording, joint: str, dev: Device, col: int, idx: list[int],
                 holds: list[Hold], protocol: Protocol, gains: np.ndarray,
                 flexion_labels: set[str], candidates: list[int]
                 ) -> SecondAxisCalibration | None:
    """The second axis' line, when the joint's events give ``second_axis_deg``."""
    psrc = protocol.source
    given = [k for k in idx if protocol.events[k].second_axis_deg is not None]
    if not given:
        return None
    labels = [ch.label for ch in dev.channels]
    label = (protocol.second_axis or {}).get(joint)
    where = protocol.where("second_axis", joint) if label else protocol.event_where(
        given[0], "second_axis_deg")
    if label is None:
        same_kind = [k for k in candidates if dev.channels[k].units == dev.channels[col].units]
        label = twin_axis_channel(labels, labels[col], exclude=flexion_labels,
                                  candidates=same_kind)
    if label is None:
        raise InputError(psrc, f"the {joint}'s second_axis_deg is given but its second-axis "
                         f"channel is not recognised from the labels of {rec.source} "
                         f"({', '.join(labels)}): give [second_axis] {joint} = \"LABEL\"", where)
    if label not in labels:
        raise InputError(psrc, f"second-axis channel {label!r} for the {joint} is not in the "
                         f"recording {rec.source} (channels: {', '.join(labels)})", where)
    s_col = labels.index(label)
    if label in flexion_labels:
        raise InputError(psrc, f"second-axis channel {label!r} for the {joint} is a joint's "
                         "flexion channel", where)
    if not np.isfinite(gains[s_col]):
        raise InputError(psrc, f"second-axis channel {label!r} holds {dev.channels[s_col].units}, "
                         "not an angle", where)
    angles = np.array([protocol.events[k].second_axis_deg for k in given], dtype=float)
    raw = np.array([holds[k].raw_counts[s_col] for k in given])
    if np.ptp(angles) >= MIN_CHANGE_DEG:
        gain, offset = (float(v) for v in np.polyfit(angles, raw, 1))
        how = "fitted"
        ratio = abs(gain) / gains[s_col]
        if not GAIN_REFUSE_RATIO[0] <= ratio <= GAIN_REFUSE_RATIO[1]:
            raise InputError(psrc, f"{joint} second axis: gain {abs(gain):.2f} counts/deg is "
                             f"{100 * ratio:.0f} % of the nominal {gains[s_col]:.1f}: a wrong "
                             "channel or a wrong second_axis_deg", where)
    else:  # one angle (usually 0 at the neutral hold): the nominal gain, the offset from it
        gain = float(gains[s_col])
        offset = float(np.mean(raw - gain * angles))
        how = "nominal"
    residual = (raw - (offset + gain * angles)) / gain
    points = tuple(
        CalibrationPoint(k + 1, holds[k].time_s, float(a), float(r),
                         float(holds[k].motion_deg[s_col]), float(e))
        for k, a, r, e in zip(given, angles, raw, residual, strict=True))
    return SecondAxisCalibration(label, dev.channels[s_col].number, gain, offset, how, points)


def channel_layout(device: Device) -> list[dict]:
    """The channel layout a calibration is bound to: number, label, sensor, resolution.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.recording import Channel, Device
    >>> dev = Device("AA", "biosignalsplux", 1000.0, [Channel(3, "knee_fe", "GONIO", 16)],
    ...              np.zeros((1, 1), dtype=np.int64), np.arange(1))
    >>> channel_layout(dev)
    [{'number': 3, 'label': 'knee_fe', 'sensor': 'GONIO', 'resolution_bits': 16}]

    A channel not in raw counts also gives its ``units`` (a DataLOG export's "deg").
    """
    return [{"number": ch.number, "label": ch.label, "sensor": ch.sensor,
             "resolution_bits": ch.resolution_bits}
            | ({} if ch.units == "counts" else {"units": ch.units})
            for ch in device.channels]


def _basename(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _fit_joint(source: str, joint: str, dev: Device, col: int, idx: list[int], holds: list[Hold],
               protocol: Protocol, nominal: float, warn_fraction: float,
               montage_where: str | None = None) -> JointCalibration:
    """The joint's line; refusals name the protocol (its events or montage) or the recording."""
    angles = np.array([protocol.events[k].angle_deg for k in idx])
    raw = np.array([holds[k].raw_counts[col] for k in idx])
    numbers = ", ".join(str(k + 1) for k in idx)
    lines = [protocol.lines.get(("event", k + 1)) for k in idx]
    events_where = (f"lines {', '.join(map(str, lines))} (events {numbers})"
                    if all(lines) else f"events {numbers}")
    if np.ptp(angles) == 0:
        raise InputError(protocol.source, f"{joint}: all its points have the same angle "
                         f"({angles[0]:g} deg)", events_where)
    if np.ptp(angles) < MIN_CHANGE_DEG:
        raise InputError(protocol.source, f"{joint}: its points are only {np.ptp(angles):.3g} "
                         f"deg apart; a two-point calibration needs angles at least "
                         f"{MIN_CHANGE_DEG:g} deg apart", events_where)
    if np.ptp(raw) < 1.0:
        what = (f"{joint}: its points have the same raw value ({raw[0]:.0f} counts) at "
                f"different angles, events {numbers}; is channel {dev.channels[col].label} the "
                f"{joint}'s?")
        if protocol.montage is not None and montage_where is not None:
            raise InputError(protocol.source, f"{what} (recording {source})", montage_where)
        raise InputError(source, what, f"t = {holds[idx[0]].time_s:.3f} s")
    gain, offset = np.polyfit(angles, raw, 1)
    residual_deg = (raw - (offset + gain * angles)) / gain
    points = tuple(
        CalibrationPoint(k + 1, holds[k].time_s, float(a), float(r),
                         float(holds[k].motion_deg[col]), float(e))
        for k, a, r, e in zip(idx, angles, raw, residual_deg, strict=True)
    )
    ratio = abs(gain) / nominal
    whose = "PLUX's nominal" if dev.channels[col].units == "counts" else "the nominal"
    if not GAIN_REFUSE_RATIO[0] <= ratio <= GAIN_REFUSE_RATIO[1]:
        raise InputError(protocol.source, f"{joint}: gain {abs(gain):.2f} counts/deg is "
                         f"{100 * ratio:.0f} % of {whose} {nominal:.1f} (accepted: "
                         f"{100 * GAIN_REFUSE_RATIO[0]:.0f}-{100 * GAIN_REFUSE_RATIO[1]:.0f} %) in "
                         f"{source}: a wrong channel or a wrong angle typed", events_where)
    warnings = []
    if abs(ratio - 1) > warn_fraction:
        warnings.append(
            f"{joint}: gain {abs(gain):.1f} counts/deg is {100 * ratio:.0f} % of {whose} "
            f"{nominal:.1f}: usually a wrong channel or a wrong angle typed")
    if gain < 0:
        warnings.append(f"{joint}: negative gain: channel {dev.channels[col].label} reads against "
                        "the nominal direction (sensor mounted the other way round?)")
    quality = {
        "gain_vs_nominal": float(ratio),
        "sign": "+" if gain > 0 else "-",
        "max_motion_deg": float(max(p.motion_deg for p in points)),
        "rms_residual_deg": float(np.sqrt(np.mean(residual_deg ** 2))),
        "max_residual_deg": float(np.max(np.abs(residual_deg))),
        "warnings": warnings,
    }
    return JointCalibration(joint, dev.channels[col].label, dev.channels[col].number,
                            float(gain), float(offset), points, quality)
