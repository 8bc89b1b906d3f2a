"""The 100 Hz streams of an MCAP read block by block, never whole (:class:`StoredImu`,
:class:`StoredTruth`): what lets ``replay run`` hold any flight in bounded memory.

A flight's IMU and truth at 100 Hz take ~49 MB per flight-hour in memory (1.2 GB for 24 h).
Up to :data:`HOLD_STEPS` steps they are read whole (:func:`ingest.mcap_read.read_mcap`: the
fastest); a longer flight's come as these sources, which give the filter the block of steps
it asks for (:class:`fusion.streams.ImuSource`), decoding only the chunks that hold it. The
values are those :func:`ingest.mcap_read.read_mcap` returns, bit for bit: the same fields of
the same records, through the same conversions.

It relies on the layout :mod:`ingest.mcap_write` gives a file (chunks of one channel, equal
records, consecutive sequence numbers); :func:`stored_layout` says whether a file has it, and
a file that does not is read whole.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.records import ChunkIndex
from mcap.summary import Summary
from numpy.typing import NDArray

from fusion.streams import ImuStream, TruthStream
from ingest.mcap_read import (
    _LOG_TIME_AT,
    _OUTPUTS,
    _SEQUENCE_AT,
    MAX_CHUNK_BYTES,
    _field,
    _messages,
    _reading,
    record_problem,
    truth_stream,
)
from ingest.mcap_schema import IMU_DTYPE, NS_PER_S, TOPIC_IMU, TOPIC_TRUTH, TRUTH_DTYPE

#: the most IMU steps a run holds in memory whole (5 h at 100 Hz, ~250 MB of IMU and truth);
#: a longer flight's 100 Hz streams are read and written in blocks
HOLD_STEPS = 1_800_000

__all__ = ["HOLD_STEPS", "StoredImu", "StoredTruth", "stored_layout"]


@dataclass
class _Chunks:
    """One topic's chunks in an MCAP with :mod:`ingest.mcap_write`'s layout: their index
    records in row order and the first row of each (``starts``, one more: the row count)."""

    path: Path
    topic: str
    channel_id: int
    dtype: np.dtype
    indexes: list[ChunkIndex]
    starts: NDArray
    fix: str  # what a damaged chunk's message tells the user to do
    _last: tuple[int, NDArray] | None = field(default=None, repr=False)

    def rows(self, start: int, stop: int) -> dict[str, NDArray]:
        """The fields of rows ``start .. stop - 1`` (``t`` in s, the others as the file holds
        them), new contiguous arrays."""
        stop = max(stop, start)
        out = np.empty((stop - start, self.dtype.itemsize), np.uint8)
        first = max(int(np.searchsorted(self.starts, start, side="right")) - 1, 0)
        for i in range(first, len(self.indexes)):
            a, b = max(start, self.starts[i]), min(stop, self.starts[i + 1])
            if a >= stop:
                break
            if b > a:
                out[a - start : b - start] = self._decoded(i)[
                    a - self.starts[i] : b - self.starts[i]
                ]
        return self.fields(out)

    def at(self, index: NDArray) -> dict[str, NDArray]:
        """The fields of the rows at ascending ``index``: only those rows are converted."""
        return self.fields(self._records(np.asarray(index, dtype=np.int64)))

    def fields(self, records: NDArray) -> dict[str, NDArray]:
        """The fields of Message records (m, size), as ``ingest.mcap_read._Columns`` makes
        them: log times as float64 divided in place by 1e9, the rest copied as stored."""
        out = {"t": _field(records, _LOG_TIME_AT, "<u8").astype(np.float64)}
        out["t"] /= NS_PER_S
        for key, (first, fmt) in _OUTPUTS[self.topic].items():
            out[key] = np.ascontiguousarray(_field(records, self.dtype.fields[first][1], fmt))
        return out

    def _records(self, index: NDArray) -> NDArray:
        """The records at ascending ``index`` (m, size), each chunk decoded once."""
        out = np.empty((len(index), self.dtype.itemsize), np.uint8)
        chunk = np.searchsorted(self.starts, index, side="right") - 1
        bounds = np.searchsorted(chunk, np.arange(len(self.indexes) + 1))
        for i in np.unique(chunk):
            lo, hi = bounds[i], bounds[i + 1]
            out[lo:hi] = self._decoded(int(i))[index[lo:hi] - self.starts[i]]
        return out

    def _decoded(self, i: int) -> NDArray:
        """Chunk ``i``'s records (n, size), checked; the last one decoded is kept (a block's
        end is the next one's start)."""
        last = self._last  # once: another thread may replace it (StoredImu.dt_median)
        if last is not None and last[0] == i:
            return last[1]
        index, row0 = self.indexes[i], int(self.starts[i])

        def decode(reader) -> NDArray:
            buf = np.empty(index.uncompressed_size, np.uint8)
            reader.chunk_into(index, buf)
            rows = _messages(buf).get(self.channel_id)
            n = int(self.starts[i + 1]) - row0
            if rows is None or len(rows) != n:
                raise reader.fail(f"{self.topic}: a chunk does not hold what its index says.")
            if reason := record_problem(rows, self.dtype):
                raise reader.fail(f"{self.topic}: {reason}.", where=f"topic {self.topic}")
            if not np.array_equal(_field(rows, _SEQUENCE_AT, "<u4"), np.arange(row0, row0 + n)):
                raise reader.fail(f"{self.topic}: a chunk's messages are missing or out of order.")
            return rows

        decoded = _reading(self.path, decode, self.fix)
        self._last = (i, decoded)
        return decoded


def stored_layout(
    path: Path, summary: Summary, channels: dict, fix: str
) -> dict[str, _Chunks] | None:
    """The chunks of ``/imu`` and ``/truth`` if the file has the writer's layout: every chunk
    one channel's, of whole equal records, in time order, the counts those of the file's
    statistics; else None (read it whole)."""
    counts = summary.statistics.channel_message_counts if summary.statistics else None
    if counts is None:
        return None
    out = {}
    for topic, dtype in ((TOPIC_IMU, IMU_DTYPE), (TOPIC_TRUTH, TRUTH_DTYPE)):
        cid = channels[topic].id
        mine = [i for i in summary.chunk_indexes if cid in i.message_index_offsets]
        mine.sort(key=lambda i: (i.message_start_time, i.chunk_start_offset))
        if any(
            set(i.message_index_offsets) != {cid}
            or i.uncompressed_size % dtype.itemsize
            or i.uncompressed_size > MAX_CHUNK_BYTES  # a damaged index: the whole read says so
            for i in mine
        ):
            return None
        ends = [i.message_end_time for i in mine]
        if any(b.message_start_time < a for a, b in zip(ends, mine[1:], strict=False)):
            return None
        starts = np.r_[0, np.cumsum([i.uncompressed_size // dtype.itemsize for i in mine])]
        if int(starts[-1]) != counts.get(cid, 0):
            return None
        out[topic] = _Chunks(path, topic, cid, dtype, mine, starts.astype(np.int64), fix)
    return out


@dataclass
class StoredImu:
    """The IMU stream of an MCAP, read a block at a time (:class:`fusion.streams.ImuSource`);
    ``offset``, ``steps``: the part of the file's stream it is (one segment of several)."""

    chunks: _Chunks
    offset: int
    steps: int
    median: float | None = None

    def __len__(self) -> int:
        return self.steps

    def block(self, start: int, stop: int) -> ImuStream:
        start, stop, _ = slice(start, stop).indices(self.steps)
        r = self.chunks.rows(self.offset + start, self.offset + max(stop, start))
        return ImuStream(t=r["t"], dt=r["dt"], dtheta=r["dtheta"], dvel=r["dvel"])

    def dt_median(self) -> float:
        """``np.median`` of every step, from the counts of its values, block by block: the
        same number without holding them (a synthesised stream has a handful of values)."""
        if self.median is None:
            counts, step = DtCounts(), HOLD_STEPS // 8
            # two threads: decompressing and checking the chunks let go of the GIL
            with ThreadPoolExecutor(max_workers=2) as pool:
                starts = range(0, self.steps, step)
                for dt in pool.map(lambda a: self.block(a, a + step).dt, starts):
                    counts.add(dt)
            self.median = counts.median()
        return self.median

    def cut(self, rows: slice) -> StoredImu:
        start, stop, _ = rows.indices(self.steps)
        return StoredImu(self.chunks, self.offset + start, max(stop - start, 0))


@dataclass
class StoredTruth:
    """The truth stream of an MCAP, read a block at a time (:class:`fusion.streams.TruthSource`);
    ``kept``: (indices, samples) of it known already (the ingest that wrote the file kept the
    filter's epochs as they passed), served without reading the file."""

    chunks: _Chunks
    offset: int
    samples: int
    kept: tuple[NDArray, TruthStream] | None = None

    def __len__(self) -> int:
        return self.samples

    def block(self, start: int, stop: int) -> TruthStream:
        start, stop, _ = slice(start, stop).indices(self.samples)
        r = self.chunks.rows(self.offset + start, self.offset + max(stop, start))
        return truth_stream(r["t"], r)

    def rows(self, index: NDArray) -> TruthStream:
        """The samples at ascending ``index``."""
        index = np.asarray(index, dtype=np.int64)
        if index.size and (index[0] < 0 or index[-1] >= self.samples):
            raise IndexError(f"truth sample {index[-1]} of {self.samples}")
        if self.kept is not None:
            at, samples = self.kept
            where = np.clip(np.searchsorted(at, index), 0, max(len(at) - 1, 0))
            if len(at) and np.array_equal(at[where], index):
                return samples.rows(where)
        r = self.chunks.at(self.offset + index)
        return truth_stream(r["t"], r)

    def span(self) -> tuple[float, float]:
        first, last = self.block(0, 1), self.block(self.samples - 1, self.samples)
        return float(first.t[0]), float(last.t[0])

    def cut(self, rows: slice) -> StoredTruth:
        start, stop, _ = rows.indices(self.samples)
        return StoredTruth(self.chunks, self.offset + start, max(stop - start, 0))


class DtCounts:
    """The values of a stream's steps and how often each comes, added block by block, and
    their median as ``np.median`` of them all gives it."""

    def __init__(self) -> None:
        self.counts: dict[float, int] = {}

    def add(self, dt: NDArray) -> None:
        values, n = np.unique(dt, return_counts=True)
        for v, c in zip(values.tolist(), n.tolist(), strict=True):
            self.counts[v] = self.counts.get(v, 0) + c

    def median(self) -> float:
        if any(v != v for v in self.counts):  # a NaN step: np.median says NaN
            return float("nan")
        values = np.array(sorted(self.counts))
        ends = np.cumsum([self.counts[v] for v in values.tolist()])
        total = int(ends[-1])

        def at(k: int) -> float:  # the k-th value in sorted order
            return float(values[np.searchsorted(ends, k, side="right")])

        if total % 2:
            return at(total // 2)
        return float(np.mean([at(total // 2 - 1), at(total // 2)]))
