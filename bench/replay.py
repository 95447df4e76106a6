"""Benchmark: the replay loop in process and against a plant server over loopback TCP.

Prints the round-trip time per tick over loopback TCP (TORQUE out, STATE back; p50, p99), the
ticks per second of a replay as fast as possible over TCP, and the real-time factor of the
in-process replay of a 60 s smooth reference (repetitions of a supine leg press, as in
``bench/plant.py``), best and median of several runs, next to ``sim.simulate`` of the same
reference with the same plant (the float kernels alone, without a supervisor: the floor).
Targets (issue 6): p99 round trip under 1 ms, over 2000 ticks per second over TCP, and 60 s
replayed in process in under 0.2 s.

The server runs in a thread on 127.0.0.1 (port 0) and is stopped before the script exits.

Run: ``python bench/replay.py [--seconds S]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plant import smooth_reference  # noqa: E402

RUNS = 7  # in-process timings: best and median of this many runs


def start_server():
    """Start a plant server in a thread; return ``(host, port), stop, thread``."""
    from gonioflow.replay.tcp import serve

    stop, ready = threading.Event(), []
    th = threading.Thread(target=serve, kwargs=dict(ready=ready.append, stop=stop,
                                                     idle_timeout_s=10.0), daemon=True)
    th.start()
    deadline = time.monotonic() + 5
    while not ready and th.is_alive() and time.monotonic() < deadline:
        time.sleep(0.005)
    if not ready:
        stop.set()
        raise SystemExit("the plant server did not start")
    return ready[0], stop, th


def wall(fn) -> float:
    """Wall time of one call of ``fn``, s."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def verdict(ok: bool) -> str:
    """``met`` or ``NOT met``."""
    return "met" if ok else "NOT met"


def main() -> None:
    """Time the replay over TCP and in process; print the figures against the targets."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="reference length, s")
    args = parser.parse_args()

    from gonioflow.replay import SimPlant, Supervisor, replay
    from gonioflow.replay.tcp import TcpPlant
    from gonioflow.sim import ComputedTorqueController, NukawaModel, simulate
    from gonioflow.sim.integrate import DEFAULT_TS_S

    model = NukawaModel.table1()
    ts = DEFAULT_TS_S
    q, dq, ddq = smooth_reference(args.seconds, ts)
    t = np.arange(q.shape[0]) * ts
    n_ticks = q.shape[0] - 1

    def run(plant):
        return replay(t, q, dq, ddq, plant=plant, controller=ComputedTorqueController(model),
                      supervisor=Supervisor(None))

    # in process, as fast as possible; simulate alternating with it, under the same load
    local = run(SimPlant(model))
    local_s, sim_s = [], []
    for _ in range(RUNS):
        local_s.append(wall(lambda: run(SimPlant(model))))
        sim_s.append(wall(lambda: simulate(model, ComputedTorqueController(model), q[0], q, dq,
                                           ddq)))

    # over loopback TCP
    where, stop, th = start_server()
    try:
        with TcpPlant(*where, timeout_s=5, ts_s=ts) as plant:
            start = time.perf_counter()
            remote = run(plant)
            tcp_s = time.perf_counter() - start
            rtt_us = 1e6 * np.asarray(plant.round_trip_s)
    finally:
        stop.set()
        th.join(5)
    if th.is_alive():
        raise SystemExit("the plant server did not stop")

    same = all(np.array_equal(getattr(local, k), getattr(remote, k))
               for k in ("q", "dq", "tau", "saturated"))
    p50, p99 = np.percentile(rtt_us, [50, 99])
    ticks_per_s = n_ticks / tcp_s
    best, median = min(local_s), statistics.median(local_s)
    per60 = best * 60 / args.seconds
    print(f"reference: {args.seconds:g} s smooth leg press, {n_ticks} ticks at Ts = {ts:g} s; "
          f"completed in process {local.completed}, over TCP {remote.completed}; "
          f"traces identical: {same}")
    print(f"round trip per tick over loopback TCP (TORQUE -> STATE, {rtt_us.size} ticks): "
          f"p50 {p50:.1f} us, p99 {p99:.1f} us, max {rtt_us.max():.0f} us; "
          f"target p99 < 1 ms: {verdict(p99 < 1000)}")
    print(f"replay over TCP as fast as possible: {tcp_s:.3f} s, {ticks_per_s:.0f} ticks/s; "
          f"target > 2000 ticks/s: {verdict(ticks_per_s > 2000)}")
    print(f"replay in process (best of {RUNS}): {best:.3f} s, real-time factor "
          f"{args.seconds / best:.0f} (median {median:.3f} s); sim.simulate of the same reference: "
          f"best {min(sim_s):.3f} s, median {statistics.median(sim_s):.3f} s; "
          f"target < 0.2 s per 60 s: {verdict(per60 < 0.2)}")


if __name__ == "__main__":
    main()
