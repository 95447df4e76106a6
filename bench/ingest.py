"""Benchmark: ingest of a 10-minute, six-channel, 1 kHz OpenSignals text file (600,000 rows).

Every figure is printed next to ``numpy.loadtxt`` (one pass over the same file, what a careful
script does) measured in the same run:

- parse time, in process (best of ``--repeat``, the readers interleaved): the tokenizer alone
  (``gonioflow.ingest._tokenize.int_rows``, and the general pandas reader it replaced, still
  there for bodies outside its grammar), ``parse_recording`` on the file's bytes, and
  ``read_recording`` on its path (it also reads the file and hashes it, as loadtxt reads it);
- whole process: ``gonioflow ingest FILE`` against ``python -c "numpy.loadtxt(FILE)"``, both
  fresh interpreters (best of ``--repeat``);
- peak memory: the resident-memory increase of one ``read_recording`` in a fresh process
  (tracemalloc misses C buffers), against the samples' own size (rows x columns x 8 bytes, nSeq
  and DI included) and against one loadtxt in a fresh process.

Targets (issue 17, item 4): ingest <= 0.5x numpy.loadtxt; peak memory <= 2x the samples' size.
Issue 2's figures are printed too: re-reading the file once per channel (six ``loadtxt``
passes, what some existing readers do), target >= 5x slower than gonioflow.

A second file with the same rows written at random widths (leading zeros, so the values are
equal but no two rows share a layout) times the tokenizer's general path, the worst case for it.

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
from pathlib import Path

import numpy as np


def make_file(path: Path, rows: int, seed: int = 1, *, ragged: bool = False) -> int:
    """Write a biosignalsplux-style text file with six GONIO channels; return its column count.

    ``ragged``: each value padded with 0 to 2 leading zeros at random (the same values).
    """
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
        if not ragged:
            np.savetxt(fh, data, fmt="%d", delimiter="\t", newline="\t\n")
        else:
            pads = rng.integers(0, 3, data.shape)
            for block in range(0, rows, 50_000):
                fh.write("".join(
                    "\t".join("0" * p + str(v) for v, p in zip(row, pad, strict=True)) + "\t\n"
                    for row, pad in zip(data[block:block + 50_000].tolist(),
                                        pads[block:block + 50_000].tolist(), strict=True)))
    return data.shape[1]


def best_times(fns: dict, repeat: int) -> dict[str, float]:
    """Best wall time of each function over ``repeat`` rounds, the functions interleaved."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeat):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


RSS_PROBE = """
import sys
def status(key):  # resident memory now (VmRSS) or at its peak (VmHWM), in bytes
    with open("/proc/self/status") as fh:
        return next(int(ln.split()[1]) * 1024 for ln in fh if ln.startswith(key))
import numpy as np
if sys.argv[2] == "gonioflow":
    import gonioflow.ingest.opensignals_txt  # imported before the baseline: code is not data
    from gonioflow.ingest import read_recording
    def read():
        read_recording(sys.argv[1])
else:
    def read():
        np.loadtxt(sys.argv[1], dtype=np.int64, comments="#", delimiter="\\t",
                   usecols=range(int(sys.argv[3])))
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")  # the peak (VmHWM) from now on: not the parent's, inherited through fork
before = status("VmRSS")
read()
print(status("VmHWM") - before)
"""


def peak_rss_increase(path: Path, reader: str, n_cols: int) -> int:
    """Peak resident memory added by one read, in a fresh process (counts C allocations too)."""
    out = subprocess.run([sys.executable, "-c", RSS_PROBE, str(path), reader, str(n_cols)],
                         capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


def whole_process(argvs: dict[str, list[str]], repeat: int) -> dict[str, float]:
    """Best wall time of a fresh process running each ``argv``, the commands interleaved.

    Each runs once untimed first, with ``PYTHONDONTWRITEBYTECODE`` unset, so that every module
    is timed from its bytecode cache, as after ``pip install`` (which compiles it).
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    for argv in argvs.values():
        subprocess.run(argv, check=True, capture_output=True, env=env)
    best = dict.fromkeys(argvs, float("inf"))
    for _ in range(repeat):
        for name, argv in argvs.items():
            start = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True, env=env)
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def verdict(ok: bool) -> str:
    """The word for a target."""
    return "met" if ok else "NOT met"


def body_span(data: bytes) -> tuple[int, int]:
    """Where the rows are: after '# EndOfHeader', up to the last digit."""
    start = data.index(b"\n", data.index(b"# EndOfHeader")) + 1
    return start, len(data.rstrip(b" \t\r\n"))


def main() -> None:
    """Generate the files, run the readers, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=600_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    from gonioflow.ingest import parse_recording, read_recording
    from gonioflow.ingest._tokenize import int_rows
    from gonioflow.ingest.opensignals_txt import _parse_rows_general

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.txt"
        n_cols = make_file(path, args.rows)
        own_bytes = args.rows * n_cols * 8
        data = path.read_bytes()
        file_bytes = len(data)
        start, stop = body_span(data)
        print(f"file: {args.rows} rows x {n_cols} columns, {len(data) / 1e6:.1f} MB; samples' "
              f"own size {own_bytes / 1e6:.1f} MB; {len(os.sched_getaffinity(0))} CPUs, load "
              f"average {os.getloadavg()[0]:.1f} at the start")

        def loadtxt(p: Path = path):
            return np.loadtxt(p, dtype=np.int64, comments="#", delimiter="\t",
                              usecols=range(n_cols))

        rows = loadtxt()
        rec = read_recording(path)
        np.testing.assert_array_equal(rec.devices[0].samples, rows[:, 2:])
        np.testing.assert_array_equal(int_rows(data, start, stop, n_cols), rows.T)
        rss = peak_rss_increase(path, "gonioflow", n_cols)
        rss_loadtxt = peak_rss_increase(path, "loadtxt", n_cols)

        t = best_times({
            "loadtxt": loadtxt,
            "tokenizer": lambda: int_rows(data, start, stop, n_cols),
            "general (pandas)": lambda: _parse_rows_general(data, start, stop, n_cols, 4, "b"),
            "parse_recording": lambda: parse_recording(data, source="bench.txt"),
            "read_recording": lambda: read_recording(path),
        }, args.repeat)
        t_chan = best_times({"per channel": lambda: [
            np.loadtxt(path, dtype=np.int64, comments="#", delimiter="\t", usecols=[c])
            for c in range(2, n_cols)]}, 1)["per channel"]
        exe = Path(sys.executable).with_name("gonioflow")
        w = whole_process({
            "ours": [str(exe), "ingest", str(path)],
            "loadtxt": [sys.executable, "-c", "import sys, numpy; numpy.loadtxt(sys.argv[1], "
                        "dtype=numpy.int64, comments='#', delimiter='\\t', "
                        f"usecols=range({n_cols}))", str(path)],
            "numpy": [sys.executable, "-c", "import numpy"],
        }, args.repeat)
        w_ours, w_load, w_numpy = w["ours"], w["loadtxt"], w["numpy"]

        ragged = Path(tmp) / "ragged.txt"
        make_file(ragged, args.rows, ragged=True)
        rdata = ragged.read_bytes()
        rstart, rstop = body_span(rdata)
        np.testing.assert_array_equal(int_rows(rdata, rstart, rstop, n_cols), rows.T)
        r = best_times({"loadtxt": lambda: loadtxt(ragged),
                        "tokenizer": lambda: int_rows(rdata, rstart, rstop, n_cols),
                        "read_recording": lambda: read_recording(ragged)}, args.repeat)

    load = t["loadtxt"]
    print(f"\nin process, best of {args.repeat}        time    / numpy.loadtxt ({load:.3f} s)")
    for name in ("tokenizer", "general (pandas)", "parse_recording", "read_recording"):
        print(f"  {name:<28} {t[name]:7.3f} s  {t[name] / load:5.2f}x")
    print(f"  {'loadtxt once per channel':<28} {t_chan:7.3f} s  {t_chan / load:5.2f}x")
    print(f"whole process, best of {args.repeat}\n  gonioflow ingest FILE        {w_ours:7.3f} s  "
          f"{w_ours / w_load:5.2f}x   (python -c numpy.loadtxt: {w_load:.3f} s; python -c "
          f"'import numpy' alone: {w_numpy:.3f} s)")
    print(f"peak memory (resident increase of one read, fresh process)\n"
          f"  read_recording               {rss / 1e6:7.1f} MB  {rss / own_bytes:5.2f}x the "
          f"samples' size   (numpy.loadtxt: {rss_loadtxt / 1e6:.1f} MB, "
          f"{rss_loadtxt / own_bytes:.2f}x)\n  of which the file's bytes, held while it is "
          f"parsed: {file_bytes / 1e6:.1f} MB; the rest {(rss - file_bytes) / own_bytes:.2f}x")
    print(f"every value at a random width (no two rows alike: the tokenizer's general path)\n"
          f"  tokenizer {r['tokenizer']:.3f} s, read_recording {r['read_recording']:.3f} s; "
          f"numpy.loadtxt {r['loadtxt']:.3f} s ({r['tokenizer'] / r['loadtxt']:.2f}x, "
          f"{r['read_recording'] / r['loadtxt']:.2f}x)")
    ratio = t["read_recording"] / load
    print("\ntargets (issue 17, item 4)")
    print(f"  read_recording <= 0.5x numpy.loadtxt: {ratio:.2f}x, {verdict(ratio <= 0.5)} "
          f"(parse_recording {t['parse_recording'] / load:.2f}x, the tokenizer "
          f"{t['tokenizer'] / load:.2f}x)")
    print(f"  whole process <= 0.5x: {w_ours / w_load:.2f}x, {verdict(w_ours <= 0.5 * w_load)} "
          "(both start an interpreter and import numpy; gonioflow also imports its CLI)")
    print(f"  peak memory <= 2x the samples' size: {rss / own_bytes:.2f}x, "
          f"{verdict(rss <= 2 * own_bytes)} (the file's bytes, the samples, the sample index "
          "and the temporaries of the counter and event checks at once)")
    print(f"issue 2: once per channel / gonioflow = {t_chan / t['read_recording']:.1f}x, target "
          f">= 5: {verdict(t_chan >= 5 * t['read_recording'])}")


if __name__ == "__main__":
    main()
