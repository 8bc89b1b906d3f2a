"""Observability measures (method section 5), the nine-motion study, sensitivity, requirements.

Closed-form cases pin the measures themselves (mu, mu_i, rank, the null-space guard and the
classes); the batched model is checked term by term against ``fusion.error_model`` and the
filter's H; the stationary base pins the textbook facts (vertical accelerometer error
observable; horizontal offsets tied to tilt; east gyro drift tied to heading; a rotation common
to both triads unobservable); the sensitivity study pins where the method's claim "gyro drift
dominates" holds and where it does not; the requirements are checked by the SINS itself.
"""

from __future__ import annotations

import csv
import functools

import numpy as np
import pytest
from numpy.typing import NDArray

from fusion import error_budget as eb
from fusion import observability as ob
from fusion import observability_measures as om
from fusion import observability_study as ost
from fusion.profile import load_profile
from fusion.states import LAYOUT_15, LAYOUT_33
from ingest import motion_study as ms
from replay import observability_cmd as oc

PROFILE = load_profile("navigation")
DURATION_S = 600.0


@functools.cache
def stationary_study(states: int = 33) -> ms.MotionStudy:
    return ms.study_motion("stationary", DURATION_S, PROFILE, seed=0, states=states)


def _random_points(rng: np.random.Generator, n: int):
    lat = rng.uniform(-1.2, 1.2, n)
    h = rng.uniform(-100.0, 12000.0, n)
    v = rng.normal(0.0, 150.0, (n, 3))
    euler = np.c_[rng.uniform(0, 2 * np.pi, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-3, 3, n)]
    w = rng.normal(0.0, 0.1, (n, 3))
    f = rng.normal(0.0, 5.0, (n, 3)) + [0.0, 9.8, 0.0]
    return lat, h, v, euler, w, f


# --- the model, batched: the filter's own compiled F, Phi and H (tests/test_error_model.py and
# tests/test_measurements.py test them against the oracle and finite differences)


def test_end_point_outputs_of_a_linear_rate():
    # means over steps of a linear ramp are its midpoint values; the ends follow exactly
    t_end = np.arange(1.0, 6.0)
    means = (t_end - 0.5)[:, None] * np.array([[1.0, -2.0, 0.5]])
    ends = ob.end_point_outputs(means)
    np.testing.assert_allclose(ends[:-1], t_end[:-1, None] * np.array([[1.0, -2.0, 0.5]]))


# --- closed-form cases --------------------------------------------------------------------------


def _kinematic_rows(times: NDArray, extra: float | None = None) -> NDArray:
    """Rows of z = p + v t + b t^2 / 2 (position, velocity, constant acceleration), unit noise;
    with ``extra`` a fourth state entering as ``extra * c`` (0: an unobservable constant)."""
    rows = np.stack([np.ones_like(times), times, 0.5 * times**2], axis=1)
    if extra is not None:
        rows = np.c_[rows, np.full(len(times), extra)]
    return rows


def test_closed_form_fully_observable():
    # M = [[1, 0, 0], [1, 1, 1/2], [1, 2, 2]]: det M = 1, M^-1 = [[1, 0, 0], [-3/2, 2, -1/2],
    # [1, -2, 1]] (p = z0, v and b from the first and second differences)
    m = _kinematic_rows(np.array([0.0, 1.0, 2.0]))
    spec = om.spectrum(m, floor=0.0)
    assert spec.rank == 3
    assert spec.log10_mu == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(spec.mu_i, [1.0, 2.0, 2.0], rtol=1e-12)
    np.testing.assert_allclose(spec.null_projection, 0.0, atol=1e-12)
    # with many fixes every component is well observable
    spec = om.spectrum(_kinematic_rows(np.arange(50.0)))
    for i in range(3):
        d = om.classify(spec, np.eye(3)[i])
        assert d.symbol == "+" and d.null_projection < 1e-12 and np.isfinite(d.mu)


def test_closed_form_unobservable_constant():
    m = _kinematic_rows(np.array([0.0, 1.0, 2.0]), extra=0.0)
    spec = om.spectrum(m, floor=0.0)
    assert spec.rank == 3
    assert spec.log10_mu == -np.inf  # det(M^T M) = 0
    assert spec.log10_pdet == pytest.approx(0.0, abs=1e-12)  # the observable part unchanged
    np.testing.assert_allclose(spec.mu_i[:3], [1.0, 2.0, 2.0], rtol=1e-12)
    assert spec.mu_i[3] == np.inf  # the guard: the pseudo-inverse alone would give 0
    assert np.abs(np.linalg.pinv(m)[3]).max() < 1e-12
    assert spec.null_projection[3] == pytest.approx(1.0)
    d = om.classify(om.spectrum(_kinematic_rows(np.arange(50.0), extra=0.0)), np.eye(4)[3])
    assert d.symbol == "-" and d.ratio == pytest.approx(1.0)


def test_closed_form_linear_combination():
    # z = p + v t + 10 c (c's prior ten times p's): only p + 10 c is seen; in prior units the
    # observed direction is mostly c, so c is well determined and p only in the combination
    rows = np.stack([np.ones(50), np.arange(50.0), np.full(50, 10.0)], axis=1)
    spec = om.spectrum(rows)
    assert spec.rank == 2
    p, v, c = (om.classify(spec, np.eye(3)[i]) for i in range(3))
    assert p.symbol == "v" and p.null_projection == pytest.approx(10 / np.sqrt(101))
    assert p.loading == pytest.approx(1 / np.sqrt(101), rel=1e-9)
    assert c.symbol == "+" and c.ratio < 0.11
    assert v.symbol == "+"
    assert p.mu == np.inf and np.isfinite(c.mu)


# --- along a run ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_sliding_window_equals_the_window_matrix():
    """The batched sliding window (a node every step) at its last evaluation is the stacked M
    of the same steps."""
    traj = ms.motion_trajectory("stationary", DURATION_S)
    result, _ = ms.run_motion(ms.motion_streams(traj, DURATION_S, PROFILE, 0), PROFILE)
    lin = ob.linearise_run(result, PROFILE)
    window = 60.0
    series = ob.observability_series(lin, window_s=window, node_spacing_s=1.0, t=result.t)
    end = len(result.t) - 1
    whole = ob.analyse_window(lin, end=end, start=end - int(window))
    assert series.ends[-1] == end
    np.testing.assert_allclose(series.singular[-1], whole.singular, rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(np.isinf(series.mu_i[-1]), np.isinf(whole.mu_i))
    fin = np.isfinite(whole.mu_i)
    np.testing.assert_allclose(series.mu_i[-1][fin], whole.mu_i[fin], rtol=1e-6)
    assert series.rank[-1] == whole.rank


def test_fill_puts_the_measures_into_the_run():
    traj = ms.motion_trajectory("psi_rotation", DURATION_S)
    result, _ = ms.run_motion(ms.motion_streams(traj, DURATION_S, PROFILE, 0), PROFILE)
    series = ob.fill(result, PROFILE)
    s_len, n = len(result.t), result.filt.layout.size
    assert result.filt.mu.shape == (s_len,) and result.filt.mu_i.shape == (s_len, n)
    held = series.per_step(series.log10_pdet)
    np.testing.assert_array_equal(result.filt.mu[series.ends], series.log10_pdet)
    np.testing.assert_array_equal(result.filt.mu, held)
    assert np.all(np.isfinite(result.filt.mu[series.ends[0] :]))
    # misalignments are never observable alone (the common rotation); position always is
    mis = result.filt.layout.index["gyro_misalignment"]
    assert np.all(np.isinf(result.filt.mu_i[series.ends[0] :, mis]))
    pos = result.filt.layout.index["position"]
    assert np.all(np.isfinite(result.filt.mu_i[series.ends[0] :, pos]))
    props = result.properties["observability"]
    assert props["window_s"] == ob.WINDOW_S and props["rank_max"] <= n
    assert "observability_s" in result.timings  # its speed is the benchmark's business


@pytest.mark.slow
@pytest.mark.parametrize(
    ("window_s", "spacing_s"),
    [(ob.WINDOW_S, ob.NODE_SPACING_S), (200.0, 7.0)],
    ids=["default", "short-window-uneven-lattice"],
)
def test_fill_in_chunks_equals_the_whole_run(window_s: float, spacing_s: float):
    """Chunks of 153 steps (a whole number of node segments, not of the run) and of 11 windows
    give the measures of the whole run linearised at once. With 7 s nodes over 600 steps the
    first segment is short, and 30-node windows make a chunk's recursion start early."""
    traj = ms.motion_trajectory("psi_rotation", DURATION_S)
    result, _ = ms.run_motion(ms.motion_streams(traj, DURATION_S, PROFILE, 0), PROFILE)
    whole = ob.observability_series(
        ob.linearise_run(result, PROFILE), window_s, spacing_s, result.t
    )
    series = ob.fill(result, PROFILE, window_s, spacing_s, chunk_steps=153, chunk_windows=11)
    stride = round(spacing_s)
    assert len(series.ends) > 2 * (153 // stride) and len(series.ends) % 11  # chunks, a partial
    np.testing.assert_array_equal(series.ends, whole.ends)
    np.testing.assert_array_equal(series.rank, whole.rank)
    np.testing.assert_allclose(result.filt.mu, whole.per_step(whole.log10_pdet), rtol=0, atol=1e-9)
    with np.errstate(divide="ignore"):
        log_mu_i = whole.per_step(np.log10(whole.mu_i))
    assert np.any(np.isinf(log_mu_i))
    np.testing.assert_allclose(result.filt.mu_i, log_mu_i, rtol=0, atol=1e-9)  # inf where inf


@pytest.mark.parametrize("block", [7, 40])
def test_fill_in_node_blocks_equals_all_nodes_at_once(monkeypatch, block: int):
    """Blocks of a few lattice nodes, each with the nodes its windows reach back to, give the
    measures of all nodes at once bit for bit (a 24 h flight has 4320 nodes, taken 1024 at a
    time): 85 nodes of 7 s, 29 of them before each window's end."""
    traj = ms.motion_trajectory("psi_rotation", DURATION_S)
    result, _ = ms.run_motion(ms.motion_streams(traj, DURATION_S, PROFILE, 0), PROFILE)
    whole = ob.fill(result, PROFILE, 200.0, 7.0)
    mu, mu_i = result.filt.mu.copy(), result.filt.mu_i.copy()
    monkeypatch.setattr(ob, "NODE_BLOCK", block)
    blocks = ob.fill(result, PROFILE, 200.0, 7.0)
    assert len(blocks.ends) > 2 * block or block == 40
    for name in ("rank", "singular", "log10_mu", "log10_pdet", "mu_i", "null_projection"):
        np.testing.assert_array_equal(getattr(blocks, name), getattr(whole, name), err_msg=name)
    np.testing.assert_array_equal(result.filt.mu, mu)
    np.testing.assert_array_equal(result.filt.mu_i, mu_i)


def test_fill_on_threads_equals_one_thread(monkeypatch):
    """The chunks computed two at a time (:data:`fusion.observability.THREADS`) give the
    measures of one chunk after the other, bit for bit: 85 nodes, chunks of 40 steps and of
    5 windows, so both loops have many chunks."""
    traj = ms.motion_trajectory("psi_rotation", DURATION_S)
    result, _ = ms.run_motion(ms.motion_streams(traj, DURATION_S, PROFILE, 0), PROFILE)
    assert ob.THREADS == 2
    threads = ob.fill(result, PROFILE, 200.0, 7.0, chunk_steps=40, chunk_windows=5)
    mu, mu_i = result.filt.mu.copy(), result.filt.mu_i.copy()
    monkeypatch.setattr(ob, "THREADS", 1)
    one = ob.fill(result, PROFILE, 200.0, 7.0, chunk_steps=40, chunk_windows=5)
    assert len(one.ends) > 10 * 5
    for name in ("rank", "singular", "log10_mu", "log10_pdet", "mu_i", "null_projection"):
        np.testing.assert_array_equal(getattr(threads, name), getattr(one, name), err_msg=name)
    np.testing.assert_array_equal(result.filt.mu, mu)
    np.testing.assert_array_equal(result.filt.mu_i, mu_i)


# --- the stationary base --------------------------------------------------------------------------


def _cell(study: ms.MotionStudy, name: str) -> ms.Cell:
    return study.cells[study.names.index(name)]


@pytest.mark.slow
def test_stationary_vertical_accelerometer_error_is_observable():
    study = stationary_study()
    c = _cell(study, "sensor/accel/y")
    assert c.algebraic.symbol == "+" and c.estimability.symbol == "+"
    # the instrument-level offset alone is tied to the scale factor (da_y = Da_y - g dk_y)
    bias = _cell(study, "accel_bias/y").algebraic
    assert bias.symbol == "v" and bias.partners[0].name == "accel_scale/y"
    # without scale factors (15 states) the offset itself is well observable
    small = stationary_study(15)
    c15 = _cell(small, "accel_bias/y")
    assert c15.algebraic.symbol == "+" and c15.estimability.symbol == "+"


def test_stationary_horizontal_offsets_are_bound_up_with_tilt():
    """At rest g times the tilt and the horizontal accelerometer error enter the velocity as one
    sum; in prior units the sum is mostly tilt (g sigma_tilt / sigma_offset ~ 17), so the
    algebra leaves the offsets in the null space (textbook: unobservable) and the filter's
    reduced direction, shared with the tilt, names the tilt."""
    study = stationary_study()
    for name in ("sensor/accel/x", "sensor/accel/z", "accel_bias/x", "accel_bias/z"):
        c = _cell(study, name)
        assert c.algebraic.symbol == "-" and c.estimability.symbol == "v", name
        assert c.estimability.partners[0].name in ("attitude/pitch", "attitude/roll"), name
    nav = dict(zip(ost.NAVIGATION_FRAME_ERRORS, study.navigation_frame, strict=True))
    for q in ("da_N", "da_E"):
        assert nav[q].algebraic.symbol in "v-" and nav[q].estimability.symbol == "v", q
        tilts = {p.name for p in nav[q].estimability.partners}
        assert tilts & {"attitude/pitch", "attitude/roll"}, q


def test_stationary_east_gyro_drift_is_bound_up_with_heading():
    study = stationary_study()
    cells = dict(zip(ost.NAVIGATION_FRAME_ERRORS, study.navigation_frame, strict=True))
    east = cells["eps_E"]
    assert east.algebraic.symbol == "v" and east.estimability.symbol == "v"
    assert east.algebraic.partners[0].name == "attitude/heading"
    # the north drift is observable (gyrocompassing), the vertical accelerometer too
    assert cells["eps_N"].algebraic.symbol == "+"
    assert cells["da_H"].algebraic.symbol == "+" and cells["da_H"].estimability.symbol == "+"
    # the vertical drift is algebraically observable but weak, and not estimable in 600 s
    up = cells["eps_H"]
    assert up.algebraic.symbol == "*" and up.estimability.symbol == "-"


def test_common_rotation_is_unobservable_and_reported():
    study = stationary_study()
    assert np.all(study.common_rotation["nominal"] < ms.COMMON_ROTATION_RTOL)
    basis = ost.common_rotation_basis(np.radians([30.0, 1.2, -0.8]), LAYOUT_33)
    assert np.linalg.matrix_rank(basis) == 3
    # no misalignment is observable by itself
    for name in study.names:
        if "misalignment" in name:
            assert _cell(study, name).algebraic.null_share > om.NULL_TOL, name
    assert not np.any(ost.common_rotation_basis(np.zeros(3), LAYOUT_15))


def test_study_command_writes_the_table(tmp_path, monkeypatch):
    subset = {k: ms.MOTIONS[k] for k in ("stationary", "turn")}
    monkeypatch.setattr(ms, "MOTIONS", subset)
    out = tmp_path / "obs.csv"

    class Args:
        output, rrd, duration, states, imu, seed, force, quiet = (
            str(out),
            None,
            200.0,
            33,
            "navigation",
            0,
            False,
            True,
        )

    assert oc.cmd_observability(Args) == 0
    rows = list(csv.reader(open(out)))
    assert rows[0] == ["quantity", "stationary", "turn"]
    assert len(rows) == 31 and rows[1][0] == "sensor/gyro/x" and rows[7][0] == "gyro_bias/x"
    assert all(cell in "+*v-" and len(cell) == 1 for row in rows[1:] for cell in row[1:])
    assert out.with_suffix(".rrd").stat().st_size > 0
    details = list(csv.DictReader(open(tmp_path / "obs-details.csv")))
    assert len(details) == 2 * (30 + 6)
    by = {(r["quantity"], r["motion"]): r for r in details}
    for motion_name in ("stationary", "turn"):
        assert (
            by[("sensor/gyro/x", motion_name)]["algebraic"] == rows[1][1 + (motion_name == "turn")]
        )
    for r in details:  # every v names its partners, in both notions
        for notion in ("algebraic", "estimability"):
            assert (r[notion] == "v") <= bool(r[f"{notion}_partners"]), (r["quantity"], notion)


# --- sensitivity and requirements -----------------------------------------------------------------

SENS_S = 2000.0


@functools.cache
def _stationary_response(aligned: bool) -> eb.Response:
    traj = ms.motion_trajectory("stationary", SENS_S, heading_deg=0.0)
    align = ms.SENSITIVITY_ALIGNMENT_S if aligned else 0.0
    return eb.free_inertial_response(traj, 0.0, SENS_S, PROFILE, "stat0", align_s=align)


@pytest.mark.slow
def test_sensitivity_shares_add_up():
    resp = _stationary_response(False)
    assert resp.shares.sum() == pytest.approx(100.0)
    assert len(resp.names) == 24


@pytest.mark.slow
def test_gyro_drift_dominates_only_on_an_aligned_stationary_unit():
    """The method's claim, as it comes out with the navigation profile over 2000 s: after a
    stationary alignment the north gyro drift dominates (the east drift is balanced by the
    heading error the alignment leaves, the horizontal accelerometer errors by its tilt); from
    an exact start the accelerometer misalignments (20 arcsec ~ 95 ug of g) dominate."""
    aligned, exact = _stationary_response(True), _stationary_response(False)
    assert eb.dominant_kind(aligned) == "gyro_bias"
    assert eb.kind_totals(aligned.names, aligned.shares)["gyro_bias"] > 80.0
    north = aligned.shares[aligned.names.index("gyro_bias/x")]  # heading 0: body x is north
    east = aligned.shares[aligned.names.index("gyro_bias/z")]
    assert north > 80.0 and east < 1.0
    assert eb.dominant_kind(exact) == "accel_misalignment"


def test_requirements_allocation_and_forward_check():
    peaks = {k: 2.0 for k in eb.ERROR_KINDS}
    sig = eb.allocate(peaks, 1000.0)
    kappa = eb.containment_factor()
    for k in eb.ERROR_KINDS:
        assert sig[k] * peaks[k] * kappa * np.sqrt(len(peaks)) == pytest.approx(1000.0)
    # on a short stationary run: derive, then the SINS with draws of those errors agrees with
    # the linear model and stays within the bound
    duration, bound = 600.0, 200.0
    traj = ms.motion_trajectory("stationary", duration)
    resp = eb.free_inertial_response(traj, 0.0, duration, PROFILE, "stationary")
    sig = eb.allocate(eb.kind_peaks(resp.names, resp.per_unit), bound)
    check = eb.verify(traj, duration, sig, runs=3, seed=0, name="stationary")
    np.testing.assert_allclose(check.max_error, check.linear, rtol=0.02)
    assert np.all(check.max_error <= bound)
