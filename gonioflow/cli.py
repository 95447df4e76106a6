"""The ``gonioflow`` command line.

Every command exits 0 on success and 2 on bad input, printing one line
``error: <file>: <what>[, <where>]`` and writing no output file. Commands are imported only when
they run, so ``gonioflow --help`` starts fast.
"""

from __future__ import annotations

import importlib
import json
import logging
import sys
from pathlib import Path

import click

from gonioflow import __version__
from gonioflow.errors import InputError

log = logging.getLogger("gonioflow")

# command name -> "module:attribute" of a click command, imported on first use
LAZY_COMMANDS = {
    "synth": "gonioflow.cli_synth:synth",
    "calibrate": "gonioflow.cli_calibrate:calibrate",
    "angles": "gonioflow.cli_angles:angles",
    "fivebar": "gonioflow.cli_fivebar:fivebar",
    "reference": "gonioflow.cli_reference:reference",
    "validate-model": "gonioflow.cli_validate:validate_model",
    "replay": "gonioflow.cli_replay:replay",
    "plant": "gonioflow.cli_plant:plant",
    "run": "gonioflow.cli_run:run",
    "table6": "gonioflow.cli_table6:table6",
    "sweep": "gonioflow.cli_sweep:sweep",
    "tune": "gonioflow.cli_tune:tune",
}


class _Group(click.Group):
    """A click group whose sub-commands are imported lazily."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *LAZY_COMMANDS})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in LAZY_COMMANDS:
            module, attr = LAZY_COMMANDS[name].split(":")
            return getattr(importlib.import_module(module), attr)
        return super().get_command(ctx, name)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="gonioflow")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
def cli(verbose: int, quiet: bool) -> None:
    """gonioflow: goniometer recordings to safe, validated rehabilitation-robot references."""
    if quiet:
        level = logging.ERROR
    else:
        level = {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)
    for handler in list(log.handlers):
        log.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the CLI, turning refusals into ``error: ...`` and exit code 2."""
    try:
        cli.main(args=argv, prog_name="gonioflow", standalone_mode=False)
    except InputError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("error: aborted", err=True)
        sys.exit(130)
    except click.UsageError as exc:  # a wrong option or argument: one line too
        where = exc.ctx.command_path if exc.ctx else "gonioflow"
        click.echo(f"error: {where}: {exc.format_message()} (see --help)", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except BrokenPipeError:  # `gonioflow ingest x --json | head`
        sys.exit(0)
    except Exception as exc:  # a bug, not bad input: say so in one line unless debugging
        if log.isEnabledFor(logging.DEBUG):
            raise
        click.echo(f"error: internal error: {type(exc).__name__}: {exc} "
                   "(a bug in gonioflow; run with -vv for the traceback)", err=True)
        sys.exit(1)
    sys.exit(0)


@cli.command("ingest")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="Export the samples: OUT.csv or OUT.parquet (needs pyarrow).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON (stable keys).")
@click.option("--units", type=click.Choice(["raw", "deg"]), default="raw", show_default=True,
              help="Exported values: raw counts, or GONIO channels in nominal degrees "
                   "(PLUX transfer function; a first look, not a calibration).")
@click.option("--allow-truncated", is_flag=True,
              help="Keep the complete rows when the last row is cut short.")
@click.option("--device", "device_name",
              help="Export only this device (needed when devices have different row counts).")
def ingest_cmd(file: Path, output: Path | None, as_json: bool, units: str,
               allow_truncated: bool, device_name: str | None) -> None:
    """Read a recording (OpenSignals TXT/HDF5/EDF+, DataLOG text) and say what is inside.

    Prints devices, channels (sensor, label, resolution), rate, duration, samples, dropped-sample
    gaps and events. The file type is judged by content, not by extension.
    """
    from gonioflow.ingest import read_recording
    from gonioflow.ingest.summary import format_summary, summarize

    if output is not None:
        refuse_overwriting_input(output, file)
    rec = read_recording(file, allow_truncated=allow_truncated)
    if output is not None:
        export_samples(_only_device(rec, device_name) if device_name else rec, output,
                       units=units)
        log.info("samples of %s written to %s", file, output)
    summary = summarize(rec)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(format_summary(summary))
        if output is not None:
            click.echo(f"samples written to {output}")


def refuse_overwriting_input(output: Path, *inputs: Path) -> None:
    """Refuse an output path that is one of the inputs (or a recording's annotation sidecar)."""
    out = output.resolve()
    for path in inputs:
        sidecar = path.with_name(f"{path.stem}_EventsAnnotation.txt")
        if out in (path.resolve(), sidecar.resolve()):
            raise InputError(str(output), f"is the input {path}: refusing to overwrite it")


def read_input_bytes(path: Path) -> bytes:
    """The bytes of an input file, or a one-line refusal (missing, not a file, unreadable)."""
    if not path.is_file():
        raise InputError(str(path), "no such file" if not path.exists() else "is not a file")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(str(path), f"cannot be read ({exc.strerror})") from None


def read_input_text(path: Path) -> str:
    """The UTF-8 text of an input file, or a one-line refusal."""
    try:
        return read_input_bytes(path).decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(str(path), "is not UTF-8 text") from None


def _only_device(rec, name: str):
    from dataclasses import replace

    try:
        dev = rec.device(name)
    except KeyError as exc:
        raise InputError(rec.source, exc.args[0]) from None
    return replace(rec, devices=[dev], events=[e for e in rec.events if e.device == name])


def export_samples(rec: object, output: Path, *, units: str) -> None:
    """Write a recording's samples to CSV or Parquet atomically (by the output's extension)."""
    from gonioflow.atomic import atomic_path

    suffix = output.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise InputError(str(output), "output must end in .csv or .parquet")
    if output.is_dir():
        raise InputError(str(output), "is a directory; give a file name")
    try:
        frame = rec.to_dataframe(values=units)
    except ValueError as exc:
        raise InputError(rec.source, f"{exc} (--device NAME)") from None
    if suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError(str(output), "Parquet export needs pyarrow: "
                             "pip install 'gonioflow[parquet]'") from None
    with atomic_path(output) as tmp:
        if suffix == ".csv":
            frame.to_csv(tmp, index=False, float_format="%.6f" if units == "deg" else None)
        else:
            frame.to_parquet(tmp, index=False)


@cli.command("demo")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("gonioflow-demo"),
              show_default=True, help="Folder for the demo's output.")
def demo_cmd(output: Path) -> None:
    """Run the pipeline on the session bundled in data/ and say where the results are.

    Every recording is read and summarized (<name>.summary.json); the calibration recording is
    calibrated from its protocol (calibration.json); each exercise becomes 50 Hz joint angles
    with derivatives (<name>_angles.csv) and a plot (<name>_angles.png), then a robot
    reference (<name>_ref.csv and its sidecar <name>_ref.json) and the five-bar actuator
    references (<name>_fivebar.csv) where the safety checks allow: a refusal is printed (the
    Table 6 exercises 4 and 5 leave the range of motion; the leg press is out of the five-bar
    device's reach). Each reference is then replayed against the simulated robot with
    --friction-compensation (<name>_replay/: trace, scores, plots, report.html). index.html
    links every replay report and lists each stage's outcome; table6.csv and table6.md (and
    index.html) put the replays beside the paper's Table 6, a row per exercise.
    """
    from gonioflow.angles_csv import format_angles_csv
    from gonioflow.atomic import write_bytes_atomic, write_text_atomic
    from gonioflow.cli_table6 import demo_table6
    from gonioflow.filters.conditioning import angles_frame
    from gonioflow.ingest import read_recording
    from gonioflow.ingest.summary import summarize
    from gonioflow.plot_angles import conditioning_png

    if output.exists() and not output.is_dir():
        raise InputError(str(output), "exists and is not a folder")
    rec, cal, exercises = bundled_session()
    calibration = bundled_session_dir() / "calibration.txt"
    write_text_atomic(output / "calibration.summary.json", json.dumps(summarize(rec), indent=2))
    write_text_atomic(output / "calibration.json", json.dumps(cal.to_dict(), indent=2) + "\n")
    click.echo("replay runs with --friction-compensation: the paper's control law without it "
               "trails a moving reference and the default 10 deg path tolerance stops the run")
    outcomes: dict[str, dict[str, tuple[str, str]]] = {}
    gains = ", ".join(f"{j} {jc.gain_counts_per_deg:.1f}" for j, jc in cal.joints.items())
    click.echo(f"{calibration.name}: {len(rec.events)} button events; gains (counts/deg): "
               f"{gains}" + (f"; {len(cal.warnings)} warning(s)" if cal.warnings else ""))
    for path in exercises:
        rec = read_recording(path)
        write_text_atomic(output / f"{path.stem}.summary.json",
                          json.dumps(summarize(rec), indent=2))
        result = angles_frame(rec, cal, with_derivatives=True, cal_source="calibration.json")
        write_text_atomic(output / f"{path.stem}_angles.csv", format_angles_csv(result.frame))
        write_bytes_atomic(output / f"{path.stem}_angles.png",
                           conditioning_png(rec, cal, result))
        ranges = ", ".join(
            f"{name.split('_')[0]} {result.frame[name].min():.0f}..{result.frame[name].max():.0f}"
            for name in result.frame.columns[1:4])
        click.echo(f"{path.name}: {len(result.frame)} rows at 50 Hz, "
                   f"{len(result.report['gaps_filled'])} gap(s) filled; deg: {ranges}")
        outcomes[path.stem] = {"angles": ("written", f"{path.stem}_angles.csv")}
        outcomes[path.stem] |= _demo_reference(output, path.stem)
    table6_html = demo_table6(output, outcomes)
    click.echo(f"Table 6 beside the paper: {(output / 'table6.md').resolve()}")
    index = output / "index.html"
    write_text_atomic(index, _demo_index(outcomes, table6_html))
    write_text_atomic(output / "README.txt",
                      "gonioflow demo output, from the bundled synthetic session:\n"
                      "- calibration.json: the two-point calibration from the button events\n"
                      "- <exercise>_angles.csv / .png: calibrated, filtered 50 Hz angles\n"
                      "- <exercise>_ref.csv / _ref.json: robot reference and its sidecar\n"
                      "- <exercise>_fivebar.csv: five-bar knee device actuator references\n"
                      "- <exercise>_replay/: replay against the simulated robot (trace.csv, "
                      "scores.json, plots, report.html)\n"
                      "- <recording>.summary.json: what each recording holds\n"
                      "- table6.csv / table6.md: the replays in the layout of the paper's "
                      "Table 6, beside its figures\n"
                      "- index.html: every exercise's stages and a link to its replay report\n")
    click.echo(f"index of the reports: {index.resolve()}")
    click.echo(f"demo output in {output.resolve()}")


def _demo_reference(output: Path, stem: str) -> dict[str, tuple[str, str]]:
    """Reference, five-bar actuator references and replay of one demo exercise, by the commands.

    A refusal (the range of motion, a five-bar singularity) is reported and the demo goes on:
    showing it is part of the demonstration. A reference refusal skips the later stages; a
    five-bar refusal does not keep the reference from its replay. Returns each stage's outcome,
    ``(status, detail)`` with status ``written``, ``refused``, ``stopped`` or ``not run``.
    """
    from gonioflow.cli_fivebar import fivebar as fivebar_cmd
    from gonioflow.cli_reference import reference as reference_cmd
    from gonioflow.cli_replay import replay as replay_cmd
    from gonioflow.synth import exercise

    ex = exercise(stem.split("_", 1)[1])
    angles = output / f"{stem}_angles.csv"
    ref = output / f"{stem}_ref.csv"
    replay_dir = output / f"{stem}_replay"
    steps = [
        (reference_cmd, [str(angles), "--posture", ex.posture, "-o", str(ref)], "reference",
         ref.name),
        (fivebar_cmd, [str(ref), "-o", str(output / f"{stem}_fivebar.csv")], "five-bar",
         f"{stem}_fivebar.csv"),
        (replay_cmd, [str(ref), "-o", str(replay_dir), "--friction-compensation"], "replay",
         f"{replay_dir.name}/report.html"),
    ]
    outcomes: dict[str, tuple[str, str]] = {}
    for command, args, what, written in steps:
        if outcomes.get("reference", ("written",))[0] != "written":
            outcomes[what] = ("not run", "no reference")
            continue
        try:
            command.main(args=args, prog_name=f"gonioflow {command.name}", standalone_mode=False)
        except InputError as exc:
            reason = exc.what + (f" ({exc.where})" if exc.where else "")
            click.echo(f"  {what} refused: {reason}")
            outcomes[what] = ("refused", reason)
            continue
        except SystemExit as exc:  # replay's supervisor stop: exit 1, the outputs are written
            if exc.code != 1:
                raise
            stop = json.loads((replay_dir / "scores.json").read_text(encoding="utf-8"))["stop"]
            outcomes[what] = ("stopped", f"{stop['message']}; {written}")
            continue
        outcomes[what] = ("written", written)
    return outcomes


def _demo_index(outcomes: dict[str, dict[str, tuple[str, str]]], table6_html: str = "") -> str:
    """The demo's index.html: a row per exercise, each stage's outcome, links to the reports.

    ``table6_html`` (:func:`gonioflow.replay.table6.table6_html`) goes below the stage table.
    """
    from html import escape

    stages = ["angles", "reference", "five-bar", "replay"]
    rows = []
    for stem, stage_outcomes in outcomes.items():
        cells = []
        for stage in stages:
            status, detail = stage_outcomes.get(stage, ("not run", ""))
            if stage == "replay" and status in ("written", "stopped"):
                link = f'<a href="{escape(stem)}_replay/report.html">report</a>'
                text = f"{status}: {link}" + (f" ({escape(detail.split(';')[0])})"
                                             if status == "stopped" else "")
            elif status == "written":
                text = f'written: <a href="{escape(detail)}">{escape(detail)}</a>'
            else:
                text = f"{escape(status)}: {escape(detail)}"
            cells.append(f'<td class="{escape(status.replace(" ", "-"))}">{text}</td>')
        rows.append(f"<tr><th>{escape(stem)}</th>{''.join(cells)}</tr>")
    head = "".join(f"<th>{s}</th>" for s in ["exercise", *stages])
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<title>gonioflow demo</title>\n<style>body{font-family:sans-serif;margin:2em}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.3em .6em;"
            "text-align:left;vertical-align:top}.refused,.stopped{background:#fde8e8}"
            ".not-run{color:#888}.paper{color:#666}</style>\n</head>\n<body>\n"
            "<h1>gonioflow demo</h1>\n"
            "<p>The bundled synthetic session, from calibration to replay against the "
            "simulated robot (with --friction-compensation). A refusal is a safety check "
            "doing its job.</p>\n"
            f"<table>\n<tr>{head}</tr>\n" + "\n".join(rows) + "\n</table>\n"
            + (_DEMO_TABLE6_INTRO + table6_html if table6_html else "")
            + "</body>\n</html>\n")


_DEMO_TABLE6_INTRO = (
    "<h2>Table 6: the replays beside the paper</h2>\n"
    "<p>The replays in the layout of the Nukawa paper's Table 6 (also in "
    '<a href="table6.md">table6.md</a> and <a href="table6.csv">table6.csv</a>). They use '
    "--friction-compensation, which the paper's controller does not have, and they replay "
    "synthetic exercises, so the figures are not expected to match the paper's. An exercise "
    "refused before its replay has a row saying so, with the paper's figures only.</p>\n")


def bundled_session() -> tuple:
    """The bundled session: its calibration recording, that calibration, the exercise files."""
    from gonioflow.calibrate import calibrate_recording, parse_protocol
    from gonioflow.ingest import read_recording

    session = bundled_session_dir()
    calibration = session / "calibration.txt"
    protocol_path = session / "calibration_protocol.toml"
    exercises = sorted(p for p in session.glob("[0-9][0-9]_*.txt")
                       if not p.stem.endswith("_truth"))
    if not calibration.is_file() or not protocol_path.is_file() or not exercises:
        raise InputError(str(session), "the bundled session is incomplete")
    rec = read_recording(calibration)
    cal = calibrate_recording(rec, parse_protocol(protocol_path.read_text(),
                                                  source=str(protocol_path)), sha256=rec.sha256)
    return rec, cal, exercises


def bundled_session_dir() -> Path:
    """The folder of the sample session shipped with gonioflow (``data/session``)."""
    from importlib.resources import files

    return Path(str(files("gonioflow.data"))) / "session"


if __name__ == "__main__":  # pragma: no cover
    main()
