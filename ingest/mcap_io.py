"""MCAP writer and reader for the ingest streams: ros2msg topics (CDR), serialised in bulk.

One file holds everything one ingest run produces. Every channel uses the ``ros2msg`` schema
encoding with the full message definition embedded, so Foxglove, PlotJuggler and Rerun's own
MCAP loader (``rerun mcap convert in.mcap -o out.rrd``) read it without this project. Log and
publish times are nanoseconds since the first telemetry sample, ``round(t * 1e9)``; the
``stamp`` field of every message holds the same instant. (Rerun reads these times as Unix
timestamps, i.e. January 1970, unless it is given ``--timeline-type duration``.)

Layout (:func:`describe_layout` returns this table):

{layout}

Conventions: geographic axes North, Up (H), East as in :mod:`fusion`; body axes X forward,
Y up, Z right wing. ``/gnss/fix`` is a standard ``sensor_msgs/msg/NavSatFix``, so its
covariance is in ROS's East-North-Up order; :func:`_nhe_to_enu` and :func:`_enu_to_nhe` are the
only places that convert. Message ``sequence`` numbers count the messages of each topic from 0,
and ``/telemetry`` message k is input row k.

How values come back from :func:`read_mcap`: exactly as :func:`as_stored` computes them, bit
for bit. IMU increments, dt, heights, velocities, attitude angles, sigmas, telemetry values and
metadata (JSON values) come back unchanged. Latitudes and longitudes are stored in degrees (what
every viewer expects, and what NavSatFix prescribes) and come back within 1 ulp of the radians
written (1e-16 rad, under a nanometre). Times are unchanged when they are whole nanoseconds
(``t == ns_to_seconds(seconds_to_ns(t))``), otherwise within half a nanosecond; equal times stay
equal, so ``imu.t[k] == truth.t[k + 1]`` survives. Telemetry rows are stamped with the
``telemetry_t`` given to :func:`write_mcap`, or 0 without it.

Speed: 3 h at 100 Hz is 2.2 M messages, so the fixed-layout messages are built as numpy
structured arrays that reproduce the CDR bytes (4-byte encapsulation header ``00 01 00 00``,
then little-endian fields aligned relative to the payload start), and whole chunks of Message
records are built, compressed and indexed at once. Each chunk holds one topic (so a reader of
``/imu`` alone decompresses only ``/imu`` chunks); chunks follow each other in order of their
first log time. Header, schema, channel, chunk, chunk index, statistics, metadata, summary
offset and footer records go through the ``mcap`` package's own record classes; only the
Message and MessageIndex records, millions of them, are laid out here with numpy (the tests
compare both against the ``mcap`` and ``mcap_ros2`` serialisers byte for byte).
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import zlib
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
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
from mcap.summary import Summary
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from numpy.typing import NDArray

from foundation.atomic import atomic_output
from foundation.errors import InputError
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream

__all__ = [
    "as_stored",
    "describe_layout",
    "ns_to_seconds",
    "read_mcap",
    "seconds_to_ns",
    "write_mcap",
]

# --------------------------------------------------------------------------------------------
# Constants of the file format
# --------------------------------------------------------------------------------------------

TOPIC_IMU = "/imu"
TOPIC_TRUTH = "/truth"
TOPIC_GNSS_FIX = "/gnss/fix"
TOPIC_GNSS_VELOCITY = "/gnss/velocity"
TOPIC_BARO = "/baro"
TOPIC_TELEMETRY = "/telemetry"

#: The MCAP file magic, at both ends of every file (MCAP spec, "Magic").
MCAP_MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "replay ingest.mcap_io"
NS_PER_S = 1_000_000_000
#: ROS 2 CDR encapsulation header: representation CDR_LE (0x0001, big-endian), options 0.
CDR_LE_ENCAPSULATION = np.array([0x00, 0x01, 0x00, 0x00], dtype=np.uint8)
#: Opcode byte and uint64 record length that start every MCAP record.
RECORD_PREFIX_BYTES = 1 + 8
#: Message record after its prefix: channel id u16, sequence u32, log time u64, publish time u64.
MESSAGE_FIXED_BYTES = 2 + 4 + 8 + 8
#: Message Index record after its prefix: channel id u16 and the byte length of its entries u32,
#: which are (log time u64, offset u64 into the uncompressed chunk) pairs.
MESSAGE_INDEX_FIXED_BYTES = 2 + 4
#: Uncompressed bytes per chunk: the library default, small enough for viewers to seek.
CHUNK_TARGET_BYTES = 1 << 20
#: zstd fast level -1: on noisy float64 it gives 4 % bigger files than the default level 3 but
#: compresses 3x and decompresses 2x faster (any zstd decoder reads every level).
ZSTD_LEVEL = -1
COMPRESSION_ZSTD = "zstd"
COMPRESSION_LZ4 = "lz4"
COMPRESSION_NONE = ""
#: Times must stay below 2**53 ns (104 days): float64 holds every whole nanosecond up to there,
#: so seconds -> ns -> seconds is exact (and the int32 seconds of a ROS stamp are far away).
MAX_NS = 2**53

#: sensor_msgs/NavSatFix constants (see the definition below).
GNSS_FRAME_ID = "gnss_antenna"
NAVSAT_STATUS_FIX = 0
NAVSAT_SERVICE_GPS = 1
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2
#: Row-major 3x3 covariance: the flat indices of the diagonal.
COVARIANCE_DIAGONAL = (0, 4, 8)
COVARIANCE_SIZE = 9

#: Axis permutations between our geographic order (N, H, E) and ROS's (E, N, U).
ENU_FROM_NHE = (2, 0, 1)
NHE_FROM_ENU = (1, 2, 0)

#: Channel metadata keys of /telemetry (the column names also survive a file with no rows).
TELEMETRY_COLUMNS_KEY = "columns"
TELEMETRY_TIME_KEY = "time_source"

SEPARATOR = "=" * 80
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")

# --------------------------------------------------------------------------------------------
# Message definitions (ros2msg text, embedded in the file)
# --------------------------------------------------------------------------------------------

_TIME_DEF = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_VECTOR3_DEF = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"


def _with_dependencies(main: str, *dependencies: str) -> str:
    """A ros2msg schema: the main definition, then each dependency after a separator line."""
    return "".join([main, *(f"{SEPARATOR}\n{dep}" for dep in dependencies)])


IMU_SCHEMA = "replay_msgs/msg/ImuIncrement"
IMU_DEF = _with_dependencies(
    """\
# One IMU step: increments over (stamp - dt_s, stamp], body axes X forward, Y up, Z right wing.
builtin_interfaces/Time stamp  # end of the step, since the first telemetry sample
float64 dt_s  # s, length of the step
geometry_msgs/Vector3 delta_theta_rad  # rad, integral of the angular rate w_ib_b
geometry_msgs/Vector3 delta_velocity_mps  # m/s, integral of the specific force f_b
""",
    _TIME_DEF,
    _VECTOR3_DEF,
)

TRUTH_SCHEMA = "replay_msgs/msg/TruthState"
TRUTH_DEF = _with_dependencies(
    """\
# The consistent reference motion, WGS-84; velocity on geographic axes North, Up, East.
builtin_interfaces/Time stamp  # since the first telemetry sample
float64 latitude_deg  # geodetic latitude
float64 longitude_deg
float64 height_m  # above the WGS-84 ellipsoid
float64 v_north_mps
float64 v_up_mps
float64 v_east_mps
float64 heading_rad  # psi, clockwise from north seen from above
float64 pitch_rad  # theta, nose up positive
float64 roll_rad  # gamma, right wing down positive
""",
    _TIME_DEF,
)

NAVSATFIX_SCHEMA = "sensor_msgs/msg/NavSatFix"
NAVSATFIX_DEF = _with_dependencies(
    """\
# Navigation Satellite fix for any Global Navigation Satellite System
# Specified using the WGS 84 reference ellipsoid
uint8 COVARIANCE_TYPE_UNKNOWN=0
uint8 COVARIANCE_TYPE_APPROXIMATED=1
uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2
uint8 COVARIANCE_TYPE_KNOWN=3
std_msgs/Header header
NavSatStatus status
float64 latitude  # deg
float64 longitude  # deg
float64 altitude  # m above the WGS 84 ellipsoid
float64[9] position_covariance  # m^2, East-North-Up, row-major
uint8 position_covariance_type
""",
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
    _TIME_DEF,
    """\
MSG: sensor_msgs/NavSatStatus
int8 STATUS_NO_FIX=-1
int8 STATUS_FIX=0
int8 STATUS_SBAS_FIX=1
int8 STATUS_GBAS_FIX=2
int8 status
uint16 SERVICE_GPS=1
uint16 SERVICE_GLONASS=2
uint16 SERVICE_COMPASS=4
uint16 SERVICE_GALILEO=8
uint16 service
""",
)

GNSS_VELOCITY_SCHEMA = "replay_msgs/msg/GnssVelocity"
GNSS_VELOCITY_DEF = _with_dependencies(
    """\
# GNSS velocity on geographic axes North, Up, East, with its 1-sigma accuracy.
builtin_interfaces/Time stamp  # since the first telemetry sample
float64 v_north_mps
float64 v_up_mps
float64 v_east_mps
float64 sigma_north_mps
float64 sigma_up_mps
float64 sigma_east_mps
""",
    _TIME_DEF,
)

BARO_SCHEMA = "replay_msgs/msg/BaroHeight"
BARO_DEF = _with_dependencies(
    """\
# Barometric height with its 1-sigma accuracy.
builtin_interfaces/Time stamp  # since the first telemetry sample
float64 height_m
float64 sigma_m
""",
    _TIME_DEF,
)

TELEMETRY_SCHEMA = "replay_msgs/msg/TelemetryRow"
TELEMETRY_DEF = _with_dependencies(
    """\
# One input telemetry row as read: values[i] is the column names[i] (provenance).
builtin_interfaces/Time stamp  # the row's time since the first telemetry sample
string[] names
float64[] values
""",
    _TIME_DEF,
)

# --------------------------------------------------------------------------------------------
# The documented layout (the README copies describe_layout())
# --------------------------------------------------------------------------------------------

_LAYOUT_ROWS: tuple[tuple[str, str, str, str, str], ...] = (
    # topic, type, field, unit, meaning
    (TOPIC_IMU, IMU_SCHEMA, "stamp", "s", "end of the 100 Hz step (= log time)"),
    ("", "", "dt_s", "s", "length of the step"),
    ("", "", "delta_theta_rad.{x,y,z}", "rad", "angle increment, body X fwd, Y up, Z right"),
    ("", "", "delta_velocity_mps.{x,y,z}", "m/s", "velocity increment, body axes"),
    (TOPIC_TRUTH, TRUTH_SCHEMA, "stamp", "s", "one per 100 Hz step, from the first sample"),
    ("", "", "latitude_deg, longitude_deg", "deg", "geodetic, WGS-84"),
    ("", "", "height_m", "m", "above the WGS-84 ellipsoid"),
    ("", "", "v_north_mps, v_up_mps, v_east_mps", "m/s", "velocity on geographic axes"),
    ("", "", "heading_rad, pitch_rad, roll_rad", "rad", "psi, theta, gamma as in `fusion`"),
    (TOPIC_GNSS_FIX, NAVSATFIX_SCHEMA, "header.stamp", "s", "fix time"),
    ("", "", "header.frame_id", "", f"`{GNSS_FRAME_ID}`"),
    ("", "", "status.status, status.service", "", "STATUS_FIX (0), SERVICE_GPS (1)"),
    ("", "", "latitude, longitude", "deg", "antenna, WGS-84"),
    ("", "", "altitude", "m", "above the WGS-84 ellipsoid"),
    ("", "", "position_covariance[9]", "m^2", "diag(sigma_E^2, sigma_N^2, sigma_U^2), ENU"),
    ("", "", "position_covariance_type", "", "DIAGONAL_KNOWN (2)"),
    (TOPIC_GNSS_VELOCITY, GNSS_VELOCITY_SCHEMA, "stamp", "s", "same times as /gnss/fix"),
    ("", "", "v_north_mps, v_up_mps, v_east_mps", "m/s", "velocity on geographic axes"),
    ("", "", "sigma_north_mps, sigma_up_mps, sigma_east_mps", "m/s", "1-sigma, same axes"),
    (TOPIC_BARO, BARO_SCHEMA, "stamp", "s", "measurement time"),
    ("", "", "height_m", "m", "barometric height"),
    ("", "", "sigma_m", "m", "1-sigma"),
    (TOPIC_TELEMETRY, TELEMETRY_SCHEMA, "stamp", "s", "the row's time (`telemetry_t`), else 0"),
    ("", "", "names[]", "", "input column names, the same in every row"),
    ("", "", "values[]", "as input", "row k of the input, values[i] in column names[i]"),
    (
        "(metadata)",
        "MCAP Metadata",
        "{key: JSON text}",
        "",
        "one record per `Streams.metadata` item",
    ),
)


def describe_layout() -> str:
    """The topics, message types and fields of the file, with units, as a Markdown table.

    Returns
    -------
    str
        A GitHub-flavoured Markdown table, one row per field (or group of like fields).
    """
    lines = ["| topic | type | field | unit | meaning |", "|---|---|---|---|---|"]
    for topic, msg_type, name, unit, meaning in _LAYOUT_ROWS:
        topic_cell = f"`{topic}`" if topic.startswith("/") else topic
        type_cell = f"`{msg_type}`" if "/" in msg_type else msg_type
        lines.append(f"| {topic_cell} | {type_cell} | `{name}` | {unit} | {meaning} |")
    return "\n".join(lines)


if __doc__:  # None under python -OO
    __doc__ = __doc__.replace("{layout}", describe_layout())

# --------------------------------------------------------------------------------------------
# Time and axis conversions
# --------------------------------------------------------------------------------------------


def seconds_to_ns(t: NDArray) -> NDArray[np.int64]:
    """Seconds since the first telemetry sample to whole nanoseconds, ``round(t * 1e9)``.

    Parameters
    ----------
    t : array_like
        Times in s.

    Returns
    -------
    ndarray of int64
        Times in ns.
    """
    return np.rint(np.asarray(t, dtype=np.float64) * NS_PER_S).astype(np.int64)


def ns_to_seconds(ns: NDArray) -> NDArray[np.float64]:
    """Nanoseconds to seconds, the float64 nearest to ``ns / 1e9``.

    Exact below ``MAX_NS`` (2**53 ns, 104 days), so ``ns_to_seconds(seconds_to_ns(t))`` puts
    any time on the nanosecond grid and is idempotent.

    Parameters
    ----------
    ns : array_like of int
        Times in ns.

    Returns
    -------
    ndarray of float64
        Times in s.
    """
    return np.asarray(ns, dtype=np.int64) / NS_PER_S


def _nhe_to_enu(v: NDArray) -> NDArray:
    """(..., 3) on our geographic axes (N, H, E) to ROS's (E, N, U). A pure permutation."""
    return np.asarray(v)[..., ENU_FROM_NHE]


def _enu_to_nhe(v: NDArray) -> NDArray:
    """(..., 3) on ROS's (E, N, U) to our geographic axes (N, H, E). A pure permutation."""
    return np.asarray(v)[..., NHE_FROM_ENU]


# --------------------------------------------------------------------------------------------
# CDR layouts as numpy structured dtypes of whole Message records
# --------------------------------------------------------------------------------------------

#: The Message record before its CDR payload; packed, no alignment (MCAP is not aligned).
_MESSAGE_HEADER = (
    ("opcode", "u1"),
    ("length", "<u8"),
    ("channel_id", "<u2"),
    ("sequence", "<u4"),
    ("log_time", "<u8"),
    ("publish_time", "<u8"),
    ("encapsulation", ("u1", (CDR_LE_ENCAPSULATION.size,))),
)
_PAYLOAD_START = RECORD_PREFIX_BYTES + MESSAGE_FIXED_BYTES + CDR_LE_ENCAPSULATION.size
_STAMP = (("stamp_sec", "<i4"), ("stamp_nanosec", "<u4"))


@dataclass(frozen=True)
class _Field:
    """One CDR field: numpy format, and its CDR alignment (default: the scalar size)."""

    name: str
    fmt: str | tuple
    align: int = 0


def _message_dtype(payload: Sequence[_Field | tuple]) -> np.dtype:
    """The structured dtype of a whole Message record whose CDR payload has these fields.

    CDR aligns each primitive to its own size (at most 8) counted from the end of the
    4-byte encapsulation header; there is no padding after the last field.
    """
    names, formats, offsets = [], [], []
    pos = 0
    for name, fmt in _MESSAGE_HEADER:
        names.append(name)
        formats.append(fmt)
        offsets.append(pos)
        pos += np.dtype(fmt).itemsize
    cdr = 0
    for item in payload:
        f = item if isinstance(item, _Field) else _Field(*item)
        dt = np.dtype(f.fmt)
        align = f.align or dt.base.itemsize
        cdr = -(-cdr // align) * align
        names.append(f.name)
        formats.append(f.fmt)
        offsets.append(_PAYLOAD_START + cdr)
        cdr += dt.itemsize
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": _PAYLOAD_START + cdr}
    )


def _cdr_string(value: str) -> bytes:
    """A CDR string without its leading alignment: uint32 length with the NUL, bytes, NUL."""
    raw = value.encode() + b"\0"
    return struct.pack("<I", len(raw)) + raw


def _cdr_string_sequence(values: Sequence[str]) -> bytes:
    """A CDR ``string[]`` that starts 4-aligned: count, then each string 4-aligned."""
    out = bytearray(struct.pack("<I", len(values)))
    for value in values:
        out += b"\0" * (-len(out) % 4)
        out += _cdr_string(value)
    return bytes(out)


_VEC3 = ("<f8", (3,))
_FRAME_ID_CDR = _cdr_string(GNSS_FRAME_ID)

IMU_DTYPE = _message_dtype(
    [*_STAMP, ("dt_s", "<f8"), ("delta_theta_rad", _VEC3), ("delta_velocity_mps", _VEC3)]
)
_TRUTH_FIELDS = (
    "latitude_deg",
    "longitude_deg",
    "height_m",
    "v_north_mps",
    "v_up_mps",
    "v_east_mps",
    "heading_rad",
    "pitch_rad",
    "roll_rad",
)
TRUTH_DTYPE = _message_dtype([*_STAMP, *((n, "<f8") for n in _TRUTH_FIELDS)])
NAVSATFIX_DTYPE = _message_dtype(
    [
        *_STAMP,
        # The constant frame_id string (length prefix included) is one opaque, 4-aligned field.
        _Field("frame_id", ("u1", (len(_FRAME_ID_CDR),)), 4),
        ("status", "i1"),
        ("service", "<u2"),
        ("latitude", "<f8"),
        ("longitude", "<f8"),
        ("altitude", "<f8"),
        ("position_covariance", ("<f8", (COVARIANCE_SIZE,))),
        ("position_covariance_type", "u1"),
    ]
)
_VELOCITY_FIELDS = (
    "v_north_mps",
    "v_up_mps",
    "v_east_mps",
    "sigma_north_mps",
    "sigma_up_mps",
    "sigma_east_mps",
)
GNSS_VELOCITY_DTYPE = _message_dtype([*_STAMP, *((n, "<f8") for n in _VELOCITY_FIELDS)])
BARO_DTYPE = _message_dtype([*_STAMP, ("height_m", "<f8"), ("sigma_m", "<f8")])


def _telemetry_dtype(columns: Sequence[str]) -> tuple[np.dtype, bytes]:
    """The record dtype of a telemetry row with these columns, and the CDR bytes of the names."""
    names = _cdr_string_sequence(columns)
    dtype = _message_dtype(
        [
            *_STAMP,
            _Field("names", ("u1", (len(names),)), 4),
            ("values_count", "<u4"),
            ("values", ("<f8", (len(columns),))),
        ]
    )
    return dtype, names


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


@dataclass
class _Topic:
    """One channel to write: its schema, record layout, log times and field sources."""

    topic: str
    schema_name: str
    definition: str
    dtype: np.dtype
    ns: NDArray[np.int64]
    columns: dict[str, NDArray] = field(default_factory=dict)  # field -> (n, ...) source
    constants: dict[str, object] = field(default_factory=dict)  # field -> value for every row
    metadata: dict[str, str] = field(default_factory=dict)
    channel_id: int = 0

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


def _times_ns(t: NDArray, what: str) -> NDArray[np.int64]:
    """Log times in ns, after checking that the times fit an MCAP log time exactly."""
    t = np.asarray(t, dtype=np.float64)
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0 and t.max() * NS_PER_S < MAX_NS):
        raise ValueError(f"{what} must be finite, in [0, 104 days) s: cannot write MCAP.")
    return seconds_to_ns(t)


def _check_shape(what: str, value: NDArray, shape: tuple[int, ...]) -> NDArray:
    value = np.asarray(value, dtype=np.float64)
    if value.shape != shape:
        raise ValueError(f"{what} has shape {value.shape}, expected {shape}: cannot write MCAP.")
    return value


def _topics(streams: Streams, telemetry_t: NDArray | None) -> list[_Topic]:
    """Every channel of the file, with its sources checked against the stream layout."""
    imu, tru, gnss, baro = streams.imu, streams.truth, streams.gnss, streams.baro
    k, m, g, b = len(imu.t), len(tru.t), len(gnss.t), len(baro.t)
    topics = [
        _Topic(
            TOPIC_IMU,
            IMU_SCHEMA,
            IMU_DEF,
            IMU_DTYPE,
            _times_ns(imu.t, "imu.t"),
            {
                "dt_s": _check_shape("imu.dt", imu.dt, (k,)),
                "delta_theta_rad": _check_shape("imu.dtheta", imu.dtheta, (k, 3)),
                "delta_velocity_mps": _check_shape("imu.dvel", imu.dvel, (k, 3)),
            },
        ),
    ]
    v_n = _check_shape("truth.v_n", tru.v_n, (m, 3))
    euler = _check_shape("truth.euler", tru.euler, (m, 3))
    topics.append(
        _Topic(
            TOPIC_TRUTH,
            TRUTH_SCHEMA,
            TRUTH_DEF,
            TRUTH_DTYPE,
            _times_ns(tru.t, "truth.t"),
            dict(
                zip(
                    _TRUTH_FIELDS,
                    (
                        np.degrees(_check_shape("truth.lat", tru.lat, (m,))),
                        np.degrees(_check_shape("truth.lon", tru.lon, (m,))),
                        _check_shape("truth.h", tru.h, (m,)),
                        *v_n.T,
                        *euler.T,
                    ),
                    strict=True,
                )
            ),
        )
    )
    sigma_pos_enu = _nhe_to_enu(_check_shape("gnss.sigma_pos", gnss.sigma_pos, (g, 3)))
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
                "latitude": np.degrees(_check_shape("gnss.lat", gnss.lat, (g,))),
                "longitude": np.degrees(_check_shape("gnss.lon", gnss.lon, (g,))),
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

    with ThreadPoolExecutor(max_workers=2) as pool:
        pending: deque = deque()
        for item in plan:
            pending.append(pool.submit(encode, item))
            if len(pending) > ENCODE_AHEAD:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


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
    plan = []
    for order, topic in enumerate(topics):
        per_chunk = max(1, CHUNK_TARGET_BYTES // topic.dtype.itemsize)
        for start in range(0, len(topic.ns), per_chunk):
            stop = min(start + per_chunk, len(topic.ns))
            plan.append((int(topic.ns[start:stop].min()), order, start, stop))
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

    non_empty = [t.ns for t in topics if len(t.ns)]
    statistics = Statistics(
        message_count=sum(counts.values()),
        schema_count=len(schemas),
        channel_count=len(channels),
        attachment_count=0,
        metadata_count=len(metadata),
        chunk_count=len(chunk_indexes),
        message_start_time=min((int(ns.min()) for ns in non_empty), default=0),
        message_end_time=max((int(ns.max()) for ns in non_empty), default=0),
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


def as_stored(streams: Streams) -> Streams:
    """The streams exactly as :func:`read_mcap` returns them after :func:`write_mcap`.

    An MCAP keeps latitudes and longitudes in degrees and times in whole nanoseconds, so the
    round trip changes a latitude by at most 1 ulp and an off-grid time by at most 0.5 ns.
    Working on ``as_stored(streams)`` right after ingest makes a run on fresh streams and a
    run on the same streams read back from their MCAP bit-identical.

    Parameters
    ----------
    streams : Streams
        Streams as ingest produced them.

    Returns
    -------
    Streams
        New stream objects. Times (on the nanosecond grid), latitudes and longitudes (through
        degrees) and the GNSS position sigmas (through variances) are new arrays; every other
        array -- IMU dt and increments, heights, velocities, attitude, the other sigmas and
        the telemetry columns -- is the input's own array when it is already C-contiguous
        float64 (the values would not change), otherwise a float64 copy. So the result
        shares memory with ``streams``: change neither in place. Metadata goes through JSON
        (new objects).
    """

    def t(x: NDArray) -> NDArray:
        return ns_to_seconds(seconds_to_ns(x))

    def angle(x: NDArray) -> NDArray:
        return np.radians(np.degrees(np.asarray(x, dtype=np.float64)))

    def f8(x: NDArray) -> NDArray:
        # no copy where none is needed: for 11 h at 100 Hz a copy of the streams is ~0.55 GB
        return np.ascontiguousarray(x, dtype=np.float64)

    imu, tru, gnss, baro = streams.imu, streams.truth, streams.gnss, streams.baro
    return Streams(
        imu=ImuStream(t=t(imu.t), dt=f8(imu.dt), dtheta=f8(imu.dtheta), dvel=f8(imu.dvel)),
        truth=TruthStream(
            t=t(tru.t),
            lat=angle(tru.lat),
            lon=angle(tru.lon),
            h=f8(tru.h),
            v_n=f8(tru.v_n),
            euler=f8(tru.euler),
        ),
        gnss=GnssStream(
            t=t(gnss.t),
            lat=angle(gnss.lat),
            lon=angle(gnss.lon),
            h=f8(gnss.h),
            v_n=f8(gnss.v_n),
            sigma_pos=np.sqrt(f8(gnss.sigma_pos) ** 2),
            sigma_vel=f8(gnss.sigma_vel),
        ),
        baro=BaroStream(t=t(baro.t), h=f8(baro.h), sigma=f8(baro.sigma)),
        telemetry={name: f8(values) for name, values in streams.telemetry.items()},
        metadata={
            name: {str(key): json.loads(json.dumps(value)) for key, value in entry.items()}
            for name, entry in streams.metadata.items()
        },
    )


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
        if rows.shape[1] != self.dtype.itemsize:
            return f"its messages have {rows.shape[1]} bytes, not {self.dtype.itemsize}"
        if self.filled + len(rows) > len(self.t):
            return "it has more messages than the file's statistics count"
        if not (rows[:, _ENCAPSULATION] == CDR_LE_ENCAPSULATION).all():
            return "its messages are not little-endian CDR"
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

    def __init__(self, path: Path, f: io.BufferedReader, file_size: int) -> None:
        self.path, self.f, self.file_size = path, f, file_size
        self.mcap: McapReader | None = None

    def fail(self, what: str, fix: str = _FIX, where: str | None = None) -> InputError:
        return InputError(what, fix, path=self.path, where=where)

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
        self.f.seek(index.chunk_start_offset)
        rec = self.f.read(index.chunk_length)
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

        Every chunk is decompressed into one reused buffer that stays in cache, and its
        fields are copied straight into the final arrays, so the only large allocations are
        the arrays returned.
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
        scratch = np.empty(max((i.uncompressed_size for i in indexes), default=0), np.uint8)
        for index in indexes:
            ids = set(index.message_index_offsets)
            if ids and not ids & set(columns):
                continue
            buf = scratch[: index.uncompressed_size]
            self.chunk_into(index, buf)
            for channel_id, rows in _messages(buf).items():
                target = columns.get(channel_id)
                if target is not None and (reason := target.fill(rows)):
                    raise self.fail(f"{target.topic}: {reason}.", where=f"topic {target.topic}")
        for channel_id, target in columns.items():
            expected = None if counts is None else counts.get(channel_id, 0)
            if reason := target.finish(expected):
                raise self.fail(f"{target.topic}: {reason}.", where=f"topic {target.topic}")
        return columns


def read_mcap(path: str | Path) -> Streams:
    """Read the streams back from an MCAP file written by :func:`write_mcap`.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.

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
    path = Path(path)
    try:
        f = open(path, "rb")  # closed by the with below
    except OSError as exc:
        raise InputError(
            f"cannot open the MCAP file ({exc.strerror}).",
            "Check the path and the permissions.",
            path=path,
        ) from None
    with f:
        reader = _Reader(path, f, os.fstat(f.fileno()).st_size)
        try:
            return _read(reader)
        except InputError:
            raise
        except _DAMAGE as exc:
            raise reader.fail(f"the MCAP file is damaged ({type(exc).__name__}: {exc}).") from None


def _read(reader: _Reader) -> Streams:
    summary = reader.summary()
    channels = reader.channels(summary)
    wanted = {
        TOPIC_IMU: IMU_DTYPE,
        TOPIC_TRUTH: TRUTH_DTYPE,
        TOPIC_GNSS_FIX: NAVSATFIX_DTYPE,
        TOPIC_GNSS_VELOCITY: GNSS_VELOCITY_DTYPE,
        TOPIC_BARO: BARO_DTYPE,
    }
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
    imu, tru = out[TOPIC_IMU], out[TOPIC_TRUTH]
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

    metadata = {}
    for record in reader.mcap.iter_metadata():
        metadata[record.name] = {k: json.loads(v) for k, v in record.metadata.items()}

    sigma_pos_enu = np.sqrt(fix.arrays["covariance"][:, COVARIANCE_DIAGONAL])
    return Streams(
        imu=ImuStream(t=imu.t, **imu.arrays),
        truth=TruthStream(
            t=tru.t,
            lat=np.radians(tru.arrays["lat_deg"]),
            lon=np.radians(tru.arrays["lon_deg"]),
            h=tru.arrays["h"],
            v_n=tru.arrays["v_n"],
            euler=tru.arrays["euler"],
        ),
        gnss=GnssStream(
            t=fix.t,
            lat=np.radians(fix.arrays["lat_deg"]),
            lon=np.radians(fix.arrays["lon_deg"]),
            h=fix.arrays["h"],
            v_n=vel.arrays["v_n"],
            sigma_pos=np.ascontiguousarray(_enu_to_nhe(sigma_pos_enu)),
            sigma_vel=vel.arrays["sigma"],
        ),
        baro=BaroStream(t=baro.t, h=baro.arrays["h"], sigma=baro.arrays["sigma"]),
        telemetry=telemetry,
        metadata=metadata,
    )
