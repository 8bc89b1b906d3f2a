"""The filter loop of :func:`fusion.filter.run_filter`, compiled: every filter step in one call.

Per epoch: IMU correction, strapdown, F (:mod:`fusion.error_model`), the second-order
transition and prediction (:mod:`fusion.kalman`), the updates of the registered aiding sources
group by group (:mod:`fusion.measurements`: the GNSS fix, then the baro), feedback. Each model
piece is written once, compiled, in those modules; this loop only strings them together. The
textbook numpy loop in ``tests/reference_filter.py`` is its oracle: ``tests/test_filter_kernel.py``
runs both on the same streams for every filter variant and compares every recorded series.

The loop takes a few named tuples (numba compiles them as structs): :class:`Nav` and
:class:`FilterState`, the carried state, updated in place, so that the loop runs in chunks of
epochs with a progress bar advanced between chunks; :class:`Imu`, :class:`Epochs`,
:class:`Noise` and :class:`fusion.measurements.Aiding`, the inputs; :class:`Records`, the
outputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fusion import kalman, measurements
from fusion.error_model import L, _system_matrix_kernel, compiled, keep_index
from fusion.measurements.point import ATT, LAT, LON, VEL, H, Point, columns
from fusion.rotation import euler2mat_into, mat2euler_into
from fusion.states import Layout
from fusion.strapdown import Strapdown, _integrate

_GB, _AB = L.index["gyro_bias"].start, L.index["accel_bias"].start
_GS, _AS = L.index["gyro_scale"].start, L.index["accel_scale"].start
_GM, _AM = L.index["gyro_misalignment"].start, L.index["accel_misalignment"].start
_N_SRC = len(measurements.SOURCES)
#: the full-layout indices of the scale-factor and misalignment estimates of both triads
_SCALE_MIS = keep_index(("gyro_scale", "gyro_misalignment", "accel_scale", "accel_misalignment"))


class Nav(NamedTuple):
    """The SINS's own buffers (:meth:`fusion.strapdown.Strapdown.buffers`), advanced in place:
    pos (3,) [lat, lon, h]; vel (3,); c_nb (3, 3); prev (4, 3) its history."""

    pos: NDArray
    vel: NDArray
    c_nb: NDArray
    prev: NDArray


class FilterState(NamedTuple):
    """x (n,) error state; p (n, n) covariance; acc (N,) accumulated instrument corrections over
    the full layout ``L``; keep (n,) int the full-layout index of each filter state; col (N,)
    int the filter index of each full-layout state, -1 if absent."""

    x: NDArray
    p: NDArray
    acc: NDArray
    keep: NDArray
    col: NDArray


class Imu(NamedTuple):
    """The IMU stream: dtheta, dvel (K, 3) increments (rad, m/s), dt (K,) s."""

    dtheta: NDArray
    dvel: NDArray
    dt: NDArray


class Epochs(NamedTuple):
    """Epoch s integrates IMU increments ``k_start[s] .. k_end[s] - 1`` over ``dt[s]`` s."""

    k_start: NDArray
    k_end: NDArray
    dt: NDArray


class Noise(NamedTuple):
    """qc (6, 6) white gyro and accelerometer noise density; q_states (n,) random walks."""

    qc: NDArray
    q_states: NDArray


class Records(NamedTuple):
    """What the loop records at every filter step s (S steps, n states).

    x, sigma : (S, n); cov : (S, n, n) posterior, or (C, n, n) for a chunk of C steps;
    innov, innov_sigma : (S, m) of the recorded aiding group
    (:data:`fusion.measurements.MEASUREMENTS`), NaN without a fix; nis : (S,);
    w, f : (S, 3) the step's mean corrected rate and specific force; lin, est : (S, 9) [lat,
    lon, h, v_n, euler] of the SINS before feedback and of the output; phi, prior : (S, n, n)
    when the transitions are kept (C, n, n for a chunk, as cov), else (0, n, n)
    """

    x: NDArray
    sigma: NDArray
    cov: NDArray
    innov: NDArray
    innov_sigma: NDArray
    nis: NDArray
    w: NDArray
    f: NDArray
    lin: NDArray
    est: NDArray
    phi: NDArray
    prior: NDArray

    @classmethod
    def empty(
        cls, s_len: int, n: int, keep_transition: bool, cov_len: int | None = None
    ) -> Records:
        """Records of ``s_len`` steps; ``cov_len`` steps of covariance (default all)."""
        s_phi = (s_len if cov_len is None else cov_len) if keep_transition else 0
        m = len(measurements.MEASUREMENTS)
        return cls(
            np.zeros((s_len, n)),
            np.zeros((s_len, n)),
            np.zeros((s_len if cov_len is None else cov_len, n, n)),
            np.full((s_len, m), np.nan),
            np.full((s_len, m), np.nan),
            np.full(s_len, np.nan),
            np.empty((s_len, 3)),
            np.empty((s_len, 3)),
            np.empty((s_len, 9)),
            np.empty((s_len, 9)),
            np.empty((s_phi, n, n)),
            np.empty((s_phi, n, n)),
        )


def start(layout: Layout, sins: Strapdown, p0: NDArray) -> tuple[Nav, FilterState]:
    """The carried state at the first epoch: the SINS's own buffers, zero error state,
    covariance ``p0`` (n, n)."""
    col, keep = columns(layout), keep_index(layout.blocks).astype(np.int64)
    fs = FilterState(np.zeros(layout.size), np.array(p0, float), np.zeros(L.size), keep, col)
    return Nav(*sins.buffers()), fs


@compiled
def _imu_inverse_into(scale, mis, out):
    """``out`` (3, 3) = ``(I + E)^-1`` with E = -diag(scale) + M(misalignment) of the
    accumulated estimates ``scale`` (3,) and ``mis`` (6,) (slices of the accumulated
    corrections: arrays, so that both triads share one compiled specialisation). By cofactors:
    I + E is within ppm of I, so the determinant is far from 0, and numba compiles no LAPACK
    call for it (np.linalg.inv cost ~1 s of the first run's compiling)."""
    xy, xz, yx, yz, zx, zy = mis[0], mis[1], mis[2], mis[3], mis[4], mis[5]
    a00, a01, a02 = 1.0 - scale[0], xz, -xy
    a10, a11, a12 = -yz, 1.0 - scale[1], yx
    a20, a21, a22 = zy, -zx, 1.0 - scale[2]
    c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
    inv_det = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv_det, c01 * inv_det, c02 * inv_det
    out[0, 1] = (a02 * a21 - a01 * a22) * inv_det
    out[1, 1] = (a00 * a22 - a02 * a20) * inv_det
    out[2, 1] = (a01 * a20 - a00 * a21) * inv_det
    out[0, 2] = (a01 * a12 - a02 * a11) * inv_det
    out[1, 2] = (a02 * a10 - a00 * a12) * inv_det
    out[2, 2] = (a00 * a11 - a01 * a10) * inv_det


@compiled
def _estimates_changed(acc, made_from) -> bool:
    """Whether the scale and misalignment estimates in ``acc`` differ from ``made_from``
    (:data:`_SCALE_MIS` entries, NaN at first); copies them there if so."""
    changed = False
    for i in range(len(_SCALE_MIS)):
        if acc[_SCALE_MIS[i]] != made_from[i]:
            changed = True
            made_from[i] = acc[_SCALE_MIS[i]]
    return changed


@compiled
def _copy2(src, dst):
    """``dst[:, :] = src`` element by element (numba compiles no shape checks for it)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@compiled
def _aid(s, pt, fs, aid, rec):
    """The updates of the registered aiding sources at epoch s, group by group."""
    n = len(fs.x)
    row0, n_rows = np.empty(_N_SRC, dtype=np.int64), np.empty(_N_SRC, dtype=np.int64)
    for group in range(measurements.N_GROUPS):
        m = measurements.group_rows(group, aid.used[s])
        if m == 0:
            continue
        z, hm, r = np.empty(m), np.zeros((m, n)), np.zeros((m, m))
        measurements.stack(
            group, pt, aid.used[s], aid.data[s], aid.r_factor, z, hm, r, row0, n_rows
        )
        cols = aid.cols[group, : aid.n_cols[group]]
        nu, s_sigma = np.empty(m), np.empty(m)
        nis = kalman.update(fs.x, fs.p, z, hm, r, cols, nu, s_sigma)
        if group == measurements.RECORDED_GROUP:
            rec.nis[s] = nis
            for i in range(_N_SRC):
                for k in range(n_rows[i] if aid.rec_col[i] >= 0 else 0):
                    rec.innov[s, aid.rec_col[i] + k] = nu[row0[i] + k]
                    rec.innov_sigma[s, aid.rec_col[i] + k] = s_sigma[row0[i] + k]


@compiled(nogil=True)  # releases the GIL: replay's start-up imports go on beside it
def run_epochs(nav, fs, imu, ep, noise, aid, rec, s0, s1, open_loop, cov_base):
    """Run filter epochs ``s0 .. s1 - 1`` (see the named tuples above); ``open_loop``: no
    feedback, the output is the SINS minus the estimated navigation error. Step s's posterior
    P goes to ``rec.cov[s - cov_base]``: 0 with the whole history, ``s0`` with a buffer of
    one chunk of steps (so do the transitions and prior covariances, when kept)."""
    x, p, acc, keep, col = fs.x, fs.p, fs.acc, fs.keep, fs.col
    n = len(x)
    n_full = acc.shape[0]
    lon_i, lat_i, h_i, vel0, att0 = col[LON], col[LAT], col[H], col[VEL], col[ATT]
    n_nav = att0 + 3
    max_blk = 0
    for s in range(s0, s1):
        max_blk = max(max_blk, ep.k_end[s] - ep.k_start[s])
    dth = np.empty((max_blk, 3))
    dvl = np.empty((max_blk, 3))
    trace_pos, trace_vel = np.empty((max_blk, 3)), np.empty((max_blk, 3))
    trace_c = np.empty((max_blk, 3, 3))
    f_full, g_full = np.empty((n_full, n_full)), np.empty((n_full, 6))
    f, g_nav = np.empty((n, n)), np.empty((n_nav, 6))
    g_qc, gq = np.empty((n_nav, 6)), np.empty((n_nav, n_nav))
    ig, ia = np.empty((3, 3)), np.empty((3, 3))
    made_from = np.full(len(_SCALE_MIS), np.nan)  # the estimates ig and ia were made from
    c_out, d_pos = np.empty((3, 3)), np.empty(3)
    euler = np.empty(3)
    w_mean, f_mean = np.empty(3), np.empty(3)
    for s in range(s0, s1):
        # 1. IMU correction by the accumulated instrument estimates (the inverses made again
        # only when the scale and misalignment estimates changed: never with 15 states)
        if _estimates_changed(acc, made_from):
            _imu_inverse_into(acc[_GS : _GS + 3], acc[_GM : _GM + 6], ig)
            _imu_inverse_into(acc[_AS : _AS + 3], acc[_AM : _AM + 6], ia)
        blk = ep.k_end[s] - ep.k_start[s]
        for b in range(blk):
            kk = ep.k_start[s] + b
            for i in range(3):
                dth[b, i] = 0.0
                dvl[b, i] = 0.0
                for j in range(3):
                    dth[b, i] += ig[i, j] * (imu.dtheta[kk, j] - acc[_GB + j] * imu.dt[kk])
                    dvl[b, i] += ia[i, j] * (imu.dvel[kk, j] - acc[_AB + j] * imu.dt[kk])
        # 2. strapdown over the step
        _integrate(
            nav.pos,
            nav.vel,
            nav.c_nb,
            nav.prev,
            dth[:blk],
            dvl[:blk],
            imu.dt[ep.k_start[s] : ep.k_end[s]],
            trace_pos[:blk],
            trace_vel[:blk],
            trace_c[:blk],
        )
        dt = ep.dt[s]
        for i in range(3):
            w_mean[i] = 0.0
            f_mean[i] = 0.0
            for b in range(blk):
                w_mean[i] += dth[b, i]
                f_mean[i] += dvl[b, i]
            w_mean[i] /= dt
            f_mean[i] /= dt
        mat2euler_into(nav.c_nb, euler)
        # 3. F, the second-order transition and the trapezoidal Q; prediction
        _system_matrix_kernel(
            nav.pos[0], nav.pos[2], nav.vel, euler, w_mean, f_mean, f_full, g_full
        )
        for i in range(n):
            for j in range(n):
                f[i, j] = f_full[keep[i], keep[j]] * dt
        for i in range(n_nav):  # G's only non-zero rows
            for j in range(6):
                g_nav[i, j] = g_full[keep[i], j]
        # G Qc G^T over the navigation rows, element by element (two BLAS calls cost more)
        for i in range(n_nav):
            for j in range(6):
                total = 0.0
                for k in range(6):
                    total += g_nav[i, k] * noise.qc[k, j]
                g_qc[i, j] = total
        for i in range(n_nav):
            for j in range(n_nav):
                total = 0.0
                for k in range(6):
                    total += g_qc[i, k] * g_nav[j, k]
                gq[i, j] = total
        phi = kalman.predict(x, p, f, gq, noise.q_states, dt, n_nav)
        for i in range(3):
            rec.w[s, i], rec.f[s, i] = w_mean[i], f_mean[i]
            rec.lin[s, i] = nav.pos[i]
            rec.lin[s, 3 + i] = nav.vel[i]
            rec.lin[s, 6 + i] = euler[i]
        if rec.phi.shape[0] > 0:
            _copy2(phi, rec.phi[s - cov_base])
            _copy2(p, rec.prior[s - cov_base])
        # 4. the aiding sources' updates (the GNSS fix, the baro)
        _aid(s, Point(nav.pos, nav.vel, nav.c_nb, euler, w_mean, aid.lever, acc, col), fs, aid, rec)
        for i in range(n):
            rec.x[s, i] = x[i]
        # 5. output: feedback (closed loop) or the SINS minus the estimate (open loop)
        # from the corrected angles (euler is still the SINS's): a new C_nb stays orthonormal
        euler2mat_into(euler[0] - x[att0], euler[1] - x[att0 + 1], euler[2] - x[att0 + 2], c_out)
        d_pos[0], d_pos[1], d_pos[2] = x[lat_i], x[lon_i], x[h_i]
        if open_loop:
            for i in range(3):
                rec.est[s, i] = nav.pos[i] - d_pos[i]
                rec.est[s, 3 + i] = nav.vel[i] - x[vel0 + i]
        else:
            for i in range(3):
                nav.pos[i] -= d_pos[i]
                nav.prev[3, i] -= d_pos[i]
                nav.vel[i] -= x[vel0 + i]
                nav.prev[2, i] -= x[vel0 + i]
                rec.est[s, i] = nav.pos[i]
                rec.est[s, 3 + i] = nav.vel[i]
            _copy2(c_out, nav.c_nb)
            for i in range(n_nav, n):
                acc[keep[i]] += x[i]
                rec.x[s, i] = acc[keep[i]]
            for i in range(n):
                x[i] = 0.0
        mat2euler_into(c_out, euler)
        for i in range(3):
            rec.est[s, 6 + i] = euler[i]
        for i in range(n):
            rec.sigma[s, i] = np.sqrt(p[i, i])
        _copy2(p, rec.cov[s - cov_base])
