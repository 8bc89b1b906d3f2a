"""Re-measure the small design choices whose reasons were once timings written in comments.

Run ``python benchmarks/bench_choices.py [--repeat N]``; prints the median wall time of each
alternative on this machine (they depend on it: the BLAS one on its load above all):

* stacked SVD of 33-column matrices (the observability windows) with numpy's OpenBLAS on its
  default threads against one thread (:func:`fusion.blas_threads.single_threaded_blas`);
* zstd level -1 (:data:`ingest.mcap_schema.ZSTD_LEVEL`) against the default level 3 on noisy
  float64 (size, compress, decompress);
* the uniform-knot spline evaluated by Horner's rule
  (:class:`ingest.trajectory.PiecewisePolynomial`) against scipy's ``BSpline`` (de Boor).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import zstandard
from scipy.interpolate import make_interp_spline

from fusion.blas_threads import single_threaded_blas
from ingest.mcap_schema import ZSTD_LEVEL
from ingest.trajectory import PiecewisePolynomial

SEED = 0
STATES = 33
WINDOWS = 400  # stacked matrices, about one flight's observability windows
ROWS = 6 * 5  # six measured components over five nodes
FLOATS = 4_000_000  # 32 MB of noisy float64
POINTS = 200_000  # spline evaluations (de Boor takes seconds for these)


def median_s(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up: imports, caches, page faults
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    repeat = parser.parse_args().repeat
    rng = np.random.default_rng(SEED)
    rows: list[tuple[str, str]] = []

    stack = rng.normal(size=(WINDOWS, ROWS, STATES))

    def svd() -> object:
        return np.linalg.svd(stack, compute_uv=True)

    def svd_one_thread() -> object:
        with single_threaded_blas():
            return svd()

    rows += [
        ("stacked SVD, default BLAS threads", f"{median_s(svd, repeat):.3f} s"),
        ("stacked SVD, one BLAS thread", f"{median_s(svd_one_thread, repeat):.3f} s"),
    ]

    data = np.cumsum(rng.normal(size=FLOATS)).tobytes()
    for level in (ZSTD_LEVEL, 3):
        packer = zstandard.ZstdCompressor(level=level)
        packed = packer.compress(data)
        unpacker = zstandard.ZstdDecompressor()
        pack_s = median_s(lambda p=packer: p.compress(data), repeat)
        unpack_s = median_s(lambda u=unpacker, z=packed: u.decompress(z), repeat)
        rows.append(
            (
                f"zstd level {level}, {len(data) / 1e6:.0f} MB float64",
                f"{len(packed) / 1e6:.1f} MB, compress {pack_s:.3f} s, decompress {unpack_s:.3f} s",
            )
        )

    knots = np.arange(0.0, 3600.0, 1.0)
    spline = make_interp_spline(knots, np.sin(knots / 60.0), k=5)
    fast = PiecewisePolynomial(spline)
    t = rng.uniform(knots[0], knots[-1], POINTS)

    def horner() -> object:
        return fast.values(*fast.locate(t))

    def de_boor() -> object:
        return spline(t), spline(t, 1), spline(t, 2)

    rows += [
        ("spline value + 2 derivatives, Horner", f"{median_s(horner, repeat):.3f} s"),
        ("spline value + 2 derivatives, BSpline", f"{median_s(de_boor, repeat):.3f} s"),
    ]
    width = max(len(name) for name, _ in rows)
    print(f"medians of {repeat} (after a warm-up), this machine:")
    for name, value in rows:
        print(f"  {name:<{width}}  {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
