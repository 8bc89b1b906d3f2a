"""Rauch-Tung-Striebel smoother over the closed-loop (or open-loop) error-state filter.

Indexing (``RunResult.transition``, recorded with ``FilterConfig(keep_transition=True)``)
    Filter steps are ``k = 0 .. S-1`` at the times ``result.t``. ``phi[k]`` is the transition
    *into* step ``k`` (over the GNSS interval that ends at ``t[k]``; ``phi[0]`` comes from the
    start of navigation), ``p_prior[k]`` is ``P(k|k-1)``, the covariance after that
    propagation and before step ``k``'s update, and ``result.filt.covariance[k]`` is
    ``P(k|k)``, after the update. So for the smoother's step from ``k`` to ``k+1``::

        Phi_k = phi[k+1],   P(k+1|k) = p_prior[k+1],   P(k|k) = covariance[k].

Closed loop and its resets
    After each update the estimated navigation errors are fed back into the SINS, the
    estimated instrument errors are added into the IMU correction, and the error state is
    reset to 0. Relative to the *corrected* solution, the filtered error is therefore 0 with
    covariance ``P(k|k)``, and its prediction to ``k+1`` is 0 with
    ``P(k+1|k) = Phi_k P(k|k) Phi_k^T + Q_k`` -- but that prediction is the error of the
    *uncorrected* SINS at ``k+1``. The update at ``k+1`` then removes ``u(k+1) = K nu``, the
    correction fed back (navigation part: ``filt.estimate[k+1, nav]``; instrument part: the
    increase of the accumulated estimate, ``filt.estimate[k+1] - filt.estimate[k]``). With
    ``dx_s(k)`` the smoothed error *of the corrected solution* at ``k``, the RTS recursion is::

        C_k     = P(k|k) Phi_k^T P(k+1|k)^-1
        dx_s(k) = C_k (dx_s(k+1) + u(k+1))                  dx_s(S-1) = 0
        P_s(k)  = P(k|k) + C_k (P_s(k+1) - P(k+1|k)) C_k^T   P_s(S-1) = P(S-1|S-1)

    i.e. the textbook ``x_s(k) = x(k|k) + C_k (x_s(k+1) - x(k+1|k))`` written in the frame
    of the corrected solution. Written literally with the reset values
    (``dx_s(k) = C_k dx_s(k+1)``) the recursion would give ``dx_s = 0`` everywhere: the
    information of each update lives in the correction it fed back, and has to be put back
    into the backward pass. The resets themselves are exact subtractions (position, velocity,
    Euler angles -- the SINS attitude is rebuilt from ``euler - d_euler``; instrument errors
    add into the correction), so no reset Jacobian enters. In open loop nothing is reset and
    ``u(k+1) = x(k+1|k+1) - Phi_k x(k|k)``; the same recursion then applies unchanged.

The smoothed solution
    ``dx_s`` is removed like the filter's feedback: position ``lat - d_lat``, ``lon - d_lon``,
    ``h - d_h``, velocity ``v_n - d_v``, Euler angles ``euler - d_euler`` (heading wrapped to
    ``[0, 2 pi)``); the smoothed instrument-error estimates are ``filt.estimate + dx_s``.

Segments
    A run joined from several segments (``properties["segments"]``) is smoothed segment by
    segment: each segment's filter starts afresh, so its first ``phi`` is no transition from
    the previous segment's last step.

Numerics
    ``C_k`` comes from batched LU solves of the covariance scaled to unit diagonal
    (``P = D A D``, position states are in radians), never from an explicit inverse; states
    with zero prior variance get a unit diagonal, which makes their ``C`` rows zero.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from fusion.history import DiskStack
from fusion.result import NavSeries, RunResult
from fusion.rotation import wrap_pi
from fusion.states import Layout
from fusion.summary import nees

#: steps whose gains are computed at once (memory: a few times GAIN_CHUNK n^2 doubles)
GAIN_CHUNK = 512


@dataclass
class Smoothed:
    """The smoothed run, step by step at ``t`` (states ordered by ``layout``).

    correction : (S, n) ``dx_s``, the smoothed error still in the filtered solution and the
        smoothed remaining instrument error (see the module docstring)
    covariance : (S, n, n) ``P_s``; sigma : (S, n) its square-root diagonal
    estimate : the smoothed navigation solution
    instrument : (S, n - 9) smoothed instrument-error estimates (SI)
    nees : (S,) the navigation NEES of the smoothed solution with P_s
    seconds : time the backward pass took

    ``covariance`` is a :class:`fusion.history.DiskStack` when the filter's history was one.
    """

    t: NDArray
    layout: Layout
    correction: NDArray
    covariance: NDArray
    sigma: NDArray
    estimate: NavSeries
    instrument: NDArray
    nees: NDArray
    seconds: float = 0.0


def _update_increments(result: RunResult, open_loop: bool) -> NDArray:
    """``u(k)``: what step k's update added to the state estimate (S, n); u(0) unused."""
    f = result.filt
    nav = f.layout.navigation
    est = f.estimate
    u = np.zeros_like(est)
    if open_loop:
        phi = result.transition["phi"]
        for a in range(1, len(est), GAIN_CHUNK):  # a chunk of transitions at a time
            b = min(a + GAIN_CHUNK, len(est))
            u[a:b] = est[a:b] - np.einsum("kij,kj->ki", phi[a:b], est[a - 1 : b - 1])
        return u
    u[:, nav] = est[:, nav]
    n_nav = nav.stop
    u[1:, n_nav:] = est[1:, n_nav:] - est[:-1, n_nav:]
    return u


def gains(p_post: NDArray, phi: NDArray, p_prior: NDArray) -> NDArray:
    """Smoother gains ``C_k = P(k|k) Phi_k^T P(k+1|k)^-1`` for stacks (K, n, n), no inverse.

    Parameters
    ----------
    p_post : P(k|k); phi : Phi_k (from k to k+1); p_prior : P(k+1|k)
    """
    d = np.sqrt(np.einsum("kii->ki", p_prior))
    zero = d <= 0.0
    d = np.where(zero, 1.0, d)
    a = p_prior / (d[:, :, None] * d[:, None, :])
    k_idx, i_idx = np.nonzero(zero)
    a[k_idx, i_idx, i_idx] = 1.0
    # C^T = P_prior^-1 Phi P_post = D^-1 A^-1 D^-1 (Phi P_post)
    rhs = (phi @ p_post) / d[:, :, None]
    rhs[k_idx, i_idx, :] = 0.0
    ct = np.linalg.solve(a, rhs) / d[:, :, None]
    return np.swapaxes(ct, 1, 2)


def segment_bounds(result: RunResult) -> list[tuple[int, int]]:
    """``(first, end)`` step indices of each filter segment (one unless the run joined several
    segments, ``properties["segments"]``, each filtered from its own start)."""
    firsts = [0]
    for seg in result.properties.get("segments", [])[1:]:
        k = int(np.searchsorted(result.t, seg["first_step_s"]))
        if 0 < k < len(result.t) and k > firsts[-1]:
            firsts.append(k)
    return list(zip(firsts, firsts[1:] + [len(result.t)], strict=True))


def smooth(result: RunResult, open_loop: bool | None = None) -> Smoothed:
    """The RTS smoother over a run recorded with ``FilterConfig(keep_transition=True)``.

    Parameters
    ----------
    result : the filter's run
    open_loop : whether the run fed nothing back; default: from ``result.properties``
        (``properties["filter"]["open_loop"]``), else closed loop
    """
    if not result.transition:
        raise ValueError("the run has no transition record: use FilterConfig(keep_transition=True)")
    if open_loop is None:
        open_loop = bool(result.properties.get("filter", {}).get("open_loop", False))
    t0 = time.perf_counter()
    f = result.filt
    phi, p_prior, p_post = result.transition["phi"], result.transition["p_prior"], f.covariance
    s_len, n = f.estimate.shape
    u = _update_increments(result, open_loop)
    dx = np.zeros((s_len, n))
    # a history on disk gets its smoothed covariance on disk (fusion.history)
    ps = DiskStack(n, s_len) if isinstance(p_post, DiskStack) else np.empty((s_len, n, n))
    sigma, nees_s = np.empty((s_len, n)), np.empty(s_len)
    nav = f.layout.navigation

    def keep(start: int, p_s: NDArray) -> None:
        """P_s of the steps from ``start`` (their dx known), its sigma and navigation NEES."""
        steps = slice(start, start + len(p_s))
        ps[steps] = p_s
        sigma[steps] = np.sqrt(np.clip(np.einsum("kii->ki", p_s), 0.0, None))
        error = f.truth[steps, nav] - (f.estimate[steps, nav] + dx[steps, nav])
        nees_s[steps] = nees(error, p_s[:, nav, nav])

    for first, end in segment_bounds(result):
        # each segment's filter starts afresh: nothing passes back across its first step
        p_next = p_post[end - 1]
        keep(end - 1, p_next[None])
        d = np.zeros(n)
        # GAIN_CHUNK steps at a time, backwards: the batched solve of their gains makes several
        # (K, n, n) temporaries, which for the whole run were the peak (il96: 0.4 GB); a
        # history on disk is read a chunk at a time
        for stop in range(end - 1, first, -GAIN_CHUNK):
            start = max(first, stop - GAIN_CHUNK)
            post, prior = p_post[start:stop], p_prior[start + 1 : stop + 1]
            c = gains(post, phi[start + 1 : stop + 1], prior)
            p_s = np.empty_like(post)
            for k in range(stop - 1, start - 1, -1):
                ck, i = c[k - start], k - start
                d = ck @ (d + u[k + 1])
                p_next = post[i] + ck @ (p_next - prior[i]) @ ck.T
                p_next = 0.5 * (p_next + p_next.T)
                dx[k], p_s[i] = d, p_next
            keep(start, p_s)
    est = _apply(result.estimate, dx, f.layout)
    n_nav = nav.stop
    return Smoothed(
        t=result.t,
        layout=f.layout,
        correction=dx,
        covariance=ps,
        sigma=sigma,
        estimate=est,
        instrument=f.estimate[:, n_nav:] + dx[:, n_nav:],
        nees=nees_s,
        seconds=time.perf_counter() - t0,
    )


def _apply(nav: NavSeries, dx: NDArray, layout: Layout) -> NavSeries:
    """Remove the smoothed navigation errors from the filtered solution, like the feedback."""
    pos = dx[:, layout.index["position"]]  # lon, lat, h
    euler = nav.euler - dx[:, layout.index["attitude"]]
    euler[:, 0] = np.mod(euler[:, 0], 2.0 * np.pi)
    return NavSeries(
        nav.t,
        nav.lat - pos[:, 1],
        wrap_pi(nav.lon - pos[:, 0]),
        nav.h - pos[:, 2],
        nav.v_n - dx[:, layout.index["velocity"]],
        euler,
    )


def as_result(result: RunResult, sm: Smoothed) -> RunResult:
    """``result`` with the smoothed solution, estimates, sigma and covariance in place of the
    filtered ones, so that :mod:`fusion.summary` (outage_metrics, navigation_nees,
    horizontal_sigma) and the recording's helpers apply to the smoother unchanged."""
    filt = replace(
        result.filt,
        estimate=result.filt.estimate + sm.correction,
        sigma=sm.sigma,
        covariance=sm.covariance,
        nees=sm.nees,  # the smoother's own, with its covariance
    )
    return replace(result, estimate=sm.estimate, filt=filt, transition={})


def outage_comparison(result: RunResult, sm: Smoothed) -> list[dict[str, float]]:
    """Per outage: the filter's and the smoother's radial error at the end and maximum within,
    their 1 sigma at the end, the RMS over the outage, and the reduction (1 - smoothed/filter).
    """
    from fusion.summary import horizontal_sigma

    smr = as_result(result, sm)
    e_f, e_s = result.errors()["radial"], smr.errors()["radial"]
    s_f, s_s = horizontal_sigma(result), horizontal_sigma(smr)
    rows = []
    for a, b in result.outages:
        inside = np.nonzero((result.t >= a) & (result.t < b))[0]
        if len(inside) == 0:
            continue
        end = inside[-1]
        rms_f = float(np.sqrt(np.mean(e_f[inside] ** 2)))
        rms_s = float(np.sqrt(np.mean(e_s[inside] ** 2)))
        rows.append(
            {
                "start_s": a,
                "end_s": b,
                "filter_radial_end_m": float(e_f[end]),
                "smoother_radial_end_m": float(e_s[end]),
                "filter_radial_max_m": float(e_f[inside].max()),
                "smoother_radial_max_m": float(e_s[inside].max()),
                "filter_sigma_end_m": float(s_f[end]),
                "smoother_sigma_end_m": float(s_s[end]),
                "filter_radial_rms_m": rms_f,
                "smoother_radial_rms_m": rms_s,
                "smoother_sigma_max_m": float(s_s[inside].max()),
                "reduction_max": 1.0 - float(e_s[inside].max()) / float(e_f[inside].max()),
                "reduction_rms": 1.0 - rms_s / rms_f if rms_f > 0 else float("nan"),
            }
        )
    return rows
