"""Is the reconstructed motion one an aircraft can fly, and does it stay on the recorded track?

The figures are those a flight-test engineer looks at first: the specific force on each body
axis (X forward, Y up, Z right wing) and the roll rate, each averaged over 1 s (a manoeuvre
lasts longer than a second, a noise spike does not), their extremes over the whole record,
edges included; the largest load factor (|f| / g of the 1 s mean); and the horizontal
distance of the reconstruction from the recorded positions at the sample times (median and
95th percentile). :data:`TRANSPORT` is a transport aircraft in normal operation (take-off
roll ~0.3 g, braking ~0.4 g, climb adding g sin(theta); coordinated turns keep the lateral
force near 0, taxi turns ~0.15 g; 30 deg of bank 1.15 g, turbulence +-0.2 g; roll rate at most
~15 deg/s; FAR 25.337's 2.5 g limit load). A profile may declare its own (``[envelope]``,
e.g. aerobatic or UAV); :func:`verdict` says ``inside`` or ``outside: ...`` naming each figure
beyond its limit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from foundation.units import FACTORS, STANDARD_GRAVITY
from fusion import earth
from fusion.profile import TRANSPORT, Envelope
from fusion.rotation import wrap_pi
from ingest.trajectory import Trajectory

#: the 1 s means slide in steps of this length (s): each step's mean specific force and rate
#: are its velocity and angle increments over its length (Gauss-Legendre, as the IMU's), so
#: a 1 s mean is exact whatever the step; the step only sets where the windows may start
MEAN_STEP_S = 0.2
#: averaging window of the specific force and the roll rate (s)
MEAN_WINDOW_S = 1.0


@dataclass(frozen=True)
class Figures:
    """What the reconstruction does, in the units of :class:`Envelope`.

    forward_g, right_g, up_g : (min, max) of the 1 s mean specific force per body axis, g
    roll_rate_dps : largest |1 s mean roll rate|, deg/s
    load_factor_g : largest |1 s mean specific force| / g
    track_median_m, track_p95_m : horizontal distance from the recorded positions, m
    """

    forward_g: tuple[float, float]
    right_g: tuple[float, float]
    up_g: tuple[float, float]
    roll_rate_dps: float
    load_factor_g: float
    track_median_m: float
    track_p95_m: float

    def as_dict(self) -> dict[str, object]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _moving_mean(x: NDArray, k: int) -> NDArray:
    """Means of ``x`` (n, ...) over every window of ``k`` consecutive samples."""
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])
    return (c[k:] - c[:-k]) / k


def measure(traj: Trajectory, t: NDArray, lat: NDArray, lon: NDArray) -> Figures:
    """The figures of ``traj`` against the recorded positions ``lat, lon`` (rad) at ``t`` (s).

    Parameters
    ----------
    traj : the reconstructed motion
    t : (n,) s; lat, lon : (n,) rad, the recorded positions (all of them, masked ones too:
        the question is how far the reconstruction lies from what was recorded)
    """
    t0, t1 = traj.span
    grid = t0 + MEAN_STEP_S * np.arange(int(np.floor((t1 - t0) / MEAN_STEP_S + 1e-9)) + 1)
    dtheta, dvel = traj.increments(grid)
    k = min(max(int(round(MEAN_WINDOW_S / MEAN_STEP_S)), 1), len(dvel))
    f1 = _moving_mean(dvel, k) / (MEAN_STEP_S * STANDARD_GRAVITY)
    roll = np.abs(_moving_mean(dtheta[:, 0], k)) / (MEAN_STEP_S * FACTORS["deg/s"])
    inside = (t >= t0) & (t <= t1)
    mo = traj.at(t[inside])
    m, n = earth.principal_radii(lat[inside])
    d_n = (mo.lat - lat[inside]) * (m + mo.h)
    d_e = wrap_pi(mo.lon - lon[inside]) * (n + mo.h) * np.cos(lat[inside])
    dist = np.hypot(d_n, d_e)

    def span(a: NDArray) -> tuple[float, float]:
        return float(a.min()), float(a.max())

    return Figures(
        forward_g=span(f1[:, 0]),
        right_g=span(f1[:, 2]),
        up_g=span(f1[:, 1]),
        roll_rate_dps=float(roll.max()),
        load_factor_g=float(np.linalg.norm(f1, axis=1).max()),
        track_median_m=float(np.median(dist)),
        track_p95_m=float(np.percentile(dist, 95)),
    )


def verdict(fig: Figures, env: Envelope = TRANSPORT) -> str:
    """``"inside"`` or ``"outside: "`` followed by every figure beyond its limit."""
    out = []
    for axis in ("forward", "right", "up"):
        (lo, hi), (a, b) = getattr(env, f"{axis}_g"), getattr(fig, f"{axis}_g")
        if a < lo or b > hi:
            out.append(f"{axis} {a:+.2f}..{b:+.2f} g beyond [{lo:+.2f}, {hi:+.2f}] g")
    if fig.roll_rate_dps > env.roll_rate_dps:
        out.append(f"roll rate {fig.roll_rate_dps:.1f} deg/s > {env.roll_rate_dps:g} deg/s")
    if fig.load_factor_g > env.load_factor_g:
        out.append(f"load factor {fig.load_factor_g:.2f} g > {env.load_factor_g:g} g")
    if fig.track_median_m > env.track_median_m:
        out.append(f"median {fig.track_median_m:.0f} m > {env.track_median_m:g} m off track")
    if fig.track_p95_m > env.track_p95_m:
        out.append(f"95th percentile {fig.track_p95_m:.0f} m > {env.track_p95_m:g} m off track")
    return "inside" if not out else "outside: " + "; ".join(out)
