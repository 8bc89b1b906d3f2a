"""Compile the filter's and observability's kernels ahead, in a process of their own.

On a fresh install numba compiles every kernel at its first call and caches it beside the code
(``replay run``'s first run: ~50 s, most of it the filter loop). ``replay run`` starts this
module as a second process when the filter loop has no cached code yet: it runs the filter and
the observability measures on a two-minute stationary flight made here, which compiles and
caches their kernels, while the first process reads and ingests the user's flight (which
compiles the ingest kernels). The first process then waits for it and loads the kernels from
the cache. The kernels' argument types do not depend on the flight (arrays made by the
filter's setup, float64 C-contiguous streams), so what is compiled here is what the run
needs; ``tests/test_warmup.py`` checks that the run then compiles nothing of its own.

Run as ``python -m fusion.warmup``; exit status 0 when done.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from fusion import earth
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream

#: the flight compiled on: at rest, level, heading north, at 45 deg N
DURATION_S = 120.0
RATE_HZ = 100.0
LAT_RAD = np.radians(45.0)
HEIGHT_M = 100.0


def stationary_streams(duration_s: float = DURATION_S, rate_hz: float = RATE_HZ) -> Streams:
    """An aircraft at rest for ``duration_s``: exact increments of the Earth rate and the
    reaction to gravity on body axes equal to (N, H, E), GNSS and baro at 1 Hz."""
    k = round(duration_s * rate_hz)
    t = np.arange(k + 1) / rate_hz
    dt = np.diff(t)
    g = earth.normal_gravity(LAT_RAD, HEIGHT_M)
    w_ie = earth.RATE * np.array([np.cos(LAT_RAD), np.sin(LAT_RAD), 0.0])
    imu = ImuStream(t[1:], dt, np.outer(dt, w_ie), np.outer(dt, np.array([0.0, g, 0.0])))
    ones = np.ones(k + 1)
    truth = TruthStream(
        t, LAT_RAD * ones, 0.0 * ones, HEIGHT_M * ones, np.zeros((k + 1, 3)), np.zeros((k + 1, 3))
    )
    tg = np.arange(1.0, duration_s + 0.5)
    n = len(tg)
    gnss = GnssStream(
        tg,
        np.full(n, LAT_RAD),
        np.zeros(n),
        np.full(n, HEIGHT_M),
        np.zeros((n, 3)),
        np.full((n, 3), 3.0),
        np.full((n, 3), 0.1),
    )
    baro = BaroStream(tg, np.full(n, HEIGHT_M), np.full(n, 1.0))
    return Streams(imu, truth, gnss, baro)


def warm() -> None:
    """Filter and observability on :func:`stationary_streams`, with a short outage."""
    from fusion import observability
    from fusion.filter import FilterConfig, discard_covariance, run_filter
    from fusion.profile import load_profile

    profile = load_profile("navigation")
    streams = stationary_streams()
    config = FilterConfig(outages=((60.0, 80.0),))
    result = run_filter(streams, profile, config, covariance=discard_covariance)
    observability.fill(result, profile)


def kernels_cached() -> bool:
    """Whether the filter loop's compiled code is in numba's cache (its index file exists)."""
    from fusion.filter_kernel import run_epochs

    try:
        index = Path(run_epochs._cache._cache_file._index_path)
    except AttributeError:  # another numba's layout: assume cached, start no second process
        return True
    return index.exists()


def start() -> subprocess.Popen | None:
    """:func:`warm` in a second process, if the kernels are not cached yet; else None."""
    if kernels_cached():
        return None
    return subprocess.Popen(
        [sys.executable, "-m", "fusion.warmup"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


if __name__ == "__main__":
    warm()
