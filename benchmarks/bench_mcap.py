"""Benchmark of ingest.mcap_write and ingest.mcap_read: write and read a synthetic 3 h flight
(1.08 M steps at 100 Hz).

Run ``python benchmarks/bench_mcap.py [hours] [--memory]``. Prints wall time, file size and,
with ``--memory``, the peak of numpy/Python allocations (tracemalloc) of each phase, measured in
a second pass because tracing slows the Python parts down.
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest.mcap_read import read_mcap
from ingest.mcap_schema import ns_to_seconds
from ingest.mcap_write import write_mcap

IMU_RATE_HZ = 100
GNSS_RATE_HZ = 10
BARO_RATE_HZ = 10
TELEMETRY_RATE_HZ = 1
TELEMETRY_COLUMNS = 20
SECONDS_PER_HOUR = 3600
NS_PER_STEP = 1_000_000_000 // IMU_RATE_HZ
SEED = 1


def synthetic_streams(hours: float, seed: int = SEED) -> Streams:
    """Noisy but plausible streams of a flight of ``hours`` (values random, layout real)."""
    rng = np.random.default_rng(seed)
    k = int(round(hours * SECONDS_PER_HOUR * IMU_RATE_HZ))
    t = ns_to_seconds(np.arange(k + 1) * NS_PER_STEP)
    walk = np.cumsum(rng.normal(0.0, 1e-7, (k + 1, 2)), axis=0)
    truth = TruthStream(
        t=t,
        lat=0.96 + walk[:, 0],
        lon=0.65 + walk[:, 1],
        h=10_000.0 + rng.normal(0.0, 1.0, k + 1),
        v_n=rng.normal(0.0, 100.0, (k + 1, 3)),
        euler=rng.uniform(-np.pi, np.pi, (k + 1, 3)),
    )
    imu = ImuStream(
        t=t[1:],
        dt=np.diff(t),
        dtheta=rng.normal(0.0, 1e-3, (k, 3)),
        dvel=rng.normal(0.0, 0.1, (k, 3)),
    )
    gi = np.arange(0, k + 1, IMU_RATE_HZ // GNSS_RATE_HZ)
    gnss = GnssStream(
        t=t[gi],
        lat=truth.lat[gi],
        lon=truth.lon[gi],
        h=truth.h[gi],
        v_n=truth.v_n[gi],
        sigma_pos=rng.uniform(1.0, 5.0, (len(gi), 3)),
        sigma_vel=rng.uniform(0.05, 0.5, (len(gi), 3)),
    )
    bi = np.arange(0, k + 1, IMU_RATE_HZ // BARO_RATE_HZ)
    baro = BaroStream(t=t[bi], h=truth.h[bi], sigma=np.full(len(bi), 2.0))
    ti = np.arange(0, k + 1, IMU_RATE_HZ // TELEMETRY_RATE_HZ)
    telemetry = {"t": t[ti]} | {
        f"column_{j}": rng.normal(size=len(ti)) for j in range(TELEMETRY_COLUMNS - 1)
    }
    metadata = {"profile": {"name": "synthetic", "hours": hours}, "run": {"seed": seed}}
    return Streams(imu, truth, gnss, baro, telemetry, metadata)


def _timed(label: str, fn, memory: bool):
    if memory:
        tracemalloc.start()
    start = time.perf_counter()
    out = fn()
    elapsed = time.perf_counter() - start
    line = f"{label:6s} {elapsed:6.2f} s"
    if memory:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        line += f"   peak allocations {peak / 2**20:7.1f} MiB"
    print(line, flush=True)
    return out


def main(hours: float = 3.0, memory: bool = False) -> None:
    streams = synthetic_streams(hours)
    print(f"{hours} h: {len(streams.imu.t):,} /imu and {len(streams.truth.t):,} /truth messages")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        _timed("write", lambda: write_mcap(path, streams), memory)
        print(f"file   {path.stat().st_size / 2**20:6.1f} MiB")
        back = _timed("read", lambda: read_mcap(path), memory)
    assert np.array_equal(back.imu.dtheta, streams.imu.dtheta)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(float(args[0]) if args else 3.0, memory="--memory" in sys.argv)
