"""The compiled error model (F, G, Phi, Qd) against finite differences of the navigation
equations and against the numpy oracle of ``tests/reference_filter.py``."""

import numpy as np
import pytest

from fusion import earth
from fusion.error_model import (
    Linearisation,
    discretise,
    keep_index,
    sensor_error_jacobian,
    system_matrices,
    system_matrix,
    transition_matrices,
)
from fusion.rotation import body_rate_to_euler_rate, euler2mat
from fusion.states import LAYOUT_15, LAYOUT_33, LAYOUT_ALL, Layout
from tests.reference_filter import (
    discretise_reference,
    sensor_error_jacobian_reference,
    system_matrix_reference,
)

L = LAYOUT_33


def nav_rates(x: np.ndarray, w_ib: np.ndarray, f_b: np.ndarray) -> np.ndarray:
    """The nonlinear navigation equations the SINS integrates, in state order (9,)."""
    lon, lat, h = x[0:3]
    v, euler = x[3:6], x[6:9]
    w_ie, w_en = earth.earth_rate_n(lat), earth.transport_rate_n(lat, h, v)
    c_nb = euler2mat(euler)
    pos_rate = earth.position_rate(lat, h, v)  # (lambda', phi', h')
    v_dot = c_nb @ f_b - np.cross(2 * w_ie + w_en, v) + earth.gravity_n(lat, h)
    a_dot = body_rate_to_euler_rate(euler) @ (w_ib - c_nb.T @ (w_ie + w_en))
    return np.r_[pos_rate, v_dot, a_dot]


CASES = {
    "cruise_turn": (np.radians(55.0), 10500.0, [180.0, 3.0, 150.0], np.radians([70, 4, 25])),
    "climb": (np.radians(-33.0), 3000.0, [-60.0, 12.0, 110.0], np.radians([300, 12, -8])),
    "high_lat": (np.radians(84.0), 9000.0, [200.0, -5.0, -90.0], np.radians([200, -3, 15])),
}


@pytest.mark.parametrize("case", CASES)
def test_f_matches_finite_differences(case: str) -> None:
    lat, h, v, euler = CASES[case]
    v = np.asarray(v, float)
    w_ib = np.radians([0.5, -2.0, 0.7])
    f_b = np.array([1.2, 9.9, -0.4])
    lin = Linearisation(lat, h, v, euler, w_ib, f_b)
    f_mat, g_mat = system_matrix(lin)
    x0 = np.r_[np.radians(39.0), lat, h, v, euler]
    steps = np.r_[1e-7, 1e-7, 1e-1, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6]
    fd = np.empty((9, 9))
    for i in range(9):
        d = np.zeros(9)
        d[i] = steps[i]
        fd[:, i] = (nav_rates(x0 + d, w_ib, f_b) - nav_rates(x0 - d, w_ib, f_b)) / (2 * steps[i])
    nav = L.navigation
    # per entry, so that small terms (dg/dh ~ 3e-6 beside entries ~ 10) are checked too
    np.testing.assert_allclose(f_mat[nav, nav], fd, rtol=1e-5, atol=1e-12)
    # instrument columns: the sensor outputs the SINS uses are true + error(p)
    jw, ja = sensor_error_jacobian(w_ib), sensor_error_jacobian(f_b)
    blocks = {
        "gyro": ("gyro_bias", "gyro_scale", "gyro_misalignment"),
        "accel": ("accel_bias", "accel_scale", "accel_misalignment"),
    }
    for sensor, names in blocks.items():
        cols = np.r_[tuple(np.arange(L.index[b].start, L.index[b].stop) for b in names)]
        fd_i = np.empty((9, 12))
        for i in range(12):
            dp = np.zeros(12)
            dp[i] = 1e-6
            jac = jw if sensor == "gyro" else ja
            wp, fp = (w_ib + jac @ dp, f_b) if sensor == "gyro" else (w_ib, f_b + jac @ dp)
            wm, fm = (w_ib - jac @ dp, f_b) if sensor == "gyro" else (w_ib, f_b - jac @ dp)
            fd_i[:, i] = (nav_rates(x0, wp, fp) - nav_rates(x0, wm, fm)) / 2e-6
        np.testing.assert_allclose(f_mat[nav][:, cols], fd_i, rtol=1e-6, atol=1e-9)
    # white noise enters like the zero offsets
    np.testing.assert_allclose(g_mat[nav, 0:3], f_mat[nav, L.index["gyro_bias"]])
    np.testing.assert_allclose(g_mat[nav, 3:6], f_mat[nav, L.index["accel_bias"]])
    # instrument errors are constants (eq. 19)
    assert not f_mat[L.instrument].any()


def test_sensor_errors_follow_eqs_10_to_15() -> None:
    u = np.array([0.3, -1.1, 2.0])
    p = np.arange(1, 13) * 1e-3
    bias, dk, m = p[0:3], p[3:6], p[6:12]
    xy, xz, yx, yz, zx, zy = m
    expected = np.array(
        [
            bias[0] - u[0] * dk[0] - u[2] * xy + u[1] * xz,
            bias[1] - u[1] * dk[1] + u[2] * yx - u[0] * yz,
            bias[2] - u[2] * dk[2] - u[1] * zx + u[0] * zy,
        ]
    )
    np.testing.assert_allclose(sensor_error_jacobian(u) @ p, expected)


def test_15_state_model_is_the_33_state_model_restricted() -> None:
    lat, h, v, euler = CASES["cruise_turn"]
    lin = Linearisation(
        lat, h, np.asarray(v, float), euler, np.radians([0.5, -2, 0.7]), np.array([1.2, 9.9, -0.4])
    )
    f33, _ = system_matrix(lin, LAYOUT_33)
    f15, _ = system_matrix(lin, LAYOUT_15)
    keep = np.r_[0:9, L.index["gyro_bias"], L.index["accel_bias"]]
    np.testing.assert_array_equal(f15, f33[np.ix_(keep, keep)])


def _random_points(count: int, seed: int) -> list[Linearisation]:
    rng = np.random.default_rng(seed)
    return [
        Linearisation(
            rng.uniform(-1.5, 1.5),
            rng.uniform(-100, 12000),
            rng.normal(0, 150, 3),
            np.r_[rng.uniform(0, 6.28), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)],
            rng.normal(0, 0.1, 3),
            rng.normal(0, 3, 3) + [0, 9.8, 0],
        )
        for _ in range(count)
    ]


BARO_33 = Layout(LAYOUT_33.blocks + ("baro_bias",))


def test_compiled_f_equals_the_numpy_oracle() -> None:
    for lin in _random_points(50, 3):
        for layout in (LAYOUT_33, LAYOUT_15, BARO_33, LAYOUT_ALL):
            f_ref, g_ref = system_matrix_reference(lin, layout)
            f, g = system_matrix(lin, layout)
            np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.abs(f_ref).max())
            np.testing.assert_array_equal(g, g_ref)


def test_compiled_sensor_error_jacobian_equals_the_oracle() -> None:
    rng = np.random.default_rng(5)
    for u in rng.normal(0, 3, (20, 3)):
        np.testing.assert_array_equal(sensor_error_jacobian(u), sensor_error_jacobian_reference(u))


@pytest.mark.parametrize("layout", [LAYOUT_33, LAYOUT_15, BARO_33], ids=["33", "15", "33+baro"])
def test_batched_f_and_phi_are_the_compiled_single_step(layout: Layout) -> None:
    """system_matrices / transition_matrices (for observability) are the filter's own F and
    Phi at every point: equal to the per-step compiled F and to the oracle's Phi."""
    pts = _random_points(12, 7)
    stack = [np.array([getattr(p, k) for p in pts]) for k in ("lat", "h", "v_n", "euler")]
    w = np.array([p.w_ib_b for p in pts])
    f_b = np.array([p.f_b for p in pts])
    f = system_matrices(*stack, w, f_b, layout)
    dt = np.linspace(0.5, 2.0, len(pts))
    phi = transition_matrices(f, dt, layout)
    for k, lin in enumerate(pts):
        np.testing.assert_array_equal(f[k], system_matrix(lin, layout)[0])
        f_ref, g_ref = system_matrix_reference(lin, layout)
        phi_ref, _ = discretise_reference(f_ref, g_ref, np.eye(6), dt[k])
        np.testing.assert_allclose(phi[k], phi_ref, rtol=1e-12, atol=1e-13)


def test_discretise_equals_the_oracle() -> None:
    qc = np.diag([1e-12] * 3 + [1e-8] * 3)
    for lin in _random_points(10, 11):
        f, g = system_matrix_reference(lin, LAYOUT_33)
        phi, q = discretise(f, g, qc, 1.0)
        phi_ref, q_ref = discretise_reference(f, g, qc, 1.0)
        np.testing.assert_allclose(phi, phi_ref, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(q, q_ref, rtol=1e-12, atol=1e-12 * np.abs(q_ref).max())
        # and for an F with no zero rows (discretise is not only the filter's model)
        dense = np.random.default_rng(1).normal(0, 0.1, (5, 5))
        np.testing.assert_allclose(
            discretise(dense, np.eye(5), np.eye(5), 0.5)[0],
            discretise_reference(dense, np.eye(5), np.eye(5), 0.5)[0],
            rtol=1e-14,
            atol=1e-15,
        )


def test_keep_index_selects_the_layout_blocks_by_name() -> None:
    keep = keep_index(LAYOUT_15.blocks)
    assert [LAYOUT_ALL.names[i] for i in keep] == LAYOUT_15.names
