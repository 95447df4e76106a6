"""The demo's index page: one row per exercise, its thumbnail, verdicts, key scores and links.

Built from plain data (what each stage did, the replays' ``scores.json`` documents, the files'
relative names); ``gonioflow demo`` reads and writes the files. The page is
:func:`gonioflow.pages.page`'s: readable at 1280 px and on a phone (one card per exercise) with
no horizontal scrolling, printable on A4.

Examples
--------
>>> ex = IndexExercise("06_heel_slide", {"angles": ("written", "a.csv")},
...                    {"angle plot": "06_heel_slide_angles.png"},
...                    [IndexReplay("replay", "06_heel_slide_replay/report.html",
...                                 {"completed": True, "stop": None, "joints": {}})])
>>> html = demo_index_html([ex])
>>> html.index('id="verdict"') < html.index("<h1>"), 'href="06_heel_slide_angles.png"' in html
(True, True)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from gonioflow.joints import JOINTS
from gonioflow.pages import banner, escape, fmt, link, page, raw, table

__all__ = ["IndexExercise", "IndexReplay", "demo_index_html", "key_scores"]

#: The stages of an exercise, in the order the index names them.
STAGES = ("angles", "reference", "five-bar", "replay")


@dataclass(frozen=True)
class IndexReplay:
    """One replay of an exercise: its label, its report's and thumbnail's relative names, scores."""

    label: str
    report: str
    scores: dict
    thumbnail: str | None = None


@dataclass(frozen=True)
class IndexExercise:
    """One exercise of the demo.

    ``stages`` maps a stage (:data:`STAGES`) to ``(status, detail)``; ``files`` a link's
    label to a relative file name (the angle plot first: it is the thumbnail of an exercise
    with no replay); ``replays`` its replays.
    """

    name: str
    stages: dict[str, tuple[str, str]]
    files: dict[str, str] = field(default_factory=dict)
    replays: Sequence[IndexReplay] = ()


def key_scores(scores: dict) -> list[str]:
    """A replay's key figures as short lines: tracking, torque, saturation, repetitions.

    Examples
    --------
    >>> s = {"joints": {j: {"max_abs_error_deg": 0.5, "torque_max_pct_of_limit": 40.0,
    ...                     "torque_min_pct_of_limit": -10.0} for j in ("hip", "knee", "ankle")},
    ...      "saturated_ticks_any_motor": 0, "repetitions": {"rows": [{}, {}]}}
    >>> key_scores(s)
    ['max |tracking error| (deg): hip 0.5, knee 0.5, ankle 0.5', 'peak torque 40 % of saturation (hip)', 'saturated ticks: 0', '2 repetitions']
    """  # noqa: E501
    joints = scores.get("joints") or {}
    out = []
    errs = [(j, joints[j].get("max_abs_error_deg")) for j in JOINTS if j in joints]
    if errs:
        out.append("max |tracking error| (deg): "
                   + ", ".join(f"{j} {fmt(round(e, 2)) if e is not None else '-'}"
                               for j, e in errs))
    pct = [(abs(v), j) for j in JOINTS if j in joints
           for v in (joints[j].get("torque_max_pct_of_limit"),
                     joints[j].get("torque_min_pct_of_limit")) if v is not None]
    if pct:
        worst, j = max(pct, key=lambda p: p[0])
        out.append(f"peak torque {worst:.0f} % of saturation ({j})")
    if scores.get("saturated_ticks_any_motor") is not None:
        out.append(f"saturated ticks: {scores['saturated_ticks_any_motor']}")
    reps = (scores.get("repetitions") or {}).get("rows")
    if reps is not None:
        out.append(f"{len(reps)} repetition{'s' if len(reps) != 1 else ''}")
    return out


def _list(items: Sequence[str]) -> str:
    return '<ul class="links">' + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _thumb(ex: IndexExercise) -> str:
    src = next((r.thumbnail for r in ex.replays if r.thumbnail), None)
    href = ex.replays[0].report if ex.replays else None
    if src is None and ex.files:
        src = next(iter(ex.files.values()))
        href = src
    if src is None:
        return "-"
    img = f'<img src="{escape(src)}" alt="{escape(ex.name)}">'
    return f'<div class="thumb"><a href="{escape(href or src)}">{img}</a></div>'


def _verdicts(ex: IndexExercise) -> str:
    from gonioflow.replay.report import verdict_css, verdict_of, verdict_summary, verdict_word

    items = []
    for r in ex.replays:
        v = verdict_of(r.scores)
        items.append(f'{escape(r.label)}: <span class="status {verdict_css(v)}">'
                     f"{escape(verdict_word(v))}</span> {escape(verdict_summary(v))}")
    for stage in STAGES:
        status, detail = ex.stages.get(stage, ("not run", ""))
        if status == "refused":
            items.append(f'{escape(stage)}: <span class="status note">REFUSED</span> '
                         f"{escape(detail)}")
    return _list(items) if items else "-"


def _scores(ex: IndexExercise) -> str:
    if not ex.replays:
        return "no replay"
    parts = []
    for r in ex.replays:
        lines = key_scores(r.scores)
        head = f"<strong>{escape(r.label)}</strong>" if len(ex.replays) > 1 else ""
        parts.append(head + _list([escape(x) for x in lines]))
    return "".join(parts)


def _links(ex: IndexExercise) -> str:
    items = [link(r.report, f"{r.label} report") for r in ex.replays]
    items += [link(href, what) for what, href in ex.files.items()]
    return _list(items) if items else "-"


def demo_index_html(exercises: Sequence[IndexExercise], *, table6_html: str = "",
                    intro: str | None = None, title: str = "gonioflow demo") -> str:
    """The demo's ``index.html``: a summary banner, then one row (a card on a phone) per exercise.

    Each row: the exercise and what its stages did, a thumbnail (its first replay's overlay
    figure, else its angle plot) linking to the report, the verdict of each replay (and any
    refusal), key scores, and links to the angle plot, the reference and the reports.
    ``table6_html`` (:func:`gonioflow.replay.table6.table6_html`, with its heading) goes
    below.

    Examples
    --------
    >>> ex = IndexExercise("04_x", {"reference": ("refused", "ankle beyond 12 deg")})
    >>> html = demo_index_html([ex])
    >>> "REFUSED" in html and "ankle beyond 12 deg" in html
    True
    """
    from gonioflow.replay.report import verdict_of

    verdicts = [verdict_of(r.scores) for ex in exercises for r in ex.replays]
    replayed = sum(1 for ex in exercises if ex.replays)
    refused = [ex.name for ex in exercises if any(s == "refused" for s, _ in ex.stages.values())
               and not ex.replays]
    bad = [v for v in verdicts if v["status"] in ("not_safe", "stopped", "aborted")]
    safe = [v for v in verdicts if v["status"] == "safe"]
    kind = "unsafe" if bad else "safe" if verdicts and len(safe) == len(verdicts) else "ok" \
        if verdicts else "note"
    text = (f"{len(exercises)} exercises: {replayed} replayed ({len(verdicts)} replays: "
            f"{len(safe)} safe, {len(bad)} not safe or stopped"
            + (f", {len(verdicts) - len(safe) - len(bad)} completed without a verdict"
               if len(verdicts) - len(safe) - len(bad) else "") + ")"
            + (f"; {len(refused)} refused before a replay" if refused else ""))
    reasons = [f"{ex.name}: the {s} was refused ({d.split('; ')[0]})" for ex in exercises
               if not ex.replays for s, (st, d) in ex.stages.items() if st == "refused"][:6]
    rows = []
    for ex in exercises:
        stages = "; ".join(f"{s} {ex.stages[s][0].replace('_', ' ')}" for s in STAGES
                           if s in ex.stages)  # "replay not safe", not the key "not_safe"
        rows.append([raw(f"<strong>{escape(ex.name)}</strong><br>"
                         f'<span class="paper">{escape(stages)}</span>'),
                     raw(_thumb(ex)), raw(_verdicts(ex)), raw(_scores(ex)), raw(_links(ex))])
    body = [f"<p>{escape(intro)}</p>" if intro else "",
            table(["Exercise", "Replay", "Verdict", "Key scores", "Files"], rows, css="cards index",
                  labels=True)]
    if table6_html:
        body.append(table6_html)
    return page(title, body, lead=[banner(kind, text, reasons)])
