"""The MCAP file of the ingest streams: topics, ros2msg message definitions (CDR) and the
numpy record layouts of their messages; what :mod:`ingest.mcap_write` writes and
:mod:`ingest.mcap_read` reads.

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
covariance is in ROS's East-North-Up order; :func:`ingest.frames.enu2nhe` and
:func:`~ingest.frames.nhe2enu` convert it. Message ``sequence`` numbers count the messages of
each topic from 0, and ``/telemetry`` message k is input row k.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["describe_layout", "ns_to_seconds", "seconds_to_ns"]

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
#: The writer named in every file's Header record (kept from when it was one module, so files
#: stay byte-identical).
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
#: zstd fast level -1: on noisy float64 files a little bigger than the default level 3's, but
#: compressed and decompressed several times faster (``benchmarks/bench_choices.py`` measures
#: both; any zstd decoder reads every level).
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
