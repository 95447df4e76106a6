"""``gonioflow tune``: gains Kp and Td for the lowest worst tracking error, no motor saturated.

The command around :mod:`gonioflow.studies.tune` (the search, the feasibility rule and the
objective are described there), with the references, settings and executors of
``gonioflow sweep`` (:mod:`gonioflow.cli.studies`).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import click

from gonioflow.cli.studies import (
    REFERENCES_DIR,
    axis_options,
    copy_references,
    execution_from_options,
    load_references,
    portable_source,
    run_tasks_options,
    settings_from_options,
)
from gonioflow.errors import InputError
from gonioflow.replay.setup import ReplaySettings
from gonioflow.studies import tune as lib

TUNE_JSON = "tune.json"
CANDIDATES_CSV = "tune_candidates.csv"


@click.command("tune")
@click.argument("references", nargs=-1, type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Folder for tune.json and tune_candidates.csv (and references/ when no "
                   "REFERENCES are given).")
# tune's own subjects (the design range's corners), tolerance (reported only) and chunks;
# no --max-saturated-s (any saturated tick makes a candidate infeasible)
@axis_options(heights=lib.DEFAULT_HEIGHTS, masses=lib.DEFAULT_MASSES,
              heights_help="Subject heights, m: a,b,c, start:stop:step or one (subjects: "
                           "heights x masses x sexes).",
              chunk_size=lib.DEFAULT_TUNE_CHUNK_SIZE,
              chunk_help="Cases replayed together (one task): by default one task per "
                         "exercise and round; results do not depend on it.",
              max_saturated=False,
              path_tolerance_help="Report whether the worst tracking error stays within this "
                                  "(the objective's replays are not stopped on tracking).")
@click.option("--model-mass-error", default="0", show_default=True,
              help="Judge every candidate with the controller's masses off by each of these "
                   "fractions too, e.g. -0.2,0,0.2.")
@click.option("--kp-range", default="{:g}:{:g}".format(*lib.DEFAULT_KP_RANGE), show_default=True,
              help="Kp bounds, 1/s^2: LOW:HIGH (or one value to fix Kp).")
@click.option("--td-range", default="{:g}:{:g}".format(*lib.DEFAULT_TD_RANGE), show_default=True,
              help="Td bounds, s: LOW:HIGH (or one value to fix Td).")
@click.option("--grid", type=int, default=lib.DEFAULT_GRID, show_default=True,
              help="Values per gain in the coarse log-spaced grid.")
@click.option("--rounds", type=int, default=lib.DEFAULT_ROUNDS, show_default=True,
              help="Zoom rounds around the best feasible candidate (0: the grid only).")
@click.option("--zoom", type=int, default=lib.DEFAULT_ZOOM, show_default=True,
              help="Values per gain in a zoom round.")
@click.option("--min-damping", type=float, default=lib.DEFAULT_MIN_DAMPING, show_default=True,
              help="Refuse gains whose nominal sampled error dynamics are damped less than "
                   "this (the paper's 150, 0.1: 0.59; 0 keeps every stable pair).")
def tune(references: tuple[Path, ...], output: Path, heights: str, masses: str, sexes: str,
         replay_settings: ReplaySettings, fivebar_geometry: str | None,
         on_rom_violation: str, executor: str | None,
         workers: int | None, scheduler: str | None, dask_local: int | None,
         connect_timeout_s: float, chunk_size: int, model_mass_error: str, kp_range: str,
         td_range: str, grid: int, rounds: int, zoom: int, min_damping: float) -> None:
    """Search Kp and Td: the lowest worst normalized ISE with no motor ever saturated.

    REFERENCES are Reference CSVs (each with its sidecar); without any, the bundled session's
    exercises are built (and kept in DIR/references/); a refused one, as exercises 4 and 5
    are by default, is skipped: no gain can help it. Every candidate is replayed for every
    subject (--heights x --masses x --sex, by default the design range's four corners) on
    every exercise. A candidate is feasible when every case runs to the end (no
    range-of-motion stop) and no motor saturates; its objective is the worst normalized ISE over
    joints, subjects and exercises. The replays are supervised with the range-of-motion check
    and --rom-margin-deg, with the tracking tolerance relaxed to 180 deg and the saturation
    time never reached; --path-tolerance-deg only reports whether the worst error stays
    within it. The search: a coarse log grid (--grid x --grid over --kp-range x --td-range)
    plus the paper's Kp 150, Td 0.1, then --rounds zoom rounds around the best.

    Writes DIR/tune_candidates.csv (one row per candidate) and DIR/tune.json (the best, the
    paper's gains, every candidate); refuses a DIR that has them already. Prints the best
    against the paper's gains. Exits 1 when no candidate is feasible (the files are written).

    On the bundled session it takes about 30 s on 2 idle cores (--executor process, the
    default; measured with --friction-compensation); with --foot-link-m table3 (Table 3's
    stiff foot: more Runge-Kutta steps) about 2 min 15 s (4 min 10 s of CPU, so longer when
    other jobs share the cores).
    """
    from gonioflow.studies.sweep import SweepError, parse_axis
    from gonioflow.studies.tune import TuneError, check_search, check_subjects, subject_grid

    execution = execution_from_options(executor, workers, scheduler, dask_local, chunk_size,
                                       connect_timeout_s)
    settings = settings_from_options(replay_settings, fivebar_geometry)
    try:
        sex_list = tuple(s.strip() for s in sexes.split(",") if s.strip())
        subjects = subject_grid(parse_axis(heights, name="--heights"),
                                parse_axis(masses, name="--masses"), sex_list or ("",))
        subjects = check_subjects(subjects, settings)
        errors = parse_axis(model_mass_error, name="--model-mass-error")
        search = check_search(_range(kp_range, "--kp-range"), _range(td_range, "--td-range"),
                              grid, rounds, zoom, errors)
        if not (math.isfinite(min_damping) and min_damping < 1.0):
            raise TuneError(f"--min-damping must be a number below 1, got {min_damping}")
        search["min_damping"] = min_damping
    except (SweepError, TuneError) as exc:
        raise InputError("the tuning's options", _option_names(str(exc))) from None
    if output.exists() and not output.is_dir():
        raise InputError(str(output), "exists and is not a folder")
    for name in (TUNE_JSON, CANDIDATES_CSV, *(() if references else (REFERENCES_DIR,))):
        if (output / name).exists():
            raise InputError(str(output / name), "exists already: choose another -o folder "
                             "or remove it (tune does not overwrite)")
    from gonioflow.atomic import OutputSet

    # the outputs land together at the end, or none; a folder that cannot be written is
    # refused now (the set's staging folder is made in it), not after the search
    with OutputSet(output) as outs, tempfile.TemporaryDirectory() as built:
        refs, sources = load_references(references, Path(built), on_rom_violation,
                                        dt_s=settings.ts_s)
        result, elapsed = _run(refs, subjects, settings, search, execution, output)
        if not references:  # the bundled session's, built for the run: kept in DIR/references
            copy_references(Path(built), output / REFERENCES_DIR, outs)
            sources = [portable_source(x, Path(built)) for x in sources]
        _write_outputs(output, result, sources, execution, elapsed, outs)
    click.echo(_summary_table(result))
    click.echo(result.verdict)
    for edge in result.edges:
        click.echo(f"note: the best has {edge}: the optimum may lie beyond it (widen the range)")
    if result.best is not None and result.best.within_path_tolerance is False:
        click.echo(f"note: the best's worst tracking error, {result.best.max_abs_error_deg:.3g} "
                   f"deg, is over the path tolerance {settings.path_tolerance_deg:g} deg: a "
                   "replay under the usual supervisor would be stopped on tracking")
    click.echo(f"{len(result.candidates)} candidates in {elapsed:.1f} s; written: "
               f"{output / TUNE_JSON}, {output / CANDIDATES_CSV}")
    if result.best is None:
        raise SystemExit(1)


def _run(refs, subjects, settings, search: dict, execution: dict, output: Path):
    """Tune on the executor of the options: the result and the time it took, s."""
    from gonioflow.studies.executors import ExecutorError
    from gonioflow.studies.tune import TuneError, tune_gains

    start = time.monotonic()

    def progress(text: str) -> None:
        click.echo(f"[{time.monotonic() - start:6.1f} s] {text}", err=True)

    try:
        result = tune_gains(refs, subjects, settings, kp_range=search["kp_range"],
                            td_range=search["td_range"], grid=search["grid"],
                            rounds=search["rounds"], zoom=search["zoom"],
                            model_mass_errors=search["model_mass_errors"],
                            run=_runner(execution), chunk_size=execution["chunk_size"],
                            progress=progress, min_damping=search["min_damping"])
    except TuneError as exc:
        raise InputError("the tuning", str(exc)) from None
    except ExecutorError as exc:
        raise InputError(str(output), f"the tuning could not run: {exc}") from None
    return result, time.monotonic() - start


def _range(text: str, name: str) -> tuple[float, float]:
    """``"LOW:HIGH"`` or one value as a (low, high) pair; checked by the tuner."""
    from gonioflow.studies.tune import TuneError

    parts = [p.strip() for p in str(text).split(":")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise TuneError(f"{name}: {text!r} is not LOW:HIGH (two numbers) or one number"
                        ) from None
    if len(values) == 1:
        values *= 2
    if len(values) != 2:
        raise TuneError(f"{name}: {text!r} is not LOW:HIGH (two numbers) or one number")
    if not all(math.isfinite(v) and v > 0 for v in values) or values[0] > values[1]:
        raise TuneError(f"{name}: {text!r} needs 0 < LOW <= HIGH")
    return values[0], values[1]


def _option_names(message: str) -> str:
    """The tuner's argument names as the command's options, in a refusal."""
    for arg, option in (("grid ", "--grid "), ("rounds ", "--rounds "), ("zoom ", "--zoom "),
                        ("model_mass_errors ", "--model-mass-error ")):
        if message.startswith(arg):
            return option + message[len(arg):]
    return message


def _runner(execution: dict):
    """Tasks to their rows, on the executor the options chose (in the tasks' order)."""
    from gonioflow.studies.executors import run_tasks
    from gonioflow.studies.sweep import run_task

    def run(tasks):
        done = dict(run_tasks(run_task, tasks, **run_tasks_options(execution)))
        return [done[i] for i in range(len(tasks))]

    return run


def _write_outputs(output: Path, result, sources: list[dict], execution: dict,
                  elapsed_s: float, outs) -> None:
    """DIR/tune_candidates.csv, then DIR/tune.json, into the output set ``outs``."""
    import pandas as pd

    from gonioflow import __version__
    from gonioflow.jsonio import dumps

    write_text_atomic = outs.write_text

    table = pd.DataFrame([c.row() for c in result.candidates])
    write_text_atomic(output / CANDIDATES_CSV, table.to_csv(index=False))
    doc = result.to_dict() | {
        "references": sources, "execution": execution, "elapsed_s": round(elapsed_s, 3),
        "gonioflow_version": __version__, "outputs": {"candidates": CANDIDATES_CSV}}
    write_text_atomic(output / TUNE_JSON, dumps(doc, indent=2) + "\n")


def _summary_table(result) -> str:
    """The best candidate against the paper's gains, as a small fixed-width table."""
    head = ("", "Kp 1/s^2", "Td s", "Kd 1/s", "feasible", "worst nISE deg^2",
            "peak torque % limit", "max error deg", "worst case")
    rows = [head]
    for label, c in (("best", result.best), ("paper (Table 1)", result.paper)):
        if c is None:
            rows.append((label, "-", "-", "-", "none", "-", "-", "-", "-"))
            continue
        rows.append((
            label, f"{c.kp:g}", f"{c.td_s:g}", f"{c.kd_per_s:.4g}",
            "yes" if c.feasible else "no: " + (c.why_infeasible or ""),
            "-" if c.objective_deg2 is None else f"{c.objective_deg2:.4g}",
            "-" if c.peak_torque is None else f"{c.peak_torque.value:.1f} "
                                              f"({c.peak_torque.joint})",
            "-" if c.max_abs_error_deg is None else f"{c.max_abs_error_deg:.3g}",
            "-" if c.worst is None else c.worst.text))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head) - 1)]
    return "\n".join("  ".join(v.ljust(w) for v, w in zip(r[:-1], widths, strict=True))
                     + "  " + r[-1] for r in rows)
