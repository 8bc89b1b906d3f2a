"""The work behind ``replay observability``, ``replay sensitivity`` and ``replay requirements``.

``replay observability`` (method section 5): the nine-motion study of :mod:`ingest.motion_study`
(each of the nine test motions simulated and run through the 33-state filter with GNSS
throughout; the class of the 30 quantities by the algebraic measures along the nominal motion
and by the filter's own covariance, and where they disagree), as tables, ``obs.csv``,
``obs-details.csv`` and a recording (:func:`recordings.studies.write_observability_rrd`).

``replay sensitivity`` (method sections 5 and 8): each of the 24 instrument errors alone, at
the profile's 1-sigma, propagated by the linear model (RK4 along the nominal motion, 1 s steps)
with no GNSS over the autonomous time T, on the stationary unit at psi = 0, 45, 90 deg, on the
three stand rotations (each from an exact start and after a stationary alignment over the first
25 s made with the same error, which is how a unit starts on the ground) and on a window of the
flight (exact start; :func:`ingest.motion_study.sensitivity_conditions`). The normalised radial
error ``dr*_i = 100 mean_t r_i(t)^2 / sum_j mean_t r_j(t)^2`` (%) is each error's share of the
time-mean-square horizontal error: independent errors add in variance, so the shares sum to
100 %. The method's claim "for sensors of one accuracy class gyro drift dominates" is tested per
condition: does the drift's summed share exceed every other kind's?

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

import csv
import time
from pathlib import Path

import numpy as np

from foundation.atomic import atomic_output, output_path, refuse_existing
from foundation.errors import InputError
from foundation.progress import Stages, console, table
from fusion import error_budget as eb
from fusion import observability_classes as classes
from fusion import observability_measures as om
from fusion import observability_study as ost
from fusion.profile import load_profile
from fusion.states import BLOCKS
from ingest.motion_study import (
    COMMON_ROTATION_RTOL,
    Cell,
    MotionStudy,
    class_table,
    legend,
    requirements,
    sensitivity_conditions,
    study,
)
from ingest.motions import MOTIONS, motion_spec
from recordings.studies import write_observability_rrd, write_sensitivity_rrd

# --- output -------------------------------------------------------------------------------------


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
    write_observability_rrd(rrd, studies, force=True)
    print_study(studies, total)
    console.print(f"classes: {out}; numbers: {details}; recording: {rrd}")
    return 0


# --- sensitivity study and accuracy requirements (method section 8) -----------------------------

#: the bundled flight, for the sensitivity study's flight column
BUNDLED_FLIGHT = Path(__file__).resolve().parents[1] / "il96.csv"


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
    write_sensitivity_rrd(rrd, responses, rows, heads)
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


def motion_names(text: str) -> list[str]:
    """``"all"`` or comma-separated motion names or numbers, in the method's order."""
    if text.strip().lower() == "all":
        return list(MOTIONS)
    out = []
    for item in text.split(","):
        item = item.strip()
        try:
            out.append(motion_spec(int(item) if item.isdigit() else item).name)
        except KeyError as exc:
            raise InputError(str(exc).strip("'\""), "See `replay requirements --help`.") from None
    return out


def cmd_requirements(args) -> int:
    bound = args.max_error
    duration = args.duration
    names = motion_names(args.motions)
    profile = load_profile(args.imu)
    out = output_path(args.output, Path(args.output))
    refuse_existing(out, args.force)
    t0 = time.perf_counter()
    with Stages(quiet=args.quiet) as stages:
        req = requirements(names, duration, profile, bound, args.runs, args.seed, stages)
    sig, worst, checks = req.sigma, req.worst, req.checks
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
