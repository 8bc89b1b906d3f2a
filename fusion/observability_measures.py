"""Measures of an observability matrix: scaling by the prior, the singular spectrum, rank,
null space, mu and mu_i, and the sigma-ratio classes (the method's section 5; the matrices
along a run are built in :mod:`fusion.observability`).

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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.blas_threads import single_threaded_blas
from fusion.states import Layout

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
