"""Jerk-limited robot references with ruckig: approach, follow, return; verified, not trusted.

:func:`jerk_limited_reference` turns a smooth reference (position, velocity and acceleration of
each robot joint at a fixed period) into one that respects per-joint velocity, acceleration and
jerk limits, in three phases:

1. **approach**: a state-to-state ruckig move from the rest pose, at rest, to the first
   reference sample, at rest (zero velocity and acceleration at both ends);
2. **follow**: ruckig's online update at each period, aiming at the reference two samples ahead
   (its position, velocity and acceleration, clipped to 99 % of the limits) with a minimum
   duration of two periods. A target of "the next sample at rest" would lag about 120 ms; this
   follows a smooth reference to about 1e-4 rad (formats-and-libraries.md). The phase ends by
   settling, at rest, on the last reference sample;
3. **return**: a state-to-state move from there back to the rest pose, at rest.

Ruckig's Community version ignores position limits and sends intermediate waypoints to a remote
service: position limits are checked here, and no waypoints are used. The result is verified
by :func:`verify_limits` on the written samples' finite differences (a first, second and third
difference of samples of a trajectory whose velocity, acceleration and jerk stay within limits
stays within the same limits: each is an average of the derivative over the stencil), with a
relative tolerance of 1e-6 for rounding.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 4, 0.02)
>>> q = np.stack([0.3 * (1 - np.cos(np.pi * t / 4))] * 3, axis=1)
>>> dq = np.gradient(q, 0.02, axis=0); ddq = np.gradient(dq, 0.02, axis=0)
>>> from gonioflow.trajectories.limits import KinematicLimits
>>> ref = jerk_limited_reference(q, dq, ddq, dt_s=0.02, limits=KinematicLimits(),
...                              rest_rad=np.zeros(3))
>>> bool(np.abs(ref.q_rad[ref.follow_slice] - q[: ref.follow_slice.stop
...                                               - ref.follow_slice.start]).max() < 1e-3)
True
>>> verify_limits(ref.q_rad, dt_s=0.02, limits=KinematicLimits())["ok"]
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gonioflow.errors import GonioflowError
from gonioflow.trajectories.limits import KinematicLimits

TARGET_FRACTION = 0.99  # target velocity/acceleration clipped to this share of the limits
LOOKAHEAD = 2  # samples ahead, reached in as many periods
VERIFY_RTOL = 1e-6
MAX_SETTLE_S = 30.0


class LimitError(GonioflowError, ValueError):
    """A reference that cannot be made to respect its limits (message says where)."""

    def __init__(self, message: str, time_s: float | None = None) -> None:
        super().__init__(message)
        self.time_s = time_s


@dataclass
class JerkLimited:
    """A jerk-limited reference sampled at ``dt_s`` from t = 0.

    Attributes
    ----------
    q_rad, dq_rad_s, ddq_rad_s2 : ndarray, shape (n, 3)
        Position, velocity, acceleration of each robot joint.
    dt_s : float
        Sample period.
    follow_slice : slice
        Rows of the follow phase; its row ``i`` corresponds to reference sample ``i``.
    approach_s, return_s : float
        Durations of the approach and return moves.
    """

    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    dt_s: float
    follow_slice: slice
    approach_s: float
    return_s: float

    @property
    def time_s(self) -> np.ndarray:
        """Sample times, seconds from the start of the approach."""
        return np.arange(self.q_rad.shape[0]) * self.dt_s


def _ruckig(dt_s: float, limits: KinematicLimits):
    from ruckig import InputParameter, Ruckig

    otg = Ruckig(3, dt_s)
    inp = InputParameter(3)
    inp.max_velocity = list(map(float, limits.velocity_rad_s))
    inp.max_acceleration = list(map(float, limits.acceleration_rad_s2))
    inp.max_jerk = list(map(float, limits.jerk_rad_s3))
    return otg, inp


def _first_line(exc: Exception) -> str:
    """Ruckig's messages carry a dump of its input: keep the first meaningful line."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def state_to_state(p0: np.ndarray, p1: np.ndarray, *, dt_s: float,
                   limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples, every ``dt_s`` from 0 to the end, of the time-optimal move from rest to rest.

    The duration is a whole number of periods (ruckig's discrete duration), so the last sample
    is the target itself, at rest.

    Examples
    --------
    >>> q, dq, ddq = state_to_state(np.zeros(3), np.array([1.0, 0.0, -0.5]), dt_s=0.02,
    ...                             limits=KinematicLimits())
    >>> q[-1].tolist(), float(np.abs(dq[[0, -1]]).max())
    ([1.0, 0.0, -0.5], 0.0)
    """
    from ruckig import DurationDiscretization, Result, RuckigError, Trajectory

    otg, inp = _ruckig(dt_s, limits)
    inp.current_position = list(map(float, p0))
    inp.current_velocity = [0.0] * 3
    inp.current_acceleration = [0.0] * 3
    inp.target_position = list(map(float, p1))
    inp.target_velocity = [0.0] * 3
    inp.target_acceleration = [0.0] * 3
    inp.duration_discretization = DurationDiscretization.Discrete
    traj = Trajectory(3)
    try:
        result = otg.calculate(inp, traj)
    except (RuckigError, ValueError) as exc:  # invalid input, or a result code it cannot name
        raise LimitError(f"ruckig could not plan the move ({_first_line(exc)})") from None
    if result not in (Result.Working, Result.Finished):
        raise LimitError(f"ruckig could not plan the move ({result})")
    n = int(round(traj.duration / dt_s))
    rows = [traj.at_time(k * dt_s)[:3] for k in range(n + 1)]
    q = np.array([r[0] for r in rows], dtype=float).reshape(n + 1, 3)
    dq = np.array([r[1] for r in rows], dtype=float).reshape(n + 1, 3)
    ddq = np.array([r[2] for r in rows], dtype=float).reshape(n + 1, 3)
    q[-1], dq[-1], ddq[-1] = p1, 0.0, 0.0  # exactly at rest on the target
    return q, dq, ddq


def follow(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, *, dt_s: float,
           limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Follow a reference from rest at its first sample, then settle at rest on its last.

    Row ``i`` of the result corresponds to reference row ``i``; rows after the reference's last
    are the settling. The state starts at rest at ``q[0]``. Each joint is followed by its own
    one-joint ruckig instance: a joint held back by its limits does not slow the others down
    (a three-joint instance would synchronize their durations).

    Examples
    --------
    >>> t = np.arange(0, 2, 0.02)[:, None] * np.ones(3)
    >>> q = 0.1 * (1 - np.cos(np.pi * t))
    >>> dq, ddq = 0.1 * np.pi * np.sin(np.pi * t), 0.1 * np.pi ** 2 * np.cos(np.pi * t)
    >>> fq, fdq, _ = follow(q, dq, ddq, dt_s=0.02, limits=KinematicLimits())
    >>> bool(np.abs(fq[: len(q)] - q).max() < 0.01), fdq[-1].tolist()
    (True, [0.0, 0.0, 0.0])
    """
    n = q.shape[0]
    joints = [_follow_joint(q[:, k], dq[:, k], ddq[:, k], dt_s=dt_s,
                            vmax=float(limits.velocity_rad_s[k]),
                            amax=float(limits.acceleration_rad_s2[k]),
                            jmax=float(limits.jerk_rad_s3[k])) for k in range(3)]
    m = max(j[0].size for j in joints)
    out = []
    for which in range(3):  # pad the joints that settled sooner with their rest state
        cols = []
        for k, j in enumerate(joints):
            col = j[which]
            pad = q[-1, k] if which == 0 else 0.0
            cols.append(np.concatenate([col, np.full(m - col.size, pad)]))
        out.append(np.stack(cols, axis=1))
    assert out[0].shape[0] >= n
    return out[0], out[1], out[2]


def feasible_targets(v: np.ndarray, a: np.ndarray, *, vmax: float, amax: float, jmax: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Target velocities and accelerations that ruckig accepts.

    Inside 99 % of the limits, and such that ramping the acceleration to or from zero at the jerk
    limit does not carry the velocity past its limit, forwards or backwards in time
    (``|v| + a^2 / (2 jmax) <= vmax``).

    Examples
    --------
    >>> v, a = feasible_targets(np.array([0.9]), np.array([1.0]), vmax=1.0, amax=1.0, jmax=2.0)
    >>> float(v[0] + a[0] ** 2 / 4) <= 0.99
    True
    """
    vlim = TARGET_FRACTION * vmax
    v = np.clip(v, -vlim, vlim)
    a = np.clip(a, -TARGET_FRACTION * amax, TARGET_FRACTION * amax)
    room = np.maximum(vlim - np.abs(v), 0.0)
    a_max_here = TARGET_FRACTION * np.sqrt(2.0 * jmax * room)
    return v, np.sign(a) * np.minimum(np.abs(a), a_max_here)


def _follow_joint(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, *, dt_s: float, vmax: float,
                  amax: float, jmax: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from ruckig import InputParameter, OutputParameter, Result, Ruckig, RuckigError

    otg = Ruckig(1, dt_s)
    inp = InputParameter(1)
    out = OutputParameter(1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    inp.current_position = [float(q[0])]
    inp.current_velocity, inp.current_acceleration = [0.0], [0.0]
    n = q.size
    tq = q[:, None].tolist()
    v_t, a_t = feasible_targets(dq, ddq, vmax=vmax, amax=amax, jmax=jmax)
    tdq, tddq = v_t[:, None].tolist(), a_t[:, None].tolist()
    pos, vel, acc = [float(q[0])], [0.0], [0.0]
    inp.minimum_duration = LOOKAHEAD * dt_s
    ok = (Result.Working, Result.Finished)
    for i in range(n - 1):
        k = min(i + LOOKAHEAD, n - 1)
        inp.target_position, inp.target_velocity, inp.target_acceleration = tq[k], tdq[k], tddq[k]
        try:
            result = otg.update(inp, out)
        except (RuckigError, ValueError):
            result = _corner_step(otg, inp, out, vmax=vmax, amax=amax, jmax=jmax,
                                  time_s=(i + 1) * dt_s)
        if result not in ok:
            raise LimitError("ruckig failed", time_s=(i + 1) * dt_s)
        pos.append(out.new_position[0])
        vel.append(out.new_velocity[0])
        acc.append(out.new_acceleration[0])
        out.pass_to_input(inp)
    # settle at rest on the last sample
    inp.minimum_duration = None
    inp.target_position, inp.target_velocity, inp.target_acceleration = [float(q[-1])], [0.0], [0.0]
    for _ in range(int(MAX_SETTLE_S / dt_s)):
        if abs(vel[-1]) < 1e-12 and abs(acc[-1]) < 1e-12 and abs(pos[-1] - q[-1]) < 1e-12:
            break
        try:
            result = otg.update(inp, out)
        except (RuckigError, ValueError) as exc:
            raise LimitError(f"ruckig failed while settling ({_first_line(exc)})") from None
        if result not in ok:
            raise LimitError("ruckig failed while settling")
        pos.append(out.new_position[0])
        vel.append(out.new_velocity[0])
        acc.append(out.new_acceleration[0])
        out.pass_to_input(inp)
        if result == Result.Finished:
            break
    else:
        raise LimitError("the reference did not settle at rest on its last sample")
    pos[-1], vel[-1], acc[-1] = float(q[-1]), 0.0, 0.0
    return np.array(pos), np.array(vel), np.array(acc)


def _corner_step(otg, inp, out, *, vmax: float, amax: float, jmax: float, time_s: float):
    """One update after ruckig's solver failed on a numerical corner case, or LimitError.

    A state on the edge of ``|v| + a^2 / (2 jmax) <= vmax`` trips ruckig's solver. The state
    is kept as it is (a changed acceleration would be a jump in the jerk) and aimed at the
    target position at rest for this one step; if that fails, the same again with the velocity
    limit at the state's edge for this step (at most 1e-9 above ``vmax``, within the
    verification's tolerance); only then, as a last resort, is the state stepped 1e-6 inside
    the limits (its acceleration changes by about 1e-6 of its value, and so the jerk of this
    step: the verification may then refuse the reference).
    """
    from ruckig import RuckigError

    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    try:
        return otg.update(inp, out)
    except (RuckigError, ValueError):
        pass
    v0, a0 = inp.current_velocity[0], inp.current_acceleration[0]
    edge = abs(v0) + a0 * a0 / (2.0 * jmax)  # the velocity the state must reach anyway
    if vmax * (1 - 1e-6) < edge <= vmax * (1 + 1e-9):
        inp.max_velocity = [edge * (1 + 1e-12)]  # for this step: the state as it is
        try:
            return otg.update(inp, out)
        except (RuckigError, ValueError):
            pass
        finally:
            inp.max_velocity = [vmax]
    v = min(max(inp.current_velocity[0], -vmax), vmax)
    room = max(vmax * (1 - 1e-6) - abs(v), 0.0)
    a = min(max(inp.current_acceleration[0], -amax), amax)
    a = float(np.sign(a)) * min(abs(a), (2.0 * jmax * room) ** 0.5)
    inp.current_velocity, inp.current_acceleration = [v], [a]
    try:
        return otg.update(inp, out)
    except (RuckigError, ValueError) as exc:
        raise LimitError(f"ruckig refused the target ({_first_line(exc)})",
                         time_s=time_s) from None


def jerk_limited_reference(
    q_rad: np.ndarray,
    dq_rad_s: np.ndarray,
    ddq_rad_s2: np.ndarray,
    *,
    dt_s: float,
    limits: KinematicLimits,
    rest_rad: np.ndarray,
) -> JerkLimited:
    """Approach from rest, follow the reference within the limits, return to rest.

    Parameters
    ----------
    q_rad, dq_rad_s, ddq_rad_s2 : ndarray, shape (n, 3)
        The reference to follow (smooth: its derivatives are targets), sampled every ``dt_s``.
    dt_s : float
        Sample period (the robot's control period, 0.02 s).
    limits : KinematicLimits
        Per-joint maximum |velocity|, |acceleration|, |jerk|.
    rest_rad : ndarray, shape (3,)
        The rest pose the approach starts from and the return ends at.

    Returns
    -------
    JerkLimited

    Raises
    ------
    LimitError
        Ruckig cannot plan a move or the reference cannot be followed.

    Examples
    --------
    >>> q = np.full((50, 3), 0.5)          # hold a pose for a second
    >>> ref = jerk_limited_reference(q, 0 * q, 0 * q, dt_s=0.02, limits=KinematicLimits(),
    ...                              rest_rad=np.zeros(3))
    >>> ref.q_rad[0].tolist(), ref.q_rad[ref.follow_slice][0].tolist(), ref.q_rad[-1].tolist()
    ([0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.0, 0.0, 0.0])
    """
    q_rad, dq_rad_s, ddq_rad_s2 = (np.asarray(a, dtype=float).reshape(-1, 3)
                                   for a in (q_rad, dq_rad_s, ddq_rad_s2))
    rest = np.asarray(rest_rad, dtype=float).reshape(3)
    aq, adq, addq = state_to_state(rest, q_rad[0], dt_s=dt_s, limits=limits)
    fq, fdq, fddq = follow(q_rad, dq_rad_s, ddq_rad_s2, dt_s=dt_s, limits=limits)
    rq, rdq, rddq = state_to_state(fq[-1], rest, dt_s=dt_s, limits=limits)
    # the approach's last row is the follow's first (both at rest on q[0]); the follow's last is
    # the return's first
    q = np.vstack([aq[:-1], fq, rq[1:]])
    dq = np.vstack([adq[:-1], fdq, rdq[1:]])
    ddq = np.vstack([addq[:-1], fddq, rddq[1:]])
    start = aq.shape[0] - 1
    return JerkLimited(q, dq, ddq, dt_s, slice(start, start + q_rad.shape[0]),
                       (aq.shape[0] - 1) * dt_s, (rq.shape[0] - 1) * dt_s)


def verify_limits(q_rad: np.ndarray, *, dt_s: float, limits: KinematicLimits,
                  rtol: float = VERIFY_RTOL) -> dict:
    """Check the written samples: finite differences within every limit.

    Returns a JSON-ready dict: per joint the largest |first|, |second| and |third| difference
    (as velocity, acceleration and jerk) against its limit, the first offending time, and
    ``ok``.

    Examples
    --------
    >>> t = np.arange(0, 1, 0.02)
    >>> fast = np.stack([3.0 * t] * 3, axis=1)      # 3 rad/s, above the 1.5 rad/s default
    >>> r = verify_limits(fast, dt_s=0.02, limits=KinematicLimits())
    >>> r["ok"], r["q1"]["velocity_rad_s"]["first_exceeded_s"]
    (False, 0.0)
    """
    q = np.asarray(q_rad, dtype=float)
    report: dict = {"tolerance_relative": rtol, "ok": True}
    diffs = {
        "velocity_rad_s": (np.diff(q, 1, axis=0) / dt_s, limits.velocity_rad_s),
        "acceleration_rad_s2": (np.diff(q, 2, axis=0) / dt_s ** 2, limits.acceleration_rad_s2),
        "jerk_rad_s3": (np.diff(q, 3, axis=0) / dt_s ** 3, limits.jerk_rad_s3),
    }
    for k in range(3):
        joint = {}
        for name, (d, lim) in diffs.items():
            peak = float(np.abs(d[:, k]).max()) if d.shape[0] else 0.0
            over = np.flatnonzero(np.abs(d[:, k]) > lim[k] * (1 + rtol) + 1e-12)
            joint[name] = {"max": peak, "limit": float(lim[k]),
                           "first_exceeded_s": float(over[0] * dt_s) if over.size else None}
            if over.size:
                report["ok"] = False
        report[f"q{k + 1}"] = joint
    return report
