"""Independent picklable tasks run serially, in a local process pool, or on Dask distributed.

:func:`run_tasks` calls ``fn(task)`` for each task and yields ``(index, result)`` pairs as the
tasks finish, ``index`` being the task's position in ``tasks``. It is made for design-range
sweeps: thousands of replays grouped in chunks, one chunk a task of a few seconds of CPU. The
results do not depend on the executor (``fn`` is deterministic; it is only moved elsewhere):

``"serial"``
    In this process, in order. For debugging and for tiny sweeps.
``"process"``
    A :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes (default
    ``os.cpu_count()``), started with ``"spawn"`` (never ``fork``: the caller may hold threads).
``"dask"``
    A Dask distributed cluster: an existing one (``scheduler="tcp://HOST:8786"``, reached
    within ``DASK_CONNECT_TIMEOUT_S``, left running afterwards) or a ``LocalCluster`` of
    ``dask_local`` single-threaded worker processes started for the run and closed afterwards.
    Before the first task is submitted every worker loads ``fn`` and the first task (a worker
    that cannot would otherwise hang the run). Dask is an optional dependency
    (``pip install 'gonioflow[dask]'``), imported only for this executor.

At most ``2 * workers`` tasks (``2 *`` the cluster's threads for Dask) are in flight, so a long
task list is not pickled up front and a lazy ``tasks`` iterable is consumed as the results are
taken; when the consumer stops iterating, no new task is started. A task that raises, a worker
that dies, an unreachable scheduler: :class:`ExecutorError`, after the pending tasks are
cancelled and the pool or cluster is shut down. Closing the generator (``break``,
``gen.close()``) or Ctrl-C (the ``KeyboardInterrupt`` propagates) shuts it down at once: queued
tasks are cancelled and the running ones abandoned, their worker processes ended (the pool's,
a ``dask_local`` cluster's; an existing cluster's workers drop the cancelled tasks' results).
The local workers ignore Ctrl-C (it reaches the whole process group): this process decides.
If this process dies without a word (SIGKILL, the OOM killer), every local worker (the pool's,
a ``dask_local`` cluster's) notices within a quarter of a second that it was orphaned and exits.

``fn`` must be importable by a fresh interpreter (a module-level function of an importable
module) and tasks and results must pickle. With ``"process"`` the worker processes re-import
the main module: a script calling :func:`run_tasks` needs the ``if __name__ == "__main__":``
guard. Wrap the generator in :func:`contextlib.closing` when the loop may be left early, so the
pool is shut down right there rather than when the generator is garbage collected.

Examples
--------
>>> import math
>>> sorted(run_tasks(math.factorial, [3, 4, 5], executor="process", workers=2))  # any order
[(0, 6), (1, 24), (2, 120)]
>>> sorted(run_tasks(math.factorial, [3, 4, 5], executor="dask", dask_local=2))  # doctest: +SKIP
[(0, 6), (1, 24), (2, 120)]
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import multiprocessing
import numbers
import os
import pickle
import signal
import uuid
from collections.abc import Callable, Iterable, Iterator, Sized
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from gonioflow.errors import GonioflowError

EXECUTORS = ("serial", "process", "dask")

DASK_CONNECT_TIMEOUT_S = 5.0  # an existing scheduler must answer within this
_JOIN_TIMEOUT_S = 10.0  # per worker process / manager thread, when abandoning a pool
_DASK_KILL_TIMEOUT_S = 1.0  # a local worker busy with an abandoned task is killed after 0.8 s
_MISSING_DASK = "Dask is not installed: pip install 'gonioflow[dask]'"
_ORPHAN_POLL_S = 0.25  # a local worker checks this often that the process that started it lives


def _exit_when_orphaned(parent_pid: int, poll_s: float = _ORPHAN_POLL_S) -> None:
    """In a worker: end this process as soon as ``parent_pid`` is no longer its parent.

    A parent killed by SIGKILL cannot shut its pool down; its workers are then re-parented (to
    init or a subreaper) and, unwatched, would run their tasks to the end. A daemon thread
    polls ``os.getppid()`` and calls ``os._exit`` once it changes.
    """
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(70)

    threading.Thread(target=watch, name="gonioflow-orphan-watch", daemon=True).start()


def _init_local_worker(parent_pid: int) -> None:
    """Initializer of a local worker process: ignore Ctrl-C, exit when orphaned."""
    # Ctrl-C reaches the whole foreground process group, and the parent, not each worker,
    # decides what stops (the workers are then terminated).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_when_orphaned(parent_pid)


def _init_pool_worker(parent_pid: int) -> None:
    """Initializer of a process-pool worker: as a local worker, and it exits without teardown.

    A worker that has drawn plots and run the compiled kernel spends most of a second in the
    interpreter's teardown (freeing every module's objects) once the pool is shut down, and the
    pool's shutdown waits for it. Every task's result is sent by then, so the last exit
    handler (this one, registered first) flushes the standard streams and the logging
    handlers and ends the process with ``os._exit(0)`` (the pool never reads a worker's exit
    code). A task must close the files it writes (gonioflow's do, through
    :mod:`gonioflow.atomic`): one left open loses what is still buffered.
    """
    import atexit
    import logging
    import sys

    _init_local_worker(parent_pid)

    def exit_now() -> None:
        with contextlib.suppress(Exception):
            logging.shutdown()
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(0)

    atexit.register(exit_now)


def _dask_worker_preload(parent_pid: int) -> str:
    """The text of the preload script each local Dask worker process runs at start."""
    return (f"from gonioflow.studies.executors import _init_local_worker\n"
            f"_init_local_worker({int(parent_pid)})\n")


class ExecutorError(GonioflowError, RuntimeError):
    """The tasks could not all be run: a task raised, a worker died, the scheduler is unreachable.

    Attributes
    ----------
    index : int or None
        The index (into ``tasks``) of the task that failed, None when no one task is to blame
        (the Dask scheduler could not be reached, a worker process died while several tasks
        were in flight). The original exception, where there is one, is the ``__cause__``.

    Examples
    --------
    >>> try:
    ...     list(run_tasks(int, ["1", "x"], executor="serial"))
    ... except ExecutorError as exc:
    ...     print(exc.index, "|", exc)
    1 | task 1 raised ValueError: invalid literal for int() with base 10: 'x'
    """

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.index))


def run_tasks(fn: Callable[[Any], Any], tasks: Iterable[Any], *, executor: str = "process",
              workers: int | None = None, scheduler: str | None = None,
              dask_local: int | None = None,
              connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> Iterator[tuple[int, Any]]:
    """Run ``fn(task)`` for each task; yield ``(index into tasks, result)`` as each finishes.

    The arguments are checked at the call; nothing runs (no pool or cluster is started) until
    the first result is asked for. The pairs come in completion order (in order for
    ``"serial"``); ``dict(run_tasks(...))`` is the same mapping whatever the executor.

    Parameters
    ----------
    fn : callable
        A module-level function of one argument (it and its results must pickle).
    tasks : iterable
        The tasks (each must pickle). A lazy iterable is consumed as tasks are submitted.
    executor : {"serial", "process", "dask"}
        Where the tasks run (see the module's description).
    workers : int, optional
        ``"process"`` only: the number of worker processes, default ``os.cpu_count()`` (never
        more than there are tasks, when ``tasks`` has a length).
    scheduler : str, optional
        ``"dask"`` only: the address of a running scheduler, ``"tcp://HOST:8786"``.
    dask_local : int, optional
        ``"dask"`` only, instead of ``scheduler``: start a ``LocalCluster`` of this many
        single-threaded worker processes for the run, and close it afterwards.
    connect_timeout_s : float
        ``"dask"`` with ``scheduler`` only: how long the scheduler has to answer, and then to
        have a worker (default :data:`DASK_CONNECT_TIMEOUT_S`).

    Yields
    ------
    (int, object)
        The task's index in ``tasks`` and ``fn(task)``.

    Raises
    ------
    ValueError
        Bad arguments: an unknown executor, ``workers`` or ``dask_local`` below 1, both
        ``scheduler`` and ``dask_local`` (or neither, for ``"dask"``), an option given to an
        executor it does not apply to, a malformed scheduler address, an ``fn`` that does not
        pickle (``"process"``).
    ExecutorError
        Dask is not installed (raised at the call); while iterating: a task raised (the message
        names its index and the exception's type and message), a worker process died, the
        scheduler is unreachable (the message names its address), the Dask workers cannot
        load ``fn`` or the first task.

    Examples
    --------
    >>> list(run_tasks(abs, [-2, 3, -5], executor="serial"))
    [(0, 2), (1, 3), (2, 5)]
    >>> run_tasks(abs, [1], executor="threads")
    Traceback (most recent call last):
    ...
    ValueError: unknown executor 'threads': expected one of 'serial', 'process', 'dask'
    """
    if not callable(fn):
        raise ValueError(f"fn must be callable, got {type(fn).__name__}")
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}: expected one of "
                         + ", ".join(repr(e) for e in EXECUTORS))
    workers = _check_count("workers", workers)
    dask_local = _check_count("dask_local", dask_local)
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.strip()):
        raise ValueError(f"scheduler must be an address such as 'tcp://HOST:8786', "
                         f"got {scheduler!r}")
    if executor != "process" and workers is not None:
        hint = " (for a local Dask cluster use dask_local=N)" if executor == "dask" else ""
        raise ValueError(f"workers applies to executor 'process' only, not {executor!r}{hint}")
    if executor != "dask":
        for name, value in (("scheduler", scheduler), ("dask_local", dask_local)):
            if value is not None:
                raise ValueError(f"{name} applies to executor 'dask' only, not {executor!r}")

    if executor == "serial":
        return _run_serial(fn, tasks)
    if executor == "process":
        try:
            pickle.dumps(fn)
        except Exception as exc:
            raise ValueError(f"fn must be a module-level function of an importable module for "
                             f"executor 'process' (it must pickle): {exc}") from None
        if workers is None:
            workers = os.cpu_count() or 1
        if isinstance(tasks, Sized):
            workers = max(1, min(workers, len(tasks)))
        return _run_process(fn, tasks, workers)

    if (scheduler is None) == (dask_local is None):
        raise ValueError("executor 'dask' needs exactly one of scheduler='tcp://HOST:8786' "
                         "(an existing cluster) and dask_local=N (a local cluster), got "
                         + ("both" if scheduler is not None else "neither"))
    distributed = _import_distributed()
    if scheduler is not None:
        try:
            distributed.comm.get_address_host_port(scheduler)
        except ValueError as exc:
            raise ValueError(f"bad Dask scheduler address {scheduler!r}: {exc}") from None
    return _run_dask(distributed, fn, tasks, scheduler, dask_local, float(connect_timeout_s))


def _check_count(name: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be an integer of at least 1, got {value!r}")
    return int(value)


def _failure(index: int, exc: BaseException) -> ExecutorError:
    return ExecutorError(f"task {index} raised {type(exc).__name__}: {exc}", index)


def _run_serial(fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[tuple[int, Any]]:
    for index, task in enumerate(tasks):
        try:
            result = fn(task)
        except Exception as exc:
            raise _failure(index, exc) from exc
        yield index, result


# --- process pool ----------------------------------------------------------------------------

def _run_process(fn: Callable[[Any], Any], tasks: Iterable[Any],
                 workers: int) -> Iterator[tuple[int, Any]]:
    todo = enumerate(tasks)
    first = next(todo, None)
    if first is None:
        return
    todo = itertools.chain([first], todo)
    # Workers ignore SIGINT, exit when this process dies and skip the teardown (see
    # _init_pool_worker).
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_pool_worker, initargs=(os.getpid(),))
    pending: dict[Future[Any], int] = {}
    finished = False

    def top_up() -> None:
        while len(pending) < 2 * workers:
            item = next(todo, None)
            if item is None:
                return
            index, task = item
            try:
                pending[pool.submit(fn, task)] = index
            except BrokenProcessPool as exc:
                raise ExecutorError(f"the process pool broke before task {index} could be "
                                    f"submitted: {exc}") from exc

    try:
        top_up()
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            batch = []
            for future in sorted(done, key=pending.__getitem__):
                if isinstance(future.exception(), BrokenProcessPool):
                    raise _broken_pool(future, pending)
                index = pending.pop(future)
                batch.append((index, _process_result(future, index)))
            top_up()  # before yielding, so the pool keeps busy while the consumer works
            yield from batch
        finished = True
    finally:
        _close_pool(pool, abandon=not finished)


def _process_result(future: Future[Any], index: int) -> Any:
    try:
        return future.result()
    except Exception as exc:
        raise _failure(index, exc) from exc
    except BaseException as exc:  # a task's SystemExit or KeyboardInterrupt, from its worker
        if future.done() and not future.cancelled() and future.exception() is exc:
            raise _failure(index, exc) from exc
        raise


def _broken_pool(future: Future[Any], pending: dict[Future[Any], int]) -> ExecutorError:
    # Every task running or queued fails with BrokenProcessPool: the culprit is one of them.
    lost = sorted(i for f, i in pending.items()
                  if f.done() and isinstance(f.exception(), BrokenProcessPool))
    shown = ", ".join(map(str, lost[:10])) + (", ..." if len(lost) > 10 else "")
    error = ExecutorError(
        f"a worker process died abruptly (killed, out of memory, or fn not importable by a "
        f"fresh interpreter?) while task{'s' if len(lost) > 1 else ''} {shown} "
        f"{'were' if len(lost) > 1 else 'was'} running or queued",
        lost[0] if len(lost) == 1 else None)
    error.__cause__ = future.exception()
    return error


def _close_pool(pool: ProcessPoolExecutor, *, abandon: bool) -> None:
    """Shut ``pool`` down; when abandoning it, cancel what is queued and end the workers now."""
    if not abandon:
        pool.shutdown(wait=True)
        return
    # ProcessPoolExecutor (before Python 3.14's terminate_workers) has no public way to end
    # running tasks: terminate its worker processes, then join them and its manager thread.
    # shutdown() first, so the manager cancels the queued futures before it sees workers die.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    if not processes or not hasattr(processes[0], "terminate"):
        pool.shutdown(wait=True, cancel_futures=True)  # internals changed: wait for running tasks
        return
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            if process.is_alive():
                process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(_JOIN_TIMEOUT_S)
            if process.is_alive():
                process.kill()
                process.join(_JOIN_TIMEOUT_S)
    if manager is not None:
        manager.join(_JOIN_TIMEOUT_S)


# --- Dask distributed --------------------------------------------------------------------

def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ExecutorError(_MISSING_DASK) from None
    return distributed


def _connect(distributed: Any, scheduler: str, timeout_s: float) -> Any:
    try:
        client = distributed.Client(scheduler, timeout=timeout_s,
                                    set_as_default=False)
    except (OSError, TimeoutError) as exc:
        message = (f"cannot reach the Dask scheduler at {scheduler} within "
                   f"{timeout_s:g} s ({type(exc).__name__}: {exc})")
    else:
        try:  # a scheduler without workers would take the tasks and never run them
            client.wait_for_workers(1, timeout=timeout_s)
        except (OSError, TimeoutError):
            client.close()
            message = (f"the Dask scheduler at {scheduler} has no workers (none joined "
                       f"within {timeout_s:g} s)")
        else:
            return client
    # outside the except block: the half-built Client held by the traceback can be collected
    raise ExecutorError(message)


class _Loads:
    """Pickles as ``bool(obj)``: loading it on a worker loads ``obj``, and sends back True."""

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __reduce__(self) -> tuple[Any, ...]:
        return (bool, (self.obj,))


def _check_workers_load(client: Any, fn: Callable[[Any], Any], task: Any) -> None:
    # A task whose function (or argument) a worker cannot unpickle, say its module is not
    # installed there, breaks the worker's stream from the scheduler and the task then never
    # finishes (distributed 2026.8). So every worker first loads fn and the first task, in a
    # plain client.run that fails cleanly (pickle.loads itself loads anywhere).
    import cloudpickle

    try:
        client.run(pickle.loads, cloudpickle.dumps(_Loads((fn, task))))
    except Exception as exc:
        raise ExecutorError(
            f"the Dask workers cannot load {getattr(fn, '__qualname__', fn)!r} or the tasks "
            f"({type(exc).__name__}: {exc}); the modules defining them must be importable on "
            "every worker") from exc


def _run_dask(distributed: Any, fn: Callable[[Any], Any], tasks: Iterable[Any],
              scheduler: str | None, dask_local: int | None,
              connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> Iterator[tuple[int, Any]]:
    todo = enumerate(tasks)
    first = next(todo, None)
    if first is None:
        return
    todo = itertools.chain([first], todo)
    cluster = client = None
    pending: dict[str, tuple[int, Any]] = {}  # future key -> (index, future)
    finished = False
    try:
        if dask_local is not None:
            try:
                cluster = distributed.LocalCluster(n_workers=dask_local, threads_per_worker=1,
                                                   processes=True, dashboard_address=None,
                                                   preload=[_dask_worker_preload(os.getpid())])
            except Exception as exc:
                raise ExecutorError(f"could not start a local Dask cluster of {dask_local} "
                                    f"workers: {type(exc).__name__}: {exc}") from exc
            client = distributed.Client(cluster, set_as_default=False)
        else:
            client = _connect(distributed, scheduler, connect_timeout_s)
        address = client.scheduler.address
        _check_workers_load(client, fn, first[1])
        queue = distributed.as_completed(loop=client.loop)
        prefix = f"{getattr(fn, '__name__', 'task')}-{uuid.uuid4().hex[:12]}"

        def top_up() -> None:
            try:
                slots = 2 * max(1, sum(client.nthreads().values()))  # the cluster may scale
            except OSError as exc:
                raise ExecutorError(f"lost the Dask scheduler at {address} "
                                    f"({type(exc).__name__}: {exc})") from exc
            while len(pending) < slots:
                item = next(todo, None)
                if item is None:
                    return
                index, task = item
                future = client.submit(fn, task, key=f"{prefix}-{index}", pure=False)
                pending[future.key] = (index, future)
                queue.add(future)

        top_up()
        while pending:
            future = next(queue)
            index, _ = pending.pop(future.key)
            try:
                result = future.result()
            except Exception as exc:
                raise _failure(index, exc) from exc
            future.release()
            top_up()
            yield index, result
        finished = True
    finally:
        if client is not None:
            if not finished and pending:
                with contextlib.suppress(Exception):
                    client.cancel([f for _, f in pending.values()], force=True)
            with contextlib.suppress(Exception):
                client.close()
        if cluster is not None:
            if not finished:  # running tasks: end their worker processes within a second
                with contextlib.suppress(Exception):
                    cluster.sync(_close_nannies, list(cluster.workers.values()))
            with contextlib.suppress(Exception):
                cluster.close()


async def _close_nannies(nannies: list[Any]) -> None:
    # A nanny closed with its default timeout waits 4 s for a busy worker before killing it.
    await asyncio.gather(*(n.close(timeout=_DASK_KILL_TIMEOUT_S) for n in nannies),
                         return_exceptions=True)
