"""``gonioflow fivebar``: a leg trajectory on the five-bar knee device of paper 001.

Input: an Angles CSV (``time_s, hip_flexion_deg, knee_flexion_deg, ...``) or a Reference CSV
(robot joint space: ``time_s, q1_rad, q2_rad, q3_rad`` and optionally ``dq1_rad_s, dq2_rad_s``,
other columns ignored) with its JSON sidecar ``REF.json`` (``{"backrest_deg": ...}``); they are
told apart by their columns. The heel follows from hip and knee (paper 001, eq. 6; the mapping
is in :mod:`gonioflow.trajectories.fivebar`), then the device's joints and margins from it.
Heel velocities come from the input's velocity columns when it has them, otherwise from
``numpy.gradient`` of the angles.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace
from pathlib import Path

import click
import numpy as np

from gonioflow.cli.files import load_geometry, read_input_text, refuse_overwriting_input, resolved
from gonioflow.cli.outputs import argmin_text, margins_text, write_fivebar
from gonioflow.errors import InputError

REFERENCE_COLUMNS = ("time_s", "q1_rad", "q2_rad", "q3_rad")  # a CSV with these: a Reference


@dataclass(frozen=True)
class LegInput:
    """The leg trajectory read from an input file, in the paper's rho angles (radians)."""

    kind: str  # "Angles CSV" or "Reference CSV"
    time_s: np.ndarray
    rho1: np.ndarray
    rho2: np.ndarray
    drho1: np.ndarray
    drho2: np.ndarray
    backrest_deg: float
    rates_from: str  # "velocity columns" or "finite differences"
    ddrho1: np.ndarray | None = None
    ddrho2: np.ndarray | None = None
    accelerations_from: str = "finite differences"


@click.command("fivebar")
@click.argument("file", type=click.Path(path_type=Path), required=False)
@click.option("--geometry", "geometry_path", type=click.Path(path_type=Path),
              help="Device geometry TOML ([device] l1_m..l5_m, x_m, mode_chain1, mode_chain2, "
                   "min_heel_y_m; [subject] thigh_m, leg_m; [dynamics] friction_nms_rad, "
                   "torque_limits_nm, link masses). Default: the shipped one "
                   "(Table II, L5 = 1.125 m, x = 0.45 m).")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="Five-bar CSV to write: time_s, xe_m, ye_m, q1..q4_rad, dq1_rad_s, "
                   "dq2_rad_s and the margins (with --dynamics: tau1_nm, tau2_nm, dq3_rad_s, "
                   "dq4_rad_s too). With --paper-example: the folder to write to.")
@click.option("--check", is_flag=True,
              help="With FILE: only report reachability and margins. Without FILE: which "
                   "subjects of paper 001's Table I the geometry serves for the paper's "
                   "exercises (exit 1 if not all), and a search of L5 and x if not. Writes "
                   "nothing.")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path),
              help="A PNG: the linkage at a few instants over the heel path; with --dynamics "
                   "Q1..Q4, their rates and tau1, tau2 over time (Figs. 4-5).")
@click.option("--dynamics", is_flag=True,
              help="Add the actuator torques tau1_nm, tau2_nm (inverse dynamics of the device "
                   "with the subject's leg, docs/fivebar.md) and the passive rates dq3_rad_s, "
                   "dq4_rad_s.")
@click.option("--knee", type=click.Choice(["free", "locked"]), default="free",
              show_default=True,
              help="With --dynamics: free (a passive subject; refused within 0.1 deg of a "
                   "straight knee) or locked (the subject holds the knee at the file's fixed "
                   "angle, as the paper's example).")
@click.option("--subject-mass-kg", type=float, default=None,
              help="With --dynamics or --paper-example: the subject's body mass, kg "
                   "[default: 70, paper 001 gives none]; segments by De Leva.")
@click.option("--paper-example", is_flag=True,
              help="Paper 001's example (Figs. 4-5): the 1.70 m subject, knee held straight, "
                   "hip 64 -> 0 deg (rho1 116 -> 180), into -o DIR: paper_example.csv and "
                   "paper_example.png.")
@click.option("--duration-s", type=float, default=10.0, show_default=True,
              help="With --paper-example: the motion's duration (the paper's is not "
                   "recoverable).")
@click.option("--search/--no-search", default=True, show_default=True,
              help="With --check and no FILE: search L5 and x when the geometry does not "
                   "serve the whole range.")
@click.option("--thigh-m", type=float, help="Subject's thigh length (hip to knee), m "
              "[default: the geometry's, else 0.458].")
@click.option("--leg-m", type=float, help="Subject's leg length (knee to heel), m "
              "[default: the geometry's, else 0.386].")
@click.option("--backrest-deg", type=float,
              help="Backrest of an Angles CSV's session (180 lying, 165 reclined); needed "
                   "for an Angles CSV (the thigh's elevation on the bed is hip flexion minus "
                   "180 - backrest). A Reference gives its own in its sidecar.")
@click.option("--min-margin-m", type=float, default=0.01, show_default=True,
              help="Refuse a heel closer than this to a chain's workspace boundary.")
@click.option("--min-parallel-deg", type=float, default=5.0, show_default=True,
              help="Refuse L3 and L4 closer than this to alignment (parallel singularity).")
def fivebar(file: Path | None, geometry_path: Path | None, output: Path | None, check: bool,
            plot_path: Path | None, dynamics: bool, knee: str, subject_mass_kg: float | None,
            paper_example: bool, duration_s: float, search: bool, thigh_m: float | None,
            leg_m: float | None, backrest_deg: float | None, min_margin_m: float,
            min_parallel_deg: float) -> None:
    """Heel path, joint angles Q1..Q4, actuated rates and singularity margins of FILE.

    FILE is an Angles CSV or a Reference CSV (with REF.json beside it). Exits 2 without writing
    anything when a sample is out of reach, below the bed, or too close to a singularity.
    --dynamics adds the actuator torques. Without FILE: --check reports the design range
    (Table I's subjects), --paper-example -o DIR writes the paper's example with its plots.
    """
    from gonioflow.trajectories import fivebar as fb

    if not (math.isfinite(min_margin_m) and min_margin_m >= 0):
        raise InputError("--min-margin-m", f"must be a finite distance >= 0 m, not {min_margin_m}")
    if not (math.isfinite(min_parallel_deg) and 0 <= min_parallel_deg < 90):
        raise InputError("--min-parallel-deg", f"must be in 0..90 deg, not {min_parallel_deg}")
    for option, value in (("--thigh-m", thigh_m), ("--leg-m", leg_m)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(option, f"must be a length above 0 m, not {value}")
    if paper_example:
        if file is not None or check or plot_path is not None or dynamics:
            raise InputError("--paper-example", "runs on its own: give only -o DIR (and "
                             "--geometry, --subject-mass-kg, --duration-s)")
        if output is None:
            raise InputError("--paper-example", "give -o DIR, the folder to write to")
        _paper_example(output, geometry_path, subject_mass_kg, duration_s, thigh_m, leg_m)
        return
    if file is None:
        if not check:
            raise InputError("fivebar", "give FILE (an Angles or Reference CSV), --check "
                             "(the design range) or --paper-example -o DIR")
        if output is not None or plot_path is not None or dynamics:
            raise InputError("--check", "only reports: drop -o, --plot and --dynamics")
        _design_range(geometry_path, min_margin_m, min_parallel_deg, search=search)
        return
    if check and (output is not None or plot_path is not None or dynamics):
        raise InputError(str(file), "--check only reports: drop -o, --plot and --dynamics")
    if not check and output is None and plot_path is None:
        raise InputError(str(file), "nothing to do: give -o FIVEBAR.csv, --plot or --check")
    if output is not None and output.suffix.lower() != ".csv":
        raise InputError(str(output), "the five-bar output must be a .csv file")
    if plot_path is not None and plot_path.suffix.lower() != ".png":
        raise InputError(str(plot_path), "the plot must be a .png file")
    if output is not None and plot_path is not None and resolved(output) == resolved(plot_path):
        raise InputError(str(output), "-o and --plot are the same file")
    if not dynamics and (knee != "free" or subject_mass_kg is not None):
        raise InputError(str(file), "--knee and --subject-mass-kg are for --dynamics")
    inputs = [file, file.with_suffix(".json")] + ([geometry_path] if geometry_path else [])
    for out in (output, plot_path):
        if out is not None:
            refuse_overwriting_input(out, *inputs)

    geometry = load_geometry(geometry_path)
    geometry = geometry.with_subject(thigh_m=thigh_m, leg_m=leg_m)
    model = None
    if dynamics:
        from gonioflow.cli.fivebar_device import load_device

        model = load_device(geometry_path, thigh_m=thigh_m, leg_m=leg_m,
                            subject_mass_kg=subject_mass_kg)
    leg = read_leg_input(file, backrest_deg=backrest_deg, accelerations=dynamics)

    xe, ye = fb.heel_position(leg.rho1, leg.rho2, geometry)
    vx, vy = fb.heel_velocity(leg.rho1, leg.rho2, leg.drho1, leg.drho2, geometry)
    try:
        traj = fb.solve_trajectory(leg.time_s, xe, ye, vx, vy, geometry,
                                   min_margin_m=min_margin_m, min_parallel_deg=min_parallel_deg)
    except fb.FiveBarError as exc:
        where = f"t = {exc.time_s:.3f} s" if exc.time_s is not None else None
        raise InputError(str(file), str(exc), where) from None

    if check:
        click.echo(check_report(file, leg, geometry, traj, min_margin_m, min_parallel_deg))
        return
    import os

    from gonioflow.atomic import OutputSet
    from gonioflow.plotting import display_name

    roots = [p.absolute().parent for p in (output, plot_path) if p is not None]
    if not roots:
        return
    if model is not None:
        dyn = leg_dynamics(model, leg, knee=knee, source=str(file))
        png = dynamics_png(leg.time_s, dyn["q"], dyn["dq"], dyn["tau"],
                           title=display_name(file), note=_model_note(model, knee)
                           ) if plot_path else None
    else:
        png = fivebar_png(traj, geometry, leg.rho1, title=display_name(file)) \
            if plot_path else None
    with OutputSet(os.path.commonpath(roots)) as outs:  # the CSV and its plot, or none
        if output is not None and model is not None:
            cols = {**traj.columns(), **{k: dyn["columns"][k] for k in DYNAMICS_COLUMNS}}
            outs.write_text(output, format_columns(cols))
            click.echo(f"{traj.time_s.size} rows written to {output} ({leg.kind}, heel rates "
                       f"from {leg.rates_from}, accelerations from {leg.accelerations_from}); "
                       + margins_text(traj))
            click.echo(torque_text(leg.time_s, dyn["tau"]) + f"; {_model_note(model, knee)}")
        elif output is not None:
            write_fivebar(traj, output, kind=leg.kind, rates_from=leg.rates_from, outs=outs)
        if png is not None:
            outs.write_bytes(plot_path, png)
            click.echo(f"plot written to {plot_path}")


#: The columns ``--dynamics`` adds to the five-bar CSV.
DYNAMICS_COLUMNS = ("tau1_nm", "tau2_nm", "dq3_rad_s", "dq4_rad_s")
#: The columns of ``--paper-example``'s CSV.
EXAMPLE_COLUMNS = ("time_s", "rho1_rad", "q1_rad", "q2_rad", "q3_rad", "q4_rad", "dq1_rad_s",
                   "dq2_rad_s", "dq3_rad_s", "dq4_rad_s", "tau1_nm", "tau2_nm",
                   "parallel_margin_rad")


def _model_note(model, knee: str) -> str:
    seg = model.segment_masses_kg
    mass = model.source.split(" of ")[-1].split(")")[0] if " of " in model.source else "?"
    fr = model.friction_nms_rad
    return (f"knee {knee}; thigh {model.geometry.thigh_m:g} m, leg {model.geometry.leg_m:g} m, "
            f"{mass} (segments {seg[0]:.2f}, {seg[1]:.2f} kg); friction {fr[0]:g}, "
            f"{fr[1]:g} N m s/rad")


def leg_dynamics(model, leg: LegInput, *, knee: str, source: str) -> dict:
    """Q1..Q4, their rates and the torques of a leg's motion (``--dynamics``).

    ``knee="locked"``: the file's knee must be fixed (within 1e-6 rad); it is locked there.
    """
    from gonioflow.cli.fivebar_device import actuated_from_leg, refusal
    from gonioflow.sim.errors import SimInputError
    from gonioflow.sim.fivebar_model import dynamics_columns

    t = leg.time_s
    hint = ("; for a knee the subject holds straight use --knee locked" if knee == "free"
            else "")
    if knee == "locked":
        spread = float(np.max(leg.rho2) - np.min(leg.rho2))
        if spread > 1e-6:
            raise InputError(source, f"--knee locked needs a fixed knee: its flexion spans "
                             f"{math.degrees(spread):.3f} deg")
        zero = np.zeros_like(t)
        parts = (leg.rho1, np.full_like(t, float(np.mean(leg.rho2))), leg.drho1, zero,
                 leg.ddrho1, zero)
    else:
        parts = (leg.rho1, leg.rho2, leg.drho1, leg.drho2, leg.ddrho1, leg.ddrho2)
    q, dq, ddq = actuated_from_leg(model, parts, time_s=t, source=source, hint=hint)
    try:
        if knee == "locked":
            tau = model.inverse_dynamics(q, dq, ddq, knee="locked",
                                         locked_knee_rad=float(np.mean(leg.rho2)))
            kin = model.kinematics(q, dq, leg=False)
            cols = {"tau1_nm": tau[:, 0], "tau2_nm": tau[:, 1], "dq3_rad_s": kin["dq3_rad_s"],
                    "dq4_rad_s": kin["dq4_rad_s"]}
        else:
            cols = dynamics_columns(model, q, dq, ddq)
            kin = model.kinematics(q, dq, leg=False)
    except SimInputError as exc:
        raise refusal(exc, source, t, hint) from None
    return {"q": np.column_stack([q, kin["q3_rad"], kin["q4_rad"]]),
            "dq": np.column_stack([dq, kin["dq3_rad_s"], kin["dq4_rad_s"]]),
            "tau": np.column_stack([cols["tau1_nm"], cols["tau2_nm"]]), "columns": cols}


def format_columns(cols: dict) -> str:
    """A CSV of named columns: time to 1 us, everything else to 1e-9."""
    names = list(cols)
    formats = ["%.6f" if n == "time_s" else "%.9f" for n in names]
    table = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, table, fmt=formats, delimiter=",", newline="\n")
    return buf.getvalue()


def torque_text(t: np.ndarray, tau: np.ndarray) -> str:
    """``tau1 a..b N m (max |tau| c at t = ... s), tau2 ...``."""
    parts = []
    for j in range(2):
        i = int(np.argmax(np.abs(tau[:, j])))
        parts.append(f"tau{j + 1} {tau[0, j]:.2f} -> {tau[-1, j]:.2f} N m (max |tau| "
                     f"{abs(tau[i, j]):.2f} at t = {t[i]:.3f} s)")
    return "torques: " + ", ".join(parts)


def _paper_example(out_dir: Path, geometry_path: Path | None, mass: float | None,
                   duration_s: float, thigh_m: float | None, leg_m: float | None) -> None:
    from gonioflow.cli.files import refuse_file_as_folder
    from gonioflow.cli.fivebar_device import load_device, refusal
    from gonioflow.robot import MAX_MOTION_S
    from gonioflow.sim.errors import SimInputError
    from gonioflow.sim.fivebar_model import paper_example
    from gonioflow.trajectories.fivebar import PAPER_LEG_M, PAPER_THIGH_M

    if not (math.isfinite(duration_s) and 0 < duration_s <= MAX_MOTION_S):
        raise InputError("--duration-s", f"must be a duration above 0 s and at most "
                         f"{MAX_MOTION_S:g} s (an hour), not {duration_s:g}")
    refuse_file_as_folder(out_dir)
    model = load_device(geometry_path, thigh_m=thigh_m or PAPER_THIGH_M,
                        leg_m=leg_m or PAPER_LEG_M, subject_mass_kg=mass)
    n = int(round(duration_s / 0.02)) + 1
    try:
        ex = paper_example(model, duration_s=duration_s, n=max(n, 51))
    except SimInputError as exc:
        raise refusal(exc, str(geometry_path or "the shipped geometry"), None) from None
    cols = {"time_s": ex.time_s, "rho1_rad": ex.rho1_rad,
            **{f"q{j + 1}_rad": ex.q_rad[:, j] for j in range(4)},
            **{f"dq{j + 1}_rad_s": ex.dq_rad_s[:, j] for j in range(4)},
            "tau1_nm": ex.tau_nm[:, 0], "tau2_nm": ex.tau_nm[:, 1],
            "parallel_margin_rad": ex.parallel_margin_rad}
    note = _model_note(model, "locked straight")
    png = dynamics_png(ex.time_s, ex.q_rad, ex.dq_rad_s, ex.tau_nm,
                       title="paper 001's example (Figs. 4-5)", note=note)
    from gonioflow.atomic import OutputSet

    with OutputSet(out_dir) as outs:  # both files, or neither
        outs.write_text(out_dir / "paper_example.csv", format_columns(cols))
        outs.write_bytes(out_dir / "paper_example.png", png)
    click.echo(f"paper 001's example: rho1 116 -> 180 deg over {duration_s:g} s, "
               f"{ex.time_s.size} rows; " + note)
    click.echo(torque_text(ex.time_s, ex.tau_nm))
    q = np.degrees(ex.q_rad)
    click.echo("Q1..Q4 deg: start " + ", ".join(f"{v:.1f}" for v in q[0]) + "; end "
               + ", ".join(f"{v:.1f}" for v in q[-1])
               + f"; least parallel margin {np.degrees(ex.parallel_margin_rad.min()):.1f} deg")
    click.echo(f"written to {out_dir}: paper_example.csv, paper_example.png")


def _design_range(geometry_path: Path | None, min_margin_m: float, min_parallel_deg: float,
                  *, search: bool) -> None:
    import sys

    from gonioflow.trajectories.fivebar_range import (
        SEARCH_L5_M,
        SEARCH_X_M,
        TABLE_I_LEG_M,
        TABLE_I_THIGH_M,
        check_design_range,
        search_geometry,
    )

    geometry = load_geometry(geometry_path)
    source = str(geometry_path) if geometry_path else "the shipped geometry"
    report = check_design_range(geometry, min_margin_m=min_margin_m,
                                min_parallel_deg=min_parallel_deg)
    click.echo(f"design range of {source} ({geometry_text(geometry)}): Table I's subjects "
               f"(thigh {TABLE_I_THIGH_M[0]:g}-{TABLE_I_THIGH_M[1]:g} m, leg "
               f"{TABLE_I_LEG_M[0]:g}-{TABLE_I_LEG_M[1]:g} m, 3 x 3 grid), margins "
               f"{min_margin_m:g} m and {min_parallel_deg:g} deg")
    click.echo(range_table(report.rows))
    served = sum(r.served for r in report.rows)
    click.echo(f"served: {served} of {len(report.rows)}")
    if report.served_all:
        return
    if search:
        found = search_geometry(geometry, min_margin_m=min_margin_m,
                                min_parallel_deg=min_parallel_deg)
        best = found["report"]
        n_best = sum(r.served for r in best.rows)
        click.echo(f"search: L5 {SEARCH_L5_M[0]:g}-{SEARCH_L5_M[-1]:g} m, x "
                   f"{SEARCH_X_M[0]:g}-{SEARCH_X_M[-1]:g} m, 0.05 m steps, four modes "
                   f"({found['candidates']} geometries): best {geometry_text(found['best'])} "
                   f"serves {n_best} of {len(best.rows)}")
        if found["served_all"]:
            click.echo("that geometry serves the whole range: put its l5_m, x_m and modes in "
                       "a geometry file")
        else:
            worst = min(r.min_boundary_margin_m for r in best.rows)
            click.echo(f"no L5 and x serve the whole range with these link lengths: the worst "
                       f"subject is out of reach by {-worst:.3f} m at best"
                       if worst < 0 else "no L5 and x serve the whole range with these link "
                       "lengths (margins)")
    click.echo(reach_bound_text(geometry, min_margin_m))
    sys.exit(1)


def geometry_text(g) -> str:
    """``L5 = ... m, x = ... m, modes +1, -1``."""
    return (f"L5 = {g.l5_m:g} m, x = {g.x_m:g} m, modes {g.mode_chain1:+d}, "
            f"{g.mode_chain2:+d}")


def reach_bound_text(g, min_margin_m: float) -> str:
    """Why a raise of the straight leg to 64 deg needs L2 + L4 above the heel's height."""
    from gonioflow.trajectories.fivebar_range import TABLE_I_LEG_M, TABLE_I_THIGH_M

    rise = math.sin(math.radians(64.0))
    longest = TABLE_I_THIGH_M[1] + TABLE_I_LEG_M[1]
    reach = g.l2_m + g.l4_m
    return (f"the example raises the straight leg to 64 deg: the heel rises to (thigh + leg) "
            f"sin 64 deg, chain 2 reaches at most L2 + L4 = {reach:.4f} m above its base, so "
            f"thigh + leg <= {(reach - min_margin_m) / rise:.3f} m with the {min_margin_m:g} m "
            f"margin; Table I's longest leg ({longest:.3f} m) needs "
            f"{longest * rise + min_margin_m:.3f} m, {longest * rise + min_margin_m - reach:.3f}"
            f" m more than L2 + L4")


def range_table(rows) -> str:
    """The design-range rows as aligned text."""
    head = ("thigh_m", "leg_m", "exercise", "served", "min_boundary_margin_m",
            "min_parallel_margin_deg", "reason")
    body = [(f"{r.thigh_m:.4f}", f"{r.leg_m:.4f}", r.exercise, "yes" if r.served else "no",
             f"{r.min_boundary_margin_m:.3f}", f"{r.min_parallel_margin_deg:.1f}",
             r.reason.split(":")[0] if r.reason else "") for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    lines = ["  ".join(v.ljust(w) for v, w in zip(line, widths, strict=True)).rstrip()
             for line in (head, *body)]
    return "\n".join(lines)


def _header(text: str) -> list[str]:
    first = text.splitlines()[0] if text.strip() else ""
    return [c.strip() for c in next(csv.reader([first]), [])]


def read_leg_input(path: Path, *, backrest_deg: float | None,
                   accelerations: bool = False) -> LegInput:
    """Read an Angles CSV or a Reference CSV (+ sidecar) as rho angles and their rates.

    ``accelerations``: the rho accelerations too, from the file's acceleration columns
    (``*_dps2``, ``ddq*_rad_s2``) when it has them, else finite differences of the rates.
    """
    from gonioflow.reference_io import check_backrest_deg
    from gonioflow.trajectories.fivebar import rho_from_anatomical

    reference = path.suffix.lower() in (".parquet", ".mat", ".json")  # reference's others
    if not reference:
        text = read_input_text(path)
        reference = any(c in _header(text) for c in REFERENCE_COLUMNS[1:])
    if reference:  # read and checked as replay reads it: one reader for the file kind
        if backrest_deg is not None:
            raise InputError(str(path), "--backrest-deg is for an Angles CSV: a Reference "
                             "gives backrest_deg in its sidecar")
        return _read_reference_file(path, accelerations=accelerations)
    from gonioflow.angles_csv import parse_angles_csv

    frame = parse_angles_csv(text, source=str(path))
    if backrest_deg is None:
        raise InputError(str(path), "an Angles CSV does not say the posture: give "
                         "--backrest-deg (180 lying, 165 reclined as in the heel slide)")
    backrest = backrest_deg
    check_backrest_deg(backrest, "--backrest-deg")
    t = frame["time_s"].to_numpy()
    rho1, rho2 = rho_from_anatomical(frame["hip_flexion_deg"].to_numpy(),
                                     frame["knee_flexion_deg"].to_numpy(), backrest_deg=backrest)
    if {"hip_flexion_dps", "knee_flexion_dps"} <= set(frame.columns):
        drho1 = -np.radians(frame["hip_flexion_dps"].to_numpy())
        drho2 = np.radians(frame["knee_flexion_dps"].to_numpy())
        rates = "velocity columns"
    else:
        drho1, drho2 = np.gradient(rho1, t), np.gradient(rho2, t)
        rates = "finite differences"
    leg = LegInput("Angles CSV", t, rho1, rho2, drho1, drho2, backrest, rates)
    if not accelerations:
        return leg
    if {"hip_flexion_dps2", "knee_flexion_dps2"} <= set(frame.columns):
        return replace(leg, ddrho1=-np.radians(frame["hip_flexion_dps2"].to_numpy()),
                       ddrho2=np.radians(frame["knee_flexion_dps2"].to_numpy()),
                       accelerations_from="acceleration columns")
    return _differenced(leg)


def _differenced(leg: LegInput) -> LegInput:
    """The accelerations as finite differences of the rates (numpy.gradient)."""
    return replace(leg, ddrho1=np.gradient(leg.drho1, leg.time_s),
                   ddrho2=np.gradient(leg.drho2, leg.time_s),
                   accelerations_from="finite differences")


def _read_reference_file(path: Path, *, accelerations: bool = False) -> LegInput:
    """A reference in any format ``gonioflow reference`` writes, with its sidecar, checked.

    Read and checked by the reader ``gonioflow replay`` uses (its columns, values, sidecar and
    range of motion); only the replay's period (0.02 s) is not asked of it: the five-bar's
    kinematics hold at any sampling.
    """
    from gonioflow.cli.files import read_reference
    from gonioflow.reference_io import check_backrest_deg
    from gonioflow.trajectories.fivebar import rho_from_anatomical
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    ref, facts = read_reference(path)
    backrest = ref.backrest_deg
    if backrest is None:
        raise InputError(facts["sidecar"], "needs a number backrest_deg")
    check_backrest_deg(backrest, facts["sidecar"])
    q = np.degrees(ref.q_rad)
    hip, knee, _ = robot_to_anatomical_deg(q[:, 0], q[:, 1], q[:, 2], backrest_deg=backrest)
    rho1, rho2 = rho_from_anatomical(hip, knee, backrest_deg=backrest)
    # hip flexion rate = dq1, knee flexion rate = -dq2 (posture mapping); rho1 = 180 deg - q1,
    # rho2 = -q2
    kind = "CSV" if path.suffix.lower() == ".csv" else path.suffix.lower()[1:]
    leg = LegInput(f"Reference {kind}", ref.time_s, rho1, rho2, -ref.dq_rad_s[:, 0],
                   -ref.dq_rad_s[:, 1], backrest, "velocity columns")
    if accelerations:
        leg = replace(leg, ddrho1=-ref.ddq_rad_s2[:, 0], ddrho2=-ref.ddq_rad_s2[:, 1],
                      accelerations_from="acceleration columns")
    return leg


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------


def check_report(file: Path, leg: LegInput, geometry, traj, min_margin_m: float,
                 min_parallel_deg: float) -> str:
    """The lines ``--check`` prints: reachability, least margins, worst conditioning."""
    t = traj.time_s
    worst = int(np.argmax(traj.condition_number))
    return "\n".join([
        f"{file}: reachable, {t.size} samples, t = {t[0]:.3f}..{t[-1]:.3f} s ({leg.kind}, "
        f"backrest {leg.backrest_deg:g} deg, thigh {geometry.thigh_m:g} m, leg "
        f"{geometry.leg_m:g} m)",
        f"heel x {traj.xe_m.min():.3f}..{traj.xe_m.max():.3f} m, "
        f"y {traj.ye_m.min():.3f}..{traj.ye_m.max():.3f} m",
        "boundary margin: chain 1 " + argmin_text(traj.boundary_margin_m[:, 0], t)
        + ", chain 2 " + argmin_text(traj.boundary_margin_m[:, 1], t)
        + f" (limit {min_margin_m:g} m)",
        "parallel margin: " + argmin_text(traj.parallel_margin_rad, t, 180.0 / math.pi, "deg",
                                           2) + f" (limit {min_parallel_deg:g} deg)",
        f"condition number: max {traj.condition_number[worst]:.2f} at t = {t[worst]:.3f} s",
    ])


def _spread_instants(xe: np.ndarray, ye: np.ndarray, count: int) -> np.ndarray:
    """Samples spread over the heel's excursion (the first at each fraction of its reach).

    The first samples at 0, 1/(count-1), ..., 1 of the largest distance from the first heel.
    """
    dist = np.hypot(xe - xe[0], ye - ye[0])
    far = int(np.argmax(dist))
    if dist[far] == 0.0:
        return np.array([0])
    picks = [int(np.argmax(dist[: far + 1] >= f * dist[far] - 1e-12))
             for f in np.linspace(0.0, 1.0, count)]
    return np.unique(picks)


def fivebar_png(traj, geometry, rho1: np.ndarray, *, title: str, instants: int = 5) -> bytes:
    """PNG bytes: the heel path, and the linkage and the leg at a few instants over it."""
    from gonioflow.plotting import axes_title, png_bytes, pyplot

    plt = pyplot()
    g = geometry
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.plot(traj.xe_m, traj.ye_m, color="0.3", lw=1.0, label="heel path")
    ax.plot([0.0, g.l5_m], [0.0, 0.0], color="k", lw=3, label="base L5")
    ax.plot([0.0, g.l5_m], [0.0, 0.0], "ks", ms=7)
    picks = _spread_instants(traj.xe_m, traj.ye_m, instants)
    colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, picks.size))
    hip = np.array([g.l6_m, 0.0])
    for i, color in zip(picks, colors, strict=True):
        q1, q2 = traj.q_rad[i, 0], traj.q_rad[i, 1]
        heel = np.array([traj.xe_m[i], traj.ye_m[i]])
        e1 = g.l1_m * np.array([np.cos(q1), np.sin(q1)])
        e2 = np.array([g.l5_m, 0.0]) + g.l2_m * np.array([np.cos(q2), np.sin(q2)])
        ax.plot([0.0, e1[0], heel[0]], [0.0, e1[1], heel[1]], "-o", color=color, lw=2, ms=4,
                label=f"t = {traj.time_s[i]:.2f} s")
        ax.plot([g.l5_m, e2[0], heel[0]], [0.0, e2[1], heel[1]], "-o", color=color, lw=2, ms=4)
        knee = hip + g.thigh_m * np.array([np.cos(rho1[i]), np.sin(rho1[i])])
        ax.plot([hip[0], knee[0], heel[0]], [hip[1], knee[1], heel[1]], color=color, lw=5,
                alpha=0.25)
    ax.plot(*hip, "o", color="tab:red", ms=8, label="hip")
    ax.axhline(g.min_heel_y_m, color="tab:brown", ls=":", lw=1, label="lowest heel allowed")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    # beside the axes, never over the linkage
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    axes_title(ax, f"{title}: five-bar linkage (thin) and leg (wide)\n" + margins_text(traj),
                   fontsize=9)
    fig.tight_layout()
    return png_bytes(fig)


def dynamics_png(time_s: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, *,
                 title: str, note: str = "") -> bytes:
    """PNG bytes: Q1..Q4 (deg), their rates (deg/s) and tau1, tau2 (N m) over time.

    The paper's Figs. 4 (joint angles and rates) and 5 (torques); legends beside the axes.
    """
    from gonioflow.plotting import axes_title, png_bytes, pyplot

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    names = ("Q1", "Q2", "Q3", "Q4")
    for j, name in enumerate(names):
        axes[0].plot(time_s, np.degrees(q[:, j]), label=name)
        axes[1].plot(time_s, np.degrees(dq[:, j]), label=f"d{name}/dt")
    for j in range(2):
        axes[2].plot(time_s, tau[:, j], label=f"tau{j + 1}")
    axes[2].axhline(0.0, color="0.6", lw=0.8)
    for ax, label in zip(axes, ("angle (deg)", "rate (deg/s)", "torque (N m)"), strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    axes[2].set_xlabel("time (s)")
    axes_title(axes[0], f"{title}: five-bar joints and actuator torques"
                        + (f"\n{note}" if note else ""), fontsize=9)
    fig.tight_layout()
    return png_bytes(fig)
