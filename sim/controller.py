"""Computed-torque control of the Nukawa plant, sampled at ``Ts`` with the torque held.

The control law (paper 000, equations 2-19 used as the controller's model)::

    e = q_d - q,   de = qd_d - qd
    tau = M(q) (qdd_d + Kp e + Kd de) + V(q, qd) + G(q),    Kd = Kp * Td

saturated per motor at the torque limits (Table 1: 768.458, 371.377, 102.689 N m). The law
does not compensate the plant's viscous friction; with ``friction_compensation=True`` it adds
``kfr * qd``, and then, with a model equal to the plant and no saturation, the error obeys
``e'' + Kd e' + Kp e = 0`` in continuous time (sampled at ``Ts`` with the torque held, it stays
within ``sqrt(Kp) * Ts * max|e(0)|`` of that solution, as the tests show). Defaults from
Table 1: ``Kp = 150``, ``Td = 0.1 s`` (``Kd = 15``), ``Ts = 0.02 s``.

Modes switch parts of the law off, as the paper's Table 5 does:

============ ======= ==================================================================
mode         Table 5 torque
============ ======= ==================================================================
``full``     Tu      all of it: ``M(q) (qdd_d + Kp e + Kd de) + V(q, qd) + G(q)``
``none``     0       no torque
``gravity``  Gc      ``G(q)`` only
``coriolis`` Vc      ``V(q, qd)`` only
``inertia``  Mc      ``M(q) qdd_d`` only: the feed-forward, no PD term
============ ======= ==================================================================

The controller's model may differ from the plant (for instance ``plant.scaled(mass=1.2)``), to
study robustness to model error. Each call of :meth:`ComputedTorqueController.step`, and each
tick of :func:`simulate`, measures its own compute time (``time.perf_counter``), the figure the
paper reports as 11.5 ms mean on a BeagleBone Black; here it is a few microseconds.

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim.model import NukawaModel
>>> plant = NukawaModel.table1()
>>> ctc = ComputedTorqueController(plant)
>>> q0 = np.radians([0.0, 0.0, 90.0])
>>> res = simulate(plant, ctc, q0, hold_reference(q0, duration_s=1.0))
>>> float(np.abs(res.error_rad).max()) < 1e-9, bool(res.saturated.any())
(True, False)
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gonioflow.sim import kernel
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.integrate import DEFAULT_TS_S, check_period, resolve_substeps
from gonioflow.sim.model import (
    TABLE1_KP,
    TABLE1_TD_S,
    NukawaModel,
    _state,
    _triple,
    as_floats3,
)

MODES = {"full": "Tu", "none": "0", "gravity": "Gc", "coriolis": "Vc", "inertia": "Mc"}
# which terms each mode computes: (M times what, V, G); M times "u" is the PD law, "ff" qdd_d
_TERMS = {"full": ("u", True, True), "none": (None, False, False),
          "gravity": (None, False, True), "coriolis": (None, True, False),
          "inertia": ("ff", False, False)}


class ControllerPlan(NamedTuple):
    """Everything the control law on floats needs, in one tuple (:func:`control_law`).

    Attributes
    ----------
    kernel_constants : tuple
        The controller's model, as :attr:`NukawaModel.kernel_constants`.
    m_term : str or None
        What ``M(q)`` multiplies: ``"u"`` the PD law, ``"ff"`` the feed-forward ``qdd_d``, or
        None (no ``M`` term), by mode.
    use_v, use_g : bool
        Whether the law adds ``V(q, qd)`` and ``G(q)``.
    kp, kd : three floats
        Gains, 1/s^2 and 1/s.
    torque_limits_nm : three floats
        Motor saturation, N m (``inf`` for none).
    kf : three floats
        Friction compensation ``kfr`` of the model, N m s/rad (zeros when off).

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> plan = ComputedTorqueController(NukawaModel.table1(), mode="gravity").plan
    >>> plan.m_term, plan.use_v, plan.use_g, plan.torque_limits_nm
    (None, False, True, (768.458, 371.377, 102.689))
    """

    kernel_constants: tuple
    m_term: str | None
    use_v: bool
    use_g: bool
    kp: tuple[float, float, float]
    kd: tuple[float, float, float]
    torque_limits_nm: tuple[float, float, float]
    kf: tuple[float, float, float]


class ComputedTorqueController:
    """A computed-torque controller with a model of the plant, gains and motor limits.

    Parameters
    ----------
    model : NukawaModel
        The controller's model of the plant (it may differ from the simulated plant).
    mode : str
        ``"full"``, ``"none"``, ``"gravity"``, ``"coriolis"`` or ``"inertia"`` (Table 5).
    kp : float or three floats
        Proportional gain, 1/s^2 (Table 1: 150).
    td_s : float or three floats
        Derivative time, s (Table 1: 0.1); ``Kd = Kp * Td``.
    ts_s : float
        Sampling period, s; the torque is held in between (0.02 s).
    torque_limits_nm : three floats, optional
        Motor saturation, N m, ``inf`` for none; default the model's (Table 1).
    friction_compensation : bool
        Add ``kfr * qd`` of the model in mode ``full`` (not in the paper's law; off by default).

    Raises
    ------
    SimInputError
        An unknown mode; gains, period or limits that are not finite and positive.

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> ctc = ComputedTorqueController(NukawaModel.table1(), mode="gravity")
    >>> ctc.kd.tolist(), ctc.paper_label
    ([15.0, 15.0, 15.0], 'Gc')
    """

    def __init__(self, model: NukawaModel, *, mode: str = "full", kp=TABLE1_KP,
                 td_s=TABLE1_TD_S, ts_s: float = DEFAULT_TS_S, torque_limits_nm=None,
                 friction_compensation: bool = False) -> None:
        if not isinstance(model, NukawaModel):
            raise SimInputError(f"model must be a NukawaModel, got {type(model).__name__}")
        if mode not in MODES:
            raise SimInputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        kp3 = _triple(kp, "kp")
        td3 = _triple(td_s, "td_s")
        if not all(math.isfinite(v) and v > 0 for v in kp3 + td3):
            raise SimInputError(f"kp and td_s must be finite and > 0, got {kp3}, {td3}")
        ts, _ = check_period(ts_s, 1)
        limits = model.torque_limits_nm if torque_limits_nm is None else _triple(
            torque_limits_nm, "torque_limits_nm")
        if not all(v > 0 and not math.isnan(v) for v in limits):
            raise SimInputError(f"torque_limits_nm must be > 0 N m (inf for none), got {limits}")
        if friction_compensation and mode != "full":
            raise SimInputError("friction_compensation applies to mode 'full' only")
        self.model = model
        self.mode = mode
        self.kp = np.array(kp3)
        self.td_s = np.array(td3)
        self.ts_s = ts
        self.torque_limits_nm = np.array(limits)
        self.friction_compensation = bool(friction_compensation)
        self.last_saturated = np.zeros(3, dtype=bool)
        self.compute_times_s: list[float] = []
        kd3 = tuple(a * b for a, b in zip(kp3, td3, strict=True))
        m_term, use_v, use_g = _TERMS[mode]
        kf = model.kfr if self.friction_compensation else (0.0, 0.0, 0.0)
        # everything the float kernel needs, in one tuple
        self._plan = ControllerPlan(model.kernel_constants, m_term, use_v, use_g, kp3, kd3,
                                    tuple(limits), kf)

    @property
    def plan(self) -> ControllerPlan:
        """The law's numbers on floats, for :func:`control_law` (fixed at construction).

        Examples
        --------
        >>> from gonioflow.sim.model import NukawaModel
        >>> ComputedTorqueController(NukawaModel.table1(), kp=100, td_s=0.2).plan.kd
        (20.0, 20.0, 20.0)
        """
        return self._plan

    @property
    def kd(self) -> np.ndarray:
        """Derivative gain ``Kd = Kp * Td`` per joint, 1/s.

        Examples
        --------
        >>> from gonioflow.sim.model import NukawaModel
        >>> ComputedTorqueController(NukawaModel.table1(), kp=100, td_s=0.2).kd.tolist()
        [20.0, 20.0, 20.0]
        """
        return self.kp * self.td_s

    @property
    def paper_label(self) -> str:
        """The mode's name in the paper's Table 5 (Tu, 0, Gc, Vc, Mc).

        Examples
        --------
        >>> from gonioflow.sim.model import NukawaModel
        >>> ComputedTorqueController(NukawaModel.table1(), mode="inertia").paper_label
        'Mc'
        """
        return MODES[self.mode]

    def step(self, q, dq, q_d, dq_d=None, ddq_d=None) -> np.ndarray:
        """The saturated motor torques for one tick, N m; times itself.

        Parameters
        ----------
        q, dq : array-like (3,)
            Measured joint angles (rad) and velocities (rad/s).
        q_d, dq_d, ddq_d : array-like (3,)
            Desired angles, velocities and accelerations (the last two default to zero).

        Returns
        -------
        ndarray (3,)
            Torques, clipped to the motor limits; :attr:`last_saturated` says which were
            clipped, :attr:`compute_times_s` gets this call's duration.

        Examples
        --------
        >>> import numpy as np
        >>> from gonioflow.sim.model import NukawaModel
        >>> ctc = ComputedTorqueController(NukawaModel.table1())
        >>> q = np.radians([0.0, 0.0, 90.0])
        >>> np.round(ctc.step(q, np.zeros(3), q), 3)                # hold: exactly G(q)
        array([371.724, 117.1  ,   0.   ])
        >>> tau = ctc.step(q, np.zeros(3), q + 1.0)                 # 57 deg off: saturates
        >>> ctc.last_saturated.tolist(), len(ctc.compute_times_s)
        ([True, True, True], 2)
        """
        start = time.perf_counter()
        zero = (0.0, 0.0, 0.0)
        t1, t2, t3, s1, s2, s3 = control_law(
            self._plan, *as_floats3(q, "q"), *as_floats3(dq, "dq"), *as_floats3(q_d, "q_d"),
            *(zero if dq_d is None else as_floats3(dq_d, "dq_d")),
            *(zero if ddq_d is None else as_floats3(ddq_d, "ddq_d")))
        self.last_saturated = np.array((s1, s2, s3))
        tau = np.array((t1, t2, t3))
        self.compute_times_s.append(time.perf_counter() - start)
        return tau

    def timing(self) -> dict:
        """Compute time per tick so far: count, mean, standard deviation and maximum, s.

        Examples
        --------
        >>> from gonioflow.sim.model import NukawaModel
        >>> ctc = ComputedTorqueController(NukawaModel.table1())
        >>> _ = ctc.step([0, 0, 0], [0, 0, 0], [0, 0, 0])
        >>> t = ctc.timing()
        >>> t["n"], t["mean_s"] < ctc.ts_s
        (1, True)
        """
        return timing_stats(self.compute_times_s)


def timing_stats(times_s) -> dict:
    """Count, mean, sample standard deviation and maximum of compute times, s.

    Examples
    --------
    >>> t = timing_stats([1e-6, 3e-6])
    >>> t["n"], t["mean_s"], round(t["sd_s"], 12), t["max_s"]
    (2, 2e-06, 1.414214e-06, 3e-06)
    """
    arr = np.asarray(times_s, dtype=float)
    if arr.size == 0:
        return {"n": 0, "mean_s": None, "sd_s": None, "max_s": None}
    sd = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"n": int(arr.size), "mean_s": float(arr.mean()), "sd_s": sd,
            "max_s": float(arr.max())}


def _law(plan, q1, q2, q3, d1, d2, d3, r1, r2, r3, v1, v2, v3, a1, a2, a3) -> tuple:
    """:func:`gonioflow.sim.kernel.control` for a plan: torques, flags, torques before clipping.

    ``(t1, t2, t3, s1, s2, s3, w1, w2, w3)``, the kernel's arithmetic (the one source of the
    law, compiled by :mod:`gonioflow.sim.jit`), here on Python floats.
    """
    return kernel.control(*_kernel_plan(plan), q1, q2, q3, d1, d2, d3, r1, r2, r3, v1, v2, v3,
                          a1, a2, a3)


@functools.lru_cache(maxsize=256)
def _kernel_plan(plan: ControllerPlan) -> tuple:
    """``(p, m_code, use_v, use_g)``: the plan as :func:`gonioflow.sim.kernel.control` takes it."""
    k, m_term, use_v, use_g, kp, kd, lim, kf = plan
    return (*k, *kp, *kd, *lim, *kf), kernel.M_CODES[m_term], use_v, use_g


def control_law(plan: ControllerPlan, q1: float, q2: float, q3: float, d1: float, d2: float,
                d3: float, r1: float, r2: float, r3: float, v1: float, v2: float, v3: float,
                a1: float, a2: float, a3: float) -> tuple:
    """The control law on floats: saturated torques ``(t1, t2, t3)`` and flags ``(s1, s2, s3)``.

    What :meth:`ComputedTorqueController.step` computes, without its checks, its arrays and
    its timing: ``q``, ``d`` the measured angles (rad) and velocities (rad/s), ``r``, ``v``,
    ``a`` the desired angles, velocities and accelerations, all finite (the caller checks, as
    with :func:`~gonioflow.sim.model.as_floats3`). The fast loops
    (:func:`simulate`, :func:`gonioflow.replay.loop.replay`) call it directly.

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> plan = ComputedTorqueController(NukawaModel.table1()).plan
    >>> out = control_law(plan, 0.0, 0.0, 1.5707963267948966, 0, 0, 0,
    ...                   0.0, 0.0, 1.5707963267948966, 0, 0, 0, 0, 0, 0)   # hold: G(q)
    >>> [round(v, 3) + 0.0 for v in out[:3]], out[3:]
    ([371.724, 117.1, 0.0], (False, False, False))
    """
    return _law(plan, q1, q2, q3, d1, d2, d3, r1, r2, r3, v1, v2, v3, a1, a2, a3)[:6]


def hold_reference(q, *, duration_s: float, ts_s: float = DEFAULT_TS_S) -> np.ndarray:
    """A 'Hold' reference: ``q`` repeated at ``t = 0, Ts, ..., N Ts`` (``N Ts ~ duration``).

    Examples
    --------
    >>> hold_reference([0.0, -1.0, 1.0], duration_s=0.1).shape
    (6, 3)
    """
    ts, _ = check_period(ts_s, 1)
    n = _periods(duration_s, ts)
    return np.tile(_state(q, "q").reshape(1, 3), (n + 1, 1))


def _periods(duration_s: float, ts: float) -> int:
    try:
        d = float(duration_s)
    except (TypeError, ValueError):
        raise SimInputError(f"duration_s must be a number of seconds, got {duration_s!r}"
                            ) from None
    if not (math.isfinite(d) and d > 0):
        raise SimInputError(f"duration_s must be finite and > 0, got {d:g}")
    return max(1, round(d / ts))


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """A closed-loop run: states and reference at the controller's ticks, torques per period.

    Attributes
    ----------
    time_s : ndarray (N + 1,)
        ``0, Ts, ..., N Ts``.
    q, dq : ndarray (N + 1, 3)
        Plant angles (rad) and velocities (rad/s) at the ticks.
    q_ref : ndarray (N + 1, 3)
        The reference at the ticks, rad.
    tau : ndarray (N, 3)
        Torques applied over each period (after saturation), N m.
    tau_requested : ndarray (N, 3)
        The law's torques before saturation, N m.
    saturated : ndarray (N, 3) of bool
        Which motors were clipped at each tick.
    compute_s : ndarray (N,)
        The controller's compute time at each tick, s.
    """

    time_s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    tau: np.ndarray
    tau_requested: np.ndarray
    saturated: np.ndarray
    compute_s: np.ndarray

    @property
    def error_rad(self) -> np.ndarray:
        """Tracking error ``q_ref - q`` at the ticks, rad, shape ``(N + 1, 3)``."""
        return self.q_ref - self.q


def simulate(plant: NukawaModel, controller: ComputedTorqueController, q0, q_ref,
             dq_ref=None, ddq_ref=None, *, dq0=None,
             substeps: int | None = None) -> ClosedLoopResult:
    """Run the controller against the plant over a reference sampled at the controller's ticks.

    At each tick ``k`` the controller reads the plant's state, its torque is clipped and held
    over ``[k Ts, (k+1) Ts)`` while the plant is integrated (:mod:`gonioflow.sim.integrate`).

    Parameters
    ----------
    plant : NukawaModel
        The simulated robot.
    controller : ComputedTorqueController
        The controller (its own model, gains, mode, limits and period ``Ts``).
    q0 : array-like (3,)
        Initial angles, rad. The plant starts at rest unless ``dq0`` is given.
    q_ref : array-like (N + 1, 3)
        Desired angles at ``t = 0, Ts, ..., N Ts``, rad; the run lasts ``N Ts``.
    dq_ref, ddq_ref : array-like (N + 1, 3), optional
        Desired velocities and accelerations; if omitted, central differences of ``q_ref``
        (of ``dq_ref``), which are exactly zero for a hold.
    dq0 : array-like (3,), optional
        Initial velocities, rad/s.
    substeps : int, optional
        Runge-Kutta steps per period; default
        :func:`~gonioflow.sim.integrate.substeps_for` the plant.

    Returns
    -------
    ClosedLoopResult

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim.model import NukawaModel
    >>> plant = NukawaModel.table1()
    >>> q0 = np.radians([0.0, 0.0, 90.0])
    >>> res = simulate(plant, ComputedTorqueController(plant, mode="none"), q0,
    ...                hold_reference(q0, duration_s=2.0))
    >>> round(float(np.degrees(res.q[-1, 0])), 1)     # unheld, the leg has fallen
    -66.5
    """
    ts = controller.ts_s
    n_sub = resolve_substeps(plant, ts, substeps)
    q_ref = _state(q_ref, "q_ref")
    if q_ref.ndim != 2 or q_ref.shape[0] < 2:
        raise SimInputError(f"q_ref must have shape (N + 1, 3) with N >= 1, got {q_ref.shape}")
    n = q_ref.shape[0] - 1
    if dq_ref is None:  # of q_ref - q_ref[0]: a hold gets exact zeros, not rounding
        dq_ref = (np.gradient(q_ref - q_ref[0], ts, axis=0, edge_order=2) if n >= 2
                  else np.zeros_like(q_ref))
    if ddq_ref is None:
        ddq_ref = (np.gradient(dq_ref - dq_ref[0], ts, axis=0, edge_order=2) if n >= 2
                   else np.zeros_like(q_ref))
    dq_ref = _state(dq_ref, "dq_ref")
    ddq_ref = _state(ddq_ref, "ddq_ref")
    if dq_ref.shape != q_ref.shape or ddq_ref.shape != q_ref.shape:
        raise SimInputError(f"dq_ref and ddq_ref must have the shape of q_ref {q_ref.shape}")
    q0 = as_floats3(q0, "q0")
    dq0 = (0.0, 0.0, 0.0) if dq0 is None else as_floats3(dq0, "dq0")

    from gonioflow.sim import jit  # the loop compiled, bit for bit the float kernels

    plan = controller.plan
    p, m_code, use_v, use_g = jit.plan_vector(plan)
    ticks = n + 1
    arr = np.empty((ticks, 6))
    taus = np.empty((ticks, 3))
    sats = np.zeros((ticks, 3), dtype=bool)
    times = np.empty(ticks)
    jit.run_case(np.array(plant.kernel_constants), ts / n_sub, n_sub, p, m_code, use_v, use_g,
                 np.ascontiguousarray(q_ref), np.ascontiguousarray(dq_ref),
                 np.ascontiguousarray(ddq_ref), False, False, _NO_ROM, 0.0, 0.0, 0.0, arr,
                 taus, sats, np.empty((ticks, 3)), times, np.zeros(2, dtype=np.int64),
                 np.array((*q0, *dq0)))
    times = times[:n]
    states = arr.tolist()
    sat = sats[:n].copy()
    tau = taus[:n].copy()
    if sat.any():  # the law's unclipped torques, recomputed where clipping hid them
        unclipped = _unclipped_plan(plan)
        req = tau.copy()
        for i in np.flatnonzero(sat.any(axis=1)).tolist():
            req[i] = control_law(unclipped, *states[i], *q_ref[i], *dq_ref[i],
                                 *ddq_ref[i])[:3]
    else:
        req = tau
    controller.compute_times_s.extend(times.tolist())
    return ClosedLoopResult(time_s=np.arange(n + 1) * ts, q=arr[:, :3], dq=arr[:, 3:],
                            q_ref=q_ref, tau=tau, tau_requested=req, saturated=sat,
                            compute_s=times.copy())


_NO_ROM = np.empty((0, 2))


def _unclipped_plan(plan: ControllerPlan) -> ControllerPlan:
    k, m_term, use_v, use_g, kp, kd, _, kf = plan
    return ControllerPlan(k, m_term, use_v, use_g, kp, kd, (math.inf, math.inf, math.inf), kf)
