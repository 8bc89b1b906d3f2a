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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.error_model import sensor_error_jacobian
from fusion.rotation import mat2euler, wrap_pi
from ingest.streams import GnssStream

#: a record is stationary while the 10 s mean GNSS ground speed stays below this
STATIONARY_SPEED_MPS = 0.5
STATIONARY_SMOOTHING_S = 10.0
#: the shortest stationary start that is worth an alignment
MIN_ALIGNMENT_S = 60.0
_FD_STEP = 1e-7


def stationary_end(gnss: GnssStream) -> float:
    """Time (s) at which the initial stationary period ends (minus a margin); 0 if none."""
    speed = np.linalg.norm(gnss.v_n, axis=1)
    step = float(np.median(np.diff(gnss.t)))
    width = max(int(round(STATIONARY_SMOOTHING_S / step)), 1)
    mean = np.convolve(speed, np.ones(width) / width, mode="valid")
    moving = np.nonzero(mean > STATIONARY_SPEED_MPS)[0]
    end_idx = moving[0] if len(moving) else len(mean) - 1
    end = float(gnss.t[end_idx]) - STATIONARY_SMOOTHING_S
    return end - float(gnss.t[0]) if end - float(gnss.t[0]) >= MIN_ALIGNMENT_S else 0.0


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
