"""``gonioflow replay REF.csv --device fivebar``: a knee exercise replayed on the five-bar device.

The Reference's hip and knee (the leg's rho1 = 180 deg - q1, rho2 = -q2) become the device's
actuated joints Q1, Q2 (inverse kinematics, exact rates and accelerations through the heel's
Jacobian); the computed-torque controller on Q1, Q2 (the Nukawa's law, gains and options, on
the device's model, :func:`gonioflow.sim.fivebar_plant.replay_fivebar`) drives the device's
plant with the subject's passive leg (free knee). The supervisor checks, per tick, the
parallel-singularity, knee and workspace-boundary margins, the tracking error of the leg's hip
and knee flexion, their range of motion (the sidecar's, plus ``--rom-margin-deg``) and the
actuators' saturation (longer than ``--max-saturated-s``) against the geometry TOML's
``[dynamics] torque_limits_nm``; friction is the TOML's ``friction_nms_rad`` (default 0).

Writes ``DIR/trace.csv``, ``DIR/scores.json`` (with the verdict), ``DIR/joints.png``,
``DIR/torque.png``, ``DIR/margins.png`` and ``DIR/report.html``. Exit 0 safe, 1 not safe or
aborted (the outputs are the evidence), 2 bad input (nothing written).

With ``--plant tcp://HOST:PORT`` the device runs in a plant server (``gonioflow plant serve``),
the law tick by tick here (:func:`~gonioflow.sim.fivebar_plant.replay_fivebar_stepped`): the
trace is the in-process one to the bit; a server lost mid-run leaves the verdict ``aborted``.

The free-knee model refuses states within 0.1 deg of a straight knee (there a passive knee
cannot be held by the heel): replay a bent-knee exercise, e.g. the heel slide (exercise 6)
with its reference made with ``--start-pose`` at the exercise's first pose.
"""

from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click
import numpy as np

from gonioflow.errors import InputError

if TYPE_CHECKING:
    from gonioflow.replay.setup import ReplaySettings
    from gonioflow.sim.fivebar_model import FiveBarModel
    from gonioflow.sim.fivebar_plant import FiveBarReplay
    from gonioflow.trajectories.reference import Reference

#: What a five-bar replay folder holds.
FIVEBAR_REPLAY_FILES = ("trace.csv", "scores.json", "report.html", "joints.png", "torque.png",
                        "margins.png")
#: The supervisor's margins: parallel singularity and knee (deg), workspace boundary (m).
MIN_PARALLEL_DEG = 5.0
MIN_KNEE_DEG = 1.0
MIN_BOUNDARY_M = 0.01
SCHEMA = "gonioflow-fivebar-replay"
SCHEMA_VERSION = 1
TRACE_COLUMNS = ("time_s", "q1_ref_rad", "q2_ref_rad", "q1_rad", "q2_rad", "dq1_ref_rad_s",
                 "dq2_ref_rad_s", "dq1_rad_s", "dq2_rad_s", "tau1_nm", "tau2_nm",
                 "tau1_requested_nm", "tau2_requested_nm", "saturated1", "saturated2",
                 "parallel_margin_deg", "knee_margin_deg", "boundary_margin_chain1_m",
                 "boundary_margin_chain2_m", "hip_flexion_ref_deg", "hip_flexion_deg",
                 "knee_flexion_ref_deg", "knee_flexion_deg")
ADVICE = {
    "parallel_margin": "L3 and L4 come close to alignment: choose another L5, x or assembly "
                       "mode (gonioflow fivebar --check) or a smaller hip excursion",
    "knee_margin": "the knee comes close to straight or folded, where a passive knee cannot "
                   "be held: keep the knee bent (a straight knee needs the subject to hold it)",
    "boundary_margin": "a chain comes close to stretched or folded: the heel nears the "
                       "device's reach; check the subject's lengths and the geometry",
    "tracking": "the leg lags the reference: slow the exercise (--speed), raise --kp, or "
                "check the controller's model (--model-mass-error)",
    "rom": "the leg leaves the range of motion: check the reference's limits",
    "saturation": "an actuator saturates: raise torque_limits_nm in the geometry TOML if "
                  "the motors allow, or slow the exercise",
    "singularity": "the device reached a singularity and the replay stopped: the exercise "
                   "is not feasible on this device as set up",
}


@dataclass(frozen=True)
class FiveBarRun:
    """A five-bar replay with what the supervisor saw and the verdict."""

    result: FiveBarReplay
    supervision: dict
    leg: dict  # hip/knee flexion, desired and actual, deg (K + 1,)
    verdict: dict
    scores: dict


def controller_model_for(model: FiveBarModel, mass_error: float) -> FiveBarModel:
    """The controller's model: every mass (and so inertia) off by ``mass_error``.

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> round(controller_model_for(m, 0.2).segment_masses_kg[0] / m.segment_masses_kg[0], 9)
    1.2
    """
    if mass_error == 0.0:
        return model
    f = 1.0 + mass_error
    return model.with_params(
        link_masses_kg=tuple(v * f for v in model.link_masses_kg),
        link_inertias_kgm2=tuple(v * f for v in model.link_inertias_kgm2),
        segment_masses_kg=tuple(v * f for v in model.segment_masses_kg),
        segment_inertias_kgm2=tuple(v * f for v in model.segment_inertias_kgm2))


def reference_on_device(model: FiveBarModel, ref: Reference, *, source: str) -> tuple:
    """Q1, Q2 (rad), rates and accelerations of a Reference on the device, checked.

    Refused (InputError with the time): a heel out of reach or at a chain's workspace
    boundary, and a pose the free-knee model cannot evaluate (within its ``min_singular_deg``
    of the parallel singularity or of a straight or folded knee).
    """
    from gonioflow.cli.fivebar_device import actuated_from_leg, leg_from_robot, refusal
    from gonioflow.sim.errors import SimInputError

    hint = ("; the free-knee device cannot hold a straight knee: replay a bent-knee "
            "exercise (e.g. the heel slide, its reference made with --start-pose at the "
            "exercise's first pose)")
    leg = leg_from_robot(ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2)
    q, dq, ddq = actuated_from_leg(model, leg, time_s=ref.time_s, source=source)
    try:
        model.kinematics(q, dq)  # refuses the singular poses of the free knee
    except SimInputError as exc:
        raise refusal(exc, source, ref.time_s, hint) from None
    return q, dq, ddq


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles in (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def _spans(mask: np.ndarray):
    """``(first, last)`` index of each run of True."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], m.astype(np.int8), [0]])))
    return list(zip(edges[0::2], edges[1::2] - 1, strict=True))


def supervise_run(result: FiveBarReplay, *, backrest_deg: float, tolerance_deg: float,
                  rom_rad, rom_margin_deg: float, max_saturated_s: float,
                  ts_s: float) -> FiveBarRun:
    """The supervisor's checks, the scores and the verdict of a five-bar replay.

    Verdict: ``{"status": "safe"|"not_safe"|"aborted", "safe", "summary", "violations":
    [{"kind", "joint", "start_s", "end_s", "worst", "limit", "unit"}], "advice": [...]}``;
    every interval in which a check fails is one violation.
    """
    from gonioflow.sim.fivebar_plant import replay_scores, supervise

    sup = supervise(result, min_parallel_deg=MIN_PARALLEL_DEG, min_knee_deg=MIN_KNEE_DEG,
                    min_boundary_m=MIN_BOUNDARY_M, max_tracking_deg=tolerance_deg)
    m = result.model
    act = m.kinematics(result.q, result.dq)
    ref = m.kinematics(result.q_ref, result.dq_ref)
    offset = 180.0 - backrest_deg
    thigh_ref, thigh = _wrap(np.pi - ref["rho1_rad"]), _wrap(np.pi - act["rho1_rad"])  # robot q1
    leg = {"hip_flexion_ref_deg": np.degrees(thigh_ref) + offset,
           "hip_flexion_deg": np.degrees(thigh) + offset,
           "knee_flexion_ref_deg": np.degrees(ref["rho2_rad"]),
           "knee_flexion_deg": np.degrees(act["rho2_rad"])}
    t = result.time_s
    violations: list[dict] = []

    def add(kind, joint, mask, values, limit, unit, worst_is_min):
        for a, b in _spans(mask):
            seg = values[a:b + 1]
            worst = float(seg.min() if worst_is_min else seg.max())
            violations.append({"kind": kind, "joint": joint, "start_s": float(t[a]),
                               "end_s": float(t[b]), "worst": worst, "limit": float(limit),
                               "unit": unit})

    par, kn = sup["parallel_margin_deg"], sup["knee_margin_deg"]
    add("parallel_margin", "L3-L4", par < MIN_PARALLEL_DEG, par, MIN_PARALLEL_DEG, "deg", True)
    add("knee_margin", "knee", kn < MIN_KNEE_DEG, kn, MIN_KNEE_DEG, "deg", True)
    for j in range(2):
        bm = sup["boundary_margin_m"][:, j]
        add("boundary_margin", f"chain{j + 1}", bm < MIN_BOUNDARY_M, bm, MIN_BOUNDARY_M, "m",
            True)
    for joint in ("hip", "knee"):
        err = np.abs(sup[f"{joint}_error_deg"])
        add("tracking", joint, err > tolerance_deg, err, tolerance_deg, "deg", False)
    if rom_rad is not None:  # robot q1 = hip's thigh elevation, q2 = -knee flexion
        robot = {"hip": thigh, "knee": -act["rho2_rad"]}
        for j, joint in enumerate(("hip", "knee")):
            lo, hi = (math.degrees(v) for v in rom_rad[j])
            val = np.degrees(robot[joint])
            out = np.maximum(lo - val, val - hi)  # deg outside the range (<= 0 inside)
            add("rom", joint, out > rom_margin_deg, out, rom_margin_deg, "deg", False)
    limits = m.torque_limits_nm
    for j in range(2):
        req = np.abs(result.tau_requested[:, j])
        for a, b in _spans(result.saturated[:, j]):
            if (b - a + 1) * ts_s > max_saturated_s:
                violations.append({"kind": "saturation", "joint": f"Q{j + 1}",
                                   "start_s": float(t[a]), "end_s": float(t[b]),
                                   "worst": float(req[a:b + 1].max()),
                                   "limit": float(limits[j]), "unit": "N m"})
    if result.stopped_at is not None:
        violations.append({"kind": "singularity", "joint": "device",
                           "start_s": float(t[-1]), "end_s": float(t[-1]), "worst": None,
                           "limit": float(m.min_singular_deg), "unit": "deg"})
    violations.sort(key=lambda v: (v["start_s"], v["kind"]))
    status = ("aborted" if result.stopped_at is not None
              else "not_safe" if violations else "safe")
    kinds = sorted({v["kind"] for v in violations})
    if status == "safe":
        torque = (f"no saturation over {max_saturated_s:g} s" if any(
            math.isfinite(x) for x in limits) else "no torque limit to check (the geometry's "
            "[dynamics] torque_limits_nm gives none)")
        summary = (f"safe: {t[-1]:.2f} s replayed on the five-bar device; hip and knee within "
                   f"{tolerance_deg:g} deg, margins kept, {torque}")
    else:
        first = violations[0]
        summary = (f"aborted at t = {t[-1]:.3f} s: {result.stop_reason}" if status == "aborted"
                    else f"not safe: {len(violations)} violation(s) ({', '.join(kinds)}), the "
                    f"first {first['kind']} of {first['joint']} at t = {first['start_s']:.3f} s")
    verdict = {"status": status, "safe": status == "safe", "summary": summary,
               "violations": violations, "advice": [ADVICE[k] for k in kinds]}
    scores = replay_scores(result)
    return FiveBarRun(result, sup, leg, verdict, scores)


def trace_columns(run: FiveBarRun) -> dict[str, np.ndarray]:
    """The trace: one row per period (the torque held over it), ticks 0..K-1."""
    r, sup = run.result, run.supervision
    k = r.tau.shape[0]
    base = r.columns()
    cols = {"time_s": base["time_s"], "q1_ref_rad": base["q1_ref_rad"],
            "q2_ref_rad": base["q2_ref_rad"], "q1_rad": base["q1_rad"], "q2_rad": base["q2_rad"],
            "dq1_ref_rad_s": r.dq_ref[:k, 0], "dq2_ref_rad_s": r.dq_ref[:k, 1],
            "dq1_rad_s": base["dq1_rad_s"], "dq2_rad_s": base["dq2_rad_s"],
            **{n: base[n] for n in ("tau1_nm", "tau2_nm", "tau1_requested_nm",
                                    "tau2_requested_nm")},
            "saturated1": r.saturated[:, 0].astype(int),
            "saturated2": r.saturated[:, 1].astype(int),
            "parallel_margin_deg": sup["parallel_margin_deg"][:k],
            "knee_margin_deg": sup["knee_margin_deg"][:k],
            "boundary_margin_chain1_m": sup["boundary_margin_m"][:k, 0],
            "boundary_margin_chain2_m": sup["boundary_margin_m"][:k, 1],
            **{n: v[:k] for n, v in run.leg.items()}}
    return {n: cols[n] for n in TRACE_COLUMNS}


def trace_csv(run: FiveBarRun) -> str:
    """The trace as CSV text (time to 1 us, flags as 0/1, the rest to 1e-9)."""
    import io

    cols = trace_columns(run)
    names = list(cols)
    fmt = ["%.6f" if n == "time_s" else "%d" if n.startswith("saturated") else "%.9f"
           for n in names]
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    if cols["time_s"].size:
        np.savetxt(buf, np.column_stack([np.asarray(cols[n], float) for n in names]), fmt=fmt,
                   delimiter=",", newline="\n")
    return buf.getvalue()


def _legend(ax) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def plots(run: FiveBarRun, *, title: str) -> dict[str, bytes]:
    """joints.png, torque.png, margins.png (legends beside the axes, never over the data)."""
    from gonioflow.plotting import axes_title, png_bytes, pyplot

    plt = pyplot()
    r, sup, t = run.result, run.supervision, run.result.time_s
    out = {}
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for j in range(2):
        axes[0].plot(t, np.degrees(r.q_ref[:, j]), "--", color="0.5", lw=2.5,
                     label=f"Q{j + 1} desired")
        axes[0].plot(t, np.degrees(r.q[:, j]), color=f"C{j}", label=f"Q{j + 1} actual")
    for j, joint in enumerate(("hip", "knee")):
        axes[1].plot(t, run.leg[f"{joint}_flexion_ref_deg"], "--", color="0.5", lw=2.5,
                     label=f"{joint} desired")
        axes[1].plot(t, run.leg[f"{joint}_flexion_deg"], color=f"C{j + 2}",
                     label=f"{joint} actual")
        axes[2].plot(t, sup[f"{joint}_error_deg"], color=f"C{j + 2}",
                     label=f"{joint} error (desired - actual)")
    for ax, lab in zip(axes, ("actuated joint (deg)", "flexion (deg)", "error (deg)"),
                       strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _legend(ax)
    axes[2].set_xlabel("time (s)")
    axes_title(axes[0], f"{title}: five-bar actuators and the leg, desired and actual", fontsize=9)
    fig.tight_layout()
    out["joints.png"] = png_bytes(fig)

    fig, ax = plt.subplots(figsize=(10, 4))
    k = r.tau.shape[0]
    for j in range(2):
        ax.plot(t[:k], r.tau[:, j], label=f"tau{j + 1} applied")
        ax.plot(t[:k], r.tau_requested[:, j], ":", label=f"tau{j + 1} requested")
        lim = r.model.torque_limits_nm[j]
        if math.isfinite(lim):
            ax.axhline(lim, color="0.4", ls="--", lw=0.8, label=f"Q{j + 1} limit +/-{lim:g}")
            ax.axhline(-lim, color="0.4", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("torque (N m)")
    ax.grid(alpha=0.3)
    _legend(ax)
    axes_title(ax, f"{title}: actuator torques", fontsize=9)
    fig.tight_layout()
    out["torque.png"] = png_bytes(fig)

    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    axes[0].plot(t, sup["parallel_margin_deg"], label="parallel (L3-L4)")
    axes[0].plot(t, sup["knee_margin_deg"], label="knee")
    axes[0].axhline(MIN_PARALLEL_DEG, color="tab:blue", ls=":", lw=0.8,
                    label=f"parallel limit {MIN_PARALLEL_DEG:g}")
    axes[0].axhline(MIN_KNEE_DEG, color="tab:orange", ls=":", lw=0.8,
                    label=f"knee limit {MIN_KNEE_DEG:g}")
    axes[0].set_ylabel("margin (deg)")
    for j in range(2):
        axes[1].plot(t, sup["boundary_margin_m"][:, j], label=f"chain {j + 1}")
    axes[1].axhline(MIN_BOUNDARY_M, color="0.4", ls=":", lw=0.8,
                    label=f"limit {MIN_BOUNDARY_M:g} m")
    axes[1].set_ylabel("boundary margin (m)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend(ax)
    axes_title(axes[0], f"{title}: singularity and workspace margins", fontsize=9)
    fig.tight_layout()
    out["margins.png"] = png_bytes(fig)
    return out


def report_html(run: FiveBarRun, doc: dict, pngs: dict[str, bytes], *, title: str) -> str:
    """The self-contained report: the verdict banner, the plots, then the details."""
    from gonioflow import pages

    v = run.verdict
    items = [f"{x['kind']} of {x['joint']}: t = {x['start_s']:.2f}-{x['end_s']:.2f} s, worst "
             f"{pages.fmt(x['worst'])} {x['unit']} (limit {x['limit']:g})"
             for x in v["violations"][:20]]
    if len(v["violations"]) > 20:
        items.append(f"... and {len(v['violations']) - 20} more (scores.json)")
    body = [pages.banner("safe" if v["safe"] else "unsafe", v["summary"], items)]
    if v["advice"]:
        body.append("<ul>" + "".join(f"<li>{pages.escape(a)}</li>" for a in v["advice"])
                    + "</ul>")
    captions = {"joints.png": "Q1, Q2 and the leg's hip and knee flexion: desired and actual",
                "torque.png": "actuator torques, applied and requested",
                "margins.png": "singularity and workspace-boundary margins"}
    body += [pages.figure(n, pngs[n], caption=captions[n]) for n in pngs]
    body.append(pages.details("Scores", [pages.table(["score", "value"],
                                                     pages.flatten(doc["scores"]))]))
    body.append(pages.details("Device model and controller", [pages.table(
        ["parameter", "value"], pages.flatten({"model": doc["model"],
                                               "controller": doc["controller"]}))]))
    body.append(pages.details("Inputs", [pages.table(["input", "value"],
                                                     pages.flatten(doc["inputs"]))]))
    return pages.page(title, body)


def replay_fivebar_command(reference_csv: Path, out_dir: Path, settings: ReplaySettings, *,
                           geometry_path: Path | None, plant_url: str | None,
                           timeout_s: float, realtime: bool,
                           plant_address: tuple[str, int] | None = None) -> None:
    """The ``--device fivebar`` path of ``gonioflow replay`` (exits 0, 1 or 2).

    ``plant_address`` (parsed from ``plant_url``): the device in a plant server
    (``gonioflow plant serve``), driven tick by tick with the same law
    (:func:`~gonioflow.sim.fivebar_plant.replay_fivebar_stepped`): the trace is the
    in-process one to the bit. A server lost mid-run leaves the record (verdict
    ``aborted``, exit 1); one that cannot be reached or refuses the HELLO is one line, exit 2.
    """
    from gonioflow.atomic import write_bytes_atomic, write_text_atomic
    from gonioflow.cli.files import (
        read_reference,
        refuse_file_as_folder,
        refuse_overwriting_input,
    )
    from gonioflow.cli.fivebar_device import DEFAULT_SUBJECT_MASS_KG, load_device
    from gonioflow.jsonio import dumps
    from gonioflow.plotting import display_name
    from gonioflow.reference_io import sidecar_path
    from gonioflow.sim.errors import SimInputError
    from gonioflow.sim.fivebar_plant import replay_fivebar

    src = str(reference_csv)
    if realtime:
        raise InputError("--realtime", "is for the Nukawa plant; the five-bar replay runs "
                         "as fast as possible")
    if settings.foot_link_m is not None:
        raise InputError("--foot-link-m", "is the Nukawa's foot: the five-bar device has none")
    refuse_file_as_folder(out_dir)
    side_path = sidecar_path(reference_csv)
    inputs = [reference_csv, side_path] + ([geometry_path] if geometry_path else [])
    for name in FIVEBAR_REPLAY_FILES:
        refuse_overwriting_input(out_dir / name, *inputs)

    model = load_device(geometry_path, subject_mass_kg=settings.mass_kg, sex=settings.sex)
    if settings.friction_compensation and not any(model.friction_nms_rad):
        click.echo("note: --friction-compensation adds nothing here: the device's friction is "
                   "0 (the geometry's [dynamics] friction_nms_rad)")
    ref, facts = read_reference(reference_csv, dt_s=settings.ts_s)
    q, dq, ddq = reference_on_device(model, ref, source=src)
    controller_model = controller_model_for(model, settings.model_mass_error)
    law = dict(controller_model=controller_model, kp=settings.kp, td_s=settings.td_s,
               ts_s=settings.ts_s, friction_compensation=settings.friction_compensation)
    try:
        if plant_address is None:
            result = replay_fivebar(model, q, dq, ddq, **law)
        else:
            result = _replay_over_tcp(model, q, dq, ddq, law, plant_address, timeout_s)
    except SimInputError as exc:
        raise InputError(src, str(exc)) from None
    run = supervise_run(result, backrest_deg=ref.backrest_deg,
                        tolerance_deg=settings.path_tolerance_deg,
                        rom_rad=ref.position_limits_rad, rom_margin_deg=settings.rom_margin_deg,
                        max_saturated_s=settings.max_saturated_s, ts_s=settings.ts_s)
    loss = None
    if result.lost is not None:  # the plant server was lost mid-run: the record of it
        from dataclasses import replace

        from gonioflow.replay.abort import PlantLoss, aborted_verdict

        k = result.tau.shape[0]
        loss = PlantLoss.from_error(result.lost, k, float(result.time_s[k]),
                                    (*result.q[k], 0.0), (*result.dq[k], 0.0))
        run = replace(run, verdict=aborted_verdict(loss, run.verdict))
    geometry_bytes = geometry_path.read_bytes() if geometry_path else b""
    doc = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "device": "fivebar",
           "verdict": run.verdict,
           "completed": result.stopped_at is None and result.lost is None,
           "stop": None if result.stopped_at is None else {
               "tick": result.stopped_at, "time_s": float(result.time_s[-1]),
               "reason": result.stop_reason},
           "ts_s": settings.ts_s, "ticks": int(result.tau.shape[0]),
           "reference_ticks": int(q.shape[0] - 1), "scores": run.scores,
           "margins": {"least_parallel_deg": float(run.supervision["parallel_margin_deg"].min()),
                       "least_knee_deg": float(run.supervision["knee_margin_deg"].min()),
                       "least_boundary_m": [float(v) for v in
                                            run.supervision["boundary_margin_m"].min(axis=0)]},
           "saturated_ticks": [int(v) for v in result.saturated.sum(axis=0)],
           "controller": {"law": "computed torque on Q1, Q2", "mode": "full", "kp": settings.kp,
                          "td_s": settings.td_s, "model_mass_error": settings.model_mass_error,
                          "friction_compensation": settings.friction_compensation},
           "supervisor": {"path_tolerance_deg": settings.path_tolerance_deg,
                          "rom_margin_deg": settings.rom_margin_deg,
                          "max_saturated_s": settings.max_saturated_s,
                          "min_parallel_deg": MIN_PARALLEL_DEG, "min_knee_deg": MIN_KNEE_DEG,
                          "min_boundary_m": MIN_BOUNDARY_M},
           "model": model.to_dict(),
           "inputs": {"reference": {"file": reference_csv.name, "sha256": facts["sha256"],
                                    "sidecar": side_path.name,
                                    "backrest_deg": ref.backrest_deg},
                      "geometry": {"file": display_name(geometry_path) if geometry_path
                                   else "fivebar_default.toml (shipped)",
                                   "sha256": hashlib.sha256(geometry_bytes).hexdigest()
                                   if geometry_path else None},
                      "subject_mass_kg": DEFAULT_SUBJECT_MASS_KG if settings.mass_kg is None
                      else settings.mass_kg,
                      "subject_height_m": settings.height_m,
                      "transport": plant_url if plant_address else "in-process"}}
    title = f"Five-bar replay of {display_name(reference_csv)}"
    pngs = plots(run, title=display_name(reference_csv))
    html = report_html(run, doc, pngs, title=title)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "trace.csv", trace_csv(run))
    write_text_atomic(out_dir / "scores.json", dumps(doc, indent=2) + "\n")
    for name, png in pngs.items():
        write_bytes_atomic(out_dir / name, png)
    write_text_atomic(out_dir / "report.html", html)
    s = run.scores
    click.echo(f"five-bar: {result.tau.shape[0]} of {q.shape[0] - 1} ticks replayed; "
               f"normalized ISE deg^2: hip {s['ise_hip_deg2']:.3g}, knee "
               f"{s['ise_knee_deg2']:.3g}; max |tau| N m: {s['max_abs_tau1_nm']:.2f}, "
               f"{s['max_abs_tau2_nm']:.2f}; least margins: parallel "
               f"{doc['margins']['least_parallel_deg']:.1f} deg, knee "
               f"{doc['margins']['least_knee_deg']:.1f} deg")
    if settings.height_m is not None:
        click.echo(f"note: the device's subject has the geometry's thigh "
                   f"{model.geometry.thigh_m:g} m and leg {model.geometry.leg_m:g} m "
                   f"([subject]); --subject-height-m is not used for them", err=True)
    click.echo(f"verdict: {run.verdict['summary']}")
    click.echo(f"outputs in {out_dir}")
    if loss is not None:
        click.echo(f"aborted: the plant was lost ({loss.reason}): {loss.message}, at t = "
                   f"{loss.time_s:.3f} s (tick {loss.tick}); outputs in {out_dir}", err=True)
    if not run.verdict["safe"]:
        sys.exit(1)


def _replay_over_tcp(model: FiveBarModel, q, dq, ddq, law: dict,
                     address: tuple[str, int], timeout_s: float) -> FiveBarReplay:
    """The replay against the device in a plant server; refusals before the run one line."""
    from gonioflow.replay.tcp import PlantConnectionError, TcpFiveBarPlant
    from gonioflow.sim.fivebar_plant import DEFAULT_SUBSTEPS, replay_fivebar_stepped

    try:  # the whole device the replay would use in process goes in the HELLO
        plant = TcpFiveBarPlant(*address, model, ts_s=law["ts_s"], substeps=DEFAULT_SUBSTEPS,
                                timeout_s=timeout_s)
    except ValueError as exc:
        raise InputError("--plant", str(exc)) from None
    try:
        return replay_fivebar_stepped(plant, model, q, dq, ddq, **law)
    except PlantConnectionError as exc:  # before the first tick: nothing replayed
        raise InputError("--plant", str(exc)) from None
    finally:
        plant.close()
