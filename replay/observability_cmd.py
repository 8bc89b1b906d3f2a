"""The work behind ``replay observability``, ``replay sensitivity`` and ``replay requirements``.

``replay observability`` (method section 5): the nine test motions of :mod:`ingest.motions`,
each simulated with the chosen IMU profile and run through the 33-state filter with GNSS
throughout; for each, the algebraic measures of :mod:`fusion.observability` along the nominal
motion and the filter's own covariance, the class of the 30 quantities (the six total sensor
errors and the 24 instrument errors) by both, and where they disagree.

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

``replay sensitivity`` (method sections 5 and 8): each of the 24 instrument errors alone, at
the profile's 1-sigma, propagated by the linear model (RK4 along the nominal motion, 1 s steps)
with no GNSS over the autonomous time T, on the stationary unit at psi = 0, 45, 90 deg, on the
three stand rotations (each from an exact start and after a stationary alignment over the first
25 s made with the same error, which is how a unit starts on the ground) and on a window of the
flight (exact start). The normalised radial error ``dr*_i = 100 mean_t r_i(t)^2 / sum_j mean_t
r_j(t)^2`` (%) is each error's share of the time-mean-square horizontal error: independent
errors add in variance, so the shares sum to 100 %. The method's claim "for sensors of one
accuracy class gyro drift dominates" is tested per condition: does the drift's summed share
exceed every other kind's?

``replay requirements`` (method section 8, analytic inverse): per error kind (drift, offset,
gyro and accelerometer scale factor, gyro and accelerometer misalignment) the worst radial error
per unit error over time and over the chosen motions, ``peak_k`` (RSS over the kind's axes);
the bound is shared equally in RSS over the six kinds at a containment of 95 % for a circular
normal error, ``sigma_k = bound / (kappa sqrt(6) peak_k)``, ``kappa = sqrt(-ln 0.05)``
(:func:`fusion.error_budget.allocate`). Forward check: free-inertial SINS runs with every
component drawn from N(0, sigma_k^2), injected into the ideal increments as ``(I + E) true +
bias dt``, against the error-free SINS; and the linear model on the same draws.
"""

from __future__ import annotations

import contextlib
import csv
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.atomic import atomic_output, output_path, refuse_existing
from foundation.errors import InputError
from foundation.progress import Stages, console, table
from fusion import error_budget as eb
from fusion import filter as kf
from fusion import observability as ob
from fusion import observability_classes as classes
from fusion import observability_measures as om
from fusion import observability_study as ost
from fusion.blas_threads import single_threaded_blas
from fusion.filter import FilterConfig, run_filter
from fusion.profile import Profile, load_profile
from fusion.result import RunResult
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.gnss import simulate_gnss
from ingest.motions import EDGE_MARGIN_S, MOTIONS, motion
from ingest.pipeline import errors_metadata, synthesise
from ingest.trajectory import Trajectory, fit_trajectory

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


# --- output -------------------------------------------------------------------------------------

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


def both_table(studies: list[MotionStudy]) -> list[list[str]]:
    """Rows (quantity, ``algebraic/estimability`` per motion); ``?`` marks an algebraic class
    that changes with the null floor halved or doubled."""
    rows = []
    for i, name in enumerate(studies[0].names):
        cells = []
        for s in studies:
            c = s.cells[i]
            mark = "" if c.algebraic.robust else "?"
            cells.append(f"{c.algebraic.symbol}{mark}/{c.estimability.symbol}")
        rows.append([name] + cells)
    return rows


def write_csv(path: Path, studies: list[MotionStudy]) -> None:
    """One row per quantity, then the nine motions in the method's order: the algebraic class
    (the method's definition), ``+ * v -``."""
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity"] + [s.name for s in studies])
        w.writerows(class_table(studies, "algebraic"))


DETAIL_COLUMNS = (
    "quantity",
    "motion",
    "algebraic",
    "algebraic_partners",
    "algebraic_robust",
    "null_share",
    "weak_share",
    "strong_share",
    "estimability",
    "estimability_partners",
    "ratio_filter",
    "ratio_noise_free",
    "loading_filter",
    "rho_filter",
    "shared_filter",
    "mu_i",
    "why_they_differ",
)


def detail_row(quantity: str, motion_name: str, c: Cell) -> list[str]:
    """One row of ``obs-details.csv`` (:data:`DETAIL_COLUMNS`)."""
    a, e = c.algebraic, c.estimability
    return [
        quantity,
        motion_name,
        a.symbol,
        classes.format_partners(a.partners),
        "yes" if a.robust else "no",
        f"{a.null_share:.4f}",
        f"{a.weak_share:.4f}",
        f"{a.strong_share:.4f}",
        e.symbol,
        classes.format_partners(e.partners),
        f"{e.ratio:.4f}",
        f"{c.noise_free_ratio:.4f}",
        f"{e.loading:.4g}",
        f"{e.rho:.3f}",
        f"{e.shared:.3f}",
        f"{c.mu:.4g}",
        c.reason(),
    ]


def write_details_csv(path: Path, studies: list[MotionStudy]) -> None:
    """Every number behind both classes and the partners of every ``v``, one row per quantity
    and motion (the geographic-axis errors eps_N .. da_E after the 30 quantities)."""
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(DETAIL_COLUMNS)
        for s in studies:
            for name, c in zip(s.names, s.cells, strict=True):
                w.writerow(detail_row(name, s.name, c))
            for name, c in zip(ost.NAVIGATION_FRAME_ERRORS, s.navigation_frame, strict=True):
                w.writerow(detail_row(name, s.name, c))


def legend() -> str:
    return "   ".join(f"{k} {v}" for k, v in om.CLASS_SYMBOLS.items())


def _short(name: str) -> str:
    """The method's label of an instrument error (drz, ofx, wxz, ...), else the component."""
    block = name.split("/")[0]
    return eb.method_label(name) if block in eb.ERROR_KINDS else name.split("/")[-1]


def _first_partner(c: Cell) -> str:
    a = c.algebraic
    return f" ({_short(a.partners[0].name)})" if a.symbol == "v" and a.partners else ""


def print_study(studies: list[MotionStudy], total_s: float) -> None:
    """The tables of ``replay observability`` on the console."""
    heads = [f"{MOTIONS[s.name].number} {s.name}" for s in studies]
    console.print(
        table(
            "observability classes, algebraic/estimability (? : the algebraic class changes "
            f"with the null floor {classes.NULL_FLOOR:g} halved or doubled)",
            ["quantity"] + heads,
            both_table(studies),
        )
    )
    console.print(f"legend: {legend()}")
    nav_rows = []
    for i, q in enumerate(ost.NAVIGATION_FRAME_ERRORS):
        cells = []
        for s in studies:
            c = s.navigation_frame[i]
            cells.append(f"{c.algebraic.symbol}/{c.estimability.symbol}{_first_partner(c)}")
        nav_rows.append([q] + cells)
    console.print(
        table(
            "the same errors on geographic axes, algebraic/estimability (first algebraic partner: "
            "dr gyro drift, of offset, mkw/mka scale factors, w/a misalignments)",
            ["quantity"] + heads,
            nav_rows,
        )
    )
    rows = []
    for s in studies:
        sp = s.spectrum
        n = len(sp.singular)
        within = sp.singular[: sp.rank]
        rows.append(
            [
                s.name,
                f"{sp.rank}/{n}",
                f"{sp.log10_pdet:.1f}",
                f"{within[-1]:.3g}" if sp.rank else "-",
                f"{sp.singular[sp.rank]:.3g}" if sp.rank < n else "-",
                " ".join(f"{x:.1e}" for x in s.common_rotation["nominal"]),
                " ".join(f"{x:.1e}" for x in s.common_rotation["filter"]),
                f"{s.seconds:.1f}",
            ]
        )
    console.print(
        table(
            "prior-scaled M per motion (rank: singular values above the null floor "
            f"{classes.NULL_FLOOR:g})",
            [
                "motion",
                "rank",
                "log10 pdet",
                "s last within",
                "s first null",
                "common rotation |Mq|/s_max nominal",
                "filter's model",
                "time s",
            ],
            rows,
        )
    )
    _print_common_rotation(studies)
    dis = []
    for s in studies:
        for name, c in zip(s.names, s.cells, strict=True):
            if not c.agree:
                dis.append([name, s.name, c.algebraic.symbol, c.estimability.symbol, c.reason()])
    console.print(
        table(
            f"where the two notions differ ({len(dis)} of {len(studies) * len(studies[0].names)})",
            ["quantity", "motion", "algebraic", "estimability", "why"],
            dis,
        )
    )
    console.print(f"nine-motion study: {total_s:.1f} s")


def _print_common_rotation(studies: list[MotionStudy]) -> None:
    nominal = np.array([s.common_rotation["nominal"] for s in studies])
    filt = np.array([s.common_rotation["filter"] for s in studies])
    if not np.any(nominal) and not np.any(filt):
        return
    ok = bool(np.all(nominal < COMMON_ROTATION_RTOL))
    console.print(
        "degenerate directions: a rotation common to both triads (attitude error plus the same "
        "misalignments m_ij = eps_j of gyros and accelerometers) cannot be told from an attitude "
        f"error -- {'unobservable on every motion' if ok else 'NOT null on every motion'} "
        f"(|M q| / s_max <= {nominal.max():.1e} along the nominal model); so no misalignment "
        "is observable by itself, only their differences between the triads."
    )
    worst = int(np.argmax(filt.max(axis=1)))
    if filt.max() > om.RANK_RTOL * 1e4:
        console.print(
            f"[yellow]note:[/] the filter's own model (F with the step-mean sensor outputs at the "
            f"step-end attitude, second-order Phi) lifts that rotation to {filt.max():.1e} of "
            f"s_max on {studies[worst].name}: on manoeuvres it treats part of it as observable."
        )


def write_rrd(path: Path, studies: list[MotionStudy], force: bool) -> None:
    """Bar charts of the shares, sigma ratios and singular values per motion, the tables as
    text (:func:`recordings.studies.write_study`)."""
    from recordings.studies import write_study

    names = studies[0].names
    heads = ["quantity"] + [s.name for s in studies]
    md = []
    for which, title in NOTIONS.items():
        md += [f"### {title}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        md += ["| " + " | ".join(r) + " |" for r in class_table(studies, which)]
        md += [""]
    md += [f"legend: {legend()}", "", "quantities (bars, in this order):"]
    md += [f"{i}. {n}" for i, n in enumerate(names)]
    documents, bars = {"observability/table": "\n".join(md)}, {}
    for s in studies:
        base = f"observability/{MOTIONS[s.name].number}_{s.name}"
        bars |= {
            f"{base}/null_share_algebraic": [c.algebraic.null_share for c in s.cells],
            f"{base}/sigma_ratio_noise_free": [c.noise_free_ratio for c in s.cells],
            f"{base}/sigma_ratio_filter": [c.estimability.ratio for c in s.cells],
            f"{base}/log10_singular_values": np.log10(np.maximum(s.spectrum.singular, 1e-300)),
        }
        documents[f"{base}/classes"] = "\n".join(
            f"{n}: algebraic {c.algebraic.symbol}, estimability {c.estimability.symbol}"
            + (f" ({c.reason()})" if not c.agree else "")
            for n, c in zip(names, s.cells, strict=True)
        )
    write_study(path, "replay-observability", documents, bars, force=force)


def cmd_observability(args) -> int:

    out = output_path(args.output, Path(args.output))
    rrd = output_path(args.rrd, out.with_suffix(".rrd"))
    details = out.with_name(f"{out.stem}-details.csv")
    for p in (out, rrd, details):
        refuse_existing(p, args.force)
    duration = args.duration
    profile = load_profile(args.imu)
    t0 = time.perf_counter()
    with Stages(quiet=args.quiet) as stages:
        studies = study(duration, profile, args.seed, args.states, stages)
    total = time.perf_counter() - t0
    write_csv(out, studies)
    write_details_csv(details, studies)
    write_rrd(rrd, studies, force=True)
    print_study(studies, total)
    console.print(f"classes: {out}; numbers: {details}; recording: {rrd}")
    return 0


# --- sensitivity study and accuracy requirements (method section 8) -----------------------------

#: stationary headings of the sensitivity study, deg (method section 5)
SENSITIVITY_HEADINGS_DEG = (0.0, 45.0, 90.0)
#: the stand rotations of the sensitivity study
SENSITIVITY_ROTATIONS = ("psi_rotation", "theta_rotation", "gamma_rotation")
#: the bundled flight, for the sensitivity study's flight column
BUNDLED_FLIGHT = Path(__file__).resolve().parents[1] / "il96.csv"


def flight_trajectory(path: Path) -> Trajectory:
    """The fitted trajectory of a telemetry CSV (as ``replay ingest`` fits it)."""
    from ingest.pipeline import IngestReport, fit_motion
    from ingest.telemetry import read_telemetry
    from ingest.trajectory import FitSettings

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


def _sensitivity_rows(responses: list[eb.Response], short: bool = False) -> list[list[str]]:
    names = responses[0].names
    rows = []
    for i, n in enumerate(names):
        rows.append(
            [eb.method_label(n) if short else n] + [f"{r.shares[i]:.2f}" for r in responses]
        )
    for kind, label in eb.ERROR_KINDS.items():
        totals = [f"{eb.kind_totals(r.names, r.shares)[kind]:.1f}" for r in responses]
        rows.append([f"all {label}" if short else f"all {kind}"] + totals)
    rows.append(["RSS end, m"] + [f"{np.sqrt(np.sum(r.radial[-1] ** 2)):.0f}" for r in responses])
    rows.append(["dominant"] + [eb.ERROR_KINDS[eb.dominant_kind(r)] for r in responses])
    return rows


def cmd_sensitivity(args) -> int:

    out = output_path(args.output, Path(args.output))
    rrd = output_path(args.rrd, out.with_suffix(".rrd"))
    for p in (out, rrd):
        refuse_existing(p, args.force)
    duration = args.duration
    profile = load_profile(args.imu)
    flight = (
        Path(args.flight) if args.flight else (BUNDLED_FLIGHT if BUNDLED_FLIGHT.exists() else None)
    )
    start = args.flight_start
    t0 = time.perf_counter()
    with Stages(quiet=args.quiet) as stages, stages.stage("propagation", 1):
        responses = sensitivity_conditions(duration, profile, flight, start)
    total = time.perf_counter() - t0
    rows = _sensitivity_rows(responses)
    heads = ["error"] + [r.label for r in responses]
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity"] + [r.label for r in responses])
        w.writerows(rows)
    _sensitivity_rrd(rrd, responses, rows, heads)
    console.print(
        table(
            f"normalised radial error dr* (%) of each error alone at 1 sigma of {profile.name}, "
            f"free inertial {duration:.0f} s (_al: after a stationary alignment)",
            heads,
            _sensitivity_rows(responses, short=True),
        )
    )
    claim = eb.drift_dominates(responses)
    held = [k for k, v in claim.items() if v]
    others = [
        f"{r.label}: {eb.ERROR_KINDS[eb.dominant_kind(r)]}" for r in responses if not claim[r.label]
    ]
    console.print(
        f"method's claim 'gyro drift dominates for sensors of one accuracy class': holds in "
        f"{len(held)} of {len(claim)} conditions"
        + (f" ({', '.join(held)})" if held else "")
        + (f"; dominant elsewhere: {', '.join(others)}" if others else "")
    )
    console.print(f"sensitivity study: {total:.1f} s; table: {out}; recording: {rrd}")
    return 0


def _sensitivity_rrd(path: Path, responses: list[eb.Response], rows, heads) -> None:
    from recordings.studies import write_study

    md = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    md += ["", "bars: " + ", ".join(responses[0].names)]
    documents, bars = {"sensitivity/table": "\n".join(md)}, {}
    for i, r in enumerate(responses):
        base = f"sensitivity/{i}_{r.label.split()[0]}"
        bars[f"{base}/dr_star_percent"] = r.shares
        bars[f"{base}/by_kind_percent"] = list(eb.kind_totals(r.names, r.shares).values())
        documents[f"{base}/label"] = r.label
    write_study(path, "replay-sensitivity", documents, bars)


def motion_names(text: str) -> list[str]:
    """``"all"`` or comma-separated motion names or numbers, in the method's order."""
    if text.strip().lower() == "all":
        return list(MOTIONS)
    from ingest.motions import motion_spec

    out = []
    for item in text.split(","):
        item = item.strip()
        try:
            out.append(motion_spec(int(item) if item.isdigit() else item).name)
        except KeyError as exc:
            raise InputError(str(exc).strip("'\""), "See `replay requirements --help`.") from None
    return out


def cmd_requirements(args) -> int:
    from fusion.states import BLOCKS

    bound = args.max_error
    duration = args.duration
    names = motion_names(args.motions)
    profile = load_profile(args.imu)
    out = output_path(args.output, Path(args.output))
    refuse_existing(out, args.force)
    t0 = time.perf_counter()
    peaks: dict[str, float] = {k: 0.0 for k in eb.ERROR_KINDS}
    worst: dict[str, str] = {}
    trajs = {}
    with Stages(quiet=args.quiet) as stages:
        with stages.stage("linear propagation", len(names)) as advance:
            for name in names:
                trajs[name] = motion_trajectory(name, duration)
                resp = eb.free_inertial_response(trajs[name], 0.0, duration, profile, name)
                for kind, peak in eb.kind_peaks(resp.names, resp.per_unit).items():
                    if peak > peaks[kind]:
                        peaks[kind], worst[kind] = peak, name
                advance()
        sig = eb.allocate(peaks, bound)
        with stages.stage("SINS verification", len(names)) as advance:
            checks = []
            for name in names:
                checks.append(eb.verify(trajs[name], duration, sig, args.runs, args.seed, name))
                advance()
    total = time.perf_counter() - t0
    prof_sig = profile.sigmas()
    rows = []
    for kind, label in eb.ERROR_KINDS.items():
        blk = BLOCKS[kind]
        rows.append(
            [
                f"{kind} ({label})",
                f"{sig[kind] * blk.display_scale:.4g} {blk.display_unit}",
                f"{prof_sig[kind][0] * blk.display_scale:.4g}",
                f"{sig[kind] / prof_sig[kind][0]:.2f}" if prof_sig[kind][0] > 0 else "-",
                worst.get(kind, "-"),
            ]
        )
    kappa = eb.containment_factor()
    console.print(
        table(
            f"accuracy requirements: horizontal error <= {bound:.0f} m over {duration:.0f} s "
            f"({eb.CONTAINMENT:.0%}, RSS, equal allocation over {len(eb.ERROR_KINDS)} kinds)",
            ["error kind", "largest 1 sigma", f"profile {profile.name}", "ratio", "worst motion"],
            rows,
        )
    )
    vrows = []
    for c in checks:
        vrows.append(
            [
                c.motion,
                f"{c.max_error.max():.0f}",
                f"{np.mean(c.max_error <= bound):.0%}",
                f"{np.median(c.max_error / c.linear):.3f}",
            ]
        )
    all_err = np.concatenate([c.max_error for c in checks])
    console.print(
        table(
            f"forward check: free-inertial SINS, {args.runs} random draws of the derived errors",
            ["motion", "largest horizontal error, m", "runs within the bound", "SINS / linear"],
            vrows,
        )
    )
    console.print(
        f"{np.mean(all_err <= bound):.0%} of {len(all_err)} runs stay within {bound:.0f} m "
        f"(design: {eb.CONTAINMENT:.0%} at each instant, kappa = {kappa:.2f}); "
        f"largest {all_err.max():.0f} m. Time {total:.1f} s."
    )
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["kind", "sigma_max_si", "display_unit", "sigma_max_display", "worst_motion"])
        for kind in eb.ERROR_KINDS:
            blk = BLOCKS[kind]
            w.writerow(
                [
                    kind,
                    f"{sig[kind]:.6g}",
                    blk.display_unit,
                    f"{sig[kind] * blk.display_scale:.6g}",
                    worst.get(kind, ""),
                ]
            )

    return 0
