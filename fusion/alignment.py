"""Stationary alignment: levelling and gyrocompassing from the mean sensor outputs.

At rest the accelerometers sense ``f_n = (0, g, 0)`` and the gyros ``W_ie = (W cos phi,
W sin phi, 0)``. With body-axis means ``f`` and ``w``, the body axes of up, east and north are
``u = f/|f|``, ``e = (w x f)/|w x f|`` and ``n = u x e``, and ``C_nb`` has the rows (n, u, e).
The heading error this leaves is dominated by the east gyro drift, ~ eps_E / (W cos phi)
(method section 8); tilt by the horizontal accelerometer offsets, ~ Da / g.

The alignment's errors are linear in the instrument errors; their Jacobian (by central
differences of this closed-form alignment) gives the initial covariance of attitude *and* its
correlation with the instrument errors, so the filter starts consistent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.error_model import sensor_error_jacobian
from fusion.rotation import mat2euler, wrap_pi
from fusion.streams import GnssStream

#: a record is stationary while the 10 s mean GNSS ground speed stays below this
STATIONARY_SPEED_MPS = 0.5
STATIONARY_SMOOTHING_S = 10.0
#: the shortest stationary start that is worth an alignment
MIN_ALIGNMENT_S = 60.0
#: mean speed of 3-D white noise of unit sigma per axis, sqrt(8 / pi): the speed a receiver's
#: velocity noise alone shows at rest
_NOISE_SPEED = math.sqrt(8.0 / math.pi)
#: the gyros resolve the Earth's rotation when their mean rate at rest is within this fraction
#: of it (vertical and horizontal parts alike); a drift as large as the Earth rate cannot
EARTH_RATE_TOLERANCE = 0.3
_FD_STEP = 1e-7


@dataclass
class RestTest:
    """Whether a record starts at rest, and whether the GNSS can tell.

    end_s : s after the first fix at which the stationary start ends (minus a margin), 0 when
    there is none worth an alignment (or the test cannot decide); decided : False when the
    fixes are too few, too short or too noisy to tell rest from motion; why : what made it
    undecidable (one sentence, for a warning), else "".
    """

    end_s: float
    decided: bool
    why: str = ""


def rest_at_start(gnss: GnssStream) -> RestTest:
    """The stationary test on the GNSS ground speed (its 10 s running mean below
    ``STATIONARY_SPEED_MPS``), with the cases where the fixes cannot decide it."""
    t = np.asarray(gnss.t, dtype=float)
    if t.size < 2:
        return RestTest(0.0, False, f"{t.size} GNSS fix(es) cannot tell rest from motion")
    span = float(t[-1] - t[0])
    step = float(np.median(np.diff(t)))
    width = max(int(round(STATIONARY_SMOOTHING_S / step)), 1)
    need = MIN_ALIGNMENT_S + 2.0 * STATIONARY_SMOOTHING_S
    if t.size <= width or span < need:
        return RestTest(
            0.0,
            False,
            f"the fixes span {span:.3g} s, shorter than the {need:.0f} s a stationary alignment "
            f"needs, {MIN_ALIGNMENT_S:.0f} s at rest and {STATIONARY_SMOOTHING_S:.0f} s of "
            "margin either side",
        )
    speed = np.linalg.norm(gnss.v_n, axis=1)
    mean = np.convolve(speed, np.ones(width) / width, mode="valid")  # (n - width + 1,)
    moving = np.flatnonzero(mean > STATIONARY_SPEED_MPS)
    noise = _NOISE_SPEED * float(np.median(np.asarray(gnss.sigma_vel)[:, 0]))
    if moving.size and moving[0] == 0 and noise > STATIONARY_SPEED_MPS:
        return RestTest(
            0.0,
            False,
            f"the receiver's velocity noise (1-sigma {noise / _NOISE_SPEED:.2g} m/s per axis) "
            f"alone shows {noise:.2g} m/s, above the {STATIONARY_SPEED_MPS:g} m/s that tells "
            "rest from motion",
        )
    end_idx = int(moving[0]) if moving.size else len(mean) - 1
    end = float(t[end_idx]) - STATIONARY_SMOOTHING_S - float(t[0])
    return RestTest(end if end >= MIN_ALIGNMENT_S else 0.0, True)


def stationary_end(gnss: GnssStream) -> float:
    """Time (s) at which the initial stationary period ends (minus a margin); 0 if none, or
    if the fixes cannot tell (:func:`rest_at_start`)."""
    return rest_at_start(gnss).end_s


def earth_rate_resolved(dtheta: NDArray, dvel: NDArray, duration: float, lat: float) -> str:
    """Whether the gyros at rest measure the Earth's rotation well enough to gyrocompass.

    Parameters
    ----------
    dtheta, dvel : (K, 3) increments over a stationary window, rad and m/s, body axes
    duration : s, the window's length
    lat : rad, geodetic latitude

    Returns
    -------
    "" when the mean rate's vertical and horizontal parts are both within
    ``EARTH_RATE_TOLERANCE`` of the Earth's (``W sin phi``, ``W cos phi``), else one sentence
    saying what was measured (gyrocompassing on such gyros gives a heading that means nothing).
    """
    f = dvel.sum(axis=0) / duration
    w = dtheta.sum(axis=0) / duration
    up = f / np.linalg.norm(f)
    w_up = float(w @ up)
    w_hor = float(np.linalg.norm(w - w_up * up))
    ref_up, ref_hor = earth.RATE * math.sin(lat), earth.RATE * math.cos(lat)
    scale = earth.RATE * EARTH_RATE_TOLERANCE
    if abs(w_up - ref_up) <= scale and abs(w_hor - ref_hor) <= scale:
        return ""
    deg_h = math.degrees(1.0) * 3600.0
    return (
        f"the gyros at rest measure {w_hor * deg_h:.3g} deg/h horizontally and "
        f"{w_up * deg_h:.3g} deg/h vertically where the Earth turns {ref_hor * deg_h:.3g} and "
        f"{ref_up * deg_h:.3g} deg/h: their drift hides the Earth's rotation, so they cannot "
        "find north"
    )


def triad(f_b: NDArray, w_b: NDArray) -> NDArray:
    """C_nb from the mean specific force and rate at rest (body axes)."""
    u = f_b / np.linalg.norm(f_b)
    e = np.cross(w_b, f_b)
    e = e / np.linalg.norm(e)
    return np.stack([np.cross(u, e), u, e])


@dataclass
class Alignment:
    """Result of a stationary alignment.

    c_nb : (3, 3); euler : (3,) rad; window : (t0, t1) s; d_euler_d_gyro, d_euler_d_accel :
    (3, 12) sensitivity of the Euler angles to each triad's bias, scale and misalignment
    (:func:`fusion.error_model.sensor_error_jacobian` order); noise_cov : (3, 3) rad^2 from
    the sensors' white noise.
    """

    c_nb: NDArray
    euler: NDArray
    window: tuple[float, float]
    d_euler_d_gyro: NDArray
    d_euler_d_accel: NDArray
    noise_cov: NDArray

    def heading_error_bound(self, gyro_bias_b: NDArray, lat: float) -> float:
        """The method's eps_E / (W cos phi) for a gyro drift ``gyro_bias_b`` (rad/s), rad."""
        eps_e = (self.c_nb @ gyro_bias_b)[2]
        return float(eps_e / (earth.RATE * np.cos(lat)))


def align(
    dtheta: NDArray, dvel: NDArray, window: tuple[float, float], arw: float, vrw: float
) -> Alignment:
    """Align on the increments of the stationary ``window`` (s).

    Parameters
    ----------
    dtheta, dvel : (K, 3) increments over the window, rad and m/s
    arw, vrw : white-noise densities, rad/sqrt(s) and m/s/sqrt(s), for the noise covariance
    """
    duration = window[1] - window[0]
    f = dvel.sum(axis=0) / duration
    w = dtheta.sum(axis=0) / duration

    def euler_of(df: NDArray, dw: NDArray) -> NDArray:
        return mat2euler(triad(f + df, w + dw))

    base = euler_of(np.zeros(3), np.zeros(3))

    def jac(sensor: str) -> NDArray:
        cols = []
        for i in range(3):
            d = np.zeros(3)
            d[i] = _FD_STEP
            args_p = (d, np.zeros(3)) if sensor == "f" else (np.zeros(3), d)
            args_m = (-d, np.zeros(3)) if sensor == "f" else (np.zeros(3), -d)
            diff = euler_of(*args_p) - euler_of(*args_m)
            diff[0] = wrap_pi(diff[0])
            cols.append(diff / (2 * _FD_STEP))
        return np.stack(cols, axis=1)

    j_f, j_w = jac("f"), jac("w")
    noise = (vrw**2 / duration) * j_f @ j_f.T + (arw**2 / duration) * j_w @ j_w.T
    return Alignment(
        c_nb=triad(f, w),
        euler=base,
        window=window,
        d_euler_d_gyro=j_w @ sensor_error_jacobian(w),
        d_euler_d_accel=j_f @ sensor_error_jacobian(f),
        noise_cov=noise,
    )
