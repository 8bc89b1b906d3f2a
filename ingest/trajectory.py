"""The consistent motion: smoothing splines through the telemetry, and what an ideal IMU senses.

How the 1 Hz record becomes a continuous trajectory
---------------------------------------------------
Each channel (latitude, longitude, height, heading, pitch, roll) is a quintic B-spline with
uniform knots one median sample step apart, fitted by penalised least squares (a P-spline):

    minimise  sum_i w (s(t_i) - y_i)^2  +  sum_i w' (s'(t_i) - y'_i)^2  +  lam |D3 c|^2

The derivative rows tie position to the recorded velocity (d phi/dt = v_N/(M+h),
d lambda/dt = v_E/((N+h) cos phi), dh/dt = v_H), so position and velocity are fitted together;
the weights are the inverse variances of the samples. The third-difference penalty is a
low-pass filter with its half-power period at ``cutoff_s``: it removes quantisation steps and
sampling noise, not the aircraft's motion. :mod:`ingest.reconstruction` chooses the noise and
the cut-off of each channel from the data (:class:`ChannelFit`); ``FitSettings`` holds the
recorder-class defaults, which are also the floor of the noise and the shortest cut-off.
Quintic splines make the specific force and rate continuous with continuous derivatives, which
is what lets an error-free IMU built from them drive a strapdown INS back along the same
trajectory.

Velocity, attitude, specific force and rate are *defined* by the splines: ``v_n`` is the
derivative of the position spline, ``f_b`` and ``w_ib_b`` follow from
:func:`ingest.kinematics.body_kinematics`, and the IMU increments are their integrals over each
step by two-point Gauss-Legendre quadrature (exact for cubics; the error is ~1e-15 of the
increment on airliner motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.interpolate import BSpline, PPoly
from scipy.sparse.linalg import spsolve

from fusion import earth
from fusion.rotation import euler2mat_into, wrap_pi, wrap_pi_one
from ingest.kinematics import body_kinematics

DEGREE = 5
PENALTY_ORDER = 3
#: two-point Gauss-Legendre nodes on [0, 1] and their weights
GAUSS_NODES = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0)
GAUSS_WEIGHTS = np.array([0.5, 0.5])


@dataclass(frozen=True)
class FitSettings:
    """Noise of the telemetry samples (1 sigma) and the smoothing cut-off of recorder output:
    the fit of every channel where nothing else is chosen, the floor of the noise the
    reconstruction estimates and its shortest cut-off.

    Attributes
    ----------
    sigma_pos_m : float, m, default 0.05 (range 1e-4..1e3); horizontal and vertical position
    sigma_vel_mps : float, m/s, default 0.02 (1e-4..10)
    sigma_att_rad : float, rad, default 1e-4 (~0.006 deg; 1e-7..0.1)
    cutoff_s : float, s, default 3.0 (>= 2 sample steps): half-power period of the smoother
    """

    sigma_pos_m: float = 0.05
    sigma_vel_mps: float = 0.02
    sigma_att_rad: float = 1e-4
    cutoff_s: float = 3.0


def _knots(t0: float, t1: float, step: float) -> NDArray:
    """Uniform knots over [t0, t1], continued uniformly beyond both ends.

    Unclamped ends keep every basis function the same shape, so the difference penalty leaves
    polynomials below the penalty order alone everywhere; clamped ends would bend a record that
    starts or ends in steady motion over its first and last samples.
    """
    n = max(int(np.ceil((t1 - t0) / step)), 1)
    h = (t1 - t0) / n
    return t0 + h * np.arange(-DEGREE, n + DEGREE + 1)


def _derivative_operator(knots: NDArray) -> sp.csr_matrix:
    """D with ``coef(s') = D @ coef(s)`` for a spline of degree DEGREE on ``knots``."""
    k = DEGREE
    nc = len(knots) - k - 1
    scale = k / (knots[k + 1 : k + nc] - knots[1:nc])
    rows = np.arange(nc - 1)
    return sp.csr_matrix(
        (np.r_[-scale, scale], (np.r_[rows, rows], np.r_[rows, rows + 1])), shape=(nc - 1, nc)
    )


@dataclass
class SplineSystem:
    """The penalised least-squares normal equations of one channel, before the penalty weight.

    ``(normal + lam * penalty) @ coef = rhs``; ``w`` is the sample weight (1/sigma^2) that
    :func:`penalty_weight` scales the penalty by, ``rows`` the observations that count (kept
    samples and derivative samples), ``basis``/``dbasis`` the design matrices and ``y``/``ydot``
    /``weights``/``weights_dot`` the observations with their weights (0 for masked ones).
    """

    knots: NDArray
    step: float
    w: float
    normal: sp.csr_matrix
    rhs: NDArray
    penalty: sp.csr_matrix
    basis: sp.csr_matrix
    y: NDArray
    weights: NDArray | float
    dbasis: sp.csr_matrix | None = None
    ydot: NDArray | None = None
    weights_dot: NDArray | None = None
    rows: int = 0


def spline_system(
    t: NDArray,
    y: NDArray,
    sigma: float,
    ydot: NDArray | None = None,
    sigma_dot: NDArray | float | None = None,
    keep: NDArray | None = None,
    keep_dot: NDArray | None = None,
) -> SplineSystem:
    """The normal equations of :func:`fit_spline` (its parameters; ``keep``/``keep_dot`` (n,)
    bool leave masked samples out with weight 0 while the knots still span every sample)."""
    step = float(np.median(np.diff(t)))
    knots = _knots(float(t[0]), float(t[-1]), step)
    basis = BSpline.design_matrix(t, knots, DEGREE)
    w = 1.0 / sigma**2
    if keep is None:
        weights: NDArray | float = w
        normal = w * (basis.T @ basis)
        rhs = w * (basis.T @ y)
    else:
        weights = np.where(keep, w, 0.0)
        yk = np.where(keep, y, 0.0)
        normal = basis.T @ sp.diags(weights) @ basis
        rhs = basis.T @ (weights * yk)
    rows = len(t) if keep is None else int(np.count_nonzero(keep))
    dbasis = wd = None
    if ydot is not None:
        d_op = _derivative_operator(knots)
        dbasis = BSpline.design_matrix(t, knots[1:-1], DEGREE - 1) @ d_op
        wd = 1.0 / np.broadcast_to(np.asarray(sigma_dot, dtype=float), t.shape) ** 2
        if keep_dot is not None:
            wd = np.where(keep_dot, wd, 0.0)
            ydot = np.where(keep_dot, ydot, 0.0)
        normal = normal + dbasis.T @ sp.diags(wd) @ dbasis
        rhs = rhs + dbasis.T @ (wd * ydot)
        rows += len(t) if keep_dot is None else int(np.count_nonzero(keep_dot))
    nc = len(knots) - DEGREE - 1
    diff = sp.eye(nc, format="csr")
    for _ in range(PENALTY_ORDER):
        diff = diff[1:] - diff[:-1]
    return SplineSystem(
        knots, step, w, normal, rhs, (diff.T @ diff).tocsr(), basis, y, weights,
        dbasis, ydot, wd, rows,
    )  # fmt: skip


def penalty_weight(system: SplineSystem, cutoff_s: float) -> float:
    """lam that puts the half-power period of the smoother at ``cutoff_s`` (s).

    The transfer function of a P-spline is 1 / (1 + lam/w (2 sin(omega h / 2))^(2q)).
    """
    omega_h = 2.0 * np.pi * system.step / cutoff_s
    return system.w * (2.0 * np.sin(min(omega_h, np.pi) / 2.0)) ** (-2 * PENALTY_ORDER)


def fit_spline(
    t: NDArray,
    y: NDArray,
    sigma: float,
    cutoff_s: float,
    ydot: NDArray | None = None,
    sigma_dot: NDArray | float | None = None,
    keep: NDArray | None = None,
    keep_dot: NDArray | None = None,
) -> BSpline:
    """Penalised least-squares quintic spline through ``y(t)`` (and ``ydot(t)`` if given).

    Parameters
    ----------
    t : (n,) s, increasing
    y : (n,) samples; sigma : their 1-sigma noise
    cutoff_s : s, half-power period of the smoother
    ydot : (n,) optional derivative samples; sigma_dot : their 1-sigma noise (scalar or (n,))
    keep, keep_dot : (n,) bool, optional: the samples (derivative samples) to fit; the others
        are masked (weight 0) and the spline bridges them

    Returns
    -------
    scipy.interpolate.BSpline of degree 5
    """
    sys_ = spline_system(t, y, sigma, ydot, sigma_dot, keep, keep_dot)
    lam = penalty_weight(sys_, cutoff_s)
    coef = spsolve((sys_.normal + lam * sys_.penalty).tocsc(), sys_.rhs)
    return BSpline(sys_.knots, coef, DEGREE, extrapolate=False)


@dataclass
class MotionSample:
    """The motion at given times (all arrays share the leading shape of ``t``).

    lat, lon (rad, lon wrapped to (-pi, pi]), h (m); v_n (..., 3) and vdot_n (..., 3) on
    (N, H, E); euler (..., 3) rad (heading in [0, 2 pi)) and euler_rate (..., 3) rad/s.
    """

    t: NDArray
    lat: NDArray
    lon: NDArray
    h: NDArray
    v_n: NDArray
    vdot_n: NDArray
    euler: NDArray
    euler_rate: NDArray

    def sensed(self) -> tuple[NDArray, NDArray]:
        """Specific force f_b (m/s^2) and absolute rate w_ib_b (rad/s) on body axes."""
        return body_kinematics(self.lat, self.h, self.v_n, self.vdot_n, self.euler, self.euler_rate)


class PiecewisePolynomial:
    """A spline on uniform knots as one polynomial per interval, evaluated by Horner's rule.

    The same values as the B-spline (``PPoly.from_spline``), but with the interval found by
    arithmetic instead of a search, and the value and two derivatives from one gather of the
    coefficients: much faster than de Boor's algorithm for millions of points
    (``benchmarks/bench_choices.py`` measures both).
    """

    def __init__(self, spline: BSpline) -> None:
        k = spline.k
        pp = PPoly.from_spline(spline)
        inside = slice(k, len(pp.x) - k - 1)  # the intervals of the fitted span
        self.x0 = float(pp.x[k])
        self.step = float(np.median(np.diff(pp.x[k : len(pp.x) - k])))
        self.coef = np.ascontiguousarray(pp.c[:, inside].T)  # (intervals, degree + 1)

    def locate(self, t: NDArray) -> tuple[NDArray, NDArray]:
        """Interval index and offset within it (s) of each time."""
        idx = np.clip(((t - self.x0) / self.step).astype(np.int64), 0, len(self.coef) - 1)
        return idx, t - (self.x0 + idx * self.step)

    def values(self, idx: NDArray, dx: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Value, first and second derivative at the located points."""
        c = self.coef[idx]
        deg = c.shape[-1] - 1
        v, d1, d2 = c[..., 0], np.zeros_like(dx), np.zeros_like(dx)
        for j in range(1, deg + 1):
            d2 = d2 * dx + 2.0 * d1
            d1 = d1 * dx + v
            v = v * dx + c[..., j]
        return v, d1, d2


_CHANNELS = ("lat", "lon", "h", "heading", "pitch", "roll")
_radii_of_sin = numba.njit(cache=True)(earth.principal_radii_of_sin)
_radii_derivative = numba.njit(cache=True)(earth.principal_radii_derivative)
_gravity_of_sin = numba.njit(cache=True)(earth.normal_gravity_of_sin)
_RATE = earth.RATE


#: samples per task of the parallel kernels
SENSED_CHUNK = 1 << 14


@numba.njit(cache=True, inline="always")
def _horner(coef, x0, step, t, val):
    """Value, first and second derivative of every channel at time ``t`` into ``val`` (6, 3),
    as :meth:`PiecewisePolynomial.values`."""
    n_int, n_c = coef.shape[1], coef.shape[2]
    i = min(max(int((t - x0) / step), 0), n_int - 1)
    dx = t - (x0 + i * step)
    for ch in range(6):
        v, d1, d2 = coef[ch, i, 0], 0.0, 0.0
        for j in range(1, n_c):
            d2 = d2 * dx + 2.0 * d1
            d1 = d1 * dx + v
            v = v * dx + coef[ch, i, j]
        val[ch, 0], val[ch, 1], val[ch, 2] = v, d1, d2


@numba.njit(cache=True, parallel=True)
def _navigation_kernel(coef, x0, step, t, out):
    """lat, lon, h, v_n and euler at times ``t`` into ``out`` (N, 9), as :meth:`Trajectory.at`
    (longitude wrapped to [-pi, pi], heading to [0, 2 pi)), in chunks on all cores."""
    n_chunks = -(-t.shape[0] // SENSED_CHUNK)
    for c in numba.prange(n_chunks):
        val = np.empty((6, 3))
        for k in range(c * SENSED_CHUNK, min((c + 1) * SENSED_CHUNK, t.shape[0])):
            _horner(coef, x0, step, t[k], val)
            lat, lon, h = val[0, 0], val[1, 0], val[2, 0]
            m, n = _radii_of_sin(np.sin(lat))
            out[k, 0] = lat
            out[k, 1] = wrap_pi_one(lon)
            out[k, 2] = h
            out[k, 3] = (m + h) * val[0, 1]
            out[k, 4] = val[2, 1]
            out[k, 5] = (n + h) * np.cos(lat) * val[1, 1]
            out[k, 6] = val[3, 0] % (2.0 * np.pi)
            out[k, 7] = val[4, 0]
            out[k, 8] = val[5, 0]


@numba.njit(cache=True, parallel=True)
def _sensed_kernel(coef, x0, step, t, f_b, w_b):
    """f_b and w_ib_b at times ``t`` (as :meth:`MotionSample.sensed` of :meth:`Trajectory.at`).

    coef : (6, intervals, degree + 1) polynomial pieces of lat, lon, h, heading, pitch, roll.
    Samples are independent: chunks of them run on all cores.
    """
    n_chunks = -(-t.shape[0] // SENSED_CHUNK)
    for c in numba.prange(n_chunks):
        _sensed_range(coef, x0, step, t, f_b, w_b, c * SENSED_CHUNK, (c + 1) * SENSED_CHUNK)


@numba.njit(cache=True)
def _sensed_range(coef, x0, step, t, f_b, w_b, start, stop):
    """:func:`_sensed_kernel` for samples ``start .. stop - 1``; the numpy path is the
    reference (tests)."""
    val, c = np.empty((6, 3)), np.empty((3, 3))
    for k in range(start, min(stop, t.shape[0])):
        _sensed_one(coef, x0, step, t[k], val, c, f_b[k], w_b[k])


@numba.njit(cache=True, parallel=True)
def _increments_kernel(coef, x0, step, t, nodes, weights, dtheta, dvel):
    """Ideal increments over the steps ``[t[k], t[k+1]]`` into dtheta, dvel (K, 3) by
    Gauss-Legendre quadrature (``nodes`` in [0, 1], ``weights``), as
    :meth:`Trajectory.increments` computes them in numpy, in chunks of steps on all cores."""
    n_chunks = -(-dtheta.shape[0] // SENSED_CHUNK)
    for c in numba.prange(n_chunks):
        lo, hi = c * SENSED_CHUNK, (c + 1) * SENSED_CHUNK
        _increments_range(coef, x0, step, t, nodes, weights, dtheta, dvel, lo, hi)


@numba.njit(cache=True, error_model="numpy")
def _increments_range(coef, x0, step, t, nodes, weights, dtheta, dvel, start, stop):
    """:func:`_increments_kernel` for steps ``start .. stop - 1``: a serial kernel of its own,
    as :func:`_sensed_range`, because a parallel loop around one call compiles faster than one
    around the whole inlined body (first compile 3.2 -> 2.7 s); numpy's error model, as the
    parallel loop's body has, keeps its speed (python's checks each division: 18 % slower)."""
    val, mat, f, w = np.empty((6, 3)), np.empty((3, 3)), np.empty(3), np.empty(3)
    for k in range(start, min(stop, dtheta.shape[0])):
        dt = t[k + 1] - t[k]
        th0 = th1 = th2 = v0 = v1 = v2 = 0.0
        for g in range(nodes.shape[0]):
            _sensed_one(coef, x0, step, t[k] + dt * nodes[g], val, mat, f, w)
            wt = dt * weights[g]
            th0, th1, th2 = th0 + w[0] * wt, th1 + w[1] * wt, th2 + w[2] * wt
            v0, v1, v2 = v0 + f[0] * wt, v1 + f[1] * wt, v2 + f[2] * wt
        dtheta[k, 0], dtheta[k, 1], dtheta[k, 2] = th0, th1, th2
        dvel[k, 0], dvel[k, 1], dvel[k, 2] = v0, v1, v2


@numba.njit(cache=True, inline="always")
def _sensed_one(coef, x0, step, t, val, c, f, w):
    """f_b and w_ib_b (3,) at one time ``t`` into ``f`` and ``w``; ``val`` (6, 3) and ``c``
    (3, 3) are scratch: one pass with no temporaries."""
    _horner(coef, x0, step, t, val)
    lat, dlat, ddlat = val[0, 0], val[0, 1], val[0, 2]
    dlon, ddlon = val[1, 1], val[1, 2]
    h, dh, ddh = val[2, 0], val[2, 1], val[2, 2]
    cl, sl = np.cos(lat), np.sin(lat)
    m, n = _radii_of_sin(sl)
    dm, dn = _radii_derivative(lat)
    vn, vh, ve = (m + h) * dlat, dh, (n + h) * cl * dlon
    an = (dm * dlat + dh) * dlat + (m + h) * ddlat
    ae = (dn * dlat + dh) * cl * dlon - (n + h) * sl * dlat * dlon + (n + h) * cl * ddlon
    wie_n, wie_h = _RATE * cl, _RATE * sl
    wen_n, wen_h, wen_e = ve / (n + h), ve * sl / cl / (n + h), -vn / (m + h)
    # f_n = dv/dt + (2 W_ie + w_en) x v - g_n
    a0, a1, a2 = 2.0 * wie_n + wen_n, 2.0 * wie_h + wen_h, wen_e
    fn = an + a1 * ve - a2 * vh
    fh = ddh + a2 * vn - a0 * ve + _gravity_of_sin(sl, h)
    fe = ae + a0 * vh - a1 * vn
    psi, th, ga = val[3, 0], val[4, 0], val[5, 0]
    dpsi, dth, dga = val[3, 1], val[4, 1], val[5, 1]
    euler2mat_into(psi, th, ga, c)
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = (
        c[0, 0], c[0, 1], c[0, 2], c[1, 0], c[1, 1], c[1, 2], c[2, 0], c[2, 1], c[2, 2]
    )  # fmt: skip
    ct, st, cg, sg = np.cos(th), np.sin(th), np.cos(ga), np.sin(ga)
    f[0] = c00 * fn + c10 * fh + c20 * fe
    f[1] = c01 * fn + c11 * fh + c21 * fe
    f[2] = c02 * fn + c12 * fh + c22 * fe
    win_n, win_h, win_e = wie_n + wen_n, wie_h + wen_h, wen_e
    w[0] = dga - dpsi * st + c00 * win_n + c10 * win_h + c20 * win_e
    w[1] = -dpsi * ct * cg + dth * sg + c01 * win_n + c11 * win_h + c21 * win_e
    w[2] = dpsi * ct * sg + dth * cg + c02 * win_n + c12 * win_h + c22 * win_e


@dataclass
class Trajectory:
    """Splines of latitude, longitude (unwrapped), height and the Euler angles (unwrapped)."""

    lat: BSpline
    lon: BSpline
    h: BSpline
    heading: BSpline
    pitch: BSpline
    roll: BSpline

    def __post_init__(self) -> None:
        self._poly = {name: PiecewisePolynomial(getattr(self, name)) for name in _CHANNELS}
        self._coef = np.ascontiguousarray(np.stack([self._poly[c].coef for c in _CHANNELS]))

    @property
    def span(self) -> tuple[float, float]:
        k = self.lat.k
        return float(self.lat.t[k]), float(self.lat.t[-k - 1])

    def at(self, t: NDArray) -> MotionSample:
        """Evaluate the motion and its derivatives at times ``t`` (s, within the span)."""
        t = np.asarray(t, dtype=float)
        idx, dx = self._poly["lat"].locate(t)  # all channels share the knots
        lat, dlat, ddlat = self._poly["lat"].values(idx, dx)
        lon, dlon, ddlon = self._poly["lon"].values(idx, dx)
        h, dh, ddh = self._poly["h"].values(idx, dx)
        m, n = earth.principal_radii(lat)
        dm, dn = earth.principal_radii_derivative(lat)
        cl, sl = np.cos(lat), np.sin(lat)
        v_n = np.stack([(m + h) * dlat, dh, (n + h) * cl * dlon], axis=-1)
        vdot_n = np.stack(
            [
                (dm * dlat + dh) * dlat + (m + h) * ddlat,
                ddh,
                (dn * dlat + dh) * cl * dlon - (n + h) * sl * dlat * dlon + (n + h) * cl * ddlon,
            ],
            axis=-1,
        )
        att = [self._poly[name].values(idx, dx)[:2] for name in ("heading", "pitch", "roll")]
        euler = np.stack([a[0] for a in att], axis=-1)
        euler_rate = np.stack([a[1] for a in att], axis=-1)
        euler[..., 0] = np.mod(euler[..., 0], 2.0 * np.pi)
        return MotionSample(t, lat, wrap_pi(lon), h, v_n, vdot_n, euler, euler_rate)

    def navigation(self, t: NDArray) -> NDArray:
        """(N, 9) [lat, lon, h, v_n, euler] at times ``t`` (N,) by the compiled kernel: the
        navigation part of :meth:`at` (its reference in the tests) without the derivatives."""
        t = np.ascontiguousarray(t, dtype=float)
        out = np.empty((len(t), 9))
        p = self._poly["lat"]
        _navigation_kernel(self._coef, p.x0, p.step, t, out)
        return out

    def increments(self, t: NDArray) -> tuple[NDArray, NDArray]:
        """Ideal IMU increments over the steps ``[t[k], t[k+1]]`` (t (K + 1,) s): the sensed
        outputs integrated by two-point Gauss-Legendre quadrature, in the compiled kernel
        (``tests/test_trajectory.py`` holds the numpy reference).

        Returns
        -------
        dtheta : (K, 3) rad, the integral of w_ib_b; dvel : (K, 3) m/s, the integral of f_b
        """
        t = np.ascontiguousarray(t, dtype=float)
        dtheta, dvel = np.empty((len(t) - 1, 3)), np.empty((len(t) - 1, 3))
        p = self._poly["lat"]
        _increments_kernel(self._coef, p.x0, p.step, t, GAUSS_NODES, GAUSS_WEIGHTS, dtheta, dvel)
        return dtheta, dvel

    def sensed(self, t: NDArray) -> tuple[NDArray, NDArray]:
        """Specific force f_b (m/s^2) and absolute rate w_ib_b (rad/s) at times ``t`` (N,),
        by the compiled kernel; ``self.at(t).sensed()`` is the numpy reference."""
        t = np.ascontiguousarray(t, dtype=float)
        f_b, w_b = np.empty((len(t), 3)), np.empty((len(t), 3))
        p = self._poly["lat"]
        _sensed_kernel(self._coef, p.x0, p.step, t, f_b, w_b)
        return f_b, w_b


@dataclass(frozen=True)
class ChannelFit:
    """How one channel is fitted (what :func:`ingest.reconstruction.reconstruct` chose).

    sigma : 1-sigma of the samples (m for lat, lon, h; rad for the Euler angles)
    sigma_dot : 1-sigma of the velocity samples tied to a position channel, m/s (or None)
    cutoff_s : s, half-power period of the smoother
    keep, keep_dot : (n,) bool or None: the samples (velocity samples) fitted; None = all
    """

    sigma: float
    cutoff_s: float
    sigma_dot: float | None = None
    keep: NDArray | None = None
    keep_dot: NDArray | None = None


def default_channels(settings: FitSettings, with_velocity: bool) -> dict[str, ChannelFit]:
    """Every channel as ``settings`` says (one noise level per kind, one cut-off)."""
    s = settings
    vel = s.sigma_vel_mps if with_velocity else None
    pos = {c: ChannelFit(s.sigma_pos_m, s.cutoff_s, vel) for c in _CHANNELS[:3]}
    return pos | {c: ChannelFit(s.sigma_att_rad, s.cutoff_s) for c in _CHANNELS[3:]}


def channel_observations(
    t: NDArray,
    lat: NDArray,
    lon: NDArray,
    h: NDArray,
    euler: NDArray,
    v_n: NDArray | None,
    channels: dict[str, ChannelFit],
) -> dict[str, tuple]:
    """The arguments of :func:`fit_spline` for each channel (``_CHANNELS``), in the spline's
    units: ``(y, sigma, ydot, sigma_dot, keep, keep_dot)`` with lat and lon in radians, the
    velocity turned into their rates and the sigmas (m) into radians by the local radii."""
    m, n = earth.principal_radii(lat)
    r_lat, r_lon = m + h, (n + h) * np.cos(lat)
    out = {}
    pos = (("lat", lat, r_lat, 0), ("lon", np.unwrap(lon), r_lon, 2), ("h", h, 1.0, 1))
    for name, y, radius, axis in pos:
        c = channels[name]
        sigma = c.sigma if name == "h" else float(np.median(c.sigma / radius))
        if v_n is None or c.sigma_dot is None:
            ydot = sdot = None
        else:
            ydot, sdot = v_n[:, axis] / radius, c.sigma_dot / radius
        out[name] = (y, sigma, ydot, sdot, c.keep, c.keep_dot)
    angles = (np.unwrap(euler[:, 0]), euler[:, 1], euler[:, 2])
    for name, y in zip(_CHANNELS[3:], angles, strict=True):
        c = channels[name]
        out[name] = (y, c.sigma, None, None, c.keep, None)
    return out


def fit_trajectory(
    t: NDArray,
    lat: NDArray,
    lon: NDArray,
    h: NDArray,
    euler: NDArray,
    v_n: NDArray | None = None,
    settings: FitSettings = FitSettings(),
    channels: dict[str, ChannelFit] | None = None,
) -> Trajectory:
    """Fit the trajectory splines to telemetry samples.

    Parameters
    ----------
    t : (n,) s; lat, lon : (n,) rad; h : (n,) m
    euler : (n, 3) rad (heading may wrap; it is unwrapped here)
    v_n : (n, 3) m/s on (N, H, E), optional: fitted together with the position when given
    settings : sample noise and smoothing
    channels : per-channel noise, cut-off and masks (:class:`ChannelFit` by name, every one
        of lat, lon, h, heading, pitch, roll); default: ``settings`` for all
    """
    if channels is None:
        channels = default_channels(settings, v_n is not None)
    obs = channel_observations(t, lat, lon, h, euler, v_n, channels)
    return Trajectory(
        **{
            name: fit_spline(t, y, sig, channels[name].cutoff_s, yd, sd, keep, keep_d)
            for name, (y, sig, yd, sd, keep, keep_d) in obs.items()
        }
    )
