"""Do the channels of a track agree with each other? Before any fit.

A track records the same motion several times over: positions, their rate of change as ground
speed, track and vertical rate, and perhaps the attitude. Where they disagree, one of them is
wrong, and which one is decided by agreement with the others, as the consistency filter of the
``traffic`` library does between two samples ``dt`` apart: the recorded track within a turn
rate times ``dt`` of the bearing between the positions, the distance within 10 % of the mean
ground speed times ``dt``, the height change within 500 ft/min times ``dt`` of the mean
vertical rate. Written here, not imported (``traffic`` cannot be installed beside pandas 3):

* **Stale repeats.** A value held bit for bit while the motion says it should have moved (a
  receiver repeating its last latitude while the ground speed and the other coordinate go on):
  the held samples after the first are masked where the velocity (or, without one, the
  channel's own change across the hold) moves it by more than ``STALE_SIGMAS`` sigmas.
* **Whole channels.** Over windows of ``WINDOW_S`` the tests above are applied to every channel
  pair that can be compared. A channel that fails more than ``CONTRADICTS`` of its windows
  against a witness that itself agrees with another channel is wrong: it is dropped with a
  warning and the motion comes from the channels that agree (the track when the positions move
  elsewhere and their distances match the ground speed; the recorded heading when it is far
  from both the track and the bearing). Positions are never dropped: when they are the channel
  that disagrees with everything, nothing consistent remains and the input is refused.
* **Stale velocity.** A velocity message held bit for bit while the kept positions leave its
  straight line by more than the noise and ``STALE_ACCEL_MPS2`` explain.
* **Jumps** (positions off the motion for one sample or a few): against the path the velocity
  integrates to, before any fit (:func:`offset_jumps`); what is left is found from the
  residuals of a first fit (:mod:`ingest.reconstruction`).

Every mask is reported by channel, kind and time range (:class:`Masked`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from foundation.units import FACTORS, STANDARD_GRAVITY
from fusion import earth
from fusion.rotation import wrap_pi

#: a held value is stale once the motion moves it this many noise sigmas away
STALE_SIGMAS = 4.0
#: a held velocity hides accelerations up to this (m/s^2, ~0.1 g: a held message over a few
#: seconds of gentle manoeuvre, or a velocity quantised coarser than its change) before the
#: positions' departure from its straight line counts against it
STALE_ACCEL_MPS2 = 1.0
#: the comparison windows of whole channels (s)
WINDOW_S = 10.0
#: a channel failing more than this share of its windows contradicts its witness
CONTRADICTS = 0.3
#: a channel supports the positions against another only when it agrees clearly (at most
#: this share failing): a lat/lon swap leaves the recorded heading "agreeing" with the mirrored
#: path in ~70 % of an airliner's windows, which must not outvote track and heading together
SUPPORTS = 0.15
#: windows needed before a channel is judged (fewer: it is kept as it is)
MIN_WINDOWS = 10
#: below this ground speed the track and the bearing are undefined (m/s)
MOVING_SPEED_MPS = 30.0
#: traffic's tolerances: distance within 10 % of speed x dt; the track within 1.5 deg/s x dt of
#: the bearing (its allowance in turns); the height within 500 ft/min x dt of the vertical rate
DISTANCE_SHARE = 0.1
TURN_ALLOWANCE_RPS = 1.5 * FACTORS["deg"]
CLIMB_ALLOWANCE_MPS = 500.0 * FACTORS["ft/min"]
#: noise sigmas added to every tolerance (a test is about the motion, not the noise)
NOISE_SIGMAS = 4.0
#: a displacement's bearing counts once it is this many times its noise (then it is known to
#: a tenth of a radian)
BEARING_NOISE_MULTIPLE = 10.0
#: heading vs track: crab and magnetic variation stay inside (as ingest.telemetry checks)
HEADING_ALLOWANCE_RAD = math.radians(30.0)
#: pitch vs flight-path angle (angle of attack) and roll vs a coordinated turn's roll
PITCH_ALLOWANCE_RAD = math.radians(15.0)
ROLL_ALLOWANCE_RAD = math.radians(15.0)
#: recorded specific force and rate against those of the motion the positions describe, as
#: 10 s means: turbulence and vibration average out, a wrong axis, sign or unit does not
FORCE_ALLOWANCE_MPS2 = 0.1 * STANDARD_GRAVITY
RATE_ALLOWANCE_RPS = 1.0 * FACTORS["deg"]
#: the channels that can vouch for (or against) the horizontal positions
HORIZONTAL_WITNESSES = ("ground speed", "track", "heading")
#: running-median window (samples) of the positions-minus-integrated-velocity offset
OFFSET_WINDOW = 11
#: share of each step's distance the offset may wander by without being a jump: trapezoids
#: over 1 s steps of a turning aircraft's velocity miss the arc by ~0.2 % of the step
OFFSET_SHARE = 0.02


@dataclass(frozen=True)
class Masked:
    """A range of samples of one channel left out of the fit.

    channel : "latitude", "longitude", "height", "horizontal velocity" or "vertical speed"
    kind : "stale repeat" or "jump"
    t0_s, t1_s : first and last masked sample (s from the first sample)
    line0, line1 : their CSV lines; samples : how many were masked in the range
    """

    channel: str
    kind: str
    t0_s: float
    t1_s: float
    line0: int
    line1: int
    samples: int

    def span(self) -> str:
        """The time range, ``"1969"`` or ``"1969-1974"`` (s)."""
        if self.t0_s == self.t1_s:
            return f"{self.t0_s:.0f}"
        return f"{self.t0_s:.0f}-{self.t1_s:.0f}"


@dataclass
class Agreement:
    """One comparison of two channels over windows: how many windows failed of how many."""

    channel: str
    witness: str
    failed: int
    windows: int

    @property
    def share(self) -> float:
        return self.failed / self.windows if self.windows else 0.0

    @property
    def judged(self) -> bool:
        return self.windows >= MIN_WINDOWS

    @property
    def agrees(self) -> bool:
        return not self.judged or self.share <= CONTRADICTS


@dataclass
class Channels:
    """The track's channels in local metres and their masks.

    north, east, up : (n,) m along the path from the first sample (each step in its local
    level frame); speed, track, climb : (n,) m/s, rad, m/s
    from the velocity (None without one); euler : (n, 3) rad or None
    raw : the latitude, longitude and height as read (a repeat is a repeat of these, not of
    the metres, which move with the height through the radius)
    keep : (n,) bool per channel name of :class:`Masked` (True = fitted)
    """

    t: NDArray
    line: NDArray
    north: NDArray
    east: NDArray
    up: NDArray
    speed: NDArray | None
    track: NDArray | None
    climb: NDArray | None
    euler: NDArray | None
    raw: dict[str, NDArray] = field(default_factory=dict)
    keep: dict[str, NDArray] = field(default_factory=dict)
    masked: list[Masked] = field(default_factory=list)
    agreements: list[Agreement] = field(default_factory=list)
    dropped: dict[str, str] = field(default_factory=dict)


def local_channels(
    t: NDArray,
    line: NDArray,
    lat: NDArray,
    lon: NDArray,
    h: NDArray,
    v_n: NDArray | None,
    euler: NDArray | None,
) -> Channels:
    """Positions as local north/east/up metres and the velocity as speed, track and climb."""
    # each step in the local level frame of its midpoint, summed: a path length along north
    # and east, whose differences are displacements wherever the aircraft is (a longitude
    # difference times the local cos(lat) would add the meridians' convergence to them)
    m, n = earth.principal_radii(lat)
    r_n, r_e = m + h, (n + h) * np.cos(lat)
    north = np.concatenate([[0.0], np.cumsum(np.diff(lat) * 0.5 * (r_n[1:] + r_n[:-1]))])
    east = np.concatenate([[0.0], np.cumsum(wrap_pi(np.diff(lon)) * 0.5 * (r_e[1:] + r_e[:-1]))])
    speed = track = climb = None
    if v_n is not None:
        speed = np.hypot(v_n[:, 0], v_n[:, 2])
        track = np.arctan2(v_n[:, 2], v_n[:, 0])
        climb = v_n[:, 1]
    ones = np.ones(len(t), dtype=bool)
    keep = {c: ones.copy() for c in ("latitude", "longitude", "height")}
    if v_n is not None:
        keep |= {"horizontal velocity": ones.copy(), "vertical speed": ones.copy()}
    return Channels(t, line, north, east, up=h - h[0], speed=speed, track=track, climb=climb,
                    euler=euler, raw={"latitude": lat, "longitude": lon, "height": h},
                    keep=keep)  # fmt: skip


def integral(t: NDArray, x: NDArray) -> NDArray:
    """Running integral of ``x(t)`` (n,) from ``t[0]`` by trapezoids, (n,)."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])


def _ranges(mask: NDArray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def record(ch: Channels, channel: str, kind: str, mask: NDArray) -> None:
    """Mask ``mask`` in ``channel`` and list its ranges as :class:`Masked`."""
    new = mask & ch.keep[channel]
    ch.keep[channel] &= ~mask
    for a, b in _ranges(new):
        ch.masked.append(
            Masked(
                channel,
                kind,
                float(ch.t[a]),
                float(ch.t[b]),
                int(ch.line[a]),
                int(ch.line[b]),
                int(b - a + 1),
            )  # fmt: skip
        )


def stale_repeats(
    t: NDArray, raw: NDArray, y: NDArray, rate: NDArray | None, sigma: float
) -> NDArray:
    """Held samples of ``y`` (m) that the motion should have moved: (n,) bool.

    Parameters
    ----------
    t : (n,) s; raw : (n,) the channel as read (held = equal to the sample before, bit for
        bit); y : (n,) m, the same in metres
    rate : (n,) m/s, the rate of ``y`` the other channels give (velocity), or None: then the
        rate across each hold is the channel's own change to the next new value
    sigma : m, the channel's noise
    """
    held = np.r_[False, raw[1:] == raw[:-1]]
    out = np.zeros(len(y), dtype=bool)
    if not held.any():
        return out
    if rate is not None:
        moved = integral(t, rate)
    for a, b in _ranges(held):
        start = a - 1  # the first sample of the held value is a real one
        idx = np.arange(a, b + 1)
        if rate is not None:
            expected = np.abs(moved[idx] - moved[start])
        elif b + 1 < len(y):
            slope = (y[b + 1] - y[start]) / (t[b + 1] - t[start])
            expected = np.abs(slope * (t[idx] - t[start]))
        else:
            continue
        out[idx] = expected > STALE_SIGMAS * sigma * math.sqrt(2.0)
    return out


def stale_velocity(
    t: NDArray, v: NDArray, pos: NDArray, keep: NDArray, sigma_pos: float, sigma_vel: float
) -> NDArray:
    """Held velocity samples that the positions contradict: (n,) bool.

    A velocity (n, k) held bit for bit (every component: the whole message repeated) claims
    the positions (n, k) m moved by ``v * dt`` since the hold began; a held sample whose
    positions moved otherwise by more than ``STALE_SIGMAS`` sigmas of that comparison
    (both positions' noise and the velocity's over the time held) plus what an acceleration of
    ``STALE_ACCEL_MPS2`` explains is stale. Only positions
    that are themselves kept (``keep`` (n,) bool) can accuse a velocity.
    """
    held = np.r_[False, np.all(v[1:] == v[:-1], axis=1)]
    out = np.zeros(len(t), dtype=bool)
    for a, b in _ranges(held):
        start, idx = a - 1, np.arange(a, b + 1)
        dt = t[idx] - t[start]
        claimed = v[start][None, :] * dt[:, None]
        moved = pos[idx] - pos[start][None, :]
        off = np.linalg.norm(moved - claimed, axis=1)
        tol = STALE_SIGMAS * np.sqrt(2.0 * sigma_pos**2 + (sigma_vel * dt) ** 2)
        tol = tol + 0.5 * STALE_ACCEL_MPS2 * dt**2
        out[idx] = (off > tol) & keep[idx] & keep[start]
    return out


def mask_stale(ch: Channels, sigma: dict[str, float]) -> None:
    """Mask the stale repeats of the three coordinates (:func:`stale_repeats`), judged by the
    velocity where there is one."""
    if ch.speed is not None:
        rates = (ch.speed * np.cos(ch.track), ch.speed * np.sin(ch.track), ch.climb)
    else:
        rates = (None, None, None)
    coords = (("latitude", ch.north), ("longitude", ch.east), ("height", ch.up))
    for (name, y), rate in zip(coords, rates, strict=True):
        held = stale_repeats(ch.t, ch.raw[name], y, rate, sigma[name])
        record(ch, name, "stale repeat", held)


def mask_stale_velocity(ch: Channels, sigma: dict[str, float], inactive: set[str]) -> None:
    """Mask the stale repeats of the velocity (:func:`stale_velocity`), judged by the
    positions that are left after their own stale repeats and jumps are masked.

    The velocity's sigma there is its disagreement with the positions' rate over
    ``WINDOW_S`` windows, where that is larger than its noise: a recorder's velocity that is
    a few tenths of a m/s off its positions' rate (the bundled flight's) is not stale when it
    holds still in steady flight.
    """
    if ch.speed is None:
        return
    vn, ve = ch.speed * np.cos(ch.track), ch.speed * np.sin(ch.track)
    if "horizontal velocity" not in inactive:
        keep = ch.keep["latitude"] & ch.keep["longitude"]
        pos = np.column_stack([ch.north, ch.east])
        sigma_h = math.hypot(sigma["latitude"], sigma["longitude"])
        sigma_v = max(
            math.hypot(sigma["v_north"], sigma["v_east"]),
            _rate_disagreement(ch, keep & ch.keep["horizontal velocity"], pos, (vn, ve)),
        )
        held = stale_velocity(ch.t, np.column_stack([vn, ve]), pos, keep, sigma_h, sigma_v)
        record(ch, "horizontal velocity", "stale repeat", held)
    if "vertical speed" not in inactive:
        keep, up = ch.keep["height"], ch.up[:, None]
        sigma_v = max(
            sigma["v_up"], _rate_disagreement(ch, keep & ch.keep["vertical speed"], up, (ch.climb,))
        )
        held = stale_velocity(ch.t, ch.climb[:, None], up, keep, sigma["height"], sigma_v)
        record(ch, "vertical speed", "stale repeat", held)


def _rate_disagreement(ch: Channels, keep: NDArray, pos: NDArray, rates: tuple) -> float:
    """Robust 1-sigma (m/s, per component) of the positions' mean rate over ``WINDOW_S``
    windows minus the velocity's mean over the same window."""
    from ingest.noise import clipped_rms

    i, j = _windows(ch, keep)
    if i.size < MIN_WINDOWS:
        return 0.0
    dt = ch.t[j] - ch.t[i]
    d = [(pos[j, k] - pos[i, k]) / dt - _mean(ch.t, r, i, j) for k, r in enumerate(rates)]
    return clipped_rms(np.concatenate(d))


def offset_jumps(
    t: NDArray, y: NDArray, rate: NDArray, sigma: float, keep: NDArray, sigmas: float
) -> NDArray:
    """Samples of ``y`` (m) off the motion the velocity describes: (n,) bool.

    ``y - integral(rate)`` is the position's offset from the path the velocity integrates to:
    noise plus a slow drift (velocity bias, latency). A jump of the position, for one sample or
    a few (fewer than half of ``OFFSET_WINDOW``), stands out from its running median by more
    than ``sigmas`` times the offset's own robust scale (at least ``sigma``) plus
    ``OFFSET_SHARE`` of the step's distance. Before any fit, so that a jump cannot pull the fit
    onto its neighbours.
    """
    from numpy.lib.stride_tricks import sliding_window_view

    from ingest.noise import clipped_rms

    moved = integral(t, rate)
    off = np.where(keep, y - moved, np.nan)
    half = OFFSET_WINDOW // 2
    if len(t) < OFFSET_WINDOW:
        return np.zeros(len(t), dtype=bool)
    padded = np.pad(off, half, mode="edge")
    with warnings.catch_warnings():  # an all-masked window has no median: NaN, not a jump
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(sliding_window_view(padded, OFFSET_WINDOW), axis=1)
    dev = off - med
    ok = keep & np.isfinite(dev)
    scale = max(sigma, clipped_rms(dev[ok])) if ok.any() else sigma
    step = np.abs(rate) * np.gradient(t)
    return ok & (np.abs(dev) > sigmas * scale + OFFSET_SHARE * step)


def _windows(ch: Channels, keep: NDArray) -> tuple[NDArray, NDArray]:
    """Index pairs (i, j) of kept samples about ``WINDOW_S`` apart, end to end."""
    idx = np.flatnonzero(keep)
    if idx.size < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ends = np.searchsorted(ch.t[idx], ch.t[idx] + WINDOW_S)
    i, out_i, out_j = 0, [], []
    while i < idx.size and ends[i] < idx.size:  # one step per window, not per sample
        out_i.append(idx[i])
        out_j.append(idx[ends[i]])
        i = ends[i]
    return np.array(out_i, dtype=np.int64), np.array(out_j, dtype=np.int64)


def _mean(t: NDArray, x: NDArray, i: NDArray, j: NDArray) -> NDArray:
    """Time mean of ``x`` between samples ``i`` and ``j`` (trapezoids)."""
    c = integral(t, x)
    return (c[j] - c[i]) / (t[j] - t[i])


def agreements(ch: Channels, sigma: dict[str, float]) -> list[Agreement]:
    """Every channel pair the record allows compared over ``WINDOW_S`` windows."""
    out: list[Agreement] = []
    keep_h = ch.keep["latitude"] & ch.keep["longitude"]
    noise_h = NOISE_SIGMAS * math.sqrt(2.0) * math.hypot(sigma["latitude"], sigma["longitude"])
    if ch.speed is not None:
        i, j = _windows(ch, keep_h & ch.keep["horizontal velocity"])
        dt = ch.t[j] - ch.t[i]
        dn, de = ch.north[j] - ch.north[i], ch.east[j] - ch.east[i]
        dist = np.hypot(dn, de)
        gs = _mean(ch.t, ch.speed, i, j)
        ok = np.abs(dist - gs * dt) <= DISTANCE_SHARE * gs * dt + noise_h
        out.append(Agreement("ground speed", "positions", int(np.sum(~ok)), int(ok.size)))
        moving = (gs > MOVING_SPEED_MPS) & (dist > BEARING_NOISE_MULTIPLE * noise_h)
        vn = _mean(ch.t, ch.speed * np.cos(ch.track), i, j)
        ve = _mean(ch.t, ch.speed * np.sin(ch.track), i, j)
        off = np.abs(wrap_pi(np.arctan2(de, dn) - np.arctan2(ve, vn)))
        tol = TURN_ALLOWANCE_RPS * dt + np.arctan2(noise_h, dist)
        bad = moving & (off > tol)
        out.append(Agreement("track", "positions", int(np.sum(bad)), int(np.sum(moving))))
        i, j = _windows(ch, ch.keep["height"] & ch.keep["vertical speed"])
        dt = ch.t[j] - ch.t[i]
        vs = _mean(ch.t, ch.climb, i, j)
        tol = CLIMB_ALLOWANCE_MPS * dt + NOISE_SIGMAS * math.sqrt(2.0) * sigma["height"]
        bad = np.abs(ch.up[j] - ch.up[i] - vs * dt) > tol
        out.append(Agreement("vertical speed", "height", int(np.sum(bad)), int(bad.size)))
    if ch.euler is not None:
        out.extend(_attitude_agreements(ch, keep_h, noise_h))
    return out


def _attitude_agreements(ch: Channels, keep_h: NDArray, noise_h: float) -> list[Agreement]:
    """Heading against the bearing of the positions (and the track), pitch against the
    flight-path angle, roll against a coordinated turn's roll, over the same windows."""
    i, j = _windows(ch, keep_h)
    dt = ch.t[j] - ch.t[i]
    dn, de, dh = (ch.north[j] - ch.north[i], ch.east[j] - ch.east[i], ch.up[j] - ch.up[i])
    dist = np.hypot(dn, de)
    moving = (dist / np.maximum(dt, 1e-9) > MOVING_SPEED_MPS) & (
        dist > BEARING_NOISE_MULTIPLE * noise_h
    )
    bearing = np.arctan2(de, dn)
    psi = np.unwrap(ch.euler[:, 0])
    heading = wrap_pi(0.5 * (psi[i] + psi[j]))
    out = []
    bad = moving & (np.abs(wrap_pi(heading - bearing)) > HEADING_ALLOWANCE_RAD)
    out.append(Agreement("heading", "positions", int(np.sum(bad)), int(np.sum(moving))))
    if ch.track is not None:
        trk = ch.track
        bad_t = moving & (
            np.abs(wrap_pi(heading - 0.5 * (trk[i] + trk[j]))) > HEADING_ALLOWANCE_RAD
        )
        out.append(Agreement("heading", "track", int(np.sum(bad_t)), int(np.sum(moving))))
    gamma = np.arctan2(dh, dist)
    pitch = _mean(ch.t, ch.euler[:, 1], i, j)
    bad = moving & (np.abs(pitch - gamma) > PITCH_ALLOWANCE_RAD)
    out.append(Agreement("pitch", "positions", int(np.sum(bad)), int(np.sum(moving))))
    # the bearing's rate over consecutive windows gives the turn rate, hence a coordinated roll
    if i.size >= 3:
        turn = np.gradient(np.unwrap(bearing), 0.5 * (ch.t[i] + ch.t[j]))
        roll = np.arctan(dist / dt * turn / STANDARD_GRAVITY)
        rec = _mean(ch.t, ch.euler[:, 2], i, j)
        bad = moving & (np.abs(rec - roll) > ROLL_ALLOWANCE_RAD)
        out.append(Agreement("roll", "positions", int(np.sum(bad)), int(np.sum(moving))))
    return out


def sensor_agreements(
    t: NDArray, recorded: dict[str, NDArray | None], fitted: dict[str, NDArray]
) -> list[Agreement]:
    """Recorded specific force and angular rate (n, 3) against the motion's (the positions'
    derivatives through the fit), over ``WINDOW_S`` windows of the samples: a window fails
    when any axis's mean differs by more than its allowance."""
    allowance = {"specific force": FORCE_ALLOWANCE_MPS2, "angular rate": RATE_ALLOWANCE_RPS}
    edges = np.searchsorted(t, np.arange(t[0], t[-1] + WINDOW_S, WINDOW_S))
    edges = np.unique(np.clip(edges, 0, len(t)))
    out = []
    for name, rec in recorded.items():
        if rec is None or len(edges) < 2:
            continue
        c = np.concatenate([np.zeros((1, 3)), np.cumsum(rec - fitted[name], axis=0)])
        counts = np.diff(edges)[:, None]
        ok = counts[:, 0] > 0
        mean = (c[edges[1:]] - c[edges[:-1]])[ok] / counts[ok]
        bad = np.any(np.abs(mean) > allowance[name], axis=1)
        out.append(Agreement(name, "positions", int(np.sum(bad)), int(bad.size)))
    return out


def judge(ch: Channels, found: list[Agreement]) -> tuple[dict[str, str], str]:
    """The channels to drop, each with the sentence that says why, and a sentence if the
    positions themselves are what is wrong ("" otherwise; see the module docstring).

    A channel failing against the positions is dropped when the positions agree with some
    other channel (their witness). When they agree with none, but the channels they fail
    against agree among themselves (heading with track), the positions are the wrong ones.
    When nothing tells (no third channel), the other channel goes: positions are required.
    """
    failing = [a for a in found if not a.agrees]
    if not failing:
        return {}, ""
    # the horizontal positions are supported by the horizontal channels only (pitch and roll
    # agree with a path that goes anywhere at the right climb and turn rate)
    on_positions = [
        a for a in found
        if a.witness == "positions" and a.judged and a.channel in HORIZONTAL_WITNESSES
    ]  # fmt: skip
    supported = any(a.judged and a.share <= SUPPORTS for a in on_positions)
    others_agree = any(a.agrees and a.judged for a in found if a.witness == "track")
    if on_positions and not supported and others_agree:
        names = ", ".join(sorted({a.channel for a in on_positions}))
        return {}, (
            f"the positions contradict every other channel ({names}), which agree with each other"
        )
    dropped: dict[str, str] = {}
    for a in failing:
        if a.channel in dropped:
            continue
        why = (
            f"the recorded {a.channel} contradicts the {a.witness} in {a.failed} of "
            f"{a.windows} windows of {WINDOW_S:.0f} s ({100 * a.share:.0f} %)"
        )
        if a.witness == "positions" and not supported:
            why += "; no third channel tells which is right, and the positions are required"
        dropped[a.channel] = why
    return dropped, ""
