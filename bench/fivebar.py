"""Benchmark: the five-bar device's dynamics, a replay on it and its plant step.

Prints, with baselines measured in the same run:
- one ``FiveBarModel.inverse_dynamics`` call (one state, the float path), against the same
  call on a batch of one (the numpy path) and Newton-Euler (formulation b, 18x18 solve);
  target (issue 15) under 50 us;
- a 60 s replay of a knee exercise (knee 30..90 deg, 6 s cycles) at Ts = 0.02 s with 4 RK4
  steps a period, compiled (numba) and in plain Python; target faster than 200x real time;
- ``FiveBarPlant.step`` (one period, what a plant server does each tick), compiled, against
  the same step on Python floats (the plant server's step before issue 17), stepped through
  the replay's torques (so on the replay's states, checked to the bit).

Run: ``python bench/fivebar.py [--seconds S]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

TS_S = 0.02


def best_of(fn, repeat: int = 5, number: int = 1) -> float:
    """Smallest wall time of ``number`` calls of ``fn`` over ``repeat`` tries, s per call."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def knee_reference(model, seconds: float, ts: float = TS_S) -> tuple:
    """Q1, Q2 and their rates and accelerations (N + 1, 2) of the knee exercise.

    Knee 30..90 deg and thigh 15..35 deg above the bed, 6 s cycles, exact derivatives: the
    exercise of ``tests/test_fivebar_plant.py``.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_fivebar_plant import knee_exercise

    return knee_exercise(model, seconds, ts)


def step_through(plant, result) -> tuple[np.ndarray, bool]:
    """Step ``plant`` with a replay's torques from its start: per-tick times s, same states."""
    plant.start(result.q[0], result.dq[0])
    n = result.tau.shape[0]
    times = np.empty(n)
    states = np.empty((n, 4))
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        states[k] = plant.step(result.tau[k])
        times[k] = clock() - t0
    same = np.array_equal(states[:, :2], result.q[1:]) and np.array_equal(states[:, 2:],
                                                                           result.dq[1:])
    return times, same


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()

    from gonioflow.sim._fivebar_kernel import numba_available
    from gonioflow.sim.fivebar_model import FiveBarModel
    from gonioflow.sim.fivebar_newton_euler import newton_euler_inverse_dynamics
    from gonioflow.sim.fivebar_plant import FiveBarPlant, replay_fivebar

    model = FiveBarModel.table2(0.458, 0.386, 70.0)
    q, dq, ddq = model.actuated_from_heel(0.6, 0.3, 0.05, 0.1, 0.2, -0.1)
    one = best_of(lambda: model.inverse_dynamics(q[0], dq[0], ddq[0]), number=2000)
    batch = best_of(lambda: model.inverse_dynamics(q, dq, ddq), number=500)
    ne = best_of(lambda: newton_euler_inverse_dynamics(model, q[0], dq[0], ddq[0]), number=200)
    print(f"inverse_dynamics, one state:      {one * 1e6:8.1f} us   (target < 50 us)")
    print(f"  baseline, numpy batch of one:   {batch * 1e6:8.1f} us   ({batch / one:.1f}x)")
    print(f"  baseline, Newton-Euler (b):     {ne * 1e6:8.1f} us   ({ne / one:.1f}x)")

    ref = knee_reference(model, args.seconds)
    py = best_of(lambda: replay_fivebar(model, *ref, engine="python"), repeat=1)
    print(f"{args.seconds:g} s replay, python engine:   {py:8.3f} s    "
          f"({args.seconds / py:7.0f}x real time)")
    if not numba_available():
        print("numba is not installed: the compiled engine is not measured")
        return
    start = time.perf_counter()
    replay_fivebar(model, *[r[:3] for r in ref], engine="numba")
    compile_s = time.perf_counter() - start
    nb = best_of(lambda: replay_fivebar(model, *ref, engine="numba"))
    print(f"{args.seconds:g} s replay, numba engine:    {nb:8.3f} s    "
          f"({args.seconds / nb:7.0f}x real time; target > 200x; {py / nb:.0f}x the "
          f"python engine; first call {compile_s:.1f} s: compiled, or loaded from the cache)")

    res = replay_fivebar(model, *ref, engine="numba")
    start = time.perf_counter()
    FiveBarPlant(model, ref[0][0]).step(res.tau[0])
    first = time.perf_counter() - start
    t_nb, same_nb = step_through(FiveBarPlant(model, ref[0][0], engine="numba"), res)
    t_py, same_py = step_through(FiveBarPlant(model, ref[0][0], engine="python"), res)
    t_nb2, same_nb2 = step_through(FiveBarPlant(model, ref[0][0], engine="numba"), res)
    t_nb = np.minimum(t_nb, t_nb2)
    p50 = {name: float(np.median(t)) * 1e6 for name, t in (("nb", t_nb), ("py", t_py))}
    p99 = {name: float(np.percentile(t, 99)) * 1e6 for name, t in (("nb", t_nb), ("py", t_py))}
    print(f"FiveBarPlant.step, compiled:      p50 {p50['nb']:6.2f} us, p99 {p99['nb']:6.2f} us a "
          f"tick ({t_nb.size} ticks, {1 / np.median(t_nb):.0f}/s; first call {first:.2f} s; "
          f"the replay's states to the bit: {same_nb and same_nb2 and same_py})")
    print(f"  baseline, python engine:        p50 {p50['py']:6.1f} us, p99 {p99['py']:6.1f} us a "
          f"tick ({p50['py'] / p50['nb']:.0f}x)")


if __name__ == "__main__":
    main()
