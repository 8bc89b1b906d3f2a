"""Flight-path reconstruction: a recorded track becomes motion an aircraft can fly.

Between reading the telemetry and synthesising the IMU, every input goes through four steps:

1. **Consistency** (:mod:`ingest.consistency`): stale repeats of positions masked; whole
   channels that contradict the others dropped with a warning (a dropped track or ground
   speed leaves a velocity rebuilt from the other and the positions), the positions refused
   when they are the channel that is wrong; stale velocity messages and position jumps
   against the integrated velocity masked; recorded specific force and rate compared with
   the motion.
2. **Noise** (:mod:`ingest.noise`), per channel from the samples themselves (high-order
   differences, robust scale); a column map's ``[noise]`` is the prior used where the data
   cannot tell (too few evenly spaced samples). The fit never trusts a channel more than a
   recorder's output (the defaults of :class:`FitSettings` are the floor).
3. **Smoothing** (:mod:`ingest.smoothing`): each channel's P-spline (position fitted with its
   velocity) gets the cut-off its restricted likelihood prefers, within [``[noise] cutoff`` or
   3 s, 120 s]. A channel whose noise is below the recorder floor is recorder-clean: its
   cut-off stays at the lower bound, so such data come through exactly as before the stage.
   Jumps left are the samples (or velocity samples) more than ``JUMP_SIGMAS`` sigmas from the
   fit of the others; they are masked and the fit repeated, at most ``JUMP_PASSES`` times, and
   the cut-offs chosen again without them.
4. **Attitude** where absent (or dropped): coordinated flight from the smoothed motion
   (:mod:`ingest.attitude`), then the **envelope** figures and verdict
   (:mod:`ingest.envelope`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline
from scipy.ndimage import maximum_filter1d

from foundation.errors import InputError
from foundation.units import FACTORS, STANDARD_GRAVITY
from fusion import earth
from fusion.profile import TRANSPORT, Envelope
from ingest.attitude import ATTITUDE, complete_attitude
from ingest.consistency import (
    STALE_SIGMAS,
    Channels,
    Masked,
    agreements,
    judge,
    local_channels,
    mask_stale,
    mask_stale_velocity,
    offset_jumps,
    record,
    sensor_agreements,
)
from ingest.consistency import WINDOW_S as AGREEMENT_WINDOW_S
from ingest.envelope import Figures, measure, verdict
from ingest.noise import clipped_rms, difference_sigma
from ingest.smoothing import MAX_CUTOFF_S, Smoothness, choose_cutoff
from ingest.telemetry_checks import MAX_SPECIFIC_FORCE
from ingest.trajectory import (
    ChannelFit,
    FitSettings,
    Trajectory,
    channel_observations,
    fit_spline,
    spline_system,
)

if TYPE_CHECKING:
    from ingest.telemetry import Telemetry

#: a sample this many sigmas (the larger of its noise and the residuals' own scale) off the
#: fit of the others is a jump
JUMP_SIGMAS = 6.0
#: fits with jumps masked at most (each pass masks what the previous fit shows)
JUMP_PASSES = 6
#: samples either side within which a far position and a far velocity sample compete for
#: being the wrong one (a pass masks only the farther)
CULPRIT_WINDOW = 5
#: more than this share of the positions masked: nothing consistent remains
MAX_MASKED_SHARE = 0.5
#: the attitude changes faster than the position (a roll-in takes seconds): its 4th
#: differences still hold some motion, its 6th only the noise (the bundled flight's roll:
#: 2.0e-4 rad by the 4th, 0.8e-4 by the 6th, against 0.5e-4 of quantisation)
ATTITUDE_DIFFERENCE_ORDER = 6
#: recorded channels that are compared with the motion but never build it
SENSOR_CHANNELS = ("specific force", "angular rate")
#: fit channel -> the consistency channel of its samples and of its velocity samples
_MASKS = {
    "lat": ("latitude", "horizontal velocity"),
    "lon": ("longitude", "horizontal velocity"),
    "h": ("height", "vertical speed"),
}


@dataclass
class Reconstruction:
    """What the stage found and did (reported in the ingest summary and the outputs' metadata).

    noise : estimated 1-sigma per channel (m, m/s, rad; NaN where the data cannot tell)
    used : the 1-sigma each channel was fitted with
    smoothness : chosen cut-off per spline channel (lat, lon, h, heading, pitch, roll)
    masked : masked sample ranges; dropped : dropped channel -> why
    figures, verdict : the envelope measures and their verdict against ``envelope``
    seconds : wall time of the stage
    """

    noise: dict[str, float] = field(default_factory=dict)
    used: dict[str, float] = field(default_factory=dict)
    smoothness: dict[str, Smoothness] = field(default_factory=dict)
    masked: list[Masked] = field(default_factory=list)
    dropped: dict[str, str] = field(default_factory=dict)
    derived_attitude: tuple[str, ...] = ()
    figures: Figures | None = None
    verdict: str = ""
    envelope: Envelope = TRANSPORT
    samples: int = 0
    seconds: float = 0.0

    def warnings(self) -> list[str]:
        """One sentence per dropped channel and one per masked channel and kind, with every
        masked time range (s since the first sample; the lines are in :meth:`metadata`)."""
        out = [
            f"{why}." if channel in SENSOR_CHANNELS
            else f"{why}: it is dropped and the motion comes from the others."
            for channel, why in self.dropped.items()
        ]  # fmt: skip
        groups: dict[tuple[str, str], list[Masked]] = {}
        for m in self.masked:
            groups.setdefault((m.channel, m.kind), []).append(m)
        for (channel, kind), items in groups.items():
            n = sum(m.samples for m in items)
            spans = ", ".join(m.span() for m in _merged(items))
            out.append(
                f"{channel}: masked {n} {kind} samples ({100 * n / max(self.samples, 1):.1f} %) "
                f"that contradict the other channels, at {spans} s."
            )
        return out

    def summary_rows(self) -> list[list[str]]:
        """Rows of the ingest summary: verdict, figures, noise, cut-offs, masks, drops."""
        rows = [["reconstruction", self.verdict]]
        f = self.figures
        if f is not None:
            rows += [
                ["1 s mean specific force fwd / right / up",
                 " / ".join(f"{a:+.2f}..{b:+.2f}" for a, b in (f.forward_g, f.right_g, f.up_g))
                 + " g"],
                ["largest roll rate, load factor",
                 f"{f.roll_rate_dps:.1f} deg/s, {f.load_factor_g:.2f} g"],
                ["off the recorded positions, median / p95",
                 f"{f.track_median_m:.3g} / {f.track_p95_m:.3g} m"],
            ]  # fmt: skip
        groups = (
            ("position", ("latitude", "longitude", "height"), "m", 1.0),
            ("velocity", ("v_north", "v_east", "v_up"), "m/s", 1.0),
            ("attitude", ATTITUDE, "deg", 1.0 / FACTORS["deg"]),
        )
        for label, names, unit, scale in groups:
            if names[0] in self.noise:
                # "-": too few evenly spaced moving samples to tell (the prior is used)
                est = ", ".join(
                    f"{self.noise[k] * scale:.3g}" if math.isfinite(self.noise[k]) else "-"
                    for k in names
                )
                used = ", ".join(f"{self.used[k] * scale:.3g}" for k in names)
                rows.append([f"noise estimated (used) {label}, {unit}", f"{est} ({used})"])
        cut = ", ".join(f"{k} {s.cutoff_s:.1f}" for k, s in self.smoothness.items())
        rows.append(["smoother cut-off, s", cut])
        n = sum(m.samples for m in self.masked)
        rows.append(["masked samples", f"{n} ({100 * n / max(self.samples, 1):.1f} %) in "
                     f"{len(self.masked)} ranges"])  # fmt: skip
        rows.append(["dropped channels", ", ".join(self.dropped) or "none"])
        return rows

    def metadata(self) -> dict[str, object]:
        """JSON-ready figures for the MCAP metadata and the recording's properties."""
        return {
            "verdict": self.verdict,
            "envelope": {
                k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(self.envelope).items()
            },  # fmt: skip
            "figures": self.figures.as_dict() if self.figures else {},
            "noise_estimate": {k: _finite(v) for k, v in self.noise.items()},
            "noise_used": dict(self.used),
            "cutoff_s": {k: s.cutoff_s for k, s in self.smoothness.items()},
            "masked": [vars(m) | {} for m in self.masked],
            "masked_samples": sum(m.samples for m in self.masked),
            "dropped": dict(self.dropped),
            "derived_attitude": list(self.derived_attitude),
        }


def _merged(items: list[Masked]) -> list[Masked]:
    """The ranges in time order, those of consecutive samples (found in different passes)
    joined into one."""
    out: list[Masked] = []
    for m in sorted(items, key=lambda m: m.t0_s):
        if out and m.line0 <= out[-1].line1 + 1:
            last = out[-1]
            out[-1] = dataclasses.replace(last, t1_s=max(last.t1_s, m.t1_s),
                                          line1=max(last.line1, m.line1),
                                          samples=last.samples + m.samples)  # fmt: skip
        else:
            out.append(m)
    return out


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def estimate_noise(tel: Telemetry, ch: Channels, v_n: NDArray | None = None) -> dict[str, float]:
    """1-sigma of every channel the record has, from its kept samples (:mod:`ingest.noise`);
    ``v_n`` (n, 3) m/s is the velocity to estimate for (default: the recorded one)."""
    v_n = tel.v_n if v_n is None else v_n
    out = {
        name: difference_sigma(tel.t, y, ch.keep[name])
        for name, y in (("latitude", ch.north), ("longitude", ch.east), ("height", ch.up))
    }
    if v_n is not None:
        for axis, name in ((0, "v_north"), (2, "v_east")):
            out[name] = difference_sigma(tel.t, v_n[:, axis], ch.keep["horizontal velocity"])
        out["v_up"] = difference_sigma(tel.t, v_n[:, 1], ch.keep["vertical speed"])
    if tel.euler is not None:
        angles = (np.unwrap(tel.euler[:, 0]), tel.euler[:, 1], tel.euler[:, 2])
        for name, y in zip(ATTITUDE, angles, strict=True):
            out[name] = difference_sigma(tel.t, y, order=ATTITUDE_DIFFERENCE_ORDER)
    return out


def _priors(tel: Telemetry, settings: FitSettings) -> dict[str, float]:
    """The column map's [noise] where it says, else ``settings``, per channel."""
    pos = tel.noise.get("position", settings.sigma_pos_m)
    vel = tel.noise.get("velocity", settings.sigma_vel_mps)
    att = tel.noise.get("attitude", settings.sigma_att_rad)
    return (
        dict.fromkeys(("latitude", "longitude", "height"), pos)
        | dict.fromkeys(("v_north", "v_east", "v_up"), vel)
        | dict.fromkeys(ATTITUDE, att)
    )


def _below_floor(sigma: float, name: str) -> bool:
    return math.isfinite(sigma) and sigma <= _floor(name)


def _floor(name: str) -> float:
    """The recorder-class noise the fit never goes below (the defaults of FitSettings)."""
    s = FitSettings()
    if name in ATTITUDE:
        return s.sigma_att_rad
    return s.sigma_vel_mps if name.startswith("v_") else s.sigma_pos_m


class _Fitter:
    """The position channels' fits under the current masks and noise levels."""

    def __init__(self, tel: Telemetry, ch: Channels, used: dict[str, float], v_n, inactive,
                 lower_s: float):  # fmt: skip
        self.tel, self.ch, self.used, self.v_n, self.lower_s = tel, ch, used, v_n, lower_s
        self.inactive = inactive  # velocity groups without usable samples
        self.masks_changed = 0  # counts the passes that masked something
        self._cache: tuple[tuple, dict[str, BSpline]] | None = None

    def channels(self, cutoffs: dict[str, float]) -> dict[str, ChannelFit]:
        vel = {"lat": "v_north", "lon": "v_east", "h": "v_up"}
        out = {}
        for name, (pos_mask, vel_mask) in _MASKS.items():
            keep = self.ch.keep[_MASKS[name][0]]
            with_v = self.v_n is not None and vel_mask not in self.inactive
            out[name] = ChannelFit(
                sigma=self.used[pos_mask],
                cutoff_s=cutoffs.get(name, self.lower_s),
                sigma_dot=self.used[vel[name]] if with_v else None,
                keep=None if keep.all() else keep,
                keep_dot=(None if self.ch.keep[vel_mask].all() else self.ch.keep[vel_mask])
                if with_v
                else None,
            )
        return out

    def observations(self, cutoffs: dict[str, float]) -> dict[str, tuple]:
        tel = self.tel
        zeros = np.zeros((len(tel.t), 3))
        fits = self.channels(cutoffs) | {
            a: ChannelFit(1.0, self.lower_s) for a in ("heading", "pitch", "roll")
        }
        obs = channel_observations(tel.t, tel.lat, tel.lon, tel.h, zeros, self.v_n, fits)
        return {k: obs[k] for k in _MASKS}, fits

    def smoothness(self, noise: dict[str, float]) -> dict[str, Smoothness]:
        """REML cut-off per position channel; recorder-clean channels keep the lower bound."""
        obs, _ = self.observations({})
        vel = {"lat": "v_north", "lon": "v_east", "h": "v_up"}
        out = {}
        for name, (y, sig, yd, sd, keep, keep_d) in obs.items():
            # recorder-clean: the noise is measurably below the floor (NaN, too few evenly
            # spaced moving samples to tell, is not clean: the likelihood still can tell)
            clean = _below_floor(noise[_MASKS[name][0]], _MASKS[name][0])
            if yd is not None:
                clean &= _below_floor(noise.get(vel[name], 0.0), vel[name])
            if clean:
                out[name] = Smoothness(self.lower_s, math.nan, "recorder-clean")
                continue
            system = spline_system(self.tel.t, y, sig, yd, sd, keep, keep_d)
            out[name] = choose_cutoff(system, self.lower_s, max(MAX_CUTOFF_S, self.lower_s))
        return out

    def splines(self, cutoffs: dict[str, float]) -> dict[str, BSpline]:
        """The position channels' splines under the current masks (fitted once per state)."""
        key = (self.masks_changed, tuple(sorted(cutoffs.items())))
        if self._cache is None or self._cache[0] != key:
            obs, fits = self.observations(cutoffs)
            fitted = {
                name: fit_spline(self.tel.t, y, sig, fits[name].cutoff_s, yd, sd, keep, keep_d)
                for name, (y, sig, yd, sd, keep, keep_d) in obs.items()
            }
            self._cache = (key, fitted)
        return self._cache[1]

    def jumps(self, cutoffs: dict[str, float]) -> bool:
        """Mask the samples too far from the fit; True if any were masked.

        Where a position and a velocity sample of the same channel are both far within
        ``CULPRIT_WINDOW`` samples of each other, one is wrong and has pulled the fit onto the
        other: only the farther (in its own sigmas) is masked in this pass.
        """
        obs, _ = self.observations(cutoffs)
        splines = self.splines(cutoffs)
        tel, found = self.tel, False
        m, n = earth.principal_radii(tel.lat)
        radius = {"lat": m + tel.h, "lon": (n + tel.h) * np.cos(tel.lat), "h": 1.0}
        vel = {"lat": "v_north", "lon": "v_east", "h": "v_up"}
        for name, (y, _sig, yd, _sd, _keep, _keep_d) in obs.items():
            pos_mask, vel_mask = _MASKS[name]
            r = (splines[name](tel.t) - y) * radius[name]
            z = self._far(pos_mask, r, self.used[pos_mask])
            if yd is None:
                found |= self._mask(pos_mask, z > 0, self.used[pos_mask])
                continue
            rd = (splines[name].derivative()(tel.t) - yd) * radius[name]
            zd = self._far(vel_mask, rd, self.used[vel[name]])
            size = 2 * CULPRIT_WINDOW + 1
            near_p = maximum_filter1d(z, size, mode="constant")
            near_v = maximum_filter1d(zd, size, mode="constant")
            found |= self._mask(pos_mask, (z > 0) & (near_p >= near_v), self.used[pos_mask])
            found |= self._mask(vel_mask, (zd > 0) & (near_v > near_p), self.used[vel[name]])
        self.masks_changed += found
        return found

    def _far(self, channel: str, r: NDArray, sigma: float) -> NDArray:
        """|r| in sigmas (the larger of ``sigma`` and the residuals' own robust scale) where
        the kept samples of ``channel`` are beyond JUMP_SIGMAS of them, else 0."""
        keep = self.ch.keep[channel]
        scale = max(sigma, clipped_rms(r[keep])) if keep.any() else sigma
        z = np.abs(r) / scale
        return np.where(keep & (z > JUMP_SIGMAS), z, 0.0)

    def _mask(self, channel: str, far: NDArray, sigma: float) -> bool:
        """Mask ``far`` in ``channel``: a position that barely moved from the sample before (held
        to within its noise) or a velocity equal to it bit for bit is a stale repeat, any other
        a jump."""
        if not far.any():
            return False
        coord = {"latitude": self.ch.north, "longitude": self.ch.east, "height": self.ch.up}
        if channel in coord:
            step = np.abs(np.diff(coord[channel], prepend=np.nan))
            held = far & (step <= STALE_SIGMAS * sigma * math.sqrt(2.0))
        else:  # a velocity repeated bit for bit (every component of its group)
            axes = [1] if channel == "vertical speed" else [0, 2]
            v = self.v_n[:, axes]
            held = far & np.r_[False, np.all(v[1:] == v[:-1], axis=1)]
        record(self.ch, channel, "stale repeat", held)
        record(self.ch, channel, "jump", far & ~held)
        return True


def reconstruct(
    tel: Telemetry,
    settings: FitSettings = FitSettings(),
    envelope: Envelope = TRANSPORT,
) -> tuple[Trajectory, Reconstruction, NDArray]:
    """The consistent motion of ``tel`` and what was found on the way (module docstring).

    Parameters
    ----------
    tel : the telemetry as read
    settings : the noise priors and the shortest cut-off, where the column map says nothing
    envelope : the limits the verdict judges the motion by

    Returns
    -------
    trajectory, report, euler (n, 3) rad: the attitude the trajectory was fitted to (recorded,
    or derived where absent or dropped)

    Raises
    ------
    InputError
        When the positions are the channel that contradicts the others, or more than
        ``MAX_MASKED_SHARE`` of them are masked: nothing consistent remains.
    """
    start = time.perf_counter()
    rec = Reconstruction(envelope=envelope, samples=len(tel.t))
    ch = local_channels(tel.t, tel.line, tel.lat, tel.lon, tel.h, tel.v_n, tel.euler)
    priors = _priors(tel, settings)
    noise = estimate_noise(tel, ch)
    first = {k: max(v if math.isfinite(v) else priors[k], _floor(k)) for k, v in noise.items()}
    lower = float(tel.noise.get("cutoff", settings.cutoff_s))
    mask_stale(ch, first)
    ch.dropped, wrong = judge(ch, agreements(ch, first))
    if wrong:
        raise InputError(
            f"{wrong}: nothing consistent remains to reconstruct the motion from.",
            "Check the latitude and longitude columns (their names, units and order) against "
            "the velocity and attitude columns.",
            path=tel.source,
        )
    v_n, inactive = _velocity(tel, ch, first, lower)
    mask_stale_velocity(ch, first, inactive)  # before a held velocity can accuse positions
    _mask_offset_jumps(ch, first, inactive)
    noise = estimate_noise(tel, ch, v_n)  # on the kept samples
    rec.noise = noise
    rec.used = {k: max(v if math.isfinite(v) else priors[k], _floor(k)) for k, v in noise.items()}
    # without derivative rows the sample weight cancels from a spline (only the cut-off
    # counts), so the attitude is fitted at the recorder floor, whatever its estimate
    rec.used |= {a: _floor(a) for a in ATTITUDE if a in rec.used}
    fitter = _Fitter(tel, ch, rec.used, v_n, inactive, lower)
    smooth = fitter.smoothness(noise)
    first_cutoffs = {k: s.cutoff_s for k, s in smooth.items()}
    for _ in range(JUMP_PASSES):  # at the first cut-offs: the jumps move them little
        if not fitter.jumps(first_cutoffs):
            break
    if fitter.masks_changed:
        smooth = fitter.smoothness(noise)  # chosen again without the jumps
    _refuse_if_masked_out(tel, ch)
    cutoffs = {k: s.cutoff_s for k, s in smooth.items()}
    fits = fitter.channels(cutoffs)

    position = fitter.splines(cutoffs)
    derived = [a for a in ATTITUDE if tel.euler is None or a in ch.dropped]
    euler = tel.euler
    if derived:  # coordinated flight along the position splines (their attitude unused)
        zero = fit_spline(tel.t, np.zeros(len(tel.t)), _floor("roll"), lower)
        provisional = Trajectory(**position, heading=zero, pitch=zero, roll=zero)
        euler = complete_attitude(tel.t, tel.euler, derived, provisional)
    for a in ATTITUDE:
        fits[a] = ChannelFit(_floor(a), lower)
        smooth[a] = Smoothness(lower, math.nan, "derived" if a in derived else "recorded")
    traj = Trajectory(**position, **_fit_attitude(tel, euler, v_n, fits))
    rec.smoothness, rec.masked, rec.dropped = smooth, ch.masked, ch.dropped
    rec.derived_attitude = tuple(derived)
    _check_sensors(tel, traj, rec)
    rec.figures = measure(traj, tel.t, tel.lat, tel.lon)
    _check_flyable(tel, rec.figures)
    rec.verdict = verdict(rec.figures, envelope)
    rec.seconds = time.perf_counter() - start
    return traj, rec, euler


def _check_flyable(tel: Telemetry, fig) -> None:
    """Motion that no vehicle flies (1 s mean specific force beyond the reader's bound on any
    recorded one, twice a fighter's structural limit) is a wrong unit or column, not a flight
    outside its envelope: stop, as for a recorded force that large."""
    limit = MAX_SPECIFIC_FORCE / STANDARD_GRAVITY
    if math.isfinite(fig.load_factor_g) and fig.load_factor_g <= limit:
        return
    raise InputError(
        f"the motion the positions describe needs {fig.load_factor_g:.3g} g of specific force "
        f"(1 s mean), more than the {limit:g} g no aircraft exceeds: a unit is probably wrong.",
        "Check the time unit ([units] time_s: s or ms) and the position columns and units of "
        "the column map.",
        path=tel.source,
    )


def _fit_attitude(tel: Telemetry, euler: NDArray, v_n, fits) -> dict[str, BSpline]:
    """The heading, pitch and roll splines of ``euler`` as ``fits`` say."""
    obs = channel_observations(tel.t, tel.lat, tel.lon, tel.h, euler, v_n, fits)
    return {
        a: fit_spline(tel.t, y, sig, fits[a].cutoff_s, keep=keep)
        for a, (y, sig, _, _, keep, _) in obs.items()
        if a in ATTITUDE
    }


def _velocity(tel: Telemetry, ch: Channels, sigma: dict[str, float], lower_s: float):
    """The velocity the fit is tied to, after the channel judgement, and the velocity groups
    left without one.

    A dropped vertical speed leaves the height to itself. When only one of ground speed and
    track contradicts the rest, the other still holds: the horizontal velocity is rebuilt from
    it and the positions (the track from the bearing of a position-only fit, or the speed from
    its rate of change), so that the fit keeps a velocity where the data have one.

    Returns
    -------
    v_n : (n, 3) m/s or None; inactive : set of "horizontal velocity" / "vertical speed"
    """
    if tel.v_n is None:
        return None, {"horizontal velocity", "vertical speed"}
    inactive = {"vertical speed"} if "vertical speed" in ch.dropped else set()
    v_n = tel.v_n.copy()
    bad = [c for c in ("ground speed", "track") if c in ch.dropped]
    if len(bad) == 2:
        inactive.add("horizontal velocity")
    elif bad:
        vn, ve = _position_rates(tel, ch, sigma, lower_s)
        speed = np.hypot(vn, ve) if bad == ["ground speed"] else ch.speed
        bearing = np.arctan2(ve, vn) if bad == ["track"] else ch.track
        v_n[:, 0], v_n[:, 2] = speed * np.cos(bearing), speed * np.sin(bearing)
        ch.speed, ch.track = speed, bearing
        ch.dropped[bad[0]] += (
            "; the horizontal velocity is rebuilt from the "
            + (
                "positions' bearing and the ground speed"
                if bad == ["track"]
                else "track and the positions' rate"
            )  # fmt: skip
        )
    return (None if len(inactive) == 2 else v_n), inactive


def _position_rates(tel: Telemetry, ch: Channels, sigma: dict[str, float], lower_s: float):
    """North and east velocity (n,) m/s of a fit of the horizontal positions alone (cut-off
    by REML, masked samples left out)."""
    fits = {
        name: ChannelFit(sigma[mask], lower_s, None, ch.keep[mask])
        for name, (mask, _) in _MASKS.items()
    } | {a: ChannelFit(1.0, lower_s) for a in ATTITUDE}
    zeros = np.zeros((len(tel.t), 3))
    obs = channel_observations(tel.t, tel.lat, tel.lon, tel.h, zeros, None, fits)
    m, n = earth.principal_radii(tel.lat)
    rates = []
    for name, radius in (("lat", m + tel.h), ("lon", (n + tel.h) * np.cos(tel.lat))):
        y, sig, _, _, keep, _ = obs[name]
        cutoff = choose_cutoff(spline_system(tel.t, y, sig, keep=keep), lower_s).cutoff_s
        spline = fit_spline(tel.t, y, sig, cutoff, keep=keep)
        rates.append(spline.derivative()(tel.t) * radius)
    return rates[0], rates[1]


def _check_sensors(tel: Telemetry, traj: Trajectory, rec: Reconstruction) -> None:
    """Recorded specific force and rate against the reconstructed motion's: a contradicting
    one is named among the dropped (it never builds the IMU, which comes from the motion)."""
    if tel.f_b is None and tel.w_b is None:
        return
    f_b, w_b = traj.at(tel.t).sensed()
    recorded = dict(zip(SENSOR_CHANNELS, (tel.f_b, tel.w_b), strict=True))
    fitted = dict(zip(SENSOR_CHANNELS, (f_b, w_b), strict=True))
    for a in sensor_agreements(tel.t, recorded, fitted):
        if not a.agrees:
            rec.dropped[a.channel] = (
                f"the recorded {a.channel} contradicts the motion of the positions in "
                f"{a.failed} of {a.windows} windows of {AGREEMENT_WINDOW_S:.0f} s "
                f"({100 * a.share:.0f} %: an axis, sign or unit?); it is only compared with the "
                "motion, never used to build it"
            )


def _mask_offset_jumps(ch: Channels, sigma: dict[str, float], inactive: set[str]) -> None:
    """Position jumps against the integrated velocity (:func:`offset_jumps`), before the fit,
    where there is a velocity to integrate."""
    if ch.speed is None:
        return
    rates = (ch.speed * np.cos(ch.track), ch.speed * np.sin(ch.track), ch.climb)
    coords = (("latitude", ch.north), ("longitude", ch.east), ("height", ch.up))
    for (name, y), rate in zip(coords, rates, strict=True):
        vel = "vertical speed" if name == "height" else "horizontal velocity"
        if vel in inactive:
            continue
        good = ch.keep[vel]
        if not good.any():
            continue
        # masked velocity samples (stale) are bridged, and their positions not judged by them
        rate = np.interp(ch.t, ch.t[good], rate[good])
        keep = ch.keep[name] & good
        record(ch, name, "jump", offset_jumps(ch.t, y, rate, sigma[name], keep, JUMP_SIGMAS))


def _refuse_if_masked_out(tel: Telemetry, ch: Channels) -> None:
    for name in ("latitude", "longitude", "height"):
        share = 1.0 - float(np.mean(ch.keep[name]))
        if share > MAX_MASKED_SHARE:
            raise InputError(
                f"{100 * share:.0f} % of the {name} samples contradict the other channels "
                "(stale repeats or jumps): nothing consistent remains to reconstruct the motion "
                "from.",
                "Check the export: the positions should move as the velocity says; "
                "`replay ingest --verbose` lists the masked ranges.",
                path=tel.source,
            )
