"""A replay's verdict: safe or not, every violation, why (diagnosis) and what to do (advice).

One function, :func:`verdict`, from a replay's trace and its supervisor's settings to the
``verdict`` block of ``scores.json``; ``gonioflow replay``, ``run``, ``demo``, the sweep's cases
and ``tune`` all judge with it. Keys:

=============== ===========================================================================
``status``      ``"safe"`` (no violation), ``"not_safe"`` (violations, the whole reference
                replayed) or ``"aborted"`` (stopped at the first violation by
                ``--stop-on-violation``: the trace and the scores end there)
``safe``        ``status == "safe"``
``summary``     one line
``violations``  every violation (:class:`~gonioflow.replay.supervisor.Violation`): ``kind``,
                ``joint``, ``start_s``, ``end_s``, ``worst``, ``limit``, ``unit``, the ticks
                and a ``message``
``diagnosis``   what the trace says the violations come from (below)
``advice``      one sentence per diagnosis: what to do
=============== ===========================================================================

Diagnoses, from the trace:

- ``lag`` (a joint with a tracking violation): the error fitted by least squares over the
  whole trace as a delay times the reference velocity, ``e(t) ~ delay_s * dq_ref(t -
  response_s)`` (:func:`lag_fit`; the response time is the closed loop's, found by the fit
  within 0-0.5 s); it is a lag when the delay is positive and the fit explains at least
  :data:`LAG_EXPLAINED_MIN` (80 %) of the error's energy (``explained``). With the paper's law (no
  friction feed-forward) and a controller model equal to the plant, the error obeys
  ``M (e'' + Kd e' + Kp e) = kfr qd``: a reference moving at ``qd`` is trailed by
  ``(M^-1 kfr)_jj / Kp`` seconds on joint ``j`` (``expected_friction_lag_s``, at the trace's
  mean posture), about 0.1 s for Table 1's plant; the advice names ``--friction-compensation``.
  A tracking violation the fit does not explain is ``tracking`` (no known cause).
- ``saturation`` (a motor saturated too long): which motor, its limit, the torque the law
  asked for (when the unclipped demand is known: ``demand_max_nm`` and ``excess_pct``).
- ``rom`` (an actual angle past the range of motion plus margin): how far, and whether the
  reference itself goes there (``reference_beyond``: the reference leaves the range, as Table
  6's exercises 4 and 5 do) or the robot overshoots it.
- ``deadline`` (real-time misses): how many ticks.

Examples
--------
>>> import numpy as np
>>> from gonioflow.replay.supervisor import Supervisor
>>> from gonioflow.replay.loop import ReplayResult
>>> t = np.arange(200) * 0.02
>>> qr = np.zeros((200, 3)); qr[:, 1] = np.radians(60) * np.sin(t)
>>> dqr = np.zeros((200, 3)); dqr[:, 1] = np.radians(60) * np.cos(t)
>>> q = qr.copy(); q[:, 1] = np.radians(60) * np.sin(t - 0.3)      # 0.3 s behind
>>> z = np.zeros((200, 3))
>>> r = ReplayResult(t, qr, dqr, q, dqr, z, z.astype(bool), np.zeros(200), 0.02,
...                  np.array([768.458, 371.377, 102.689]), 200, None)
>>> v = verdict(r, Supervisor(None))
>>> v["status"], v["violations"][0]["kind"], v["diagnosis"][0]["kind"]
('not_safe', 'tracking', 'lag')
>>> round(v["diagnosis"][0]["delay_s"], 1), v["advice"][0][:34]
(0.3, 'the controller lags 0.30 s behind ')
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.joints import CLINICAL_NAMES, JOINTS

if TYPE_CHECKING:
    from gonioflow.replay.loop import ReplayResult
    from gonioflow.replay.supervisor import Supervisor
    from gonioflow.sim import ComputedTorqueController, NukawaModel

#: The least share of the error's energy a delay must explain to be called a lag.
LAG_EXPLAINED_MIN = 0.8
#: The longest response time the lag fit tries, s.
MAX_LAG_SHIFT_S = 0.5

STATUSES = ("safe", "not_safe", "aborted")


def lag_fit(error_rad, dq_ref_rad_s, dt_s: float, *,
            max_shift_s: float = MAX_LAG_SHIFT_S) -> tuple[float, float, float] | None:
    """``(delay_s, explained, shift_s)``: the error as a delay times the reference velocity.

    ``e(t) ~ delay_s * dq_ref(t - shift_s)``, ``delay_s`` by least squares for each whole-tick
    ``shift_s`` in ``0..max_shift_s``, the shift explaining most kept;
    ``explained = 1 - sum((e - delay dq_ref)^2) / sum(e^2)``. The shift is the closed loop's
    response time (the friction torque's error builds up through ``e'' + Kd e' + Kp e``,
    about ``Kd / Kp`` = 0.1 s with Table 1's gains). None when the reference does not move or
    there is no error.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 6, 0.02)
    >>> delay, share, shift = lag_fit(np.sin(t) - np.sin(t - 0.1), np.cos(t), 0.02)
    >>> round(delay, 2), share > 0.99, shift        # a pure delay: shift about half of it
    (0.1, True, 0.06)
    """
    e = np.asarray(error_rad, dtype=float)
    v = np.asarray(dq_ref_rad_s, dtype=float)
    if e.shape != v.shape or e.ndim != 1:
        raise ValueError("error and velocity must be two series of the same length")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(v))):
        return None
    ee = float(np.dot(e, e))
    best = None
    for d in range(0, min(int(round(max_shift_s / dt_s)), e.size - 2) + 1):
        vd = np.concatenate([np.full(d, v[0]), v[:v.size - d]])
        vv = float(np.dot(vd, vd))
        if vv == 0.0 or ee == 0.0:
            continue
        delay = float(np.dot(e, vd)) / vv
        r = e - delay * vd
        explained = 1.0 - float(np.dot(r, r)) / ee
        if best is None or explained > best[1] + 1e-12:
            best = (delay, explained, d * dt_s)
    return best


def expected_friction_lag_s(plant: NukawaModel, kp, q_rad) -> list[float]:
    """Per joint, how long the paper's law trails a moving reference: ``(M^-1 kfr)_jj / Kp``.

    ``M`` at the posture ``q_rad``; the plant's viscous friction ``kfr``, uncompensated.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import NukawaModel
    >>> lags = expected_friction_lag_s(NukawaModel.table1(), 150.0, np.radians([0, -60, 90]))
    >>> [round(x, 3) for x in lags]                    # hip, knee, ankle
    [0.031, 0.114, 0.268]
    """
    m = plant.mass_matrix(np.asarray(q_rad, dtype=float))
    kp = np.broadcast_to(np.asarray(kp, dtype=float), (3,))
    a = np.linalg.solve(m, np.diag(plant.kfr))
    return [float(a[j, j] / kp[j]) for j in range(3)]


def verdict(result: ReplayResult, supervisor: Supervisor, *,
            controller: ComputedTorqueController | None = None,
            plant: NukawaModel | None = None, tau_demand_nm=None,
            backrest_deg: float | None = None) -> dict:
    """The verdict of a replay (keys in the module docstring), JSON-ready.

    Parameters
    ----------
    result : ReplayResult
        The replay (whole, or stopped by the stop mode).
    supervisor : Supervisor
        The settings it was supervised with (the violations are found in the trace with
        them: :meth:`~gonioflow.replay.supervisor.Supervisor.violations`).
    controller : ComputedTorqueController, optional
        Whether it compensated friction, its gains (for the lag's expected figure and the
        advice).
    plant : NukawaModel, optional
        The plant's model (for ``expected_friction_lag_s``).
    tau_demand_nm : array-like (K, 3), optional
        The law's unclipped torque per tick (default ``result.tau_requested`` when the result
        has it): how far over its limit a saturated motor was asked to go.
    backrest_deg : float, optional
        The reference's backrest: the range-of-motion advice then speaks in clinical angles
        (hip flexion, knee flexion, ankle dorsiflexion), the robot's angle in brackets;
        without it, in robot joint angles (``q1..q3``), named so.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.replay import SimPlant, Supervisor, replay
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> m = NukawaModel.table1()
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (51, 1))
    >>> ctrl = ComputedTorqueController(m)
    >>> r = replay(np.arange(51) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m), controller=ctrl)
    >>> verdict(r, Supervisor(None), controller=ctrl, plant=m)["summary"]
    'safe: 1.00 s of the 1.00 s reference replayed without a violation'
    """
    violations = supervisor.violations(result)
    if tau_demand_nm is None:
        tau_demand_nm = getattr(result, "tau_requested", None)
    fc = None if controller is None else bool(controller.friction_compensation)
    diagnosis: list[dict] = []
    advice: list[str] = []
    kinds_seen: set[tuple[str, str | None]] = set()
    for v in violations:
        key = (v.kind, v.joint)
        if key in kinds_seen:
            continue
        kinds_seen.add(key)
        if v.kind == "tracking":
            d, a = _tracking(result, v, violations, fc, controller, plant)
        elif v.kind == "saturation":
            d, a = _saturation(result, v, violations, tau_demand_nm)
        elif v.kind == "rom":
            d, a = _rom(result, v, violations, supervisor, backrest_deg)
        else:
            d, a = _deadline(v, violations)
        diagnosis.append(d)
        advice.append(a)
    stopped = result.stop is not None
    status = "aborted" if stopped else "not_safe" if violations else "safe"
    replayed_s = float(result.time_s[-1] - result.time_s[0]) if result.n_ticks else 0.0
    reference_s = (result.reference_ticks - 1) * result.ts_s
    if stopped:
        advice.append(f"the replay was halted at its first violation (--stop-on-violation): "
                      f"the scores cover {replayed_s:.2f} s of the {reference_s:.2f} s "
                      "reference; replay without --stop-on-violation to score it all")
    summary = _summary(status, violations, diagnosis, result, replayed_s, reference_s)
    return {"status": status, "safe": status == "safe", "summary": summary,
            "violations": [v.to_dict() for v in violations], "diagnosis": diagnosis,
            "advice": advice, "replayed_s": replayed_s, "reference_s": reference_s,
            "stop_on_violation": bool(supervisor.stop_on_violation),
            "lag_explained_min": LAG_EXPLAINED_MIN}


def _of(violations, kind: str, joint) -> list:
    return [v for v in violations if v.kind == kind and v.joint == joint]


def _span(vs) -> dict:
    return {"count": len(vs), "first_s": vs[0].start_s, "last_s": vs[-1].end_s,
            "total_s": float(sum(v.end_s - v.start_s for v in vs))}


def _tracking(result, v, violations, fc, controller, plant) -> tuple[dict, str]:
    j = JOINTS.index(v.joint)
    e = result.q_ref[:, j] - result.q[:, j]
    fit = lag_fit(e, result.dq_ref[:, j], result.ts_s)
    vs = _of(violations, "tracking", v.joint)
    worst = max(x.worst for x in vs)
    base = {"joint": v.joint, "worst_error_deg": worst, "limit_deg": v.limit} | _span(vs)
    if fit is not None:
        base |= {"delay_s": fit[0], "explained": fit[1], "response_s": fit[2]}
    if fit is not None and fit[0] > 0 and fit[1] >= LAG_EXPLAINED_MIN:
        speed = float(np.degrees(np.abs(result.dq_ref[:, j]).max()))
        d = {"kind": "lag"} | base | {"reference_speed_max_deg_s": speed,
                                      "friction_compensation": fc}
        if plant is not None and controller is not None and not fc:
            q_mean = np.mean(result.q, axis=0)
            d["expected_friction_lag_s"] = expected_friction_lag_s(
                plant, controller.kp, q_mean)[j]
        lag = f"the controller lags {fit[0]:.2f} s behind on the {v.joint}"
        why = (f" ({100 * fit[1]:.0f} % of its error is the reference velocity times that "
               f"delay; up to {worst:.1f} deg at {speed:.0f} deg/s against the "
               f"{v.limit:g} deg path tolerance)")
        if fc is False or fc is None:
            exp = d.get("expected_friction_lag_s")
            friction = ("" if exp is None else  # a one-joint, one-posture estimate
                        f", which alone would trail a moving reference by about {exp:.2f} s")
            text = (lag + why + "; the paper's law does not compensate the joints' viscous "
                    f"friction (kfr){friction}: try --friction-compensation, or replay "
                    "the exercise slower (gonioflow reference --speed)")
        else:
            text = (lag + why + " even with friction compensation: replay the exercise "
                    "slower (gonioflow reference --speed) or raise --kp")
        return d, text
    d = {"kind": "tracking"} | base
    share = "" if fit is None else f" (a delay explains {100 * max(fit[1], 0):.0f} % of it)"
    sat = [x for x in violations if x.kind == "saturation"]
    hint = ("; a motor saturates too (see its advice): the law cannot give the torque it "
            "needs" if sat else "; check the controller's model (--model-mass-error) and the "
            "gains")
    return d, (f"the {v.joint} tracking error reaches {worst:.1f} deg, over the {v.limit:g} deg "
               f"path tolerance, and is not a lag{share}{hint}")


def _saturation(result, v, violations, demand) -> tuple[dict, str]:
    j = JOINTS.index(v.joint)
    vs = _of(violations, "saturation", v.joint)
    limit = float(result.torque_limits_nm[j])
    d = {"kind": "saturation", "joint": v.joint, "torque_limit_nm": limit,
         "saturated_s_max": max(x.worst for x in vs), "allowed_s": v.limit} | _span(vs)
    by = ""
    if demand is not None:
        dem = np.asarray(demand, dtype=float)[:, j]
        ticks = np.concatenate([np.arange(x.start_tick, x.end_tick + 1) for x in vs])
        ticks = ticks[ticks < dem.size]
        peak = float(np.abs(dem[ticks]).max()) if ticks.size else math.nan
        if math.isfinite(peak):
            d |= {"demand_max_nm": peak, "excess_nm": peak - limit,
                  "excess_pct": 100.0 * (peak - limit) / limit}
            by = (f", asked for up to {peak:.0f} N m ({100 * (peak - limit) / limit:.0f} % "
                  "over)")
    return d, (f"the {v.joint} motor is at its {limit:.0f} N m saturation for up to "
               f"{d['saturated_s_max']:.2f} s (allowed {v.limit:g} s){by}, first at t = "
               f"{vs[0].start_s:.2f} s: the exercise asks more torque than the motor has; "
               "replay it slower (gonioflow reference --speed) or check the subject's mass")


def _clinical_deg(joint: str, robot_deg: float, backrest_deg: float) -> float:
    """One robot joint angle (deg) as its clinical angle (the posture mapping)."""
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    q = [0.0, 0.0, 90.0]
    q[JOINTS.index(joint)] = robot_deg
    return float(robot_to_anatomical_deg(*q, backrest_deg=backrest_deg)[JOINTS.index(joint)])


def _rom(result, v, violations, supervisor, backrest_deg=None) -> tuple[dict, str]:
    j = JOINTS.index(v.joint)
    vs = _of(violations, "rom", v.joint)
    far = max(vs, key=lambda x: abs(x.worst - x.limit))
    lo, hi = supervisor.position_limits_rad[j]
    ref_deg = np.degrees(result.q_ref[:, j])
    lo_d, hi_d = math.degrees(lo), math.degrees(hi)
    ref_beyond = bool((ref_deg < lo_d - supervisor.rom_margin_deg).any()
                      or (ref_deg > hi_d + supervisor.rom_margin_deg).any())
    d = {"kind": "rom", "joint": v.joint, "worst_deg": far.worst, "limit_deg": far.limit,
         "excess_deg": abs(far.worst - far.limit), "rom_deg": [lo_d, hi_d],
         "margin_deg": supervisor.rom_margin_deg, "reference_beyond": ref_beyond} | _span(vs)
    q = f"q{j + 1}"
    if backrest_deg is None:  # robot joint angles, named so
        what = (f"the {v.joint} ({q}) reaches {far.worst:.1f} deg, {d['excess_deg']:.1f} deg "
                f"past its range of motion {lo_d:.1f}..{hi_d:.1f} deg (robot {q}) plus the "
                f"{supervisor.rom_margin_deg:g} deg margin, first at t = {vs[0].start_s:.2f} s")
    else:  # clinical angles (the knee's sign flips: the robot's min is flexion's max)
        worst = _clinical_deg(v.joint, far.worst, backrest_deg)
        a, b = sorted(_clinical_deg(v.joint, x, backrest_deg) for x in (lo_d, hi_d))
        what = (f"the {CLINICAL_NAMES[v.joint]} reaches {worst:.1f} deg, "
                f"{d['excess_deg']:.1f} deg past its range of motion {a:.1f}..{b:.1f} deg plus "
                f"the {supervisor.rom_margin_deg:g} deg margin (robot {q} {far.worst:.1f} deg), "
                f"first at t = {vs[0].start_s:.2f} s")
    if ref_beyond:
        return d, (what + ": the reference itself goes there (its sidecar's ROM report flags "
                   "it); rebuild it with --on-rom-violation clamp or scale before a patient "
                   "uses it")
    return d, (what + ": the reference stays inside, the robot overshoots it; lower the "
               "speed or check the gains")


def _deadline(v, violations) -> tuple[dict, str]:
    vs = [x for x in violations if x.kind == "deadline"]
    ticks = sum(x.end_tick - x.start_tick + 1 for x in vs)
    d = {"kind": "deadline", "joint": None, "missed_ticks": ticks,
         "overrun_max_s": max(x.worst for x in vs)} | _span(vs)
    return d, (f"{ticks} tick(s) missed their {1e3 * v.limit:g} ms deadline (the safe action "
               "was applied): the machine is too loaded for a real-time replay")


def _summary(status, violations, diagnosis, result, replayed_s, reference_s) -> str:
    if status == "safe":
        return (f"safe: {replayed_s:.2f} s of the {reference_s:.2f} s reference replayed "
                "without a violation")
    kinds = {}
    for v in violations:
        kinds.setdefault(v.kind, []).append(v.joint)
    parts = []
    for kind, joints in kinds.items():
        names = sorted({j for j in joints if j is not None}, key=JOINTS.index)
        parts.append(kind + (f" ({', '.join(names)})" if names else ""))
    causes = sorted({d["kind"] for d in diagnosis if d["kind"] in ("lag", "saturation",
                                                                     "rom")})
    why = f"; cause: {', '.join(causes)}" if causes else ""
    if status == "aborted":
        return (f"aborted: stopped at t = {result.stop.time_s:.2f} s of {reference_s:.2f} s: "
                f"{result.stop.message}{why}")
    return (f"NOT safe: {len(violations)} violation(s) over the {reference_s:.2f} s "
            f"reference: {', '.join(parts)}{why}")
