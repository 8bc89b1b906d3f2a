"""BLAS thread control: run numpy's linear algebra on one thread (the batched SVDs of
:mod:`fusion.observability` and the error budget are faster so than oversubscribed).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator

import numpy as np


@functools.cache
def _openblas():
    """numpy's bundled OpenBLAS (ctypes handle and its thread-count setter and getter), or None."""
    import ctypes
    import glob
    import os

    folder = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in glob.glob(os.path.join(folder, "*openblas*.so*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", "_64_", ""):
            setter = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
            getter = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
            if setter is not None and getter is not None:
                return setter, getter
    return None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run stacked small-matrix linear algebra on one BLAS thread.

    numpy loops over the stack calling LAPACK once per 33-column matrix; with OpenBLAS's
    threads on a shared, loaded machine every call pays a thread hand-off, which made the stacked
    SVD of a run many times slower (``benchmarks/bench_choices.py`` measures both ways). Restores
    the previous count.
    """
    handle = _openblas()
    if handle is None:
        yield
        return
    setter, getter = handle
    old = int(getter())
    setter(1)
    try:
        yield
    finally:
        setter(old)
