"""``gonioflow sweep``: every subject of the design range replayed on every exercise.

The command around :mod:`gonioflow.studies.sweep` (the cases, the batched replays),
:mod:`gonioflow.studies.executors` (serial, process pool, Dask), :mod:`gonioflow.studies.store`
(results stored as they come, ``--resume``), :mod:`gonioflow.studies.summary` and
:mod:`gonioflow.studies.report` (the verdict, heat maps, report). See ``docs/sweep.md``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow.cli.files import refuse_file_as_folder, refuse_overwriting_input, resolved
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

if TYPE_CHECKING:
    from gonioflow.studies.sweep import SweepCase, SweepSettings
    from gonioflow.trajectories.reference import Reference

TABLE_CSV = "sweep.csv"
TABLE_PARQUET = "sweep.parquet"
SUMMARY_JSON = "summary.json"
REPORT_HTML = "report.html"
TRACES_DIR = "traces"
SCHEMA = "gonioflow.sweep"
SCHEMA_VERSION = 1
_PAPER = ReplaySettings()  # the gains' defaults: the paper's (Table 1)


@click.command("sweep")
@click.argument("references", nargs=-1, type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Folder of the sweep (its store, table, summary and report).")
@axis_options()
@click.option("--kp", default=f"{_PAPER.kp:g}", show_default=True,
              help="Controller Kp, 1/s^2 (an axis).")
@click.option("--td-s", default=f"{_PAPER.td_s:g}", show_default=True,
              help="Controller Td, s (an axis).")
@click.option("--model-mass-error", default=f"{_PAPER.model_mass_error:g}", show_default=True,
              help="The controller's masses off by this fraction, e.g. -0.2:0.2:0.1 (an axis).")
@click.option("--resume", is_flag=True,
              help="Continue the interrupted sweep in the folder: its definition (references, "
                   "axes, settings) is the stored sweep.json's; an axis given with it must "
                   "equal the stored one.")
@click.option("--traces", is_flag=True, help="Also write each case's trace.csv (traces/).")
def sweep(references: tuple[Path, ...], output: Path, heights: str, masses: str, sexes: str,
          replay_settings: ReplaySettings, fivebar_geometry: str | None, on_rom_violation: str,
          executor: str | None, workers: int | None, scheduler: str | None, dask_local: int | None,
          connect_timeout_s: float, chunk_size: int, kp: str, td_s: str, model_mass_error: str,
          resume: bool, traces: bool) -> None:
    """Replay each exercise for every subject, gain and model error; summarize where it fails.

    REFERENCES are Reference CSVs (each with its sidecar); without any, the six exercises of
    the bundled session are built into DIR/references/ first. Each case (an exercise, a
    subject, gains, a model error) is replayed under the safety supervisor and scored; the
    rows are stored as they come (DIR/results.jsonl), so an interrupted sweep continues with
    --resume. At the end: DIR/sweep.csv and sweep.parquet (one row per case), summary.json
    (worst cases, shares, the verdict), heat maps and report.html. Exits 1 when the verdict
    is "NOT safe" (the outputs are written), 130 when interrupted.
    """
    from gonioflow import __version__
    from gonioflow.studies.sweep import (
        TABLE_SCHEMA_VERSION,
        SweepAxes,
        SweepError,
        build_cases,
        parse_axis,
    )

    stored = _stored_definition(output) if resume else None
    if stored is not None:  # --resume alone resumes the stored sweep: its definition
        given = _given_options()
        if "chunk_size" not in given and isinstance(stored.get("chunk_size"), int):
            chunk_size = stored["chunk_size"]
        if "traces" not in given and isinstance(stored.get("traces"), bool):
            traces = stored["traces"]
    execution = execution_from_options(executor, workers, scheduler, dask_local, chunk_size,
                                       connect_timeout_s)
    try:
        axes = SweepAxes(heights_m=parse_axis(heights, name="--heights"),
                         masses_kg=parse_axis(masses, name="--masses"),
                         sexes=tuple(s.strip() for s in sexes.split(",") if s.strip()),
                         kp=parse_axis(kp, name="--kp"), td_s=parse_axis(td_s, name="--td-s"),
                         model_mass_error=parse_axis(model_mass_error,
                                                     name="--model-mass-error"))
    except SweepError as exc:
        raise InputError("the sweep's axes", str(exc)) from None
    settings = settings_from_options(replay_settings, fivebar_geometry)
    if stored is not None:
        axes, settings, references, on_rom_violation = _resumed(
            stored, output, given, axes, settings, references, on_rom_violation)
    refuse_file_as_folder(output)
    if not resume and (output / "sweep.json").exists():  # refused before anything is built
        from gonioflow.studies.store import SweepStore

        SweepStore.open(output, {}, resume=False)
    with tempfile.TemporaryDirectory() as built:
        refs, sources = load_references(references, Path(built), on_rom_violation,
                                        dt_s=settings.ts_s)
        refuse_outputs_over_inputs(output, [Path(x[k]) for x in sources
                                            for k in ("file", "sidecar") if x.get(k)],
                                   list(refs))
        try:
            cases = build_cases(axes, list(refs))
        except SweepError as exc:
            raise InputError("the sweep's axes", str(exc)) from None
        definition = {
            "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
            "table_schema_version": TABLE_SCHEMA_VERSION, "gonioflow_version": __version__,
            "exercises": [portable_source(x, Path(built)) for x in sources], "axes": axes.to_dict(),
            "settings": settings.to_dict(), "chunk_size": chunk_size, "cases": len(cases),
            "traces": traces,
        }
        run_sweep(output, refs, cases, settings, definition, execution, resume=resume,
                  traces=traces, built=Path(built) if not references else None)


#: The options whose values make the sweep (its definition), by parameter name.
AXIS_OPTIONS = {"heights": ("--heights", "heights_m"), "masses": ("--masses", "masses_kg"),
                "sexes": ("--sex", "sexes"), "kp": ("--kp", "kp"), "td_s": ("--td-s", "td_s"),
                "model_mass_error": ("--model-mass-error", "model_mass_error")}
SETTINGS_OPTIONS = ("foot_link_m", "friction_compensation", "path_tolerance_deg",
                    "rom_margin_deg", "max_saturated_s", "fivebar_geometry")


def _stored_definition(output: Path) -> dict:
    """The sweep definition stored in ``output``, or a one-line refusal."""
    from gonioflow.cli.files import read_json

    path = output / "sweep.json"
    if not path.is_file():  # refused before anything is built
        raise InputError(str(path), "no sweep to resume here (no such file)")
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise InputError(str(path), "is not a sweep definition (schema gonioflow.sweep)")
    return doc


def _given_options() -> set[str]:
    """The parameters given on the command line (or the environment), not defaulted."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    return {name for name in ctx.params
            if ctx.get_parameter_source(name) in (ParameterSource.COMMANDLINE,
                                                  ParameterSource.ENVIRONMENT)}


def _resumed(stored: dict, output: Path, given: set[str], axes, settings, references,
             on_rom_violation: str):
    """The sweep to resume: the stored definition, the options given checked against it.

    An axis given with --resume must equal the stored one (refused, naming the option,
    otherwise); one not given is the stored one. The replay settings are the stored ones
    unless one of their options is given (the store then compares them all). The references
    are the stored files (or the bundled session's, built again) unless given.
    """
    from dataclasses import replace

    from gonioflow.studies.sweep import SweepAxes, SweepError, SweepSettings

    path = output / "sweep.json"
    stored_axes = stored.get("axes")
    if not isinstance(stored_axes, dict):
        raise InputError(str(path), "has no axes: not a sweep definition", "key axes")
    try:
        kept = SweepAxes(**{f: tuple(stored_axes[f]) for _, f in AXIS_OPTIONS.values()})
    except (KeyError, TypeError, SweepError) as exc:
        raise InputError(str(path), f"its axes are not a sweep's ({exc})", "key axes") from None
    for name, (option, field) in AXIS_OPTIONS.items():
        if name in given and getattr(axes, field) != getattr(kept, field):
            values = getattr(kept, field)
            shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values[:4])
            raise InputError(option, f"differs from the sweep stored in {path} ("
                             f"{len(values)} value(s): {shown}{', ...' if len(values) > 4 else ''}"
                             "): --resume continues that sweep; give the same axis or none")
    axes = kept
    if not given & set(SETTINGS_OPTIONS):
        doc = stored.get("settings")
        try:
            fivebar = doc.get("fivebar")
            if fivebar is not None:
                from gonioflow.trajectories.fivebar import Geometry

                fivebar = Geometry(**fivebar)
            fields = {k: (tuple(v) if isinstance(v, list) else v) for k, v in doc.items()
                      if k != "fivebar"}
            settings = replace(SweepSettings(**fields), fivebar=fivebar)
        except Exception as exc:  # a hand-edited definition: refused, one line
            raise InputError(str(path), f"its settings are not a sweep's ({exc})",
                             "key settings") from None
    exercises = stored.get("exercises")
    if not isinstance(exercises, list) or not all(isinstance(x, dict) for x in exercises):
        raise InputError(str(path), "has no exercises: not a sweep definition", "key exercises")
    bundled = all(x.get("file") is None or str(x.get("file", "")).startswith(
        f"{REFERENCES_DIR}/") for x in exercises)
    if not references and not bundled:
        references = tuple(Path(x["file"]) for x in exercises)
    if "on_rom_violation" not in given:
        policies = {x.get("rom_policy") for x in exercises} - {None}
        if len(policies) == 1:
            on_rom_violation = policies.pop()
    return axes, settings, references, on_rom_violation


def refuse_outputs_over_inputs(output: Path, inputs: list[Path], exercises: list[str]) -> None:
    """Refuse a sweep whose outputs would overwrite one of its inputs (a reference or sidecar)."""
    names = [TABLE_CSV, TABLE_PARQUET, SUMMARY_JSON, REPORT_HTML, "sweep.json",
             "results.jsonl", *(f"{e}_{s}.png" for e in exercises
                                for s in ("torque_pct_of_limit", "normalized_ise"))]
    for name in names:
        refuse_overwriting_input(output / name, *inputs)
    for sub in (REFERENCES_DIR, TRACES_DIR):
        folder = resolved(output / sub)
        for path in inputs:
            if resolved(path).parent == folder:
                raise InputError(str(path), f"is inside the sweep's {sub}/ folder, which the "
                                 "sweep writes: refusing to overwrite it")


def run_sweep(output: Path, refs: dict[str, Reference | str], cases: list[SweepCase],
              settings: SweepSettings, definition: dict, execution: dict, *,
              resume: bool, traces: bool, built: Path | None = None) -> dict:
    """Plan, run (skipping stored tasks), store and summarize a sweep; its summary.

    ``built``: a folder of references built for the sweep (the bundled session's), copied to
    ``DIR/references/`` once the store has accepted the sweep.
    """
    from gonioflow.studies.executors import ExecutorError, run_tasks
    from gonioflow.studies.store import SweepStore
    from gonioflow.studies.sweep import balanced_order, plan_tasks, run_task

    tasks = plan_tasks(cases, refs, settings,
                       chunk_size=execution["chunk_size"], keep_traces=traces)
    definition = definition | {"tasks": len(tasks)}
    store = SweepStore.open(output, definition, resume=resume,
                            task_cases={i: [c.case_id for c in t.cases]
                                        for i, t in enumerate(tasks)})
    try:
        if store.rejected:
            first_line, why = store.rejected[0]
            click.echo(f"{len(store.rejected)} stored task record(s) rejected (missing, torn, "
                       f"unknown or failing their checksum; first: line {first_line}, {why}): "
                       "their tasks run again", err=True)
        if built is not None:
            copy_references(built, output / REFERENCES_DIR)
        pending = [i for i in balanced_order(tasks) if i not in store.done]
        done_cases = sum(len(tasks[i].cases) for i in store.done)
        if not pending and (output / SUMMARY_JSON).exists() and (output / REPORT_HTML).exists():
            click.echo(f"the sweep in {output} is finished already: nothing to do")
            from gonioflow.cli.files import read_json

            summary = read_json(output / SUMMARY_JSON)
            click.echo(summary["verdict"])
            if not summary["safe"]:
                sys.exit(1)
            return summary
        where = execution["executor"] + (
            f", {execution['workers']} workers" if execution["workers"] else "") + (
            f", Dask at {execution['scheduler']}" if execution["scheduler"] else "") + (
            f", Dask LocalCluster of {execution['dask_local']}" if execution["dask_local"]
            else "")
        click.echo(f"{len(cases)} cases in {len(tasks)} tasks ({where}); "
                   + (f"{done_cases} cases stored already, " if done_cases else "")
                   + f"results stored in {store.results_path}")
        # click's own bar on stderr: cases done, the share and the time left (on a terminal;
        # elsewhere click prints the label once)
        progress = click.progressbar(length=len(cases), label="replaying the cases",
                                     file=sys.stderr, show_pos=True, show_eta=True)
        progress.update(done_cases)
        try:
            for k, rows in run_tasks(run_task, [tasks[i] for i in pending],
                                     **run_tasks_options(execution)):
                index = pending[k]
                if traces:
                    _write_traces(output / TRACES_DIR, rows)
                store.append(index, rows)
                progress.update(len(rows))
        except KeyboardInterrupt:
            progress.render_finish()
            stored = sum(len(r) for r in store.done.values())
            click.echo(f"interrupted: {stored} of {len(cases)} cases stored in {output}; run "
                       "the same command with --resume to finish", err=True)
            sys.exit(130)
        except ExecutorError as exc:
            progress.render_finish()
            raise InputError(str(output), f"the sweep could not run: {exc}") from None
        progress.render_finish()
        return write_outputs(output, store.rows(), definition, settings)
    finally:
        store.close()


def write_outputs(output: Path, rows: list[dict], definition: dict,
                  settings: SweepSettings) -> dict:
    """The table (CSV, Parquet), summary, heat maps and report of a finished sweep."""
    import pandas as pd

    from gonioflow import __version__
    from gonioflow.atomic import OutputSet
    from gonioflow.jsonio import dumps
    from gonioflow.studies.report import report_html, sweep_pngs
    from gonioflow.studies.summary import summarize_sweep
    from gonioflow.studies.sweep import TABLE_COLUMNS

    table = pd.DataFrame(rows)
    table = table[list(TABLE_COLUMNS)]
    with OutputSet(output) as outs:  # the final outputs land together (the report last)
        outs.write_text(output / TABLE_CSV, table.to_csv(index=False))
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            click.echo(f"{TABLE_PARQUET} not written: pip install 'gonioflow[parquet]' for it",
                       err=True)
        else:
            try:
                table.to_parquet(outs.path(output / TABLE_PARQUET), index=False)
            except OSError as exc:
                raise InputError(str(output / TABLE_PARQUET),
                                 f"cannot be written ({exc.strerror or exc})") from None
        summary = summarize_sweep(table, path_tolerance_deg=settings.path_tolerance_deg)
        outs.write_text(output / SUMMARY_JSON, dumps(summary, indent=2) + "\n")
        images = sweep_pngs(table)
        for name, png in images.items():
            outs.write_bytes(output / f"{name}.png", png)
        provenance = {"sweep": definition, "gonioflow_version": __version__,
                      "outputs": {"table": TABLE_CSV, "summary": SUMMARY_JSON}}
        outs.write_text(output / REPORT_HTML, report_html(summary, table, images,
                                                          provenance=provenance))
    click.echo(f"table: {output / TABLE_CSV}; report: {(output / REPORT_HTML).resolve()}")
    click.echo(summary["verdict"])
    if not summary["safe"]:
        sys.exit(1)
    return summary


def _write_traces(folder: Path, rows: list[dict]) -> None:
    from gonioflow.atomic import write_text_atomic
    from gonioflow.replay.report import trace_csv

    for row in rows:
        result = row.pop("_trace", None)
        if result is not None:
            write_text_atomic(folder / f"case_{row['case_id']:06d}.csv", trace_csv(result))
