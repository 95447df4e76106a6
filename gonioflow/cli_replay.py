"""``gonioflow replay``: a reference through the controller against the simulated robot, scored.

Exit 0 when the replay ran to the end; 2 with one line ``error: <file>: <what>[, <where>]``
on bad input (nothing is written: everything is read and checked before the replay runs);
1 when the safety supervisor stopped the replay: the outputs are still written (they are the
evidence) and one line ``stopped: <why>, at t = ... s (tick k); outputs in DIR`` is printed.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow.errors import InputError

if TYPE_CHECKING:
    import numpy as np

OUTPUT_FILES = ("trace.csv", "scores.json", "report.html") + tuple(
    f"{name}.png" for name in ("angles", "error", "torque", "velocity"))
ROBOT_TS_S = 0.02


@click.command("replay")
@click.argument("reference_csv", type=click.Path(path_type=Path))
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Folder for trace.csv, scores.json, the plots and report.html.")
@click.option("--subject-height-m", type=float,
              help="Plant for this subject (Tables 2, 3), with --subject-mass-kg; default the "
                   "paper's Table 1 (1.85 m, 83 kg).")
@click.option("--subject-mass-kg", type=float, help="The subject's body mass, kg.")
@click.option("--foot-link-m", type=float, default=None,
              help="The subject plant's foot link length, m [default: Table 3's 4.25 % of "
                   "height; Table 1's robot has 0.3278]; in process only.")
@click.option("--sex", type=click.Choice(["male", "female", "average"]), default=None,
              help="Segment tables' column (default average); needs the subject's height.")
@click.option("--model-mass-error", type=float, default=0.0, show_default=True,
              help="The controller's model has every mass off by this fraction (0.2: 20 %% "
                   "too heavy; -0.2: too light).")
@click.option("--kp", type=float, default=150.0, show_default=True,
              help="Proportional gain, 1/s^2.")
@click.option("--td-s", type=float, default=0.1, show_default=True,
              help="Derivative time, s (Kd = Kp * Td).")
@click.option("--friction-compensation", is_flag=True,
              help="Add the model's viscous friction kfr * qd to the law (not the paper's).")
@click.option("--path-tolerance-deg", type=float, default=10.0, show_default=True,
              help="Stop when a joint's tracking error exceeds this, deg.")
@click.option("--rom-margin-deg", type=float, default=5.0, show_default=True,
              help="Stop when a joint leaves the sidecar's range of motion by more, deg.")
@click.option("--max-saturated-s", type=float, default=0.2, show_default=True,
              help="Stop when a motor stays saturated longer than this, s.")
@click.option("--plant", "plant_url", default=None, metavar="tcp://HOST:PORT",
              help="Drive a plant server (gonioflow plant serve) over TCP instead of the "
                   "in-process simulated robot (the default).")
@click.option("--timeout-s", type=float, default=5.0, show_default=True,
              help="With --plant: connect and read timeout, s.")
@click.option("--realtime", is_flag=True,
              help="Pace the ticks to the wall clock at Ts; record lateness, jitter and "
                   "deadline misses, and apply the safe action on a miss (docs/replay.md).")
def replay(reference_csv: Path, out_dir: Path, subject_height_m: float | None,
           subject_mass_kg: float | None, foot_link_m: float | None, sex: str | None,
           model_mass_error: float,
           kp: float, td_s: float, friction_compensation: bool, path_tolerance_deg: float,
           rom_margin_deg: float, max_saturated_s: float, plant_url: str | None,
           timeout_s: float, realtime: bool) -> None:
    """Replay a Reference CSV against the simulated robot and score it.

    The plant runs in process by default, or in a plant server (`gonioflow plant serve`)
    reached with --plant tcp://HOST:PORT; the trace is the same either way.

    The computed-torque controller runs at Ts = 0.02 s against the plant, which starts at the
    reference's first sample at rest, as fast as possible (with --realtime: paced to the
    wall clock, a missed deadline getting the safe action); a safety supervisor stops the
    replay (exit 1, outputs still written) when a joint leaves the range of motion plus a
    margin, the tracking error passes the path tolerance, or a motor stays saturated too
    long. Writes DIR/trace.csv, DIR/scores.json, DIR/{angles,error,torque,velocity}.png and
    a self-contained DIR/report.html. See docs/replay.md.
    """
    from gonioflow.atomic import write_bytes_atomic, write_text_atomic
    from gonioflow.cli import refuse_overwriting_input
    from gonioflow.reference_io import sidecar_path
    from gonioflow.replay import SimPlant, Supervisor
    from gonioflow.replay import replay as run_replay
    from gonioflow.replay.report import plot_pngs, report_html, trace_csv
    from gonioflow.replay.scores import scores as score
    from gonioflow.sim import ComputedTorqueController, NukawaModel, SimInputError
    from gonioflow.sim.model import MAX_MODEL_MASS_ERROR

    src = str(reference_csv)
    # ---- options, before anything is read
    _finite("--kp", kp, low=0.0)
    _finite("--td-s", td_s, low=0.0)
    _finite("--path-tolerance-deg", path_tolerance_deg, low=0.0)
    _finite("--rom-margin-deg", rom_margin_deg, low=0.0, strict=False)
    _finite("--max-saturated-s", max_saturated_s, low=0.0, strict=False)
    _finite("--model-mass-error", model_mass_error, low=-1.0)
    _finite("--timeout-s", timeout_s, low=0.0)
    plant_address = None if plant_url is None else _parse_plant_url(plant_url)
    if model_mass_error > MAX_MODEL_MASS_ERROR:
        raise InputError("--model-mass-error", f"must be a fraction (0.2 for 20 %), at most "
                         f"{MAX_MODEL_MASS_ERROR:g}, got {model_mass_error:g}")
    if (subject_height_m is None) != (subject_mass_kg is None):
        raise InputError("--subject-height-m", "give both --subject-height-m and "
                         "--subject-mass-kg, or neither (Table 1's subject)")
    if sex is not None and subject_height_m is None:
        raise InputError("--sex", "applies to a subject: give --subject-height-m and "
                         "--subject-mass-kg too")
    if foot_link_m is not None:
        _finite("--foot-link-m", foot_link_m, low=0.0)
        if subject_height_m is None:
            raise InputError("--foot-link-m", "applies to a subject: give --subject-height-m "
                             "and --subject-mass-kg too (Table 1's foot is 0.3278 m)")
        if plant_url is not None:
            raise InputError("--foot-link-m", "is for the in-process plant: the plant "
                             "server builds its subject from height, mass and sex only")
    if reference_csv.suffix.lower() != ".csv":
        raise InputError(src, "the reference must be a Reference CSV (REF.csv, as written by "
                         "gonioflow reference)")
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "exists and is not a folder")
    side_path = sidecar_path(reference_csv)
    for name in OUTPUT_FILES:
        refuse_overwriting_input(out_dir / name, reference_csv, side_path)

    # ---- the models and the controller
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if subject_height_m is None:
                plant_model = NukawaModel.table1()
            else:
                plant_model = NukawaModel.from_subject(height_m=subject_height_m,
                                                       mass_kg=subject_mass_kg,
                                                       sex=sex or "average",
                                                       foot_link_m=foot_link_m)
        except SimInputError as exc:
            raise InputError("--subject-height-m", str(exc)) from None
    ctrl_model = (plant_model if model_mass_error == 0.0
                  else plant_model.scaled(mass=1.0 + model_mass_error))
    try:
        controller = ComputedTorqueController(ctrl_model, kp=kp, td_s=td_s, ts_s=ROBOT_TS_S,
                                              friction_compensation=friction_compensation)
    except SimInputError as exc:
        raise InputError("--kp", str(exc)) from None

    # ---- the reference and its sidecar
    ref = read_reference_input(reference_csv)
    data, sidecar, side_path, limits = ref.data, ref.sidecar, ref.sidecar_path, ref.limits
    t, q_d, dq_d, ddq_d = ref.time_s, ref.q_d, ref.dq_d, ref.ddq_d
    try:
        supervisor = Supervisor(limits, rom_margin_deg=rom_margin_deg,
                                path_tolerance_deg=path_tolerance_deg,
                                max_saturated_s=max_saturated_s, ts_s=ROBOT_TS_S)
    except ValueError as exc:
        raise InputError(str(side_path), str(exc)) from None
    for w in caught:
        click.echo(f"warning: {w.message}", err=True)

    # ---- run, score, write
    if plant_address is None:
        plant = SimPlant(plant_model)
    else:
        from gonioflow.replay.tcp import TcpPlant

        plant = TcpPlant(*plant_address, height_m=subject_height_m, mass_kg=subject_mass_kg,
                         sex=sex or "average", ts_s=ROBOT_TS_S, timeout_s=timeout_s)
    try:
        result = run_replay(t, q_d, dq_d, ddq_d, plant=plant, controller=controller,
                            supervisor=supervisor, realtime=realtime)
    except ConnectionError as exc:  # the TCP plant: refused, timed out, protocol error
        raise InputError("--plant", str(exc)) from None
    finally:
        if plant_address is not None:
            plant.close()
    doc = score(result, position_limits_rad=limits) if result.n_ticks >= 2 else None
    if doc is None:  # stopped at the very first tick: nothing to integrate
        raise InputError(src, f"the replay stopped at its first sample: "
                         f"{result.stop.message}")
    inputs = {
        "reference": {"file": reference_csv.name, "sha256": hashlib.sha256(data).hexdigest(),
                      "sidecar": side_path.name, "posture": sidecar.get("posture"),
                      "backrest_deg": sidecar.get("backrest_deg"),
                      "duration_s": float(t[-1] - t[0]),
                      "rom_limits_source": _get(sidecar, "rom", "limits_source"),
                      "rom_policy": _get(sidecar, "rom", "policy"),
                      "kinematic_limits_source": _get(sidecar, "limits", "source"),
                      "schema": sidecar.get("schema"),
                      "schema_version": sidecar.get("schema_version"),
                      "provenance": sidecar.get("provenance")},
        "plant": plant_model.to_dict() | {"substeps_per_tick": plant.substeps(ROBOT_TS_S),
                                          "transport": plant_url or "in-process"},
        "controller": {"model": ctrl_model.to_dict(), "model_mass_error": model_mass_error,
                       "mode": controller.mode, "kp_per_s2": kp, "td_s": td_s,
                       "kd_per_s": kp * td_s, "ts_s": ROBOT_TS_S,
                       "friction_compensation": friction_compensation},
        "supervisor": supervisor.settings(),
    }
    if realtime:
        inputs["realtime"] = {"paced": True, "ts_s": ROBOT_TS_S,
                              "safe_action": "last torque for one tick, then gravity hold"}
    doc = doc | {"inputs": inputs}
    pngs = plot_pngs(result, lengths_m=plant_model.lengths_m)
    write_text_atomic(out_dir / "trace.csv", trace_csv(result))
    write_text_atomic(out_dir / "scores.json", json.dumps(doc, indent=2) + "\n")
    for name, png in pngs.items():
        write_bytes_atomic(out_dir / f"{name}.png", png)
    write_text_atomic(out_dir / "report.html",
                      report_html(doc, pngs, title=f"Replay of {reference_csv.name}",
                                  inputs=inputs))
    joints = doc["joints"]
    click.echo(f"{result.n_ticks} of {result.reference_ticks} ticks replayed; normalized ISE "
               "deg^2: " + ", ".join(f"{j} {v['normalized_ise_deg2']:.3g}"
                                     for j, v in joints.items())
               + "; max |error| deg: " + ", ".join(f"{j} {v['max_abs_error_deg']:.2f}"
                                                   for j, v in joints.items())
               + f"; saturated ticks {doc['saturated_ticks_any_motor']}")
    if realtime:
        rt = doc["realtime"]
        click.echo(f"realtime: lateness max {rt['lateness_s']['max'] * 1e3:.3f} ms, p99 "
                   f"{rt['lateness_s']['p99'] * 1e3:.3f} ms, jitter {rt['jitter_s'] * 1e3:.3f} "
                   f"ms; deadline misses {rt['deadline_misses']}; safe-action ticks "
                   f"{rt['safe_action_ticks']}")
    click.echo(f"outputs in {out_dir}")
    if result.stop is not None:
        click.echo(f"stopped: {result.stop.message}; outputs in {out_dir}", err=True)
        sys.exit(1)  # not click's Exit: under standalone_mode=False click would return 0



@dataclass(frozen=True, eq=False)
class ReferenceInput:
    """A Reference CSV as read for a replay: its bytes, sidecar, limits and arrays."""

    path: Path
    data: bytes
    sidecar: dict
    sidecar_path: Path
    limits: list[tuple[float, float]]
    time_s: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray


def read_reference_input(reference_csv: Path) -> ReferenceInput:
    """Read and check a Reference CSV and its sidecar for a replay, or a one-line refusal."""
    from gonioflow.cli import read_input_bytes
    from gonioflow.reference_io import parse_reference_csv, sidecar_path

    src = str(reference_csv)
    side_path = sidecar_path(reference_csv)
    data = read_input_bytes(reference_csv)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(src, "is not UTF-8 text") from None
    frame = parse_reference_csv(text, source=src)
    if not side_path.is_file():
        raise InputError(str(side_path), "no such file: the reference's sidecar (written by "
                         "gonioflow reference beside REF.csv) is needed for its limits and "
                         "provenance")
    sidecar, limits = _read_sidecar(side_path)
    t = frame["time_s"].to_numpy()
    steps = t[1:] - t[:-1]
    worst = int(abs(steps - ROBOT_TS_S).argmax())
    if not math.isclose(steps[worst], ROBOT_TS_S, rel_tol=1e-6):
        raise InputError(src, f"samples must be {ROBOT_TS_S:g} s apart (the robot's 50 Hz "
                         f"controller), found a step of {steps[worst]:.6g} s",
                         f"line {worst + 3}")
    if not math.isclose(float(sidecar["dt_s"]), ROBOT_TS_S, rel_tol=1e-9):
        raise InputError(str(side_path), f"dt_s is {sidecar['dt_s']!r}, not the robot's "
                         f"{ROBOT_TS_S:g} s")
    names = lambda p, u: [f"{p}{k}_{u}" for k in (1, 2, 3)]  # noqa: E731
    q_d = frame[names("q", "rad")].to_numpy()
    dq_d = frame[names("dq", "rad_s")].to_numpy()
    ddq_d = frame[names("ddq", "rad_s2")].to_numpy()
    return ReferenceInput(reference_csv, data, sidecar, side_path, limits, t, q_d, dq_d, ddq_d)

def _parse_plant_url(url: str) -> tuple[str, int]:
    """``tcp://HOST:PORT`` (``[::1]`` for IPv6) to ``(host, port)``, or a one-line refusal."""
    from urllib.parse import urlsplit

    bad = InputError("--plant", f"must be tcp://HOST:PORT (a plant server started with "
                     f"gonioflow plant serve), got {url!r}")
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise bad from None
    if (parts.scheme != "tcp" or not parts.hostname or port is None or port == 0
            or parts.path not in ("", "/") or parts.query or parts.fragment or parts.username):
        raise bad
    return parts.hostname, port


def _get(doc: dict, *keys: str):
    """``doc[k1][k2]...``, or None where a level is missing or not a dict."""
    for key in keys:
        if not isinstance(doc, dict):
            return None
        doc = doc.get(key)
    return doc


def _finite(name: str, value: float, *, low: float, strict: bool = True) -> None:
    ok = math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise InputError(name, f"must be a finite number {'>' if strict else '>='} {low:g}, "
                         f"got {value:g}")


def _read_sidecar(path: Path) -> tuple[dict, list[tuple[float, float]]]:
    """The sidecar and its range of motion per robot joint (rad), or a one-line refusal."""
    from gonioflow.cli import read_input_text

    try:
        doc = json.loads(read_input_text(path))
    except json.JSONDecodeError as exc:
        raise InputError(str(path), f"is not JSON ({exc.msg})", f"line {exc.lineno}") from None
    if not isinstance(doc, dict) or "dt_s" not in doc:
        raise InputError(str(path), "is not a reference sidecar (no dt_s)")
    pos = (doc.get("limits") or {}).get("position_rad") if isinstance(
        doc.get("limits"), dict) else None
    if not isinstance(pos, dict):
        raise InputError(str(path), "has no limits.position_rad (the range of motion per "
                         "robot joint)")
    limits = []
    for key in ("q1", "q2", "q3"):
        pair = pos.get(key)
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InputError(str(path), f"limits.position_rad.{key} must be [min, max] in "
                             f"rad, got {pair!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(str(path), f"limits.position_rad.{key} must be finite with "
                             f"min < max, got {pair!r}")
        limits.append((lo, hi))
    try:
        dt = float(doc["dt_s"])
    except (TypeError, ValueError):
        raise InputError(str(path), f"dt_s must be a number, got {doc['dt_s']!r}") from None
    doc["dt_s"] = dt
    return doc, limits
