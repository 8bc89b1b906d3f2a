"""One run of an experiment: its configuration, its key, and the work of a task in a worker.

A *run* is one filter configuration (:class:`RunConfig`) on one seeded realisation of the IMU
and GNSS errors; it is keyed by a digest of its configuration, seed, input file and the two
profiles' contents, so the same run has the same key wherever and whenever it is computed.
Runs on the same data (input, data profile, seed) are grouped into *tasks* of at most
``chunk`` runs: each task ingests once (``build_streams``) and filters its runs on the same
streams (:func:`execute`, one row of figures per run, never raising). A worker process keeps
the seed-free part of the last flight it ingested (the fit, the truth and ideal increments),
so its next seeds of that flight only draw their errors and noise.
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
import traceback
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from replay.results import CONFIG_COLUMNS, OUTAGE_FIGURES, SMOOTH_FIGURES


@dataclass(frozen=True)
class RunConfig:
    """One filter configuration of an experiment (see the module docstring for the keys)."""

    label: str = ""
    states: int = 33
    tuning: str = "theoretical"
    q_scale: float = 1.0
    r_scale: float = 1.0
    p0_scale: float = 1.0
    imu: str = "navigation"
    data_imu: str = ""
    outage: float = 2000.0
    outage_start: float | None = None
    smooth: bool = False
    open_loop: bool = False
    baro: bool = False

    @property
    def data_profile(self) -> str:
        return self.data_imu or self.imu

    def identity(self) -> dict:
        """Everything that decides the numbers (not the label)."""
        d = asdict(self)
        d.pop("label")
        d["data_imu"] = self.data_profile
        return d

    def with_label(self) -> RunConfig:
        return self if self.label else replace(self, label=auto_label(self))


def auto_label(c: RunConfig) -> str:
    parts = [f"{c.states} states", c.tuning]
    base = RunConfig()
    for name in ("q_scale", "r_scale", "p0_scale"):
        if getattr(c, name) != 1.0:
            parts.append(f"{name}={getattr(c, name):g}")
    if c.imu != base.imu:
        parts.append(f"imu={c.imu}")
    if c.data_imu and c.data_imu != c.imu:
        parts.append(f"data={c.data_imu}")
    if c.outage != base.outage:
        parts.append(f"outage={c.outage:g}s")
    if c.outage_start is not None:
        parts.append(f"start={c.outage_start:g}s")
    for flag in ("open_loop", "baro", "smooth"):
        if getattr(c, flag):
            parts.append(flag.replace("_", "-"))
    return ", ".join(parts)


@dataclass(frozen=True)
class Run:
    """One configuration on one seed; ``key`` identifies it across machines and sessions."""

    config: RunConfig
    seed: int
    key: str


def run_key(config: RunConfig, seed: int, input_sha: str, profile_digests: dict[str, str]) -> str:
    doc = {
        "config": config.identity(),
        "seed": seed,
        "input": input_sha,
        "profiles": {
            "filter": profile_digests[config.imu],
            "data": profile_digests[config.data_profile],
        },
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:20]


def profile_digest(profile) -> str:
    return hashlib.sha256(json.dumps(profile.quoted, sort_keys=True).encode()).hexdigest()


@dataclass
class Task:
    """Runs on the same data: ingest once, filter each. Profiles travel as loaded objects."""

    data_profile: object
    seed: int
    runs: list[tuple[Run, object]]  # (run, the filter's Profile)
    curves: bool = False

    def key(self) -> str:
        digest = hashlib.sha256("".join(r.key for r, _ in self.runs).encode()).hexdigest()
        return f"replay-task-{digest[:24]}"


def prepare_worker() -> None:
    """Import what :func:`execute` runs, ahead: a local pool's workers do it while the main
    process is still reading the telemetry and planning the runs (its own start-up), instead
    of at their first task."""
    import fusion.filter  # noqa: F401
    import fusion.summary  # noqa: F401
    import ingest.pipeline  # noqa: F401


def execute(task: Task, telemetry) -> list[dict]:
    """Ingest the task's data and run its configurations; one row per run, never raises."""
    from ingest.pipeline import build_streams

    # arrays that came over the network may be read-only or unaligned views of the received
    # bytes, which compiled code (scipy's B-splines, numba) refuses: work on fresh copies
    task, telemetry = copy.deepcopy((task, telemetry))
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        # a worker keeps the flight's seed-free motion for the next seed (bit-identical)
        streams, _ = build_streams(telemetry, task.data_profile, seed=task.seed, reuse=True)
    except Exception as exc:  # the whole task fails: say why in every row
        return [failed_row(run, exc) for run, _ in task.runs]
    t_ingest, c_ingest = time.perf_counter() - t0, time.thread_time() - c0
    rows = []
    for run, profile in task.runs:
        try:
            row = run_one(streams, profile, run, task.curves)
        except Exception as exc:
            row = failed_row(run, exc)
        row["time_ingest_s"], row["time_ingest_cpu_s"] = t_ingest, c_ingest
        rows.append(row)
    return rows


def config_columns(run: Run) -> dict:
    """The columns of a result row that say which run it is (:data:`CONFIG_COLUMNS`)."""
    c = run.config
    return {"key": run.key, "seed": run.seed} | {
        column: getattr(c, name) for column, name in CONFIG_COLUMNS.items()
    }


def failed_row(run: Run, exc: BaseException) -> dict:
    """The run's row with ``status = failed`` and the error, with where it was raised."""
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    frames = traceback.extract_tb(exc.__traceback__)[-3:]
    where = " < ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in reversed(frames))
    return config_columns(run) | {"status": "failed", "error": f"{text} (at {where})"}


def run_one(streams, profile, run: Run, curves: bool = False) -> dict:
    """Filter (and smooth) one configuration on ``streams``; the row of figures."""
    from fusion.filter import FilterConfig, default_outage, discard_covariance, run_filter
    from fusion.history import RunHistory
    from fusion.summary import horizontal_sigma, navigation_nees, run_figures

    c = run.config
    outages: tuple[tuple[float, float], ...] = ()
    if c.outage > 0:
        if c.outage_start is None:
            outages = (default_outage(streams, c.outage),)
        else:
            outages = ((c.outage_start, c.outage_start + c.outage),)
    fc = FilterConfig.from_options(c, outages, run.seed)
    t0, c0 = time.perf_counter(), time.thread_time()
    # only the smoother needs the covariance history (on disk); the figures take the NEES
    # chunk by chunk
    history = RunHistory(fc.layout.size) if c.smooth else None
    if history is None:
        res = run_filter(streams, profile, fc, covariance=discard_covariance)
    else:
        res = run_filter(
            streams, profile, fc, covariance=history.covariance, transitions=history.transitions
        )
        history.attach(res)
    row = config_columns(run) | {
        "status": "ok",
        "time_filter_s": time.perf_counter() - t0,
        "time_filter_cpu_s": time.thread_time() - c0,
    }
    fig = run_figures(res)  # the figures `replay run` prints and `replay report` reads back
    first = fig.outages[0] if fig.outages else None
    row |= {
        column: getattr(first, name) if first else float("nan")
        for column, name in OUTAGE_FIGURES.items()
    }
    row |= {
        "rms_horizontal_m": fig.rms_horizontal_m,
        "rms_up_m": fig.rms_position_m[1],
        "rms_velocity_horizontal_mps": float(
            np.hypot(fig.rms_velocity_mps[0], fig.rms_velocity_mps[2])
        ),
        "nees_mean": fig.nees_mean,
        "nees_in_band": fig.nees_in_band,
    }
    if c.smooth:
        from fusion.smoother import as_result, outage_comparison, smooth

        sm = smooth(res, open_loop=c.open_loop)
        smr = as_result(res, sm)
        cmp = outage_comparison(res, sm)
        row |= {
            "smooth_nees_mean": float(np.mean(navigation_nees(smr))),
            "time_smooth_s": sm.seconds,
        }
        if cmp:
            row |= {column: cmp[0][key] for column, key in SMOOTH_FIGURES.items()}
        for stack in (sm.covariance, history):
            stack.close()
    if curves:
        radial, sig_h = res.errors()["radial"], horizontal_sigma(res)
        row["_curves"] = {"t": res.t.copy(), "radial": radial, "sigma": sig_h}
    return row


def make_tasks(
    runs: Iterable[Run], profiles: dict[str, object], chunk: int, curves: bool = False
) -> list[Task]:
    """Group runs by (data profile, seed), in order, into tasks of at most ``chunk`` runs."""
    groups: dict[tuple[str, int], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.config.data_profile, run.seed), []).append(run)
    tasks = []
    for (data, seed), members in groups.items():
        for i in range(0, len(members), max(chunk, 1)):
            part = members[i : i + max(chunk, 1)]
            tasks.append(
                Task(profiles[data], seed, [(r, profiles[r.config.imu]) for r in part], curves)
            )
    return tasks
