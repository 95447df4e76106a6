"""gonioflow.calibrate: two-point calibration of hip, knee and ankle from push-button events.

:func:`calibrate_recording` turns a calibration recording and its :class:`Protocol` into a
:class:`Calibration` (per joint: channel, points, gain, offset, quality);
:func:`apply_calibration` turns any recording of the same device and channel layout into
anatomical angles in degrees. Convention: ``raw = offset_counts + gain_counts_per_deg * angle``.
"""

from gonioflow.calibrate.apply import apply_calibration, check_calibration_fits
from gonioflow.calibrate.calibration import Calibration, CalibrationPoint, JointCalibration
from gonioflow.calibrate.fit import calibrate_recording, event_holds, event_times
from gonioflow.calibrate.holds import Hold, hold_at
from gonioflow.calibrate.montage import MontageError, detect_montage
from gonioflow.calibrate.protocol import Protocol, ProtocolEvent, format_protocol, parse_protocol

__all__ = [
    "Calibration",
    "CalibrationPoint",
    "Hold",
    "JointCalibration",
    "MontageError",
    "Protocol",
    "ProtocolEvent",
    "apply_calibration",
    "calibrate_recording",
    "check_calibration_fits",
    "detect_montage",
    "event_holds",
    "event_times",
    "format_protocol",
    "hold_at",
    "parse_protocol",
]
