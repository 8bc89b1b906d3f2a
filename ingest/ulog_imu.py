"""Which IMU of a PX4 ULog to replay, read and checked (for :mod:`ingest.ulog`).

PX4 logs every ``vehicle_imu`` instance (one per sensor) and ``sensor_combined``
(the selected sensor) at rates of the logging profile's choosing. An instance whose integrals
cover less than ``MIN_COVERAGE`` of its time span is logged below the sensor's rate (each
message the mean over its last few ms only) and is not integrated as such. In order: the
``vehicle_imu`` instance ``sensor_selection`` names (else the lowest) at full coverage, then
``sensor_combined``, then whatever remains, as rate samples; below ``MIN_IMU_RATE_HZ`` the log is
refused. Which one was used, and why, is a warning when there was a choice, and
``metadata["log"]["imu"]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from ingest import frames
from ingest.rawlog import (
    MAX_ACCEL_MPS2,
    MAX_GYRO_RPS,
    MIN_IMU_SAMPLES,
    ImuSamples,
    in_order,
    listing,
    spikes,
)

if TYPE_CHECKING:
    from ingest.ulog import _Topics

US = 1e-6  #: s per microsecond (ULog timestamps)
#: PX4 marks an unset relative timestamp with INT32_MAX
RELATIVE_TIMESTAMP_INVALID = 2**31 - 1
#: the share of its time span that an IMU topic's integrals must cover to be integrated as
#: the sensor's own means (else it is logged below the sensor's rate)
MIN_COVERAGE = 0.9
#: Hz; an IMU logged slower than this cannot drive a strapdown integration
MIN_IMU_RATE_HZ = 20.0
#: rad/s, m/s^2: the least departure of a damaged log's IMU sample from its neighbours that
#: makes it a spike (:func:`ingest.rawlog.spikes`)
SPIKE_FLOOR_RPS = 0.05
SPIKE_FLOOR_MPS2 = 1.0


@dataclass
class _ImuCandidate:
    """One IMU topic instance as it could be read: label, samples, the share of its time span
    its integrals cover (1 for rate samples), its median rate (Hz) and the sensor's device id
    (0 when the topic does not say)."""

    label: str
    gyro: ImuSamples
    accel: ImuSamples
    coverage: float
    rate_hz: float
    device: int

    def as_rate_samples(self) -> _ImuCandidate:
        """Each message's mean over its last few ms taken as the rate at that time."""
        g = ImuSamples(self.gyro.t, self.gyro.value, False)
        a = ImuSamples(self.accel.t, self.accel.value, False)
        return _ImuCandidate(self.label, g, a, 1.0, self.rate_hz, self.device)


def _coverage(t: NDArray, dt: NDArray) -> float:
    """Share of the span ``(t[0] - dt[0], t[-1]]`` covered by the intervals ``dt`` (s)."""
    span = float(t[-1] - t[0] + dt[0]) if t.size else 0.0
    return float(np.sum(dt) / span) if span > 0 else 0.0


def _median_rate(t: NDArray) -> float:
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return 1.0 / step if step > 0 else 0.0


def _vehicle_imu(tp: _Topics, label: str) -> _ImuCandidate | InputError:
    error = tp.missing(label, "delta_angle[0]", "delta_velocity[0]", "delta_angle_dt",
                       "delta_velocity_dt")  # fmt: skip
    if error is not None:
        return error
    t = tp.stamp(label)
    dt_g, dt_a = tp.col(label, "delta_angle_dt") * US, tp.col(label, "delta_velocity_dt") * US
    ok = (dt_g > 0) & (dt_a > 0)
    gyro = tp.vec(label, "delta_angle")[ok] / dt_g[ok, None]
    accel = tp.vec(label, "delta_velocity")[ok] / dt_a[ok, None]
    device = int(tp.col(label, "gyro_device_id")[0]) if tp.has(label, "gyro_device_id") else 0
    return _ImuCandidate(
        label,
        ImuSamples(t[ok], frames.frd2xyz(gyro), True),
        ImuSamples(t[ok], frames.frd2xyz(accel), True),
        _coverage(t[ok], dt_g[ok]) if ok.any() else 0.0,
        _median_rate(t[ok]),
        device,
    )


def _sensor_combined(tp: _Topics, label: str) -> _ImuCandidate | InputError:
    error = tp.missing(label, "gyro_rad[0]", "accelerometer_m_s2[0]")
    if error is not None:
        return error
    t_g = tp.col(label, "timestamp") * US
    rel = (
        tp.col(label, "accelerometer_timestamp_relative")
        if tp.has(label, "accelerometer_timestamp_relative")
        else np.zeros_like(t_g)
    )
    valid = rel != RELATIVE_TIMESTAMP_INVALID
    t_a = (t_g + rel * US)[valid]
    integrated = tp.has(label, "gyro_integral_dt", "accelerometer_integral_dt") and bool(
        t_g.size and np.median(tp.col(label, "gyro_integral_dt")) > 0
    )
    coverage = _coverage(t_g, tp.col(label, "gyro_integral_dt") * US) if integrated else 1.0
    return _ImuCandidate(
        label,
        ImuSamples(t_g, frames.frd2xyz(tp.vec(label, "gyro_rad")), integrated),
        ImuSamples(t_a, frames.frd2xyz(tp.vec(label, "accelerometer_m_s2")[valid]), integrated),
        coverage,
        _median_rate(t_g),
        0,
    )


def _selected_gyro(tp: _Topics) -> int:
    """The gyro device id PX4's ``sensor_selection`` names (0 if none)."""
    sel = tp.first("sensor_selection")
    if sel is None or not tp.has(sel, "gyro_device_id"):
        return 0
    return int(tp.col(sel, "gyro_device_id")[-1])


def _without_damage(tp: _Topics, use: _ImuCandidate, warnings: list[str]) -> _ImuCandidate:
    """In a damaged log: each triad without the samples whose time is out of order, whose
    value is beyond any sensor's full scale, or a lone spike (:func:`ingest.rawlog.spikes`):
    garbage read as data."""
    out = []
    triads = (
        ("gyro", use.gyro, MAX_GYRO_RPS, SPIKE_FLOOR_RPS),
        ("accel", use.accel, MAX_ACCEL_MPS2, SPIKE_FLOOR_MPS2),
    )
    for name, s, limit, floor in triads:
        finite = np.where(np.isfinite(s.value), s.value, 0.0)
        keep = in_order(s.t) & np.isfinite(s.value).all(axis=1)
        keep &= np.linalg.norm(finite, axis=1) <= limit
        keep &= ~spikes(finite, floor)
        if (~keep).any():
            warnings.append(
                f"{tp.path}: dropped {int((~keep).sum())} {name} samples of {use.label} with "
                "damaged times or values."
            )
        out.append(ImuSamples(s.t[keep], s.value[keep], s.integrated))
    return _ImuCandidate(use.label, *out, use.coverage, use.rate_hz, use.device)


def read_imu(tp: _Topics, warnings: list[str]) -> tuple[ImuSamples, ImuSamples, str]:
    """The IMU instance to replay (the module docstring), checked: the gyro and the
    accelerometer samples and what was read from where (one line); the choice is a warning
    when there was one."""
    found: list[_ImuCandidate] = []
    errors: list[InputError] = []
    for label in tp.labels("vehicle_imu", "sensor_combined"):
        reader = _vehicle_imu if label.startswith("vehicle_imu") else _sensor_combined
        try:
            got = reader(tp, label)
        except InputError as exc:  # a field lost to damage: another instance may do
            got = exc
        (errors if isinstance(got, InputError) else found).append(got)
    if not found:
        if errors:
            raise errors[0]
        raise tp.error(
            "the log has no IMU data: neither vehicle_imu nor sensor_combined has messages "
            f"(topics present: {listing(tp.present) or 'none'}).",
            "Log the IMU (PX4 logs sensor_combined by default; SDLOG_PROFILE 'default' or "
            "'high rate'), or give an IMU + GNSS CSV (--format imu-csv).",
        )
    selected = _selected_gyro(tp)
    full = [c for c in found if c.coverage >= MIN_COVERAGE and c.gyro.t.size >= MIN_IMU_SAMPLES]
    # the selected sensor first, then vehicle_imu (own integrals) before sensor_combined
    full.sort(key=lambda c: (not (selected and c.device == selected), "combined" in c.label))
    if full:
        use, why = full[0], "at the sensor's rate"
        if selected and use.device == selected:
            why += ", the sensor PX4 selected (sensor_selection)"
    else:
        use = max(found, key=lambda c: c.rate_hz).as_rate_samples()
        why = (
            f"each message the mean over only {100 * max(c.coverage for c in found):.2g} % of "
            "the time: logged below the sensor's rate, read as rate samples (vibration and "
            "coning between messages are lost)"
        )
    if use.rate_hz < MIN_IMU_RATE_HZ:
        raise tp.error(
            f"the IMU is logged at {use.rate_hz:.3g} Hz (best of "
            f"{', '.join(c.label for c in found)}), below the {MIN_IMU_RATE_HZ:g} Hz a "
            "strapdown integration needs.",
            "Log the IMU at its own rate (SDLOG_PROFILE 'high rate', or sensor_combined in the "
            "default profile).",
            use.label,
        )
    info = f"{use.label} ({use.rate_hz:.0f} Hz, {why})"
    if len(found) > 1:
        others = ", ".join(
            f"{c.label} ({c.rate_hz:.3g} Hz, {100 * min(c.coverage, 1.0):.2g} % covered)"
            for c in found
            if c.label != use.label
        )
        warnings.append(f"{tp.path}: {len(found)} IMU topics logged; using {info}; not used: "
                        f"{others}.")  # fmt: skip
    if tp.damaged:
        use = _without_damage(tp, use, warnings)
    for name, s in (("gyro", use.gyro), ("accelerometer", use.accel)):
        if s.t.size < MIN_IMU_SAMPLES:
            raise tp.error(
                f"there are only {s.t.size} {name} samples in {use.label}; a replay needs at "
                f"least {MIN_IMU_SAMPLES}.",
                "Give a longer log.",
                use.label,
            )
        bad = np.flatnonzero(np.diff(s.t) <= 0)
        if bad.size:
            k = int(bad[0])
            raise tp.error(
                f"the {name} timestamps of {use.label} go backwards or repeat at sample {k + 2} "
                f"({s.t[k] - s.t[0]:.6f} s, then {s.t[k + 1] - s.t[0]:.6f} s after the "
                "first).",
                "The log is damaged there: copy it again from the vehicle, or cut that part out.",
                use.label,
            )
    return use.gyro, use.accel, info
