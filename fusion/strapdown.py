"""Strapdown INS on the WGS-84 ellipsoid: attitude, velocity and position from increments.

One step from t[k-1] to t[k] with increments dtheta_k, dvel_k (body axes):

* attitude: coning-corrected rotation vector ``phi = dtheta_k + dtheta_{k-1} x dtheta_k / 12``;
  ``C_nb(k) = exp(-[zeta x]) C_nb(k-1) exp([phi x])`` with ``zeta`` the rotation of the
  geographic frame over the step (Earth rate plus transport rate, trapezoidal);
* velocity: sculling-corrected ``dv_b = dvel_k + dtheta_k x dvel_k / 2 + (dtheta_{k-1} x dvel_k
  + dvel_{k-1} x dtheta_k) / 12``, rotated by ``(I - [zeta x]/2) C_nb(k-1)``, plus gravity and
  Coriolis at the step's midpoint (extrapolated from the two previous steps);
* position: trapezoidal in velocity with the radii of curvature at the midpoint.

Gravity is WGS-84 normal gravity (:func:`fusion.earth.normal_gravity`), compiled with numba from
the same source that the rest of the project uses. The per-sample recursion is one numba kernel;
:class:`Strapdown` holds the state between calls by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import euler2mat, mat2euler, mat3_mul_into

# of the sine of the latitude, which the kernel carries along (inlined)
_radii_of_sin = numba.njit(cache=True, inline="always")(earth.principal_radii_of_sin)
_gravity_of_sin = numba.njit(cache=True, inline="always")(earth.normal_gravity_of_sin)
_RATE = earth.RATE
#: rad: an angle this close to one whose sine and cosine are known takes its own from them
#: (:func:`_sin_cos_near`); a rotation shorter than SERIES_ANGLE_RAD its Rodrigues coefficients
#: from their series (:func:`_rotvec2mat`)
NEAR_RAD = 1e-3
SERIES_ANGLE_RAD = 1e-2
# the series' coefficients and the sculling and coning terms' 1/12 as constants to multiply by:
# without fast-math the compiler keeps a division by a constant a division (~15 cycles each)
_SIN_A = (-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0)  # sin(a) / a = 1 + a^2 (c0 + a^2 (c1 + ...))
_ONE_MINUS_COS_A2 = (0.5, -1.0 / 24.0, 1.0 / 720.0, -1.0 / 40320.0)  # (1 - cos a) / a^2
_TWELFTH = 1.0 / 12.0


@numba.njit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@numba.njit(cache=True, inline="always")
def _sin_cos_near(s0, c0, a0, a):
    """sin a and cos a from ``s0`` = sin a0 and ``c0`` = cos a0: by the angle sum with the
    series of sin d and cos d of d = a - a0 to the fifth and fourth power when |d| < NEAR_RAD
    (what they leave out is below d^6 / 720 < 2e-21), else directly."""
    d = a - a0
    if abs(d) >= NEAR_RAD:
        return np.sin(a), np.cos(a)
    d2 = d * d
    sd = d * (1.0 + d2 * (_SIN_A[0] + d2 * _SIN_A[1]))
    cd = 1.0 - d2 * (_ONE_MINUS_COS_A2[0] + d2 * _ONE_MINUS_COS_A2[1])
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@numba.njit(cache=True, inline="always")
def _rotvec2mat(v, out):
    """Rodrigues' formula into ``out`` (3, 3). Below SERIES_ANGLE_RAD its coefficients
    sin(a)/a and (1 - cos a)/a^2 come from their series to a^6 (left out: below a^8 / 362880,
    3e-22): cheaper than the sine and cosine, and more accurate than 1 - cos a, which loses
    the digits of cos a that cancel (relative error ~1e-16 / a^2)."""
    a2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    if a2 < SERIES_ANGLE_RAD * SERIES_ANGLE_RAD:
        c, k = _SIN_A, _ONE_MINUS_COS_A2
        s1 = 1.0 + a2 * (c[0] + a2 * (c[1] + a2 * c[2]))
        s2 = k[0] + a2 * (k[1] + a2 * (k[2] + a2 * k[3]))
    else:
        a = np.sqrt(a2)
        s1 = np.sin(a) / a
        s2 = (1.0 - np.cos(a)) / a2
    x, y, z = v[0], v[1], v[2]
    out[0, 0] = 1.0 - s2 * (y * y + z * z)
    out[1, 1] = 1.0 - s2 * (x * x + z * z)
    out[2, 2] = 1.0 - s2 * (x * x + y * y)
    out[0, 1] = -s1 * z + s2 * x * y
    out[1, 0] = s1 * z + s2 * x * y
    out[0, 2] = s1 * y + s2 * x * z
    out[2, 0] = -s1 * y + s2 * x * z
    out[1, 2] = -s1 * x + s2 * y * z
    out[2, 1] = s1 * x + s2 * y * z


@numba.njit(cache=True, inline="always")
def _w_in(sl, cl, h, v, w_ie, w_en):
    """Earth rate and transport rate on (N, H, E), rad/s, into ``w_ie`` and ``w_en`` at the
    latitude of sine ``sl`` and cosine ``cl`` and height ``h``; returns 1 / (M + h) and
    1 / (N + h), from the radii of curvature M and N there (multiplied by, not divided by)."""
    m, n = _radii_of_sin(sl)
    inv_mh, inv_nh = 1.0 / (m + h), 1.0 / (n + h)
    w_ie[0], w_ie[1], w_ie[2] = _RATE * cl, _RATE * sl, 0.0
    w_en[0] = v[2] * inv_nh
    w_en[1] = w_en[0] * sl / cl
    w_en[2] = -v[0] * inv_mh
    return inv_mh, inv_nh


# numpy's error model: a division is not checked for a zero divisor at every sample (python's
# model raises ZeroDivisionError; the divisors here, N + h, M + h, cos(lat) and the rotation
# angle, are not zero on any flight ingest accepts): 0.233 -> 0.205 s over il96, bit-identical.
# Of the latitude's sines and cosines, only those at the end of a step are computed: those at
# its midpoint and its mean latitude come from them (_sin_cos_near), as the Rodrigues
# coefficients of small rotations come from their series (two of seven sines and cosines left)
@numba.njit(cache=True, error_model="numpy")
def _integrate(pos, vel, c_nb, prev, dtheta, dvel, dt, out_pos, out_vel, out_c):
    """Advance the state over all increments; write the state after each step.

    pos (3,) [lat, lon, h]; vel (3,) (N, H, E); c_nb (3, 3); prev (4, 3) rows: previous dtheta,
    previous dvel, velocity one step back, [lat, lon, h] one step back (updated in place).
    Works in preallocated scratch arrays: no allocation per sample. The rates at the end of a
    step are those at the start of the next (the same function of the same numbers), so they
    are computed once per sample, as are the midpoint's radii.
    """
    scratch = np.empty((14, 3))
    w_ie, w_en, w_ie0, w_en0 = scratch[0], scratch[1], scratch[2], scratch[3]
    v_mid, tmp, tmp2, sc = scratch[4], scratch[5], scratch[6], scratch[7]
    dv_n, phi, zeta, v_new = scratch[8], scratch[9], scratch[10], scratch[11]
    w_ie1, w_en1 = scratch[12], scratch[13]
    mats = np.empty((3, 3, 3))
    r_b, r_n, m1 = mats[0], mats[1], mats[2]
    sl0, cl0 = np.sin(pos[0]), np.cos(pos[0])  # at the start of each step
    _w_in(sl0, cl0, pos[2], vel, w_ie0, w_en0)
    for k in range(dtheta.shape[0]):
        th = dtheta[k]
        dv = dvel[k]
        h_dt = dt[k]
        # midpoint by extrapolation from the last two states (second order)
        for i in range(3):
            v_mid[i] = 1.5 * vel[i] - 0.5 * prev[2, i]
        lat_mid = 1.5 * pos[0] - 0.5 * prev[3, 0]
        h_mid = 1.5 * pos[2] - 0.5 * prev[3, 2]
        sl_mid, cl_mid = _sin_cos_near(sl0, cl0, pos[0], lat_mid)
        inv_mh, inv_nh = _w_in(sl_mid, cl_mid, h_mid, v_mid, w_ie, w_en)
        # sculling-corrected velocity increment, rotated to the midpoint frame
        _cross(th, dv, tmp)
        _cross(prev[0], dv, tmp2)
        for i in range(3):
            sc[i] = dv[i] + 0.5 * tmp[i] + tmp2[i] * _TWELFTH
        _cross(prev[1], th, tmp)
        for i in range(3):
            sc[i] += tmp[i] * _TWELFTH
        for i in range(3):
            dv_n[i] = c_nb[i, 0] * sc[0] + c_nb[i, 1] * sc[1] + c_nb[i, 2] * sc[2]
        for i in range(3):
            zeta[i] = (w_ie[i] + w_en[i]) * h_dt
        _cross(zeta, dv_n, tmp)
        g = _gravity_of_sin(sl_mid, h_mid)
        for i in range(3):
            tmp2[i] = 2.0 * w_ie[i] + w_en[i]
        _cross(tmp2, v_mid, zeta)  # zeta reused: Coriolis term
        for i in range(3):
            v_new[i] = vel[i] + dv_n[i] - 0.5 * tmp[i] - zeta[i] * h_dt
        v_new[1] -= g * h_dt
        # position: trapezoid in velocity, radii of curvature at the midpoint
        h_new = pos[2] + 0.5 * (vel[1] + v_new[1]) * h_dt
        lat_new = pos[0] + 0.5 * (vel[0] + v_new[0]) * inv_mh * h_dt
        _, cl_mean = _sin_cos_near(sl0, cl0, pos[0], 0.5 * (pos[0] + lat_new))
        lon_new = pos[1] + 0.5 * (vel[2] + v_new[2]) * inv_nh / cl_mean * h_dt
        # attitude: body rotation with coning, frame rotation trapezoidal over the step
        _cross(prev[0], th, tmp)
        for i in range(3):
            phi[i] = th[i] + tmp[i] * _TWELFTH
        tmp2[0], tmp2[1], tmp2[2] = lat_new, lon_new, h_new
        sl0, cl0 = np.sin(lat_new), np.cos(lat_new)
        _w_in(sl0, cl0, h_new, v_new, w_ie1, w_en1)
        for i in range(3):
            zeta[i] = -0.5 * (w_ie0[i] + w_en0[i] + w_ie1[i] + w_en1[i]) * h_dt
            w_ie0[i], w_en0[i] = w_ie1[i], w_en1[i]
        _rotvec2mat(phi, r_b)
        _rotvec2mat(zeta, r_n)
        mat3_mul_into(c_nb, r_b, m1)
        mat3_mul_into(r_n, m1, c_nb)
        for i in range(3):
            prev[0, i] = th[i]
            prev[1, i] = dv[i]
            prev[2, i] = vel[i]
            prev[3, i] = pos[i]
            vel[i] = v_new[i]
            pos[i] = tmp2[i]
            out_pos[k, i] = pos[i]
            out_vel[k, i] = vel[i]
        for i in range(3):
            for j in range(3):
                out_c[k, i, j] = c_nb[i, j]


@dataclass
class NavState:
    """A navigation solution: lat, lon (rad), h (m), v_n (3,) m/s on (N, H, E), C_nb (3, 3)."""

    lat: float
    lon: float
    h: float
    v_n: NDArray
    c_nb: NDArray

    @classmethod
    def from_euler(cls, lat: float, lon: float, h: float, v_n, euler) -> NavState:
        return cls(float(lat), float(lon), float(h), np.array(v_n, dtype=float), euler2mat(euler))

    @property
    def euler(self) -> NDArray:
        return mat2euler(self.c_nb)


@dataclass
class Trace:
    """States after each step: pos (K, 3) [lat, lon, h], v_n (K, 3), c_nb (K, 3, 3)."""

    pos: NDArray
    v_n: NDArray
    c_nb: NDArray

    @property
    def euler(self) -> NDArray:
        return mat2euler(self.c_nb)


@dataclass
class Strapdown:
    """The SINS: integrates increments from an initial :class:`NavState`, keeping its history.

    The previous increments (for coning and sculling) and the previous state (for midpoint
    extrapolation) are carried between calls, so integrating in blocks equals integrating at
    once.
    """

    state: NavState
    _prev: NDArray = field(init=False, repr=False)
    _primed: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        self._pos = np.array([self.state.lat, self.state.lon, self.state.h])
        self._vel = self.state.v_n.astype(float).copy()
        self._c = self.state.c_nb.astype(float).copy()
        self._prev = np.zeros((4, 3))

    def run(self, dtheta: NDArray, dvel: NDArray, dt: NDArray) -> Trace:
        """Integrate increments ``(K, 3)`` over steps ``dt`` ``(K,)``; return the states after each.

        Parameters
        ----------
        dtheta : (K, 3) rad; dvel : (K, 3) m/s, body axes; dt : (K,) s
        """
        dtheta = np.ascontiguousarray(dtheta, dtype=float)
        dvel = np.ascontiguousarray(dvel, dtype=float)
        dt = np.ascontiguousarray(np.broadcast_to(dt, dtheta.shape[:1]), dtype=float)
        if not self._primed and len(dt):
            self.prime(dtheta[0], dvel[0])
        k = dtheta.shape[0]
        out = Trace(np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3, 3)))
        _integrate(
            self._pos, self._vel, self._c, self._prev, dtheta, dvel, dt, out.pos, out.v_n, out.c_nb
        )
        self._sync()
        return out

    def prime(self, dtheta: NDArray, dvel: NDArray) -> None:
        """Start the history before the first step: steady motion with these increments (3,)."""
        self._prev[0], self._prev[1] = dtheta, dvel
        self._prev[2], self._prev[3] = self._vel, self._pos
        self._primed = True

    def buffers(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """The state arrays a compiled loop advances in place: position (3,) [lat, lon, h],
        velocity (3,), C_nb (3, 3) and the history (4, 3) of :func:`_integrate`."""
        return self._pos, self._vel, self._c, self._prev

    def _sync(self) -> None:
        self.state = NavState(
            self._pos[0], self._pos[1], self._pos[2], self._vel.copy(), self._c.copy()
        )

    def correct(self, d_lat: float, d_lon: float, d_h: float, d_v: NDArray, c_nb: NDArray) -> None:
        """Remove estimated errors: position (rad, rad, m) and velocity (m/s) errors are
        subtracted and the attitude is replaced by ``c_nb``. The history is shifted by the same
        amounts, so the midpoint extrapolation stays smooth across the correction."""
        d_pos = np.array([d_lat, d_lon, d_h])
        self._pos -= d_pos
        self._prev[3] -= d_pos
        self._vel -= d_v
        self._prev[2] -= d_v
        self._c[:, :] = c_nb
        self._sync()
