"""Observability of the INS error model under INS - GNSS position and velocity measurements.

The method (section 5) measures observability with the matrix M of the system x' = A(t) x,
z = H(t) x (eq. 16): (17) ``mu = det(M^T M)`` and (18) ``mu_i = max_j (M^+)_ij``. This module
computes both for the 33- and 15-state models of :mod:`fusion.error_model`, at every filter
step of a run (batched over time), for a whole test motion, and offers the second view, the
filter's own covariance (Ham and Brown). Below, every choice the method leaves open.

The observability matrix along a real trajectory
------------------------------------------------
A(t) is taken **piecewise constant over each filter step**: F is the exact Jacobian of
:func:`fusion.error_model.system_matrix` at the step's linearisation point (the INS solution
and the mean corrected sensor outputs the filter used, ``RunResult.lin_nav`` and ``sensed``),
and the step's transition is the filter's own second-order ``Phi = I + F dt + (F dt)^2 / 2``.
M is then the stacked observability matrix of this piecewise-constant system (Goshen-Meskin
and Bar-Itzhack's total observability matrix in its discrete form),

    M = [ H_k ;  H_{k-1} Phi(t_{k-1}, t_k) ;  H_{k-2} Phi(t_{k-2}, t_k) ; ... ]

which maps the state **at the window's end** t_k to the measurements of the window; the term
Pi' of the method's recursion ``Pi_k = Pi_{k-1} A + Pi'_{k-1}`` is not dropped but implied by
the products of the time-varying Phi (for constant A the rows are ``H e^{-A j dt}``, whose
Taylor terms are the method's Pi_j). Referencing the window's end makes the measures describe
the *current* state, the one the filter's posterior covariance describes, so the two views
compare directly. The transition backwards, ``Phi^-1``, is exact and cheap: F has zero rows for
the (constant) instrument errors, so Phi is block upper-triangular and only its 9 x 9
navigation block is inverted.

* Whole motion (:func:`analyse_window`, the nine-motion study): one node per filter step, every
  GNSS fix of the motion. There the study uses the nominal motion and RK4 transitions
  (:func:`rk4_transitions`, :mod:`ingest.motion_study`).
* Every step of a run (:func:`observability_series`, :func:`fill`): a sliding window of
  ``WINDOW_S`` with nodes every ``NODE_SPACING_S``; each node stands for the fixes used since
  the previous one, its rows weighted by the square root of their count, so M^T M keeps the
  information of all the fixes (outages contribute nothing). The window is evaluated at the
  end of every node interval -- stacked SVDs over (E, 6 * nodes, n), ``CHUNK_WINDOWS`` at a
  time -- and held until the next, i.e. the measures are piecewise constant over 20 s
  segments like the system they describe. The linearisation point is the filter's INS
  solution with the sensor outputs moved from the step means to the step ends
  (:func:`end_point_outputs`); :func:`fill` linearises ``CHUNK_STEPS`` steps at a time.

Scaling, rank deficiency and the classes: :mod:`fusion.observability_measures`; the BLAS
threads: :mod:`fusion.blas_threads`; the nine-motion study's quantities and models:
:mod:`fusion.observability_study`.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from foundation.memory import return_freed_memory
from fusion.blas_threads import single_threaded_blas
from fusion.error_model import system_matrices, transition_matrices
from fusion.measurements import measurement_matrices
from fusion.observability_measures import (
    INFORMATION_FLOOR,
    NULL_TOL,
    RANK_RTOL,
    Spectrum,
    measurement_sigma,
    prior_sigma,
    spectra,
    spectrum,
)
from fusion.states import LAYOUT_ALL, Layout

# --- settings -----------------------------------------------------------------------------------

#: sliding window of the per-step measures, s: long enough to hold a 360 deg turn of an airliner
#: (~330 s at 25 deg bank) and a few Schuler-loop couplings of tilt into velocity
WINDOW_S = 600.0
#: node spacing of that window, s: the window's 31 nodes (186 rows) and one evaluation per node
#: make the stacked SVD twenty times smaller than one at every 1 s step would be
NODE_SPACING_S = 20.0
#: filter steps :func:`fill` linearises at once (rounded down to whole node segments): each
#: (steps, n, n) array of a chunk (F, Phi and their temporaries) is then ~4.5 MB for n = 33,
#: where the whole of an 11 h flight at 1 Hz would take ~0.35 GB per array. With
#: :data:`CHUNK_WINDOWS`, what fill adds to the peak on il96: 85 MB at 2048 steps and 256
#: windows, 31 MB at 512 and 64, in the same 0.45 s, the measures bit-identical
CHUNK_STEPS = 512
#: windows per stacked SVD: its (windows, 6 * nodes, n) matrices, their U, M^+ and |M^+| are
#: then ~3 MB each for the 31-node window (for all 1980 windows of an 11 h flight, ~0.1 GB each)
CHUNK_WINDOWS = 64
#: lattice nodes :func:`fill` takes at once (each block's windows with the nodes before them
#: that they reach back to): its (nodes, n, n) transitions are then ~9 MB, where those of the
#: 4320 nodes of a 24 h flight took 38 MB
NODE_BLOCK = 1024
#: threads the chunks of a block are computed on (the run's other work is done by then:
#: il96's mu, mu_i 0.25 -> 0.16 s on two cores)
THREADS = 2

T = TypeVar("T")


_L = LAYOUT_ALL


# --- the model, batched over steps ----------------------------------------------------------------


@single_threaded_blas()
def _inverse_transitions(phi: NDArray, layout: Layout) -> NDArray:
    """Phi^-1 of block upper-triangular [[A, B], [0, I]]: [[A^-1, -A^-1 B], [0, I]]."""
    nav, ins = layout.navigation, layout.instrument
    a_inv = np.linalg.inv(phi[:, nav, nav])
    out = np.zeros_like(phi)
    out[:, nav, nav] = a_inv
    out[:, nav, ins] = -a_inv @ phi[:, nav, ins]
    out[:, ins, ins] = np.eye(ins.stop - ins.start)
    return out


def _right_multiply(rows: NDArray, phi: NDArray, layout: Layout) -> NDArray:
    """``rows @ phi`` for block upper-triangular phi [[A, B], [0, I]] (S, r, n)."""
    nav, ins = layout.navigation, layout.instrument
    out = np.empty_like(rows)
    out[:, :, nav] = rows[:, :, nav] @ phi[:, nav, nav]
    out[:, :, ins] = rows[:, :, nav] @ phi[:, nav, ins] + rows[:, :, ins]
    return out


# --- observability matrices along a run ---------------------------------------------------------


@dataclass
class Linearised:
    """The scaled model along a run, one entry per filter step.

    phi : (S, n, n) transition over the step ending at each step, state units (scaled where
    used, ``D^-1 Phi D``, which is cheaper on products than on every step); h : (S, 6, n) scaled
    measurement matrix ``R^-1/2 H D``; used : (S,) bool, a fix was used;
    sigma_x : (n,) state scale D; sigma_z : (6,) measurement scale; layout : state layout
    """

    phi: NDArray
    h: NDArray
    used: NDArray
    sigma_x: NDArray
    sigma_z: NDArray
    layout: Layout


@single_threaded_blas()
def linearise(
    t: NDArray,
    lat: NDArray,
    h: NDArray,
    v_n: NDArray,
    euler: NDArray,
    w_ib_b: NDArray,
    f_b: NDArray,
    used: NDArray,
    profile,
    layout: Layout,
    dt: NDArray | None = None,
    sigma_x: NDArray | None = None,
) -> Linearised:
    """The scaled model at S linearisation points (the end of each filter step).

    Parameters
    ----------
    t : (S,) s, step ends; lat : (S,) rad; h : (S,) m; v_n : (S, 3) m/s; euler : (S, 3) rad;
    w_ib_b : (S, 3) rad/s and f_b : (S, 3) m/s^2, the mean sensor outputs over each step;
    used : (S,) bool, a fix at the step; profile : scales (:func:`prior_sigma`,
    :func:`measurement_sigma`) and the lever arm; layout : state layout
    dt : (S,) s, the step lengths; default :func:`step_durations` of t
    sigma_x : (n,) state scales; default :func:`prior_sigma` at the first point
    (a part of a run passes the run's dt and scales, so that it is linearised as in the whole)
    """
    dt = step_durations(t) if dt is None else np.asarray(dt, dtype=float)
    f = system_matrices(lat, h, v_n, euler, w_ib_b, f_b, layout)
    phi = transition_matrices(f, dt, layout)
    hm = measurement_matrices(lat, h, v_n, euler, w_ib_b, profile.lever_arm_b, layout)
    if sigma_x is None:
        sigma_x = prior_sigma(profile, layout, float(lat[0]), float(h[0]))
    sig_x = np.asarray(sigma_x, dtype=float)
    sig_z = measurement_sigma(profile)
    h_s = hm * sig_x[None, None, :] / sig_z[None, :, None]
    return Linearised(phi, h_s, np.asarray(used, dtype=bool), sig_x, sig_z, layout)


def step_durations(t: NDArray) -> NDArray:
    """Length of each filter step, s (S,), from the step ends t (S,): the first step, which has
    no end before it, gets the median step."""
    t = np.asarray(t, dtype=float)
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return np.diff(t, prepend=t[0] - step)


def linearise_run(result, profile, steps: slice = slice(None)) -> Linearised:
    """:func:`linearise` at every filter step of ``result`` (a :class:`fusion.result.RunResult`),
    or at the range ``steps`` of them: the filter's INS solution at the step's end, with the
    sensor outputs at that instant (:func:`end_point_outputs` of the step means the filter used).

    A range gets exactly the values of the whole run at its steps: step lengths, end-point
    outputs and state scales are those of the run.
    """
    return _linearise_points(_run_points(result, profile), steps, profile, result.filt.layout)


def _run_points(result, profile) -> dict[str, NDArray]:
    """The whole run's linearisation points, by :func:`linearise`'s argument names, plus
    ``dt`` and ``sigma_x``: computed once, sliced per chunk."""
    nav, sensed = result.lin_nav, result.sensed
    return {
        "t": np.asarray(result.t, dtype=float),
        "lat": nav.lat,
        "h": nav.h,
        "v_n": nav.v_n,
        "euler": nav.euler,
        "w_ib_b": end_point_outputs(sensed["w_ib_b"]),
        "f_b": end_point_outputs(sensed["f_b"]),
        "used": gnss_used_per_step(result),
        "dt": step_durations(result.t),
        "sigma_x": prior_sigma(profile, result.filt.layout, float(nav.lat[0]), float(nav.h[0])),
    }


def _linearise_points(points: dict, steps: slice, profile, layout: Layout) -> Linearised:
    per_step = {k: v[steps] for k, v in points.items() if k != "sigma_x"}
    return linearise(**per_step, profile=profile, layout=layout, sigma_x=points["sigma_x"])


def end_point_outputs(step_means: NDArray) -> NDArray:
    """Sensor outputs at the end of each step from the means over the steps, (S, 3).

    A step's mean is the output at its midpoint to second order, so the end of step k is the
    average of the means of steps k and k + 1 (the last step keeps its mean). The filter
    linearises with the step mean and the attitude at the step's end; on a manoeuvre the two
    differ by half a step of angular acceleration, and that inconsistency alone makes the
    rotation common to both triads look observable (by ~5e-3 of s_max on a roll manoeuvre at
    1 Hz, against ~1e-7 with consistent end-point outputs).
    """
    x = np.asarray(step_means, dtype=float)
    out = x.copy()
    out[:-1] = 0.5 * (x[:-1] + x[1:])
    return out


@single_threaded_blas()
def rk4_transitions(f_nodes: NDArray, step: float) -> NDArray:
    """Transitions of x' = F(t) x over K steps by fourth-order Runge-Kutta, (K, n, n).

    Parameters
    ----------
    f_nodes : (2K + 1, n, n) F at the step ends and midpoints, t0, t0 + step/2, t0 + step, ...
    step : s
    """
    eye = np.eye(f_nodes.shape[-1])
    f0, fh, f1 = f_nodes[0:-1:2], f_nodes[1::2], f_nodes[2::2]
    k2 = fh @ (eye + 0.5 * step * f0)
    k3 = fh @ (eye + 0.5 * step * k2)
    k4 = f1 @ (eye + step * k3)
    return eye + step / 6.0 * (f0 + 2.0 * k2 + 2.0 * k3 + k4)


def scale_transitions(phi: NDArray, sigma_x: NDArray) -> NDArray:
    """``D^-1 Phi D`` for state scales D (n,): (S, n, n)."""
    return phi * sigma_x[None, None, :] / sigma_x[None, :, None]


def gnss_used_per_step(result) -> NDArray:
    """(S,) bool: the filter step had a GNSS fix (not inside an outage)."""
    g_t = np.asarray(result.gnss.t, dtype=float)
    t = np.asarray(result.t, dtype=float)
    idx = np.clip(np.searchsorted(g_t, t - STEP_MATCH_S), 0, len(g_t) - 1)
    return np.asarray(result.gnss_used)[idx] & (np.abs(g_t[idx] - t) <= STEP_MATCH_S)


#: a filter step and a GNSS fix are the same epoch when this close, s (the filter runs on the
#: IMU grid, 10 ms, the fixes on their own clock)
STEP_MATCH_S = 0.02


@single_threaded_blas()
def window_matrix(lin: Linearised, end: int | None = None, start: int = 0) -> NDArray:
    """The stacked matrix M of every step in ``[start, end]``, referenced at ``end`` (rows, n).

    Rows of steps without a fix are zero. Scaled units (see :class:`Linearised`).
    """
    end = len(lin.used) - 1 if end is None else end
    psi = scale_transitions(
        _inverse_transitions(lin.phi[start + 1 : end + 1], lin.layout), lin.sigma_x
    )
    n_st = lin.layout.size
    back = np.eye(n_st)  # Phi(t_j, t_end)
    rows = np.zeros((end - start + 1, 6, n_st))
    for j in range(end, start - 1, -1):
        if lin.used[j]:
            rows[j - start] = lin.h[j] @ back
        if j > start:
            back = psi[j - start - 1] @ back
    return rows.reshape(-1, n_st)


def analyse_window(
    lin: Linearised, end: int | None = None, start: int = 0, rtol: float = RANK_RTOL
) -> Spectrum:
    """:func:`spectrum` of :func:`window_matrix`: the measures for a whole motion."""
    return spectrum(window_matrix(lin, end, start), rtol)


@dataclass
class NodeLattice:
    """Where the windows of a run of S steps sit.

    ends : (E,) step index of each lattice node, ``stride`` steps apart and ending at the last
    step; every node is also an evaluation, the end of a window; stride : steps per node;
    n_nodes : nodes per window; step_s : the median step, s
    """

    ends: NDArray
    stride: int
    n_nodes: int
    step_s: float

    @classmethod
    def along(cls, t: NDArray, window_s: float, node_spacing_s: float) -> NodeLattice:
        """The lattice for step times t (S,) s and the window and node spacing, s."""
        s_len = len(t)
        step_s = float(np.median(np.diff(t))) if s_len > 1 else 1.0
        stride = max(int(round(node_spacing_s / step_s)), 1)
        n_nodes = max(int(round(window_s / (stride * step_s))), 1) + 1
        return cls(np.arange((s_len - 1) % stride, s_len, stride), stride, n_nodes, step_s)


def lattice_nodes(lin: Linearised, ends: NDArray, stride: int) -> tuple[NDArray, NDArray]:
    """What the windows are built from at the nodes ``ends``: transitions back and rows.

    Node l stands for the steps after node l - 1 up to its own, so ``lin`` must start at the
    step after the node before ``ends[0]``, or at the run's first step (whose node stands for
    the steps from there).

    Parameters
    ----------
    lin : the scaled model over those steps; ends : (E,) node steps, indices into ``lin``,
    ``stride`` apart; stride : steps per node

    Returns
    -------
    psi : (E, n, n) scaled ``D^-1 Phi(t_l, t_{l-1})^-1 D`` back over each node's segment (the
    first node's, which would reach before ``lin``, is never used);
    rows : (E, 6, n) scaled H at each node times the square root of the fixes used in its
    segment, so that M^T M keeps the information of all of them
    """
    layout, n_st = lin.layout, lin.layout.size
    # Phi(t_l, t_{l-1}) as the product of the segment's steps, newest first
    seg = np.broadcast_to(np.eye(n_st), (len(ends), n_st, n_st)).copy()
    nav, ins = layout.navigation, layout.instrument
    for lag in range(stride):
        older = lin.phi[np.clip(ends - lag, 0, None)]
        new_nav = seg[:, nav, nav] @ older[:, nav, :]
        new_nav[:, :, ins] += seg[:, nav, ins]
        seg[:, nav, :] = new_nav
    psi = scale_transitions(_inverse_transitions(seg, layout), lin.sigma_x)
    counts = np.diff(np.cumsum(lin.used)[ends], prepend=0)
    return psi, np.sqrt(counts)[:, None, None] * lin.h[ends]


def run_nodes(
    result,
    profile,
    lattice: NodeLattice,
    chunk_steps: int = CHUNK_STEPS,
    nodes: slice = slice(None),
    points: dict[str, NDArray] | None = None,
) -> tuple[NDArray, NDArray]:
    """:func:`lattice_nodes` of a whole run, linearised ``chunk_steps`` steps at a time.

    Each chunk is a whole number of node segments, so its products over the segments are those
    of the whole run: the result equals ``lattice_nodes(linearise_run(result, profile), ...)``
    without holding (S, n, n) arrays.

    Parameters
    ----------
    result : :class:`fusion.result.RunResult`; profile : the filter's profile;
    lattice : the run's lattice; chunk_steps : steps per chunk (at least one segment);
    nodes : which of the lattice's nodes (the same values as those of all, sliced);
    points : :func:`_run_points` of ``result`` if computed already

    Returns
    -------
    psi : (E, n, n); rows : (E, 6, n), as :func:`lattice_nodes`
    """
    ends, stride = lattice.ends, lattice.stride
    per_chunk = max(chunk_steps // stride, 1)
    points = _run_points(result, profile) if points is None else points
    first_node, last_node, _ = nodes.indices(len(ends))

    def one(a: int) -> tuple[NDArray, NDArray]:
        chunk_ends = ends[a : min(a + per_chunk, last_node)]
        first = int(ends[a - 1]) + 1 if a else 0  # the first step of node a's segment
        steps = slice(first, int(chunk_ends[-1]) + 1)
        lin = _linearise_points(points, steps, profile, result.filt.layout)
        return lattice_nodes(lin, chunk_ends - first, stride)

    parts = _in_threads(one, range(first_node, last_node, per_chunk))
    psi, rows = zip(*parts, strict=True)
    return np.concatenate(psi), np.concatenate(rows)


def _in_threads(fn: Callable[[int], T], starts: range) -> list[T]:
    """``fn`` of each chunk start, in order, on :data:`THREADS` threads: the chunks are
    independent and their work (the compiled F, Phi and H, numpy's products and SVD) releases
    the GIL, so each chunk's values are those of a loop over them."""
    if THREADS < 2 or len(starts) < 2:
        return [fn(a) for a in starts]
    with ThreadPoolExecutor(THREADS) as pool:
        return list(pool.map(fn, starts))


#: what :class:`ObservabilitySeries` keeps of :func:`spectra`
_SERIES_MEASURES = ("rank", "singular", "log10_mu", "log10_pdet", "mu_i", "null_projection")


@single_threaded_blas()
def window_spectra(
    psi: NDArray,
    rows: NDArray,
    n_nodes: int,
    layout: Layout,
    rtol: float = RANK_RTOL,
    chunk_windows: int = CHUNK_WINDOWS,
    first: int = 0,
) -> dict[str, NDArray]:
    """The measures of the window of ``n_nodes`` nodes ending at every node from ``first`` on,
    (E - first, ...).

    Rows come from the recursion ``R_m[l] = R_{m-1}[l-1] Phi(t_l, t_{l-1})^-1``, so every
    window is built in ``n_nodes - 1`` batched products; the windows go through :func:`spectra`
    ``chunk_windows`` at a time, each chunk's recursion starting ``n_nodes - 1`` nodes early so
    that its first windows are whole (the same products as without chunks).

    Parameters
    ----------
    psi : (E, n, n) and rows : (E, 6, n) of :func:`lattice_nodes`; n_nodes : nodes per window;
    layout : state layout; rtol : of the rank; chunk_windows : windows per stacked SVD;
    first : the first window (the nodes before it are those its windows reach back to)

    Returns
    -------
    dict of ``rank``, ``singular``, ``log10_mu``, ``log10_pdet``, ``mu_i`` and
    ``null_projection`` as :func:`spectra` (without ``v`` and ``pinv``)
    """
    n_ends, n_st = len(rows), layout.size

    def one(a: int) -> dict[str, NDArray]:
        lo, b = max(a - n_nodes + 1, 0), min(a + chunk_windows, n_ends)
        r = rows[lo:b]
        m_all = np.zeros((b - lo, n_nodes, 6, n_st))
        m_all[:, 0] = r
        for m in range(1, n_nodes):
            nxt = np.zeros_like(r)
            nxt[1:] = _right_multiply(r[:-1], psi[lo + 1 : b], layout)
            r = nxt
            m_all[:, m] = r
        out = spectra(m_all[a - lo :].reshape(b - a, n_nodes * 6, n_st), rtol)
        return {k: out[k] for k in _SERIES_MEASURES}  # not V and M^+: 3.6 MB per chunk

    outs = _in_threads(one, range(first, n_ends, chunk_windows))
    return {k: np.concatenate([out[k] for out in outs]) for k in _SERIES_MEASURES}


@dataclass
class ObservabilitySeries:
    """The measures over a run, evaluated at the end of each ``node_spacing_s`` segment.

    t : (S,) filter step times, s; ends : (E,) step index of each evaluation (a window's end);
    window_s, node_spacing_s : s; rank : (E,); singular : (E, n); log10_mu, log10_pdet : (E,);
    mu_i, null_projection : (E, n); seconds : wall time of the computation
    """

    t: NDArray
    ends: NDArray
    window_s: float
    node_spacing_s: float
    rank: NDArray
    singular: NDArray
    log10_mu: NDArray
    log10_pdet: NDArray
    mu_i: NDArray
    null_projection: NDArray
    seconds: float = 0.0

    @classmethod
    def of(
        cls, t: NDArray, lattice: NodeLattice, measures: dict[str, NDArray], seconds: float
    ) -> ObservabilitySeries:
        """The series of :func:`window_spectra` ``measures`` on ``lattice`` along t (S,) s."""
        spacing = lattice.stride * lattice.step_s
        return cls(
            t=t,
            ends=lattice.ends,
            window_s=float((lattice.n_nodes - 1) * spacing),
            node_spacing_s=float(spacing),
            **measures,
            seconds=seconds,
        )

    def per_step(self, values: NDArray) -> NDArray:
        """Hold each evaluation until the next: (E, ...) -> (S, ...), NaN before the first."""
        which = np.searchsorted(self.ends, np.arange(len(self.t)), side="right") - 1
        out = np.asarray(values, dtype=float)[np.clip(which, 0, None)]
        out[which < 0] = np.nan
        return out


@single_threaded_blas()
def observability_series(
    lin: Linearised,
    window_s: float = WINDOW_S,
    node_spacing_s: float = NODE_SPACING_S,
    t: NDArray | None = None,
    rtol: float = RANK_RTOL,
) -> ObservabilitySeries:
    """mu, mu_i, rank and singular values over a sliding window, batched over the run.

    The evaluations sit on a lattice of steps ``node_spacing_s`` apart ending at the last step
    (:class:`NodeLattice`); the window of each holds the lattice nodes of the last
    ``window_s``, each node standing for the fixes used since the previous node (rows weighted
    by the square root of their count, :func:`lattice_nodes`); stacked SVDs then give all the
    measures (:func:`window_spectra`). :func:`fill` computes the same without ``lin`` of the
    whole run.

    Parameters
    ----------
    lin : the scaled model along the run; window_s, node_spacing_s : s; t : (S,) step times (for
    the record; default the step index)
    """
    import time

    t0 = time.perf_counter()
    t = np.arange(len(lin.used), dtype=float) if t is None else np.asarray(t, dtype=float)
    lattice = NodeLattice.along(t, window_s, node_spacing_s)
    psi, rows = lattice_nodes(lin, lattice.ends, lattice.stride)
    measures = window_spectra(psi, rows, lattice.n_nodes, lin.layout, rtol)
    return ObservabilitySeries.of(t, lattice, measures, time.perf_counter() - t0)


# --- per-step measures of a run -------------------------------------------------------------------


def _block_spectra(
    result, profile, lattice: NodeLattice, chunk_steps: int, chunk_windows: int
) -> dict[str, NDArray]:
    """:func:`window_spectra` of :func:`run_nodes` of the whole run, :data:`NODE_BLOCK` nodes
    at a time: each block's nodes with the ``n_nodes - 1`` before them (recomputed: the same
    values), so its windows are whole; the measures are those of all nodes at once."""
    points = _run_points(result, profile)
    n_ends, reach = len(lattice.ends), lattice.n_nodes - 1
    parts: dict[str, list[NDArray]] = {k: [] for k in _SERIES_MEASURES}
    for a in range(0, n_ends, NODE_BLOCK):
        lo, b = max(a - reach, 0), min(a + NODE_BLOCK, n_ends)
        psi, rows = run_nodes(result, profile, lattice, chunk_steps, slice(lo, b), points)
        out = window_spectra(
            psi, rows, lattice.n_nodes, result.filt.layout, RANK_RTOL, chunk_windows, a - lo
        )
        for k, v in parts.items():
            v.append(out[k])
    return {k: np.concatenate(v) for k, v in parts.items()}


def fill(
    result,
    profile,
    window_s: float = WINDOW_S,
    node_spacing_s: float = NODE_SPACING_S,
    chunk_steps: int = CHUNK_STEPS,
    chunk_windows: int = CHUNK_WINDOWS,
):
    """Compute the measures along ``result`` and store them in ``result.filt``.

    ``filt.mu`` gets log10 of the pseudo-determinant of the scaled M^T M (the method's mu of the
    scaled system within its rank, see the module docstring) and ``filt.mu_i`` log10 mu_i (+inf
    for components in the null space), each evaluation held until the next;
    ``result.properties["observability"]`` the settings and the rank range;
    ``result.timings["observability_s"]`` the wall time.

    The same as :func:`observability_series` of :func:`linearise_run`, but the run is
    linearised in chunks (:func:`run_nodes`), so the peak memory does not grow with the
    per-step matrices of the whole flight.

    Parameters
    ----------
    result : :class:`fusion.result.RunResult` (changed in place); profile : the filter's profile
    (scales and lever arm); window_s, node_spacing_s : s; chunk_steps : filter steps linearised
    at once; chunk_windows : windows per stacked SVD

    Returns
    -------
    ObservabilitySeries
    """
    import time

    t0 = time.perf_counter()
    # what the caller let go (the 100 Hz streams) and what the chunks' threads free stays
    # resident in their arenas otherwise: the 24 h flight's peak came from here (+40-60 MB)
    return_freed_memory()
    with single_threaded_blas():
        t = np.asarray(result.t, dtype=float)
        lattice = NodeLattice.along(t, window_s, node_spacing_s)
        measures = _block_spectra(result, profile, lattice, chunk_steps, chunk_windows)
        series = ObservabilitySeries.of(t, lattice, measures, time.perf_counter() - t0)
    return_freed_memory()
    result.filt.mu = series.per_step(series.log10_pdet)
    with np.errstate(divide="ignore"):
        result.filt.mu_i = series.per_step(np.log10(series.mu_i))
    layout = result.filt.layout
    never = [layout.names[i] for i in np.nonzero(np.all(np.isinf(series.mu_i), axis=0))[0]]
    result.properties["observability"] = {
        "mu": "log10 of the pseudo-determinant of the scaled M^T M",
        "mu_i": "log10 max_j |(M^+)_ij| of the scaled M; inf: in the null space",
        "window_s": series.window_s,
        "node_spacing_s": series.node_spacing_s,
        "rank_rtol": RANK_RTOL,
        "information_floor": INFORMATION_FLOOR,
        "null_tol": NULL_TOL,
        "rank_min": int(series.rank.min()),
        "rank_max": int(series.rank.max()),
        "never_observable": never,
    }
    result.timings["observability_s"] = time.perf_counter() - t0
    return series
