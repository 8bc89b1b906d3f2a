"""The RTS smoother: algebra against the textbook form, outage error, consistency over seeds."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.result import FilterSeries, NavSeries, RunResult
from fusion.smoother import as_result, gains, outage_comparison, smooth
from fusion.states import layout_for
from fusion.summary import chi2_band, horizontal_sigma, navigation_nees
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry

PROFILE = load_profile("navigation")
OUTAGE = (1100.0, 1600.0)  # 500 s, airborne, across the synthetic flight's turns
SEEDS = range(6)


# --- algebra on a linear system ----------------------------------------------------------------


def _linear_case(seed: int = 3, steps: int = 60):
    """A random linear system on the 15-state layout (instrument states constant), its
    open-loop Kalman filter with a gap in the measurements, and the textbook RTS smoother."""
    rng = np.random.default_rng(seed)
    lay = layout_for(15, False)
    n, n_nav = lay.size, lay.navigation.stop
    a = np.zeros((n, n))
    a[:n_nav, :] = rng.normal(0, 0.05, (n_nav, n))
    q = np.zeros((n, n))
    q[:n_nav, :n_nav] = np.diag(rng.uniform(0.01, 0.1, n_nav))
    h = rng.normal(0, 1, (6, n))
    r = np.eye(6) * 0.5
    p0 = np.diag(rng.uniform(0.5, 2.0, n))
    phis, priors, posts, xs = [], [], [], []
    x_true = rng.multivariate_normal(np.zeros(n), p0)
    x, p = np.zeros(n), p0
    for k in range(steps):
        phi = np.eye(n) + a * (1 + 0.3 * np.sin(k))
        x_true = phi @ x_true + rng.multivariate_normal(np.zeros(n), q)
        x, p = phi @ x, phi @ p @ phi.T + q
        phis.append(phi)
        priors.append(p)
        if not 20 <= k < 40:  # an outage
            z = h @ x_true + rng.multivariate_normal(np.zeros(6), r)
            s = h @ p @ h.T + r
            kg = np.linalg.solve(s, h @ p).T
            x = x + kg @ (z - h @ x)
            p = (np.eye(n) - kg @ h) @ p
        posts.append(p)
        xs.append(x)
    phis, priors, posts, xs = map(np.array, (phis, priors, posts, xs))
    # textbook RTS
    x_s, p_s = xs.copy(), posts.copy()
    for k in range(steps - 2, -1, -1):
        c = posts[k] @ phis[k + 1].T @ np.linalg.inv(priors[k + 1])
        x_s[k] = xs[k] + c @ (x_s[k + 1] - phis[k + 1] @ xs[k])
        p_s[k] = posts[k] + c @ (p_s[k + 1] - priors[k + 1]) @ c.T
    return lay, phis, priors, posts, xs, x_s, p_s


def _fake_result(lay, estimate, phis, priors, posts) -> RunResult:
    s, n = estimate.shape
    t = np.arange(s, dtype=float)
    nav = NavSeries(t, np.full(s, 0.9), np.full(s, 0.7), np.full(s, 1e4), np.zeros((s, 3)),
                    np.tile([1.0, 0.0, 0.0], (s, 1)))  # fmt: skip
    filt = FilterSeries(
        lay,
        estimate,
        np.zeros_like(estimate),
        np.sqrt(np.einsum("kii->ki", posts)),
        posts,
        np.zeros((s, 6)),
        np.zeros((s, 6)),
        np.zeros(s),
        ["m"] * 6,
        np.zeros(s),
        np.zeros((s, n)),
    )
    return RunResult(t, nav, nav, nav, np.ones(s, bool), filt,
                     transition={"phi": phis, "p_prior": priors})  # fmt: skip


def test_open_loop_equals_textbook_rts() -> None:
    lay, phis, priors, posts, xs, x_s, p_s = _linear_case()
    sm = smooth(_fake_result(lay, xs, phis, priors, posts), open_loop=True)
    np.testing.assert_allclose(xs + sm.correction, x_s, atol=1e-9)
    np.testing.assert_allclose(sm.covariance, p_s, atol=1e-9)


def test_closed_loop_record_gives_the_same_smoothed_states() -> None:
    """The closed-loop record (navigation: the correction fed back at each step; instruments:
    the accumulated estimate) smooths to the same total estimate as the open-loop filter."""
    lay, phis, priors, posts, xs, x_s, p_s = _linear_case()
    n_nav = lay.navigation.stop
    u = xs.copy()
    u[1:] -= np.einsum("kij,kj->ki", phis[1:], xs[:-1])  # what each update added
    record = u.copy()
    record[:, n_nav:] = np.cumsum(u[:, n_nav:], axis=0)  # == xs[:, n_nav:] (constant states)
    sm = smooth(_fake_result(lay, record, phis, priors, posts), open_loop=False)
    # smoothed error of the corrected solution: x_s - x(k|k); instruments: acc + dx_s
    np.testing.assert_allclose(sm.correction, x_s - xs, atol=1e-9)
    np.testing.assert_allclose(sm.instrument, x_s[:, n_nav:], atol=1e-9)
    np.testing.assert_allclose(sm.covariance, p_s, atol=1e-9)
    # the reset values alone (dx_s(k) = C dx_s(k+1), dx_s(N) = 0) would smooth nothing
    assert np.abs(sm.correction[:-1]).max() > 0.1


def test_gains_tolerate_states_without_variance() -> None:
    lay, phis, priors, posts, *_ = _linear_case()
    pp, pr = posts.copy(), priors.copy()
    pp[:, 14, :] = pp[:, :, 14] = pr[:, 14, :] = pr[:, :, 14] = 0.0
    c = gains(pp[:-1], phis[1:], pr[1:])
    assert np.all(np.isfinite(c)) and np.all(c[:, 14, :] == 0.0)


# --- the closed-loop filter on the synthetic flight ---------------------------------------------


@pytest.fixture(scope="module")
def smoothed_runs(synthetic_csv):
    tel = read_telemetry(synthetic_csv)
    out = []
    for seed in SEEDS:
        streams = build_streams(tel, PROFILE, seed=seed)[0]
        res = run_filter(streams, PROFILE, FilterConfig(outages=(OUTAGE,), keep_transition=True))
        out.append((res, smooth(res)))
    return out


@pytest.mark.slow
def test_smoother_outage_error_well_below_the_filter(smoothed_runs) -> None:
    reductions = []
    for res, sm in smoothed_runs:
        (o,) = outage_comparison(res, sm)
        assert o["smoother_radial_max_m"] < 0.25 * o["filter_radial_max_m"], o
        assert o["smoother_sigma_max_m"] < 0.25 * o["filter_sigma_end_m"], o
        reductions.append(o["reduction_rms"])
        # the smoothed error stays inside its own 3 sigma through the outage
        smr = as_result(res, sm)
        inside = (res.t >= OUTAGE[0]) & (res.t < OUTAGE[1])
        err, sig = smr.errors()["radial"][inside], horizontal_sigma(smr)[inside]
        assert np.mean(err < 3 * sig) >= 0.95
    assert np.mean(reductions) > 0.8, reductions


@pytest.mark.slow
def test_smoothed_navigation_nees_consistent_over_seeds(smoothed_runs) -> None:
    """NEES of the smoothed navigation errors with the smoother's own covariance, averaged over
    the seeds: its mean inside the 95 % chi-square band of a seed average, and at least 75 % of
    the steps inside it (the smoothed errors are nearly constant in time, so the steps are far
    from independent; measured: 98 % for seeds 0-5, 80-86 % for other sets, mean about 10.5)."""
    runs = [navigation_nees(as_result(res, sm)) for res, sm in smoothed_runs]
    n = min(len(r) for r in runs)  # alignment ends differ by seed: align the ends
    nees = np.array([r[-n:] for r in runs]).mean(0)
    lo, hi = chi2_band(9, runs=len(runs))
    assert lo < nees.mean() < hi, nees.mean()
    inside = (nees > lo) & (nees < hi)
    assert inside.mean() >= 0.75, f"{inside.mean():.0%} inside [{lo:.1f}, {hi:.1f}]"


@pytest.mark.slow
def test_smoother_needs_the_transition_record(smoothed_runs) -> None:
    res, _ = smoothed_runs[0]
    with pytest.raises(ValueError, match="keep_transition"):
        smooth(as_result(res, smooth(res)))


@pytest.mark.slow
def test_run_smooth_records_the_smoother(synthetic_csv, tmp_path) -> None:
    from recordings.reader import load
    from replay.cli import main

    out = tmp_path / "s.rrd"
    assert main([
        "run", str(synthetic_csv), "--outage", "300s", "--smooth", "-o", str(out), "--quiet",
        "--force",
    ]) == 0  # fmt: skip
    frame = load(out, "smoother/nav_error/**")
    assert "smoother/nav_error/radial/error" in frame.columns
    assert np.isfinite(frame["smoother/nav_error/radial/error"]).all()


def _joined_case() -> tuple[list[RunResult], RunResult]:
    """Two linear cases as the segments of one run: (the parts, the joined run)."""
    from ingest.segments import concat_results

    parts = []
    for i, seed in enumerate((3, 4)):
        lay, phis, priors, posts, xs, *_ = _linear_case(seed)
        res = _fake_result(lay, xs, phis, priors, posts)
        res.t = res.t + 1000.0 * i
        parts.append(res)
    joined = concat_results(parts)
    return parts, joined


def test_joined_segments_are_smoothed_separately() -> None:
    """A run joined from segments (each filtered from its own start) smooths like its parts."""
    parts, joined = _joined_case()
    sm = smooth(joined, open_loop=True)
    alone = [smooth(r, open_loop=True) for r in parts]
    np.testing.assert_allclose(sm.correction, np.concatenate([a.correction for a in alone]))
    np.testing.assert_allclose(sm.covariance, np.concatenate([a.covariance for a in alone]))


@pytest.mark.parametrize("chunk", [1, 7, 59, 1000])
def test_gains_in_chunks_equal_the_gains_at_once(chunk, monkeypatch) -> None:
    """The backward pass computes its gains a chunk of steps at a time: every chunk length,
    one step to more than the run, gives the same numbers, bit for bit, also across the
    boundary of joined segments."""
    from fusion import smoother

    _, joined = _joined_case()
    monkeypatch.setattr(smoother, "GAIN_CHUNK", 10_000)
    whole = smooth(joined, open_loop=True)
    monkeypatch.setattr(smoother, "GAIN_CHUNK", chunk)
    chunked = smooth(joined, open_loop=True)
    assert np.array_equal(chunked.correction, whole.correction)
    assert np.array_equal(chunked.covariance, whole.covariance)
    # and against the textbook recursion
    lay, phis, priors, posts, xs, x_s, p_s = _linear_case()
    sm = smooth(_fake_result(lay, xs, phis, priors, posts), open_loop=True)
    np.testing.assert_allclose(xs + sm.correction, x_s, atol=1e-9)
    np.testing.assert_allclose(sm.covariance, p_s, atol=1e-9)
