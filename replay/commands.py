"""The work behind each ``replay`` subcommand, with progress and a closing summary."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.markup import escape

from fusion import observability
from fusion.filter import FilterConfig, default_outage, run_filter
from fusion.result import RunResult
from fusion.summary import (
    chi2_band,
    instrument_rows,
    navigation_nees,
    outage_metrics,
    rms_with_gnss,
)
from ingest.imu import Profile, load_profile
from ingest.pipeline import IngestReport, ingest_segments
from ingest.streams import Streams
from replay.atomic import refuse_existing, refuse_input_as_output
from replay.errors import InputError
from replay.progress import Stages, console, table

DURATION_UNITS = {"h": 3600.0, "min": 60.0, "m": 60.0, "s": 1.0}
LENGTH_UNITS = {"km": 1000.0, "nmi": 1852.0, "m": 1.0}


def parse_quantity(
    text: str, units: dict[str, float], what: str, example: str, zero_ok: bool = False
) -> float:
    """A positive (or, with ``zero_ok``, non-negative) number with an optional unit suffix from
    ``units`` (the first matching suffix wins, so list longer ones first), in the base unit;
    an :class:`InputError` otherwise."""
    t = text.strip().lower()
    scale = 1.0
    for suffix, factor in units.items():
        if t.endswith(suffix):
            t, scale = t[: -len(suffix)], factor
            break
    try:
        value = float(t) * scale
    except ValueError:
        raise InputError(f"{text!r} is not a {what}.", f"Write it like {example}.") from None
    if value < 0 or (value == 0 and not zero_ok):
        raise InputError(f"{text!r} is not positive.", f"A {what} is above 0, like {example}.")
    return value


def parse_duration(text: str) -> float:
    """``"2000s"``, ``"33min"``, ``"1.5h"`` or a plain number of seconds, to seconds."""
    return parse_quantity(
        text, DURATION_UNITS, "duration", '"2000s", "30min" or "1.5h"', zero_ok=True
    )


def parse_length(text: str) -> float:
    """``"1000m"``, ``"2km"``, ``"1nmi"`` or a plain number of metres, to metres."""
    return parse_quantity(text, LENGTH_UNITS, "length", '"1000m" or "2km"')


def ingest_summary(report: IngestReport, timings: bool = True) -> None:
    """The closing table of an ingest; ``timings=False`` leaves the stage times to the caller's
    own table (``replay run`` lists every stage once)."""
    rows = [
        ["duration", f"{report.duration_s:.0f} s ({report.duration_s / 3600:.2f} h)"],
        ["telemetry samples", report.samples_in],
        ["100 Hz steps", report.steps],
    ]
    for k, v in report.residual_rms.items():
        rows.append([f"spline - samples RMS, {k}", np.array2string(v, precision=4)])
    for k, v in report.sensor_rms.items():
        rows.append([f"recorded - trajectory RMS, {k}", np.array2string(v, precision=5)])
    if report.output:
        rows.append(["output", _size(report.output, report.output_bytes)])
    for k, v in report.timings.items() if timings else ():
        rows.append([f"time: {k}", f"{v:.2f} s"])
    for w in report.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    console.print(table("ingest", ["", "value"], rows))


def cached_mcap(source: Path, imu: str, seed: int) -> Path:
    """Where ``replay run`` keeps the MCAP of a telemetry file (``NAME-IMU-seedN.mcap`` beside
    it; a record with gaps has one file per segment, see :func:`ingest.segments.segment_paths`)."""
    return source.with_name(f"{source.stem}-{imu}-seed{seed}.mcap")


def load_segments(
    source: Path,
    imu: str,
    seed: int,
    columns: str | None,
    stages: Stages,
    force: bool = False,
    fmt: str = "auto",
) -> list[tuple[Streams, IngestReport | None]]:
    """Streams of each segment of ``source`` (:mod:`ingest.segments`), in time order: an MCAP
    is read; a telemetry CSV is ingested, its MCAPs beside it (``NAME-IMU-seedN.mcap``, or
    ``...-seg1of2.mcap`` ...) reused when up to date; a ULog or IMU + GNSS CSV is read each time
    (``replay ingest`` makes an MCAP of it)."""
    from ingest.mcap_io import read_mcap
    from ingest.pipeline import columns_digest, ingest_segments
    from ingest.segments import segment_paths
    from ingest.ulog import detect_format, read_imu_log

    if source.suffix.lower() == ".mcap" and fmt == "auto":
        with stages.stage("MCAP read", 1):
            return [(read_mcap(source), None)]
    if not source.exists():
        raise InputError("the file does not exist.", "Check the path.", path=source)
    mcap = cached_mcap(source, imu, seed)
    kind = detect_format(source, fmt)
    if kind != "telemetry":
        return [read_imu_log(source, kind, stages=stages)]
    cached = segment_paths(mcap)
    if cached and not force and all(p.stat().st_mtime >= source.stat().st_mtime for p in cached):
        with stages.stage("MCAP read (reused)", 1):
            parts = [read_mcap(p) for p in cached]
        digest = hashlib.sha256(source.read_bytes()).hexdigest()
        name = load_profile(imu).name
        mapped = columns_digest(columns)
        if all(
            s.metadata.get("run", {}).get("input_sha256") == digest
            and s.metadata.get("run", {}).get("columns_sha256") == mapped
            and s.metadata.get("profile", {}).get("name") == name
            and s.metadata.get("run", {}).get("seed") == seed + i
            for i, s in enumerate(parts)
        ):
            return [(s, None) for s in parts]
    return ingest_segments(source, mcap, imu=imu, seed=seed, columns=columns, stages=stages)


def run_one(
    streams: Streams, profile: Profile, config: FilterConfig, stages: Stages, label: str = ""
) -> RunResult:
    n_steps = len(streams.gnss.t)
    t0 = time.perf_counter()
    with stages.stage(f"filter {label}".strip(), n_steps) as advance:
        result = run_filter(streams, profile, config, progress=advance)
    result.timings["filter_s"] = time.perf_counter() - t0
    return result


def run_segments(
    parts: list[tuple[Streams, IngestReport | None]],
    profile: Profile,
    config: FilterConfig,
    stages: Stages,
    label: str = "",
) -> RunResult:
    """:func:`run_one` on each segment in turn (seed ``config.seed + i``), joined into one
    result; a filter start without alignment is a warning in ``properties["warnings"]``."""
    from ingest.segments import airborne_start_warning, concat_results, started_at_rest

    results, starts, warnings = [], [], []
    for i, (streams, _) in enumerate(parts):
        if config.baro and not np.isfinite(streams.baro.h).all():
            raise InputError(
                "the input has no barometric height.",
                "Run without --baro.",
                path=streams.metadata.get("run", {}).get("input"),
            )
        where = f"segment {i + 1} of {len(parts)}: " if len(parts) > 1 else ""
        seg_label = f"{label} {where}".strip().rstrip(":")
        res = run_one(streams, profile, replace(config, seed=config.seed + i), stages, seg_label)
        at_rest = started_at_rest(res)
        starts.append("alignment" if at_rest else "airborne")
        if not at_rest:
            warnings.append(airborne_start_warning(profile, float(streams.truth.t[0]), where))
        results.append(res)
    result = concat_results(results, starts)
    result.properties["warnings"] = warnings
    return result


def run_summary(
    result: RunResult,
    timings: dict[str, float] | None = None,
    outputs: dict[str, str] | None = None,
) -> None:
    """The closing table of ``replay run``: errors, consistency, then the wall time of each stage
    (``timings``, s) and where the outputs went (``outputs``, name to text)."""
    for w in result.properties.get("warnings", []):
        console.print(f"[yellow]warning:[/] {escape(w)}")
    rows = []
    for o in outage_metrics(result):
        rows.append(
            [
                f"outage {o['start_s']:.0f}-{o['end_s']:.0f} s: radial error at end",
                f"{o['radial_end_m']:.1f} m (1σ {o['sigma_end_m']:.1f} m)",
            ]
        )
        rows.append(["  max radial error within", f"{o['radial_max_m']:.1f} m"])
    rms = rms_with_gnss(result)
    rows.append(["RMS with GNSS: position N H E", _fmt(rms["position"], "m")])
    rows.append(["RMS with GNSS: velocity N H E", _fmt(rms["velocity"], "m/s")])
    rows.append(
        ["RMS with GNSS: heading pitch roll", _fmt(np.degrees(rms["attitude"]) * 60, "arcmin")]
    )
    nees = navigation_nees(result)
    lo, hi = chi2_band(9)
    rows.append(
        [
            "navigation NEES: mean, inside 95 % band",
            f"{np.mean(nees):.2f}, {np.mean((nees > lo) & (nees < hi)) * 100:.0f} %",
        ]
    )
    al = result.properties.get("alignment", {})
    if al.get("alignment_s"):
        rows.append(
            [
                "alignment: heading error left",
                f"{np.degrees(al['heading_error_rad']) * 60:.2f} arcmin (method's "
                f"eps_E/(W cos phi): {np.degrees(al['heading_error_method_rad']) * 60:.2f})",
            ]
        )
    for k, v in (timings or {}).items():
        rows.append([f"time: {k}", f"{v:.2f} s"])
    for k, v in (outputs or {}).items():
        rows.append([f"output: {k}", v])
    inst = [
        [n, u, f"{t:+.4g}", f"{e:+.4g}", f"{s:.3g}"] for n, u, t, e, s in instrument_rows(result)
    ]
    # the instrument errors first, so that the run's table (errors, times, outputs) ends it
    console.print(
        table("instrument errors at the end", ["state", "unit", "truth", "estimate", "σ"], inst)
    )
    console.print(table("run", ["", "value"], rows))


def _fmt(v: np.ndarray, unit: str) -> str:
    return " ".join(f"{x:.3f}" for x in v) + f" {unit}"


def compare_summary(results: dict[str, RunResult]) -> None:
    """The four filter variants side by side."""
    rows = []
    for label, res in results.items():
        outs = outage_metrics(res)
        rms = rms_with_gnss(res)
        end = outs[0]["radial_end_m"] if outs else float("nan")
        mx = outs[0]["radial_max_m"] if outs else float("nan")
        sig = outs[0]["sigma_end_m"] if outs else float("nan")
        rows.append(
            [
                label,
                f"{end:.1f}",
                f"{sig:.1f}",
                f"{mx:.1f}",
                f"{np.hypot(rms['position'][0], rms['position'][2]):.2f}",
            ]
        )
    console.print(
        table(
            "filter variants on the same data",
            [
                "variant",
                "radial at outage end (m)",
                "1σ (m)",
                "max in outage (m)",
                "horizontal RMS with GNSS (m)",
            ],
            rows,
        )
    )


def outages_from_args(streams: Streams, lengths: list[str], starts: list[str]):
    windows = []
    for i, length in enumerate(lengths):
        dur = parse_duration(length)
        if i < len(starts):
            a = parse_duration(starts[i])
            windows.append((a, a + dur))
        else:
            windows.append(default_outage(streams, dur))
    return tuple(windows)


def cmd_run(args) -> int:
    source = Path(args.input)
    out = Path(args.output) if args.output else source.with_suffix(".rrd")
    refuse_input_as_output(source, out)
    refuse_existing(out, args.force)
    profile = load_profile(args.imu)
    t_start = time.perf_counter()
    with Stages(quiet=args.quiet) as stages:
        parts = load_segments(
            source, args.imu, args.seed, args.columns, stages, fmt=getattr(args, "format", "auto")
        )
        # default outages in the longest segment; provenance from the first
        streams = max((s for s, _ in parts), key=lambda s: s.duration)
        outages = outages_from_args(streams, args.outage or [], args.outage_start or [])
        config = FilterConfig.from_options(args, outages, args.seed)
        result = run_segments(parts, profile, config, stages)
        with stages.stage("mu, mu_i", 1):
            observability.fill(result, profile)
        smoothed = None
        if args.smooth:
            from fusion.smoother import outage_comparison, smooth

            with stages.stage("smoother", 1):
                smoothed = smooth(result, open_loop=config.open_loop)
            result.properties["smoother"] = {"outages": outage_comparison(result, smoothed)}
        variants = {}
        if args.compare:
            for states in (15, 33):
                for tuning in ("theoretical", "recommended"):
                    cfg = replace(config, states=states, tuning=tuning)
                    label = f"{states} states, {tuning}"
                    variants[label] = (
                        result
                        if (states, tuning) == (config.states, config.tuning)
                        else run_segments(parts, profile, cfg, stages, label)
                    )
        result.properties.update(_properties(parts[0][0], profile, config))
        result.timings.update({f"{k}_s": v for k, v in stages.timings.items()})
        from recordings.rrd import write

        with stages.stage("recording", 1):
            if smoothed is not None:
                from fusion.smoother import write_recording

                write_recording(result, smoothed, out, force=True)
            else:
                write(result, out, force=True)
    total = time.perf_counter() - t_start
    reports = [report for _, report in parts if report is not None]
    for report in reports:
        ingest_summary(report, timings=False)
    outputs = {}
    if any(r.output for r in reports):
        outputs["MCAP"] = ", ".join(_size(r.output) for r in reports if r.output)
    elif not reports and source.suffix.lower() != ".mcap":
        from ingest.segments import segment_paths

        reused = segment_paths(cached_mcap(source, args.imu, args.seed))
        outputs["MCAP (reused)"] = ", ".join(_size(path) for path in reused)
    outputs["recording"] = _size(out)
    run_summary(result, stages.timings | {"total (wall)": total}, outputs)
    if smoothed is not None:
        from fusion.smoother import summary_rows

        rows = summary_rows(result.properties["smoother"]["outages"])
        console.print(table("RTS smoother against the filter", ["", "filter", "smoother"], rows))
    if variants:
        compare_summary(variants)
    console.print(f"open the recording with `rerun {out}`")
    if args.open:
        import subprocess

        subprocess.Popen(["rerun", str(out)])
    return 0


def _size(path: Path, nbytes: int | None = None) -> str:
    """A path with its size, ``nbytes`` if known, else as the file system says."""
    return f"{path} ({(path.stat().st_size if nbytes is None else nbytes) / 1e6:.1f} MB)"


def _properties(streams: Streams, profile: Profile, config: FilterConfig) -> dict:
    """Provenance for the recording (read back by ``replay report``)."""
    run = streams.metadata.get("run", {})
    return {
        "input": {"file": run.get("input"), "sha256": run.get("input_sha256")},
        "seed": run.get("seed"),
        "tool_version": run.get("version"),
        "imu_profile": profile.name,
        "drawn_errors": streams.metadata.get("errors", {}),
        "filter": {
            "variant": f"{config.states} states, {config.tuning} tuning"
            + (", open loop" if config.open_loop else "")
            + (", baro" if config.baro else ""),
            "states": config.states,
            "tuning": config.tuning,
            "q_scale": config.q_scale,
            "r_scale": config.r_scale,
            "p0_scale": config.p0_scale,
            "open_loop": config.open_loop,
            "baro": config.baro,
            "outages": [list(o) for o in config.outages],
        },
    }


def cmd_ingest(args) -> int:
    source = Path(args.input)
    out = Path(args.output) if args.output else source.with_suffix(".mcap")
    refuse_input_as_output(source, out)
    refuse_existing(out, args.force)
    t0 = time.perf_counter()
    with Stages(quiet=args.quiet) as stages:
        parts = ingest_segments(
            source,
            out,
            imu=args.imu,
            seed=args.seed,
            columns=args.columns,
            rate_hz=args.rate,
            stages=stages,
            fmt=getattr(args, "format", "auto"),
            force=args.force,
        )
    for _, report in parts:
        report.timings["total"] = time.perf_counter() - t0
        ingest_summary(report)
    return 0


def cmd_report(args) -> int:
    from recordings.report import summary

    print(summary(args.recording), end="")  # the report is the output: stdout, not the log
    return 0


def dumps(obj: object) -> str:
    return json.dumps(obj, indent=2, default=str)
