"""Design range of the five-bar device over paper 001's Table I."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gonioflow.cli.files import load_geometry
from gonioflow.trajectories import fivebar as fb
from gonioflow.trajectories.fivebar_range import (
    check_design_range,
    exercise_heel_path,
    search_geometry,
)


def test_heel_slide_keeps_the_heel_on_the_bed_and_the_example_is_the_papers():
    geo = load_geometry(None)
    xe, ye = exercise_heel_path("heel_slide", geo, n=11)
    assert np.abs(ye).max() < 1e-12 and abs(xe[0] - 0.45) < 1e-12 and (np.diff(xe) > 0).all()
    xe, ye = exercise_heel_path("example", geo, n=11)
    np.testing.assert_allclose(np.hypot(xe - geo.l6_m, ye), 0.844)  # straight leg


def test_shipped_geometry_serves_short_legs_not_the_tallest():
    report = check_design_range(load_geometry(None), grid=2, n=61)
    served = {(r.thigh_m, r.leg_m, r.exercise): r for r in report.rows}
    assert served[(0.416, 0.342, "example")].served
    tallest = served[(0.513, 0.465, "example")]
    assert not tallest.served and tallest.min_boundary_margin_m < 0
    assert all(r.served for r in report.rows if r.exercise == "heel_slide")


def test_no_l5_or_x_serves_the_tallest_example_with_table_ii():
    # Independent bound: the example raises a straight leg to 64 deg, so the heel rises to
    # (thigh + leg) sin 64 deg; chain 2 reaches at most L2 + L4 = 0.8098 m above the base.
    geo = load_geometry(None)
    height = (0.513 + 0.465) * math.sin(math.radians(64.0))
    assert height - (geo.l2_m + geo.l4_m) > 0.06
    found = search_geometry(geo, l5_m=[0.9, 1.125, 1.4], x_m=[0.2, 0.45, 0.7], grid=2, n=21)
    assert not found["served_all"] and found["worst_margin"] < 0
    tallest = [r for r in found["report"].rows
               if (r.thigh_m, r.leg_m, r.exercise) == (0.513, 0.465, "example")][0]
    assert not tallest.served


def test_a_subject_within_the_bound_is_served_by_the_default():
    geo = load_geometry(None).with_subject(thigh_m=fb.PAPER_THIGH_M, leg_m=fb.PAPER_LEG_M)
    assert (fb.PAPER_THIGH_M + fb.PAPER_LEG_M) * math.sin(math.radians(64)) < 0.8098
    report = check_design_range(geo, grid=1, n=61)  # the middle of Table I
    assert report.rows[0].thigh_m == 0.4645


def _first_fault_sample_by_sample(xe, ye, geo, min_margin_m, min_parallel_deg):
    """The documented checks, one sample at a time (the reference for the batched check_paths)."""
    branches = []
    for i, (x, y) in enumerate(zip(xe, ye, strict=True)):
        m = fb.boundary_margins(x, y, geo)[0]
        if y < geo.min_heel_y_m:
            return "below_floor", i
        if (m < 0).any():
            return "unreachable", i
        if (m < min_margin_m).any():
            return "boundary", i
        q = fb.inverse_kinematics(x, y, geo)
        if fb.parallel_margin(q)[0] < math.radians(min_parallel_deg):
            return "parallel", i
        branches.append(int(fb.assembly_branch(q)[0]))
    for i, b in enumerate(branches):
        if b != branches[0]:
            return "branch", i
    return "", -1


def test_batched_path_checks_equal_the_checks_sample_by_sample():
    rng = np.random.default_rng(7)
    base = load_geometry(None)
    kinds = set()
    for _ in range(60):
        geo = fb.Geometry(base.l1_m, base.l2_m, base.l3_m, base.l4_m,
                          l5_m=float(rng.uniform(0.5, 1.8)), x_m=float(rng.uniform(-0.2, 0.9)),
                          mode_chain1=int(rng.choice([1, -1])),
                          mode_chain2=int(rng.choice([1, -1])),
                          min_heel_y_m=float(rng.choice([-1.0, -0.05])))
        paths = [exercise_heel_path(ex, geo.with_subject(thigh_m=float(rng.uniform(0.41, 0.52)),
                                                         leg_m=float(rng.uniform(0.34, 0.47))),
                                    n=25)
                 for ex in ("example", "heel_slide", "example")]
        xe = np.stack([p[0] for p in paths])
        ye = np.stack([p[1] for p in paths]) - np.array([[0.0], [0.0], [0.2]])  # one below
        margin, par = float(rng.uniform(0.0, 0.05)), float(rng.uniform(0.0, 20.0))
        checked = fb.check_paths(xe, ye, geo, min_margin_m=margin, min_parallel_deg=par)
        for k in range(3):
            want = _first_fault_sample_by_sample(xe[k], ye[k], geo, margin, par)
            assert (checked.kind[k], int(checked.index[k])) == want
            kinds.add(want[0])
            t = np.arange(25.0)
            if want[0]:
                with pytest.raises(fb.FiveBarError) as exc:
                    fb.solve_trajectory(t, xe[k], ye[k], 0 * t, 0 * t, geo, min_margin_m=margin,
                                        min_parallel_deg=par)
                assert str(checked.refusal(k, t)) == str(exc.value)
                assert exc.value.kind == want[0] and exc.value.index == want[1]
    assert kinds >= {"", "below_floor", "unreachable", "boundary", "parallel"}, kinds
