"""Benchmark: ingest of a 10-minute, six-channel, 1 kHz OpenSignals text file (600,000 rows).

Prints the time and peak memory of ``gonioflow.ingest.read_recording`` and the ratios against
two baselines run in the same process on the same file:

- one ``numpy.loadtxt`` pass over the file (what a careful script does);
- re-reading the file once per channel (what some existing readers do).

Targets (issue 2): under 0.5 s; no slower than one loadtxt pass (twice as fast is the aim);
at least 5x faster than re-reading the file once per channel (six analog channels, each a
``loadtxt(usecols=[c])`` pass); peak memory under 5x the samples' own size (rows x columns x 8
bytes, nSeq and DI included), measured as the resident-memory increase of one read in a fresh
process (tracemalloc alone misses pandas' C buffers).

Run: ``python bench/ingest.py [--rows N] [--repeat K]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np


def make_file(path: Path, rows: int, seed: int = 1) -> int:
    """Write a biosignalsplux-style text file with six GONIO channels; return its column count."""
    rng = np.random.default_rng(seed)
    labels = ["hip_fe", "hip_aa", "knee_fe", "knee_2", "ankle_fe", "ankle_2"]
    header = {"00:07:80:00:00:01": {
        "sensor": ["GONIO"] * 6, "device name": "00:07:80:00:00:01",
        "column": ["nSeq", "DI", *labels], "sync interval": 2, "time": "10:0:0.0",
        "comments": "", "channels": list(range(1, 7)), "mode": 0, "digital IO": [0, 1],
        "firmware version": 772, "device": "biosignalsplux", "position": 0,
        "sampling rate": 1000, "label": labels, "resolution": [16] * 6, "date": "2026-1-1",
        "special": [{}] * 6}}
    t = np.arange(rows) / 1000.0
    angles = 30000 + 8000 * np.sin(2 * np.pi * 0.3 * t[:, None] + np.arange(6))
    chans = np.clip(np.round(angles + rng.normal(0, 20, (rows, 6))), 0, 65535).astype(np.int64)
    di = ((t % 10.0) < 0.2).astype(np.int64)
    data = np.column_stack([np.arange(rows), di, chans])
    with path.open("w") as fh:
        fh.write(f"# OpenSignals Text File Format\n# {json.dumps(header)}\n# EndOfHeader\n")
        np.savetxt(fh, data, fmt="%d", delimiter="\t", newline="\t\n")
    return data.shape[1]


def measure(fn, repeat: int) -> tuple[float, int]:
    """Best wall time of ``repeat`` runs, and the peak traced memory of one run."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best, peak


RSS_PROBE = """
import resource, sys
import pandas  # imported before the baseline: its import is not the read's memory
from gonioflow.ingest import read_recording
def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize()
before = rss()
read_recording(sys.argv[1])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - before)
"""


def peak_rss_increase(path: Path) -> int:
    """Peak resident memory added by one read, in a fresh process (counts C allocations too)."""
    out = subprocess.run([sys.executable, "-c", RSS_PROBE, str(path)], capture_output=True,
                         text=True, check=True)
    return int(out.stdout.strip())


def main() -> None:
    """Generate the file, run the three readers, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=600_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    from gonioflow.ingest import read_recording

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.txt"
        n_cols = make_file(path, args.rows)
        own_bytes = args.rows * n_cols * 8
        print(f"file: {args.rows} rows x {n_cols} columns, {path.stat().st_size / 1e6:.1f} MB; "
              f"samples' own size {own_bytes / 1e6:.1f} MB")

        def ours():
            return read_recording(path)

        def loadtxt_once():
            return np.loadtxt(path, dtype=np.int64, comments="#", delimiter="\t",
                              usecols=range(n_cols))

        def per_channel():  # once per analog channel; nSeq and DI dropped, as such readers do
            return [np.loadtxt(path, dtype=np.int64, comments="#", delimiter="\t", usecols=[c])
                    for c in range(2, n_cols)]

        rss = peak_rss_increase(path)  # first, in a fresh process
        rec = ours()
        assert rec.devices[0].n_rows == args.rows
        np.testing.assert_array_equal(rec.devices[0].samples, loadtxt_once()[:, 2:])

        t_ours, m_ours = measure(ours, args.repeat)
        t_load, m_load = measure(loadtxt_once, args.repeat)
        t_chan, _ = measure(per_channel, 1)
        print(f"gonioflow read_recording : {t_ours:.3f} s, peak traced {m_ours / 1e6:.1f} MB "
              f"({m_ours / own_bytes:.2f}x the samples' size), peak RSS increase "
              f"{rss / 1e6:.1f} MB ({rss / own_bytes:.2f}x)")
        print(f"numpy.loadtxt, one pass  : {t_load:.3f} s, peak {m_load / 1e6:.1f} MB")
        print(f"loadtxt once per channel : {t_chan:.3f} s")
        def verdict(ok: bool) -> str:
            return "met" if ok else "NOT met"

        r_load, r_chan = t_load / t_ours, t_chan / t_ours
        print(f"ratio loadtxt / gonioflow     : {r_load:.2f}x (target >= 1: {verdict(r_load >= 1)};"
              f" aim 2: {verdict(r_load >= 2)})")
        print(f"ratio per-channel / gonioflow : {r_chan:.2f}x (target >= 5: "
              f"{verdict(r_chan >= 5)})")
        print(f"under 0.5 s: {verdict(t_ours < 0.5)}; peak memory under 5x the samples' size: "
              f"{verdict(max(m_ours, rss) < 5 * own_bytes)} (by RSS)")
        print(f"cores available: {len(os.sched_getaffinity(0))} (the TXT reader tokenizes in "
              "threads: on one core it runs about as fast as one loadtxt pass)")
        print("times are of a warm in-process read; `gonioflow ingest` adds interpreter and "
              "import start-up (about 0.5 s) and printing")


if __name__ == "__main__":
    main()
