"""The pipeline's stages as library functions: angles, reference, five-bar, replay.

``gonioflow angles``, ``reference``, ``fivebar`` and ``replay`` each run one stage;
``gonioflow run``, ``demo`` and ``sweep`` run several, through these same functions (never
through another command). Pure computation: text, recordings and arrays in, results, text and
bytes out; the CLI reads and writes the files. A refusal is an
:class:`~gonioflow.errors.InputError` naming the input, as the commands print it.

1. :func:`angles_stage`: recording + calibration -> 50 Hz angles (with derivatives) and their
   Angles CSV text;
2. :func:`reference_stage`: an Angles CSV text -> the verified
   :class:`~gonioflow.trajectories.reference.Reference` (built from the angles *as the CSV
   holds them*, so a reference made from a file and one made in a run agree to the bit), and
   :func:`reference_content`: its file's bytes, verified as they will be read back;
3. :func:`fivebar_stage`: a Reference on the five-bar knee device;
4. :func:`replay_models` and :func:`replay_stage`: a Reference replayed under the supervisor
   and scored; :func:`replay_files`: its trace, scores, plots and report.

Examples
--------
>>> from gonioflow.calibrate import calibrate_recording, parse_protocol
>>> from gonioflow.replay.setup import ReplaySettings
>>> from gonioflow.synth import synth_calibration, synth_exercise
>>> c = synth_calibration(seed=3)
>>> cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
>>> ex = synth_exercise("heel_slide", seed=3, repetitions=1)
>>> angles = angles_stage(ex.recording, cal, cal_source="cal.json")
>>> ref = reference_stage(angles.csv_text, source="a.csv", posture="reclined")
>>> bool(ref.verification["ok"]), ref.dt_s
(True, 0.02)
>>> done = replay_stage(ref, ReplaySettings(friction_compensation=True),
...                     reference_info={"file": "a_ref.csv"})
>>> done.result.completed, done.scores["inputs"]["reference"]["posture"]
(True, 'reclined')
>>> done.scores["verdict"]["status"], done.safe
('safe', True)
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gonioflow.errors import InputError

if TYPE_CHECKING:
    from gonioflow.calibrate import Calibration
    from gonioflow.filters.conditioning import Conditioned
    from gonioflow.recording import Recording
    from gonioflow.replay.loop import ReplayResult
    from gonioflow.replay.plant import Plant
    from gonioflow.replay.report import Demonstration
    from gonioflow.replay.setup import ReplaySettings
    from gonioflow.sim import ComputedTorqueController, NukawaModel
    from gonioflow.trajectories.limits import KinematicLimits
    from gonioflow.trajectories.reference import Reference
    from gonioflow.trajectories.rom import RomLimits, RomReport

__all__ = ["AnglesStage", "ReferenceRefusedError", "Replayed", "angles_stage", "deviation_refusal",
           "fivebar_stage", "reference_content", "reference_stage", "replay_files",
           "replay_models", "replay_stage", "torque_demand_nm"]


class ReferenceRefusedError(InputError):
    """A reference that cannot be made safe; ``rom_report`` is set when the range of motion is why.

    Examples
    --------
    >>> e = ReferenceRefusedError("a.csv", "1 range-of-motion violation(s)", "t = 1.000 s")
    >>> str(e), e.rom_report is None
    ('a.csv: 1 range-of-motion violation(s), t = 1.000 s', True)
    """

    def __init__(self, file: str, what: str, where: str | None = None, *,
                 rom_report: RomReport | None = None) -> None:
        super().__init__(file, what, where)
        self.rom_report = rom_report


@dataclass(frozen=True, eq=False)
class AnglesStage:
    """The angles of a recording: the conditioning's result and its Angles CSV text."""

    conditioned: Conditioned
    csv_text: str


def angles_stage(rec: Recording, cal: Calibration, *, cal_source: str,
                 **options: Any) -> AnglesStage:
    """Calibrated, filtered 50 Hz angles with derivatives, and their Angles CSV text.

    ``options`` go to :func:`gonioflow.filters.conditioning.angles_frame` (``cutoff_hz``,
    ``order``, ``rate_hz``, ``method``, ...); ``with_derivatives`` is True unless given.

    Examples
    --------
    >>> from gonioflow.calibrate import calibrate_recording, parse_protocol
    >>> from gonioflow.synth import synth_calibration, synth_exercise
    >>> c = synth_calibration(seed=3)
    >>> cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
    >>> a = angles_stage(synth_exercise("heel_slide", seed=3, repetitions=1).recording, cal,
    ...                  cal_source="cal.json")
    >>> a.csv_text.splitlines()[0].split(",")[:2]
    ['time_s', 'hip_flexion_deg']
    """
    from gonioflow.angles_csv import format_angles_csv
    from gonioflow.filters.conditioning import angles_frame

    options = {"with_derivatives": True} | options
    result = angles_frame(rec, cal, cal_source=cal_source, **options)
    return AnglesStage(result, format_angles_csv(result.frame))


def reference_stage(angles_csv: str, *, source: str, input_name: str | None = None,
                    posture: str | None = None, backrest_deg: float | None = None,
                    limits: KinematicLimits | None = None, rom_limits: RomLimits | None = None,
                    rom_k_sd: float = 0.0, rom_policy: str = "refuse", speed: float | str = 1.0,
                    start_pose_deg: tuple[float, float, float] | None = None,
                    max_deviation_deg: float | None = None,
                    holds_deg: dict[str, float] | None = None) -> Reference:
    """The verified robot reference of an Angles CSV text (``gonioflow reference``'s stage).

    An Angles CSV of some joints only (a knee-only session) is made whole by holding the
    missing joints (``holds_deg``, else the posture's rest angles:
    :func:`gonioflow.trajectories.posture.hold_missing_joints`); the provenance's
    ``held_joints`` says which, at what angle and why.

    Parameters
    ----------
    angles_csv : str
        The Angles CSV's text (its SHA-256 goes into the sidecar's provenance).
    source : str
        The CSV's name in a refusal.
    input_name : str, optional
        The provenance's ``input`` (default: ``source``'s last part).
    posture, backrest_deg, limits, rom_limits, rom_policy, speed, start_pose_deg
        As :func:`gonioflow.trajectories.reference.build_reference` (``rom_limits`` default
        Table 4's; ``speed`` a factor or "auto").
    max_deviation_deg : float, optional
        How far the reference may stray from its demonstration (default
        :data:`~gonioflow.trajectories.reference.DEFAULT_MAX_DEVIATION_DEG`, ``inf``: any).
    holds_deg : dict, optional
        Joint -> held angle (deg) for joints the CSV lacks (``--hold``).
    rom_k_sd : float
        How far ``rom_limits`` were tightened (standard deviations), for the provenance.

    Raises
    ------
    InputError
        An Angles CSV that does not parse, a hold refused.
    ReferenceRefusedError
        A range-of-motion violation under the refuse policy (``rom_report`` set), a reference
        that strays from its demonstration beyond the tolerance (naming the joint, the time in
        the CSV, what the demonstration needs against the limit and the ``--speed`` that
        follows), or a reference that cannot be made safe.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 4, 0.02)
    >>> rows = [f"{x:.3f},0,{30 - 20 * np.cos(np.pi * x / 2):.4f},0" for x in t]
    >>> text = "time_s,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg\\n"
    >>> ref = reference_stage(text + "\\n".join(rows), source="a.csv", posture="supine")
    >>> ref.sidecar["provenance"]["input"], ref.sidecar["posture"]
    ('a.csv', 'supine')
    >>> reference_stage(text + "\\n".join(rows), source="a.csv", posture="supine",
    ...                 speed=100.0)
    Traceback (most recent call last):
    ...
    gonioflow.pipeline.ReferenceRefusedError: a.csv: speed 100 must be within 0.05..20
    >>> reference_stage(text + "\\n".join(rows), source="a.csv", posture="supine", speed=6.0)
    Traceback (most recent call last):
    ...
    gonioflow.pipeline.ReferenceRefusedError: a.csv: the knee strays 42.9 deg from its \
demonstration (tolerance 5 deg): at --speed 6 it needs 31.3 rad/s^2 of it, its acceleration \
limit is 6 rad/s^2; --speed 2.5 follows within 5 deg, t = 0.480 s in the angles
    >>> knee_only = "time_s,knee_flexion_deg\\n" + "\\n".join(r.split(",", 2)[0] + ","
    ...                                                      + r.split(",")[2] for r in rows)
    >>> reference_stage(knee_only, source="k.csv", posture="supine").sidecar["provenance"][
    ...     "held_joints"]["hip"]
    {'angle_deg': 0.0, 'from': 'supine rest pose'}
    """
    from pathlib import PurePath

    from gonioflow.angles_csv import angle_joints, parse_angles_csv
    from gonioflow.joints import ANGLE_COLUMNS
    from gonioflow.trajectories.posture import hold_missing_joints
    from gonioflow.trajectories.reference import (
        DEFAULT_MAX_DEVIATION_DEG,
        DeviationError,
        ReferenceBuildError,
        build_reference,
    )
    from gonioflow.trajectories.rom import RomViolationError

    frame = parse_angles_csv(angles_csv, source=source, partial=True)
    joints = angle_joints(frame.columns)
    angles, held = hold_missing_joints({j: frame[ANGLE_COLUMNS[j]].to_numpy() for j in joints},
                                       posture=posture, backrest_deg=backrest_deg,
                                       holds_deg=holds_deg, rom_limits=rom_limits, source=source)
    provenance = {"input": input_name or PurePath(source).name,
                  "sha256": hashlib.sha256(angles_csv.encode()).hexdigest(),
                  "rom_k_sd": rom_k_sd, "rom_policy": rom_policy}
    if held:
        provenance["held_joints"] = held
    tol = DEFAULT_MAX_DEVIATION_DEG if max_deviation_deg is None else max_deviation_deg
    try:
        return build_reference(frame["time_s"].to_numpy(), angles,
                               posture=posture, backrest_deg=backrest_deg, limits=limits,
                               rom_limits=rom_limits, rom_policy=rom_policy, speed=speed,
                               start_pose_deg=start_pose_deg, max_deviation_deg=tol,
                               provenance=provenance)
    except RomViolationError as exc:
        first = min(exc.report.violations, key=lambda v: v.start_s)
        raise ReferenceRefusedError(source, f"{len(exc.report.violations)} range-of-motion "
                               f"violation(s), first: {first.joint} beyond its {first.side} "
                               f"limit {first.limit_deg:g} deg (worst {first.worst_deg:.1f}); "
                               "--on-rom-violation warn|clamp|scale to go on",
                               f"t = {first.start_s:.3f} s", rom_report=exc.report) from None
    except DeviationError as exc:
        raise ReferenceRefusedError(source, deviation_refusal(exc, auto=speed == "auto"),
                                    f"t = {exc.time_s:.3f} s in the angles") from None
    except ReferenceBuildError as exc:
        where = f"t = {exc.time_s:.3f} s" if exc.time_s is not None else None
        raise ReferenceRefusedError(source, str(exc), where) from None


def deviation_refusal(exc: Any, *, auto: bool = False) -> str:
    """The refusal's text for a reference that strays from its demonstration.

    Names the joint, how far it strays against the tolerance, what the demonstration needs of
    it at the speed tried against its limit, and the ``--speed`` that follows (built and
    checked), or that none does.

    Examples
    --------
    >>> from gonioflow.trajectories.reference import DeviationError
    >>> e = DeviationError("", joint="knee", time_s=17.3, deviation_deg=38.8,
    ...                    max_deviation_deg=5.0, quantity="velocity", needed=1.85, limit=1.5,
    ...                    unit="rad/s", speed=1.0, suggested_speed=0.78)
    >>> deviation_refusal(e)
    'the knee strays 38.8 deg from its demonstration (tolerance 5 deg): it needs 1.85 rad/s of \
it, its velocity limit is 1.5 rad/s; --speed 0.78 follows within 5 deg (--speed auto picks it)'
    """
    at = "it" if exc.speed == 1.0 else f"at --speed {exc.speed:g} it"
    head = (f"the {exc.joint} strays {exc.deviation_deg:.1f} deg from its demonstration "
            f"(tolerance {exc.max_deviation_deg:g} deg): {at} needs {exc.needed:.3g} "
            f"{exc.unit} of it, its {exc.quantity} limit is {exc.limit:.3g} {exc.unit}")
    if exc.suggested_speed is None:
        return (head + f"; no --speed down to 0.05 follows within {exc.max_deviation_deg:g} deg "
                "(raise the limits, or --max-deviation-deg)")
    if auto:  # cannot happen: auto takes the speed it found
        return head
    # --speed auto plays it at up to 1: it picks the suggestion only when that is 1 or less
    picks = " (--speed auto picks it)" if exc.suggested_speed <= 1.0 else ""
    return (head + f"; --speed {exc.suggested_speed:g} follows within "
            f"{exc.max_deviation_deg:g} deg{picks}")


def reference_content(ref: Reference, suffix: str, *, limits: KinematicLimits | None = None,
                      output: str = "reference") -> bytes:
    """The reference file's bytes, verified as read back (its sidecar then says so).

    The samples as the file holds them (read back by independent readers) must pass the
    limits check again; ``ref.sidecar["verification"]["written_file_ok"]`` is set to True.

    Raises
    ------
    InputError
        An unsupported ``suffix``, or samples that fail the check as written (named
        ``output``).

    Examples
    --------
    >>> from gonioflow.reference_io import _example_reference
    >>> ref = _example_reference()
    >>> reference_content(ref, ".csv")[:14], ref.verification["written_file_ok"]
    (b'time_s,q1_rad,', True)
    """
    from gonioflow.reference_io import reference_bytes, written_positions_rad
    from gonioflow.trajectories.jerk_limited import verify_limits
    from gonioflow.trajectories.limits import KinematicLimits

    content = reference_bytes(ref, suffix)
    written = verify_limits(written_positions_rad(content, suffix), dt_s=ref.sidecar["dt_s"],
                            limits=limits or KinematicLimits())
    if not written["ok"]:
        raise InputError(output, "the samples as written fail the limits check (rounding?)")
    ref.sidecar["verification"]["written_file_ok"] = True
    return content


def fivebar_stage(ref: Reference, geometry: Any, **margins: float) -> Any:
    """The five-bar knee device's trajectory for a reference (``gonioflow fivebar``'s stage).

    The heel path of the reference's hip and knee (robot joints to the paper's rho angles
    through the posture mapping and the sidecar's backrest; rates from the velocities),
    solved by :func:`gonioflow.trajectories.fivebar.solve_trajectory` with ``margins``
    (``min_margin_m``, ``min_parallel_deg``).

    Raises
    ------
    gonioflow.trajectories.fivebar.FiveBarError
        A sample out of reach, below the bed or too close to a singularity.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.trajectories.fivebar import Geometry, TABLE_II_LENGTHS_M
    >>> from gonioflow.trajectories.reference import Reference
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> q = np.tile(np.radians([20.0, -30.0, 90.0]), (5, 1))
    >>> traj = fivebar_stage(Reference(np.arange(5) * 0.02, q, 0 * q, 0 * q,
    ...                                {"backrest_deg": 180.0}), geo)
    >>> traj.q_rad.shape
    (5, 4)
    """
    import numpy as np

    from gonioflow.trajectories import fivebar as fb
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    back = ref.backrest_deg
    if back is None:
        raise fb.FiveBarError("the reference gives no backrest_deg")
    q = np.degrees(ref.q_rad)
    hip, knee, _ = robot_to_anatomical_deg(q[:, 0], q[:, 1], q[:, 2], backrest_deg=back)
    rho1, rho2 = fb.rho_from_anatomical(hip, knee, backrest_deg=back)
    # hip flexion rate = dq1, knee flexion rate = -dq2 (the posture mapping)
    drho1, drho2 = -ref.dq_rad_s[:, 0], -ref.dq_rad_s[:, 1]
    xe, ye = fb.heel_position(rho1, rho2, geometry)
    vx, vy = fb.heel_velocity(rho1, rho2, drho1, drho2, geometry)
    return fb.solve_trajectory(ref.time_s, xe, ye, vx, vy, geometry, **margins)


#: The command-line option of each subject parameter a plant model refuses.
SUBJECT_OPTIONS = {"height_m": "--subject-height-m", "mass_kg": "--subject-mass-kg",
                   "sex": "--sex", "foot_link_m": "--foot-link-m"}


def _subject_refusal(text: str) -> InputError:
    """A plant model's refusal of a subject, named by the option and in its words.

    Examples
    --------
    >>> str(_subject_refusal("mass_kg must be finite and > 0 kg, got 0"))
    '--subject-mass-kg: must be finite and > 0 kg, got 0'
    >>> str(_subject_refusal("mass_kg = 5 is not a person's mass in kilograms (10 to 500 kg)"))
    "--subject-mass-kg: 5 is not a person's mass in kilograms (10 to 500 kg)"
    """
    import re

    one = re.match(r"(\w+)(?: = | )(.*)", text)  # "<parameter> = <value> ..." or "<p> must"
    if one and one[1] in SUBJECT_OPTIONS:
        return InputError(SUBJECT_OPTIONS[one[1]], one[2])
    return InputError(SUBJECT_OPTIONS["height_m"], text)


def replay_models(settings: ReplaySettings) -> tuple[NukawaModel, ComputedTorqueController]:
    """The plant's model and the controller of a replay, or a refusal naming the option.

    Design-range warnings are emitted (not silenced): the caller shows them.

    Examples
    --------
    >>> from gonioflow.replay.setup import ReplaySettings
    >>> replay_models(ReplaySettings(height_m=3.5, mass_kg=70.0))
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: --subject-height-m: ...
    """
    from gonioflow.sim import SimInputError

    try:
        plant = settings.plant_model()
    except SimInputError as exc:
        raise _subject_refusal(str(exc)) from None
    try:
        controller = settings.controller(plant)
    except SimInputError as exc:
        raise InputError("--kp", str(exc)) from None
    return plant, controller


@dataclass(frozen=True, eq=False)
class Replayed:
    """A scored replay: the result, ``scores.json``'s document (with ``inputs``), the models."""

    result: ReplayResult
    scores: dict
    plant_model: NukawaModel
    controller: ComputedTorqueController

    @property
    def verdict(self) -> dict:
        """The replay's verdict (``scores["verdict"]``, :mod:`gonioflow.replay.verdict`)."""
        return self.scores["verdict"]

    @property
    def safe(self) -> bool:
        """Whether the replay is safe (no violation over the whole reference)."""
        return bool(self.scores["verdict"]["safe"])

    @property
    def inputs(self) -> dict:
        """What was replayed and how (``scores["inputs"]``)."""
        return self.scores["inputs"]


def _example_replayed() -> tuple[Reference, Replayed]:
    """The docstring examples' replay: 11 ticks holding the knee at 90 deg, the paper's law."""
    import numpy as np

    from gonioflow.replay.setup import ReplaySettings
    from gonioflow.trajectories.reference import Reference

    q = np.tile(np.radians([0.0, 0.0, 90.0]), (11, 1))
    ref = Reference(np.arange(11) * 0.02, q, 0 * q, 0 * q)
    return ref, replay_stage(ref, ReplaySettings(), reference_info={"file": "hold.csv"})


def replay_stage(ref: Reference, settings: ReplaySettings, *, reference_info: dict,
                 source: str | None = None, sidecar_source: str | None = None,
                 models: tuple[NukawaModel, ComputedTorqueController] | None = None,
                 plant: Plant | None = None, transport: str = "in-process",
                 realtime: bool = False) -> Replayed:
    """Replay a reference under the safety supervisor, score it and judge it (``gonioflow replay``).

    The supervisor records every violation and the replay covers the whole reference, unless
    ``settings.stop_on_violation``; ``scores["verdict"]`` is
    :func:`gonioflow.replay.verdict.verdict`'s.

    Parameters
    ----------
    ref : Reference
        At the controller's period (``settings.ts_s``); its range of motion feeds the
        supervisor and the scores.
    settings : ReplaySettings
        Subject, gains, model error, friction compensation, supervision.
    reference_info : dict
        The reference file's facts for ``inputs.reference`` (``file``, ``sha256``,
        ``sidecar``); the sidecar's posture, backrest, schema and provenance are added.
    source, sidecar_source : str, optional
        The reference's and its sidecar's names in a refusal (default ``reference_info``'s).
    models : (NukawaModel, ComputedTorqueController), optional
        From :func:`replay_models` (default: built here).
    plant : Plant, optional
        Default the in-process :class:`~gonioflow.replay.plant.SimPlant` of the plant's
        model.
    transport : str
        What the plant is, in ``inputs.plant`` (``in-process``, or a ``tcp://`` address).
    realtime : bool
        Pace the ticks to the wall clock (:mod:`gonioflow.replay.realtime`).

    Raises
    ------
    InputError
        A supervisor the sidecar's limits refuse, a plant connection that fails
        (``--plant``), a replay stopped at its very first sample (nothing to score).

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.replay.setup import ReplaySettings
    >>> from gonioflow.trajectories.reference import Reference
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (11, 1))
    >>> done = replay_stage(Reference(np.arange(11) * 0.02, q, 0 * q, 0 * q),
    ...                     ReplaySettings(), reference_info={"file": "hold.csv"})
    >>> done.result.n_ticks, done.inputs["controller"]["kp_per_s2"]
    (11, 150.0)
    """
    from gonioflow.replay import SimPlant
    from gonioflow.replay import replay as run_replay
    from gonioflow.replay.scores import scores as score
    from gonioflow.replay.verdict import verdict

    plant_model, controller = models if models is not None else replay_models(settings)
    limits = ref.position_limits_rad
    source = source or str(reference_info.get("file", "reference"))
    sidecar_source = sidecar_source or str(reference_info.get("sidecar", source))
    try:
        supervisor = settings.supervisor(limits)
    except ValueError as exc:
        raise InputError(sidecar_source, str(exc)) from None
    sim_plant = plant is None
    plant = SimPlant(plant_model) if sim_plant else plant
    try:
        result = run_replay(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2, plant=plant,
                            controller=controller, supervisor=supervisor, realtime=realtime)
    except ConnectionError as exc:  # the TCP plant: refused, timed out, protocol error
        raise InputError("--plant", str(exc)) from None
    if result.n_ticks < 2 and result.abort is not None:  # lost before a second state
        raise InputError("--plant", f"{result.abort.message} (before the first state came "
                         "back)")
    if result.n_ticks < 2:  # stopped at the very first tick: nothing to integrate
        raise InputError(source, "the replay stopped at its first sample: "
                         f"{result.stop.message}")
    doc = score(result, position_limits_rad=limits)
    demand = torque_demand_nm(result, ref, controller) if result.saturated.any() else None
    doc["verdict"] = verdict(result, supervisor, controller=controller, plant=plant_model,
                             tau_demand_nm=demand, backrest_deg=ref.backrest_deg)
    if result.abort is not None:  # the plant was lost: the record says so (replay.abort)
        from gonioflow.replay.abort import aborted_verdict

        doc["verdict"] = aborted_verdict(result.abort, doc.get("verdict"))
    side = ref.sidecar
    ts = settings.ts_s
    inputs = {
        "reference": dict(reference_info) | {
            "posture": side.get("posture"), "backrest_deg": side.get("backrest_deg"),
            "duration_s": float(ref.time_s[-1] - ref.time_s[0]),
            "rom_limits_source": _get(side, "rom", "limits_source"),
            "rom_policy": _get(side, "rom", "policy"),
            "kinematic_limits_source": _get(side, "limits", "source"),
            "schema": side.get("schema"), "schema_version": side.get("schema_version"),
            "provenance": side.get("provenance")},
        "plant": plant_model.to_dict() | {"substeps_per_tick": plant.substeps(ts),
                                          "transport": transport},
        "controller": {"model": controller.model.to_dict(),
                       "model_mass_error": settings.model_mass_error,
                       "mode": controller.mode, "kp_per_s2": settings.kp,
                       "td_s": settings.td_s, "kd_per_s": settings.kp * settings.td_s,
                       "ts_s": ts, "friction_compensation": settings.friction_compensation},
        "supervisor": supervisor.settings(),
    }
    if realtime:
        inputs["realtime"] = {"paced": True, "ts_s": ts,
                              "safe_action": "last torque for one tick, then gravity hold"}
    return Replayed(result, doc | {"inputs": inputs}, plant_model, controller)


def torque_demand_nm(result: ReplayResult, ref: Reference,
                     controller: ComputedTorqueController):
    """The law's unclipped torque at the saturated ticks of a replay (NaN elsewhere), N m.

    The control law of ``controller`` without its motor limits, at each saturated tick's
    state and reference sample: how far over its limit a saturated motor was asked to go.

    Examples
    --------
    >>> import numpy as np
    >>> ref, done = _example_replayed()
    >>> bool(np.isnan(torque_demand_nm(done.result, ref, done.controller)).all())
    True
    """
    import math

    import numpy as np

    from gonioflow.sim.controller import control_law

    plan = controller.plan._replace(torque_limits_nm=(math.inf, math.inf, math.inf))
    out = np.full(result.tau.shape, np.nan)
    rows = np.flatnonzero(result.saturated.any(axis=1))
    for k in rows.tolist():
        out[k] = control_law(plan, *result.q[k], *result.dq[k], *ref.q_rad[k],
                             *ref.dq_rad_s[k], *ref.ddq_rad_s2[k])[:3]
    return out


def replay_files(done: Replayed, *, title: str, demonstration: Demonstration | None = None,
                 demonstration_note: str | None = None, sidecar: dict | None = None,
                 links: dict[str, str] | None = None, trace: bool = True
                 ) -> dict[str, str | bytes]:
    """A replay's output files by name: ``trace.csv``, ``scores.json``, the plots, the report.

    Text for the CSV, JSON and HTML, PNG bytes for the plots, in the order they are written
    (:func:`gonioflow.replay.report.report_files`: ``demonstration`` is the recorded exercise
    on the replay's clock, ``demonstration_note`` why there is none, ``sidecar`` the
    reference's, ``links`` the input files' names relative to the replay's folder).
    ``trace=False``: without ``trace.csv`` (written as a stream by
    :func:`gonioflow.replay.report.write_trace_csv` on a long replay).

    Examples
    --------
    >>> _, done = _example_replayed()
    >>> list(replay_files(done, title="hold"))[:3], list(replay_files(done, title="x"))[-1]
    (['trace.csv', 'scores.json', 'overlay.png'], 'report.html')
    """
    from gonioflow.replay.report import report_files

    return report_files(done.result, done.scores, lengths_m=done.plant_model.lengths_m,
                        title=title, demonstration=demonstration,
                        demonstration_note=demonstration_note, sidecar=sidecar,
                        links=links, trace=trace)


def _get(doc: dict, *keys: str) -> Any:
    """``doc[k1][k2]...``, or None where a level is missing or not a dict."""
    for key in keys:
        if not isinstance(doc, dict):
            return None
        doc = doc.get(key)
    return doc
