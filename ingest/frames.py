"""Axis conventions met at the edges of the project, converted to ours.

This is the only module in the project where NED, ENU or forward-right-down appear; everything
else uses the conventions of :mod:`fusion`. All frames here are right-handed and differ from
ours only by the order and sign of their axes, so every conversion is a signed permutation
``T`` (a proper rotation, ``det T = +1``): a vector maps as ``v' = T v`` and a covariance as
``P' = T P T^T``. No interpolation, no scaling, no loss of precision.

Geographic (navigation) frames, all with the origin at the vehicle and the axes along the local
north, east and vertical of the WGS-84 ellipsoid:

``NHE`` (ours)
    (north, up, east). Vectors such as ``v_n`` in :mod:`fusion` are ordered this way.
``NED``
    (north, east, down): the aerospace convention of most INS, FDR and autopilot logs.
    ``N = N``, ``H = -D``, ``E = E``.
``ENU``
    (east, north, up): the geodesy / ROS convention. ``N = N``, ``H = U``, ``E = E``.

Body frames, fixed to the airframe:

``XYZ`` (ours)
    X forward (longitudinal), Y up (normal, towards the canopy), Z right wing (lateral).
    Level at rest an accelerometer triad reads (0, +g, 0).
``FRD``
    (forward, right wing, down): the aerospace body frame of most IMU and recorder exports.
    ``X = F``, ``Y = -D``, ``Z = R``. Level at rest it reads (0, 0, -g); the body rates are
    (p, q, r) = (roll rate, pitch rate, yaw rate).

Attitude angles need no conversion: heading (clockwise from north), pitch (nose up +) and roll
(right wing down +) mean the same in NED/FRD as in NHE/XYZ, because both pairs describe the same
physical axes. In matrix form ``C_nb = T_ned2nhe @ C_ned_frd @ T_xyz2frd`` where ``C_ned_frd``
is the textbook direction-cosine matrix of the same three angles.

Every function accepts array_like input with a trailing axis of 3 and broadcasts over any
leading axes; the output is a new float array. A covariance maps as ``T P T^T`` with the
matrices ``T_*`` below; nothing needs one yet: the logs give per-axis standard deviations,
and those of the MCAP's ENU covariance are permuted by :func:`enu2nhe`, which flips no sign.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Rows say where each output component comes from: row i is output axis i written in the input
# axes. Kept as read-only module constants so the tests can check det = +1 (no handedness flip).
T_NED2NHE: NDArray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(N, E, D) -> (N, H, E): H = -D, E = E."""
T_ENU2NHE: NDArray = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""(E, N, U) -> (N, H, E): N = N, H = U, E = E."""
T_FRD2XYZ: NDArray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(F, R, D) -> (X, Y, Z): X = F, Y = -D, Z = R."""
T_NHE2NED: NDArray = T_NED2NHE.T.copy()
T_NHE2ENU: NDArray = T_ENU2NHE.T.copy()
T_XYZ2FRD: NDArray = T_FRD2XYZ.T.copy()
for _t in (T_NED2NHE, T_ENU2NHE, T_FRD2XYZ, T_NHE2NED, T_NHE2ENU, T_XYZ2FRD):
    _t.setflags(write=False)


def _vectors(v: ArrayLike, t: NDArray) -> NDArray:
    a = np.asarray(v, dtype=float)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"expected vectors with a trailing axis of 3, got shape {a.shape}")
    # v' = T v as an index and a sign rather than a product: exact, and a NaN or infinite
    # component stays in its own axis instead of spreading (0 * inf is NaN).
    source = np.argmax(np.abs(t), axis=1)
    return a[..., source] * t[np.arange(3), source]


def ned2nhe(v: ArrayLike) -> NDArray:
    """(north, east, down) components to (north, up, east); shape (..., 3), any unit."""
    return _vectors(v, T_NED2NHE)


def nhe2ned(v: ArrayLike) -> NDArray:
    """(north, up, east) components to (north, east, down); shape (..., 3), any unit."""
    return _vectors(v, T_NHE2NED)


def enu2nhe(v: ArrayLike) -> NDArray:
    """(east, north, up) components to (north, up, east); shape (..., 3), any unit."""
    return _vectors(v, T_ENU2NHE)


def nhe2enu(v: ArrayLike) -> NDArray:
    """(north, up, east) components to (east, north, up); shape (..., 3), any unit."""
    return _vectors(v, T_NHE2ENU)


def frd2xyz(v: ArrayLike) -> NDArray:
    """Body (forward, right, down) components to ours (forward, up, right); shape (..., 3)."""
    return _vectors(v, T_FRD2XYZ)


def xyz2frd(v: ArrayLike) -> NDArray:
    """Body (forward, up, right) components to (forward, right, down); shape (..., 3)."""
    return _vectors(v, T_XYZ2FRD)
