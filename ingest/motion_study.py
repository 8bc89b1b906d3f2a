"""The science behind ``replay observability`` and ``replay sensitivity``: the nine test motions
of :mod:`ingest.motions` as streams, the filter on them, what the study finds on each motion
(:class:`MotionStudy`), and the conditions of the sensitivity study. The commands
(:mod:`replay.observability_cmd`) print and write what this finds; the recordings are
:mod:`recordings.studies`.

The nine-motion study (method section 5): each motion simulated with the chosen IMU profile and
run through the 33-state filter with GNSS throughout; for each, the algebraic measures of
:mod:`fusion.observability` along the nominal motion and the filter's own covariance, the class
of the 30 quantities (the six total sensor errors and the 24 instrument errors) by both, and
where they disagree.

The algebra is taken along the *nominal* motion (the fitted trajectory, exact sensor outputs,
RK4 transitions at the filter's 1 s steps): observability is a property of the system on the
motion, not of one noise draw, and exactly unobservable directions then stay at rounding level
(~1e-14 of s_max) instead of being lifted by sensor noise and discretisation. The filter's view
is that of the run itself: its posterior covariance at the end of the motion against P0.

The total sensor errors dw_x..da_z are the linear combinations of each triad's instrument
errors of eqs. (10)-(15) evaluated at the motion's *mean* true sensor outputs (for the stand
rotations the instantaneous error varies; the class refers to the error at the mean operating
point). The filter starts every motion from the profile's initial uncertainty of an airborne
start (``FilterConfig(alignment=False)``), so both views judge the motion against the same prior.

The sensitivity study's conditions (method sections 5 and 8): the stationary unit at psi = 0,
45, 90 deg, the three stand rotations (each from an exact start and after a stationary
alignment over the first 25 s made with the same error, which is how a unit starts on the
ground) and a window of the flight (exact start), each propagated by the linear model of
:func:`fusion.error_budget.free_inertial_response`.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from fusion import error_budget as eb
from fusion import filter as kf
from fusion import observability as ob
from fusion import observability_classes as classes
from fusion import observability_measures as om
from fusion import observability_study as ost
from fusion.blas_threads import single_threaded_blas
from fusion.filter import FilterConfig, run_filter
from fusion.profile import Profile
from fusion.result import RunResult
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.gnss import simulate_gnss
from ingest.motions import EDGE_MARGIN_S, MOTIONS, motion
from ingest.pipeline import IngestReport, errors_metadata, fit_motion, synthesise
from ingest.telemetry import read_telemetry
from ingest.trajectory import FitSettings, Trajectory, fit_trajectory

#: the IMU rate of the motion studies, Hz (the system's working rate)
MOTION_RATE_HZ = eb.IMU_RATE_HZ
#: the study's default length of each motion, s
STUDY_DURATION_S = 600.0
#: the rotation common to both triads counts as exactly unobservable when |M q| stays below
#: this fraction of s_max (rounding ~1e-14, RK4 discretisation <= 1e-9 on these motions)
COMMON_ROTATION_RTOL = 1e-8


# --- the motions as streams ---------------------------------------------------------------------


def motion_trajectory(name: str, duration_s: float, **params) -> Trajectory:
    """The fitted trajectory of one of the nine motions (flight motions with margins, so that
    [0, ``duration_s``] is free of the spline's end effect; see :mod:`ingest.motions`)."""
    spec = MOTIONS[name]
    margin = 0.0 if spec.on_stand else EDGE_MARGIN_S
    return fit_trajectory(*motion(name, duration_s, margin_s=margin, **params))


def _slice_streams(streams: Streams, t0: float, t1: float) -> Streams:
    """The part of ``streams`` on [t0, t1] (the motion without its margins)."""
    tr, imu, g, b = streams.truth, streams.imu, streams.gnss, streams.baro
    k = np.nonzero((tr.t >= t0 - 1e-9) & (tr.t <= t1 + 1e-9))[0]
    k0, k1 = int(k[0]), int(k[-1])
    sl = slice(k0, k1 + 1)
    truth = TruthStream(tr.t[sl], tr.lat[sl], tr.lon[sl], tr.h[sl], tr.v_n[sl], tr.euler[sl])
    imu_s = ImuStream(imu.t[k0:k1], imu.dt[k0:k1], imu.dtheta[k0:k1], imu.dvel[k0:k1])
    sel = (g.t >= tr.t[k0] - 1e-9) & (g.t <= tr.t[k1] + 1e-9)
    gnss = GnssStream(
        g.t[sel], g.lat[sel], g.lon[sel], g.h[sel], g.v_n[sel], g.sigma_pos[sel], g.sigma_vel[sel]
    )
    baro = BaroStream(b.t[sel], b.h[sel], b.sigma[sel])
    return Streams(imu_s, truth, gnss, baro, streams.telemetry, streams.metadata)


def motion_streams(traj: Trajectory, duration_s: float, profile: Profile, seed: int = 0) -> Streams:
    """Truth, IMU (the profile's errors drawn with ``seed``) and GNSS on [0, ``duration_s``]."""
    truth, imu, errors, rng_gnss = synthesise(traj, profile, seed, MOTION_RATE_HZ)
    gnss, baro, baro_offset = simulate_gnss(traj, profile, rng_gnss)
    meta = {"errors": errors_metadata(errors) | {"baro_bias/h": baro_offset}}
    return _slice_streams(Streams(imu, truth, gnss, baro, {}, meta), 0.0, duration_s)


def run_motion(streams: Streams, profile: Profile, states: int = 33) -> tuple[RunResult, NDArray]:
    """The filter (GNSS throughout) on a motion, and its initial covariance P0 (n, n)."""
    # every motion starts from the same prior: no alignment, even on a (rotating) stand
    config = FilterConfig(states=states, alignment=False)
    p0 = kf.initialise(streams, profile, config).p0
    return run_filter(streams, profile, config), p0


# --- the study of one motion --------------------------------------------------------------------


#: one quantity on one motion: both classes (:class:`fusion.observability_classes.Verdict`)
Cell = classes.Verdict


@dataclass
class MotionStudy:
    """Everything the study finds on one motion.

    names : the quantities; cells : one per quantity, both classes; spectrum : the algebraic
    spectrum of the nominal M over the whole motion; common_rotation : |M q| / s_max for the
    three directions of a rotation common to both triads, along the nominal model and the
    filter's own model; navigation_frame : both classes of the total errors on geographic
    axes; seconds : wall time
    """

    name: str
    names: list[str]
    cells: list[Cell]
    spectrum: om.Spectrum
    common_rotation: dict[str, NDArray]
    navigation_frame: list[Cell] = field(default_factory=list)
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)


@single_threaded_blas()
def study_motion(
    name: str, duration_s: float, profile: Profile, seed: int = 0, states: int = 33
) -> MotionStudy:
    """Simulate one motion, run the filter, and judge the 30 quantities both ways."""
    tim: dict[str, float] = {}
    t0 = time.perf_counter()
    traj = motion_trajectory(name, duration_s)
    streams = motion_streams(traj, duration_s, profile, seed)
    tim["simulation_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    result, p0 = run_motion(streams, profile, states)
    tim["filter_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    layout = result.filt.layout
    used = ob.gnss_used_per_step(result)
    lin = ost.nominal_linearisation(traj, result.t, used, profile, layout)
    m = ob.window_matrix(lin)
    f_b, w_b = traj.at(result.t).sensed()
    names, rows = ost.quantity_rows(w_b.mean(0), f_b.mean(0), layout)
    prior = np.sqrt(np.diag(p0))
    p_end = result.filt.covariance[-1]
    spec, cells = classes.verdicts(m, lin.sigma_x, p_end, prior, rows, layout)
    euler_end = traj.at(result.t[-1:]).euler[0]
    nav_rows = ost.navigation_frame_rows(euler_end, w_b.mean(0), f_b.mean(0), layout)
    nav_cells = classes.verdicts(m, lin.sigma_x, p_end, prior, nav_rows, layout)[1]
    common = {
        "nominal": ost.common_rotation_residual(lin, euler_end, m),
        "filter": ost.common_rotation_residual(
            ost.filter_model_linearisation(result, profile), result.lin_nav.euler[-1]
        ),
    }
    tim["analysis_s"] = time.perf_counter() - t2
    return MotionStudy(name, names, cells, spec, common, nav_cells, time.perf_counter() - t0, tim)


def study(
    duration_s: float, profile: Profile, seed: int = 0, states: int = 33, stages=None
) -> list[MotionStudy]:
    """:func:`study_motion` on the nine motions, in the method's order."""
    out = []
    ctx = stages.stage("nine motions", len(MOTIONS)) if stages else contextlib.nullcontext()
    with ctx as advance:
        for name in MOTIONS:
            out.append(study_motion(name, duration_s, profile, seed, states))
            if advance:
                advance()
    return out


# --- the classes as tables (the CSV and the recording) ---------------------------------------

#: the two notions, by the key :func:`class_table` takes
NOTIONS = {
    "algebraic": "algebraic (prior-scaled M of the nominal motion)",
    "estimability": "estimability (the filter's sigma reduction)",
}


def _symbol(cell: Cell, which: str) -> str:
    return cell.algebraic.symbol if which == "algebraic" else cell.estimability.symbol


def class_table(studies: list[MotionStudy], which: str = "algebraic") -> list[list[str]]:
    """Rows (quantity, one symbol per motion) of the algebraic or the estimability classes."""
    return [
        [name] + [_symbol(s.cells[i], which) for s in studies]
        for i, name in enumerate(studies[0].names)
    ]


def legend() -> str:
    return "   ".join(f"{k} {v}" for k, v in om.CLASS_SYMBOLS.items())


# --- the sensitivity study (method section 8) --------------------------------------------------

#: stationary headings of the sensitivity study, deg (method section 5)
SENSITIVITY_HEADINGS_DEG = (0.0, 45.0, 90.0)
#: the stand rotations of the sensitivity study
SENSITIVITY_ROTATIONS = ("psi_rotation", "theta_rotation", "gamma_rotation")


def flight_trajectory(path: Path) -> Trajectory:
    """The fitted trajectory of a telemetry CSV (as ``replay ingest`` fits it)."""
    tel = read_telemetry(path)
    report = IngestReport(duration_s=float(tel.t[-1]), samples_in=len(tel.t), steps=0)
    return fit_motion(tel, FitSettings(), report)


def airborne_window(traj: Trajectory, duration_s: float) -> float:
    """Start of a window of ``duration_s`` centred in the airborne part of a flight, s."""
    t0, t1 = traj.span
    t = np.arange(t0, t1, 1.0)
    h = traj.at(t).h
    ground = float(np.median(h[: max(len(h) // 100, 1)]))
    air = np.nonzero(h > ground + kf.AIRBORNE_HEIGHT_M)[0]
    mid = 0.5 * (t[air[0]] + t[air[-1]]) if len(air) else 0.5 * (t0 + t1)
    return float(np.clip(mid - 0.5 * duration_s, t0, t1 - duration_s))


#: alignment before the stand conditions of the sensitivity study, s: inside the first hold of
#: the stand rotations (30 s), where the unit is at rest
SENSITIVITY_ALIGNMENT_S = 25.0


def sensitivity_conditions(
    duration_s: float, profile: Profile, flight: Path | None, flight_start: float | None
) -> list[eb.Response]:
    """The sensitivity study's conditions: stationary at each heading and the three stand
    rotations, each from an exact start and after a stationary alignment, and a window of the
    flight (exact start: an airborne unit cannot align)."""
    out = []
    stands = [
        ("stationary", {"heading_deg": psi}, f"stat{psi:.0f}") for psi in SENSITIVITY_HEADINGS_DEG
    ]
    stands += [(name, {}, f"rot_{name.split('_')[0]}") for name in SENSITIVITY_ROTATIONS]
    for align_s, tag in ((0.0, ""), (SENSITIVITY_ALIGNMENT_S, "_al")):
        for name, params, label in stands:
            traj = motion_trajectory(name, duration_s, **params)
            out.append(
                eb.free_inertial_response(
                    traj, 0.0, duration_s, profile, label + tag, align_s=align_s
                )
            )
    if flight is not None:
        traj = flight_trajectory(flight)
        start = airborne_window(traj, duration_s) if flight_start is None else flight_start
        if start + duration_s > traj.span[1] + 1e-6:
            raise InputError(
                f"the flight ends at {traj.span[1]:.0f} s.",
                "Give an earlier --flight-start or a shorter --duration.",
                path=flight,
            )
        label = f"flight_{start:.0f}s"
        out.append(eb.free_inertial_response(traj, start, duration_s, profile, label))
    return out


@dataclass
class Requirements:
    """The sensor accuracy a mission needs (method section 8) and its forward check.

    sigma : the largest allowed 1-sigma of each error kind (SI; the kinds of
    :data:`fusion.error_budget.ERROR_KINDS`); peaks : each kind's largest per-unit radial error
    over the motions; worst : the motion where it was largest; checks : the free-inertial SINS
    runs with errors drawn at ``sigma``.
    """

    sigma: dict[str, float]
    peaks: dict[str, float]
    worst: dict[str, str]
    checks: list[eb.Verification]


def requirements(
    names: list[str],
    duration_s: float,
    profile: Profile,
    bound_m: float,
    runs: int,
    seed: int,
    stages,
) -> Requirements:
    """Allocate ``bound_m`` of horizontal error over ``duration_s`` to the error kinds, from the
    linear responses on the motions ``names``, then check it with SINS runs (``stages``: a
    :class:`foundation.progress.Stages` for the two stages' progress)."""
    peaks: dict[str, float] = dict.fromkeys(eb.ERROR_KINDS, 0.0)
    worst: dict[str, str] = {}
    trajs = {}
    with stages.stage("linear propagation", len(names)) as advance:
        for name in names:
            trajs[name] = motion_trajectory(name, duration_s)
            resp = eb.free_inertial_response(trajs[name], 0.0, duration_s, profile, name)
            for kind, peak in eb.kind_peaks(resp.names, resp.per_unit).items():
                if peak > peaks[kind]:
                    peaks[kind], worst[kind] = peak, name
            advance()
    sigma = eb.allocate(peaks, bound_m)
    with stages.stage("SINS verification", len(names)) as advance:
        checks = []
        for name in names:
            checks.append(eb.verify(trajs[name], duration_s, sigma, runs, seed, name))
            advance()
    return Requirements(sigma, peaks, worst, checks)
