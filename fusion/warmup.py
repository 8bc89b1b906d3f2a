"""Compile the filter's kernels ahead, in two processes at once.

On a fresh install numba compiles every kernel at its first call and caches it beside the code;
the filter loop takes ~42 s of it in one process, most of it its callees, each compiled (and
cached) on its own. ``replay run`` therefore starts ``python -m fusion.warmup --share second``
when the loop has no cached code yet: that process compiles one share of the callees
(:data:`SHARES`) while the first one reads and ingests the flight and then compiles the other
share (:func:`finish`); the loop itself, compiled next, finds them all in the cache. The second
process says so on its standard output (:data:`READY`) as soon as its share of the loop's
callees is cached, and then goes on with the kernels only observability needs
(:data:`AFTERWARDS`) beside the first process's compiling of the loop. Each callee is compiled
for the argument types the loop calls it with, taken from the loop's own inputs on a
two-minute stationary flight made here (the types do not depend on the flight: the setup's
arrays and float64 C-contiguous streams). ``tests/test_warmup.py`` checks that a run after
both shares compiles only the loop.

Run as ``python -m fusion.warmup --share second`` (or ``first``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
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


#: the filter loop's callees, in two shares (compile s, this machine, one process,
#: 2026-12-23): F (~2.3) and the aiding update with its measurement models and the Joseph
#: update (~10), in the second process; the prediction (~3.3), the strapdown (~2.3), the IMU
#: correction and the copies (~0.5), compiled by replay run itself after its ingest
SHARES = {
    "second": ("system_matrix", "aid"),
    "first": ("predict", "integrate", "imu_inverse", "copy"),
}
#: observability's kernels (its batched H, ~0.7 s, the measurement models cached by then; its
#: batched F and Phi, ~0.9 s, F cached by then), compiled by the second process after
#: :data:`READY`, while the first compiles the loop: a run needs them only after its filter
#: (before, in the first process's share and the second's, they were waited for before the loop)
AFTERWARDS = ("batch", "system_matrices", "transitions")
#: the line the second process prints once its share of the loop's callees is cached
READY = "loop callees cached"


def compile_share(share: str, ready=None) -> None:
    """Compile the callees of ``share`` for the types the loop calls them with, then call
    ``ready()`` (if given); the second share then compiles :data:`AFTERWARDS` too."""
    from numba import typeof

    from fusion import error_model, kalman, measurements, strapdown
    from fusion import filter_kernel as fk
    from fusion.filter import KERNEL_CHUNK, Records, chunk_inputs, kernel_inputs, setup
    from fusion.measurements.point import ATT, Point
    from fusion.profile import load_profile

    profile = load_profile("navigation")
    streams = stationary_streams()
    config = _config()
    su = setup(streams, profile, config)
    nav, fs, noise, aid = kernel_inputs(streams, profile, config, su)
    imu, _ = chunk_inputs(streams.imu, su, 0, min(KERNEL_CHUNK, len(su.epochs)))
    n, n_full = len(fs.x), len(fs.acc)
    rec = Records.empty(len(su.epochs), n, False, KERNEL_CHUNK)
    v3, m3, blk = np.empty(3), np.empty((3, 3)), np.empty((10, 3))
    point = Point(nav.pos, nav.vel, nav.c_nb, v3, v3, aid.lever, fs.acc, fs.col)
    calls = {  # the loop's calls, with stand-ins of its arguments' types
        "aid": (fk._aid, (np.int64(0), point, fs, aid, rec)),
        "system_matrix": (
            error_model._system_matrix_kernel,
            (0.0, 0.0, nav.vel, v3, v3, v3, np.empty((n_full, n_full)), np.empty((n_full, 6))),
        ),
        "predict": (
            kalman.predict,
            (fs.x, fs.p, np.empty((n, n)), m3, noise.q_states, 0.0, np.int64(fs.col[ATT] + 3)),
        ),
        "integrate": (
            strapdown._integrate,
            (
                nav.pos,
                nav.vel,
                nav.c_nb,
                nav.prev,
                blk,
                blk,
                imu.dt,
                blk,
                blk,
                np.empty((10, 3, 3)),
            ),
        ),
        "imu_inverse": (fk._imu_inverse_into, (fs.acc, fs.acc, m3)),
        "copy": (fk._copy2, (m3, m3)),
        # observability's, on the linearisation points (views of the run's series: 'A')
        "system_matrices": (
            error_model._system_matrices_kernel,
            (v3, v3, blk, blk, blk, blk, fs.keep, np.empty((2, n, n))),
        ),
        "transitions": (
            error_model._transitions_kernel,
            (np.empty((2, n, n)), v3, np.int64(9), np.empty((2, n, n))),
        ),
        "batch": (
            measurements._batch,
            (np.int64(0), blk[:, 0], blk[:, 0], blk[:, :2], blk[:, :2], blk, point, aid.used[0])
            + (aid.data[0], v3, m3, fs.col, fs.col, np.empty((2, 6, n))),
        ),
    }

    def compile_all(names: tuple[str, ...]) -> None:
        for name in names:
            kernel, args = calls[name]
            kernel.compile(tuple(typeof(a) for a in args))

    with measurements.compiling():
        compile_all(SHARES[share])
        if ready is not None:
            ready()
        if share == "second":
            compile_all(AFTERWARDS)


def start() -> subprocess.Popen | None:
    """The second share in a second process, if the loop is not cached yet; else None."""
    if kernels_cached():
        return None
    return subprocess.Popen(
        [sys.executable, "-m", "fusion.warmup", "--share", "second"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def finish(second: subprocess.Popen | None) -> None:
    """Compile the first share here, then wait until the second process has cached its share
    of the loop's callees (see :func:`start`); a thread then waits for its end."""
    if second is None:
        return
    compile_share("first")
    # a line, or nothing if the process ended without it (then the loop compiles what it
    # lacks itself)
    second.stdout.readline()
    threading.Thread(target=second.wait, daemon=True).start()


def _say_ready() -> None:
    """:data:`READY` to the run that started this process; if that run has ended (it failed
    early), the kernels are compiled all the same, for the next run."""
    try:
        print(READY, flush=True)
    except OSError:
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (the process's own, to its end)


def kernels_cached() -> bool:
    """Whether the filter loop's compiled code is in numba's cache (its index file exists)."""
    from fusion.filter_kernel import run_epochs

    try:
        index = Path(run_epochs._cache._cache_file._index_path)
    except AttributeError:  # another numba's layout: assume cached, start no second process
        return True
    return index.exists()


def _config():
    """The filter configuration the stationary flight runs with: a short outage inside."""
    from fusion.filter import FilterConfig

    return FilterConfig(outages=((60.0, 80.0),))


if __name__ == "__main__":
    if sys.argv[1:2] != ["--share"] or sys.argv[2:3] not in ([k] for k in SHARES):
        sys.exit(f"usage: python -m fusion.warmup --share {{{','.join(SHARES)}}}")
    compile_share(sys.argv[2], ready=_say_ready)
