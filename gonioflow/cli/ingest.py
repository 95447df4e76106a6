"""``gonioflow ingest``: what a recording holds, and its samples exported to CSV or Parquet."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from gonioflow.cli.files import refuse_overwriting_input
from gonioflow.errors import InputError
from gonioflow.jsonio import dumps

log = logging.getLogger("gonioflow")


@click.command("ingest")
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
              help="Export only this device (needed when devices have different row counts; "
                   "with -o).")
@click.option("--rate-hz", type=float,
              help="The recording's sampling rate, for a file that states none (a DataLOG "
                   "export); refused when the file states another.")
def ingest(file: Path, output: Path | None, as_json: bool, units: str,
           allow_truncated: bool, device_name: str | None, rate_hz: float | None) -> None:
    """Read a recording (OpenSignals TXT/HDF5/EDF+, DataLOG text) and say what is inside.

    Prints devices, channels (sensor, label, resolution), rate, duration, samples, dropped-sample
    gaps and events. The file type is judged by content, not by extension.
    """
    from gonioflow.ingest import read_recording
    from gonioflow.ingest.summary import format_summary, summarize

    if device_name is not None and output is None:
        raise InputError("--device", "picks the device to export: give -o OUT.csv too (the "
                         "summary lists every device)")
    if output is not None:
        refuse_overwriting_input(output, file)
    rec = read_recording(file, allow_truncated=allow_truncated, rate_hz=rate_hz)
    if output is not None:
        export_samples(_only_device(rec, device_name) if device_name else rec, output,
                       units=units)
        log.info("samples of %s written to %s", file, output)
    summary = summarize(rec)
    if as_json:
        click.echo(dumps(summary, indent=2))
    else:
        click.echo(format_summary(summary))
        if output is not None:
            click.echo(f"samples written to {output}")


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
    if units == "deg" and not any(str(c).endswith("_deg") for c in frame.columns):
        click.echo(f"note: {rec.source} has no GONIO channel: --units deg converts none, the "
                   "samples are exported as recorded", err=True)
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
