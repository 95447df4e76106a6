"""From demonstrated anatomical angles to a robot joint reference a robot may follow.

:func:`build_reference` is the chain of ``gonioflow reference``:

1. the angles must be one evenly sampled recording (a split recording is refused);
2. ``speed`` plays the exercise faster (> 1) or slower (< 1) by scaling its time axis, before any
   limit is applied; the angles are then resampled to the robot's rate (50 Hz) and smoothed
   (zero-phase low-pass, 6 Hz: the follower needs smooth positions and derivatives);
3. range-of-motion check in anatomical terms (:mod:`gonioflow.trajectories.rom`) with the chosen
   policy (refuse by default, warn, clamp or scale);
4. posture mapping to robot joints (:mod:`gonioflow.trajectories.posture`);
5. jerk-limited following with approach and return moves
   (:mod:`gonioflow.trajectories.jerk_limited`), from and to the rest pose: the posture's
   neutral pose, or a given start pose;
6. verification of the written samples: finite differences within the velocity, acceleration and
   jerk limits, positions within the range of motion mapped to robot joints, start and end at
   rest. A reference that fails is refused, never written.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 6, 0.02)
>>> knee = 30 - 25 * np.cos(2 * np.pi * t / 6)          # knee flexion 5..55 deg, at rest at ends
>>> angles = np.stack([np.zeros_like(t), knee, np.zeros_like(t)], axis=1)
>>> ref = build_reference(t, angles, posture="supine")
>>> bool(ref.verification["ok"]), ref.q_rad.shape[1]
(True, 3)
>>> bool(ref.deviation["knee"]["max_deg"] < 0.1)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gonioflow import __version__
from gonioflow.errors import GonioflowError
from gonioflow.joints import JOINTS
from gonioflow.trajectories.jerk_limited import (
    TARGET_FRACTION,
    JerkLimited,
    LimitError,
    jerk_limited_reference,
    verify_limits,
)
from gonioflow.trajectories.limits import KinematicLimits
from gonioflow.trajectories.posture import (
    POSTURE_BACKREST_DEG,
    anatomical_to_robot_deg,
    robot_to_anatomical_deg,
)
from gonioflow.trajectories.rom import (
    RomLimits,
    RomViolationError,
    apply_rom_policy,
    check_rom,
    table4_limits,
)

RATE_HZ = 50.0
#: Rest pose (robot joints, deg) of each posture: the Nukawa paper's postures.
NEUTRAL_Q_DEG = {
    "supine": (0.0, 0.0, 90.0),
    "sitting": (0.0, -90.0, 90.0),
    "standing": (-90.0, 0.0, 90.0),
    "reclined": (0.0, 0.0, 90.0),
}
UNEVEN_FRACTION = 0.1  # a step this far (relative) from the median step is a gap
INITIAL_MARGIN_DEG = 0.2  # clamp/scale aim this far inside the limits at first
MAX_MARGIN_ATTEMPTS = 6
DEVIATION_REPORT_DEG = 0.5  # spans where the limits made the reference deviate more than this
POSITION_TOL_RAD = 1e-9
#: How far (deg) the followed reference may stray from its demonstration (domain.md section 6).
DEFAULT_MAX_DEVIATION_DEG = 5.0
#: The ``speed`` factors a reference may be played at.
SPEED_RANGE = (0.05, 20.0)
SPEED_DIGITS = 2  # a suggested or picked speed has two significant digits, rounded down


class ReferenceBuildError(GonioflowError, ValueError):
    """A reference that cannot be made safe; ``time_s`` says where, when it applies."""

    def __init__(self, message: str, time_s: float | None = None) -> None:
        super().__init__(message)
        self.time_s = time_s


class DeviationError(ReferenceBuildError):
    """A reference that strays from its demonstration beyond the tolerance.

    Attributes
    ----------
    joint : str
        The joint that strays furthest ("hip", "knee", "ankle").
    deviation_deg, max_deviation_deg : float
        How far it strays at worst, and the tolerance.
    time_s : float
        When it first strays beyond the tolerance, in the demonstration's own time base (the
        Angles CSV's ``time_s``).
    quantity : str
        The limit the demonstration exceeds most there: "velocity", "acceleration" or "jerk".
    needed, limit : float
        What the demonstration needs of that joint there and the joint's limit (rad/s,
        rad/s^2 or rad/s^3, as ``unit`` says).
    speed : float
        The speed factor the reference was built at.
    suggested_speed : float or None
        The fastest speed factor (two significant digits, rounded down) whose reference was
        built and found within the tolerance; None when none down to 0.05 is.
    """

    def __init__(self, message: str, *, joint: str, time_s: float, deviation_deg: float,
                 max_deviation_deg: float, quantity: str, needed: float, limit: float,
                 unit: str, speed: float, suggested_speed: float | None) -> None:
        super().__init__(message, time_s=time_s)
        self.joint, self.deviation_deg = joint, deviation_deg
        self.max_deviation_deg, self.speed = max_deviation_deg, speed
        self.quantity, self.needed, self.limit, self.unit = quantity, needed, limit, unit
        self.suggested_speed = suggested_speed


@dataclass(frozen=True, eq=False)
class Reference:
    """A robot joint reference: samples in rad, its range of motion, its sidecar.

    The one type of a reference, whether :func:`build_reference` made it or
    :func:`gonioflow.reference_io.parse_reference` read it from a file: the replay, the sweep,
    the tuning and the CLI all take it.

    Parameters
    ----------
    time_s : ndarray (N,)
        Sample times, s, evenly spaced by :attr:`dt_s`.
    q_rad, dq_rad_s, ddq_rad_s2 : ndarray (N, 3)
        Robot joint angles, velocities and accelerations (q1 hip, q2 knee, q3 ankle).
    sidecar : dict
        The JSON written beside the file (posture, backrest, limits, range-of-motion report,
        verification, deviation, provenance); empty for a reference made by hand.
    position_limits_rad : three (min, max) pairs, optional
        The range of motion per robot joint; by default the sidecar's
        ``limits.position_rad`` (None without one: no range-of-motion check).

    Examples
    --------
    >>> t = np.arange(3) * 0.02
    >>> q = np.zeros((3, 3))
    >>> ref = Reference(t, q, q, q, {"dt_s": 0.02, "backrest_deg": 180.0,
    ...                              "limits": {"position_rad": {"q1": [-1, 1], "q2": [-2, 0],
    ...                                                          "q3": [0, 2]}}})
    >>> ref.position_limits_rad, ref.dt_s, ref.backrest_deg
    (((-1.0, 1.0), (-2.0, 0.0), (0.0, 2.0)), 0.02, 180.0)
    >>> Reference(t, q, q, q).position_limits_rad is None
    True
    """

    time_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    sidecar: dict[str, Any] = field(default_factory=dict)
    position_limits_rad: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        limits = self.position_limits_rad
        if limits is None:
            pos = self.sidecar.get("limits", {})
            pos = pos.get("position_rad") if isinstance(pos, dict) else None
            if isinstance(pos, dict) and all(f"q{k}" in pos for k in (1, 2, 3)):
                limits = [pos[f"q{k}"] for k in (1, 2, 3)]
        if limits is not None:
            limits = tuple((float(lo), float(hi)) for lo, hi in limits)
        object.__setattr__(self, "position_limits_rad", limits)

    @property
    def dt_s(self) -> float:
        """The sample period, s: the sidecar's ``dt_s``, else the times' mean step."""
        dt = self.sidecar.get("dt_s")
        if isinstance(dt, int | float) and not isinstance(dt, bool):
            return float(dt)
        t = np.asarray(self.time_s, dtype=float)
        return float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else float("nan")

    @property
    def backrest_deg(self) -> float | None:
        """The session's backrest angle (the sidecar's), or None if it gives none."""
        back = self.sidecar.get("backrest_deg")
        if isinstance(back, int | float) and not isinstance(back, bool):
            return float(back)
        return None

    @property
    def verification(self) -> dict:
        """The finite-difference and position checks of the written samples."""
        return self.sidecar["verification"]

    @property
    def deviation(self) -> dict:
        """Per joint, how far the limited reference strays from the demonstration."""
        return self.sidecar["deviation"]


def build_reference(
    time_s: np.ndarray,
    angles_deg: np.ndarray,
    *,
    posture: str | None = None,
    backrest_deg: float | None = None,
    limits: KinematicLimits | None = None,
    rom_limits: RomLimits | None = None,
    rom_policy: str = "refuse",
    speed: float | str = 1.0,
    start_pose_deg: tuple[float, float, float] | None = None,
    rate_hz: float = RATE_HZ,
    smooth_cutoff_hz: float | None = 6.0,
    max_deviation_deg: float = DEFAULT_MAX_DEVIATION_DEG,
    provenance: dict | None = None,
) -> Reference:
    """Build and verify a jerk-limited robot reference from anatomical joint angles.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Evenly spaced sample times.
    angles_deg : ndarray, shape (n, 3)
        Hip flexion, knee flexion, ankle dorsiflexion (clinical signs), smooth.
    posture : str, optional
        "supine", "sitting", "standing" or "reclined" (backrest 180, 90, 90, 165).
    backrest_deg : float, optional
        Backrest angle, instead of (or overriding) the posture's.
    limits : KinematicLimits, optional
        Velocity, acceleration and jerk limits (defaults: :mod:`~gonioflow.trajectories.limits`).
    rom_limits : RomLimits, optional
        Range of motion (default Table 4).
    rom_policy : {"refuse", "warn", "clamp", "scale"}
        What to do about range-of-motion violations.
    speed : float or "auto"
        Play the exercise this many times faster (0.5: half speed), 0.05 to 20. "auto": the
        fastest factor up to 1 (two significant digits) whose reference stays within
        ``max_deviation_deg``; the sidecar's ``speed`` says which, ``speed_search`` how it
        was found.
    start_pose_deg : tuple, optional
        Anatomical rest pose (hip, knee, ankle) for the approach and return; default the
        posture's neutral pose.
    rate_hz : float
        The robot's rate.
    smooth_cutoff_hz : float or None
        Zero-phase low-pass (5th order per pass) of the angles at the robot's rate before they
        are followed: ruckig needs smooth positions and derivatives (tremor or noise would make
        the jerk-limited follower wander). Angles from ``gonioflow angles`` are already filtered
        at 6 Hz, and a second pass changes the slow exercise movements by well under 0.1 deg.
        None skips it.
    max_deviation_deg : float
        How far (deg, any joint) the followed reference may stray from its demonstration
        (at the robot's rate, smoothed, after the range-of-motion policy: clamp and scale
        change it on purpose), outside the approach and return; ``inf`` accepts any.
    provenance : dict, optional
        Where the angles came from (file, hash), copied into the sidecar.

    Returns
    -------
    Reference

    Raises
    ------
    DeviationError
        A reference that strays beyond ``max_deviation_deg``: it names the joint, the time,
        what the demonstration needs against the limit, and the fastest speed that follows.
    ReferenceBuildError
        Bad parameters, an uneven time axis, a rest pose outside the range of motion, a limited
        reference that fails verification.
    gonioflow.trajectories.rom.RomViolationError
        A range-of-motion violation under the "refuse" policy (it carries the report).

    Examples
    --------
    >>> t = np.arange(0, 4, 0.02)
    >>> ankle = 20 * np.sin(np.pi * t / 4)           # 20 deg of dorsiflexion: beyond Table 4's 12
    >>> angles = np.stack([0 * t, 10 + 0 * t, ankle], axis=1)
    >>> ref = build_reference(t, angles, posture="supine", rom_policy="scale")
    >>> ref.sidecar["rom"]["violations"][0]["joint"], ref.verification["ok"]
    ('ankle', True)
    >>> bool(np.degrees(ref.q_rad[:, 2]).max() - 90 <= 12.0)
    True

    A knee swung through 60 deg and back in a second needs 3.3 rad/s (30 deg x 2 pi / s), over
    twice its 1.5 rad/s limit:
    refused with the speed that follows, or played slower by ``speed="auto"``.

    >>> knee = 35 - 30 * np.cos(2 * np.pi * t)
    >>> fast = np.stack([0 * t, knee, 0 * t], axis=1)
    >>> try:
    ...     build_reference(t, fast, posture="supine")
    ... except DeviationError as exc:
    ...     print(exc.joint, exc.quantity, round(exc.needed, 2), exc.suggested_speed)
    knee velocity 3.28 0.51
    >>> slow = build_reference(t, fast, posture="supine", speed="auto")
    >>> slow.sidecar["speed"], slow.deviation["knee"]["max_deg"] <= 5.0
    (0.51, True)
    """
    if posture is None and backrest_deg is None:
        raise ReferenceBuildError("give a posture (supine, sitting, standing, reclined) or a "
                                  "backrest angle")
    if posture is not None and posture not in POSTURE_BACKREST_DEG:
        raise ReferenceBuildError(f"unknown posture {posture!r} (postures: "
                                  f"{', '.join(POSTURE_BACKREST_DEG)})")
    backrest = float(backrest_deg if backrest_deg is not None else POSTURE_BACKREST_DEG[posture])
    if not (np.isfinite(backrest) and 0 <= backrest <= 180):
        raise ReferenceBuildError(f"backrest angle {backrest:g} deg must be within 0..180")
    auto = isinstance(speed, str)
    if auto and speed != "auto":
        raise ReferenceBuildError(f"speed {speed!r} must be a number or 'auto'")
    if not auto and not (np.isfinite(speed) and SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]):
        raise ReferenceBuildError(f"speed {speed:g} must be within "
                                  f"{SPEED_RANGE[0]:g}..{SPEED_RANGE[1]:g}")
    tol = float(max_deviation_deg)
    if not tol > 0:  # NaN too
        raise ReferenceBuildError(f"the deviation tolerance {max_deviation_deg!r} deg must be "
                                  "above 0 (inf accepts any)")
    limits = limits or KinematicLimits()
    rom_limits = rom_limits or table4_limits()
    t = np.asarray(time_s, dtype=float)
    a = np.asarray(angles_deg, dtype=float).reshape(-1, 3)
    if t.size < 2 or t.size != a.shape[0] or not np.all(np.isfinite(a)):
        raise ReferenceBuildError("need two or more finite samples, one time per row")
    steps = np.diff(t)
    median = float(np.median(steps))
    # times written to the microsecond or the millisecond jitter by their rounding; a gap (or a
    # split recording) is a step far from the others
    uneven = np.flatnonzero(np.abs(steps - median) > UNEVEN_FRACTION * max(median, 0.0))
    if median <= 0 or uneven.size:
        at = float(t[uneven[0]]) if uneven.size else float(t[0])
        raise ReferenceBuildError("time_s is not evenly spaced (a recording split at a gap?): a "
                                  "reference needs one continuous recording", time_s=at)

    # The range of motion is checked on the angles as given, in the input's own time base.
    input_report = check_rom(t, a, rom_limits)
    if rom_policy == "refuse" and not input_report.ok():
        input_report.policy = "refuse"
        raise RomViolationError(input_report)

    def at_speed(s: float) -> tuple[Reference, _Following]:
        return _build_at(t, a, s, posture=posture, backrest=backrest, limits=limits,
                         rom_limits=rom_limits, rom_policy=rom_policy, input_report=input_report,
                         start_pose_deg=start_pose_deg, rate_hz=rate_hz,
                         smooth_cutoff_hz=smooth_cutoff_hz, tol=tol, provenance=provenance)

    first = 1.0 if auto else float(speed)
    try:
        ref, following = at_speed(first)
    except _StraysError as exc:  # its overshoot is the lag's: refused for the lag
        ref, following = None, exc.following
    search: list[dict] = [{"speed": first, "max_deviation_deg": following.worst_deg}]
    if following.worst_deg <= tol:
        chosen: tuple[Reference, _Following] | None = (ref, following)
    else:  # the fastest speed that follows: picked (auto), or named in the refusal
        chosen = _fastest_following(at_speed, failing=first, estimate=following.speed_estimate,
                                    tol=tol, search=search)
    if chosen is not None and (auto or chosen[0] is ref):
        ref = chosen[0]
        ref.sidecar["speed_requested"] = "auto" if auto else first
        if auto:
            ref.sidecar["speed_search"] = search
        return ref
    raise following.error(tol, None if chosen is None else chosen[0].sidecar["speed"])


@dataclass(frozen=True)
class _Following:
    """How a reference built at one speed followed its demonstration (for the tolerance)."""

    speed: float
    worst_deg: float
    joint: str
    first_over_s: float  # the demonstration's own time base
    quantity: str
    needed: float
    limit: float
    unit: str
    speed_estimate: float  # the speed at which the demonstration needs no more than the limits

    def error(self, tol: float, suggested: float | None) -> DeviationError:
        how = (f"--speed {suggested:g} follows within {tol:g} deg" if suggested is not None
               else f"no speed down to {SPEED_RANGE[0]:g} follows within {tol:g} deg")
        return DeviationError(
            f"the {self.joint} strays {self.worst_deg:.1f} deg from its demonstration (tolerance "
            f"{tol:g} deg): the demonstration needs {self.needed:.3g} {self.unit} of it, its "
            f"{self.quantity} limit is {self.limit:.3g} {self.unit}; {how}",
            joint=self.joint, time_s=self.first_over_s, deviation_deg=self.worst_deg,
            max_deviation_deg=tol, quantity=self.quantity, needed=self.needed, limit=self.limit,
            unit=self.unit, speed=self.speed, suggested_speed=suggested)


class _StraysError(ReferenceBuildError):
    """A reference that fails its verification because it strays beyond the tolerance."""

    def __init__(self, following: _Following) -> None:
        super().__init__("strays from its demonstration", time_s=following.first_over_s)
        self.following = following


def _speed_floor(value: float) -> float:
    """``value`` rounded down to :data:`SPEED_DIGITS` significant digits."""
    if not (np.isfinite(value) and value > 0):
        return 0.0
    exponent = int(np.floor(np.log10(value))) - (SPEED_DIGITS - 1)
    step = 10.0 ** exponent
    return float(round(float(np.floor(value / step * (1 + 1e-12))) * step, max(-exponent, 0)))


def _fastest_following(at_speed, *, failing: float, estimate: float, tol: float,
                       search: list[dict]) -> tuple[Reference, _Following] | None:
    """The fastest speed below ``failing`` (two significant digits) that follows within ``tol``.

    From the speed at which the demonstration needs no more than the limits (``estimate``),
    checked by building it (lowered by a fifth until one follows), then bisected towards
    ``failing`` on the two-digit grid. None when nothing down to the slowest speed follows.
    """
    def attempt(s: float) -> tuple[Reference, _Following] | None:
        try:
            ref, following = at_speed(s)
        except _StraysError as exc:
            search.append({"speed": s, "max_deviation_deg": exc.following.worst_deg})
            return None
        except ReferenceBuildError as exc:  # refused for another reason at this speed
            search.append({"speed": s, "refused": str(exc)})
            return None
        search.append({"speed": s, "max_deviation_deg": following.worst_deg})
        return (ref, following) if following.worst_deg <= tol else None

    lo = _speed_floor(min(estimate, 0.9 * failing))
    found = None
    while lo >= SPEED_RANGE[0]:
        found = attempt(lo)
        if found is not None:
            break
        lo = _speed_floor(0.8 * lo)
    if found is None:
        return None
    hi = failing
    while True:
        mid = _speed_floor((lo + hi) / 2)
        if mid <= lo or mid >= hi:
            return found
        better = attempt(mid)
        if better is not None:
            lo, found = mid, better
        else:
            hi = mid


def _build_at(t: np.ndarray, a: np.ndarray, speed: float, *, posture: str | None,
              backrest: float, limits: KinematicLimits, rom_limits: RomLimits, rom_policy: str,
              input_report, start_pose_deg, rate_hz: float, smooth_cutoff_hz: float | None,
              tol: float, provenance: dict | None) -> tuple[Reference, _Following]:
    """The reference at one speed factor, and how it followed its demonstration.

    Steps 2 to 6 of the module's chain; the range of motion was checked by the caller.
    """
    import copy

    from gonioflow.filters import FilterInputError, derivatives, lowpass, resample

    dt_in = float((t[-1] - t[0]) / (t.size - 1))  # the rate, free of the times' rounding
    # time scaling, the robot's rate, smoothing
    fs_in = speed / dt_in
    if abs(fs_in - rate_hz) < 1e-9 * rate_hz:
        t50, a50 = np.arange(a.shape[0]) / rate_hz, a
    else:
        t50, a50 = resample(a, fs_in_hz=fs_in, fs_out_hz=rate_hz)
    t50 = t50 + t[0] / speed
    given50 = a50  # the demonstration at the robot's rate, as given
    if smooth_cutoff_hz is not None:  # ruckig follows positions and their derivatives: smooth
        try:
            a50 = lowpass(a50, fs_hz=rate_hz, cutoff_hz=smooth_cutoff_hz)
        except FilterInputError as exc:
            at = (f" (at --speed {speed:g} the exercise lasts {a50.shape[0] / rate_hz:.2f} s: "
                  "a slower --speed)" if speed > 1.0 else "")
            raise ReferenceBuildError(f"cannot smooth the angles{at}: {exc}") from None

    demonstrated = a50
    q_min, q_max = robot_position_limits_rad(rom_limits, backrest_deg=backrest)

    if start_pose_deg is not None:
        rest_deg = np.array(anatomical_to_robot_deg(*map(float, start_pose_deg),
                                                    backrest_deg=backrest))
    else:
        rest_deg = np.array(NEUTRAL_Q_DEG.get(posture or "", NEUTRAL_Q_DEG["supine"]))
    rest = np.radians(rest_deg)
    if np.any(rest < q_min - POSITION_TOL_RAD) or np.any(rest > q_max + POSITION_TOL_RAD):
        anat = robot_to_anatomical_deg(*rest_deg, backrest_deg=backrest)
        lo, hi = (robot_to_anatomical_deg(*np.degrees(x), backrest_deg=backrest)
                  for x in (q_min, q_max))
        outside = [f"{name} {anat[k]:.1f} deg not in {min(lo[k], hi[k]):.1f}.."
                   f"{max(lo[k], hi[k]):.1f}" for k, name in enumerate(("hip", "knee", "ankle"))
                   if rest[k] < q_min[k] - POSITION_TOL_RAD
                   or rest[k] > q_max[k] + POSITION_TOL_RAD]
        which = ("the --start-pose" if start_pose_deg is not None
                 else f"the {posture or 'supine'} posture's rest pose")
        fix = ("give a --start-pose inside it" if start_pose_deg is not None
               else "give --start-pose HIP,KNEE,ANKLE inside it")
        raise ReferenceBuildError(f"{which} (hip {anat[0]:.1f}, knee {anat[1]:.1f}, ankle "
                                  f"{anat[2]:.1f} deg) is outside the range of motion "
                                  f"({'; '.join(outside)}): {fix}")

    dt = 1.0 / rate_hz
    # Clamp and scale aim inside the limits by a margin, widened until following the result
    # (whose accelerations and jerks are limited) no longer crosses them.
    margin_deg = 0.0 if rom_policy in ("refuse", "warn") else INITIAL_MARGIN_DEG
    policy = "warn" if rom_policy == "refuse" else rom_policy  # refuse was decided above
    position: dict = {"worst_excess_deg": 0.0}
    for _attempt in range(MAX_MARGIN_ATTEMPTS):
        try:
            aim = _shrunk(rom_limits, margin_deg)
        except ValueError:
            raise ReferenceBuildError(f"{rom_policy} cannot keep the reference inside the range of "
                                      f"motion with these limits: following it crosses them by "
                                      f"{position['worst_excess_deg']:.2f} deg (lower the speed or "
                                      "raise the velocity, acceleration or jerk limits)") from None
        a50, done = apply_rom_policy(t50, demonstrated, aim, policy)
        q = np.radians(np.stack(anatomical_to_robot_deg(a50[:, 0], a50[:, 1], a50[:, 2],
                                                        backrest_deg=backrest), axis=1))
        dq, ddq, _ = derivatives(q, rate_hz, method="filtered", cutoff_hz=None)
        try:
            jl = jerk_limited_reference(q, dq, ddq, dt_s=dt, limits=limits, rest_rad=rest)
        except LimitError as exc:
            raise ReferenceBuildError(str(exc), time_s=exc.time_s) from None
        position = _position_check(jl, q_min, q_max)
        if position["ok"] or rom_policy in ("refuse", "warn"):
            break
        margin_deg += 1.5 * position["worst_excess_deg"] + INITIAL_MARGIN_DEG
    else:
        raise ReferenceBuildError(f"{rom_policy} cannot keep the reference inside the range of "
                                  f"motion with these limits: following it still crosses them "
                                  f"by {position['worst_excess_deg']:.2f} deg")
    # the report: the angles as given, against the true limits; and what the policy did
    rom_report = copy.deepcopy(input_report)  # one report per speed tried
    rom_report.policy, rom_report.policy_detail = rom_policy, done.policy_detail

    verification = verify_limits(jl.q_rad, dt_s=dt, limits=limits)
    if rom_policy == "warn":  # the user accepted leaving the range of motion: reported, not
        position["enforced"] = False  # enforced; position["ok"] keeps the truth
    verification["position"] = position
    verification["at_rest_at_both_ends"] = bool(
        np.all(jl.dq_rad_s[[0, -1]] == 0) and np.all(jl.ddq_rad_s2[[0, -1]] == 0))
    verification["ok"] = bool(verification["ok"] and verification["at_rest_at_both_ends"]
                              and (position["ok"] or not position["enforced"]))
    following = _following(jl, q, dq, ddq, limits, speed=speed, t_in0=float(t[0]), dt_s=dt,
                           tol=tol)
    if not verification["ok"]:
        if following.worst_deg > tol:
            raise _StraysError(following)
        first = _first_failure(verification)
        raise ReferenceBuildError(f"the limited reference fails its verification ({first[0]})",
                                  time_s=first[1])

    t0 = jl.follow_slice.start * dt
    deviation = _deviation(jl, q, t0_s=t0)
    deviation |= {"max_deviation_deg": tol if np.isfinite(tol) else None,  # null: any
                  "ok": bool(all(deviation[j]["max_deg"] <= tol for j in JOINTS)),
                  "measured_against": "the demonstration at the robot's rate, smoothed, after "
                                      "the range-of-motion policy (what was followed); outside "
                                      "the approach and return"}
    q_given = np.radians(np.stack(anatomical_to_robot_deg(given50[:, 0], given50[:, 1],
                                                         given50[:, 2], backrest_deg=backrest), 1))
    from_input = _deviation(jl, q_given, t0_s=t0)
    from_input["measured_against"] = ("the angles as given, at the robot's rate (before "
                                      "smoothing and the range-of-motion policy)")
    sidecar = {
        "schema": "gonioflow.reference",
        "schema_version": 1,
        "posture": posture,
        "backrest_deg": backrest,
        "rate_hz": rate_hz,
        "dt_s": dt,
        "speed": speed,
        "smooth_cutoff_hz": smooth_cutoff_hz,
        "rest_q_rad": rest.tolist(),
        "phases_s": {"approach": [0.0, jl.approach_s],
                     "follow": [jl.approach_s, (jl.follow_slice.stop - 1) * dt],
                     "return": [float(jl.time_s[-1]) - jl.return_s, float(jl.time_s[-1])]},
        "demonstration_start_s": float(t50[0]),
        "limits": limits.to_dict() | {
            "position_rad": {f"q{k + 1}": [float(q_min[k]), float(q_max[k])] for k in range(3)}},
        "rom": rom_report.to_dict() | {"aim_margin_deg": margin_deg},
        "verification": verification,
        "deviation": deviation,
        "deviation_from_input": from_input,
        "provenance": (provenance or {}) | {"gonioflow_version": __version__},
    }
    return Reference(jl.time_s, jl.q_rad, jl.dq_rad_s, jl.ddq_rad_s2, sidecar), following


def _following(jl: JerkLimited, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
               limits: KinematicLimits, *, speed: float, t_in0: float, dt_s: float,
               tol: float) -> _Following:
    """Where the followed reference strays most from ``q`` (its target), and why.

    What the target needs of that joint there against its limits, and the speed at which the
    whole target needs no more than the limits.
    """
    got = jl.q_rad[jl.follow_slice]
    dev = np.degrees(np.abs(got - q[: got.shape[0]]))
    k = int(np.argmax(dev.max(axis=0)))
    d = dev[:, k]
    worst = float(d.max())
    over = np.flatnonzero(d > tol)
    first = int(over[0]) if over.size else int(np.argmax(d))
    # the stretch that drifted there: from where it left the reporting threshold to the worst
    below = np.flatnonzero(d[:first] <= DEVIATION_REPORT_DEG)
    start = int(below[-1]) if below.size else 0
    stop = max(int(np.argmax(d)), first) + 1
    ddd = np.gradient(ddq, dt_s, axis=0)
    lims = {"velocity": (np.abs(dq), limits.velocity_rad_s, 1, "rad/s"),
            "acceleration": (np.abs(ddq), limits.acceleration_rad_s2, 2, "rad/s^2"),
            "jerk": (np.abs(ddd), limits.jerk_rad_s3, 3, "rad/s^3")}
    # scaling time by s scales a velocity by s, an acceleration by s^2, a jerk by s^3
    ratios = {name: float(v[start:stop, k].max() / lim[k]) ** (1 / p)
              for name, (v, lim, p, _) in lims.items()}
    quantity = max(ratios, key=ratios.get)
    v, lim, _, unit = lims[quantity]
    whole = max(float(v_[:, j].max() / lim_[j]) ** (1 / p)
                for v_, lim_, p, _ in lims.values() for j in range(3))
    return _Following(speed=speed, worst_deg=worst, joint=JOINTS[k],
                      first_over_s=t_in0 + first * dt_s * speed, quantity=quantity,
                      needed=float(v[start:stop, k].max()), limit=float(lim[k]), unit=unit,
                      speed_estimate=speed * TARGET_FRACTION / max(whole, 1e-12))


def robot_position_limits_rad(rom: RomLimits, *, backrest_deg: float
                              ) -> tuple[np.ndarray, np.ndarray]:
    """The range of motion as robot joint position limits (rad): (q_min, q_max).

    Examples
    --------
    >>> from gonioflow.trajectories.rom import table4_limits
    >>> lo, hi = robot_position_limits_rad(table4_limits(), backrest_deg=180.0)
    >>> np.degrees(lo).round(1).tolist(), np.degrees(hi).round(1).tolist()
    ([-22.0, -134.0, 36.0], [122.0, 1.0, 102.0])
    """
    lo = [rom.min_deg[j] for j in JOINTS]
    hi = [rom.max_deg[j] for j in JOINTS]
    a = np.array(anatomical_to_robot_deg(*lo, backrest_deg=backrest_deg))
    b = np.array(anatomical_to_robot_deg(*hi, backrest_deg=backrest_deg))
    return np.radians(np.minimum(a, b)), np.radians(np.maximum(a, b))


def _shrunk(rom: RomLimits, margin_deg: float) -> RomLimits:
    if margin_deg <= 0:
        return rom
    return RomLimits({j: rom.min_deg[j] + margin_deg for j in JOINTS},
                     {j: rom.max_deg[j] - margin_deg for j in JOINTS},
                     source=f"{rom.source}, aimed {margin_deg:.2f} deg inside")


def _position_check(jl: JerkLimited, q_min: np.ndarray, q_max: np.ndarray) -> dict:
    out: dict = {"ok": True, "enforced": True, "worst_excess_deg": 0.0}
    for k in range(3):
        excess = np.maximum(q_min[k] - jl.q_rad[:, k], jl.q_rad[:, k] - q_max[k])
        out["worst_excess_deg"] = max(out["worst_excess_deg"],
                                      float(np.degrees(max(excess.max(), 0.0))))
        over = np.flatnonzero((jl.q_rad[:, k] < q_min[k] - POSITION_TOL_RAD)
                              | (jl.q_rad[:, k] > q_max[k] + POSITION_TOL_RAD))
        out[f"q{k + 1}"] = {"min_rad": float(jl.q_rad[:, k].min()),
                            "max_rad": float(jl.q_rad[:, k].max()),
                            "limits_rad": [float(q_min[k]), float(q_max[k])],
                            "first_exceeded_s": float(over[0] * jl.dt_s) if over.size else None}
        if over.size:
            out["ok"] = False
    return out


def _first_failure(verification: dict) -> tuple[str, float | None]:
    for k in range(1, 4):
        for name in ("velocity_rad_s", "acceleration_rad_s2", "jerk_rad_s3"):
            at = verification[f"q{k}"][name]["first_exceeded_s"]
            if at is not None:
                return f"q{k} {name.split('_')[0]} beyond its limit", at
        at = verification["position"][f"q{k}"]["first_exceeded_s"]
        if at is not None:
            return (f"q{k} leaves the range of motion where the limited reference overshoots the "
                    "demonstration: --on-rom-violation clamp or scale, or a lower --speed"), at
    return "not at rest at both ends", None


def _deviation(jl: JerkLimited, q_target: np.ndarray, *, t0_s: float) -> dict:
    """Per joint: max and RMS deviation (deg) of the followed part from ``q_target``.

    ``q_target``: the demonstration at the robot's rate in robot joints (rad); spans beyond
    0.5 deg are listed.
    """
    got = jl.q_rad[jl.follow_slice]
    dev = np.degrees(got - q_target[: got.shape[0]])
    out: dict = {"threshold_deg": DEVIATION_REPORT_DEG}
    for k, joint in enumerate(JOINTS):
        d = np.abs(dev[:, k])
        spans = []
        over = d > DEVIATION_REPORT_DEG
        if over.any():
            edges = np.flatnonzero(np.diff(np.concatenate([[0], over.astype(int), [0]])))
            for s, e in zip(edges[::2], edges[1::2], strict=True):
                spans.append({"start_s": t0_s + s * jl.dt_s, "end_s": t0_s + (e - 1) * jl.dt_s,
                              "max_deg": float(d[s:e].max())})
        out[joint] = {"max_deg": float(d.max()), "rms_deg": float(np.sqrt(np.mean(d ** 2))),
                      "spans_beyond_threshold": spans}
    return out
