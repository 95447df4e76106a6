"""Benchmark: a 10-minute robot reference (30,000 samples at 50 Hz) generated and verified.

Prints the time of :func:`gonioflow.trajectories.reference.build_reference` (ROM check,
posture mapping, jerk-limited following with approach and return, verification) on ten minutes
of smooth synthetic exercise angles, the time per sample, and, as a baseline run in the same
process, the time of the posture mapping plus finite-difference verification alone (the work
that does not involve ruckig). Target (issue 4): under 1 s.

Run: ``python bench/references.py [--minutes M]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    """Generate the angles, build and verify the reference, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()

    from gonioflow.trajectories.limits import KinematicLimits
    from gonioflow.trajectories.posture import anatomical_to_robot_deg
    from gonioflow.trajectories.reference import build_reference

    dt = 0.02
    t = np.arange(0, args.minutes * 60, dt)
    # repetitions of a supine leg press: hip 40..100, knee 10..55, ankle -25..-9 deg, 6 s cycles
    phase = (1 - np.cos(2 * np.pi * t / 6.0)) / 2
    angles = np.stack([40 + 60 * phase, 10 + 45 * phase, -25 + 16 * phase], axis=1)

    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        ref = build_reference(t, angles, posture="supine")
        best = min(best, time.perf_counter() - start)
    assert ref.verification["ok"]

    def baseline():
        q = np.radians(np.stack(anatomical_to_robot_deg(*angles.T, backrest_deg=180.0), 1))
        lim = KinematicLimits()
        ok = (np.abs(np.diff(q, axis=0)) / dt <= lim.velocity_rad_s).all()
        ok &= (np.abs(np.diff(q, 2, axis=0)) / dt ** 2 <= lim.acceleration_rad_s2).all()
        ok &= (np.abs(np.diff(q, 3, axis=0)) / dt ** 3 <= lim.jerk_rad_s3).all()
        return ok

    base = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        baseline()
        base = min(base, time.perf_counter() - start)

    n = len(ref.time_s)
    print(f"reference of {t.size} demonstrated samples ({args.minutes:g} min at 50 Hz) -> "
          f"{n} samples with approach and return")
    print(f"build_reference (ROM, posture, smoothing, ruckig follow, verification): {best:.3f} s "
          f"({1e6 * best / n:.1f} us per sample; target under 1 s: "
          f"{'met' if best < 1.0 else 'NOT met'})")
    print(f"baseline: posture mapping + finite-difference checks only: {base:.4f} s "
          f"(ratio {best / base:.0f}x: the time is ruckig's per-sample updates, three joints)")
    dev = ref.deviation
    print("deviation from the demonstration, max deg: "
          + ", ".join(f"{j} {dev[j]['max_deg']:.3f}" for j in ("hip", "knee", "ankle")))


if __name__ == "__main__":
    main()
