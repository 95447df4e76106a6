"""Scores of a replay: tracking, lag, torque against saturation, range of motion, timing.

Errors are ``e = q_ref - q`` in degrees, per joint, at the controller's ticks ``t_0..t_K``
(``T = t_K - t_0``); integrals by the trapezoid rule over the ticks:

- ``ise_deg2_s``: ``integral of e^2 dt``, deg^2 s;
- ``normalized_ise_deg2``: ``(1/T) integral of e^2 dt``, deg^2
  (:func:`gonioflow.sim.validation.normalized_ise_deg2`, as the paper's Table 5);
- ``iae_deg_s``: ``integral of |e| dt``, deg s;
- ``rms_error_deg``: ``sqrt(mean of e_k^2)`` over the ticks, deg;
- ``max_abs_error_deg``: ``max |e_k|``, deg;
- ``lag_s``: how far the actual angle trails the desired one, by cross-correlation
  (:func:`lag_s`), s; ``None`` when the desired angle moves less than
  :data:`MIN_LAG_MOTION_DEG` peak to peak (nothing to correlate).

See ``docs/replay.md`` for every key of :func:`scores`.

Examples
--------
>>> import numpy as np
>>> t = np.arange(5.0)
>>> e = np.array([0.0, 1.0, 0.0, -1.0, 0.0])
>>> ise_deg2_s(t, e), iae_deg_s(t, e), max_abs_error_deg(e)
(2.0, 2.0, 1.0)
"""

from __future__ import annotations

import math

import numpy as np

from gonioflow.joints import JOINTS
from gonioflow.replay.loop import ReplayResult

SCHEMA = "gonioflow.replay.scores"
SCHEMA_VERSION = 1
MIN_LAG_MOTION_DEG = 0.5
MAX_LAG_S = 1.0


def _check_ticks(t: np.ndarray, y: np.ndarray) -> None:
    if t.ndim != 1 or t.size < 2 or y.shape != t.shape or not np.all(np.diff(t) > 0):
        raise ValueError("need >= 2 increasing times and one value per time")


def _trapezoid(t, y) -> float:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    _check_ticks(t, y)
    return float(np.trapezoid(y, t))


def ise_deg2_s(time_s, error_deg) -> float:
    """Integral of the squared error, trapezoid rule, deg^2 s.

    Examples
    --------
    >>> ise_deg2_s([0.0, 0.5, 1.0], [2.0, 2.0, 2.0])
    4.0
    """
    return _trapezoid(time_s, np.square(error_deg))


def iae_deg_s(time_s, error_deg) -> float:
    """Integral of the absolute error, trapezoid rule, deg s.

    Examples
    --------
    >>> iae_deg_s([0.0, 1.0, 2.0], [-1.0, 1.0, -1.0])
    2.0
    """
    return _trapezoid(time_s, np.abs(error_deg))


def rms_error_deg(error_deg) -> float:
    """Root mean square of the error samples, deg.

    Examples
    --------
    >>> rms_error_deg([3.0, -4.0])
    3.5355339059327378
    """
    e = np.asarray(error_deg, dtype=float)
    return float(np.sqrt(np.mean(e ** 2)))


def max_abs_error_deg(error_deg) -> float:
    """The largest absolute error, deg.

    Examples
    --------
    >>> max_abs_error_deg([0.5, -2.0, 1.0])
    2.0
    """
    return float(np.max(np.abs(np.asarray(error_deg, dtype=float))))


def lag_s(desired, actual, dt_s: float, *, max_lag_s: float = MAX_LAG_S) -> float | None:
    """How long ``actual`` trails ``desired`` (> 0: behind), by cross-correlation, s.

    The correlation coefficient of the two series over their overlap is computed at
    whole-sample shifts up to ``max_lag_s`` either way; the peak is refined to a fraction of
    a sample by a parabola through it and its neighbours. ``None`` when ``desired`` moves less than
    :data:`MIN_LAG_MOTION_DEG` (taken as degrees) peak to peak, or the series are too short.
    One series of :func:`lags_s` (which says how it is computed).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 8, 0.02)
    >>> round(lag_s(np.sin(t) * 30, np.sin(t - 0.1) * 30, 0.02), 3)
    0.1
    >>> lag_s(np.zeros(50), np.zeros(50), 0.02) is None
    True
    """
    x = np.asarray(actual, dtype=float)
    if x.ndim != 1:
        raise ValueError("desired and actual must be two series of the same length")
    return lags_s(desired, x[None, :], dt_s, max_lag_s=max_lag_s)[0]


def lags_s(desired, actual, dt_s: float, *, max_lag_s: float = MAX_LAG_S) -> list[float | None]:
    """:func:`lag_s` of each row of ``actual`` against one ``desired`` series, at once, s.

    The correlation coefficient at shift ``k`` (``actual[m]`` against ``desired[m - k]`` over
    their overlap of ``L = n - |k|`` samples) is
    ``(Sxy - Sx Sy / L) / sqrt((Sxx - Sx^2 / L) (Syy - Sy^2 / L))`` with the overlap's sums,
    each series first centred on its own mean (which leaves the coefficient unchanged and keeps
    the sums small): the cross sums ``Sxy`` of every shift are one :func:`numpy.correlate` of
    the row with ``desired`` padded by zeros (one per row, so that a row's lag does not depend
    on the other rows), the others the whole series' sums less the few samples a shift leaves
    out. It equals the coefficient of the two centred windows to rounding
    (the tests compare it with that loop). A window that does not move (its spread at rounding
    level, 1e-10 of the whole series' sum of squares or less) has no coefficient there.

    Parameters
    ----------
    desired : array-like (n,)
        The desired series (deg).
    actual : array-like (cases, n)
        One actual series per row (deg).
    dt_s : float
        The sampling period, s.
    max_lag_s : float
        The largest shift either way, s (at most ``n - 3`` samples, at least one).

    Returns
    -------
    list of float or None
        The lag of each row, or None (``desired`` moves less than :data:`MIN_LAG_MOTION_DEG`,
        ``n < 3``, or no shift has a coefficient).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 8, 0.02)
    >>> rows = np.array([np.sin(t - 0.1), np.sin(t + 0.04), np.full(t.size, 3.0)]) * 30
    >>> [None if v is None else round(v, 3) for v in lags_s(np.sin(t) * 30, rows, 0.02)]
    [0.1, -0.04, None]
    """
    y = np.asarray(desired, dtype=float)
    x = np.asarray(actual, dtype=float)
    if y.ndim != 1 or x.ndim != 2 or x.shape[1] != y.size:
        raise ValueError("desired and actual must be two series of the same length")
    cases, n = x.shape
    if n < 3 or np.ptp(y) < MIN_LAG_MOTION_DEG:
        return [None] * cases
    if cases == 0:
        return []
    max_k = max(1, min(int(round(max_lag_s / dt_s)), n - 3))
    y = y - y.mean()
    x = x - x.mean(axis=1, keepdims=True)
    # the cross sums, y[m - k] zero outside the series: one correlation per row, so that a row's
    # numbers do not depend on the other rows (column i: shift k = i - max_k)
    padded = np.concatenate((np.zeros(max_k), y, np.zeros(max_k)))
    sxy = np.stack([np.correlate(padded, row, mode="valid")[::-1] for row in x])
    lags = np.arange(-max_k, max_k + 1)

    def left_out(v):  # the sums of v and v^2 without its first / last k samples, k = 0..max_k
        out = []
        for w in (v, v * v):
            whole = w.sum(axis=-1, keepdims=True)
            zero = np.zeros((*w.shape[:-1], 1))
            head = np.concatenate((zero, np.cumsum(w[..., :max_k], axis=-1)), axis=-1)
            tail = np.concatenate((zero, np.cumsum(w[..., :-max_k - 1:-1], axis=-1)), axis=-1)
            out.append((whole - head, whole - tail, whole))
        return out

    (x_head, x_tail, _), (xx_head, xx_tail, xx_all) = left_out(x)
    (y_head, y_tail, _), (yy_head, yy_tail, yy_all) = left_out(y)
    pos, neg = slice(0, max_k + 1), slice(max_k, 0, -1)  # k = 0..max_k and k = -max_k..-1
    # k >= 0: x[k:] against y[:n-k]; k < 0: x[:n+k] against y[-k:]
    sx = np.concatenate((x_tail[:, neg], x_head[:, pos]), axis=1)
    sxx = np.concatenate((xx_tail[:, neg], xx_head[:, pos]), axis=1)
    sy = np.concatenate((y_head[neg], y_tail[pos]))
    syy = np.concatenate((yy_head[neg], yy_tail[pos]))
    length = (n - np.abs(lags)).astype(float)
    vx = sxx - sx * sx / length
    vy = syy - sy * sy / length
    moving = (vx > 1e-10 * xx_all) & (vy > 1e-10 * yy_all)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(moving, (sxy - sx * sy / length) / np.sqrt(vx * vy), -np.inf)
    return [_peak_s(row, lags, dt_s) for row in c]


def _peak_s(c: np.ndarray, lags: np.ndarray, dt_s: float) -> float | None:
    """The shift of the largest coefficient, refined by a parabola, s (None: no coefficient)."""
    i = int(np.argmax(c))
    if not math.isfinite(c[i]):
        return None
    shift = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den < 0:
            shift = 0.5 * (c[i - 1] - c[i + 1]) / den
    return float((lags[i] + shift) * dt_s)


def timing(compute_s, ts_s: float) -> dict:
    """Controller compute time per tick: mean, SD, p50, p99, max (s) and deadline misses.

    A deadline miss is a tick whose compute time exceeds ``ts_s``. The SD is the sample
    standard deviation (``ddof = 1``; 0 for one tick); percentiles interpolate linearly.

    Examples
    --------
    >>> t = timing([1e-6, 2e-6, 3e-6, 0.03], 0.02)
    >>> t["deadline_misses"], t["max_s"], round(t["p50_s"], 12)
    (1, 0.03, 2.5e-06)
    """
    c = np.asarray(compute_s, dtype=float)
    if c.size == 0:
        raise ValueError("no ticks")
    return {"ticks": int(c.size), "mean_s": float(c.mean()),
            "sd_s": float(c.std(ddof=1)) if c.size > 1 else 0.0,
            "p50_s": float(np.percentile(c, 50)), "p99_s": float(np.percentile(c, 99)),
            "max_s": float(c.max()), "deadline_s": float(ts_s),
            "deadline_misses": int(np.count_nonzero(c > ts_s))}


def joint_scores(time_s, q_d_deg, q_deg, tau_nm, saturated, *, dt_s: float,
                 torque_limit_nm: float, rom_deg=None) -> dict:
    """The scores of one joint (keys as in ``docs/replay.md``).

    Parameters
    ----------
    time_s : array-like (K,)
        Tick times, s.
    q_d_deg, q_deg : array-like (K,)
        Desired and actual angle, deg (robot joint angle).
    tau_nm : array-like (K,)
        Torque at each tick, N m.
    saturated : array-like (K,) of bool
        Whether the motor was clipped at each tick.
    dt_s : float
        The tick period (for the lag), s.
    torque_limit_nm : float
        The motor's saturation, N m (``inf`` for none: percentages are then ``None``).
    rom_deg : (min, max), optional
        The joint's range of motion, deg.

    Examples
    --------
    >>> s = joint_scores([0.0, 1.0], [0.0, 0.0], [1.0, 1.0], [50.0, -100.0], [False, True],
    ...                  dt_s=1.0, torque_limit_nm=100.0, rom_deg=(-10.0, 10.0))
    >>> s["ise_deg2_s"], s["torque_min_pct_of_limit"], s["saturated_ticks"]
    (1.0, -100.0, 1)
    >>> s["angle_max_deg"], s["rom_max_deg"], s["rom_headroom_max_deg"]
    (1.0, 10.0, 9.0)
    """
    rows = [np.asarray(v)[None] for v in (q_deg, tau_nm, saturated)]
    return joint_scores_many(time_s, q_d_deg, *rows, dt_s=dt_s,
                             torque_limits_nm=[torque_limit_nm], rom_deg=rom_deg)[0]


def joint_scores_many(time_s, q_d_deg, q_deg, tau_nm, saturated, *, dt_s: float,
                      torque_limits_nm, rom_deg=None) -> list[dict]:
    """:func:`joint_scores` of one joint for many cases over the same ticks and desired angle.

    Each case is a row of ``q_deg``, ``tau_nm`` and ``saturated`` (shape ``(cases, K)``), with
    its own motor limit; the scores are computed for all rows at once (the lags by
    :func:`lags_s`), each row's as :func:`joint_scores` gives it alone.

    Examples
    --------
    >>> s = joint_scores_many([0.0, 1.0], [0.0, 0.0], [[1.0, 1.0], [0.0, 2.0]],
    ...                       [[50.0, -100.0], [0.0, 20.0]], [[False, True], [False, False]],
    ...                       dt_s=1.0, torque_limits_nm=[100.0, 40.0])
    >>> [(r["ise_deg2_s"], r["torque_max_pct_of_limit"], r["saturated_ticks"]) for r in s]
    [(1.0, 50.0, 1), (2.0, 50.0, 0)]
    """
    t = np.asarray(time_s, dtype=float)
    qd = np.asarray(q_d_deg, dtype=float)
    q = np.asarray(q_deg, dtype=float)
    tau = np.asarray(tau_nm, dtype=float)
    sat = np.asarray(saturated)
    _check_ticks(t, qd)
    cases = q.shape[0] if q.ndim == 2 else -1
    if q.shape != (cases, t.size) or tau.shape != q.shape or sat.shape != q.shape:
        raise ValueError("need one row of angles, torques and saturation flags per case, one "
                         "value per time")
    limits = np.broadcast_to(np.asarray(torque_limits_nm, dtype=float), (cases,)).tolist()
    e = qd - q
    square = np.square(e)
    ise = np.trapezoid(square, t, axis=1)
    columns = {
        "ise_deg2_s": ise.tolist(),
        "normalized_ise_deg2": (ise / (t[-1] - t[0])).tolist(),
        "iae_deg_s": np.trapezoid(np.abs(e), t, axis=1).tolist(),
        "rms_error_deg": np.sqrt(np.mean(square, axis=1)).tolist(),
        "max_abs_error_deg": np.max(np.abs(e), axis=1).tolist(),
        "lag_s": lags_s(qd, q, dt_s),
        "torque_max_nm": tau.max(axis=1).tolist(), "torque_min_nm": tau.min(axis=1).tolist(),
        "saturated_ticks": np.count_nonzero(sat, axis=1).tolist(),
        "angle_min_deg": q.min(axis=1).tolist(), "angle_max_deg": q.max(axis=1).tolist(),
    }
    lo = hi = None
    if rom_deg is not None:
        lo, hi = float(rom_deg[0]), float(rom_deg[1])
    out = []
    for i, lim in enumerate(limits):
        row = {k: v[i] for k, v in columns.items()}
        finite = math.isfinite(lim)
        out.append(row | {  # in docs/replay.md's order
            "torque_limit_nm": lim if finite else None,
            "torque_max_pct_of_limit": 100.0 * row["torque_max_nm"] / lim if finite else None,
            "torque_min_pct_of_limit": 100.0 * row["torque_min_nm"] / lim if finite else None,
            "saturated_ticks": row["saturated_ticks"],
            "angle_min_deg": row["angle_min_deg"], "angle_max_deg": row["angle_max_deg"],
            "rom_min_deg": lo, "rom_max_deg": hi,
            "rom_headroom_min_deg": None if lo is None else row["angle_min_deg"] - lo,
            "rom_headroom_max_deg": None if hi is None else hi - row["angle_max_deg"]})
    return out


def scores(result: ReplayResult, *, position_limits_rad=None) -> dict:
    """All the scores of a replay, JSON-ready, with stable keys (see ``docs/replay.md``).

    Parameters
    ----------
    result : ReplayResult
        The replay (complete or stopped: the scores cover the ticks replayed).
    position_limits_rad : three (min, max) pairs, optional
        The range of motion per robot joint, rad, for the ``rom_*`` keys.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> from gonioflow.replay.loop import replay
    >>> from gonioflow.replay.plant import SimPlant
    >>> m = NukawaModel.table1()
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (51, 1))
    >>> r = replay(np.arange(51) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
    ...            controller=ComputedTorqueController(m))
    >>> s = scores(r)
    >>> s["completed"], s["duration_s"], s["joints"]["hip"]["max_abs_error_deg"] < 1e-7
    (True, 1.0, True)
    >>> "realtime" in s                     # only for a replay run with realtime=True
    False
    """
    t = result.time_s
    if t.size < 2:
        raise ValueError("scores need at least two ticks (the replay stopped at its first)")
    joints = joints_scores_many([result], position_limits_rad=position_limits_rad)[0]
    return {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
        "completed": result.completed,
        "stop": None if result.stop is None else result.stop.to_dict(),
        "ts_s": result.ts_s, "ticks": result.n_ticks,
        "reference_ticks": result.reference_ticks,
        "duration_s": float(t[-1] - t[0]),
        "joints": joints,
        "saturated_ticks_any_motor": int(np.count_nonzero(result.saturated.any(axis=1))),
        "controller_time": timing(result.compute_s, result.ts_s),
    } | ({} if result.realtime is None else {"realtime": result.realtime.summary()})


def joints_scores_many(results, *, position_limits_rad=None) -> list[dict]:
    """The ``joints`` of :func:`scores` for replays of one reference over the same ticks, at once.

    Parameters
    ----------
    results : sequence of ReplayResult
        Replays with the same tick times and desired angles (as the cases of one batch that
        replayed equally many ticks), at least two ticks each.
    position_limits_rad : three (min, max) pairs, optional
        The range of motion per robot joint, rad, for the ``rom_*`` keys.

    Returns
    -------
    list of dict
        Per replay, ``{joint: joint_scores(...)}`` as :func:`scores` gives them.

    Examples
    --------
    Two replays that trail a still reference by 1 and 2 degrees at the knee:

    >>> import numpy as np
    >>> t, held = np.arange(5) * 0.02, np.zeros((5, 3))
    >>> runs = [ReplayResult(t, held, held, held + np.radians([0.0, d, 0.0]), held, held,
    ...                      held > 0, np.zeros(5), 0.02, np.full(3, 100.0), 5, None)
    ...         for d in (1.0, 2.0)]
    >>> [round(j["knee"]["ise_deg2_s"], 9) for j in joints_scores_many(runs)]
    [0.08, 0.32]
    """
    results = list(results)
    if not results:
        return []
    first = results[0]
    t, q_ref = first.time_s, first.q_ref
    if t.size < 2:
        raise ValueError("scores need at least two ticks (the replay stopped at its first)")
    for r in results[1:]:
        if (r.time_s.shape != t.shape or r.ts_s != first.ts_s or not np.array_equal(r.time_s, t)
                or not np.array_equal(r.q_ref, q_ref)):
            raise ValueError("joints_scores_many needs replays of one reference over the same "
                             "ticks")
    qd = np.degrees(q_ref)
    q = np.degrees(np.stack([r.q for r in results]))
    tau = np.stack([r.tau for r in results])
    sat = np.stack([r.saturated for r in results])
    limits = np.stack([np.asarray(r.torque_limits_nm, dtype=float) for r in results])
    out: list[dict] = [{} for _ in results]
    for j, name in enumerate(JOINTS):
        rom = None
        if position_limits_rad is not None:
            lo, hi = position_limits_rad[j]
            rom = (math.degrees(lo), math.degrees(hi))
        column = joint_scores_many(t, qd[:, j], np.ascontiguousarray(q[:, :, j]),
                                   np.ascontiguousarray(tau[:, :, j]),
                                   np.ascontiguousarray(sat[:, :, j]), dt_s=first.ts_s,
                                   torque_limits_nm=limits[:, j], rom_deg=rom)
        for d, js in zip(out, column, strict=True):
            d[name] = js
    return out
