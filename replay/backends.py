"""Where the tasks of an experiment run: in this process, a local process pool, a Dask cluster.

Tasks go to a local process pool (default: one worker per core), to a Dask distributed cluster
(``--scheduler tcp://host:8786``, or ``local`` for a LocalCluster on this machine), or run in
this process (``--jobs 1``). The numbers do not depend on where a run was computed: every
draw comes from the seed, and the workers use one BLAS thread. :func:`drive` submits tasks to
a backend and hands their rows on as they finish.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
from collections.abc import Callable

from replay.runs import Task, execute, failed_row, prepare_worker
from replay.startup import skip_scipy_docstring_notes

SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",  # the pool is the parallelism: no kernel threads per worker
}


class _Done:
    """A finished future for the in-process backend."""

    def __init__(self, fn, *args) -> None:
        try:
            self._value, self._exc = fn(*args), None
        except Exception as exc:
            self._value, self._exc = None, exc

    def result(self):
        if self._exc is not None:
            raise self._exc
        return self._value


class Backend:
    """Where tasks run. ``submit`` returns a future; ``wait`` those of them that are done."""

    workers = 1

    def put_telemetry(self, telemetry):
        return telemetry

    def submit(self, task: Task, telemetry):
        return _Done(execute, task, telemetry)

    def wait(self, pending: set) -> set:
        return set(pending)

    def cancel(self, pending: set) -> None:
        pass

    def close(self, wait: bool = True) -> None:
        """End the backend; ``wait=False``: without waiting for what runs (nothing is lost)."""

    def describe(self) -> str:
        return "this process"


class LocalBackend(Backend):
    """A process pool on this machine (spawned workers, one BLAS thread each). The workers
    start, and import what the tasks need, as soon as the backend is made."""

    def __init__(self, workers: int) -> None:
        import multiprocessing

        self.workers = workers
        self._saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
        os.environ.update(SINGLE_THREAD_ENV)  # inherited by the workers when they spawn
        self._pool = cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=skip_scipy_docstring_notes,
        )
        # one submission spawns one worker while none is idle: one each, started now
        for _ in range(workers):
            self._pool.submit(prepare_worker)

    def submit(self, task: Task, telemetry):
        return self._pool.submit(execute, task, telemetry)

    def wait(self, pending: set) -> set:
        done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        return done

    def cancel(self, pending: set) -> None:
        for fut in pending:
            fut.cancel()

    def close(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    def describe(self) -> str:
        return f"{self.workers} local worker processes"


class DaskBackend(Backend):
    """A Dask distributed cluster: ``address`` of its scheduler, or "local" for a LocalCluster
    of ``workers`` single-threaded processes on this machine. The workers need this package
    installed (same version); the telemetry is sent to them, so no shared file system."""

    def __init__(self, address: str, workers: int = 2) -> None:
        from distributed import Client

        self._cluster = None
        if address == "local":
            from distributed import LocalCluster

            self._cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            address = self._cluster.scheduler_address
        self.address = address
        self.client = Client(address)
        self.workers = max(1, sum(self.client.nthreads().values()))

    def put_telemetry(self, telemetry):
        return self.client.scatter(telemetry, broadcast=True, hash=False)

    def submit(self, task: Task, telemetry):
        return self.client.submit(execute, task, telemetry, key=task.key(), pure=False, retries=1)

    def wait(self, pending: set) -> set:
        from distributed import wait

        done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
        return set(done)

    def cancel(self, pending: set) -> None:
        self.client.cancel(list(pending))

    def close(self, wait: bool = True) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self) -> str:
        return f"Dask scheduler {self.address} ({self.workers} worker threads)"


def make_backend(jobs: int | None = None, scheduler: str | None = None) -> Backend:
    if scheduler:
        return DaskBackend(scheduler, jobs or os.cpu_count() or 1)
    jobs = jobs or os.cpu_count() or 1
    return Backend() if jobs == 1 else LocalBackend(jobs)


def drive(
    backend: Backend,
    tasks: list[Task],
    telemetry,
    on_rows: Callable[[list[dict]], None],
    window: int | None = None,
) -> None:
    """Submit ``tasks`` (at most ``window`` in flight, so memory stays bounded) and hand each
    task's rows to ``on_rows`` as it finishes. A task that fails as a whole (a worker lost)
    gives failed rows. Interrupting cancels what has not run."""
    window = window or 2 * backend.workers
    tel = backend.put_telemetry(telemetry)
    queue = iter(tasks)
    pending: dict = {}

    def top_up() -> None:
        while len(pending) < window:
            task = next(queue, None)
            if task is None:
                return
            pending[backend.submit(task, tel)] = task

    top_up()
    try:
        while pending:
            for fut in backend.wait(set(pending)):
                task = pending.pop(fut)
                try:
                    rows = fut.result()
                except Exception as exc:
                    rows = [failed_row(run, exc) for run, _ in task.runs]
                on_rows(rows)
            top_up()
    except BaseException:
        backend.cancel(set(pending))
        raise
