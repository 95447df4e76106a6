"""Which subjects of paper 001's Table I a five-bar geometry serves, and a search for L5 and x.

Table I of paper 001 gives the population the device is for: thigh 0.416-0.513 m, leg
0.342-0.465 m. For each subject of a grid over that range (the corners and the middle by
default) and each of the paper's exercises, the heel path is solved on the geometry
(:func:`gonioflow.trajectories.fivebar.solve_trajectory`: reach, the workspace-boundary and
parallel-singularity margins, no branch change), with the geometry's x (so the hip moves
with the subject's leg length, eq. 3). Exercises:

- ``example``: the paper's example motion (Fig. 4), knee straight, rho1 116 -> 180 deg;
- ``heel_slide``: the heel on the bed (y = 0), knee flexion 0 -> 110 deg (Table I's functional
  range of knee flexion is 130 +/- 10 deg; 110 deg is what a heel slide on a bed reaches).

:func:`search_geometry` scans L5, x and the four assembly modes for the geometry whose worst
margin over all subjects and exercises is largest.

Examples
--------
>>> from gonioflow.trajectories.fivebar import TABLE_II_LENGTHS_M, Geometry
>>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1, mode_chain2=-1)
>>> report = check_design_range(geo, grid=2)
>>> len(report.rows), report.served_all
(8, False)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from gonioflow.trajectories import fivebar as fb

#: Table I of paper 001: thigh and leg lengths of the population, m.
TABLE_I_THIGH_M = (0.416, 0.513)
TABLE_I_LEG_M = (0.342, 0.465)
EXERCISES = ("example", "heel_slide")
#: The default scan of :func:`search_geometry`, m.
SEARCH_L5_M = tuple(np.round(np.arange(0.5, 1.81, 0.05), 3))
SEARCH_X_M = tuple(np.round(np.arange(-0.2, 0.91, 0.05), 3))


def exercise_heel_path(name: str, geometry: fb.Geometry, n: int = 121):
    """Heel positions (m) of one of the paper's exercises for the geometry's subject.

    Examples
    --------
    >>> from gonioflow.trajectories.fivebar import TABLE_II_LENGTHS_M, Geometry
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1,
    ...                mode_chain2=-1)
    >>> xe, ye = exercise_heel_path("heel_slide", geo, n=3)
    >>> np.round(ye, 12).tolist(), round(float(xe[0]), 6)
    ([0.0, 0.0, 0.0], 0.45)
    """
    s = np.linspace(0.0, 1.0, n)
    if name == "example":
        return fb.heel_position(np.radians(116.0 + 64.0 * s), 0.0, geometry)
    if name == "heel_slide":
        knee = np.radians(110.0 * s)
        lt, ll = geometry.thigh_m, geometry.leg_m
        rho1 = np.pi - np.arctan2(ll * np.sin(knee), lt + ll * np.cos(knee))
        xe, _ = fb.heel_position(rho1, knee, geometry)
        return xe, np.zeros_like(xe)
    raise ValueError(f"unknown exercise {name!r} (one of {', '.join(EXERCISES)})")


@dataclass(frozen=True)
class RangeRow:
    """One subject and exercise on one geometry."""

    thigh_m: float
    leg_m: float
    exercise: str
    served: bool
    min_boundary_margin_m: float  # over the reachable samples (negative: out of reach by)
    min_parallel_margin_deg: float
    reason: str  # the refusal, "" if served


@dataclass(frozen=True)
class RangeReport:
    """Rows per subject and exercise, and whether all are served."""

    geometry: fb.Geometry
    rows: tuple[RangeRow, ...]

    @property
    def served_all(self) -> bool:
        """Whether every subject is served for every exercise."""
        return all(r.served for r in self.rows)

    @property
    def worst_margin(self) -> float:
        """The least of the boundary margin (m) and parallel margin (rad) over all rows."""
        return min(min(r.min_boundary_margin_m, math.radians(r.min_parallel_margin_deg))
                   for r in self.rows)


def check_design_range(geometry: fb.Geometry, *, grid: int = 3,
                       exercises: tuple[str, ...] = EXERCISES, n: int = 121,
                       min_margin_m: float = fb.DEFAULT_MIN_MARGIN_M,
                       min_parallel_deg: float = fb.DEFAULT_MIN_PARALLEL_DEG) -> RangeReport:
    """The subjects of Table I (a ``grid`` x ``grid`` grid) the geometry serves, per exercise.

    Examples
    --------
    >>> from gonioflow.trajectories.fivebar import TABLE_II_LENGTHS_M, Geometry
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1,
    ...                mode_chain2=-1)
    >>> rows = check_design_range(geo, grid=2).rows
    >>> [(r.thigh_m, r.leg_m, r.exercise, r.served) for r in rows][:2]
    [(0.416, 0.342, 'example', True), (0.416, 0.342, 'heel_slide', True)]
    """
    if grid < 1:
        raise ValueError("grid must be >= 1")
    thighs = np.linspace(*TABLE_I_THIGH_M, grid) if grid > 1 else [np.mean(TABLE_I_THIGH_M)]
    legs = np.linspace(*TABLE_I_LEG_M, grid) if grid > 1 else [np.mean(TABLE_I_LEG_M)]
    cases = [(geometry.with_subject(thigh_m=round(float(thigh), 6), leg_m=round(float(leg), 6)),
              ex) for thigh, leg in itertools.product(thighs, legs) for ex in exercises]
    paths = [exercise_heel_path(ex, geo, n) for geo, ex in cases]
    checked = fb.check_paths(np.stack([p[0] for p in paths]), np.stack([p[1] for p in paths]),
                             geometry, min_margin_m=min_margin_m,
                             min_parallel_deg=min_parallel_deg)
    t = np.arange(n, dtype=float)
    rows = []
    for k, (geo, ex) in enumerate(cases):
        exc = checked.refusal(k, t)
        reason = "" if exc is None else \
            f"{exc.kind} at {100 * (exc.index or 0) / max(n - 1, 1):.0f} %: {exc}"
        par = checked.parallel_rad[k]
        reach = np.isfinite(par)
        rows.append(RangeRow(geo.thigh_m, geo.leg_m, ex, exc is None,
                             float(checked.margins_m[k].min()),
                             float(np.degrees(np.nanmin(par))) if reach.any() else float("nan"),
                             reason))
    return RangeReport(geometry, tuple(rows))


def search_geometry(geometry: fb.Geometry, *, l5_m=SEARCH_L5_M, x_m=SEARCH_X_M,
                    grid: int = 3, n: int = 61,
                    min_margin_m: float = fb.DEFAULT_MIN_MARGIN_M,
                    min_parallel_deg: float = fb.DEFAULT_MIN_PARALLEL_DEG) -> dict:
    """Scan L5, x and the four modes; the geometry with the largest worst margin over Table I.

    Returns a dict: ``best`` (the Geometry), ``report`` (its :class:`RangeReport`),
    ``served_all`` and ``worst_margin`` (m or rad, negative when some subject is out of
    reach by that much), and ``candidates`` scanned.

    Examples
    --------
    >>> from gonioflow.trajectories.fivebar import TABLE_II_LENGTHS_M, Geometry
    >>> geo = Geometry(*TABLE_II_LENGTHS_M, l5_m=1.125, x_m=0.45, mode_chain1=1,
    ...                mode_chain2=-1)
    >>> found = search_geometry(geo, l5_m=[1.1, 1.125], x_m=[0.45], grid=1, n=21)
    >>> found["candidates"], round(found["best"].l5_m, 3) in (1.1, 1.125)
    (8, True)
    """
    best = None
    count = 0
    for l5, x, m1, m2 in itertools.product(l5_m, x_m, (1, -1), (1, -1)):
        count += 1
        geo = replace(geometry, l5_m=round(float(l5), 6), x_m=round(float(x), 6),
                      mode_chain1=m1, mode_chain2=m2)
        report = check_design_range(geo, grid=grid, n=n, min_margin_m=min_margin_m,
                                    min_parallel_deg=min_parallel_deg)
        key = (sum(r.served for r in report.rows), report.worst_margin)
        if best is None or key > best[0]:
            best = (key, geo, report)
    (_, worst), geo, report = best
    return {"best": geo, "report": report, "served_all": report.served_all,
            "worst_margin": worst, "candidates": count}
