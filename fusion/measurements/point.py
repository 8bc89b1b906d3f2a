"""What every measurement model sees at a filter step: the linearisation point, by name.

:class:`Point` is a named tuple (numba compiles functions of it like functions of a struct):
the INS solution before feedback, the step's mean corrected body rate, the antenna lever arm,
the accumulated instrument corrections over the full layout, and where each full-layout state
sits in the filter's own layout (``col``, -1 for a state the filter does not carry). A model
finds a state by name through the constants below, taken from :mod:`fusion.states`; it never
uses a bare index.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import L, _euler_blocks, compiled
from fusion.rotation import euler2mat
from fusion.states import Layout
from fusion.strapdown import _w_in

#: full-layout index of the states the models use (``Point.col[LAT]`` is the filter's column)
LON, LAT, H = L.pos("position", "lon"), L.pos("position", "lat"), L.pos("position", "h")
VEL = L.index["velocity"].start
ATT = L.index["attitude"].start
BARO = L.pos("baro_bias", "h")


class Point(NamedTuple):
    """The linearisation point of one filter step.

    pos (3,) [lat rad, lon rad, h m]; vel (3,) m/s on (N, H, E); c_nb (3, 3); euler (3,) rad
    (of ``c_nb``); w_ib (3,) rad/s, the step's mean corrected body rate; lever (3,) m, the
    antenna from the IMU on body axes; acc (N,) the accumulated instrument corrections over the
    full layout ``L``; col (N,) int, the filter column of each full-layout state or -1.
    """

    pos: NDArray
    vel: NDArray
    c_nb: NDArray
    euler: NDArray
    w_ib: NDArray
    lever: NDArray
    acc: NDArray
    col: NDArray


def columns(layout: Layout) -> NDArray:
    """``Point.col`` for a filter layout: (N,) int, the layout's index of each state of ``L``."""
    col = np.full(L.size, -1, dtype=np.int64)
    for block in layout.blocks:
        col[L.index[block]] = np.arange(layout.index[block].start, layout.index[block].stop)
    return col


def point(
    lat: float,
    lon: float,
    h: float,
    v_n: NDArray,
    euler: NDArray,
    w_ib_b: NDArray,
    lever_arm_b: NDArray,
    layout: Layout,
    acc: NDArray | None = None,
) -> Point:
    """A :class:`Point` from plain values (for batched use and tests): C_nb from ``euler``."""
    euler = np.asarray(euler, dtype=float)
    return Point(
        np.array([lat, lon, h], dtype=float),
        np.asarray(v_n, dtype=float).copy(),
        euler2mat(euler),
        euler.copy(),
        np.asarray(w_ib_b, dtype=float).copy(),
        np.asarray(lever_arm_b, dtype=float).copy(),
        np.zeros(L.size) if acc is None else np.asarray(acc, dtype=float),
        columns(layout),
    )


# inlined, as gnss_position.metres: a call passes the point's eight arrays, each reference
# counted on the way in and out (atomic operations; 15 % of the 15-state filter's time)
@compiled(inline="always")
def has_lever(pt: Point) -> bool:
    """Whether the antenna is away from the IMU (the lever-arm terms are skipped otherwise)."""
    return pt.lever[0] != 0.0 or pt.lever[1] != 0.0 or pt.lever[2] != 0.0


@compiled
def arm_rate(pt: Point) -> NDArray:
    """``w_nb x lever``, m/s on body axes: the antenna's velocity relative to the IMU, with
    ``w_nb = w_ib - C_nb^T (W_ie + w_en)`` the body rate relative to the geographic frame."""
    w_ie, w_en = np.empty(3), np.empty(3)
    _w_in(np.sin(pt.pos[0]), np.cos(pt.pos[0]), pt.pos[2], pt.vel, w_ie, w_en)
    w_nb = np.empty(3)
    for i in range(3):
        w_nb[i] = pt.w_ib[i]
        for j in range(3):
            w_nb[i] -= pt.c_nb[j, i] * (w_ie[j] + w_en[j])
    lv = pt.lever
    return np.array(
        [
            w_nb[1] * lv[2] - w_nb[2] * lv[1],
            w_nb[2] * lv[0] - w_nb[0] * lv[2],
            w_nb[0] * lv[1] - w_nb[1] * lv[0],
        ]
    )


@compiled
def attitude_derivatives(pt: Point) -> NDArray:
    """dC_nb/d(psi, theta, gamma) at ``pt.euler``, (3, 3, 3), the first axis the angle."""
    c, dc, e, de = np.empty((3, 3)), np.empty((3, 3, 3)), np.empty((3, 3)), np.empty((3, 3, 3))
    e1 = pt.euler
    _euler_blocks(e1[0], e1[1], e1[2], c, dc, e, de)
    return dc
