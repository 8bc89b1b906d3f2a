"""The closed-loop filter on a short flight: accuracy, consistency over seeds, outages."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.summary import (
    chi2_band,
    horizontal_sigma,
    navigation_nees,
    outage_metrics,
    rms_with_gnss,
)
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry

PROFILE = load_profile("navigation")


@pytest.fixture(scope="module")
def telemetry(synthetic_csv):
    return read_telemetry(synthetic_csv)


def streams_for(telemetry, seed: int):
    return build_streams(telemetry, PROFILE, seed=seed)[0]


def test_gnss_throughout_beats_gnss_alone(telemetry) -> None:
    res = run_filter(streams_for(telemetry, 1), PROFILE, FilterConfig(states=33))
    rms = rms_with_gnss(res)
    assert np.hypot(rms["position"][0], rms["position"][2]) < PROFILE.gnss_sigma_pos[0]
    assert np.all(rms["velocity"] < PROFILE.gnss_sigma_vel)
    # an observable instrument error converges toward its drawn value
    f = res.filt
    i = f.layout.pos("accel_bias", "y")
    assert abs(f.error[-1, i]) < 3 * f.sigma[-1, i]
    assert f.sigma[-1, i] < 0.8 * f.sigma[0, i]


@pytest.mark.slow
def test_navigation_nees_consistent_over_ten_seeds(telemetry) -> None:
    """Average NEES over 10 seeds inside the 95 % chi-square band for >= 90 % of the steps."""
    runs = [
        navigation_nees(run_filter(streams_for(telemetry, s), PROFILE, FilterConfig()))
        for s in range(10)
    ]
    # the alignment ends when each seed's GNSS says the aircraft moves: align the runs' ends
    n = min(len(r) for r in runs)
    nees = np.array([r[-n:] for r in runs])
    lo, hi = chi2_band(9, runs=10)
    inside = (nees.mean(0) > lo) & (nees.mean(0) < hi)
    assert inside.mean() >= 0.9, f"only {inside.mean():.0%} of steps inside [{lo:.1f}, {hi:.1f}]"


@pytest.mark.slow
@pytest.mark.parametrize("tuning", ["theoretical", "recommended"])
def test_outage_error_within_three_sigma_33_states(telemetry, tuning: str) -> None:
    s = streams_for(telemetry, 2)
    res = run_filter(s, PROFILE, FilterConfig(tuning=tuning, outages=((1300.0, 1600.0),)))
    (out,) = outage_metrics(res)
    assert 1.0 < out["radial_end_m"] < 3 * out["sigma_end_m"]
    # GNSS is withheld inside the window and the filter re-converges after it
    inside = (res.t >= 1300) & (res.t < 1600)
    assert np.all(np.isnan(res.filt.nis[inside]))
    radial = res.errors()["radial"]
    assert radial[-1] < min(3 * horizontal_sigma(res)[-1], 0.1 * out["radial_end_m"])


def test_outage_15_states_does_not_diverge(telemetry) -> None:
    """Without the scale factors and misalignments the filter is mismatched to the data: it
    must stay bounded, but its sigma need not cover the error (that is a finding, see README)."""
    s = streams_for(telemetry, 2)
    res = run_filter(s, PROFILE, FilterConfig(states=15, outages=((1300.0, 1600.0),)))
    (out,) = outage_metrics(res)
    assert np.isfinite(out["radial_end_m"]) and out["radial_max_m"] < 500.0


@pytest.mark.slow
def test_open_loop_runs_and_is_not_better_than_closed(telemetry) -> None:
    s = streams_for(telemetry, 3)
    closed = run_filter(s, PROFILE, FilterConfig())
    opened = run_filter(s, PROFILE, FilterConfig(open_loop=True))
    rc, ro = rms_with_gnss(closed)["position"], rms_with_gnss(opened)["position"]
    assert np.all(np.isfinite(ro))
    assert np.hypot(rc[0], rc[2]) <= 1.5 * np.hypot(ro[0], ro[2])


def test_baro_aiding_bounds_the_vertical_channel_in_an_outage(telemetry) -> None:
    s = streams_for(telemetry, 2)
    window = ((1000.0, 1600.0),)
    free = run_filter(s, PROFILE, FilterConfig(outages=window))
    aided = run_filter(s, PROFILE, FilterConfig(outages=window, baro=True))
    end = np.nonzero((free.t >= 1000) & (free.t < 1600))[0][-1]
    up_free = abs(free.errors()["position"][end, 1])
    up_aided = abs(aided.errors()["position"][end, 1])
    assert up_aided < 3 * PROFILE.baro_noise < up_free
    # the baro's constant offset is estimated (an extra state, judged against the drawn value)
    lay = aided.filt.layout
    i = lay.pos("baro_bias", "h")
    assert abs(aided.filt.error[-1, i]) < 3 * aided.filt.sigma[-1, i] < PROFILE.baro_bias


@pytest.mark.slow
def test_antenna_lever_arm_is_applied(telemetry, tmp_path) -> None:
    """Data from an antenna 15 m ahead and 3 m above the IMU: the filter that knows the arm
    stays accurate and consistent; one that ignores it is visibly worse."""
    text = (
        open(PROFILE.source)
        .read()
        .replace('lever_arm = ["0 m", "0 m", "0 m"]', 'lever_arm = ["15 m", "3 m", "1 m"]')
    )
    path = tmp_path / "lever.toml"
    path.write_text(text)
    lever = load_profile(path)
    s = build_streams(telemetry, lever, seed=4)[0]
    knows = run_filter(s, lever, FilterConfig())
    ignores = run_filter(s, PROFILE, FilterConfig())
    rms_k = rms_with_gnss(knows)["position"]
    rms_i = rms_with_gnss(ignores)["position"]
    assert np.hypot(rms_k[0], rms_k[2]) < PROFILE.gnss_sigma_pos[0] / 2
    assert rms_i[1] > 2 * rms_k[1]  # the 3 m vertical arm shows up in height
    lo, hi = chi2_band(9)
    nees = navigation_nees(knows)
    assert np.mean((nees > lo) & (nees < hi)) > 0.9


@pytest.mark.parametrize(
    ("dof", "runs", "lo", "hi"),
    [
        # chi-square 2.5 % and 97.5 % points from the published tables (NIST/SEMATECH e-Handbook
        # 1.3.6.7.4), divided by the number of runs for an average
        (6, 1, 1.237, 14.449),
        (9, 1, 2.700, 19.023),
        (90, 1, 65.647, 118.136),
        (9, 10, 6.5647, 11.8136),
    ],
)
def test_chi2_band_matches_published_quantiles(dof, runs, lo, hi):
    got = chi2_band(dof, runs)
    np.testing.assert_allclose(got, (lo, hi), atol=1e-3 * max(1.0, hi / 100))


@pytest.mark.slow
def test_heading_from_gyrocompassing_or_the_record_whichever_is_better(telemetry) -> None:
    from foundation.units import HOUR
    from fusion.filter import gyrocompass_bound, initialise
    from fusion.rotation import wrap_pi

    lat = float(np.mean(telemetry.lat[:10]))
    # the method's eps_E / (W cos phi): 0.01 deg/h at 51.65 deg is 0.00107 rad
    nav = gyrocompass_bound(PROFILE, lat)
    expected = np.radians(0.01) / HOUR / (7.292115e-5 * np.cos(lat))
    assert nav == pytest.approx(expected, rel=1e-6)  # WGS-84 Earth rate, rad/s
    streams = streams_for(telemetry, 0)
    init = initialise(streams, PROFILE, FilterConfig())
    assert init.info["alignment_s"] > 0 and init.info["heading_source"] == "gyrocompassing"
    for name in ("tactical", "mems"):  # drift of 1 and 20 deg/h: north is out of their reach
        profile = load_profile(name)
        assert gyrocompass_bound(profile, lat) > profile.initial_heading
        errors = []
        for seed in range(40):
            init = initialise(streams, profile, FilterConfig(seed=seed))
            assert init.info["heading_source"] == "recorded attitude"
            errors.append(float(wrap_pi(init.info["heading_error_rad"])))
        layout = FilterConfig().layout
        psi = layout.pos("attitude", "heading")
        # the heading error is a draw of the external reference's 1-sigma, and says so in P0
        assert 0.6 < np.std(errors) / profile.initial_heading < 1.4
        assert init.p0[psi, psi] == pytest.approx(profile.initial_heading**2)
        assert np.all(init.p0[psi, layout.index["gyro_bias"]] == 0.0)
