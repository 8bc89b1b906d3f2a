"""How smooth each channel's spline is, chosen from the data by restricted maximum likelihood.

The P-spline of :mod:`ingest.trajectory` minimises ``sum w r^2 + lam |D3 c|^2``. Read as a
model, that is the posterior mean of spline coefficients whose third differences are white
(the aircraft's jerk a random walk of unknown intensity) observed through white noise of the
samples' weights. The intensity, i.e. ``lam``, is then a parameter of the data's likelihood,
and the one that makes the data most probable is the smoothness the flight shows: a smooth
cruise with noisy samples gives a large ``lam`` (long cut-off), a manoeuvring record with clean
samples a small one. With the overall noise scale ``phi`` profiled out, the restricted
(REML) criterion is, up to constants,

    -2 l(lam) = (N - q) log Q(lam) + log |A(lam)| - (p - q) log lam

with ``A = B' W B + lam P`` the normal matrix (``P = D3' D3``, rank ``p - q``, ``q = 3``),
``Q`` the penalised weighted residual sum of squares at the solution and ``N`` the number of
observations (samples and derivative samples). ``A`` is banded (bandwidth = spline degree), so
each evaluation is one banded Cholesky factorisation: ``log |A|`` from its diagonal and the
solution from two triangular solves, O(n) for a flight of n samples.

The search runs over the cut-off period (``penalty_weight``) on a log grid between a lower
bound (the column map's ``[noise] cutoff``, default the 3 s of :class:`FitSettings`, the
shortest period a 1 Hz record resolves without aliasing its noise into the motion) and an
upper one, refined by a parabola through the best grid point and its neighbours. ``phi``
comes out as a by-product: ``sqrt(phi)`` near 1 says the noise levels the weights assumed
match the scatter of the samples about the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_solve_banded, cholesky_banded

from ingest.trajectory import DEGREE, PENALTY_ORDER, SplineSystem, penalty_weight

#: the longest cut-off period the search considers (s): beyond it an airliner's slowest
#: manoeuvres (a 3 min orbit) would be flattened
MAX_CUTOFF_S = 120.0
#: grid points per decade of cut-off period
GRID_PER_DECADE = 8
#: observations (samples and velocity samples) needed before the likelihood is asked: a
#: handful cannot tell noise from motion, and the cut-off stays at the lower bound
MIN_ROWS = 20


@dataclass(frozen=True)
class Smoothness:
    """The chosen cut-off of one channel and what the likelihood said.

    cutoff_s : s, half-power period of the smoother
    scale : sqrt(phi), the noise scale relative to the assumed sigmas (1 = as assumed)
    at_bound : "lower", "upper" or "" when the optimum is inside the search range
    """

    cutoff_s: float
    scale: float
    at_bound: str = ""


def _banded(m, bandwidth: int) -> NDArray:
    """Upper banded storage of a symmetric sparse matrix (``scipy.linalg.cholesky_banded``)."""
    n = m.shape[0]
    ab = np.zeros((bandwidth + 1, n))
    for k in range(bandwidth + 1):
        ab[bandwidth - k, k:] = m.diagonal(k)
    return ab


class Restricted:
    """The REML criterion of one channel's spline system as a function of the cut-off."""

    def __init__(self, system: SplineSystem) -> None:
        self.system = system
        self.normal = _banded(system.normal, DEGREE)
        self.penalty = _banded(system.penalty, DEGREE)
        self.rank = system.penalty.shape[0] - PENALTY_ORDER

    def evaluate(self, cutoff_s: float) -> tuple[float, float]:
        """(-2 log-likelihood up to a constant, phi) at ``cutoff_s``."""
        s = self.system
        lam = penalty_weight(s, cutoff_s)
        try:
            cb = cholesky_banded(self.normal + lam * self.penalty)
        except np.linalg.LinAlgError:  # too few samples to pin the spline down at this lam
            return math.inf, math.nan
        coef = cho_solve_banded((cb, False), s.rhs)
        r = s.basis @ coef - s.y
        q = float(np.sum(s.weights * r**2))
        if s.dbasis is not None:
            rd = s.dbasis @ coef - s.ydot
            q += float(np.sum(s.weights_dot * rd**2))
        d = np.diff(coef, n=PENALTY_ORDER)
        q += lam * float(d @ d)
        dof = s.rows - PENALTY_ORDER
        if not q > 0.0:  # an exact fit: no noise left to weigh the smoothness against
            return math.inf, math.nan
        logdet = 2.0 * float(np.sum(np.log(cb[DEGREE])))
        return dof * np.log(q) + logdet - self.rank * np.log(lam), q / dof


def choose_cutoff(
    system: SplineSystem, lower_s: float, upper_s: float = MAX_CUTOFF_S
) -> Smoothness:
    """The cut-off period (s) in ``[lower_s, upper_s]`` that maximises the restricted
    likelihood of ``system`` (see the module docstring)."""
    if system.rows < MIN_ROWS:
        return Smoothness(float(lower_s), math.nan, "lower")
    upper_s = max(upper_s, lower_s)
    n = max(int(np.ceil(np.log10(upper_s / lower_s) * GRID_PER_DECADE)) + 1, 2)
    grid = np.geomspace(lower_s, upper_s, n)
    crit = Restricted(system)
    values = np.array([crit.evaluate(c) for c in grid])
    if not np.isfinite(values[:, 0]).any():
        return Smoothness(float(lower_s), math.nan, "lower")
    k = int(np.argmin(values[:, 0]))
    if k == 0 or k == n - 1:
        bound = "lower" if k == 0 else "upper"
        return Smoothness(float(grid[k]), float(np.sqrt(values[k, 1])), bound)
    # parabola through the best point and its neighbours, in log cut-off (equal spacing)
    f0, f1, f2 = values[k - 1 : k + 2, 0]
    if not np.isfinite([f0, f2]).all():
        return Smoothness(float(grid[k]), float(np.sqrt(values[k, 1])))
    denom = f0 - 2.0 * f1 + f2
    shift = 0.5 * (f0 - f2) / denom if denom > 0 else 0.0
    best = float(np.exp(np.log(grid[k]) + shift * np.log(grid[1] / grid[0])))
    value, phi = crit.evaluate(best)
    if value > values[k, 0]:
        best, phi = float(grid[k]), values[k, 1]
    return Smoothness(best, float(np.sqrt(phi)))
