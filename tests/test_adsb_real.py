"""A real ADS-B track (OpenSky data via the `traffic` package's samples; see
tests/fixtures_adsb.py) end to end through `replay run` with an outage."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.summary import chi2_band, navigation_nees, outage_metrics
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
from replay.cli import main

TRACK = Path(__file__).parent / "data" / "belevingsvlucht.csv"


@pytest.mark.slow
def test_real_adsb_track_runs_end_to_end(tmp_path, capsys) -> None:
    csv = tmp_path / TRACK.name
    shutil.copy(TRACK, csv)
    out = tmp_path / "track.rrd"
    args = ["run", str(csv), "--columns", "adsb", "--outage", "300s", "-o", str(out), "--quiet"]
    assert main(args) == 0
    text = capsys.readouterr().err
    assert "no attitude columns" in text and "does not start at rest" in text
    assert "outage" in text and out.exists()


@pytest.mark.slow
def test_real_adsb_track_is_smoothed_and_the_filter_consistent() -> None:
    tel = read_telemetry(TRACK, "adsb")
    assert tel.noise["position"] == 10.0  # the map's [noise]: ADS-B is not recorder output
    profile = load_profile("navigation")
    streams, report = build_streams(tel, profile, seed=1)
    # ADS-B positions lag their velocities by up to a report interval: the fit follows the
    # velocities within their metre-per-second noise and the positions within tens of metres
    assert np.all(report.residual_rms["velocity_nhe_mps"] < 2.0)
    assert np.all(report.residual_rms["position_nhe_m"] < 100.0)
    res = run_filter(streams, profile, FilterConfig(outages=((1000.0, 1300.0),)))
    (out,) = outage_metrics(res)
    assert out["radial_end_m"] < 3 * out["sigma_end_m"]
    lo, hi = chi2_band(9)
    nees = navigation_nees(res)
    assert np.mean((nees > lo) & (nees < hi)) > 0.9
