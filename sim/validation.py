"""The paper's model validation (Table 5): eleven 'Hold' trials with parts of the law switched off.

Each trial starts the plant at rest in one of three postures and asks the controller to hold it
there (reference = the initial position, zero velocity and acceleration) for ``duration_s``:

===== ========== ================ ========== ==============================
trial mode       initial q (deg)  backrest   the paper found
===== ========== ================ ========== ==============================
A1-3  full (Tu)  supine, standing, sitting   held (normalized ISE ~1e-7)
B1-3  none (0)   supine, standing, sitting   fell like a pendulum
C1-3  gravity    supine, standing, sitting   held
D     coriolis   supine (0, 0, 90)           fell
E     inertia    supine (0, 0, 90)           fell
===== ========== ================ ========== ==============================

Supine is ``(0, 0, 90)``, standing ``(-90, 0, 90)``, sitting ``(0, -90, 90)``. Two readings of
the printed table, stated here so that they can be checked:

- Table 5 prints C3's initial position as ``(-90, 0, 90)``, the same as C2's, although its ISE
  differs from C2's; A3 and B3 are ``(0, -90, 90)`` and the paper's three sub-tests are "different
  initial positions", so C3 is run from ``(0, -90, 90)`` (:attr:`Trial.paper_initial_deg` keeps
  what is printed).
- The backrest angle does not enter the dynamics (``q1`` is measured from the horizontal); it is
  carried for the record (C1 has 90 where A1 and B1, from the same posture, have 180).

The normalized ISE of a joint is ``(1/T) * integral of e(t)^2 dt`` in deg^2 with
``e = q_ref - q`` in degrees, by the trapezoid rule over the controller's ticks: a leg that
falls from horizontal and hangs scores about ``90^2 = 8100`` at the hip. A trial *held* if the
error stayed under :data:`HOLD_TOLERANCE_DEG` (1 deg) on every joint at every tick, *fell* if
it passed :data:`FALL_THRESHOLD_DEG` (10 deg) on some joint (the leg left the posture: fell, or
was pushed away by a wrong model), and *drifted* in between (for instance the steady offset of
a controller whose model is off by 20 %). All of Table 5's trials either hold or fall.
Note that in mode ``inertia`` (Mc) a hold commands exactly no torque (``qdd_d = 0``), so E is
B1 run again with a backrest of 90.

Examples
--------
>>> r = run_trial(trial("C2"), duration_s=0.5)
>>> r.outcome, r.matches_paper, bool(r.ise_deg2.max() < 1e-6)
('held', True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gonioflow.sim.controller import (
    ClosedLoopResult,
    ComputedTorqueController,
    hold_reference,
    simulate,
)
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.integrate import DEFAULT_TS_S
from gonioflow.sim.model import NukawaModel

HOLD_TOLERANCE_DEG = 1.0
FALL_THRESHOLD_DEG = 10.0
DEFAULT_DURATION_S = 10.0
SUPINE, STANDING, SITTING = (0.0, 0.0, 90.0), (-90.0, 0.0, 90.0), (0.0, -90.0, 90.0)


@dataclass(frozen=True)
class Trial:
    """One row of Table 5: the set-up and what the paper reports.

    Attributes
    ----------
    name : str
        ``"A1"`` ... ``"E"``.
    mode : str
        Controller mode (:data:`gonioflow.sim.controller.MODES`).
    initial_deg : three floats
        Initial (and held) robot joint angles, degrees.
    backrest_deg : float
        Backrest angle as printed (no effect on the dynamics).
    paper_ise_deg2 : three floats
        Table 5's normalized ISE per joint (hip, knee, ankle), deg^2.
    paper_outcome : str
        ``"held"`` or ``"fell"``, from Table 5's description.
    paper_initial_deg : three floats
        The initial position as printed (differs from ``initial_deg`` for C3 only).
    """

    name: str
    mode: str
    initial_deg: tuple[float, float, float]
    backrest_deg: float
    paper_ise_deg2: tuple[float, float, float]
    paper_outcome: str
    paper_initial_deg: tuple[float, float, float]


def _t(name, mode, initial, backrest, ise, outcome, printed=None) -> Trial:
    return Trial(name, mode, initial, backrest, ise, outcome, printed or initial)


TRIALS: tuple[Trial, ...] = (
    _t("A1", "full", SUPINE, 180.0, (5.0e-07, 1.5e-06, 2.5e-08), "held"),
    _t("A2", "full", STANDING, 90.0, (3.1e-08, 2.0e-09, 3.8e-08), "held"),
    _t("A3", "full", SITTING, 90.0, (1.5e-07, 1.4e-08, 5.7e-08), "held"),
    _t("B1", "none", SUPINE, 180.0, (8.683e+03, 361.3, 2.809e+03), "fell"),
    _t("B2", "none", STANDING, 90.0, (7.3, 103.4, 2.004e+03), "fell"),
    _t("B3", "none", SITTING, 90.0, (7.206e+03, 5.162e+03, 3.577e+03), "fell"),
    _t("C1", "gravity", SUPINE, 90.0, (2.0e-04, 1.4e-05, 4.5e-08), "held"),
    _t("C2", "gravity", STANDING, 90.0, (4.3e-08, 1.3e-17, 4.3e-08), "held"),
    _t("C3", "gravity", SITTING, 90.0, (3.0e-04, 2.8e-08, 4.9e-08), "held", printed=STANDING),
    _t("D", "coriolis", SUPINE, 90.0, (7.7e+03, 454.1, 1.488e+03), "fell"),
    _t("E", "inertia", SUPINE, 90.0, (8.464e+03, 454.154, 1.488e+03), "fell"),
)


def trial(name: str) -> Trial:
    """The Table 5 trial called ``name`` (``"A1"`` ... ``"E"``).

    Examples
    --------
    >>> trial("C3").initial_deg, trial("C3").paper_initial_deg
    ((0.0, -90.0, 90.0), (-90.0, 0.0, 90.0))
    """
    for t in TRIALS:
        if t.name == name.upper():
            return t
    raise SimInputError(f"no Table 5 trial {name!r} (A1-A3, B1-B3, C1-C3, D, E)")


def normalized_ise_deg2(time_s, error_deg) -> np.ndarray:
    """``(1/T) * integral of e^2 dt`` per column, trapezoid rule, deg^2.

    Parameters
    ----------
    time_s : array-like (N,)
        Sample times, increasing, ``N >= 2``.
    error_deg : array-like (N,) or (N, J)
        Errors in degrees.

    Examples
    --------
    >>> normalized_ise_deg2([0.0, 1.0, 2.0], [[90.0], [90.0], [90.0]]).tolist()
    [8100.0]
    """
    t = np.asarray(time_s, dtype=float)
    e = np.asarray(error_deg, dtype=float)
    if t.ndim != 1 or t.size < 2 or e.shape[0] != t.size or not np.all(np.diff(t) > 0):
        raise SimInputError("normalized ISE needs >= 2 increasing times and one error per time")
    return np.trapezoid(e ** 2, t, axis=0) / (t[-1] - t[0])


@dataclass(frozen=True, eq=False)
class TrialResult:
    """What one trial gave.

    Attributes
    ----------
    trial : Trial
        The set-up (and the paper's figures).
    ise_deg2 : ndarray (3,)
        Normalized ISE per joint, deg^2.
    max_abs_error_deg : ndarray (3,)
        Largest ``|q_ref - q|`` per joint, degrees.
    saturated : ndarray (3,) of bool
        Whether each motor was ever clipped.
    outcome : str
        ``"held"``, ``"drifted"`` or ``"fell"`` (see the module docstring).
    run : ClosedLoopResult
        The whole run (angles against time, torques), for plots.
    """

    trial: Trial
    ise_deg2: np.ndarray
    max_abs_error_deg: np.ndarray
    saturated: np.ndarray
    outcome: str
    run: ClosedLoopResult

    @property
    def matches_paper(self) -> bool:
        """Whether the outcome (held or fell) is the paper's."""
        return self.outcome == self.trial.paper_outcome

    def to_dict(self) -> dict:
        """JSON-ready, with stable keys.

        Examples
        --------
        >>> sorted(run_trial(trial("B2"), duration_s=0.2).to_dict())
        ['backrest_deg', 'compute_mean_us', 'initial_deg', 'ise_deg2', 'matches_paper',
         'max_abs_error_deg', 'mode', 'mode_label', 'outcome', 'paper', 'saturated', 'trial']
        """
        from gonioflow.sim.controller import MODES

        t = self.trial
        return {
            "trial": t.name, "mode": t.mode, "mode_label": MODES[t.mode],
            "initial_deg": list(t.initial_deg), "backrest_deg": t.backrest_deg,
            "ise_deg2": [float(v) for v in self.ise_deg2],
            "max_abs_error_deg": [float(v) for v in self.max_abs_error_deg],
            "saturated": [bool(v) for v in self.saturated], "outcome": self.outcome,
            "matches_paper": self.matches_paper,
            "compute_mean_us": float(1e6 * self.run.compute_s.mean()),
            "paper": {"ise_deg2": list(t.paper_ise_deg2), "outcome": t.paper_outcome,
                      "initial_deg": list(t.paper_initial_deg)},
        }


def run_trial(t: Trial, *, plant: NukawaModel | None = None,
              controller_model: NukawaModel | None = None,
              duration_s: float = DEFAULT_DURATION_S, ts_s: float = DEFAULT_TS_S,
              substeps: int | None = None) -> TrialResult:
    """Run one Table 5 trial.

    Parameters
    ----------
    t : Trial
        The trial (see :data:`TRIALS`, :func:`trial`).
    plant : NukawaModel, optional
        The simulated robot; Table 1 by default.
    controller_model : NukawaModel, optional
        The controller's model; the plant by default (the paper's exact-model case).
    duration_s, ts_s, substeps : float, float, int
        Length of the hold, controller period, Runge-Kutta steps per period (default
        :func:`~gonioflow.sim.integrate.substeps_for` the plant).

    Examples
    --------
    >>> r = run_trial(trial("B1"), duration_s=1.0)
    >>> r.outcome, r.saturated.tolist()
    ('fell', [False, False, False])
    """
    plant = NukawaModel.table1() if plant is None else plant
    ctc = ComputedTorqueController(controller_model or plant, mode=t.mode, ts_s=ts_s)
    q0 = np.radians(t.initial_deg)
    run = simulate(plant, ctc, q0, hold_reference(q0, duration_s=duration_s, ts_s=ts_s),
                   substeps=substeps)
    err_deg = np.degrees(run.error_rad)
    max_err = np.abs(err_deg).max(axis=0)
    return TrialResult(trial=t, ise_deg2=normalized_ise_deg2(run.time_s, err_deg),
                       max_abs_error_deg=max_err, saturated=run.saturated.any(axis=0),
                       outcome=outcome(max_err), run=run)


def outcome(max_abs_error_deg) -> str:
    """``"held"`` (every joint under 1 deg), ``"fell"`` (some joint past 10 deg) or ``"drifted"``.

    Examples
    --------
    >>> outcome([0.2, 0.0, 0.9]), outcome([1.4, 0.2, 0.1]), outcome([3.9, 13.8, 89.9])
    ('held', 'drifted', 'fell')
    """
    err = np.abs(np.asarray(max_abs_error_deg, dtype=float))
    if np.all(err < HOLD_TOLERANCE_DEG):
        return "held"
    return "fell" if np.any(err > FALL_THRESHOLD_DEG) else "drifted"


def run_table5(*, plant: NukawaModel | None = None, controller_model: NukawaModel | None = None,
               duration_s: float = DEFAULT_DURATION_S, ts_s: float = DEFAULT_TS_S,
               substeps: int | None = None, names=None) -> list[TrialResult]:
    """Run the eleven trials of Table 5 (or those in ``names``), in the table's order.

    Examples
    --------
    >>> rs = run_table5(duration_s=0.5, names=["A1", "D"])
    >>> [(r.trial.name, r.outcome) for r in rs]
    [('A1', 'held'), ('D', 'fell')]
    """
    chosen = TRIALS if names is None else tuple(trial(n) for n in names)
    if not math.isfinite(float(duration_s)):
        raise SimInputError(f"duration_s must be finite, got {duration_s}")
    return [run_trial(t, plant=plant, controller_model=controller_model, duration_s=duration_s,
                      ts_s=ts_s, substeps=substeps) for t in chosen]
