"""Experiments at scale: ``replay compare`` and ``replay sweep``: their command lines and
the sweep spec they read.

The work behind them lives below: one run, its key and the work of a task in
:mod:`replay.runs`; where tasks run in :mod:`replay.backends`; the plan and the compare
and sweep drivers in :mod:`replay.sweep_runs`; the result log and CSV in
:mod:`replay.results`; statistics over seeds in :mod:`replay.run_statistics`.

Sweep spec (TOML; paths relative to the spec file)::

    input = "il96.csv"              # required
    seeds = 20                      # 0..19; or a list [0, 3, 7]; or {start = 100, count = 20}
    columns = "recorder-frd"        # optional column map of the input
    [defaults]                      # optional, applies to every configuration
    outage = "2000s"
    [grid]                          # optional: every combination of these lists
    states = [15, 33]
    tuning = ["theoretical", "recommended"]
    data_imu = ["navigation", "navigation-gm"]
    outage = ["500s", "2000s"]
    outage_start = ["default", "3000s"]
    q_scale = [0.1, 1.0]
    [[config]]                      # optional: explicit configurations, over [defaults]
    label = "33 states, Q / 3"
    q_scale = 0.3

The configurations are the grid's combinations followed by the explicit ones (a single
configuration of the defaults when there are neither). Keys of a configuration: ``label``,
``states`` (33, 15), ``tuning`` (theoretical, recommended), ``q_scale``, ``r_scale``,
``p0_scale``, ``imu`` (the profile the filter is tuned from, default navigation), ``data_imu``
(the profile that generates the data, default: ``imu``), ``outage`` (duration, 0 = none),
``outage_start`` (s since the first sample, or "default": centred in the airborne part),
``smooth``, ``open_loop``, ``baro``.

Model mismatch: ``data_imu = "navigation-gm"`` with ``imu = "navigation"`` generates data with
a Gauss-Markov bias instability that the filter does not model (the filter adds a random-walk
term to Q only for the bias instability of the profile *it* is given).
"""

from __future__ import annotations

import importlib
import itertools
import threading
import time
from dataclasses import fields, replace
from pathlib import Path

from foundation.atomic import output_path, refuse_existing
from foundation.errors import InputError
from foundation.input_files import read_toml, refuse_unknown
from replay import options
from replay.backends import make_backend
from replay.results import write_csv
from replay.run_statistics import TABLE_LEGEND, markdown_table, paired_table, summary_table
from replay.runs import RunConfig
from replay.sweep_runs import SweepSpec, plan, run_compare, run_sweep

#: the four variants of the method's comparison (section 8)
STANDARD_VARIANTS = tuple(
    (states, tuning) for states in (33, 15) for tuning in ("theoretical", "recommended")
)


_CONFIG_KEYS = {f.name for f in fields(RunConfig)}


def parse_config(
    doc: dict, defaults: RunConfig = RunConfig(), path: Path | None = None, where: str = ""
) -> RunConfig:
    """A configuration from TOML keys over ``defaults`` (durations as "2000s" or seconds)."""
    refuse_unknown(doc, sorted(_CONFIG_KEYS), path=path, where=where or None)
    values = {}
    for key, value in doc.items():
        at = f"key '{key}'" + (f" in {where}" if where else "")
        if key == "label":
            values[key] = options.parse("label", value, at, path)
        elif key == "outage" and value in (0, "0", "none"):
            values[key] = 0.0  # a configuration without an outage
        elif key == "outage_start" and value == "default":
            values[key] = None
        else:
            values[key] = options.parse(key, value, at, path)
    return replace(defaults, **values)


def compare_configs(
    outage: float,
    outage_start: float | None,
    imu: str,
    data_imu: str,
    extra: list[RunConfig] = (),
    smooth: bool = False,
) -> list[RunConfig]:
    base = RunConfig(
        imu=imu, data_imu=data_imu, outage=outage, outage_start=outage_start, smooth=smooth
    )
    out = [
        replace(base, states=s, tuning=t, label=f"{s} states, {t}") for s, t in STANDARD_VARIANTS
    ]
    return out + list(extra)


def read_config_file(path: str | Path, defaults: RunConfig) -> list[RunConfig]:
    """``--config FILE``: one configuration as top-level keys, or several as ``[[config]]``."""
    path = Path(path)
    doc = read_toml(path, "the file")
    if "config" in doc:
        return [
            parse_config(d, defaults, path, f"[[config]] #{i + 1}")
            for i, d in enumerate(doc["config"])
        ]
    return [parse_config(doc, defaults, path)]


def read_spec(path: str | Path) -> SweepSpec:
    path = Path(path)
    doc = read_toml(path, "the sweep spec")
    known = ("input", "columns", "seeds", "defaults", "grid", "config")
    refuse_unknown(doc, known, path=path, where="the top level")
    if "input" not in doc:
        raise InputError("no input.", 'Add input = "flight.csv" (relative to the spec).', path=path)
    inp = (path.parent / options.parse("input", doc["input"], "key 'input'", path)).resolve()
    if "columns" in doc:
        options.parse("columns", doc["columns"], "key 'columns'", path)
    seeds_doc = doc.get("seeds", 1)

    def whole(v: object, low: int) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v >= low

    if whole(seeds_doc, 1):
        seeds = list(range(seeds_doc))
    elif isinstance(seeds_doc, list) and seeds_doc and all(whole(s, 0) for s in seeds_doc):
        seeds = list(seeds_doc)
    elif (
        isinstance(seeds_doc, dict)
        and set(seeds_doc) <= {"start", "count"}
        and whole(seeds_doc.get("start", 0), 0)
        and whole(seeds_doc.get("count", 1), 1)
    ):
        start = seeds_doc.get("start", 0)
        seeds = list(range(start, start + seeds_doc.get("count", 1)))
    else:
        raise InputError(
            f"seeds = {seeds_doc!r}.",
            "Give a count (20), a list ([0, 3, 7]) or {start = 100, count = 20}.",
            path=path,
            where="key 'seeds'",
        )
    for table in ("defaults", "grid"):
        if not isinstance(doc.get(table, {}), dict):
            raise InputError(
                f"{table} = {doc[table]!r} is not a table.",
                f"Write it as a [{table}] section with one key = value per line.",
                path=path,
                where=f"key '{table}'",
            )
    defaults = parse_config(doc.get("defaults", {}), RunConfig(), path, "[defaults]")
    configs = []
    grid = doc.get("grid", {})
    if "grid" in doc and not grid:
        raise InputError(
            "the [grid] is empty.",
            "Give it keys with lists of values (q_scale = [0.1, 1.0]), or leave it out.",
            path=path,
            where="[grid]",
        )
    if grid:
        for k, v in grid.items():
            if not isinstance(v, list) or not v:
                raise InputError(
                    f"grid key {k} is not a non-empty list.",
                    f"Write {k} = [a, b, ...].",
                    path=path,
                    where="[grid]",
                )
        keys = list(grid)
        for combo in itertools.product(*(grid[k] for k in keys)):
            configs.append(
                parse_config(dict(zip(keys, combo, strict=True)), defaults, path, "[grid]")
            )
    explicit = doc.get("config", [])
    if not isinstance(explicit, list) or not all(isinstance(d, dict) for d in explicit):
        raise InputError(
            f"config = {explicit!r} is not a list of tables.",
            "Write each configuration as a [[config]] table, e.g. [[config]] then q_scale = 0.3.",
            path=path,
            where="key 'config'",
        )
    for i, d in enumerate(explicit):
        configs.append(parse_config(d, defaults, path, f"[[config]] #{i + 1}"))
    if not configs:
        configs = [defaults]
    return SweepSpec(inp, doc.get("columns"), seeds, configs)


def _cpu_seconds(rows: list[dict]) -> float:
    """CPU seconds of the workers' threads: one ingest per (data, seed), filters (and smoother
    wall time, which is nearly all CPU)."""
    ingest = {}
    work = 0.0
    for r in rows:
        ingest[(r.get("data_imu"), r.get("seed"))] = r.get("time_ingest_cpu_s") or 0.0
        work += (r.get("time_filter_cpu_s") or 0.0) + (r.get("time_smooth_s") or 0.0)
    return work + sum(ingest.values())


def _single_outage(args) -> tuple[float, float | None]:
    """compare's one outage (default 2000 s) and its start (None: centred)."""
    lengths, starts = args.outage or [2000.0], args.outage_start or []
    if len(lengths) > 1 or len(starts) > 1:
        raise InputError(
            "compare takes one outage window.",
            "Give --outage (and --outage-start) once; use a sweep for several.",
        )
    if len(starts) > len(lengths) or (starts and not args.outage):
        raise InputError(
            "--outage-start without --outage.", "Give the outage length too, e.g. --outage 600s."
        )
    return lengths[0], (starts[0] if starts else None)


def cmd_compare(args) -> int:
    source = Path(args.input)
    if source.suffix.lower() == ".mcap":
        raise InputError(
            "compare draws new errors for every seed, so it needs the telemetry CSV.",
            "Give the CSV the MCAP was ingested from.",
            path=source,
        )
    if getattr(args, "format", "auto") not in ("auto", "telemetry"):
        raise InputError(
            f"compare reads telemetry CSVs, not --format {args.format}.",
            "Give a telemetry CSV (its IMU and GNSS are simulated for every seed).",
            path=source,
        )
    csv_out = output_path(args.output, source.with_name(f"{source.stem}-compare.csv"))
    rrd_out = output_path(args.rrd, source.with_name(f"{source.stem}-compare.rrd"))
    refuse_existing(csv_out, args.force)
    refuse_existing(rrd_out, args.force)
    outage, start = _single_outage(args)
    data_imu = args.data_imu or args.imu
    configs = compare_configs(outage, start, args.imu, data_imu, smooth=args.smooth)
    defaults = replace(configs[0], label="", states=33, tuning="theoretical")
    for path in args.config:
        configs += read_config_file(path, defaults)
    # the workers start (and import) while this process reads the telemetry
    backend = make_backend(args.jobs, args.scheduler)
    try:
        from ingest.telemetry import read_telemetry

        tel = read_telemetry(source, args.columns, aircraft=args.aircraft)
        p = plan(tel, configs, list(range(args.seed, args.seed + args.runs)))
    except BaseException:
        backend.close(wait=False)  # the error now, not after the workers' start-up
        raise
    t0 = time.perf_counter()
    # this process waits while the workers run: it imports the recording's rerun meanwhile
    # (0.4 s), and writes the outputs while they exit (their teardown, 0.3 s)
    importing = threading.Thread(target=importlib.import_module, args=("recordings.compare",))
    importing.start()
    try:
        rows = run_compare(p, backend, quiet=args.quiet)
    except BaseException:
        backend.close()
        raise
    closing = threading.Thread(target=backend.close)
    closing.start()
    wall = time.perf_counter() - t0
    from foundation.progress import console
    from recordings.compare import write_compare_recording  # waits for the thread's import

    write_csv(csv_out, rows)
    write_compare_recording(rrd_out, rows, p.labels, markdown_table(rows, p.labels))
    closing.join()
    mismatch = f", data from {data_imu}" if data_imu != args.imu else ""
    title = (
        f"{args.runs} runs (seeds {args.seed}..{args.seed + args.runs - 1}), outage "
        f"{outage:.0f} s, filter profile {args.imu}{mismatch}"
    )
    console.print(summary_table(rows, p.labels, title, smooth=args.smooth))
    console.print(TABLE_LEGEND, style="dim")
    pairs = paired_table(rows)
    if pairs is not None:
        console.print(pairs)
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed[:5]:
        console.print(f"[red]failed[/] {r['label']} seed {r['seed']}: {r.get('error')}")
    cpu = _cpu_seconds(rows)
    console.print(
        f"{len(rows)} runs in {wall:.0f} s wall on {backend.describe()} ({cpu:.0f} CPU s in the "
        f"workers, {cpu / wall:.1f}x); CSV: {csv_out}; recording: {rrd_out} (`rerun {rrd_out}`)"
    )
    return 1 if failed else 0


def cmd_sweep(args) -> int:
    from foundation.progress import console

    spec_path = Path(args.spec)
    spec = read_spec(spec_path)
    results = output_path(args.output, spec_path.with_suffix(".jsonl"))
    csv_out = output_path(args.csv, results.with_suffix(".csv"))
    for target in (results, csv_out):  # before any run (results resume: existing is fine)
        refuse_existing(target, force=True)
    backend = make_backend(args.jobs, args.scheduler)
    t0 = time.perf_counter()
    try:
        p, rows, counts = run_sweep(
            spec, results, backend, chunk=args.chunk, quiet=args.quiet, fresh=args.fresh
        )
    except KeyboardInterrupt:
        console.print(
            f"interrupted: the finished runs are in {results}; run the same command to resume."
        )
        return 130
    finally:
        backend.close()
    wall = time.perf_counter() - t0
    write_csv(csv_out, rows)
    console.print(summary_table(rows, p.labels, f"sweep {spec_path.name}"))
    console.print(
        f"{len(p.runs)} runs: {counts['skipped']} finished before, {counts['ok']} now, "
        f"{counts['failed']} failed; {wall:.0f} s wall on {backend.describe()}; "
        f"results: {results}, CSV: {csv_out}"
    )
    return 1 if counts["failed"] else 0
