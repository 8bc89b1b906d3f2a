"""PX4 ULog (parsed with ``pyulog``) to a :class:`~ingest.rawlog.RawLog`; the resampling is
:mod:`ingest.log_streams`, the IMU + GNSS CSV :mod:`ingest.imu_csv`.

Topics read
-----------
===============================  ==============================================================
IMU (one instance, see below)    ``vehicle_imu``: ``delta_angle``, ``delta_velocity`` over
                                 ``delta_angle_dt``, ``delta_velocity_dt`` (the sensor's own
                                 integrals) at ``timestamp_sample``; ``sensor_combined``:
                                 ``gyro_rad``, ``accelerometer_m_s2`` (the mean over
                                 ``gyro_integral_dt`` and ``accelerometer_integral_dt``; rate
                                 samples when those are absent), the accelerometer at
                                 ``timestamp + accelerometer_timestamp_relative``. Body axes
                                 forward-right-down.
GNSS (one instance)              ``vehicle_gps_position``, else ``sensor_gps``: ``lat``, ``lon``
                                 (1e-7 deg) or ``latitude_deg``, ``longitude_deg``;
                                 ``alt_ellipsoid`` (mm) or ``altitude_ellipsoid_m``, else the
                                 MSL altitude with a warning; ``vel_n_m_s``, ``vel_e_m_s``,
                                 ``vel_d_m_s``; ``eph``, ``epv``, ``s_variance_m_s``
                                 (accuracies); at ``timestamp_sample`` where it is set, else
                                 ``timestamp``; fixes with ``fix_type`` below 3 (no 3-D fix) or
                                 without ``vel_ned_valid`` are dropped with a warning;
                                 ``time_utc_usec`` gives the log's clock in UTC.
reference (optional)             position: ``vehicle_global_position`` (``lat``, ``lon``,
                                 ``alt``), else ``vehicle_local_position`` (``x``, ``y``, ``z``
                                 about ``ref_lat``, ``ref_lon``, ``ref_alt``, PX4's
                                 azimuthal-equidistant projection); velocity:
                                 ``vehicle_global_position`` ``vel_n/e/d`` (old logs), else
                                 ``vehicle_local_position`` ``vx``, ``vy``, ``vz``; attitude:
                                 ``vehicle_attitude`` ``q`` (body to earth, w x y z).
baro (optional)                  ``vehicle_air_data`` ``baro_alt_meter``.
===============================  ==============================================================

Which IMU: :mod:`ingest.ulog_imu`.

Damage: pyulog reads a damaged log up to the damage and resynchronises after it; samples whose
timestamps jump out of order there (garbage read as a time) are dropped with a warning; what
still goes backwards is an error naming the topic.

Errors (:class:`foundation.errors.InputError`): missing or unreadable file, not a ULog (or damaged
beyond parsing), no IMU topic or fields, an IMU logged too slowly, no GNSS at all (no topic, no
messages, or no 3-D fix), too few samples, time going backwards, positions out of range.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.input_files import read_bytes
from fusion.rotation import wrap_pi
from ingest import frames
from ingest.imu_csv import read_imu_csv
from ingest.log_streams import log_to_streams, read_imu_log
from ingest.rawlog import (
    DEFAULT_SIGMA_H_M,
    DEFAULT_SIGMA_V_M,
    DEFAULT_SIGMA_VEL_MPS,
    FORMATS,
    MIN_FIXES,
    ULOG_MAGIC,
    RawLog,
    detect_format,
    euler_from_quaternion,
    gnss_arrays,
    in_order,
    increasing,
    listing,
    quaternion_from_euler,
    spikes,
)
from ingest.ulog_imu import US, read_imu

#: the readers and the resampling, by the names the rest of the project imports from here
__all__ = [
    "FORMATS",
    "detect_format",
    "euler_from_quaternion",
    "local_to_geodetic",
    "log_to_streams",
    "quaternion_from_euler",
    "read_imu_csv",
    "read_imu_log",
    "read_ulog",
]

DEG_E7 = 1e-7  #: deg per unit of an integer PX4 latitude or longitude
MM = 1e-3  #: m per mm (integer PX4 altitudes)
#: a 3-D fix in PX4's fix_type
FIX_3D = 3
#: a logged attitude quaternion whose norm is further from 1 than this is not an attitude
UNIT_QUATERNION_TOLERANCE = 1e-3
#: m, m/s: the least departure of a damaged log's position or velocity from its neighbours
#: that makes it a spike (:func:`ingest.rawlog.spikes`)
SPIKE_FLOOR_M = 50.0
SPIKE_FLOOR_MPS = 5.0

_ULOG_TOPICS = [
    "vehicle_imu",
    "sensor_combined",
    "sensor_selection",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_global_position",
    "vehicle_local_position",
    "vehicle_attitude",
    "vehicle_air_data",
]


# ----------------------------------------------------------------------------------------------
# PX4's local projection


#: m; the sphere PX4's map projection uses (CONSTANTS_RADIUS_OF_EARTH)
PX4_EARTH_RADIUS_M = 6371000.0


def local_to_geodetic(
    north: NDArray, east: NDArray, ref_lat: NDArray, ref_lon: NDArray
) -> tuple[NDArray, NDArray]:
    """PX4's inverse azimuthal-equidistant projection (MapProjection::reproject): north/east
    offsets (m) from a reference point (rad) to latitude and longitude (rad; longitude wrapped
    to (-pi, pi]).

    Computed as the point at arc ``c = |(north, east)| / R`` from the reference along the
    offset's direction, through unit vectors and ``atan2``: exact to rounding everywhere, the
    poles (``|ref_lat| = 90 deg`` or a point on them) and the antimeridian included, where
    PX4's ``asin`` form loses ~1e-8 rad (10 cm) next to a pole. At a pole reference "north"
    is along the reference meridian ``ref_lon``, as in PX4's formula.
    """
    x = np.asarray(north, float) / PX4_EARTH_RADIUS_M
    y = np.asarray(east, float) / PX4_EARTH_RADIUS_M
    c = np.hypot(x, y)
    s0, c0 = np.sin(ref_lat), np.cos(ref_lat)
    sl, cl = np.sin(ref_lon), np.cos(ref_lon)
    k = np.sinc(c / np.pi)  # sin(c) / c, 1 at c = 0
    cos_c = np.cos(c)
    # reference p0 = (c0 cl, c0 sl, s0); north n0 = (-s0 cl, -s0 sl, c0); east e0 = (-sl, cl, 0)
    px = cos_c * c0 * cl + k * (-x * s0 * cl - y * sl)
    py = cos_c * c0 * sl + k * (-x * s0 * sl + y * cl)
    pz = cos_c * s0 + k * x * c0
    return np.arctan2(pz, np.hypot(px, py)), wrap_pi(np.arctan2(py, px))


# ----------------------------------------------------------------------------------------------
# the parsed log


class _Topics:
    """The topics of one parsed ULog, by label (the name for the lowest instance, ``NAME
    instance K`` for the others), with messages that name the file.

    In a damaged log (pyulog's ``file_corruption``) samples whose timestamps jump out of order
    are dropped (:attr:`repaired` counts them by label).
    """

    def __init__(self, path: Path, ulog) -> None:
        self.path = path
        self.data: dict[str, dict[str, NDArray]] = {}
        self.instances: dict[str, list[str]] = {}
        self.repaired: dict[str, int] = {}
        for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
            # a topic without timestamps is damage (its format message was hit): not usable
            if "timestamp" not in d.data:
                continue
            label = d.name if d.name not in self.instances else f"{d.name} instance {d.multi_id}"
            fields = d.data
            if ulog.file_corruption:
                fields, dropped = _in_order(fields)
                if dropped:
                    self.repaired[label] = dropped
            self.data[label] = fields
            self.instances.setdefault(d.name, []).append(label)
        self.present = sorted({d.name for d in ulog.data_list})
        self.damaged = bool(ulog.file_corruption)

    def labels(self, *names: str) -> list[str]:
        """The labels of the named topics that have messages, in the order given."""
        return [
            label
            for n in names
            for label in self.instances.get(n, [])
            if len(self.data[label]["timestamp"])
        ]

    def first(self, *names: str) -> str | None:
        found = self.labels(*names)
        return found[0] if found else None

    def has(self, topic: str, *fields: str) -> bool:
        return all(f in self.data[topic] for f in fields)

    def missing(self, topic: str, *fields: str) -> InputError | None:
        absent = [f for f in fields if f not in self.data[topic]]
        if not absent:
            return None
        return InputError(
            f"topic {topic} lacks the field(s) {', '.join(absent)}; it has "
            f"{listing(sorted(self.data[topic]))}.",
            "This PX4 version's message layout is not supported yet: convert the log to "
            "the IMU + GNSS CSV (--format imu-csv) described in ingest/imu_csv.py.",
            path=self.path,
            where=f"topic {topic}",
        )

    def need(self, topic: str, *fields: str) -> None:
        error = self.missing(topic, *fields)
        if error is not None:
            raise error

    def vec(self, topic: str, name: str, n: int = 3) -> NDArray:
        self.need(topic, *(f"{name}[{i}]" for i in range(n)))
        with np.errstate(invalid="ignore"):  # damage reads as NaN: checked where it matters
            return np.column_stack(
                [self.data[topic][f"{name}[{i}]"].astype(float) for i in range(n)]
            )

    def col(self, topic: str, name: str) -> NDArray:
        self.need(topic, name)
        with np.errstate(invalid="ignore"):
            return np.asarray(self.data[topic][name], dtype=float)

    def stamp(self, topic: str) -> NDArray:
        """s on the log's clock: ``timestamp_sample`` where it is set (PX4 leaves it 0 when a
        driver does not fill it), else ``timestamp``."""
        t = self.col(topic, "timestamp")
        if self.has(topic, "timestamp_sample"):
            sample = self.col(topic, "timestamp_sample")
            t = np.where(sample > 0, sample, t)
        return t * US

    def error(self, what: str, fix: str, topic: str | None = None) -> InputError:
        return InputError(what, fix, path=self.path, where=f"topic {topic}" if topic else None)


def _in_order(fields: dict[str, NDArray]) -> tuple[dict[str, NDArray], int]:
    """The fields without the samples whose timestamp is damage (:func:`ingest.rawlog.in_order`),
    and how many were dropped."""
    keep = in_order(fields["timestamp"].astype(float))
    dropped = int((~keep).sum())
    if not dropped:
        return fields, 0
    return {k: v[keep] for k, v in fields.items()}, dropped


def read_ulog(path: str | Path) -> RawLog:
    """Parse a PX4 ULog into :class:`RawLog` (see the module docstring for the topics).

    Raises
    ------
    InputError
        Not a ULog, damaged beyond reading, no IMU or no GNSS, or values that cannot be right.
    """
    from pyulog import ULog

    path = Path(path)
    data = read_bytes(path, "the log file")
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
            f"the ULog cannot be parsed ({type(exc).__name__}: {listing([str(exc)])}); it is "
            "damaged or not a ULog after all.",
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
    if tp.repaired:
        warnings.append(
            f"{path}: dropped samples with damaged timestamps ("
            + ", ".join(f"{n} of {label}" for label, n in tp.repaired.items())
            + ")."
        )
    gyro, accel, imu_info = read_imu(tp, warnings)
    gnss, gnss_info, utc_offset = _ulog_gnss(tp, warnings)
    ref_pos, ref_vel, ref_att, ref_info = _ulog_reference(tp, gnss_info, warnings)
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
        "damaged": tp.damaged,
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
        utc_offset_s=utc_offset,
        warnings=warnings,
        info=info,
    )


# ----------------------------------------------------------------------------------------------
# GNSS


def _gnss_good(tp: _Topics, label: str) -> NDArray:
    """(n,) bool: the messages with a 3-D fix and a valid velocity."""
    d = tp.data[label]
    n = len(d["timestamp"])
    good = tp.col(label, "fix_type") >= FIX_3D if "fix_type" in d else np.ones(n, bool)
    if "vel_ned_valid" in d:
        good &= tp.col(label, "vel_ned_valid") > 0
    return good


def _ulog_gnss(tp: _Topics, warnings: list[str]) -> tuple[tuple, dict, float | None]:
    labels = tp.labels("vehicle_gps_position", "sensor_gps")
    if not labels:
        raise tp.error(
            "the log has no GNSS at all: neither vehicle_gps_position nor sensor_gps has "
            f"messages (topics present: {listing(tp.present) or 'none'}).",
            "The filter needs GNSS fixes to aid the IMU: replay a log of a flight with a GNSS "
            "receiver (PX4 logs vehicle_gps_position by default).",
        )
    counts = {label: int(_gnss_good(tp, label).sum()) for label in labels}
    # the first (vehicle_gps_position: the selected or blended receiver) with enough fixes
    topic = next((lb for lb in labels if counts[lb] >= MIN_FIXES), max(labels, key=counts.get))
    if len(labels) > 1 and topic != labels[0]:
        warnings.append(
            f"{tp.path}: GNSS from {topic} ({counts[topic]} 3-D fixes); "
            + ", ".join(f"{lb} has {counts[lb]}" for lb in labels if lb != topic)
            + "."
        )
    d = tp.data[topic]
    if "latitude_deg" in d:
        tp.need(topic, "latitude_deg", "longitude_deg")
        lat, lon = tp.col(topic, "latitude_deg"), tp.col(topic, "longitude_deg")
        msl = tp.col(topic, "altitude_msl_m") if "altitude_msl_m" in d else None
        ell = tp.col(topic, "altitude_ellipsoid_m") if "altitude_ellipsoid_m" in d else None
    else:
        tp.need(topic, "lat", "lon", "alt")
        lat, lon = tp.col(topic, "lat") * DEG_E7, tp.col(topic, "lon") * DEG_E7
        msl = tp.col(topic, "alt") * MM
        ell = tp.col(topic, "alt_ellipsoid") * MM if "alt_ellipsoid" in d else None
    tp.need(topic, "vel_n_m_s", "vel_e_m_s", "vel_d_m_s")
    t = tp.stamp(topic)
    good = _gnss_good(tp, topic)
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
    sel = sel[increasing(t[sel])]
    if tp.damaged:
        north_east = _metres(np.radians(lat[sel]), np.radians(lon[sel]))
        sel = sel[
            _spike_free(tp, f"GNSS fixes of {topic}", [(north_east, SPIKE_FLOOR_M),
                        (h[sel], SPIKE_FLOOR_M), (v_ned[sel], SPIKE_FLOOR_MPS)], warnings)
        ]  # fmt: skip
    gnss = gnss_arrays(
        tp.path, f"topic {topic}", t[sel], lat[sel], lon[sel], h[sel], v_ned[sel],
        sig_h[sel], sig_v[sel], sig_vel[sel],
    )  # fmt: skip
    utc_offset = None
    if "time_utc_usec" in d:
        utc = tp.col(topic, "time_utc_usec")[sel]
        set_ = utc > 0
        if set_.any():
            # the receiver's UTC of each fix minus the log's clock at it
            utc_offset = float(np.median(utc[set_] * US - t[sel][set_]))
    undulation = float(np.median((ell - msl)[good])) if use_ell and msl is not None else None
    info = {
        "topic": topic,
        "height": "ellipsoid" if use_ell else "msl",
        "geoid_separation_m": undulation,
        "utc": "time_utc_usec" if utc_offset is not None else None,
    }
    return gnss, info, utc_offset


# ----------------------------------------------------------------------------------------------
# the autopilot's estimate


def _ulog_reference(tp: _Topics, gnss_info: dict, warnings: list[str]):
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
        # an unset quaternion is all zero; PX4 publishes unit ones, so any other is damage
        ok = np.abs(np.linalg.norm(q, axis=1) - 1.0) < UNIT_QUATERNION_TOLERANCE
        # The quaternion rotates body forward-right-down to north-east-down: its yaw, pitch
        # and roll are our heading, pitch and roll unchanged (see ingest.frames).
        ref_att = (tp.col(att, "timestamp")[ok] * US, q[ok])
        info["attitude"] = "vehicle_attitude q"
    if tp.damaged and ref_pos is not None:
        t, la, lo, hh = ref_pos
        keep = _spike_free(tp, "reference positions", [(_metres(la, lo), SPIKE_FLOOR_M),
                           (hh, SPIKE_FLOOR_M)], warnings)  # fmt: skip
        ref_pos = (t[keep], la[keep], lo[keep], hh[keep])
    if tp.damaged and ref_vel is not None:
        keep = _spike_free(tp, "reference velocities", [(ref_vel[1], SPIKE_FLOOR_MPS)], warnings)
        ref_vel = (ref_vel[0][keep], ref_vel[1][keep])
    return ref_pos, ref_vel, ref_att, info


def _metres(lat: NDArray, lon: NDArray) -> NDArray:
    """(n, 2) north and east m of positions (rad) from their first, on PX4's sphere: a local
    scale for telling spikes, not a projection."""
    if not len(lat):
        return np.zeros((0, 2))
    d_lon = np.unwrap(lon) - lon[0]
    return np.column_stack([lat - lat[0], d_lon * np.cos(lat[0])]) * PX4_EARTH_RADIUS_M


def _spike_free(tp: _Topics, what: str, series: list[tuple[NDArray, float]], warnings) -> NDArray:
    """(n,) bool: the samples of a damaged log that are a spike (:func:`ingest.rawlog.spikes`)
    in none of ``series`` (values, floor), each (n,) or (n, k); the dropped are warned about."""
    bad = np.zeros(len(series[0][0]), bool)
    for values, floor in series:
        bad |= spikes(values, floor)
    if bad.any():
        warnings.append(f"{tp.path}: dropped {int(bad.sum())} {what} with damaged values.")
    return ~bad
