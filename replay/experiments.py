"""Experiments at scale: ``replay compare`` and ``replay sweep``.

A *run* is one filter configuration on one seeded realisation of the IMU and GNSS errors; it is
keyed by a digest of its configuration, seed, input file and the two profiles' contents, so
the same run has the same key wherever and whenever it is computed. Runs on the same data
(input, data profile, seed) are grouped into *tasks* of at most ``chunk`` runs: each task
ingests once (``build_streams``) and filters its runs on the same streams. Tasks go to a local
process pool (default: one worker per core), to a Dask distributed cluster
(``--scheduler tcp://host:8786``, or ``local`` for a LocalCluster on this machine), or run in
this process (``--jobs 1``). The numbers do not depend on where a run was computed: every
draw comes from the seed, and the workers use one BLAS thread.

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

Results stream to a JSON-lines file, one row per finished run, each appended with a single
``write`` on an ``O_APPEND`` descriptor and fsynced; a torn last line (an interrupted write)
is cut off when the file is reopened. Rerunning the same sweep skips every key already
recorded as ``ok`` (failed runs are retried). All columns but ``time_*`` are reproducible bit
for bit from the seeds.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import copy
import csv
import hashlib
import itertools
import json
import math
import os
import time
import tomllib
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from foundation.atomic import output_path, refuse_existing
from foundation.errors import InputError
from replay import options

#: the four variants of the method's comparison (section 8)
STANDARD_VARIANTS = tuple(
    (states, tuning) for states in (33, 15) for tuning in ("theoretical", "recommended")
)
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",  # the pool is the parallelism: no kernel threads per worker
}
#: columns of the result files, in order (``time_*`` are wall-clock and not reproducible)
COLUMNS = [
    "key",
    "label",
    "seed",
    "status",
    "states",
    "tuning",
    "q_scale",
    "r_scale",
    "p0_scale",
    "imu",
    "data_imu",
    "open_loop",
    "baro",
    "smooth",
    "outage_s",
    "outage_start_s",
    "outage_end_s",
    "radial_end_m",
    "radial_max_m",
    "radial_rms_m",
    "sigma_end_m",
    "rms_horizontal_m",
    "rms_up_m",
    "rms_velocity_horizontal_mps",
    "nees_mean",
    "nees_in_band",
    "smooth_radial_end_m",
    "smooth_radial_max_m",
    "smooth_radial_rms_m",
    "smooth_sigma_end_m",
    "smooth_sigma_max_m",
    "smooth_nees_mean",
    "error",
    "time_ingest_s",
    "time_filter_s",
    "time_smooth_s",
    "time_ingest_cpu_s",
    "time_filter_cpu_s",
]


# ---------------------------------------------------------------------------------------------
# Configurations and runs
# ---------------------------------------------------------------------------------------------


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


_CONFIG_KEYS = {f.name for f in fields(RunConfig)}


def parse_config(
    doc: dict, defaults: RunConfig = RunConfig(), path: Path | None = None, where: str = ""
) -> RunConfig:
    """A configuration from TOML keys over ``defaults`` (durations as "2000s" or seconds)."""
    unknown = set(doc) - _CONFIG_KEYS
    if unknown:
        raise InputError(
            f"unknown key(s) {', '.join(sorted(unknown))}.",
            f"Configuration keys are {', '.join(sorted(_CONFIG_KEYS))}.",
            path=path,
            where=where or None,
        )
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


# ---------------------------------------------------------------------------------------------
# The work of one task (runs in a worker)
# ---------------------------------------------------------------------------------------------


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


def execute(task: Task, telemetry) -> list[dict]:
    """Ingest the task's data and run its configurations; one row per run, never raises."""
    from ingest.pipeline import build_streams

    # arrays that came over the network may be read-only or unaligned views of the received
    # bytes, which compiled code (scipy's B-splines, numba) refuses: work on fresh copies
    task, telemetry = copy.deepcopy((task, telemetry))
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        streams, _ = build_streams(telemetry, task.data_profile, seed=task.seed)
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
    c = run.config
    return {
        "key": run.key,
        "label": c.label,
        "seed": run.seed,
        "states": c.states,
        "tuning": c.tuning,
        "q_scale": c.q_scale,
        "r_scale": c.r_scale,
        "p0_scale": c.p0_scale,
        "imu": c.imu,
        "data_imu": c.data_profile,
        "open_loop": c.open_loop,
        "baro": c.baro,
        "smooth": c.smooth,
        "outage_s": c.outage,
    }


def failed_row(run: Run, exc: BaseException) -> dict:
    """The run's row with ``status = failed`` and the error, with where it was raised."""
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    frames = traceback.extract_tb(exc.__traceback__)[-3:]
    where = " < ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in reversed(frames))
    return config_columns(run) | {"status": "failed", "error": f"{text} (at {where})"}


def run_one(streams, profile, run: Run, curves: bool = False) -> dict:
    """Filter (and smooth) one configuration on ``streams``; the row of figures."""
    from fusion.filter import FilterConfig, default_outage, run_filter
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
    res = run_filter(streams, profile, fc)
    row = config_columns(run) | {
        "status": "ok",
        "time_filter_s": time.perf_counter() - t0,
        "time_filter_cpu_s": time.thread_time() - c0,
    }
    nan = float("nan")
    fig = run_figures(res)  # the figures `replay run` prints and `replay report` reads back
    if fig.outages:
        o = fig.outages[0]
        row |= {
            "outage_start_s": o.start_s,
            "outage_end_s": o.end_s,
            "radial_end_m": o.radial_end_m,
            "radial_max_m": o.radial_max_m,
            "radial_rms_m": o.radial_rms_m,
            "sigma_end_m": o.sigma_end_m,
        }
    else:
        row |= dict.fromkeys(
            (
                "outage_start_s",
                "outage_end_s",
                "radial_end_m",
                "radial_max_m",
                "radial_rms_m",
                "sigma_end_m",
            ),
            nan,
        )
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
            row |= {
                "smooth_radial_end_m": cmp[0]["smoother_radial_end_m"],
                "smooth_radial_max_m": cmp[0]["smoother_radial_max_m"],
                "smooth_radial_rms_m": cmp[0]["smoother_radial_rms_m"],
                "smooth_sigma_end_m": cmp[0]["smoother_sigma_end_m"],
                "smooth_sigma_max_m": cmp[0]["smoother_sigma_max_m"],
            }
    if curves:
        radial, sig_h = res.errors()["radial"], horizontal_sigma(res)
        row["_curves"] = {"t": res.t.copy(), "radial": radial, "sigma": sig_h}
    return row


# ---------------------------------------------------------------------------------------------
# Backends: in this process, a local process pool, a Dask cluster
# ---------------------------------------------------------------------------------------------


class _Done:
    """A finished future for the in-process backend."""

    def __init__(self, fn, *args) -> None:
        try:
            self._value, self._exc = fn(*args), None
        except Exception as exc:
            self._value, self._exc = None, exc

    def result(self):
        if self._exc is not None:
            raise self._exc
        return self._value


class Backend:
    """Where tasks run. ``submit`` returns a future; ``wait`` those of them that are done."""

    workers = 1

    def put_telemetry(self, telemetry):
        return telemetry

    def submit(self, task: Task, telemetry):
        return _Done(execute, task, telemetry)

    def wait(self, pending: set) -> set:
        return set(pending)

    def cancel(self, pending: set) -> None:
        pass

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return "this process"


class LocalBackend(Backend):
    """A process pool on this machine (spawned workers, one BLAS thread each)."""

    def __init__(self, workers: int) -> None:
        import multiprocessing

        self.workers = workers
        self._saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
        os.environ.update(SINGLE_THREAD_ENV)  # inherited by the workers when they spawn
        self._pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")
        )

    def submit(self, task: Task, telemetry):
        return self._pool.submit(execute, task, telemetry)

    def wait(self, pending: set) -> set:
        done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        return done

    def cancel(self, pending: set) -> None:
        for fut in pending:
            fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    def describe(self) -> str:
        return f"{self.workers} local worker processes"


class DaskBackend(Backend):
    """A Dask distributed cluster: ``address`` of its scheduler, or "local" for a LocalCluster
    of ``workers`` single-threaded processes on this machine. The workers need this package
    installed (same version); the telemetry is sent to them, so no shared file system."""

    def __init__(self, address: str, workers: int = 2) -> None:
        from distributed import Client

        self._cluster = None
        if address == "local":
            from distributed import LocalCluster

            self._cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            address = self._cluster.scheduler_address
        self.address = address
        self.client = Client(address)
        self.workers = max(1, sum(self.client.nthreads().values()))

    def put_telemetry(self, telemetry):
        return self.client.scatter(telemetry, broadcast=True, hash=False)

    def submit(self, task: Task, telemetry):
        return self.client.submit(execute, task, telemetry, key=task.key(), pure=False, retries=1)

    def wait(self, pending: set) -> set:
        from distributed import wait

        done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
        return set(done)

    def cancel(self, pending: set) -> None:
        self.client.cancel(list(pending))

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self) -> str:
        return f"Dask scheduler {self.address} ({self.workers} worker threads)"


def make_backend(jobs: int | None = None, scheduler: str | None = None) -> Backend:
    if scheduler:
        return DaskBackend(scheduler, jobs or os.cpu_count() or 1)
    jobs = jobs or os.cpu_count() or 1
    return Backend() if jobs == 1 else LocalBackend(jobs)


# ---------------------------------------------------------------------------------------------
# Driving the tasks
# ---------------------------------------------------------------------------------------------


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


def drive(
    backend: Backend,
    tasks: list[Task],
    telemetry,
    on_rows: Callable[[list[dict]], None],
    window: int | None = None,
) -> None:
    """Submit ``tasks`` (at most ``window`` in flight, so memory stays bounded) and hand each
    task's rows to ``on_rows`` as it finishes. A task that fails as a whole (a worker lost)
    gives failed rows. Interrupting cancels what has not run."""
    window = window or 2 * backend.workers
    tel = backend.put_telemetry(telemetry)
    queue = iter(tasks)
    pending: dict = {}

    def top_up() -> None:
        while len(pending) < window:
            task = next(queue, None)
            if task is None:
                return
            pending[backend.submit(task, tel)] = task

    top_up()
    try:
        while pending:
            for fut in backend.wait(set(pending)):
                task = pending.pop(fut)
                try:
                    rows = fut.result()
                except Exception as exc:
                    rows = [failed_row(run, exc) for run, _ in task.runs]
                on_rows(rows)
            top_up()
    except BaseException:
        backend.cancel(set(pending))
        raise


# ---------------------------------------------------------------------------------------------
# Result files
# ---------------------------------------------------------------------------------------------


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_value(v.item())
    return v


class ResultLog:
    """A JSON-lines file of finished runs, appended one whole line at a time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def read(self) -> list[dict]:
        """The complete rows in the file (a torn last line is ignored)."""
        if not self.path.exists():
            return []
        rows = []
        with self.path.open("rb") as f:
            for line in f:
                if not line.endswith(b"\n"):
                    break
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue
        return rows

    def repair(self) -> None:
        """Cut a torn last line (left by a write that was interrupted)."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold ``<results>.lock`` (flock) so that two sweeps never append to one file."""
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        with lock.open("w") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise InputError(
                    "another sweep is writing these results now.",
                    "Wait for it to finish, or give this one another --output.",
                    path=self.path,
                ) from None
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def append(self, row: dict) -> None:
        clean = {k: _json_value(v) for k, v in row.items() if not k.startswith("_")}
        line = (json.dumps(clean, sort_keys=True, allow_nan=False) + "\n").encode()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def write_csv(path: str | Path, rows: list[dict], force: bool = True) -> Path:
    """The rows in :data:`COLUMNS` order (floats with full precision), written atomically."""
    from foundation.atomic import atomic_output

    with atomic_output(path, force=force) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for row in rows:
            w.writerow([_csv_value(row.get(c)) for c in COLUMNS])
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Statistics over seeds
# ---------------------------------------------------------------------------------------------


def _finite(values: Iterable) -> np.ndarray:
    a = np.array([np.nan if v is None else v for v in values], dtype=float)
    return a[np.isfinite(a)]


def summarise(rows: list[dict], labels: list[str]) -> list[dict]:
    """Per configuration: statistics of the figures over its finished runs."""
    out = []
    for label in labels:
        rs = [r for r in rows if r.get("label") == label and r.get("status") == "ok"]
        end = _finite(r.get("radial_end_m") for r in rs)
        sig = _finite(r.get("sigma_end_m") for r in rs)
        s = {"label": label, "runs": len(rs)}
        s["end_mean"] = float(end.mean()) if len(end) else math.nan
        s["end_median"] = float(np.median(end)) if len(end) else math.nan
        s["end_p95"] = float(np.percentile(end, 95)) if len(end) else math.nan
        s["end_rms"] = float(np.sqrt(np.mean(end**2))) if len(end) else math.nan
        s["sigma_rms"] = float(np.sqrt(np.mean(sig**2))) if len(sig) else math.nan
        for name in (
            "radial_max_m",
            "rms_horizontal_m",
            "nees_in_band",
            "nees_mean",
            "time_filter_s",
            "smooth_radial_max_m",
            "smooth_radial_rms_m",
            "radial_rms_m",
        ):
            v = _finite(r.get(name) for r in rs)
            s[name] = float(v.mean()) if len(v) else math.nan
        out.append(s)
    return out


def paired(rows: list[dict], a: str, b: str) -> dict:
    """Config ``b`` against ``a`` seed by seed (same data): share of seeds where b's error at
    the outage end is smaller, and the median ratio b / a."""
    ea = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == a and r["status"] == "ok"}
    eb = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == b and r["status"] == "ok"}
    seeds = [s for s in ea if s in eb and ea[s] is not None and eb[s] is not None]
    if not seeds:
        return {"n": 0, "wins": math.nan, "median_ratio": math.nan}
    ratio = np.array([eb[s] / ea[s] for s in seeds])
    return {
        "n": len(seeds),
        "wins": float(np.mean(ratio < 1.0)),
        "median_ratio": float(np.median(ratio)),
    }


#: the method's claims as pairs (baseline, challenger) of the standard variants' labels
CLAIM_PAIRS = (
    ("33 states, theoretical", "33 states, recommended"),
    ("15 states, theoretical", "15 states, recommended"),
    ("15 states, theoretical", "33 states, theoretical"),
    ("15 states, recommended", "33 states, recommended"),
)


def _p_value(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def paired_table(rows: list[dict], pairs=CLAIM_PAIRS):
    """Challenger against baseline on the same data, seed by seed: runs where its error at the
    outage end is smaller, the median and geometric-mean ratio, and a two-sided sign test."""
    from scipy.stats import binomtest

    from foundation.progress import table

    labels = {r["label"] for r in rows}
    body = []
    for a, b in pairs:
        if a not in labels or b not in labels:
            continue
        ea = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == a}
        eb = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == b}
        ratio = _finite(eb[s] / ea[s] for s in ea if s in eb and ea[s] and eb[s] is not None)
        if not len(ratio):
            continue
        wins = int(np.sum(ratio < 1.0))
        body.append(
            [
                f"{b} vs {a}",
                f"{wins}/{len(ratio)}",
                f"{np.median(ratio):.2f}",
                f"{np.exp(np.mean(np.log(ratio))):.2f}",
                _p_value(binomtest(wins, len(ratio)).pvalue),
            ]
        )
    cols = ["radial error at the outage end", "better", "median ratio", "geo-mean ratio", "p"]
    return table("paired, same data (p: two-sided sign test)", cols, body) if body else None


def summary_table(rows: list[dict], labels: list[str], title: str, smooth: bool = False):
    """The rich table of :func:`summarise` (its legend: :data:`TABLE_LEGEND`)."""
    from foundation.progress import table

    stats = summarise(rows, labels)
    ref = labels[0]
    cols = ["configuration", "n", "end mean", "end med", "end p95", "end/σ", "max"]
    cols += ["smoothed max"] if smooth else []
    cols += ["RMS GNSS", "NEES ok", "vs first", "t filter"]
    body = []
    for s in stats:
        p = paired(rows, ref, s["label"])
        line = [
            s["label"],
            s["runs"],
            f"{s['end_mean']:.1f}",
            f"{s['end_median']:.1f}",
            f"{s['end_p95']:.1f}",
            f"{s['end_rms'] / s['sigma_rms']:.2f}" if s["sigma_rms"] > 0 else "-",
            f"{s['radial_max_m']:.1f}",
        ]
        line += [f"{s['smooth_radial_max_m']:.1f}"] if smooth else []
        line += [
            f"{s['rms_horizontal_m']:.2f}",
            f"{s['nees_in_band'] * 100:.0f} %",
            "-"
            if s["label"] == ref
            else f"{p['wins'] * p['n']:.0f}/{p['n']}, {p['median_ratio']:.2f}",
            f"{s['time_filter_s']:.1f}",
        ]
        body.append(line)
    return table(title, cols, body)


TABLE_LEGEND = (
    "end: radial horizontal error at the outage end, m (mean, median, 95th percentile over the "
    "runs); end/σ: RMS of those errors over the RMS of the filters' own 1σ there (1 = "
    "consistent); max: mean of the maximum radial error within the outage, m; RMS GNSS: "
    "horizontal position RMS while GNSS is used, m; NEES ok: share of the steps with the "
    "navigation NEES inside its 95 % band; vs first: runs where the end error is below the first "
    "configuration's on the same data, and the median ratio to it; t filter: s per run."
)


def markdown_table(rows: list[dict], labels: list[str]) -> str:
    stats = summarise(rows, labels)
    head = (
        "| configuration | runs | radial at outage end, mean / median / p95 (m) | RMS / RMS σ "
        "| max in outage (m) | horizontal RMS with GNSS (m) | NEES in band |\n|---|---|---|---|"
        "---|---|---|\n"
    )
    lines = [
        f"| {s['label']} | {s['runs']} | {s['end_mean']:.0f} / {s['end_median']:.0f} / "
        f"{s['end_p95']:.0f} | {s['end_rms'] / s['sigma_rms']:.2f} | {s['radial_max_m']:.0f} | "
        f"{s['rms_horizontal_m']:.2f} | {s['nees_in_band'] * 100:.0f} % |"
        for s in stats
    ]
    return head + "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Planning: inputs, profiles, keys
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# replay compare
# ---------------------------------------------------------------------------------------------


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


def _load_toml(path: Path, what: str) -> dict:
    """The TOML document at ``path``; a missing file or bad syntax is an :class:`InputError`."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} does not exist.", "Check the path.", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc}).", "Fix the syntax.", path=path) from None


def read_config_file(path: str | Path, defaults: RunConfig) -> list[RunConfig]:
    """``--config FILE``: one configuration as top-level keys, or several as ``[[config]]``."""
    path = Path(path)
    doc = _load_toml(path, "the file")
    if "config" in doc:
        return [
            parse_config(d, defaults, path, f"[[config]] #{i + 1}")
            for i, d in enumerate(doc["config"])
        ]
    return [parse_config(doc, defaults, path)]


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


# ---------------------------------------------------------------------------------------------
# replay sweep
# ---------------------------------------------------------------------------------------------


@dataclass
class SweepSpec:
    input: Path
    columns: str | None
    seeds: list[int]
    configs: list[RunConfig]


def read_spec(path: str | Path) -> SweepSpec:
    path = Path(path)
    doc = _load_toml(path, "the sweep spec")
    known = {"input", "columns", "seeds", "defaults", "grid", "config"}
    unknown = set(doc) - known
    if unknown:
        raise InputError(
            f"unknown key(s) {', '.join(sorted(unknown))}.",
            f"Top-level keys are {', '.join(sorted(known))}.",
            path=path,
        )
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


# ---------------------------------------------------------------------------------------------
# Command handlers
# ---------------------------------------------------------------------------------------------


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
    from foundation.progress import console
    from ingest.telemetry import read_telemetry
    from recordings.studies import write_compare_recording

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
    tel = read_telemetry(source, args.columns, aircraft=args.aircraft)
    p = plan(tel, configs, list(range(args.seed, args.seed + args.runs)))
    backend = make_backend(args.jobs, args.scheduler)
    t0 = time.perf_counter()
    try:
        rows = run_compare(p, backend, quiet=args.quiet)
    finally:
        backend.close()
    wall = time.perf_counter() - t0
    write_csv(csv_out, rows)
    write_compare_recording(rrd_out, rows, p.labels, markdown_table(rows, p.labels))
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
