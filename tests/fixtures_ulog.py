"""A small ULog writer and a synthetic PX4-style log, for testing ``ingest.ulog`` on files it
did not write itself.

The writer follows the ULog file format as documented by PX4 ("ULog File Format", docs.px4.io;
the parser it must satisfy is pyulog's ``core.py``): a 16-byte header (magic ``ULog`` 0x01 0x12
0x35, version 1, start timestamp uint64 in microseconds), then messages of a 3-byte header
(uint16 payload size, uint8 type) and payload, little-endian and packed:

* definitions: ``B`` flag bits (first: 8 compat + 8 incompat bytes, 3 uint64 appended
  offsets), ``F`` formats (``name:type field;type field;...``), ``I`` info (uint8 key length,
  key ``type name``, value), ``P`` parameters (same layout as ``I``);
* data: ``A`` subscriptions (uint8 multi id, uint16 msg id, topic name), ``D`` data (uint16 msg
  id, the fields packed in the order of the format), ``L`` log strings (uint8 level, uint64
  timestamp, text), ``S`` sync (the 8 magic sync bytes), ``O`` dropouts (uint16 ms).

Data messages of all topics are interleaved in timestamp order, as the logger writes them. A
trailing ``_padding0`` field (as PX4 adds for alignment) is declared on some topics and, as the
format prescribes, not written in their data messages.

The synthetic log is a flight of :func:`tests.conftest.synthetic_flight` fitted by the
project's own trajectory splines: IMU means over each (jittered) sample interval from the
spline's exact increments, in forward-right-down axes and float32; GNSS with noise at 5 Hz;
the autopilot's estimate (global or local position, attitude quaternion) from the same
motion. :class:`SyntheticLog` keeps what was written, in our units, for the comparisons.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import euler2mat
from ingest import frames
from ingest.trajectory import Trajectory, fit_trajectory
from tests.conftest import synthetic_flight

HEADER_MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
SYNC_MAGIC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"
NUMPY_TYPES = {
    "int8_t": "i1",
    "uint8_t": "u1",
    "int16_t": "<i2",
    "uint16_t": "<u2",
    "int32_t": "<i4",
    "uint32_t": "<u4",
    "int64_t": "<i8",
    "uint64_t": "<u8",
    "float": "<f4",
    "double": "<f8",
    "bool": "u1",
    "char": "i1",
}
MSG_HEADER = struct.Struct("<HB")
MSG_ID_DTYPE = "<u2"
US_PER_S = 1_000_000
GEOID_SEPARATION_M = 14.3  # ellipsoid minus MSL at the synthetic site
BARO_OFFSET_M = 35.0  # the pressure altitude's offset from the MSL height


@dataclass
class Topic:
    """One logged topic: its fields in order as ``(type, name)`` (``"float[3]"`` for arrays)
    and its values by field name, (n,) or (n, k)."""

    name: str
    fields: list[tuple[str, str]]
    data: dict[str, NDArray]
    multi_id: int = 0

    def dtype(self) -> np.dtype:
        """The packed layout of a data message; a trailing padding field is not logged (the
        ULog format leaves it out of the data messages, keeping it in the format)."""
        fields = list(self.fields)
        while fields and fields[-1][1].startswith("_padding"):
            fields.pop()
        out = []
        for type_, name in fields:
            base, _, count = type_.partition("[")
            shape = (int(count.rstrip("]")),) if count else ()
            out.append((name, NUMPY_TYPES[base], shape))
        return np.dtype(out)

    def format_text(self) -> str:
        return self.name + ":" + "".join(f"{t} {n};" for t, n in self.fields)


def _message(kind: str, payload: bytes) -> bytes:
    return MSG_HEADER.pack(len(payload), ord(kind)) + payload


def _key_value(key: str, value: bytes) -> bytes:
    k = key.encode()
    return struct.pack("<B", len(k)) + k + value


def write_ulog(
    path: str | Path,
    topics: list[Topic],
    start_us: int = 0,
    info: dict[str, str] | None = None,
    parameters: dict[str, int | float] | None = None,
    log_lines: list[tuple[int, str]] | None = None,
    dropouts: list[tuple[int, int]] | None = None,
) -> Path:
    """Write a ULog file with the given topics (data interleaved by timestamp).

    Parameters
    ----------
    path : output file
    topics : each with a ``uint64_t timestamp`` field
    start_us : the header's start timestamp
    info : string info messages (``char[N] key``)
    parameters : initial parameters (int -> int32_t, float -> float)
    log_lines : (timestamp_us, text) logged strings at level INFO
    dropouts : (timestamp_us, duration_ms): a dropout message after the data at that time
    """
    out = bytearray(HEADER_MAGIC + struct.pack("<BQ", FILE_VERSION, start_us))
    out += _message("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for topic in topics:
        out += _message("F", topic.format_text().encode())
    for key, value in (info or {}).items():
        raw = value.encode()
        out += _message("I", _key_value(f"char[{len(raw)}] {key}", raw))
    for key, value in (parameters or {}).items():
        if isinstance(value, int):
            out += _message("P", _key_value(f"int32_t {key}", struct.pack("<i", value)))
        else:
            out += _message("P", _key_value(f"float {key}", struct.pack("<f", value)))
    for msg_id, topic in enumerate(topics):
        out += _message("A", struct.pack("<BH", topic.multi_id, msg_id) + topic.name.encode())

    # Every data message of every topic as bytes, then all of them in time order.
    items: list[tuple[int, int, bytes]] = []
    for msg_id, topic in enumerate(topics):
        dt = topic.dtype()
        n = len(topic.data["timestamp"])
        records = np.zeros(n, dtype=np.dtype([("id", MSG_ID_DTYPE), ("p", dt)]))
        records["id"] = msg_id
        for name in dt.names:
            if name in topic.data:
                records["p"][name] = topic.data[name]
        rows = records.view(np.uint8).reshape(n, records.dtype.itemsize)
        header = MSG_HEADER.pack(records.dtype.itemsize, ord("D"))
        stamps = np.asarray(topic.data["timestamp"], dtype=np.uint64)
        items.extend((int(stamps[i]), 0, header + rows[i].tobytes()) for i in range(n))
    for stamp, text in log_lines or []:
        payload = struct.pack("<BQ", ord("6"), stamp) + text.encode()
        items.append((stamp, 1, _message("L", payload)))
    for stamp, ms in dropouts or []:
        items.append((stamp, 2, _message("O", struct.pack("<H", ms))))
    items.sort(key=lambda x: (x[0], x[1]))
    out += _message("S", SYNC_MAGIC)
    out += b"".join(item[2] for item in items)
    path = Path(path)
    path.write_bytes(bytes(out))
    return path


# ----------------------------------------------------------------------------------------------
# the synthetic log


def px4_project(lat: NDArray, lon: NDArray, ref_lat: float, ref_lon: float) -> NDArray:
    """PX4 MapProjection::project (azimuthal equidistant on a 6371 km sphere), written out from
    the PX4 source independently of ``ingest.ulog``: (north, east) m, (n, 2)."""
    radius = 6371000.0
    out = np.empty((len(lat), 2))
    s0, c0 = math.sin(ref_lat), math.cos(ref_lat)
    for i, (la, lo) in enumerate(zip(lat, lon, strict=True)):
        s1, c1 = math.sin(la), math.cos(la)
        cos_d = math.cos(lo - ref_lon)
        arg = max(-1.0, min(1.0, s0 * s1 + c0 * c1 * cos_d))
        c = math.acos(arg)
        k = 1.0 if abs(c) < 1e-12 else c / math.sin(c)
        out[i] = (
            k * (c0 * s1 - s0 * c1 * cos_d) * radius,
            k * c1 * math.sin(lo - ref_lon) * radius,
        )
    return out


@dataclass
class SyntheticLog:
    """What the synthetic log holds, in our units and axes.

    traj : the motion; t_start_us : log time of the window's start (flight time ``window[0]``);
    window : flight-time span logged, s; gyro_t, accel_t : sample times, s of flight time;
    gyro, accel : (n, 3) the values written, body XYZ (after float32); gnss_t : s of flight
    time; gnss : dict of what was written (lat, lon rad, h m ellipsoid, v_n).
    """

    traj: Trajectory
    t_start_us: int
    window: tuple[float, float]
    gyro_t: NDArray
    gyro: NDArray
    accel_t: NDArray
    accel: NDArray
    gnss_t: NDArray
    gnss: dict[str, NDArray] = field(default_factory=dict)

    def flight_time(self, stamp_us: NDArray) -> NDArray:
        return self.window[0] + (np.asarray(stamp_us, dtype=float) - self.t_start_us) / US_PER_S

    def grid(self, streams) -> NDArray:
        """The resampled streams' grid times (K+1,) in the flight's time, s."""
        t0 = streams.metadata["run"]["t0_in_file_s"] - self.t_start_us / US_PER_S + self.window[0]
        return t0 + np.r_[0.0, streams.imu.t]


def flight_trajectory(duration: float, stationary: float, **kw) -> Trajectory:
    """The spline motion of :func:`synthetic_flight` (canonical table -> trajectory)."""
    df = synthetic_flight(duration=duration, stationary=stationary, **kw)
    euler = np.radians(df[["heading_deg", "pitch_deg", "roll_deg"]].to_numpy())
    v_n = df[["vn_mps", "vu_mps", "ve_mps"]].to_numpy()
    return fit_trajectory(
        df.time_s.to_numpy(),
        np.radians(df.lat_deg.to_numpy()),
        np.radians(df.lon_deg.to_numpy()),
        df.alt_m.to_numpy(),
        euler,
        v_n,
    )


def _sample_times(start_us: int, count: int, step_us: int, jitter_us: int, rng) -> NDArray:
    base = start_us + step_us * np.arange(count, dtype=np.int64)
    jitter = rng.integers(-jitter_us, jitter_us + 1, count) if jitter_us else 0
    return base + jitter


def synthetic_log(
    path: str | Path,
    window: tuple[float, float] = (400.0, 700.0),
    flight: tuple[float, float] = (900.0, 60.0),
    layout: str = "v1.12",
    imu_hz: int = 200,
    gnss_hz: int = 5,
    ref_hz: int = 50,
    att_hz: int = 100,
    jitter_us: int = 200,
    seed: int = 0,
    gnss: bool = True,
    gnss_fix_type: int = 3,
    reference: bool = True,
    traj: Trajectory | None = None,
    imu_instances: int = 1,
    gnss_sample_zero: bool = False,
    utc_offset_us: int | None = None,
    gyro_drift_rps: float = 0.0,
    attitude_noise_rad: float = 0.0,
) -> SyntheticLog:
    """Write a PX4-style log of ``window`` (s of flight time) of a synthetic flight.

    ``layout`` "v1.12": sensor_combined, vehicle_gps_position (int lat/lon, mm heights),
    vehicle_global_position, vehicle_local_position (velocity), vehicle_attitude,
    vehicle_air_data. "v1.14": vehicle_imu (delta angles), sensor_gps (double degrees, metres),
    vehicle_local_position only (position through PX4's projection), vehicle_attitude.

    ``imu_instances`` > 1 ("v1.14"): vehicle_imu instances 0 .. n-1 with gyro device ids
    1 .. n; only the last is the motion, the others read 1 % high, and ``sensor_selection``
    names the last. ``gnss_sample_zero``: ``timestamp_sample`` of sensor_gps left 0 (as some
    PX4 drivers do). ``utc_offset_us``: ``time_utc_usec`` = timestamp + this. ``gyro_drift_rps``:
    a constant drift on every gyro axis (a MEMS gyro's 0.01 rad/s, say).
    ``attitude_noise_rad``: white noise of this 1-sigma on the autopilot's heading, pitch and
    roll (an estimator jittering at rest).
    """
    rng = np.random.default_rng(seed)
    traj = traj or flight_trajectory(*flight)
    t_start_us = 20 * US_PER_S  # the log starts 20 s after boot, as PX4's do
    a, b = window

    def stamps(rate_hz: int, jitter: int, offset_us: int = 0) -> NDArray:
        step = US_PER_S // rate_hz
        count = int((b - a) * rate_hz) + 1
        return _sample_times(t_start_us + offset_us, count, step, jitter, rng)

    def flight_t(stamp_us: NDArray) -> NDArray:
        return a + (stamp_us.astype(float) - t_start_us) / US_PER_S

    # IMU: the mean over each interval between consecutive samples (the first interval starts
    # one step before the window so that every logged sample has one).
    step_us = US_PER_S // imu_hz
    g_us = np.r_[t_start_us - step_us, stamps(imu_hz, jitter_us)]
    a_us = g_us + 250  # the accelerometer samples a little later, as sensor_combined allows
    g_t, a_t = flight_t(g_us), flight_t(a_us)
    dth, _ = traj.increments(g_t)
    _, dvl = traj.increments(a_t)
    gyro = (dth / np.diff(g_t)[:, None] + gyro_drift_rps).astype(np.float32)
    accel = (dvl / np.diff(a_t)[:, None]).astype(np.float32)
    gyro_frd = frames.xyz2frd(gyro.astype(float)).astype(np.float32)
    accel_frd = frames.xyz2frd(accel.astype(float)).astype(np.float32)
    topics: list[Topic] = []
    if layout == "v1.12":
        topics.append(
            Topic(
                "sensor_combined",
                [
                    ("uint64_t", "timestamp"),
                    ("float[3]", "gyro_rad"),
                    ("uint32_t", "gyro_integral_dt"),
                    ("int32_t", "accelerometer_timestamp_relative"),
                    ("float[3]", "accelerometer_m_s2"),
                    ("uint32_t", "accelerometer_integral_dt"),
                    ("uint8_t", "accelerometer_clipping"),
                    ("uint8_t[3]", "_padding0"),
                ],
                {
                    "timestamp": g_us[1:],
                    "gyro_rad": gyro_frd,
                    "gyro_integral_dt": np.diff(g_us),
                    "accelerometer_timestamp_relative": (a_us - g_us)[1:],
                    "accelerometer_m_s2": accel_frd,
                    "accelerometer_integral_dt": np.diff(a_us),
                },
            )
        )
    else:
        # vehicle_imu stamps both triads at one time: use the gyro's times for both.
        _, dvl_g = traj.increments(g_t)
        accel = (dvl_g / np.diff(g_t)[:, None]).astype(np.float32)
        a_t = g_t
        dt_us = np.diff(g_us)
        dth_frd = frames.xyz2frd(gyro.astype(float) * (dt_us[:, None] / US_PER_S))
        dvl_frd = frames.xyz2frd(accel.astype(float) * (dt_us[:, None] / US_PER_S))
        # store what float32 keeps, and the values it implies, for the comparisons
        dth_frd, dvl_frd = dth_frd.astype(np.float32), dvl_frd.astype(np.float32)
        gyro = frames.frd2xyz(dth_frd.astype(float)) / (dt_us[:, None] / US_PER_S)
        accel = frames.frd2xyz(dvl_frd.astype(float)) / (dt_us[:, None] / US_PER_S)
        for instance in range(imu_instances):
            high = 1.0 if instance == imu_instances - 1 else 1.01
            topics.append(
                Topic(
                    "vehicle_imu",
                    [
                        ("uint64_t", "timestamp"),
                        ("uint64_t", "timestamp_sample"),
                        ("uint32_t", "accel_device_id"),
                        ("uint32_t", "gyro_device_id"),
                        ("float[3]", "delta_angle"),
                        ("float[3]", "delta_velocity"),
                        ("uint16_t", "delta_angle_dt"),
                        ("uint16_t", "delta_velocity_dt"),
                        ("uint8_t", "delta_angle_clipping"),
                        ("uint8_t", "delta_velocity_clipping"),
                        ("uint8_t[2]", "_padding0"),
                    ],
                    {
                        "timestamp": g_us[1:] + 150,
                        "timestamp_sample": g_us[1:],
                        "gyro_device_id": np.full(len(dt_us), instance + 1),
                        "accel_device_id": np.full(len(dt_us), instance + 1),
                        "delta_angle": dth_frd * np.float32(high),
                        "delta_velocity": dvl_frd * np.float32(high),
                        "delta_angle_dt": dt_us,
                        "delta_velocity_dt": dt_us,
                    },
                    multi_id=instance,
                )
            )
        if imu_instances > 1:
            topics.append(
                Topic(
                    "sensor_selection",
                    [
                        ("uint64_t", "timestamp"),
                        ("uint32_t", "accel_device_id"),
                        ("uint32_t", "gyro_device_id"),
                    ],
                    {
                        "timestamp": g_us[1:2],
                        "accel_device_id": np.array([imu_instances]),
                        "gyro_device_id": np.array([imu_instances]),
                    },
                )
            )

    # GNSS with noise, heights MSL and ellipsoid
    gps_us = stamps(gnss_hz, 2000, offset_us=3000)
    gps_t = flight_t(gps_us)
    mo = traj.at(gps_t)
    m, n = earth.principal_radii(mo.lat)
    noise = rng.normal(0.0, 1.0, (len(gps_t), 3)) * [0.5, 0.8, 0.5]
    g_lat = mo.lat + noise[:, 0] / (m + mo.h)
    g_lon = mo.lon + noise[:, 2] / ((n + mo.h) * np.cos(mo.lat))
    g_h = mo.h + noise[:, 1]
    g_v = mo.v_n + rng.normal(0.0, 0.05, (len(gps_t), 3))
    v_ned = frames.nhe2ned(g_v)
    if gnss:
        common = {
            "timestamp": gps_us,
            "eph": np.full(len(gps_t), 0.6),
            "epv": np.full(len(gps_t), 0.9),
            "s_variance_m_s": np.full(len(gps_t), 0.08),
            "vel_n_m_s": v_ned[:, 0],
            "vel_e_m_s": v_ned[:, 1],
            "vel_d_m_s": v_ned[:, 2],
            "fix_type": np.full(len(gps_t), gnss_fix_type),
            "vel_ned_valid": np.ones(len(gps_t)),
            "satellites_used": np.full(len(gps_t), 14),
        }
        if utc_offset_us is not None:
            common["time_utc_usec"] = gps_us + utc_offset_us
        tail = [
            ("float", "eph"),
            ("float", "epv"),
            ("float", "s_variance_m_s"),
            ("float", "vel_n_m_s"),
            ("float", "vel_e_m_s"),
            ("float", "vel_d_m_s"),
            ("uint8_t", "fix_type"),
            ("bool", "vel_ned_valid"),
            ("uint8_t", "satellites_used"),
        ]
        if utc_offset_us is not None:
            tail.insert(0, ("uint64_t", "time_utc_usec"))
        if layout == "v1.12":
            lat_e7 = np.rint(np.degrees(g_lat) * 1e7).astype(np.int64)
            lon_e7 = np.rint(np.degrees(g_lon) * 1e7).astype(np.int64)
            alt_mm = np.rint((g_h - GEOID_SEPARATION_M) * 1e3).astype(np.int64)
            ell_mm = np.rint(g_h * 1e3).astype(np.int64)
            topics.append(
                Topic(
                    "vehicle_gps_position",
                    [
                        ("uint64_t", "timestamp"),
                        ("int32_t", "lat"),
                        ("int32_t", "lon"),
                        ("int32_t", "alt"),
                        ("int32_t", "alt_ellipsoid"),
                        *tail,
                        ("uint8_t[5]", "_padding0"),
                    ],
                    {
                        **common,
                        "lat": lat_e7,
                        "lon": lon_e7,
                        "alt": alt_mm,
                        "alt_ellipsoid": ell_mm,
                    },
                )
            )
            g_lat, g_lon = np.radians(lat_e7 * 1e-7), np.radians(lon_e7 * 1e-7)
            g_h = ell_mm * 1e-3
        else:
            topics.append(
                Topic(
                    "sensor_gps",
                    [
                        ("uint64_t", "timestamp"),
                        ("uint64_t", "timestamp_sample"),
                        ("double", "latitude_deg"),
                        ("double", "longitude_deg"),
                        ("double", "altitude_msl_m"),
                        ("double", "altitude_ellipsoid_m"),
                        *tail,
                    ],
                    {
                        **common,
                        "timestamp": gps_us + 40_000,  # published after the sample
                        "timestamp_sample": 0 * gps_us if gnss_sample_zero else gps_us,
                        "latitude_deg": np.degrees(g_lat),
                        "longitude_deg": np.degrees(g_lon),
                        "altitude_msl_m": g_h - GEOID_SEPARATION_M,
                        "altitude_ellipsoid_m": g_h,
                    },
                )
            )
    g_v = frames.ned2nhe(v_ned.astype(np.float32).astype(float))

    if reference:
        ref_us = stamps(ref_hz, 100, offset_us=1000)
        ref_t = flight_t(ref_us)
        mr = traj.at(ref_t)
        v_ned_ref = frames.nhe2ned(mr.v_n)
        ref_lat0, ref_lon0 = float(mr.lat[0]), float(mr.lon[0])
        ref_alt0 = float(mr.h[0] - GEOID_SEPARATION_M)
        ne = px4_project(mr.lat, mr.lon, ref_lat0, ref_lon0)
        down = -(mr.h - GEOID_SEPARATION_M - ref_alt0)
        local_fields = [
            ("uint64_t", "timestamp"),
            ("bool", "xy_valid"),
            ("bool", "z_valid"),
            ("bool", "v_xy_valid"),
            ("bool", "v_z_valid"),
            ("float", "x"),
            ("float", "y"),
            ("float", "z"),
            ("float", "vx"),
            ("float", "vy"),
            ("float", "vz"),
            ("bool", "xy_global"),
            ("bool", "z_global"),
            ("double", "ref_lat"),
            ("double", "ref_lon"),
            ("float", "ref_alt"),
        ]
        n_ref = len(ref_t)
        topics.append(
            Topic(
                "vehicle_local_position",
                local_fields,
                {
                    "timestamp": ref_us,
                    "xy_valid": np.ones(n_ref),
                    "z_valid": np.ones(n_ref),
                    "v_xy_valid": np.ones(n_ref),
                    "v_z_valid": np.ones(n_ref),
                    "x": ne[:, 0],
                    "y": ne[:, 1],
                    "z": down,
                    "vx": v_ned_ref[:, 0],
                    "vy": v_ned_ref[:, 1],
                    "vz": v_ned_ref[:, 2],
                    "xy_global": np.ones(n_ref),
                    "z_global": np.ones(n_ref),
                    "ref_lat": np.full(n_ref, math.degrees(ref_lat0)),
                    "ref_lon": np.full(n_ref, math.degrees(ref_lon0)),
                    "ref_alt": np.full(n_ref, ref_alt0),
                },
            )
        )
        if layout == "v1.12":
            topics.append(
                Topic(
                    "vehicle_global_position",
                    [
                        ("uint64_t", "timestamp"),
                        ("double", "lat"),
                        ("double", "lon"),
                        ("float", "alt"),
                        ("float", "eph"),
                        ("float", "epv"),
                        ("uint8_t[4]", "_padding0"),
                    ],
                    {
                        "timestamp": ref_us,
                        "lat": np.degrees(mr.lat),
                        "lon": np.degrees(mr.lon),
                        "alt": mr.h - GEOID_SEPARATION_M,
                        "eph": np.full(n_ref, 0.4),
                        "epv": np.full(n_ref, 0.6),
                    },
                )
            )
        att_us = stamps(att_hz, 100, offset_us=500)
        ma = traj.at(flight_t(att_us))
        euler = ma.euler + rng.normal(0.0, 1.0, ma.euler.shape) * attitude_noise_rad
        # body forward-right-down to north-east-down: C = T_nhe2ned C_nb T_frd2xyz
        c_ned_frd = frames.T_NHE2NED @ euler2mat(euler) @ frames.T_FRD2XYZ
        topics.append(
            Topic(
                "vehicle_attitude",
                [("uint64_t", "timestamp"), ("float[4]", "q"), ("uint8_t", "quat_reset_counter")],
                {"timestamp": att_us, "q": _quaternion(c_ned_frd)},
            )
        )
    if layout == "v1.12":
        baro_us = stamps(20, 500, offset_us=7000)
        mb = traj.at(flight_t(baro_us))
        topics.append(
            Topic(
                "vehicle_air_data",
                [
                    ("uint64_t", "timestamp"),
                    ("float", "baro_alt_meter"),
                    ("float", "baro_temp_celcius"),
                ],
                {
                    "timestamp": baro_us,
                    "baro_alt_meter": mb.h - GEOID_SEPARATION_M + BARO_OFFSET_M,
                    "baro_temp_celcius": np.full(len(baro_us), 5.0),
                },
            )
        )
    write_ulog(
        path,
        topics,
        start_us=t_start_us - 5 * US_PER_S,
        info={"sys_name": "PX4", "ver_sw": "synthetic"},
        parameters={"SDLOG_PROFILE": 1, "IMU_GYRO_RATEMAX": 400.0},
        log_lines=[(int(t_start_us + US_PER_S), "[logger] synthetic log")],
    )
    return SyntheticLog(
        traj=traj,
        t_start_us=t_start_us,
        window=window,
        gyro_t=g_t[1:],
        gyro=gyro.astype(float),
        accel_t=a_t[1:],
        accel=accel.astype(float),
        gnss_t=gps_t,
        gnss={"lat": g_lat, "lon": g_lon, "h": g_h, "v_n": g_v},
    )


def _quaternion(c: NDArray) -> NDArray:
    """Unit quaternions (w, x, y, z) of rotation matrices (n, 3, 3), by Shepperd's method
    restricted to the w-dominant case with a fallback (independent of ``ingest.ulog``)."""
    out = np.empty((len(c), 4))
    for i, m in enumerate(c):
        tr = np.trace(m)
        if tr > 0:
            s = math.sqrt(tr + 1.0) * 2
            out[i] = (
                0.25 * s,
                (m[2, 1] - m[1, 2]) / s,
                (m[0, 2] - m[2, 0]) / s,
                (m[1, 0] - m[0, 1]) / s,
            )
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
            out[i] = (
                (m[2, 1] - m[1, 2]) / s,
                0.25 * s,
                (m[0, 1] + m[1, 0]) / s,
                (m[0, 2] + m[2, 0]) / s,
            )
        elif m[1, 1] > m[2, 2]:
            s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
            out[i] = (
                (m[0, 2] - m[2, 0]) / s,
                (m[0, 1] + m[1, 0]) / s,
                0.25 * s,
                (m[1, 2] + m[2, 1]) / s,
            )
        else:
            s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
            out[i] = (
                (m[1, 0] - m[0, 1]) / s,
                (m[0, 2] + m[2, 0]) / s,
                (m[1, 2] + m[2, 1]) / s,
                0.25 * s,
            )
    return out


def imu_csv_from_log(log: SyntheticLog, path: str | Path, reference: bool = True) -> Path:
    """The same samples as an IMU + GNSS CSV (``--format imu-csv``): IMU rows at the gyro
    times (rate samples: the interval means, stamped at the interval middle), GNSS rows, and
    reference rows at 50 Hz."""
    import pandas as pd

    mid = log.gyro_t - 0.5 * np.diff(np.r_[log.gyro_t[0] - 1.0 / 200, log.gyro_t])
    gyro_frd = frames.xyz2frd(log.gyro)
    accel_frd = frames.xyz2frd(log.accel)
    imu = pd.DataFrame(
        {
            "time_s": mid,
            "gyro_x_radps": gyro_frd[:, 0],
            "gyro_y_radps": gyro_frd[:, 1],
            "gyro_z_radps": gyro_frd[:, 2],
            "accel_x_mps2": accel_frd[:, 0],
            "accel_y_mps2": accel_frd[:, 1],
            "accel_z_mps2": accel_frd[:, 2],
        }
    )
    v_ned = frames.nhe2ned(log.gnss["v_n"])
    gnss = pd.DataFrame(
        {
            "time_s": log.gnss_t,
            "lat_deg": np.degrees(log.gnss["lat"]),
            "lon_deg": np.degrees(log.gnss["lon"]),
            "alt_m": log.gnss["h"],
            "vn_mps": v_ned[:, 0],
            "ve_mps": v_ned[:, 1],
            "vd_mps": v_ned[:, 2],
            "sigma_h_m": 0.6,
            "sigma_v_m": 0.9,
            "sigma_vel_mps": 0.08,
        }
    )
    parts = [imu, gnss]
    if reference:
        t = np.arange(log.window[0], log.window[1], 0.02)
        mo = log.traj.at(t)
        v = frames.nhe2ned(mo.v_n)
        parts.append(
            pd.DataFrame(
                {
                    "time_s": t,
                    "ref_lat_deg": np.degrees(mo.lat),
                    "ref_lon_deg": np.degrees(mo.lon),
                    "ref_alt_m": mo.h,
                    "ref_vn_mps": v[:, 0],
                    "ref_ve_mps": v[:, 1],
                    "ref_vd_mps": v[:, 2],
                    "ref_heading_deg": np.degrees(mo.euler[:, 0]),
                    "ref_pitch_deg": np.degrees(mo.euler[:, 1]),
                    "ref_roll_deg": np.degrees(mo.euler[:, 2]),
                }
            )
        )
    table = pd.concat(parts, ignore_index=True).sort_values("time_s", kind="stable")
    path = Path(path)
    table.to_csv(path, index=False, float_format="%.12g")
    return path
