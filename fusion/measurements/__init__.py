"""The aiding sources of the filter, one small measurement model per module, and their registry.

Each source module (``gnss_position``, ``gnss_velocity``, ``baro``) is a measurement model on
the linearisation point :class:`~fusion.measurements.point.Point`:

* ``predict(pt)``: what the INS predicts the sensor reads;
* ``residual(pt, data, z)``: z = prediction - reading, in the units of its rows;
* ``jacobian(pt, h)``: dz / d(error state), written into its rows of H (finite-difference
  checked in ``tests/test_measurements.py``);
* ``noise(data, r_factor, r)``: its R;
* ``epoch_data(ctx)``: (used (S,), data (S, k)) at the filter epochs, from the streams;
* ``GROUP`` (sources of one group are stacked into one Joseph update: the GNSS fix is group 0,
  whose innovations and NIS the run records), ``ROWS``, ``NAMES`` (one per row) and
  ``BLOCKS`` (the state blocks its H may touch).

All but ``epoch_data`` are compiled; the filter kernel (:mod:`fusion.filter_kernel`) calls them
through :func:`stack`, which walks :data:`SOURCES` at compile time. Adding a source is one new
module and its name in :data:`SOURCE_MODULES`.
"""

from __future__ import annotations

import contextlib
import importlib
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import literal_unroll
from numba.core.errors import NumbaExperimentalFeatureWarning
from numpy.typing import NDArray

from fusion.error_model import compiled
from fusion.measurements.point import Point
from fusion.measurements.point import point as _point
from fusion.rotation import euler2mat_into
from fusion.states import Layout

#: the registered aiding sources, in update order (rows of one group stack in this order)
SOURCE_MODULES = ("gnss_position", "gnss_velocity", "baro")
SOURCES = tuple(importlib.import_module(f"{__name__}.{name}") for name in SOURCE_MODULES)

#: the group whose innovations and NIS are recorded: the GNSS fix
RECORDED_GROUP = 0
N_GROUPS = max(m.GROUP for m in SOURCES) + 1
#: innovation names of the recorded group, in row order (``filter/innovation/<name>``)
MEASUREMENTS = [name for m in SOURCES if m.GROUP == RECORDED_GROUP for name in m.NAMES]
#: widest epoch data of a source
DATA_WIDTH = 6

_KERNELS = tuple((m.residual, m.jacobian, m.noise, m.GROUP, m.ROWS) for m in SOURCES)


#: the calls inside :func:`compiling`, and the filters' context, left when none is
_compiling = {"calls": 0, "context": None}
_compiling_lock = threading.Lock()


@contextlib.contextmanager
def compiling() -> Iterator[None]:
    """Around a call that may compile :func:`stack`: literal_unroll over the tuple of compiled
    functions makes numba warn that first-class function types are experimental; here the tuple
    is a constant unrolled at compile time and no function value is passed at run time.

    The warning filters are the process's: threads inside at once (observability's chunks)
    share one filter, added by the first and taken away by the last (two overlapping
    ``warnings.catch_warnings`` would restore each other's filters)."""
    with _compiling_lock:
        if _compiling["calls"] == 0:
            _compiling["context"] = warnings.catch_warnings()
            _compiling["context"].__enter__()
            warnings.filterwarnings(
                "ignore", "First-class function type", category=NumbaExperimentalFeatureWarning
            )
        _compiling["calls"] += 1
    try:
        yield
    finally:
        with _compiling_lock:
            _compiling["calls"] -= 1
            if _compiling["calls"] == 0:
                _compiling["context"].__exit__(None, None, None)


class Aiding(NamedTuple):
    """The sources' epoch data for the kernel.

    used (S, n_src) bool; data (S, n_src, DATA_WIDTH); r_factor: the tuning's factor on R;
    lever (3,) m: the GNSS antenna from the IMU on body axes; rec_col (n_src,) int: each
    source's first column in the recorded innovations, -1 for the sources outside
    :data:`RECORDED_GROUP`; cols (N_GROUPS, n) int and n_cols (N_GROUPS,): the filter columns
    each group's H may touch (its Joseph update works on those only)
    """

    used: NDArray
    data: NDArray
    r_factor: float
    lever: NDArray
    rec_col: NDArray
    cols: NDArray
    n_cols: NDArray


@dataclass(frozen=True)
class EpochContext:
    """What ``epoch_data`` reads: the streams, the GNSS index of each filter epoch ``fixes``
    (S,), whether the filter uses that fix ``fix_used`` (S,) (False inside an outage), and the
    filter's configuration (:class:`fusion.filter.FilterConfig`)."""

    streams: object
    fixes: NDArray
    fix_used: NDArray
    config: object


def group_columns(layout: Layout) -> tuple[NDArray, NDArray]:
    """(cols (N_GROUPS, n), n_cols (N_GROUPS,)): the sorted filter columns of the blocks the
    sources of each group declare (blocks the layout lacks are skipped)."""
    cols = np.zeros((N_GROUPS, layout.size), dtype=np.int64)
    n_cols = np.zeros(N_GROUPS, dtype=np.int64)
    for g in range(N_GROUPS):
        blocks = {b for m in SOURCES if m.GROUP == g for b in m.BLOCKS if layout.has(b)}
        c = np.unique(np.r_[tuple(np.arange(layout.size)[layout.index[b]] for b in blocks)])
        cols[g, : len(c)], n_cols[g] = c, len(c)
    return cols, n_cols


def aiding(ctx: EpochContext, layout: Layout, r_factor: float, lever_arm_b: NDArray) -> Aiding:
    """Every source's epoch data, packed for the kernel."""
    s_len = len(ctx.fixes)
    used = np.zeros((s_len, len(SOURCES)), dtype=bool)
    data = np.zeros((s_len, len(SOURCES), DATA_WIDTH))
    rec_col = np.full(len(SOURCES), -1, dtype=np.int64)
    col = 0
    for i, m in enumerate(SOURCES):
        u, d = m.epoch_data(ctx)
        used[:, i], data[:, i, : d.shape[1]] = u, d
        if m.GROUP == RECORDED_GROUP:
            rec_col[i], col = col, col + m.ROWS
    cols, n_cols = group_columns(layout)
    lever = np.asarray(lever_arm_b, dtype=float).copy()
    return Aiding(used, data, float(r_factor), lever, rec_col, cols, n_cols)


@compiled
def group_rows(group: int, used: NDArray) -> int:
    """How many rows the sources of ``group`` used at this step (``used`` (n_src,)) stack."""
    m, i = 0, 0
    for src in literal_unroll(_KERNELS):
        if src[3] == group and used[i]:
            m += src[4]
        i += 1
    return m


@compiled
def stack(group, pt, used, data, r_factor, z, h, r, row0, n_rows):
    """z (m,), H (m, n) and R (m, m) of the sources of ``group`` used at this step, stacked in
    :data:`SOURCES` order (h and r zero on entry; m from :func:`group_rows`); ``row0`` and
    ``n_rows`` (n_src,) get each source's first row and row count, -1 and 0 where it is not in
    the stack."""
    m, i = 0, 0
    for src in literal_unroll(_KERNELS):
        row0[i], n_rows[i] = -1, 0
        if src[3] == group and used[i]:
            rows = src[4]
            src[0](pt, data[i], z[m : m + rows])
            src[1](pt, h[m : m + rows])
            src[2](data[i], r_factor, r[m : m + rows, m : m + rows])
            row0[i], n_rows[i] = m, rows
            m += rows
        i += 1


def measurement_matrices(
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    euler: NDArray,
    w_ib_b: NDArray,
    lever_arm_b: NDArray,
    layout: Layout,
) -> NDArray:
    """H of the recorded group (the GNSS fix: antenna position in m N, H, E, then velocity) at
    S linearisation points, from the same compiled models the filter uses.

    Parameters
    ----------
    lat : (S,) rad; h : (S,) m; v_n : (S, 3) m/s; euler : (S, 3) rad; w_ib_b : (S, 3) rad/s;
    lever_arm_b : (3,) m, antenna from the IMU on body axes; layout : state layout

    Returns
    -------
    (S, len(MEASUREMENTS), n)
    """
    lat, h = np.asarray(lat, dtype=float), np.asarray(h, dtype=float)
    v_n, euler = np.asarray(v_n, dtype=float), np.asarray(euler, dtype=float)
    w_ib_b = np.asarray(w_ib_b, dtype=float)
    out = np.zeros((lat.shape[0], len(MEASUREMENTS), layout.size))
    used = np.array([m.GROUP == RECORDED_GROUP for m in SOURCES])
    data = np.zeros((len(SOURCES), DATA_WIDTH))
    z, r = np.empty(len(MEASUREMENTS)), np.empty((len(MEASUREMENTS),) * 2)
    row0, n_rows = np.empty(len(SOURCES), dtype=np.int64), np.empty(len(SOURCES), dtype=np.int64)
    pt = _point(0.0, 0.0, 0.0, np.zeros(3), np.zeros(3), np.zeros(3), lever_arm_b, layout)
    with compiling():
        _batch(RECORDED_GROUP, lat, h, v_n, euler, w_ib_b, pt, used, data, z, r, row0, n_rows, out)
    return out


@compiled(nogil=True)
def _batch(group, lat, h, v_n, euler, w_ib_b, pt, used, data, z, r, row0, n_rows, out):
    """:func:`stack` of ``group`` at every point, into ``out`` (S, m, n). The group comes in as
    an argument, an int64 as in the filter's call: the constant would be typed as a literal and
    compile a second specialisation of :func:`stack` (~5 s on the first run)."""
    for k in range(lat.shape[0]):
        pt.pos[0], pt.pos[2] = lat[k], h[k]
        for i in range(3):  # element copies: numba compiles no shape checks for them
            pt.vel[i], pt.euler[i], pt.w_ib[i] = v_n[k, i], euler[k, i], w_ib_b[k, i]
        euler2mat_into(euler[k, 0], euler[k, 1], euler[k, 2], pt.c_nb)
        stack(group, pt, used, data, 1.0, z, out[k], r, row0, n_rows)


__all__ = ["SOURCES", "MEASUREMENTS", "Aiding", "EpochContext", "Point", "aiding", "stack"]
