"""Error budget (method section 8): each instrument error's share of the free-inertial radial
error, and the sensor accuracy a mission needs.

The linear error model of :mod:`fusion.error_model` propagated without measurements
(:func:`propagate`), the horizontal radial error of each instrument error alone
(:func:`radial_error`, :func:`instrument_unit_states`), its normalised share dr* of the
time-mean-square error (:func:`error_shares`), and the analytic inverse: the largest 1-sigma
per error kind that keeps the horizontal error within a bound (:func:`allocate`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.observability import single_threaded_blas
from fusion.states import BLOCKS, INSTRUMENT_33, Layout

#: the instrument-error kinds of the sensitivity study and of the requirements, in the method's
#: labels: gyro drift (drx..drz), accelerometer offset (ofx..ofz), scale factors (mkw, mka),
#: misalignments (wij, aij)
ERROR_KINDS = {
    "gyro_bias": "drift",
    "accel_bias": "offset",
    "gyro_scale": "mkw",
    "accel_scale": "mka",
    "gyro_misalignment": "wij",
    "accel_misalignment": "aij",
}
#: probability that the horizontal error stays within the bound, for the requirements: with a
#: circular normal error of total variance E[r^2], P(r <= R) = 1 - exp(-R^2 / E[r^2])
CONTAINMENT = 0.95


@single_threaded_blas()
def propagate(phi: NDArray, x0: NDArray) -> NDArray:
    """Free-inertial error histories ``x(t_k) = Phi(t_k, t_0) x0`` for several initial errors.

    Parameters
    ----------
    phi : (K, n, n) step transitions; x0 : (n, P) initial error states, one per column

    Returns
    -------
    (K + 1, n, P) the error states at t_0 .. t_K
    """
    out = np.empty((phi.shape[0] + 1,) + x0.shape)
    out[0] = x0
    for k in range(phi.shape[0]):
        out[k + 1] = phi[k] @ out[k]
    return out


def radial_error(x: NDArray, lat: NDArray, h: NDArray, layout: Layout) -> NDArray:
    """Horizontal radial position error, m, from error states (K, n, P) at lat, h (K,): (K, P)."""
    m, n = earth.principal_radii(lat)
    north = x[:, layout.pos("position", "lat")] * (m + h)[:, None]
    east = x[:, layout.pos("position", "lon")] * ((n + h) * np.cos(lat))[:, None]
    return np.hypot(north, east)


def instrument_unit_states(layout: Layout, sigma: NDArray) -> tuple[list[str], NDArray]:
    """Each instrument error alone at ``sigma`` (its 1-sigma, state units): names and (n, P)."""
    names, cols = [], []
    for block in layout.instrument_blocks:
        if block not in INSTRUMENT_33:
            continue
        for i, comp in zip(
            range(layout.index[block].start, layout.index[block].stop),
            BLOCKS[block].components,
            strict=True,
        ):
            x0 = np.zeros(layout.size)
            x0[i] = sigma[i]
            names.append(f"{block}/{comp}")
            cols.append(x0)
    return names, np.array(cols).T


def error_shares(radial: NDArray) -> NDArray:
    """The normalised radial error dr* (%) of each error alone, (P,), from histories (K, P).

    The share of the time-mean square: independent errors add in variance, so the shares of
    ``mean_t r_i(t)^2`` sum to 100 % (the end value alone would depend on where the Schuler
    oscillation happens to be).
    """
    ms = np.mean(np.square(radial), axis=0)
    return 100.0 * ms / np.sum(ms)


def kind_totals(names: list[str], values: NDArray) -> dict[str, float]:
    """Sum of ``values`` (P,) over the components of each error kind of ``ERROR_KINDS``."""
    return {
        k: float(sum(v for n, v in zip(names, values, strict=True) if n.startswith(k + "/")))
        for k in ERROR_KINDS
    }


def kind_peaks(names: list[str], radial_unit: NDArray) -> dict[str, float]:
    """Peak over time of the RSS over a kind's components of radial errors (K, P) per unit
    error, m per SI unit of the error: the kind's radial error if every component had the same
    1-sigma."""
    out = {}
    for kind in ERROR_KINDS:
        cols = [i for i, n in enumerate(names) if n.startswith(kind + "/")]
        out[kind] = float(np.sqrt(np.sum(np.square(radial_unit[:, cols]), axis=1)).max())
    return out


def containment_factor(probability: float = CONTAINMENT) -> float:
    """R / sqrt(E[r^2]) for a circular normal horizontal error contained with ``probability``."""
    return float(np.sqrt(-np.log(1.0 - probability)))


def allocate(peaks: dict[str, float], bound_m: float, probability: float = CONTAINMENT):
    """The largest 1-sigma of each error kind keeping the horizontal error within ``bound_m``.

    Linear error propagation makes each kind's radial error proportional to its size; with K
    kinds sharing the bound equally in RSS, ``sigma_k = bound / (kappa sqrt(K) peak_k)``, where
    ``peak_k`` is the kind's worst radial error per unit (over time and the chosen motions) and
    ``kappa`` the containment factor. Then ``kappa^2 E[r(t)^2] = kappa^2 sum_k sigma_k^2
    r_k(t)^2 <= bound^2`` at every time.

    Parameters
    ----------
    peaks : kind -> m per SI unit (:func:`kind_peaks`, worst over motions); bound_m : m;
    probability : containment

    Returns
    -------
    kind -> largest 1-sigma, SI
    """
    kappa = containment_factor(probability)
    share = bound_m / (kappa * np.sqrt(len(peaks)))
    return {k: share / p if p > 0 else np.inf for k, p in peaks.items()}
