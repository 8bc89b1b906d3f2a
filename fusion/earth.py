"""WGS-84 ellipsoid, normal gravity, Earth and transport rates, on geographic N-H-E axes.

Constants from NIMA TR8350.2 (WGS-84, 3rd ed.). All functions accept scalars or arrays and
broadcast over leading dimensions; vectors come out with a trailing axis of 3 ordered (N, H, E).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

A = 6378137.0  #: semi-major axis, m
F = 1.0 / 298.257223563  #: flattening
E2 = F * (2.0 - F)  #: first eccentricity squared
B = A * (1.0 - F)  #: semi-minor axis, m
RATE = 7.292115e-5  #: Earth rotation rate, rad/s
GM = 3.986004418e14  #: geocentric gravitational constant, m^3/s^2
GAMMA_E = 9.7803253359  #: normal gravity at the equator, m/s^2
GAMMA_P = 9.8321849378  #: normal gravity at the poles, m/s^2
K_SOMIGLIANA = 0.00193185265241  #: Somigliana constant k = b gamma_p / (a gamma_e) - 1 (TR8350.2)
M_GRAV = RATE**2 * A**2 * B / GM  #: omega^2 a^2 b / GM


def principal_radii(lat: ArrayLike) -> tuple[NDArray, NDArray]:
    """Meridian radius M and prime-vertical radius N of curvature, m.

    Parameters
    ----------
    lat : array_like, rad

    Returns
    -------
    M, N : ndarray, m, shape of ``lat``
    """
    return principal_radii_of_sin(np.sin(lat))


def principal_radii_of_sin(sin_lat: ArrayLike) -> tuple[NDArray, NDArray]:
    """:func:`principal_radii` from the sine of the latitude, for code that carries the sine
    along (the strapdown); numba-compilable."""
    s2 = sin_lat**2
    w = 1.0 - E2 * s2
    n = A / np.sqrt(w)
    return n * (1.0 - E2) / w, n


def principal_radii_derivative(lat: ArrayLike) -> tuple[NDArray, NDArray]:
    """dM/dphi and dN/dphi, m/rad."""
    s, c = np.sin(lat), np.cos(lat)
    w = 1.0 - E2 * s * s
    dn = A * E2 * s * c / w**1.5
    dm = 3.0 * A * (1.0 - E2) * E2 * s * c / w**2.5
    return dm, dn


def normal_gravity(lat: ArrayLike, h: ArrayLike) -> NDArray:
    """Magnitude of WGS-84 normal gravity, m/s^2 (Somigliana, with the second-order height term).

    Written with plain arithmetic so that numba can compile it for the strapdown kernel.

    Parameters
    ----------
    lat : array_like, rad
    h : array_like, m above the ellipsoid
    """
    return normal_gravity_of_sin(np.sin(lat), h)


def normal_gravity_of_sin(sin_lat: ArrayLike, h: ArrayLike) -> NDArray:
    """:func:`normal_gravity` from the sine of the latitude (m/s^2; ``h`` m), numba-compilable."""
    s2 = sin_lat**2
    g0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 / A**2 * (h * h))


def normal_gravity_derivative(lat: ArrayLike, h: ArrayLike) -> tuple[NDArray, NDArray]:
    """d|g|/dphi (m/s^2/rad) and d|g|/dh (1/s^2) of :func:`normal_gravity` (numba-compilable)."""
    s, c = np.sin(lat), np.cos(lat)
    s2 = s * s
    w = 1.0 - E2 * s2
    g0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(w)
    dg0 = (
        GAMMA_E
        * 2.0
        * s
        * c
        * (K_SOMIGLIANA / np.sqrt(w) + 0.5 * (1.0 + K_SOMIGLIANA * s2) * E2 / w**1.5)
    )
    hterm = 1.0 - 2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 / A**2 * (h * h)
    dhterm_dlat = 2.0 / A * 4.0 * F * s * c * h
    dhterm_dh = -2.0 / A * (1.0 + F + M_GRAV - 2.0 * F * s2) + 6.0 / A**2 * h
    return dg0 * hterm + g0 * dhterm_dlat, g0 * dhterm_dh


def gravity_n(lat: ArrayLike, h: ArrayLike) -> NDArray:
    """Normal gravity vector on (N, H, E) axes, m/s^2, shape ``(..., 3)``: (0, -|g|, 0)."""
    g = normal_gravity(lat, h)
    out = np.zeros(np.shape(g) + (3,))
    out[..., 1] = -g
    return out


def earth_rate_n(lat: ArrayLike) -> NDArray:
    """Earth rate W_ie on (N, H, E) axes, rad/s, shape ``(..., 3)``."""
    lat = np.asarray(lat, dtype=float)
    out = np.zeros(lat.shape + (3,))
    out[..., 0] = RATE * np.cos(lat)
    out[..., 1] = RATE * np.sin(lat)
    return out


def transport_rate_n(lat: ArrayLike, h: ArrayLike, v_n: ArrayLike) -> NDArray:
    """Transport rate w_en of the geographic frame on (N, H, E) axes, rad/s, shape ``(..., 3)``.

    Parameters
    ----------
    lat : rad
    h : m
    v_n : ground velocity (v_N, v_H, v_E), m/s, shape ``(..., 3)``
    """
    v_n = np.asarray(v_n, dtype=float)
    m, n = principal_radii(lat)
    out = np.empty(v_n.shape)
    out[..., 0] = v_n[..., 2] / (n + h)
    out[..., 1] = v_n[..., 2] * np.tan(lat) / (n + h)
    out[..., 2] = -v_n[..., 0] / (m + h)
    return out


def position_rate(lat: ArrayLike, h: ArrayLike, v_n: ArrayLike) -> NDArray:
    """(d lambda/dt, d phi/dt, dh/dt) in rad/s, rad/s, m/s, shape ``(..., 3)``."""
    v_n = np.asarray(v_n, dtype=float)
    m, n = principal_radii(lat)
    out = np.empty(v_n.shape)
    out[..., 0] = v_n[..., 2] / ((n + h) * np.cos(lat))
    out[..., 1] = v_n[..., 0] / (m + h)
    out[..., 2] = v_n[..., 1]
    return out


def geodetic2ecef(lat: ArrayLike, lon: ArrayLike, h: ArrayLike) -> NDArray:
    """WGS-84 geodetic (rad, rad, m) to Earth-centred Earth-fixed x, y, z (m), ``(..., 3)``."""
    _, n = principal_radii(lat)
    cl = np.cos(lat)
    return np.stack(
        [
            (n + h) * cl * np.cos(lon),
            (n + h) * cl * np.sin(lon),
            (n * (1.0 - E2) + h) * np.sin(lat),
        ],
        axis=-1,
    )


def ecef2geodetic(r: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """ECEF (m, shape ``(..., 3)``) to geodetic latitude, longitude (rad) and height (m).

    Closed-form seed (Bowring) refined by Newton iterations; accurate to < 1 mm and 1e-12 rad
    everywhere, the poles included.
    """
    r = np.asarray(r, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    ep2 = E2 / (1.0 - E2)
    th = np.arctan2(z * A, p * B)
    lat = np.arctan2(z + ep2 * B * np.sin(th) ** 3, p - E2 * A * np.cos(th) ** 3)
    for _ in range(3):
        _, n = principal_radii(lat)
        h = np.where(
            np.abs(np.cos(lat)) > 1e-2,
            p / np.maximum(np.abs(np.cos(lat)), 1e-300) - n,
            np.abs(z) / np.maximum(np.abs(np.sin(lat)), 1e-300) - n * (1.0 - E2),
        )
        lat = np.arctan2(z, p * (1.0 - E2 * n / (n + h)))
    _, n = principal_radii(lat)
    h = np.where(
        np.abs(np.cos(lat)) > 1e-2,
        p / np.maximum(np.abs(np.cos(lat)), 1e-300) - n,
        np.abs(z) / np.maximum(np.abs(np.sin(lat)), 1e-300) - n * (1.0 - E2),
    )
    return lat, lon, h
