"""Figures of merit of a run: outage errors, RMS with GNSS, NEES, alignment, instrument estimates.

One function computes them, :func:`figures`, from the arrays of :class:`SummaryInputs`;
``replay run`` fills those from its :class:`~fusion.result.RunResult` (:func:`inputs_of`),
``replay report`` from the series read back from the run's ``.rrd``, and compare and sweep from
theirs. The inputs are in the units the recording holds them in (attitude errors in arcmin,
the horizontal position sigma as metres north and east, times to the nanosecond) and the NEES
is recorded as a series, so a report reproduces the run's figures bit for bit rather than
from float32 covariances.

The rules, stated once:

* **outage**: the filter steps with ``start <= t < end`` (the last step without a fix); its end
  figures are those of the last such step, its maximum that of the largest radial error;
* **with GNSS**: every step outside all outages and outside the :data:`RECONVERGENCE_S` after
  each one (the filter is still pulling the error back in);
* **NEES**: of the navigation errors left after each update, with the filter's posterior P;
  *in band* is the share of steps inside the two-sided :data:`CONFIDENCE` chi-square band.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.chi2 import chi2_quantile
from fusion.result import NavSeries, RunResult
from fusion.states import BLOCKS

CONFIDENCE = 0.95
RECONVERGENCE_S = 60.0  #: s after an outage left out of the "with GNSS" figures
#: a recording's ``flight_time`` is integer nanoseconds; the figures are computed on times
#: rounded to them, so that a report selects the same steps as the run
NANOSECONDS = 1_000_000_000  #: per second
ARCMIN = BLOCKS["attitude"].display_scale  #: rad -> arcmin


# ---------------------------------------------------------------------------------------------
# Inputs and figures
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InstrumentFinal:
    """One instrument state at the last filter step, in its display unit."""

    name: str  #: ``block/component``
    unit: str
    truth: float
    estimate: float
    sigma: float


@dataclass(frozen=True)
class SummaryInputs:
    """The series the figures are computed from, one value per filter step (S steps).

    t : (S,) s, on the recording's nanosecond grid (:func:`recorded_time`)
    position_error : (S, 3) m, north, up, east (estimate - truth)
    velocity_error : (S, 3) m/s, north, up, east
    attitude_error : (S, 3) arcmin, heading, pitch, roll
    radial_error : (S,) m, horizontal
    sigma_north, sigma_east : (S,) m, the filter's 1 sigma of the position error north and east
    nees : (S,) navigation NEES (:func:`navigation_nees`), with ``nees_dof`` degrees of freedom
    outages : (start, end) s windows without GNSS
    alignment : the filter's alignment properties (``alignment_s``, ``heading_error_rad``,
        ``heading_error_method_rad``); empty without a stationary alignment
    instruments : each instrument state at the last step
    """

    t: NDArray
    position_error: NDArray
    velocity_error: NDArray
    attitude_error: NDArray
    radial_error: NDArray
    sigma_north: NDArray
    sigma_east: NDArray
    nees: NDArray
    nees_dof: int
    outages: list[tuple[float, float]]
    alignment: dict = field(default_factory=dict)
    instruments: list[InstrumentFinal] = field(default_factory=list)


@dataclass(frozen=True)
class OutageFigures:
    """One outage (see the module docstring for which steps count as inside)."""

    start_s: float
    end_s: float
    radial_end_m: float  #: horizontal radial error at the last step inside
    sigma_end_m: float  #: the filter's 1 sigma of it there
    radial_max_m: float  #: the largest radial error inside
    sigma_max_m: float  #: the 1 sigma at that step
    t_max_s: float  #: when it was largest
    radial_rms_m: float  #: RMS of the radial error over the outage


@dataclass(frozen=True)
class AlignmentFigures:
    """Heading error left by the stationary alignment, and the method's estimate of it."""

    heading_error_arcmin: float
    method_arcmin: float  #: eps_E / (Omega cos phi) for the drawn drift


@dataclass(frozen=True)
class Figures:
    """The figures of one run; :meth:`as_dict` is the JSON of ``replay report --json``."""

    outages: list[OutageFigures]
    rms_position_m: tuple[float, float, float]  #: north, up, east, with GNSS
    rms_velocity_mps: tuple[float, float, float]  #: north, up, east, with GNSS
    rms_attitude_arcmin: tuple[float, float, float]  #: heading, pitch, roll, with GNSS
    nees_mean: float
    nees_in_band: float  #: share of steps inside ``nees_band``, 0..1
    nees_band: tuple[float, float]  #: the two-sided CONFIDENCE chi-square band
    nees_dof: int
    alignment: AlignmentFigures | None
    instruments: list[InstrumentFinal]

    @property
    def rms_horizontal_m(self) -> float:
        """Horizontal position RMS with GNSS, m."""
        return float(np.hypot(self.rms_position_m[0], self.rms_position_m[2]))

    def as_dict(self) -> dict:
        """Plain types only (floats, lists, dicts), in the order of the dataclass fields."""
        return asdict(self)


def figures(series: SummaryInputs) -> Figures:
    """The figures of a run from its series: the one place they are computed.

    Parameters
    ----------
    series : SummaryInputs
        From :func:`inputs_of` (a RunResult) or read back from a recording.

    Returns
    -------
    Figures
    """
    mask = with_gnss_mask(series.t, series.outages)
    sigma = np.hypot(series.sigma_north, series.sigma_east)
    lo, hi = chi2_band(series.nees_dof)
    nees = series.nees
    al = series.alignment
    alignment = None
    if al.get("alignment_s"):
        alignment = AlignmentFigures(
            float(np.degrees(al["heading_error_rad"]) * 60),
            float(np.degrees(al["heading_error_method_rad"]) * 60),
        )
    return Figures(
        outages=outage_figures(series.t, series.radial_error, sigma, series.outages),
        rms_position_m=rms(series.position_error, mask),
        rms_velocity_mps=rms(series.velocity_error, mask),
        rms_attitude_arcmin=rms(series.attitude_error, mask),
        nees_mean=float(np.mean(nees)),
        nees_in_band=float(np.mean((nees > lo) & (nees < hi))),
        nees_band=(lo, hi),
        nees_dof=series.nees_dof,
        alignment=alignment,
        instruments=list(series.instruments),
    )


def run_figures(result: RunResult) -> Figures:
    """:func:`figures` of a RunResult."""
    return figures(inputs_of(result))


# ---------------------------------------------------------------------------------------------
# The pieces
# ---------------------------------------------------------------------------------------------


def recorded_time(t: NDArray) -> NDArray:
    """``t`` (s) rounded to the nanosecond, as a recording's timeline returns it."""
    ns = np.rint(np.asarray(t, dtype=float) * NANOSECONDS).astype(np.int64)
    return ns / NANOSECONDS


def outage_figures(
    t: NDArray, radial: NDArray, sigma: NDArray, outages: list[tuple[float, float]]
) -> list[OutageFigures]:
    """Each outage's end, maximum and RMS radial error with the 1 sigma; none without steps.

    t : (S,) s; radial, sigma : (S,) m; outages : (start, end) s.
    """
    out = []
    for a, b in outages:
        inside = np.flatnonzero((t >= a) & (t < b))
        if len(inside) == 0:
            continue
        end, peak = inside[-1], inside[np.argmax(radial[inside])]
        out.append(
            OutageFigures(
                start_s=float(a),
                end_s=float(b),
                radial_end_m=float(radial[end]),
                sigma_end_m=float(sigma[end]),
                radial_max_m=float(radial[peak]),
                sigma_max_m=float(sigma[peak]),
                t_max_s=float(t[peak]),
                radial_rms_m=float(np.sqrt(np.mean(radial[inside] ** 2))),
            )
        )
    return out


def with_gnss_mask(t: NDArray, outages: list[tuple[float, float]]) -> NDArray:
    """(S,) bool: steps outside every outage and its :data:`RECONVERGENCE_S` afterwards."""
    mask = np.ones(len(t), bool)
    for a, b in outages:
        mask &= ~((t >= a) & (t < b + RECONVERGENCE_S))
    return mask


def rms(values: NDArray, mask: NDArray) -> tuple[float, float, float]:
    """RMS of each column of ``values`` (S, 3) over the steps where ``mask``."""
    return tuple(float(v) for v in np.sqrt(np.mean(values[mask] ** 2, axis=0)))


def chi2_band(dof: int, runs: int = 1) -> tuple[float, float]:
    """Two-sided 95 % band of the average of ``runs`` NEES values with ``dof`` each."""
    k = dof * runs
    lo = chi2_quantile((1 - CONFIDENCE) / 2, k)
    hi = chi2_quantile((1 + CONFIDENCE) / 2, k)
    return lo / runs, hi / runs


# ---------------------------------------------------------------------------------------------
# From a RunResult
# ---------------------------------------------------------------------------------------------


def metres_per_radian(nav: NavSeries) -> NDArray:
    """(S, 2): metres per radian of longitude (east) and of latitude (north) at ``nav``.

    The recording shows the position states (d lambda, d phi) in metres with these factors
    (:func:`recordings.rrd.display_block`), and the horizontal sigma is made from the same.
    """
    m, n = earth.principal_radii(nav.lat)
    return np.stack([(n + nav.h) * np.cos(nav.lat), m + nav.h], -1)


def horizontal_sigmas(result: RunResult) -> tuple[NDArray, NDArray]:
    """The filter's 1 sigma of the position error north and east, m, per step: (S,), (S,)."""
    lay, sigma = result.filt.layout, result.filt.sigma
    scale = metres_per_radian(result.estimate)
    east = sigma[:, lay.pos("position", "lon")] * scale[:, 0]
    north = sigma[:, lay.pos("position", "lat")] * scale[:, 1]
    return north, east


def horizontal_sigma(result: RunResult) -> NDArray:
    """Filter 1-sigma of the horizontal radial position error, m, per step."""
    return np.hypot(*horizontal_sigmas(result))


def nees(err: NDArray, cov: NDArray) -> NDArray:
    """Normalised estimation error squared e^T P^-1 e of each step: err (S, k), cov (S, k, k)."""
    return np.einsum("si,si->s", err, np.linalg.solve(cov, err[..., None])[..., 0])


def navigation_nees_of(truth: NDArray, estimate: NDArray, cov: NDArray, nav: slice) -> NDArray:
    """NEES of the navigation states ``nav`` per step, of the error left after the update:
    ``truth`` (S, >= 9) the SINS error before it, ``estimate`` (S, n) the filter's, ``cov``
    (S, n, n) its posterior P."""
    return nees(truth[:, nav] - estimate[:, nav], cov[:, nav, nav])


def navigation_nees(result: RunResult) -> NDArray:
    """NEES of the 9 navigation errors per step (after the update), with the filter's P: as
    the filter computed it (``filt.nees``, chunk by chunk when the covariance history was not
    kept), else from ``filt.covariance``."""
    f = result.filt
    if f.nees is not None:
        return f.nees
    return navigation_nees_of(f.truth, f.estimate, f.covariance, f.layout.navigation)


def instrument_finals(result: RunResult) -> list[InstrumentFinal]:
    """Each instrument state's truth, estimate and sigma at the last step, display units."""
    f = result.filt
    rows = []
    for block in f.layout.instrument_blocks:
        b = BLOCKS[block]
        for comp in b.components:
            i = f.layout.pos(block, comp)
            rows.append(
                InstrumentFinal(
                    f"{block}/{comp}",
                    b.display_unit,
                    float(f.truth[-1, i] * b.display_scale),
                    float(f.estimate[-1, i] * b.display_scale),
                    float(f.sigma[-1, i] * b.display_scale),
                )
            )
    return rows


def inputs_of(result: RunResult) -> SummaryInputs:
    """The :class:`SummaryInputs` of a RunResult, computed as the recording stores them."""
    e = result.errors()
    north, east = horizontal_sigmas(result)
    return SummaryInputs(
        t=recorded_time(result.t),
        position_error=e["position"],
        velocity_error=e["velocity"],
        attitude_error=e["attitude"] * ARCMIN,
        radial_error=e["radial"],
        sigma_north=north,
        sigma_east=east,
        nees=navigation_nees(result),
        nees_dof=result.filt.layout.navigation.stop,
        outages=[(float(a), float(b)) for a, b in result.outages],
        alignment=dict(result.properties.get("alignment", {})),
        instruments=instrument_finals(result),
    )


# The figures one at a time, for callers that need one of them (tests, the smoother).


def outage_metrics(result: RunResult) -> list[dict[str, float]]:
    """:func:`outage_figures` of a RunResult, as dicts (``radial_end_m``, ``sigma_end_m``...)."""
    t = recorded_time(result.t)
    radial = result.errors()["radial"]
    return [asdict(o) for o in outage_figures(t, radial, horizontal_sigma(result), result.outages)]


def rms_with_gnss(result: RunResult) -> dict[str, NDArray]:
    """RMS of position (N, H, E; m), velocity (m/s) and attitude (rad) errors while GNSS is used."""
    e = result.errors()
    mask = with_gnss_mask(recorded_time(result.t), result.outages)
    return {k: np.array(rms(e[k], mask)) for k in ("position", "velocity", "attitude")}
