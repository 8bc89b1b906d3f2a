"""MCAP reader of the ingest streams (:func:`read_mcap`); the file's layout is in
:mod:`ingest.mcap_schema`, the writer in :mod:`ingest.mcap_write`.

How values come back from :func:`read_mcap`: exactly as :func:`as_stored` computes them, bit
for bit. IMU increments, dt, heights, velocities, attitude angles, sigmas, telemetry values and
metadata (JSON values) come back unchanged. Latitudes and longitudes are stored in degrees (what
every viewer expects, and what NavSatFix prescribes) and come back within 2 ulp of the radians
written (1e-16 rad, under a nanometre; :func:`ingest.mcap_write.stored_angles`). Times are
unchanged when they are whole nanoseconds (``t == ns_to_seconds(seconds_to_ns(t))``), otherwise
within half a nanosecond; equal times stay equal, so ``imu.t[k] == truth.t[k + 1]`` survives.
Telemetry rows are stamped with the ``telemetry_t`` given to :func:`write_mcap`, or 0 without it.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import zlib
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from itertools import islice
from pathlib import Path
from typing import TypeVar

import lz4.frame
import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.records import (
    Channel,
    ChunkIndex,
)
from mcap.summary import Summary
from mcap.well_known import MessageEncoding, SchemaEncoding
from numpy.typing import NDArray

from foundation.errors import InputError
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.frames import enu2nhe
from ingest.mcap_schema import (
    _PAYLOAD_START,
    _U16,
    _U32,
    _U64,
    _VEC3,
    BARO_DEF,
    BARO_DTYPE,
    BARO_SCHEMA,
    CDR_LE_ENCAPSULATION,
    COMPRESSION_LZ4,
    COMPRESSION_NONE,
    COMPRESSION_ZSTD,
    COVARIANCE_DIAGONAL,
    COVARIANCE_SIZE,
    GNSS_VELOCITY_DEF,
    GNSS_VELOCITY_DTYPE,
    GNSS_VELOCITY_SCHEMA,
    IMU_DEF,
    IMU_DTYPE,
    IMU_SCHEMA,
    MCAP_MAGIC,
    NAVSATFIX_DEF,
    NAVSATFIX_DTYPE,
    NAVSATFIX_SCHEMA,
    NS_PER_S,
    RECORD_PREFIX_BYTES,
    TELEMETRY_COLUMNS_KEY,
    TELEMETRY_DEF,
    TELEMETRY_SCHEMA,
    TOPIC_BARO,
    TOPIC_GNSS_FIX,
    TOPIC_GNSS_VELOCITY,
    TOPIC_IMU,
    TOPIC_TELEMETRY,
    TOPIC_TRUTH,
    TRUTH_DEF,
    TRUTH_DTYPE,
    TRUTH_SCHEMA,
    _telemetry_dtype,
)

_T = TypeVar("_T")

__all__ = ["read_mcap"]

# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

_REQUIRED = {
    TOPIC_IMU: (IMU_SCHEMA, IMU_DEF),
    TOPIC_TRUTH: (TRUTH_SCHEMA, TRUTH_DEF),
    TOPIC_GNSS_FIX: (NAVSATFIX_SCHEMA, NAVSATFIX_DEF),
    TOPIC_GNSS_VELOCITY: (GNSS_VELOCITY_SCHEMA, GNSS_VELOCITY_DEF),
    TOPIC_BARO: (BARO_SCHEMA, BARO_DEF),
}
_OPTIONAL = {TOPIC_TELEMETRY: (TELEMETRY_SCHEMA, TELEMETRY_DEF)}

#: What each topic's records give back: output name -> (first field, numpy format). A vector
#: of consecutive float64 fields comes out as one (n, k) array.
_OUTPUTS: dict[str, dict[str, tuple[str, str | tuple]]] = {
    TOPIC_IMU: {"dt": ("dt_s", "<f8"), "dtheta": ("delta_theta_rad", _VEC3),
                "dvel": ("delta_velocity_mps", _VEC3)},
    TOPIC_TRUTH: {"lat_deg": ("latitude_deg", "<f8"), "lon_deg": ("longitude_deg", "<f8"),
                  "h": ("height_m", "<f8"), "v_n": ("v_north_mps", _VEC3),
                  "euler": ("heading_rad", _VEC3)},
    TOPIC_GNSS_FIX: {"lat_deg": ("latitude", "<f8"), "lon_deg": ("longitude", "<f8"),
                     "h": ("altitude", "<f8"),
                     "covariance": ("position_covariance", ("<f8", (COVARIANCE_SIZE,)))},
    TOPIC_GNSS_VELOCITY: {"v_n": ("v_north_mps", _VEC3), "sigma": ("sigma_north_mps", _VEC3)},
    TOPIC_BARO: {"h": ("height_m", "<f8"), "sigma": ("sigma_m", "<f8")},
}  # fmt: skip
_CHUNK_HEAD = struct.Struct("<QQQI")  # start time, end time, uncompressed size, CRC
#: Bytes that are the same in every Message record of one channel: opcode, length, channel id.
_SAME_IN_CHANNEL = RECORD_PREFIX_BYTES + _U16.size
_SEQUENCE_AT = _SAME_IN_CHANNEL
_LOG_TIME_AT = _SEQUENCE_AT + _U32.size
_ENCAPSULATION = slice(_PAYLOAD_START - CDR_LE_ENCAPSULATION.size, _PAYLOAD_START)
#: A chunk this large is a damaged index, not data (the mcap reader's own limit is 4 GiB).
MAX_CHUNK_BYTES = 1 << 30
#: threads decompressing chunks for :meth:`_Reader.read_channels`, and how many chunks they run
#: ahead of the copying (about a megabyte each as ``replay ingest`` writes them)
READ_THREADS, READ_AHEAD = 2, 6
_FIX = "Write it again with `replay ingest`."
#: What the mcap library, the decompressors, struct and json raise on a damaged file.
_DAMAGE = (McapError, struct.error, zstandard.ZstdError, RuntimeError, ValueError, KeyError,
           IndexError, EOFError, OverflowError, MemoryError)  # fmt: skip


def _fields_of(definition: str) -> list[str]:
    """A ros2msg definition without comments and blank lines: what decides the layout."""
    lines = (re.sub(r"#.*", "", line).strip() for line in definition.splitlines())
    return [" ".join(line.split()) for line in lines if line]


def _field(rows: NDArray, offset: int, fmt: str | tuple) -> NDArray:
    """A strided view of the field at ``offset`` of (n, size) uint8 records.

    Viewing the records through a one-field structured dtype lets numpy copy whole float64s
    (or whole vectors) instead of single bytes.
    """
    one = {"names": ["f"], "formats": [fmt], "offsets": [offset], "itemsize": rows.shape[1]}
    return rows.view(np.dtype(one))[:, 0]["f"]


def _messages(buf: NDArray) -> dict[int, NDArray]:
    """The Message records in a decompressed chunk by channel id, as (n, size) uint8 arrays.

    Our chunks hold equal-size messages of one channel: that case is checked and viewed in
    one go, without a copy. Anything else (a file re-chunked by another tool, with schema or
    channel records inside chunks) is walked record by record: slower, but still correct.
    """
    if buf.size == 0:
        return {}
    (length,) = _U64.unpack_from(buf, 1)
    size = RECORD_PREFIX_BYTES + length
    if buf[0] == Opcode.MESSAGE and size > _PAYLOAD_START and buf.size % size == 0:
        rows = buf.reshape(-1, size)
        if (rows[:, :_SAME_IN_CHANNEL] == rows[0, :_SAME_IN_CHANNEL]).all():
            (channel_id,) = _U16.unpack_from(buf, RECORD_PREFIX_BYTES)
            return {channel_id: rows}
    found: dict[int, list[NDArray]] = {}
    pos = 0
    while pos < buf.size:
        (length,) = _U64.unpack_from(buf, pos + 1)
        end = pos + RECORD_PREFIX_BYTES + length
        if end > buf.size:
            raise ValueError("a record overruns its chunk")
        if buf[pos] == Opcode.MESSAGE:
            (channel_id,) = _U16.unpack_from(buf, pos + RECORD_PREFIX_BYTES)
            found.setdefault(channel_id, []).append(buf[pos:end])
        pos = end
    out = {}
    for channel_id, records in found.items():
        if len({r.size for r in records}) > 1:
            raise ValueError(f"the messages of channel {channel_id} differ in size")
        out[channel_id] = np.stack(records)
    return out


def record_problem(rows: NDArray, dtype: np.dtype) -> str | None:
    """Why the Message records ``rows`` (n, size) are not records of ``dtype``, or None."""
    if rows.shape[1] != dtype.itemsize:
        return f"its messages have {rows.shape[1]} bytes, not {dtype.itemsize}"
    if not (rows[:, _ENCAPSULATION] == CDR_LE_ENCAPSULATION).all():
        return "its messages are not little-endian CDR"
    return None


def truth_stream(t: NDArray, fields: Mapping[str, NDArray]) -> TruthStream:
    """The truth from its times (s) and the ``/truth`` fields as stored (degrees to radians)."""
    return TruthStream(
        t=t,
        lat=np.radians(fields["lat_deg"]),
        lon=np.radians(fields["lon_deg"]),
        h=fields["h"],
        v_n=fields["v_n"],
        euler=fields["euler"],
    )


class _Columns:
    """The output arrays of one topic, filled chunk by chunk straight from the records."""

    def __init__(self, topic: str, dtype: np.dtype, outputs: Mapping, capacity: int) -> None:
        self.topic, self.dtype, self.filled = topic, dtype, 0
        self.fields = {key: (dtype.fields[first][1], fmt) for key, (first, fmt) in outputs.items()}
        self.t = np.empty(capacity)
        self.sequence = np.empty(capacity, dtype=np.int64)
        self.arrays = {}
        for key, (_, fmt) in self.fields.items():
            dt = np.dtype(fmt)
            self.arrays[key] = np.empty((capacity, *dt.shape), dtype=dt.base)

    def fill(self, rows: NDArray) -> str | None:
        """Append the records ``rows``; a reason when they do not fit this topic."""
        if reason := record_problem(rows, self.dtype):
            return reason
        if self.filled + len(rows) > len(self.t):
            return "it has more messages than the file's statistics count"
        span = slice(self.filled, self.filled + len(rows))
        # uint64 ns to float64 is exact below 2**53 ns (104 days); divided in place below.
        self.t[span] = _field(rows, _LOG_TIME_AT, "<u8")
        self.sequence[span] = _field(rows, _SEQUENCE_AT, "<u4")
        for key, (offset, fmt) in self.fields.items():
            self.arrays[key][span] = _field(rows, offset, fmt)
        self.filled += len(rows)
        return None

    def finish(self, expected: int | None) -> str | None:
        """Trim, order by sequence number, convert ns to s; a reason when messages are missing."""
        n = self.filled
        if expected is not None and n != expected:
            return f"it has {n} messages where the file's statistics count {expected}"
        seq = self.sequence[:n]
        self.t = self.t[:n]
        self.arrays = {key: a[:n] for key, a in self.arrays.items()}
        if not np.array_equal(seq, np.arange(n)):
            order = np.argsort(seq, kind="stable")
            if not np.array_equal(seq[order], np.arange(n)):
                return "messages are missing (its sequence numbers are not 0, 1, 2, ...)"
            self.t = self.t[order]
            self.arrays = {key: a[order] for key, a in self.arrays.items()}
        self.t /= NS_PER_S
        return None


class _Reader:
    """One open file being read: every failure becomes an InputError naming it."""

    def __init__(self, path: Path, f: io.BufferedReader, file_size: int, fix: str = _FIX) -> None:
        self.path, self.f, self.file_size, self.fix = path, f, file_size, fix
        self.mcap: McapReader | None = None

    def fail(self, what: str, fix: str | None = None, where: str | None = None) -> InputError:
        """``what`` went wrong; ``fix`` (default: the reading's own) says what to do."""
        return InputError(what, fix or self.fix, path=self.path, where=where)

    def summary(self) -> Summary:
        """The summary section, after checking that the file is whole MCAP."""
        f = self.f
        if self.file_size == 0:
            raise self.fail("the file is empty, not an MCAP recording.")
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise self.fail(
                "this is not an MCAP file (it does not start with the MCAP magic bytes).",
                "Pass the .mcap written by `replay ingest`.",
            )
        f.seek(-len(MCAP_MAGIC), os.SEEK_END)
        if self.file_size < 2 * len(MCAP_MAGIC) or f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise self.fail(
                "the MCAP file is incomplete: it stops before its closing magic bytes, so it "
                "was cut short (a partial copy or download) or its writer was interrupted.",
                "Copy it again, or write it again with `replay ingest`.",
            )
        f.seek(0)
        try:
            self.mcap = make_reader(f)
            summary = self.mcap.get_summary()
        except _DAMAGE as exc:
            raise self.fail(f"its summary section cannot be read ({exc}).") from None
        if summary is None:
            raise self.fail("the MCAP file has no summary section (its index of chunks).")
        return summary

    def channels(self, summary: Summary) -> dict[str, Channel]:
        """Our channels by topic, each checked to carry our schema."""
        by_topic = {c.topic: c for c in summary.channels.values()}
        missing = [t for t in _REQUIRED if t not in by_topic]
        if TOPIC_IMU in missing or TOPIC_TRUTH in missing:
            found = ", ".join(sorted(by_topic)) or "none"
            absent = " or ".join(t for t in (TOPIC_IMU, TOPIC_TRUTH) if t in missing)
            raise self.fail(
                f"this MCAP has no {absent} topic, so it was not written by `replay ingest` "
                f"(topics found: {found}).",
                "Pass the .mcap written by `replay ingest`, or convert your recording first.",
            )
        if missing:
            raise self.fail(
                f"the topics {', '.join(missing)} are missing, which `replay ingest` always "
                "writes: the file was filtered or written by another tool.",
            )
        for topic, (schema_name, definition) in {**_REQUIRED, **_OPTIONAL}.items():
            channel = by_topic.get(topic)
            if channel is None:
                continue
            schema = summary.schemas.get(channel.schema_id)
            ours = (
                schema is not None
                and schema.name == schema_name
                and schema.encoding == SchemaEncoding.ROS2
                and channel.message_encoding == MessageEncoding.CDR
                and _fields_of(schema.data.decode(errors="replace")) == _fields_of(definition)
            )
            if not ours:
                theirs = f"{schema.name} ({schema.encoding})" if schema else "no schema"
                raise self.fail(
                    f"topic {topic} carries {theirs} / {channel.message_encoding}, not this "
                    f"project's {schema_name} (ros2msg / cdr) with its definition: the file "
                    "was written by another tool or another version of replay.",
                    "Pass the .mcap written by this version of `replay ingest`.",
                    where=f"topic {topic}",
                )
        return by_topic

    def chunk_into(self, index: ChunkIndex, out: NDArray) -> None:
        """Decompress one chunk into ``out`` (uint8, its uncompressed size); size, CRC checked."""
        where = f"chunk at byte {index.chunk_start_offset}"
        if index.chunk_start_offset + index.chunk_length > self.file_size:
            raise self.fail("a chunk lies beyond the end of the file.", where=where)
        # a positioned read: threads decode chunks of one open file at once (read_channels)
        rec = os.pread(self.f.fileno(), index.chunk_length, index.chunk_start_offset)
        if len(rec) != index.chunk_length or rec[0] != Opcode.CHUNK:
            raise self.fail("the chunk index points at no chunk.", where=where)
        _, _, size, crc = _CHUNK_HEAD.unpack_from(rec, RECORD_PREFIX_BYTES)
        pos = RECORD_PREFIX_BYTES + _CHUNK_HEAD.size
        (name_len,) = _U32.unpack_from(rec, pos)
        compression = rec[pos + _U32.size : pos + _U32.size + name_len].decode()
        pos += _U32.size + name_len
        (data_len,) = _U64.unpack_from(rec, pos)
        data = memoryview(rec)[pos + _U64.size : pos + _U64.size + data_len]
        if size != out.size:
            raise self.fail("the chunk and its index disagree on its size.", where=where)
        if compression == COMPRESSION_ZSTD:
            # Straight into the (warm, reused) buffer: no intermediate bytes object.
            with zstandard.ZstdDecompressor().stream_reader(data) as stream:
                filled = 0
                while filled < size and (got := stream.readinto(out[filled:])):
                    filled += got
                complete = filled == size and not stream.read(1)
        elif compression in (COMPRESSION_LZ4, COMPRESSION_NONE):
            raw = lz4.frame.decompress(data) if compression == COMPRESSION_LZ4 else data
            complete = len(raw) == size
            out[: min(size, len(raw))] = np.frombuffer(raw, np.uint8)[:size]
        else:
            raise self.fail(f"chunk compression {compression!r} is not supported.", where=where)
        if not complete or (crc != 0 and zlib.crc32(out) != crc):
            raise self.fail("a chunk is damaged (its size or CRC does not match).", where=where)

    def read_channels(self, summary: Summary, dtypes: Mapping[int, tuple]) -> dict[int, _Columns]:
        """Fill the columns of the wanted channels (id -> (topic, dtype, outputs)), chunk by chunk.

        Threads decompress, check and split the next chunks (:data:`READ_THREADS`, at most
        :data:`READ_AHEAD` chunks ahead: zstd and the CRC release the GIL) while this one copies
        each chunk's fields, in file order, straight into the final arrays: the chunks come out
        in the order they were read one at a time, so a damaged file fails at the same chunk.
        """
        indexes = sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
        for index in indexes:
            if index.uncompressed_size > MAX_CHUNK_BYTES:
                raise self.fail(
                    f"a chunk claims {index.uncompressed_size} bytes: the index is damaged.",
                    where=f"chunk at byte {index.chunk_start_offset}",
                )
        counts = summary.statistics.channel_message_counts if summary.statistics else None
        columns = {}
        for channel_id, (topic, dtype, outputs) in dtypes.items():
            if counts is not None:
                capacity = counts.get(channel_id, 0)
            else:  # no statistics: an upper bound, trimmed after reading
                holding = (i for i in indexes if channel_id in i.message_index_offsets)
                capacity = sum(i.uncompressed_size for i in holding) // dtype.itemsize
            columns[channel_id] = _Columns(topic, dtype, outputs, capacity)
        todo = iter(
            [
                i
                for i in indexes
                if not i.message_index_offsets or set(i.message_index_offsets) & set(columns)
            ]
        )

        def decoded(index: ChunkIndex) -> dict[int, NDArray]:
            buf = np.empty(index.uncompressed_size, np.uint8)
            self.chunk_into(index, buf)
            return _messages(buf)

        with ThreadPoolExecutor(READ_THREADS, thread_name_prefix="mcap-read") as pool:
            ahead = deque(pool.submit(decoded, i) for i in islice(todo, READ_AHEAD))
            try:
                while ahead:
                    messages = ahead.popleft().result()
                    if (index := next(todo, None)) is not None:
                        ahead.append(pool.submit(decoded, index))
                    for channel_id, rows in messages.items():
                        target = columns.get(channel_id)
                        if target is not None and (reason := target.fill(rows)):
                            raise self.fail(
                                f"{target.topic}: {reason}.", where=f"topic {target.topic}"
                            )
            finally:
                for future in ahead:  # a failure: the chunks still waiting are not wanted
                    future.cancel()
        for channel_id, target in columns.items():
            expected = None if counts is None else counts.get(channel_id, 0)
            if reason := target.finish(expected):
                raise self.fail(f"{target.topic}: {reason}.", where=f"topic {target.topic}")
        return columns


def read_mcap(path: str | Path, hold_steps: int | None = None, fix: str = _FIX) -> Streams:
    """Read the streams back from an MCAP file written by :func:`write_mcap`.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    hold_steps : int, optional
        Read the IMU and the truth whole only up to this many IMU steps; a longer flight's
        come as :class:`ingest.mcap_blocks.StoredImu` and ``StoredTruth``, read a block at a
        time when the filter asks (a file without the writer's layout is read whole).
        Default: always whole.
    fix : str
        What a damaged file's message tells the user to do (also when a stream read a block at
        a time finds a chunk damaged later).

    Returns
    -------
    Streams
        The streams as written (see the module docstring for what is bit-exact).

    Raises
    ------
    InputError
        If the file cannot be opened, is not MCAP, is truncated or damaged, or was not
        written by this version of ``replay ingest``.
    """
    return _reading(Path(path), lambda reader: _read(reader, hold_steps), fix)


def read_metadata(path: str | Path) -> dict[str, dict]:
    """Only the metadata records of an MCAP written by :func:`write_mcap` (name -> values),
    through its summary's index, without the messages: what a cache lookup needs to know
    before reading a whole file. Raises InputError as :func:`read_mcap` does."""

    def metadata(reader: _Reader) -> dict[str, dict]:
        reader.channels(reader.summary())
        return _metadata(reader)

    return _reading(Path(path), metadata)


def _reading(path: Path, read: Callable[[_Reader], _T], fix: str = _FIX) -> _T:
    """``read`` on the open file, every failure as an InputError naming it; ``fix``: what a
    damaged file's message tells the user to do."""
    try:
        f = open(path, "rb")  # closed by the with below
    except OSError as exc:
        raise InputError(
            f"cannot open the MCAP file ({exc.strerror}).",
            "Check the path and the permissions.",
            path=path,
        ) from None
    with f:
        reader = _Reader(path, f, os.fstat(f.fileno()).st_size, fix)
        try:
            return read(reader)
        except InputError:
            raise
        except _DAMAGE as exc:
            raise reader.fail(f"the MCAP file is damaged ({type(exc).__name__}: {exc}).") from None


def _stored(path: Path, summary: Summary, channels: dict, hold_steps: int | None, fix: str):
    """(StoredImu, StoredTruth) of a flight longer than ``hold_steps`` whose file has the
    writer's layout (:mod:`ingest.mcap_blocks`); else None (read whole)."""
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    steps = counts.get(channels[TOPIC_IMU].id, 0)
    if hold_steps is None or steps <= hold_steps:
        return None
    from ingest.mcap_blocks import StoredImu, StoredTruth, stored_layout

    chunks = stored_layout(path, summary, channels, fix)
    if chunks is None:
        return None
    truth = chunks[TOPIC_TRUTH]
    return (
        StoredImu(chunks[TOPIC_IMU], 0, steps),
        StoredTruth(truth, 0, int(truth.starts[-1])),
    )


def _metadata(reader: _Reader) -> dict[str, dict]:
    return {
        record.name: {k: json.loads(v) for k, v in record.metadata.items()}
        for record in reader.mcap.iter_metadata()
    }


def _read(reader: _Reader, hold_steps: int | None = None) -> Streams:
    summary = reader.summary()
    channels = reader.channels(summary)
    stored = _stored(reader.path, summary, channels, hold_steps, reader.fix)
    wanted = {
        TOPIC_IMU: IMU_DTYPE,
        TOPIC_TRUTH: TRUTH_DTYPE,
        TOPIC_GNSS_FIX: NAVSATFIX_DTYPE,
        TOPIC_GNSS_VELOCITY: GNSS_VELOCITY_DTYPE,
        TOPIC_BARO: BARO_DTYPE,
    }
    if stored is not None:
        del wanted[TOPIC_IMU], wanted[TOPIC_TRUTH]
    outputs = dict(_OUTPUTS)
    columns: list[str] = []
    if TOPIC_TELEMETRY in channels:
        columns = json.loads(channels[TOPIC_TELEMETRY].metadata.get(TELEMETRY_COLUMNS_KEY, "[]"))
        if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
            raise reader.fail(f"the column list of {TOPIC_TELEMETRY} is not a list of names.")
        tele_dtype, tele_names = _telemetry_dtype(columns)
        wanted[TOPIC_TELEMETRY] = tele_dtype
        outputs[TOPIC_TELEMETRY] = {
            "names": ("names", ("u1", (len(tele_names),))),
            "values": ("values", ("<f8", (len(columns),))),
        }
    got = reader.read_channels(
        summary, {channels[t].id: (t, d, outputs[t]) for t, d in wanted.items()}
    )
    out = {t: got[channels[t].id] for t in wanted}
    fix, vel, baro = out[TOPIC_GNSS_FIX], out[TOPIC_GNSS_VELOCITY], out[TOPIC_BARO]
    if not np.array_equal(fix.t, vel.t):
        raise reader.fail(
            f"{TOPIC_GNSS_FIX} and {TOPIC_GNSS_VELOCITY} do not pair up one to one in time."
        )

    telemetry: dict[str, NDArray] = {}
    if TOPIC_TELEMETRY in out:
        tele = out[TOPIC_TELEMETRY].arrays
        # Every row repeats the column names: they must be the channel's list.
        if len(tele["names"]) and not (tele["names"] == np.frombuffer(tele_names, np.uint8)).all():
            raise reader.fail(f"the column names on {TOPIC_TELEMETRY} differ from its channel's.")
        values = tele["values"]
        telemetry = {c: np.ascontiguousarray(values[:, i]) for i, c in enumerate(columns)}

    metadata = _metadata(reader)

    sigma_pos_enu = np.sqrt(fix.arrays["covariance"][:, COVARIANCE_DIAGONAL])
    if stored is not None:
        imu_stream, truths = stored
    else:
        imu, tru = out[TOPIC_IMU], out[TOPIC_TRUTH]
        imu_stream, truths = ImuStream(t=imu.t, **imu.arrays), truth_stream(tru.t, tru.arrays)
    return Streams(
        imu=imu_stream,
        truth=truths,
        gnss=GnssStream(
            t=fix.t,
            lat=np.radians(fix.arrays["lat_deg"]),
            lon=np.radians(fix.arrays["lon_deg"]),
            h=fix.arrays["h"],
            v_n=vel.arrays["v_n"],
            sigma_pos=np.ascontiguousarray(enu2nhe(sigma_pos_enu)),
            sigma_vel=vel.arrays["sigma"],
        ),
        baro=BaroStream(t=baro.t, h=baro.arrays["h"], sigma=baro.arrays["sigma"]),
        telemetry=telemetry,
        metadata=metadata,
    )
