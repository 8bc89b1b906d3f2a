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
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numba.core.caching import FunctionCache
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import euler2mat_into, mat3_mul_into, mat3_vec_into, skew_into
from fusion.states import LAYOUT_33, LAYOUT_ALL, Layout

# --- compiled with a cache that knows the model's sources ----------------------------------
# numba's cache=True keys a function's cached machine code by its own file and bytecode only:
# after an edit of a function it calls in another file (an H, F, a new aiding source in the
# registry), the caller's stale code would be loaded and the edit silently ignored. Every
# compiled model piece is therefore decorated with ``compiled``, whose cache key also holds a
# hash of all the files the filter's compiled code is made from: any edit there recompiles them.

#: the files whose compiled functions end up inside the filter kernel (with fusion/measurements)
MODEL_SOURCES = (
    "earth.py",
    "rotation.py",
    "strapdown.py",
    "error_model.py",
    "kalman.py",
    "filter_kernel.py",
)


def model_source_files() -> list[Path]:
    """:data:`MODEL_SOURCES` and every module of ``fusion/measurements``."""
    root = Path(__file__).parent
    return [root / name for name in MODEL_SOURCES] + sorted((root / "measurements").glob("*.py"))


@functools.cache
def model_sources_hash() -> str:
    """SHA-256 of the contents of :func:`model_source_files`."""
    digest = hashlib.sha256()
    for path in model_source_files():
        digest.update(path.read_bytes())
    return digest.hexdigest()


class _ModelCache(FunctionCache):
    """numba's per-function file cache with :func:`model_sources_hash` in the index key."""

    def _index_key(self, sig, codegen):
        return (*super()._index_key(sig, codegen), model_sources_hash())


def compiled(fn=None, **options):
    """``numba.njit(cache=True, **options)`` with the cache keyed by the model's sources."""

    def wrap(f):
        dispatcher = numba.njit(**options)(f)
        dispatcher._cache = _ModelCache(dispatcher.py_func)  # what cache=True installs
        return dispatcher

    return wrap(fn) if fn is not None else wrap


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
    order (xy, xz, yx, yz, zx, zy); shape (3, 12). (:func:`_sensor_error_jacobian_into`, the
    compiled form F is built from.)
    """
    j = np.zeros((3, 12))
    _sensor_error_jacobian_into(np.asarray(u, dtype=float), j)
    return j


@functools.cache
def keep_index(blocks: tuple[str, ...]) -> NDArray:
    """Indices of the states of ``blocks`` within the full layout ``L``."""
    return np.r_[tuple(np.arange(L.index[b].start, L.index[b].stop) for b in blocks)]


# --- F, compiled: the one source of the model ----------------------------------------------
# Written out in scalars for numba. tests/test_error_model.py checks it against finite
# differences of the navigation equations and against the numpy oracle in
# tests/reference_filter.py (the same Jacobian in matrix form).

_V0, _A0 = L.index["velocity"].start, L.index["attitude"].start
_GB, _AB = L.index["gyro_bias"].start, L.index["accel_bias"].start
_GS, _AS = L.index["gyro_scale"].start, L.index["accel_scale"].start
_GM, _AM = L.index["gyro_misalignment"].start, L.index["accel_misalignment"].start
_WGS_A, _WGS_E2, _W_IE = earth.A, earth.E2, earth.RATE
_N_ALL = L.size
#: per triad (gyro, accelerometer): the rows its errors drive (attitude, velocity) and its bias,
#: scale-factor and misalignment columns
_TRIADS = np.array([[_A0, _GB, _GS, _GM], [_V0, _AB, _AS, _AM]])
_gravity_derivative = compiled(earth.normal_gravity_derivative)


@compiled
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


@compiled
def _sensor_error_jacobian_into(u, j):
    """Eqs. (10)-(15) at output ``u`` (3,) into ``j`` (3, 12), zero on entry (columns as
    :func:`sensor_error_jacobian`)."""
    x, y, z = u[0], u[1], u[2]
    for k in range(3):
        j[k, k] = 1.0
        j[k, 3 + k] = -u[k]
    j[0, 6], j[0, 7] = -z, y  # m_XY, m_XZ
    j[1, 8], j[1, 9] = z, -x  # m_YX, m_YZ
    j[2, 10], j[2, 11] = -y, x  # m_ZX, m_ZY


@compiled
def _sensor_block(f, triad, mat, u):
    """F columns of one triad's errors: ``mat @ d(sensor error)/d(errors)`` at output ``u``;
    ``triad`` (4,) int: the first row it drives and its bias, scale and misalignment columns
    (one of :data:`_TRIADS`: an array, so that both triads share one compiled specialisation).

    Only the non-zero terms of the product are summed (each column of the Jacobian has one
    non-zero row), so each entry is a single product, as the sparse Jacobian gives it.
    """
    rows, col_bias, col_scale, col_mis = triad[0], triad[1], triad[2], triad[3]
    j = np.zeros((3, 12))
    _sensor_error_jacobian_into(u, j)
    for c in range(12):
        col = col_bias + c if c < 3 else (col_scale + c - 3 if c < 6 else col_mis + c - 6)
        for k in range(3):
            if j[k, c] != 0.0:
                for i in range(3):
                    f[rows + i, col] = mat[i, k] * j[k, c]


@compiled
def _system_matrix_kernel(lat, h, v, euler, w_ib, f_b, f, g):
    """Fill F (N, N) and G (N, 6) over the full layout ``L`` (zeros outside the model).

    The 3 x 3 products are element loops into one scratch buffer: a BLAS call per 3 x 3
    product, and a temporary per vector, made F cost 4.8 us an epoch, most of it overhead."""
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
    mats = np.zeros((14, 3, 3))
    cnb, emat, dw_en_v, vx, ax, fvv, ect, fav = (
        mats[0],
        mats[1],
        mats[2],
        mats[3],
        mats[4],
        mats[5],
        mats[6],
        mats[7],
    )
    dcm, dem = mats[8:11], mats[11:14]
    vecs = np.zeros((12, 3))
    w_ie, dw_ie, w_en, dw_en_lat, dw_en_h, w_in, w_nb, tmp = (
        vecs[0],
        vecs[1],
        vecs[2],
        vecs[3],
        vecs[4],
        vecs[5],
        vecs[6],
        vecs[7],
    )
    fvlat, fvh, falat, fah = vecs[8], vecs[9], vecs[10], vecs[11]
    w_ie[0], w_ie[1] = _W_IE * c, _W_IE * s
    dw_ie[0], dw_ie[1] = -_W_IE * s, _W_IE * c
    w_en[0], w_en[1], w_en[2] = v[2] / rn, v[2] * t / rn, -v[0] / rm
    dw_en_lat[0] = -v[2] * dn / rn**2
    dw_en_lat[1] = v[2] * (1.0 / (c * c * rn) - t * dn / rn**2)
    dw_en_lat[2] = v[0] * dm / rm**2
    dw_en_h[0], dw_en_h[1], dw_en_h[2] = -v[2] / rn**2, -v[2] * t / rn**2, v[0] / rm**2
    dw_en_v[0, 2], dw_en_v[1, 2], dw_en_v[2, 0] = 1.0 / rn, t / rn, -1.0 / rm
    dg_lat, dg_h = _gravity_derivative(lat, h)
    _euler_blocks(euler[0], euler[1], euler[2], cnb, dcm, emat, dem)
    for i in range(3):
        w_in[i] = w_ie[i] + w_en[i]
    for i in range(3):
        w_nb[i] = w_ib[i] - (cnb[0, i] * w_in[0] + cnb[1, i] * w_in[1] + cnb[2, i] * w_in[2])
    # position rows
    f[_LON, _LAT] = v[2] * (rn * s - dn * c) / (rn * c) ** 2
    f[_LON, _H] = -v[2] / (rn * rn * c)
    f[_LON, _V0 + 2] = 1.0 / (rn * c)
    f[_LAT, _LAT] = -v[0] * dm / rm**2
    f[_LAT, _H] = -v[0] / rm**2
    f[_LAT, _V0] = 1.0 / rm
    f[_H, _V0 + 1] = 1.0
    # velocity rows: -[a x] + [v x] dw_en/dv, [v x] (2 dw_ie + dw_en)/dlat, [v x] dw_en/dh
    skew_into(v[0], v[1], v[2], vx)
    skew_into(2.0 * w_ie[0] + w_en[0], 2.0 * w_ie[1] + w_en[1], 2.0 * w_ie[2] + w_en[2], ax)
    mat3_mul_into(vx, dw_en_v, fvv)
    for i in range(3):
        tmp[i] = 2.0 * dw_ie[i] + dw_en_lat[i]
    mat3_vec_into(vx, tmp, fvlat)
    mat3_vec_into(vx, dw_en_h, fvh)
    fvlat[1] -= dg_lat
    fvh[1] -= dg_h
    # attitude rows w.r.t. velocity, lat, h: -E C^T times the same rate derivatives
    for i in range(3):
        for j in range(3):
            ect[i, j] = -(emat[i, 0] * cnb[j, 0] + emat[i, 1] * cnb[j, 1] + emat[i, 2] * cnb[j, 2])
    mat3_mul_into(ect, dw_en_v, fav)
    for i in range(3):
        tmp[i] = dw_ie[i] + dw_en_lat[i]
    mat3_vec_into(ect, tmp, falat)
    mat3_vec_into(ect, dw_en_h, fah)
    for i in range(3):
        for j in range(3):
            f[_V0 + i, _V0 + j] = fvv[i, j] - ax[i, j]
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
        for j in range(3):
            tmp[j] = dcm[k, 0, j] * w_in[0] + dcm[k, 1, j] * w_in[1] + dcm[k, 2, j] * w_in[2]
        for i in range(3):
            f[_A0 + i, _A0 + k] = (
                dem[k, i, 0] * w_nb[0] + dem[k, i, 1] * w_nb[1] + dem[k, i, 2] * w_nb[2]
            ) - (emat[i, 0] * tmp[0] + emat[i, 1] * tmp[1] + emat[i, 2] * tmp[2])
    _sensor_block(f, _TRIADS[0], emat, w_ib)
    _sensor_block(f, _TRIADS[1], cnb, f_b)
    for i in range(3):
        for j in range(3):
            g[_A0 + i, j] = emat[i, j]
            g[_V0 + i, 3 + j] = cnb[i, j]


def system_matrix(lin: Linearisation, layout: Layout = LAYOUT_33) -> tuple[NDArray, NDArray]:
    """Continuous-time F (n, n) and noise input G (n, 6) at ``lin``.

    G maps white gyro noise (3, rad/s) and accelerometer noise (3, m/s^2), measured minus true,
    into the state derivatives.
    """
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


@compiled(nogil=True)
def _system_matrices_kernel(lat, h, v, euler, w_ib, f_b, keep, out):
    f_full, g_full = np.empty((_N_ALL, _N_ALL)), np.empty((_N_ALL, 6))
    n = len(keep)
    for s in range(lat.shape[0]):
        _system_matrix_kernel(lat[s], h[s], v[s], euler[s], w_ib[s], f_b[s], f_full, g_full)
        for i in range(n):
            for j in range(n):
                out[s, i, j] = f_full[keep[i], keep[j]]


def system_matrices(
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    euler: NDArray,
    w_ib_b: NDArray,
    f_b: NDArray,
    layout: Layout,
) -> NDArray:
    """F of :func:`system_matrix` at S linearisation points at once, (S, n, n).

    Parameters
    ----------
    lat : (S,) rad; h : (S,) m; v_n : (S, 3) m/s on (N, H, E); euler : (S, 3) rad
    w_ib_b : (S, 3) rad/s and f_b : (S, 3) m/s^2, body axes
    layout : the state layout to restrict to
    """
    lat = np.ascontiguousarray(lat, dtype=float)
    keep = keep_index(layout.blocks).astype(np.int64)
    out = np.empty((lat.shape[0], len(keep), len(keep)))
    args = (h, v_n, euler, w_ib_b, f_b)
    _system_matrices_kernel(lat, *(np.ascontiguousarray(a, dtype=float) for a in args), keep, out)
    return out


# --- the transition matrix and the process noise, compiled ---------------------------------


@compiled
def transition(fdt, n_rows):
    """``Phi = I + F dt + (F dt)^2 / 2`` (n, n) from ``fdt`` = F dt whose rows from ``n_rows``
    on are zero (the instrument errors are constants, eq. 19): only the first ``n_rows`` rows
    need products, ``Phi = [[A, B], [0, I]]``."""
    n = fdt.shape[0]
    nav = np.ascontiguousarray(fdt[:n_rows])
    sq = np.ascontiguousarray(nav[:, :n_rows]) @ nav
    phi = np.zeros((n, n))
    for i in range(n):
        phi[i, i] = 1.0
    for i in range(n_rows):  # element loops: numba compiles no shape checks for them
        for j in range(n):
            phi[i, j] += nav[i, j] + 0.5 * sq[i, j]
    return phi


@compiled
def process_noise(a, gq, dt):
    """Trapezoidal ``Qd = (A Gq A^T + Gq) dt / 2`` over a step of ``dt`` s, with ``Gq`` =
    G Qc G^T and A the transition over the rows G drives (p, p)."""
    return 0.5 * (a @ gq @ a.T + gq) * dt


@compiled(nogil=True)
def _transitions_kernel(f, dt, n_rows, out):
    for s in range(f.shape[0]):
        phi = transition(f[s] * dt[s], n_rows)
        for i in range(phi.shape[0]):
            for j in range(phi.shape[1]):
                out[s, i, j] = phi[i, j]


def transition_matrices(f: NDArray, dt: NDArray, layout: Layout) -> NDArray:
    """The filter's ``Phi`` (:func:`transition`) for every step, (S, n, n).

    Parameters
    ----------
    f : (S, n, n) from :func:`system_matrices`; dt : (S,) s; layout : to find the navigation rows
    """
    f = np.ascontiguousarray(f, dtype=float)
    out = np.empty(f.shape)
    _transitions_kernel(f, np.ascontiguousarray(dt, dtype=float), layout.navigation.stop, out)
    return out


def discretise(f: NDArray, g: NDArray, qc: NDArray, dt: float) -> tuple[NDArray, NDArray]:
    """Transition matrix to second order, ``Phi = I + F dt + (F dt)^2 / 2``, and the process
    noise ``Qd = (Phi G Qc G^T Phi^T + G Qc G^T) dt / 2`` (trapezoidal), for any F.

    Parameters
    ----------
    f : (n, n); g : (n, p); qc : (p, p) noise spectral density; dt : s
    """
    f = np.ascontiguousarray(f, dtype=float)
    phi = transition(f * dt, f.shape[0])
    gq = np.ascontiguousarray(g @ qc @ g.T)
    q = process_noise(phi, gq, float(dt))
    return phi, 0.5 * (q + q.T)
