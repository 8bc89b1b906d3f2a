"""Real IMU + GNSS logs to streams: PX4 ULog (through ``pyulog``) and a plain IMU + GNSS CSV.

Here the IMU increments are *measured*, not synthesised: the filter replays the log's own
sensors, and ``truth`` is the autopilot's own estimate when the log carries one. That is a
*reference*, not the truth: the "errors" of a run are our filter minus the autopilot's
filter, and the instrument-error states have no truth at all (their ``truth`` is NaN; there
are no drawn errors and no ``errors`` metadata).

Formats (``--format``, or by suffix and header: ``auto``)
---------------------------------------------------------
``ulog`` (``.ulg``)
    A PX4 log, parsed with ``pyulog``. Topics read (instance 0):

    ===============================  ==========================================================
    IMU (one of, first found)        ``vehicle_imu``: ``delta_angle``, ``delta_velocity`` over
                                     ``delta_angle_dt``, ``delta_velocity_dt`` (the sensor's
                                     own integrals) at ``timestamp_sample``;
                                     ``sensor_combined``: ``gyro_rad``, ``accelerometer_m_s2``
                                     (the mean over ``gyro_integral_dt`` and
                                     ``accelerometer_integral_dt``; rate samples when those
                                     are absent), the accelerometer at ``timestamp +
                                     accelerometer_timestamp_relative``. Body axes
                                     forward-right-down.
    GNSS (one of)                    ``vehicle_gps_position`` or ``sensor_gps``: ``lat``,
                                     ``lon`` (1e-7 deg) or ``latitude_deg``, ``longitude_deg``;
                                     ``alt_ellipsoid`` (mm) or ``altitude_ellipsoid_m``,
                                     else the MSL altitude with a warning; ``vel_n_m_s``,
                                     ``vel_e_m_s``, ``vel_d_m_s``; ``eph``, ``epv``,
                                     ``s_variance_m_s`` (accuracies); fixes with ``fix_type``
                                     below 3 (no 3-D fix) are dropped with a warning.
    reference (optional)             position: ``vehicle_global_position`` (``lat``, ``lon``,
                                     ``alt``), else ``vehicle_local_position`` (``x``, ``y``,
                                     ``z`` about ``ref_lat``, ``ref_lon``, ``ref_alt``, PX4's
                                     azimuthal-equidistant projection); velocity:
                                     ``vehicle_global_position`` ``vel_n/e/d`` (old logs),
                                     else ``vehicle_local_position`` ``vx``, ``vy``, ``vz``;
                                     attitude: ``vehicle_attitude`` ``q`` (body to earth,
                                     w x y z).
    baro (optional)                  ``vehicle_air_data`` ``baro_alt_meter``.
    ===============================  ==========================================================

``imu-csv`` (``.csv`` whose header has ``gyro_x_radps``)
    One CSV, one clock, each row an IMU sample, a GNSS fix, a reference sample, or several at
    once; a group is read from a row when its first column has a value there, and then all of
    its columns must. Any order of columns, extra columns ignored, rows of each kind in
    increasing time.

    ==================================================  ===========================================
    ``time_s``                                          s, any origin, the same clock for all
    ``gyro_x_radps``, ``gyro_y_radps``, ``gyro_z_radps``  rate samples, rad/s, body forward-right-
                                                        down (the IMU's own axes, as logged)
    ``accel_x_mps2``, ``accel_y_mps2``, ``accel_z_mps2``  specific force, m/s^2, forward-right-down
                                                        (about (0, 0, -9.8) level at rest)
    ``lat_deg``, ``lon_deg``, ``alt_m``                  GNSS fix, WGS-84, height above the
                                                        ellipsoid
    ``vn_mps``, ``ve_mps``, ``vd_mps``                   GNSS velocity north, east, down
    ``sigma_h_m``, ``sigma_v_m``, ``sigma_vel_mps``      optional GNSS 1-sigma (default 3 m,
                                                        5 m, 0.1 m/s)
    ``ref_lat_deg``, ``ref_lon_deg``, ``ref_alt_m``      optional reference position
    ``ref_vn_mps``, ``ref_ve_mps``, ``ref_vd_mps``       optional reference velocity
    ``ref_heading_deg``, ``ref_pitch_deg``,              optional reference attitude
    ``ref_roll_deg``
    ==================================================  ===========================================

The axes of both are converted by :mod:`ingest.frames` (body forward-right-down to ours,
north-east-down to north-up-east); attitude angles need no conversion.

How the streams are built
-------------------------
* A uniform grid at ``rate_hz`` (default 100 Hz, as ingest) starts at the first GNSS fix at
  which the IMU (both triads) and the reference (if any) have started, and ends where the IMU
  ends; ``t = 0`` there, ``metadata["run"]["t0_in_file_s"]`` is that instant on the log's clock.
* IMU increments: the integral of each triad over each grid step. A sensor's own mean over its
  interval (integrated values) is held over that interval; rate samples are integrated by the
  trapezoid rule. The running integral is interpolated at the grid times and differenced, so
  nothing is lost or counted twice whatever the two rates. (Increments are summed as vectors
  within a step: the coning of sub-steps is neglected, ~1e-9 rad per step at 100 Hz.)
* GNSS: every fix inside the grid, moved to the nearest grid time (at most half a step) along
  its own velocity; one fix per step. 1-sigma from the receiver's accuracies, floored at
  ``MIN_SIGMA_POS_M`` and ``MIN_SIGMA_VEL_MPS``: a receiver's estimates are optimistic and its
  errors correlated in time, which a filter taking them literally would over-trust.
* Heights: above the ellipsoid when the receiver gives them; the reference (MSL in PX4) is moved
  by the receiver's own geoid separation (median of ellipsoid minus MSL). Without an ellipsoid
  height everything stays above MSL, with a warning (gravity changes by 3e-6 per 10 m).
* Reference: position and velocity interpolated linearly, attitude by normalised quaternion
  interpolation, onto the grid; NaN where it has no samples.
* Baro: at the GNSS times, shifted by its mean difference to the GNSS height over the first
  ``BARO_ALIGN_S`` (so the baro offset state starts near zero), 1-sigma ``BARO_SIGMA_M``; NaN
  without ``vehicle_air_data`` (then ``--baro`` is refused).

Without a reference attitude the filter needs a stationary start to align on (it cannot start
airborne without an attitude): such a log is rejected unless it starts at rest.

Errors (:class:`replay.errors.InputError`, naming the file, the topic or line and column, what
is wrong and what to do): missing or unreadable file, not a ULog (or a damaged one), no IMU
topic or columns, no GNSS at all (no topic, no rows, or no 3-D fix), too few samples, time going
backwards, an IMU dropout longer than ``MAX_IMU_GAP_S``, a cell that is not a number, positions
out of range, impossible rates, specific forces that do not show gravity on the down axis.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

import replay
from fusion import earth
from fusion.rotation import wrap_pi
from fusion.units import STANDARD_GRAVITY
from ingest import frames
from ingest.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.telemetry import MAX_HEIGHT_M, MAX_SPEED_MPS, MIN_HEIGHT_M, UP_FORCE_RANGE
from replay.errors import InputError

FORMATS = ("auto", "telemetry", "ulog", "imu-csv")
ULOG_SUFFIXES = (".ulg", ".ulog")
#: a CSV whose header names this column is an IMU + GNSS log, not telemetry
IMU_CSV_MARKER = "gyro_x_radps"
ULOG_MAGIC = b"ULog\x01\x12\x35"

US = 1e-6  #: s per microsecond (ULog timestamps)
DEG_E7 = 1e-7  #: deg per unit of an integer PX4 latitude or longitude
MM = 1e-3  #: m per mm (integer PX4 altitudes)
#: PX4 marks an unset relative timestamp with INT32_MAX
RELATIVE_TIMESTAMP_INVALID = 2**31 - 1
#: the fewest fixes for a filter run, and the fewest IMU samples
MIN_FIXES = 2
MIN_IMU_SAMPLES = 10
#: m, m/s: floors of the receiver's accuracies (see the module docstring)
MIN_SIGMA_POS_M = 0.5
MIN_SIGMA_VEL_MPS = 0.05
#: GNSS 1-sigma when a CSV gives none: the navigation profile's receiver
DEFAULT_SIGMA_H_M, DEFAULT_SIGMA_V_M, DEFAULT_SIGMA_VEL_MPS = 3.0, 5.0, 0.1
#: a 3-D fix in PX4's fix_type
FIX_3D = 3
#: s; an IMU dropout longer than this cannot be bridged by holding the last rate
MAX_IMU_GAP_S = 0.5
#: samples of the median step; a longer IMU step counts as a dropout (warned)
IMU_GAP_FACTOR = 5.0
#: rad/s; 4000 deg/s, the widest full scale of MEMS gyros: beyond it the unit is wrong
MAX_GYRO_RPS = math.radians(4000.0)
#: s; a longer stretch without fixes is worth a warning (the filter coasts through it)
GNSS_GAP_S = 5.0
#: s and m for the baro (see the module docstring)
BARO_ALIGN_S = 60.0
BARO_SIGMA_M = 1.0
#: m; a median disagreement of GNSS and reference beyond this is worth a warning (datum?)
REFERENCE_DISAGREES_M = 20.0
#: s; windows over which the gyro's rotation is compared with the reference attitude's
ROTATION_WINDOW_S = 1.0
#: rad; windows turning less than this say nothing about the gyro's scale
MIN_WINDOW_ROTATION = 0.02
#: the gyro and the reference may disagree by this factor (a wrong unit is 57)
ROTATION_TOLERANCE = 1.5

_ULOG_TOPICS = [
    "vehicle_imu",
    "sensor_combined",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_global_position",
    "vehicle_local_position",
    "vehicle_attitude",
    "vehicle_air_data",
]

_GYRO = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
_ACCEL = ("accel_x_mps2", "accel_y_mps2", "accel_z_mps2")
_GNSS_POS = ("lat_deg", "lon_deg", "alt_m")
_GNSS_VEL = ("vn_mps", "ve_mps", "vd_mps")
_GNSS_SIGMA = ("sigma_h_m", "sigma_v_m", "sigma_vel_mps")
_REF_POS = ("ref_lat_deg", "ref_lon_deg", "ref_alt_m")
_REF_VEL = ("ref_vn_mps", "ref_ve_mps", "ref_vd_mps")
_REF_ATT = ("ref_heading_deg", "ref_pitch_deg", "ref_roll_deg")


# ----------------------------------------------------------------------------------------------
# what a log gives, before resampling


@dataclass
class ImuSamples:
    """One triad's samples in our body axes (X fwd, Y up, Z right), SI.

    t : (n,) s on the log's clock, the end of each sample's interval; value : (n, 3) rad/s or
    m/s^2; integrated : True when ``value[j]`` is the mean over ``(t[j-1], t[j]]`` (the
    sensor's own integral), False for instantaneous samples (trapezoid rule).
    """

    t: NDArray
    value: NDArray
    integrated: bool


@dataclass
class RawLog:
    """A log's IMU, GNSS, reference and baro samples on its own clock, in our axes and SI.

    gnss_* : (G,) s, rad, rad, m; gnss_v : (G, 3) m/s on (N, H, E); gnss_sigma_pos : (G, 3) m on
    (N, H, E); gnss_sigma_vel : (G, 3) m/s. ref_pos : (t, lat, lon, h), ref_vel : (t, v_n),
    ref_att : (t, q) with q (n, 4) the yaw-pitch-roll quaternion (w, x, y, z) of (psi, theta,
    gamma); baro : (t, h); each None when absent. info : what was read from where (JSON).
    """

    source: Path
    sha256: str
    kind: str
    gyro: ImuSamples
    accel: ImuSamples
    gnss_t: NDArray
    gnss_lat: NDArray
    gnss_lon: NDArray
    gnss_h: NDArray
    gnss_v: NDArray
    gnss_sigma_pos: NDArray
    gnss_sigma_vel: NDArray
    ref_pos: tuple[NDArray, NDArray, NDArray, NDArray] | None = None
    ref_vel: tuple[NDArray, NDArray] | None = None
    ref_att: tuple[NDArray, NDArray] | None = None
    baro: tuple[NDArray, NDArray] | None = None
    warnings: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# angles and the local projection (frame-free maths: the angles mean the same in every frame)


def euler_from_quaternion(q: NDArray) -> NDArray:
    """(psi, theta, gamma) rad from body-to-earth quaternions (w, x, y, z) of the yaw-pitch-roll
    sequence, shape (..., 4) -> (..., 3); psi in [0, 2 pi)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([np.mod(yaw, 2.0 * np.pi), pitch, roll], axis=-1)


def quaternion_from_euler(euler: NDArray) -> NDArray:
    """The inverse of :func:`euler_from_quaternion`: (..., 3) rad -> (..., 4), w >= 0 not
    enforced."""
    e = np.asarray(euler, dtype=float) * 0.5
    cy, sy = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cr, sr = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


#: m; the sphere PX4's map projection uses (CONSTANTS_RADIUS_OF_EARTH)
PX4_EARTH_RADIUS_M = 6371000.0
_SMALL_ANGLE = 1e-12  # rad; below this the projection is the identity at the reference


def local_to_geodetic(
    north: NDArray, east: NDArray, ref_lat: NDArray, ref_lon: NDArray
) -> tuple[NDArray, NDArray]:
    """PX4's inverse azimuthal-equidistant projection: north/east offsets (m) from a reference
    point (rad) to latitude and longitude (rad; longitude wrapped to (-pi, pi])."""
    x, y = (
        np.asarray(north, float) / PX4_EARTH_RADIUS_M,
        np.asarray(east, float) / PX4_EARTH_RADIUS_M,
    )
    c = np.hypot(x, y)
    sin_c, cos_c = np.sin(c), np.cos(c)
    s0, c0 = np.sin(ref_lat), np.cos(ref_lat)
    safe = np.where(c > _SMALL_ANGLE, c, 1.0)
    lat = np.where(
        c > _SMALL_ANGLE,
        np.arcsin(np.clip(cos_c * s0 + x * sin_c * c0 / safe, -1.0, 1.0)),
        ref_lat,
    )
    lon = np.where(
        c > _SMALL_ANGLE,
        ref_lon + np.arctan2(y * sin_c, c * c0 * cos_c - x * s0 * sin_c),
        ref_lon,
    )
    return lat, wrap_pi(lon)


def geodetic_to_local(
    lat: NDArray, lon: NDArray, ref_lat: NDArray, ref_lon: NDArray
) -> tuple[NDArray, NDArray]:
    """PX4's azimuthal-equidistant projection: latitude and longitude (rad) to north/east
    offsets (m) from a reference point (rad); the inverse of :func:`local_to_geodetic`."""
    s0, c0 = np.sin(ref_lat), np.cos(ref_lat)
    s1, c1 = np.sin(lat), np.cos(lat)
    d_lon = np.asarray(lon, float) - ref_lon
    cos_d = np.cos(d_lon)
    c = np.arccos(np.clip(s0 * s1 + c0 * c1 * cos_d, -1.0, 1.0))
    k = np.where(np.abs(c) > _SMALL_ANGLE, c / np.where(c > 0, np.sin(c), 1.0), 1.0)
    north = k * (c0 * s1 - s0 * c1 * cos_d) * PX4_EARTH_RADIUS_M
    east = k * c1 * np.sin(d_lon) * PX4_EARTH_RADIUS_M
    return north, east


# ----------------------------------------------------------------------------------------------
# format detection


def detect_format(path: str | Path, fmt: str = "auto") -> str:
    """``"telemetry"``, ``"ulog"`` or ``"imu-csv"`` for ``path``: ``fmt`` unless ``"auto"``;
    then ``.ulg``/``.ulog`` or a file starting with the ULog magic is a ULog, a CSV whose
    header names ``gyro_x_radps`` an IMU + GNSS CSV, anything else telemetry."""
    if fmt not in FORMATS:
        raise InputError(
            f"{fmt!r} is not an input format.", f"Use one of {', '.join(FORMATS)}.", path=path
        )
    if fmt != "auto":
        return fmt
    path = Path(path)
    if path.suffix.lower() in ULOG_SUFFIXES:
        return "ulog"
    try:
        with path.open("rb") as f:
            head = f.read(4096)
    except OSError:
        return "telemetry"  # the telemetry reader reports a missing or unreadable file
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    first = head.split(b"\n", 1)[0].decode("utf-8", "replace")
    return "imu-csv" if IMU_CSV_MARKER in first else "telemetry"


# ----------------------------------------------------------------------------------------------
# ULog


#: names quoted in a message: at most this many, each at most NAME_CHARS long
LIST_NAMES, NAME_CHARS = 40, 60


def _listing(names: list[str]) -> str:
    """Names from the file for a message: printable (a damaged file has control characters in
    its names, and a message is one line), shortened, comma-separated."""
    clean = [
        "".join(c if c.isprintable() else "?" for c in str(n))[:NAME_CHARS]
        for n in names[:LIST_NAMES]
    ]
    more = f", ... ({len(names)} in all)" if len(names) > LIST_NAMES else ""
    return ", ".join(clean) + more


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(
            f"the {what} does not exist.", "Check the path and the name.", path=path
        ) from None
    except OSError as exc:
        raise InputError(
            f"the {what} cannot be read ({exc.strerror}).",
            "Check that it is a readable file.",
            path=path,
        ) from None


class _Topics:
    """The topics of one parsed ULog by name (instance 0), with messages that name the file."""

    def __init__(self, path: Path, ulog) -> None:
        self.path = path
        self.data = {}
        for d in ulog.data_list:
            # a topic without timestamps is damage (its format message was hit): not usable
            if "timestamp" in d.data and (d.multi_id == 0 or d.name not in self.data):
                self.data[d.name] = d.data
        self.present = sorted({d.name for d in ulog.data_list})

    def first(self, *names: str) -> str | None:
        return next((n for n in names if n in self.data and len(self.data[n]["timestamp"])), None)

    def has(self, topic: str, *fields: str) -> bool:
        return all(f in self.data[topic] for f in fields)

    def vec(self, topic: str, name: str, n: int = 3) -> NDArray:
        return np.column_stack([self.data[topic][f"{name}[{i}]"].astype(float) for i in range(n)])

    def col(self, topic: str, name: str) -> NDArray:
        return np.asarray(self.data[topic][name], dtype=float)

    def need(self, topic: str, *fields: str) -> None:
        missing = [f for f in fields if f not in self.data[topic]]
        if missing:
            raise InputError(
                f"topic {topic} lacks the field(s) {', '.join(missing)}; it has "
                f"{_listing(sorted(self.data[topic]))}.",
                "This PX4 version's message layout is not supported yet: convert the log to "
                "the IMU + GNSS CSV (--format imu-csv) described in ingest/ulog.py.",
                path=self.path,
                where=f"topic {topic}",
            )

    def error(self, what: str, fix: str, topic: str | None = None) -> InputError:
        return InputError(what, fix, path=self.path, where=f"topic {topic}" if topic else None)


def read_ulog(path: str | Path) -> RawLog:
    """Parse a PX4 ULog into :class:`RawLog` (see the module docstring for the topics).

    Raises
    ------
    InputError
        Not a ULog, damaged beyond reading, no IMU or no GNSS, or values that cannot be right.
    """
    from pyulog import ULog

    path = Path(path)
    data = _read_bytes(path, "log file")
    if not data.startswith(ULOG_MAGIC):
        raise InputError(
            f"the file is not a PX4 ULog: it does not start with the ULog header (it starts "
            f"with {data[:8]!r}).",
            "Give the .ulg file the autopilot wrote; for a telemetry CSV use --format telemetry, "
            "for an IMU + GNSS CSV --format imu-csv.",
            path=path,
        )
    printed = io.StringIO()
    try:
        # pyulog reports damage by printing; keep it for the warning instead of the terminal.
        with contextlib.redirect_stdout(printed):
            ulog = ULog(io.BytesIO(data), _ULOG_TOPICS, disable_str_exceptions=True)
    except Exception as exc:  # noqa: BLE001 - the third-party parser raises anything on damage
        raise InputError(
            f"the ULog cannot be parsed ({type(exc).__name__}: {_listing([str(exc)])}); it is "
            "damaged or not a "
            "ULog after all.",
            "Copy the log from the vehicle again (a log cut short by a power loss still reads "
            "up to the cut).",
            path=path,
        ) from None
    warnings: list[str] = []
    if ulog.file_corruption or printed.getvalue().strip():
        detail = " ".join(printed.getvalue().split())[:200]
        warnings.append(
            f"{path}: the log is damaged in places (pyulog: {detail or 'corruption detected'}); "
            "the readable messages are used."
        )
    if ulog.dropouts:
        total = sum(d.duration for d in ulog.dropouts) * 1e-3
        warnings.append(
            f"{path}: the logger dropped messages {len(ulog.dropouts)} time(s), {total:.3g} s in "
            "all; the IMU is bridged over short dropouts (see below)."
        )
    tp = _Topics(path, ulog)
    gyro, accel, imu_info = _ulog_imu(tp)
    gnss, gnss_info = _ulog_gnss(tp, warnings)
    ref_pos, ref_vel, ref_att, ref_info = _ulog_reference(tp, gnss_info)
    baro = None
    if tp.first("vehicle_air_data") and tp.has("vehicle_air_data", "baro_alt_meter"):
        baro = (
            tp.col("vehicle_air_data", "timestamp") * US,
            tp.col("vehicle_air_data", "baro_alt_meter"),
        )
    info = {
        "imu": imu_info,
        "gnss": gnss_info,
        "reference": ref_info,
        "baro": "vehicle_air_data baro_alt_meter" if baro else None,
        "software": str(ulog.msg_info_dict.get("ver_sw", "")),
        "system": str(ulog.msg_info_dict.get("sys_name", "")),
    }
    return RawLog(
        path,
        hashlib.sha256(data).hexdigest(),
        "ulog",
        gyro,
        accel,
        *gnss,
        ref_pos=ref_pos,
        ref_vel=ref_vel,
        ref_att=ref_att,
        baro=baro,
        warnings=warnings,
        info=info,
    )


def _ulog_imu(tp: _Topics) -> tuple[ImuSamples, ImuSamples, str]:
    topic = tp.first("vehicle_imu", "sensor_combined")
    if topic is None:
        raise tp.error(
            "the log has no IMU data: neither vehicle_imu nor sensor_combined has messages "
            f"(topics present: {_listing(tp.present) or 'none'}).",
            "Log the IMU (PX4 logs sensor_combined by default; SDLOG_PROFILE 'default' or "
            "'high rate'), or give an IMU + GNSS CSV (--format imu-csv).",
        )
    if topic == "vehicle_imu":
        tp.need(topic, "delta_angle[0]", "delta_velocity[0]", "delta_angle_dt", "delta_velocity_dt")
        stamp = "timestamp_sample" if tp.has(topic, "timestamp_sample") else "timestamp"
        t = tp.col(topic, stamp) * US
        dt_g, dt_a = tp.col(topic, "delta_angle_dt") * US, tp.col(topic, "delta_velocity_dt") * US
        ok = (dt_g > 0) & (dt_a > 0)
        gyro = tp.vec(topic, "delta_angle")[ok] / dt_g[ok, None]
        accel = tp.vec(topic, "delta_velocity")[ok] / dt_a[ok, None]
        g = ImuSamples(t[ok], frames.frd2xyz(gyro), True)
        a = ImuSamples(t[ok], frames.frd2xyz(accel), True)
        info = "vehicle_imu delta_angle, delta_velocity (the sensor's own integrals)"
    else:
        tp.need(topic, "gyro_rad[0]", "accelerometer_m_s2[0]")
        t_g = tp.col(topic, "timestamp") * US
        rel = (
            tp.col(topic, "accelerometer_timestamp_relative")
            if tp.has(topic, "accelerometer_timestamp_relative")
            else np.zeros_like(t_g)
        )
        valid = rel != RELATIVE_TIMESTAMP_INVALID
        t_a = (t_g + rel * US)[valid]
        integrated = tp.has(topic, "gyro_integral_dt", "accelerometer_integral_dt") and bool(
            np.median(tp.col(topic, "gyro_integral_dt")) > 0
        )
        g = ImuSamples(t_g, frames.frd2xyz(tp.vec(topic, "gyro_rad")), integrated)
        a = ImuSamples(t_a, frames.frd2xyz(tp.vec(topic, "accelerometer_m_s2")[valid]), integrated)
        info = "sensor_combined gyro_rad, accelerometer_m_s2 " + (
            "(means over their integration intervals)" if integrated else "(rate samples)"
        )
    for name, s in (("gyro", g), ("accelerometer", a)):
        if s.t.size < MIN_IMU_SAMPLES:
            raise tp.error(
                f"there are only {s.t.size} {name} samples in {topic}; a replay needs at "
                f"least {MIN_IMU_SAMPLES}.",
                "Give a longer log.",
                topic,
            )
        bad = np.flatnonzero(np.diff(s.t) <= 0)
        if bad.size:
            k = int(bad[0])
            raise tp.error(
                f"the {name} timestamps of {topic} go backwards or repeat at sample {k + 2} "
                f"({s.t[k] - s.t[0]:.6f} s, then {s.t[k + 1] - s.t[0]:.6f} s after the "
                "first).",
                "The log is damaged there: copy it again from the vehicle, or cut that part out.",
                topic,
            )
    return g, a, info


def _ulog_gnss(tp: _Topics, warnings: list[str]) -> tuple[tuple, dict]:
    topic = tp.first("vehicle_gps_position", "sensor_gps")
    if topic is None:
        raise tp.error(
            "the log has no GNSS at all: neither vehicle_gps_position nor sensor_gps has "
            f"messages (topics present: {_listing(tp.present) or 'none'}).",
            "The filter needs GNSS fixes to aid the IMU: replay a log of a flight with a GNSS "
            "receiver (PX4 logs vehicle_gps_position by default).",
        )
    d = tp.data[topic]
    if "latitude_deg" in d:
        lat, lon = tp.col(topic, "latitude_deg"), tp.col(topic, "longitude_deg")
        msl = tp.col(topic, "altitude_msl_m") if "altitude_msl_m" in d else None
        ell = tp.col(topic, "altitude_ellipsoid_m") if "altitude_ellipsoid_m" in d else None
    else:
        tp.need(topic, "lat", "lon", "alt")
        lat, lon = tp.col(topic, "lat") * DEG_E7, tp.col(topic, "lon") * DEG_E7
        msl = tp.col(topic, "alt") * MM
        ell = tp.col(topic, "alt_ellipsoid") * MM if "alt_ellipsoid" in d else None
    tp.need(topic, "vel_n_m_s", "vel_e_m_s", "vel_d_m_s")
    stamp = "timestamp_sample" if "timestamp_sample" in d else "timestamp"
    t = tp.col(topic, stamp) * US
    fix = tp.col(topic, "fix_type") if "fix_type" in d else np.full(t.size, FIX_3D)
    good = fix >= FIX_3D
    if "vel_ned_valid" in d:
        good &= tp.col(topic, "vel_ned_valid") > 0
    if not good.any():
        raise tp.error(
            f"the log has no GNSS at all: none of the {t.size} messages of {topic} has a 3-D "
            "fix with a valid velocity (fix_type >= 3).",
            "Replay a flight with GNSS reception; the filter cannot run on the IMU alone.",
            topic,
        )
    if (~good).any():
        warnings.append(
            f"{tp.path}: dropped {int((~good).sum())} of {t.size} GNSS messages without a 3-D "
            f"fix (topic {topic}, fix_type < 3)."
        )
    use_ell = ell is not None and np.any(ell[good] != 0)
    h = ell if use_ell else msl
    if not use_ell:
        warnings.append(
            f"{tp.path}: {topic} gives no height above the ellipsoid; the heights are above "
            "mean sea level (the geoid), for the GNSS and the reference alike."
        )
    v_ned = np.column_stack([tp.col(topic, c) for c in ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")])

    def accuracy(name: str, default: float) -> NDArray:
        return tp.col(topic, name) if name in d else np.full(t.size, default)

    sig_h = accuracy("eph", DEFAULT_SIGMA_H_M)
    sig_v = accuracy("epv", DEFAULT_SIGMA_V_M)
    sig_vel = accuracy("s_variance_m_s", DEFAULT_SIGMA_VEL_MPS)
    sel = np.flatnonzero(good)
    sel = sel[_increasing(t[sel])]
    gnss = _gnss_arrays(
        tp.path, f"topic {topic}", t[sel], lat[sel], lon[sel], h[sel], v_ned[sel],
        sig_h[sel], sig_v[sel], sig_vel[sel],
    )  # fmt: skip
    undulation = float(np.median((ell - msl)[good])) if use_ell and msl is not None else None
    info = {
        "topic": topic,
        "height": "ellipsoid" if use_ell else "msl",
        "geoid_separation_m": undulation,
    }
    return gnss, info


def _increasing(t: NDArray) -> NDArray:
    """Indices of the samples later than every one before them: a receiver republishes a
    fix now and then, and the first copy is the one to keep."""
    ahead = np.maximum.accumulate(t)
    return np.flatnonzero(np.r_[True, t[1:] > ahead[:-1]])


def _gnss_arrays(path, where, t, lat_deg, lon_deg, h, v_ned, sig_h, sig_v, sig_vel) -> tuple:
    """Checked GNSS arrays in SI, our axes: (t, lat, lon, h, v_n, sigma_pos, sigma_vel)."""
    if t.size < MIN_FIXES:
        raise InputError(
            f"there are only {t.size} usable GNSS fixes; a replay needs at least {MIN_FIXES}.",
            "Give a log with GNSS reception.",
            path=path,
            where=where,
        )
    checks = (
        (np.abs(lat_deg) > 90.0, "latitude outside [-90, 90] deg"),
        ((lon_deg < -180.0) | (lon_deg >= 360.0), "longitude outside [-180, 360) deg"),
        ((h < MIN_HEIGHT_M) | (h > MAX_HEIGHT_M), "height outside [-1, 100] km"),
        (np.linalg.norm(v_ned, axis=1) > MAX_SPEED_MPS, "speed above 2000 m/s"),
        (~np.isfinite(np.c_[lat_deg, lon_deg, h, v_ned]).all(axis=1), "values that are not finite"),
    )
    for bad, what in checks:
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"a GNSS fix has {what} ({int(bad.sum())} fix(es), the first at "
                f"{t[k] - t[0]:.3f} s after the first fix: lat {lat_deg[k]:.7g}, lon "
                f"{lon_deg[k]:.7g}, height {h[k]:.6g} m).",
                "Check the units of the GNSS columns (degrees, metres, m/s) or cut the bad "
                "fixes out.",
                path=path,
                where=where,
            )
    sigma_pos = np.column_stack([sig_h, sig_v, sig_h])
    sigma_pos = np.maximum(
        np.where(np.isfinite(sigma_pos), sigma_pos, MIN_SIGMA_POS_M), MIN_SIGMA_POS_M
    )
    sig_vel = np.maximum(
        np.where(np.isfinite(sig_vel), sig_vel, MIN_SIGMA_VEL_MPS), MIN_SIGMA_VEL_MPS
    )
    return (
        t,
        np.radians(lat_deg),
        wrap_pi(np.radians(lon_deg)),
        h,
        frames.ned2nhe(v_ned),
        sigma_pos,
        np.repeat(sig_vel[:, None], 3, axis=1),
    )


def _ulog_reference(tp: _Topics, gnss_info: dict):
    """Reference position, velocity and attitude from the autopilot's estimate, if logged."""
    shift = gnss_info["geoid_separation_m"] or 0.0  # MSL -> ellipsoid, when the GNSS has both
    ref_pos = ref_vel = ref_att = None
    info: dict[str, str | None] = {"position": None, "velocity": None, "attitude": None}
    gp = tp.first("vehicle_global_position")
    lp = tp.first("vehicle_local_position")
    if gp and tp.has(gp, "lat", "lon", "alt"):
        t = tp.col(gp, "timestamp") * US
        ref_pos = (
            t,
            np.radians(tp.col(gp, "lat")),
            np.radians(tp.col(gp, "lon")),
            tp.col(gp, "alt") + shift,
        )
        info["position"] = "vehicle_global_position lat, lon, alt"
        if tp.has(gp, "vel_n", "vel_e", "vel_d"):
            v = np.column_stack([tp.col(gp, c) for c in ("vel_n", "vel_e", "vel_d")])
            ref_vel = (t, frames.ned2nhe(v))
            info["velocity"] = "vehicle_global_position vel_n, vel_e, vel_d"
    if lp and tp.has(lp, "x", "y", "z", "ref_lat", "ref_lon", "ref_alt"):
        t = tp.col(lp, "timestamp") * US
        ok = np.ones(t.size, bool)
        if tp.has(lp, "xy_global", "z_global"):
            ok = (tp.col(lp, "xy_global") > 0) & (tp.col(lp, "z_global") > 0)
        if ref_pos is None and ok.any():
            nhe = frames.ned2nhe(np.column_stack([tp.col(lp, c) for c in ("x", "y", "z")]))
            lat, lon = local_to_geodetic(
                nhe[ok, 0], nhe[ok, 2], np.radians(tp.col(lp, "ref_lat")[ok]),
                np.radians(tp.col(lp, "ref_lon")[ok]),
            )  # fmt: skip
            ref_pos = (t[ok], lat, lon, tp.col(lp, "ref_alt")[ok] + nhe[ok, 1] + shift)
            info["position"] = "vehicle_local_position x, y, z about ref_lat, ref_lon, ref_alt"
        if ref_vel is None and tp.has(lp, "vx", "vy", "vz"):
            v = np.column_stack([tp.col(lp, c) for c in ("vx", "vy", "vz")])
            ref_vel = (t, frames.ned2nhe(v))
            info["velocity"] = "vehicle_local_position vx, vy, vz"
    att = tp.first("vehicle_attitude")
    if att and tp.has(att, "q[0]"):
        q = tp.vec(att, "q", 4)
        ok = np.linalg.norm(q, axis=1) > 0.5  # an unset quaternion is all zero
        # The quaternion rotates body forward-right-down to north-east-down: its yaw, pitch
        # and roll are our heading, pitch and roll unchanged (see ingest.frames).
        ref_att = (tp.col(att, "timestamp")[ok] * US, q[ok])
        info["attitude"] = "vehicle_attitude q"
    return ref_pos, ref_vel, ref_att, info


# ----------------------------------------------------------------------------------------------
# IMU + GNSS CSV


def read_imu_csv(path: str | Path) -> RawLog:
    """Parse an IMU + GNSS CSV (see the module docstring) into :class:`RawLog`."""
    from ingest.telemetry import _parse_csv

    path = Path(path)
    data = _read_bytes(path, "IMU + GNSS file")
    df, lines, _ = _parse_csv(path, data)
    header = list(df.columns)
    required = ("time_s", *_GYRO, *_ACCEL)
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"the IMU + GNSS CSV lacks the column(s) {', '.join(missing)}; the header has "
            f"{_listing(header)}.",
            "Name the columns time_s, gyro_x_radps ... (rad/s), accel_x_mps2 ... (m/s^2), "
            "lat_deg, lon_deg, alt_m, vn_mps, ve_mps, vd_mps as described in ingest/ulog.py; "
            "a telemetry CSV is read with --format telemetry.",
            path=path,
            where="line 1 (header)",
        )
    if not all(c in header for c in (*_GNSS_POS, *_GNSS_VEL)):
        absent = [c for c in (*_GNSS_POS, *_GNSS_VEL) if c not in header]
        raise InputError(
            f"the file has no GNSS at all: the column(s) {', '.join(absent)} are missing.",
            "The filter needs GNSS fixes to aid the IMU: add rows with lat_deg, lon_deg, alt_m, "
            "vn_mps, ve_mps, vd_mps at the receiver's rate.",
            path=path,
            where="line 1 (header)",
        )
    values = {c: _numbers(path, df, c, lines) for c in header if _wanted(c)}
    warnings: list[str] = []

    def rows_of(group: tuple[str, ...], what: str) -> NDArray:
        if not all(c in values for c in group):
            return np.zeros(0, dtype=int)
        have = np.isfinite(values[group[0]])
        for c in group[1:]:
            lack = have & ~np.isfinite(values[c])
            if lack.any():
                k = int(np.flatnonzero(lack)[0])
                raise InputError(
                    f"a {what} row has {group[0]} but no {c} ({int(lack.sum())} rows in all).",
                    f"Give all of {', '.join(group)} on every {what} row.",
                    path=path,
                    where=f"line {lines[k]}, column '{c}'",
                )
        return np.flatnonzero(have)

    t = values["time_s"]
    blank_time = ~np.isfinite(t)
    if blank_time.all():
        raise InputError("the time column is empty.", "Fill time_s on every row.", path=path)
    imu = rows_of((*_GYRO, *_ACCEL), "IMU")
    imu = imu[~blank_time[imu]]
    _check_rows_increasing(path, t, imu, lines, "IMU")
    gnss = rows_of((*_GNSS_POS, *_GNSS_VEL), "GNSS")
    gnss = gnss[~blank_time[gnss]]
    if not gnss.size:
        raise InputError(
            "the file has no GNSS at all: no row has a value in lat_deg.",
            "Add the receiver's fixes as rows with lat_deg, lon_deg, alt_m, vn_mps, ve_mps, "
            "vd_mps.",
            path=path,
            where="column 'lat_deg'",
        )
    _check_rows_increasing(path, t, gnss, lines, "GNSS")
    gyro = np.column_stack([values[c][imu] for c in _GYRO])
    accel = np.column_stack([values[c][imu] for c in _ACCEL])
    sig = [
        values[c][gnss] if c in values else np.full(gnss.size, d)
        for c, d in zip(
            _GNSS_SIGMA,
            (DEFAULT_SIGMA_H_M, DEFAULT_SIGMA_V_M, DEFAULT_SIGMA_VEL_MPS),
            strict=True,
        )
    ]
    gnss_arrays = _gnss_arrays(
        path,
        f"lines {lines[gnss[0]]}-{lines[gnss[-1]]} (GNSS rows)",
        t[gnss],
        values["lat_deg"][gnss],
        values["lon_deg"][gnss],
        values["alt_m"][gnss],
        np.column_stack([values[c][gnss] for c in _GNSS_VEL]),
        *sig,
    )
    ref_pos = ref_vel = ref_att = None
    info = {"position": None, "velocity": None, "attitude": None}
    rp = rows_of(_REF_POS, "reference position")
    if rp.size:
        _check_rows_increasing(path, t, rp, lines, "reference position")
        ref_pos = (
            t[rp],
            np.radians(values["ref_lat_deg"][rp]),
            np.radians(values["ref_lon_deg"][rp]),
            values["ref_alt_m"][rp],
        )
        info["position"] = "ref_lat_deg, ref_lon_deg, ref_alt_m"
    rv = rows_of(_REF_VEL, "reference velocity")
    if rv.size:
        _check_rows_increasing(path, t, rv, lines, "reference velocity")
        ref_vel = (t[rv], frames.ned2nhe(np.column_stack([values[c][rv] for c in _REF_VEL])))
        info["velocity"] = "ref_vn_mps, ref_ve_mps, ref_vd_mps"
    ra = rows_of(_REF_ATT, "reference attitude")
    if ra.size:
        _check_rows_increasing(path, t, ra, lines, "reference attitude")
        euler = np.radians(np.column_stack([values[c][ra] for c in _REF_ATT]))
        ref_att = (t[ra], quaternion_from_euler(euler))
        info["attitude"] = "ref_heading_deg, ref_pitch_deg, ref_roll_deg"
    return RawLog(
        path,
        hashlib.sha256(data).hexdigest(),
        "imu-csv",
        ImuSamples(t[imu], frames.frd2xyz(gyro), False),
        ImuSamples(t[imu], frames.frd2xyz(accel), False),
        *gnss_arrays,
        ref_pos=ref_pos,
        ref_vel=ref_vel,
        ref_att=ref_att,
        warnings=warnings,
        info={
            "imu": "gyro_*_radps, accel_*_mps2 (rate samples)",
            "gnss": {"topic": None, "height": "ellipsoid", "geoid_separation_m": None},
            "reference": info,
            "baro": None,
        },
    )


def _wanted(column: str) -> bool:
    return column in (
        "time_s", *_GYRO, *_ACCEL, *_GNSS_POS, *_GNSS_VEL, *_GNSS_SIGMA, *_REF_POS, *_REF_VEL,
        *_REF_ATT,
    )  # fmt: skip


def _numbers(path: Path, df: pd.DataFrame, column: str, lines: NDArray) -> NDArray:
    """A column as float, empty cells NaN; a cell that is not a number is an error."""
    s = df[column]
    if not pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s):
        text = s.astype(object).where(s.notna(), "").astype(str).str.strip()
        num = pd.to_numeric(text.where(text != ""), errors="coerce")
        bad = np.flatnonzero((num.isna() & (text != "")).to_numpy())
        if bad.size:
            raise InputError(
                f"the cell {text.iloc[bad[0]]!r} in column '{column}' is not a number"
                + (f" ({bad.size} such cells)." if bad.size > 1 else "."),
                "Cells hold plain numbers with a '.' decimal point, or nothing.",
                path=path,
                where=f"line {lines[bad[0]]}, column '{column}'",
            )
        s = num
    values = s.to_numpy(dtype=float)
    inf = np.flatnonzero(np.isinf(values))
    if inf.size:
        raise InputError(
            f"the cell in column '{column}' is not finite.",
            "Leave a missing value empty.",
            path=path,
            where=f"line {lines[inf[0]]}, column '{column}'",
        )
    return values


def _check_rows_increasing(path: Path, t: NDArray, rows: NDArray, lines: NDArray, what: str):
    if rows.size < (MIN_IMU_SAMPLES if what == "IMU" else 1):
        raise InputError(
            f"there are only {rows.size} {what} rows; a replay needs at least {MIN_IMU_SAMPLES}.",
            "Give the IMU samples at their own rate, one row each.",
            path=path,
        )
    bad = np.flatnonzero(np.diff(t[rows]) <= 0)
    if bad.size:
        a, b = lines[rows[bad[0]]], lines[rows[bad[0] + 1]]
        raise InputError(
            f"the time of the {what} rows does not increase ({t[rows[bad[0]]]:.10g} s at line "
            f"{a}, then {t[rows[bad[0] + 1]]:.10g} s at line {b}).",
            f"Sort the {what} rows by time and remove repeated samples.",
            path=path,
            where=f"lines {a} and {b}",
        )


# ----------------------------------------------------------------------------------------------
# to streams


def _running_integral(s: ImuSamples) -> NDArray:
    """The integral of the triad from its first sample to each sample, (n, 3)."""
    dt = np.diff(s.t)[:, None]
    area = s.value[1:] * dt if s.integrated else 0.5 * (s.value[1:] + s.value[:-1]) * dt
    return np.vstack([np.zeros((1, 3)), np.cumsum(area, axis=0)])


def _increments(s: ImuSamples, grid: NDArray) -> NDArray:
    """Integral over each step of ``grid`` (s, log clock), (K, 3)."""
    c = _running_integral(s)
    at = np.column_stack([np.interp(grid, s.t, c[:, i]) for i in range(3)])
    return np.diff(at, axis=0)


def _check_imu(log: RawLog, warnings: list[str]) -> None:
    where = "the IMU"
    for name, s in (("gyro", log.gyro), ("accelerometer", log.accel)):
        dt = np.diff(s.t)
        step = float(np.median(dt))
        gaps = np.flatnonzero(dt > IMU_GAP_FACTOR * step)
        if gaps.size and dt[gaps].max() > MAX_IMU_GAP_S:
            k = int(gaps[np.argmax(dt[gaps])])
            raise InputError(
                f"the {name} has no samples for {dt[k]:.3g} s (from {s.t[k] - s.t[0]:.3f} s "
                f"after its first sample), more than the {MAX_IMU_GAP_S:g} s a strapdown "
                "integration can be bridged over by holding the rate.",
                "Cut the log at the dropout and replay the parts separately.",
                path=log.source,
                where=where,
            )
        if gaps.size:
            warnings.append(
                f"{log.source}: the {name} skips samples {gaps.size} time(s) (longest "
                f"{dt[gaps].max() * 1e3:.1f} ms against a {step * 1e3:.2f} ms step); its rate is "
                "held across."
            )
    rate = np.linalg.norm(log.gyro.value, axis=1)
    if rate.max() > MAX_GYRO_RPS:
        raise InputError(
            f"the angular rate reaches {rate.max():.4g} rad/s, beyond the full scale of any "
            f"MEMS gyro ({MAX_GYRO_RPS:.3g} rad/s): the unit is probably deg/s, not rad/s.",
            "Give the gyro in rad/s.",
            path=log.source,
            where=where,
        )
    f = log.accel.value
    mag = float(np.median(np.linalg.norm(f, axis=1)))
    up = float(np.median(f[:, 1]))
    low, high = UP_FORCE_RANGE
    if not low <= up <= high:
        why = (
            "the magnitude is right, so the axes are not forward-right-down (or the sign of "
            "the vertical axis is flipped)"
            if low <= mag <= high
            else "the magnitude is wrong too: the unit is probably g, or gravity was removed"
        )
        raise InputError(
            f"the accelerometers read a median of {up:.4g} m/s^2 along up (body down reversed) "
            f"and {mag:.4g} m/s^2 in magnitude, where a flight gives about "
            f"{STANDARD_GRAVITY:.2f} m/s^2: {why}.",
            "Give the specific force (what accelerometers measure, about (0, 0, -9.8) m/s^2 "
            "level at rest) in m/s^2, body axes forward-right-down.",
            path=log.source,
            where=where,
        )


def _interp(grid: NDArray, t: NDArray, y: NDArray) -> NDArray:
    """Linear interpolation of the columns of ``y`` at ``grid``; NaN outside ``t``."""
    y2 = y.reshape(len(t), -1)
    out = np.column_stack(
        [np.interp(grid, t, y2[:, i], left=np.nan, right=np.nan) for i in range(y2.shape[1])]
    )
    return out.reshape((len(grid),) + y.shape[1:])


def _reference(log: RawLog, grid: NDArray) -> TruthStream:
    """The autopilot's estimate on the grid (NaN where it has none); times relative."""
    n = len(grid)
    nan3 = np.full((n, 3), np.nan)
    lat = lon = h = np.full(n, np.nan)
    if log.ref_pos is not None:
        t, la, lo, hh = log.ref_pos
        lat, h = _interp(grid, t, la), _interp(grid, t, hh)
        lon = wrap_pi(_interp(grid, t, np.unwrap(lo)))
    v_n = _interp(grid, log.ref_vel[0], log.ref_vel[1]) if log.ref_vel is not None else nan3
    euler = nan3
    if log.ref_att is not None:
        t, q = log.ref_att
        # q and -q are one attitude: make neighbours agree before interpolating.
        flips = np.sign(np.sum(q[1:] * q[:-1], axis=1))
        q = q * np.cumprod(np.r_[1.0, np.where(flips == 0, 1.0, flips)])[:, None]
        qi = _interp(grid, t, q)
        euler = euler_from_quaternion(qi)
    return TruthStream(
        t=grid - grid[0], lat=lat.ravel(), lon=lon.ravel(), h=h.ravel(), v_n=v_n, euler=euler
    )


def _check_gyro_scale(log: RawLog, truth: TruthStream, dtheta: NDArray, rate_hz: float) -> None:
    """The gyro turns as much as the reference attitude does (when there is one and it
    turns): a rate logged in deg/s and read as rad/s turns 57 times too much."""
    from fusion.rotation import euler2mat

    width = max(int(round(ROTATION_WINDOW_S * rate_hz)), 1)
    k = np.arange(0, len(truth.t) - width, width)
    ok = np.isfinite(truth.euler[k]).all(axis=1) & np.isfinite(truth.euler[k + width]).all(axis=1)
    k = k[ok]
    if not k.size:
        return
    c0, c1 = euler2mat(truth.euler[k]), euler2mat(truth.euler[k + width])
    cos = (np.einsum("kij,kij->k", c0, c1) - 1.0) / 2.0  # trace(C0^T C1) = sum C0 * C1
    ref = np.arccos(np.clip(cos, -1.0, 1.0))
    # increments k .. k + width - 1 cover truth samples k .. k + width
    running = np.vstack([np.zeros((1, 3)), np.cumsum(dtheta, axis=0)])
    gyro = np.linalg.norm(running[k + width] - running[k], axis=1)
    turning = ref > MIN_WINDOW_ROTATION
    if turning.sum() < MIN_FIXES:
        return
    ratio = float(np.sum(gyro[turning] * ref[turning]) / np.sum(ref[turning] ** 2))
    if not 1.0 / ROTATION_TOLERANCE <= ratio <= ROTATION_TOLERANCE:
        raise InputError(
            f"the gyro turns {ratio:.3g} times as much as the autopilot's attitude does "
            f"(over {int(turning.sum())} s of turning): its unit is probably wrong (57.3 means "
            "deg/s read as rad/s, 0.0175 the reverse) or the reference attitude is not of this "
            "vehicle.",
            "Give the gyro in rad/s.",
            path=log.source,
            where="the IMU",
        )


def _grid_start(log: RawLog) -> float:
    """The first GNSS fix at which both IMU triads and the reference have started."""
    start = max(log.gyro.t[0], log.accel.t[0])
    for ref in (log.ref_pos, log.ref_vel, log.ref_att):
        if ref is not None:
            start = max(start, ref[0][0])
    after = np.flatnonzero(log.gnss_t >= start)
    end = min(log.gyro.t[-1], log.accel.t[-1])
    if not after.size or log.gnss_t[after[0]] >= end:
        raise InputError(
            "the GNSS fixes and the IMU samples do not overlap in time (GNSS "
            f"{log.gnss_t[0]:.3f}-{log.gnss_t[-1]:.3f} s, IMU {start:.3f}-{end:.3f} s on the "
            "log's clock).",
            "Give IMU and GNSS on one clock (the same time_s origin and unit).",
            path=log.source,
        )
    return float(log.gnss_t[after[0]])


def log_to_streams(log: RawLog, rate_hz: float = 100.0) -> tuple[Streams, list[str]]:
    """Resample a :class:`RawLog` into :class:`~ingest.streams.Streams` (module docstring).

    Returns
    -------
    streams, warnings
    """
    from fusion.alignment import stationary_end

    warnings = list(log.warnings)
    _check_imu(log, warnings)
    t0 = _grid_start(log)
    end = min(log.gyro.t[-1], log.accel.t[-1])
    steps = int(math.floor((end - t0) * rate_hz + 1e-6))
    if steps < 1:
        raise InputError(
            "the IMU ends before a single step after the first GNSS fix.",
            "Give a longer log.",
            path=log.source,
        )
    rel = np.arange(steps + 1) / rate_hz
    grid = t0 + rel
    dtheta, dvel = _increments(log.gyro, grid), _increments(log.accel, grid)
    imu = ImuStream(t=rel[1:], dt=np.diff(rel), dtheta=dtheta, dvel=dvel)

    # GNSS: inside the grid, each fix moved to its nearest step along its own velocity.
    g_rel = log.gnss_t - t0
    inside = np.flatnonzero((g_rel >= 0) & (g_rel <= rel[-1] + 0.5 / rate_hz))
    k = np.minimum(np.rint(g_rel[inside] * rate_hz).astype(np.int64), steps)
    first = np.r_[True, np.diff(k) > 0]
    inside, k = inside[first], k[first]
    shift = k / rate_hz - g_rel[inside]
    lat, lon, h = log.gnss_lat[inside], log.gnss_lon[inside], log.gnss_h[inside]
    v = log.gnss_v[inside]
    m, n = earth.principal_radii(lat)
    gnss = GnssStream(
        t=rel[k],
        lat=lat + v[:, 0] * shift / (m + h),
        lon=wrap_pi(lon + v[:, 2] * shift / ((n + h) * np.cos(lat))),
        h=h + v[:, 1] * shift,
        v_n=v,
        sigma_pos=log.gnss_sigma_pos[inside],
        sigma_vel=log.gnss_sigma_vel[inside],
    )
    if len(gnss.t) < MIN_FIXES:
        raise InputError(
            f"only {len(gnss.t)} GNSS fix(es) fall within the IMU record.",
            "Give a log where the receiver has a fix while the IMU records.",
            path=log.source,
        )
    gaps = np.flatnonzero(np.diff(gnss.t) > GNSS_GAP_S)
    if gaps.size:
        worst = int(gaps[np.argmax(np.diff(gnss.t)[gaps])])
        warnings.append(
            f"{log.source}: the receiver has no fix {gaps.size} time(s) for more than "
            f"{GNSS_GAP_S:g} s (longest {gnss.t[worst + 1] - gnss.t[worst]:.1f} s from "
            f"{gnss.t[worst]:.1f} s): the filter coasts on the IMU there, as in an outage."
        )
    dropped = int(np.sum(log.gnss_t > grid[-1] + 0.5 / rate_hz) + np.sum(g_rel < 0))
    if dropped:
        warnings.append(
            f"{log.source}: {dropped} GNSS fix(es) before the start ({t0:.3f} s on the log's "
            "clock: IMU, reference and GNSS all present) or after the IMU's end are not used."
        )

    truth = _reference(log, grid)
    _check_gyro_scale(log, truth, dtheta, rate_hz)
    if log.baro is not None:
        tb, hb = log.baro
        # held at the ends: the barometer may start a few ms after the first fix
        hb_at = np.interp(gnss.t + t0, tb, hb)
        early = gnss.t <= BARO_ALIGN_S
        offset = (
            np.nanmean(hb_at[early] - gnss.h[early]) if np.isfinite(hb_at[early]).any() else 0.0
        )
        baro = BaroStream(
            t=gnss.t.copy(), h=hb_at - offset, sigma=np.full(len(gnss.t), BARO_SIGMA_M)
        )
    else:
        baro = BaroStream(
            t=gnss.t.copy(), h=np.full(len(gnss.t), np.nan), sigma=np.full(len(gnss.t), np.inf)
        )

    if not np.isfinite(truth.euler[0]).all() and stationary_end(gnss) <= 0:
        raise InputError(
            "the log has no attitude estimate at its start (no reference attitude) and does not "
            "start at rest, so the filter has neither an initial attitude nor a stationary "
            "period to align on.",
            "Log vehicle_attitude (the autopilot's estimate; --format imu-csv: ref_heading_deg, "
            "ref_pitch_deg, ref_roll_deg), or start the log at least a minute before take-off.",
            path=log.source,
        )
    ref = log.info.get("reference", {})
    if np.isfinite(truth.lat).any():
        k_truth = np.minimum(np.rint(gnss.t * rate_hz).astype(int), steps)
        mm, nn = earth.principal_radii(gnss.lat)
        d = np.column_stack(
            [
                (gnss.lat - truth.lat[k_truth]) * (mm + gnss.h),
                gnss.h - truth.h[k_truth],
                wrap_pi(gnss.lon - truth.lon[k_truth]) * (nn + gnss.h) * np.cos(gnss.lat),
            ]
        )
        med = np.nanmedian(np.abs(d), axis=0)
        if np.nanmax(med) > REFERENCE_DISAGREES_M:
            warnings.append(
                f"{log.source}: the GNSS and the reference differ by a median of "
                f"{med[0]:.1f} m north, {med[1]:.1f} m up, {med[2]:.1f} m east: different height "
                "datums (MSL against ellipsoid) or a reference that is not the autopilot's "
                "global estimate."
            )
    metadata = {
        "run": {
            "tool": "replay",
            "version": replay.__version__,
            "seed": None,
            "rate_hz": rate_hz,
            "input": str(log.source),
            "input_name": log.source.name,
            "input_sha256": log.sha256,
            "t0_in_file_s": float(t0),
            "format": log.kind,
            "segment": 1,
            "segments": 1,
        },
        "log": {
            **log.info,
            "truth": "the autopilot's own estimate (a reference, not the truth); instrument "
            "errors have no truth"
            if any(ref.values())
            else "none: the log has no autopilot estimate",
        },
    }
    streams = Streams(imu=imu, truth=truth, gnss=gnss, baro=baro, telemetry={}, metadata=metadata)
    return streams, warnings


def read_imu_log(path: str | Path, kind: str, rate_hz: float = 100.0, stages=None):
    """Read a ULog (``kind="ulog"``) or IMU + GNSS CSV (``"imu-csv"``) into streams.

    Returns
    -------
    streams : Streams
        As stored in MCAP (:func:`ingest.mcap_io.as_stored`).
    report : ingest.pipeline.IngestReport
    """
    from ingest.mcap_io import as_stored
    from ingest.pipeline import IngestReport
    from replay.progress import Stages

    stages = stages or Stages(quiet=True)
    reader = {"ulog": read_ulog, "imu-csv": read_imu_csv}[kind]
    with stages.stage("log read", 1):
        log = reader(path)
    with stages.stage("resampling", 1):
        streams, warnings = log_to_streams(log, rate_hz)
    report = IngestReport(
        duration_s=streams.duration,
        samples_in=len(log.gyro.t),
        steps=len(streams.imu.t),
        warnings=warnings,
    )
    return as_stored(streams), report
