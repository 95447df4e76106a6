"""Every benchmark of issue 17 in one run, each figure next to its baseline from the same run.

Runs, one after the other in fresh processes: ``bench/speed.py`` (in-process replay, Table 1
and subject plants, against the pure-Python float loop; the model's M + V + G against
Pinocchio or the numpy transcription; the compiled code's start-up), ``bench/sweep.py`` (the
design-range sweep, 1 and 2 workers, projected), ``bench/ingest.py`` (the 10-minute TXT against
``numpy.loadtxt``), ``bench/replay.py`` (loopback TCP) and ``gonioflow demo`` (whole process,
in a temporary folder, best of three).

Run: ``python bench/all.py [--skip NAME ...]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ["speed", "sweep", "ingest", "replay"]
DEMO_RUNS = 3  # the machine's noise: the best of three runs, each a fresh process


def main() -> None:
    """Run the benches and the demo, printing their output as it comes."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip", nargs="*", default=[], choices=[*BENCHES, "demo"])
    args = ap.parse_args()
    for name in BENCHES:
        if name in args.skip:
            continue
        print(f"== bench/{name}.py", flush=True)
        subprocess.run([sys.executable, str(HERE / f"{name}.py")], check=True)
    if "demo" not in args.skip:
        exe = Path(sys.executable).with_name("gonioflow")
        runs = []
        for _ in range(DEMO_RUNS):
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                subprocess.run([str(exe), "demo", "--output", str(Path(tmp) / "demo")],
                               check=True, capture_output=True)
                runs.append(time.perf_counter() - start)
        took = min(runs)
        print(f"== gonioflow demo (whole process, best of {DEMO_RUNS}: "
              + ", ".join(f"{t:.1f}" for t in runs) + f" s): {took:.1f} s; target < 10 s: "
              f"{'met' if took < 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
