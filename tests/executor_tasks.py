"""Task functions for tests/test_executors.py, importable by spawned workers (pythonpath).

Test modules are imported as ``tests.<name>`` (``--import-mode=importlib``), a name a spawned
worker process cannot import; this module is imported as ``executor_tasks`` from ``tests/``.
"""

from __future__ import annotations

import os
import time

import numpy as np


def seeded(task):
    """A deterministic computation seeded per task: a symmetric matrix's eigenvalues, a norm."""
    seed, n = task
    a = np.random.default_rng(seed).standard_normal((n, n))
    return np.linalg.eigvalsh(a + a.T), float(np.linalg.norm(a))


def fails_on_three(x):
    if x == 3:
        raise ValueError(f"cannot take {x}")
    return x * x


def sleeps(seconds):
    time.sleep(seconds)
    return os.getpid()


def exits_on_two(x):
    if x == 2:
        os._exit(3)  # a worker that dies, as on a segfault or the OOM killer
    time.sleep(0.2)
    return x


def sys_exits_on_one(x):
    if x == 1:
        raise SystemExit(3)  # a task that calls sys.exit: an error of that task, not ours
    return x


def writes_pid_then_sleeps(folder):
    """Leave this worker's pid in ``folder``, then sleep far longer than any test waits."""
    from pathlib import Path

    (Path(folder) / f"{os.getpid()}.pid").write_text(str(os.getppid()))
    time.sleep(120)
    return os.getpid()


def writes_into_a_shared_set(task):
    """Write two files (and a removal) into a shared output set from a worker; what it wrote."""
    shared, name, fail = task
    outs = shared.outputs()
    outs.write_text(shared.root / name / "b.txt", f"{name} b, pid {os.getpid()}")
    outs.write_text(shared.root / f"{name}.txt", f"{name}, pid {os.getpid()}")
    outs.remove(shared.root / f"stale_{name}.txt")
    if fail:
        from gonioflow.errors import InputError

        raise InputError(f"{name}.txt", "refused in a worker", "line 3")
    return shared.written(outs)


def sleeps_and_marks(task):
    """Sleep ``seconds``, then leave a file in ``folder``: a task that ran to its end."""
    seconds, folder = task
    time.sleep(seconds)
    marker = os.path.join(folder, f"done-{os.getpid()}-{time.monotonic_ns()}")
    with open(marker, "w") as fh:
        fh.write(str(seconds))
    return os.getpid()
