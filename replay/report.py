"""What a replay leaves behind, as bytes and text: trace CSV, plots (PNG) and a report (HTML).

Nothing here writes a file: the command line (``gonioflow replay``) writes them atomically.

The report reads top to bottom as a physiotherapist asks: the verdict (safe or not, why, what to
do), one figure of the exercise in clinical angles (hip flexion, knee flexion, ankle
dorsiflexion: the recorded demonstration, the robot's reference and the simulated motion, the
range of motion as bands) over the motor torques against saturation, the repetitions (how far,
how fast, how well followed), then the details folded: scores, settings, provenance, timing,
the plots in robot joint coordinates (the trace keeps those too).

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim import ComputedTorqueController, NukawaModel
>>> from gonioflow.replay import SimPlant, replay
>>> m = NukawaModel.table1()
>>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (11, 1))
>>> r = replay(np.arange(11) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
...            controller=ComputedTorqueController(m))
>>> trace_csv(r).splitlines()[0].split(",")[:4]
['time_s', 'q1_d_rad', 'q2_d_rad', 'q3_d_rad']
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gonioflow.joints import ANGLE_COLUMNS, CLINICAL_NAMES, JOINTS
from gonioflow.pages import banner, details, figure, flatten, fmt, heading, label, page, table
from gonioflow.plotting import (
    axes_title,
    display_name,
    legend_below,
    margins_in,
    panels,
    png_bytes,
)
from gonioflow.replay.loop import ReplayResult

TRACE_COLUMNS = (
    ["time_s"] + [f"q{k}_d_rad" for k in (1, 2, 3)] + [f"q{k}_rad" for k in (1, 2, 3)]
    + [f"dq{k}_d_rad_s" for k in (1, 2, 3)] + [f"dq{k}_rad_s" for k in (1, 2, 3)]
    + [f"tau{k}_nm" for k in (1, 2, 3)] + [f"sat{k}" for k in (1, 2, 3)]
    + ["controller_time_s"]
)
REALTIME_COLUMNS = ["lateness_s", "late", "safe_action"]  # appended for a real-time replay
LEG_PLOT = "leg"  # the stick figure, added by plot_pngs when given the plant's link lengths
OVERLAY_PLOT = "overlay"  # clinical angles over motor torques: the report's first figure
THUMBNAIL_PLOT = "thumbnail"  # the exercise's main joint, small: the demo index's picture
#: The detail plots of :func:`plot_pngs`, in robot joint coordinates, in the report's order.
DETAIL_PLOTS = ("angles", "error", "torque", "velocity")
#: The repetition joints' names (the Angles CSV's columns without ``_deg``).
REPETITION_JOINTS = {j: ANGLE_COLUMNS[j].removesuffix("_deg") for j in JOINTS}


def _example_replay(ticks: int) -> ReplayResult:
    """The docstring examples' replay: ``ticks`` ticks holding the knee at 90 deg (Table 1)."""
    from gonioflow.replay import SimPlant, replay
    from gonioflow.sim import ComputedTorqueController, NukawaModel

    m = NukawaModel.table1()
    q = np.tile(np.radians([0.0, 0.0, 90.0]), (ticks, 1))
    return replay(np.arange(ticks) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
                  controller=ComputedTorqueController(m))


def trace_csv(result: ReplayResult) -> str:
    """The trace as CSV text, one row per tick, at full precision (17 significant digits).

    Columns as :data:`TRACE_COLUMNS`; ``sat1..3`` are 0 or 1. A real-time replay adds
    :data:`REALTIME_COLUMNS`: ``lateness_s`` (tick start minus its scheduled time), ``late``
    (1: the deadline was missed) and ``safe_action`` (0 the controller's torque, 1 the last
    torque held, 2 the gravity hold).

    Examples
    --------
    >>> r = _example_replay(3)
    >>> len(trace_csv(r).splitlines()), trace_csv(r).splitlines()[1].split(",")[-4:-1]
    (4, ['0', '0', '0'])
    """
    import io

    buf = io.StringIO()
    write_trace_csv(result, buf)
    return buf.getvalue()


#: Rows formatted at a time by :func:`write_trace_csv` (bounds its memory on a long replay).
TRACE_CHUNK_ROWS = 4096


def write_trace_csv(result: ReplayResult, out) -> None:
    """Write the trace CSV (as :func:`trace_csv`) to the text stream ``out``, chunk by chunk.

    The memory it takes is a chunk's (:data:`TRACE_CHUNK_ROWS` rows), whatever the replay's
    length.

    Examples
    --------
    >>> import io
    >>> r = _example_replay(5)
    >>> buf = io.StringIO()
    >>> write_trace_csv(r, buf)
    >>> buf.getvalue() == trace_csv(r), len(buf.getvalue().splitlines())
    (True, 6)
    """
    r = result
    rt = r.realtime
    out.write(",".join(TRACE_COLUMNS + (REALTIME_COLUMNS if rt is not None else [])) + "\n")
    n = len(r.time_s)
    for a in range(0, n, TRACE_CHUNK_ROWS):
        b = min(a + TRACE_CHUNK_ROWS, n)
        floats = np.column_stack([r.time_s[a:b], r.q_ref[a:b], r.q[a:b], r.dq_ref[a:b],
                                  r.dq[a:b], r.tau[a:b]])
        sat = r.saturated[a:b].astype(int)
        lines = []
        if rt is None:
            for row, s, c in zip(floats.tolist(), sat.tolist(), r.compute_s[a:b].tolist(),
                                 strict=True):
                lines.append(",".join([*(f"{v:.17g}" for v in row), *map(str, s),
                                       f"{c:.17g}"]))
        else:
            for row, s, c, lat, late, act in zip(
                    floats.tolist(), sat.tolist(), r.compute_s[a:b].tolist(),
                    rt.lateness_s[a:b].tolist(), rt.late[a:b].tolist(),
                    rt.safe_action[a:b].tolist(), strict=True):
                lines.append(",".join([*(f"{v:.17g}" for v in row), *map(str, s),
                                       f"{c:.17g}", f"{lat:.17g}", str(int(late)),
                                       str(int(act))]))
        out.write("\n".join(lines) + "\n")



# ---------------------------------------------------------------- the verdict, either schema

_STATUS_WORDS = {"safe": "SAFE", "not_safe": "NOT SAFE", "aborted": "ABORTED",
                 "completed": "COMPLETED", "stopped": "STOPPED"}
_STATUS_CSS = {"safe": "safe", "not_safe": "unsafe", "aborted": "aborted",
               "completed": "ok", "stopped": "stop"}
_KIND_WORDS = {"tracking": "tracking error", "rom": "range of motion",
               "saturation": "motor saturation", "deadline": "controller deadline"}


def verdict_of(scores: dict) -> dict:
    """The replay's verdict, from ``scores["verdict"]``, or made from ``stop``/``completed``.

    A ``scores.json`` with a verdict has ``status`` ``safe``, ``not_safe`` or ``aborted``; one
    without (written before verdicts) gets ``stopped`` (the safety supervisor's stop as its one
    violation) or ``completed`` (every tick replayed, no stop: not a judgement of safety).
    Either way the result has ``status``, ``safe``, ``summary``, ``violations``, ``advice``,
    ``diagnosis`` and ``legacy`` (True when made from ``stop``).

    Examples
    --------
    >>> stop = {"reason": "tracking", "joint": "knee", "time_s": 3.5, "value": 12.0,
    ...         "limit": 10.0, "unit": "deg", "message": "knee tracking error 12 deg"}
    >>> v = verdict_of({"completed": False, "stop": stop})
    >>> v["status"], v["safe"], v["violations"][0]["start_s"]
    ('stopped', False, 3.5)
    >>> verdict_of({"verdict": {"status": "safe", "safe": True, "summary": "ok"}})["status"]
    'safe'
    """
    v = scores.get("verdict")
    if isinstance(v, dict) and v.get("status") in ("safe", "not_safe", "aborted"):
        out = {"summary": "", "violations": [], "advice": [], "diagnosis": []} | dict(v)
        out["safe"] = bool(out.get("safe", out["status"] == "safe"))
        return out | {"legacy": False}
    stop = scores.get("stop")
    if stop:
        violation = {"kind": stop.get("reason"), "joint": stop.get("joint"),
                     "start_s": stop.get("time_s"), "end_s": stop.get("time_s"),
                     "worst": stop.get("value"), "limit": stop.get("limit"),
                     "unit": stop.get("unit")}
        return {"status": "stopped", "safe": False, "legacy": True,
                "summary": f"stopped by the safety supervisor: {stop.get('message', '')}",
                "violations": [violation], "advice": [], "diagnosis": []}
    done = bool(scores.get("completed", True))
    return {"status": "completed" if done else "stopped", "safe": False, "legacy": True,
            "summary": ("every tick of the reference was replayed, with no safety stop"
                        if done else "the replay did not reach the end of the reference"),
            "violations": [], "advice": [], "diagnosis": []}


def violation_text(v: dict) -> str:
    """One violation as a line: joint, kind, worst against limit, when.

    Examples
    --------
    >>> violation_text({"kind": "tracking", "joint": "knee", "start_s": 3.0, "end_s": 3.5,
    ...                 "worst": 12.04, "limit": 10.0, "unit": "deg"})
    'knee tracking error: worst 12.04 deg against the limit 10 deg, t = 3.00-3.50 s'
    """
    kind = _KIND_WORDS.get(str(v.get("kind")), str(v.get("kind") or "violation"))
    who = f"{v['joint']} {kind}" if v.get("joint") else kind
    unit = f" {v['unit']}" if v.get("unit") else ""
    text = who
    if v.get("worst") is not None:
        text += f": worst {fmt(v['worst'])}{unit}"
        if v.get("limit") is not None:
            text += f" against the limit {fmt(v['limit'])}{unit}"
    start, end = v.get("start_s"), v.get("end_s")
    if start is not None:
        text += (f", t = {start:.2f} s" if end is None or end == start
                 else f", t = {start:.2f}-{end:.2f} s")
    return text


def verdict_banner(verdict: dict) -> str:
    """The verdict as the page's first element: status and summary, reasons, advice.

    Examples
    --------
    >>> html = verdict_banner(verdict_of({"completed": True, "stop": None}))
    >>> html.startswith('<div class="banner ok" id="verdict"><p>COMPLETED: every tick')
    True
    """
    status = verdict["status"]
    text = f"{_STATUS_WORDS.get(status, status.upper())}: {verdict_summary(verdict)}"
    lost = verdict.get("abort")
    if status == "aborted" and not lost and verdict.get("stop_on_violation"):
        text = f"STOPPED by the safety supervisor (--stop-on-violation): {verdict.get('summary')}"
    if status == "aborted" and isinstance(lost, dict):  # a HIL plant lost mid-run
        text = (f"ABORTED: the plant was lost ({lost.get('reason')}) at t = "
                f"{fmt(lost.get('time_s'))} s (tick {fmt(lost.get('tick'))}): "
                f"{lost.get('message')}. Safe action: {lost.get('safe_action')}. The figures "
                "cover only the part replayed.")
    reasons = [violation_text(v) for v in verdict.get("violations") or []]
    if verdict.get("legacy") and status == "completed":
        reasons.append("this scores.json has no verdict (written before verdicts): the "
                       "tracking, range of motion and saturation figures below are unjudged")
    return banner(_STATUS_CSS.get(status, "note"), text, reasons,
                  advice=[str(a) for a in verdict.get("advice") or []])


def verdict_summary(verdict: dict) -> str:
    """The verdict's summary without the status word it starts with (the banner shows it).

    Examples
    --------
    >>> verdict_summary({"status": "not_safe", "summary": "NOT safe: 2 violation(s)"})
    '2 violation(s)'
    """
    summary = str(verdict.get("summary", ""))
    for word in (_STATUS_WORDS.get(verdict.get("status"), ""), str(verdict.get("status"))):
        if word and summary.lower().startswith(word.lower() + ":"):
            return summary[len(word) + 1:].lstrip()
    return summary


def verdict_word(verdict: dict) -> str:
    """The status as a short word (``SAFE``, ``NOT SAFE``, ...) for an index cell.

    Examples
    --------
    >>> verdict_word({"status": "not_safe"}), verdict_word({"status": "completed"})
    ('NOT SAFE', 'COMPLETED')
    """
    return _STATUS_WORDS.get(verdict["status"], str(verdict["status"]).upper())


def verdict_css(verdict: dict) -> str:
    """The status's style class (``safe``, ``unsafe``, ``aborted``, ``ok``, ``stop``).

    Examples
    --------
    >>> verdict_css({"status": "not_safe"})
    'unsafe'
    """
    return _STATUS_CSS.get(verdict["status"], "note")


# ---------------------------------------------------------------- clinical angles

def clinical_deg(q_rad: np.ndarray, backrest_deg: float) -> np.ndarray:
    """Robot joint angles (rad, ``(n, 3)``) as hip flexion, knee flexion, ankle dorsiflexion (deg).

    The posture mapping of :mod:`gonioflow.trajectories.posture` at the backrest angle.

    Examples
    --------
    >>> clinical_deg(np.radians([[0.0, -90.0, 90.0]]), 90.0).round(9).tolist()
    [[90.0, 90.0, 0.0]]
    """
    from gonioflow.trajectories.posture import robot_to_anatomical_deg

    q = np.degrees(np.asarray(q_rad, dtype=float).reshape(-1, 3))
    return np.stack(robot_to_anatomical_deg(q[:, 0], q[:, 1], q[:, 2],
                                            backrest_deg=float(backrest_deg)), axis=1) + 0.0


def clinical_rom_deg(scores: dict, backrest_deg: float) -> dict[str, tuple[float, float] | None]:
    """Each joint's range of motion (min, max) in clinical degrees, from the scores' robot ones.

    The knee's flexion is minus ``q2``, so its robot maximum is its clinical minimum.

    Examples
    --------
    >>> s = {"joints": {"hip": {"rom_min_deg": -22.0, "rom_max_deg": 122.0},
    ...                 "knee": {"rom_min_deg": -134.0, "rom_max_deg": 1.0},
    ...                 "ankle": {"rom_min_deg": 36.0, "rom_max_deg": 102.0}}}
    >>> clinical_rom_deg(s, 180.0)
    {'hip': (-22.0, 122.0), 'knee': (-1.0, 134.0), 'ankle': (-54.0, 12.0)}
    """
    out: dict[str, tuple[float, float] | None] = {}
    joints = scores.get("joints", {})
    lo_q = [joints.get(j, {}).get("rom_min_deg") for j in JOINTS]
    hi_q = [joints.get(j, {}).get("rom_max_deg") for j in JOINTS]
    for k, j in enumerate(JOINTS):
        if lo_q[k] is None or hi_q[k] is None:
            out[j] = None
            continue
        q = np.zeros((2, 3))
        q[0, k], q[1, k] = math.radians(lo_q[k]), math.radians(hi_q[k])
        a = clinical_deg(q, backrest_deg)[:, k]
        out[j] = (float(min(a)), float(max(a)))
    return out


@dataclass(frozen=True, eq=False)
class Demonstration:
    """The recorded demonstration a reference was built from, on the replay's clock.

    ``time_s`` are replay times (the reference's clock: its approach move first),
    ``angles_deg`` hip flexion, knee flexion and ankle dorsiflexion (clinical degrees, ``(n,
    3)``; NaN for a joint the session did not record, held by the reference), ``source`` the
    Angles CSV's name. Make one with :func:`align_demonstration`.
    """

    time_s: np.ndarray
    angles_deg: np.ndarray
    source: str


def align_demonstration(time_s: Sequence[float] | np.ndarray, angles_deg: np.ndarray,
                        sidecar: dict, *, source: str) -> Demonstration:
    """Put the Angles CSV a reference was built from on the reference's (the replay's) clock.

    The reference starts with an approach move; its follow phase starts at
    ``sidecar["phases_s"]["follow"][0]`` with the demonstration's first sample, played
    ``sidecar["speed"]`` times faster. A demonstration time ``t`` is at the replay time
    ``follow_start + t / speed - demonstration_start_s`` (``demonstration_start_s``, the
    sidecar's, is the first sample's time over the speed).

    Raises
    ------
    ValueError
        A sidecar without ``phases_s.follow`` (not written by ``gonioflow reference``), angles
        that are not ``(n, 3)``.

    Examples
    --------
    >>> side = {"phases_s": {"follow": [0.6, 5.0]}, "speed": 1.0, "demonstration_start_s": 0.0}
    >>> d = align_demonstration([0.0, 0.02], np.zeros((2, 3)), side, source="a.csv")
    >>> d.time_s.tolist()
    [0.6, 0.62]
    """
    t = np.asarray(time_s, dtype=float)
    a = np.asarray(angles_deg, dtype=float)
    if a.ndim != 2 or a.shape != (t.size, 3):
        raise ValueError("the demonstration needs one row of three angles per time")
    try:
        follow0 = float(sidecar["phases_s"]["follow"][0])
    except (KeyError, TypeError, IndexError, ValueError):
        raise ValueError("the reference's sidecar has no phases_s.follow: the demonstration "
                         "cannot be put on the replay's clock") from None
    speed = float(sidecar.get("speed") or 1.0)
    start = sidecar.get("demonstration_start_s")
    start = float(t[0]) / speed if start is None else float(start)
    return Demonstration(follow0 + t / speed - start, a, str(source))


# ---------------------------------------------------------------- plots

def _title(name: str | None, what: str, stop) -> str:
    text = f"{display_name(name)}: {what}" if name else what
    return text if stop is None else f"{text} (stopped: {stop.reason})"


def _shade_violations(ax, violations, joint: str | None) -> None:
    for v in violations or []:
        if v.get("start_s") is None or (joint is not None and v.get("joint") not in (None, joint)):
            continue
        start, end = float(v["start_s"]), float(v.get("end_s") or v["start_s"])
        if end - start < 0.04:
            ax.axvline(start, color="tab:orange", lw=2.0, alpha=0.6, label="violation")
        else:
            ax.axvspan(start, end, color="tab:orange", alpha=0.18, lw=0, label="violation")


def overlay_png(result: ReplayResult, *, backrest_deg: float | None,
                rom_deg: dict[str, tuple[float, float] | None] | None = None,
                demonstration: Demonstration | None = None, name: str | None = None,
                violations: Sequence[dict] = ()) -> bytes:
    """:func:`overlay_figure` as PNG bytes (90 dpi: 1080 x 486 px), drawn on a reused figure.

    Examples
    --------
    >>> r = _example_replay(11)
    >>> overlay_png(r, backrest_deg=180.0, name="/a/long/path/x_ref.csv")[:4]
    b'\\x89PNG'
    """
    return png_bytes(overlay_figure(result, backrest_deg=backrest_deg, rom_deg=rom_deg,
                                    demonstration=demonstration, name=name,
                                    violations=violations, reuse=OVERLAY_PLOT),
                     dpi=90)


def overlay_figure(result: ReplayResult, *, backrest_deg: float | None,
                   rom_deg: dict[str, tuple[float, float] | None] | None = None,
                   demonstration: Demonstration | None = None, name: str | None = None,
                   violations: Sequence[dict] = (), reuse: str | None = None):
    """The report's figure: per joint the angles over its motor's torque, one column per joint.

    Top row: the recorded demonstration (grey), the robot's reference (blue, dashed) and the
    simulated motion (red), in clinical angles (hip flexion, knee flexion, ankle dorsiflexion,
    deg) when ``backrest_deg`` is known, else in robot joint angles; the range of motion beyond
    ``rom_deg`` as red bands. Bottom row: the motor torque (N m) against its saturation
    (orange, dashed). The verdict's violations are shaded in their joint's panels; one legend,
    below the panels. ``reuse``: draw on this process's figure of that name
    (:func:`gonioflow.plotting.panels`), not on a new one to be closed.

    Examples
    --------
    >>> r = _example_replay(11)
    >>> fig = overlay_figure(r, backrest_deg=180.0, name="/a/long/path/x_ref.csv")
    >>> fig.get_suptitle()
    'x_ref.csv: clinical angles and motor torques'
    >>> from gonioflow.plotting import pyplot
    >>> pyplot().close(fig)
    """
    r = result
    t = r.time_s
    clinical = backrest_deg is not None
    if clinical:
        desired, actual = clinical_deg(r.q_ref, backrest_deg), clinical_deg(r.q, backrest_deg)
    else:
        desired, actual = np.degrees(r.q_ref), np.degrees(r.q)
    fig, axes = panels(2, 3, figsize=(12, 5.4), sharex=True, height_ratios=[1.6, 1],
                       reuse=reuse)
    for k, j in enumerate(JOINTS):
        ax = axes[0, k]
        series = [desired[:, k], actual[:, k]]
        if demonstration is not None and np.isfinite(demonstration.angles_deg[:, k]).any():
            ax.plot(demonstration.time_s, demonstration.angles_deg[:, k], color="0.5", lw=4.5,
                    alpha=0.45, label=f"demonstration ({display_name(demonstration.source)})")
            series.append(demonstration.angles_deg[:, k])
        ax.plot(t, desired[:, k], "--", color="tab:blue", lw=1.3, label="robot reference")
        ax.plot(t, actual[:, k], color="tab:red", lw=1.1, label="simulated motion")
        lo = min(float(np.nanmin(s)) for s in series)
        hi = max(float(np.nanmax(s)) for s in series)
        pad = max(3.0, 0.15 * (hi - lo))
        y0, y1 = lo - pad, hi + pad
        rom = (rom_deg or {}).get(j)
        title = CLINICAL_NAMES[j] + " (deg)" if clinical else f"q{k + 1} {j} (robot, deg)"
        if rom is not None and clinical:
            rmin, rmax = rom
            # show a limit when it is near the motion; name it in the title either way
            if rmin > y0 - 0.5 * (hi - lo + pad):
                y0 = min(y0, rmin - pad)
            if rmax < y1 + 0.5 * (hi - lo + pad):
                y1 = max(y1, rmax + pad)
            big = 1e3
            ax.axhspan(rmax, rmax + big, color="tab:red", alpha=0.12, lw=0,
                       label="beyond the range of motion")
            ax.axhspan(rmin - big, rmin, color="tab:red", alpha=0.12, lw=0)
            title += f"\nROM {rmin:.0f}..{rmax:.0f} deg"
        ax.set_ylim(y0, y1)
        axes_title(ax, title, fontsize=10)
        ax.grid(alpha=0.3)
        _shade_violations(ax, [v for v in violations if v.get("kind") in ("rom", "tracking")],
                          j)
        tx = axes[1, k]
        _torque(tx, t, r, k)
        _shade_violations(tx, [v for v in violations if v.get("kind") == "saturation"], j)
        axes_title(tx, f"{j} motor torque (N m)", fontsize=10)
        tx.set_xlabel("time (s)")
        tx.grid(alpha=0.3)
        if r.stop is not None:
            for a in (ax, tx):
                a.axvline(r.stop.time_s, color="k", lw=1.0, ls=":", label="safety stop")
    for a in np.ravel(axes):
        a.tick_params(labelsize=8)
    rows = legend_below(fig, axes)
    margins_in(fig, left=0.55, right=0.15, top=0.85, bottom=0.5 + 0.22 * rows, wspace=0.17,
               hspace=0.3)
    what = ("clinical angles and motor torques" if clinical
            else "robot joint angles (no backrest angle: no clinical angles) and motor torques")
    fig.suptitle(_title(name, what, r.stop), fontsize=11)
    return fig


def thumbnail_png(result: ReplayResult, *, backrest_deg: float | None,
                  demonstration: Demonstration | None = None, joint: str | None = None) -> bytes:
    """A small picture of a replay for an index: one joint's angle, reference and simulated.

    ``joint`` (default: the one the reference moves most) in clinical angles when
    ``backrest_deg`` is known, the demonstration under it; large type for a small image.

    Examples
    --------
    >>> r = _example_replay(11)
    >>> thumbnail_png(r, backrest_deg=180.0)[:4]
    b'\\x89PNG'
    """
    r = result
    clinical = backrest_deg is not None
    desired = clinical_deg(r.q_ref, backrest_deg) if clinical else np.degrees(r.q_ref)
    actual = clinical_deg(r.q, backrest_deg) if clinical else np.degrees(r.q)
    k = JOINTS.index(joint) if joint in JOINTS else int(np.argmax(np.ptp(desired, axis=0)))
    fig, ax = panels(figsize=(4.0, 2.5), reuse=THUMBNAIL_PLOT)
    if demonstration is not None and np.isfinite(demonstration.angles_deg[:, k]).any():
        ax.plot(demonstration.time_s, demonstration.angles_deg[:, k], color="0.5", lw=4.5,
                alpha=0.45)
    ax.plot(r.time_s, desired[:, k], "--", color="tab:blue", lw=1.5)
    ax.plot(r.time_s, actual[:, k], color="tab:red", lw=1.2)
    axes_title(ax, (CLINICAL_NAMES[JOINTS[k]] if clinical else f"q{k + 1} {JOINTS[k]}")
                   + " (deg)", fontsize=12)
    ax.set_xlabel("time (s)", fontsize=11)
    ax.tick_params(labelsize=10)
    ax.grid(alpha=0.3)
    margins_in(fig, left=0.5, right=0.12, top=0.32, bottom=0.5)
    return png_bytes(fig, dpi=80)


def plot_pngs(result: ReplayResult, *, lengths_m=None, name: str | None = None,
              plots: Sequence[str] = DETAIL_PLOTS) -> dict[str, bytes]:
    """PNG bytes per plot in robot joint coordinates, with a safety stop marked.

    ``angles`` (desired against actual per robot joint), ``error``, ``torque`` (with the
    saturation lines) and ``velocity``; with ``lengths_m`` (the plant model's thigh, shank
    and foot lengths, m) also ``leg``, the stick figure of :func:`leg_png`. ``name`` (the
    reference's file; only its name is shown) starts each title. The legend is below the
    panels, never over the data. ``plots`` picks some of :data:`DETAIL_PLOTS`. The plots are
    drawn one after the other on one reused figure (:func:`gonioflow.plotting.panels`: its
    panels and their ticks made once per process), each on panels cleared of the one before.

    Examples
    --------
    >>> r = _example_replay(11)
    >>> pngs = plot_pngs(r)
    >>> sorted(pngs), pngs["angles"][:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    (['angles', 'error', 'torque', 'velocity'], True)
    """
    r = result
    t = r.time_s
    deg = np.degrees
    out = {}
    specs = {
        "angles": ("robot joint angles", "angle (deg)", lambda j, ax: (
            ax.plot(t, deg(r.q_ref[:, j]), "--", color="tab:blue", lw=1.0, label="desired"),
            ax.plot(t, deg(r.q[:, j]), color="tab:red", lw=1.2, label="actual"))),
        "error": ("tracking error, robot joints", "q_ref - q (deg)", lambda j, ax: (
            ax.plot(t, deg(r.q_ref[:, j] - r.q[:, j]), color="tab:purple", lw=1.2,
                    label="error q_ref - q"),)),
        "torque": ("motor torques", "torque (N m)", lambda j, ax: _torque(ax, t, r, j)),
        "velocity": ("robot joint velocities", "velocity (deg/s)", lambda j, ax: (
            ax.plot(t, deg(r.dq_ref[:, j]), "--", color="tab:blue", lw=1.0, label="desired"),
            ax.plot(t, deg(r.dq[:, j]), color="tab:red", lw=1.2, label="actual"))),
    }
    unknown = [p for p in plots if p not in specs]
    if unknown:
        raise ValueError(f"unknown plot(s) {unknown}: one of {', '.join(DETAIL_PLOTS)}")
    for key in plots:
        what, ylabel, draw = specs[key]
        fig, axes = panels(3, 1, figsize=(9, 7), sharex=True, reuse="detail")
        for j, ax in enumerate(axes):
            ax.grid(alpha=0.3)
            draw(j, ax)
            ax.set_ylabel(f"q{j + 1} {JOINTS[j]}\n{ylabel}", fontsize=8)
            if r.stop is not None:
                ax.axvline(r.stop.time_s, color="k", lw=1.0, ls=":", label="safety stop")
        axes[-1].set_xlabel("time (s)")
        rows = legend_below(fig, axes)
        margins_in(fig, left=0.85, right=0.15, top=0.4, bottom=0.5 + 0.22 * rows, hspace=0.1)
        fig.suptitle(_title(name, what, r.stop))
        out[key] = png_bytes(fig, dpi=80)
    if lengths_m is not None:
        out[LEG_PLOT] = leg_png(result, lengths_m, name=name)
    return out


def leg_points(q, lengths_m) -> np.ndarray:
    """Hip, knee, ankle and foot end (m, hip at the origin) for robot joint angles ``q``.

    The Nukawa convention (:mod:`gonioflow.sim.model`): ``q1`` the thigh from the
    horizontal, ``q2`` the shank relative to the thigh, ``q3`` the foot relative to the
    shank, radians, counter-clockwise positive; ``y`` up.

    Parameters
    ----------
    q : array-like (..., 3)
        Joint angles, rad.
    lengths_m : three floats
        Thigh, shank and foot lengths, m.

    Returns
    -------
    ndarray (..., 4, 2)
        ``x, y`` of the hip, knee, ankle and foot end.

    Examples
    --------
    >>> import numpy as np
    >>> leg_points(np.radians([90.0, -90.0, 90.0]), (0.4, 0.4, 0.2)).round(6).tolist()
    [[0.0, 0.0], [0.0, 0.4], [0.4, 0.4], [0.4, 0.6]]
    """
    q = np.asarray(q, dtype=float)
    lengths = np.asarray(lengths_m, dtype=float)
    a = np.cumsum(q, axis=-1)
    seg = np.stack([lengths * np.cos(a), lengths * np.sin(a)], axis=-1)  # (..., 3, 2)
    pts = np.cumsum(seg, axis=-2)
    return np.concatenate([np.zeros(pts.shape[:-2] + (1, 2)), pts], axis=-2)


def leg_png(result: ReplayResult, lengths_m, *, instants: int = 6,
            name: str | None = None) -> bytes:
    """PNG of the leg as a stick figure at a few evenly spaced instants of a replay.

    Thigh, shank and foot drawn from the hip, desired dashed and actual solid, one panel per
    instant (the first and last ticks replayed included), three panels a row, each large
    enough to read on a page's width.

    Parameters
    ----------
    result : ReplayResult
        The replay.
    lengths_m : three floats
        The plant model's thigh, shank and foot lengths, m (``NukawaModel.lengths_m``).
    instants : int
        How many instants (at most the ticks replayed).
    name : str, optional
        The reference's file (its name starts the title).

    Examples
    --------
    >>> r = _example_replay(11)
    >>> from gonioflow.sim import NukawaModel
    >>> leg_png(r, NukawaModel.table1().lengths_m)[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
    """
    r = result
    n = len(r.time_s)
    if n == 0:
        raise ValueError("no ticks replayed: nothing to draw")
    count = max(1, min(int(instants), n))
    ticks = np.unique(np.round(np.linspace(0, n - 1, count)).astype(int))
    desired, actual = leg_points(r.q_ref[ticks], lengths_m), leg_points(r.q[ticks], lengths_m)
    both = np.concatenate([desired, actual]).reshape(-1, 2)
    pad = 0.05 * float(np.sum(lengths_m))
    lo, hi = both.min(axis=0) - pad, both.max(axis=0) + pad
    cols = min(3, len(ticks))
    rows = -(-len(ticks) // cols)
    # each panel as tall as the leg's extent at equal scales needs (a heel slide's flat leg
    # gets flat panels, not bands of white), within 1.3 to 3.4 in
    left, right, top, wspace, gap = 0.6, 0.15, 0.75, 0.3, 0.8  # gap: between rows, in
    bottom = 0.5 + 0.22  # the legend's one row (desired, actual, hip)
    width = 3.6 * cols
    panel_w = (width - left - right) / (cols + (cols - 1) * wspace)
    extent_x, extent_y = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    aspect = extent_y / extent_x if extent_x > 0 and math.isfinite(extent_y) else 1.0
    panel_h = round(min(max(panel_w * aspect, 1.3), 3.4), 1)
    height = top + bottom + panel_h * rows + gap * (rows - 1)
    hspace = gap / panel_h
    fig, axes = panels(rows, cols, figsize=(width, height), squeeze=False, reuse=LEG_PLOT)
    for ax in axes.ravel()[len(ticks):]:
        ax.set_visible(False)
    for ax, k, d, a in zip(axes.ravel(), ticks, desired, actual, strict=False):
        ax.plot(d[:, 0], d[:, 1], "--o", color="tab:blue", lw=1.6, ms=4, label="desired")
        ax.plot(a[:, 0], a[:, 1], "-o", color="tab:red", lw=2.2, ms=4, label="actual")
        ax.plot([0], [0], "ks", ms=6, label="hip")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        axes_title(ax, f"t = {r.time_s[k]:.2f} s", fontsize=11)
        ax.set_xlabel("x (m)", fontsize=10)
        ax.set_ylabel("y (m)", fontsize=10)
        ax.tick_params(labelsize=9)
        ax.grid(alpha=0.3)
    legend_below(fig, axes[:1, :1])
    margins_in(fig, left=left, right=right, top=top, bottom=bottom, wspace=wspace,
               hspace=hspace)
    fig.suptitle(_title(name, "leg, thigh-shank-foot (hip at the origin)", r.stop))
    return png_bytes(fig, dpi=90)


def _torque(ax, t, r, j):
    ax.step(t, r.tau[:, j], where="post", color="tab:green", lw=1.2, label="torque")
    lim = float(r.torque_limits_nm[j])
    if math.isfinite(lim):
        for v in (lim, -lim):
            ax.axhline(v, color="tab:orange", lw=1.0, ls="--",
                       label="saturation" if v > 0 else None)


# ---------------------------------------------------------------- repetitions

def replay_repetitions(result: ReplayResult, *, backrest_deg: float | None,
                       demonstration: Demonstration | None = None,
                       follow_s: Sequence[float] | None = None) -> dict:
    """The exercise's repetitions, with the robot's tracking error over each (``scores.json``).

    Found by :func:`gonioflow.filters.repetitions.find_repetitions` in the demonstration (on
    the replay's clock) when there is one, else in the reference's clinical angles over its
    follow phase (``follow_s``, the sidecar's ``phases_s.follow``: the approach and return
    moves are not repetitions). The tracking error of each repetition is in clinical signs
    (desired minus actual: hip ``q1``, knee minus ``q2``, ankle ``q3``), deg.

    Returns
    -------
    dict
        ``source`` (``demonstration``, ``reference`` or None when there are no clinical
        angles), ``file`` (the demonstration's), ``clock`` (``replay``: times are replay
        times), ``rows`` (:func:`gonioflow.filters.repetitions.repetition_rows`) and ``note``.

    Examples
    --------
    >>> r = _example_replay(11)
    >>> reps = replay_repetitions(r, backrest_deg=180.0)
    >>> reps["source"], reps["rows"]
    ('reference', [])
    """
    from gonioflow.filters.repetitions import (
        find_repetitions,
        repetition_rows,
        repetition_tracking,
    )

    if backrest_deg is None:
        return {"source": None, "file": None, "clock": "replay", "rows": [],
                "note": "no backrest angle in the reference's sidecar: no clinical angles, "
                        "no repetitions"}
    names = [REPETITION_JOINTS[j] for j in JOINTS]
    t = result.time_s
    desired, actual = clinical_deg(result.q_ref, backrest_deg), clinical_deg(result.q,
                                                                              backrest_deg)
    if demonstration is not None:
        source, file = "demonstration", display_name(demonstration.source)
        tt, angles = demonstration.time_s, demonstration.angles_deg
        note = f"found in the demonstration ({file})"
    else:
        source, file = "reference", None
        inside = np.ones(t.size, dtype=bool)
        if follow_s is not None:
            inside = (t >= float(follow_s[0]) - 1e-9) & (t <= float(follow_s[1]) + 1e-9)
        tt, angles = t[inside], desired[inside]
        note = "found in the robot's reference (no demonstration file)"
    if tt.size < 3:
        return {"source": source, "file": file, "clock": "replay", "rows": [],
                "note": note + "; too few samples"}
    reps = find_repetitions(tt, {n: angles[:, k] for k, n in enumerate(names)
                                 if np.isfinite(angles[:, k]).all()})  # (a held joint: NaN)
    errors = {n: desired[:, k] - actual[:, k] for k, n in enumerate(names)}
    reps = repetition_tracking(reps, t, errors)
    return {"source": source, "file": file, "clock": "replay", "rows": repetition_rows(reps),
            "note": note}


def repetition_table(reps: dict) -> str:
    """The repetitions as an HTML table: span, then per joint range, peak speed, tracking.

    Examples
    --------
    >>> row = {"repetition": 1, "start_s": 1.0, "end_s": 2.5, "duration_s": 1.5,
    ...        "dominant_joint": "knee_flexion", "knee_flexion_range_deg": 40.0}
    >>> ">40</td>" in repetition_table({"rows": [row], "note": "x"})
    True
    """
    rows = reps.get("rows") or []
    if not rows:
        return f"<p>No repetitions found ({reps.get('note', '')}).</p>"
    header = ["Repetition", "Start (s)", "End (s)", "Duration (s)"]
    keys = ["repetition", "start_s", "end_s", "duration_s"]
    groups: list[tuple[str, int]] = [("", len(header))]
    for j in JOINTS:
        n = REPETITION_JOINTS[j]
        for suffix, what in (("range_deg", "range (deg)"),
                             ("peak_velocity_dps", "peak speed (deg/s)"),
                             ("rms_error_deg", "RMS error (deg)"),
                             ("max_abs_error_deg", "max error (deg)")):
            header.append(what)
            keys.append(f"{n}_{suffix}")
        groups.append((CLINICAL_NAMES[j].capitalize(), 4))
    body = [[row.get(k) for k in keys] for row in rows]
    return table(header, body, caption=f"Repetitions {reps.get('note', '')}; times on the "
                 "replay's clock (after the approach move); errors: the tracking error, desired "
                 "minus simulated.", css="cards", labels=True, groups=groups)


# ---------------------------------------------------------------- the page

_SCORE_ROWS = [
    ("ise_deg2_s", "ISE (deg² s)"), ("normalized_ise_deg2", "Normalized ISE (deg²)"),
    ("iae_deg_s", "IAE (deg s)"), ("rms_error_deg", "RMS tracking error (deg)"),
    ("max_abs_error_deg", "Max |tracking error| (deg)"), ("lag_s", "Lag (s)"),
    ("torque_max_nm", "Torque max (N m)"), ("torque_min_nm", "Torque min (N m)"),
    ("torque_limit_nm", "Saturation torque (N m)"),
    ("torque_max_pct_of_limit", "Torque max (% of saturation)"),
    ("torque_min_pct_of_limit", "Torque min (% of saturation)"),
    ("saturated_ticks", "Saturated ticks"),
    ("angle_min_deg", "Angle min, robot q (deg)"), ("angle_max_deg", "Angle max, robot q (deg)"),
    ("rom_min_deg", "ROM min, robot q (deg)"), ("rom_max_deg", "ROM max, robot q (deg)"),
    ("rom_headroom_min_deg", "Headroom to ROM min (deg)"),
    ("rom_headroom_max_deg", "Headroom to ROM max (deg)"),
]
_TIMING_ROWS = [("mean_s", "mean"), ("sd_s", "SD"), ("p50_s", "p50"), ("p99_s", "p99"),
                ("max_s", "max")]


def _timing_rows(ct: dict) -> list[list[object]]:
    rows: list[list[object]] = [[f"Controller time per tick, {what} (µs)", ct[key] * 1e6]
                                for key, what in _TIMING_ROWS if ct.get(key) is not None]
    if ct.get("deadline_s") is not None:
        rows.append(["Deadline (ms)", ct["deadline_s"] * 1e3])
    for key in ("ticks", "deadline_misses"):
        if key in ct:
            rows.append([label(key), ct[key]])
    return rows


#: A replay's provenance: its ``input`` is the Angles CSV the reference was built from.
_PROVENANCE_LABELS = {"input": "Angles CSV"}


def _labelled(value: object) -> list[list[object]]:
    return [[label(k, _PROVENANCE_LABELS), v] for k, v in flatten(value)]


def report_html(scores: dict, pngs: dict[str, bytes], *, title: str = "gonioflow replay",
                inputs: dict | None = None, overlay_caption: str | None = None,
                links: dict[str, str] | None = None) -> str:
    """A self-contained HTML report, top to bottom as a physiotherapist reads it.

    The verdict banner (first in the page: status, reasons, advice); the figure
    ``pngs["overlay"]`` (:func:`overlay_png`); the repetitions (``scores["repetitions"]``,
    :func:`replay_repetitions`); the leg drawing; then folded: the scores per joint, the
    controller's timing (µs), real time, every setting and the provenance (``inputs``, with
    human labels and units) and the other plots (robot joint coordinates).

    Parameters
    ----------
    scores : dict
        As from :func:`gonioflow.replay.scores.scores` (plus ``repetitions``, ``verdict``).
    pngs : dict of str to bytes
        Plots by name, embedded as ``data:image/png;base64`` images.
    title : str
        The page's title.
    inputs : dict, optional
        Provenance and settings, one folded table per top-level key.
    overlay_caption : str, optional
        The overlay figure's caption (what it shows, what is missing).
    links : dict of str to str, optional
        Files to link under the title, by what they are (``demonstration``, ``reference``...).

    Examples
    --------
    >>> s = {"completed": True, "stop": None, "ticks": 2, "duration_s": 0.02, "ts_s": 0.02,
    ...      "joints": {j: {"lag_s": None} for j in ("hip", "knee", "ankle")},
    ...      "controller_time": {"mean_s": 1e-5}}
    >>> page = report_html(s, {"angles": b"\\x89PNG"}, inputs={"reference": {"file": "r.csv"}})
    >>> "data:image/png;base64,iVBORw==" in page, "<td>r.csv</td>" in page
    (True, True)
    >>> page.index('id="verdict"') < page.index("<h1>")
    True
    """
    from gonioflow.pages import escape, link

    verdict = verdict_of(scores)
    parts: list[str] = []
    if links:
        parts.append('<p class="files">Files: ' + " · ".join(
            f"{escape(what)} {link(href, display_name(href))}" for what, href in links.items())
            + "</p>")
    if verdict.get("diagnosis"):
        parts.append(details("Diagnosis", [
            "<ul>" + "".join(f"<li>{_diagnosis_text(d)}</li>" for d in verdict["diagnosis"])
            + "</ul>"]))
    if OVERLAY_PLOT in pngs:
        parts.append(figure(OVERLAY_PLOT, pngs[OVERLAY_PLOT], caption=overlay_caption or (
            "The exercise per joint: demonstration, robot reference and simulated motion, "
            "the range of motion as bands; below, the motor torques against saturation.")))
    if "repetitions" in scores:
        parts += [heading("Repetitions"), repetition_table(scores["repetitions"])]
    if LEG_PLOT in pngs:
        parts += [heading("The leg"), figure(LEG_PLOT, pngs[LEG_PLOT], caption=(
            "Thigh, shank and foot at six instants: desired (dashed) and simulated (solid)."))]
    joints = scores["joints"]
    score_rows = [[lab] + [joints[j].get(key) for j in JOINTS] for key, lab in _SCORE_ROWS
                  if any(key in joints[j] for j in JOINTS)]
    folded = [details("Scores per joint", [table(["", *JOINTS], score_rows)]),
              details("Controller timing", [table(["", "value"],
                                                  _timing_rows(scores.get("controller_time",
                                                                          {})))])]
    rt = scores.get("realtime")
    if rt:
        rows = [[label(k), v] for k, v in rt.items() if k not in ("lateness_s", "misses")]
        rows += [[f"Lateness, {k} (s)", v] for k, v in rt.get("lateness_s", {}).items()]
        inner = [table(["", "value"], rows)]
        if rt.get("misses"):
            keys = list(rt["misses"][0])
            inner += [heading("Deadline misses", 3),
                      table([label(k) for k in keys], [[m[k] for k in keys] for m in rt["misses"]])]
        folded.append(details("Real time (paced at Ts)", inner))
    for name, value in (inputs or {}).items():
        folded.append(details(f"{label(str(name))}: settings and provenance"
                              if name == "reference" else f"{label(str(name))} settings",
                              [table(["", "value"], _labelled(value))]))
    others = [figure(n, png, caption=_PLOT_CAPTIONS.get(n, n)) for n, png in pngs.items()
              if n not in (OVERLAY_PLOT, LEG_PLOT, THUMBNAIL_PLOT)]
    if others:
        folded.append(details("Plots in robot joint coordinates", others))
    ticks = (f"<p>{fmt(scores.get('ticks'))} ticks at Ts = {fmt(scores.get('ts_s'))} s "
             f"({fmt(scores.get('duration_s'))} s replayed).</p>")
    parts += [heading("Details"), ticks, *folded]
    return page(title, parts, lead=[verdict_banner(verdict)])


_PLOT_CAPTIONS = {
    "angles": "Robot joint angles q1-q3 (deg): desired against actual.",
    "error": "Tracking error q_ref - q per robot joint (deg).",
    "torque": "Motor torques (N m) against saturation.",
    "velocity": "Robot joint velocities (deg/s): desired against actual.",
}


#: Labels of the verdict's diagnosis keys (``scores.json`` ``verdict.diagnosis``) that their
#: words would not make clear.
DIAGNOSIS_LABELS = {
    "count": "Violations", "first_s": "First starts at (s)", "last_s": "Last ends at (s)",
    "total_s": "Time in violation (s)", "delay_s": "Delay fitted (s)",
    "explained": "Share of the error the delay explains",
    "response_s": "Closed-loop response time (s)",
    "reference_speed_max_deg_s": "Reference speed max (deg/s)",
    "expected_friction_lag_s": "Lag from the viscous friction alone (s)",
    "saturated_s_max": "Longest saturation (s)", "allowed_s": "Saturation allowed (s)",
    "excess_pct": "Excess (% of the limit)", "rom_deg": "Range of motion, robot q (deg)",
    "reference_beyond": "The reference itself goes past it",
    "worst_deg": "Worst angle, robot q (deg)", "margin_deg": "Margin allowed (deg)",
}


def _diagnosis_text(item: object) -> str:
    """One diagnosis as ``Label: value; ...`` (escaped), its keys as in :data:`DIAGNOSIS_LABELS`.

    Examples
    --------
    >>> _diagnosis_text({"kind": "lag", "reference_speed_max_deg_s": 82.4, "delay_s": 0.12})
    'Kind: lag; Reference speed max (deg/s): 82.4; Delay fitted (s): 0.12'
    """
    from gonioflow.pages import escape

    if isinstance(item, dict):
        return escape("; ".join(f"{label(k, DIAGNOSIS_LABELS)}: {fmt(v)}"
                                for k, v in flatten(item)))
    return escape(item)


def report_files(result: ReplayResult, scores: dict, *, lengths_m=None,
                 title: str = "gonioflow replay", demonstration: Demonstration | None = None,
                 demonstration_note: str | None = None, sidecar: dict | None = None,
                 links: dict[str, str] | None = None,
                 trace: bool = True) -> dict[str, str | bytes]:
    """A replay's output files by name: trace, ``scores.json`` (with the repetitions), plots, report.

    ``trace=False`` leaves ``trace.csv`` out: a long replay's trace is streamed to its file by
    :func:`write_trace_csv` instead of being built as one string.

    Parameters
    ----------
    result : ReplayResult
        The replay.
    scores : dict
        Its scores with ``inputs`` (:func:`gonioflow.pipeline.replay_stage`'s document).
    lengths_m : three floats, optional
        The plant model's link lengths, for the leg drawing.
    title : str
        The report's title.
    demonstration : Demonstration, optional
        The recorded demonstration on the replay's clock (:func:`align_demonstration`).
    demonstration_note : str, optional
        Why there is none (shown in the overlay's caption).
    sidecar : dict, optional
        The reference's sidecar (its follow phase bounds the repetitions without a
        demonstration).
    links : dict of str to str, optional
        The input files (``demonstration``, ``reference``, ``reference sidecar``) by their
        names relative to the replay's folder; the report links them, and its own
        ``trace.csv`` and ``scores.json``.
    trace : bool
        Include ``trace.csv`` (False: the caller streams it with :func:`write_trace_csv`).

    Examples
    --------
    >>> from gonioflow.replay import scores
    >>> r = _example_replay(11)
    >>> files = report_files(r, scores(r) | {"inputs": {"reference": {"file": "hold.csv"}}})
    >>> list(files)
    ['trace.csv', 'scores.json', 'overlay.png', 'angles.png', 'error.png', 'torque.png', 'velocity.png', 'thumbnail.png', 'report.html']
    """  # noqa: E501
    inputs = scores.get("inputs") or {}
    ref_info = inputs.get("reference") or {}
    name = ref_info.get("file")
    backrest = ref_info.get("backrest_deg")
    backrest = float(backrest) if isinstance(backrest, int | float) else None
    phases = (sidecar or {}).get("phases_s")
    follow = phases.get("follow") if isinstance(phases, dict) else None
    verdict = verdict_of(scores)
    doc = scores | {"repetitions": replay_repetitions(result, backrest_deg=backrest,
                                                      demonstration=demonstration,
                                                      follow_s=follow)}
    rom = clinical_rom_deg(doc, backrest) if backrest is not None else None
    pngs = {OVERLAY_PLOT: overlay_png(result, backrest_deg=backrest, rom_deg=rom,
                                      demonstration=demonstration, name=name,
                                      violations=verdict.get("violations") or [])}
    pngs |= plot_pngs(result, lengths_m=lengths_m, name=name)
    dominant = next((row["dominant_joint"] for row in doc["repetitions"]["rows"]), None)
    joint = next((j for j, n in REPETITION_JOINTS.items() if n == dominant), None)
    pngs[THUMBNAIL_PLOT] = thumbnail_png(result, backrest_deg=backrest,
                                         demonstration=demonstration, joint=joint)
    caption = ("Per joint, in clinical angles: the recorded demonstration "
               f"({display_name(demonstration.source)}, put on the replay's clock after the "
               "approach move), the robot reference and the simulated motion"
               if demonstration is not None else
               "Per joint: the robot reference and the simulated motion only, no recorded "
               f"demonstration ({demonstration_note or 'none given'})")
    if backrest is None:
        caption += "; robot joint angles (the reference gives no backrest angle)"
    caption += ("; beyond the range of motion in red, violations in orange. Below: each "
                "motor's torque against its saturation (dashed).")
    files: dict[str, str | bytes] = {"trace.csv": trace_csv(result)} if trace else {}
    files["scores.json"] = _json(doc)
    files |= {f"{n}.png": png for n, png in pngs.items()}
    files["report.html"] = report_html(doc, pngs, title=title, inputs=inputs,
                                       overlay_caption=caption,
                                       links=(links or {}) | {"trace": "trace.csv",
                                                              "scores": "scores.json"})
    return files


def _json(doc: dict) -> str:
    from gonioflow.jsonio import dumps

    return dumps(doc, indent=2) + "\n"
