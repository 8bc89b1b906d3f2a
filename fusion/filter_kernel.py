"""The filter loop of :func:`fusion.filter.run_filter`, compiled: every filter step in one call.

Same steps, same order, same formulas as the numpy loop in :mod:`fusion.filter` (IMU
correction, strapdown, F and the second-order transition, prediction, the antenna-position and
velocity update in Joseph form, the baro update, feedback), written for numba so that a 3 h
flight runs in a fraction of a second instead of seconds of per-step Python. The numpy loop is
its reference: ``tests/test_filter_kernel.py`` runs both on the same streams for every filter
variant and compares every recorded series.

All filter state lives in arrays the caller owns (:class:`KernelState`), so the loop can be run
in chunks of epochs, with a progress bar advanced between chunks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from fusion.error_model import L, _euler_blocks, _system_matrix_kernel, keep_index
from fusion.rotation import euler2mat_into, mat2euler_into, wrap_pi_one
from fusion.states import Layout
from fusion.strapdown import Strapdown, _integrate, _radii, _w_in

_GB, _AB = L.index["gyro_bias"].start, L.index["accel_bias"].start
_GS, _AS = L.index["gyro_scale"].start, L.index["accel_scale"].start
_GM, _AM = L.index["gyro_misalignment"].start, L.index["accel_misalignment"].start
_BARO = L.pos("baro_bias", "h")


@dataclass
class KernelState:
    """The loop's carried state, by name (all arrays are updated in place).

    pos (3,) [lat, lon, h]; vel (3,); c_nb (3, 3); prev (4, 3): the strapdown's history (see
    :func:`fusion.strapdown._integrate`); x (n,) error state; p (n, n) covariance;
    acc (N,) accumulated instrument corrections over the full layout ``L``;
    keep (n,) int: the full-layout index of each filter state; where (6,) int: the filter
    state index of lon, lat, h, the first velocity and attitude state, and the baro offset (-1
    without baro)
    """

    pos: NDArray
    vel: NDArray
    c_nb: NDArray
    prev: NDArray
    x: NDArray
    p: NDArray
    acc: NDArray
    keep: NDArray
    where: NDArray

    @classmethod
    def start(cls, layout: Layout, sins: Strapdown, p0: NDArray) -> KernelState:
        """The state at the first epoch: the SINS's own buffers (advanced in place), zero error
        state, covariance ``p0`` (n, n)."""
        pos, vel, c_nb, prev = sins.buffers()
        keep = keep_index(layout.blocks).astype(np.int64)
        where = np.array(
            [
                layout.pos("position", "lon"),
                layout.pos("position", "lat"),
                layout.pos("position", "h"),
                layout.index["velocity"].start,
                layout.index["attitude"].start,
                layout.pos("baro_bias", "h") if layout.has("baro_bias") else -1,
            ]
        )
        x, acc = np.zeros(layout.size), np.zeros(L.size)
        return cls(pos, vel, c_nb, prev, x, np.array(p0, float), acc, keep, where)


@numba.njit(cache=True)
def _imu_inverse(acc, scale0, mis0):
    """``(I + E)^-1`` with E = -diag(scale) + M(misalignment) of the accumulated estimates."""
    a = np.eye(3)
    a[0, 0] -= acc[scale0]
    a[1, 1] -= acc[scale0 + 1]
    a[2, 2] -= acc[scale0 + 2]
    xy, xz, yx, yz, zx, zy = (
        acc[mis0],
        acc[mis0 + 1],
        acc[mis0 + 2],
        acc[mis0 + 3],
        acc[mis0 + 4],
        acc[mis0 + 5],
    )
    a[0, 1], a[0, 2] = xz, -xy
    a[1, 0], a[1, 2] = -yz, yx
    a[2, 0], a[2, 1] = zy, -zx
    return np.linalg.inv(a)


@numba.njit(cache=True)
def _joseph(x, p, z, h, r, cols, nu, s_diag):
    """Joseph-form update of x, p in place (as :func:`fusion.kalman.correct`); returns the NIS
    and writes the innovation and the sqrt of the innovation covariance's diagonal.

    H (m, n) is zero outside the columns ``cols`` (the GNSS rows see only navigation errors,
    the baro row height and baro offset), so every product with H or K H runs over those
    columns only: (I - K H) P (I - K H)^T = A - A[:, c] (K H[:, c])^T with A = P - K H[:, c]
    P[c, :], the same matrix in a third of the operations.
    """
    hc = np.ascontiguousarray(h[:, cols])
    pc = np.ascontiguousarray(p[cols, :])
    hp = hc @ pc
    s = np.ascontiguousarray(hp[:, cols]) @ hc.T + r
    k = np.linalg.solve(s, hp).T
    nu[:] = z - hc @ x[cols]
    khc = k @ hc
    a = p - khc @ pc
    p_new = a - np.ascontiguousarray(a[:, cols]) @ khc.T + k @ r @ k.T
    x += k @ nu
    p[:, :] = 0.5 * (p_new + p_new.T)
    for i in range(len(nu)):
        s_diag[i] = np.sqrt(s[i, i])
    return nu @ np.linalg.solve(s, nu)


@numba.njit(cache=True)
def _predict(x, p, fdt, gq, q_states, dt, n_nav):
    """x, P through ``Phi = I + F dt + (F dt)^2 / 2`` and the trapezoidal Q (as
    :func:`fusion.error_model.discretise` and :func:`fusion.kalman.predict`), in place;
    returns Phi.

    The instrument errors are constants: rows ``n_nav:`` of F are zero, so Phi = [[A, B], [0,
    I]] and only its first ``n_nav`` rows need products; G too has only navigation rows, so
    Q's noise part is the navigation block ``(A Gq A^T + Gq) dt / 2``.
    """
    n = len(x)
    nav = fdt[:n_nav]
    phi = np.eye(n)
    phi[:n_nav] += nav + 0.5 * (np.ascontiguousarray(nav[:, :n_nav]) @ nav)
    a = np.ascontiguousarray(phi[:n_nav, :n_nav])
    q_nav = 0.5 * (a @ gq @ a.T + gq) * dt
    phi_nav = np.ascontiguousarray(phi[:n_nav])
    x[:n_nav] = phi_nav @ x
    tmp = p.copy()
    tmp[:n_nav] = phi_nav @ p
    p_new = tmp.copy()
    p_new[:, :n_nav] = tmp @ phi_nav.T
    p_new[:n_nav, :n_nav] += 0.5 * (q_nav + q_nav.T)
    for i in range(n):
        p_new[i, i] += q_states[i] * dt
    p[:, :] = 0.5 * (p_new + p_new.T)
    return phi


@numba.njit(cache=True)
def run_epochs(
    st_pos,
    st_vel,
    st_c,
    st_prev,
    x,
    p,
    acc,
    keep,
    where,
    s0,
    s1,
    dtheta,
    dvel,
    dt_imu,
    k_start,
    k_end,
    dt_epoch,
    use_fix,
    fix_pos,
    fix_vel,
    fix_sigma,
    baro_h,
    baro_sigma,
    use_baro,
    lever,
    qc,
    q_states,
    r_factor,
    open_loop,
    out_x,
    out_sigma,
    out_cov,
    out_innov,
    out_innov_sigma,
    out_nis,
    out_w,
    out_f,
    out_lin,
    out_est,
    out_phi,
    out_prior,
):
    """Run filter epochs ``s0 .. s1 - 1``.

    Epoch s integrates IMU increments ``k_start[s] .. k_end[s] - 1`` over ``dt_epoch[s]`` s.
    fix_pos (S, 3) [lat, lon, h] and fix_vel (S, 3) of the GNSS fix at each epoch, fix_sigma
    (S, 6) m and m/s; use_fix (S,) bool; baro_h, baro_sigma (S,) m. Records per epoch: out_lin
    and out_est (S, 9) [lat, lon, h, v_n, euler] of the SINS before feedback and of the output;
    out_phi, out_prior (S, n, n) only when their first dimension is S (else empty).
    """
    n = len(x)
    n_full = acc.shape[0]
    lon_i, lat_i, h_i, vel0, att0, baro_i = where
    n_nav = att0 + 3
    max_blk = 0
    for s in range(s0, s1):
        max_blk = max(max_blk, k_end[s] - k_start[s])
    dth = np.empty((max_blk, 3))
    dvl = np.empty((max_blk, 3))
    trace_pos, trace_vel = np.empty((max_blk, 3)), np.empty((max_blk, 3))
    trace_c = np.empty((max_blk, 3, 3))
    f_full, g_full = np.empty((n_full, n_full)), np.empty((n_full, 6))
    f, g = np.empty((n, n)), np.empty((n, 6))
    euler = np.empty(3)
    w_mean, f_mean = np.empty(3), np.empty(3)
    w_ie, w_en = np.empty(3), np.empty(3)
    cnb_e, dcm, emat, dem = (
        np.empty((3, 3)),
        np.empty((3, 3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3, 3)),
    )
    nav_cols = np.arange(n_nav)
    baro_cols = np.array([h_i, baro_i])
    for s in range(s0, s1):
        # 1. IMU correction by the accumulated instrument estimates
        ig = _imu_inverse(acc, _GS, _GM)
        ia = _imu_inverse(acc, _AS, _AM)
        blk = k_end[s] - k_start[s]
        for b in range(blk):
            kk = k_start[s] + b
            for i in range(3):
                dth[b, i] = 0.0
                dvl[b, i] = 0.0
                for j in range(3):
                    dth[b, i] += ig[i, j] * (dtheta[kk, j] - acc[_GB + j] * dt_imu[kk])
                    dvl[b, i] += ia[i, j] * (dvel[kk, j] - acc[_AB + j] * dt_imu[kk])
        # 2. strapdown over the step
        _integrate(
            st_pos,
            st_vel,
            st_c,
            st_prev,
            dth[:blk],
            dvl[:blk],
            dt_imu[k_start[s] : k_end[s]],
            trace_pos[:blk],
            trace_vel[:blk],
            trace_c[:blk],
        )
        dt = dt_epoch[s]
        for i in range(3):
            w_mean[i] = 0.0
            f_mean[i] = 0.0
            for b in range(blk):
                w_mean[i] += dth[b, i]
                f_mean[i] += dvl[b, i]
            w_mean[i] /= dt
            f_mean[i] /= dt
        mat2euler_into(st_c, euler)
        # 3. F, the second-order transition and the trapezoidal Q; prediction
        _system_matrix_kernel(st_pos[0], st_pos[2], st_vel, euler, w_mean, f_mean, f_full, g_full)
        for i in range(n):
            for j in range(n):
                f[i, j] = f_full[keep[i], keep[j]] * dt
            for j in range(6):
                g[i, j] = g_full[keep[i], j]
        gq = g[:n_nav] @ qc @ g[:n_nav].T
        phi = _predict(x, p, f, gq, q_states, dt, n_nav)
        out_w[s], out_f[s] = w_mean, f_mean
        for i in range(3):
            out_lin[s, i] = st_pos[i]
            out_lin[s, 3 + i] = st_vel[i]
            out_lin[s, 6 + i] = euler[i]
        if out_phi.shape[0] > 0:
            out_phi[s] = phi
            out_prior[s] = p
        # 4. GNSS update: z = INS antenna position and velocity - GNSS
        if use_fix[s]:
            lat, lon, hh = st_pos[0], st_pos[1], st_pos[2]
            m_r, n_r = _radii(lat)
            rm, rn_c = m_r + hh, (n_r + hh) * np.cos(lat)
            hm = np.zeros((6, n))
            hm[0, lat_i], hm[1, h_i], hm[2, lon_i] = rm, 1.0, rn_c
            for i in range(3):
                hm[3 + i, vel0 + i] = 1.0
            pos_a = np.array([lat, lon, hh])
            vel_a = st_vel.copy()
            if lever[0] != 0.0 or lever[1] != 0.0 or lever[2] != 0.0:
                _w_in(lat, hh, st_vel, w_ie, w_en)
                w_nb = np.empty(3)
                for i in range(3):
                    w_nb[i] = w_mean[i]
                    for j in range(3):
                        w_nb[i] -= st_c[j, i] * (w_ie[j] + w_en[j])
                arm_rate = np.array(
                    [
                        w_nb[1] * lever[2] - w_nb[2] * lever[1],
                        w_nb[2] * lever[0] - w_nb[0] * lever[2],
                        w_nb[0] * lever[1] - w_nb[1] * lever[0],
                    ]
                )
                d_n = st_c @ lever
                pos_a[0] += d_n[0] / rm
                pos_a[1] += d_n[2] / rn_c
                pos_a[2] += d_n[1]
                vel_a += st_c @ arm_rate
                _euler_blocks(euler[0], euler[1], euler[2], cnb_e, dcm, emat, dem)
                for kx in range(3):
                    for i in range(3):
                        hm[i, att0 + kx] = dcm[kx, i] @ lever
                        hm[3 + i, att0 + kx] = dcm[kx, i] @ arm_rate
            z = np.empty(6)
            z[0] = (pos_a[0] - fix_pos[s, 0]) * rm
            z[1] = pos_a[2] - fix_pos[s, 2]
            z[2] = wrap_pi_one(pos_a[1] - fix_pos[s, 1]) * rn_c
            for i in range(3):
                z[3 + i] = vel_a[i] - fix_vel[s, i]
            r = np.zeros((6, 6))
            for i in range(6):
                r[i, i] = fix_sigma[s, i] ** 2 * r_factor
            out_nis[s] = _joseph(x, p, z, hm, r, nav_cols, out_innov[s], out_innov_sigma[s])
        # baro = h + offset: z = h_INS - (baro - offset estimate) = dh - residual offset
        if use_baro:
            hb = np.zeros((1, n))
            hb[0, h_i], hb[0, baro_i] = 1.0, -1.0
            zb = np.array([st_pos[2] - (baro_h[s] - acc[_BARO])])
            rb = np.array([[baro_sigma[s] ** 2 * r_factor]])
            _joseph(x, p, zb, hb, rb, baro_cols, np.empty(1), np.empty(1))
        out_x[s] = x
        # 5. output: feedback (closed loop) or the SINS minus the estimate (open loop)
        c_out = np.empty((3, 3))
        # from the corrected angles (euler is still the SINS's): a new C_nb stays orthonormal
        euler2mat_into(euler[0] - x[att0], euler[1] - x[att0 + 1], euler[2] - x[att0 + 2], c_out)
        d_pos = np.array([x[lat_i], x[lon_i], x[h_i]])
        if open_loop:
            for i in range(3):
                out_est[s, i] = st_pos[i] - d_pos[i]
                out_est[s, 3 + i] = st_vel[i] - x[vel0 + i]
        else:
            for i in range(3):
                st_pos[i] -= d_pos[i]
                st_prev[3, i] -= d_pos[i]
                st_vel[i] -= x[vel0 + i]
                st_prev[2, i] -= x[vel0 + i]
                out_est[s, i] = st_pos[i]
                out_est[s, 3 + i] = st_vel[i]
            st_c[:, :] = c_out
            for i in range(n_nav, n):
                acc[keep[i]] += x[i]
                out_x[s, i] = acc[keep[i]]
            x[:] = 0.0
        mat2euler_into(c_out, euler)
        out_est[s, 6:9] = euler
        for i in range(n):
            out_sigma[s, i] = np.sqrt(p[i, i])
        out_cov[s] = p
