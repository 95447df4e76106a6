"""Benchmark: conditioning of a 10-minute, six-channel, 1 kHz recording (600,000 rows).

Steps, all in memory on the same synthetic raw counts:

1. apply: gain and offset per channel (plain numpy; stands in for the calibration stage);
2. ``gonioflow.filters.lowpass``: zero-phase Butterworth, order 5, 6 Hz, SOS, padded;
3. ``gonioflow.filters.resample`` to 50 Hz (anti-aliased, two-stage polyphase);
4. ``gonioflow.filters.derivatives`` (method "filtered", ``cutoff_hz=None``: the signal is
   already low-passed; filtering again would make four passes).

Prints each step's time (best of ``--repeat``), the total (target: under 0.5 s) and the ratio
against a baseline run in the same process: ``scipy.signal.filtfilt`` with (b, a) of
``butter(5, 6 Hz)`` plus slicing ``[::20]`` (no anti-aliasing, no derivatives: what a quick
script does). Not a test: tests never assert on time.

Then the whole chain of ``gonioflow angles`` (``angles_frame``: apply_calibration of three
joints, gap filling, filter, resampling, derivatives, the DataFrame) on the same counts, with
each derivative method (the Kalman smoother is the slow one: about 0.5 s per joint for
10 minutes at 1 kHz).

Run: ``python bench/conditioning.py [--minutes M] [--repeat K]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal as sps

from gonioflow.filters import derivatives, lowpass, resample

FS_HZ = 1000.0
FS_OUT_HZ = 50.0


def make_counts(rows: int, seed: int = 1) -> np.ndarray:
    """Six GONIO-like channels of 16-bit counts: slow movements, noise, quantisation."""
    rng = np.random.default_rng(seed)
    t = np.arange(rows) / FS_HZ
    phases = np.arange(6)
    angles = 30000 + 8000 * np.sin(2 * np.pi * 0.3 * t[:, None] + phases)
    angles += 1500 * np.sin(2 * np.pi * 1.7 * t[:, None] + 2 * phases)
    return np.clip(np.round(angles + rng.normal(0, 20, (rows, 6))), 0, 65535).astype(np.int64)


def best(fn, repeat: int):
    """(best wall time over ``repeat`` runs, the last result)."""
    times = []
    out = None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rows = int(args.minutes * 60 * FS_HZ)
    counts = make_counts(rows)
    gain = np.array([1 / 198.6, -1 / 201.2, 1 / 197.0, 1 / 199.9, -1 / 198.1, 1 / 200.4])
    offset = np.array([-150.9, 149.2, -152.3, -150.1, 151.4, -149.6])

    t_apply, deg = best(lambda: counts * gain + offset, args.repeat)
    t_low, smooth = best(lambda: lowpass(deg, fs_hz=FS_HZ), args.repeat)
    t_res, (t50, y50) = best(
        lambda: resample(smooth, fs_in_hz=FS_HZ, fs_out_hz=FS_OUT_HZ), args.repeat)
    t_der, (vel, acc, jerk) = best(
        lambda: derivatives(y50, FS_OUT_HZ, method="filtered", cutoff_hz=None), args.repeat)
    total = t_apply + t_low + t_res + t_der

    b, a = sps.butter(5, 6.0, fs=FS_HZ)

    def baseline():
        d = counts * gain + offset
        return sps.filtfilt(b, a, d, axis=0)[::20]

    t_base, base = best(baseline, args.repeat)

    mid = slice(50, -50)          # away from the ends, where the two differ by design
    diff = np.abs(y50[mid] - base[: y50.shape[0]][mid]).max()
    print(f"conditioning {rows} rows x 6 channels ({args.minutes:g} min at {FS_HZ:g} Hz) "
          f"-> {y50.shape[0]} rows at {FS_OUT_HZ:g} Hz")
    print(f"  apply (gain/offset)     {t_apply:7.3f} s")
    print(f"  lowpass (sosfiltfilt)   {t_low:7.3f} s")
    print(f"  resample to 50 Hz       {t_res:7.3f} s")
    print(f"  derivatives (filtered)  {t_der:7.3f} s")
    print(f"  total                   {total:7.3f} s   (target < 0.5 s: "
          f"{'met' if total < 0.5 else 'NOT met'})")
    print(f"  baseline filtfilt(ba)+[::20] {t_base:7.3f} s   ratio total/baseline "
          f"{total / t_base:5.2f}")
    print(f"  max |ours - baseline| away from the ends: {diff:.2e} deg "
          f"(anti-aliasing and padding differ; the 6 Hz signal is the same)")
    inner = slice(50, -50)        # 1 s from each end: the ends carry the padding's error
    print(f"  checks: t50[-1] = {t50[-1]:.2f} s; 1 s from the ends: |vel| max "
          f"{np.abs(vel[inner]).max():.1f} deg/s, |acc| max {np.abs(acc[inner]).max():.1f} "
          f"deg/s^2, |jerk| max {np.abs(jerk[inner]).max():.1f} deg/s^3 (whole: "
          f"{np.abs(jerk).max():.1f}: this synthetic signal does not start or end at rest)")
    end_to_end(counts, max(1, args.repeat // 2))


def end_to_end(counts: np.ndarray, repeat: int) -> None:
    """The whole `gonioflow angles` chain on the same counts: apply_calibration, gap filling,
    filter, resampling, derivatives and the DataFrame, with each derivative method."""
    from gonioflow.calibrate import Calibration, JointCalibration
    from gonioflow.filters.conditioning import angles_frame
    from gonioflow.recording import Channel, Device, Recording

    labels = ["hip_fe", "hip_aa", "knee_fe", "knee_vv", "ankle_fe", "ankle_ie"]
    chans = [Channel(k + 1, lab, "GONIO", 16) for k, lab in enumerate(labels)]
    dev = Device("00:07:80:00:00:01", "biosignalsplux", FS_HZ, chans, counts,
                 np.arange(counts.shape[0]), digital={"DI": np.zeros(counts.shape[0], int)})
    rec = Recording([dev], "opensignals-txt", "bench.txt")
    joints = {j: JointCalibration(j, lab, k, 198.6, 32768.0, ())
              for j, lab, k in (("hip", "hip_fe", 1), ("knee", "knee_fe", 3),
                                ("ankle", "ankle_fe", 5))}
    layout = [{"number": c.number, "label": c.label, "sensor": c.sensor,
               "resolution_bits": c.resolution_bits} for c in chans]
    cal = Calibration(joints, {"device": {"name": dev.name, "family": dev.family,
                                          "sampling_rate_hz": FS_HZ}, "channels": layout})
    for method in ("filtered", "kalman"):
        t, _ = best(lambda m=method: angles_frame(rec, cal, with_derivatives=True, method=m),
                    repeat)
        print(f"  end to end, angles_frame(..., method={method!r}): {t:.3f} s "
              f"(target < 0.5 s: {'met' if t < 0.5 else 'NOT met'})")


if __name__ == "__main__":
    main()
