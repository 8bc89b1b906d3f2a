"""Figures of merit of a run: outage errors, RMS with GNSS, NEES, instrument-error estimates."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaincinv

from fusion import earth
from fusion.result import RunResult
from fusion.states import BLOCKS

CONFIDENCE = 0.95


def horizontal_sigma(result: RunResult) -> NDArray:
    """Filter 1-sigma of the horizontal radial position error, m, per step."""
    lay = result.filt.layout
    cov = result.filt.covariance
    m, n = earth.principal_radii(result.estimate.lat)
    i_lat, i_lon = lay.pos("position", "lat"), lay.pos("position", "lon")
    var_n = cov[:, i_lat, i_lat] * (m + result.estimate.h) ** 2
    var_e = cov[:, i_lon, i_lon] * ((n + result.estimate.h) * np.cos(result.estimate.lat)) ** 2
    return np.sqrt(var_n + var_e)


def outage_metrics(result: RunResult) -> list[dict[str, float]]:
    """For each outage: radial error at its end, its maximum within, and the 1-sigma at the end."""
    err = result.errors()["radial"]
    sig = horizontal_sigma(result)
    out = []
    for a, b in result.outages:
        inside = np.nonzero((result.t >= a) & (result.t < b))[0]
        if len(inside) == 0:
            continue
        end = inside[-1]
        out.append(
            {
                "start_s": a,
                "end_s": b,
                "radial_end_m": float(err[end]),
                "radial_max_m": float(err[inside].max()),
                "sigma_end_m": float(sig[end]),
            }
        )
    return out


def with_gnss_mask(result: RunResult) -> NDArray:
    """Steps outside every outage (and not in the first 60 s of re-convergence after one)."""
    mask = np.ones(len(result.t), bool)
    for a, b in result.outages:
        mask &= ~((result.t >= a) & (result.t < b + 60.0))
    return mask


def rms_with_gnss(result: RunResult) -> dict[str, NDArray]:
    """RMS of position (N, H, E; m), velocity (m/s) and attitude (rad) errors while GNSS is used."""
    e = result.errors()
    mask = with_gnss_mask(result)
    return {
        k: np.sqrt(np.mean(e[k][mask] ** 2, axis=0)) for k in ("position", "velocity", "attitude")
    }


def navigation_nees(result: RunResult) -> NDArray:
    """NEES of the 9 navigation errors per step (after the update), with the filter's P."""
    f = result.filt
    nav = f.layout.navigation
    err = f.truth[:, nav] - f.estimate[:, nav]  # the error left after the correction
    cov = f.covariance[:, nav, nav]
    return np.einsum("si,si->s", err, np.linalg.solve(cov, err[..., None])[..., 0])


def chi2_band(dof: int, runs: int = 1) -> tuple[float, float]:
    """Two-sided 95 % band of the average of ``runs`` NEES values with ``dof`` each."""
    k = dof * runs
    # the chi-square quantile through the regularised incomplete gamma function: scipy.special
    # loads in a third of the time of scipy.stats, which replay would otherwise import for this
    lo, hi = 2.0 * gammaincinv(k / 2.0, [(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2])
    return float(lo / runs), float(hi / runs)


def instrument_rows(result: RunResult) -> list[tuple[str, str, float, float, float]]:
    """(name, unit, truth, estimate, sigma) at the last step, in display units."""
    f = result.filt
    rows = []
    for block in f.layout.instrument_blocks:
        b = BLOCKS[block]
        for comp in b.components:
            i = f.layout.pos(block, comp)
            rows.append(
                (
                    f"{block}/{comp}",
                    b.display_unit,
                    f.truth[-1, i] * b.display_scale,
                    f.estimate[-1, i] * b.display_scale,
                    f.sigma[-1, i] * b.display_scale,
                )
            )
    return rows
