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
        """Read the JSON form back, checking what the angles depend on.

        Raises
        ------
        InputError
            Not a gonioflow calibration, another schema version, a joint without a finite
            non-zero gain and a finite offset, or no device/channel layout.
        """
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise InputError(source, "not a gonioflow calibration (schema key missing)")
        if data.get("schema_version") != SCHEMA_VERSION:
            raise InputError(source, f"calibration schema version {data.get('schema_version')!r}"
                             f" is not supported (this gonioflow reads {SCHEMA_VERSION})")
        rec = data.get("recording")
        if not isinstance(rec, dict) or "device" not in rec or "channels" not in rec:
            raise InputError(source, "calibration does not say which device and channels it is for")
        joints = {}
        for joint, j in (data.get("joints") or {}).items():
            if joint not in JOINTS or not isinstance(j, dict):
                raise InputError(source, f"unknown joint {joint!r} in calibration")
            try:
                gain = float(j["gain_counts_per_deg"])
                offset = float(j["offset_counts"])
                points = tuple(CalibrationPoint(**p) for p in j.get("points", []))
                jc = JointCalibration(joint, str(j["channel"]), int(j["channel_number"]), gain,
                                      offset, points, dict(j.get("quality", {})))
            except (KeyError, TypeError, ValueError) as exc:
                raise InputError(source, f"joint {joint}: malformed entry ({exc})") from None
            if not (np.isfinite(gain) and np.isfinite(offset)) or gain == 0:
                raise InputError(source, f"joint {joint}: gain and offset must be finite, "
                                 "gain non-zero")
            joints[joint] = jc
        if not joints:
            raise InputError(source, "calibration has no joints")
        return cls(joints, rec, dict(data.get("settings", {})),
                   tuple(data.get("warnings", [])))
