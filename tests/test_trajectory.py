"""The interpolated motion: fit quality, the compiled kernel against numpy, steady ends."""

from __future__ import annotations

import numpy as np

from fusion import earth
from ingest.trajectory import FitSettings, fit_spline, fit_trajectory


def test_kernel_equals_the_numpy_reference(synthetic_csv) -> None:
    from ingest.pipeline import IngestReport, fit_motion
    from ingest.telemetry import read_telemetry

    traj = fit_motion(read_telemetry(synthetic_csv), FitSettings(), IngestReport(0, 0, 0))
    t = np.linspace(*traj.span, 50_001)
    f_ref, w_ref = traj.at(t).sensed()
    f_fast, w_fast = traj.sensed(t)
    np.testing.assert_allclose(f_fast, f_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w_fast, w_ref, rtol=0, atol=1e-15)


def test_spline_passes_samples_within_their_noise() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 600.0)
    truth = 100.0 * np.sin(t / 40.0)
    noisy = truth + rng.normal(0, 0.05, t.size)
    s = fit_spline(t, noisy, 0.05, 3.0)
    assert np.sqrt(np.mean((s(t) - noisy) ** 2)) < 0.05  # within the noise
    assert np.sqrt(np.mean((s(t) - truth) ** 2)) < 0.05  # and closer to the truth than it


def test_steady_motion_at_the_ends_is_not_bent() -> None:
    """A record that starts and ends in steady flight (latitude linear in time): the fitted
    velocity and acceleration match the exact ones up to the record's very ends."""
    t = np.arange(0.0, 300.0)
    rate, lat0, h0 = 3.6e-5, np.radians(45.0), 10_000.0  # rad/s: ~230 m/s north
    lat = lat0 + rate * t
    lon, h = np.full_like(t, np.radians(10.0)), np.full_like(t, h0)
    euler = np.tile([0.0, np.radians(2.0), 0.0], (t.size, 1))
    traj = fit_trajectory(t, lat, lon, h, euler)
    tt = np.linspace(0.0, 299.0, 3001)
    mo = traj.at(tt)
    m, _ = earth.principal_radii(lat0 + rate * tt)
    dm, _ = earth.principal_radii_derivative(lat0 + rate * tt)
    np.testing.assert_allclose(mo.v_n[:, 0], (m + h0) * rate, atol=1e-6)
    np.testing.assert_allclose(mo.vdot_n[:, 0], dm * rate**2, atol=1e-5)


def test_navigation_kernel_equals_the_numpy_reference(synthetic_csv) -> None:
    from ingest.pipeline import IngestReport, fit_motion
    from ingest.telemetry import read_telemetry

    traj = fit_motion(read_telemetry(synthetic_csv), FitSettings(), IngestReport(0, 0, 0))
    t = np.linspace(*traj.span, 50_001)  # several kernel chunks, the last one partial
    mo, nav = traj.at(t), traj.navigation(t)
    np.testing.assert_allclose(nav[:, 0], mo.lat, rtol=0, atol=1e-15)
    np.testing.assert_allclose(nav[:, 1], mo.lon, rtol=0, atol=1e-15)
    np.testing.assert_allclose(nav[:, 2], mo.h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(nav[:, 3:6], mo.v_n, rtol=0, atol=1e-9)
    np.testing.assert_allclose(nav[:, 6:9], mo.euler, rtol=0, atol=1e-15)


def test_increments_kernel_equals_the_numpy_quadrature(synthetic_csv) -> None:
    from ingest.pipeline import IngestReport, fit_motion
    from ingest.telemetry import read_telemetry
    from ingest.trajectory import GAUSS_NODES, GAUSS_WEIGHTS

    traj = fit_motion(read_telemetry(synthetic_csv), FitSettings(), IngestReport(0, 0, 0))
    t = np.linspace(traj.span[0], traj.span[1], 40_001)  # several kernel chunks
    dt = np.diff(t)
    nodes = (t[:-1, None] + dt[:, None] * GAUSS_NODES[None, :]).ravel()
    f_b, w_b = traj.at(nodes).sensed()
    wts = (dt[:, None] * GAUSS_WEIGHTS[None, :])[..., None]
    shape = (len(dt), len(GAUSS_NODES), 3)
    dtheta, dvel = traj.increments(t)
    np.testing.assert_allclose(dtheta, np.sum(w_b.reshape(shape) * wts, 1), rtol=0, atol=1e-17)
    np.testing.assert_allclose(dvel, np.sum(f_b.reshape(shape) * wts, 1), rtol=0, atol=1e-13)
