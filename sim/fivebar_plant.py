"""The five-bar device as a replay plant: RK4 under a held torque, computed-torque control.

The plant is :class:`~gonioflow.sim.fivebar_model.FiveBarModel` (free knee, a passive
subject), integrated by classical Runge-Kutta with ``substeps`` steps per controller period
``Ts`` and the torque held over the period. The controller is the Nukawa's law (paper 000,
:mod:`gonioflow.sim.controller`) on the actuated joints Q1, Q2 with a model of the device::

    e = q_d - q,  de = q'_d - q'
    tau = M(q) (q''_d + Kp e + Kd de) + h(q, q') + G(q)   [+ b q' with friction compensation]

saturated per actuator, with the same modes (``full``, ``none``, ``gravity``, ``coriolis``,
``inertia``), gains (``Kp = 150``, ``Td = 0.1 s``), period (0.02 s) and options. The
controller's model may differ from the plant (:meth:`FiveBarModel.with_params`).

:func:`replay_fivebar` runs a whole reference (pure computation, arrays in and out; compiled
by numba when it is installed, ``engine="python"`` otherwise, the same arithmetic) and stops,
saying when and why, if the plant comes within ``min_singular_deg`` of a singularity.
:class:`FiveBarPlant` is the same plant one period at a time (what a TCP plant server holds),
stepped by the loop's own period code (:mod:`gonioflow.sim._fivebar_kernel`, compiled too).
:func:`supervise` and :func:`replay_scores` give the margins, torque and tracking checks.

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim.fivebar_model import FiveBarModel
>>> model = FiveBarModel.table2(0.458, 0.386, 70.0)
>>> q, dq, ddq = model.actuated_from_heel(np.full(51, 0.6), np.full(51, 0.3))
>>> res = replay_fivebar(model, q, dq, ddq, engine="python")
>>> res.stopped_at is None, float(np.abs(res.q - q).max()) < 1e-9      # a hold is held
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gonioflow.sim import _fivebar_kernel as _k
from gonioflow.sim.controller import MODES
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.fivebar_model import FiveBarModel
from gonioflow.sim.integrate import DEFAULT_TS_S
from gonioflow.sim.model import TABLE1_KP, TABLE1_TD_S
from gonioflow.trajectories import fivebar as fb

#: Runge-Kutta steps per period by default.
DEFAULT_SUBSTEPS = 4
#: What M is multiplied by, and whether h and G are added, per mode (as the Nukawa's).
_MODE_FLAGS = {"full": (1, 1, 1), "none": (0, 0, 0), "gravity": (0, 0, 1),
               "coriolis": (0, 1, 0), "inertia": (2, 0, 0)}
#: Why a replay stopped, by code.
STOP_REASONS = {1: "the controller's model is singular at the measured state",
                2: "the plant reached a singularity (parallel, or the knee straight or folded)"}


def _engine(engine: str) -> dict:
    """The kernel's functions for ``engine`` ("auto", "numba" or "python")."""
    if engine == "auto":
        engine = "numba" if _k.numba_available() else "python"
    if engine not in ("numba", "python"):
        raise SimInputError(f"engine must be 'auto', 'numba' or 'python', got {engine!r}")
    return _k.compiled() if engine == "numba" else _k.FLOAT


@dataclass(frozen=True, eq=False)
class FiveBarReplay:
    """A closed-loop replay on the five-bar device (ticks ``0..N``, periods ``0..N-1``).

    Attributes
    ----------
    time_s : ndarray (K + 1,)
        The ticks simulated (K = N, or the stop).
    q, dq : ndarray (K + 1, 2)
        Actuated angles (rad) and rates (rad/s) of the plant.
    q_ref, dq_ref : ndarray (K + 1, 2)
        The reference at those ticks.
    tau, tau_requested : ndarray (K, 2)
        Applied (saturated) and requested torques per period, N m.
    saturated : ndarray (K, 2) of bool
    stopped_at : int or None
        The tick at which the run stopped (a singularity), None if it ran to the end.
    stop_reason : str or None
    lost : ConnectionError or None
        A plant in another process lost after tick K (its torque never answered).
    """

    time_s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    tau: np.ndarray
    tau_requested: np.ndarray
    saturated: np.ndarray
    stopped_at: int | None
    stop_reason: str | None
    model: FiveBarModel
    #: The plant was lost after the last tick (its ``ConnectionError``), None if not
    #: (:func:`replay_fivebar_stepped` against a plant in another process).
    lost: BaseException | None = None

    def columns(self) -> dict[str, np.ndarray]:
        """Trace columns (one row per period): time, desired and actual Q1, Q2, rates, torques.

        Examples
        --------
        >>> from gonioflow.sim.fivebar_model import FiveBarModel
        >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
        >>> q, dq, ddq = m.actuated_from_heel(np.full(3, 0.6), np.full(3, 0.3))
        >>> list(replay_fivebar(m, q, dq, ddq, engine="python").columns())[:4]
        ['time_s', 'q1_ref_rad', 'q2_ref_rad', 'q1_rad']
        """
        k = self.tau.shape[0]
        return {"time_s": self.time_s[:k], "q1_ref_rad": self.q_ref[:k, 0],
                "q2_ref_rad": self.q_ref[:k, 1], "q1_rad": self.q[:k, 0], "q2_rad": self.q[:k, 1],
                "dq1_rad_s": self.dq[:k, 0], "dq2_rad_s": self.dq[:k, 1],
                "tau1_nm": self.tau[:, 0], "tau2_nm": self.tau[:, 1],
                "tau1_requested_nm": self.tau_requested[:, 0],
                "tau2_requested_nm": self.tau_requested[:, 1],
                "saturated1": self.saturated[:, 0], "saturated2": self.saturated[:, 1]}


def _plan(model: FiveBarModel, controller_model, mode, kp, td_s, ts_s, torque_limits_nm,
          friction_compensation):
    if mode not in MODES:
        raise SimInputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    cm = model if controller_model is None else controller_model
    if not isinstance(model, FiveBarModel) or not isinstance(cm, FiveBarModel):
        raise SimInputError("the plant and the controller's model must be FiveBarModel")
    kp2 = np.broadcast_to(np.asarray(kp, dtype=float), (2,)).copy()
    td2 = np.broadcast_to(np.asarray(td_s, dtype=float), (2,)).copy()
    if not (np.isfinite(kp2).all() and np.isfinite(td2).all() and (kp2 > 0).all()
            and (td2 > 0).all()):
        raise SimInputError(f"kp and td_s must be finite and > 0, got {kp2}, {td2}")
    if not (math.isfinite(ts_s) and ts_s > 0):
        raise SimInputError(f"ts_s must be finite and > 0 s, got {ts_s}")
    lim = np.asarray(model.torque_limits_nm if torque_limits_nm is None else torque_limits_nm,
                     dtype=float)
    if lim.shape != (2,) or not (lim > 0).all():
        raise SimInputError(f"torque_limits_nm must be two values > 0 N m, got {lim}")
    if friction_compensation and mode != "full":
        raise SimInputError("friction_compensation applies to mode 'full' only")
    ffc = np.asarray(cm.friction_nms_rad if friction_compensation else (0.0, 0.0))
    return cm, kp2, kp2 * td2, lim, np.array(_MODE_FLAGS[mode], dtype=np.int64), ffc


def replay_fivebar(model: FiveBarModel, q_ref, dq_ref, ddq_ref, *,
                   controller_model: FiveBarModel | None = None, mode: str = "full",
                   kp=TABLE1_KP, td_s=TABLE1_TD_S, ts_s: float = DEFAULT_TS_S,
                   torque_limits_nm=None, friction_compensation: bool = False,
                   substeps: int = DEFAULT_SUBSTEPS, q0=None, dq0=None,
                   engine: str = "auto") -> FiveBarReplay:
    """Replay a reference of the actuated joints on the device under computed-torque control.

    Parameters
    ----------
    model : FiveBarModel
        The plant (its friction acts; its torque limits unless ``torque_limits_nm``).
    q_ref, dq_ref, ddq_ref : array_like (N + 1, 2)
        Desired Q1, Q2 (rad), rates and accelerations at the ticks ``k Ts``
        (:meth:`FiveBarModel.actuated_from_heel` gives them from a heel path).
    controller_model : FiveBarModel, optional
        The controller's model (default: the plant's).
    mode, kp, td_s, ts_s, torque_limits_nm, friction_compensation
        As :class:`gonioflow.sim.controller.ComputedTorqueController`'s.
    substeps : int
        Runge-Kutta steps per period.
    q0, dq0 : array_like (2,), optional
        Initial state (default: the reference's first sample).
    engine : str
        "numba" (compiled on first use), "python", or "auto" (numba if installed).

    Returns
    -------
    FiveBarReplay

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> q, dq, ddq = m.actuated_from_heel(np.full(26, 0.6), np.full(26, 0.3))
    >>> res = replay_fivebar(m, q, dq, ddq, mode="none", engine="python")
    >>> res.stopped_at is not None and "singularity" in res.stop_reason    # unheld, it falls
    True
    """
    cm, kp2, kd2, lim, flags, ffc = _plan(model, controller_model, mode, kp, td_s, ts_s,
                                          torque_limits_nm, friction_compensation)
    refs = []
    for name, a in (("q_ref", q_ref), ("dq_ref", dq_ref), ("ddq_ref", ddq_ref)):
        arr = np.ascontiguousarray(np.asarray(a, dtype=float))
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
            raise SimInputError(f"{name} must have shape (N + 1, 2) with N >= 1, got "
                                f"{arr.shape}")
        if not np.isfinite(arr).all():
            raise SimInputError(f"{name} is not finite at tick "
                                f"{int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])}")
        refs.append(arr)
    if len({r.shape for r in refs}) != 1:
        raise SimInputError("q_ref, dq_ref and ddq_ref must have one shape")
    if not (isinstance(substeps, int | np.integer) and substeps >= 1):
        raise SimInputError(f"substeps must be an integer >= 1, got {substeps!r}")
    s0 = np.array([*(refs[0][0] if q0 is None else np.asarray(q0, float)),
                   *(refs[1][0] if dq0 is None else np.asarray(dq0, float))])
    if s0.shape != (4,) or not np.isfinite(s0).all():
        raise SimInputError("q0 and dq0 must be two finite numbers each")
    model.inverse_dynamics(s0[:2], s0[2:], np.zeros(2))  # refuses a bad initial state
    loop = _engine(engine)["loop"]
    n = refs[0].shape[0] - 1
    out_s = np.zeros((n + 1, 4))
    out_tau = np.zeros((n, 2))
    out_req = np.zeros((n, 2))
    out_sat = np.zeros((n, 2), dtype=np.bool_)
    s_min = _s_min(model)
    stop, why = loop(model._P, cm._P, np.asarray(model.friction_nms_rad), kp2, kd2, lim, flags,
                     ffc, refs[0], refs[1], refs[2], s0, ts_s / substeps, int(substeps), s_min,
                     out_s, out_tau, out_req, out_sat)
    stop = int(stop)
    k = n if stop < 0 else stop
    taus = k if why != 2 else k  # the period that failed is not kept
    return FiveBarReplay(time_s=np.arange(k + 1) * ts_s, q=out_s[:k + 1, :2],
                         dq=out_s[:k + 1, 2:], q_ref=refs[0][:k + 1], dq_ref=refs[1][:k + 1],
                         tau=out_tau[:taus], tau_requested=out_req[:taus],
                         saturated=out_sat[:taus], stopped_at=None if stop < 0 else stop,
                         stop_reason=None if stop < 0 else STOP_REASONS[int(why)], model=model)


class StepPlant(Protocol):
    """What :func:`replay_fivebar_stepped` drives: :class:`FiveBarPlant`, or one over TCP.

    ``start(q0, dq0)`` puts the device at a state and returns it, ``step(tau)`` holds the
    torques (Q1, Q2, N m) one period and returns the state ``(Q1, Q2, Q1', Q2')``; a
    singularity within the period is a :class:`SimInputError`, a plant lost a
    ``ConnectionError``.
    """

    def start(self, q0, dq0) -> np.ndarray:
        """Put the device at ``q0, dq0``; the state (4,)."""

    def step(self, tau) -> np.ndarray:
        """Hold ``tau`` one period; the state (4,)."""


class FiveBarPlant:
    """The device one period at a time: hold a torque over ``Ts`` (RK4, ``substeps``).

    Each step is the period of :func:`replay_fivebar`'s loop (the same code: compiled by
    numba with ``engine`` "auto" or "numba", on Python floats with "python") on a state array
    made once, so a replay stepped here gives that loop's states to the bit.

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> q = m.actuated_from_heel(0.6, 0.3)[0][0]
    >>> plant = FiveBarPlant(m, q, engine="python")
    >>> s = plant.step(m.gravity(q))
    >>> bool(np.abs(s[:2] - q).max() < 1e-12)
    True
    """

    def __init__(self, model: FiveBarModel, q0, dq0=(0.0, 0.0), *, ts_s: float = DEFAULT_TS_S,
                 substeps: int = DEFAULT_SUBSTEPS, engine: str = "auto") -> None:
        model.inverse_dynamics(q0, dq0, np.zeros(2))
        if not (isinstance(substeps, int | np.integer) and substeps >= 1):
            raise SimInputError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.model = model
        self.ts_s = float(ts_s)
        self.substeps = int(substeps)
        self._step = _engine(engine)["step"]
        self._P = model._P
        self._fr = np.array(model.friction_nms_rad, dtype=float)
        self._h = self.ts_s / self.substeps
        self._s_min = _s_min(model)
        self._s = np.array([*np.asarray(q0, float), *np.asarray(dq0, float)])

    @staticmethod
    def warm_up(engine: str = "auto") -> None:
        """Load the step's compiled code from numba's cache (compile it, ~2.5 s, the first time).

        What a plant server calls before it listens, so that no session's first period waits
        for it (later plants in the process find it loaded).

        Examples
        --------
        >>> FiveBarPlant.warm_up("python")   # nothing to compile on floats
        """
        _engine(engine)["step"]((1.0,) * _k.P_SIZE, np.zeros(2), np.zeros(4), 0.0, 0.0, 1.0, 0,
                                1.0)

    @property
    def state(self) -> np.ndarray:
        """The state ``(Q1, Q2, Q1', Q2')`` (a copy).

        Examples
        --------
        >>> from gonioflow.sim.fivebar_model import FiveBarModel
        >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
        >>> FiveBarPlant(m, m.actuated_from_heel(0.6, 0.3)[0][0], engine="python").state.shape
        (4,)
        """
        return self._s.copy()

    def start(self, q0, dq0) -> np.ndarray:
        """Put the device at ``q0, dq0`` (refused as the constructor does); the state.

        Examples
        --------
        >>> from gonioflow.sim.fivebar_model import FiveBarModel
        >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
        >>> q = m.actuated_from_heel(0.6, 0.3)[0][0]
        >>> FiveBarPlant(m, q, engine="python").start(q, (0.1, 0.0))[2]
        np.float64(0.1)
        """
        self.model.inverse_dynamics(q0, dq0, np.zeros(2))
        self._s[:] = [*np.asarray(q0, float), *np.asarray(dq0, float)]
        return self._s.copy()

    def step(self, tau) -> np.ndarray:
        """Advance one period under ``tau`` (N m, held); returns (Q1, Q2, Q1', Q2').

        Raises
        ------
        SimInputError
            The plant reached a singularity within the period (the state is left as it was).

        Examples
        --------
        >>> from gonioflow.sim.fivebar_model import FiveBarModel
        >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
        >>> plant = FiveBarPlant(m, m.actuated_from_heel(0.6, 0.3)[0][0], engine="python")
        >>> plant.step([0.0, 0.0]).shape
        (4,)
        """
        t = np.asarray(tau, dtype=float)
        if t.shape != (2,):
            raise SimInputError(f"tau must be two finite numbers, got {t!r}")
        t1, t2 = t.tolist()
        if not (math.isfinite(t1) and math.isfinite(t2)):
            raise SimInputError(f"tau must be two finite numbers, got {t!r}")
        if not self._step(self._P, self._fr, self._s, t1, t2, self._h, self.substeps,
                          self._s_min):
            raise SimInputError("the device reached a singularity (parallel, or the knee "
                                f"straight or folded) within this period from {self._s[:2]}")
        return self._s.copy()


def replay_fivebar_stepped(plant: StepPlant, model: FiveBarModel, q_ref, dq_ref, ddq_ref, *,
                           controller_model: FiveBarModel | None = None, mode: str = "full",
                           kp=TABLE1_KP, td_s=TABLE1_TD_S, ts_s: float = DEFAULT_TS_S,
                           torque_limits_nm=None, friction_compensation: bool = False,
                           q0=None, dq0=None, engine: str = "auto") -> FiveBarReplay:
    """:func:`replay_fivebar`'s closed loop, one period at a time on ``plant``.

    The same law (the very code of :func:`replay_fivebar`'s loop, compiled or on floats by
    ``engine`` as there) at each tick, then ``plant.step``: against ``FiveBarPlant(model, ...,
    ts_s, substeps)``, or the same device in a plant server
    (:class:`gonioflow.replay.tcp.TcpFiveBarPlant`), the result is :func:`replay_fivebar`'s
    to the bit. ``model`` is the plant's (its singularity margin, its torque limits unless
    ``torque_limits_nm``); a singularity stops the run as there; a plant lost (a
    ``ConnectionError`` from ``step``) stops it with the error in
    :attr:`FiveBarReplay.lost`, every state the plant gave kept.

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> q, dq, ddq = m.actuated_from_heel(np.full(11, 0.6), np.full(11, 0.3))
    >>> a = replay_fivebar_stepped(FiveBarPlant(m, q[0]), m, q, dq, ddq)   # compiled
    >>> b = replay_fivebar(m, q, dq, ddq, engine="python")
    >>> bool(np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau))
    True
    """
    cm, kp2, kd2, lim, flags, ffc = _plan(model, controller_model, mode, kp, td_s, ts_s,
                                          torque_limits_nm, friction_compensation)
    law = _engine(engine)["law"]
    refs = [np.ascontiguousarray(np.asarray(a, dtype=float)) for a in (q_ref, dq_ref, ddq_ref)]
    if any(r.ndim != 2 or r.shape[1] != 2 or r.shape[0] < 2 for r in refs) or len(
            {r.shape for r in refs}) != 1 or not all(np.isfinite(r).all() for r in refs):
        raise SimInputError("q_ref, dq_ref, ddq_ref must be finite, of one shape (N + 1, 2)")
    s0 = np.array([*(refs[0][0] if q0 is None else np.asarray(q0, float)),
                   *(refs[1][0] if dq0 is None else np.asarray(dq0, float))])
    if s0.shape != (4,) or not np.isfinite(s0).all():
        raise SimInputError("q0 and dq0 must be two finite numbers each")
    n = refs[0].shape[0] - 1
    out_s = np.zeros((n + 1, 4))
    out_tau = np.zeros((n, 2))
    out_req = np.zeros((n, 2))
    out_sat = np.zeros((n, 2), dtype=np.bool_)
    s_min = _s_min(model)
    Pc, qr, dqr, ddqr = cm._P, refs[0], refs[1], refs[2]  # noqa: N806
    # the law compiled (or loaded) before the plant's session opens: its deadlines run from it
    law(Pc, kp2, kd2, lim, flags, ffc, qr, dqr, ddqr, 0, *s0.tolist(), s_min, np.zeros((1, 2)),
        np.zeros((1, 2)), np.zeros((1, 2), dtype=np.bool_))
    state = np.asarray(plant.start(s0[:2], s0[2:]), dtype=float)
    out_s[0] = state
    stop, why, lost = -1, 0, None
    for k in range(n):
        q1, q2, d1, d2 = state.tolist()
        if not law(Pc, kp2, kd2, lim, flags, ffc, qr, dqr, ddqr, k, q1, q2, d1, d2, s_min,
                   out_tau, out_req, out_sat):
            stop, why = k, 1
            break
        try:
            state = np.asarray(plant.step(out_tau[k]), dtype=float)
        except SimInputError:
            stop, why = k, 2
            break
        except ConnectionError as exc:
            stop, lost = k, exc
            break
        out_s[k + 1] = state
    k = n if stop < 0 else stop
    return FiveBarReplay(time_s=np.arange(k + 1) * ts_s, q=out_s[:k + 1, :2].copy(),
                         dq=out_s[:k + 1, 2:].copy(), q_ref=refs[0][:k + 1],
                         dq_ref=refs[1][:k + 1], tau=out_tau[:k].copy(),
                         tau_requested=out_req[:k].copy(), saturated=out_sat[:k].copy(),
                         stopped_at=None if stop < 0 or lost is not None else stop,
                         stop_reason=None if stop < 0 or lost is not None
                         else STOP_REASONS[why], model=model, lost=lost)


def _s_min(model: FiveBarModel) -> float:
    """The sine of the singularity margin: what the kernel compares abs(s34), sin(rho2) to."""
    return math.sin(math.radians(model.min_singular_deg))


def supervise(result: FiveBarReplay, *, min_parallel_deg: float = fb.DEFAULT_MIN_PARALLEL_DEG,
              min_knee_deg: float = 1.0, min_boundary_m: float = fb.DEFAULT_MIN_MARGIN_M,
              max_tracking_deg: float = 5.0) -> dict:
    """Margins, torque saturation and hip/knee tracking along a replay, with the violations.

    Returns a dict of arrays per tick (``parallel_margin_deg``, ``knee_margin_deg``,
    ``boundary_margin_m`` (K + 1, 2), ``hip_error_deg``, ``knee_error_deg``: the leg's
    flexion, desired minus actual; hip flexion is 180 deg - rho1 at backrest 180) and
    ``violations``: a list of ``{"check", "time_s", "value", "limit"}``, the first time each
    check fails (a stopped run is one too).

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> q, dq, ddq = m.actuated_from_heel(np.full(11, 0.6), np.full(11, 0.3))
    >>> sup = supervise(replay_fivebar(m, q, dq, ddq, engine="python"))
    >>> sup["violations"], round(float(sup["knee_margin_deg"][0]), 2)
    ([], 52.98)
    """
    m = result.model
    act = m.kinematics(result.q, result.dq)
    ref = m.kinematics(result.q_ref, result.dq_ref)
    boundary = fb.boundary_margins(act["xe_m"], act["ye_m"], m.geometry)
    out = {"time_s": result.time_s,
           "parallel_margin_deg": np.degrees(act["parallel_margin_rad"]),
           "knee_margin_deg": np.degrees(act["knee_margin_rad"]),
           "boundary_margin_m": boundary,
           "hip_error_deg": -np.degrees(_wrapped(ref["rho1_rad"] - act["rho1_rad"])),
           "knee_error_deg": np.degrees(ref["rho2_rad"] - act["rho2_rad"])}
    checks = [("parallel_margin", out["parallel_margin_deg"], min_parallel_deg, "below"),
              ("knee_margin", out["knee_margin_deg"], min_knee_deg, "below"),
              ("boundary_margin", boundary.min(axis=1), min_boundary_m, "below"),
              ("hip_tracking", np.abs(out["hip_error_deg"]), max_tracking_deg, "above"),
              ("knee_tracking", np.abs(out["knee_error_deg"]), max_tracking_deg, "above")]
    violations = []
    for name, values, limit, side in checks:
        bad = np.flatnonzero(values < limit if side == "below" else values > limit)
        if bad.size:
            i = int(bad[0])
            violations.append({"check": name, "time_s": float(result.time_s[i]),
                               "value": float(values[i]), "limit": float(limit)})
    for j in range(2):
        bad = np.flatnonzero(result.saturated[:, j])
        if bad.size:
            i = int(bad[0])
            violations.append({"check": f"tau{j + 1}_saturated", "time_s": float(result.time_s[i]),
                               "value": float(result.tau_requested[i, j]),
                               "limit": float(m.torque_limits_nm[j])})
    if result.stopped_at is not None:
        violations.append({"check": "stopped", "time_s": float(result.time_s[-1]),
                           "value": float(result.stopped_at), "limit": float("nan"),
                           "reason": result.stop_reason})
    out["violations"] = violations
    return out


def _wrapped(angle):
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def replay_scores(result: FiveBarReplay) -> dict:
    """Normalized ISE (deg^2, (1/T) integral of e^2) of Q1, Q2, hip and knee; torque extremes.

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> q, dq, ddq = m.actuated_from_heel(np.full(11, 0.6), np.full(11, 0.3))
    >>> s = replay_scores(replay_fivebar(m, q, dq, ddq, engine="python"))
    >>> s["ise_q1_deg2"] < 1e-12, sorted(s)[:2]
    (True, ['duration_s', 'ise_hip_deg2'])
    """
    sup = supervise(result)
    e_q = np.degrees(result.q_ref - result.q)
    dur = float(result.time_s[-1]) if result.time_s.size > 1 else 0.0

    def ise(e):
        if dur <= 0:
            return 0.0
        return float(np.trapezoid(e * e, result.time_s) / dur)

    return {"duration_s": dur, "ise_q1_deg2": ise(e_q[:, 0]), "ise_q2_deg2": ise(e_q[:, 1]),
            "ise_hip_deg2": ise(sup["hip_error_deg"]), "ise_knee_deg2": ise(sup["knee_error_deg"]),
            "max_abs_tau1_nm": float(np.abs(result.tau[:, 0]).max(initial=0.0)),
            "max_abs_tau2_nm": float(np.abs(result.tau[:, 1]).max(initial=0.0)),
            "saturated_fraction": float(result.saturated.any(axis=1).mean())
            if result.saturated.size else 0.0,
            "stopped_at_s": None if result.stopped_at is None else float(result.time_s[-1])}
