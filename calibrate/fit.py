"""Two-point (or least-squares) calibration of hip, knee and ankle from a calibration recording.

Each protocol event is matched, in order, to an event of the recording (DI rising edges, else
the annotation sidecar's events), unless the protocol gives its ``time_s``. At each event the
joint's channel must be still (:mod:`gonioflow.calibrate.holds`); its held raw value and the
angle read give one point. Per joint, two points give the line through them; more give the
least-squares line and its residuals. Quality figures per joint: the largest motion at its
events, residuals, the gain against PLUX's nominal GONIO gain (a warning beyond +/-25 %: usually
a wrong channel or a mistyped angle) and the sign of the gain (negative: the sensor reads against
the nominal direction, for instance mounted the other way round).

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
from gonioflow.calibrate.calibration import Calibration, CalibrationPoint, JointCalibration
from gonioflow.calibrate.holds import DEFAULT_MAX_MOTION_DEG, DEFAULT_WINDOW_S, Hold, hold_at
from gonioflow.calibrate.montage import MIN_CHANGE_DEG, MontageError, detect_montage
from gonioflow.calibrate.protocol import Protocol
from gonioflow.errors import InputError
from gonioflow.ingest.transfer import nominal_counts_per_deg
from gonioflow.joints import JOINTS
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
        A recording with several devices (not supported yet) or without analog channels.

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
    if any(ch.units != "counts" for ch in dev.channels):
        raise InputError(rec.source, "calibration needs raw ADC counts; this recording holds "
                         "rescaled or engineering-unit values")
    return dev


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
    """PLUX's nominal GONIO gain (counts per degree) of each channel.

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
    return np.array([nominal_counts_per_deg(resolution_bits=ch.resolution_bits or 16)
                     for ch in device.channels])


def event_holds(rec: Recording, protocol: Protocol, *, window_s: float = DEFAULT_WINDOW_S
                ) -> list[Hold]:
    """The hold at each protocol event, matched in order to the recording's events.

    Raises
    ------
    InputError
        The protocol lists more or fewer button presses than the recording has events, or an
        event lies outside the recording.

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
    >>> event_holds(c.recording, Protocol(protocol.events[:2]))
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: calibration.txt: the protocol lists 2 button presses but the ...
    """
    dev = calibration_device(rec)
    recorded = event_times(rec, dev)
    pressed = [ev for ev in protocol.events if ev.time_s is None]
    if len(pressed) != len(recorded):
        raise InputError(rec.source, f"the protocol lists {len(pressed)} button presses but the "
                         f"recording has {len(recorded)} events")
    times = iter(recorded)
    holds = []
    for number, ev in enumerate(protocol.events, start=1):
        t = ev.time_s if ev.time_s is not None else next(times)
        try:
            holds.append(hold_at(dev, t, window_s=window_s))
        except ValueError as exc:
            raise InputError(rec.source, f"event {number}: {exc}", f"t = {t:.3f} s") from None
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
    """Calibrate hip, knee and ankle from a calibration recording and its protocol.

    Parameters
    ----------
    rec : Recording
        The calibration recording (one device, raw counts).
    protocol : Protocol
        Joint and angle of each button press, in order; optionally the montage.
    sha256 : str, optional
        SHA-256 of the recording's file, kept as provenance.
    window_s : float
        Window centred on each event over which the held value is taken.
    max_motion_deg : float
        An event whose joint moved more than this (nominal degrees, spread of the window's
        50 ms block medians) is refused.
    gain_warn_fraction : float
        Warn when a gain differs from the nominal GONIO gain by more than this fraction.

    Returns
    -------
    Calibration

    Raises
    ------
    InputError
        Events that do not match the protocol, a moving joint at an event, an ambiguous or unknown
        montage, two joints on one channel, a joint's channel that did not move between its
        points, a joint with fewer than two points, two points with the same angle or raw value,
        a gain below half or above twice PLUX's nominal GONIO gain.

    Examples
    --------
    >>> from gonioflow.synth import synth_calibration
    >>> from gonioflow.calibrate.protocol import parse_protocol
    >>> c = synth_calibration(seed=3)
    >>> events = parse_protocol(c.protocol_toml, source="p").events
    >>> cal = calibrate_recording(c.recording, Protocol(events))   # no [montage]: detected
    >>> {joint: jc.channel for joint, jc in cal.joints.items()}, cal.warnings
    ({'hip': 'hip_fe', 'knee': 'knee_fe', 'ankle': 'ankle_fe'}, ())
    """
    for name, value in (("window_s", window_s), ("max_motion_deg", max_motion_deg),
                        ("gain_warn_fraction", gain_warn_fraction)):
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise InputError(rec.source, f"{name} must be a finite number > 0, got {value!r}")
    dev = calibration_device(rec)
    holds = event_holds(rec, protocol, window_s=window_s)
    labels = [ch.label for ch in dev.channels]
    gains = nominal_gains(dev)

    by_joint: dict[str, list[int]] = {j: [] for j in JOINTS}
    for k, ev in enumerate(protocol.events):
        by_joint[ev.joint].append(k)
    for joint, idx in by_joint.items():
        if len(idx) < 2:
            raise InputError(rec.source, f"joint {joint} has {len(idx)} calibration point(s) in "
                             "the protocol; two or more are needed")

    montage = protocol.montage
    if montage is None:
        gonio = [k for k, ch in enumerate(dev.channels) if ch.sensor.upper() == "GONIO"]
        try:
            montage = detect_montage(
                labels, {j: [holds[k] for k in idx] for j, idx in by_joint.items()},
                gains_counts_per_deg=gains, candidates=gonio or None)
        except MontageError as exc:
            raise InputError(rec.source, str(exc)) from None
    missing = [j for j in JOINTS if j not in montage]
    if missing:
        raise InputError(rec.source, f"[montage] has no channel for {', '.join(missing)}")
    for joint, label in montage.items():
        if label not in labels:
            raise InputError(rec.source, f"montage channel {label!r} for {joint} is not in the "
                             f"recording (channels: {', '.join(labels)})")
    shared = sorted({label for label in montage.values()
                     if list(montage.values()).count(label) > 1})
    if shared:
        raise InputError(rec.source, f"[montage] puts several joints on channel "
                         f"{', '.join(shared)}: each joint needs its own sensor")
    for joint in JOINTS:  # the joint's channel must have moved between its points
        col = labels.index(montage[joint])
        raw = np.array([holds[k].raw_counts[col] for k in by_joint[joint]])
        change_deg = float(np.ptp(raw) / gains[col])
        angles = [protocol.events[k].angle_deg for k in by_joint[joint]]
        if change_deg < MIN_CHANGE_DEG and np.ptp(angles) >= MIN_CHANGE_DEG:
            raise InputError(rec.source, f"{joint}: channel {montage[joint]} changed by only "
                             f"{change_deg:.1f} deg (nominal) between the {joint}'s points, "
                             f"which are {np.ptp(angles):g} deg apart: is it the {joint}'s "
                             "channel?")

    joints = {}
    warnings: list[str] = []
    for joint in JOINTS:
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
                        gain_warn_fraction)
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
    """
    return [{"number": ch.number, "label": ch.label, "sensor": ch.sensor,
             "resolution_bits": ch.resolution_bits} for ch in device.channels]


def _basename(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _fit_joint(source: str, joint: str, dev: Device, col: int, idx: list[int], holds: list[Hold],
               protocol: Protocol, nominal: float, warn_fraction: float) -> JointCalibration:
    angles = np.array([protocol.events[k].angle_deg for k in idx])
    raw = np.array([holds[k].raw_counts[col] for k in idx])
    numbers = ", ".join(str(k + 1) for k in idx)
    if np.ptp(angles) == 0:
        raise InputError(source, f"{joint}: all its points have the same angle "
                         f"({angles[0]:g} deg), events {numbers}")
    if np.ptp(raw) < 1.0:
        raise InputError(source, f"{joint}: its points have the same raw value "
                         f"({raw[0]:.0f} counts) at different angles, events {numbers}; "
                         f"is channel {dev.channels[col].label} the {joint}'s?")
    gain, offset = np.polyfit(angles, raw, 1)
    residual_deg = (raw - (offset + gain * angles)) / gain
    points = tuple(
        CalibrationPoint(k + 1, holds[k].time_s, float(a), float(r),
                         float(holds[k].motion_deg[col]), float(e))
        for k, a, r, e in zip(idx, angles, raw, residual_deg, strict=True)
    )
    ratio = abs(gain) / nominal
    if not GAIN_REFUSE_RATIO[0] <= ratio <= GAIN_REFUSE_RATIO[1]:
        raise InputError(source, f"{joint}: gain {abs(gain):.2f} counts/deg is {100 * ratio:.0f} "
                         f"% of PLUX's nominal {nominal:.1f} (accepted: "
                         f"{100 * GAIN_REFUSE_RATIO[0]:.0f}-{100 * GAIN_REFUSE_RATIO[1]:.0f} %): a "
                         "wrong channel or a wrong angle typed", f"events {numbers}")
    warnings = []
    if abs(ratio - 1) > warn_fraction:
        warnings.append(
            f"{joint}: gain {abs(gain):.1f} counts/deg is {100 * ratio:.0f} % of PLUX's nominal "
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
