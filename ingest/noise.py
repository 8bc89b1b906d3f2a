"""The noise of each telemetry channel, estimated from the samples themselves.

Why differences
---------------
An aircraft's motion is smooth at the sample spacing of a flight record: over a few seconds
its position is a low-order polynomial in time to within centimetres (a 25 deg banked turn at
240 m/s has a third derivative of position of ~0.6 m/s^3). The k-th difference of equally
spaced samples removes a polynomial of degree < k and multiplies white noise of 1-sigma s by
``sqrt(C(2k, k))`` (the sum of the squared binomial coefficients). So the scale of the k-th
differences, taken robustly (the median absolute deviation, which ignores the few seconds of
manoeuvre, a jump or a stale repeat), estimates s without any fit or smoothing parameter.

Values quantised to a step (ADS-B heights in 25 ft, ground speed in knots, track in degrees)
hold still for several samples at a time, and more than half of their differences can be 0,
so the median says 0. The scale is therefore an RMS of the differences with those beyond
``CLIP`` sigmas left out, iterated from the plain RMS down (the jumps and manoeuvres go, the
held values and the quantisation steps stay): for normal noise it equals the MAD estimate.
A window in which the value does not change at all (a level cruise in 25 ft steps, a held
track) says nothing about the noise, and is left out: the estimate comes from the windows in
which the channel moves.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

#: order of the differences: removes polynomials of degree < 4 (constant jerk) exactly
DIFFERENCE_ORDER = 4
#: differences beyond this many sigmas are not noise (jumps, manoeuvres)
CLIP = 3.5
#: the RMS of a normal distribution clipped at CLIP sigmas, over its sigma
CLIPPED_RMS = math.sqrt(
    math.erf(CLIP / math.sqrt(2.0))
    - 2.0 * CLIP * math.exp(-0.5 * CLIP**2) / math.sqrt(2.0 * math.pi)
)
#: clipping passes (each removes what lies beyond CLIP sigmas of the previous estimate)
CLIP_PASSES = 20
#: steps within this fraction of the median step count as equal (irregular records)
STEP_TOLERANCE = 0.01
#: windows of equal steps needed before an estimate is trusted (fewer: no estimate, NaN)
MIN_WINDOWS = 30


def uniform_windows(t: NDArray, keep: NDArray | None = None, order: int = DIFFERENCE_ORDER):
    """Start indices of the windows of ``order + 1`` consecutive samples at the median step.

    Parameters
    ----------
    t : (n,) s, increasing
    keep : (n,) bool, optional; windows touching a sample with ``keep`` False are left out
    order : difference order

    Returns
    -------
    (m,) int start indices
    """
    n = len(t)
    if n <= order:
        return np.zeros(0, dtype=np.int64)
    dt = np.diff(t)
    step = float(np.median(dt))
    even = np.abs(dt - step) <= STEP_TOLERANCE * step
    if keep is not None:
        even &= keep[:-1] & keep[1:]
    # a window is good when its ``order`` steps are all even: a sliding sum over the steps
    c = np.concatenate([[0], np.cumsum(even)])
    return np.flatnonzero(c[order:] - c[:-order] == order)


def difference_sigma(
    t: NDArray, y: NDArray, keep: NDArray | None = None, order: int = DIFFERENCE_ORDER
) -> float:
    """1-sigma white noise of ``y(t)`` from the robust scale of its ``order``-th differences.

    Parameters
    ----------
    t : (n,) s; y : (n,) samples (any unit; the result is in the same)
    keep : (n,) bool, optional: samples to use (masked ones are skipped)
    order : difference order (default 4)

    Returns
    -------
    float, NaN when fewer than ``MIN_WINDOWS`` windows of equal steps exist
    """
    starts = uniform_windows(t, keep, order)
    window = y[starts[:, None] + np.arange(order + 1)]
    starts = starts[np.any(window != window[:, :1], axis=1)]  # held still: no information
    if starts.size < MIN_WINDOWS:
        return math.nan
    coeffs = np.array([(-1) ** (order - j) * math.comb(order, j) for j in range(order + 1)])
    d = sum(c * y[starts + j] for j, c in enumerate(coeffs))
    return clipped_rms(d) / math.sqrt(math.comb(2 * order, order))


def clipped_rms(d: NDArray) -> float:
    """The 1-sigma of the bulk of ``d`` (zero mean): RMS within ``CLIP`` sigmas, iterated.

    Parameters
    ----------
    d : (m,) values; NaN-free
    """
    sigma = float(np.sqrt(np.mean(d**2)))
    for _ in range(CLIP_PASSES):
        inside = np.abs(d) <= CLIP * sigma
        if not inside.any():
            return 0.0
        new = float(np.sqrt(np.mean(d[inside] ** 2))) / CLIPPED_RMS
        if new >= sigma * (1.0 - 1e-6):
            return new
        sigma = new
    return sigma
