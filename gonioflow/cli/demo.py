"""``gonioflow demo``: the pipeline on the bundled session, every stage's files and an index.

The stages are :mod:`gonioflow.pipeline`'s, as ``gonioflow run`` runs them; a refusal (the
range of motion, the five-bar device's reach) is reported and the demo goes on. Each
reference is replayed both ways: with the paper's law (``<name>_replay/``, the robot as
published, the replay Table 6 is made of) and with ``--friction-compensation``
(``<name>_replay_fc/``); the index shows both verdicts side by side. A reference refused for
its range of motion (Table 6's exercises 4 and 5, as in the paper's own Table 6) is built
again with ``--on-rom-violation warn`` and replayed with the excess flagged, so that Table 6
has all six rows.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow import jsonio
from gonioflow.cli.files import (
    bundled_session,
    bundled_session_dir,
    read_replay_dir,
    refuse_file_as_folder,
)
from gonioflow.cli.replay_options import replay_options
from gonioflow.errors import GonioflowError, InputError
from gonioflow.replay.setup import ReplaySettings

if TYPE_CHECKING:
    from gonioflow.atomic import SharedOutputs, SharedWrites
    from gonioflow.calibrate import Calibration

#: The demo's two replays of each reference: folder suffix, friction compensation, heading.
REPLAYED = ("safe", "not_safe", "aborted")  # a replay's outcomes (its verdicts)
REPLAY_WAYS = (("replay", False, "replay: the paper's law"),
               ("replay_fc", True, "replay: --friction-compensation"))


@click.command("demo")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("gonioflow-demo"),
              show_default=True, help="Folder for the demo's output.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes the exercises are shared out to  [default: one per CPU, at most "
                   "one per exercise]; 1 runs them in this process. The output is the same.")
@replay_options(friction=False)
def demo(output: Path, workers: int | None, replay_settings: ReplaySettings) -> None:
    """Run the pipeline on the session bundled in data/ and say where the results are.

    Every recording is read and summarized (<name>.summary.json); the calibration recording is
    calibrated from its protocol (calibration.json); each exercise becomes 50 Hz joint angles
    with derivatives (<name>_angles.csv) and a plot (<name>_angles.png), then a robot
    reference (<name>_ref.csv and its sidecar <name>_ref.json) and the five-bar actuator
    references (<name>_fivebar.csv) where the safety checks allow: a refusal is printed (the
    Table 6 exercises 4 and 5 leave the range of motion: their reference is then built with
    --on-rom-violation warn and replayed with the excess flagged; the leg press is out of the
    five-bar device's reach). Each reference is replayed against the simulated robot twice:
    with the paper's law (<name>_replay/) and with --friction-compensation
    (<name>_replay_fc/), each with its trace, scores and verdict, plots and report.html.
    index.html links every replay report, lists each stage's outcome and both verdicts side
    by side; table6.csv and table6.md (and index.html) put the paper's-law replays beside the
    paper's Table 6, a row per exercise, with ours/paper ratios.

    The replay options are gonioflow replay's (both replays use them; the demo replays with
    and without friction compensation, so it has no --friction-compensation). Table 6 is the
    paper's experiment: with a subject, other gains or a model error its rows say they are
    not. Exit 0 when the demo ran (its verdicts are in the index), 2 on bad input.
    """
    from gonioflow.atomic import OutputSet

    refuse_file_as_folder(output)
    with OutputSet(output) as outs:  # the demo's files land together at the end
        _demo(output, outs, replay_settings, workers or _cpus())
    click.echo(f"index of the reports: {(output / 'index.html').resolve()}")
    click.echo(f"demo output in {output.resolve()}")


def _cpus() -> int:
    """The CPUs this process may run on."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _demo(output: Path, outs, replay_settings: ReplaySettings, workers: int = 1) -> None:
    """Every stage of the demo into ``outs``."""
    from gonioflow.ingest.summary import summarize

    write_text_atomic = outs.write_text
    rec, cal, exercises = bundled_session()
    calibration = bundled_session_dir() / "calibration.txt"
    write_text_atomic(output / "calibration.summary.json", jsonio.dumps(summarize(rec), indent=2))
    write_text_atomic(output / "calibration.json", jsonio.dumps(cal.to_dict(), indent=2) + "\n")
    click.echo("each reference is replayed twice: with the paper's law (the robot as published; "
               "it trails a moving reference, see the verdicts) and with "
               "--friction-compensation")
    outcomes: dict[str, dict[str, tuple[str, str]]] = {}
    gains = ", ".join(f"{j} {jc.gain_counts_per_deg:.1f}" for j, jc in cal.joints.items())
    click.echo(f"{calibration.name}: {len(rec.events)} button events; gains (counts/deg): "
               f"{gains}" + (f"; {len(cal.warnings)} warning(s)" if cal.warnings else ""))
    tasks = [_ExerciseTask(output, path, cal, replay_settings, outs.share())
             for path in exercises]
    if workers > 1:  # this process waits on the workers: meanwhile it imports what it needs last
        import threading

        threading.Thread(target=_import_table6_modules, name="gonioflow-demo-imports",
                         daemon=True).start()
    for done in _run_exercises(tasks, workers):
        click.echo(done.stdout, nl=False)
        click.echo(done.stderr, nl=False, err=True)
        outs.adopt(done.written)
        outcomes[done.stem] = done.outcomes
    table6_html = demo_table6(output, outcomes, outs)
    click.echo(f"Table 6 beside the paper: {(output / 'table6.md').resolve()}")
    index = output / "index.html"
    write_text_atomic(index, _demo_index(output, outcomes, table6_html, outs))
    write_text_atomic(output / "README.txt",
                      "gonioflow demo output, from the bundled synthetic session:\n"
                      "- calibration.json: the two-point calibration from the button events\n"
                      "- <exercise>_angles.csv / .png: calibrated, filtered 50 Hz angles\n"
                      "- <exercise>_ref.csv / _ref.json: robot reference and its sidecar\n"
                      "- <exercise>_fivebar.csv: five-bar knee device actuator references\n"
                      "- <exercise>_replay/: replay against the simulated robot with the "
                      "paper's law (trace.csv, scores.json with the verdict, plots, "
                      "report.html)\n"
                      "- <exercise>_replay_fc/: the same with --friction-compensation\n"
                      "- <recording>.summary.json: what each recording holds\n"
                      "- table6.csv / table6.md: the replays in the layout of the paper's "
                      "Table 6, beside its figures\n"
                      "- index.html: every exercise's stages and a link to its replay report\n")


def _import_table6_modules() -> None:
    """Import the modules of the demo's last steps (Table 6 and the index: pandas among them).

    A failure is left to the main thread, which imports them again when it needs them.
    """
    with contextlib.suppress(Exception):
        import gonioflow.demo_index
        import gonioflow.replay.table6
        import gonioflow.synth  # noqa: F401


@dataclass(frozen=True)
class _ExerciseTask:
    """One exercise of the demo, from its recording to its replays (a worker's task)."""

    output: Path
    path: Path
    cal: Calibration
    settings: ReplaySettings
    shared: SharedOutputs


@dataclass(frozen=True)
class _ExerciseDone:
    stem: str
    outcomes: dict[str, tuple[str, str]]
    written: SharedWrites
    stdout: str
    stderr: str


def _exercise(task: _ExerciseTask) -> _ExerciseDone:
    """Read, condition, build, replay one exercise into the shared output set; what it printed.

    Runs in a worker process (or in this one): its printed lines are returned, to be printed
    in the exercises' order.
    """
    import contextlib
    import io

    from gonioflow.ingest import read_recording
    from gonioflow.ingest.summary import summarize
    from gonioflow.pipeline import angles_stage
    from gonioflow.plot_angles import conditioning_png

    output, path, cal, outs = task.output, task.path, task.cal, task.shared.outputs()
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rec = read_recording(path)
        outs.write_text(output / f"{path.stem}.summary.json",
                        jsonio.dumps(summarize(rec), indent=2))
        angles = angles_stage(rec, cal, cal_source="calibration.json")
        result = angles.conditioned
        outs.write_text(output / f"{path.stem}_angles.csv", angles.csv_text)
        outs.write_bytes(output / f"{path.stem}_angles.png", conditioning_png(rec, cal, result))
        ranges = ", ".join(
            f"{name.split('_')[0]} {result.frame[name].min():.0f}..{result.frame[name].max():.0f}"
            for name in result.frame.columns[1:4])
        click.echo(f"{path.name}: {len(result.frame)} rows at 50 Hz, "
                   f"{len(result.report['gaps_filled'])} gap(s) filled; deg: {ranges}")
        outcomes = {"angles": ("written", f"{path.stem}_angles.csv")}
        outcomes |= _later_stages(output, path.stem, angles.csv_text, task.settings, outs)
    return _ExerciseDone(path.stem, outcomes, task.shared.written(outs), out.getvalue(),
                         err.getvalue())


def _run_exercises(tasks: list[_ExerciseTask], workers: int) -> Iterator[_ExerciseDone]:
    """Each task's result, in the tasks' order; ``workers`` > 1: in that many processes."""
    from gonioflow.studies.executors import ExecutorError, run_tasks

    workers = min(workers, len(tasks))
    if workers <= 1:
        yield from map(_exercise, tasks)
        return
    done: dict[int, _ExerciseDone] = {}
    nxt = 0
    try:
        for index, result in run_tasks(_exercise, tasks, executor="process", workers=workers):
            done[index] = result
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1
    except ExecutorError as exc:
        if isinstance(exc.__cause__, GonioflowError):  # a refusal: the worker's own words
            raise exc.__cause__ from None
        raise


def _later_stages(output: Path, stem: str, angles_csv: str, settings: ReplaySettings,
                  outs=None) -> dict[str, tuple[str, str]]:
    """Reference, five-bar actuator references and both replays of one demo exercise.

    A refusal (the range of motion, a five-bar singularity) is reported and the demo goes on:
    showing it is part of the demonstration. A range-of-motion refusal is reported, then the
    reference is built again with ``--on-rom-violation warn`` (status ``flagged``) and
    replayed with the excess flagged; any other reference refusal skips the later stages. A
    five-bar refusal does not keep the reference from its replays. Returns each stage's
    outcome, ``(status, detail)``: ``written``, ``flagged``, ``refused`` or ``not run``, and
    for the replays (``replay``, ``replay_fc``) the verdict's status (``safe``,
    ``not_safe``, ``aborted``) and ``<summary>; <folder>/report.html``.
    """
    from dataclasses import replace

    from gonioflow.cli.outputs import fivebar_of_reference, replay_reference_file, write_reference
    from gonioflow.pipeline import ReferenceRefusedError, reference_stage
    from gonioflow.synth import exercise

    ex = exercise(stem.split("_", 1)[1])
    angles = output / f"{stem}_angles.csv"
    ref_csv = output / f"{stem}_ref.csv"
    fivebar_csv = f"{stem}_fivebar.csv"
    outcomes: dict[str, tuple[str, str]] = {}
    not_run = {"five-bar": ("not run", "no reference")} | {
        way: ("not run", "no reference") for way, _, _ in REPLAY_WAYS}
    try:
        ref = reference_stage(angles_csv, source=str(angles), input_name=angles.name,
                              posture=ex.posture)
        outcomes["reference"] = ("written", ref_csv.name)
    except ReferenceRefusedError as exc:
        if exc.rom_report is not None:
            click.echo(exc.rom_report.summary())
        reason = _reason(exc)
        click.echo(f"  reference refused: {reason}")
        if exc.rom_report is None:
            return {"reference": ("refused", reason)} | not_run
        try:  # Table 6 replays it with the excess flagged, as the paper's own Table 6 shows
            ref = reference_stage(angles_csv, source=str(angles), input_name=angles.name,
                                  posture=ex.posture, rom_policy="warn")
        except ReferenceRefusedError as again:
            return {"reference": ("refused", f"{reason}; with --on-rom-violation warn: "
                                  f"{_reason(again)}")} | not_run
        click.echo(f"  built with --on-rom-violation warn for Table 6: {ref_csv.name} "
                   "(the excess flagged)")
        outcomes["reference"] = ("flagged", f"refused: {reason}; built with "
                                 f"--on-rom-violation warn for Table 6: {ref_csv.name}")
    write_reference(ref, ref_csv, outs=outs)
    refused = fivebar_of_reference(ref, output / fivebar_csv, outs)
    if refused is not None:
        click.echo(f"  five-bar refused: {refused}")
        outcomes["five-bar"] = ("refused", refused)
    else:
        outcomes["five-bar"] = ("written", fivebar_csv)
    for way, fc, _ in REPLAY_WAYS:
        replay_dir = output / f"{stem}_{way}"
        try:
            done = replay_reference_file(ref_csv, replay_dir,
                                         replace(settings, friction_compensation=fc), outs)
        except InputError as exc:
            click.echo(f"  replay refused: {_reason(exc)}")
            outcomes[way] = ("refused", _reason(exc))
            continue
        outcomes[way] = (done.verdict["status"],
                         f"{done.verdict['summary']}; {replay_dir.name}/report.html")
    return outcomes


def _reason(exc: InputError) -> str:
    return exc.what + (f" ({exc.where})" if exc.where else "")


def _demo_index(output: Path, outcomes: dict[str, dict[str, tuple[str, str]]],
                table6_html: str = "", outs=None) -> str:
    """The demo's index.html (:func:`gonioflow.demo_index.demo_index_html`), its files read here.

    A stage whose name starts with ``replay`` and whose detail ends with a report's name is a
    replay of the exercise; its folder's ``scores.json`` gives its verdict and scores.
    """
    from gonioflow.demo_index import IndexExercise, IndexReplay, demo_index_html
    from gonioflow.jsonio import loads

    exercises = []
    for stem, stages in outcomes.items():
        replays = []
        for stage, (status, detail) in stages.items():
            report = detail.rsplit("; ", 1)[-1]
            if not stage.startswith("replay") or status not in REPLAYED or \
                    not report.endswith("report.html"):
                continue
            folder = (output / report).parent
            staged = folder if outs is None else outs.staged(folder)  # not yet in place
            scores = loads((staged / "scores.json").read_text(encoding="utf-8"),
                           source=str(folder / "scores.json"))
            thumb = f"{folder.name}/thumbnail.png" if (staged / "thumbnail.png").is_file() \
                else None
            label = next((h for way, _, h in REPLAY_WAYS if way == stage), stage)
            replays.append(IndexReplay(label, report, scores, thumb))
        files = {"angle plot": f"{stem}_angles.png", "angles CSV": f"{stem}_angles.csv"}
        for stage, what in (("reference", "reference"), ("five-bar", "five-bar CSV")):
            status, detail = stages.get(stage, ("not run", ""))
            if status == "written":
                files[what] = detail
                if stage == "reference":
                    files["reference sidecar"] = detail.removesuffix(".csv") + ".json"
        exercises.append(IndexExercise(stem, stages, files, replays))
    intro = ("The bundled synthetic session, from calibration to replay against the simulated "
             "robot. A refusal is a safety check doing its job.")
    return demo_index_html(exercises, intro=intro,
                           table6_html=_DEMO_TABLE6_INTRO + table6_html if table6_html else "")


_DEMO_TABLE6_INTRO = (
    "<h2>Table 6: the replays beside the paper</h2>\n"
    "<p>The replays in the layout of the Nukawa paper's Table 6 (also in "
    '<a href="table6.md">table6.md</a> and <a href="table6.csv">table6.csv</a>): the '
    "paper's experiment, its control law (no friction compensation) on Table 1's plant, "
    "replaying the bundled synthetic exercises. Each ISE and torque cell gives ours, the "
    "paper's and their ratio: of the paper's order, not equal (the exercises are synthetic "
    "demonstrations, not the paper's recordings; docs/replay.md says which cells differ and "
    "why). Exercises 4 and 5 leave Table 4's range of motion, as in the paper's own Table 6 "
    "(q3 = 130 deg, 40 deg of dorsiflexion): they are replayed with the excess flagged in "
    "their verdict.</p>\n")


def demo_table6(output: Path, outcomes: dict[str, dict[str, tuple[str, str]]], outs=None
                ) -> str:
    """The demo's table: ``table6.csv`` and ``table6.md`` in ``output``; returns the HTML.

    A row per exercise of the demo: its replay's figures, or, for an exercise whose reference
    (or replay) was refused, a row saying so with the paper's figures only.
    """
    from gonioflow.atomic import write_text_atomic
    from gonioflow.replay.table6 import (
        ReplayedExercise,
        table6_frame,
        table6_html,
        table6_markdown,
    )
    from gonioflow.synth import exercise

    items = []
    for stem, stages in outcomes.items():
        status = stages.get("replay", ("not run", ""))[0]
        if status in REPLAYED:  # the paper's law
            folder = output / f"{stem}_replay"
            items.append(read_replay_dir(folder if outs is None else outs.staged(folder)))
            continue
        ex = exercise(stem.split("_", 1)[1])
        refused = [(s, stages[s][1]) for s in ("angles", "reference", "replay")
                   if stages.get(s, ("",))[0] == "refused"]
        note = (f"the {refused[0][0]} was refused ({refused[0][1]})" if refused
                else f"the replay did not run ({status})")
        items.append(ReplayedExercise(f"{stem}_replay", ex.number, ex.backrest_deg, None,
                                      note=note))
    frame = table6_frame(items)
    write = write_text_atomic if outs is None else outs.write_text
    write(output / "table6.md", table6_markdown(frame))
    write(output / "table6.csv", frame.to_csv(index=False))
    return table6_html(frame)
