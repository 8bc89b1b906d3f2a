"""The time axes of a recording and the scalar series every writer logs on them
(:mod:`recordings.rrd`, :mod:`recordings.smoother`, :mod:`recordings.studies`,
:mod:`recordings.tensors`): ``flight_time`` and, when the flight's UTC start is known, ``utc``;
a series is sent with ``send_columns`` (a few thousand rows a call, :func:`send_rows`) on
an entity with a static style."""

from __future__ import annotations

import contextlib
import contextvars
import math
import weakref
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from recordings import TIMELINE, UTC_TIMELINE
from recordings import blueprint as bp

NANOSECONDS = 1_000_000_000

#: rows per ``send_columns`` call: rerun holds a call's columns, converted, until its file
#: writer has taken them, so a long flight's series go in parts (a 24 h run's recording peaked
#: ~100 MB higher with every series sent whole)
ROWS_PER_SEND = 8192
#: values sent between flushes of the stream to its file: past them, what rerun buffers (the
#: writer is slower than the sender) is let drain (~25 MB less at the end of a 24 h run;
#: flushing after every series cost il96's recording 0.25 s)
VALUES_PER_FLUSH = 1_000_000

#: values sent to each open stream since its last flush
_unflushed: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


#: UTC of ``flight_time`` 0 (ns since 1970) while a run whose start is known is written
_UTC_START_NS: contextvars.ContextVar[int | None] = contextvars.ContextVar(
    "utc_start_ns", default=None
)


def time_columns(t: NDArray) -> list[rr.TimeColumn]:
    """``flight_time`` for seconds ``t``, rounded to the nanosecond, and ``utc`` (a timestamp
    timeline) when the flight's UTC start is known (:func:`utc_clock`).

    ``rr.TimeColumn`` truncates float arrays (``set_time`` rounds), which would shift
    0.3 s to 0.299999999 s; rounding here keeps both paths and the reader in step.
    """
    ns = np.rint(np.asarray(t, dtype=float) * NANOSECONDS).astype(np.int64)
    columns = [rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))]
    start = _UTC_START_NS.get()
    if start is not None:
        columns.append(rr.TimeColumn(UTC_TIMELINE, timestamp=(ns + start).astype("datetime64[ns]")))
    return columns


@contextlib.contextmanager
def utc_clock(properties: dict) -> Iterator[None]:
    """While recording a run whose UTC start is known (``properties["utc_start_unix_s"]``, from
    a ULog's GPS time or unix-second telemetry), every series also goes on the ``utc``
    timeline."""
    start = properties.get("utc_start_unix_s")
    ok = isinstance(start, int | float) and math.isfinite(start)
    token = _UTC_START_NS.set(round(start * NANOSECONDS) if ok else None)
    try:
        yield
    finally:
        _UTC_START_NS.reset(token)


def send_series(
    rec: rr.RecordingStream,
    path: str,
    t: NDArray,
    values: NDArray,
    style: rr.SeriesLines | rr.SeriesPoints,
) -> None:
    """Log ``values`` (S,) or (S, k) as k float64 series on one entity, styled by ``style``."""
    values = np.asarray(values, dtype=np.float64)
    rec.log(path, style, static=True)

    def columns(rows: slice):
        part = values[rows]
        scalars = rr.Scalars.columns(scalars=part.reshape(-1))
        if part.ndim == 2:
            return scalars.partition(lengths=np.full(len(part), part.shape[1]))
        return scalars

    send_rows(rec, path, t, columns, values[0].size if len(values) else 1)


def send_rows(
    rec: rr.RecordingStream,
    path: str,
    t: NDArray,
    columns: Callable[[slice], object],
    width: int = 1,
) -> None:
    """``send_columns`` of the rows at times ``t`` (s), :data:`ROWS_PER_SEND` at a time;
    ``columns(rows)`` gives the columns of the rows ``rows`` (a slice), ``width`` values a row.
    No rows: one empty call, as a whole send would make."""
    for a in range(0, max(len(t), 1), ROWS_PER_SEND):
        rows = slice(a, a + ROWS_PER_SEND)
        rec.send_columns(path, indexes=time_columns(t[rows]), columns=columns(rows))
    flush_now_and_then(rec, len(t) * width)


def flush_now_and_then(rec: rr.RecordingStream, values: int) -> None:
    """Count ``values`` sent to ``rec``; flush it once :data:`VALUES_PER_FLUSH` have gone."""
    sent = _unflushed.get(rec, 0) + values
    if sent >= VALUES_PER_FLUSH:
        rec.flush()
        sent = 0
    _unflushed[rec] = sent


def lines(
    names: Sequence[str], colors: Sequence[int], width: float | None = None
) -> rr.SeriesLines:
    """Static style of an entity's series (legend names and colours)."""
    widths = None if width is None else [width] * len(names)
    return rr.SeriesLines(names=list(names), colors=bp.rgba(colors), widths=widths)
