"""A run's recording written in a thread of its own while the run goes on.

``replay run`` opens the ``.rrd`` before the filter starts: the covariance history goes to it
chunk by chunk as the filter makes it (:data:`fusion.filter.CovarianceSink`), so that it is
never held whole, and the rest of the run follows once complete. The thread imports rerun-sdk
(and the pyarrow it loads, ~0.5 s), converts and logs each chunk while the
filter's compiled loop, which releases the GIL, computes the next: on two cores the recording
costs the run little wall time.

Only the standard library is imported here; :mod:`recordings.rrd` is imported by the thread.
pyarrow's one look for pandas is made without pandas before it starts
(:func:`foundation.arrow.settle_arrow_without_pandas`).
"""

from __future__ import annotations

import contextvars
import queue
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from fusion.result import RunResult
    from fusion.states import Layout

#: chunks of covariance waiting to be logged (each KERNEL_CHUNK steps, 4.4 MB for 33
#: states): enough to cover the import while the filter runs, and a bound on the memory
MAX_WAITING = 8


class BackgroundRecording:
    """:func:`recordings.rrd.open_recording` of ``path`` in a thread: :meth:`covariance`
    hands it a copy of each chunk, :meth:`finish` the complete run and waits for the file;
    :meth:`abort` leaves no file. An error of the thread is raised by the next call."""

    def __init__(
        self, path: str | Path, layout: Layout, measurement_names: Sequence[str], properties: dict
    ) -> None:
        self._queue: queue.Queue = queue.Queue(MAX_WAITING)
        self._error: BaseException | None = None
        # set by the thread as it ends: after a Ctrl-C in the main thread, Thread.is_alive()
        # was seen to say False while the thread still ran (CPython 3.11)
        self._ended = threading.Event()
        self._aborted = threading.Event()
        args = (Path(path), layout, list(measurement_names), dict(properties))
        # the thread sees this thread's context variables (the recording's UTC clock is one)
        context = contextvars.copy_context()
        self._thread = threading.Thread(
            target=context.run, args=(self._work, *args), name="recording"
        )
        self._thread.start()

    def covariance(self, t: NDArray, p: NDArray) -> None:
        """Queue the posterior covariance ``p`` (C, n, n) of the steps at ``t`` (C,) s."""
        self._raise()
        self._queue.put(("covariance", t.copy(), p.copy()))

    def finish(self, run: RunResult) -> None:
        """Log the rest of ``run``, close the file (it appears at ``path``) and wait for it."""
        self._queue.put(("run", run))  # also ends a thread that failed (it waits for this)
        self._ended.wait()
        self._raise()

    def abort(self) -> None:
        """Stop without a file (the temporary one is removed)."""
        self._aborted.set()  # heeded even with the run queued before (a Ctrl-C in finish)
        if not self._ended.is_set():
            self._queue.put(("abort", None))
            self._ended.wait()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _work(self, path: Path, layout: Layout, names: list[str], properties: dict) -> None:
        try:
            self._record(path, layout, names, properties)
        finally:
            self._ended.set()

    def _record(self, path: Path, layout: Layout, names: list[str], properties: dict) -> None:
        try:
            from recordings.rrd import open_recording

            with open_recording(path, layout, names, properties, force=True) as recorder:
                while True:
                    kind, *item = self._queue.get()
                    if kind == "abort" or self._aborted.is_set():
                        raise _Aborted
                    if kind == "covariance":
                        recorder.covariance(*item)
                    else:
                        recorder.run(*item)
                        if self._aborted.is_set():
                            raise _Aborted
                        return
        except _Aborted:
            return
        except BaseException as exc:
            self._error = exc
            # keep taking what the caller sends, so that it never waits on a full queue
            while self._queue.get()[0] == "covariance":
                pass


class _Aborted(Exception):
    """Leaves ``open_recording`` by an exception, so that it removes its temporary file."""
