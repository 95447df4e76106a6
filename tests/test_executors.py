"""run_tasks: serial, a spawned process pool and Dask distributed give the same results."""

from __future__ import annotations

import contextlib
import importlib.machinery
import importlib.util
import math
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from executor_tasks import (
    exits_on_two,
    fails_on_three,
    seeded,
    sleeps,
    sleeps_and_marks,
    sys_exits_on_one,
)

from gonioflow.studies.executors import EXECUTORS, ExecutorError, run_tasks

# A second scheduler's (metrics) HTTP server finds the default port taken and says so.
pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")

TASKS = [(seed, 8 + seed % 5) for seed in range(12)]


def _same(a, b):
    assert sorted(a) == sorted(b) == list(range(len(TASKS)))
    for i in a:
        assert np.array_equal(a[i][0], b[i][0]) and a[i][1] == b[i][1], i


def _gone(pids, timeout_s=30.0):
    """Whether every process of ``pids`` has ended and been reaped (a zombie still counts)."""
    deadline = time.monotonic() + timeout_s
    while True:
        alive = []
        for pid in set(pids):
            try:
                os.kill(pid, 0)
                alive.append(pid)
            except ProcessLookupError:
                pass
        if not alive or time.monotonic() > deadline:
            return not alive
        time.sleep(0.05)


@contextlib.contextmanager
def no_new_children(timeout_s=30.0):
    """Check that the block leaves no new child process of this one behind.

    The processes are waited for (a hang guard of ``timeout_s``, not a measurement)."""
    before = {p.pid for p in multiprocessing.active_children()}
    yield
    deadline = time.monotonic() + timeout_s
    while True:
        new = [p for p in multiprocessing.active_children() if p.pid not in before]
        if not new or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert not new, f"child processes left behind: {new}"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Counted:
    """A lazy task list that counts how many tasks were taken from it."""

    def __init__(self, tasks):
        self.tasks, self.taken = list(tasks), 0

    def __iter__(self):
        for task in self.tasks:
            self.taken += 1
            yield task


@pytest.fixture(scope="module")
def serial_results():
    return dict(run_tasks(seeded, TASKS, executor="serial"))


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def _scheduler_drains(cluster, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while cluster.scheduler.tasks and time.monotonic() < deadline:
        time.sleep(0.05)
    return not cluster.scheduler.tasks


# --- same results everywhere ----------------------------------------------------------------


def test_serial_runs_in_order(serial_results):
    assert [i for i, _ in run_tasks(seeded, TASKS, executor="serial")] == list(range(12))
    assert serial_results[5][1] == seeded(TASKS[5])[1]


def test_process_pool_gives_the_serial_results(serial_results):
    with no_new_children():
        _same(dict(run_tasks(seeded, TASKS, executor="process", workers=2)), serial_results)


def test_dask_local_cluster_gives_the_serial_results(serial_results):
    pytest.importorskip("distributed")
    with no_new_children():  # the LocalCluster's worker processes are gone afterwards
        _same(dict(run_tasks(seeded, TASKS, executor="dask", dask_local=2)), serial_results)


def test_dask_existing_scheduler_gives_the_serial_results(serial_results, cluster):
    _same(dict(run_tasks(seeded, TASKS, executor="dask", scheduler=cluster.scheduler_address)),
          serial_results)
    assert len(cluster.scheduler_info["workers"]) == 2  # the cluster is still there
    assert _scheduler_drains(cluster)  # and holds no results any more


def test_empty_and_lazy_task_lists():
    for executor, kw in [("serial", {}), ("process", {"workers": 2})]:
        assert list(run_tasks(seeded, [], executor=executor, **kw)) == []
        lazy = ((seed, 3) for seed in range(3))
        assert sorted(i for i, _ in run_tasks(seeded, lazy, executor=executor, **kw)) == [0, 1, 2]
    if importlib.util.find_spec("distributed") is not None:
        with no_new_children(timeout_s=0):  # no cluster started for nothing
            assert list(run_tasks(seeded, [], executor="dask", dask_local=2)) == []


# --- failures ---------------------------------------------------------------------------------


@pytest.mark.parametrize("executor", ["serial", "process", "dask"])
def test_a_raising_task_names_its_index_and_exception(executor, request):
    kw = {"serial": {}, "process": {"workers": 2}}.get(executor)
    if kw is None:
        kw = {"scheduler": request.getfixturevalue("cluster").scheduler_address}
    with (no_new_children(),
          pytest.raises(ExecutorError, match=r"^task 3 raised ValueError: cannot take 3$") as e):
        list(run_tasks(fails_on_three, range(40), executor=executor, **kw))
    assert e.value.index == 3
    assert isinstance(e.value.__cause__, ValueError)
    if executor == "dask":
        assert _scheduler_drains(request.getfixturevalue("cluster"))  # pending ones cancelled


def test_a_dying_worker_process_is_an_executor_error():
    with no_new_children(), pytest.raises(ExecutorError, match="worker process died") as e:
        list(run_tasks(exits_on_two, range(6), executor="process", workers=2))
    assert e.value.index in (None, 2) and "2" in str(e.value)


def test_a_task_calling_sys_exit_is_an_executor_error_naming_it():
    with no_new_children(), pytest.raises(ExecutorError) as e:
        list(run_tasks(sys_exits_on_one, range(4), executor="process", workers=2))
    assert e.value.index == 1 and "SystemExit" in str(e.value)


def test_a_scheduler_without_workers_is_an_executor_error_not_a_hang():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=None) as empty:
        # the 1 s connect timeout is what ended the wait (not a hang), and the message says so
        with pytest.raises(ExecutorError, match=r"has no workers \(none joined within 1 s"):
            list(run_tasks(seeded, TASKS, executor="dask", scheduler=empty.scheduler_address,
                           connect_timeout_s=1.0))


def test_an_unreachable_scheduler_is_an_executor_error_naming_it():
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(ExecutorError,
                       match=f"cannot reach the Dask scheduler at {address} within 1 s"):
        list(run_tasks(seeded, TASKS, executor="dask", scheduler=address, connect_timeout_s=1.0))


# --- stopping early -------------------------------------------------------------------------


def test_closing_the_generator_cancels_the_rest_and_ends_the_workers(tmp_path):
    tasks = Counted([(0.1, str(tmp_path))] + [(30, str(tmp_path))] * 100)
    with no_new_children():
        gen = run_tasks(sleeps_and_marks, tasks, executor="process", workers=2)
        _, pid = next(gen)
        assert tasks.taken <= 3 * 2  # at most 2 * workers in flight, plus those just finished
        taken = tasks.taken
        gen.close()  # 30 s tasks are running: abandoned, not waited for
    assert tasks.taken == taken  # no new task once the consumer stopped
    assert _gone([pid], timeout_s=0)  # the worker process is gone (and reaped)
    assert len(list(tmp_path.iterdir())) == 1  # only the 0.1 s task ran to its end


def test_breaking_out_of_the_loop_while_tasks_run_is_prompt(tmp_path):
    tasks = [(0.1, str(tmp_path))] + [(30, str(tmp_path))] * 5
    with no_new_children(), contextlib.closing(
            run_tasks(sleeps_and_marks, tasks, executor="process", workers=2)) as gen:
        for _ in gen:
            break  # a 30 s task is running: it is abandoned, not waited for
    assert len(list(tmp_path.iterdir())) == 1  # no 30 s task ran to its end


def _interrupt_soon():
    threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name == "nt", reason="POSIX signals")
def test_ctrl_c_propagates_and_shuts_the_pool_down():
    pids = []
    tasks = Counted([0.2] * 200)
    with no_new_children(), pytest.raises(KeyboardInterrupt):
        for i, pid in run_tasks(sleeps, tasks, executor="process", workers=2):
            pids.append(pid)
            if i == 0:
                _interrupt_soon()  # delivered to this (main) thread while it waits for results
    assert len(pids) < 200 and tasks.taken < 200  # the rest of the tasks never started
    assert pids and _gone(pids, timeout_s=0)


@pytest.mark.skipif(os.name == "nt", reason="POSIX signals")
def test_ctrl_c_with_dask_cancels_the_tasks_on_the_cluster(cluster):
    with pytest.raises(KeyboardInterrupt):
        for i, _ in run_tasks(sleeps, [0.2] * 200, executor="dask",
                              scheduler=cluster.scheduler_address):
            if i == 0:
                _interrupt_soon()
    assert _scheduler_drains(cluster)


def test_closing_a_dask_run_early_cancels_its_tasks(cluster):
    tasks = Counted([0.2] * 100)
    gen = run_tasks(sleeps, tasks, executor="dask", scheduler=cluster.scheduler_address)
    next(gen)
    assert tasks.taken <= 2 * 2 + 1  # 2 * the cluster's threads in flight
    gen.close()
    assert _scheduler_drains(cluster)


def test_closing_a_dask_local_run_early_closes_its_cluster(tmp_path):
    pytest.importorskip("distributed")
    tasks = [(0.2, str(tmp_path))] + [(30, str(tmp_path))] * 10
    with no_new_children():
        gen = run_tasks(sleeps_and_marks, tasks, executor="dask", dask_local=2)
        next(gen)
        gen.close()  # a 30 s task is running on a worker: it is not waited for
    assert len(list(tmp_path.iterdir())) == 1  # no 30 s task ran to its end


# --- arguments ------------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"executor": "threads"}, "unknown executor 'threads'"),
    ({"executor": "process", "workers": 0}, "workers must be an integer of at least 1"),
    ({"executor": "process", "workers": 1.5}, "workers must be an integer"),
    ({"executor": "process", "workers": True}, "workers must be an integer"),
    ({"executor": "serial", "workers": 2}, "workers applies to executor 'process' only"),
    ({"executor": "dask", "workers": 2, "dask_local": 2}, "use dask_local=N"),
    ({"executor": "process", "scheduler": "tcp://h:8786"}, "scheduler applies to executor 'dask'"),
    ({"executor": "serial", "dask_local": 2}, "dask_local applies to executor 'dask'"),
    ({"executor": "dask", "dask_local": 0}, "dask_local must be an integer of at least 1"),
    ({"executor": "dask", "scheduler": ""}, "scheduler must be an address"),
])
def test_bad_arguments_are_value_errors_at_the_call(kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_tasks(seeded, TASKS, **kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"scheduler": "tcp://h:8786", "dask_local": 2}, "exactly one of .* got both"),
    ({}, "exactly one of .* got neither"),
    ({"scheduler": "nonsense"}, "bad Dask scheduler address 'nonsense'"),
    ({"scheduler": "udp://h:8786"}, "unknown address scheme 'udp'"),
])
def test_bad_dask_arguments(kwargs, message):
    pytest.importorskip("distributed")
    with pytest.raises(ValueError, match=message):
        run_tasks(seeded, TASKS, executor="dask", **kwargs)


def test_fn_must_be_callable_and_for_processes_picklable():
    with pytest.raises(ValueError, match="fn must be callable"):
        run_tasks(42, TASKS, executor="serial")
    with pytest.raises(ValueError, match="must pickle"):
        run_tasks(lambda t: t, TASKS, executor="process")
    assert list(run_tasks(lambda t: t, [7], executor="serial")) == [(0, 7)]


def test_nothing_starts_before_the_first_result_is_asked_for():
    before = multiprocessing.active_children()
    gen = run_tasks(sleeps, [0.1] * 4, executor="process", workers=2)
    assert multiprocessing.active_children() == before  # no pool yet
    gen.close()  # never started: nothing to shut down
    assert EXECUTORS == ("serial", "process", "dask")
    assert math.isclose(dict(run_tasks(math.sqrt, [4.0], executor="process"))[0], 2.0)


# --- a function the workers cannot import -------------------------------------------------


def square_here(x):
    """Defined in this test module, imported as ``tests.test_executors``: no worker can."""
    return x * x


def _importable_by_workers(module_name):
    return importlib.machinery.PathFinder.find_spec(module_name.split(".")[0]) is not None


@pytest.mark.skipif(_importable_by_workers(__name__), reason="this module is importable")
def test_a_function_workers_cannot_import_is_an_executor_error_not_a_hang(cluster):
    with pytest.raises(ExecutorError, match="the Dask workers cannot load 'square_here'"):
        list(run_tasks(square_here, [1, 2], executor="dask", scheduler=cluster.scheduler_address))
    with no_new_children(), pytest.raises(ExecutorError, match="worker process died"):
        list(run_tasks(square_here, [1, 2], executor="process", workers=1))
    assert list(run_tasks(square_here, [3], executor="serial")) == [(0, 9)]


def test_dask_is_imported_only_for_the_dask_executor():
    # A fresh interpreter where importing distributed fails, as when it is not installed.
    code = textwrap.dedent("""
        import sys
        sys.modules["distributed"] = None  # import distributed: ImportError
        from gonioflow.studies.executors import ExecutorError, run_tasks
        assert list(run_tasks(abs, [-1], executor="serial")) == [(0, 1)]
        assert "dask" not in sys.modules
        try:
            run_tasks(abs, [1], executor="dask", dask_local=1)
        except ExecutorError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == "Dask is not installed: pip install 'gonioflow[dask]'"


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie waiting for a reaper."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("kind", ["process", "dask"])
def test_workers_exit_when_the_main_process_is_killed(kind, tmp_path):
    """SIGKILL of the main process (no shutdown possible) leaves no worker running."""
    if kind == "dask":
        pytest.importorskip("distributed")
    options = "executor='process', workers=2" if kind == "process" else \
        "executor='dask', dask_local=2"
    script = (
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from gonioflow.studies.executors import run_tasks\n"
        "import executor_tasks\n"
        "if __name__ == '__main__':\n"
        f"    for _ in run_tasks(executor_tasks.writes_pid_then_sleeps, [{str(tmp_path)!r}] * 2,"
        f" {options}):\n"
        "        pass\n")
    main = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):  # up to about a minute for two workers to start their task
            pids = [int(p.stem) for p in tmp_path.glob("*.pid")]
            if len(pids) == 2 or main.poll() is not None:
                break
            time.sleep(0.1)
        assert main.poll() is None and len(pids) == 2, "the workers never started their task"
        parents = {int((tmp_path / f"{pid}.pid").read_text()) for pid in pids}
        assert parents == {main.pid}  # they are the main process's own children
        main.send_signal(signal.SIGKILL)
        main.wait()
        for _ in range(100):  # the watchdog polls every 0.25 s: a few seconds at most
            if not any(_alive(pid) for pid in pids):
                break
            time.sleep(0.1)
        assert not [pid for pid in pids if _alive(pid)], "orphaned workers still running"
    finally:
        if main.poll() is None:
            main.kill()
        for p in tmp_path.glob("*.pid"):
            with contextlib.suppress(ProcessLookupError, ValueError):
                os.kill(int(p.stem), signal.SIGKILL)
