"""Benchmark: the replay against a plant server over loopback TCP, next to its floors.

A 60 s smooth reference (repetitions of a supine leg press, as in ``bench/plant.py``) is
replayed as fast as possible against ``gonioflow plant serve`` running in its own process (the
deployment: two processes, one TORQUE/STATE round trip a tick), and against the same server in
a thread of this process (as the tests run it). Printed for each: the round trip per tick
(TORQUE out, STATE back; p50, p99, max) and the ticks per second of the whole replay.
Next to them, measured in the same run and alternating with them, under the same load:

- the floor: a raw loopback echo between two Python processes of frames of the same sizes
  (48 bytes out, 72 back), each side one ``send`` and one ``recv_into`` a round trip on
  preallocated buffers, TCP_NODELAY, nothing else;
- the in-process replay (``SimPlant``, the compiled loop) of the same reference.

A five-bar row likewise: 60 s of the knee exercise of ``bench/fivebar.py`` replayed tick by
tick (``replay_fivebar_stepped``) against the same servers (``TcpFiveBarPlant``), next to the
same stepped replay on an in-process ``FiveBarPlant``, compiled and on Python floats (the
server's step before issue 17), and the compiled in-process loop (``replay_fivebar``).

Targets (issue 17): over TCP, p99 under 200 us a tick and over 5000 ticks per second; the
verdict is taken on the median of the runs. The 2-core machine is shared: a busy neighbour
delays a wake-up by a scheduler slice (milliseconds), which shows in the p99 of every
transport alike; the load average is printed with the figures.

Every server is stopped before the script exits.

Run: ``python bench/replay.py [--seconds S] [--runs N]``.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fivebar import TS_S as FIVEBAR_TS_S  # noqa: E402
from fivebar import knee_reference  # noqa: E402
from plant import smooth_reference  # noqa: E402

P99_TARGET_US = 200.0
TICKS_TARGET_PER_S = 5000.0

# the echo's server: one recv_into until a TORQUE-sized frame is in, one send of a
# STATE-sized frame, buffers made once
ECHO_SERVER = """
import socket, sys
lsock = socket.socket()
lsock.bind(("127.0.0.1", 0))
lsock.listen(1)
print(lsock.getsockname()[1], flush=True)
conn, _ = lsock.accept()
conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
n_in, n_out = int(sys.argv[1]), int(sys.argv[2])
buf = bytearray(n_in)
view = memoryview(buf)
out = bytes(n_out)
while True:
    got = 0
    while got < n_in:
        k = conn.recv_into(view[got:] if got else buf, n_in - got)
        if not k:
            sys.exit(0)
        got += k
    conn.send(out)
"""


@contextmanager
def subprocess_server(args: list[str], port_of):
    """A server process; yields its port (``port_of`` reads it from the first line)."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        yield port_of(proc.stdout.readline())
    finally:
        proc.terminate()
        proc.wait(10)


def plant_server():
    """``gonioflow plant serve --port 0`` in its own process; yields the port."""
    cmd = [sys.executable, "-m", "gonioflow.cli", "plant", "serve", "--port", "0"]
    return subprocess_server(cmd, lambda line: int(line.rsplit(":", 1)[1]))


@contextmanager
def thread_server():
    """The plant server in a thread of this process; yields the port."""
    from gonioflow.replay.tcp import serve

    stop, ready = threading.Event(), []
    th = threading.Thread(target=serve, kwargs=dict(ready=ready.append, stop=stop,
                                                     idle_timeout_s=10.0), daemon=True)
    th.start()
    deadline = time.monotonic() + 10
    while not ready and th.is_alive() and time.monotonic() < deadline:
        time.sleep(0.005)
    try:
        if not ready:
            raise SystemExit("the plant server did not start")
        yield ready[0][1]
    finally:
        stop.set()
        th.join(5)
        if th.is_alive():
            raise SystemExit("the plant server did not stop")


def echo(n: int, n_out: int, n_in: int) -> tuple[np.ndarray, float]:
    """``n`` raw round trips (``n_out`` bytes out, ``n_in`` back): times s, round trips/s."""
    with subprocess_server([sys.executable, "-c", ECHO_SERVER, str(n_out), str(n_in)],
                           int) as port:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
            out, buf = bytes(n_out), bytearray(n_in)
            view = memoryview(buf)
            rtt = np.empty(n)
            clock = time.perf_counter
            start = clock()
            for i in range(n):
                t0 = clock()
                s.send(out)
                got = 0
                while got < n_in:
                    k = s.recv_into(view[got:] if got else buf, n_in - got)
                    if not k:
                        raise SystemExit("the echo server closed the connection")
                    got += k
                rtt[i] = clock() - t0
            return rtt, n / (clock() - start)


def tcp_replay(port: int, run, ts: float):
    """The replay against the plant server at ``port``: result, round trips s, ticks/s."""
    from gonioflow.replay.tcp import TcpPlant

    with TcpPlant("127.0.0.1", port, timeout_s=10, ts_s=ts) as plant:
        start = time.perf_counter()
        result = run(plant)
        took = time.perf_counter() - start
        rtt = np.asarray(plant.round_trip_s)
    return result, rtt, rtt.size / took


def fivebar_tcp_replay(port: int, model, ref):
    """The five-bar replay, tick by tick against the server at ``port``: as tcp_replay."""
    from gonioflow.replay.tcp import TcpFiveBarPlant
    from gonioflow.sim.fivebar_plant import replay_fivebar_stepped

    plant = TcpFiveBarPlant("127.0.0.1", port, model, ts_s=FIVEBAR_TS_S, timeout_s=10)
    try:
        start = time.perf_counter()
        result = replay_fivebar_stepped(plant, model, *ref, ts_s=FIVEBAR_TS_S)
        took = time.perf_counter() - start
    finally:
        plant.close()
    rtt = np.asarray(plant.round_trip_s)
    return result, rtt, rtt.size / took


def verdict(ok: bool) -> str:
    """``met`` or ``NOT met``."""
    return "met" if ok else "NOT met"


def figures(rtts: list[np.ndarray], rates: list[float]) -> dict:
    """Per run p50, p99, max (us) and rate; the medians over the runs."""
    p50 = [float(np.percentile(r, 50)) * 1e6 for r in rtts]
    p99 = [float(np.percentile(r, 99)) * 1e6 for r in rtts]
    return {"p50": statistics.median(p50), "p99": statistics.median(p99), "p99_runs": p99,
            "max": max(float(r.max()) for r in rtts) * 1e6, "rate": statistics.median(rates),
            "rates": rates}


def line(name: str, f: dict, unit: str = "ticks/s") -> str:
    runs = ", ".join(f"{v:.0f}" for v in f["p99_runs"])
    return (f"{name}: p50 {f['p50']:.1f} us, p99 {f['p99']:.1f} us (runs: {runs}), "
            f"max {f['max']:.0f} us; {f['rate']:.0f} {unit}")


def main() -> None:
    """Time the replay over TCP against its floors; print the figures and the targets."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="reference length, s")
    parser.add_argument("--runs", type=int, default=3, help="runs of each, alternating")
    args = parser.parse_args()

    from gonioflow.replay import SimPlant, Supervisor, replay
    from gonioflow.replay import protocol as proto
    from gonioflow.sim import ComputedTorqueController, NukawaModel
    from gonioflow.sim.integrate import DEFAULT_TS_S

    model = NukawaModel.table1()
    ts = DEFAULT_TS_S
    q, dq, ddq = smooth_reference(args.seconds, ts)
    t = np.arange(q.shape[0]) * ts
    n_ticks = q.shape[0] - 1

    def run(plant):
        return replay(t, q, dq, ddq, plant=plant, controller=ComputedTorqueController(model),
                      supervisor=Supervisor(None))

    local = run(SimPlant(model))  # compiles or loads the compiled loop
    sizes = (proto.TORQUE_FRAME.size, proto.STATE_FRAME.size)
    raw = {"echo": ([], []), "process": ([], []), "thread": ([], []),
           "fb process": ([], []), "fb thread": ([], [])}
    local_s, same = [], True

    from gonioflow.sim.fivebar_model import FiveBarModel
    from gonioflow.sim.fivebar_plant import FiveBarPlant, replay_fivebar, replay_fivebar_stepped

    fb_model = FiveBarModel.table2(0.458, 0.386, 70.0)
    fb_ref = knee_reference(fb_model, args.seconds)
    fb_ticks = fb_ref[0].shape[0] - 1
    fb_local = replay_fivebar(fb_model, *fb_ref, ts_s=FIVEBAR_TS_S)  # compiled, or loaded
    fb_same = True
    fb_s = {"loop": [], "numba": [], "python": []}

    def fb_run(engine):
        plant = FiveBarPlant(fb_model, fb_ref[0][0], ts_s=FIVEBAR_TS_S, engine=engine)
        start = time.perf_counter()
        r = replay_fivebar_stepped(plant, fb_model, *fb_ref, ts_s=FIVEBAR_TS_S, engine=engine)
        fb_s[engine].append(time.perf_counter() - start)
        return r

    def fb_equal(r):
        return r.lost is None and all(np.array_equal(getattr(fb_local, k), getattr(r, k))
                                      for k in ("q", "dq", "tau", "saturated"))

    with plant_server() as port:
        # the server's first five-bar session loads its compiled step: not timed
        fivebar_tcp_replay(port, fb_model, [r[:3] for r in fb_ref])
        for _ in range(args.runs):
            rtt, rate = echo(n_ticks, *sizes)
            raw["echo"][0].append(rtt)
            raw["echo"][1].append(rate)
            start = time.perf_counter()
            run(SimPlant(model))
            local_s.append(time.perf_counter() - start)
            for where, ctx in (("process", None), ("thread", thread_server)):
                if ctx is None:
                    remote, rtt, rate = tcp_replay(port, run, ts)
                else:
                    with ctx() as tport:
                        remote, rtt, rate = tcp_replay(tport, run, ts)
                same &= remote.completed and all(
                    np.array_equal(getattr(local, k), getattr(remote, k))
                    for k in ("q", "dq", "tau", "saturated"))
                raw[where][0].append(rtt)
                raw[where][1].append(rate)
            start = time.perf_counter()
            replay_fivebar(fb_model, *fb_ref, ts_s=FIVEBAR_TS_S)
            fb_s["loop"].append(time.perf_counter() - start)
            fb_same &= fb_equal(fb_run("numba")) and fb_equal(fb_run("python"))
            for where, ctx in (("fb process", None), ("fb thread", thread_server)):
                if ctx is None:
                    remote, rtt, rate = fivebar_tcp_replay(port, fb_model, fb_ref)
                else:
                    with ctx() as tport:
                        remote, rtt, rate = fivebar_tcp_replay(tport, fb_model, fb_ref)
                fb_same &= fb_equal(remote)
                raw[where][0].append(rtt)
                raw[where][1].append(rate)
    floor, proc, thread = (figures(*raw[k]) for k in ("echo", "process", "thread"))
    fb_proc, fb_thread = (figures(*raw[k]) for k in ("fb process", "fb thread"))
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"reference: {args.seconds:g} s smooth leg press, {n_ticks} ticks at Ts = {ts:g} s; "
          f"{args.runs} runs of each, alternating; load average {load}; traces over TCP "
          f"identical to the in-process one: {same}")
    print(line(f"floor, raw loopback echo between two processes ({sizes[0]} B out, "
               f"{sizes[1]} B back)", floor, "round trips/s"))
    best = min(local_s)
    print(f"in-process replay (SimPlant): best {best * 1e3:.1f} ms, "
          f"{best / n_ticks * 1e6:.2f} us a tick, {n_ticks / best:.0f} ticks/s")
    print(line("TCP replay, server in its own process (gonioflow plant serve)", proc)
          + f"; {proc['p50'] / floor['p50']:.1f}x the floor's p50")
    print(line("TCP replay, server in a thread of this process", thread))
    print(f"target (issue 17), TCP replay against its own process: p99 < {P99_TARGET_US:g} us: "
          f"{verdict(proc['p99'] < P99_TARGET_US)}; > {TICKS_TARGET_PER_S:g} ticks/s: "
          f"{verdict(proc['rate'] > TICKS_TARGET_PER_S)} (the floor's p99: "
          f"{floor['p99']:.0f} us)")
    print(f"five-bar: {args.seconds:g} s knee exercise, {fb_ticks} ticks at Ts = "
          f"{FIVEBAR_TS_S:g} s; traces over TCP and stepped in process identical to "
          f"replay_fivebar's: {fb_same}")
    print(line("five-bar TCP replay, server in its own process", fb_proc)
          + f"; {fb_proc['p50'] / floor['p50']:.1f}x the floor's p50")
    print(line("five-bar TCP replay, server in a thread of this process", fb_thread))
    for name, key in (("in-process loop (replay_fivebar, compiled)", "loop"),
                      ("stepped on FiveBarPlant, compiled", "numba"),
                      ("  baseline, stepped on FiveBarPlant, python engine", "python")):
        best = min(fb_s[key])
        print(f"five-bar {name}: best {best * 1e3:.1f} ms, {best / fb_ticks * 1e6:.2f} us a "
              f"tick, {fb_ticks / best:.0f} ticks/s")


if __name__ == "__main__":
    main()
