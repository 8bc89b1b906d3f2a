"""GNSS antenna velocity, with the lever arm: z = INS antenna velocity - fix, m/s on N, H, E.

The antenna moves at ``v_n + C_nb (w_nb x l)`` with ``w_nb = w_ib - C_nb^T (W_ie + w_en)``.
The Jacobian is I for the velocity errors and ``dC_nb/d alpha_k (w_nb x l)`` for the
Euler-angle errors, ``w_nb`` held at its value at the INS solution: the terms through ``w_nb``'s
own dependence on attitude, position and velocity are of size ``|W_ie + w_en| |l|`` (1e-3 m/s
per rad for an antenna 12 m away) and are left out (``tests/test_measurements.py`` bounds
them against finite differences).

Epoch data (:func:`epoch_data`): v_N, v_H, v_E of the fix (m/s), then their 1-sigma (m/s).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import compiled
from fusion.measurements.point import ATT, VEL, Point, arm_rate, attitude_derivatives, has_lever

GROUP = 0
ROWS = 3
NAMES = ("velocity/north", "velocity/up", "velocity/east")
BLOCKS = ("velocity", "attitude")


@compiled
def predict(pt: Point) -> NDArray:
    """The antenna's velocity predicted by the INS, (3,) m/s on (N, H, E)."""
    out = pt.vel.copy()
    if has_lever(pt):
        d_v = pt.c_nb @ arm_rate(pt)
        for i in range(3):
            out[i] += d_v[i]
    return out


@compiled
def residual(pt: Point, data: NDArray, z: NDArray) -> None:
    """z (3,) = predicted antenna velocity - fix ``data[:3]``, m/s."""
    vel_a = predict(pt)
    for i in range(3):
        z[i] = vel_a[i] - data[i]


@compiled
def jacobian(pt: Point, h: NDArray) -> None:
    """d z / d(error state) into the rows ``h`` (3, n) (zero on entry)."""
    col = pt.col
    for i in range(3):
        h[i, col[VEL + i]] = 1.0
    if has_lever(pt):
        dcm = attitude_derivatives(pt)
        rate = arm_rate(pt)
        for k in range(3):
            for i in range(3):
                h[i, col[ATT + k]] = dcm[k, i] @ rate


@compiled
def noise(data: NDArray, r_factor: float, r: NDArray) -> None:
    """R (3, 3): the fix's 1-sigma ``data[3:6]`` squared, times the tuning's factor."""
    for i in range(3):
        r[i, i] = data[3 + i] ** 2 * r_factor


def epoch_data(ctx) -> tuple[NDArray, NDArray]:
    """(used (S,) bool, data (S, 6)) at the filter epochs of ``ctx``."""
    g, j = ctx.streams.gnss, ctx.fixes
    return ctx.fix_used, np.concatenate([g.v_n[j], g.sigma_vel[j]], -1)
