"""``gonioflow validate-model``: the paper's Table 5 trials, run on the simulated plant."""

from __future__ import annotations

import math
from pathlib import Path

import click

from gonioflow.errors import InputError
from gonioflow.jsonio import dumps
from gonioflow.robot import MAX_MOTION_S as MAX_DURATION_S

JOINT_NAMES = ("hip", "knee", "ankle")


@click.command("validate-model")
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path),
              help="Folder for a plot per trial (<trial>.png: joint angles against time).")
@click.option("--duration-s", type=float, default=10.0, show_default=True,
              help="Length of each hold, s (at least one 0.02 s period, at most 3600; under "
                   "about 0.3 s a falling leg has not fallen 10 deg yet, so B, D and E do not "
                   "count as fallen and the command exits 1).")
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON (stable keys).")
def validate_model(out_dir: Path | None, duration_s: float, as_json: bool) -> None:
    """Run the eleven model-validation trials of the paper's Table 5 and compare.

    Table 1's plant holds its initial posture under the computed-torque controller with parts
    switched off (Tu all, 0 none, Gc gravity, Vc Coriolis, Mc inertia feed-forward). Printed per
    trial: normalized ISE per joint ((1/T) * integral of e^2 dt, deg^2), whether a motor
    saturated, and whether the leg held (error under 1 deg on every joint throughout), fell (over
    10 deg on a joint) or drifted in between, beside Table 5's figures. Exits 1 if an outcome
    differs from the paper's.
    """
    from gonioflow.sim import NukawaModel
    from gonioflow.sim.integrate import DEFAULT_TS_S, substeps_for
    from gonioflow.sim.validation import FALL_THRESHOLD_DEG, HOLD_TOLERANCE_DEG, run_table5

    if not (math.isfinite(duration_s) and DEFAULT_TS_S <= duration_s <= MAX_DURATION_S):
        raise InputError("--duration-s", f"must be a number of seconds from {DEFAULT_TS_S:g} "
                         f"(one period) to {MAX_DURATION_S:g}, got {duration_s:g}")
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "exists and is not a folder")
    plant = NukawaModel.table1()
    results = run_table5(plant=plant, duration_s=duration_s)
    n_periods = results[0].run.time_s.size - 1
    header = {"parameters": plant.to_dict(), "controller_model": "exact (the plant's)",
              "duration_s": n_periods * DEFAULT_TS_S, "ts_s": DEFAULT_TS_S,
              "substeps": substeps_for(plant, DEFAULT_TS_S),
              "hold_tolerance_deg": HOLD_TOLERANCE_DEG, "fall_threshold_deg": FALL_THRESHOLD_DEG}
    pngs = {r.trial.name: _trial_png(r) for r in results} if out_dir is not None else {}
    matched = sum(r.matches_paper for r in results)
    if as_json:
        click.echo(dumps(header | {"trials": [r.to_dict() for r in results],
                                        "outcomes_matching_paper": matched,
                                        "all_match": matched == len(results)}, indent=2))
    else:
        click.echo(_format_table(results, header))
    if pngs:
        from gonioflow.atomic import write_bytes_atomic

        for name, png in pngs.items():
            write_bytes_atomic(out_dir / f"{name}.png", png)
        if not as_json:
            click.echo(f"{len(pngs)} plots written to {out_dir}")
    if matched != len(results):  # printed "error: ..." on stderr, exit code 1
        raise click.ClickException(f"{len(results) - matched} of {len(results)} outcomes "
                                   "differ from Table 5")


def _g(value: float) -> str:
    """A figure in at most 9 characters (4 significant digits, as Table 5 prints them)."""
    return "0" if value == 0 else f"{value:.4g}"


def _format_table(results, header: dict) -> str:
    from gonioflow.sim.controller import MODES

    rows = [
        f"Table 5 model validation of the plant of {header['parameters']['source']}, "
        "controller with the exact model;",
        f"each trial holds its initial posture for {header['duration_s']:g} s at Ts = "
        f"{header['ts_s']:g} s ({header['substeps']} Runge-Kutta steps per period).",
        "Normalized ISE = (1/T) * integral of e^2 dt per joint (hip, knee, ankle), deg^2.",
        "",
        f"{'trial':<6}{'mode':<5}{'q0 (deg)':<12}{'back':>5}  "
        f"{'ISE hip':>10}{'knee':>10}{'ankle':>10}  {'sat':<5}{'result':<8}| "
        f"{'paper hip':>10}{'knee':>10}{'ankle':>10}  {'result':<6}",
    ]
    notes = []
    for r in results:
        t = r.trial
        q0 = "(" + ",".join(f"{v:g}" for v in t.initial_deg) + ")"
        if t.initial_deg != t.paper_initial_deg:
            q0 += "*"
            printed = "(" + ",".join(f"{v:g}" for v in t.paper_initial_deg) + ")"
            notes.append(f"* Table 5 prints {t.name} from {printed}, as another sub-test; "
                         f"run from the third posture {q0[:-1]} (see docs/sim.md)")
        sat = "+".join(j[0] for j, s in zip(JOINT_NAMES, r.saturated, strict=True) if s) or "no"
        mark = "" if r.matches_paper else "  <- differs"
        rows.append(
            f"{t.name:<6}{MODES[t.mode]:<5}{q0:<12}{t.backrest_deg:>5g}  "
            + "".join(f"{_g(v):>10}" for v in r.ise_deg2)
            + f"  {sat:<5}{r.outcome:<8}| "
            + "".join(f"{_g(v):>10}" for v in t.paper_ise_deg2)
            + f"  {t.paper_outcome}{mark}")
    matched = sum(r.matches_paper for r in results)
    mean_us = sum(1e6 * float(r.run.compute_s.mean()) for r in results) / len(results)
    max_us = max(1e6 * float(r.run.compute_s.max()) for r in results)
    rows += ["", *notes,
             f"held = error under {header['hold_tolerance_deg']:g} deg on every joint at every "
             f"tick; fell = over {header['fall_threshold_deg']:g} deg on a joint; sat = motors "
             "clipped (h, k, a)",
             f"{matched} of {len(results)} outcomes match Table 5",
             f"controller compute time per tick: mean {mean_us:.1f} us, max {max_us:.0f} us "
             "(the paper: 11.5 ms mean on a BeagleBone Black)"]
    return "\n".join(row.rstrip() for row in rows)


def _trial_png(result) -> bytes:
    """PNG bytes: the three joint angles of one trial against time, with the held reference."""
    import numpy as np

    from gonioflow.plotting import axes_title, png_bytes, pyplot
    from gonioflow.sim.controller import MODES

    plt = pyplot()
    run, t = result.run, result.trial
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(run.time_s, np.degrees(run.q[:, k]), color="tab:red", lw=1.2, label="plant")
        ax.plot(run.time_s, np.degrees(run.q_ref[:, k]), color="tab:blue", lw=1.0, ls="--",
                label="reference (hold)")
        ax.set_ylabel(f"q{k + 1} {JOINT_NAMES[k]} (deg)")
        axes_title(ax, f"normalized ISE {_g(result.ise_deg2[k])} deg^2 "
                       f"(paper {_g(t.paper_ise_deg2[k])})", fontsize=9, loc="right")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Table 5 trial {t.name}: mode {t.mode} ({MODES[t.mode]}), from "
                 f"{tuple(t.initial_deg)} deg: {result.outcome} (paper: {t.paper_outcome})")
    fig.subplots_adjust(left=0.09, right=0.98, top=0.92, bottom=0.07, hspace=0.3)
    return png_bytes(fig)
