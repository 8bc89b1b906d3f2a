"""The aiding sources' measurement models: closed forms, the noise, and every Jacobian (the
lever-arm terms included) against central finite differences of the model's own residual
(navlie's ``jacobian_fd`` discipline), and the batched H against the numpy oracle."""

from __future__ import annotations

import numpy as np
import pytest

from fusion import earth
from fusion.measurements import (
    MEASUREMENTS,
    SOURCES,
    baro,
    gnss_position,
    gnss_velocity,
    measurement_matrices,
    stack,
)
from fusion.measurements.point import BARO, point
from fusion.rotation import euler2mat
from fusion.states import LAYOUT_15, LAYOUT_33, Layout
from fusion.strapdown import NavState
from tests.reference_filter import measurement_reference

#: stack() is compiled here too (see fusion.measurements.compiling)
pytestmark = pytest.mark.filterwarnings(
    "ignore:First-class function type:numba.core.errors.NumbaExperimentalFeatureWarning"
)
BARO_33 = Layout(LAYOUT_33.blocks + ("baro_bias",))
LEVER = np.array([12.0, 2.0, 0.5])
#: central-difference steps per navigation state: rad, rad, m, m/s (3), rad (3). An attitude
#: step moves the antenna's latitude by ~1e-13 of a radian per 1e-7 rad, near the resolution of
#: a latitude in radians (2e-16): attitude steps are 1e-4 rad (truncation error ~1e-9 relative)
STEPS = np.r_[1e-8, 1e-8, 1e-3, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4]
#: (lat, h, v_n, euler, w_ib_b): a turning climb and a straight cruise at high latitude
POINTS = {
    "turn": (
        np.radians(55.0),
        3000.0,
        [120.0, 8.0, 150.0],
        np.radians([70, 4, 25]),
        [0.01, 0.05, -0.02],
    ),
    "cruise": (
        np.radians(80.0),
        10500.0,
        [200.0, 0.0, -90.0],
        np.radians([200, 2, -1]),
        [0.0, 1e-4, 0.0],
    ),
}


def jacobian_fd(fun, x0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Central differences of ``fun`` (n,) -> (m,) at ``x0``, one step per component."""
    cols = []
    for i, d in enumerate(steps):
        e = np.zeros_like(x0)
        e[i] = d
        cols.append((fun(x0 + e) - fun(x0 - e)) / (2.0 * d))
    return np.stack(cols, -1)


def _nav(name: str) -> np.ndarray:
    lat, h, v, euler, _ = POINTS[name]
    return np.r_[np.radians(37.0), lat, h, v, euler]  # lon, lat, h, v_n, euler: state order


def _pt(x: np.ndarray, w_ib, lever, layout: Layout, baro_hat: float = 0.0):
    pt = point(x[1], x[0], x[2], x[3:6], x[6:9], w_ib, lever, layout)
    pt.acc[BARO] = baro_hat
    return pt


def _residual_fn(model, data, w_ib, lever, layout: Layout):
    """z(nav state) of ``model`` for a fixed reading ``data`` (the INS is the only variable)."""

    def fun(x):
        z = np.empty(model.ROWS)
        model.residual(_pt(x, w_ib, lever, layout), data, z)
        return z

    return fun


def _reading_at(model, x, w_ib, lever, layout) -> np.ndarray:
    """The reading that makes the residual zero at x (the linearisation point itself)."""
    pred = model.predict(_pt(x, w_ib, lever, layout))
    sig = np.ones(3) if model.ROWS == 3 else np.ones(1)
    return np.r_[pred, sig]


def _h(model, x, w_ib, lever, layout: Layout) -> np.ndarray:
    h = np.zeros((model.ROWS, layout.size))
    model.jacobian(_pt(x, w_ib, lever, layout), h)
    return h


@pytest.mark.parametrize("name", POINTS)
@pytest.mark.parametrize("lever", [np.zeros(3), LEVER], ids=["no lever", "lever"])
def test_gnss_position_jacobian_matches_finite_differences(name, lever):
    x0, w = _nav(name), np.asarray(POINTS[name][4])
    data = _reading_at(gnss_position, x0, w, lever, LAYOUT_33)
    fd = jacobian_fd(_residual_fn(gnss_position, data, w, lever, LAYOUT_33), x0, STEPS)
    h = _h(gnss_position, x0, w, lever, LAYOUT_33)[:, LAYOUT_33.navigation]
    # the model's only omission: the metres per radian change with position over the lever arm
    # (e.g. d z_east / d phi = d_E tan(phi)), relative |l| (1 + |tan phi|) / R of a column
    rel = np.linalg.norm(lever) * (1.0 + abs(np.tan(x0[1]))) / earth.A
    atol = 1.5 * rel * np.abs(fd).max(0) + 1e-9
    assert np.all(np.abs(h - fd) <= atol + 1e-7 * np.abs(fd))
    assert not _h(gnss_position, x0, w, lever, LAYOUT_33)[:, LAYOUT_33.instrument].any()


@pytest.mark.parametrize("name", POINTS)
def test_gnss_velocity_jacobian_matches_finite_differences(name):
    x0, w = _nav(name), np.asarray(POINTS[name][4])
    # without a lever arm: exactly I on the velocity errors
    data = _reading_at(gnss_velocity, x0, w, np.zeros(3), LAYOUT_33)
    fd = jacobian_fd(_residual_fn(gnss_velocity, data, w, np.zeros(3), LAYOUT_33), x0, STEPS)
    h = _h(gnss_velocity, x0, w, np.zeros(3), LAYOUT_33)[:, LAYOUT_33.navigation]
    np.testing.assert_allclose(h, fd, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("name", POINTS)
def test_gnss_velocity_lever_arm_jacobian_within_its_stated_omission(name):
    """With a lever arm, H holds w_nb at the INS solution; what it leaves out is the change of
    w_nb = w_ib - C_nb^T (W_ie + w_en) with the state, of size |W_ie + w_en| |l| per rad (and
    |l| / R per m/s): the finite differences may differ from H by that and no more."""
    x0, w = _nav(name), np.asarray(POINTS[name][4])
    data = _reading_at(gnss_velocity, x0, w, LEVER, LAYOUT_33)
    fd = jacobian_fd(_residual_fn(gnss_velocity, data, w, LEVER, LAYOUT_33), x0, STEPS)
    h = _h(gnss_velocity, x0, w, LEVER, LAYOUT_33)[:, LAYOUT_33.navigation]
    lat, hgt, v = x0[1], x0[2], x0[3:6]
    w_in = np.linalg.norm(earth.earth_rate_n(lat) + earth.transport_rate_n(lat, hgt, v))
    att, vel = LAYOUT_33.index["attitude"], LAYOUT_33.index["velocity"]
    bound = 1.05 * w_in * np.linalg.norm(LEVER)
    assert np.abs(h[:, att] - fd[:, att]).max() <= bound
    per_mps = np.linalg.norm(LEVER) * (1.0 + abs(np.tan(lat))) / earth.A  # d w_en / d v x l
    np.testing.assert_allclose(h[:, vel], fd[:, vel], rtol=0, atol=1.5 * per_mps)
    if name == "turn":  # where the lever arm matters, the kept term dominates
        np.testing.assert_allclose(h[:, att], fd[:, att], rtol=0.02, atol=bound)
        assert np.abs(h[:, att]).max() > 20 * bound


def test_baro_jacobian_matches_finite_differences():
    x0 = _nav("cruise")
    w = np.asarray(POINTS["cruise"][4])
    data = np.array([x0[2] + 35.0, 2.0])  # a reading 35 m above the INS height

    def fun(xb):  # the navigation states, then the residual baro offset (true - estimate)
        z = np.empty(1)
        baro.residual(_pt(xb[:9], w, LEVER, BARO_33, baro_hat=30.0 - xb[9]), data, z)
        return z

    fd = jacobian_fd(fun, np.r_[x0, 0.0], np.r_[STEPS, 1e-3])
    h = _h(baro, x0, w, LEVER, BARO_33)
    cols = np.r_[np.arange(9), BARO_33.pos("baro_bias", "h")]
    np.testing.assert_allclose(h[:, cols], fd, atol=1e-9)
    assert np.count_nonzero(h) == 2


def test_predictions_in_closed_form():
    """Level, heading north (C_nb = I): the antenna 12 m ahead, 2 m up, 0.5 m right sits
    12 m north, 2 m higher and 0.5 m east; a yaw rate r (body Y up) moves it at
    r (0.5, 0, -12): 0.5 r north (the 0.5 m to the right swings forward), 12 r west."""
    lat, hgt, r = np.radians(45.0), 500.0, 0.02
    m, n = earth.principal_radii(lat)
    w_ie = earth.earth_rate_n(lat)
    assert np.allclose(euler2mat(np.zeros(3)), np.eye(3))
    w_ib = w_ie + np.array([0.0, r, 0.0])  # at rest on the ground, turning: w_nb = (0, r, 0)
    pt = point(lat, 0.1, hgt, np.zeros(3), np.zeros(3), w_ib, LEVER, LAYOUT_33)
    pos = gnss_position.predict(pt)
    np.testing.assert_allclose(
        pos, [lat + 12.0 / (m + hgt), 0.1 + 0.5 / ((n + hgt) * np.cos(lat)), hgt + 2.0], rtol=1e-15
    )
    np.testing.assert_allclose(gnss_velocity.predict(pt), [0.5 * r, 0.0, -12.0 * r], atol=1e-12)
    pt.acc[BARO] = 4.0
    np.testing.assert_allclose(baro.predict(pt), [hgt + 4.0])


def test_noise_is_the_readings_sigma_squared_times_the_tuning():
    data = np.array([0.0, 0.0, 0.0, 3.0, 5.0, 4.0])
    for model in (gnss_position, gnss_velocity):
        r = np.zeros((3, 3))
        model.noise(data, 10.0, r)
        np.testing.assert_array_equal(r, np.diag([90.0, 250.0, 160.0]))
    r = np.zeros((1, 1))
    baro.noise(np.array([100.0, 2.0]), 0.5, r)
    assert r[0, 0] == 2.0


def test_stack_groups_the_fix_and_leaves_unused_sources_out():
    x0, w = _nav("turn"), np.asarray(POINTS["turn"][4])
    pt = _pt(x0, w, LEVER, BARO_33)
    data = np.zeros((len(SOURCES), 6))
    data[:, 3:6] = 1.0
    used = np.ones(len(SOURCES), dtype=bool)
    z, h, r = np.empty(6), np.zeros((6, BARO_33.size)), np.zeros((6, 6))
    row0, n_rows = np.empty(len(SOURCES), np.int64), np.empty(len(SOURCES), np.int64)
    stack(0, pt, used, data, 1.0, z, h, r, row0, n_rows)
    np.testing.assert_array_equal(h[0:3], _h(gnss_position, x0, w, LEVER, BARO_33))
    np.testing.assert_array_equal(h[3:6], _h(gnss_velocity, x0, w, LEVER, BARO_33))
    assert row0.tolist() == [0, 3, -1] and n_rows.tolist() == [3, 3, 0]
    used[0] = False  # a fix with velocity only: velocity's rows come first
    h[:] = 0.0
    stack(0, pt, used, data, 1.0, z, h, r, row0, n_rows)
    np.testing.assert_array_equal(h[0:3], _h(gnss_velocity, x0, w, LEVER, BARO_33))
    assert row0.tolist() == [-1, 0, -1]
    assert MEASUREMENTS == [
        "position/north",
        "position/up",
        "position/east",
        "velocity/north",
        "velocity/up",
        "velocity/east",
    ]


@pytest.mark.parametrize("layout", [LAYOUT_33, LAYOUT_15], ids=["33", "15"])
@pytest.mark.parametrize("lever", [np.zeros(3), np.array([1.5, 2.0, -0.7])], ids=["0", "lever"])
def test_batched_h_equals_the_numpy_oracle(layout, lever):
    rng = np.random.default_rng(2)
    s_len = 6
    lat = rng.uniform(-1.4, 1.4, s_len)
    h = rng.uniform(0, 12000, s_len)
    v = rng.normal(0, 150, (s_len, 3))
    euler = np.c_[
        rng.uniform(0, 6.28, s_len), rng.uniform(-1.2, 1.2, s_len), rng.uniform(-3, 3, s_len)
    ]
    w = rng.normal(0, 0.1, (s_len, 3))
    batched = measurement_matrices(lat, h, v, euler, w, lever, layout)
    for k in range(s_len):
        ins = NavState.from_euler(lat[k], 0.3, h[k], v[k], euler[k])
        ref = measurement_reference(ins, w[k], lever, layout)[2]
        np.testing.assert_allclose(batched[k], ref, rtol=1e-12, atol=1e-12)


def test_compiling_shares_its_warning_filter_between_threads():
    # observability's chunks enter it on two threads at once: the filter holds while any is
    # inside, and the filters are the caller's again once the last leaves
    import threading
    import warnings

    from fusion.measurements import compiling

    inside, leave = threading.Event(), threading.Event()

    def other() -> None:
        with compiling():
            inside.set()
            leave.wait(10)

    with warnings.catch_warnings():
        warnings.resetwarnings()  # none of pytest's filters (it holds the same one already)
        before = warnings.filters[:]
        thread = threading.Thread(target=other)
        with compiling():
            thread.start()
            assert inside.wait(10)
            held = warnings.filters[:]
        # the first in has left, the other thread is still inside: the filter stays
        assert warnings.filters == held
        assert len(held) == 1 and held[0][1].pattern.startswith("First-class function type")
        leave.set()
        thread.join()
        assert warnings.filters == before == []
