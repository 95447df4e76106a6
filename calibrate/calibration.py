"""The Calibration: per joint its channel, two or more points, gain, offset and quality figures.

Convention: ``raw_counts = offset_counts + gain_counts_per_deg * angle_deg``, so a calibrated
angle is ``(raw_counts - offset_counts) / gain_counts_per_deg``. Angles are anatomical, clinical
signs (hip flexion, knee flexion, ankle dorsiflexion positive).

The JSON form (:meth:`Calibration.to_dict`, schema ``gonioflow.calibration``, version 1)::

    {"schema": "gonioflow.calibration", "schema_version": 1,
     "recording": {"file", "sha256", "format", "date", "time",
                   "device": {"name", "family", "sampling_rate_hz"},
                   "channels": [{"number", "label", "sensor", "resolution_bits"}, ...]},
     "settings": {"window_s", "max_motion_deg", "gain_warn_fraction"},
     "joints": {"<joint>": {"angle", "channel", "channel_number", "gain_counts_per_deg",
                            "offset_counts", "points": [{"event", "time_s", "angle_deg",
                            "raw_counts", "motion_deg", "residual_deg"}, ...],
                            "quality": {"gain_vs_nominal", "sign", "max_motion_deg",
                                        "rms_residual_deg", "max_residual_deg", "warnings"}}},
     "warnings": [...]}

Examples
--------
>>> j = JointCalibration("knee", "knee_fe", 3, 200.0, 33000.0, ())
>>> float(j.to_angle_deg(np.array([33000.0, 35000.0]))[1])
10.0
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gonioflow.errors import InputError
from gonioflow.joints import ANGLE_COLUMNS, JOINTS

SCHEMA = "gonioflow.calibration"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class CalibrationPoint:
    """One point of a joint's line: the held raw value at an event and the angle read there."""

    event: int
    time_s: float
    angle_deg: float
    raw_counts: float
    motion_deg: float
    residual_deg: float = 0.0


@dataclass(frozen=True)
class JointCalibration:
    """Gain and offset of one joint's channel, with the points and quality behind them."""

    joint: str
    channel: str
    channel_number: int
    gain_counts_per_deg: float
    offset_counts: float
    points: tuple[CalibrationPoint, ...]
    quality: dict[str, Any] = field(default_factory=dict)

    def to_angle_deg(self, raw_counts: np.ndarray) -> np.ndarray:
        """Calibrated angle, degrees, from raw counts."""
        return (np.asarray(raw_counts, dtype=np.float64) - self.offset_counts) / (
            self.gain_counts_per_deg)


@dataclass(frozen=True)
class Calibration:
    """A calibration of the three joints, and the recording (device, layout) it belongs to."""

    joints: dict[str, JointCalibration]
    recording: dict[str, Any]
    settings: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form (keys in the module docstring)."""
        return {
            "schema": SCHEMA,
            "schema_version": SCHEMA_VERSION,
            "recording": self.recording,
            "settings": self.settings,
            "joints": {
                j.joint: {
                    "angle": ANGLE_COLUMNS[j.joint],
                    "channel": j.channel,
                    "channel_number": j.channel_number,
                    "gain_counts_per_deg": j.gain_counts_per_deg,
                    "offset_counts": j.offset_counts,
                    "points": [asdict(p) for p in j.points],
                    "quality": j.quality,
                }
                for j in self.joints.values()
            },
            "warnings": list(self.warnings),
        }

    @classmethod
    def from_dict(cls, data: Any, *, source: str) -> Calibration:
        """Read the JSON form back, checking everything the angles depend on.

        Raises
        ------
        InputError
            Not a gonioflow calibration, another schema version, a malformed device or channel
            layout, a missing joint, a joint whose channel (label and number) is not in the
            layout, a gain that is not a finite number within 0.5-2 times PLUX's nominal GONIO
            gain for the channel's resolution (in magnitude), an offset that is not finite.

        Examples
        --------
        >>> Calibration.from_dict({"schema": SCHEMA, "schema_version": 2}, source="c.json")
        Traceback (most recent call last):
        ...
        gonioflow.errors.InputError: c.json: calibration schema version 2 is not supported \
(this gonioflow reads 1)
        """
        from gonioflow.ingest.transfer import nominal_counts_per_deg

        def refuse(what: str) -> InputError:
            return InputError(source, what)

        def number(value: Any, what: str) -> float:
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not np.isfinite(value):
                raise refuse(f"{what} must be a finite number, got {value!r}")
            return float(value)

        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise refuse("not a gonioflow calibration (schema key missing)")
        version = data.get("schema_version")
        if isinstance(version, bool) or version != SCHEMA_VERSION or not isinstance(version, int):
            raise refuse(f"calibration schema version {version!r} is not supported (this "
                         f"gonioflow reads {SCHEMA_VERSION})")
        rec = data.get("recording")
        device = rec.get("device") if isinstance(rec, dict) else None
        channels = rec.get("channels") if isinstance(rec, dict) else None
        if not isinstance(device, dict) or not isinstance(device.get("name"), str):
            raise refuse("calibration does not say which device it is for")
        number(device.get("sampling_rate_hz"), "recording.device.sampling_rate_hz")
        if not isinstance(channels, list) or not channels or not all(
                isinstance(c, dict) and isinstance(c.get("label"), str)
                and isinstance(c.get("number"), int) and not isinstance(c.get("number"), bool)
                for c in channels):
            raise refuse("calibration's recording.channels must list each channel's number and "
                         "label")
        layout = {c["label"]: c for c in channels}
        joints_in = data.get("joints")
        if not isinstance(joints_in, dict):
            raise refuse("calibration's joints must map hip, knee and ankle to their lines")
        unknown = set(joints_in) - set(JOINTS)
        missing = [j for j in JOINTS if j not in joints_in]
        if unknown or missing:
            raise refuse(f"calibration joints must be exactly {', '.join(JOINTS)} "
                         f"(unknown: {sorted(unknown)}, missing: {missing})")
        joints = {}
        for joint in JOINTS:
            j = joints_in[joint]
            if not isinstance(j, dict):
                raise refuse(f"joint {joint}: not a table")
            label, chan_no = j.get("channel"), j.get("channel_number")
            if not isinstance(label, str) or label not in layout:
                raise refuse(f"joint {joint}: channel {label!r} is not in the calibration's "
                             "channel layout")
            if chan_no != layout[label]["number"] or isinstance(chan_no, bool):
                raise refuse(f"joint {joint}: channel number {chan_no!r} does not match channel "
                             f"{label} (number {layout[label]['number']})")
            gain = number(j.get("gain_counts_per_deg"), f"joint {joint}: gain_counts_per_deg")
            offset = number(j.get("offset_counts"), f"joint {joint}: offset_counts")
            bits = layout[label].get("resolution_bits") or 16
            ratio = abs(gain) / nominal_counts_per_deg(resolution_bits=int(bits))
            if not 0.5 <= ratio <= 2.0:
                raise refuse(f"joint {joint}: gain {gain:g} counts/deg is {100 * ratio:.3g} % of "
                             "the nominal GONIO gain (accepted: 50-200 %)")
            try:
                points = tuple(CalibrationPoint(**p) for p in j.get("points", []))
            except TypeError as exc:
                raise refuse(f"joint {joint}: malformed points ({exc})") from None
            quality = j.get("quality", {})
            joints[joint] = JointCalibration(joint, label, chan_no, gain, offset, points,
                                             dict(quality) if isinstance(quality, dict) else {})
        settings = data.get("settings", {})
        warnings = data.get("warnings", [])
        return cls(joints, rec, dict(settings) if isinstance(settings, dict) else {},
                   tuple(str(w) for w in warnings) if isinstance(warnings, list) else ())
