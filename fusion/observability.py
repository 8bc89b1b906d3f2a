"""Observability of the INS error model under INS - GNSS position and velocity measurements.

The method (section 5) measures observability with the matrix M of the system x' = A(t) x,
z = H(t) x (eq. 16): (17) ``mu = det(M^T M)`` and (18) ``mu_i = max_j (M^+)_ij``. This module
computes both for the 33- and 15-state models of :mod:`fusion.error_model`, at every filter
step of a run (batched over time), for a whole test motion, and offers the second view, the
filter's own covariance (Ham and Brown). Below, every choice the method leaves open.

The observability matrix along a real trajectory
------------------------------------------------
A(t) is taken **piecewise constant over each filter step**: F is the exact Jacobian of
:func:`fusion.error_model.system_matrix` at the step's linearisation point (the INS solution
and the mean corrected sensor outputs the filter used, ``RunResult.lin_nav`` and ``sensed``),
and the step's transition is the filter's own second-order ``Phi = I + F dt + (F dt)^2 / 2``.
M is then the stacked observability matrix of this piecewise-constant system (Goshen-Meskin
and Bar-Itzhack's total observability matrix in its discrete form),

    M = [ H_k ;  H_{k-1} Phi(t_{k-1}, t_k) ;  H_{k-2} Phi(t_{k-2}, t_k) ; ... ]

which maps the state **at the window's end** t_k to the measurements of the window; the term
Pi' of the method's recursion ``Pi_k = Pi_{k-1} A + Pi'_{k-1}`` is not dropped but implied by
the products of the time-varying Phi (for constant A the rows are ``H e^{-A j dt}``, whose
Taylor terms are the method's Pi_j). Referencing the window's end makes the measures describe
the *current* state, the one the filter's posterior covariance describes, so the two views
compare directly. The transition backwards, ``Phi^-1``, is exact and cheap: F has zero rows for
the (constant) instrument errors, so Phi is block upper-triangular and only its 9 x 9
navigation block is inverted.

* Whole motion (:func:`analyse_window`, the nine-motion study): one node per filter step, every
  GNSS fix of the motion. There the study uses the nominal motion and RK4 transitions
  (:func:`rk4_transitions`, :mod:`replay.observability_cmd`).
* Every step of a run (:func:`observability_series`, :func:`fill`): a sliding window of
  ``WINDOW_S`` with nodes every ``NODE_SPACING_S``; each node stands for the fixes used since
  the previous one, its rows weighted by the square root of their count, so M^T M keeps the
  information of all the fixes (outages contribute nothing). The window is evaluated at the
  end of every node interval -- stacked SVDs over (E, 6 * nodes, n), ``CHUNK_WINDOWS`` at a
  time -- and held until the next, i.e. the measures are piecewise constant over 20 s
  segments like the system they describe. The linearisation point is the filter's INS
  solution with the sensor outputs moved from the step means to the step ends
  (:func:`end_point_outputs`); :func:`fill` linearises ``CHUNK_STEPS`` steps at a time.

Scaling
-------
States are divided by their a-priori sigma (the profile's initial uncertainty of an airborne
start and its instrument-error sigmas, :func:`prior_sigma`) and measurements by their noise
sigma (the profile's GNSS sigmas). In these units ``M^T M`` is the Fisher information of the
window in multiples of the prior's, so the numbers mean something without units: a singular
value of 1 carries as much information as the prior, and ``(I + M^T M)^-1`` is the posterior
covariance a Kalman filter without process noise would reach, in prior units. Unscaled, M
mixes radians of latitude (1e-7 of a metre) with ppm and deg/h, and its singular values span
more orders of magnitude than double precision holds.

Rank deficiency
---------------
``M = U S V^T`` (SVD). The rank counts the singular values above ``max(RANK_RTOL * s_max,
INFORMATION_FLOOR)``: the relative tolerance guards the numerics, the absolute floor (in prior
units) says when a direction carries too little information to matter -- and keeps out the
directions that are null in exact arithmetic but lifted by discretisation or by noise in the
linearisation point. The right singular vectors beyond the rank span the null space N. For the
33-state model the rank is never full (a rotation common to both triads is always
unobservable, :func:`common_rotation_basis`), so:

* ``log10_mu`` is log10 det of the *scaled* M^T M (the method's mu of the scaled system) from
  all the singular values, -inf when one is exactly zero. Raw det(M^T M) underflows (1e-80 and
  below) and is not reported; even scaled, mu is ruled by the smallest singular values, which
  below the cut-off are rounding, so read it with the rank.
* ``log10_pdet`` is log10 of the pseudo-determinant (the product of the squared singular values
  within the rank): what ``FilterSeries.mu`` holds, since it stays finite and moves with the
  manoeuvres.
* ``M^+ = V S^+ U^T`` with the same cut-off; ``mu_i = max_j |(M^+)_ij|`` (absolute value: a
  large negative gain is as bad as a positive one). A pseudo-inverse simply drops the null
  space, so it can make mu_i *small* for a component that is not observable at all; therefore
  ``mu_i = inf`` where the projection of e_i (in scaled units) onto N exceeds ``NULL_TOL``.
  That projection, ``null_projection``, is also the floor below which no amount of these
  measurements can bring the component's sigma (in prior units).

Classes
-------
The two notions of the nine-motion study, algebraic (from this module's :class:`Spectrum` of
the motion) and estimability (from the filter's posterior), are in
:mod:`fusion.observability_classes`. Here remain the sigma-ratio rule they share,
:func:`symbol_of` (``+`` when the ratio r < ``RATIO_WELL``, ``*`` when r < ``RATIO_WEAK``;
an unreduced quantity is ``v`` when its loading on the directions reduced to
``RATIO_COMBINATION`` reaches ``COMBINATION_LOADING``, else ``-``), and :func:`classify`: the
ratio a Kalman filter without process noise would reach from the same prior, r = sqrt(c^T
(I + V_r S_r^2 V_r^T)^-1 c) within the rank, and the method's mu_i of a quantity.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.error_model import sensor_error_jacobian, system_matrices, transition_matrices
from fusion.measurements import measurement_matrices
from fusion.rotation import (
    euler2mat,
    euler2mat_derivatives,
    skew,
)
from fusion.states import BLOCKS, INSTRUMENT_33, LAYOUT_ALL, Layout

# --- settings -----------------------------------------------------------------------------------

#: sliding window of the per-step measures, s: long enough to hold a 360 deg turn of an airliner
#: (~330 s at 25 deg bank) and a few Schuler-loop couplings of tilt into velocity
WINDOW_S = 600.0
#: node spacing of that window, s: the window's 31 nodes (186 rows) and one evaluation per node
#: keep the stacked SVD of a 3 h flight at ~0.3 s (an SVD at every 1 s step would take ~6 s)
NODE_SPACING_S = 20.0
#: filter steps :func:`fill` linearises at once (rounded down to whole node segments): each
#: (steps, n, n) array of a chunk (F, Phi and their temporaries) is then ~18 MB for n = 33,
#: where the whole of an 11 h flight at 1 Hz would take ~0.35 GB per array. Measured on that
#: flight: fill's extra peak 85 MB (0.86 GB unchunked), no slower than larger chunks
CHUNK_STEPS = 2048
#: windows per stacked SVD: its (windows, 6 * nodes, n) matrices, their U, M^+ and |M^+| are
#: then ~12 MB each for the 31-node window (for all 1980 windows of an 11 h flight, ~0.1 GB each)
CHUNK_WINDOWS = 256
#: numerical rank: singular values of the scaled M above this fraction of the largest count
#: (pure numerics: rounding in the SVD sits at ~1e-16 of s_max)
RANK_RTOL = 1e-12
#: and above this absolute floor, prior units: a direction carrying less than a tenth of the
#: prior's information (s^2 < 0.1) reduces its sigma by under 5 % -- counted as unobservable.
#: The floor also keeps out what is unobservable in exact arithmetic but lifted by the model
#: (discretisation: ~1e-10 of s_max with RK4 transitions, up to ~1e-3 with the filter's
#: second-order Phi on manoeuvres) and by sensor noise in the filter's linearisation point
#: (~1e-6 of s_max); on a 600 s window s_max ~ 5e3, so the floor is ~6e-5 of it.
INFORMATION_FLOOR = float(np.sqrt(0.1))
#: mu_i is infinite, and the component not observable by itself, when its projection on the
#: null space (its attainable sigma floor, prior units) exceeds this: its sigma cannot even be
#: halved, whatever the length of the record
NULL_TOL = 0.5
#: sigma ratio (posterior / prior) below which a component counts as well observable
RATIO_WELL = 0.5
#: sigma ratio at or above which the filter counts a component as not reduced
RATIO_WEAK = 0.9
#: a direction (a singular direction of M, an eigen-direction of the normalised posterior) is
#: *observed* when its sigma is reduced to this fraction of the prior's or less
RATIO_COMBINATION = 0.5
#: a component that is not reduced by itself is part of an observed linear combination when
#: the norm of its projection (scaled units) on the observed directions reaches this. Small on
#: purpose: on a stationary base the observed combination of a horizontal accelerometer offset
#: and tilt is dominated by tilt in prior units (g sigma_tilt / sigma_offset ~ 17 for the
#: navigation profile), so the offset's loading in it is only ~0.06
COMBINATION_LOADING = 0.03

CLASS_SYMBOLS = {
    "+": "well observable",
    "*": "weakly observable",
    "v": "observable only in a linear combination",
    "-": "not observable",
}

#: the six total sensor errors of eqs. (10)-(15), body axes
SENSOR_ERRORS = ("gyro/x", "gyro/y", "gyro/z", "accel/x", "accel/y", "accel/z")
SENSOR_ERROR_SYMBOLS = ("dw_x", "dw_y", "dw_z", "da_x", "da_y", "da_z")

_L = LAYOUT_ALL


# --- BLAS threads ---------------------------------------------------------------------------------


@functools.cache
def _openblas():
    """numpy's bundled OpenBLAS (ctypes handle and its thread-count setter and getter), or None."""
    import ctypes
    import glob
    import os

    folder = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in glob.glob(os.path.join(folder, "*openblas*.so*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", "_64_", ""):
            setter = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
            getter = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
            if setter is not None and getter is not None:
                return setter, getter
    return None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run stacked small-matrix linear algebra on one BLAS thread.

    numpy loops over the stack calling LAPACK once per 33-column matrix; with OpenBLAS's
    threads on a shared, loaded machine every call pays a thread hand-off, and the stacked SVD of
    a run was measured 50 times slower (18 s against 0.3 s). Restores the previous count.
    """
    handle = _openblas()
    if handle is None:
        yield
        return
    setter, getter = handle
    old = int(getter())
    setter(1)
    try:
        yield
    finally:
        setter(old)


# --- the model, batched over steps ----------------------------------------------------------------


@single_threaded_blas()
def _inverse_transitions(phi: NDArray, layout: Layout) -> NDArray:
    """Phi^-1 of block upper-triangular [[A, B], [0, I]]: [[A^-1, -A^-1 B], [0, I]]."""
    nav, ins = layout.navigation, layout.instrument
    a_inv = np.linalg.inv(phi[:, nav, nav])
    out = np.zeros_like(phi)
    out[:, nav, nav] = a_inv
    out[:, nav, ins] = -a_inv @ phi[:, nav, ins]
    out[:, ins, ins] = np.eye(ins.stop - ins.start)
    return out


def _right_multiply(rows: NDArray, phi: NDArray, layout: Layout) -> NDArray:
    """``rows @ phi`` for block upper-triangular phi [[A, B], [0, I]] (S, r, n)."""
    nav, ins = layout.navigation, layout.instrument
    out = np.empty_like(rows)
    out[:, :, nav] = rows[:, :, nav] @ phi[:, nav, nav]
    out[:, :, ins] = rows[:, :, nav] @ phi[:, nav, ins] + rows[:, :, ins]
    return out


# --- scaling ------------------------------------------------------------------------------------


def prior_sigma(profile, layout: Layout, lat: float, h: float) -> NDArray:
    """A-priori 1-sigma of every state, state units (n,): the scale of the states.

    Navigation errors: the profile's initial uncertainty of an airborne start (position in m
    turned into radians at ``lat``, ``h``; velocity; tilt; heading); instrument errors: the
    profile's sigmas. A zero sigma (the ``ideal`` profile) would make a state vanish from M, so
    it falls back to the ``navigation`` profile's value for that state.

    Parameters
    ----------
    profile : :class:`ingest.imu.Profile`; layout : state layout; lat : rad; h : m
    """
    m, n = earth.principal_radii(lat)
    sig = {
        "position": np.array(
            [
                profile.initial_position / ((n + h) * np.cos(lat)),
                profile.initial_position / (m + h),
                profile.initial_position,
            ]
        ),
        "velocity": np.full(3, profile.initial_velocity),
        "attitude": np.array([profile.initial_heading, profile.initial_tilt, profile.initial_tilt]),
        **profile.sigmas(),
        "baro_bias": np.array([profile.baro_bias]),
    }
    out = np.concatenate([np.asarray(sig[b], dtype=float) for b in layout.blocks])
    if np.any(out <= 0.0):
        from fusion.profile import load_profile

        if profile.name == "navigation":
            raise ValueError("the navigation profile has a zero sigma; cannot scale")
        fallback = prior_sigma(load_profile("navigation"), layout, lat, h)
        out = np.where(out > 0.0, out, fallback)
    return out


def measurement_sigma(profile) -> NDArray:
    """GNSS noise 1-sigma (6,): position N, H, E (m), velocity N, H, E (m/s)."""
    return np.r_[np.asarray(profile.gnss_sigma_pos, dtype=float), [profile.gnss_sigma_vel] * 3]


# --- measures of an observability matrix --------------------------------------------------------


@dataclass
class Spectrum:
    """The SVD of a scaled observability matrix M and the measures derived from it.

    singular : (n,) singular values, descending (scaled units); v : (n, n) right singular
    vectors as columns; rank : numerical rank; log10_mu : log10 det(M^T M) of the scaled M
    from all singular values (-inf if one is exactly zero); log10_pdet : log10 of the
    pseudo-determinant within the rank;
    mu_i : (n,) max_j |(M^+)_ij|, inf for null-space components; null_projection : (n,) norm of
    the projection of each e_i onto the null space (scaled units); pinv : (n, rows) M^+
    """

    singular: NDArray
    v: NDArray
    rank: int
    log10_mu: float
    log10_pdet: float
    mu_i: NDArray
    null_projection: NDArray
    pinv: NDArray

    @property
    def null_space(self) -> NDArray:
        """(n, n - rank) orthonormal basis of the null space, scaled units."""
        return self.v[:, self.rank :]


@single_threaded_blas()
def spectra(
    m_scaled: NDArray, rtol: float = RANK_RTOL, floor: float = INFORMATION_FLOOR
) -> dict[str, NDArray]:
    """Measures (17), (18), rank and null projections of a stack of scaled matrices.

    Parameters
    ----------
    m_scaled : (E, rows, n) (zero rows are allowed: steps without a fix)
    rtol : relative tolerance of the rank; floor : absolute floor, scaled units

    Returns
    -------
    dict of ``singular`` (E, n), ``v`` (E, n, n), ``rank`` (E,), ``log10_mu`` (E,),
    ``log10_pdet`` (E,), ``mu_i`` (E, n), ``null_projection`` (E, n), ``pinv`` (E, n, rows)
    """
    if m_scaled.shape[1] < m_scaled.shape[2]:
        pad = m_scaled.shape[2] - m_scaled.shape[1]
        m_scaled = np.pad(m_scaled, ((0, 0), (0, pad), (0, 0)))
    u, s, vt = np.linalg.svd(m_scaled, full_matrices=False)
    v = np.swapaxes(vt, 1, 2)
    s_max = s[:, :1]
    keep = s > np.maximum(rtol * s_max, floor)
    rank = keep.sum(axis=1)
    inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    pinv = (v * inv[:, None, :]) @ np.swapaxes(u, 1, 2)
    null_proj = np.sqrt(np.sum(np.where(keep[:, None, :], 0.0, v**2), axis=2))
    mu_i = np.abs(pinv).max(axis=2)
    mu_i = np.where(null_proj > NULL_TOL, np.inf, mu_i)
    with np.errstate(divide="ignore"):
        log_s2 = 2.0 * np.log10(s)
    return {
        "singular": s,
        "v": v,
        "rank": rank,
        "log10_mu": np.sum(log_s2, axis=1),
        "log10_pdet": np.sum(np.where(keep, log_s2, 0.0), axis=1),
        "mu_i": mu_i,
        "null_projection": null_proj,
        "pinv": pinv,
    }


def spectrum(
    m_scaled: NDArray, rtol: float = RANK_RTOL, floor: float = INFORMATION_FLOOR
) -> Spectrum:
    """:func:`spectra` of one scaled observability matrix (rows, n)."""
    out = spectra(np.asarray(m_scaled, dtype=float)[None], rtol, floor)
    return Spectrum(
        singular=out["singular"][0],
        v=out["v"][0],
        rank=int(out["rank"][0]),
        log10_mu=float(out["log10_mu"][0]),
        log10_pdet=float(out["log10_pdet"][0]),
        mu_i=out["mu_i"][0],
        null_projection=out["null_projection"][0],
        pinv=out["pinv"][0],
    )


@dataclass
class Direction:
    """One quantity (a state or a linear combination of states) judged by :func:`classify`.

    null_projection : norm of its projection on the null space (its sigma floor, prior units);
    ratio : predicted posterior / prior sigma with all the window's measurements,
    ``sqrt(c^T (I + M^T M)^-1 c)`` within the rank; loading : norm of its projection on the
    observed directions; mu : max_j |(c^T M^+)_j| (inf when its null projection exceeds
    ``NULL_TOL``); symbol : one of ``+ * v -``
    """

    null_projection: float
    ratio: float
    loading: float
    mu: float
    symbol: str


def symbol_of(ratio: float, loading: float) -> str:
    """The class from a sigma ratio and the loading on observed directions (module docstring)."""
    if ratio < RATIO_WELL:
        return "+"
    if ratio < RATIO_WEAK:
        return "*"
    return "v" if loading >= COMBINATION_LOADING else "-"


#: singular value of M (scaled) at which a direction's sigma ratio 1/sqrt(1 + s^2) reaches
#: RATIO_COMBINATION
OBSERVED_SINGULAR = float(np.sqrt(1.0 / RATIO_COMBINATION**2 - 1.0))


def classify(spec: Spectrum, c: NDArray) -> Direction:
    """Class of the quantity ``c^T x~`` (c: (n,) in scaled units, any norm) under ``spec``.

    The information is that of the directions within the rank, ``J = I + V_r S_r^2 V_r^T``
    (below the cut-off a direction counts as unobservable, see ``INFORMATION_FLOOR``), so the
    null projection is exactly the floor of the predicted ratio.
    """
    c = np.asarray(c, dtype=float)
    c = c / np.linalg.norm(c)
    proj = spec.v.T @ c
    within = np.arange(len(spec.singular)) < spec.rank
    p_null = float(np.linalg.norm(proj[~within]))
    s2 = np.where(within, spec.singular**2, 0.0)
    ratio = float(np.sqrt(np.sum(proj**2 / (1.0 + s2))))
    observed = within & (spec.singular >= OBSERVED_SINGULAR)
    loading = float(np.linalg.norm(proj[observed]))
    mu = float(np.abs(c @ spec.pinv).max()) if p_null <= NULL_TOL else np.inf
    return Direction(p_null, ratio, loading, mu, symbol_of(ratio, loading))


# --- observability matrices along a run ---------------------------------------------------------


@dataclass
class Linearised:
    """The scaled model along a run, one entry per filter step.

    phi : (S, n, n) transition over the step ending at each step, state units (scaled where
    used, ``D^-1 Phi D``, which is cheaper on products than on every step); h : (S, 6, n) scaled
    measurement matrix ``R^-1/2 H D``; used : (S,) bool, a fix was used;
    sigma_x : (n,) state scale D; sigma_z : (6,) measurement scale; layout : state layout
    """

    phi: NDArray
    h: NDArray
    used: NDArray
    sigma_x: NDArray
    sigma_z: NDArray
    layout: Layout


@single_threaded_blas()
def linearise(
    t: NDArray,
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    euler: NDArray,
    w_ib_b: NDArray,
    f_b: NDArray,
    used: NDArray,
    profile,
    layout: Layout,
    dt: NDArray | None = None,
    sigma_x: NDArray | None = None,
) -> Linearised:
    """The scaled model at S linearisation points (the end of each filter step).

    Parameters
    ----------
    t : (S,) s, step ends; lat : (S,) rad; h : (S,) m; v_n : (S, 3) m/s; euler : (S, 3) rad;
    w_ib_b : (S, 3) rad/s and f_b : (S, 3) m/s^2, the mean sensor outputs over each step;
    used : (S,) bool, a fix at the step; profile : scales (:func:`prior_sigma`,
    :func:`measurement_sigma`) and the lever arm; layout : state layout
    dt : (S,) s, the step lengths; default :func:`step_durations` of t
    sigma_x : (n,) state scales; default :func:`prior_sigma` at the first point
    (a part of a run passes the run's dt and scales, so that it is linearised as in the whole)
    """
    dt = step_durations(t) if dt is None else np.asarray(dt, dtype=float)
    f = system_matrices(lat, h, v_n, euler, w_ib_b, f_b, layout)
    phi = transition_matrices(f, dt, layout)
    hm = measurement_matrices(lat, h, v_n, euler, w_ib_b, profile.lever_arm_b, layout)
    if sigma_x is None:
        sigma_x = prior_sigma(profile, layout, float(lat[0]), float(h[0]))
    sig_x = np.asarray(sigma_x, dtype=float)
    sig_z = measurement_sigma(profile)
    h_s = hm * sig_x[None, None, :] / sig_z[None, :, None]
    return Linearised(phi, h_s, np.asarray(used, dtype=bool), sig_x, sig_z, layout)


def step_durations(t: NDArray) -> NDArray:
    """Length of each filter step, s (S,), from the step ends t (S,): the first step, which has
    no end before it, gets the median step."""
    t = np.asarray(t, dtype=float)
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return np.diff(t, prepend=t[0] - step)


def linearise_run(result, profile, steps: slice = slice(None)) -> Linearised:
    """:func:`linearise` at every filter step of ``result`` (a :class:`fusion.result.RunResult`),
    or at the range ``steps`` of them: the filter's INS solution at the step's end, with the
    sensor outputs at that instant (:func:`end_point_outputs` of the step means the filter used).

    A range gets exactly the values of the whole run at its steps: step lengths, end-point
    outputs and state scales are those of the run.
    """
    return _linearise_points(_run_points(result, profile), steps, profile, result.filt.layout)


def _run_points(result, profile) -> dict[str, NDArray]:
    """The whole run's linearisation points, by :func:`linearise`'s argument names, plus
    ``dt`` and ``sigma_x``: computed once, sliced per chunk."""
    nav, sensed = result.lin_nav, result.sensed
    return {
        "t": np.asarray(result.t, dtype=float),
        "lat": nav.lat,
        "h": nav.h,
        "v_n": nav.v_n,
        "euler": nav.euler,
        "w_ib_b": end_point_outputs(sensed["w_ib_b"]),
        "f_b": end_point_outputs(sensed["f_b"]),
        "used": gnss_used_per_step(result),
        "dt": step_durations(result.t),
        "sigma_x": prior_sigma(profile, result.filt.layout, float(nav.lat[0]), float(nav.h[0])),
    }


def _linearise_points(points: dict, steps: slice, profile, layout: Layout) -> Linearised:
    per_step = {k: v[steps] for k, v in points.items() if k != "sigma_x"}
    return linearise(**per_step, profile=profile, layout=layout, sigma_x=points["sigma_x"])


def end_point_outputs(step_means: NDArray) -> NDArray:
    """Sensor outputs at the end of each step from the means over the steps, (S, 3).

    A step's mean is the output at its midpoint to second order, so the end of step k is the
    average of the means of steps k and k + 1 (the last step keeps its mean). The filter
    linearises with the step mean and the attitude at the step's end; on a manoeuvre the two
    differ by half a step of angular acceleration, and that inconsistency alone makes the
    rotation common to both triads look observable (by ~5e-3 of s_max on a roll manoeuvre at
    1 Hz, against ~1e-7 with consistent end-point outputs).
    """
    x = np.asarray(step_means, dtype=float)
    out = x.copy()
    out[:-1] = 0.5 * (x[:-1] + x[1:])
    return out


@single_threaded_blas()
def rk4_transitions(f_nodes: NDArray, step: float) -> NDArray:
    """Transitions of x' = F(t) x over K steps by fourth-order Runge-Kutta, (K, n, n).

    Parameters
    ----------
    f_nodes : (2K + 1, n, n) F at the step ends and midpoints, t0, t0 + step/2, t0 + step, ...
    step : s
    """
    eye = np.eye(f_nodes.shape[-1])
    f0, fh, f1 = f_nodes[0:-1:2], f_nodes[1::2], f_nodes[2::2]
    k2 = fh @ (eye + 0.5 * step * f0)
    k3 = fh @ (eye + 0.5 * step * k2)
    k4 = f1 @ (eye + step * k3)
    return eye + step / 6.0 * (f0 + 2.0 * k2 + 2.0 * k3 + k4)


def scale_transitions(phi: NDArray, sigma_x: NDArray) -> NDArray:
    """``D^-1 Phi D`` for state scales D (n,): (S, n, n)."""
    return phi * sigma_x[None, None, :] / sigma_x[None, :, None]


def gnss_used_per_step(result) -> NDArray:
    """(S,) bool: the filter step had a GNSS fix (not inside an outage)."""
    g_t = np.asarray(result.gnss.t, dtype=float)
    t = np.asarray(result.t, dtype=float)
    idx = np.clip(np.searchsorted(g_t, t - STEP_MATCH_S), 0, len(g_t) - 1)
    return np.asarray(result.gnss_used)[idx] & (np.abs(g_t[idx] - t) <= STEP_MATCH_S)


#: a filter step and a GNSS fix are the same epoch when this close, s (the filter runs on the
#: IMU grid, 10 ms, the fixes on their own clock)
STEP_MATCH_S = 0.02


@single_threaded_blas()
def window_matrix(lin: Linearised, end: int | None = None, start: int = 0) -> NDArray:
    """The stacked matrix M of every step in ``[start, end]``, referenced at ``end`` (rows, n).

    Rows of steps without a fix are zero. Scaled units (see :class:`Linearised`).
    """
    end = len(lin.used) - 1 if end is None else end
    psi = scale_transitions(
        _inverse_transitions(lin.phi[start + 1 : end + 1], lin.layout), lin.sigma_x
    )
    n_st = lin.layout.size
    back = np.eye(n_st)  # Phi(t_j, t_end)
    rows = np.zeros((end - start + 1, 6, n_st))
    for j in range(end, start - 1, -1):
        if lin.used[j]:
            rows[j - start] = lin.h[j] @ back
        if j > start:
            back = psi[j - start - 1] @ back
    return rows.reshape(-1, n_st)


def analyse_window(
    lin: Linearised, end: int | None = None, start: int = 0, rtol: float = RANK_RTOL
) -> Spectrum:
    """:func:`spectrum` of :func:`window_matrix`: the measures for a whole motion."""
    return spectrum(window_matrix(lin, end, start), rtol)


@dataclass
class NodeLattice:
    """Where the windows of a run of S steps sit.

    ends : (E,) step index of each lattice node, ``stride`` steps apart and ending at the last
    step; every node is also an evaluation, the end of a window; stride : steps per node;
    n_nodes : nodes per window; step_s : the median step, s
    """

    ends: NDArray
    stride: int
    n_nodes: int
    step_s: float

    @classmethod
    def along(cls, t: NDArray, window_s: float, node_spacing_s: float) -> NodeLattice:
        """The lattice for step times t (S,) s and the window and node spacing, s."""
        s_len = len(t)
        step_s = float(np.median(np.diff(t))) if s_len > 1 else 1.0
        stride = max(int(round(node_spacing_s / step_s)), 1)
        n_nodes = max(int(round(window_s / (stride * step_s))), 1) + 1
        return cls(np.arange((s_len - 1) % stride, s_len, stride), stride, n_nodes, step_s)


def lattice_nodes(lin: Linearised, ends: NDArray, stride: int) -> tuple[NDArray, NDArray]:
    """What the windows are built from at the nodes ``ends``: transitions back and rows.

    Node l stands for the steps after node l - 1 up to its own, so ``lin`` must start at the
    step after the node before ``ends[0]``, or at the run's first step (whose node stands for
    the steps from there).

    Parameters
    ----------
    lin : the scaled model over those steps; ends : (E,) node steps, indices into ``lin``,
    ``stride`` apart; stride : steps per node

    Returns
    -------
    psi : (E, n, n) scaled ``D^-1 Phi(t_l, t_{l-1})^-1 D`` back over each node's segment (the
    first node's, which would reach before ``lin``, is never used);
    rows : (E, 6, n) scaled H at each node times the square root of the fixes used in its
    segment, so that M^T M keeps the information of all of them
    """
    layout, n_st = lin.layout, lin.layout.size
    # Phi(t_l, t_{l-1}) as the product of the segment's steps, newest first
    seg = np.broadcast_to(np.eye(n_st), (len(ends), n_st, n_st)).copy()
    nav, ins = layout.navigation, layout.instrument
    for lag in range(stride):
        older = lin.phi[np.clip(ends - lag, 0, None)]
        new_nav = seg[:, nav, nav] @ older[:, nav, :]
        new_nav[:, :, ins] += seg[:, nav, ins]
        seg[:, nav, :] = new_nav
    psi = scale_transitions(_inverse_transitions(seg, layout), lin.sigma_x)
    counts = np.diff(np.cumsum(lin.used)[ends], prepend=0)
    return psi, np.sqrt(counts)[:, None, None] * lin.h[ends]


def run_nodes(
    result, profile, lattice: NodeLattice, chunk_steps: int = CHUNK_STEPS
) -> tuple[NDArray, NDArray]:
    """:func:`lattice_nodes` of a whole run, linearised ``chunk_steps`` steps at a time.

    Each chunk is a whole number of node segments, so its products over the segments are those
    of the whole run: the result equals ``lattice_nodes(linearise_run(result, profile), ...)``
    without holding (S, n, n) arrays.

    Parameters
    ----------
    result : :class:`fusion.result.RunResult`; profile : the filter's profile;
    lattice : the run's lattice; chunk_steps : steps per chunk (at least one segment)

    Returns
    -------
    psi : (E, n, n); rows : (E, 6, n), as :func:`lattice_nodes`
    """
    ends, stride = lattice.ends, lattice.stride
    per_chunk = max(chunk_steps // stride, 1)
    parts = []
    points = _run_points(result, profile)
    for a in range(0, len(ends), per_chunk):
        chunk_ends = ends[a : a + per_chunk]
        first = int(ends[a - 1]) + 1 if a else 0  # the first step of node a's segment
        steps = slice(first, int(chunk_ends[-1]) + 1)
        lin = _linearise_points(points, steps, profile, result.filt.layout)
        parts.append(lattice_nodes(lin, chunk_ends - first, stride))
    psi, rows = zip(*parts, strict=True)
    return np.concatenate(psi), np.concatenate(rows)


#: what :class:`ObservabilitySeries` keeps of :func:`spectra`
_SERIES_MEASURES = ("rank", "singular", "log10_mu", "log10_pdet", "mu_i", "null_projection")


@single_threaded_blas()
def window_spectra(
    psi: NDArray,
    rows: NDArray,
    n_nodes: int,
    layout: Layout,
    rtol: float = RANK_RTOL,
    chunk_windows: int = CHUNK_WINDOWS,
) -> dict[str, NDArray]:
    """The measures of the window of ``n_nodes`` nodes ending at every node, (E, ...).

    Rows come from the recursion ``R_m[l] = R_{m-1}[l-1] Phi(t_l, t_{l-1})^-1``, so every
    window is built in ``n_nodes - 1`` batched products; the windows go through :func:`spectra`
    ``chunk_windows`` at a time, each chunk's recursion starting ``n_nodes - 1`` nodes early so
    that its first windows are whole (the same products as without chunks).

    Parameters
    ----------
    psi : (E, n, n) and rows : (E, 6, n) of :func:`lattice_nodes`; n_nodes : nodes per window;
    layout : state layout; rtol : of the rank; chunk_windows : windows per stacked SVD

    Returns
    -------
    dict of ``rank``, ``singular``, ``log10_mu``, ``log10_pdet``, ``mu_i`` and
    ``null_projection`` as :func:`spectra` (without ``v`` and ``pinv``)
    """
    n_ends, n_st = len(rows), layout.size
    parts: dict[str, list[NDArray]] = {k: [] for k in _SERIES_MEASURES}
    for a in range(0, n_ends, chunk_windows):
        lo, b = max(a - n_nodes + 1, 0), min(a + chunk_windows, n_ends)
        r = rows[lo:b]
        m_all = np.zeros((b - lo, n_nodes, 6, n_st))
        m_all[:, 0] = r
        for m in range(1, n_nodes):
            nxt = np.zeros_like(r)
            nxt[1:] = _right_multiply(r[:-1], psi[lo + 1 : b], layout)
            r = nxt
            m_all[:, m] = r
        out = spectra(m_all[a - lo :].reshape(b - a, n_nodes * 6, n_st), rtol)
        for k, v in parts.items():
            v.append(out[k])
    return {k: np.concatenate(v) for k, v in parts.items()}


@dataclass
class ObservabilitySeries:
    """The measures over a run, evaluated at the end of each ``node_spacing_s`` segment.

    t : (S,) filter step times, s; ends : (E,) step index of each evaluation (a window's end);
    window_s, node_spacing_s : s; rank : (E,); singular : (E, n); log10_mu, log10_pdet : (E,);
    mu_i, null_projection : (E, n); seconds : wall time of the computation
    """

    t: NDArray
    ends: NDArray
    window_s: float
    node_spacing_s: float
    rank: NDArray
    singular: NDArray
    log10_mu: NDArray
    log10_pdet: NDArray
    mu_i: NDArray
    null_projection: NDArray
    seconds: float = 0.0

    @classmethod
    def of(
        cls, t: NDArray, lattice: NodeLattice, measures: dict[str, NDArray], seconds: float
    ) -> ObservabilitySeries:
        """The series of :func:`window_spectra` ``measures`` on ``lattice`` along t (S,) s."""
        spacing = lattice.stride * lattice.step_s
        return cls(
            t=t,
            ends=lattice.ends,
            window_s=float((lattice.n_nodes - 1) * spacing),
            node_spacing_s=float(spacing),
            **measures,
            seconds=seconds,
        )

    def per_step(self, values: NDArray) -> NDArray:
        """Hold each evaluation until the next: (E, ...) -> (S, ...), NaN before the first."""
        which = np.searchsorted(self.ends, np.arange(len(self.t)), side="right") - 1
        out = np.asarray(values, dtype=float)[np.clip(which, 0, None)]
        out[which < 0] = np.nan
        return out


@single_threaded_blas()
def observability_series(
    lin: Linearised,
    window_s: float = WINDOW_S,
    node_spacing_s: float = NODE_SPACING_S,
    t: NDArray | None = None,
    rtol: float = RANK_RTOL,
) -> ObservabilitySeries:
    """mu, mu_i, rank and singular values over a sliding window, batched over the run.

    The evaluations sit on a lattice of steps ``node_spacing_s`` apart ending at the last step
    (:class:`NodeLattice`); the window of each holds the lattice nodes of the last
    ``window_s``, each node standing for the fixes used since the previous node (rows weighted
    by the square root of their count, :func:`lattice_nodes`); stacked SVDs then give all the
    measures (:func:`window_spectra`). :func:`fill` computes the same without ``lin`` of the
    whole run.

    Parameters
    ----------
    lin : the scaled model along the run; window_s, node_spacing_s : s; t : (S,) step times (for
    the record; default the step index)
    """
    import time

    t0 = time.perf_counter()
    t = np.arange(len(lin.used), dtype=float) if t is None else np.asarray(t, dtype=float)
    lattice = NodeLattice.along(t, window_s, node_spacing_s)
    psi, rows = lattice_nodes(lin, lattice.ends, lattice.stride)
    measures = window_spectra(psi, rows, lattice.n_nodes, lin.layout, rtol)
    return ObservabilitySeries.of(t, lattice, measures, time.perf_counter() - t0)


# --- quantities of the study --------------------------------------------------------------------


def sensor_error_rows(w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> NDArray:
    """The six total sensor errors (dw_x..dw_z, da_x..da_z) as rows over the states (6, n).

    Eqs. (10)-(15) at the given sensor outputs (the motion's mean): each total error is the
    linear combination of its triad's bias, scale factor and misalignments (only the blocks the
    layout has; with 15 states, the biases alone).

    Parameters
    ----------
    w_ib_b : (3,) rad/s; f_b : (3,) m/s^2; layout : state layout
    """
    out = np.zeros((6, layout.size))
    for row0, triad, u in ((0, "gyro", w_ib_b), (3, "accel", f_b)):
        jac = sensor_error_jacobian(np.asarray(u, dtype=float))
        for kind, cols in (
            ("bias", slice(0, 3)),
            ("scale", slice(3, 6)),
            ("misalignment", slice(6, 12)),
        ):
            name = f"{triad}_{kind}"
            if layout.has(name):
                out[row0 : row0 + 3, layout.index[name]] = jac[:, cols]
    return out


#: the total sensor errors projected on the geographic axes: gyro drift and accelerometer
#: error north, up, east (the classic stationary-alignment quantities)
NAVIGATION_FRAME_ERRORS = ("eps_N", "eps_H", "eps_E", "da_N", "da_H", "da_E")


def navigation_frame_rows(euler: NDArray, w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> NDArray:
    """The total sensor errors on geographic axes, ``C_nb`` times :func:`sensor_error_rows`,
    as rows over the states (6, n): eps_N, eps_H, eps_E, da_N, da_H, da_E."""
    rows = sensor_error_rows(w_ib_b, f_b, layout)
    c_nb = euler2mat(euler)
    return np.vstack([c_nb @ rows[0:3], c_nb @ rows[3:6]])


def common_rotation_basis(euler: NDArray, layout: Layout) -> NDArray:
    """The error states of a rotation common to both sensor triads (n, 3), state units.

    Rotating the whole unit by a small eps (sensor axes ``(I - [eps x]) b``) gives each triad
    the misalignments ``m_ij = eps_j`` (eqs. (10)-(15)); an INS started on the rotated axes
    carries the attitude error ``C_nb (I + [eps x])`` and navigates exactly like the true one,
    so these three directions never show in position or velocity: they are unobservable on
    every motion. Zero columns if the layout has no misalignments.

    Parameters
    ----------
    euler : (3,) rad, the attitude at the reference time; layout : state layout
    """
    out = np.zeros((layout.size, 3))
    if not (layout.has("gyro_misalignment") and layout.has("accel_misalignment")):
        return out
    c_nb = euler2mat(euler)
    dc = euler2mat_derivatives(euler)  # (3 angles, 3, 3)
    basis = dc.reshape(3, 9).T  # d vec(C) / d euler
    pairs = BLOCKS["gyro_misalignment"].components
    for j in range(3):
        eps = np.eye(3)[j]
        d_euler = np.linalg.lstsq(basis, (c_nb @ skew(eps)).reshape(9), rcond=None)[0]
        out[layout.index["attitude"], j] = d_euler
        for block in ("gyro_misalignment", "accel_misalignment"):
            for k, pair in enumerate(pairs):
                # m_ij = eps_j: the rotation about axis j seen by sensitive axis i
                out[layout.index[block].start + k, j] = eps["xyz".index(pair[1])]
    return out


def quantity_rows(w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> tuple[list[str], NDArray]:
    """The 30 quantities of the study (6 total sensor errors, then the instrument errors).

    Returns
    -------
    names : sensor errors as ``sensor/gyro/x`` ..., instrument errors by layout name;
    rows : (q, n) each quantity as a row over the states, state units
    """
    names = [f"sensor/{s}" for s in SENSOR_ERRORS]
    rows = [sensor_error_rows(w_ib_b, f_b, layout)]
    eye = np.eye(layout.size)
    for block in layout.instrument_blocks:
        if block not in INSTRUMENT_33:
            continue
        idx = layout.index[block]
        names += [f"{block}/{c}" for c in BLOCKS[block].components]
        rows.append(eye[idx])
    return names, np.vstack(rows)


# --- per-step measures of a run -------------------------------------------------------------------


def fill(
    result,
    profile,
    window_s: float = WINDOW_S,
    node_spacing_s: float = NODE_SPACING_S,
    chunk_steps: int = CHUNK_STEPS,
    chunk_windows: int = CHUNK_WINDOWS,
):
    """Compute the measures along ``result`` and store them in ``result.filt``.

    ``filt.mu`` gets log10 of the pseudo-determinant of the scaled M^T M (the method's mu of the
    scaled system within its rank, see the module docstring) and ``filt.mu_i`` log10 mu_i (+inf
    for components in the null space), each evaluation held until the next;
    ``result.properties["observability"]`` the settings and the rank range;
    ``result.timings["observability_s"]`` the wall time.

    The same as :func:`observability_series` of :func:`linearise_run`, but the run is
    linearised in chunks (:func:`run_nodes`), so the peak memory does not grow with the
    per-step matrices of the whole flight.

    Parameters
    ----------
    result : :class:`fusion.result.RunResult` (changed in place); profile : the filter's profile
    (scales and lever arm); window_s, node_spacing_s : s; chunk_steps : filter steps linearised
    at once; chunk_windows : windows per stacked SVD

    Returns
    -------
    ObservabilitySeries
    """
    import time

    t0 = time.perf_counter()
    with single_threaded_blas():
        t = np.asarray(result.t, dtype=float)
        lattice = NodeLattice.along(t, window_s, node_spacing_s)
        psi, rows = run_nodes(result, profile, lattice, chunk_steps)
        measures = window_spectra(
            psi, rows, lattice.n_nodes, result.filt.layout, RANK_RTOL, chunk_windows
        )
        series = ObservabilitySeries.of(t, lattice, measures, time.perf_counter() - t0)
    result.filt.mu = series.per_step(series.log10_pdet)
    with np.errstate(divide="ignore"):
        result.filt.mu_i = series.per_step(np.log10(series.mu_i))
    layout = result.filt.layout
    never = [layout.names[i] for i in np.nonzero(np.all(np.isinf(series.mu_i), axis=0))[0]]
    result.properties["observability"] = {
        "mu": "log10 of the pseudo-determinant of the scaled M^T M",
        "mu_i": "log10 max_j |(M^+)_ij| of the scaled M; inf: in the null space",
        "window_s": series.window_s,
        "node_spacing_s": series.node_spacing_s,
        "rank_rtol": RANK_RTOL,
        "information_floor": INFORMATION_FLOOR,
        "null_tol": NULL_TOL,
        "rank_min": int(series.rank.min()),
        "rank_max": int(series.rank.max()),
        "never_observable": never,
    }
    result.timings["observability_s"] = time.perf_counter() - t0
    return series


# --- the nine-motion study's models -------------------------------------------------------------


def nominal_linearisation(traj, t: NDArray, used: NDArray, profile, layout: Layout) -> Linearised:
    """The scaled model along the nominal motion at the steps ending at ``t`` (S,).

    F at every step end and midpoint from the true motion and its exact sensor outputs, RK4
    transitions; H at the step ends. Along the nominal motion exactly unobservable directions
    stay at rounding level (~1e-14 of s_max) or RK4's (<= 1e-9), instead of being lifted by
    sensor noise and discretisation as along the filter's own model.

    Parameters
    ----------
    traj : an :class:`ingest.trajectory.Trajectory` (``at(t)`` with ``sensed()``); t : (S,) s,
    the step ends; used : (S,) bool, a fix at the step; profile : the scales; layout : states
    """
    step = float(np.median(np.diff(t)))
    nodes = np.r_[t[0] - step, np.repeat(t, 2)]
    nodes[1::2] -= 0.5 * step
    mo = traj.at(nodes)
    f_b, w_b = mo.sensed()
    f = system_matrices(mo.lat, mo.h, mo.v_n, mo.euler, w_b, f_b, layout)
    end = slice(2, None, 2)
    lin = linearise(
        t,
        mo.lat[end],
        mo.h[end],
        mo.v_n[end],
        mo.euler[end],
        w_b[end],
        f_b[end],
        used,
        profile,
        layout,
    )
    lin.phi = rk4_transitions(f, step)
    return lin


def filter_model_linearisation(result, profile) -> Linearised:
    """The model exactly as the filter used it: step-mean sensor outputs, second-order Phi."""
    nav, sensed = result.lin_nav, result.sensed
    return linearise(
        result.t,
        nav.lat,
        nav.h,
        nav.v_n,
        nav.euler,
        sensed["w_ib_b"],
        sensed["f_b"],
        gnss_used_per_step(result),
        profile,
        result.filt.layout,
    )


@single_threaded_blas()
def common_rotation_residual(
    lin: Linearised, euler_end: NDArray, m: NDArray | None = None
) -> NDArray:
    """|M q| / s_max for the orthonormalised common-rotation directions q (3,), scaled units:
    how far a model lifts the rotation common to both triads (:func:`common_rotation_basis`)
    out of the null space. ``m``: the window matrix of ``lin`` if already built."""
    m = window_matrix(lin) if m is None else m
    basis = common_rotation_basis(euler_end, lin.layout) / lin.sigma_x[:, None]
    if not np.any(basis):
        return np.zeros(3)
    q, _ = np.linalg.qr(basis)
    s_max = np.linalg.norm(m, 2)
    return np.linalg.norm(m @ q, axis=0) / s_max
