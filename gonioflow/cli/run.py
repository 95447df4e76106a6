"""``gonioflow run``: the whole pipeline on one recording, stage by stage, into one folder.

Angles, reference, five-bar actuator references (where the device reaches: a refusal is a
printed note and the run goes on) and replay, each stage the same library function
(:mod:`gonioflow.pipeline`) and the same files as its own command (``gonioflow angles``,
``reference``, ``fivebar``, ``replay``), so the run and the commands cannot drift apart. Every
intermediate file is written into DIR. Exit 2 with the one-line error at the first refusal of
the angles or the reference (nothing of the later stages is written); exit 1, outputs kept,
when the replay's verdict is not safe, as ``gonioflow replay`` does; 0 when it is safe.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow.cli.files import refuse_file_as_folder, refuse_overwriting_input
from gonioflow.cli.replay_options import replay_options
from gonioflow.cli.types import POSTURE, ROM_POLICY, SPEED, posture_help
from gonioflow.errors import InputError

if TYPE_CHECKING:
    from gonioflow.atomic import OutputSet
    from gonioflow.replay.setup import ReplaySettings


@click.command("run")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--calibration", "cal_path", type=click.Path(path_type=Path), required=True,
              help="Calibration JSON written by `gonioflow calibrate` for this device.")
@click.option("--posture", type=POSTURE,
              help=f"Posture ({posture_help()}); sets the rest pose.")
@click.option("--backrest-deg", type=float, help="Backrest angle, instead of the posture's.")
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Folder for angles.csv/.png, ref.csv/.json, fivebar.csv and replay/.")
@click.option("--limits", "limits_path", type=click.Path(path_type=Path),
              help="Limits TOML for the reference (see gonioflow reference --help).")
@click.option("--on-rom-violation", "rom_policy", default="refuse", show_default=True,
              type=ROM_POLICY,
              help="What the reference does when the angles leave the range of motion.")
@click.option("--speed", type=SPEED, default=1.0, show_default=True,
              help="Play the exercise this many times faster (0.5: half speed); auto: the "
                   "fastest up to 1 that follows the demonstration within 5 deg (see "
                   "gonioflow reference --help).")
@replay_options()
def run(file: Path, cal_path: Path, posture: str | None, backrest_deg: float | None,
        out_dir: Path, limits_path: Path | None, rom_policy: str, speed: float | str,
        replay_settings: ReplaySettings) -> None:
    """Recording to replay report in one go: angles, reference, five-bar, replay, into DIR.

    Writes DIR/angles.csv and DIR/angles.png (50 Hz angles with derivatives), DIR/ref.csv and
    its sidecar DIR/ref.json, DIR/fivebar.csv (skipped with a note when the five-bar device
    cannot follow), and DIR/replay/ (trace.csv, scores.json, plots, report.html). Stops with
    the one-line error and exit 2 at the first refusal of the angles or the reference. The
    replay covers the whole reference and ends with its verdict: exit 0 safe, 1 not safe
    (outputs kept), 2 bad input. The replay options are ``gonioflow replay``'s (the paper's
    law by default; --friction-compensation, --stop-on-violation, the subject, the gains).
    """
    from gonioflow.atomic import OutputSet

    if posture is None and backrest_deg is None:  # before anything is written
        raise InputError(str(file), "give --posture (or --backrest-deg)")
    refuse_file_as_folder(out_dir)
    with OutputSet(out_dir) as outs:  # every file lands at the end, or none (a refusal)
        done = _stages(file, cal_path, posture, backrest_deg, out_dir, limits_path, rom_policy,
                       speed, replay_settings, outs)
    if not done.safe:
        sys.exit(1)  # not safe: outputs kept, as gonioflow replay
    click.echo(f"run output in {out_dir}; report {out_dir / 'replay' / 'report.html'}")


def _stages(file: Path, cal_path: Path, posture: str | None, backrest_deg: float | None,
            out_dir: Path, limits_path: Path | None, rom_policy: str, speed: float,
            replay_settings: ReplaySettings, outs: OutputSet):
    """The four stages into ``outs``; the replay."""
    from gonioflow.calibrate import Calibration
    from gonioflow.cli.files import read_json, read_limits, refuse_clobbering_sidecar
    from gonioflow.cli.outputs import (
        fivebar_of_reference,
        replay_reference_file,
        write_angles,
        write_reference,
    )
    from gonioflow.ingest import read_recording
    from gonioflow.pipeline import ReferenceRefusedError, angles_stage, reference_stage
    from gonioflow.plot_angles import conditioning_png
    from gonioflow.reference_io import sidecar_path

    angles_csv, angles_png = out_dir / "angles.csv", out_dir / "angles.png"
    ref_csv = out_dir / "ref.csv"

    click.echo("[1/4] angles")
    for out in (angles_csv, angles_png):
        refuse_overwriting_input(out, file, cal_path)
    cal = Calibration.from_dict(read_json(cal_path), source=str(cal_path))
    rec = read_recording(file)
    angles = angles_stage(rec, cal, cal_source=str(cal_path))
    png = conditioning_png(rec, cal, angles.conditioned)
    write_angles(angles, angles_csv, outs=outs)
    outs.write_bytes(angles_png, png)
    click.echo(f"plot written to {angles_png}")

    click.echo("[2/4] reference")
    side = sidecar_path(ref_csv)
    for out in (ref_csv, side):
        refuse_overwriting_input(out, angles_csv, *([limits_path] if limits_path else []))
    refuse_clobbering_sidecar(side)
    limits, rom_limits = read_limits(limits_path, source=str(angles_csv))
    try:
        # a refusal names the recording: the angles it refers to are not kept (nothing is
        # written when a stage refuses), and their times are the recording's
        ref = reference_stage(angles.csv_text, source=str(file), input_name=angles_csv.name,
                              posture=posture, backrest_deg=backrest_deg, limits=limits,
                              rom_limits=rom_limits, rom_policy=rom_policy, speed=speed)
    except ReferenceRefusedError as exc:
        if exc.rom_report is not None:
            click.echo(exc.rom_report.summary())
        raise
    write_reference(ref, ref_csv, limits=limits, outs=outs)

    click.echo("[3/4] five-bar")
    refused = fivebar_of_reference(ref, out_dir / "fivebar.csv", outs)
    if refused is not None:
        click.echo(f"  five-bar skipped: {refused}")

    click.echo("[4/4] replay")
    done = replay_reference_file(ref_csv, out_dir / "replay", replay_settings, outs)
    return done
