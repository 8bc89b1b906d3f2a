"""Closure: an ideal IMU built from the interpolated motion drives the SINS along the truth."""

from __future__ import annotations

import numpy as np
import pytest

from fusion import earth
from fusion.profile import load_profile
from fusion.rotation import euler2mat
from fusion.strapdown import (
    NEAR_RAD,
    NavState,
    Strapdown,
    _integrate,
    _sin_cos_near,
)
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
from tests.conftest import synthetic_flight

ARCSEC = np.radians(1.0 / 3600.0)


def free_inertial(streams, k0: int = 0, k1: int | None = None):
    tr, imu = streams.truth, streams.imu
    k1 = len(imu.t) if k1 is None else k1
    sins = Strapdown(
        NavState(tr.lat[k0], tr.lon[k0], tr.h[k0], tr.v_n[k0], euler2mat(tr.euler[k0]))
    )
    trace = sins.run(imu.dtheta[k0:k1], imu.dvel[k0:k1], imu.dt[k0:k1])
    sl = slice(k0 + 1, k1 + 1)
    m, n = earth.principal_radii(tr.lat[sl])
    d_n = (trace.pos[:, 0] - tr.lat[sl]) * (m + tr.h[sl])
    d_e = (
        np.angle(np.exp(1j * (trace.pos[:, 1] - tr.lon[sl]))) * (n + tr.h[sl]) * np.cos(tr.lat[sl])
    )
    d_h = trace.pos[:, 2] - tr.h[sl]
    d_att = trace.euler - tr.euler[sl]
    d_att[:, 0] = np.angle(np.exp(1j * d_att[:, 0]))
    return np.hypot(d_n, d_e), np.abs(d_h), np.abs(d_att).max(axis=1)


def ideal_streams(csv):
    return build_streams(read_telemetry(csv), load_profile("ideal"), seed=0)[0]


def test_closure_synthetic_flight(synthetic_csv) -> None:
    hor, vert, att = free_inertial(ideal_streams(synthetic_csv))
    assert hor.max() < 0.05 and vert.max() < 0.5 and att.max() < 0.01 * ARCSEC


@pytest.mark.slow
@pytest.mark.parametrize(
    "where",
    [
        {"lat0_deg": 10.0, "lon0_deg": 179.3, "heading0_deg": 80.0},  # across the antimeridian
        {"lat0_deg": 88.9, "lon0_deg": -20.0, "heading0_deg": 60.0},  # up to 89 deg latitude
    ],
    ids=["antimeridian", "high_latitude"],
)
def test_closure_across_the_antimeridian_and_near_the_pole(where, tmp_path) -> None:
    csv = tmp_path / "flight.csv"
    synthetic_flight(duration=1500.0, stationary=300.0, **where).to_csv(
        csv, index=False, float_format="%.10f"
    )
    tel = read_telemetry(csv)
    if where["lon0_deg"] > 170:
        assert tel.lon.max() > np.radians(179) and tel.lon.min() < np.radians(-179)
    else:
        assert np.degrees(tel.lat.max()) > 88.95
    hor, vert, att = free_inertial(ideal_streams(csv))
    assert hor.max() < 0.1 and vert.max() < 1.0 and att.max() < 0.05 * ARCSEC


@pytest.mark.slow
def test_closure_one_hour_of_the_bundled_flight(bundled_segment) -> None:
    """The issue's bar: within 1 m horizontally, 5 m vertically, 1 arcsec after one hour."""
    hor, vert, att = free_inertial(ideal_streams(bundled_segment(0, 3600)))
    assert hor[-1] < 1.0 and vert[-1] < 5.0 and att.max() < ARCSEC


def test_blocks_equal_one_run(synthetic_csv) -> None:
    s = ideal_streams(synthetic_csv)
    tr, imu = s.truth, s.imu
    k0, k1 = 60_000, 62_000
    start = NavState(tr.lat[k0], tr.lon[k0], tr.h[k0], tr.v_n[k0], euler2mat(tr.euler[k0]))
    whole = Strapdown(start).run(imu.dtheta[k0:k1], imu.dvel[k0:k1], imu.dt[k0:k1])
    parts = Strapdown(start)
    for a in range(k0, k1, 100):
        last = parts.run(imu.dtheta[a : a + 100], imu.dvel[a : a + 100], imu.dt[a : a + 100])
    np.testing.assert_array_equal(last.pos[-1], whole.pos[-1])
    np.testing.assert_array_equal(last.c_nb[-1], whole.c_nb[-1])


def test_compiled_kernel_matches_the_python_reference(synthetic_csv) -> None:
    s = ideal_streams(synthetic_csv)
    tr, imu = s.truth, s.imu
    k0, k1 = 70_000, 70_300
    outs = []
    for kernel in (_integrate, _integrate.py_func):
        pos = np.array([tr.lat[k0], tr.lon[k0], tr.h[k0]])
        vel, c = tr.v_n[k0].copy(), euler2mat(tr.euler[k0])
        prev = np.stack([imu.dtheta[k0], imu.dvel[k0], vel, pos])
        out = (np.empty((k1 - k0, 3)), np.empty((k1 - k0, 3)), np.empty((k1 - k0, 3, 3)))
        kernel(pos, vel, c, prev, imu.dtheta[k0:k1], imu.dvel[k0:k1], imu.dt[k0:k1], *out)
        outs.append(out)
    for a, b in zip(*outs, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_correction_replaces_state_and_shifts_history(synthetic_csv) -> None:
    s = ideal_streams(synthetic_csv)
    tr, imu = s.truth, s.imu
    k0 = 70_000
    start = NavState(tr.lat[k0], tr.lon[k0], tr.h[k0], tr.v_n[k0], euler2mat(tr.euler[k0]))
    a, b = Strapdown(start), Strapdown(start)
    sl = slice(k0, k0 + 100)
    a.run(imu.dtheta[sl], imu.dvel[sl], imu.dt[sl])
    b.run(imu.dtheta[sl], imu.dvel[sl], imu.dt[sl])
    b.correct(1e-7, -1e-7, 2.0, np.array([0.1, 0.0, -0.1]), a.state.c_nb)
    assert b.state.lat == pytest.approx(a.state.lat - 1e-7, abs=1e-15)
    assert b.state.h == pytest.approx(a.state.h - 2.0, abs=1e-9)
    np.testing.assert_allclose(b.state.v_n, a.state.v_n - [0.1, 0.0, -0.1], atol=1e-12)


@pytest.mark.parametrize("d", [0.0, 1e-9, -2e-7, 3e-5, -0.9 * NEAR_RAD, 2 * NEAR_RAD, -0.5])
def test_sin_cos_near_a_known_angle_are_libms(d) -> None:
    # the strapdown's sines and cosines of the midpoint and mean latitudes come from those at
    # the step's start: within 2 ulp of libm's, near and far (directly) alike
    for a0 in np.linspace(-np.pi / 2, np.pi / 2, 181):
        s, c = _sin_cos_near(np.sin(a0), np.cos(a0), a0, a0 + d)
        assert abs(s - np.sin(a0 + d)) <= 2 * np.spacing(1.0)
        assert abs(c - np.cos(a0 + d)) <= 2 * np.spacing(1.0)
