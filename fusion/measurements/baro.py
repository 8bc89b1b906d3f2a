"""Barometric height with a constant offset: baro = h + b, the offset b a state (``baro_bias``).

The filter removes the offset estimated so far (accumulated in ``Point.acc``), so
``z = h_INS - (baro - b_hat) = dh - (b - b_hat)``: H is +1 for dh and -1 for the residual
offset. Used at every epoch when the filter is configured with ``baro``; GNSS outages do not
affect it.

Epoch data (:func:`epoch_data`): the baro height (m), then its 1-sigma (m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import compiled
from fusion.measurements.point import BARO, H, Point

#: its own update after the GNSS fix's (the baro is read whether or not there is a fix)
GROUP = 1
ROWS = 1
NAMES = ("baro/h",)
BLOCKS = ("position", "baro_bias")


@compiled
def predict(pt: Point) -> NDArray:
    """The baro reading predicted by the INS and the offset estimate, (1,) m."""
    return np.array([pt.pos[2] + pt.acc[BARO]])


@compiled
def residual(pt: Point, data: NDArray, z: NDArray) -> None:
    """z (1,) = h_INS - (baro - offset estimate), m."""
    z[0] = pt.pos[2] - (data[0] - pt.acc[BARO])


@compiled
def jacobian(pt: Point, h: NDArray) -> None:
    """d z / d(error state) into the row ``h`` (1, n) (zero on entry)."""
    h[0, pt.col[H]], h[0, pt.col[BARO]] = 1.0, -1.0


@compiled
def noise(data: NDArray, r_factor: float, r: NDArray) -> None:
    """R (1, 1): the baro's 1-sigma ``data[1]`` squared, times the tuning's factor."""
    r[0, 0] = data[1] ** 2 * r_factor


def epoch_data(ctx) -> tuple[NDArray, NDArray]:
    """(used (S,) bool, data (S, 2)) at the filter epochs of ``ctx``."""
    s_len = len(ctx.fixes)
    if not ctx.config.baro:
        return np.zeros(s_len, bool), np.zeros((s_len, 2))
    b, j = ctx.streams.baro, ctx.fixes
    return np.ones(s_len, bool), np.stack([b.h[j], b.sigma[j]], -1)
