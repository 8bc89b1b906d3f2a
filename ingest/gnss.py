"""GNSS fixes of the antenna and barometric height, from the consistent motion.

The antenna sits at ``lever_arm_b`` (body axes) from the IMU, so its position is
``r + C_nb l`` and its velocity ``v + C_nb (w_nb_b x l)``. Noise is white, Gaussian, with the
profile's sigmas; the baro adds a constant offset drawn per run. No outages here: they belong
to the fusion stage.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.profile import Profile
from fusion.rotation import euler2mat, euler_rate_to_body_rate, wrap_pi
from fusion.streams import BaroStream, GnssStream
from ingest.trajectory import Trajectory


def antenna_offset_n(lat: NDArray, h: NDArray, c_nb: NDArray, lever_arm_b: NDArray):
    """(d lat, d lon, d h) in rad, rad, m of the antenna from the IMU; arrays of ``lat``'s shape."""
    d_n = c_nb @ lever_arm_b
    m, n = earth.principal_radii(lat)
    return d_n[..., 0] / (m + h), d_n[..., 2] / ((n + h) * np.cos(lat)), d_n[..., 1]


def simulate_gnss(
    traj: Trajectory, profile: Profile, rng: np.random.Generator
) -> tuple[GnssStream, BaroStream, float]:
    """Fixes at ``profile.gnss_rate_hz`` over the trajectory's span, baro at the same times, and
    the baro's drawn constant offset (m)."""
    t0, t1 = traj.span
    step = 1.0 / profile.gnss_rate_hz
    t = t0 + step * np.arange(int(np.floor((t1 - t0) / step + 1e-9)) + 1)
    mo = traj.at(t)
    c_nb = euler2mat(mo.euler)
    d_lat, d_lon, d_h = antenna_offset_n(mo.lat, mo.h, c_nb, profile.lever_arm_b)
    w_nb = euler_rate_to_body_rate(mo.euler, mo.euler_rate)
    v_ant = mo.v_n + np.einsum("kij,kj->ki", c_nb, np.cross(w_nb, profile.lever_arm_b))
    m, n = earth.principal_radii(mo.lat)
    noise = rng.normal(0.0, 1.0, (len(t), 3)) * profile.gnss_sigma_pos
    lat = mo.lat + d_lat + noise[:, 0] / (m + mo.h)
    lon = mo.lon + d_lon + noise[:, 2] / ((n + mo.h) * np.cos(mo.lat))
    h = mo.h + d_h + noise[:, 1]
    v = v_ant + rng.normal(0.0, profile.gnss_sigma_vel, (len(t), 3))
    gnss = GnssStream(
        t=t,
        lat=lat,
        lon=wrap_pi(lon),
        h=h,
        v_n=v,
        sigma_pos=np.broadcast_to(profile.gnss_sigma_pos, (len(t), 3)).copy(),
        sigma_vel=np.full((len(t), 3), profile.gnss_sigma_vel),
    )
    baro_offset = rng.normal(0.0, profile.baro_bias) if profile.baro_bias > 0 else 0.0
    baro = BaroStream(
        t=t.copy(),
        h=mo.h + baro_offset + rng.normal(0.0, profile.baro_noise, len(t)),
        sigma=np.full(len(t), profile.baro_noise),
    )
    return gnss, baro, float(baro_offset)
