"""Running fleet tasks on dask.distributed, with the result store as the only shared state.

* Where: a :class:`distributed.LocalCluster` of worker processes sized to the machine (one single-threaded
  worker per core, ``workers=N`` to choose), or an existing Dask cluster (``scheduler="tcp://host:8786"``:
  a :class:`distributed.Client` to it, nothing else changes). With an existing cluster, the fleet
  directory must be on a file system every worker sees under the same path (the tasks write there), and
  the workers need frdsynth installed.
* What: :class:`Task` objects, each a pure top-level function of JSON-ready inputs and the results of
  the tasks it depends on. :func:`run` skips the tasks whose result is already stored with the same
  fingerprint (:mod:`.store`: resume), submits the others with ``retries=2`` under a deterministic key,
  passing the futures of unfinished dependencies as arguments (the scheduler starts a task when its
  inputs exist), and collects results as they complete. Each task writes its own result file
  atomically on its worker (:func:`execute`); the client only reads.
* Failures: a worker that dies (killed, out of memory) is restarted by its nanny and the scheduler
  reschedules the tasks it held, on any worker; an exception inside a task is retried twice, then the
  run stops with a one-line error naming the task (the finished results stay stored).
* Ctrl-C: the local cluster's workers ignore it (:mod:`._worker`: it reaches the whole process group at a
  terminal); the client cancels what is left and leaves; every stored file is complete (atomic writes) and
  the outputs computed from all results are written only when every task is done, so the directory is
  consistent and a rerun resumes.
* Progress: a tqdm bar on stderr (tasks done / to do, rate, ETA), off with ``quiet``.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import FrdsynthError
from .store import TASKS_DIR, TaskStore, write_result

RETRIES = 2


@dataclass(frozen=True)
class Task:
    """One unit of work.

    ``key``: the store key (``design/clusters-4/2``); ``fingerprint``: hash of everything the result
    depends on (:func:`.store.fingerprint`); ``fn(root, inputs, *dep_results) -> dict``: a top-level
    function (picklable by reference), pure but for writing under ``root``; ``inputs``: JSON-ready;
    ``deps``: keys of tasks whose results are passed after ``inputs``, in order.
    """

    key: str
    fingerprint: str
    fn: Callable
    inputs: dict
    deps: tuple[str, ...] = ()


def execute(root: str, key: str, fp: str, fn: Callable, inputs: dict, *deps: dict) -> dict:
    """Run one task on a worker and store its result (atomically) before returning it."""
    t0 = time.perf_counter()
    result = fn(root, inputs, *deps)
    write_result(root, key, fp, result, elapsed_s=time.perf_counter() - t0)
    return result


@dataclass(frozen=True)
class RunStats:
    """``results`` by task key; ``skipped``: tasks found finished in the store; ``ran``: tasks run now;
    ``elapsed_s``: wall time of the run (s)."""

    results: dict
    skipped: int
    ran: int
    elapsed_s: float


def local_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


class Cluster:
    """A Dask client, to a new local cluster or an existing scheduler; a context manager that shuts
    down what it started.

    Parameters
    ----------
    scheduler : ``tcp://host:port`` of an existing Dask scheduler, or None for a local cluster.
    workers : local cluster only: the number of worker processes (default :func:`local_workers`), one
        thread each (the designs are small: single-threaded solver kernels and BLAS).
    timeout : s to wait for an existing scheduler before giving up.
    """

    def __init__(self, *, scheduler: str | None = None, workers: int | None = None, timeout: float = 20.0):
        self.scheduler = scheduler
        self.workers = workers
        self.timeout = timeout
        self.cluster = None
        self.client = None

    @property
    def address(self) -> str:
        """The scheduler's address as given, or ``"local"``."""
        return self.scheduler or "local"

    def __enter__(self) -> "Cluster":
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                self.client = Client(self.scheduler, timeout=f"{self.timeout}s")
            except (OSError, TimeoutError) as exc:
                raise FrdsynthError(f"cannot connect to the Dask scheduler {self.scheduler} ({exc})") from None
            return self
        n = self.workers or local_workers()
        # per worker process: one thread for the kernels and BLAS (the workers are the parallelism)
        env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1"}
        # logs below CRITICAL are Dask's own account of what the runner reports in one line (a task's failure,
        # a worker restarted), or of its shutdown after a Ctrl-C (connections closed mid-transfer)
        self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                    silence_logs=logging.CRITICAL, env=env, preload=[f"{__package__}._worker"])
        self.client = Client(self.cluster)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])


def stored(root, tasks: list[Task]) -> dict:
    """The results of the tasks stored under ``root`` as finished, by key."""
    store = TaskStore(root)
    out = {}
    for t in tasks:
        done = store.finished(t.key, t.fingerprint)
        if done is not None:
            out[t.key] = done
    return out


def run(client, root, tasks: list[Task], *, done: dict | None = None, quiet: bool = False,
        desc: str = "fleet tasks", window: int | None = None) -> RunStats:
    """Run ``tasks`` (dependencies before dependents in the list) on ``client``'s cluster, skipping
    those stored as finished under ``root`` (``done``: their results when already read, :func:`stored`);
    return every task's result. ``client`` may be None when every task is finished. ``window``: at most
    this many tasks submitted and not yet finished at a time (the next ones follow as they finish, in
    order), so that the scheduler holds a window of a long list rather than all of it; None: all at once.

    Raises
    ------
    FrdsynthError : a task failed after its retries, or its worker died too often (one line, the task's key).
    KeyboardInterrupt : after cancelling the tasks not yet done.
    """
    from distributed import as_completed
    from tqdm import tqdm

    t0 = time.perf_counter()
    root_s = str(root)
    results: dict = dict(stored(root, tasks) if done is None else done)
    skipped = len(results)
    todo = [t for t in tasks if t.key not in results]
    if not todo:
        return RunStats(results, skipped, 0, time.perf_counter() - t0)
    futures: dict = {}  # submitted, by task key
    keys: dict = {}  # future key -> task key
    pending = iter(todo)

    def submit() -> object | None:
        t = next(pending, None)
        if t is None:
            return None
        args = [results[d] if d in results else futures[d] for d in t.deps]
        fut = client.submit(execute, root_s, t.key, t.fingerprint, t.fn, t.inputs, *args,
                            key=f"{t.key}@{t.fingerprint}", retries=RETRIES, pure=False)
        futures[t.key] = fut
        keys[fut.key] = t.key
        return fut

    first = [f for f in (submit() for _ in range(len(todo) if window is None else max(1, window))) if f is not None]
    bar = tqdm(total=len(todo), desc=desc, unit="task", disable=quiet, smoothing=0.1, dynamic_ncols=True)
    queue = as_completed(first)
    try:
        for fut in queue:
            key = keys[fut.key]
            if fut.status != "finished":
                exc = fut.exception()
                raise FrdsynthError(f"task {key} failed on the cluster: {type(exc).__name__}: "
                                    f"{' '.join(str(exc).split())}")
            results[key] = fut.result()
            fut.release()
            bar.update(1)
            nxt = submit()
            if nxt is not None:
                queue.add(nxt)
    except BaseException:
        client.cancel([f for f in futures.values() if not f.done()])
        raise
    finally:
        bar.close()
    return RunStats(results, skipped, len(todo), time.perf_counter() - t0)


def run_tasks(root, tasks: list[Task], *, done: dict | None = None, scheduler: str | None = None,
              workers: int | None = None, client=None, quiet: bool = False, say: Callable[[str], None] | None = None,
              desc: str = "fleet tasks", window: int | None = None) -> tuple[RunStats, str]:
    """:func:`run` on a cluster: ``client`` when given, else a :class:`Cluster` (``scheduler``, ``workers``)
    started only when a task is left to do and shut down afterwards. Returns the stats and the scheduler's
    address (``"local"`` for a local cluster). On Ctrl-C: one note through ``say`` that the finished tasks
    are stored, a second Ctrl-C ignored during the clean-up, then ``KeyboardInterrupt``."""
    say = say or (lambda _line: None)
    done = stored(root, tasks) if done is None else done
    cluster = None if client is not None or len(done) == len(tasks) else Cluster(scheduler=scheduler, workers=workers)
    address = scheduler or "local"
    previous = None  # the SIGINT handler while the clean-up after a Ctrl-C runs
    try:
        if cluster is not None:
            client = cluster.__enter__().client
            say(f"dask: {'local cluster' if scheduler is None else scheduler}, {cluster.n_workers()} worker(s)")
        elif client is not None:
            address = client.scheduler.address
        stats = run(client, root, tasks, done=done, quiet=quiet, desc=desc, window=window)
    except KeyboardInterrupt:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():  # a second Ctrl-C must not cut the clean-up short
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        say(f"note: interrupted; the finished tasks are stored in {Path(root) / TASKS_DIR}: rerun the same command "
            "to resume")
        raise
    finally:
        if cluster is not None:
            cluster.__exit__(None, None, None)
        if previous is not None:
            import signal

            signal.signal(signal.SIGINT, previous)
    return stats, address
