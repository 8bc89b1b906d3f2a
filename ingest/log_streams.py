"""A real IMU + GNSS log (:class:`~ingest.rawlog.RawLog`, from :mod:`ingest.ulog` or
:mod:`ingest.imu_csv`) to :class:`~fusion.streams.Streams`, with the checks that need the
resampled record.

Here the IMU increments are *measured*, not synthesised: the filter replays the log's own
sensors, and ``truth`` is the autopilot's own estimate when the log carries one. That is a
*reference*, not the truth: the "errors" of a run are our filter minus the autopilot's
filter, and the instrument-error states have no truth at all (their ``truth`` is NaN; there
are no drawn errors and no ``errors`` metadata).

How the streams are built
-------------------------
* A uniform grid at ``rate_hz`` (default 100 Hz, as ingest) starts at the first GNSS fix at
  which the IMU (both triads) and the reference (if any) have started, and ends where the first
  of them ends; ``t = 0`` there, ``metadata["run"]["t0_in_file_s"]`` is that instant on the
  log's clock.
* IMU increments: the integral of each triad over each grid step. A sensor's own mean over its
  interval (integrated values) is held over that interval; rate samples are integrated by the
  trapezoid rule. The running integral is interpolated at the grid times and differenced, so
  nothing is lost or counted twice whatever the two rates. (Increments are summed as vectors
  within a step: the coning of sub-steps is neglected, ~1e-9 rad per step at 100 Hz.)
* GNSS: every fix inside the grid, moved to the nearest grid time (at most half a step) along
  its own velocity; one fix per step. 1-sigma from the receiver's accuracies, floored at
  ``MIN_SIGMA_POS_M`` and ``MIN_SIGMA_VEL_MPS`` (:mod:`ingest.rawlog`): a receiver's
  estimates are optimistic and its errors correlated in time.
* Heights: above the ellipsoid when the receiver gives them; the reference (MSL in PX4) is moved
  by the receiver's own geoid separation (median of ellipsoid minus MSL). Without an ellipsoid
  height everything stays above MSL, with a warning (gravity changes by 3e-6 per 10 m).
* Reference: position and velocity interpolated linearly, attitude by normalised quaternion
  interpolation, onto the grid; NaN where it has no samples.
* Baro: at the GNSS times, shifted by its mean difference to the GNSS height over the first
  ``BARO_ALIGN_S`` (so the baro offset state starts near zero), 1-sigma ``BARO_SIGMA_M``; NaN
  without ``vehicle_air_data`` (then ``--baro`` is refused).
* UTC: the flight's start in UTC (``metadata["run"]["utc_start"]``, ISO text, and
  ``utc_start_unix_s``) when the log says (a ULog's ``time_utc_usec``, a CSV's unix times).

Checks that need signal decide only when there is enough of it, and otherwise say so in a
warning and fall back:

* the gyro's unit against the autopilot's attitude: only over at least
  ``MIN_ROTATION_CHECKED`` of turning (a log at rest turns by its noise);
* the stationary start (:func:`fusion.alignment.rest_at_start`): a log too short or a receiver
  too noisy to tell starts from the autopilot's estimate;
* gyrocompassing (:func:`fusion.alignment.earth_rate_resolved`): gyros whose drift hides the
  Earth's rotation (every MEMS gyro) cannot find north, so a log at rest without the
  autopilot's attitude is refused rather than started on a heading that means nothing.

Without a reference attitude the filter needs a stationary start to align on (it cannot start
airborne without an attitude): such a log is rejected unless it starts at rest, long enough,
with gyros that resolve the Earth's rotation.

Errors (:class:`foundation.errors.InputError`, naming the file, what is wrong and what to do): no
overlap of IMU and GNSS, too few fixes inside the IMU record, an IMU dropout longer than
``MAX_IMU_GAP_S``, impossible rates, specific forces that do not show gravity on the down axis,
a gyro turning a different amount than the autopilot's attitude, no way to start.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import foundation
from foundation.errors import InputError
from foundation.units import STANDARD_GRAVITY
from fusion import earth
from fusion.rotation import wrap_pi
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.rawlog import (
    MAX_GYRO_RPS,
    MIN_FIXES,
    ImuSamples,
    RawLog,
    euler_from_quaternion,
    utc_text,
)
from ingest.telemetry_checks import UP_FORCE_RANGE

#: s; an IMU dropout longer than this cannot be bridged by holding the last rate
MAX_IMU_GAP_S = 0.5
#: samples of the median step; a longer IMU step counts as a dropout (warned)
IMU_GAP_FACTOR = 5.0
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
#: rad; the least turning (summed over the windows that turn) that can tell a gyro's unit: a
#: log at rest turns only by the reference attitude's noise, which decides nothing
MIN_ROTATION_CHECKED = 0.5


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


def _longest_piece(log: RawLog, warnings: list[str]) -> RawLog:
    """A damaged log (``info["damaged"]``) whose IMU has dropouts longer than
    ``MAX_IMU_GAP_S``: the longest stretch of both triads without one, with a warning; any
    other log unchanged (its dropouts are an error in :func:`_check_imu`)."""
    if not log.info.get("damaged"):
        return log
    t = np.union1d(log.gyro.t, log.accel.t)
    cuts = np.flatnonzero(np.diff(t) > MAX_IMU_GAP_S)
    if not cuts.size:
        return log
    edges = np.r_[0, cuts + 1, t.size]
    piece = int(np.argmax(t[edges[1:] - 1] - t[edges[:-1]]))
    a, b = t[edges[piece]], t[edges[piece + 1] - 1]

    def crop(s: ImuSamples) -> ImuSamples:
        keep = (s.t >= a) & (s.t <= b)
        return ImuSamples(s.t[keep], s.value[keep], s.integrated)

    warnings.append(
        f"{log.source}: the damage leaves the IMU with {cuts.size} dropout(s) longer than "
        f"{MAX_IMU_GAP_S:g} s; the longest stretch without one is replayed ({b - a:.1f} s, "
        f"from {a - t[0]:.1f} s after the IMU's first sample)."
    )
    return dataclasses.replace(log, gyro=crop(log.gyro), accel=crop(log.accel))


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


def _check_gyro_scale(
    log: RawLog, truth: TruthStream, dtheta: NDArray, rate_hz: float, warnings: list[str]
) -> None:
    """The gyro turns as much as the reference attitude does (when there is one and it
    turns): a rate logged in deg/s and read as rad/s turns 57 times too much. Decided only
    over at least ``MIN_ROTATION_CHECKED`` of turning; less is warned about and not checked."""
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
    total = float(ref[turning].sum())
    if turning.sum() < MIN_FIXES or total < MIN_ROTATION_CHECKED:
        warnings.append(
            f"{log.source}: the autopilot's attitude turns by {total:.2g} rad in all over the "
            f"log, less than the {MIN_ROTATION_CHECKED:g} rad that can tell the gyro's unit "
            "(at rest it turns by its own noise): the gyro's unit is not checked against it."
        )
        return
    ratio = float(np.sum(gyro[turning] * ref[turning]) / np.sum(ref[turning] ** 2))
    if not 1.0 / ROTATION_TOLERANCE <= ratio <= ROTATION_TOLERANCE:
        raise InputError(
            f"the gyro turns {ratio:.3g} times as much as the autopilot's attitude does "
            f"(over {int(turning.sum())} s of turning, {total:.2g} rad in all): its unit is "
            "probably wrong (57.3 means deg/s read as rad/s, 0.0175 the reverse) or the "
            "reference attitude is not of this vehicle.",
            "Give the gyro in rad/s.",
            path=log.source,
            where="the IMU",
        )


def _utc_start(log: RawLog, t0: float) -> dict:
    """``utc_start`` (ISO text) and ``utc_start_unix_s`` of the grid's start, when the log
    gives UTC; else nothing."""
    if log.utc_offset_s is None:
        return {}
    unix = float(t0 + log.utc_offset_s)
    return {"utc_start": utc_text(unix), "utc_start_unix_s": unix}


def _check_start(
    log: RawLog,
    truth: TruthStream,
    gnss: GnssStream,
    dtheta: NDArray,
    dvel: NDArray,
    rate_hz: float,
    warnings: list[str],
) -> dict:
    """How the filter can start, decided where the data can decide it: a stationary
    alignment (at rest long enough; north from the gyros only if they resolve the Earth's
    rotation, else from the autopilot's attitude), or the autopilot's estimate at the first
    fix. What cannot start at all is an :class:`InputError`. Returns the decision (JSON)."""
    from fusion.alignment import earth_rate_resolved, rest_at_start

    rest = rest_at_start(gnss)
    has_att = bool(np.isfinite(truth.euler[0]).all())
    if not rest.decided:
        warnings.append(
            f"{log.source}: whether the log starts at rest cannot be told ({rest.why}); the "
            "filter starts without a stationary alignment, from the autopilot's estimate at "
            "the first fix."
        )
    if rest.end_s > 0:
        k0 = int(round(rest.end_s * rate_hz))
        in_win = gnss.t <= rest.end_s
        lat = float(np.mean(gnss.lat[in_win]))
        compass = earth_rate_resolved(dtheta[:k0], dvel[:k0], k0 / rate_hz, lat)
        if compass and not has_att:
            raise InputError(
                f"the log starts at rest but has no attitude estimate (no reference attitude), "
                f"and {compass}: there is no heading to start from.",
                "Log vehicle_attitude (the autopilot's estimate; --format imu-csv: "
                "ref_heading_deg, ref_pitch_deg, ref_roll_deg).",
                path=log.source,
            )
        if compass:
            warnings.append(
                f"{log.source}: {compass}; the heading comes from the autopilot's attitude "
                "(levelling from the accelerometers)."
            )
        return {
            "kind": "stationary alignment",
            "rest_s": rest.end_s,
            "heading": "autopilot attitude" if compass else "gyrocompassing",
            "gyrocompassing": compass or "the gyros resolve the Earth's rotation",
        }
    missing = [
        name
        for name, values in (
            ("attitude", truth.euler[0]),
            ("position", np.r_[truth.lat[0], truth.lon[0], truth.h[0]]),
            ("velocity", truth.v_n[0]),
        )
        if not np.isfinite(values).all()
    ]
    if missing:
        listed = ", ".join(missing[:-1]) + (" or " if len(missing) > 1 else "") + missing[-1]
        why = (
            f"cannot be shown to start at rest: {rest.why}"
            if not rest.decided
            else "does not start at rest"
        )
        raise InputError(
            f"the log has no {listed} estimate from the autopilot at its start and {why}; so "
            "the filter has neither an initial state nor a stationary period to align on.",
            "Log the autopilot's estimate (vehicle_attitude, vehicle_global_position or "
            "vehicle_local_position; --format imu-csv: the ref_* columns), or start the log at "
            "least a minute and a half before take-off.",
            path=log.source,
        )
    return {"kind": "the autopilot's estimate at the first fix", "rest_s": 0.0}


def _grid_span(log: RawLog) -> tuple[float, float]:
    """(start, end) s on the log's clock: from the first GNSS fix at which both IMU triads and
    the reference have started, to where the first of them ends."""
    start = max(log.gyro.t[0], log.accel.t[0])
    end = min(log.gyro.t[-1], log.accel.t[-1])
    imu_end = end
    for ref in (log.ref_pos, log.ref_vel, log.ref_att):
        if ref is not None:
            start, end = max(start, ref[0][0]), min(end, ref[0][-1])
    after = np.flatnonzero(log.gnss_t >= start)
    if not after.size or log.gnss_t[after[0]] >= end:
        raise InputError(
            "the GNSS fixes, the IMU samples and the autopilot's estimate do not overlap in "
            f"time (GNSS {log.gnss_t[0]:.3f}-{log.gnss_t[-1]:.3f} s, IMU "
            f"{max(log.gyro.t[0], log.accel.t[0]):.3f}-{imu_end:.3f} s, all three "
            f"{start:.3f}-{end:.3f} s on the log's clock).",
            "Give IMU, GNSS and reference on one clock (the same time_s origin and unit).",
            path=log.source,
        )
    return float(log.gnss_t[after[0]]), float(end)


def log_to_streams(log: RawLog, rate_hz: float = 100.0) -> tuple[Streams, list[str]]:
    """Resample a :class:`RawLog` into :class:`~fusion.streams.Streams` (module docstring).

    Returns
    -------
    streams, warnings
    """
    warnings = list(log.warnings)
    log = _longest_piece(log, warnings)
    _check_imu(log, warnings)
    t0, end = _grid_span(log)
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
            "clock: IMU, reference and GNSS all present) or after the end of the IMU or the "
            "reference are not used."
        )

    truth = _reference(log, grid)
    _check_gyro_scale(log, truth, dtheta, rate_hz, warnings)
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

    start = _check_start(log, truth, gnss, dtheta, dvel, rate_hz, warnings)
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
            "version": foundation.__version__,
            "seed": None,
            "rate_hz": rate_hz,
            "input": str(log.source),
            "input_name": log.source.name,
            "input_sha256": log.sha256,
            "t0_in_file_s": float(t0),
            "format": log.kind,
            "segment": 1,
            "segments": 1,
            **_utc_start(log, t0),
        },
        "log": {
            **log.info,
            "start": start,
            "truth": "the autopilot's own estimate (a reference, not the truth); instrument "
            "errors have no truth"
            if any(ref.values())
            else "none: the log has no autopilot estimate",
        },
    }
    streams = Streams(imu=imu, truth=truth, gnss=gnss, baro=baro, telemetry={}, metadata=metadata)
    return streams, warnings


def check_heading(streams: Streams, profile) -> None:
    """Refuse what the filter could not start: a log at rest without the autopilot's attitude,
    replayed with a profile (``--imu``) whose gyros cannot find north, so that the filter would
    take the heading from a recorded attitude that is not there.

    Parameters
    ----------
    streams : of :func:`log_to_streams` (``metadata["log"]["start"]``)
    profile : ingest.imu.Profile, the filter's model of the sensors
    """
    from fusion.filter import gyrocompass_bound

    start = streams.metadata.get("log", {}).get("start", {})
    if start.get("kind") != "stationary alignment":
        return
    k0 = int(round(start["rest_s"] * streams.metadata["run"]["rate_hz"]))
    if np.isfinite(streams.truth.euler[min(k0, len(streams.truth.t) - 1), 0]):
        return
    in_win = streams.gnss.t <= start["rest_s"]
    bound = gyrocompass_bound(profile, float(np.mean(streams.gnss.lat[in_win])))
    if bound <= profile.initial_heading:
        return
    raise InputError(
        f"the log starts at rest without an attitude estimate, and the profile '{profile.name}' "
        f"models gyros that cannot find north (gyrocompassing to {math.degrees(bound):.3g} deg "
        f"against its [initial] heading of {math.degrees(profile.initial_heading):.3g} deg), so "
        "the filter has no heading to start from.",
        "Log vehicle_attitude (--format imu-csv: ref_heading_deg, ref_pitch_deg, "
        "ref_roll_deg), or give --imu a profile of the gyros you have if their drift is small "
        "enough to find north (the log's own gyros do: "
        f"{start.get('gyrocompassing', 'see the warnings')}).",
        path=streams.metadata["run"].get("input"),
    )


def read_imu_log(path: str | Path, kind: str, rate_hz: float = 100.0, stages=None):
    """Read a ULog (``kind="ulog"``) or IMU + GNSS CSV (``"imu-csv"``) into streams.

    Returns
    -------
    streams : Streams
        As stored in MCAP (:func:`ingest.mcap_write.as_stored`).
    report : ingest.pipeline.IngestReport
    """
    from foundation.progress import Stages
    from ingest.imu_csv import read_imu_csv
    from ingest.mcap_write import as_stored
    from ingest.pipeline import IngestReport
    from ingest.ulog import read_ulog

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
