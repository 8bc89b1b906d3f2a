"""GNSS antenna position, with the lever arm: z = INS antenna position - fix, metres N, H, E.

The INS predicts the antenna at ``(lat, lon, h) + C_nb l`` (``l`` the lever arm on body axes,
turned into latitude and longitude by the radii of curvature); the residual is expressed in
metres north, up and east. Its Jacobian with respect to the error state (INS minus true) is
``M + h`` for d phi, 1 for dh, ``(N + h) cos phi`` for d lambda, and ``dC_nb/d alpha_k l``
for the Euler-angle errors. Terms of relative size ``|l| / R`` (the radii's own dependence on
the position) are left out: below 2e-6 for an antenna 12 m away.

Epoch data (:func:`epoch_data`): lat, lon (rad), h (m) of the fix, then its 1-sigma north, up,
east (m); used where the filter has a fix (not inside an outage).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import compiled
from fusion.measurements.point import ATT, LAT, LON, H, Point, attitude_derivatives, has_lever
from fusion.rotation import wrap_pi_one
from fusion.strapdown import _radii_of_sin

#: updated together with the other sources of the GNSS fix (one Joseph update per fix)
GROUP = 0
ROWS = 3
NAMES = ("position/north", "position/up", "position/east")
#: the blocks of the state its H may touch
BLOCKS = ("position", "attitude")


@compiled(inline="always")
def metres(pt: Point) -> tuple[float, float]:
    """Metres per radian of latitude (M + h) and of longitude ((N + h) cos phi) at ``pt``."""
    m_r, n_r = _radii_of_sin(np.sin(pt.pos[0]))
    return m_r + pt.pos[2], (n_r + pt.pos[2]) * np.cos(pt.pos[0])


@compiled
def predict(pt: Point) -> NDArray:
    """The antenna's position predicted by the INS, (3,) [lat rad, lon rad, h m]."""
    out = pt.pos.copy()
    if has_lever(pt):
        rm, rn_c = metres(pt)
        d_n = pt.c_nb @ pt.lever
        out[0] += d_n[0] / rm
        out[1] += d_n[2] / rn_c
        out[2] += d_n[1]
    return out


@compiled
def residual(pt: Point, data: NDArray, z: NDArray) -> None:
    """z (3,) = predicted antenna - fix ``data[:3]`` [lat, lon, h], m north, up, east."""
    rm, rn_c = metres(pt)
    pos_a = predict(pt)
    z[0] = (pos_a[0] - data[0]) * rm
    z[1] = pos_a[2] - data[2]
    z[2] = wrap_pi_one(pos_a[1] - data[1]) * rn_c


@compiled
def jacobian(pt: Point, h: NDArray) -> None:
    """d z / d(error state) into the rows ``h`` (3, n) (zero on entry)."""
    rm, rn_c = metres(pt)
    col = pt.col
    h[0, col[LAT]], h[1, col[H]], h[2, col[LON]] = rm, 1.0, rn_c
    if has_lever(pt):
        dcm = attitude_derivatives(pt)
        for k in range(3):
            for i in range(3):
                h[i, col[ATT + k]] = dcm[k, i] @ pt.lever


@compiled
def noise(data: NDArray, r_factor: float, r: NDArray) -> None:
    """R (3, 3): the fix's 1-sigma ``data[3:6]`` squared, times the tuning's factor."""
    for i in range(3):
        r[i, i] = data[3 + i] ** 2 * r_factor


def epoch_data(ctx) -> tuple[NDArray, NDArray]:
    """(used (S,) bool, data (S, 6)) at the filter epochs of ``ctx``
    (:class:`fusion.measurements.EpochContext`)."""
    g, j = ctx.streams.gnss, ctx.fixes
    return ctx.fix_used, np.concatenate(
        [np.stack([g.lat[j], g.lon[j], g.h[j]], -1), g.sigma_pos[j]], -1
    )
