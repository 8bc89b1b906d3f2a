"""MCAP writer of the ingest streams (:func:`write_mcap`), serialised in bulk; the file's
layout is in :mod:`ingest.mcap_schema`.

Speed: 3 h at 100 Hz is 2.2 M messages, so the fixed-layout messages are built as numpy
structured arrays that reproduce the CDR bytes (4-byte encapsulation header ``00 01 00 00``,
then little-endian fields aligned relative to the payload start), and whole chunks of Message
records are built, compressed and indexed at once. Each chunk holds one topic (so a reader of
``/imu`` alone decompresses only ``/imu`` chunks); chunks follow each other in order of their
first log time. Header, schema, channel, chunk, chunk index, statistics, metadata, summary
offset and footer records go through the ``mcap`` package's own record classes; only the
Message and MessageIndex records, millions of them, are laid out here with numpy (the tests
compare both against the ``mcap`` and ``mcap_ros2`` serialisers byte for byte).

What :func:`as_stored` computes is what :func:`ingest.mcap_read.read_mcap` returns, bit for bit
(its docstring says how close each value is to what was written).
"""

from __future__ import annotations

import io
import json
import struct
import threading
import zlib
from collections import deque
from collections.abc import Callable, Collection, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from numpy.typing import NDArray

from foundation.atomic import atomic_output
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.frames import nhe2enu
from ingest.mcap_schema import (
    _FRAME_ID_CDR,
    _TRUTH_FIELDS,
    _U32,
    _VELOCITY_FIELDS,
    BARO_DEF,
    BARO_DTYPE,
    BARO_SCHEMA,
    CDR_LE_ENCAPSULATION,
    CHUNK_TARGET_BYTES,
    COMPRESSION_LZ4,
    COMPRESSION_NONE,
    COMPRESSION_ZSTD,
    COVARIANCE_DIAGONAL,
    COVARIANCE_SIZE,
    COVARIANCE_TYPE_DIAGONAL_KNOWN,
    GNSS_VELOCITY_DEF,
    GNSS_VELOCITY_DTYPE,
    GNSS_VELOCITY_SCHEMA,
    IMU_DEF,
    IMU_DTYPE,
    IMU_SCHEMA,
    LIBRARY,
    MAX_NS,
    MCAP_MAGIC,
    MESSAGE_INDEX_FIXED_BYTES,
    NAVSAT_SERVICE_GPS,
    NAVSAT_STATUS_FIX,
    NAVSATFIX_DEF,
    NAVSATFIX_DTYPE,
    NAVSATFIX_SCHEMA,
    NS_PER_S,
    RECORD_PREFIX_BYTES,
    TELEMETRY_COLUMNS_KEY,
    TELEMETRY_DEF,
    TELEMETRY_SCHEMA,
    TELEMETRY_TIME_KEY,
    TOPIC_BARO,
    TOPIC_GNSS_FIX,
    TOPIC_GNSS_VELOCITY,
    TOPIC_IMU,
    TOPIC_TELEMETRY,
    TOPIC_TRUTH,
    TRUTH_DEF,
    TRUTH_DTYPE,
    TRUTH_SCHEMA,
    ZSTD_LEVEL,
    _telemetry_dtype,
    ns_to_seconds,
    seconds_to_ns,
)

__all__ = ["BlockFeed", "as_stored", "stored_angles", "stored_times", "write_mcap"]

# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _PerChunk:
    """``convert(source)`` computed a chunk at a time (``self[start:stop]``), never whole: a
    stream's log times in ns and its angles in degrees would otherwise be a second copy of it
    in memory while the file is written (32 bytes per 100 Hz sample, 0.28 GB for 24 h).
    ``convert`` is elementwise, so a chunk's values are those of the whole array's slice."""

    convert: Callable[[NDArray], NDArray]
    source: NDArray

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, rows: slice) -> NDArray:
        return self.convert(self.source[rows])

    def extremes(self, rows: slice = slice(None)) -> tuple[int, int]:
        """(min, max) of the converted log times of ``rows``: the conversion of the source's
        own, since seconds to nanoseconds (``rint(t * 1e9)``) never reverses an order."""
        part = self.source[rows]
        low, high = self.convert(np.array([part.min(), part.max()]))
        return int(low), int(high)


@dataclass
class _Topic:
    """One channel to write: its schema, record layout, log times and field sources."""

    topic: str
    schema_name: str
    definition: str
    dtype: np.dtype
    ns: _PerChunk  # log times (int64 ns) from the stream's seconds
    columns: dict[str, NDArray | _PerChunk] = field(default_factory=dict)  # field -> (n, ...)
    constants: dict[str, object] = field(default_factory=dict)  # field -> value for every row
    metadata: dict[str, str] = field(default_factory=dict)
    channel_id: int = 0
    feed: tuple[BlockFeed, str] | None = None  # (its feed, which of its topics) if fed

    def ready(self, stop: int) -> None:
        """Rows before ``stop`` can be read (a fed topic has them made)."""
        if self.feed is not None:
            self.feed[0].ready(self.feed[1], stop)

    def release(self, below: int) -> None:
        """Rows before ``below`` are written (a fed topic lets them go)."""
        if self.feed is not None:
            self.feed[0].release(self.feed[1], below)

    def records(self, start: int, stop: int) -> NDArray:
        """Message records ``start:stop`` of this topic, ready to go into a chunk."""
        rec = np.zeros(stop - start, dtype=self.dtype)  # zeros: padding bytes are defined
        ns = self.ns[start:stop]
        rec["opcode"] = Opcode.MESSAGE
        rec["length"] = self.dtype.itemsize - RECORD_PREFIX_BYTES
        rec["channel_id"] = self.channel_id
        rec["sequence"] = np.arange(start, stop, dtype=np.uint32)
        rec["log_time"] = ns
        rec["publish_time"] = ns
        rec["encapsulation"] = CDR_LE_ENCAPSULATION
        rec["stamp_sec"] = ns // NS_PER_S
        rec["stamp_nanosec"] = ns % NS_PER_S
        for name, value in self.constants.items():
            rec[name] = value
        for name, source in self.columns.items():
            rec[name] = source[start:stop]
        return rec


def _times_ns(t: NDArray, what: str) -> _PerChunk:
    """Log times in ns, after checking that the times fit an MCAP log time exactly."""
    t = np.asarray(t, dtype=np.float64)
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0 and t.max() * NS_PER_S < MAX_NS):
        raise ValueError(f"{what} must be finite, in [0, 104 days) s: cannot write MCAP.")
    return _PerChunk(seconds_to_ns, t)


def _degrees(what: str, value: NDArray, rows: int) -> _PerChunk:
    return _PerChunk(_stored_degrees, _check_shape(what, value, (rows,)))


def _check_shape(what: str, value: NDArray, shape: tuple[int, ...]) -> NDArray:
    value = np.asarray(value, dtype=np.float64)
    if value.shape != shape:
        raise ValueError(f"{what} has shape {value.shape}, expected {shape}: cannot write MCAP.")
    return value


def _topics(streams: Streams, telemetry_t: NDArray | None) -> list[_Topic]:
    """Every channel of the file, with its sources checked against the stream layout."""
    gnss, baro = streams.gnss, streams.baro
    g, b = len(gnss.t), len(baro.t)
    if isinstance(streams.imu, BlockFeed):
        topics = streams.imu.topics()
    else:
        topics = _flight_topics(streams.imu, streams.truth)
    sigma_pos_enu = nhe2enu(_check_shape("gnss.sigma_pos", gnss.sigma_pos, (g, 3)))
    covariance = np.zeros((g, COVARIANCE_SIZE))
    covariance[:, COVARIANCE_DIAGONAL] = sigma_pos_enu**2
    gnss_ns = _times_ns(gnss.t, "gnss.t")
    topics.append(
        _Topic(
            TOPIC_GNSS_FIX,
            NAVSATFIX_SCHEMA,
            NAVSATFIX_DEF,
            NAVSATFIX_DTYPE,
            gnss_ns,
            {
                "latitude": _degrees("gnss.lat", gnss.lat, g),
                "longitude": _degrees("gnss.lon", gnss.lon, g),
                "altitude": _check_shape("gnss.h", gnss.h, (g,)),
                "position_covariance": covariance,
            },
            {
                "frame_id": np.frombuffer(_FRAME_ID_CDR, dtype=np.uint8),
                "status": NAVSAT_STATUS_FIX,
                "service": NAVSAT_SERVICE_GPS,
                "position_covariance_type": COVARIANCE_TYPE_DIAGONAL_KNOWN,
            },
        )
    )
    vel = _check_shape("gnss.v_n", gnss.v_n, (g, 3))
    sigma_vel = _check_shape("gnss.sigma_vel", gnss.sigma_vel, (g, 3))
    topics.append(
        _Topic(
            TOPIC_GNSS_VELOCITY,
            GNSS_VELOCITY_SCHEMA,
            GNSS_VELOCITY_DEF,
            GNSS_VELOCITY_DTYPE,
            gnss_ns,
            dict(zip(_VELOCITY_FIELDS, (*vel.T, *sigma_vel.T), strict=True)),
        )
    )
    topics.append(
        _Topic(
            TOPIC_BARO,
            BARO_SCHEMA,
            BARO_DEF,
            BARO_DTYPE,
            _times_ns(baro.t, "baro.t"),
            {
                "height_m": _check_shape("baro.h", baro.h, (b,)),
                "sigma_m": _check_shape("baro.sigma", baro.sigma, (b,)),
            },
        )
    )
    topics.append(_telemetry_topic(streams.telemetry, telemetry_t))
    return topics


def _flight_topics(imu: ImuStream, tru: TruthStream) -> list[_Topic]:
    """The ``/imu`` and ``/truth`` channels of streams held whole."""
    k, m = len(imu.t), len(tru.t)
    v_n = _check_shape("truth.v_n", tru.v_n, (m, 3))
    euler = _check_shape("truth.euler", tru.euler, (m, 3))
    return [
        _imu_topic(
            _times_ns(imu.t, "imu.t"),
            _check_shape("imu.dt", imu.dt, (k,)),
            _check_shape("imu.dtheta", imu.dtheta, (k, 3)),
            _check_shape("imu.dvel", imu.dvel, (k, 3)),
        ),
        _truth_topic(
            _times_ns(tru.t, "truth.t"),
            _degrees("truth.lat", tru.lat, m),
            _degrees("truth.lon", tru.lon, m),
            _check_shape("truth.h", tru.h, (m,)),
            *v_n.T,
            *euler.T,
        ),
    ]


def _imu_topic(ns: _PerChunk, dt, dtheta, dvel) -> _Topic:
    columns = {"dt_s": dt, "delta_theta_rad": dtheta, "delta_velocity_mps": dvel}
    return _Topic(TOPIC_IMU, IMU_SCHEMA, IMU_DEF, IMU_DTYPE, ns, columns)


def _truth_topic(ns: _PerChunk, *columns) -> _Topic:
    fields = dict(zip(_TRUTH_FIELDS, columns, strict=True))
    return _Topic(TOPIC_TRUTH, TRUTH_SCHEMA, TRUTH_DEF, TRUTH_DTYPE, ns, fields)


class BlockFeed:
    """The ``/imu`` and ``/truth`` of a flight made block by block as the writer asks for them
    (:func:`ingest.pipeline.synthesis`), and let go once their chunks are encoded: the file is
    written without the flight's 100 Hz streams in memory (a few blocks of them at a time).

    Parameters
    ----------
    blocks : iterator of (first step, truth block, IMU block), in order; the truth's blocks
        hold one sample more at the flight's end (:class:`ingest.pipeline.Synthesis`)
    steps : the IMU steps of the flight (the truth has one more sample)
    count : how many blocks make it (a progress bar's length)
    times : ``times(a, b)``, the truth's times of samples ``a .. b - 1`` (s, as stored), known
        before the blocks are made: the chunk plan needs them first
    """

    def __init__(
        self,
        blocks: Iterator[tuple],
        steps: int,
        count: int,
        times: Callable[[int, int], NDArray],
    ) -> None:
        from ingest.mcap_blocks import DtCounts

        self.steps, self.count, self.dt_counts = steps, count, DtCounts()
        self.on_block: Callable[[], None] | None = None  # called after each block is made
        self._source, self._times = blocks, times
        self._held: deque = deque()  # (first step, truth block, IMU block)
        self._made = 0  # steps made so far
        self._wanted = {"imu": 0, "truth": 0}  # the first row either topic still needs
        self._lock = threading.Lock()  # the encoding threads read while this one adds
        self.kept_at = np.zeros(0, dtype=np.int64)  # truth samples kept as they pass (keep())
        self._kept: list[TruthStream] = []

    def keep(self, index: NDArray) -> None:
        """Keep the truth's samples at ascending ``index`` as their blocks pass (:meth:`kept`):
        the filter's epochs, so that it need not read the truth back from the file."""
        self.kept_at = np.asarray(index, dtype=np.int64)

    def kept(self) -> tuple[NDArray, TruthStream]:
        """(indices, the truth's samples there), once the whole flight has been made."""
        parts = self._kept or [TruthStream.empty(0)]
        return self.kept_at, TruthStream(
            *(np.concatenate([getattr(p, k) for p in parts]) for k in vars(parts[0]))
        )

    def __len__(self) -> int:
        return self.steps

    def topics(self) -> list[_Topic]:
        n = self.steps
        if n and not 0 <= self._times(0, 1)[0] <= self._times(n, n + 1)[0] < MAX_NS / NS_PER_S:
            raise ValueError("truth.t must be finite, in [0, 104 days) s: cannot write MCAP.")
        imu = _FedRows(self, "imu", n, lambda a, b: self._times(a + 1, b + 1))
        tru = _FedRows(self, "truth", n + 1, self._times)
        topics = [
            _imu_topic(_PerChunk(seconds_to_ns, imu), imu.column("dt"), imu.column("dtheta"),
                       imu.column("dvel")),
            _truth_topic(
                _PerChunk(seconds_to_ns, tru),
                _PerChunk(_stored_degrees, tru.column("lat")),
                _PerChunk(_stored_degrees, tru.column("lon")),
                tru.column("h"),
                *(tru.column("v_n", i) for i in range(3)),
                *(tru.column("euler", i) for i in range(3)),
            ),
        ]  # fmt: skip
        for topic, kind in zip(topics, ("imu", "truth"), strict=True):
            topic.feed = (self, kind)
        return topics

    def ready(self, kind: str, stop: int) -> None:
        """Make blocks until rows ``.. stop - 1`` of ``kind`` are held (this thread only; a
        block makes both topics' rows, so ``kind`` only names the asker)."""
        while self._made < self.steps and self._made < stop:
            start, truth, imu = next(self._source)
            self.dt_counts.add(imu.dt)
            lo, hi = np.searchsorted(self.kept_at, [start, start + len(truth)])
            if hi > lo:
                self._kept.append(truth.rows(self.kept_at[lo:hi] - start))
            with self._lock:
                self._held.append((start, truth, imu))
            self._made = start + len(imu)
            if self.on_block is not None:
                self.on_block()

    def release(self, kind: str, below: int) -> None:
        """Rows of ``kind`` before ``below`` are written: blocks neither topic needs go."""
        with self._lock:
            self._wanted[kind] = max(self._wanted[kind], below)
            low = min(self._wanted.values())
            while self._held and self._held[0][0] + len(self._held[0][2]) <= low:
                self._held.popleft()

    def rows(self, kind: str, name: str, component: int | None, a: int, b: int) -> NDArray:
        """Rows ``a .. b - 1`` of field ``name`` (column ``component``) of ``kind``."""
        with self._lock:
            parts = []
            for start, truth, imu in self._held:
                values = getattr(truth if kind == "truth" else imu, name)
                lo, hi = max(a - start, 0), min(b - start, len(values))
                if hi > lo:
                    parts.append(values[lo:hi] if component is None else values[lo:hi, component])
        out = np.concatenate(parts) if len(parts) != 1 else parts[0]
        if len(out) != b - a:
            raise RuntimeError(f"{kind} rows {a}-{b} were let go before they were written")
        return out


@dataclass(frozen=True)
class _FedRows:
    """One topic of a :class:`BlockFeed`: its times (s) sliced as an array is, its columns."""

    feed: BlockFeed
    kind: str
    n: int
    times: Callable[[int, int], NDArray]

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, rows: slice) -> NDArray:
        a, b, _ = rows.indices(self.n)
        return self.times(a, b)

    def column(self, name: str, component: int | None = None) -> _FedColumn:
        return _FedColumn(self, name, component)


@dataclass(frozen=True)
class _FedColumn:
    rows: _FedRows
    name: str
    component: int | None

    def __len__(self) -> int:
        return self.rows.n

    def __getitem__(self, rows: slice) -> NDArray:
        a, b, _ = rows.indices(self.rows.n)
        return self.rows.feed.rows(self.rows.kind, self.name, self.component, a, b)


def _telemetry_topic(telemetry: Mapping[str, NDArray], telemetry_t: NDArray | None) -> _Topic:
    columns = list(telemetry)
    if not all(isinstance(c, str) for c in columns):
        raise ValueError("telemetry column names must be strings: cannot write MCAP.")
    values = np.zeros((0, len(columns)))
    if columns:
        try:
            values = np.column_stack([np.asarray(telemetry[c], dtype=np.float64) for c in columns])
        except ValueError as exc:
            raise ValueError(f"telemetry columns must be numeric and of one length: {exc}") from exc
    rows = len(values)
    if telemetry_t is not None:
        source, t = "telemetry_t, s since the first telemetry sample", telemetry_t
    else:
        # The raw rows carry the file's own time column under the file's own name and unit, so
        # no column is guessed at: every row is stamped 0 and keeps its order (sequence = row
        # index) and its values, which is what provenance needs.
        source, t = "none: every row is stamped 0", np.zeros(rows)
    dtype, names = _telemetry_dtype(columns)
    return _Topic(
        TOPIC_TELEMETRY,
        TELEMETRY_SCHEMA,
        TELEMETRY_DEF,
        dtype,
        _times_ns(_check_shape("telemetry time", t, (rows,)), "telemetry time"),
        {"values": values} if columns else {},
        {"names": np.frombuffer(names, dtype=np.uint8), "values_count": len(columns)},
        {TELEMETRY_COLUMNS_KEY: json.dumps(columns), TELEMETRY_TIME_KEY: source},
    )


def _metadata_records(metadata: Mapping[str, Mapping]) -> list[Metadata]:
    """streams.metadata as MCAP Metadata records: one per entry, each value as JSON text."""
    out = []
    for name, entry in metadata.items():
        if not isinstance(name, str) or not isinstance(entry, Mapping):
            raise ValueError(f"metadata {name!r} must be a str name mapping to a dict.")
        try:
            values = {str(k): json.dumps(v) for k, v in entry.items()}
        except (TypeError, ValueError) as exc:
            raise ValueError(f"metadata {name!r} is not JSON-serialisable: {exc}") from exc
        out.append(Metadata(name=name, metadata=values))
    return out


def _record_bytes(record: McapRecord) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _message_index_bytes(channel_id: int, log_time: NDArray, offsets: NDArray) -> bytes:
    """A MessageIndex record: (log time, offset) of each message, sorted by log time."""
    order = np.argsort(log_time, kind="stable")
    entries = np.empty((len(order), 2), dtype="<u8")
    entries[:, 0] = log_time[order]
    entries[:, 1] = offsets[order]
    body = entries.size * entries.itemsize
    head = struct.pack(
        "<BQHI", Opcode.MESSAGE_INDEX, MESSAGE_INDEX_FIXED_BYTES + body, channel_id, body
    )
    return head + entries.tobytes()


def _compress(raw: NDArray, compression: str) -> bytes:
    if compression == COMPRESSION_ZSTD:
        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(raw)
    if compression == COMPRESSION_LZ4:
        return lz4.frame.compress(raw)
    return raw.tobytes()


#: chunks encoded ahead of the writer (bounds the memory held by finished chunks)
ENCODE_AHEAD = 4


def _encoded_chunks(topics: list[_Topic], plan: list, compression: str) -> Iterator[tuple]:
    """(topic order, records, compressed bytes, CRC-32 of the records) of each planned chunk,
    in plan order, encoded on two worker threads: zstd, lz4 and crc32 release the GIL, so
    compressing the next chunks overlaps writing this one."""

    def encode(item):
        _, order, start, stop = item
        rec = topics[order].records(start, stop)
        raw = rec.view(np.uint8)
        return order, rec, _compress(raw, compression), zlib.crc32(raw)

    # a fed topic's rows are made here, before its chunk is handed to a thread, and let go
    # once no chunk of it still waiting to be encoded starts before them
    waiting: dict[int, deque] = {order: deque() for order in range(len(topics))}

    def done(order: int, stop: int, future) -> tuple:
        encoded = future.result()
        waiting[order].popleft()
        topics[order].release(waiting[order][0] if waiting[order] else stop)
        return encoded

    with ThreadPoolExecutor(max_workers=2) as pool:
        pending: deque = deque()
        for item in plan:
            _, order, start, stop = item
            topics[order].ready(stop)
            waiting[order].append(start)
            pending.append((order, stop, pool.submit(encode, item)))
            if len(pending) > ENCODE_AHEAD:
                yield done(*pending.popleft())
        while pending:
            yield done(*pending.popleft())


def _write_file(
    out: io.BufferedWriter, topics: list[_Topic], metadata: list[Metadata], compression: str
) -> None:
    """The whole MCAP file: header, schemas, channels, metadata, chunks, summary, footer."""
    schemas: dict[str, Schema] = {}
    channels: list[Channel] = []
    out.write(MCAP_MAGIC)
    out.write(_record_bytes(Header(profile=Profile.ROS2, library=LIBRARY)))
    for topic in topics:
        if topic.schema_name not in schemas:
            schemas[topic.schema_name] = Schema(
                id=len(schemas) + 1,
                name=topic.schema_name,
                encoding=SchemaEncoding.ROS2,
                data=topic.definition.encode(),
            )
            out.write(_record_bytes(schemas[topic.schema_name]))
        topic.channel_id = len(channels) + 1
        channel = Channel(
            id=topic.channel_id,
            topic=topic.topic,
            message_encoding=MessageEncoding.CDR,
            metadata=topic.metadata,
            schema_id=schemas[topic.schema_name].id,
        )
        channels.append(channel)
        out.write(_record_bytes(channel))

    metadata_indexes = []
    for record in metadata:
        data = _record_bytes(record)
        metadata_indexes.append(
            MetadataIndex(offset=out.tell(), length=len(data), name=record.name)
        )
        out.write(data)

    # Each topic is cut into chunks of about CHUNK_TARGET_BYTES; the chunks of all topics are
    # then written in order of their first log time so the file reads roughly in time order.
    plan, extremes = [], []
    for order, topic in enumerate(topics):
        per_chunk = max(1, CHUNK_TARGET_BYTES // topic.dtype.itemsize)
        lows, highs = [], []
        for start in range(0, len(topic.ns), per_chunk):
            stop = min(start + per_chunk, len(topic.ns))
            low, high = topic.ns.extremes(slice(start, stop))
            plan.append((low, order, start, stop))
            lows.append(low)
            highs.append(high)
        if lows:  # the topic's first and last log times, from its chunks'
            extremes.append((min(lows), max(highs)))
    plan.sort()

    chunk_indexes = []
    counts: dict[int, int] = {}
    for order, rec, data, crc in _encoded_chunks(topics, plan, compression):
        topic = topics[order]
        raw = rec.view(np.uint8)
        log_time = rec["log_time"]
        chunk = Chunk(
            compression=compression,
            data=data,
            message_start_time=int(log_time.min()),
            message_end_time=int(log_time.max()),
            uncompressed_crc=crc,
            uncompressed_size=raw.size,
        )
        chunk_start = out.tell()
        chunk_bytes = _record_bytes(chunk)
        out.write(chunk_bytes)
        index_start = out.tell()
        offsets = np.arange(len(rec), dtype=np.uint64) * np.uint64(topic.dtype.itemsize)
        index_bytes = _message_index_bytes(topic.channel_id, log_time, offsets)
        out.write(index_bytes)
        chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_bytes),
                message_index_offsets={topic.channel_id: index_start},
                message_index_length=len(index_bytes),
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=raw.size,
            )
        )
        counts[topic.channel_id] = counts.get(topic.channel_id, 0) + len(rec)

    # The data section CRC is optional (0 = not computed), as with the mcap library's default.
    out.write(_record_bytes(DataEnd(data_section_crc=0)))

    statistics = Statistics(
        message_count=sum(counts.values()),
        schema_count=len(schemas),
        channel_count=len(channels),
        attachment_count=0,
        metadata_count=len(metadata),
        chunk_count=len(chunk_indexes),
        message_start_time=min((low for low, _ in extremes), default=0),
        message_end_time=max((high for _, high in extremes), default=0),
        channel_message_counts=counts,
    )
    summary_start = out.tell()
    summary = bytearray()
    offsets_group = []
    for opcode, records in (
        (Opcode.SCHEMA, list(schemas.values())),
        (Opcode.CHANNEL, channels),
        (Opcode.STATISTICS, [statistics]),
        (Opcode.CHUNK_INDEX, chunk_indexes),
        (Opcode.METADATA_INDEX, metadata_indexes),
    ):
        if not records:
            continue
        group_start = summary_start + len(summary)
        for record in records:
            summary += _record_bytes(record)
        offsets_group.append(
            SummaryOffset(
                group_opcode=opcode,
                group_start=group_start,
                group_length=summary_start + len(summary) - group_start,
            )
        )
    summary_offset_start = summary_start + len(summary)
    for record in offsets_group:
        summary += _record_bytes(record)
    # The footer CRC covers the summary and the footer up to the CRC itself (MCAP spec).
    footer = Footer(summary_start, summary_offset_start, summary_crc=0)
    unsigned = _record_bytes(footer)[: -_U32.size]
    footer.summary_crc = zlib.crc32(unsigned, zlib.crc32(summary))
    out.write(summary)
    out.write(_record_bytes(footer))
    out.write(MCAP_MAGIC)


def write_mcap(
    path: str | Path,
    streams: Streams,
    *,
    telemetry_t: NDArray | None = None,
    compression: str = COMPRESSION_ZSTD,
) -> None:
    """Write the streams of one ingest run to an MCAP file, whole or not at all.

    Parameters
    ----------
    path : str or Path
        The output file; replaced if it exists. Written to a temporary file beside it first.
    streams : Streams
        What ingest produced. Times must be >= 0 s (seconds since the first telemetry sample).
    telemetry_t : (R,) array, optional
        Time of each telemetry row, s since the first telemetry sample (``Telemetry.t``).
        Without it every ``/telemetry`` message is stamped 0 (order and values are kept).
    compression : {"zstd", "lz4", ""}
        Chunk compression.

    Raises
    ------
    ValueError
        If the streams are inconsistent (shapes, times) or the metadata is not JSON.
    """
    if compression not in (COMPRESSION_ZSTD, COMPRESSION_LZ4, COMPRESSION_NONE):
        raise ValueError(f"unknown MCAP compression {compression!r}")
    topics = _topics(streams, telemetry_t)
    metadata = _metadata_records(streams.metadata)
    with atomic_output(path) as tmp, open(tmp, "wb") as out:
        _write_file(out, topics, metadata, compression)


def stored_times(t: NDArray) -> NDArray:
    """Times (s) as an MCAP keeps them: on the whole-nanosecond grid."""
    return ns_to_seconds(seconds_to_ns(t))


#: degree round trips after which every angle tried was a fixed point (two; 5 M random
#: angles and every latitude and longitude of il96 checked)
_ROUND_TRIPS = 4


def stored_angles(x: NDArray) -> NDArray:
    """Latitudes or longitudes (rad) as an MCAP keeps them: radians that are their own round
    trip through degrees, within 2 ulp of ``x``.

    The file holds ``degrees(y)`` and reading it gives ``radians(degrees(y))``, which is ``y``
    only if ``y`` is a fixed point of the round trip. One round trip from ``x`` leaves about
    one value in six short of one (by 1 ulp), a second reaches it; so the round trip is
    repeated until it changes nothing, and what a run works on is what a read gives back."""
    y = np.radians(np.degrees(np.asarray(x, dtype=np.float64)))
    for _ in range(_ROUND_TRIPS):
        again = np.radians(np.degrees(y))
        if np.array_equal(again, y, equal_nan=True):
            return y
        y = again
    raise ArithmeticError(f"angles not settled by {_ROUND_TRIPS} degree round trips")


def _stored_degrees(x: NDArray) -> NDArray:
    """What the file holds for angles ``x`` (rad): the degrees of their stored form."""
    degrees = np.degrees(x)
    if np.array_equal(np.radians(degrees), x, equal_nan=True):  # stored already (ingest's)
        return degrees
    return np.degrees(stored_angles(x))


def as_stored(streams: Streams, stored: Collection[str] = ()) -> Streams:
    """The streams exactly as :func:`read_mcap` returns them after :func:`write_mcap`.

    An MCAP keeps latitudes and longitudes in degrees and times in whole nanoseconds, so the
    round trip changes a latitude by at most 2 ulp (:func:`stored_angles`) and an off-grid
    time by at most 0.5 ns. Working on ``as_stored(streams)`` right after ingest makes a run on
    fresh streams and a run on the same streams read back from their MCAP bit-identical.

    Parameters
    ----------
    streams : Streams
        Streams as ingest produced them.
    stored : names of streams (``"imu"``, ``"truth"``) whose times and angles were made with
        :func:`stored_times` and :func:`stored_angles` already (ingest's synthesis, block by
        block): taken as they are, so that the long 100 Hz ones are not copied.

    Returns
    -------
    Streams
        New stream objects. Times (on the nanosecond grid), latitudes and longitudes (through
        degrees; of the streams named in ``stored``, the input's own arrays) and the GNSS
        position sigmas (through variances) are new arrays; every other
        array -- IMU dt and increments, heights, velocities, attitude, the other sigmas and
        the telemetry columns -- is the input's own array when it is already C-contiguous
        float64 (the values would not change), otherwise a float64 copy. So the result
        shares memory with ``streams``: change neither in place. Metadata goes through JSON
        (new objects).
    """

    def f8(x: NDArray) -> NDArray:
        # no copy where none is needed: for 11 h at 100 Hz a copy of the streams is ~0.55 GB
        return np.ascontiguousarray(x, dtype=np.float64)

    imu, truth = streams.imu, streams.truth
    if not isinstance(imu, BlockFeed):  # a feed makes them as stored
        t = f8 if "imu" in stored else stored_times
        imu = ImuStream(t=t(imu.t), dt=f8(imu.dt), dtheta=f8(imu.dtheta), dvel=f8(imu.dvel))
        t, angle = (f8, f8) if "truth" in stored else (stored_times, stored_angles)
        truth = TruthStream(
            t=t(truth.t),
            lat=angle(truth.lat),
            lon=angle(truth.lon),
            h=f8(truth.h),
            v_n=f8(truth.v_n),
            euler=f8(truth.euler),
        )
    gnss, baro = streams.gnss, streams.baro
    return Streams(
        imu=imu,
        truth=truth,
        gnss=GnssStream(
            t=stored_times(gnss.t),
            lat=stored_angles(gnss.lat),
            lon=stored_angles(gnss.lon),
            h=f8(gnss.h),
            v_n=f8(gnss.v_n),
            sigma_pos=np.sqrt(f8(gnss.sigma_pos) ** 2),
            sigma_vel=f8(gnss.sigma_vel),
        ),
        baro=BaroStream(t=stored_times(baro.t), h=f8(baro.h), sigma=f8(baro.sigma)),
        telemetry={name: f8(values) for name, values in streams.telemetry.items()},
        metadata={
            name: {str(key): json.loads(json.dumps(value)) for key, value in entry.items()}
            for name, entry in streams.metadata.items()
        },
    )
