"""What a replay leaves behind, as bytes and text: trace CSV, plots (PNG) and a report (HTML).

Nothing here writes a file: the command line (``gonioflow replay``) writes them atomically.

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

import base64
import html
import io
import math

import numpy as np

from gonioflow.replay.loop import ReplayResult
from gonioflow.replay.supervisor import JOINTS

TRACE_COLUMNS = (
    ["time_s"] + [f"q{k}_d_rad" for k in (1, 2, 3)] + [f"q{k}_rad" for k in (1, 2, 3)]
    + [f"dq{k}_d_rad_s" for k in (1, 2, 3)] + [f"dq{k}_rad_s" for k in (1, 2, 3)]
    + [f"tau{k}_nm" for k in (1, 2, 3)] + [f"sat{k}" for k in (1, 2, 3)]
    + ["controller_time_s"]
)
REALTIME_COLUMNS = ["lateness_s", "late", "safe_action"]  # appended for a real-time replay
PLOTS = ("angles", "error", "torque", "velocity")


def trace_csv(result: ReplayResult) -> str:
    """The trace as CSV text, one row per tick, at full precision (17 significant digits).

    Columns as :data:`TRACE_COLUMNS`; ``sat1..3`` are 0 or 1. A real-time replay adds
    :data:`REALTIME_COLUMNS`: ``lateness_s`` (tick start minus its scheduled time), ``late``
    (1: the deadline was missed) and ``safe_action`` (0 the controller's torque, 1 the last
    torque held, 2 the gravity hold).

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> from gonioflow.replay import SimPlant, replay
    >>> m = NukawaModel.table1()
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (3, 1))
    >>> r = replay(np.arange(3) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
    ...            controller=ComputedTorqueController(m))
    >>> len(trace_csv(r).splitlines()), trace_csv(r).splitlines()[1].split(",")[-4:-1]
    (4, ['0', '0', '0'])
    """
    r = result
    floats = np.column_stack([r.time_s, r.q_d, r.q, r.dq_d, r.dq, r.tau])
    sat = r.saturated.astype(int)
    if r.realtime is not None:
        return _trace_csv_realtime(r, floats, sat)
    lines = [",".join(TRACE_COLUMNS)]
    for row, s, c in zip(floats.tolist(), sat.tolist(), r.compute_s.tolist(), strict=True):
        lines.append(",".join([*(f"{v:.17g}" for v in row), *map(str, s), f"{c:.17g}"]))
    return "\n".join(lines) + "\n"


def _trace_csv_realtime(r: ReplayResult, floats: np.ndarray, sat: np.ndarray) -> str:
    rt = r.realtime
    lines = [",".join(TRACE_COLUMNS + REALTIME_COLUMNS)]
    for row, s, c, lat, late, act in zip(floats.tolist(), sat.tolist(), r.compute_s.tolist(),
                                         rt.lateness_s.tolist(), rt.late.tolist(),
                                         rt.safe_action.tolist(), strict=True):
        lines.append(",".join([*(f"{v:.17g}" for v in row), *map(str, s), f"{c:.17g}",
                               f"{lat:.17g}", str(int(late)), str(int(act))]))
    return "\n".join(lines) + "\n"


def plot_pngs(result: ReplayResult) -> dict[str, bytes]:
    """PNG bytes per plot, with a safety stop marked.

    ``angles`` (desired against actual per joint), ``error``, ``torque`` (with the
    saturation lines) and ``velocity``.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> from gonioflow.replay import SimPlant, replay
    >>> m = NukawaModel.table1()
    >>> q = np.tile(np.radians([0.0, 0.0, 90.0]), (11, 1))
    >>> r = replay(np.arange(11) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
    ...            controller=ComputedTorqueController(m))
    >>> pngs = plot_pngs(r)
    >>> sorted(pngs), pngs["angles"][:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    (['angles', 'error', 'torque', 'velocity'], True)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result
    t = r.time_s
    deg = np.degrees
    out = {}
    specs = {
        "angles": ("angle (deg)", lambda j, ax: (
            ax.plot(t, deg(r.q_d[:, j]), "--", color="tab:blue", lw=1.0, label="desired"),
            ax.plot(t, deg(r.q[:, j]), color="tab:red", lw=1.2, label="actual"))),
        "error": ("error q_d - q (deg)", lambda j, ax: (
            ax.plot(t, deg(r.q_d[:, j] - r.q[:, j]), color="tab:purple", lw=1.2,
                    label="error"),)),
        "torque": ("torque (N m)", lambda j, ax: _torque(ax, t, r, j)),
        "velocity": ("velocity (deg/s)", lambda j, ax: (
            ax.plot(t, deg(r.dq_d[:, j]), "--", color="tab:blue", lw=1.0, label="desired"),
            ax.plot(t, deg(r.dq[:, j]), color="tab:red", lw=1.2, label="actual"))),
    }
    for name, (ylabel, draw) in specs.items():
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j, ax in enumerate(axes):
            draw(j, ax)
            ax.set_ylabel(f"q{j + 1} {JOINTS[j]}\n{ylabel}", fontsize=8)
            ax.grid(alpha=0.3)
            if r.stop is not None:
                ax.axvline(r.stop.time_s, color="k", lw=1.0, ls=":", label="safety stop")
            ax.legend(fontsize=7, loc="best")
        axes[-1].set_xlabel("time (s)")
        title = name if r.stop is None else f"{name} (stopped: {r.stop.reason})"
        fig.suptitle(title)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        plt.close(fig)
        out[name] = buf.getvalue()
    return out


def _torque(ax, t, r, j):
    ax.step(t, r.tau[:, j], where="post", color="tab:green", lw=1.2, label="torque")
    lim = float(r.torque_limits_nm[j])
    if math.isfinite(lim):
        for v in (lim, -lim):
            ax.axhline(v, color="tab:orange", lw=1.0, ls="--",
                       label="saturation" if v > 0 else None)


_SCORE_ROWS = [
    ("ise_deg2_s", "ISE (deg^2 s)"), ("normalized_ise_deg2", "normalized ISE (deg^2)"),
    ("iae_deg_s", "IAE (deg s)"), ("rms_error_deg", "RMS error (deg)"),
    ("max_abs_error_deg", "max |error| (deg)"), ("lag_s", "lag (s)"),
    ("torque_max_nm", "torque max (N m)"), ("torque_min_nm", "torque min (N m)"),
    ("torque_limit_nm", "saturation (N m)"),
    ("torque_max_pct_of_limit", "torque max (% of limit)"),
    ("torque_min_pct_of_limit", "torque min (% of limit)"),
    ("saturated_ticks", "saturated ticks"),
    ("angle_min_deg", "angle min (deg)"), ("angle_max_deg", "angle max (deg)"),
    ("rom_min_deg", "ROM min (deg)"), ("rom_max_deg", "ROM max (deg)"),
    ("rom_headroom_min_deg", "headroom to ROM min (deg)"),
    ("rom_headroom_max_deg", "headroom to ROM max (deg)"),
]


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _table(header, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _flat(prefix: str, value) -> list[tuple[str, object]]:
    if isinstance(value, dict):
        out = []
        for k, v in value.items():
            out += _flat(f"{prefix}.{k}" if prefix else str(k), v)
        return out
    if isinstance(value, list):
        return [(prefix, ", ".join(_fmt(v) for v in value))]
    return [(prefix, value)]


def report_html(scores: dict, pngs: dict[str, bytes], *, title: str = "gonioflow replay",
                inputs: dict | None = None) -> str:
    """A self-contained HTML report: the verdict, score tables, inputs and embedded plots.

    Parameters
    ----------
    scores : dict
        As from :func:`gonioflow.replay.scores.scores` (plus anything the caller added).
    pngs : dict of str to bytes
        Plots by name, embedded as ``data:image/png;base64`` images.
    title : str
        The page's title.
    inputs : dict, optional
        Provenance and settings shown as key-value tables, one table per top-level key.

    Examples
    --------
    >>> s = {"completed": True, "stop": None, "ticks": 2, "duration_s": 0.02, "ts_s": 0.02,
    ...      "joints": {j: {"lag_s": None} for j in ("hip", "knee", "ankle")},
    ...      "controller_time": {"mean_s": 1e-5}}
    >>> page = report_html(s, {"angles": b"\\x89PNG"}, inputs={"reference": {"file": "r.csv"}})
    >>> "data:image/png;base64,iVBORw==" in page, "<td>r.csv</td>" in page
    (True, True)
    """
    esc = html.escape
    if scores.get("stop"):
        stop = scores["stop"]
        verdict = (f'<p class="stop">STOPPED by the safety supervisor ({esc(stop["reason"])}): '
                   f'{esc(stop["message"])}</p>')
    else:
        verdict = '<p class="ok">Completed: every tick of the reference was replayed.</p>'
    joints = scores["joints"]
    score_rows = [[label] + [joints[j].get(key) for j in JOINTS] for key, label in _SCORE_ROWS
                  if any(key in joints[j] for j in JOINTS)]
    ct = scores.get("controller_time", {})
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f"<title>{esc(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:1em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:0.5em 0}"
        "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}"
        "td:first-child,th:first-child{text-align:left}"
        ".stop{background:#fdd;padding:0.5em;font-weight:bold}"
        ".ok{background:#dfd;padding:0.5em}img{max-width:100%}</style>",
        "</head>", "<body>", f"<h1>{esc(title)}</h1>", verdict,
        f"<p>{_fmt(scores.get('ticks'))} ticks at Ts = {_fmt(scores.get('ts_s'))} s "
        f"({_fmt(scores.get('duration_s'))} s replayed).</p>",
        "<h2>Scores per joint</h2>", _table(["", *JOINTS], score_rows),
        "<h2>Controller time per tick</h2>",
        _table(["", "value"], [[k, v] for k, v in ct.items()]),
    ]
    rt = scores.get("realtime")
    if rt:
        rows = [[k, v] for k, v in rt.items() if k not in ("lateness_s", "misses")]
        rows += [[f"lateness_s {k}", v] for k, v in rt.get("lateness_s", {}).items()]
        parts += ["<h2>Real time (paced at Ts)</h2>", _table(["", "value"], rows)]
        if rt.get("misses"):
            keys = list(rt["misses"][0])
            parts += ["<h3>Deadline misses</h3>",
                      _table(keys, [[m[k] for k in keys] for m in rt["misses"]])]
    for name, value in (inputs or {}).items():
        parts += [f"<h2>{esc(str(name))}</h2>", _table(["key", "value"], _flat("", value))]
    parts.append("<h2>Plots</h2>")
    for name, png in pngs.items():
        data = base64.b64encode(png).decode("ascii")
        parts.append(f'<figure><img alt="{esc(name)}" src="data:image/png;base64,{data}">'
                     f"<figcaption>{esc(name)}</figcaption></figure>")
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"
