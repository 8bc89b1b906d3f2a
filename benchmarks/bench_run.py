"""Benchmark: wall time and peak memory of every stage, on the bundled and long-haul flights.

    python benchmarks/bench_run.py                 # il96.csv, 11 h and 24 h flights, `replay run`
    python benchmarks/bench_run.py --all           # also `run --smooth`, `observability`, `compare`
    python benchmarks/bench_run.py --first-run     # also the first run of a fresh clone
    python benchmarks/bench_run.py --flight il96.csv          # one flight only
    python benchmarks/bench_run.py --long-haul 11             # generated flights only (repeatable)
    python benchmarks/bench_run.py --repeat 3      # medians of 3 runs of each (ranges shown)

Each flight runs in a process of its own, so that its peak resident memory is its own: stages
CSV read, reconstruction, IMU synthesis, GNSS synthesis, MCAP write, strapdown + filter (33
states, a 2000 s outage), mu and mu_i at every filter step, recording. Then ``replay run
il96.csv --outage 2000s`` as a user runs it (a fresh copy of the CSV, so the first run ingests
and the second reuses the MCAP), timed from the outside with its start-up. ``--first-run``
clones the repository into a temporary folder, installs it into a fresh virtual environment
and times ``replay run`` there: no numba kernel is cached yet, so it is the first run after an
install (with ``--repeat N``, N fresh installs, their median). The figures are checked
against the targets of the speed issues (#16; observability #15). Outputs go to a temporary
folder.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
LONG_HAUL_H = (11.0, 24.0)
#: h; the generator's rest, take-off, climb and their mirror images at the end take this long
MIN_LONG_HAUL_H = 2.0
OUTAGE = "2000s"
#: the targets: replay run from the CSV and reusing the MCAP (s), its peak (GB); the longest
#: flight's peak over the bundled one's, its filter seconds per flight-hour over the bundled
#: one's; the first run of a fresh clone, compare --runs 20, replay observability (s)
TARGETS = {
    "run_s": 4.0,
    "run_reused_s": 3.5,
    "run_gb": 0.6,
    "peak_ratio": 1.10,
    "filter_per_hour_ratio": 1.10,
    "first_run_s": 25.0,
    "compare_s": 25.0,
    "observability_s": 10.0,
}


def long_haul(hours: float, path: Path) -> Path:
    """A smooth long-haul flight at 1 Hz: 15 min at rest, take-off run, climb to 11 km, cruise
    at 250 m/s with a turn every two hours, descent, landing roll, rest (canonical CSV)."""
    from foundation.units import HOUR, STANDARD_GRAVITY
    from fusion import earth

    dense = 10  # samples per second of the integration grid
    total = hours * HOUR
    if total < MIN_LONG_HAUL_H * HOUR:
        raise SystemExit(f"a generated flight needs {MIN_LONG_HAUL_H} h at least (climb, descent)")
    t = np.arange(0.0, total + 1.0 / dense, 1.0 / dense)
    rest, ramp = 900.0, 600.0
    up = smoothstep((t - rest) / ramp) - smoothstep((t - (total - rest - ramp)) / ramp)
    speed = 250.0 * up
    climb = 11_000.0 * (smoothstep((t - rest - ramp) / 1800.0)
                        - smoothstep((t - (total - rest - ramp - 1800.0)) / 1800.0))  # fmt: skip
    turns = np.arange(rest + 2 * HOUR, total - 2 * HOUR, 2 * HOUR)
    heading = np.full_like(t, np.radians(80.0))  # a flight too short for turns keeps it
    for i, a in enumerate(turns):
        heading += np.radians(40.0 * (-1) ** i) * smoothstep((t - a) / 120.0)
    vu = np.gradient(climb, t)
    vn, ve = speed * np.cos(heading), speed * np.sin(heading)
    lat, lon = np.empty_like(t), np.empty_like(t)
    lat[0], lon[0] = np.radians(51.65), np.radians(39.26)
    h = 120.0 + climb
    for _ in range(2):  # trapezoid with radii at the previous latitude estimate
        m, n = earth.principal_radii(lat if _ else np.full_like(t, lat[0]))
        dlat = vn / (m + h)
        lat = lat[0] + np.r_[0.0, np.cumsum(0.5 * (dlat[1:] + dlat[:-1]) / dense)]
    dlon = ve / ((n + h) * np.cos(lat))
    lon = lon[0] + np.r_[0.0, np.cumsum(0.5 * (dlon[1:] + dlon[:-1]) / dense)]
    roll = np.arctan(speed * np.gradient(np.unwrap(heading), t) / STANDARD_GRAVITY)
    pitch = np.arctan2(vu, np.maximum(speed, 1.0)) + np.radians(2.5) * up
    keep = slice(None, None, dense)
    pd.DataFrame({
        "time_s": t[keep], "lat_deg": np.degrees(lat[keep]),
        "lon_deg": np.degrees(np.angle(np.exp(1j * lon[keep]))), "alt_m": h[keep],
        "vn_mps": vn[keep], "vu_mps": vu[keep], "ve_mps": ve[keep],
        "heading_deg": np.degrees(np.mod(heading[keep], 2 * np.pi)),
        "pitch_deg": np.degrees(pitch[keep]), "roll_deg": np.degrees(roll[keep]),
    }).to_csv(path, index=False, float_format="%.9f")  # fmt: skip
    return path


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


def bench_flight(csv: Path, tmp: Path) -> dict:
    """Every stage on one flight, in this process: {stage: (s, peak MB so far)}, totals."""
    t_start = time.perf_counter()
    from foundation.progress import Stages
    from foundation.units import parse_quantity
    from fusion import observability
    from fusion.filter import FilterConfig, default_outage, run_filter
    from fusion.measurements import MEASUREMENTS
    from fusion.profile import load_profile
    from ingest.pipeline import ingest
    from recordings.background import BackgroundRecording

    imports_s = time.perf_counter() - t_start
    with Stages(quiet=True) as stages:
        t0 = time.perf_counter()
        streams, _ = ingest(csv, tmp / "bench.mcap", stages=stages)
        profile = load_profile("navigation")
        config = FilterConfig(outages=(default_outage(streams, parse_quantity(OUTAGE, "time")),))
        # as replay run does it: the recording written beside the filter, the covariance
        # history going to it chunk by chunk
        recording = BackgroundRecording(tmp / "bench.rrd", config.layout, MEASUREMENTS, {})
        with stages.stage("strapdown + filter"):
            result = run_filter(streams, profile, config, covariance=recording.covariance)
        hours, imu_steps = streams.duration / 3600.0, len(streams.imu)
        del streams  # as replay run lets the 100 Hz streams go before mu_i and the recording
        with stages.stage("mu, mu_i"):
            observability.fill(result, profile)
        with stages.stage("recording"):
            recording.finish(result)
        total = time.perf_counter() - t0
    return {
        "flight": csv.name,
        "hours": hours,
        "imu_steps": imu_steps,
        "filter_steps": len(result.t),
        "imports_s": imports_s,
        "stages": {k: (v, stages.peak_mb[k]) for k, v in stages.timings.items()},
        "total_s": total,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def median_run(runs: list[dict]) -> dict:
    """One flight's figures over repeated runs: median times, largest peaks, and the spread of
    the end-to-end time (``total_range_s``)."""
    out = dict(runs[0])
    out["imports_s"] = float(np.median([r["imports_s"] for r in runs]))
    out["stages"] = {
        name: (
            float(np.median([r["stages"][name][0] for r in runs])),
            max(r["stages"][name][1] for r in runs),
        )
        for name in runs[0]["stages"]
    }
    totals = [r["total_s"] for r in runs]
    out["total_s"] = float(np.median(totals))
    out["total_range_s"] = (min(totals), max(totals))
    out["peak_mb"] = max(r["peak_mb"] for r in runs)
    out["runs"] = len(runs)
    return out


def in_child(
    args: list[str], cwd: Path = ROOT, env: dict | None = None
) -> tuple[float, float, str]:
    """Run a command; its wall time (s), its own peak resident memory (MB) and its stdout."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=cwd, env=env
    )
    out = proc.stdout.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark command failed: {' '.join(map(str, args))}")
    return wall, usage.ru_maxrss / 1024, out


def flight_in_child(spec: list[str]) -> dict:
    from replay.startup import QUIET_THREADS_ENV

    # the thread settings of a replay process (made before numpy loads, as replay makes them)
    env = QUIET_THREADS_ENV | dict(os.environ)
    return json.loads(in_child([sys.executable, __file__, "--child", *spec], env=env)[2])


def cli(*args: str) -> tuple[float, float]:
    return in_child([sys.executable, "-m", "replay.cli", *args])[:2]


def report(flights: list[dict], commands: dict[str, tuple[float, float]]) -> None:
    """The stage table (time, peak memory so far; long-haul over bundled; medians over repeated
    runs), then the commands and the targets."""
    two = len(flights) > 1

    def row(name: str, cells: list[str], ratio: str = "") -> None:
        print(f"{name:<22}" + "".join(f"{c:>28}" for c in cells) + (f"{ratio:>9}" if two else ""))

    def ratio(a: float, b: float) -> str:
        return f"{b / a:.2f}x" if two and a > 0 else ""

    print(
        f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, numpy {np.__version__}"
    )
    row("stage", [f"{f['flight']} ({f['hours']:.2f} h)" for f in flights], "ratio")
    row("imports (start-up)", [f"{f['imports_s']:.2f} s" for f in flights])
    # a flight too long to hold has its IMU synthesised into the MCAP as it is written: one
    # stage where a held flight has two, so each flight shows the stages it had
    names = list(dict.fromkeys(name for f in flights for name in f["stages"]))
    for name in names:
        cells = [f["stages"].get(name) for f in flights]
        shown = ["-" if c is None else f"{c[0]:.2f} s {c[1]:6.0f} MB" for c in cells]
        both = cells[0] is not None and cells[-1] is not None
        row(name, shown, ratio(cells[0][0], cells[-1][0]) if both else "")
    totals = [f["total_s"] for f in flights]
    row("end to end", [f"{t:.2f} s" for t in totals], ratio(totals[0], totals[-1]))
    if flights[0]["runs"] > 1:
        lo_hi = [f["total_range_s"] for f in flights]
        row(f"  range, {flights[0]['runs']} runs", [f"{a:.2f}-{b:.2f} s" for a, b in lo_hi])
    row("x real time", [f"{f['hours'] * 3600 / f['total_s']:.0f}" for f in flights])
    row("peak resident memory", [f"{f['peak_mb']:.0f} MB" for f in flights])
    for name, (wall, mb) in commands.items():
        print(f"{name:<40} {wall:7.2f} s wall {mb:6.0f} MB peak")
    checks = []
    if "replay run (ingest)" in commands:
        wall, mb = commands["replay run (ingest)"]
        reused = commands["replay run (MCAP reused)"][0]
        checks += [
            ("replay run from the CSV, s", wall, "run_s"),
            ("replay run, MCAP reused, s", reused, "run_reused_s"),
            ("replay run, peak GB", mb / 1024, "run_gb"),
        ]
    if two:
        per_hour = [f["stages"]["strapdown + filter"][0] / f["hours"] for f in flights]
        checks += [
            (
                "longest / bundled peak",
                flights[-1]["peak_mb"] / flights[0]["peak_mb"],
                "peak_ratio",
            ),
            (
                "longest / bundled filter s per h",
                per_hour[-1] / per_hour[0],
                "filter_per_hour_ratio",
            ),
        ]
    named = {
        "replay run, first after install": "first_run_s",
        "replay compare --runs 20": "compare_s",
        "replay observability": "observability_s",
    }
    checks += [(f"{n}, s", commands[n][0], key) for n, key in named.items() if n in commands]
    for name, value, key in checks:
        verdict = "met" if value <= TARGETS[key] else "NOT MET"
        print(f"target: {name:<34} {value:7.2f} <= {TARGETS[key]:5.2f}  {verdict}")


def main(argv: list[str]) -> None:
    sys.path.insert(0, str(ROOT))
    if argv and argv[0] == "--child":  # one flight, printed as JSON for the parent
        with tempfile.TemporaryDirectory() as tmp:
            csv = Path(argv[1]) if argv[1] != "--long-haul" else None
            if csv is None:
                csv = long_haul(float(argv[2]), Path(tmp) / f"long-haul-{float(argv[2]):g}h.csv")
            print(json.dumps(bench_flight(csv, Path(tmp))))
        return
    if "--flight" in argv:
        specs = [[argv[argv.index("--flight") + 1]]]
    elif "--long-haul" in argv:
        specs = [["--long-haul", argv[i + 1]] for i, a in enumerate(argv) if a == "--long-haul"]
    else:
        specs = [[str(ROOT / "il96.csv")]] + [["--long-haul", str(h)] for h in LONG_HAUL_H]
    repeat = int(argv[argv.index("--repeat") + 1]) if "--repeat" in argv else 1
    commands: dict[str, tuple[float, float]] = {}
    if "--first-run" in argv:  # first: a fresh install that does not work shows at once
        # a median like every other figure: one fresh clone and environment per run
        firsts = [first_run() for _ in range(repeat)]
        commands["replay run, first after install"] = tuple(np.median(firsts, axis=0))
    # the flights take turns, so that a slow spell of the machine does not favour one
    runs = [[flight_in_child(spec) for spec in specs] for _ in range(repeat)]
    flights = [median_run([r[i] for r in runs]) for i in range(len(specs))]
    if len(specs) > 1 or "--all" in argv:
        with tempfile.TemporaryDirectory() as tmp:
            csv = Path(tmp) / "il96.csv"
            shutil.copy(ROOT / "il96.csv", csv)
            run = ("run", str(csv), "--outage", OUTAGE)
            fresh, reused = [], []
            for _ in range(repeat):
                for mcap in Path(tmp).glob("*.mcap"):
                    mcap.unlink()  # each first run ingests
                fresh.append(cli(*run, "--force"))
                reused.append(cli(*run, "--force"))
            commands["replay run (ingest)"] = tuple(np.median(fresh, axis=0))
            commands["replay run (MCAP reused)"] = tuple(np.median(reused, axis=0))
            if "--all" in argv:
                obs = ("observability", "-o", str(Path(tmp) / "obs.csv"), "--force")
                compare = ("compare", str(csv), "--outage", OUTAGE, "--runs", "20", "--force")
                smooth = (*run, "--smooth", "--force")  # the MCAP reused
                for name, args in (
                    ("run --smooth", smooth),
                    ("observability", obs),
                    ("compare --runs 20", compare),
                ):
                    times = [cli(*args) for _ in range(repeat)]
                    commands[f"replay {name}"] = tuple(np.median(times, axis=0))
    report(flights, commands)


def first_run() -> tuple[float, float]:
    """``replay run il96.csv --outage 2000s`` as the first command after an install: a fresh
    clone of this repository installed into a fresh virtual environment (pip's own cache makes
    that quick; it is not timed, nor is writing its files to disk), so no numba kernel is
    cached yet."""
    with tempfile.TemporaryDirectory() as tmp:
        clone, venv = Path(tmp) / "replay", Path(tmp) / "venv"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        python = str(venv / "bin" / "python")
        pip = [python, "-m", "pip", "install", "-q", "-e", str(clone)]
        subprocess.run(pip, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.sync()  # the install's files on disk: the run starts on an idle machine
        run = [python, "-m", "replay.cli", "run", "il96.csv", "--outage", OUTAGE]
        return in_child(run, cwd=clone)[:2]


if __name__ == "__main__":
    main(sys.argv[1:])
