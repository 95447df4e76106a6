"""Per-joint kinematic limits of the robot reference: velocity, acceleration, jerk.

Defaults (robot joints q1 hip, q2 knee, q3 ankle, the same for each)::

    velocity       1.5 rad/s     (86 deg/s)
    acceleration   6.0 rad/s^2   (344 deg/s^2)
    jerk          60.0 rad/s^3   (3,438 deg/s^3)

Where they come from: they are not a standard. They were chosen to contain the six exercises
of the Nukawa paper's Table 6 as a therapist demonstrates them (the synthetic session modelled on
Table 6 peaks at 74 deg/s, about 210 deg/s^2 and about 2,000 deg/s^3 in its minimum-jerk
movements) with a margin, while staying slow: continuous-passive-motion devices and
rehabilitation robots cap joint speeds well below 120 deg/s. Motor torques are checked separately
by the replay. A lab sets its own in a limits file (TOML)::

    [limits.knee]                 # hip, knee or ankle
    velocity_rad_s = 1.0
    acceleration_rad_s2 = 4.0
    jerk_rad_s3 = 40.0

The same file may hold the range-of-motion limits (``[rom.<joint>]``, see
:mod:`gonioflow.trajectories.rom`).

Examples
--------
>>> lim = parse_kinematic_limits('[limits.knee]\\nvelocity_rad_s = 1.0\\n', source="l.toml")
>>> lim.velocity_rad_s.tolist(), lim.jerk_rad_s3.tolist()
([1.5, 1.0, 1.5], [60.0, 60.0, 60.0])
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

import numpy as np

from gonioflow.errors import InputError
from gonioflow.joints import JOINTS

DEFAULT_VELOCITY_RAD_S = 1.5
DEFAULT_ACCELERATION_RAD_S2 = 6.0
DEFAULT_JERK_RAD_S3 = 60.0
KEYS = ("velocity_rad_s", "acceleration_rad_s2", "jerk_rad_s3")
#: plausible ranges for a rehabilitation robot's joint: outside them a limit is a typo (or a
#: unit mistake), and ruckig's numerics break down
PLAUSIBLE = {"velocity_rad_s": (1e-3, 50.0), "acceleration_rad_s2": (1e-3, 5e3),
             "jerk_rad_s3": (1e-3, 5e5)}


@dataclass(frozen=True)
class KinematicLimits:
    """Per robot joint (q1 hip, q2 knee, q3 ankle): maximum |velocity|, |acceleration|, |jerk|."""

    velocity_rad_s: np.ndarray = field(
        default_factory=lambda: np.full(3, DEFAULT_VELOCITY_RAD_S))
    acceleration_rad_s2: np.ndarray = field(
        default_factory=lambda: np.full(3, DEFAULT_ACCELERATION_RAD_S2))
    jerk_rad_s3: np.ndarray = field(default_factory=lambda: np.full(3, DEFAULT_JERK_RAD_S3))
    source: str = "gonioflow defaults"

    def to_dict(self) -> dict:
        """JSON-ready: per joint its three limits, and where they came from."""
        return {"source": self.source} | {
            joint: {key: float(getattr(self, key)[k]) for key in KEYS}
            for k, joint in enumerate(JOINTS)
        }


def parse_kinematic_limits(text: str, *, source: str,
                           base: KinematicLimits | None = None) -> KinematicLimits:
    """Kinematic limits from a limits TOML (``[limits.<joint>]`` tables), over ``base``.

    Raises
    ------
    InputError
        Invalid TOML, an unknown joint or key, a limit that is zero, negative or not finite.

    Examples
    --------
    >>> parse_kinematic_limits('[limits.hip]\\njerk_rad_s3 = 0\\n', source="l.toml")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: l.toml: limits.hip.jerk_rad_s3 must be a finite number > 0, got 0
    """
    base = base or KinematicLimits()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, f"invalid TOML ({exc})") from None
    unknown = set(data) - {"limits", "rom"}
    if unknown:
        raise InputError(source, f"unknown table(s) {', '.join(sorted(unknown))} "
                         "(expected [limits.<joint>] and [rom.<joint>])")
    values = {key: np.array(getattr(base, key), dtype=float) for key in KEYS}
    tables = data.get("limits", {})
    if not isinstance(tables, dict):
        raise InputError(source, "[limits] must hold one table per joint")
    for joint, table in tables.items():
        if joint not in JOINTS or not isinstance(table, dict):
            raise InputError(source, f"[limits.{joint}]: unknown joint (joints: "
                             f"{', '.join(JOINTS)})")
        for key, value in table.items():
            if key not in KEYS:
                raise InputError(source, f"limits.{joint}.{key}: unknown key (keys: "
                                 f"{', '.join(KEYS)})")
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or value <= 0):
                raise InputError(source, f"limits.{joint}.{key} must be a finite number > 0, "
                                 f"got {value!r}")
            lo, hi = PLAUSIBLE[key]
            if not lo <= value <= hi:
                raise InputError(source, f"limits.{joint}.{key} = {value:g} is outside the "
                                 f"plausible {lo:g}..{hi:g}")
            values[key][JOINTS.index(joint)] = float(value)
    return KinematicLimits(values["velocity_rad_s"], values["acceleration_rad_s2"],
                           values["jerk_rad_s3"], source=source if tables else base.source)
