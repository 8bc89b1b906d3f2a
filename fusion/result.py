"""What one ``replay run`` produces, by name: the contract between fusion and recordings.

All series are sampled at the filter steps ``t`` (s since the first telemetry sample).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import wrap_pi
from fusion.states import Layout
from fusion.streams import NavSeries


def nav_error(est: NavSeries, truth: NavSeries) -> dict[str, NDArray]:
    """Estimate minus truth, in engineering terms.

    Returns
    -------
    dict with ``position`` (S, 3) m on (N, H, E), ``velocity`` (S, 3) m/s on (N, H, E),
    ``attitude`` (S, 3) rad (heading wrapped to [-pi, pi)), ``radial`` (S,) horizontal m.
    """
    m, n = earth.principal_radii(truth.lat)
    dlon = wrap_pi(est.lon - truth.lon)
    pos = np.stack(
        [
            (est.lat - truth.lat) * (m + truth.h),
            est.h - truth.h,
            dlon * (n + truth.h) * np.cos(truth.lat),
        ],
        axis=-1,
    )
    att = est.euler - truth.euler
    att[:, 0] = wrap_pi(att[:, 0])
    return {
        "position": pos,
        "velocity": est.v_n - truth.v_n,
        "attitude": att,
        "radial": np.hypot(pos[:, 0], pos[:, 2]),
    }


@dataclass
class FilterSeries:
    """The Kalman filter's view at each step, states ordered by ``layout``.

    For navigation states, ``estimate`` is the error estimated at the step (fed back and then
    reset, so the SINS carries the correction) and ``truth`` the SINS error before the
    correction; for instrument states, ``estimate`` is the accumulated estimate of the
    instrument error and ``truth`` the drawn value. ``error = estimate - truth``.

    estimate, truth, sigma : (S, n); covariance : (S, n, n) posterior;
    innovation, innovation_sigma : (S, m) with NaN where no measurement; nis : (S,);
    measurement_names : the m measurement components; mu : (S,), mu_i : (S, n) observability
    measures as log10 (see :mod:`fusion.observability`; +inf for a component in the null
    space, NaN where not computed); nees : (S,) the navigation NEES with ``covariance``, or
    None to compute it from there (:func:`fusion.summary.navigation_nees`). ``covariance`` is
    (0, n, n) when the filter sent the history to a recording instead of holding it.
    """

    layout: Layout
    estimate: NDArray
    truth: NDArray
    sigma: NDArray
    covariance: NDArray
    innovation: NDArray
    innovation_sigma: NDArray
    nis: NDArray
    measurement_names: list[str]
    mu: NDArray
    mu_i: NDArray
    nees: NDArray | None = None

    @property
    def error(self) -> NDArray:
        return self.estimate - self.truth


@dataclass
class Event:
    """A moment worth marking: t (s), kind (``outage_start``, ``takeoff``...), text."""

    t: float
    kind: str
    text: str


@dataclass
class RunResult:
    """One replay: truth, estimate, GNSS, filter internals, events and provenance."""

    t: NDArray
    truth: NavSeries
    estimate: NavSeries
    gnss: NavSeries
    gnss_used: NDArray  # (G,) bool: False inside an outage
    filt: FilterSeries
    outages: list[tuple[float, float]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    properties: dict[str, object] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    #: where the error model was linearised at each step: ``w_ib_b`` and ``f_b`` (S, 3), the
    #: step's mean corrected rate (rad/s) and specific force (m/s^2); the navigation solution is
    #: ``estimate`` (before the step's correction: ``lin_nav``)
    sensed: dict[str, NDArray] = field(default_factory=dict)
    lin_nav: NavSeries | None = None
    #: for smoothing (``FilterConfig.keep_transition``): ``phi`` (S, n, n) over the step ending
    #: at each filter time and ``p_prior`` (S, n, n) the covariance before that step's update
    transition: dict[str, NDArray] = field(default_factory=dict)

    def errors(self) -> dict[str, NDArray]:
        return nav_error(self.estimate, self.truth)
