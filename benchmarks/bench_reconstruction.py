"""Benchmark of the reconstruction stage (ingest.reconstruction) against its target.

Run ``python benchmarks/bench_reconstruction.py [--repeat N]``. Times
:func:`ingest.pipeline.fit_motion` (consistency, noise, smoothing, attitude, envelope, all of
the stage) on the bundled flight (11 422 samples, recorder-clean) and on the real ADS-B sample
(2 218 samples, stale repeats and jumps, REML smoothing), after one warm-up call that loads
the compiled kernels; prints the median and range of ``--repeat`` runs (wall) and the median
process CPU time, and exits 1 if the bundled flight takes over ``TARGET_S``. The fit before
the stage (fixed settings, ``ingest.trajectory.fit_trajectory``) is timed beside it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ingest.pipeline import IngestReport, fit_motion
from ingest.telemetry import read_telemetry
from ingest.trajectory import FitSettings, fit_trajectory

ROOT = Path(__file__).resolve().parents[1]
FLIGHTS = {
    "il96.csv": (ROOT / "il96.csv", None),
    "belevingsvlucht.csv --columns adsb": (ROOT / "tests" / "data" / "belevingsvlucht.csv", "adsb"),
}
#: s, the issue's ceiling for the stage on the bundled flight
TARGET_S = 1.0


def timed(fn, repeat: int) -> tuple[list[float], list[float]]:
    """Wall and process CPU seconds of each of ``repeat`` calls (CPU time tells the cost on
    a machine shared with other work; the kernels' threads count in it too)."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    worst = 0.0
    for name, (path, columns) in FLIGHTS.items():
        tel = read_telemetry(path, columns)

        def stage(tel=tel) -> None:
            fit_motion(tel, FitSettings(), IngestReport(0.0, len(tel), 0))

        def before(tel=tel) -> None:
            euler = tel.euler if tel.euler is not None else np.zeros((len(tel), 3))
            fit_trajectory(tel.t, tel.lat, tel.lon, tel.h, euler, tel.v_n, FitSettings())

        stage()  # warm-up: the compiled kernels load from their cache
        times, cpu = timed(stage, args.repeat)
        fixed, _ = timed(before, args.repeat)
        med = float(np.median(times))
        if name == "il96.csv":
            worst = med
        print(
            f"{name:38s} {len(tel):6d} samples  stage {med:.2f} s "
            f"({min(times):.2f}-{max(times):.2f}, CPU {np.median(cpu):.2f} s)  "
            f"fixed fit alone {np.median(fixed):.2f} s"
        )
    ok = worst <= TARGET_S
    print(f"{'ok ' if ok else 'BAD'} bundled flight {worst:.2f} s (target <= {TARGET_S:g} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
