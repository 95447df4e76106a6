"""Replays in the layout of the Nukawa paper's Table 6, beside the paper's own figures.

Table 6 of paper 000 ("Results of the six HIL simulations", seed text line 314; the rows are
lines 317-322) gives, per exercise: the backrest angle (deg), the normalized ISE (deg^2), the
maximum and minimum torque (N m) and the maximum and minimum angle (deg, robot joint angles
q1, q2, q3), each a triple (hip, knee, ankle). :data:`PAPER_TABLE6` holds those rows as typed
in the paper. Their keys are the per-joint keys of a replay's ``scores.json``
(:func:`gonioflow.replay.scores.scores`). :func:`table6_frame` puts replayed exercises in one
DataFrame, with the paper's value beside each of ours, and
:func:`table6_markdown` / :func:`table6_html` render it in the paper's grouping.

Table 6 is the paper's experiment: its law (no friction compensation) on Table 1's plant. A
row replayed otherwise says so (``as_in_paper`` False, ``status`` starting ``NOT the
paper's experiment``); ``gonioflow table6`` refuses such a replay. The normalized ISE and the
torques also get ours over the paper's (``*_ratio`` columns). A replay's verdict (``safe``,
``not_safe``: an exercise whose demonstration leaves Table 4's range, as the paper's own
exercises 4 and 5 do, is replayed and flagged) is in ``verdict`` and the status.

A replay stopped by the safety supervisor covers only part of its exercise. Its row says so:
``completed`` is False and ``status`` starts with ``STOPPED``, with the supervisor's reason and
how much of the exercise was replayed. The figures are those of the part replayed.

Nothing here reads or writes a file: ``gonioflow table6`` (:mod:`gonioflow.cli.table6`) does.

Examples
--------
>>> scores = {"completed": True, "stop": None, "duration_s": 7.5, "joints": {
...     j: {"normalized_ise_deg2": 0.01, "torque_max_nm": 470.0, "torque_min_nm": 250.0,
...         "angle_max_deg": 46.0, "angle_min_deg": 25.0} for j in ("hip", "knee", "ankle")}}
>>> frame = table6_frame([ReplayedExercise("heel slide", 6, 165.0, scores)])
>>> frame.loc[0, ["torque_max_hip_nm", "paper_torque_max_hip_nm"]].tolist()
[470.0, 477.2]
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gonioflow.joints import JOINTS
from gonioflow.pages import escape, raw, table

if TYPE_CHECKING:
    import pandas as pd

#: Table 6 of the Nukawa paper (paper 000), exactly as typed there (seed
#: ``000_a3c145cad6e7f04b.txt``, caption line 314, rows lines 317-322). Triples are
#: (hip, knee, ankle); angles are robot joint angles (q1, q2, q3). The paper gives numbers only:
#: the exercises' names are in its text (line 207) and in :data:`gonioflow.synth.EXERCISES`.
#: The minimum torques of exercises 3 to 6 are positive in the paper (hip 211.4 N m for
#: exercise 3, for example): they are transcribed as printed.
PAPER_TABLE6: tuple[dict[str, Any], ...] = (
    {"exercise": 1, "backrest_deg": 180.0,
     "normalized_ise_deg2": (19.6, 8.5, 5.2),
     "torque_max_nm": (727.6, 278.6, 64.4),
     "torque_min_nm": (-113.8, -85.1, -51.5),
     "angle_max_deg": (50.1, -0.3, 68.7),
     "angle_min_deg": (2.8, -15.6, 59.4)},
    {"exercise": 2, "backrest_deg": 180.0,
     "normalized_ise_deg2": (41.6, 92.3, 7.9),
     "torque_max_nm": (424.7, 181.0, 19.9),
     "torque_min_nm": (-131.9, -1.1, -37.0),
     "angle_max_deg": (101.0, -8.8, 81.0),
     "angle_min_deg": (38.0, -57.2, 65.1)},
    {"exercise": 3, "backrest_deg": 90.0,
     "normalized_ise_deg2": (2.7, 30.3, 31.4),
     "torque_max_nm": (491.4, 207.1, 71.8),
     "torque_min_nm": (211.4, 20.6, -10.0),
     "angle_max_deg": (5.0, -17.9, 78.3),
     "angle_min_deg": (-5.1, -70.7, 52.7)},
    {"exercise": 4, "backrest_deg": 90.0,
     "normalized_ise_deg2": (2.2, 25.8, 42.1),
     "torque_max_nm": (453.3, 170.2, 74.6),
     "torque_min_nm": (212.3, 55.9, -34.1),
     "angle_max_deg": (4.1, -29.9, 130.0),
     "angle_min_deg": (-4.4, -63.8, 82.7)},
    {"exercise": 5, "backrest_deg": 90.0,
     "normalized_ise_deg2": (2.3, 24.2, 33.1),
     "torque_max_nm": (433.5, 142.1, 69.8),
     "torque_min_nm": (259.7, 62.9, -40.3),
     "angle_max_deg": (13.9, -29.9, 130.0),
     "angle_min_deg": (6.2, -62.6, 82.7)},
    {"exercise": 6, "backrest_deg": 165.0,
     "normalized_ise_deg2": (5.7, 37.4, 21.2),
     "torque_max_nm": (477.2, 176.4, 75.4),
     "torque_min_nm": (153.1, 15.2, 2.4),
     "angle_max_deg": (46.5, -57.7, 83.3),
     "angle_min_deg": (24.9, -101.8, 69.6)},
)

#: Table 6's quantities in its column order: (scores.json key per joint, the paper's heading,
#: unit as printed in the headings). The key's last part is the unit of the columns.
QUANTITIES: tuple[tuple[str, str, str], ...] = (
    ("normalized_ise_deg2", "ISE Normalized", "deg^2"),
    ("torque_max_nm", "Maximum Torque", "N m"),
    ("torque_min_nm", "Minimum Torque", "N m"),
    ("angle_max_deg", "Maximum Angle", "deg"),
    ("angle_min_deg", "Minimum Angle", "deg"),
)

#: The quantities whose cells also show ours over the paper's.
RATIO_KEYS = ("normalized_ise_deg2", "torque_max_nm", "torque_min_nm")

CAPTION = ("Table 6 layout: each cell is ours (the paper's Table 6 in brackets; for ISE and "
           "torques, then x ours/paper); triples are hip, knee, ankle (angles: robot joint "
           "angles q1, q2, q3).")
HTML_CAPTION = ("Table 6 layout: each cell is ours, the paper's Table 6 below it (for ISE and "
                "torques with ours/paper); triples are hip, knee, ankle (angles: robot joint "
                "angles q1, q2, q3).")

_NAME_NUMBER = re.compile(r"^(\d\d)_")


@dataclass(frozen=True)
class ReplayedExercise:
    """One exercise for :func:`table6_frame`: a replay's scores, or why there is none.

    Parameters
    ----------
    label : str
        How the row is named (a replay folder's name, for example).
    exercise : int or None
        Its Table 6 exercise number (1-6), or None when it is not a Table 6 exercise.
    backrest_deg : float
        The backrest angle of the reference replayed, deg.
    scores : mapping or None
        The replay's scores as ``scores.json`` holds them; None when there is no replay.
    note : str
        Why there is no replay (with ``scores=None``), shown in the row's status.

    Examples
    --------
    >>> ReplayedExercise("leg press", 2, 180.0, None, note="refused").scores is None
    True
    """

    label: str
    exercise: int | None
    backrest_deg: float
    scores: Mapping[str, Any] | None
    note: str = ""


def paper_row(exercise: int) -> dict[str, Any]:
    """The row of :data:`PAPER_TABLE6` for a Table 6 exercise number (1-6).

    Raises
    ------
    KeyError
        Not a Table 6 exercise.

    Examples
    --------
    >>> paper_row(1)["torque_max_nm"]
    (727.6, 278.6, 64.4)
    """
    for row in PAPER_TABLE6:
        if row["exercise"] == exercise:
            return row
    raise KeyError(f"Table 6 has exercises 1 to 6, not {exercise!r}")


def column_name(key: str, joint: str, *, paper: bool = False) -> str:
    """The frame's column for a quantity (a scores.json key) and a joint, ours or the paper's.

    The unit stays last: ``torque_max_nm`` and ``hip`` give ``torque_max_hip_nm``.

    Examples
    --------
    >>> column_name("normalized_ise_deg2", "knee"), column_name("angle_min_deg", "ankle",
    ...                                                          paper=True)
    ('normalized_ise_knee_deg2', 'paper_angle_min_ankle_deg')
    """
    stem, unit = key.rsplit("_", 1)
    return f"{'paper_' if paper else ''}{stem}_{joint}_{unit}"


def exercise_from_name(name: str) -> int | None:
    """The Table 6 exercise number a file or folder name starts with (``NN_``), or None.

    Only ``01_`` to ``06_`` count; any other name (``07_x``, ``heel_slide``) gives None.

    Examples
    --------
    >>> exercise_from_name("06_heel_slide_replay"), exercise_from_name("07_squat_replay")
    (6, None)
    >>> exercise_from_name("01_straight_leg_raise_ref.csv"), exercise_from_name("replay")
    (1, None)
    """
    match = _NAME_NUMBER.match(name)
    if match is None:
        return None
    number = int(match.group(1))
    return number if 1 <= number <= len(PAPER_TABLE6) else None


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(
        value)


def scores_problem(scores: object) -> tuple[str, str] | None:
    """What keeps a scores dict from a Table 6 row, as ``(what, where)``; None if nothing.

    Checked: ``completed`` (true or false), ``stop`` (null, or an object with a ``message``
    when not completed), ``duration_s`` and, per joint, the five Table 6 keys (finite numbers).

    Examples
    --------
    >>> scores_problem({"completed": True})
    ('has no duration_s (a number, s)', 'key duration_s')
    >>> scores_problem([1, 2])
    ('is not a replay scores object (a JSON object)', 'top level')
    >>> scores_problem({"device": "fivebar", "completed": True})[1]
    'key device'
    """
    if not isinstance(scores, Mapping):
        return "is not a replay scores object (a JSON object)", "top level"
    if scores.get("device") == "fivebar":
        return ("is a replay on the five-bar knee device: Table 6 puts the Nukawa robot's "
                "replays beside the paper's (replay without --device fivebar)"), "key device"
    if not isinstance(scores.get("completed"), bool):
        return "has no completed (true or false)", "key completed"
    if not _is_number(scores.get("duration_s")):
        return "has no duration_s (a number, s)", "key duration_s"
    stop = scores.get("stop")
    if not scores["completed"] and not (isinstance(stop, Mapping)
                                        and isinstance(stop.get("message"), str)):
        return "is not completed but has no stop with a message", "key stop"
    joints = scores.get("joints")
    if not isinstance(joints, Mapping):
        return "has no joints (an object per joint)", "key joints"
    for joint in JOINTS:
        values = joints.get(joint)
        if not isinstance(values, Mapping):
            return f"has no joints.{joint}", f"key joints.{joint}"
        for key, _, _ in QUANTITIES:
            if not _is_number(values.get(key)):
                return (f"joints.{joint}.{key} must be a finite number, got "
                        f"{values.get(key)!r}", f"key joints.{joint}.{key}")
    return None


def _isna(value) -> bool:
    """None or NaN (pandas is imported only where a frame is built: the CLI starts fast)."""
    if value is None:
        return True
    try:
        return bool(value != value)  # NaN is not itself
    except TypeError:  # pandas.NA: its comparisons are NA, whose truth is undefined
        return True


def _status(item: ReplayedExercise) -> str:
    s = item.scores
    if s is None:
        return f"not replayed: {item.note or 'no replay'}"
    reference_s = _reference_s(s)
    verdict = s.get("verdict") if isinstance(s.get("verdict"), Mapping) else None
    why = paper_experiment_problem(s)
    note = "" if why is None else f"NOT the paper's experiment ({why}); "
    if s["completed"]:
        said = "" if verdict is None else f"; verdict {verdict.get('summary')}"
        return f"{note}completed: {s['duration_s']:.2f} s replayed{said}"
    of = f" of the {reference_s:.2f} s exercise" if math.isfinite(reference_s) else ""
    return (f"{note}STOPPED by the safety supervisor: {s['stop']['message']}; the figures cover "
            f"only the first {s['duration_s']:.2f} s{of}")


def _reference_s(scores: Mapping[str, Any]) -> float:
    """The length of the reference replayed, s (NaN when scores.json does not say)."""
    ref = _object(_object(scores, "inputs"), "reference")
    if _is_number(ref.get("duration_s")):
        return float(ref["duration_s"])
    if _is_number(scores.get("reference_ticks")) and _is_number(scores.get("ts_s")):
        return (scores["reference_ticks"] - 1) * scores["ts_s"]
    return math.nan


def paper_experiment_problem(scores: Mapping[str, Any]) -> str | None:
    """Why a replay is not the paper's Table 6 experiment, or None when it is (or cannot tell).

    The paper's experiment is its law (no friction compensation, ``Kp = 150``, ``Td = 0.1 s``,
    the controller's model equal to the plant) on Table 1's plant. ``scores.json`` without
    ``inputs`` cannot tell: None.

    Examples
    --------
    >>> paper_experiment_problem({"inputs": {"controller": {"friction_compensation": True}}})
    'friction compensation'
    >>> paper_experiment_problem({}) is None
    True
    """
    inputs = _object(scores, "inputs")
    ctrl, plant = _object(inputs, "controller"), _object(inputs, "plant")
    out = []
    if ctrl.get("friction_compensation") is True:
        out.append("friction compensation")
    for key, paper, label in (("kp_per_s2", 150.0, "kp"), ("td_s", 0.1, "td"),
                              ("model_mass_error", 0.0, "model mass error")):
        value = ctrl.get(key)
        if _is_number(value) and not math.isclose(value, paper, rel_tol=1e-9, abs_tol=1e-12):
            out.append(f"{label} {value:g}")
    source = plant.get("source")
    if isinstance(source, str) and not source.startswith("Table 1"):
        out.append(f"plant {source}")
    return ", ".join(out) or None


def ratio_column(key: str, joint: str) -> str:
    """The frame's column of ours over the paper's for a quantity and a joint.

    Examples
    --------
    >>> ratio_column("normalized_ise_deg2", "knee"), ratio_column("torque_max_nm", "hip")
    ('normalized_ise_knee_ratio', 'torque_max_hip_ratio')
    """
    stem = key.rsplit("_", 1)[0]
    return f"{stem}_{joint}_ratio"


def _ratio(ours: float, paper: float) -> float:
    if _isna(ours) or _isna(paper) or paper == 0:
        return math.nan
    return float(ours) / float(paper)


def _object(doc: object, key: str) -> Mapping[str, Any]:
    """``doc[key]`` when both are JSON objects, else an empty one (a malformed scores.json)."""
    value = doc.get(key) if isinstance(doc, Mapping) else None
    return value if isinstance(value, Mapping) else {}


def _friction(scores: Mapping[str, Any] | None) -> bool | None:
    value = _object(_object(scores, "inputs"), "controller").get("friction_compensation")
    return value if isinstance(value, bool) else None


def table6_frame(exercises: Iterable[ReplayedExercise | tuple]) -> pd.DataFrame:
    """One row per exercise in Table 6's layout, the paper's value beside each of ours.

    Parameters
    ----------
    exercises : iterable of ReplayedExercise (or of its fields as a tuple)
        The exercises, in the order of the rows.

    Returns
    -------
    pandas.DataFrame
        Columns, in order: ``exercise`` (Table 6 number, nullable), ``label``, ``completed``
        (False for a stopped replay and for no replay), ``status`` (``completed: ...``,
        ``STOPPED by the safety supervisor: <why>; the figures cover only ...`` or
        ``not replayed: <note>``), ``replayed_s``, ``reference_s`` (the reference's length),
        ``friction_compensation`` (of the replay's controller, nullable), ``backrest_deg``,
        ``paper_backrest_deg``, then per quantity of :data:`QUANTITIES` and per joint ours and
        the paper's (:func:`column_name`: ``normalized_ise_hip_deg2``,
        ``paper_normalized_ise_hip_deg2``, ..., ``angle_min_ankle_deg``,
        ``paper_angle_min_ankle_deg``). The paper's columns are NaN for an exercise outside
        Table 6, ours for an exercise not replayed.

    Raises
    ------
    ValueError
        An exercise number outside 1-6, or scores that :func:`scores_problem` refuses.

    Examples
    --------
    >>> joint = {"normalized_ise_deg2": 0.5, "torque_max_nm": 400.0, "torque_min_nm": 10.0,
    ...          "angle_max_deg": 5.0, "angle_min_deg": -5.0}
    >>> stopped = {"completed": False, "duration_s": 0.5, "joints": dict.fromkeys(JOINTS, joint),
    ...            "stop": {"message": "knee tracking error 11 deg, at t = 0.500 s (tick 25)"}}
    >>> f = table6_frame([("sit", 3, 90.0, stopped), ("squat", None, 90.0, None, "no data")])
    >>> f["exercise"].tolist(), f["completed"].tolist()
    ([3, <NA>], [False, False])
    >>> f.loc[0, "status"][:48]
    'STOPPED by the safety supervisor: knee tracking '
    >>> f.loc[1, ["paper_torque_max_hip_nm", "torque_max_hip_nm"]].isna().tolist()
    [True, True]
    """
    rows = []
    for item in exercises:
        if not isinstance(item, ReplayedExercise):
            item = ReplayedExercise(*item)
        if item.exercise is not None:
            if isinstance(item.exercise, bool) or item.exercise not in range(1, 7):
                raise ValueError(f"{item.label}: Table 6 has exercises 1 to 6, not "
                                 f"{item.exercise!r}")
        if item.scores is not None:
            problem = scores_problem(item.scores)
            if problem is not None:
                raise ValueError(f"{item.label}: scores {problem[0]} ({problem[1]})")
        paper = paper_row(item.exercise) if item.exercise is not None else None
        s = item.scores
        row: dict[str, Any] = {
            "exercise": item.exercise, "label": str(item.label),
            "completed": bool(s is not None and s["completed"]), "status": _status(item),
            "replayed_s": float(s["duration_s"]) if s is not None else math.nan,
            "reference_s": _reference_s(s) if s is not None else math.nan,
            "friction_compensation": _friction(s),
            "backrest_deg": float(item.backrest_deg),
            "paper_backrest_deg": paper["backrest_deg"] if paper else math.nan,
        }
        verdict = (s or {}).get("verdict")
        row["verdict"] = verdict.get("status") if isinstance(verdict, Mapping) else None
        row["as_in_paper"] = (None if s is None or "inputs" not in s
                                   else paper_experiment_problem(s) is None)
        for key, _, _ in QUANTITIES:
            for j, joint in enumerate(JOINTS):
                row[column_name(key, joint)] = (float(s["joints"][joint][key])
                                                if s is not None else math.nan)
                row[column_name(key, joint, paper=True)] = (paper[key][j] if paper
                                                            else math.nan)
                if key in RATIO_KEYS:
                    row[ratio_column(key, joint)] = _ratio(
                        row[column_name(key, joint)], row[column_name(key, joint, paper=True)])
        rows.append(row)
    columns = ["exercise", "label", "completed", "status", "verdict", "as_in_paper",
               "replayed_s", "reference_s", "friction_compensation", "backrest_deg",
               "paper_backrest_deg"] + [
        c for key, _, _ in QUANTITIES for joint in JOINTS
        for c in (column_name(key, joint), column_name(key, joint, paper=True),
                  *((ratio_column(key, joint),) if key in RATIO_KEYS else ()))]
    import pandas as pd

    frame = pd.DataFrame(rows, columns=columns)
    frame["exercise"] = frame["exercise"].astype("Int64")
    frame["completed"] = frame["completed"].astype(bool)
    frame["friction_compensation"] = frame["friction_compensation"].astype("boolean")
    frame["as_in_paper"] = frame["as_in_paper"].astype("boolean")
    return frame


def _fmt(value: float) -> str:
    """A figure as Table 6 prints them (one decimal), small ones to two significant digits."""
    if value is None or _isna(value):
        return "-"
    value = float(value)
    if value == 0 or abs(value) >= 1:
        text = f"{value:.1f}"
        return "0.0" if text == "-0.0" else text
    return f"{value:.2g}"


def _triple(frame: pd.DataFrame, i: int, key: str, *, paper: bool) -> str | None:
    values = [frame.iloc[i][column_name(key, joint, paper=paper)] for joint in JOINTS]
    if all(_isna(v) for v in values):
        return None
    return ", ".join(_fmt(v) for v in values)


def _cells(frame: pd.DataFrame) -> tuple[list[str], list[list[tuple[str, str | None]]]]:
    """Headings and, per row, each cell's ``(ours, paper or None)`` text (not escaped)."""
    headings = ["Exercise", "Replay", "Backrest Angle (deg)"] + [
        f"{name} ({unit}; {'q1, q2, q3' if key.startswith('angle') else 'hip, knee, ankle'})"
        for key, name, unit in QUANTITIES] + ["Outcome"]
    rows = []
    for i in range(len(frame)):
        r = frame.iloc[i]
        number = r["exercise"]
        cells: list[tuple[str, str | None]] = [
            ("-" if _isna(number) else str(int(number)), None), (str(r["label"]), None),
            (f"{r['backrest_deg']:g}",
             None if _isna(r["paper_backrest_deg"]) else f"{r['paper_backrest_deg']:g}")]
        for key, _, _ in QUANTITIES:
            paper = _triple(frame, i, key, paper=True)
            if paper is not None and key in RATIO_KEYS:
                ratios = [r[ratio_column(key, joint)] for joint in JOINTS]
                if not all(_isna(v) for v in ratios):
                    paper += "; x" + ", ".join("-" if _isna(v) else f"{float(v):.2g}"
                                               for v in ratios)
            cells.append((_triple(frame, i, key, paper=False) or "-", paper))
        cells.append((str(r["status"]), None))
        rows.append(cells)
    return headings, rows


def _md_escape(text: str) -> str:
    return " ".join(text.replace("\\", "\\\\").replace("|", "\\|").split())


def table6_markdown(frame: pd.DataFrame) -> str:
    """The frame of :func:`table6_frame` as a Markdown table in the paper's grouping.

    One line of caption, then the table: exercise, our row's label, backrest, the five triples
    (each ``ours (paper)``; ISE and torques ``ours (paper; x ratios)``) and the outcome
    (completed, STOPPED with why and how much, or not replayed). Figures have one decimal
    as in the paper, two significant digits under 1;
    ``-`` is a figure that does not exist.

    Examples
    --------
    >>> joint = {"normalized_ise_deg2": 0.0119, "torque_max_nm": 474.4, "torque_min_nm": 251.5,
    ...          "angle_max_deg": 46.57, "angle_min_deg": -0.4}
    >>> s = {"completed": True, "stop": None, "duration_s": 7.52,
    ...      "joints": dict.fromkeys(JOINTS, joint)}
    >>> text = table6_markdown(table6_frame([("06_heel_slide_replay", 6, 165.0, s)]))
    >>> print(text.splitlines()[-1][:65])
    | 6 | 06_heel_slide_replay | 165 (165) | 0.012, 0.012, 0.012 (5.7
    >>> "| 474.4, 474.4, 474.4 (477.2, 176.4, 75.4; x0.99, 2.7, 6.3) |" in text
    True
    """
    headings, rows = _cells(frame)
    lines = [CAPTION, "", "| " + " | ".join(headings) + " |",
             "|" + "---|" * len(headings)]
    for cells in rows:
        texts = [ours if paper is None else f"{ours} ({paper})" for ours, paper in cells]
        lines.append("| " + " | ".join(_md_escape(t) for t in texts) + " |")
    return "\n".join(lines) + "\n"


def table6_html(frame: pd.DataFrame) -> str:
    """The frame of :func:`table6_frame` as an HTML table (a fragment), text escaped.

    The same cells as :func:`table6_markdown`; the paper's figures go on a second line of each
    cell (``<span class="paper">``). Rows not completed have the class ``stopped`` or
    ``not-replayed``. Text is escaped by :func:`gonioflow.pages.escape`; the fragment goes in a
    page of :func:`gonioflow.pages.page`.

    Examples
    --------
    >>> joint = {"normalized_ise_deg2": 1.0, "torque_max_nm": 2.0, "torque_min_nm": 3.0,
    ...          "angle_max_deg": 4.0, "angle_min_deg": 5.0}
    >>> s = {"completed": True, "stop": None, "duration_s": 1.0,
    ...      "joints": dict.fromkeys(JOINTS, joint)}
    >>> text = table6_html(table6_frame([("<mine>", None, 90.0, s)]))
    >>> '<table class="table6">' in text, "&lt;mine&gt;" in text, "<mine>" in text
    (True, True, False)
    """
    headings, rows = _cells(frame)
    css = []
    for i in range(len(rows)):
        r = frame.iloc[i]
        css.append("completed" if r["completed"] else
                   "not-replayed" if str(r["status"]).startswith("not replayed") else "stopped")
    cells = [[raw(escape(ours) + ("" if paper is None else
                                  f'<br><span class="paper">paper: {escape(paper)}</span>'))
              for ours, paper in row] for row in rows]
    return table(headings, cells, caption=HTML_CAPTION, css="table6", row_css=css) + "\n"
