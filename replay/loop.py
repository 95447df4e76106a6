"""The replay loop: the computed-torque controller at ``Ts`` against a plant, tick by tick.

At tick ``k`` (time ``t_k = time_s[k]``) the controller reads the plant's state
``(q_k, dq_k)``; the supervisor checks the state (range of motion, tracking error); the
controller computes its torque from the reference's ``q_d, dq_d, ddq_d`` at ``t_k`` (its own
compute time measured with ``time.perf_counter``); the supervisor checks saturation; the torque
is held over ``[t_k, t_k + Ts)`` while the plant advances. Every reference sample is a tick,
the last one included (its torque is computed and recorded, the plant is not advanced past the
end). The plant starts at the reference's first sample, at rest.

When the supervisor stops the replay at tick ``k``, row ``k`` (the state that tripped it and
the torque the controller asked for) is the last one, and the plant is not advanced further:
the result holds ticks ``0..k`` and :attr:`ReplayResult.stop` says why.

As fast as possible by default: nothing waits for the wall clock. With ``realtime=True``
the ticks are paced to the wall clock at ``Ts``, and a tick whose torque is not ready by its
deadline gets a safe action instead (see :mod:`gonioflow.replay.realtime`).

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim import ComputedTorqueController, NukawaModel
>>> from gonioflow.replay.plant import SimPlant
>>> m = NukawaModel.table1()
>>> t = np.arange(51) * 0.02
>>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (51, 1))
>>> res = replay(t, q, 0 * q, 0 * q, plant=SimPlant(m), controller=ComputedTorqueController(m))
>>> res.completed, res.n_ticks, float(np.abs(res.error_rad).max()) < 1e-9
(True, 51, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gonioflow.replay import realtime as _rt
from gonioflow.replay.plant import Plant
from gonioflow.replay.realtime import RealtimeLog
from gonioflow.replay.supervisor import SafetyStop, Supervisor
from gonioflow.sim.controller import ComputedTorqueController

TS_TOLERANCE = 1e-6  # relative: a reference step may differ from Ts by this (CSV rounding)


class ReplayError(ValueError):
    """A reference that cannot be replayed (shapes, non-finite values, its period)."""


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What a replay gave, one row per controller tick.

    Attributes
    ----------
    time_s : ndarray (K,)
        Reference times of the ticks replayed, s (all of them unless stopped).
    q_d, dq_d : ndarray (K, 3)
        Desired angles (rad) and velocities (rad/s).
    q, dq : ndarray (K, 3)
        The plant's angles and velocities at the ticks.
    tau : ndarray (K, 3)
        Torque computed at each tick (after saturation), N m; held until the next tick.
    saturated : ndarray (K, 3) of bool
        Which motors the controller clipped at each tick.
    compute_s : ndarray (K,)
        The controller's compute time at each tick, s.
    ts_s : float
        Controller period, s.
    torque_limits_nm : ndarray (3,)
        The controller's motor limits, N m.
    reference_ticks : int
        How many ticks the whole reference has.
    stop : SafetyStop or None
        Why the supervisor stopped the replay, or None if it ran to the end.
    realtime : RealtimeLog or None
        Lateness, deadline misses and safe actions of a real-time replay; None when it ran
        as fast as possible.
    """

    time_s: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    saturated: np.ndarray
    compute_s: np.ndarray
    ts_s: float
    torque_limits_nm: np.ndarray
    reference_ticks: int
    stop: SafetyStop | None
    realtime: RealtimeLog | None = None

    @property
    def completed(self) -> bool:
        """Whether every tick of the reference was replayed (no safety stop)."""
        return self.stop is None

    @property
    def n_ticks(self) -> int:
        """Ticks replayed."""
        return int(self.time_s.size)

    @property
    def error_rad(self) -> np.ndarray:
        """Tracking error ``q_d - q``, rad, shape ``(K, 3)``."""
        return self.q_d - self.q


def replay(time_s, q_d, dq_d, ddq_d, *, plant: Plant, controller: ComputedTorqueController,
           supervisor: Supervisor | None = None, realtime: bool = False) -> ReplayResult:
    """Replay a reference through the controller against the plant.

    Parameters
    ----------
    time_s : array-like (N,)
        The reference's sample times, s, evenly spaced at the controller's ``Ts``.
    q_d, dq_d, ddq_d : array-like (N, 3)
        Desired angles (rad), velocities (rad/s) and accelerations (rad/s^2).
    plant : Plant
        Anything with ``reset(q0, dq0)`` and ``advance(tau, dt_s)`` (see
        :mod:`gonioflow.replay.plant`); it starts at ``q_d[0]``, at rest.
    controller : ComputedTorqueController
        The controller (its model, gains, limits and period ``Ts``).
    supervisor : Supervisor, optional
        The safety supervisor; default one with no range-of-motion limits and the default
        path tolerance and saturation time. It must be fresh (not stopped).
    realtime : bool
        False (default): as fast as possible. True: pace the ticks to the wall clock at
        ``Ts``, measure lateness and deadline misses and apply the safe action on a miss
        (:mod:`gonioflow.replay.realtime`); :attr:`ReplayResult.realtime` holds the log.

    Returns
    -------
    ReplayResult

    Raises
    ------
    ReplayError
        Shapes that do not match, non-finite values, fewer than two samples, or a step that is
        not the controller's ``Ts`` (relative tolerance 1e-6).

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> from gonioflow.replay.plant import SimPlant
    >>> m = NukawaModel.table1()
    >>> t = np.arange(101) * 0.02
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (101, 1))
    >>> res = replay(t, q, 0 * q, 0 * q, plant=SimPlant(m),
    ...              controller=ComputedTorqueController(m, mode="none"))
    >>> res.stop.reason, res.stop.joint, res.stop.time_s      # unheld, the leg falls
    ('tracking', 'hip', 0.18)
    """
    t, qd, vd, ad = _check_reference(time_s, q_d, dq_d, ddq_d, controller.ts_s)
    ts = controller.ts_s
    sup = Supervisor(ts_s=ts) if supervisor is None else supervisor
    if sup.stopped:
        raise ReplayError("the supervisor has already stopped a replay: use a fresh one")
    if realtime:
        qs, dqs, taus, sats, times, stop, log = _rt._run(t, qd, vd, ad, plant=plant,
                                                         controller=controller, sup=sup)
        k = len(qs)
        return ReplayResult(time_s=t[:k], q_d=qd[:k], dq_d=vd[:k], q=np.array(qs),
                            dq=np.array(dqs), tau=np.array(taus),
                            saturated=np.array(sats, dtype=bool), compute_s=np.array(times),
                            ts_s=ts, torque_limits_nm=controller.torque_limits_nm.copy(),
                            reference_ticks=t.size, stop=stop, realtime=log)
    n = t.size
    rows_q, rows_v, rows_d, rows_a = qd.tolist(), vd.tolist(), ad.tolist(), t.tolist()
    q, dq = plant.reset(rows_q[0], (0.0, 0.0, 0.0))
    qs, dqs, taus, sats, times = [], [], [], [], []
    stop = None
    step = controller.step
    for k in range(n):
        q, dq = tuple(q), tuple(dq)
        qs.append(q)
        dqs.append(dq)
        stop = sup.check_state(k, rows_a[k], q, rows_q[k])
        tau = step(q, dq, rows_q[k], rows_v[k], rows_d[k])
        times.append(controller.compute_times_s[-1])
        sat = controller.last_saturated.tolist()
        taus.append(tau.tolist())
        sats.append(sat)
        if stop is None:
            stop = sup.check_torque(k, rows_a[k], sat)
        if stop is not None or k == n - 1:
            break
        q, dq = plant.advance(taus[-1], ts)
    k = len(qs)
    return ReplayResult(time_s=t[:k], q_d=qd[:k], dq_d=vd[:k], q=np.array(qs),
                        dq=np.array(dqs), tau=np.array(taus),
                        saturated=np.array(sats, dtype=bool), compute_s=np.array(times),
                        ts_s=ts, torque_limits_nm=controller.torque_limits_nm.copy(),
                        reference_ticks=n, stop=stop)


def _check_reference(time_s, q_d, dq_d, ddq_d, ts: float):
    try:
        t = np.asarray(time_s, dtype=float)
        arrays = [np.asarray(a, dtype=float) for a in (q_d, dq_d, ddq_d)]
    except (TypeError, ValueError):
        raise ReplayError("the reference must be numbers") from None
    if t.ndim != 1 or t.size < 2:
        raise ReplayError(f"time_s must have two or more samples, got shape {t.shape}")
    for name, a in zip(("q_d", "dq_d", "ddq_d"), arrays, strict=True):
        if a.shape != (t.size, 3):
            raise ReplayError(f"{name} must have shape ({t.size}, 3), got {a.shape}")
    for name, a in zip(("time_s", "q_d", "dq_d", "ddq_d"), [t, *arrays], strict=True):
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            raise ReplayError(f"{name} is not finite at sample {int(bad[0][0])}")
    steps = np.diff(t)
    worst = int(np.argmax(np.abs(steps - ts)))
    if not math.isclose(steps[worst], ts, rel_tol=TS_TOLERANCE, abs_tol=0.0):
        raise ReplayError(f"the reference must be sampled every Ts = {ts:g} s (the "
                          f"controller's period); step {steps[worst]:.9g} s at t = "
                          f"{t[worst]:.3f} s")
    return t, *arrays
