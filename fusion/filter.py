"""The closed-loop INS/GNSS filter: SINS at the IMU rate, Kalman filter at the GNSS rate.

Each filter step (method section 1):

1. the IMU-correction block removes the accumulated instrument-error estimates from the raw
   increments, ``dtheta_hat = (I + E_hat)^-1 (dtheta - D_hat dt)`` (likewise dvel);
2. the SINS integrates the corrected increments to the step's end;
3. the error model is linearised at the SINS solution and the step's mean corrected rate and
   specific force; ``P`` is propagated with a second-order transition matrix;
4. where a GNSS fix is available (not inside an outage), ``z = INS - GNSS`` (antenna position in
   metres N, H, E, and antenna velocity) updates the state in Joseph form;
5. closed loop: the navigation-error estimates correct the SINS, the instrument-error estimates
   accumulate into the IMU correction, and the error state is reset to zero. In open loop
   (``FilterConfig.open_loop``) nothing is fed back: the state is propagated with the rest and
   the output is the SINS solution minus the estimated navigation error.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from fusion import earth, filter_kernel, measurements
from fusion.alignment import Alignment, align, stationary_end
from fusion.filter_kernel import Records
from fusion.measurements import MEASUREMENTS
from fusion.profile import Profile
from fusion.result import Event, FilterSeries, NavSeries, RunResult
from fusion.rotation import euler2mat, wrap_2pi, wrap_pi
from fusion.states import BLOCKS, INSTRUMENT_33, NAVIGATION, Layout, layout_for
from fusion.strapdown import NavState, Strapdown
from fusion.streams import ImuSource, Streams, TruthSource, TruthStream
from fusion.summary import navigation_nees_of

#: the aircraft counts as airborne this high above its starting height (for the default outage)
AIRBORNE_HEIGHT_M = 100.0
#: velocity uncertainty after a stationary alignment, m/s
ALIGNED_VELOCITY_SIGMA = 0.01

TUNINGS = {"theoretical": (1.0, 1.0), "recommended": (0.1, 10.0)}  # (Q factor, R factor)


#: the fields of :class:`FilterConfig` that an option of the same name sets (the options are
#: declared in ``replay/options.py``; ``smooth`` sets ``keep_transition``)
OPTION_FIELDS = ("states", "tuning", "q_scale", "r_scale", "p0_scale", "open_loop", "baro")


@dataclass(frozen=True)
class FilterConfig:
    """How to run the filter.

    states : 33 (full model) or 15 (zero offsets only)
    tuning : "theoretical" (Q, R, P0 of the generating profile) or "recommended" (Q / 10,
        R x 10, P0 theoretical; method section 6)
    q_scale, r_scale, p0_scale : extra factors on top of the tuning, default 1
    open_loop : no feedback to the SINS and the IMU correction
    baro : barometric height aiding, with the baro's constant offset as an extra state
    keep_transition : record Phi and the prior P of every step (for a smoother; memory heavy)
    alignment : align when the record starts at rest; False starts every record from its
        first sample with the profile's initial uncertainty (e.g. a unit rotating on a stand)
    outages : GNSS outage windows (start, end), s since the first sample
    seed : for the initial-state draw of an airborne start
    """

    states: int = 33
    tuning: str = "theoretical"
    q_scale: float = 1.0
    r_scale: float = 1.0
    p0_scale: float = 1.0
    open_loop: bool = False
    baro: bool = False
    keep_transition: bool = False
    alignment: bool = True
    outages: tuple[tuple[float, float], ...] = ()
    seed: int = 0

    @property
    def layout(self) -> Layout:
        return layout_for(self.states, self.baro)

    @classmethod
    def from_options(
        cls, options, outages: tuple[tuple[float, float], ...], seed: int
    ) -> FilterConfig:
        """From anything that carries the filter's options by name (the command line's
        arguments, a sweep's configuration): ``states``, ``tuning``, ``q_scale``, ``r_scale``,
        ``p0_scale``, ``open_loop``, ``baro`` and ``smooth`` (which keeps the transitions)."""
        return cls(
            **{name: getattr(options, name) for name in OPTION_FIELDS},
            keep_transition=options.smooth,
            outages=outages,
            seed=seed,
        )

    def factors(self) -> tuple[float, float, float]:
        q, r = TUNINGS[self.tuning]
        return q * self.q_scale, r * self.r_scale, self.p0_scale


def _airborne(h: NDArray) -> NDArray:
    """Indices of the fixes more than :data:`AIRBORNE_HEIGHT_M` above the starting height (the
    median of the first 1 %)."""
    ground = float(np.median(h[: max(len(h) // 100, 1)]))
    return np.nonzero(h > ground + AIRBORNE_HEIGHT_M)[0]


def default_outage(streams: Streams, length: float) -> tuple[float, float]:
    """An outage of ``length`` s centred in the airborne part of the flight."""
    g = streams.gnss
    air = _airborne(g.h)
    if len(air) == 0:
        mid = 0.5 * (g.t[0] + g.t[-1])
    else:
        mid = 0.5 * (g.t[air[0]] + g.t[air[-1]])
    return float(mid - length / 2), float(mid + length / 2)


def outage_span(t: NDArray, h: NDArray, aligned_s: float = 0.0) -> tuple[float, float]:
    """Where a GNSS outage may lie (s, on the time axis of ``t``): the airborne part, and not
    within the first ``aligned_s`` seconds (the stationary alignment,
    :func:`fusion.alignment.stationary_end`). A record never :data:`AIRBORNE_HEIGHT_M` above
    its start (a ground test, a bench log) offers the whole record after the alignment.

    Parameters
    ----------
    t, h : (N,) fix times (s) and heights (m)
    aligned_s : length of the initial alignment, s
    """
    air = _airborne(h)
    lo, hi = (float(t[air[0]]), float(t[air[-1]])) if len(air) else (float(t[0]), float(t[-1]))
    return max(lo, float(t[0]) + aligned_s), hi


def outage_problem(window: tuple[float, float], span: tuple[float, float]) -> str | None:
    """Why an outage ``window`` (start, end), s, cannot be flown inside ``span`` (from
    :func:`outage_span`), or None: one rule for every command."""
    a, b = window
    lo, hi = span
    if not (math.isfinite(a) and math.isfinite(b)) or b <= a:
        return f"the outage {a:g}-{b:g} s is not a window of positive length"
    if b - a > hi - lo:
        return f"an outage of {b - a:.0f} s is longer than the {hi - lo:.0f} s it may lie in"
    if a < lo or b > hi:
        return f"the outage {a:.0f}-{b:.0f} s is not wholly inside {lo:.0f}-{hi:.0f} s"
    return None


def flight_events(streams: Streams) -> list[Event]:
    """Take-off and landing from the GNSS height above the starting height."""
    g = streams.gnss
    air = _airborne(g.h)
    if len(air) == 0:
        return []
    events = []
    if air[0] > 0:  # a record that starts in the air has no take-off in it
        events.append(
            Event(float(g.t[air[0]]), "takeoff", f"climbing through {AIRBORNE_HEIGHT_M:.0f} m")
        )
    if air[-1] < len(g.h) - 1:  # nor a landing if it ends in the air
        events.append(
            Event(float(g.t[air[-1]]), "landing", f"descending through {AIRBORNE_HEIGHT_M:.0f} m")
        )
    return events


def _instrument_sigmas(profile: Profile, layout: Layout) -> NDArray:
    sig = profile.sigmas() | {"baro_bias": np.array([profile.baro_bias])}
    return np.concatenate([sig[b] for b in layout.instrument_blocks])


def _process_noise(profile: Profile, layout: Layout, q_factor: float) -> tuple[NDArray, NDArray]:
    """White sensor-noise density (6, 6) and the bias random-walk density per state (n,)."""
    qc = np.diag([profile.gyro.random_walk**2] * 3 + [profile.accel.random_walk**2] * 3)
    q_states = np.zeros(layout.size)
    for name, triad in (("gyro_bias", profile.gyro), ("accel_bias", profile.accel)):
        if triad.bias_instability > 0:
            q_states[layout.index[name]] = 2.0 * triad.bias_instability**2 / triad.correlation_time
    return qc * q_factor, q_states * q_factor


def gyrocompass_bound(profile: Profile, lat: float) -> float:
    """The method's heading error of gyrocompassing, eps_E / (W cos phi), for the profile's
    1-sigma gyro drift at latitude ``lat`` (rad); rad."""
    return float(np.max(profile.sigmas()["gyro_bias"]) / (earth.RATE * np.cos(lat)))


def _heading_from_record(
    al: Alignment, psi_recorded: float, profile: Profile, seed: int, draw: bool = True
):
    """Levelling only: the recorded heading, off by a draw of the profile's initial heading
    uncertainty (as an airborne start; ``draw=False`` for a real log, whose recorded heading
    is the autopilot's own estimate, not a truth to perturb), with that variance and no
    correlation with the gyro."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2]))
    off = rng.normal(0.0, profile.initial_heading) if draw else 0.0
    euler = np.array([psi_recorded + off, *al.euler[1:]])
    euler[0] = wrap_2pi(euler[0])
    noise = al.noise_cov.copy()
    noise[0, :] = noise[:, 0] = 0.0
    noise[0, 0] = profile.initial_heading**2
    d_gyro, d_accel = al.d_euler_d_gyro.copy(), al.d_euler_d_accel.copy()
    d_gyro[0], d_accel[0] = 0.0, 0.0
    return dataclasses.replace(
        al,
        c_nb=euler2mat(euler),
        euler=euler,
        d_euler_d_gyro=d_gyro,
        d_euler_d_accel=d_accel,
        noise_cov=noise,
    )


@dataclass
class _Init:
    state: NavState
    p0: NDArray
    k0: int  # IMU/truth index at which navigation starts
    events: list[Event] = field(default_factory=list)
    info: dict = field(default_factory=dict)


def initialise(streams: Streams, profile: Profile, config: FilterConfig) -> _Init:
    """Stationary alignment when the record starts at rest, else the first sample with the
    profile's initial uncertainty (drawn with the seed)."""
    layout = config.layout
    n_nav = layout.navigation.stop
    p0 = np.zeros((layout.size, layout.size))
    sig_i = _instrument_sigmas(profile, layout)
    p0[layout.instrument, layout.instrument] = np.diag(sig_i**2)
    imu, g = streams.imu, streams.gnss
    rate = 1.0 / imu.dt_median()
    # a real IMU + GNSS log: its "truth" is the autopilot's estimate (the reference to start
    # from, not a truth to draw an error off), and the reader may have found that its gyros
    # cannot resolve the Earth's rotation (ingest.log_streams)
    log_start = streams.metadata.get("log", {}).get("start")
    real_log = log_start is not None
    t_stat = stationary_end(g) if config.alignment else 0.0
    if t_stat > 0:
        k0 = int(round(t_stat * rate))
        tr = streams.truth.rows(np.array([0, k0]))  # the record's start and the filter's
        still = imu.block(0, k0)
        al = align(
            still.dtheta,
            still.dvel,
            (float(tr.t[0]), float(tr.t[1])),
            profile.gyro.random_walk,
            profile.accel.random_walk,
        )
        in_win = g.t <= tr.t[1] + 1e-9
        # north from the gyros only when they find it better than the external heading
        # reference the profile's [initial] heading describes (a gyro drifting 1 deg/h cannot)
        compass_bound = gyrocompass_bound(profile, float(g.lat[in_win].mean()))
        compassing = compass_bound <= profile.initial_heading
        if real_log and log_start.get("heading") == "autopilot attitude":
            compassing = False  # the log's own gyros do not sense the Earth's rotation
        if not compassing:
            psi = float(tr.euler[1, 0])
            if not math.isfinite(psi):
                raise InputError(
                    "the record starts at rest, its gyros cannot find north, and it has no "
                    "recorded heading to start from.",
                    "Give the heading (the autopilot's attitude, or heading_deg in telemetry), "
                    "or a profile (--imu) whose gyros can gyrocompass.",
                    path=streams.metadata.get("run", {}).get("input"),
                )
            al = _heading_from_record(al, psi, profile, config.seed, draw=not real_log)
        m, n = earth.principal_radii(g.lat[in_win].mean())
        # the mean of the antenna fixes, moved to the IMU with the aligned attitude
        d_n = al.c_nb @ profile.lever_arm_b
        lat0 = g.lat[in_win].mean() - d_n[0] / (m + g.h[in_win].mean())
        h0 = g.h[in_win].mean() - d_n[1]
        lon0 = np.angle(np.mean(np.exp(1j * g.lon[in_win]))) - d_n[2] / ((n + h0) * np.cos(lat0))
        state = NavState(lat0, lon0, h0, np.zeros(3), al.c_nb)
        n_fix = int(in_win.sum())
        sp = g.sigma_pos[0] / np.sqrt(n_fix)
        p0[layout.index["position"], layout.index["position"]] = (
            np.diag([sp[2] / ((n + h0) * np.cos(lat0)), sp[0] / (m + h0), sp[1]]) ** 2
        )
        p0[layout.index["velocity"], layout.index["velocity"]] = (
            np.eye(3) * ALIGNED_VELOCITY_SIGMA**2
        )
        # attitude: noise plus the instrument errors' effect, with its correlations
        # the alignment's sensitivity columns: each triad's bias, scale, misalignment in turn
        sens = {}
        for triad, d_euler in (("gyro", al.d_euler_d_gyro), ("accel", al.d_euler_d_accel)):
            cols = Layout(tuple(f"{triad}_{kind}" for kind in ("bias", "scale", "misalignment")))
            sens |= {name: d_euler[:, cols.index[name]] for name in cols.blocks}
        sig_all = profile.sigmas()
        att = layout.index["attitude"]
        p_att = al.noise_cov.copy()
        for name in INSTRUMENT_33:
            j = sens[name]
            if layout.has(name):
                p0[att, layout.index[name]] = j * sig_all[name] ** 2
                p0[layout.index[name], att] = (j * sig_all[name] ** 2).T
            p_att += j @ np.diag(sig_all[name] ** 2) @ j.T
        p0[att, att] = p_att
        gyro_b = np.asarray(
            [
                streams.metadata.get("errors", {}).get(f"gyro_bias/{c}", 0.0)
                for c in BLOCKS["gyro_bias"].components
            ]
        )
        truth_euler = tr.euler[1]
        d_psi = wrap_pi(al.euler[0] - truth_euler[0])
        info = {
            "alignment_s": float(tr.t[1] - tr.t[0]),
            "heading_error_rad": float(d_psi),
            # the method's eps_E / (W cos phi), and the same from the alignment's own Jacobian
            "heading_error_method_rad": abs(al.heading_error_bound(gyro_b, lat0)),
            "heading_error_from_drift_rad": float(al.d_euler_d_gyro[0, 0:3] @ gyro_b),
            "pitch_error_rad": float(al.euler[1] - truth_euler[1]),
            "roll_error_rad": float(al.euler[2] - truth_euler[2]),
        }
        info["heading_source"] = "gyrocompassing" if compassing else "recorded attitude"
        text = "stationary alignment complete"
        if not compassing:
            text = (
                f"levelling complete; heading from the recorded attitude, 1σ "
                f"{math.degrees(profile.initial_heading):.2g} deg (gyrocompassing: "
                f"{math.degrees(compass_bound):.2g} deg)"
            )
        events = [Event(float(tr.t[1]), "alignment_end", text)]
        return _Init(state, p0, k0, events, info)
    # airborne (or moving) start: the first sample, off by a draw from the initial uncertainty
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 1]))
    tr = streams.truth.rows(np.array([0]))
    m, n = earth.principal_radii(tr.lat[0])
    sig_pos = profile.initial_position
    sig_nav = np.r_[
        sig_pos / ((n + tr.h[0]) * np.cos(tr.lat[0])),
        sig_pos / (m + tr.h[0]),
        sig_pos,
        [profile.initial_velocity] * 3,
        profile.initial_heading,
        profile.initial_tilt,
        profile.initial_tilt,
    ]
    p0[:n_nav, :n_nav] = np.diag(sig_nav**2)
    # a real log starts from the autopilot's estimate itself
    d = np.zeros(n_nav) if real_log else rng.normal(0.0, 1.0, n_nav) * sig_nav
    state = NavState.from_euler(
        tr.lat[0] + d[layout.pos("position", "lat")],
        tr.lon[0] + d[layout.pos("position", "lon")],
        tr.h[0] + d[layout.pos("position", "h")],
        tr.v_n[0] + d[layout.index["velocity"]],
        tr.euler[0] + d[layout.index["attitude"]],
    )
    return _Init(state, p0, 0, [], {"alignment_s": 0.0})


#: filter epochs per call of the compiled loop (the progress bar advances between calls)
KERNEL_CHUNK = 500


@dataclass
class Setup:
    """Everything a filter loop needs, computed once: the epochs (GNSS indices ``epochs``, IMU
    index of each epoch's end ``k_end`` and start ``k_start``, length ``dt`` s; the truth at
    the first start and at each end, ``truth``, S + 1 samples), which use a fix (``gnss_used``
    (G,) per fix: False inside an outage), and the noise models."""

    init: _Init
    epochs: NDArray
    k_start: NDArray
    k_end: NDArray
    dt: NDArray
    truth: TruthStream
    gnss_used: NDArray
    qc: NDArray
    q_states: NDArray
    r_factor: float
    p0: NDArray  # the initial covariance with the tuning's factor


def setup(
    streams: Streams, profile: Profile, config: FilterConfig, read_truth: bool = True
) -> Setup:
    """The run's :class:`Setup`; ``read_truth=False`` leaves ``truth`` and ``dt`` to be read
    chunk by chunk (:func:`read_epoch_truth`), as the loop does."""
    q_f, r_f, p0_f = config.factors()
    g = streams.gnss
    init = initialise(streams, profile, config)
    # filter epochs: the GNSS times after navigation starts, as IMU-increment indices
    t0, _ = streams.truth.span()
    k_of = np.rint((g.t - t0) / streams.imu.dt_median()).astype(int)
    epochs = np.nonzero(k_of > init.k0)[0]
    k_end = k_of[epochs]
    k_start = np.r_[init.k0, k_end[:-1]].astype(int)
    n = len(epochs)
    truth = TruthStream.empty(n + 1)
    in_outage = np.zeros(len(g.t), bool)
    for a, b in config.outages:
        in_outage |= (g.t >= a) & (g.t < b)
    qc, q_states = _process_noise(profile, config.layout, q_f)
    su = Setup(
        init,
        epochs,
        k_start,
        k_end,
        np.empty(n),
        truth,
        ~in_outage,
        qc,
        q_states,
        r_f,
        init.p0 * p0_f,
    )
    if read_truth:
        read_epoch_truth(streams.truth, su, 0, n)
    return su


def read_epoch_truth(truth: TruthSource, su: Setup, s0: int, s1: int) -> None:
    """Fill ``su.truth`` and ``su.dt`` for epochs ``s0 .. s1 - 1`` from the stream ``truth``:
    the samples at the epochs' ends (and at the first epoch's start)."""
    at = np.r_[su.k_start[s0 : s0 + 1], su.k_end[s0:s1]]  # su.truth's samples s0 .. s1
    part = truth.rows(at)
    for name, values in vars(part).items():
        getattr(su.truth, name)[s0 : s1 + 1] = values
    su.dt[s0:s1] = part.t[1:] - part.t[:-1]


#: ``covariance(t, p)``: takes the posterior covariance ``p`` (C, n, n) of the steps at ``t``
#: (C,) s, chunk by chunk in time order (the buffer is reused: copy what is kept)
CovarianceSink = Callable[[NDArray, NDArray], None]


#: ``transitions(t, phi, prior)``: takes the transitions ``phi`` and prior covariances
#: ``prior`` (C, n, n) of the steps at ``t`` (C,) s, as :data:`CovarianceSink` does
TransitionSink = Callable[[NDArray, NDArray, NDArray], None]


def discard_covariance(t: NDArray, p: NDArray) -> None:
    """The :data:`CovarianceSink` of a run whose covariance history nobody records."""


def run_filter(
    streams: Streams,
    profile: Profile,
    config: FilterConfig,
    progress=None,
    covariance: CovarianceSink | None = None,
    transitions: TransitionSink | None = None,
) -> RunResult:
    """Replay the streams through the SINS and the Kalman filter (:mod:`fusion.filter_kernel`).

    Parameters
    ----------
    streams : what ingest produced (or read back from MCAP)
    profile : the filter's model of the sensors (normally the generating profile)
    config : filter variant, tuning, outages
    progress : optional callable ``advance(n)`` for a progress bar over filter steps
    covariance : where the posterior covariance history goes, :data:`KERNEL_CHUNK` steps at a
        time, instead of being held: ``result.filt.covariance`` is then (0, n, n) and the
        memory does not grow with it (31 MB per flight-hour for 33 states). Default: held.
    transitions : with ``config.keep_transition`` and a ``covariance`` sink, where the
        transitions and prior covariances go, chunk by chunk likewise (required then:
        :class:`fusion.history.RunHistory` keeps all three on disk for the smoother);
        ``result.transition`` then holds (0, n, n) arrays.
    """
    if covariance is not None and config.keep_transition and transitions is None:
        raise ValueError(
            "a run that sends its covariance away and keeps its transitions "
            "needs a transitions sink too"
        )
    su = setup(streams, profile, config, read_truth=False)  # the loop reads it chunk by chunk
    n_cov = None if covariance is None else min(KERNEL_CHUNK, len(su.epochs))
    rec = Records.empty(len(su.epochs), config.layout.size, config.keep_transition, n_cov)
    nees = _loop(streams, profile, config, su, rec, progress, covariance, transitions)
    if covariance is not None:  # the chunk buffers are not a history
        empty = np.empty((0,) + rec.cov.shape[1:])
        rec = rec._replace(cov=empty, phi=empty, prior=empty)
    return assemble(streams, config, su, rec, nees)


def _step_series(su: Setup, rec: Records, steps: slice) -> tuple[NavSeries, NavSeries]:
    """(the SINS before feedback, the truth) at filter ``steps``, from what the loop recorded."""
    first, last, _ = steps.indices(len(su.epochs))
    tr = su.truth.block(first + 1, last + 1)  # su.truth's first sample is the filter's start
    t, lin = tr.t, rec.lin[steps]
    return (
        NavSeries(t, lin[:, 0], lin[:, 1], lin[:, 2], lin[:, 3:6], lin[:, 6:9]),
        NavSeries(t, tr.lat, tr.lon, tr.h, tr.v_n, tr.euler),
    )


def assemble(
    streams: Streams, config: FilterConfig, su: Setup, rec: Records, nees: NDArray | None = None
) -> RunResult:
    """The run's result from what a filter loop recorded (``rec``) over the epochs of ``su``;
    the navigation NEES from ``rec.cov`` unless given (when the loop sent the history away)."""
    layout = config.layout
    g = streams.gnss
    s_len, n_st, n_nav = len(su.epochs), layout.size, layout.navigation.stop
    lin, truth = _step_series(su, rec, slice(None))
    t = lin.t
    truth_rec = np.zeros((s_len, n_st))
    truth_rec[:, :n_nav] = _sins_error(lin, truth)
    truth_rec[:, n_nav:] = _truth_instruments(streams, layout)
    if nees is None:
        nees = navigation_nees_of(truth_rec, rec.x, rec.cov, layout.navigation)
    estimate = NavSeries(
        t, rec.est[:, 0], rec.est[:, 1], rec.est[:, 2], rec.est[:, 3:6], rec.est[:, 6:9]
    )
    gnss = NavSeries(g.t, g.lat, g.lon, g.h, g.v_n, np.full((len(g.t), 3), np.nan))
    filt = FilterSeries(
        layout,
        rec.x,
        truth_rec,
        rec.sigma,
        rec.cov,
        rec.innov,
        rec.innov_sigma,
        rec.nis,
        list(MEASUREMENTS),
        np.full(s_len, np.nan),
        np.full((s_len, n_st), np.nan),
        nees,
    )
    events = list(su.init.events) + flight_events(streams)
    for a, b in config.outages:
        events += [
            Event(a, "outage_start", f"GNSS outage ({b - a:.0f} s)"),
            Event(b, "outage_end", "GNSS back"),
        ]
    events.sort(key=lambda e: e.t)
    return RunResult(
        t=t,
        truth=truth,
        estimate=estimate,
        gnss=gnss,
        gnss_used=su.gnss_used,
        filt=filt,
        outages=list(config.outages),
        events=events,
        properties={"alignment": su.init.info},
        sensed={"w_ib_b": rec.w, "f_b": rec.f},
        lin_nav=lin,
        transition={"phi": rec.phi, "p_prior": rec.prior} if config.keep_transition else {},
    )


def _sins_error(ins: NavSeries, truth: NavSeries) -> NDArray:
    """The SINS navigation error (INS - truth) in state units, (S, 9)."""
    nav = Layout(NAVIGATION)
    e = np.empty((len(ins.t), nav.size))
    e[:, nav.pos("position", "lon")] = wrap_pi(ins.lon - truth.lon)
    e[:, nav.pos("position", "lat")] = ins.lat - truth.lat
    e[:, nav.pos("position", "h")] = ins.h - truth.h
    e[:, nav.index["velocity"]] = ins.v_n - truth.v_n
    e[:, nav.index["attitude"]] = ins.euler - truth.euler
    heading = nav.pos("attitude", "heading")
    e[:, heading] = wrap_pi(e[:, heading])
    return e


def _truth_instruments(streams: Streams, layout: Layout) -> NDArray:
    """The drawn instrument errors in layout order (NaN when the streams do not say)."""
    errors = streams.metadata.get("errors")
    if errors is None:
        return np.full(layout.size - layout.navigation.stop, np.nan)
    return np.array(
        [
            errors.get(f"{b}/{c}", np.nan)
            for b in layout.instrument_blocks
            for c in BLOCKS[b].components
        ]
    )


def kernel_inputs(streams: Streams, profile: Profile, config: FilterConfig, su: Setup) -> tuple:
    """(nav, fs, noise, aid): the named tuples :func:`fusion.filter_kernel.run_epochs` takes
    besides the IMU, the epochs (:func:`chunk_inputs`) and the records, at the first epoch of
    ``su``."""
    sins = Strapdown(su.init.state)
    if len(su.epochs):
        first = streams.imu.block(su.init.k0, su.init.k0 + 1)
        sins.prime(first.dtheta[0], first.dvel[0])
    nav, fs = filter_kernel.start(config.layout, sins, su.p0)
    ctx = measurements.EpochContext(streams, su.epochs, su.gnss_used[su.epochs], config)
    aid = measurements.aiding(ctx, config.layout, su.r_factor, profile.lever_arm_b)
    noise = filter_kernel.Noise(su.qc, su.q_states)
    return nav, fs, noise, aid


def chunk_inputs(imu: ImuSource, su: Setup, s0: int, s1: int) -> tuple:
    """(imu, epochs): the IMU steps that epochs ``s0 .. s1 - 1`` integrate, and the epochs with
    their step indices counted from the first of them, as :func:`fusion.filter_kernel.run_epochs`
    takes them: a chunk of the loop reads only its own block of the stream."""
    first = int(su.k_start[s0]) if s1 > s0 else 0
    block = imu.block(first, int(su.k_end[s1 - 1]) if s1 > s0 else 0)
    return (
        filter_kernel.Imu(block.dtheta, block.dvel, block.dt),
        filter_kernel.Epochs(su.k_start - first, su.k_end - first, su.dt),
    )


def _loop(
    streams,
    profile,
    config,
    su: Setup,
    rec: Records,
    progress,
    covariance: CovarianceSink | None,
    transitions: TransitionSink | None = None,
) -> NDArray | None:
    """The compiled loop over every epoch, in chunks of :data:`KERNEL_CHUNK` for the progress
    (and so that a chunk reads only its block of the IMU stream); with a ``covariance`` sink,
    each chunk's covariance goes to it (and its transitions to ``transitions``, when kept) and
    the navigation NEES (S,) is computed chunk by chunk and returned (else None:
    :func:`assemble` computes it)."""
    nav, fs, noise, aid = kernel_inputs(streams, profile, config, su)
    n = len(su.epochs)
    nees = None if covariance is None else np.empty(n)

    def read(s0: int, s1: int) -> tuple:
        read_epoch_truth(streams.truth, su, s0, s1)
        return chunk_inputs(streams.imu, su, s0, s1)

    # the next chunk's IMU block and truth are read while the kernel (which lets go of the GIL)
    # runs this one: streams read from their MCAP block by block cost the loop little wall time
    with ThreadPoolExecutor(max_workers=1) as reader:
        ahead = reader.submit(read, 0, min(KERNEL_CHUNK, n))
        for s0 in range(0, n, KERNEL_CHUNK):
            s1 = min(s0 + KERNEL_CHUNK, n)
            cov_base = 0 if covariance is None else s0
            imu, epochs = ahead.result()
            if s1 < n:
                ahead = reader.submit(read, s1, min(s1 + KERNEL_CHUNK, n))
            with measurements.compiling():
                filter_kernel.run_epochs(
                    nav, fs, imu, epochs, noise, aid, rec, s0, s1, config.open_loop, cov_base
                )
            del imu, epochs
            if covariance is not None:
                steps, cov = slice(s0, s1), rec.cov[: s1 - s0]
                lin, truth = _step_series(su, rec, steps)
                error = _sins_error(lin, truth)
                nees[steps] = navigation_nees_of(error, rec.x[steps], cov, config.layout.navigation)
                covariance(truth.t, cov)
                if config.keep_transition:
                    transitions(truth.t, rec.phi[: s1 - s0], rec.prior[: s1 - s0])
            if progress is not None:
                progress(s1 - s0)
    return nees
