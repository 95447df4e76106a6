"""Kinematics of the five-bar knee rehabilitation device of paper 001 (pure computation).

The device
----------
Two actuated joints on the base link L5: Q1 at the origin, Q2 at ``(L5, 0)``. Chain 1 is L1 from
Q1 then L3 (relative angle Q3) to the heel; chain 2 is L2 from Q2 then L4 (relative angle Q4) to
the heel. All angles counter-clockwise positive, Q1 and Q2 from the +x axis (paper 001, eqs. 7-8)::

    Xe = L1 cos Q1 + L3 cos(Q1 + Q3)      = L5 + L2 cos Q2 + L4 cos(Q2 + Q4)
    Ye = L1 sin Q1 + L3 sin(Q1 + Q3)      =      L2 sin Q2 + L4 sin(Q2 + Q4)

The heel from the hip and knee angles is eq. 6 with eq. 3::

    Xe = Lthigh cos(rho1) + Lleg cos(rho1 + rho2) + L6,   L6 = x + Lthigh + Lleg
    Ye = Lthigh sin(rho1) + Lleg sin(rho1 + rho2)

so the hip is at ``(L6, 0)`` and the heel rests at ``(x, 0)`` when rho1 = 180 deg and rho2 = 0:
the paper defines x "when the patient has the leg relaxed horizontally". The base line y = 0 is
therefore the height of the heel point of a leg lying straight on the bed, the subject's head is
toward +x and the heel toward -x.

rho1, rho2 and the anatomical angles
------------------------------------
rho1 is the direction of the thigh (hip to knee) in the device frame and rho1 + rho2 that of
the leg (knee to heel). Lying with the leg relaxed, rho1 = 180 deg: the thigh points from the
hip toward -x. Raising the thigh (hip flexion) turns it clockwise in this frame (toward +y with
the heel toward -x), so rho1 = 180 - thigh elevation. Knee flexion folds the leg back under the
thigh, which is the opposite sense of rotation (counter-clockwise here), so rho2 = +knee
flexion. The thigh elevation above the bed is the Nukawa robot's q1, which is hip flexion
corrected for the backrest (:mod:`gonioflow.trajectories.posture`)::

    rho1 = 180 - (hip_flexion_deg - (180 - backrest_deg)) = 180 - q1_deg
    rho2 = knee_flexion_deg                               = -q2_deg

Checks of this mapping: the paper's example motion "rho2 = 0, rho1 from 116 to 180 deg" is a
straight-leg raise from 64 deg of hip flexion down to the leg lying on the bed (hip flexion 0);
and the heel slide of Table 6 (backrest 165, q1 24.9..46.5, knee 57.7..101.8 deg) keeps the heel
within about 2 cm of y = 0 for the paper's 1.70 m subject, as a heel sliding on the bed should
(with hip flexion in place of the thigh elevation it would float 18 cm above the bed). It is the
robot frame mirrored in x (feet toward -x instead of +x).

Assembly modes and the paper's equation 9
-----------------------------------------
Each chain is a two-link arm with two solutions; ``mode_chain1 = +1`` takes Q3 in (0, pi) (L3
turned counter-clockwise from L1's direction), ``-1`` takes Q3 in (-pi, 0); likewise
``mode_chain2`` for Q4. The four combinations are the four solutions of eq. 9 (the paper calls
them assembly modes; in five-bar literature they are "working modes"). With the errata of eq. 9
(alpha = sqrt(beta ((L1 + L3)^2 - Xe^2 - Ye^2)), beta = Xe^2 + Ye^2 - (L1 - L3)^2) the printed
roots are mode -1 for both chains, and then Q3 = -2 atan(alpha / beta): the printed
``alpha sqrt(beta) / beta`` does not have the unit of a tangent. Here the solution is computed
with atan2 and acos, which holds on the whole workspace (no division by eq. 9's denominators).

Given Q1 and Q2 the heel is one of the two intersections of the circles of radius L3 around L1's
tip and L4 around L2's tip: the *branch* ``sign(sin(theta4 - theta3))`` (theta3 = Q1 + Q3,
theta4 = Q2 + Q4 the directions of L3 and L4) says which; it changes only through the parallel
singularity, where L3 and L4 line up.

Singularities and margins
-------------------------
- Workspace boundary of chain i: the heel at distance L1 + L3 (stretched) or |L1 - L3| (folded)
  from its base; the margin is the distance in metres to the nearer of those circles. There the
  Jacobian from heel velocity to Q1 (Q2) blows up.
- Parallel singularity: L3 and L4 aligned (theta3 - theta4 = 0 or 180 deg); the margin is the
  angle between the two lines, 0..90 deg. There the device loses stiffness along L3 / L4; this is
  where the paper saw Q3's velocity overshoot (Fig. 4b, 70-80 s).
- The condition number of the 2x2 Jacobian dQ12/dXY (both rows in rad/m) is infinite at either.

The default geometry (``fivebar_default.toml``)
-----------------------------------------------
Table II gives L1..L4, not L5 nor x. They were chosen by a grid search (L5 0.3..1.8 m, x
-0.4..0.9 m, all four modes, the paper's 1.70 m subject) for these motions to keep 0.01 m from
the workspace boundaries and 5 deg from the parallel singularity: the paper's example motion,
the heel slide of Table 6, a heel slide from the straight knee (heel on the bed, knee 0..110
deg), the move from the straight leg to the heel slide's start (the approach a gonioflow
Reference begins with) and the straight-leg raise. The best is L5 = 1.125 m, x = 0.45 m in
modes (+1, -1): least margins 0.025 m (chain 2 nearly stretched with the leg raised 64 deg) and
12.5 deg. Q2's axis is then 0.17 m from the hip, as the paper's remark that the leg "shares the
same point of the joint Q2" suggests. The ranges domain note 5 found reachable (L5 0.5..0.8 m,
x 0.2..0.3 m) cannot do it: a heel on the bed near x = 0.3 m there lines L3 up with L4. Mode
(-1, +1) keeps both elbows above the base line, but the example motion crosses the parallel
singularity, as it does in the paper's printed mode (-1, -1) (the paper saw it). In mode (+1, -1)
the elbows go below the base line (chain 1's down to 0.57 m, chain 2's to 0.34 m while the heel
is on the bed): the device stands beside the bed, not on it. Out of reach with it: the leg
press of Table 6 (hip flexion to 101 deg) and the full example motion of a subject whose
thigh + leg exceed about 0.86 m (L2 + L4 = 0.81 m).

The sitting exercises (3-5, backrest 90) hang the heel 0.05..0.42 m below the thigh's level;
the default linkage reaches them (25 deg or more from the parallel singularity), as a device
set up beside a seat would. ``min_heel_y_m`` is the lowest heel height the set-up allows
(default -1.0 m: no floor); a device set up on a bed says so with -0.05 (5 cm of slack for the
stick-figure leg), and then refuses a heel below the bed, naming the time.

The paper's remark that Q4 stays 0 through the example motion cannot hold with Table II: a
constant Q4 keeps the heel at a fixed distance from Q2's axis, so that axis would be the hip,
and the straight leg's 0.844 m is beyond L2 + L4 = 0.8098 m. Here Q4 runs from -68 to -29 deg.

Examples
--------
>>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
>>> rho1, rho2 = rho_from_anatomical([64.0, 0.0], [0.0, 0.0])
>>> xe, ye = heel_position(rho1, rho2, geo)
>>> np.round(xe, 4).tolist(), np.round(ye, 4).tolist()
([0.924, 0.45], [0.7586, 0.0])
>>> q = inverse_kinematics(xe, ye, geo)
>>> back = forward_kinematics(q[:, 0], q[:, 1], geo, branch=assembly_branch(q))
>>> bool(np.allclose(back[0], xe) and np.allclose(back[1], ye))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from gonioflow.errors import GonioflowError

#: Table II of paper 001: L1, L2, L3, L4 in metres.
TABLE_II_LENGTHS_M = (0.6119, 0.4679, 0.6119, 0.3419)
#: The paper's 1.70 m subject (section V): thigh and leg lengths, metres.
PAPER_THIGH_M = 0.458
PAPER_LEG_M = 0.386
#: The lowest heel height allowed by default, relative to the heel at rest (metres).
DEFAULT_MIN_HEEL_Y_M = -1.0  # no floor by default: a set-up on a bed says -0.05 (see above)
#: Default refusal thresholds.
DEFAULT_MIN_MARGIN_M = 0.01
DEFAULT_MIN_PARALLEL_DEG = 5.0

#: Columns of the five-bar CSV, in order.
OUTPUT_COLUMNS = (
    "time_s", "xe_m", "ye_m", "q1_rad", "q2_rad", "q3_rad", "q4_rad", "dq1_rad_s", "dq2_rad_s",
    "boundary_margin_chain1_m", "boundary_margin_chain2_m", "parallel_margin_rad",
    "condition_number",
)

_LENGTHS = ("l1_m", "l2_m", "l3_m", "l4_m", "l5_m", "thigh_m", "leg_m")


class FiveBarError(GonioflowError, ValueError):
    """A geometry, pose or trajectory the five-bar device cannot take.

    Attributes
    ----------
    kind : str
        "geometry", "input", "below_floor", "unreachable", "boundary", "parallel" or "branch".
    index : int or None
        The first offending sample.
    time_s : float or None
        Its time, when the trajectory's times are known.
    key : str or None
        The geometry field at fault.
    """

    def __init__(self, message: str, *, kind: str, index: int | None = None,
                 time_s: float | None = None, key: str | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.index = index
        self.time_s = time_s
        self.key = key


@dataclass(frozen=True)
class Geometry:
    """Lengths (metres), placement and assembly modes of the device, and the subject's leg.

    Parameters
    ----------
    l1_m, l2_m, l3_m, l4_m, l5_m : float
        Link lengths; L5 is the base, Q1 at (0, 0) and Q2 at (L5, 0).
    x_m : float
        Heel position on the base line with the leg relaxed horizontally (paper's x, eq. 3);
        any finite value.
    mode_chain1, mode_chain2 : int
        +1 or -1: the sign of Q3 (Q4).
    thigh_m, leg_m : float
        The subject's thigh and leg lengths (hip to knee, knee to heel).
    min_heel_y_m : float
        Lowest heel height the set-up allows (relative to the heel at rest).

    Raises
    ------
    FiveBarError
        A length that is zero, negative or not finite; a non-finite x or floor; a mode that
        is not +1 or -1.
    """

    l1_m: float
    l2_m: float
    l3_m: float
    l4_m: float
    l5_m: float
    x_m: float
    mode_chain1: int
    mode_chain2: int
    thigh_m: float = PAPER_THIGH_M
    leg_m: float = PAPER_LEG_M
    min_heel_y_m: float = DEFAULT_MIN_HEEL_Y_M

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise FiveBarError(f"{f.name} must be a number, not {value!r}", kind="geometry",
                                   key=f.name)
            if not math.isfinite(value):
                raise FiveBarError(f"{f.name} must be finite, not {value!r}", kind="geometry",
                                   key=f.name)
            if f.name in _LENGTHS and value <= 0:
                raise FiveBarError(f"{f.name} must be a length above 0 m, not {value!r}",
                                   kind="geometry", key=f.name)
        for name in ("mode_chain1", "mode_chain2"):
            if getattr(self, name) not in (1, -1):
                raise FiveBarError(f"{name} must be +1 or -1, not {getattr(self, name)!r}",
                                   kind="geometry", key=name)

    @property
    def l6_m(self) -> float:
        """Hip position on the base line: L6 = x + Lthigh + Lleg (eq. 3)."""
        return self.x_m + self.thigh_m + self.leg_m

    def with_subject(self, *, thigh_m: float | None = None, leg_m: float | None = None
                     ) -> Geometry:
        """The same device with another subject's thigh and/or leg length."""
        return replace(self, thigh_m=self.thigh_m if thigh_m is None else thigh_m,
                       leg_m=self.leg_m if leg_m is None else leg_m)


_TOML_KEYS = {
    "device": ("l1_m", "l2_m", "l3_m", "l4_m", "l5_m", "x_m", "mode_chain1", "mode_chain2"),
    "device_optional": ("min_heel_y_m",),
    "subject": ("thigh_m", "leg_m"),
}


def geometry_from_dict(data: dict) -> Geometry:
    """The geometry from a parsed TOML document (``[device]`` and optional ``[subject]``).

    ``[device]`` needs l1_m..l5_m, x_m, mode_chain1, mode_chain2 and may give min_heel_y_m;
    ``[subject]`` may give thigh_m and leg_m (default: the paper's 1.70 m subject). Unknown
    tables or keys are refused (a misspelt key must not fall back to a default silently).

    Raises
    ------
    FiveBarError
        Missing or unknown keys, values that are not numbers, bad lengths or modes.

    Examples
    --------
    >>> d = {"device": {"l1_m": 0.6119, "l2_m": 0.4679, "l3_m": 0.6119, "l4_m": 0.3419,
    ...      "l5_m": 1.125, "x_m": 0.45, "mode_chain1": 1, "mode_chain2": -1}}
    >>> geometry_from_dict(d).l6_m
    1.294
    >>> d["device"]["l4_m"] = 0.0
    >>> geometry_from_dict(d)
    Traceback (most recent call last):
    ...
    gonioflow.trajectories.fivebar.FiveBarError: l4_m must be a length above 0 m, not 0.0
    """
    # [dynamics] (link masses, friction, torque limits) is read by gonioflow.sim.fivebar_model
    unknown = sorted(set(data) - {"device", "subject", "dynamics"})
    if unknown:
        raise FiveBarError(f"unknown table(s) {', '.join(unknown)} (expected [device], "
                           "[subject])", kind="geometry", key=unknown[0])
    device = data.get("device")
    if not isinstance(device, dict):
        raise FiveBarError("no [device] table", kind="geometry", key="device")
    subject = data.get("subject", {})
    if not isinstance(subject, dict):
        raise FiveBarError("[subject] must be a table", kind="geometry", key="subject")
    allowed = {*_TOML_KEYS["device"], *_TOML_KEYS["device_optional"]}
    for table, keys, name in ((device, allowed, "device"),
                              (subject, set(_TOML_KEYS["subject"]), "subject")):
        extra = sorted(set(table) - keys)
        if extra:
            raise FiveBarError(f"unknown key(s) {', '.join(extra)} in [{name}]", kind="geometry",
                               key=extra[0])
    missing = [k for k in _TOML_KEYS["device"] if k not in device]
    if missing:
        raise FiveBarError(f"[device] lacks {', '.join(missing)}", kind="geometry",
                           key=missing[0])
    return Geometry(**device, **subject)


# --------------------------------------------------------------------------------------------
# Subject -> heel
# --------------------------------------------------------------------------------------------


def rho_from_anatomical(hip_flexion_deg, knee_flexion_deg, *, backrest_deg: float = 180.0):
    """The paper's rho1, rho2 (radians) from hip and knee flexion (degrees).

    ``rho1 = 180 - (hip_flexion - (180 - backrest))``, ``rho2 = knee_flexion``; see the
    module's docstring for why.

    Examples
    --------
    >>> [round(float(np.degrees(v)), 6) for v in rho_from_anatomical(64.0, 0.0)]
    [116.0, 0.0]
    >>> [round(float(np.degrees(v)), 6) for v in rho_from_anatomical(39.9, 57.7,
    ...                                                              backrest_deg=165.0)]
    [155.1, 57.7]
    """
    thigh_elevation = np.asarray(hip_flexion_deg, dtype=float) - (180.0 - backrest_deg)
    return (np.radians(180.0 - thigh_elevation),
            np.radians(np.asarray(knee_flexion_deg, dtype=float)))


def heel_position(rho1_rad, rho2_rad, geometry: Geometry):
    """Heel (Xe, Ye) in metres from rho1, rho2 (paper 001, eq. 6 with eq. 3).

    The leg lying straight puts the heel at (x, 0); raised 64 deg (rho1 = 116) it is 0.844 m
    from the hip at (L6, 0).

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> [round(float(v), 6) for v in heel_position(np.pi, 0.0, geo)]
    [0.45, 0.0]
    >>> xe, ye = heel_position(np.radians(116.0), 0.0, geo)
    >>> round(float(np.hypot(xe - geo.l6_m, ye)), 6)
    0.844
    """
    r1 = np.asarray(rho1_rad, dtype=float)
    r12 = r1 + np.asarray(rho2_rad, dtype=float)
    xe = geometry.thigh_m * np.cos(r1) + geometry.leg_m * np.cos(r12) + geometry.l6_m
    ye = geometry.thigh_m * np.sin(r1) + geometry.leg_m * np.sin(r12)
    return xe, ye


def heel_velocity(rho1_rad, rho2_rad, drho1_rad_s, drho2_rad_s, geometry: Geometry):
    """Heel velocity (m/s): the time derivative of eq. 6 for rho rates in rad/s.

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> [round(float(v), 6) for v in heel_velocity(np.pi, 0.0, -1.0, 0.0, geo)]  # lifting
    [0.0, 0.844]
    """
    r1 = np.asarray(rho1_rad, dtype=float)
    r12 = r1 + np.asarray(rho2_rad, dtype=float)
    w1 = np.asarray(drho1_rad_s, dtype=float)
    w12 = w1 + np.asarray(drho2_rad_s, dtype=float)
    vx = -geometry.thigh_m * np.sin(r1) * w1 - geometry.leg_m * np.sin(r12) * w12
    vy = geometry.thigh_m * np.cos(r1) * w1 + geometry.leg_m * np.cos(r12) * w12
    return vx, vy


# --------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------


def _wrap(angle):
    """Angle(s) in (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def _chain_ik(px, py, a, b, mode):
    """Two-link arm from the origin: (base angle, relative angle, cos of it) for the point."""
    c = (px * px + py * py - a * a - b * b) / (2.0 * a * b)
    rel = mode * np.arccos(np.clip(c, -1.0, 1.0))
    base = _wrap(np.arctan2(py, px) - np.arctan2(b * np.sin(rel), a + b * np.cos(rel)))
    return base, rel, c


def boundary_margins(xe, ye, geometry: Geometry) -> np.ndarray:
    """Distance (m) of the heel to each chain's workspace boundary, shape (n, 2).

    Negative outside the workspace (the distance by which it is out of reach).

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> boundary_margins(1.3, 0.0, geo).round(4).tolist()  # 1.3 m > L1 + L3 = 1.2238 m
    [[-0.0762, 0.049]]
    """
    g = geometry
    xe = np.atleast_1d(np.asarray(xe, dtype=float))
    ye = np.atleast_1d(np.asarray(ye, dtype=float))
    r1 = np.hypot(xe, ye)
    r2 = np.hypot(xe - g.l5_m, ye)
    m1 = np.minimum(g.l1_m + g.l3_m - r1, r1 - abs(g.l1_m - g.l3_m))
    m2 = np.minimum(g.l2_m + g.l4_m - r2, r2 - abs(g.l2_m - g.l4_m))
    return np.column_stack([m1, m2])


def inverse_kinematics(xe, ye, geometry: Geometry) -> np.ndarray:
    """Q1..Q4 (radians) for heel positions, in the geometry's modes.

    Q1, Q3 and Q4 are in (-pi, pi]; Q2 in [0, 2 pi), since L2 usually points back toward Q1
    (Q2 near 180 deg) and should not wrap there.

    Parameters
    ----------
    xe, ye : float or array_like
        Heel positions (m), device frame.
    geometry : Geometry
        The device, its modes included.

    Returns
    -------
    ndarray, shape (n, 4)

    Raises
    ------
    FiveBarError
        A non-finite position, or one out of reach of a chain (kind "unreachable"; ``index``
        is the first such sample).

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> np.degrees(inverse_kinematics(0.45, 0.0, geo)).round(2).tolist()
    [[-68.43, 208.01, 136.85, -68.01]]
    >>> inverse_kinematics([0.45, 1.3], [0.0, 0.0], geo)
    Traceback (most recent call last):
    ...
    gonioflow.trajectories.fivebar.FiveBarError: heel (1.3000, 0.0000) m is out of reach of \
chain 1: 1.3000 m from Q1's axis, beyond L1 + L3 = 1.2238 m
    """
    g = geometry
    xe = np.atleast_1d(np.asarray(xe, dtype=float))
    ye = np.atleast_1d(np.asarray(ye, dtype=float))
    bad = np.flatnonzero(~(np.isfinite(xe) & np.isfinite(ye)))
    if bad.size:
        raise FiveBarError("heel position is not finite", kind="input", index=int(bad[0]))
    margins = boundary_margins(xe, ye, g)
    out = np.flatnonzero((margins < 0).any(axis=1))
    if out.size:
        i = int(out[0])
        raise FiveBarError(_unreachable_text(xe[i], ye[i], margins[i], g), kind="unreachable",
                           index=i)
    q1, q3, _ = _chain_ik(xe, ye, g.l1_m, g.l3_m, g.mode_chain1)
    q2, q4, _ = _chain_ik(xe - g.l5_m, ye, g.l2_m, g.l4_m, g.mode_chain2)
    return np.column_stack([q1, np.mod(q2, 2.0 * np.pi), q3, q4])


def _unreachable_text(x, y, margin, g: Geometry) -> str:
    chain = 1 if margin[0] < 0 else 2
    a, b = (g.l1_m, g.l3_m) if chain == 1 else (g.l2_m, g.l4_m)
    base_x = 0.0 if chain == 1 else g.l5_m
    r = math.hypot(x - base_x, y)
    names = ("L1", "L3") if chain == 1 else ("L2", "L4")
    if r > a + b:
        limit = f"beyond {names[0]} + {names[1]} = {a + b:.4f} m"
    else:
        limit = f"inside |{names[0]} - {names[1]}| = {abs(a - b):.4f} m"
    return (f"heel ({x:.4f}, {y:.4f}) m is out of reach of chain {chain}: {r:.4f} m from "
            f"Q{chain}'s axis, {limit}")


def link_angles(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute directions (rad) of L3 and L4: theta3 = Q1 + Q3, theta4 = Q2 + Q4.

    Examples
    --------
    >>> [v.tolist() for v in link_angles(np.array([[0.1, 0.2, 0.3, 0.4]]))]
    [[0.4], [0.6000000000000001]]
    """
    q = np.atleast_2d(q)
    return q[:, 0] + q[:, 2], q[:, 1] + q[:, 3]


def assembly_branch(q: np.ndarray) -> np.ndarray:
    """Sign of sin(theta4 - theta3) per sample: which of the two heels FK gives (+1 or -1).

    Examples
    --------
    >>> assembly_branch(np.array([[0.0, 0.0, 1.0, 2.0], [0.0, 0.0, 2.0, 1.0]])).tolist()
    [1, -1]
    """
    t3, t4 = link_angles(q)
    return np.where(np.sin(t4 - t3) >= 0.0, 1, -1)


def parallel_margin(q: np.ndarray) -> np.ndarray:
    """Angle (rad, 0..pi/2) between the lines of L3 and L4: 0 at the parallel singularity.

    Examples
    --------
    >>> np.degrees(parallel_margin(np.radians([[0.0, 0.0, 10.0, 180.0],
    ...                                        [0.0, 0.0, 10.0, 100.0]]))).round(6).tolist()
    [10.0, 90.0]
    """
    t3, t4 = link_angles(q)
    d = np.mod(t4 - t3, np.pi)
    return np.minimum(d, np.pi - d)


def forward_kinematics(q1, q2, geometry: Geometry, *, branch) -> tuple:
    """Heel and passive joints from the actuated joints Q1, Q2 (radians).

    Parameters
    ----------
    q1, q2 : float or array_like
        Actuated joint angles (rad).
    geometry : Geometry
        The device.
    branch : int or array_like
        +1 or -1: the sign of sin(theta4 - theta3) (:func:`assembly_branch`), i.e. the heel on
        the left (+1) or right (-1) of the line from L1's tip to L2's tip.

    Returns
    -------
    tuple of ndarray
        (xe, ye, q3, q4); q3 and q4 in the geometry's modes only if the branch and the modes
        agree at that point (as they do for the branch of an IK solution).

    Raises
    ------
    FiveBarError
        The distal links cannot close the loop (tips too far apart or too close).

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> q = inverse_kinematics(0.5, 0.4, geo)
    >>> xe, ye, q3, q4 = forward_kinematics(q[:, 0], q[:, 1], geo, branch=assembly_branch(q))
    >>> round(float(xe[0]), 12), round(float(ye[0]), 12), bool(np.allclose(np.r_[q3, q4], q[0, 2:]))
    (0.5, 0.4, True)
    """
    g = geometry
    q1 = np.atleast_1d(np.asarray(q1, dtype=float))
    q2 = np.atleast_1d(np.asarray(q2, dtype=float))
    s = np.broadcast_to(np.asarray(branch, dtype=float), q1.shape)
    e1 = np.column_stack([g.l1_m * np.cos(q1), g.l1_m * np.sin(q1)])
    e2 = np.column_stack([g.l5_m + g.l2_m * np.cos(q2), g.l2_m * np.sin(q2)])
    d_vec = e2 - e1
    d = np.hypot(d_vec[:, 0], d_vec[:, 1])
    bad = np.flatnonzero(~((d <= g.l3_m + g.l4_m) & (d >= abs(g.l3_m - g.l4_m)) & (d > 0)))
    if bad.size:
        i = int(bad[0])
        raise FiveBarError(f"Q1 = {q1[i]:.4f}, Q2 = {q2[i]:.4f} rad: L3 and L4 cannot close "
                           f"the loop (their joints are {d[i]:.4f} m apart)", kind="unreachable",
                           index=i)
    along = (d * d + g.l3_m ** 2 - g.l4_m ** 2) / (2.0 * d)
    height = np.sqrt(np.maximum(g.l3_m ** 2 - along * along, 0.0))
    unit = d_vec / d[:, None]
    normal = np.column_stack([-unit[:, 1], unit[:, 0]])  # left of e1 -> e2
    heel = e1 + along[:, None] * unit + (s * height)[:, None] * normal
    theta3 = np.arctan2(heel[:, 1] - e1[:, 1], heel[:, 0] - e1[:, 0])
    theta4 = np.arctan2(heel[:, 1] - e2[:, 1], heel[:, 0] - e2[:, 0])
    return heel[:, 0], heel[:, 1], _wrap(theta3 - q1), _wrap(theta4 - q2)


def ik_jacobian(q: np.ndarray, geometry: Geometry) -> np.ndarray:
    """dQ/dXe, dQ/dYe at poses Q (n, 4): shape (n, 4, 2), rad/m.

    Rows: Q1, Q2 (actuated: the Jacobian from heel velocity to actuated joint velocities),
    Q3, Q4 (passive). With u(a) = (cos a, sin a), theta3 = Q1 + Q3, theta4 = Q2 + Q4::

        dQ1 = u(theta3) . v / (L1 sin Q3)        dQ2 = u(theta4) . v / (L2 sin Q4)
        dtheta3 = -u(Q1) . v / (L3 sin Q3)      dtheta4 = -u(Q2) . v / (L4 sin Q4)

    Infinite on a chain's workspace boundary (sin Q3 or sin Q4 = 0).

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> q = inverse_kinematics(0.5, 0.4, geo)
    >>> step = 1e-6 * np.array([1.0, 0.0])          # a 1 um step of the heel along x
    >>> moved = inverse_kinematics(0.5 + step[0], 0.4, geo)
    >>> bool(np.allclose((moved - q)[0], ik_jacobian(q, geo)[0] @ step, atol=1e-10))
    True
    """
    g = geometry
    q = np.atleast_2d(np.asarray(q, dtype=float))
    t3, t4 = link_angles(q)
    s3, s4 = np.sin(q[:, 2]), np.sin(q[:, 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        dq1 = np.column_stack([np.cos(t3), np.sin(t3)]) / (g.l1_m * s3)[:, None]
        dq2 = np.column_stack([np.cos(t4), np.sin(t4)]) / (g.l2_m * s4)[:, None]
        dt3 = -np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0])]) / (g.l3_m * s3)[:, None]
        dt4 = -np.column_stack([np.cos(q[:, 1]), np.sin(q[:, 1])]) / (g.l4_m * s4)[:, None]
    return np.stack([dq1, dq2, dt3 - dq1, dt4 - dq2], axis=1)


def condition_number(q: np.ndarray, geometry: Geometry) -> np.ndarray:
    """Condition number of the 2x2 actuated Jacobian dQ12/dXY per pose (inf at singularities).

    The same as that of its inverse, the heel velocity from Q1', Q2'.

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> condition_number(inverse_kinematics(0.5, 0.4, geo), geo).round(3).tolist()
    [5.617]
    """
    jac = ik_jacobian(q, geometry)[:, :2, :]
    out = np.full(jac.shape[0], np.inf)
    finite = np.isfinite(jac).all(axis=(1, 2))
    if finite.any():
        sv = np.linalg.svd(jac[finite], compute_uv=False)
        with np.errstate(divide="ignore"):
            out[finite] = sv[:, 0] / sv[:, 1]
    return out


# --------------------------------------------------------------------------------------------
# Trajectories
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FiveBarTrajectory:
    """A heel trajectory solved for the device, with its margins (arrays of length n)."""

    time_s: np.ndarray
    xe_m: np.ndarray
    ye_m: np.ndarray
    q_rad: np.ndarray  # (n, 4), continuous (unwrapped) along the trajectory
    dq_rad_s: np.ndarray  # (n, 4)
    boundary_margin_m: np.ndarray  # (n, 2)
    parallel_margin_rad: np.ndarray
    condition_number: np.ndarray
    branch: int

    def columns(self) -> dict[str, np.ndarray]:
        """The output columns (:data:`OUTPUT_COLUMNS`) by name."""
        q, dq, m = self.q_rad, self.dq_rad_s, self.boundary_margin_m
        values = (self.time_s, self.xe_m, self.ye_m, q[:, 0], q[:, 1], q[:, 2], q[:, 3],
                  dq[:, 0], dq[:, 1], m[:, 0], m[:, 1], self.parallel_margin_rad,
                  self.condition_number)
        return dict(zip(OUTPUT_COLUMNS, values, strict=True))


def _at(time_s: np.ndarray, i: int) -> float:
    return float(time_s[i])


def solve_trajectory(time_s, xe, ye, vx, vy, geometry: Geometry, *,
                     min_margin_m: float = DEFAULT_MIN_MARGIN_M,
                     min_parallel_deg: float = DEFAULT_MIN_PARALLEL_DEG) -> FiveBarTrajectory:
    """Joint angles, actuated rates and margins along a heel trajectory, or a refusal.

    Parameters
    ----------
    time_s : array_like
        Strictly increasing times (s).
    xe, ye : array_like
        Heel positions (m).
    vx, vy : array_like
        Heel velocities (m/s), e.g. from :func:`heel_velocity`.
    geometry : Geometry
        The device, its modes and its lowest heel height.
    min_margin_m : float
        Refuse a sample closer than this to either chain's workspace boundary.
    min_parallel_deg : float
        Refuse a sample whose L3 and L4 are closer than this to alignment.

    Raises
    ------
    FiveBarError
        Bad arrays (kind "input"); otherwise at the first offending sample (``index`` and
        ``time_s`` set), in this order of checks at that sample: heel below ``min_heel_y_m``
        ("below_floor"), out of reach ("unreachable"), too near a workspace boundary
        ("boundary"), too near the parallel singularity ("parallel"); then a trajectory that
        jumps across the parallel singularity between two samples ("branch").

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> t = np.linspace(0.0, 10.0, 201)
    >>> rho1 = np.radians(180.0 - 64.0 * t / 10.0)            # the paper's example motion
    >>> xe, ye = heel_position(rho1, 0.0, geo)
    >>> vx, vy = heel_velocity(rho1, 0.0, np.radians(-6.4), 0.0, geo)
    >>> traj = solve_trajectory(t, xe, ye, vx, vy, geo)
    >>> round(float(traj.boundary_margin_m.min()), 3), traj.branch
    (0.025, 1)
    >>> try:                                   # the subject placed 0.1 m closer to Q1
    ...     solve_trajectory(t, xe - 0.1, ye, vx, vy, geo)
    ... except FiveBarError as err:
    ...     print(err.kind, round(err.time_s, 3), err)
    boundary 7.6 heel 0.0097 m from the workspace boundary of chain 2 (a serial singularity), \
closer than 0.01 m
    """
    g = geometry
    arrays = [np.atleast_1d(np.asarray(a, dtype=float)) for a in (time_s, xe, ye, vx, vy)]
    t, xe, ye, vx, vy = arrays
    if len({a.shape for a in arrays}) != 1 or t.ndim != 1 or t.size < 1:
        raise FiveBarError("time, position and velocity arrays must be 1-D of one length",
                           kind="input")
    for name, a in zip(("time", "xe", "ye", "vx", "vy"), arrays, strict=True):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            i = int(bad[0])
            raise FiveBarError(f"{name} is not finite", kind="input", index=i,
                               time_s=_at(t, i) if np.isfinite(t[i]) else None)
    steps = np.flatnonzero(np.diff(t) <= 0)
    if steps.size:
        i = int(steps[0]) + 1
        raise FiveBarError("time does not strictly increase", kind="input", index=i,
                           time_s=_at(t, i))
    if not (math.isfinite(min_margin_m) and min_margin_m >= 0
            and math.isfinite(min_parallel_deg) and 0 <= min_parallel_deg < 90):
        raise FiveBarError("thresholds must be finite, min margin >= 0 m and min parallel "
                           "angle in 0..90 deg", kind="input")

    checked = check_paths(xe[None, :], ye[None, :], g, min_margin_m=min_margin_m,
                          min_parallel_deg=min_parallel_deg)
    refusal = checked.refusal(0, t)
    if refusal is not None:
        raise refusal
    q, margins, par, branch = (checked.q_rad[0], checked.margins_m[0], checked.parallel_rad[0],
                               checked.branch[0])
    q = np.column_stack([np.unwrap(q[:, 0]), np.unwrap(q[:, 1]), q[:, 2], q[:, 3]])
    jac = ik_jacobian(q, g)
    dq = np.einsum("nij,nj->ni", jac, np.column_stack([vx, vy]))
    return FiveBarTrajectory(time_s=t, xe_m=xe, ye_m=ye, q_rad=q, dq_rad_s=dq,
                             boundary_margin_m=margins, parallel_margin_rad=par,
                             condition_number=condition_number(q, g), branch=int(branch[0]))


#: The kinds of :func:`check_paths`' refusals at one sample, in the order they are tested.
SAMPLE_CHECKS = ("below_floor", "unreachable", "boundary", "parallel")


@dataclass(frozen=True)
class CheckedPaths:
    """:func:`check_paths`' result: per path (row), the joint angles, margins and first fault.

    ``q_rad`` (r, n, 4) NaN where out of reach; ``margins_m`` (r, n, 2) per chain;
    ``parallel_rad`` (r, n) NaN where out of reach; ``branch`` (r, n) the assembly branch
    (meaningful where reachable); ``kind`` (r,) the refusal's kind (``""``: served) and
    ``index`` (r,) its sample (-1: served).
    """

    xe_m: np.ndarray
    ye_m: np.ndarray
    geometry: Geometry
    min_margin_m: float
    min_parallel_deg: float
    q_rad: np.ndarray
    margins_m: np.ndarray
    parallel_rad: np.ndarray
    branch: np.ndarray
    kind: np.ndarray
    index: np.ndarray

    @property
    def served(self) -> np.ndarray:
        """Per path: no refusal."""
        return self.kind == ""

    def refusal(self, row: int, time_s: np.ndarray) -> FiveBarError | None:
        """The :class:`FiveBarError` :func:`solve_trajectory` raises for path ``row``, or None."""
        kind, i = str(self.kind[row]), int(self.index[row])
        if not kind:
            return None
        t = time_s
        if kind == "branch":
            return FiveBarError(f"the heel crosses the parallel singularity (L3 and L4 "
                                f"aligned) between t = {t[i - 1]:.3f} s and this sample",
                                kind="branch", index=i, time_s=_at(t, i))
        text = _refusal_text(kind, i, self.xe_m[row], self.ye_m[row], self.margins_m[row],
                             self.parallel_rad[row], self.geometry, self.min_margin_m,
                             self.min_parallel_deg)
        return FiveBarError(text, kind=kind, index=i, time_s=_at(t, i))


def check_paths(xe: np.ndarray, ye: np.ndarray, geometry: Geometry, *,
                min_margin_m: float = DEFAULT_MIN_MARGIN_M,
                min_parallel_deg: float = DEFAULT_MIN_PARALLEL_DEG) -> CheckedPaths:
    """The safety checks of :func:`solve_trajectory` on several heel paths at once.

    ``xe`` and ``ye`` are (r, n) float arrays: r paths of n samples each, taken as they are
    (finite; no checks here). Per path, the first offending sample, in this order of checks at
    that sample: the floor, reach, the workspace boundary, the parallel singularity
    (:data:`SAMPLE_CHECKS`); then a jump of the assembly branch (``"branch"``). The device's
    lengths, placement and modes matter here, not the subject's leg.

    Examples
    --------
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> xe, ye = heel_position(np.radians([180.0, 150.0, 116.0]), 0.0, geo)
    >>> checked = check_paths(np.stack([xe, xe - 0.1]), np.stack([ye, ye]), geo)
    >>> checked.kind.tolist(), checked.index.tolist()
    (['', 'unreachable'], [-1, 2])
    """
    g = geometry
    r, n = xe.shape
    margins = boundary_margins(xe.ravel(), ye.ravel(), g).reshape(r, n, 2)
    reachable = (margins >= 0).all(axis=2)
    q = np.full((r, n, 4), np.nan)
    if reachable.any():
        q[reachable] = inverse_kinematics(xe[reachable], ye[reachable], g)
    flat = q.reshape(-1, 4)
    par = np.where(reachable, parallel_margin(flat).reshape(r, n), np.nan)
    masks = np.stack([ye < g.min_heel_y_m, ~reachable,
                      reachable & (margins < min_margin_m).any(axis=2),
                      reachable & (par < math.radians(min_parallel_deg))])   # (4, r, n)
    first = np.where(masks.any(axis=2), masks.argmax(axis=2), n)            # (4, r)
    index = first.min(axis=0)
    kinds = np.array(SAMPLE_CHECKS, dtype=object)[first.argmin(axis=0)]     # ties: lower check
    branch = assembly_branch(flat).reshape(r, n)
    flips = branch[:, 1:] != branch[:, :1]
    jumped = (index == n) & flips.any(axis=1)
    kind = np.where(index < n, kinds, np.where(jumped, "branch", "")).astype(object)
    index = np.where(index < n, index, np.where(jumped, flips.argmax(axis=1) + 1, -1))
    return CheckedPaths(xe, ye, g, min_margin_m, min_parallel_deg, q, margins, par, branch,
                        kind, index)


def _refusal_text(kind, i, xe, ye, margins, par, g, min_margin_m, min_parallel_deg) -> str:
    if kind == "below_floor":
        return (f"heel {-ye[i]:.3f} m below its rest height, lower than the set-up allows "
                f"(min_heel_y_m = {g.min_heel_y_m:g} m): the device is set up for a leg lying "
                "on the bed; a sitting exercise with the leg hanging cannot be done on it")
    if kind == "unreachable":
        return _unreachable_text(xe[i], ye[i], margins[i], g)
    if kind == "boundary":
        chain = 1 if margins[i, 0] < min_margin_m else 2
        return (f"heel {margins[i, chain - 1]:.4f} m from the workspace boundary of chain "
                f"{chain} (a serial singularity), closer than {min_margin_m:g} m")
    return (f"L3 and L4 {math.degrees(par[i]):.2f} deg from alignment (parallel singularity), "
            f"closer than {min_parallel_deg:g} deg")
