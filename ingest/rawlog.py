"""A real IMU + GNSS log before resampling: what a reader (:mod:`ingest.ulog`,
:mod:`ingest.imu_csv`) hands to :mod:`ingest.log_streams`, and what both readers share.

Here the IMU is *measured*, not synthesised: the samples are the log's own, on the log's own
clock, already in our axes (body X forward, Y up, Z right wing; geographic N, H, E) and SI.
The shared pieces: the format detection, the attitude quaternion of PX4's yaw-pitch-roll angles
(the same angles in every frame, see :mod:`ingest.frames`), and the checks of GNSS fixes that
every reader applies in the same words.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.units import STANDARD_GRAVITY
from fusion.rotation import wrap_pi
from ingest import frames
from ingest.telemetry_checks import MAX_HEIGHT_M, MAX_SPEED_MPS, MIN_HEIGHT_M

FORMATS = ("auto", "telemetry", "ulog", "imu-csv")
ULOG_SUFFIXES = (".ulg", ".ulog")
#: a CSV whose header names this column is an IMU + GNSS log, not telemetry
IMU_CSV_MARKER = "gyro_x_radps"
ULOG_MAGIC = b"ULog\x01\x12\x35"

#: the fewest fixes for a filter run, and the fewest IMU samples
MIN_FIXES = 2
MIN_IMU_SAMPLES = 10
#: m, m/s: floors of the receiver's accuracies: a receiver's estimates are optimistic and its
#: errors correlated in time, which a filter taking them literally would over-trust
MIN_SIGMA_POS_M = 0.5
MIN_SIGMA_VEL_MPS = 0.05
#: GNSS 1-sigma when a log gives none: the navigation profile's receiver
DEFAULT_SIGMA_H_M, DEFAULT_SIGMA_V_M, DEFAULT_SIGMA_VEL_MPS = 3.0, 5.0, 0.1
#: s; unix times from 2000-01-01 to 2100-01-01: a clock in this range is UTC (a CSV's time_s)
UNIX_TIME_RANGE_S = (946_684_800.0, 4_102_444_800.0)

#: passes of the repair of damaged timestamps (each removes the lone spikes it sees)
REPAIR_PASSES = 3
#: rad/s; 4000 deg/s, the widest full scale of MEMS gyros: beyond it the unit is wrong
MAX_GYRO_RPS = math.radians(4000.0)
#: m/s^2; 50 g, beyond the full scale of navigation and MEMS accelerometers alike
MAX_ACCEL_MPS2 = 50.0 * STANDARD_GRAVITY

#: a damaged log's sample is a spike when it is off the median of SPIKE_WINDOW samples by
#: more than SPIKE_FACTOR robust sigmas (ROBUST_SIGMA per median absolute departure) and a floor
SPIKE_WINDOW = 5
SPIKE_FACTOR = 20.0
ROBUST_SIGMA = 1.4826

#: names quoted in a message: at most this many, each at most NAME_CHARS long
LIST_NAMES, NAME_CHARS = 40, 60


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
    gamma); baro : (t, h); each None when absent. utc_offset_s : UTC (unix seconds) minus the
    log's clock, None when the log does not say. info : what was read from where (JSON).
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
    utc_offset_s: float | None = None
    warnings: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# angles (frame-free: the angles mean the same in every frame)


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
# shared by the readers


def listing(names: list[str]) -> str:
    """Names from the file for a message: printable (a damaged file has control characters in
    its names, and a message is one line), shortened, comma-separated."""
    clean = [
        "".join(c if c.isprintable() else "?" for c in str(n))[:NAME_CHARS]
        for n in names[:LIST_NAMES]
    ]
    more = f", ... ({len(names)} in all)" if len(names) > LIST_NAMES else ""
    return ", ".join(clean) + more


def increasing(t: NDArray) -> NDArray:
    """Indices of the samples later than every one before them: a receiver republishes a
    fix now and then, and the first copy is the one to keep."""
    ahead = np.maximum.accumulate(t)
    return np.flatnonzero(np.r_[True, t[1:] > ahead[:-1]])


def in_order(t: NDArray) -> NDArray:
    """(n,) bool: False for the samples whose time is a lone spike out of order (above the next
    one or below the previous one, while those two neighbours are in order with each other),
    which is what a damaged message read as a time looks like; a few passes, so that runs of
    two or three such samples go too."""
    keep = np.ones(t.size, bool)
    for _ in range(REPAIR_PASSES):
        idx = np.flatnonzero(keep)
        u = t[idx]
        if u.size < 3:
            break
        prev, nxt = np.r_[-np.inf, u[:-1]], np.r_[u[1:], np.inf]
        high = (u > nxt) & (prev <= nxt)
        low = (u < prev) & (nxt >= prev)
        # at the ends a neighbour is missing: judge by the next two instead
        high[0] = u[0] > u[1] and u[1] <= u[2]
        low[-1] = u[-1] < u[-2] and u[-2] >= u[-3]
        spike = high | low
        if not spike.any():
            break
        keep[idx[spike]] = False
    return keep


def spikes(value: NDArray, floor: float) -> NDArray:
    """(n,) bool: the rows of ``value`` (n, k) off the median of their ``SPIKE_WINDOW``
    neighbours by more than ``SPIKE_FACTOR`` robust sigmas of that departure and by more than
    ``floor`` (the values' unit): a damaged byte read as a plausible but wrong
    value. A ramp or a step stays (its median follows it); for damaged logs only, as a real
    spike in an intact log is the sensor's."""
    from scipy.ndimage import median_filter

    value = np.asarray(value, dtype=float).reshape(len(value), -1)
    if len(value) < SPIKE_WINDOW:
        return np.zeros(len(value), bool)
    local = median_filter(value, size=(SPIKE_WINDOW, 1), mode="nearest")
    off = np.abs(value - local)
    # the scatter about the local median: noise for a sensor, ~0 for a smooth track
    scatter = ROBUST_SIGMA * np.median(off, axis=0)
    return (off > np.maximum(SPIKE_FACTOR * scatter, floor)).any(axis=1)


def is_unix_time(t: NDArray) -> bool:
    """Whether clock values (s) are unix times, i.e. UTC (a CSV's own ``time_s``)."""
    low, high = UNIX_TIME_RANGE_S
    return bool(t.size) and bool(low <= np.nanmin(t) and np.nanmax(t) <= high)


def gnss_arrays(path, where, t, lat_deg, lon_deg, h, v_ned, sig_h, sig_v, sig_vel) -> tuple:
    """Checked GNSS arrays in SI, our axes: (t, lat, lon, h, v_n, sigma_pos, sigma_vel).

    Every array is (G,) (``v_ned`` (G, 3), north-east-down), degrees, metres and m/s; sigmas
    that are absent or not finite become the floors ``MIN_SIGMA_POS_M``, ``MIN_SIGMA_VEL_MPS``.
    """
    if t.size < MIN_FIXES:
        raise InputError(
            f"there are only {t.size} usable GNSS fix(es); a replay needs at least {MIN_FIXES}.",
            "Give a log with GNSS reception while the IMU records.",
            path=path,
            where=where,
        )
    checks = (
        (~np.isfinite(np.c_[lat_deg, lon_deg, h, v_ned]).all(axis=1), "values that are not finite"),
        (np.abs(lat_deg) > 90.0, "latitude outside [-90, 90] deg"),
        ((lon_deg < -180.0) | (lon_deg >= 360.0), "longitude outside [-180, 360) deg"),
        ((h < MIN_HEIGHT_M) | (h > MAX_HEIGHT_M), "height outside [-1, 100] km"),
        (np.linalg.norm(v_ned, axis=1) > MAX_SPEED_MPS, "speed above 2000 m/s"),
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


def utc_text(unix_s: float) -> str:
    """ISO 8601 UTC text of a unix time, to the millisecond."""
    import datetime as dt

    stamp = dt.datetime.fromtimestamp(unix_s, tz=dt.UTC)
    return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")
