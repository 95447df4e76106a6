"""A stage's output files and the lines that say so, shared by the commands that run the stage.

``gonioflow reference`` and ``run``/``demo``/``sweep`` write a reference the same way
(:func:`write_reference`), ``gonioflow fivebar`` and ``run``/``demo`` a five-bar CSV
(:func:`write_fivebar`), ``gonioflow replay`` and ``run``/``demo`` a replay folder
(:func:`write_replay`). Each helper writes into the command's
:class:`~gonioflow.atomic.OutputSet` (``outs``): the command's files land together when it
succeeds, and none of them when it fails; without ``outs`` the helper's own files are a set.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow.atomic import OutputSet
from gonioflow.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from gonioflow.pipeline import AnglesStage, Replayed
    from gonioflow.trajectories.limits import KinematicLimits
    from gonioflow.trajectories.reference import Reference

#: What a replay folder holds (refused as outputs over the replay's inputs).
REPLAY_FILES = ("trace.csv", "scores.json", "report.html") + tuple(
    f"{name}.png"
    for name in ("overlay", "angles", "error", "torque", "velocity", "leg", "thumbnail"))


@contextlib.contextmanager
def output_set(outs: OutputSet | None, root: Path) -> Iterator[OutputSet]:
    """``outs``, or a set of its own in ``root`` committed at the end of the block."""
    if outs is not None:
        yield outs
        return
    with OutputSet(root) as own:
        yield own


def write_angles(stage: AnglesStage, output: Path, *, split_gaps: bool = False,
                 outs: OutputSet | None = None) -> None:
    """Write the Angles CSV and say how many rows, the gaps filled and where it was split."""
    result = stage.conditioned
    with output_set(outs, output.absolute().parent) as o:
        o.write_text(output, stage.csv_text)
    filled = result.report["gaps_filled"]
    where = ", ".join(f"{1000 * g['duration_s']:.0f} ms at t = {g['time_s']:.3f} s"
                      for g in filled[:5]) + (" ..." if len(filled) > 5 else "")
    click.echo(f"{len(result.frame)} rows at {result.report['rate_hz']:g} Hz written to {output}"
               + (f"; {len(filled)} gap(s) filled: {where}" if filled else "")
               + (f"; split at {result.report['split_at_s']}" if split_gaps
                  and result.report["split_at_s"] else ""))


def write_reference(ref: Reference, output: Path, *, limits: KinematicLimits | None = None,
                    quiet: bool = False, outs: OutputSet | None = None) -> tuple[bytes, str]:
    """Write a reference (verified as written) and its sidecar; the bytes and the sidecar text.

    The sidecar is moved into place first, then the reference (one set with the command's
    other outputs). Unless ``quiet``, prints what ``gonioflow reference`` prints.
    """
    from gonioflow.pipeline import reference_content
    from gonioflow.reference_io import sidecar_path, sidecar_text

    side = sidecar_path(output)
    content = reference_content(ref, output.suffix, limits=limits, output=str(output))
    text = sidecar_text(ref)
    with output_set(outs, output.absolute().parent) as o:
        o.write_text(side, text)
        o.write_bytes(output, content)
    if not quiet:
        phases = ref.sidecar["phases_s"]
        rom = ref.sidecar["rom"]
        click.echo(f"{len(ref.time_s)} samples at {ref.sidecar['rate_hz']:g} Hz "
                   f"({ref.time_s[-1]:.2f} s: approach {phases['approach'][1]:.2f} s, return "
                   f"{phases['return'][1] - phases['return'][0]:.2f} s) written to {output}; "
                   f"sidecar {side}")
        dev = ", ".join(f"{j} {d['max_deg']:.2f}" for j, d in ref.deviation.items()
                        if isinstance(d, dict))
        click.echo(f"deviation from the demonstration, max deg: {dev}")
        doc = ref.sidecar
        if doc.get("speed_requested") == "auto":
            tol = doc["deviation"].get("max_deviation_deg")
            click.echo(f"--speed auto: {doc['speed']:g}, the fastest factor up to 1 that keeps "
                       "the reference within "
                       + (f"{tol:g} deg of its demonstration" if tol is not None
                          else "any deviation (--max-deviation-deg inf)"))
        if rom["policy"] in ("clamp", "scale") and rom["violations"] and \
                "deviation_from_input" in doc:
            given = ", ".join(f"{j} {d['max_deg']:.2f}"
                              for j, d in doc["deviation_from_input"].items()
                              if isinstance(d, dict))
            click.echo(f"deviation from the angles as given ({rom['policy']} included), max "
                       f"deg: {given}")
        held = (doc.get("provenance") or {}).get("held_joints") or {}
        if held:
            click.echo("held: " + ", ".join(f"{j} at {h['angle_deg']:g} deg ({h['from']})"
                                            for j, h in held.items()))
        if rom["violations"]:
            click.echo(f"range of motion: {len(rom['violations'])} violation(s), policy "
                       f"{rom['policy']}")
    return content, text


def format_fivebar_csv(traj) -> str:
    """The five-bar CSV: time to 1 us, lengths to 1 nm, angles to 1e-9 rad."""
    import numpy as np

    cols = traj.columns()
    names = list(cols)
    formats = ["%.6f" if n == "time_s" else "%.9f" for n in names]
    table = np.column_stack([cols[n] for n in names])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, table, fmt=formats, delimiter=",", newline="\n")
    return buf.getvalue()


def argmin_text(values: np.ndarray, t: np.ndarray, scale: float = 1.0, unit: str = "m",
                digits: int = 3) -> str:
    """``<least value> <unit> at t = <its time> s``."""
    import numpy as np

    i = int(np.argmin(values))
    return f"{values[i] * scale:.{digits}f} {unit} at t = {t[i]:.3f} s"


def margins_text(traj) -> str:
    """The least boundary and parallel margins of a five-bar trajectory, one line."""
    t = traj.time_s
    return ("least margins: chain 1 " + argmin_text(traj.boundary_margin_m[:, 0], t)
            + ", chain 2 " + argmin_text(traj.boundary_margin_m[:, 1], t)
            + ", parallel " + argmin_text(traj.parallel_margin_rad, t, 180.0 / math.pi,
                                          "deg", 2))


def write_fivebar(traj, output: Path, *, kind: str, rates_from: str,
                  outs: OutputSet | None = None) -> None:
    """Write the five-bar CSV and say so (``kind``: the input's; ``rates_from``: its rates)."""
    with output_set(outs, output.absolute().parent) as o:
        o.write_text(output, format_fivebar_csv(traj))
    click.echo(f"{traj.time_s.size} rows written to {output} ({kind}, heel rates from "
               f"{rates_from}); " + margins_text(traj))


def write_replay(done: Replayed, out_dir: Path, *, title: str,
                 reference_csv: Path | None = None, outs: OutputSet | None = None) -> None:
    """Write a replay's folder (trace, scores, plots, report) and print its summary lines.

    With ``reference_csv`` (the replayed file), the report draws the recorded demonstration
    the reference was built from (:func:`read_demonstration`) where it is found. The files
    are one output set (``outs``, or a set of their own).
    """
    import os

    from gonioflow.pipeline import replay_files
    from gonioflow.reference_io import sidecar_path
    from gonioflow.replay.report import write_trace_csv

    demo, note, side = (None, "the reference file was not given", None)
    links: dict[str, str] = {}
    if reference_csv is not None:
        # in an output set the reference, its sidecar and its angles are still staged
        demo, note, side = read_demonstration(
            reference_csv if outs is None else outs.staged(reference_csv))

        def rel(path: Path) -> str:
            return Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()

        if demo is not None:
            links["demonstration"] = rel(reference_csv.parent / demo.source)
        links["reference"] = rel(reference_csv)
        if sidecar_path(reference_csv).is_file():
            links["reference sidecar"] = rel(sidecar_path(reference_csv))
    files = replay_files(done, title=title, demonstration=demo, demonstration_note=note,
                         sidecar=side, links=links, trace=False)
    with output_set(outs, out_dir) as o:
        trace = o.path(out_dir / "trace.csv")
        try:  # streamed: a long replay's trace is never one string in memory
            with open(trace, "w", encoding="utf-8", newline="\n") as fh:
                write_trace_csv(done.result, fh)
        except OSError as exc:
            raise InputError(str(out_dir / "trace.csv"),
                             f"cannot be written ({exc.strerror or exc})") from None
        for name, content in files.items():
            if isinstance(content, bytes):
                o.write_bytes(out_dir / name, content)
            else:
                o.write_text(out_dir / name, content)
    doc, result = done.scores, done.result
    joints = doc["joints"]
    click.echo(f"{result.n_ticks} of {result.reference_ticks} ticks replayed; normalized ISE "
               "deg^2: " + ", ".join(f"{j} {v['normalized_ise_deg2']:.3g}"
                                     for j, v in joints.items())
               + "; max |error| deg: " + ", ".join(f"{j} {v['max_abs_error_deg']:.2f}"
                                                   for j, v in joints.items())
               + f"; saturated ticks {doc['saturated_ticks_any_motor']}")
    if "realtime" in done.inputs:
        rt = doc["realtime"]
        click.echo(f"realtime: lateness max {rt['lateness_s']['max'] * 1e3:.3f} ms, p99 "
                   f"{rt['lateness_s']['p99'] * 1e3:.3f} ms, jitter {rt['jitter_s'] * 1e3:.3f} "
                   f"ms; deadline misses {rt['deadline_misses']}; safe-action ticks "
                   f"{rt['safe_action_ticks']}")
    click.echo(f"outputs in {out_dir}")
    echo_verdict(done.verdict, out_dir)


def echo_verdict(verdict: dict, out_dir: Path | None = None) -> None:
    """Print a replay's verdict: its summary line, then one ``advice:`` line per advice.

    ``verdict: safe ...`` on stdout; a verdict that is not safe on stderr, with its advice.
    """
    where = "" if out_dir is None else f"; outputs in {out_dir}"
    if verdict.get("abort"):  # a plant lost mid-run: the command says so in its own line
        return
    if verdict["safe"]:
        click.echo(f"verdict: {verdict['summary']}")
        return
    click.echo(f"verdict: {verdict['summary']}{where}", err=True)
    for line in verdict["advice"]:
        click.echo(f"advice: {line}", err=True)


def read_demonstration(reference_csv: Path):
    """The Angles CSV a reference was built from, on the replay's clock, or why not.

    The sidecar's ``provenance.input`` names it; it is looked for beside the reference and
    used only when its SHA-256 is the sidecar's ``provenance.sha256`` (the file the reference
    was built from, unchanged). A partial Angles CSV (a knee-only session) gives NaN angles
    for the joints it lacks (the reference holds them). Returns ``(Demonstration or None, why
    not or None, sidecar or None)``; never refuses: the replay does not need it.
    """
    import hashlib

    from gonioflow.angles_csv import ANGLE_NAMES, parse_angles_csv
    from gonioflow.errors import InputError
    from gonioflow.jsonio import loads
    from gonioflow.reference_io import sidecar_path
    from gonioflow.replay.report import align_demonstration

    side_path = sidecar_path(reference_csv)
    try:
        side = loads(side_path.read_text(encoding="utf-8"), source=str(side_path))
    except (OSError, UnicodeDecodeError, InputError, ValueError):
        return None, f"no readable sidecar {side_path.name}", None
    if not isinstance(side, dict):
        return None, f"{side_path.name} is not a sidecar", None
    prov = side.get("provenance") if isinstance(side.get("provenance"), dict) else {}
    name = prov.get("input")
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        return None, "the sidecar names no Angles CSV", side
    path = reference_csv.parent / name
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return None, f"{name} was not found beside the reference", side
    if hashlib.sha256(text.encode()).hexdigest() != prov.get("sha256"):
        return None, f"{name} is not the file the reference was built from (SHA-256 differs)", \
            side
    try:  # a knee-only session's Angles CSV too: the joints it lacks (held) as NaN
        frame = parse_angles_csv(text, source=str(path), partial=True)
        angles = frame.reindex(columns=ANGLE_NAMES).to_numpy(dtype=float)
        demo = align_demonstration(frame["time_s"].to_numpy(), angles, side, source=name)
    except (InputError, ValueError, KeyError) as exc:
        return None, f"{name} could not be used ({exc})", side
    return demo, None, side


def fivebar_of_reference(ref: Reference, output: Path, outs: OutputSet | None = None
                         ) -> str | None:
    """The five-bar stage of ``run`` and ``demo``: write ``output`` or say why not.

    The shipped geometry and the default margins, as ``gonioflow fivebar REF.csv -o OUT``;
    returns None when written, else the device's refusal (``<why> (t = ... s)``); then an
    earlier run's ``output`` is removed with the set's commit (it is not this reference's).
    """
    from gonioflow.cli.files import load_geometry
    from gonioflow.pipeline import fivebar_stage
    from gonioflow.trajectories.fivebar import FiveBarError

    try:
        traj = fivebar_stage(ref, load_geometry(None))
    except FiveBarError as exc:
        if outs is not None:
            outs.remove(output)
        return str(exc) + (f" (t = {exc.time_s:.3f} s)" if exc.time_s is not None else "")
    write_fivebar(traj, output, kind="Reference CSV", rates_from="velocity columns", outs=outs)
    return None


def replay_reference_file(ref_csv: Path, out_dir: Path, settings,
                          outs: OutputSet | None = None) -> Replayed:
    """The replay stage of ``run`` and ``demo``: the reference file read back, replayed, written.

    As ``gonioflow replay REF.csv -o DIR`` with ``settings``: the reference as its file holds it
    (at the controller's period), the folder written even when the supervisor stopped the
    replay (the caller exits 1 then). ``ref_csv`` may be one of ``outs``' staged files.
    """
    import warnings

    from gonioflow.cli.files import read_reference, refuse_overwriting_input
    from gonioflow.pipeline import replay_models, replay_stage
    from gonioflow.reference_io import sidecar_path

    side = sidecar_path(ref_csv)
    for name in REPLAY_FILES:
        refuse_overwriting_input(out_dir / name, ref_csv, side)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        models = replay_models(settings)
    staged = ref_csv if outs is None else outs.staged(ref_csv)
    ref, facts = read_reference(staged, dt_s=settings.ts_s, name=ref_csv)
    for w in caught:
        click.echo(f"warning: {w.message}", err=True)
    info = {"file": ref_csv.name, "sha256": facts["sha256"], "sidecar": side.name}
    done = replay_stage(ref, settings, reference_info=info, source=str(ref_csv),
                        sidecar_source=str(side), models=models)
    write_replay(done, out_dir, title=f"Replay of {ref_csv.name}", reference_csv=ref_csv,
                 outs=outs)
    return done
