"""``gonioflow calibrate``: two-point calibration from a recording's button events.

With ``--protocol P.toml`` it runs without questions. Without it, it is a wizard: it lists the
detected events (time, motion, which channel moved), asks the joint and the angle read at each
(offering defaults: events in pairs for hip, knee and ankle, neutral first, then 90, 90 and -30
deg, or, with ``--protocol P.toml --wizard``, the protocol's answers), proposes the montage,
shows the fit and its quality, warns where it should, and asks before saving.
``--save-protocol P.toml`` keeps the answers.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import click

from gonioflow.cli.files import read_input_text, refuse_overwriting_input, resolved
from gonioflow.errors import InputError

DEFAULT_END_DEG = {"hip": 90.0, "knee": 90.0, "ankle": -30.0}


@click.command("calibrate")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--protocol", "protocol_path", type=click.Path(path_type=Path),
              help="Calibration protocol TOML (joint and angle of each button press); "
                   "without it, an interactive wizard asks.")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Calibration JSON to write.")
@click.option("--save-protocol", type=click.Path(path_type=Path),
              help="Also write the protocol used (the wizard's answers) as TOML.")
@click.option("--window-s", type=float, default=0.5, show_default=True,
              help="Window centred on each event for the held value.")
@click.option("--max-motion-deg", type=float, default=1.0, show_default=True,
              help="Refuse an event whose joint moved more than this in the window.")
@click.option("--wizard", is_flag=True,
              help="Ask the questions even with --protocol, offering its answers as defaults.")
@click.option("--rate-hz", type=float,
              help="The recording's sampling rate, for a file that states none (a DataLOG "
                   "export); refused when the file states another.")
def calibrate(file: Path, protocol_path: Path | None, output: Path, save_protocol: Path | None,
              window_s: float, max_motion_deg: float, wizard: bool,
              rate_hz: float | None) -> None:
    """Two-point calibration of the hip, knee and ankle (any of them) from FILE's holds.

    The protocol's events name the joints calibrated: one, two or all three.
    """
    import math

    from gonioflow.atomic import OutputSet
    from gonioflow.calibrate import calibrate_recording, format_protocol, parse_protocol
    from gonioflow.ingest import read_recording

    if not all(math.isfinite(v) and v > 0 for v in (window_s, max_motion_deg)):
        raise InputError(str(file), "--window-s and --max-motion-deg must be finite numbers > 0")
    if output.suffix.lower() != ".json":
        raise InputError(str(output), "the calibration output must be a .json file")
    if save_protocol is not None:
        if save_protocol.suffix.lower() != ".toml":
            raise InputError(str(save_protocol), "--save-protocol must be a .toml file")
        if resolved(save_protocol) == resolved(output):
            raise InputError(str(save_protocol), "--save-protocol and -o name the same file")
    for out in (output, save_protocol):
        if out is not None and out.is_dir():
            raise InputError(str(out), "is a directory; give a file name")
    inputs = [file] + ([protocol_path] if protocol_path else [])
    for out in (output, save_protocol):
        if out is not None:
            refuse_overwriting_input(out, *inputs)
    rec = read_recording(file, rate_hz=rate_hz)
    if protocol_path is not None:
        protocol = parse_protocol(read_input_text(protocol_path), source=str(protocol_path))
    if protocol_path is None or wizard:
        with _answers(file):
            protocol = _wizard(rec, window_s=window_s,
                               defaults=protocol if protocol_path is not None else None)
    cal = calibrate_recording(rec, protocol, sha256=rec.sha256, window_s=window_s,
                              max_motion_deg=max_motion_deg)
    click.echo(format_fit(cal))
    for warning in cal.warnings:
        click.echo(f"warning: {warning}", err=True)
    if protocol_path is None or wizard:
        with _answers(file):
            save = click.confirm(f"Save the calibration to {output}?", default=True)
        if not save:
            click.echo("calibration not saved")
            return
    from gonioflow.jsonio import dumps

    roots = [p.absolute().parent for p in (output, save_protocol) if p is not None]
    with OutputSet(os.path.commonpath(roots)) as outs:  # the calibration and its protocol
        outs.write_text(output, dumps(cal.to_dict(), indent=2) + "\n")
        if save_protocol is not None:
            outs.write_text(save_protocol, format_protocol(_with_montage(protocol, cal)))
    click.echo(f"calibration written to {output}")


def _with_montage(protocol, cal):
    from dataclasses import replace

    return replace(protocol, montage={j: jc.channel for j, jc in cal.joints.items()})


def format_fit(cal) -> str:
    """The fit of each joint as a few lines of text, in its channel's units.

    A channel in raw counts (OpenSignals GONIO) says counts; one already in degrees (a DataLOG
    export) says its units (``deg``: its gain is units per degree).
    """
    channels = cal.recording.get("channels") or []
    units = {c.get("label"): c.get("units", "counts") for c in channels if isinstance(c, dict)}
    lines = []
    for j in cal.joints.values():
        q = j.quality
        u = units.get(j.channel, "counts")
        lines.append(
            f"{j.joint:<6} channel {j.channel} (#{j.channel_number}): gain "
            f"{j.gain_counts_per_deg:.2f} {u}/deg ({100 * q['gain_vs_nominal']:.1f} % of "
            f"nominal, sign {q['sign']}), offset {j.offset_counts:.1f} {u}, max motion "
            f"{q['max_motion_deg']:.2f} deg, max residual {q['max_residual_deg']:.3f} deg")
        for p in j.points:
            lines.append(f"         event {p.event} at t = {p.time_s:.3f} s: {p.angle_deg:g} deg "
                         f"<- {p.raw_counts:.1f} {u}")
    return "\n".join(lines)


@contextlib.contextmanager
def _answers(file: Path):
    """Questions asked: without a terminal, answers that run out are a refusal, not a Ctrl-C.

    click turns both an end of input and Ctrl-C into ``Abort``; on a terminal it stays an
    abort (exit 130), otherwise (a script, standard input closed) it is refused (exit 2).
    """
    try:
        yield
    except click.exceptions.Abort as exc:
        # click raises Abort "from None" out of a KeyboardInterrupt or an EOFError: the one it
        # came from is still its __context__
        if isinstance(exc.__context__, KeyboardInterrupt) or (
                sys.stdin is not None and sys.stdin.isatty()):
            raise
        raise InputError(str(file), "the wizard's questions got no answer (standard input "
                         "ended): give --protocol P.toml, or run it in a terminal") from None


def _wizard(rec, *, window_s: float, defaults=None):
    """Ask joint and angle of each detected event, then the montage; return the Protocol."""
    import numpy as np

    from gonioflow.calibrate import Protocol, ProtocolEvent, detect_montage, hold_at
    from gonioflow.calibrate.fit import (
        angle_channels,
        calibration_device,
        event_times,
        nominal_gains,
    )
    from gonioflow.calibrate.montage import MontageError
    from gonioflow.joints import JOINTS

    dev = calibration_device(rec)
    times = event_times(rec, dev)
    if not times:
        raise InputError(rec.source, "no button events in the recording; write a protocol with "
                         "time_s for each hold and pass it with --protocol")
    gains = nominal_gains(dev)
    labels = [ch.label for ch in dev.channels]
    holds = []
    for t in times:
        try:
            holds.append(hold_at(dev, t, window_s=window_s))
        except ValueError as exc:
            raise InputError(rec.source, str(exc), f"t = {t:.3f} s") from None
    start = hold_at(dev, min(window_s / 2, dev.time_s[-1]), window_s=window_s)
    click.echo(f"{len(times)} events in {rec.source} (device {dev.name}):")
    click.echo("  #   time_s  motion_deg  moved channel (away from the pose at the start)")
    candidates = angle_channels(dev)  # GONIO counts and channels in degrees
    for k, h in enumerate(holds, start=1):
        change = np.abs(h.raw_counts - start.raw_counts)[candidates] / gains[candidates]
        col = candidates[int(np.argmax(change))]
        change = dict(zip(candidates, change, strict=True))
        moved = (f"{labels[col]} ({change[col]:.1f} deg)" if change[col] >= 5.0
                 else "none: at the starting pose")
        click.echo(f"  {k:<3} {h.time_s:7.3f}  {float(np.max(h.motion_deg)):10.2f}  {moved}")

    events = []
    seen: dict[str, int] = {}
    offered = [ev for ev in defaults.events if ev.time_s is None] if defaults else []
    for k, h in enumerate(holds):
        default_joint = (offered[k].joint if k < len(offered)
                         else JOINTS[min(k // 2, len(JOINTS) - 1)])
        joint = click.prompt(f"event {k + 1} at t = {h.time_s:.3f} s: joint",
                             type=click.Choice(JOINTS), default=default_joint)
        n = seen.get(joint, 0)
        seen[joint] = n + 1
        default_angle = (offered[k].angle_deg if k < len(offered) and offered[k].joint == joint
                         else DEFAULT_END_DEG[joint] if n == 1 else 0.0)
        angle = click.prompt(f"event {k + 1}: {joint} angle read (deg)", type=float,
                             default=default_angle)
        if not np.isfinite(angle):
            raise InputError(rec.source, "angles must be finite", f"event {k + 1}")
        events.append(ProtocolEvent(joint, float(angle)))

    # the joints calibrated are those the events name (one, two or three)
    named = [j for j in JOINTS if any(e.joint == j for e in events)]
    by_joint = {j: [holds[k] for k, e in enumerate(events) if e.joint == j] for j in named}
    montage = None
    if all(len(v) >= 2 for v in by_joint.values()):
        try:
            montage = detect_montage(labels, by_joint, gains_counts_per_deg=gains,
                                     candidates=candidates)
        except MontageError as exc:
            click.echo(f"montage: {exc}")
    if defaults is not None and defaults.montage and montage is None:
        montage = {j: c for j, c in defaults.montage.items() if j in named}
    if montage is not None:
        click.echo("proposed montage: " + ", ".join(f"{j} = {c}" for j, c in montage.items()))
        if not click.confirm("Use this montage?", default=True):
            montage = None
    if montage is None:
        choices = click.Choice([labels[k] for k in candidates])
        montage = {j: click.prompt(f"channel of the {j}", type=choices) for j in named}
    return Protocol(tuple(events), montage)
