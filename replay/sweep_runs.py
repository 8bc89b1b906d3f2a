"""Running an experiment: the plan (checked, labelled, keyed runs), then ``compare`` or
``sweep`` over a backend with a progress bar.

A sweep appends each finished run to its result log as it arrives; rerunning the same sweep
skips every key already recorded as ``ok`` (failed runs are retried).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from foundation.errors import InputError
from replay.backends import Backend, drive
from replay.results import ResultLog
from replay.runs import Run, RunConfig, auto_label, make_tasks, profile_digest, run_key


def check_outages(telemetry, configs: list[RunConfig]) -> None:
    """Every configuration's outage lies in the airborne part of the record (the rule of
    ``replay run``, :func:`fusion.filter.outage_span`), checked on the telemetry before any
    run starts."""
    from fusion.filter import outage_problem, outage_span

    tel = telemetry
    # an airborne part starts after any alignment on the ground; a record without one is a
    # ground test, checked against the whole record (the run checks it again, aligned)
    span = outage_span(tel.t, tel.h)
    for c in configs:
        if c.outage <= 0:
            continue
        start = c.outage_start
        if start is None:  # centred by the run itself in the airborne part: it must fit there
            start = 0.5 * (span[0] + span[1] - c.outage)
        problem = outage_problem((start, start + c.outage), span)
        if problem:
            raise InputError(
                f"configuration {c.label or auto_label(c)!r}: {problem}.",
                "An outage must lie wholly in the airborne part of the record after the "
                f"alignment ({span[0]:.0f}-{span[1]:.0f} s since the first sample).",
                path=tel.source,
            )


@dataclass
class Plan:
    """What an experiment will run: telemetry, profiles by name, runs in order, labels."""

    telemetry: object
    profiles: dict[str, object]
    runs: list[Run]
    labels: list[str] = field(default_factory=list)


def plan(
    telemetry, configs: list[RunConfig], seeds: list[int], profiles: dict | None = None
) -> Plan:
    from fusion.profile import load_profile

    configs = [c.with_label() for c in configs]
    check_outages(telemetry, configs)
    labels = []
    for c in configs:
        if c.label in labels:
            raise InputError(
                f"two configurations share the label {c.label!r}.",
                "Give each configuration its own label.",
            )
        labels.append(c.label)
    profiles = dict(profiles or {})
    for c in configs:
        for name in (c.imu, c.data_profile):
            if name not in profiles:
                profiles[name] = load_profile(name)
    digests = {name: profile_digest(p) for name, p in profiles.items()}
    runs = [
        Run(c, s, run_key(c, s, telemetry.sha256, digests))
        for s in seeds
        for c in configs  # seed-major: the runs on one realisation are neighbours
    ]
    return Plan(telemetry, profiles, runs, labels)


@contextlib.contextmanager
def run_progress(total: int, quiet: bool = False) -> Iterator[Callable[[int, int], None]]:
    """A rich bar of runs done, failed and remaining; yields ``advance(ok, failed)``."""
    import sys

    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from foundation.progress import console

    progress = Progress(
        TextColumn("runs"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("[red]{task.fields[failed]} failed[/]"),
        TextColumn("{task.fields[remaining]} remaining"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=quiet or not sys.stderr.isatty(),
    )
    counts = {"ok": 0, "failed": 0}
    with progress:
        task = progress.add_task("runs", total=total, failed=0, remaining=total)

        def advance(ok: int, failed: int) -> None:
            counts["ok"] += ok
            counts["failed"] += failed
            done = counts["ok"] + counts["failed"]
            progress.update(task, completed=done, failed=counts["failed"], remaining=total - done)

        yield advance


def run_compare(
    plan_: Plan,
    backend: Backend,
    quiet: bool = False,
) -> list[dict]:
    """Every run of the plan (one task per seed: one ingest, all configurations); rows in plan
    order, with the curves for the recording."""
    by_key: dict[str, dict] = {}
    tasks = make_tasks(plan_.runs, plan_.profiles, chunk=len(plan_.labels), curves=True)
    with run_progress(len(plan_.runs), quiet) as advance:

        def on_rows(rows: list[dict]) -> None:
            for r in rows:
                by_key[r["key"]] = r
            ok = sum(r["status"] == "ok" for r in rows)
            advance(ok, len(rows) - ok)

        drive(backend, tasks, plan_.telemetry, on_rows)
    return [by_key[r.key] for r in plan_.runs]


@dataclass
class SweepSpec:
    input: Path
    columns: str | None
    seeds: list[int]
    configs: list[RunConfig]


def run_sweep(
    spec: SweepSpec,
    results: str | Path,
    backend: Backend,
    chunk: int = 4,
    quiet: bool = False,
    fresh: bool = False,
    telemetry=None,
) -> tuple[Plan, list[dict], dict]:
    """Run what ``results`` does not hold yet, appending each finished run as it arrives.

    Returns the plan, the rows of this sweep's runs (old and new, in plan order; missing ones
    left out), and counts ``{"skipped", "ok", "failed"}`` of this invocation.
    """
    from ingest.telemetry import read_telemetry

    tel = telemetry if telemetry is not None else read_telemetry(spec.input, spec.columns)
    p = plan(tel, spec.configs, spec.seeds)
    log = ResultLog(results)
    with log.exclusive():
        if fresh and log.path.exists():
            log.path.unlink()
        log.repair()
        done = {r["key"]: r for r in log.read() if r.get("status") == "ok"}
        todo = [r for r in p.runs if r.key not in done]
        counts = {"skipped": len(p.runs) - len(todo), "ok": 0, "failed": 0}
        fresh_rows: dict[str, dict] = {}
        tasks = make_tasks(todo, p.profiles, chunk)
        with run_progress(len(todo), quiet) as advance:

            def on_rows(rows: list[dict]) -> None:
                for r in rows:
                    log.append(r)
                    fresh_rows[r["key"]] = r
                ok = sum(r["status"] == "ok" for r in rows)
                counts["ok"] += ok
                counts["failed"] += len(rows) - ok
                advance(ok, len(rows) - ok)

            drive(backend, tasks, tel, on_rows)
    merged = done | fresh_rows
    rows = [merged[r.key] for r in p.runs if r.key in merged]
    return p, rows, counts
