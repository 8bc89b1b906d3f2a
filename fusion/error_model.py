"""The 33-state INS error model (method eqs. (1)-(15), (19)), derived on the WGS-84 equations.

States (see :mod:`fusion.states`): position errors (d lambda, d phi, dh), velocity errors
(dv_N, dv_H, dv_E), Euler-angle errors (d psi, d theta, d gamma), then the instrument errors,
all constant (eq. 19). Errors are "INS minus true"; sensor errors "measured minus true".

Instead of transcribing eqs. (1)-(9) (spherical Earth), the matrix F is the exact Jacobian of
the navigation equations the SINS integrates,

    lambda' = v_E / ((N+h) cos phi),  phi' = v_N / (M+h),  h' = v_H
    v_n'    = C_nb(alpha) f_b - (2 W_ie + w_en) x v_n + g_n
    alpha'  = E(alpha) (w_ib_b - C_nb(alpha)^T (W_ie + w_en))

with respect to position, velocity and Euler angles, and of the sensor errors (10)-(15) with
respect to the instrument errors. ``tests/test_error_model.py`` checks every entry against
finite differences; ``tests/test_error_propagation.py`` checks the whole model against
perturbed-minus-nominal strapdown runs on the nine test motions of section 5 (600 s each; worst
deviation 1.5 % of the error's peak, from the SINS's own nonlinearity in large rotations).

Where the published equations differ from this derivation, the derivation is kept:

* eq. (1): the coefficient of d phi in d lambda' is ``+v_E sin(phi) / (R cos^2 phi)``
  (d/d phi of 1/cos phi is +sin/cos^2); the published minus sign is wrong.
* eq. (5): differentiating ``-(2 W + w) x v`` gives ``dv_H' = da_H + dg_H + dv_E (W_N + w_N)
  + v_E (dW_N + dw_N) - dv_N (W_E + w_E) - v_N (dW_E + dw_E)``: all four rotation terms have
  the opposite sign of the published ones (as printed, the nominal term would be -v_E^2/R, the
  wrong sign of the Eotvos effect); the published form fails the strapdown comparison by
  200-360 %.
* eqs. (4)-(9) read right only with omega_N,H,E the *total* rate of the geographic frame
  (Earth rate plus transport rate) in (7)-(9), and (Omega + omega) meaning (2 Omega + omega_en)
  in (4)-(6).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import (
    body_rate_to_euler_rate,
    body_rate_to_euler_rate_derivatives,
    euler2mat,
    euler2mat_derivatives,
    euler2mat_into,
    skew,
)
from fusion.states import LAYOUT_33, LAYOUT_ALL, Layout

L = LAYOUT_ALL
_POS, _VEL, _ATT = L.index["position"], L.index["velocity"], L.index["attitude"]
_LON, _LAT, _H = L.pos("position", "lon"), L.pos("position", "lat"), L.pos("position", "h")


@dataclass(frozen=True)
class Linearisation:
    """Where the model is linearised: the INS solution and the corrected sensor outputs.

    lat (rad), h (m), v_n (3,) m/s on (N, H, E), euler (3,) rad, w_ib_b (3,) rad/s and
    f_b (3,) m/s^2 on body axes.
    """

    lat: float
    h: float
    v_n: NDArray
    euler: NDArray
    w_ib_b: NDArray
    f_b: NDArray


def sensor_error_jacobian(u: NDArray) -> NDArray:
    """d(sensor error)/d(bias, scale, misalignment) for one triad at true output ``u`` (3,).

    Eqs. (10)-(15): columns are the 3 biases, 3 scale factors and the six misalignments in the
    order (xy, xz, yx, yz, zx, zy); shape (3, 12).
    """
    x, y, z = u
    j = np.zeros((3, 12))
    j[:, 0:3] = np.eye(3)
    j[:, 3:6] = -np.diag(u)
    j[0, 6], j[0, 7] = -z, y  # m_XY, m_XZ
    j[1, 8], j[1, 9] = z, -x  # m_YX, m_YZ
    j[2, 10], j[2, 11] = -y, x  # m_ZX, m_ZY
    return j


def _rate_derivatives(lat: float, h: float, v: NDArray):
    """Earth and transport rates and their derivatives w.r.t. lat, h and v (N, H, E)."""
    m, n = earth.principal_radii(lat)
    dm, dn = earth.principal_radii_derivative(lat)
    s, c, t = np.sin(lat), np.cos(lat), np.tan(lat)
    rm, rn = m + h, n + h
    w_ie = earth.RATE * np.array([c, s, 0.0])
    dw_ie_dlat = earth.RATE * np.array([-s, c, 0.0])
    w_en = np.array([v[2] / rn, v[2] * t / rn, -v[0] / rm])
    dw_en_dlat = np.array(
        [-v[2] * dn / rn**2, v[2] * (1.0 / (c * c * rn) - t * dn / rn**2), v[0] * dm / rm**2]
    )
    dw_en_dh = np.array([-v[2] / rn**2, -v[2] * t / rn**2, v[0] / rm**2])
    dw_en_dv = np.array([[0.0, 0.0, 1.0 / rn], [0.0, 0.0, t / rn], [-1.0 / rm, 0.0, 0.0]])
    return w_ie, dw_ie_dlat, w_en, dw_en_dlat, dw_en_dh, dw_en_dv


def system_matrix(lin: Linearisation, layout: Layout = LAYOUT_33) -> tuple[NDArray, NDArray]:
    """Continuous-time F (n, n) and noise input G (n, 6) at ``lin``.

    G maps white gyro noise (3, rad/s) and accelerometer noise (3, m/s^2), measured minus true,
    into the state derivatives.
    """
    lat, h, v = lin.lat, lin.h, np.asarray(lin.v_n, dtype=float)
    m, n = earth.principal_radii(lat)
    dm, dn = earth.principal_radii_derivative(lat)
    rm, rn = m + h, n + h
    c, s = np.cos(lat), np.sin(lat)
    w_ie, dw_ie_dlat, w_en, dw_en_dlat, dw_en_dh, dw_en_dv = _rate_derivatives(lat, h, v)
    dg_dlat, dg_dh = earth.normal_gravity_derivative(lat, h)
    c_nb = euler2mat(lin.euler)
    dc = euler2mat_derivatives(lin.euler)
    e_mat = body_rate_to_euler_rate(lin.euler)
    de = body_rate_to_euler_rate_derivatives(lin.euler)
    w_in = w_ie + w_en
    w_nb = lin.w_ib_b - c_nb.T @ w_in

    f = np.zeros((L.size, L.size))
    # position rows
    f[_LON, _LAT] = v[2] * (rn * s - dn * c) / (rn * c) ** 2
    f[_LON, _H] = -v[2] / (rn**2 * c)
    f[_LON, L.pos("velocity", "east")] = 1.0 / (rn * c)
    f[_LAT, _LAT] = -v[0] * dm / rm**2
    f[_LAT, _H] = -v[0] / rm**2
    f[_LAT, L.pos("velocity", "north")] = 1.0 / rm
    f[_H, L.pos("velocity", "up")] = 1.0
    # velocity rows: d/dv of -(2 W_ie + w_en) x v = -[(2 W_ie + w_en) x] + [v x] dw_en/dv
    vx = skew(v)
    f[_VEL, _VEL] = -skew(2.0 * w_ie + w_en) + vx @ dw_en_dv
    f[_VEL, _LAT] = vx @ (2.0 * dw_ie_dlat + dw_en_dlat) + np.array([0.0, -dg_dlat, 0.0])
    f[_VEL, _H] = vx @ dw_en_dh + np.array([0.0, -dg_dh, 0.0])
    f[_VEL, _ATT] = np.einsum("kij,j->ik", dc, lin.f_b)
    # attitude rows
    dct_w_in = np.einsum("kaj,a->kj", dc, w_in)  # row k: (dC/d alpha_k)^T w_in
    f[_ATT, _ATT] = np.einsum("kij,j->ik", de, w_nb) - e_mat @ dct_w_in.T
    ect = e_mat @ c_nb.T
    f[_ATT, _VEL] = -ect @ dw_en_dv
    f[_ATT, _LAT] = -ect @ (dw_ie_dlat + dw_en_dlat)
    f[_ATT, _H] = -ect @ dw_en_dh
    # instrument errors enter through the sensor errors (10)-(15)
    jw = sensor_error_jacobian(lin.w_ib_b)
    ja = sensor_error_jacobian(lin.f_b)
    gyro = {"gyro_bias": jw[:, 0:3], "gyro_scale": jw[:, 3:6], "gyro_misalignment": jw[:, 6:12]}
    accel = {"accel_bias": ja[:, 0:3], "accel_scale": ja[:, 3:6], "accel_misalignment": ja[:, 6:12]}
    for name, jac in gyro.items():
        f[_ATT, L.index[name]] = e_mat @ jac
    for name, jac in accel.items():
        f[_VEL, L.index[name]] = c_nb @ jac
    g = np.zeros((L.size, 6))
    g[_ATT, 0:3] = e_mat
    g[_VEL, 3:6] = c_nb
    keep = keep_index(layout.blocks)
    return f[np.ix_(keep, keep)], g[keep]


@functools.cache
def keep_index(blocks: tuple[str, ...]) -> NDArray:
    """Indices of the states of ``blocks`` within the full layout ``L``."""
    return np.r_[tuple(np.arange(L.index[b].start, L.index[b].stop) for b in blocks)]


def discretise(f: NDArray, g: NDArray, qc: NDArray, dt: float) -> tuple[NDArray, NDArray]:
    """Transition matrix to second order, ``Phi = I + F dt + (F dt)^2 / 2``, and the process
    noise ``Qd = (Phi G Qc G^T Phi^T + G Qc G^T) dt / 2`` (trapezoidal).

    Parameters
    ----------
    f : (n, n); g : (n, p); qc : (p, p) noise spectral density; dt : s
    """
    fdt = f * dt
    phi = np.eye(f.shape[0]) + fdt + 0.5 * fdt @ fdt
    gq = g @ qc @ g.T
    q = 0.5 * (phi @ gq @ phi.T + gq) * dt
    return phi, 0.5 * (q + q.T)


# --- compiled F for the filter loop --------------------------------------------------------
# The same Jacobian as system_matrix, written out in scalars for numba; system_matrix (checked
# against finite differences) is its reference in tests/test_error_model.py.

_V0, _A0 = L.index["velocity"].start, L.index["attitude"].start
_GB, _AB = L.index["gyro_bias"].start, L.index["accel_bias"].start
_GS, _AS = L.index["gyro_scale"].start, L.index["accel_scale"].start
_GM, _AM = L.index["gyro_misalignment"].start, L.index["accel_misalignment"].start
_WGS_A, _WGS_E2, _W_IE = earth.A, earth.E2, earth.RATE
_gravity_derivative = numba.njit(cache=True)(earth.normal_gravity_derivative)


@numba.njit(cache=True)
def _euler_blocks(psi, th, ga, c, dc, e, de):
    """C_nb, dC/d(alpha_k), E and dE/d(alpha_k) (see fusion.rotation) into preallocated arrays."""
    euler2mat_into(psi, th, ga, c)
    sp, cp = np.sin(psi), np.cos(psi)
    st, ct = np.sin(th), np.cos(th)
    sg, cg = np.sin(ga), np.cos(ga)
    # d/dpsi = -[e_H x] C; d/dtheta = [a x] C with a = (-sin psi, 0, cos psi); d/dgamma = C [e_X x]
    for j in range(3):
        dc[0, 0, j], dc[0, 1, j], dc[0, 2, j] = -c[2, j], 0.0, c[0, j]
        ax, az = -sp, cp
        dc[1, 0, j] = -az * c[1, j]
        dc[1, 1, j] = az * c[0, j] - ax * c[2, j]
        dc[1, 2, j] = ax * c[1, j]
    for i in range(3):
        dc[2, i, 0], dc[2, i, 1], dc[2, i, 2] = 0.0, c[i, 2], -c[i, 1]
    e[:, :] = 0.0
    e[0, 1], e[0, 2] = -cg / ct, sg / ct
    e[1, 1], e[1, 2] = sg, cg
    e[2, 0] = 1.0
    e[2, 1], e[2, 2] = -st * cg / ct, st * sg / ct
    de[:, :, :] = 0.0
    de[1, 0, 1], de[1, 0, 2] = -cg * st / ct**2, sg * st / ct**2
    de[1, 2, 1], de[1, 2, 2] = -cg / ct**2, sg / ct**2
    de[2, 0, 1], de[2, 0, 2] = sg / ct, cg / ct
    de[2, 1, 1], de[2, 1, 2] = cg, -sg
    de[2, 2, 1], de[2, 2, 2] = st * sg / ct, st * cg / ct


@numba.njit(cache=True)
def _sensor_block(f, rows, col_bias, col_scale, col_mis, mat, u):
    """F columns of one triad's errors: ``mat @ d(sensor error)/d(errors)`` at output ``u``."""
    for i in range(3):
        for k in range(3):
            f[rows + i, col_bias + k] = mat[i, k]
            f[rows + i, col_scale + k] = -mat[i, k] * u[k]
        x, y, z = u[0], u[1], u[2]
        # columns xy, xz (row X), yx, yz (row Y), zx, zy (row Z) of eqs. (10)-(15)
        f[rows + i, col_mis + 0] = -mat[i, 0] * z
        f[rows + i, col_mis + 1] = mat[i, 0] * y
        f[rows + i, col_mis + 2] = mat[i, 1] * z
        f[rows + i, col_mis + 3] = -mat[i, 1] * x
        f[rows + i, col_mis + 4] = -mat[i, 2] * y
        f[rows + i, col_mis + 5] = mat[i, 2] * x


@numba.njit(cache=True)
def _system_matrix_kernel(lat, h, v, euler, w_ib, f_b, f, g):
    """Fill F (N, N) and G (N, 6) over the full layout ``L`` (zeros outside the model)."""
    f[:, :] = 0.0
    g[:, :] = 0.0
    s, c = np.sin(lat), np.cos(lat)
    t = s / c
    w = 1.0 - _WGS_E2 * s * s
    n = _WGS_A / np.sqrt(w)
    m = n * (1.0 - _WGS_E2) / w
    dn = _WGS_A * _WGS_E2 * s * c / w**1.5
    dm = 3.0 * _WGS_A * (1.0 - _WGS_E2) * _WGS_E2 * s * c / w**2.5
    rm, rn = m + h, n + h
    w_ie = np.array([_W_IE * c, _W_IE * s, 0.0])
    dw_ie = np.array([-_W_IE * s, _W_IE * c, 0.0])
    w_en = np.array([v[2] / rn, v[2] * t / rn, -v[0] / rm])
    dw_en_lat = np.array(
        [-v[2] * dn / rn**2, v[2] * (1.0 / (c * c * rn) - t * dn / rn**2), v[0] * dm / rm**2]
    )
    dw_en_h = np.array([-v[2] / rn**2, -v[2] * t / rn**2, v[0] / rm**2])
    dw_en_v = np.zeros((3, 3))
    dw_en_v[0, 2], dw_en_v[1, 2], dw_en_v[2, 0] = 1.0 / rn, t / rn, -1.0 / rm
    dg_lat, dg_h = _gravity_derivative(lat, h)
    cnb, dcm, emat, dem = (
        np.empty((3, 3)),
        np.empty((3, 3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3, 3)),
    )
    _euler_blocks(euler[0], euler[1], euler[2], cnb, dcm, emat, dem)
    w_in = w_ie + w_en
    w_nb = w_ib - cnb.T @ w_in
    # position rows
    f[_LON, _LAT] = v[2] * (rn * s - dn * c) / (rn * c) ** 2
    f[_LON, _H] = -v[2] / (rn * rn * c)
    f[_LON, _V0 + 2] = 1.0 / (rn * c)
    f[_LAT, _LAT] = -v[0] * dm / rm**2
    f[_LAT, _H] = -v[0] / rm**2
    f[_LAT, _V0] = 1.0 / rm
    f[_H, _V0 + 1] = 1.0
    # velocity rows
    a = 2.0 * w_ie + w_en
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    fvv = -ax + vx @ dw_en_v
    fvlat = vx @ (2.0 * dw_ie + dw_en_lat)
    fvh = vx @ dw_en_h
    fvlat[1] -= dg_lat
    fvh[1] -= dg_h
    ect = emat @ cnb.T
    fav = -ect @ dw_en_v
    falat = -ect @ (dw_ie + dw_en_lat)
    fah = -ect @ dw_en_h
    for i in range(3):
        for j in range(3):
            f[_V0 + i, _V0 + j] = fvv[i, j]
            f[_A0 + i, _V0 + j] = fav[i, j]
        f[_V0 + i, _LAT] = fvlat[i]
        f[_V0 + i, _H] = fvh[i]
        f[_A0 + i, _LAT] = falat[i]
        f[_A0 + i, _H] = fah[i]
        for k in range(3):
            f[_V0 + i, _A0 + k] = (
                dcm[k, i, 0] * f_b[0] + dcm[k, i, 1] * f_b[1] + dcm[k, i, 2] * f_b[2]
            )
    # attitude rows w.r.t. attitude: dE/d alpha_k w_nb - E (dC/d alpha_k)^T w_in
    for k in range(3):
        dct = np.zeros(3)
        for j in range(3):
            dct[j] = dcm[k, 0, j] * w_in[0] + dcm[k, 1, j] * w_in[1] + dcm[k, 2, j] * w_in[2]
        for i in range(3):
            f[_A0 + i, _A0 + k] = (
                dem[k, i, 0] * w_nb[0] + dem[k, i, 1] * w_nb[1] + dem[k, i, 2] * w_nb[2]
            ) - (emat[i, 0] * dct[0] + emat[i, 1] * dct[1] + emat[i, 2] * dct[2])
    _sensor_block(f, _A0, _GB, _GS, _GM, emat, w_ib)
    _sensor_block(f, _V0, _AB, _AS, _AM, cnb, f_b)
    for i in range(3):
        for j in range(3):
            g[_A0 + i, j] = emat[i, j]
            g[_V0 + i, 3 + j] = cnb[i, j]


def system_matrix_fast(lin: Linearisation, layout: Layout = LAYOUT_33) -> tuple[NDArray, NDArray]:
    """:func:`system_matrix` through the compiled kernel (same values, ~50x faster)."""
    f, g = np.empty((L.size, L.size)), np.empty((L.size, 6))
    _system_matrix_kernel(
        float(lin.lat),
        float(lin.h),
        np.asarray(lin.v_n, float),
        np.asarray(lin.euler, float),
        np.asarray(lin.w_ib_b, float),
        np.asarray(lin.f_b, float),
        f,
        g,
    )
    keep = keep_index(layout.blocks)
    return f[np.ix_(keep, keep)], g[keep]
