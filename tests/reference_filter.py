"""The numpy oracle of the compiled filter: the textbook forms of every model piece and the
filter loop step by step, for tests only.

The product code has one compiled source per model piece (F in :mod:`fusion.error_model`, H and
R in :mod:`fusion.measurements`, Phi and the Kalman steps in :mod:`fusion.kalman`, the loop in
:mod:`fusion.filter_kernel`). This module writes each of them again in plain numpy matrix form,
as the derivation states them, so that the compiled code has something independent to be
compared with (``tests/test_filter_kernel.py``, ``tests/test_error_model.py``,
``tests/test_measurements.py``). It is slow (a Python loop over the 1 Hz epochs) and never used
by the product.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.error_model import L, Linearisation, keep_index
from fusion.filter import FilterConfig, Setup, assemble, setup
from fusion.filter_kernel import Records
from fusion.profile import Profile, error_matrix
from fusion.result import RunResult
from fusion.rotation import (
    body_rate_to_euler_rate,
    body_rate_to_euler_rate_derivatives,
    euler2mat,
    euler2mat_derivatives,
    mat2euler,
    skew,
    wrap_pi,
)
from fusion.states import BLOCKS, INSTRUMENT_33, LAYOUT_33, Layout
from fusion.strapdown import NavState, Strapdown
from fusion.streams import Streams

_POS, _VEL, _ATT = L.index["position"], L.index["velocity"], L.index["attitude"]
_LON, _LAT, _H = L.pos("position", "lon"), L.pos("position", "lat"), L.pos("position", "h")


# --- F -----------------------------------------------------------------------------------------


def sensor_error_jacobian_reference(u: NDArray) -> NDArray:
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


def system_matrix_reference(
    lin: Linearisation, layout: Layout = LAYOUT_33
) -> tuple[NDArray, NDArray]:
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
    jw = sensor_error_jacobian_reference(lin.w_ib_b)
    ja = sensor_error_jacobian_reference(lin.f_b)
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


def discretise_reference(f: NDArray, g: NDArray, qc: NDArray, dt: float) -> tuple[NDArray, NDArray]:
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


# --- H -------------------------------------------------------------------------------------------


def measurement_reference(ins: NavState, w_ib: NDArray, lever: NDArray, layout: Layout):
    """Predicted antenna position (lat, lon, h), velocity, and H (6, n) for z = INS - GNSS.

    ``w_ib`` is the step's mean corrected body rate (rad/s); it matters only with a lever arm.
    """
    m, n = earth.principal_radii(ins.lat)
    rm, rn_c = m + ins.h, (n + ins.h) * np.cos(ins.lat)
    h = np.zeros((6, layout.size))
    h[0, layout.pos("position", "lat")] = rm
    h[1, layout.pos("position", "h")] = 1.0
    h[2, layout.pos("position", "lon")] = rn_c
    h[3:6, layout.index["velocity"]] = np.eye(3)
    if not np.any(lever):
        return (ins.lat, ins.lon, ins.h), ins.v_n, h, rm, rn_c
    w_in = earth.earth_rate_n(ins.lat) + earth.transport_rate_n(ins.lat, ins.h, ins.v_n)
    w_nb = w_ib - ins.c_nb.T @ w_in
    arm_rate = np.cross(w_nb, lever)
    d_n = ins.c_nb @ lever
    pos = (ins.lat + d_n[0] / rm, ins.lon + d_n[2] / rn_c, ins.h + d_n[1])
    dc = euler2mat_derivatives(mat2euler(ins.c_nb))
    att = layout.index["attitude"]
    h[0:3, att] = np.einsum("kij,j->ik", dc, lever)
    h[3:6, att] = np.einsum("kij,j->ik", dc, arm_rate)
    return pos, ins.v_n + ins.c_nb @ arm_rate, h, rm, rn_c


# --- the Kalman steps ------------------------------------------------------------------------


def predict_reference(x: NDArray, p: NDArray, phi: NDArray, q: NDArray) -> tuple[NDArray, NDArray]:
    """Propagate the state ``x`` (n,) and covariance ``p`` (n, n) with ``phi`` and ``q`` (n, n)."""
    p = phi @ p @ phi.T + q
    return phi @ x, 0.5 * (p + p.T)


def correct_reference(
    x: NDArray, p: NDArray, z: NDArray, h: NDArray, r: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Measurement update in Joseph form.

    Parameters
    ----------
    x : (n,) prior state; p : (n, n) prior covariance
    z : (m,) measurement; h : (m, n) measurement matrix; r : (m, m) measurement noise

    Returns
    -------
    x, p : posterior; innovation : (m,) ``z - h x``; s : (m, m) innovation covariance
    """
    nu = z - h @ x
    s = h @ p @ h.T + r
    k = np.linalg.solve(s, h @ p).T
    ikh = np.eye(len(x)) - k @ h
    p = ikh @ p @ ikh.T + k @ r @ k.T
    return x + k @ nu, 0.5 * (p + p.T), nu, s


def nis_reference(innovation: NDArray, s: NDArray) -> float:
    """Normalised innovation squared ``nu^T S^-1 nu``."""
    return float(innovation @ np.linalg.solve(s, innovation))


# --- the filter loop ---------------------------------------------------------------------------


def run_filter_reference(streams: Streams, profile: Profile, config: FilterConfig) -> RunResult:
    """:func:`fusion.filter.run_filter` with the loop below in place of the compiled one."""
    su = setup(streams, profile, config)
    rec = Records.empty(len(su.epochs), config.layout.size, config.keep_transition)
    _loop_reference(streams, profile, config, su, rec)
    return assemble(streams, config, su, rec)


def _loop_reference(streams, profile, config, su: Setup, rec: Records) -> None:
    """The reference loop: the filter step by step in numpy (see the module docstring)."""
    layout = config.layout
    imu, g, baro = streams.imu, streams.gnss, streams.baro
    sins = Strapdown(su.init.state)
    x, p = np.zeros(layout.size), su.p0
    n_st, n_nav = layout.size, layout.navigation.stop
    acc = {name: np.zeros(len(BLOCKS[name].components)) for name in INSTRUMENT_33 + ("baro_bias",)}
    for s_i, j in enumerate(su.epochs):
        sl = slice(su.k_start[s_i], su.k_end[s_i])
        dt_blk = imu.dt[sl]
        e_g = error_matrix(acc["gyro_scale"], acc["gyro_misalignment"])
        e_a = error_matrix(acc["accel_scale"], acc["accel_misalignment"])
        dth = (imu.dtheta[sl] - acc["gyro_bias"] * dt_blk[:, None]) @ np.linalg.inv(
            np.eye(3) + e_g
        ).T
        dvl = (imu.dvel[sl] - acc["accel_bias"] * dt_blk[:, None]) @ np.linalg.inv(
            np.eye(3) + e_a
        ).T
        sins.run(dth, dvl, dt_blk)
        ins = sins.state
        dt = float(su.dt[s_i])
        w_mean, f_mean = dth.sum(0) / dt, dvl.sum(0) / dt
        lin = Linearisation(ins.lat, ins.h, ins.v_n, mat2euler(ins.c_nb), w_mean, f_mean)
        f_mat, g_mat = system_matrix_reference(lin, layout)
        phi, q = discretise_reference(f_mat, g_mat, su.qc, dt)
        q[np.diag_indices(n_st)] += su.q_states * dt
        x, p = predict_reference(x, p, phi, q)
        rec.w[s_i], rec.f[s_i] = w_mean, f_mean
        rec.lin[s_i] = np.r_[ins.lat, ins.lon, ins.h, ins.v_n, lin.euler]
        if config.keep_transition:
            rec.phi[s_i], rec.prior[s_i] = phi, p
        if su.gnss_used[j]:
            pos_a, vel_a, h_mat, rm, rn_c = measurement_reference(
                ins, w_mean, profile.lever_arm_b, layout
            )
            z = np.empty(6)
            z[0] = (pos_a[0] - g.lat[j]) * rm
            z[1] = pos_a[2] - g.h[j]
            z[2] = wrap_pi(pos_a[1] - g.lon[j]) * rn_c
            z[3:6] = vel_a - g.v_n[j]
            r = np.diag(np.concatenate([g.sigma_pos[j], g.sigma_vel[j]]) ** 2) * su.r_factor
            x, p, nu, s_cov = correct_reference(x, p, z, h_mat, r)
            rec.innov[s_i], rec.innov_sigma[s_i] = nu, np.sqrt(np.diag(s_cov))
            rec.nis[s_i] = nis_reference(nu, s_cov)
        if config.baro:
            # baro = h + offset: z = h_INS - (baro - offset estimate) = dh - residual offset
            h_b = np.zeros((1, n_st))
            h_b[0, layout.pos("position", "h")] = 1.0
            h_b[0, layout.pos("baro_bias", "h")] = -1.0
            z_b = np.array([ins.h - (baro.h[j] - acc["baro_bias"][0])])
            x, p, _, _ = correct_reference(
                x, p, z_b, h_b, np.array([[baro.sigma[j] ** 2 * su.r_factor]])
            )
        rec.x[s_i] = x
        if config.open_loop:
            out = _corrected(ins, x, layout)
        else:
            out = _feedback(sins, x, layout)
            for name in layout.instrument_blocks:
                acc[name] += x[layout.index[name]]
            rec.x[s_i, n_nav:] = np.concatenate([acc[b] for b in layout.instrument_blocks])
            x = np.zeros(n_st)
        rec.est[s_i] = np.r_[out.lat, out.lon, out.h, out.v_n, mat2euler(out.c_nb)]
        rec.sigma[s_i] = np.sqrt(np.diag(p))
        rec.cov[s_i] = p


def _fix_attitude(c_nb: NDArray, d_euler: NDArray) -> NDArray:
    return euler2mat(mat2euler(c_nb) - d_euler)


def _corrected(ins: NavState, x: NDArray, layout: Layout) -> NavState:
    pos = layout.index["position"]
    d = x[pos]
    return NavState(
        ins.lat - d[1],
        ins.lon - d[0],
        ins.h - d[2],
        ins.v_n - x[layout.index["velocity"]],
        _fix_attitude(ins.c_nb, x[layout.index["attitude"]]),
    )


def _feedback(sins: Strapdown, x: NDArray, layout: Layout) -> NavState:
    d = x[layout.index["position"]]
    # replacing C_nb (rather than multiplying by a correction) keeps it orthonormal
    c_new = _fix_attitude(sins.state.c_nb, x[layout.index["attitude"]])
    sins.correct(d[1], d[0], d[2], x[layout.index["velocity"]], c_new)
    return sins.state
