"""Benchmark: the full design-range sweep's time with 2 workers, against 1 worker (same run).

The full design range is heights 1.44-1.85 m every 0.01 m (42) x body masses 50-100 kg every
2 kg (26) x the six exercises of the bundled session: 6552 cases. The bench builds the six
references (``--on-rom-violation scale`` so that exercises 4 and 5, which leave the range of
motion, are replayed too), plans the full sweep's tasks exactly as ``gonioflow sweep`` does
(the default chunk size), and runs a sample of them spread over the exercises and height bands
(every task of two exercises by default: the three height bands of each, whose costs differ by
the plants' step counts), costliest first as ``gonioflow sweep`` hands them out: once serially
(1 worker, the baseline, in this process, after a one-case warm-up that loads the compiled
code) and once in a pool of 2 processes (their start-up counted). It prints cases per second
for each, the speedup, the CPU seconds each run took, the full range's time projected at each
rate, and whether the two runs gave the same rows. ``--full`` runs the whole range both ways
instead of projecting.

Every case is replayed to the end (the supervisor's tracking tolerance and saturation time
relaxed): the longest a case can take.

Target (issue 17): the full design range in under 30 s on this 2-core machine, with the serial,
process-pool and Dask tables identical (the tests check those; the bench compares its two runs).
The machine is shared: the load average before the runs is printed with the figures, and the
pool's CPU time over two cores, what the wall time would be with nothing else running.

Run: ``python bench/sweep.py [--exercises N] [--full]``.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import tempfile
import time
from pathlib import Path

TARGET_S = 30.0


def plan(folder: Path):
    """The full design range's tasks over the bundled session's six references."""
    from gonioflow.cli.studies import session_references
    from gonioflow.studies.sweep import SweepAxes, SweepSettings, build_cases, plan_tasks

    settings = SweepSettings(path_tolerance_deg=1e6, max_saturated_s=1e6)
    refs, _ = session_references(folder, "scale", dt_s=settings.ts_s)
    cases = build_cases(SweepAxes(), list(refs))
    return cases, plan_tasks(cases, refs, settings)


def cpu_s(who: int) -> float:
    """User + system CPU seconds of this process or of its finished children so far."""
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def timed(tasks, executor: str, workers: int | None) -> tuple[float, float, list[dict]]:
    """Wall and CPU seconds to run the tasks (costliest first, as gonioflow sweep), their rows.

    The CPU time is this process's for ``"serial"``, the pool's worker processes' (start-up
    included, counted once they have exited) for ``"process"``.
    """
    from gonioflow.studies.executors import run_tasks
    from gonioflow.studies.sweep import balanced_order, run_task

    ordered = [tasks[i] for i in balanced_order(tasks)]
    who = resource.RUSAGE_SELF if executor == "serial" else resource.RUSAGE_CHILDREN
    cpu, start = cpu_s(who), time.perf_counter()
    rows = [r for _, part in run_tasks(run_task, ordered, executor=executor, workers=workers)
            for r in part]
    took = time.perf_counter() - start
    return took, cpu_s(who) - cpu, sorted(rows, key=lambda r: r["case_id"])


def same_rows(a: list[dict], b: list[dict]) -> bool:
    """Whether two runs gave the same rows, value for value (NaN equal to NaN)."""
    def same(x, y) -> bool:
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            return True
        return x == y

    return len(a) == len(b) and all(r.keys() == s.keys() and all(same(r[k], s[k]) for k in r)
                                    for r, s in zip(a, b, strict=True))


def main() -> None:
    """Time the sample (or the whole range) with 1 and 2 workers; print rates and the target."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exercises", type=int, default=2,
                    help="sample: every task (height band) of this many exercises")
    ap.add_argument("--full", action="store_true", help="run the whole range (1 and 2 workers)")
    args = ap.parse_args()
    from gonioflow.studies.sweep import SweepTask, run_task

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        cases, tasks = plan(Path(tmp))
        print(f"{len(cases)} cases in {len(tasks)} tasks of ~{len(tasks[0].cases)} "
              f"(references built in {time.perf_counter() - t0:.1f} s); cores: "
              f"{os.cpu_count()}; load average {os.getloadavg()[0]:.2f}")
        t0 = time.perf_counter()
        run_task(SweepTask(tasks[0].reference, tasks[0].cases[:1], tasks[0].settings))
        print(f"warm-up (one case, the compiled code loaded): {time.perf_counter() - t0:.1f} s")
        if args.full:
            sample, what = tasks, "full design range"
        else:
            names = list(dict.fromkeys(t.cases[0].exercise for t in tasks))
            chosen = names[::max(1, len(names) // args.exercises)][:args.exercises]
            sample = [t for t in tasks if t.cases[0].exercise in chosen]
            what = f"sample ({', '.join(chosen)})"
        s1, c1, rows1 = timed(sample, "serial", None)
        s2, c2, rows2 = timed(sample, "process", 2)
        n = len(rows1)
        r1, r2 = n / s1, n / s2
        print(f"{what}: {n} cases in {len(sample)} tasks")
        print(f"1 worker (serial, baseline): {s1:.1f} s, {r1:.0f} cases/s; CPU {c1:.1f} s")
        print(f"2 workers (process pool):    {s2:.1f} s, {r2:.0f} cases/s; speedup "
              f"{r2 / r1:.2f}; CPU {c2:.1f} s (start-up included)")
        print(f"same rows serial and process pool: {same_rows(rows1, rows2)}")
        scale = len(cases) / n
        how = "measured" if args.full else "projected at each rate"
        full2 = s2 * scale
        print(f"full design range ({len(cases)} cases), {how}: serial {s1 * scale:.1f} s, "
              f"2 workers {full2:.1f} s; target < {TARGET_S:.0f} s with 2 workers: "
              f"{'met' if full2 < TARGET_S else 'NOT met'}")
        print(f"  (the 2 workers' CPU time over 2 cores, the wall time if nothing else ran: "
              f"{c2 * scale / 2:.1f} s)")


if __name__ == "__main__":
    main()
