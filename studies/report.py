"""A design-range sweep drawn and reported: height x mass heat maps (PNG) and one HTML page.

The numbers come from :mod:`gonioflow.studies.summary`; this module draws and formats
them. Nothing here writes a file. matplotlib is imported inside the drawing functions (Agg
backend), so importing this module stays fast.

Heat maps have body mass on x and height on y, one cell per (height, mass) of the exercise,
holding the worst (largest) value over the other axes (sex, gains, mismatch). Grey cells have
no value (no case, or only failed cases); ``F`` marks a cell with a failed case and ``S`` one
with a stopped case; a dashed outline surrounds the design range (cells whose cases are all
``in_design_range``). On torque maps a thick black outline surrounds the cells at or above
100 % of the motor limit.

Examples
--------
>>> from gonioflow.studies.summary import demo_table, summarize_sweep
>>> table = demo_table()
>>> pngs = sweep_pngs(table)
>>> sorted(pngs)[:2]
['heel_slide_normalized_ise', 'heel_slide_torque_pct_of_limit']
>>> page = report_html(summarize_sweep(table, path_tolerance_deg=10.0), table, pngs,
...                    provenance={"inputs": {"table": "sweep.parquet"}})
>>> page.count("data:image/png;base64,")
4
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gonioflow import __version__
from gonioflow.joints import JOINTS
from gonioflow.pages import banner, details, figure, flatten, fmt, label, page
from gonioflow.pages import escape as esc
from gonioflow.pages import table as html_table
from gonioflow.plotting import axes_title, margins_in, png_bytes, pyplot
from gonioflow.studies.summary import CRITERIA, heatmap_grid

if TYPE_CHECKING:
    import pandas as pd

#: The images of :func:`sweep_pngs` per exercise, ``f"{exercise}_{suffix}"``.
_MAX_ANNOTATED_CELLS = 80
_MAX_LISTED_CASES = 200
_REPORT_SCOPES = ("design_range", "beyond_design_range", "all")
_SCOPE_TITLES = {"design_range": "design\u00a0range", "beyond_design_range": "beyond\u00a0it",
                 "all": "all\u00a0cases"}  # (no-break spaces: a scope stays on one line)
_CRITERION_TITLES = {"worst_torque_peak": "peak torque (% of limit)",
                     "worst_normalized_ise": "normalized ISE (deg²)"}


def _outline(ax, mask: np.ndarray, **style) -> None:
    """Draw the boundary of the true cells of ``mask`` (image index coordinates)."""
    rows, cols = mask.shape
    padded = np.pad(mask, 1, constant_values=False)
    for i in range(rows):
        for j in range(cols):
            if not mask[i, j]:
                continue
            if not padded[i, j + 1]:  # below (origin lower)
                ax.plot([j - 0.5, j + 0.5], [i - 0.5, i - 0.5], **style)
            if not padded[i + 2, j + 1]:
                ax.plot([j - 0.5, j + 0.5], [i + 0.5, i + 0.5], **style)
            if not padded[i + 1, j]:
                ax.plot([j - 0.5, j - 0.5], [i - 0.5, i + 0.5], **style)
            if not padded[i + 1, j + 2]:
                ax.plot([j + 0.5, j + 0.5], [i - 0.5, i + 0.5], **style)


def _ticks(ax, heights: np.ndarray, masses: np.ndarray, *, ylabel: bool) -> None:
    def thin(n):
        return np.arange(0, n, max(1, int(np.ceil(n / 12))))
    xs, ys = thin(masses.size), thin(heights.size)
    ax.set_xticks(xs, [f"{masses[k]:.4g}" for k in xs], fontsize=7)
    ax.set_yticks(ys, [f"{heights[k]:.3g}" for k in ys], fontsize=7)
    ax.set_xlabel("body mass (kg)", fontsize=8)
    if ylabel:
        ax.set_ylabel("height (m)", fontsize=8)


def _status_grids(table: pd.DataFrame, exercise: str) -> dict[str, np.ndarray]:
    """Per cell: any failed case, any stopped case, all cases in the design range."""
    flags = table.assign(
        _failed=(table["status"] == "failed").astype(float),
        _stopped=(table["status"] == "stopped").astype(float),
        _in_range=table["in_design_range"].eq(True).astype(float))
    out = {}
    for key, reduce in (("_failed", "max"), ("_stopped", "max"), ("_in_range", "min")):
        out[key] = heatmap_grid(flags, exercise, key, reduce=reduce)[2] == 1.0
    return out


def _panels_png(table: pd.DataFrame, exercise: str, panels: list[tuple[str, str]], *,
                title: str, label: str, limit_pct: float | None = None,
                log: bool = False) -> bytes:
    """One heat map per (column, panel title), side by side, as PNG bytes."""
    plt = pyplot()
    from matplotlib.colors import LogNorm, Normalize

    grids = [heatmap_grid(table, exercise, col, reduce="max") for col, _ in panels]
    status = _status_grids(table, exercise)
    values = np.concatenate([g[2].ravel() for g in grids])
    finite = values[np.isfinite(values)]
    top = float(finite.max()) if finite.size else 1.0
    if limit_pct is not None:
        top = max(top, limit_pct)
        norm = Normalize(vmin=0.0, vmax=top)
    elif log and finite.size and finite.min() > 0 and top / finite.min() > 100:
        norm = LogNorm(vmin=float(finite.min()), vmax=top)
    else:
        norm = Normalize(vmin=min(0.0, float(finite.min()) if finite.size else 0.0), vmax=top)
    cmap = plt.get_cmap("viridis").with_extremes(bad="#d9d9d9")
    width_in, height_in = 3.6 * len(panels) + 1.2, 4.0
    fig, axes = plt.subplots(1, len(panels), figsize=(width_in, height_in), squeeze=False)
    margins_in(fig, left=0.6, right=1.35, top=0.55, bottom=0.75, wspace=0.12)
    image = None
    for ax, (heights, masses, grid), (_, name) in zip(axes[0], grids, panels, strict=True):
        image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                          cmap=cmap, norm=norm, interpolation="nearest")
        _ticks(ax, heights, masses, ylabel=ax is axes[0][0])
        axes_title(ax, name, fontsize=9)
        _outline(ax, status["_in_range"], color="white", lw=1.2, ls="--")
        if limit_pct is not None:
            _outline(ax, np.nan_to_num(grid, nan=-np.inf) >= limit_pct, color="black", lw=2.2)
        small = grid.size <= _MAX_ANNOTATED_CELLS
        for i, j in np.ndindex(grid.shape):
            mark = "F" if status["_failed"][i, j] else "S" if status["_stopped"][i, j] else ""
            text = f"{grid[i, j]:.3g}" if small and np.isfinite(grid[i, j]) else ""
            if mark or text:
                bright = np.isfinite(grid[i, j]) and norm(grid[i, j]) > 0.6
                ax.text(j, i, f"{text}\n{mark}".strip(), ha="center", va="center", fontsize=6,
                        color="red" if mark else "black" if bright else "white")
    bottom, top = fig.subplotpars.bottom, fig.subplotpars.top
    cax = fig.add_axes((1.0 - 1.0 / width_in, bottom, 0.16 / width_in, top - bottom))
    fig.colorbar(image, cax=cax, label=label)
    fig.suptitle(title, fontsize=10)
    fig.supxlabel("dashed outline: design range; F: a case failed; S: a case was stopped; "
                  "grey: no value", fontsize=7, y=0.02, va="bottom")
    return png_bytes(fig, dpi=80)


def torque_heatmap_png(table: pd.DataFrame, exercise: str) -> bytes:
    """PNG of one exercise's peak torque as % of each motor's limit, over height x mass.

    One panel per motor (hip, knee, ankle) of ``J_torque_peak_pct_of_limit``, the worst over
    the other axes; the cells at or above 100 % have a thick black outline.

    Examples
    --------
    >>> from gonioflow.studies.summary import demo_table
    >>> torque_heatmap_png(demo_table(), "heel_slide")[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
    """
    return _panels_png(table, exercise,
                       [(f"{j}_torque_peak_pct_of_limit", f"{j} motor") for j in JOINTS],
                       title=f"{exercise}: peak torque, % of the motor limit (worst case per "
                             "cell; black outline: >= 100 %)",
                       label="peak torque (% of limit)", limit_pct=100.0)


def ise_heatmap_png(table: pd.DataFrame, exercise: str, *, joints: str = "each") -> bytes:
    """PNG of one exercise's normalized ISE over height x mass.

    Parameters
    ----------
    table : pandas.DataFrame
        The sweep table.
    exercise : str
        The exercise.
    joints : str
        ``"each"``: one panel per joint; ``"worst"``: one panel of the worst joint of each
        case. A logarithmic colour scale is used when the values span more than 100x.

    Examples
    --------
    >>> from gonioflow.studies.summary import demo_table
    >>> ise_heatmap_png(demo_table(), "heel_slide", joints="worst")[:4] == b"\\x89PNG"
    True
    """
    title = f"{exercise}: normalized ISE (deg^2, worst case per cell)"
    if joints == "each":
        return _panels_png(table, exercise,
                           [(f"{j}_normalized_ise_deg2", j) for j in JOINTS],
                           title=title, label="normalized ISE (deg^2)", log=True)
    if joints != "worst":
        raise ValueError(f"joints must be 'each' or 'worst', not {joints!r}")
    cols = [f"{j}_normalized_ise_deg2" for j in JOINTS]
    worst = table.assign(_worst_joint_ise=table[cols].astype(float).max(axis=1, skipna=True))
    return _panels_png(worst, exercise, [("_worst_joint_ise", "worst joint")], title=title,
                       label="normalized ISE (deg^2)", log=True)


def sweep_pngs(table: pd.DataFrame, *, exercises=None) -> dict[str, bytes]:
    """The heat maps of each exercise (default: every one in the table), PNG bytes by name.

    ``{exercise}_torque_pct_of_limit`` (:func:`torque_heatmap_png`) and
    ``{exercise}_normalized_ise`` (:func:`ise_heatmap_png`, one panel per joint).

    Examples
    --------
    >>> from gonioflow.studies.summary import demo_table
    >>> list(sweep_pngs(demo_table(), exercises=["heel_slide"]))
    ['heel_slide_torque_pct_of_limit', 'heel_slide_normalized_ise']
    """
    names = exercises if exercises is not None else \
        [str(e) for e in table["exercise"].drop_duplicates()]
    out = {}
    for name in names:
        out[f"{name}_torque_pct_of_limit"] = torque_heatmap_png(table, name)
        out[f"{name}_normalized_ise"] = ise_heatmap_png(table, name)
    return out


def _share_text(share: dict) -> str:
    if share["fraction"] is None:
        return "-"
    return f"{share['count']}\u00a0({100.0 * share['fraction']:.3g}\u00a0%)"  # kept on one line


def _shares_rows(summary: dict) -> list[list]:
    rows = []
    for name, ex in summary["exercises"].items():
        for scope in _REPORT_SCOPES:
            s = ex[scope]
            rows.append([name, _SCOPE_TITLES[scope], s["cases_count"],
                         *(_share_text(s[k]) for k in ("saturated_any_motor",
                                                       "path_tolerance_exceeded", "stopped",
                                                       "failed", "completed")),
                         *(_share_text(s["motors"][j]["saturated"]) for j in JOINTS)])
    return rows


def _worst_rows(summary: dict) -> list[list]:
    rows = []
    for name, ex in summary["exercises"].items():
        for scope in _REPORT_SCOPES:
            for j in JOINTS:
                for criterion, (suffix, _) in CRITERIA.items():
                    c = ex[scope]["motors"][j][criterion]
                    if c is None:
                        continue
                    rows.append([name, _SCOPE_TITLES[scope], j, _CRITERION_TITLES[criterion],
                                 c[suffix], c["case_id"], c["height_m"], c["mass_kg"],
                                 c["sex"], c["kp_per_s2"], c["td_s"],
                                 c["model_mass_error"], c["status"]])
    return rows


def _text_or_none(value) -> str | None:
    return value if isinstance(value, str) else None


def _trouble_rows(table: pd.DataFrame) -> tuple[list[list], int]:
    """The stopped and failed cases (at most :data:`_MAX_LISTED_CASES`), and how many."""
    bad = table[table["status"].isin(["stopped", "failed"])]
    in_range = bad["in_design_range"].eq(True).tolist()
    rows = []
    for (_, r), inside in zip(bad.head(_MAX_LISTED_CASES).iterrows(), in_range, strict=False):
        stop_time = float(r["stop_time_s"]) if r["stop_time_s"] is not None else np.nan
        rows.append([int(r["case_id"]), str(r["exercise"]), bool(inside),
                     float(r["height_m"]), float(r["mass_kg"]), str(r["status"]),
                     _text_or_none(r["stop_reason"]), _text_or_none(r["stop_joint"]),
                     stop_time if np.isfinite(stop_time) else None,
                     _text_or_none(r["failure"])])
    return rows, int(bad.shape[0])


def report_html(summary: dict, table: pd.DataFrame, images: dict[str, bytes], *,
                provenance: dict, title: str = "gonioflow design-range sweep") -> str:
    """A self-contained HTML page of a sweep: the verdict, shares, worst cases, maps, provenance.

    Parameters
    ----------
    summary : dict
        From :func:`gonioflow.studies.summary.summarize_sweep`.
    table : pandas.DataFrame
        The sweep table the summary was made from; its stopped and failed cases are listed
        (at most 200).
    images : dict of str to bytes
        PNG images by name (e.g. :func:`sweep_pngs`), embedded as ``data:`` URIs.
    provenance : dict
        Inputs, axes and settings, shown as key-value tables, one per top-level key. The
        gonioflow version, the summary's settings and the sweep's axes are added.
    title : str
        The page's title.

    Returns
    -------
    str
        The page; all text is escaped, nothing outside it is referenced.

    Examples
    --------
    >>> from gonioflow.studies.summary import demo_table, summarize_sweep
    >>> t = demo_table()
    >>> page = report_html(summarize_sweep(t, path_tolerance_deg=10.0), t,
    ...                    {"a<b": b"\\x89PNG"}, provenance={"settings": {"kp": "150 & 200"}})
    >>> "NOT safe: 1 of 2" in page, "a&lt;b" in page, "<td>150 &amp; 200</td>" in page
    (True, True, True)
    """
    verdict_class = "safe" if summary["safe"] else "unsafe"
    trouble, trouble_count = _trouble_rows(table)
    settings = {"gonioflow_version": __version__, "schema": summary.get("schema"),
                "schema_version": summary.get("schema_version"),
                "path_tolerance_deg": summary.get("path_tolerance_deg"),
                "cases_count": summary.get("cases_count"),
                "exercises_count": summary.get("exercises_count"),
                "design_range": summary.get("design_range"),
                "beyond_design_range": summary.get("beyond_design_range")}
    lead = [banner(verdict_class, summary["verdict"], [summary["verdict_beyond_design_range"]])]
    parts = [
        "<h2>Shares of cases per exercise</h2>",
        "<p>Count (and % of the scope's cases, failed ones included). Path tolerance "
        f"exceeded: stopped for tracking, or an error above "
        f"{esc(fmt(summary.get('path_tolerance_deg')))} deg.</p>",
        html_table(["Exercise", "Scope", "Cases", "Saturated (any motor)",
                    "Path tolerance exceeded", "Stopped", "Failed", "Completed", *JOINTS],
                   _shares_rows(summary), css="cards", labels=True,
                   groups=[("", 8), ("Motor saturated", len(JOINTS))], text_columns={0, 1}),
        "<h2>Worst cases per exercise and motor</h2>",
        html_table(["Exercise", "Scope", "Motor", "Criterion", "Value", "ID", "height (m)",
                    "mass (kg)", "sex", "Kp (1/s²)", "Td (s)", "model mass error",
                    "status"], _worst_rows(summary), css="cards", labels=True,
                   groups=[("", 5), ("Worst case", 8)], text_columns={0, 1, 2, 3, 8, 12}),
        f"<h2>Stopped and failed cases ({trouble_count})</h2>",
    ]
    if trouble:
        parts.append(html_table(["Case", "Exercise", "In design range", "Height (m)",
                                 "Mass (kg)", "Status", "Stop reason", "Stop joint",
                                 "Stop time (s)", "Failure"], trouble, css="cards",
                                labels=True, text_columns={1, 2, 5, 6, 7, 9}))
        if trouble_count > len(trouble):
            parts.append(f"<p>(the first {len(trouble)} of {trouble_count} are listed)</p>")
    else:
        parts.append("<p>none</p>")
    parts.append("<h2>Heat maps over height x mass</h2>")
    parts += [figure(name, png) for name, png in images.items()]
    parts.append("<h2>Provenance</h2>")
    sections = {**provenance, "summary settings": settings, "sweep axes": summary.get("axes")}
    for name, value in sections.items():
        # a section that is one value (the version) is one row named as the section
        rows = [[label(k), v]
                for k, v in flatten(value, "" if isinstance(value, dict) else str(name))]
        parts.append(details(label(str(name)), [html_table(["Key", "Value"], rows)]))
    return page(title, parts, lead=lead)
