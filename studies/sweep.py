"""Design-range sweeps: every subject, exercise, gain and model error as a case; one row each.

A sweep is the product of its axes (:class:`SweepAxes`): subject height and body mass (the
Nukawa robot's design range, 1.44-1.85 m and up to 85 kg, by default 1.44-1.85 m and 50-100 kg
to see past it), the segment table's column (``average``, ``male``, ``female``), the
controller's gains ``kp`` and ``td_s``, and the controller's model error
``model_mass_error`` (the controller's masses are the plant's times ``1 + error``: 0.2 is a
controller that thinks the leg and robot 20 % heavier, as ``gonioflow replay
--model-mass-error``), for each exercise reference. Each case builds the subject's plant
(:func:`gonioflow.replay.setup.plant_model`), its controller, replays the exercise under the
safety supervisor (the whole reference, every violation recorded, as ``gonioflow replay``) and
keeps the scores and the verdict as one row of a tidy table (:func:`case_row`; columns in
``docs/sweep.md``): a case is safe when it has no violation. An exercise is its
:class:`~gonioflow.trajectories.reference.Reference`, or the reason it has none (a ``str``: a
refused reference, whose cases fail with it).

Cases are grouped into tasks (:func:`plan_tasks`): consecutive cases of one exercise, at most
``chunk_size`` of them, replayed together by :func:`~gonioflow.studies.batch_loop.replay_many`.
The grouping depends only on the cases and the chunk size, never on the executor or the number
of workers, and a case's numbers do not depend on its batch, so every executor gives the same
table. A case that cannot run (a reference refused before replay, a subject that is not a
person) is a row with ``status = "failed"`` and its reason; the sweep goes on.

Examples
--------
>>> import numpy as np
>>> t = np.arange(26) * 0.02
>>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (26, 1))
>>> ref = Reference(t, q, 0 * q, 0 * q)
>>> axes = SweepAxes(heights_m=(1.5, 1.8), masses_kg=(60.0,))
>>> cases = build_cases(axes, ["hold"])
>>> [(c.case_id, c.height_m) for c in cases]
[(0, 1.5), (1, 1.8)]
>>> rows = run_task(SweepTask(ref, tuple(cases), SweepSettings()))
>>> [(r["status"], r["safe"], r["hip_max_abs_error_deg"] < 1e-6) for r in rows]
[('completed', True, True), ('completed', True, True)]
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import GonioflowError
from gonioflow.replay.loop import ReplayError
from gonioflow.replay.scores import joints_scores_many
from gonioflow.replay.setup import controller_for, plant_model
from gonioflow.replay.supervisor import (
    DEFAULT_MAX_SATURATED_S,
    DEFAULT_PATH_TOLERANCE_DEG,
    DEFAULT_ROM_MARGIN_DEG,
    JOINTS,
    Supervisor,
)
from gonioflow.sim.controller import ComputedTorqueController
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.integrate import DEFAULT_TS_S
from gonioflow.sim.model import (
    DESIGN_HEIGHT_RANGE_M,
    DESIGN_MAX_MASS_KG,
    FOOT_LINK_TABLE3,
    MAX_MODEL_MASS_ERROR,
    TABLE1_KP,
    TABLE1_TD_S,
    TABLE1_TORQUE_LIMITS_NM,
    NukawaModel,
    subject_problem,
)
from gonioflow.studies.batch_loop import replay_many
from gonioflow.trajectories.reference import Reference

if TYPE_CHECKING:
    from gonioflow.trajectories.fivebar import Geometry

DEFAULT_HEIGHTS = "1.44:1.85:0.01"
DEFAULT_MASSES = "50:100:2"
DEFAULT_CHUNK_SIZE = 384
SEXES = ("average", "male", "female")
STATUSES = ("completed", "stopped", "failed")
#: The per-joint score keys of a row (``{joint}_{key}``), as ``scores.json`` names them.
JOINT_KEYS = ("normalized_ise_deg2", "ise_deg2_s", "iae_deg_s", "rms_error_deg",
              "max_abs_error_deg", "lag_s", "torque_max_nm", "torque_min_nm",
              "torque_limit_nm", "torque_peak_pct_of_limit", "saturated_ticks",
              "angle_min_deg", "angle_max_deg", "rom_headroom_min_deg", "rom_headroom_max_deg")
AXIS_COLUMNS = ("exercise", "height_m", "mass_kg", "sex", "kp_per_s2", "td_s",
                "model_mass_error")
#: The columns of the sweep table, in order (``docs/sweep.md`` says what each holds).
TABLE_COLUMNS = ("case_id", *AXIS_COLUMNS, "in_design_range", "status", "safe",
                 "violations_count", "violation_kinds", "first_violation_s", "stop_reason",
                 "stop_joint", "stop_time_s", "failure", "ticks", "reference_ticks",
                 "duration_s", "substeps",
                 *(f"{j}_{k}" for j in JOINTS for k in JOINT_KEYS), "saturated_ticks_any_motor")
#: Bumped whenever a column's meaning changes (2: torque % is the law's unclipped demand;
#: 3: kp_per_s2; 4: whole references replayed, the verdict's safe and violation columns).
TABLE_SCHEMA_VERSION = 4
#: The most cases a sweep may have (the axes' product), a guard against a mistyped step.
MAX_CASES = 1_000_000


class SweepError(GonioflowError, ValueError):
    """An axis or a setting that makes no sweep (the message says which and why)."""


def parse_axis(text: str, *, name: str) -> tuple[float, ...]:
    """Values of a numeric axis: ``"start:stop:step"`` (stop included), ``"a,b,c"`` or one.

    Values are rounded to 9 decimals so that a step of 0.01 gives 1.45, not 1.4500000000000002.

    Examples
    --------
    >>> parse_axis("1.44:1.50:0.02", name="heights")
    (1.44, 1.46, 1.48, 1.5)
    >>> parse_axis("150, 200", name="kp")
    (150.0, 200.0)
    >>> parse_axis("1:2:0", name="kp")
    Traceback (most recent call last):
    ...
    gonioflow.studies.sweep.SweepError: kp: the step of '1:2:0' must be > 0
    """
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise SweepError(f"{name}: {text!r} is not start:stop:step")
            start, stop, step = parts
            if not all(math.isfinite(v) for v in parts):
                raise SweepError(f"{name}: {text!r} must be finite numbers")
            if step <= 0:
                raise SweepError(f"{name}: the step of {text!r} must be > 0")
            if stop < start:
                raise SweepError(f"{name}: {text!r} stops before it starts")
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count > 100_000:
                raise SweepError(f"{name}: {text!r} gives {count} values (at most 100000)")
            values = [round(start + i * step, 9) for i in range(count)]
        else:
            values = [round(float(p), 9) for p in text.split(",") if p.strip()]
    except ValueError as exc:
        if isinstance(exc, SweepError):
            raise
        raise SweepError(f"{name}: {text!r} is not a number, a list a,b,c or "
                         "start:stop:step") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise SweepError(f"{name}: {text!r} gives no finite value")
    if len(set(values)) != len(values):
        raise SweepError(f"{name}: {text!r} repeats a value")
    return tuple(values)


@dataclass(frozen=True)
class SweepAxes:
    """The axes of a sweep (exercises apart); a case per combination.

    Examples
    --------
    >>> a = SweepAxes()
    >>> len(a.heights_m), a.heights_m[0], a.heights_m[-1], len(a.masses_kg), a.sexes
    (42, 1.44, 1.85, 26, ('average',))
    """

    heights_m: tuple[float, ...] = parse_axis(DEFAULT_HEIGHTS, name="heights")
    masses_kg: tuple[float, ...] = parse_axis(DEFAULT_MASSES, name="masses")
    sexes: tuple[str, ...] = ("average",)
    kp: tuple[float, ...] = (TABLE1_KP,)
    td_s: tuple[float, ...] = (TABLE1_TD_S,)
    model_mass_error: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        for name in ("heights_m", "masses_kg", "kp", "td_s", "model_mass_error"):
            low = -1.0 if name == "model_mass_error" else 0.0
            try:
                values = tuple(float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise SweepError(f"{name} must be one or more finite values > {low:g}, got "
                                 f"{getattr(self, name)!r}"[:200]) from None
            if not values or not all(math.isfinite(v) and v > low for v in values):
                raise SweepError(f"{name} must be one or more finite values > {low:g}, got "
                                 f"{values}")
            if name == "model_mass_error" and max(values) > MAX_MODEL_MASS_ERROR:
                raise SweepError(f"model_mass_error is a fraction (0.2 for 20 %), at most "
                                 f"{MAX_MODEL_MASS_ERROR:g}, got {max(values):g}")
            # a subject the plant model would refuse for every case: refused here, at once
            if name in ("heights_m", "masses_kg"):
                key = "height_m" if name == "heights_m" else "mass_kg"
                for v in values:
                    problem = subject_problem(**{key: v})
                    if problem is not None:
                        raise SweepError(f"{name}: {problem[1]}")
            object.__setattr__(self, name, values)
        sexes = tuple(str(s).lower() for s in self.sexes)
        if not sexes or any(s not in SEXES for s in sexes) or len(set(sexes)) != len(sexes):
            raise SweepError(f"sexes must be distinct values of {', '.join(SEXES)}, got "
                             f"{self.sexes}")
        object.__setattr__(self, "sexes", sexes)

    def to_dict(self) -> dict:
        """The axes, JSON-ready.

        Examples
        --------
        >>> SweepAxes(heights_m=(1.7,), masses_kg=(70,)).to_dict()["masses_kg"]
        [70.0]
        """
        return {k: list(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class SweepCase:
    """One case: an exercise, a subject, the controller's gains and model error.

    Examples
    --------
    >>> SweepCase(0, "heel_slide", 1.7, 70.0).in_design_range
    True
    >>> SweepCase(1, "heel_slide", 1.7, 90.0).in_design_range
    False
    """

    case_id: int
    exercise: str
    height_m: float
    mass_kg: float
    sex: str = "average"
    kp: float = TABLE1_KP
    td_s: float = TABLE1_TD_S
    model_mass_error: float = 0.0

    @property
    def in_design_range(self) -> bool:
        """Whether the subject is one the robot was designed for (1.44-1.85 m, <= 85 kg)."""
        lo, hi = DESIGN_HEIGHT_RANGE_M
        return bool(lo <= self.height_m <= hi and self.mass_kg <= DESIGN_MAX_MASS_KG)


@dataclass(frozen=True)
class SweepSettings:
    """What every case shares: the supervisor, friction compensation, motor limits, the foot.

    ``foot_link_m`` is every subject plant's foot link: None (default) the robot's, Table 1's
    0.3278 m; a length, m; or ``"table3"``, Table 3's 4.25 % of each subject's height
    (:meth:`~gonioflow.sim.model.NukawaModel.from_subject`). With a
    five-bar ``fivebar`` geometry, each case first checks that the knee device can follow
    the exercise with the subject's thigh and shank (:func:`fivebar_refusal`); a case it
    cannot is a failed case with the device's reason.

    Examples
    --------
    >>> SweepSettings().to_dict()["path_tolerance_deg"]
    10.0
    """

    friction_compensation: bool = False
    path_tolerance_deg: float = DEFAULT_PATH_TOLERANCE_DEG
    rom_margin_deg: float = DEFAULT_ROM_MARGIN_DEG
    max_saturated_s: float = DEFAULT_MAX_SATURATED_S
    torque_limits_nm: tuple[float, float, float] = TABLE1_TORQUE_LIMITS_NM
    ts_s: float = DEFAULT_TS_S
    rom_check: bool = True
    foot_link_m: float | str | None = None
    fivebar: Geometry | None = None

    def __post_init__(self) -> None:
        try:
            Supervisor(None, rom_margin_deg=self.rom_margin_deg,
                       path_tolerance_deg=self.path_tolerance_deg,
                       max_saturated_s=self.max_saturated_s, ts_s=self.ts_s)
        except ValueError as exc:
            raise SweepError(str(exc)) from None
        limits = tuple(float(v) for v in self.torque_limits_nm)
        if len(limits) != 3 or not all(v > 0 and not math.isnan(v) for v in limits):
            raise SweepError(f"torque_limits_nm must be three values > 0 N m, got {limits}")
        object.__setattr__(self, "torque_limits_nm", limits)
        foot = self.foot_link_m
        if foot is not None and foot != FOOT_LINK_TABLE3 and (
                isinstance(foot, (str, bool)) or not (math.isfinite(foot) and foot > 0)):
            raise SweepError(f"foot_link_m must be a length > 0 m or {FOOT_LINK_TABLE3!r}, "
                             f"got {foot!r}")

    def to_dict(self) -> dict:
        """The settings, JSON-ready."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def fivebar_refusal(reference: Reference, plant: NukawaModel,
                    geometry: Geometry) -> str | None:
    """Why the five-bar knee device cannot follow the exercise with this subject, or None.

    The heel path of the reference's hip and knee (robot joints to rho angles through the
    posture mapping and the reference's backrest) with the subject's thigh and shank
    (``plant.lengths_m[:2]``), through :func:`gonioflow.trajectories.fivebar.solve_trajectory`
    with its default margins.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.trajectories.fivebar import Geometry, TABLE_II_LENGTHS_M
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
    >>> t = np.arange(5) * 0.02
    >>> q = np.tile(np.radians([20.0, -30.0, 90.0]), (5, 1))
    >>> ref = Reference(t, q, 0 * q, 0 * q, {"backrest_deg": 180.0})
    >>> fivebar_refusal(ref, NukawaModel.from_subject(height_m=1.7, mass_kg=70.0), geo) is None
    True
    """
    from gonioflow.trajectories import fivebar as fb
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    if reference.backrest_deg is None:
        return "five-bar: the reference gives no backrest_deg"
    back = float(reference.backrest_deg)
    q = np.degrees(reference.q_rad)
    hip, knee, _ = robot_to_anatomical_deg(q[:, 0], q[:, 1], q[:, 2], backrest_deg=back)
    rho1, rho2 = fb.rho_from_anatomical(hip, knee, backrest_deg=back)
    drho1, drho2 = -reference.dq_rad_s[:, 0], -reference.dq_rad_s[:, 1]
    g = geometry.with_subject(thigh_m=plant.lengths_m[0], leg_m=plant.lengths_m[1])
    xe, ye = fb.heel_position(rho1, rho2, g)
    vx, vy = fb.heel_velocity(rho1, rho2, drho1, drho2, g)
    try:
        fb.solve_trajectory(reference.time_s, xe, ye, vx, vy, g)
    except fb.FiveBarError as exc:
        at = "" if exc.time_s is None else f" (t = {exc.time_s:.3f} s)"
        return f"five-bar: {exc}{at}"
    return None


@dataclass(frozen=True, eq=False)
class SweepTask:
    """A chunk of cases of one exercise, replayed together (picklable, for any executor).

    ``reference`` is the exercise's reference, or the reason it has none (a ``str``: every
    case of the task fails with it).

    Examples
    --------
    >>> task = SweepTask("no reference", (SweepCase(0, "x", 1.7, 70.0),), SweepSettings())
    >>> task.case_ids, task.exercise
    ((0,), 'x')
    """

    reference: Reference | str
    cases: tuple[SweepCase, ...]
    settings: SweepSettings = field(default_factory=SweepSettings)
    keep_traces: bool = False

    @property
    def case_ids(self) -> tuple[int, ...]:
        """The ids of the task's cases."""
        return tuple(c.case_id for c in self.cases)

    @property
    def exercise(self) -> str | None:
        """The exercise of the task's cases (None for a task without cases)."""
        return self.cases[0].exercise if self.cases else None


def build_cases(axes: SweepAxes, exercises) -> list[SweepCase]:
    """Every combination of the axes for each exercise, numbered from 0 in a fixed order.

    The order is exercise, height, mass, sex, kp, td_s, model_mass_error (the last varies
    fastest), so that a task holds a band of heights of one exercise.

    Examples
    --------
    >>> cs = build_cases(SweepAxes(heights_m=(1.5, 1.6), masses_kg=(60, 70)), ["a", "b"])
    >>> len(cs), (cs[5].exercise, cs[5].height_m, cs[5].mass_kg)
    (8, ('b', 1.5, 70.0))
    """
    exercises = [str(e) for e in exercises]
    if not exercises or len(set(exercises)) != len(exercises):
        raise SweepError(f"need one or more exercises with distinct names, got {exercises}")
    count = len(exercises) * math.prod(len(v) for v in (
        axes.heights_m, axes.masses_kg, axes.sexes, axes.kp, axes.td_s, axes.model_mass_error))
    if count > MAX_CASES:
        raise SweepError(f"the axes give {count} cases, more than {MAX_CASES}: a step too "
                         "small?")
    out = []
    for ex in exercises:
        for h in axes.heights_m:
            for m in axes.masses_kg:
                for s in axes.sexes:
                    for kp in axes.kp:
                        for td in axes.td_s:
                            for mm in axes.model_mass_error:
                                out.append(SweepCase(len(out), ex, h, m, s, kp, td, mm))
    return out


def plan_tasks(cases, references: dict, settings: SweepSettings, *,
               chunk_size: int = DEFAULT_CHUNK_SIZE, keep_traces: bool = False
               ) -> list[SweepTask]:
    """The cases grouped into tasks: per exercise, near-equal runs of at most ``chunk_size``.

    ``references``: each exercise's :class:`~gonioflow.trajectories.reference.Reference`, or
    the reason it has none (a ``str``).

    Examples
    --------
    >>> cs = build_cases(SweepAxes(heights_m=(1.5, 1.6, 1.7), masses_kg=(60, 70)), ["a"])
    >>> [t.case_ids for t in plan_tasks(cs, {"a": "none"}, SweepSettings(), chunk_size=4)]
    [(0, 1, 2), (3, 4, 5)]
    """
    if int(chunk_size) < 1:
        raise SweepError(f"chunk_size must be >= 1, got {chunk_size}")
    by_exercise: dict[str, list[SweepCase]] = {}
    for c in cases:
        by_exercise.setdefault(c.exercise, []).append(c)
    tasks = []
    for ex, group in by_exercise.items():
        if ex not in references:
            raise SweepError(f"no reference for exercise {ex!r}")
        parts = math.ceil(len(group) / int(chunk_size))
        bounds = np.linspace(0, len(group), parts + 1).round().astype(int)
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            tasks.append(SweepTask(references[ex], tuple(group[a:b]), settings, keep_traces))
    return tasks


def balanced_order(tasks: list[SweepTask]) -> list[int]:
    """Task indices, the costliest first, so that workers finish together (no result changes).

    A task's cost is about its reference's ticks times the Runge-Kutta steps per period of its
    stiffest plant (its shortest subject's: the foot link sets the friction rate). Handing the
    long tasks out first keeps a pool from waiting on one long task at the end.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(11) * 0.02
    >>> ref = Reference(t, np.zeros((11, 3)), np.zeros((11, 3)), np.zeros((11, 3)))
    >>> cases = build_cases(SweepAxes(heights_m=(1.44, 1.85), masses_kg=(70.0,)), ["x"])
    >>> balanced_order(plan_tasks(cases, {"x": ref}, SweepSettings(), chunk_size=1))
    [0, 1]
    """
    def cost(task: SweepTask) -> float:
        if isinstance(task.reference, str) or not task.cases:
            return 0.0
        short = min(task.cases, key=lambda c: (c.height_m, c.mass_kg))
        try:
            plant, _ = case_models(short, task.settings)
        except SimInputError:
            return 0.0
        from gonioflow.sim.integrate import substeps_for

        return float(task.reference.time_s.size * substeps_for(plant, task.settings.ts_s))

    costs = [cost(t) for t in tasks]
    return sorted(range(len(tasks)), key=lambda i: (-costs[i], i))


def case_models(case: SweepCase, settings: SweepSettings
                ) -> tuple[NukawaModel, ComputedTorqueController]:
    """The plant and the controller of a case (warnings about the design range silenced).

    Built by :mod:`gonioflow.replay.setup`, as ``gonioflow replay`` builds its own.

    Examples
    --------
    >>> plant, ctrl = case_models(SweepCase(0, "x", 1.7, 70.0, model_mass_error=0.2),
    ...                           SweepSettings())
    >>> round(ctrl.model.masses_kg[0] / plant.masses_kg[0], 6)
    1.2
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant = plant_model(case.height_m, case.mass_kg, sex=case.sex,
                            foot_link_m=settings.foot_link_m,
                            torque_limits_nm=settings.torque_limits_nm)
    ctrl = controller_for(plant, kp=case.kp, td_s=case.td_s, ts_s=settings.ts_s,
                          model_mass_error=case.model_mass_error,
                          friction_compensation=settings.friction_compensation,
                          torque_limits_nm=settings.torque_limits_nm)
    return plant, ctrl


def run_task(task: SweepTask) -> list[dict]:
    """Replay a task's cases; one row per case (:func:`case_row`), failures included.

    With ``keep_traces`` each row also holds ``"_trace"``: the case's
    :class:`~gonioflow.replay.loop.ReplayResult` (the caller writes it and drops the key).

    Examples
    --------
    >>> ref = "refused: out of the range of motion"
    >>> rows = run_task(SweepTask(ref, (SweepCase(0, "leg_press", 1.7, 70.0),)))
    >>> rows[0]["status"], rows[0]["failure"]
    ('failed', 'refused: out of the range of motion')
    """
    ref = task.reference
    if isinstance(ref, str):
        return [case_row(c, None, failure=ref) for c in task.cases]
    ticks = int(ref.time_s.size)
    rows: dict[int, dict] = {}
    device: dict[tuple, str | None] = {}  # five-bar refusal per (thigh, shank)
    runnable, plants, ctrls = [], [], []
    for c in task.cases:
        try:
            plant, ctrl = case_models(c, task.settings)
        except SimInputError as exc:
            rows[c.case_id] = case_row(c, None, failure=f"model: {exc}",
                                       reference_ticks=ticks)
            continue
        if task.settings.fivebar is not None:
            legs = plant.lengths_m[:2]
            if legs not in device:
                device[legs] = fivebar_refusal(ref, plant, task.settings.fivebar)
            if device[legs] is not None:
                rows[c.case_id] = case_row(c, None, failure=device[legs],
                                           reference_ticks=ticks)
                continue
        runnable.append(c)
        plants.append(plant)
        ctrls.append(ctrl)
    if runnable:
        s = task.settings
        limits = ref.position_limits_rad if s.rom_check else None
        sup = Supervisor(limits, rom_margin_deg=s.rom_margin_deg,
                         path_tolerance_deg=s.path_tolerance_deg,
                         max_saturated_s=s.max_saturated_s, ts_s=s.ts_s)  # record mode
        try:
            results = replay_many(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2,
                                  plants=plants, controllers=ctrls, supervisor=sup)
        except (ReplayError, SimInputError) as exc:
            results, failure = [None] * len(runnable), f"replay: {exc}"
        else:
            failure = None
        scored = _scores_by_ticks(results, ref.position_limits_rad)
        for c, r, sc in zip(runnable, results, scored, strict=True):
            try:
                row = case_row(c, r, position_limits_rad=ref.position_limits_rad,
                               failure=failure, reference_ticks=ticks, supervisor=sup,
                               joint_scores=sc)
            except (ValueError, ArithmeticError) as exc:  # a case's scores: record, go on
                row = case_row(c, None, failure=f"scores: {exc}", reference_ticks=ticks)
            if task.keep_traces and r is not None:
                row["_trace"] = r
            rows[c.case_id] = row
    return [rows[c.case_id] for c in task.cases]


def _scores_by_ticks(results, position_limits_rad) -> list[dict | None]:
    """The joints' scores of a batch's results, at once for the cases of equal length.

    None for a case not replayed or stopped at its first tick, and for the cases of a group
    whose scores raise (:func:`case_row` then scores each alone, and records its failure).
    """
    out: list[dict | None] = [None] * len(results)
    groups: dict[int, list[int]] = {}
    for i, r in enumerate(results):
        if r is not None and r.n_ticks >= 2:
            groups.setdefault(r.n_ticks, []).append(i)
    for members in groups.values():
        try:
            scored = joints_scores_many([results[i] for i in members],
                                        position_limits_rad=position_limits_rad)
        except (ValueError, ArithmeticError):
            continue
        for i, sc in zip(members, scored, strict=True):
            out[i] = sc
    return out


def case_row(case: SweepCase, result, *, position_limits_rad=None,
             failure: str | None = None, reference_ticks: int = 0,
             supervisor: Supervisor | None = None, joint_scores: dict | None = None) -> dict:
    """The table row of a case: its axes, its outcome, its verdict and every score (NaN if none).

    The verdict is the one a single replay gets (:func:`gonioflow.replay.verdict.verdict`'s
    violations under ``supervisor``, default the supervisor's defaults with
    ``position_limits_rad``): ``safe`` (no violation; False for a failed case),
    ``violations_count``, ``violation_kinds`` (``kind:joint`` of each distinct violation,
    comma-separated in time order, None for none) and ``first_violation_s``.

    ``result`` is the case's :class:`~gonioflow.studies.batch_loop.BatchReplayResult` (its
    unclipped torques give ``*_torque_peak_pct_of_limit``), or None for a case that could not
    be replayed (``failure`` says why). A replay stopped at its first tick has no scores to
    integrate: its row says ``stopped`` with the stop, and NaN scores. ``joint_scores``: the
    result's ``scores(...)["joints"]`` if already computed (as :func:`run_task` does for a
    whole batch, :func:`~gonioflow.replay.scores.joints_scores_many`).

    Examples
    --------
    >>> row = case_row(SweepCase(3, "x", 1.7, 90.0), None, failure="no reference")
    >>> row["case_id"], row["status"], row["in_design_range"], math.isnan(row["hip_lag_s"])
    (3, 'failed', False, True)
    """
    row: dict = {"case_id": case.case_id, "exercise": case.exercise,
                 "height_m": case.height_m, "mass_kg": case.mass_kg, "sex": case.sex,
                 "kp_per_s2": case.kp, "td_s": case.td_s, "model_mass_error": case.model_mass_error,
                 "in_design_range": case.in_design_range}
    nan = float("nan")
    no_scores = {f"{j}_{k}": nan for j in JOINTS for k in JOINT_KEYS}
    if result is None:
        row |= {"status": "failed", "safe": False, "violations_count": 0,
                "violation_kinds": None, "first_violation_s": nan,
                "stop_reason": None, "stop_joint": None,
                "stop_time_s": nan, "failure": failure or "not replayed", "ticks": 0,
                "reference_ticks": int(reference_ticks), "duration_s": nan, "substeps": 0}
        return row | no_scores | {"saturated_ticks_any_motor": 0}
    asked = getattr(result, "tau_requested", None)
    if asked is None:
        raise ValueError("case_row needs the law's unclipped torques (a BatchReplayResult "
                         "from replay_many)")
    stop = result.stop
    sup = supervisor if supervisor is not None else Supervisor(position_limits_rad,
                                                               ts_s=result.ts_s)
    found = sup.violations(result)
    kinds = list(dict.fromkeys(f"{v.kind}:{v.joint}" for v in found))
    row |= {"status": "completed" if stop is None else "stopped",
            "safe": not found and stop is None, "violations_count": len(found),
            "violation_kinds": ",".join(kinds) or None,
            "first_violation_s": found[0].start_s if found else nan,
            "stop_reason": None if stop is None else stop.reason,
            "stop_joint": None if stop is None else stop.joint,
            "stop_time_s": nan if stop is None else float(stop.time_s), "failure": None,
            "ticks": result.n_ticks, "reference_ticks": result.reference_ticks,
            "duration_s": float(result.time_s[-1] - result.time_s[0]),
            "substeps": int(result.substeps)}
    if result.n_ticks < 2:  # stopped at its first tick: nothing to integrate
        return row | no_scores | {
            "saturated_ticks_any_motor": int(np.count_nonzero(result.saturated.any(axis=1)))}
    if joint_scores is None:
        joint_scores = joints_scores_many([result], position_limits_rad=position_limits_rad)[0]
    peaks = np.abs(asked).max(axis=0).tolist()
    for i, j in enumerate(JOINTS):
        js = joint_scores[j]
        peak = peaks[i]
        lim = js["torque_limit_nm"]
        js = js | {"torque_peak_pct_of_limit": None if lim is None else 100.0 * peak / lim}
        row |= {f"{j}_{k}": (nan if js[k] is None else js[k]) for k in JOINT_KEYS}
    row["saturated_ticks_any_motor"] = int(np.count_nonzero(result.saturated.any(axis=1)))
    return row
