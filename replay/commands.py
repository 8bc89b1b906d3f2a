"""The work behind each ``replay`` subcommand, with progress and a closing summary."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rich.console import Console
from rich.markup import escape

from foundation.arrow import settle_arrow_without_pandas
from foundation.atomic import output_path, refuse_existing, refuse_input_as_output
from foundation.errors import InputError
from foundation.progress import Stages, console, table
from fusion import observability, warmup
from fusion.alignment import stationary_end
from fusion.filter import (
    OPTION_FIELDS,
    CovarianceSink,
    FilterConfig,
    TransitionSink,
    default_outage,
    discard_covariance,
    outage_problem,
    outage_span,
    run_filter,
)
from fusion.history import RunHistory
from fusion.measurements import MEASUREMENTS
from fusion.profile import Profile, load_profile
from fusion.result import RunResult
from fusion.streams import Streams
from fusion.summary import Figures, run_figures
from recordings.background import BackgroundRecording

if TYPE_CHECKING:  # the pipeline (and its spline fitting) is imported only when ingesting
    from ingest.pipeline import IngestReport

#: the IMU rate ``replay run`` ingests at (``replay ingest --rate`` may choose another)
DEFAULT_RATE_HZ = 100.0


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
    if report.reconstruction is not None:  # verdict, figures, noise, cut-offs, masks
        rows.extend(report.reconstruction.summary_rows())
    if report.output:
        rows.append(["output", _size(report.output, report.output_bytes)])
    for k, v in report.timings.items() if timings else ():
        rows.append([f"time: {k}", f"{v:.2f} s"])
    for w in report.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    console.print(table("ingest", ["", "value"], rows))


def load_segments(
    source: Path,
    imu: str,
    seed: int,
    columns: str | None,
    stages: Stages,
    rebuild: bool = False,
    fmt: str = "auto",
    aircraft: str | None = None,
) -> tuple[list[tuple[Streams, IngestReport | None]], str]:
    """Streams of each segment of ``source`` (:mod:`ingest.segments`), in time order, and a
    line saying where they came from: an MCAP is read; a telemetry CSV is ingested into the
    cache (:mod:`ingest.cache`), or the cached ingest reused while everything it depends on is
    unchanged (``rebuild`` makes it anew); a ULog or IMU + GNSS CSV is read each time (``replay
    ingest`` makes an MCAP of it)."""
    from ingest import cache
    from ingest.log_streams import check_heading
    from ingest.mcap_blocks import HOLD_STEPS
    from ingest.mcap_read import read_mcap
    from ingest.segments import split_streams
    from ingest.ulog import detect_format, read_imu_log

    if source.suffix.lower() == ".mcap" and fmt == "auto":
        with stages.stage("MCAP read", 1):
            parts = split_streams(read_mcap(source, HOLD_STEPS))
        return [(s, None) for s in parts], f"{source} (read)"
    if not source.exists():
        raise InputError("the file does not exist.", "Check the path.", path=source)
    kind = detect_format(source, fmt)
    if kind != "telemetry":
        streams, report = read_imu_log(source, kind, stages=stages)
        check_heading(streams, load_profile(imu))  # a start the filter could not make
        return [(streams, report)], f"{source} ({kind}, read)"
    key = cache.cache_key(source, columns, imu, seed, DEFAULT_RATE_HZ, aircraft)
    mcap = cache.cache_path(source, imu, seed, key)
    if not rebuild:
        with stages.stage("MCAP read (cache)", 1):
            parts = cache.lookup(mcap, key)
        if parts is not None:
            return [(s, None) for s in parts], _where(parts, mcap, "reused")
    mcap.parent.mkdir(parents=True, exist_ok=True)
    from ingest.pipeline import ingest_segments

    made = ingest_segments(
        source,
        mcap,
        imu=imu,
        seed=seed,
        columns=columns,
        stages=stages,
        cache_key=key,
        aircraft=aircraft,
    )
    if mcap.parent == cache.user_cache_dir():
        cache.prune()
    return made, _where([s for s, _ in made], mcap, "written")


def _where(parts: list[Streams], mcap: Path, how: str) -> str:
    """The cache line of the closing table: the file, its size, reused or written."""
    segments = f", {len(parts)} segments" if len(parts) > 1 else ""
    return f"{_size(mcap)}{segments}, {how}"


def run_one(
    streams: Streams,
    profile: Profile,
    config: FilterConfig,
    stages: Stages,
    label: str = "",
    covariance: CovarianceSink | None = None,
    transitions: TransitionSink | None = None,
) -> RunResult:
    n_steps = len(streams.gnss.t)
    t0 = time.perf_counter()
    with stages.stage(f"filter {label}".strip(), n_steps) as advance:
        result = run_filter(
            streams, profile, config, advance, covariance=covariance, transitions=transitions
        )
    result.timings["filter_s"] = time.perf_counter() - t0
    return result


def run_segments(
    parts: list[tuple[Streams, IngestReport | None]],
    profile: Profile,
    config: FilterConfig,
    stages: Stages,
    label: str = "",
    covariance: CovarianceSink | None = None,
    transitions: TransitionSink | None = None,
) -> RunResult:
    """:func:`run_one` on each segment in turn (seed ``config.seed + i``), joined into one
    result; a filter start without alignment is a warning in ``properties["warnings"]``;
    ``covariance``, ``transitions``: where the covariance history and the transitions go
    (:func:`fusion.filter.run_filter`), segment after segment."""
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
        seg_config = replace(config, seed=config.seed + i)
        res = run_one(streams, profile, seg_config, stages, seg_label, covariance, transitions)
        at_rest = started_at_rest(res)
        starts.append("alignment" if at_rest else "airborne")
        if not at_rest:
            warnings.append(airborne_start_warning(profile, streams.truth.span()[0], where))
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
    rows = [[f"time: {k}", f"{v:.2f} s"] for k, v in (timings or {}).items()]
    rows += [[f"output: {k}", v] for k, v in (outputs or {}).items()]
    print_figures(run_figures(result), console, rows)


def print_figures(fig: Figures, out: Console, extra_rows: list[list[str]] | None = None) -> None:
    """The instrument table, then the run table (figures, then ``extra_rows``), on ``out``:
    the one rendering of :func:`recordings.report.summary_rows`, for run and report."""
    from recordings import report

    inst, rows = report.summary_rows(fig)
    # the instrument errors first, so that the run's table (errors, times, outputs) ends it
    out.print(table(report.INSTRUMENT_TITLE, report.INSTRUMENT_COLUMNS, inst))
    out.print(table(report.RUN_TITLE, report.RUN_COLUMNS, rows + (extra_rows or [])))


def compare_summary(results: dict[str, RunResult]) -> None:
    """The four filter variants side by side."""
    rows = []
    for label, res in results.items():
        fig = run_figures(res)
        o = fig.outages[0] if fig.outages else None
        end, sig, mx = (o.radial_end_m, o.sigma_end_m, o.radial_max_m) if o else (np.nan,) * 3
        rows.append([label, f"{end:.1f}", f"{sig:.1f}", f"{mx:.1f}", f"{fig.rms_horizontal_m:.2f}"])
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


def outages_from_args(
    parts: list[Streams], lengths: list[float], starts: list[float]
) -> tuple[tuple[float, float], ...]:
    """The outage windows of ``--outage`` / ``--outage-start`` (s, already parsed), each checked
    to lie in the airborne part of a segment after its alignment; a default start centres the
    window in the airborne part of the longest segment."""
    if len(starts) > len(lengths):
        raise InputError(
            f"{len(starts)} --outage-start but {len(lengths)} --outage.",
            "Give each start its outage length, e.g. --outage 600s --outage-start 3600.",
        )
    spans = [outage_span(s.gnss.t, s.gnss.h, stationary_end(s.gnss)) for s in parts]
    longest = max(parts, key=lambda s: s.duration)
    windows: list[tuple[float, float]] = []
    for i, length in enumerate(lengths):
        w = (starts[i], starts[i] + length) if i < len(starts) else default_outage(longest, length)
        problems = [outage_problem(w, span) for span in spans]
        if all(problems):
            valid = ", ".join(f"{lo:.0f}-{hi:.0f} s" for lo, hi in spans if hi > lo) or "none"
            raise InputError(
                f"{problems[0]}.",
                "An outage must lie wholly in the airborne part of the record after the "
                f"alignment (s since the first sample: {valid}); shorten it or move "
                "--outage-start.",
                where=f"option --outage {length:g}s"
                + (f" --outage-start {starts[i]:g}" if i < len(starts) else ""),
            )
        fixes = [s.gnss.t[1:] for s in parts]  # a segment's first fix starts its filter
        if not any(np.any((t >= w[0]) & (t < w[1])) for t in fixes):
            # else the summary has no outage row: another experiment than the one asked
            steps = [float(np.median(np.diff(s.gnss.t))) for s in parts if len(s.gnss.t) > 1]
            apart = f" (they are {max(steps):.3g} s apart)" if steps else ""
            raise InputError(
                f"the outage {w[0]:g}-{w[1]:g} s holds no GNSS fix after the first{apart}, so "
                "it would leave nothing out.",
                "Give a longer outage, at least the interval between fixes.",
                where=f"option --outage {length:g}s",
            )
        for a, b in windows:
            if w[0] < b and a < w[1]:
                raise InputError(
                    f"the outages {a:.0f}-{b:.0f} s and {w[0]:.0f}-{w[1]:.0f} s overlap.",
                    "Give windows that do not overlap (or one longer outage).",
                )
        windows.append(w)
    return tuple(windows)


def cmd_run(args) -> int:
    source = Path(args.input)
    out = output_path(args.output, source.with_suffix(".rrd"))
    refuse_input_as_output(source, out)
    refuse_existing(out, args.force)
    profile = load_profile(args.imu)
    t_start = time.perf_counter()
    # on a fresh install, a second process compiles the filter's kernels while this one reads
    # and ingests the flight (fusion/warmup.py); it is left to finish even if this run fails
    compiling = warmup.start()
    with Stages(quiet=args.quiet) as stages:
        parts, cache_line = load_segments(
            source,
            args.imu,
            args.seed,
            args.columns,
            stages,
            rebuild=args.rebuild,
            fmt=getattr(args, "format", "auto"),
            aircraft=args.aircraft,
        )
        outages = outages_from_args(
            [s for s, _ in parts], args.outage or [], args.outage_start or []
        )
        config = FilterConfig.from_options(args, outages, args.seed)
        properties = _properties(parts[0][0], profile, config)
        reports = [report for _, report in parts if report is not None]
        segments = segment_rows([streams for streams, _ in parts])
        if compiling is not None:
            with stages.stage("compiling the filter's kernels (first run only)", 1):
                warmup.finish(compiling)
        # The recording is written beside the filter and takes its covariance history chunk
        # by chunk; the smoother needs that history, and its transitions, whole: they go to
        # temporary files (fusion.history), and it writes its own recording.
        recording, history = None, None
        settle_arrow_without_pandas()  # a run reusing its MCAP imports no pandas
        if args.smooth:
            history = RunHistory(config.layout.size)
        else:
            recording = BackgroundRecording(out, config.layout, MEASUREMENTS, properties)
        try:
            sink = recording.covariance if recording else history.covariance
            result = run_segments(
                parts,
                profile,
                config,
                stages,
                covariance=sink,
                transitions=history.transitions if history else None,
            )
            if history is not None:
                history.attach(result)
            variants = {}
            if args.compare:
                for states in (15, 33):
                    for tuning in ("theoretical", "recommended"):
                        # the variants are not smoothed: no transitions kept
                        cfg = replace(config, states=states, tuning=tuning, keep_transition=False)
                        label = f"{states} states, {tuning}"
                        variants[label] = (
                            result
                            if (states, tuning) == (config.states, config.tuning)
                            else run_segments(
                                parts, profile, cfg, stages, label, discard_covariance
                            )
                        )
            # the rest needs the results only: the flight's 100 Hz streams (~50 MB per
            # flight-hour) are let go before mu_i and the recording add theirs
            del parts
            with stages.stage("mu, mu_i", 1):
                observability.fill(result, profile)
            smoothed = None
            if args.smooth:
                from fusion.smoother import outage_comparison, smooth

                with stages.stage("smoother", 1):
                    smoothed = smooth(result, open_loop=config.open_loop)
                outages_cmp = outage_comparison(result, smoothed)
                result.properties["smoother"] = {"outages": outages_cmp}
            result.properties.update(properties)
            result.timings.update({f"{k}_s": v for k, v in stages.timings.items()})
            with stages.stage("recording", 1):
                if smoothed is not None:
                    from recordings.smoother import write_recording

                    write_recording(result, smoothed, out, force=True)
                else:
                    recording.finish(result)
        except BaseException:
            if recording is not None:
                recording.abort()
            raise
    total = time.perf_counter() - t_start
    for report in reports:
        ingest_summary(report, timings=False)
    segments_table(segments, [seg["start"] for seg in result.properties.get("segments", [])])
    outputs = {"MCAP": cache_line}
    outputs["recording"] = _size(out)
    run_summary(result, stages.timings | {"total (wall)": total}, outputs)
    if smoothed is not None:
        from recordings.smoother import summary_rows

        rows = summary_rows(result.properties["smoother"]["outages"])
        console.print(table("RTS smoother against the filter", ["", "filter", "smoother"], rows))
        for stack in (smoothed.covariance, history):
            stack.close()  # their temporary files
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
        "reconstruction": streams.metadata.get("reconstruction", {}),
        "utc_start": run.get("utc_start"),
        "utc_start_unix_s": run.get("utc_start_unix_s"),
        "imu_profile": profile.name,
        "drawn_errors": streams.metadata.get("errors", {}),
        "filter": {
            "variant": f"{config.states} states, {config.tuning} tuning"
            + (", open loop" if config.open_loop else "")
            + (", baro" if config.baro else ""),
            **{name: getattr(config, name) for name in OPTION_FIELDS},
            "outages": [list(o) for o in config.outages],
        },
    }


def cmd_ingest(args) -> int:
    source = Path(args.input)
    out = output_path(args.output, source.with_suffix(".mcap"))
    refuse_input_as_output(source, out)
    refuse_existing(out, args.force)
    t0 = time.perf_counter()
    with Stages(quiet=args.quiet) as stages:
        from ingest.pipeline import ingest_segments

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
            aircraft=args.aircraft,
        )
    for _, report in parts:
        report.timings["total"] = time.perf_counter() - t0
        ingest_summary(report)
    segments_table(segment_rows([streams for streams, _ in parts]))
    return 0


def segment_rows(parts: list[Streams]) -> list[list[str]]:
    """The cells of :func:`segments_table` for each segment of a record split at its gaps."""
    return [
        [
            f"{i + 1} of {len(parts)}",
            "{:.0f}-{:.0f} s".format(*s.truth.span()),
            f"{s.duration:.0f} s",
            str(len(s.gnss.t)),
            str(s.metadata.get("run", {}).get("seed", "")),
        ]
        for i, s in enumerate(parts)
    ]


def segments_table(rows: list[list[str]], starts: list[str] | None = None) -> None:
    """One row per segment (:func:`segment_rows`), with each filter start if ``starts`` are
    given (nothing for a single segment)."""
    if len(rows) < 2:
        return
    rows = [row + ([starts[i]] if starts else []) for i, row in enumerate(rows)]
    columns = ["segment", "time since the first sample", "duration", "fixes", "seed"]
    console.print(table("segments", columns + (["filter start"] if starts else []), rows))


def cmd_cache(args) -> int:
    """``replay cache [--clear]``: the user cache folder's MCAP files (used where an input's own
    folder is not writable), or remove them all."""
    from ingest import cache

    files = cache.entries()
    folder = cache.user_cache_dir()
    total = sum(p.stat().st_size for p in files)
    if args.clear:
        for p in files:
            p.unlink(missing_ok=True)
        console.print(f"removed {len(files)} files ({total / 1e6:.1f} MB) from {folder}")
        return 0
    rows = [[p.name, f"{p.stat().st_size / 1e6:.1f} MB"] for p in files]
    rows.append(["total", f"{total / 1e6:.1f} MB of {cache.CACHE_CAP_BYTES / 1e9:.1f} GB"])
    console.print(table(f"cache {folder}", ["file", "size"], rows))
    return 0


def cmd_report(args) -> int:
    """``replay report RUN.rrd [--json]``: the run's summary from its recording alone, on
    stdout (it is the output, not the log): the tables of ``replay run``, or with ``--json``
    the figures and the provenance as JSON."""
    from recordings import report

    fig, meta = report.read_figures(args.recording)
    if getattr(args, "json", False):
        print(json.dumps(report.as_json(fig, meta), indent=2))
        return 0
    out = Console(width=console.width)  # stdout, as wide as the log's console
    out.print(table(report.PROVENANCE_TITLE, ["", "value"], report.provenance_rows(meta)))
    print_figures(fig, out)
    return 0


def cmd_export(args) -> int:
    """``replay export RUN.rrd -o RUN.parquet|RUN.csv [--force]``: every series of a recording
    as one table (:mod:`recordings.export`)."""
    from recordings import export

    source, out = Path(args.recording), Path(args.output)
    frame = export.write(source, out, force=args.force)  # refuses before it reads
    console.print(f"{source} -> {_size(out)}: {len(frame)} rows, {len(frame.columns)} columns")
    return 0
