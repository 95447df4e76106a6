"""``gonioflow angles``: calibrated, filtered, resampled joint angles (the Angles CSV)."""

from __future__ import annotations

from pathlib import Path

import click

from gonioflow.cli.files import read_json, refuse_overwriting_input, resolved
from gonioflow.errors import InputError


@click.command("angles")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--calibration", "cal_path", type=click.Path(path_type=Path), required=True,
              help="Calibration JSON written by `gonioflow calibrate` for this device.")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="Angles CSV to write (time_s, then the calibrated joints' "
                   "hip_flexion_deg, knee_flexion_deg, ankle_dorsiflexion_deg), or an OpenSim "
                   "motion file OUT.mot (gait2392 coordinates, see --side).")
@click.option("--side", type=click.Choice(["right", "left"]),
              help="The leg of a .mot output: coordinates _r (right, the default) or _l.")
@click.option("--cutoff-hz", type=float, default=6.0, show_default=True,
              help="Low-pass cutoff (zero-phase Butterworth).")
@click.option("--order", type=int, default=5, show_default=True,
              help="Butterworth order per pass (the forward-backward response has twice it).")
@click.option("--winter", "winter_correction", is_flag=True,
              help="Winter's dual-pass correction: the zero-phase response is -3 dB at the "
                   "cutoff (without it, lower).")
@click.option("--output-rate-hz", "output_rate_hz", type=float, default=50.0,
              show_default=True, help="Output rate (the robot's 50 Hz).")
@click.option("--rate-hz", type=float,
              help="The recording's sampling rate, for a file that states none (a DataLOG "
                   "export); refused when the file states another.")
@click.option("--derivatives", "with_derivatives", is_flag=True,
              help="Add velocity (_dps), acceleration (_dps2) and jerk (_dps3) columns.")
@click.option("--method", type=click.Choice(["filtered", "kalman"]), default="filtered",
              show_default=True, help="Derivative method.")
@click.option("--max-gap-ms", type=float, default=20.0, show_default=True,
              help="Longest dropped-sample gap filled by interpolation.")
@click.option("--split-gaps", is_flag=True, help="Split the recording at longer gaps instead "
              "of refusing it.")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path),
              help="Draw raw (nominal), calibrated and filtered angles per joint to a PNG.")
@click.option("--repetitions", "with_repetitions", is_flag=True,
              help="Also write the exercise's repetitions beside the Angles CSV (ANGLES.reps.csv:"
                   " start, end, duration, peak and per joint range and peak speed; "
                   "docs/filters.md).")
@click.option("--suggest-cutoff", is_flag=True,
              help="Print the cutoff Winter's residual analysis suggests for each joint.")
def angles(file: Path, cal_path: Path, output: Path | None, side: str | None, cutoff_hz: float,
           order: int, winter_correction: bool, output_rate_hz: float, rate_hz: float | None,
           with_derivatives: bool, method: str, max_gap_ms: float, split_gaps: bool,
           plot_path: Path | None, with_repetitions: bool, suggest_cutoff: bool) -> None:
    """Calibrated, filtered joint angles of FILE, resampled for the robot (50 Hz by default).

    The joints are the calibration's (one, two or three); -o OUT.mot writes them as an
    OpenSim motion file instead of the Angles CSV.
    """
    from gonioflow.calibrate import Calibration
    from gonioflow.cli.outputs import write_angles
    from gonioflow.ingest import read_recording
    from gonioflow.pipeline import angles_stage

    if output is None and not suggest_cutoff and plot_path is None:
        raise InputError(str(file), "nothing to do: give -o ANGLES.csv (or --plot, "
                         "--suggest-cutoff)")
    if output is not None and output.suffix.lower() not in (".csv", ".mot"):
        raise InputError(str(output), "the Angles output must be a .csv file (or an OpenSim "
                         ".mot file)")
    if side is not None and (output is None or output.suffix.lower() != ".mot"):
        raise InputError("--side", "is for an OpenSim .mot output (-o OUT.mot)")
    side = side or "right"
    if with_repetitions and output is None:
        raise InputError("--repetitions", "needs -o ANGLES.csv (the repetitions go beside it, "
                         "in ANGLES.reps.csv)")
    reps_path = output.with_suffix(".reps.csv") if with_repetitions else None
    if plot_path is not None and plot_path.suffix.lower() != ".png":
        raise InputError(str(plot_path), "the plot must be a .png file")
    from gonioflow.cli.replay_options import finite

    finite("--cutoff-hz", cutoff_hz, low=0.0)  # each named on its own
    finite("--order", order, low=1, strict=False)
    finite("--output-rate-hz", output_rate_hz, low=0.0)
    finite("--max-gap-ms", max_gap_ms, low=0.0, strict=False)
    if output is not None and plot_path is not None and resolved(output) == resolved(plot_path):
        raise InputError(str(output), "-o and --plot name the same file")
    if reps_path is not None and plot_path is not None and reps_path.resolve() == \
            plot_path.resolve():
        raise InputError(str(plot_path), "--plot names the repetitions file")
    for out in (output, plot_path, reps_path):
        if out is not None and out.is_dir():
            raise InputError(str(out), "is a directory; give a file name")
    for out in (output, plot_path, reps_path):
        if out is not None:
            refuse_overwriting_input(out, file, cal_path)
    cal = Calibration.from_dict(read_json(cal_path), source=str(cal_path))
    rec = read_recording(file, rate_hz=rate_hz)
    stage = angles_stage(rec, cal, cal_source=str(cal_path), cutoff_hz=cutoff_hz, order=order,
                         rate_hz=output_rate_hz, with_derivatives=with_derivatives, method=method,
                         max_gap_s=max_gap_ms / 1000.0, split_gaps=split_gaps,
                         winter_correction=winter_correction)
    result = stage.conditioned
    mot = None
    if output is not None and output.suffix.lower() == ".mot":
        from gonioflow.opensim_mot import format_mot

        try:
            mot = format_mot(result.frame, side=side, name=output.stem)
        except ValueError as exc:
            raise InputError(str(output), str(exc)) from None
    if suggest_cutoff:
        _print_suggestions(rec, result, order=order, winter_correction=winter_correction)
    png = None
    if plot_path is not None:  # everything is computed before anything is written
        from gonioflow.plot_angles import conditioning_png

        png = conditioning_png(rec, cal, result)
    reps_csv = None if reps_path is None else repetitions_csv(stage)
    from gonioflow.atomic import OutputSet

    if output is None and png is None and reps_csv is None:
        return
    # the CSV, its repetitions and its plot, or none of them
    with OutputSet(_common_folder(output, plot_path, reps_path)) as outs:
        if mot is not None:
            outs.write_text(output, mot)
            click.echo(f"{len(result.frame)} rows at {result.report['rate_hz']:g} Hz written to "
                       f"{output} (OpenSim motion, {side} leg)")
        elif output is not None:
            write_angles(stage, output, split_gaps=split_gaps, outs=outs)
        if reps_csv is not None:
            outs.write_text(reps_path, reps_csv)
            click.echo(f"{max(0, reps_csv.count(chr(10)) - 1)} repetition(s) written to "
                       f"{reps_path}")
        if png is not None:
            outs.write_bytes(plot_path, png)
            click.echo(f"plot written to {plot_path}")


def _common_folder(*paths: Path | None) -> Path:
    """The deepest folder holding every given path (the output set's root)."""
    import os

    return Path(os.path.commonpath([p.absolute().parent for p in paths if p is not None]))


def repetitions_csv(stage) -> str:
    """The repetitions of an angles stage's frame as CSV text (one row each, units in the keys).

    On the whole frame (the parts of a recording split at a gap keep their times); see
    :func:`gonioflow.filters.repetitions.find_repetitions`.
    """
    import pandas as pd

    from gonioflow.angles_csv import ANGLE_NAMES
    from gonioflow.filters.repetitions import find_repetitions, repetition_rows

    frame = stage.conditioned.frame
    names = [n for n in ANGLE_NAMES if n in frame.columns]
    t = frame["time_s"].to_numpy()
    reps = find_repetitions(t, {n: frame[n].to_numpy() for n in names}) if t.size >= 3 else []
    rows = repetition_rows(reps)
    columns = ["repetition", "start_s", "end_s", "duration_s", "peak_s", "dominant_joint"] + [
        f"{n.removesuffix('_deg')}_{what}" for n in names
        for what in ("min_deg", "max_deg", "range_deg", "peak_velocity_dps")]
    return pd.DataFrame(rows, columns=columns).to_csv(index=False, float_format="%.6g")


def _print_suggestions(rec, result, *, order: int, winter_correction: bool) -> None:
    """Winter's residual analysis of each calibrated joint, on the longest gap-filled segment."""
    from gonioflow.angles_csv import angle_joints
    from gonioflow.filters.errors import FilterInputError
    from gonioflow.filters.residual import residual_analysis
    from gonioflow.joints import ANGLE_COLUMNS

    fs_hz = rec.devices[0].sampling_rate_hz
    _, x = max(result.segments, key=lambda seg: seg[1].shape[0])
    for joint in angle_joints(result.frame.columns):
        name = ANGLE_COLUMNS[joint]
        k = result.columns.index(name)  # the segments' columns are the calibration's
        try:
            ra = residual_analysis(x[:, k], fs_hz=fs_hz, order=order,
                                   winter_correction=winter_correction)
        except FilterInputError as exc:
            click.echo(f"{name}: no suggestion ({exc})")
            continue
        click.echo(f"{name}: Winter's residual analysis suggests a cutoff of "
                   f"{ra.suggested_cutoff_hz:.1f} Hz")
