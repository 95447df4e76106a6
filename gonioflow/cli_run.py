"""``gonioflow run``: the whole pipeline on one recording, through the commands themselves.

Angles, reference, five-bar actuator references (where the device reaches: a refusal is a
printed note and the run goes on) and replay, each stage being the existing command run on
the previous stage's file, so the run and the commands cannot drift apart. Every intermediate
file is written into DIR. Exit 2 with the one-line error at the first refusal of the angles or
the reference (nothing of the later stages is written); exit 1, outputs kept, when replay's
safety supervisor stops the replay, as ``gonioflow replay`` does.
"""

from __future__ import annotations

from pathlib import Path

import click

from gonioflow.errors import InputError

POSTURES = ["supine", "sitting", "standing", "reclined"]
ROM_POLICIES = ["refuse", "warn", "clamp", "scale"]


@click.command("run")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--calibration", "cal_path", type=click.Path(path_type=Path), required=True,
              help="Calibration JSON written by `gonioflow calibrate` for this device.")
@click.option("--posture", type=click.Choice(POSTURES),
              help="Posture (backrest 180, 90, 90, 165 deg); sets the rest pose.")
@click.option("--backrest-deg", type=float, help="Backrest angle, instead of the posture's.")
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Folder for angles.csv/.png, ref.csv/.json, fivebar.csv and replay/.")
@click.option("--limits", "limits_path", type=click.Path(path_type=Path),
              help="Limits TOML for the reference (see gonioflow reference --help).")
@click.option("--on-rom-violation", "rom_policy", default="refuse", show_default=True,
              type=click.Choice(ROM_POLICIES),
              help="What the reference does when the angles leave the range of motion.")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Play the exercise this many times faster (0.5: half speed).")
@click.option("--friction-compensation", is_flag=True,
              help="Replay with the model's viscous friction in the law (not the paper's; "
                   "without it the robot trails a moving reference).")
def run(file: Path, cal_path: Path, posture: str | None, backrest_deg: float | None,
        out_dir: Path, limits_path: Path | None, rom_policy: str, speed: float,
        friction_compensation: bool) -> None:
    """Recording to replay report in one go: angles, reference, five-bar, replay, into DIR.

    Writes DIR/angles.csv and DIR/angles.png (50 Hz angles with derivatives), DIR/ref.csv and
    its sidecar DIR/ref.json, DIR/fivebar.csv (skipped with a note when the five-bar device
    cannot follow), and DIR/replay/ (trace.csv, scores.json, plots, report.html). Stops with
    the one-line error and exit 2 at the first refusal of the angles or the reference; exit 1
    (outputs kept) when the replay's safety supervisor stops it.
    """
    from gonioflow.cli_angles import angles as angles_cmd
    from gonioflow.cli_fivebar import fivebar as fivebar_cmd
    from gonioflow.cli_reference import reference as reference_cmd
    from gonioflow.cli_replay import replay as replay_cmd

    if posture is None and backrest_deg is None:  # before anything is written
        raise InputError(str(file), "give --posture (or --backrest-deg)")
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "exists and is not a folder")
    angles_csv, ref_csv = out_dir / "angles.csv", out_dir / "ref.csv"
    ref_args = [str(angles_csv), "-o", str(ref_csv), "--on-rom-violation", rom_policy,
                "--speed", repr(speed)]
    ref_args += ["--posture", posture] if posture else []
    ref_args += ["--backrest-deg", repr(backrest_deg)] if backrest_deg is not None else []
    ref_args += ["--limits", str(limits_path)] if limits_path else []

    _stage(1, "angles", angles_cmd, [str(file), "--calibration", str(cal_path), "-o",
                                     str(angles_csv), "--derivatives", "--plot",
                                     str(out_dir / "angles.png")])
    _stage(2, "reference", reference_cmd, ref_args)
    try:
        _stage(3, "five-bar", fivebar_cmd, [str(ref_csv), "-o", str(out_dir / "fivebar.csv")])
    except InputError as exc:
        click.echo(f"  five-bar skipped: {exc.what}" + (f" ({exc.where})" if exc.where else ""))
    _stage(4, "replay", replay_cmd, [str(ref_csv), "-o", str(out_dir / "replay")]
           + (["--friction-compensation"] if friction_compensation else []))
    click.echo(f"run output in {out_dir}; report {out_dir / 'replay' / 'report.html'}")


def _stage(number: int, what: str, command: click.Command, args: list[str]) -> None:
    """One stage: a progress line, then the command as `gonioflow <command> ARGS` would run it.

    An InputError propagates (the caller decides: stop or note); replay's supervisor stop is
    its ``sys.exit(1)``, which propagates too (exit 1, outputs kept).
    """
    click.echo(f"[{number}/4] {what}")
    command.main(args=args, prog_name=f"gonioflow {command.name}", standalone_mode=False)
