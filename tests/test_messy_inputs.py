"""Messy real-world inputs, made here, each ending in its documented outcome: processed with the
right warnings, or rejected with one clear paragraph (exit status 2).

The two "real" files are a recorder (QAR/FDR) export in the shipped ``recorder-frd`` layout and
an OpenSky-style ADS-B track in the shipped ``adsb`` layout, both generated from a synthetic
flight with what real exports have: recorder quantisation, forward-right-down axes, load factor
in g, extra text columns; ADS-B integer knots and degrees, 25 ft altitudes, 64 ft/min rates,
irregular integer-second times, repeated positions, a coverage gap.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap_ros2.writer import Writer as Ros2Writer

from foundation.errors import InputError
from foundation.progress import console
from foundation.units import FACTORS, KNOT, STANDARD_GRAVITY
from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.summary import rms_with_gnss
from ingest import frames
from ingest.mcap_read import read_mcap
from ingest.pipeline import IngestReport, build_streams, fit_motion
from ingest.segments import split_segments, split_streams
from ingest.telemetry import read_telemetry
from ingest.trajectory import FitSettings
from recordings.reader import load_metadata
from replay.cli import main
from tests.conftest import ROOT, synthetic_flight
from tests.fixtures_ulog import flight_trajectory, synthetic_log

FOOT = FACTORS["ft"]
FT_PER_MIN = FACTORS["ft/min"]
UNIX_T0 = 1_718_000_000  # s; an ADS-B track's clock (June 2024)


@pytest.fixture(autouse=True)
def wide_console():
    """Summary tables one row per line, so that the assertions see whole labels."""
    width = console.width
    console.width = 200
    yield
    console.width = width


def one_line(text: str) -> str:
    """Console output with rich's line wrapping undone."""
    return " ".join(text.split())


def run_cli(args: list[str], capsys) -> tuple[int, str]:
    code = main(args + ["--quiet"])
    return code, one_line(capsys.readouterr().err)


def rejected(args: list[str], capsys, *fragments: str) -> str:
    """Exit status 2, one paragraph, no traceback, naming what it should."""
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and err.startswith("replay: ")
    assert len(err.strip().splitlines()) == 1, "one paragraph"
    for f in fragments:
        assert f in err, (f, err)
    return err


def no_leftovers(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".") or "tmp" in p.name]


# ---------------------------------------------------------------------------------------------
# generators of realistic exports


FLIGHT = {"duration": 1200.0, "stationary": 240.0}


def recorder_export(df: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """A QAR/FDR export of the flight in the recorder-frd layout: FRD axes, g, deg/s, ft, kt,
    ft/min; recorder resolutions; a text clock column and a flight number."""
    traj = flight_trajectory(**FLIGHT)
    t = df.time_s.to_numpy()
    mo = traj.at(t)
    f_b, w_b = mo.sensed()
    f_frd = frames.xyz2frd(f_b) / STANDARD_GRAVITY
    w_frd = np.degrees(frames.xyz2frd(w_b))
    gs = np.hypot(mo.v_n[:, 0], mo.v_n[:, 2])
    clock = pd.to_datetime(t, unit="s", origin="2024-06-10 06:00:00").strftime("%H:%M:%S")

    def q(x: np.ndarray, step: float) -> np.ndarray:
        return np.round(np.asarray(x) / step) * step

    out = pd.DataFrame(
        {
            "GMT": clock,
            "TIME": t,
            "FLT": "RPL101",
            "LATP": q(np.degrees(mo.lat), 1e-6),
            "LONP": q(np.degrees(mo.lon), 1e-6),
            "ALT": q(mo.h / FOOT, 1.0),
            "GS": q(gs / KNOT, 0.1),
            "TRK": q(np.degrees(np.arctan2(mo.v_n[:, 2], mo.v_n[:, 0])) % 360.0, 0.1),
            "IVV": q(mo.v_n[:, 1] / FT_PER_MIN, 1.0),
            "HEAD": q(np.degrees(mo.euler[:, 0]), 0.01),
            "PTCH": q(np.degrees(mo.euler[:, 1]), 0.01),
            "ROLL": q(np.degrees(mo.euler[:, 2]), 0.01),
            "LONG": q(f_frd[:, 0], 1e-3),
            "LATG": q(f_frd[:, 1], 1e-3),
            "VRTG": q(-f_frd[:, 2], 1e-3),  # load factor: +1 g level, up-positive
            "ROLR": q(w_frd[:, 0], 0.01),
            "PTCR": q(w_frd[:, 1], 0.01),
            "YAWR": q(w_frd[:, 2], 0.01),
        }
    )
    # two parameter dropouts, as decoded recorder files have
    for k in rng.choice(np.arange(50, len(out) - 50), 2, replace=False):
        out.loc[k, "ROLR"] = np.nan
    return out


def adsb_track(traj, t_end: float, rng: np.random.Generator, gap: tuple[float, float] | None):
    """An OpenSky-style state-vector track (adsb layout) of the motion up to ``t_end``."""
    steps = rng.choice([1, 1, 1, 1, 2, 2, 3], size=int(t_end))
    t = np.cumsum(np.r_[0, steps]).astype(float)
    t = t[t <= t_end]
    if gap is not None:
        t = t[(t < gap[0]) | (t > gap[1])]
    mo = traj.at(t)
    gs = np.hypot(mo.v_n[:, 0], mo.v_n[:, 2])
    h0 = float(mo.h[0])
    lat = np.round(np.degrees(mo.lat), 5)
    lon = np.round(np.degrees(mo.lon), 5)
    repeat = np.flatnonzero(rng.random(len(t)) < 0.02)  # position not updated in that vector
    repeat = repeat[repeat > 0]
    lat[repeat], lon[repeat] = lat[repeat - 1], lon[repeat - 1]
    track = np.degrees(np.arctan2(mo.v_n[:, 2], mo.v_n[:, 0])) % 360.0
    return pd.DataFrame(
        {
            "time": UNIX_T0 + t.astype(np.int64),
            "icao24": "4b1805",
            "callsign": "SWR123",
            "lat": lat,
            "lon": lon,
            "baroaltitude": np.round((mo.h - 45.0) / FOOT / 25.0) * 25.0,
            "geoaltitude": np.round(mo.h / FOOT / 25.0) * 25.0,
            "groundspeed": np.round(gs / KNOT),
            "track": np.round(np.where(gs > 1.0, track, 30.0)),
            "vertical_rate": np.round(mo.v_n[:, 1] / FT_PER_MIN / 64.0) * 64.0,
            "onground": (gs < 40.0) & (mo.h < h0 + 10.0),
        }
    )


@pytest.fixture(scope="module")
def canonical() -> pd.DataFrame:
    return synthetic_flight(**FLIGHT)


# ---------------------------------------------------------------------------------------------
# the two real-style files, end to end through `replay run` with an outage


@pytest.mark.slow
def test_recorder_export_end_to_end(tmp_path, canonical, capsys):
    rng = np.random.default_rng(7)
    path = tmp_path / "qar_export.csv"
    recorder_export(canonical, rng).to_csv(path, index=False)
    out = tmp_path / "qar.rrd"
    args = ["run", str(path), "--columns", "recorder-frd", "--outage", "300s"]
    code, err = run_cli(args + ["--outage-start", "700", "-o", str(out)], capsys)
    assert code == 0, err
    assert "dropped 2 row(s) with empty or NaN cells" in err  # the two ROLR dropouts
    assert "recorded - trajectory RMS, specific_force_mps2" in err
    assert "outage 700-1000 s: radial error at end" in err
    assert "alignment: heading error left" in err  # it starts at rest
    assert "does not start at rest" not in err
    meta = load_metadata(out)["properties"]
    assert meta["input"]["file"] == str(path) and meta["warnings"] == []
    no_leftovers(tmp_path)


@pytest.mark.slow
def test_cached_mcap_follows_the_column_map(tmp_path, canonical, capsys):
    path = tmp_path / "qar.csv"
    recorder_export(canonical.iloc[:300], np.random.default_rng(3)).to_csv(path, index=False)
    first = tmp_path / "first.toml"
    first.write_text((ROOT / "ingest/columns/recorder-frd.toml").read_text())
    mcap = tmp_path / "qar-navigation-seed0.mcap"

    def run(cmap: Path) -> int:
        code, err = run_cli(["run", str(path), "--columns", str(cmap), "--force"], capsys)
        assert code == 0, err
        return mcap.stat().st_mtime_ns

    stamp = run(first)
    assert run(first) == stamp  # same input, map, profile and seed: reused
    second = tmp_path / "second.toml"
    second.write_text(first.read_text().replace("fz_mps2 = -1.0   #", "fz_mps2 = -1.0  #"))
    assert run(second) != stamp  # another map: ingested again


@pytest.mark.slow
def test_adsb_track_end_to_end(tmp_path, capsys):
    rng = np.random.default_rng(11)
    traj = flight_trajectory(**FLIGHT)
    path = tmp_path / "opensky_4b1805.csv"
    # a 30 s hole in the receivers' coverage late in the flight
    adsb_track(traj, FLIGHT["duration"], rng, gap=(1040.0, 1070.0)).to_csv(path, index=False)
    out = tmp_path / "adsb.rrd"
    args = ["run", str(path), "--columns", "adsb", "--outage", "300s", "--outage-start", "700"]
    code, err = run_cli(args + ["-o", str(out)], capsys)
    assert code == 0, err
    assert "no attitude columns" in err
    assert "split into 2 segment(s)" in err  # the coverage hole is not interpolated
    assert "segment 2 of 2: the record does not start at rest" in err
    assert "outage 700-1000 s: radial error at end" in err
    segs = load_metadata(out)["properties"]["segments"]
    assert [s["start"] for s in segs] == ["alignment", "airborne"]
    no_leftovers(tmp_path)


def test_short_gap_is_bridged_with_a_warning(tmp_path):
    df = synthetic_flight(duration=300.0, stationary=100.0)
    t = np.arange(0.0, 300.0, 0.5)  # a 2 Hz record with a 7 s hole
    fine = pd.DataFrame({c: np.interp(t, df.time_s, df[c]) for c in df.columns})
    fine = fine[(fine.time_s < 200.0) | (fine.time_s > 206.5)]
    path = tmp_path / "hole.csv"
    fine.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path, sort=True, split=True)
    assert len(tel.breaks) == 0 and len(split_segments(tel)) == 1
    assert (
        "1 gap(s) longer than 10 x the median step (0.5 s): 7.5 s after line 401" in tel.warnings[0]
    )
    assert "later stages interpolate across them" in tel.warnings[0]


# ---------------------------------------------------------------------------------------------
# starts, gaps, legs, ground


@pytest.mark.slow
def test_airborne_start_is_said(tmp_path, canonical, capsys):
    path = tmp_path / "cruise.csv"
    canonical[canonical.time_s >= 600.0].to_csv(path, index=False)
    out = tmp_path / "cruise.rrd"
    code, err = run_cli(["run", str(path), "-o", str(out)], capsys)
    assert code == 0, err
    assert "does not start at rest at 0 s" in err and "initial uncertainty" in err
    warnings = load_metadata(out)["properties"]["warnings"]
    assert len(warnings) == 1 and "no stationary alignment" in warnings[0]


@pytest.mark.slow
def test_long_gap_splits_into_segments(tmp_path, canonical, capsys):
    df = canonical.drop(index=range(800, 900)).reset_index(drop=True)  # 101 s without samples
    path = tmp_path / "gap.csv"
    df.to_csv(path, index=False)
    out = tmp_path / "gap.rrd"
    code, err = run_cli(["run", str(path), "-o", str(out), "--outage", "60s"], capsys)
    assert code == 0, err
    assert "101 s after line 801" in err and "split into 2 segment(s)" in err
    assert "nothing is interpolated across a gap" in err
    assert "segment 2 of 2: the record does not start at rest at 900 s" in err
    props = load_metadata(out)["properties"]
    segs = props["segments"]
    assert [s["start"] for s in segs] == ["alignment", "airborne"]
    assert segs[0]["last_step_s"] <= 799.0 and segs[1]["first_step_s"] >= 900.0
    names = sorted(p.name for p in tmp_path.glob("*.mcap"))
    assert names == ["gap-navigation-seed0.mcap"]  # one output holds both segments
    back = split_streams(read_mcap(tmp_path / names[0]))
    assert [s.metadata["run"]["seed"] for s in back] == [0, 1]
    assert back[0].truth.t[-1] <= 799.0 and back[1].truth.t[0] >= 900.0
    stamps = [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("*.mcap"))]
    code, err = run_cli(["run", str(path), "-o", str(out), "--force"], capsys)  # reused
    assert code == 0 and stamps == [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("*.mcap"))]
    no_leftovers(tmp_path)


def legs_file(folder: Path) -> Path:
    """Two flights in one file, the recorder switched off for an hour between them."""
    leg = synthetic_flight(duration=600.0, stationary=150.0)
    second = synthetic_flight(duration=600.0, stationary=150.0, lat0_deg=52.3, lon0_deg=4.76)
    second["time_s"] += 600.0 + 3600.0
    path = folder / "two_legs.csv"
    pd.concat([leg, second], ignore_index=True).to_csv(path, index=False)
    return path


@pytest.mark.slow
def test_two_legs_in_one_file(tmp_path, capsys):
    path = legs_file(tmp_path)
    out = tmp_path / "legs.rrd"
    code, err = run_cli(["run", str(path), "-o", str(out)], capsys)
    assert code == 0, err
    assert "3600 s after line 602" in err and "split into 2 segment(s)" in err
    assert "times as far as the velocity says" not in err  # the jump between legs is no unit
    assert "does not start at rest" not in err  # each leg starts parked: aligned
    segs = load_metadata(out)["properties"]["segments"]
    assert [s["start"] for s in segs] == ["alignment", "alignment"]


def test_short_piece_between_gaps_is_skipped(tmp_path, canonical):
    df = canonical.drop(index=list(range(700, 760)) + list(range(790, 850))).reset_index(drop=True)
    path = tmp_path / "pieces.csv"
    df.to_csv(path, index=False)
    segs = split_segments(read_telemetry(path, sort=True, split=True))
    assert len(segs) == 2 and "Skipped as shorter than 60 s" in segs[0].warnings[-1]
    assert "lines 702-731 (30 samples, 29 s)" in segs[0].warnings[-1]


def test_only_short_pieces_is_an_error(tmp_path):
    df = synthetic_flight(duration=20.0, stationary=100.0).iloc[:9]
    path = tmp_path / "bursts.csv"
    df.assign(time_s=[0.0, 1, 2, 100, 101, 102, 200, 201, 202]).to_csv(path, index=False)
    with pytest.raises(InputError) as info:
        split_segments(read_telemetry(path, sort=True, split=True))
    msg = str(info.value)
    assert "bursts.csv" in msg and "shorter than 60 s" in msg and "lines 2-4 (3 samples" in msg


def test_ground_segment_at_the_end(bundled_segment):
    """Descent, landing and taxi in of the bundled flight: airborne start, then the ground."""
    tel = read_telemetry(bundled_segment(10600.0, 11400.0), sort=True, split=True)
    profile = load_profile("navigation")
    streams, report = build_streams(tel, profile, seed=0)
    res = run_filter(streams, profile, FilterConfig())
    assert res.properties["alignment"]["alignment_s"] == 0.0
    e = res.errors()
    on_ground = res.truth.h < res.truth.h.min() + 5.0
    assert on_ground.sum() > 60  # minutes of taxiing and standing
    assert np.all(np.isfinite(e["radial"])) and np.max(e["radial"][on_ground]) < 5.0


# ---------------------------------------------------------------------------------------------
# rows: duplicates, order, irregular times


def test_duplicates_and_out_of_order_rows_are_repaired(tmp_path, capsys):
    df = synthetic_flight(duration=400.0, stationary=120.0)
    rows = list(range(len(df)))
    rows[200], rows[201] = rows[201], rows[200]  # two rows swapped
    rows.insert(300, 250)  # a row repeated 50 s later (late rows are re-sent)
    rows.insert(100, 99)  # an exact duplicate right after itself
    path = tmp_path / "messy_rows.csv"
    df.iloc[rows].to_csv(path, index=False)
    tel = read_telemetry(path, sort=True, split=True)
    assert len(tel) == len(df) and np.all(np.diff(tel.t) > 0)
    text = " ".join(tel.warnings)
    assert "dropped 2 row(s) identical to an earlier row" in text
    assert "line 102 (= line 101)" in text and "line 303 (= line 253)" in text
    assert "sorted 1 row(s)" in text and "line 204 (200 after 201)" in text
    out = tmp_path / "messy.mcap"
    code, err = run_cli(["ingest", str(path), "-o", str(out)], capsys)
    assert code == 0 and "sorted 1 row(s)" in err and out.exists()


def test_clock_reset_is_rejected(tmp_path, capsys):
    df = synthetic_flight(duration=400.0, stationary=120.0)
    df.loc[250:, "time_s"] -= 200.0  # the recorder clock restarts
    path = tmp_path / "reset.csv"
    df.to_csv(path, index=False)
    rejected(
        ["run", str(path), "--quiet"],
        capsys,
        "reset.csv, lines 251 and 252",
        "goes back by 199 s",
        "clock reset",
        "Split the file before line 252",
    )
    assert not list(tmp_path.glob("*.mcap")) and not list(tmp_path.glob("*.rrd"))


def test_irregular_sample_times(tmp_path):
    traj = flight_trajectory(**FLIGHT)
    rng = np.random.default_rng(5)
    t = np.cumsum(np.r_[600.0, rng.uniform(0.3, 2.5, 300)])
    mo = traj.at(t)
    df = pd.DataFrame(
        {
            "time_s": t,
            "lat_deg": np.degrees(mo.lat),
            "lon_deg": np.degrees(mo.lon),
            "alt_m": mo.h,
            "vn_mps": mo.v_n[:, 0],
            "vu_mps": mo.v_n[:, 1],
            "ve_mps": mo.v_n[:, 2],
        }
    )
    path = tmp_path / "irregular.csv"
    df.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path, sort=True, split=True)
    assert tel.warnings == [] and len(tel.breaks) == 0
    report = IngestReport(duration_s=0.0, samples_in=len(tel), steps=0)
    fitted = fit_motion(tel, FitSettings(), report)
    assert np.max(np.abs(fitted.at(tel.t).h - mo.h)) < 0.05


# ---------------------------------------------------------------------------------------------
# geography and length


def airborne_run(df: pd.DataFrame, folder: Path, name: str):
    path = folder / name
    df.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path, sort=True, split=True)
    profile = load_profile("navigation")
    streams, _ = build_streams(tel, profile, seed=0)
    return streams, run_filter(streams, profile, FilterConfig())


def test_flight_across_the_antimeridian(tmp_path):
    df = synthetic_flight(duration=1000.0, stationary=240.0, lat0_deg=62.0, lon0_deg=179.2)
    df = df[df.time_s >= 500.0].copy()
    df["lon_deg"] = (df.lon_deg + 180.0) % 360.0 - 180.0  # as exports write it: +-180
    assert df.lon_deg.max() > 179.9 and df.lon_deg.min() < -179.9
    streams, res = airborne_run(df, tmp_path, "dateline.csv")
    assert np.all(np.abs(streams.gnss.lon) <= np.pi)
    assert np.ptp(np.unwrap(streams.truth.lon)) < math.radians(5.0)  # no 360 deg jump
    rms = rms_with_gnss(res)
    assert np.all(rms["position"] < 2.0) and np.all(np.isfinite(res.errors()["radial"]))


def test_flight_reaching_high_latitude(tmp_path):
    df = synthetic_flight(duration=1000.0, stationary=240.0, lat0_deg=88.0, lon0_deg=20.0)
    df = df[df.time_s >= 500.0]
    assert df.lat_deg.max() > 88.0
    _, res = airborne_run(df, tmp_path, "polar.csv")
    rms = rms_with_gnss(res)
    assert np.all(rms["position"] < 2.0) and np.all(rms["velocity"] < 0.1)


def test_eleven_hour_long_haul_reads_and_fits(tmp_path):
    """An 11 h record at 0.1 Hz (a sparse recorder or tracking export): read and fit only; the
    full 100 Hz replay of 11 h is a benchmark (benchmarks/bench_run.py --long-haul 11)."""
    step, hours = 10.0, 11.0
    t = np.arange(0.0, hours * 3600.0 + step, step)
    heading = np.radians(75.0) + 0.3 * np.sin(2 * np.pi * t / 14400.0)
    speed = 250.0
    lat = np.radians(50.0) + np.cumsum(speed * np.cos(heading) * step) / 6.371e6
    lat = np.r_[np.radians(50.0), lat[:-1]]
    lon = np.radians(-30.0) + np.cumsum(speed * np.sin(heading) * step / (6.371e6 * np.cos(lat)))
    df = pd.DataFrame(
        {
            "time_s": t,
            "lat_deg": np.degrees(lat),
            "lon_deg": np.degrees(np.r_[np.radians(-30.0), lon[:-1]]),
            "alt_m": 11000.0 + 0.0 * t,
        }
    )
    path = tmp_path / "longhaul.csv"
    df.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path, sort=True, split=True)
    assert tel.t[-1] == hours * 3600.0 and len(tel.breaks) == 0
    report = IngestReport(duration_s=float(tel.t[-1]), samples_in=len(tel), steps=0)
    traj = fit_motion(tel, FitSettings(), report)
    assert traj.span == pytest.approx((0.0, hours * 3600.0))
    assert np.all(report.residual_rms["position_nhe_m"] < 5.0)
    assert "no velocity columns" in report.warnings[0]


# ---------------------------------------------------------------------------------------------
# failing well


def test_map_with_unknown_column_and_key(tmp_path, canonical, capsys):
    rng = np.random.default_rng(1)
    path = tmp_path / "qar.csv"
    recorder_export(canonical.iloc[:300], rng).to_csv(path, index=False)
    text = (ROOT / "ingest/columns/recorder-frd.toml").read_text()
    wrong_name = tmp_path / "wrong_name.toml"
    wrong_name.write_text(text.replace('lat_deg = "LATP"', 'lat_deg = "LATITUDE"'))
    rejected(
        ["ingest", str(path), "--columns", str(wrong_name), "--quiet"],
        capsys,
        "qar.csv",
        "lat_deg (mapped to 'LATITUDE' by wrong_name.toml)",
    )
    typo = tmp_path / "typo.toml"
    typo.write_text(text.replace('lat_deg = "LATP"', 'latt_deg = "LATP"'))
    rejected(
        ["run", str(path), "--columns", str(typo), "--quiet"],
        capsys,
        "typo.toml, key 'columns.latt_deg'",
        "did you mean 'lat_deg'",
    )
    no_leftovers(tmp_path)


def test_unit_that_cannot_be_right(tmp_path, canonical, capsys):
    df = recorder_export(canonical.iloc[:300], np.random.default_rng(2))
    df["ALT"] *= 1000.0  # exported in thousandths of a foot
    path = tmp_path / "qar_mft.csv"
    df.to_csv(path, index=False)
    rejected(
        ["run", str(path), "--columns", "recorder-frd", "--quiet"],
        capsys,
        "qar_mft.csv, line 2, column 'ALT'",
        "unit of the height column is probably wrong",
    )


def test_no_gnss_at_all(tmp_path, capsys):
    no_position = tmp_path / "attitude_only.csv"
    synthetic_flight(duration=200.0, stationary=100.0).drop(columns=["lat_deg", "lon_deg"]).to_csv(
        no_position, index=False
    )
    rejected(["run", str(no_position), "--quiet"], capsys, "lat_deg", "lon_deg", "missing")
    synthetic_log(tmp_path / "nogps.ulg", window=(400.0, 420.0), gnss=False)
    rejected(
        ["run", str(tmp_path / "nogps.ulg"), "--quiet"],
        capsys,
        "nogps.ulg: the log has no GNSS at all",
    )


def test_mcap_from_another_tool(tmp_path, capsys):
    path = tmp_path / "rosbag.mcap"
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/Float64", "float64 data")
        writer.write_message("/speed", schema, {"data": 1.0}, log_time=1)
        writer.finish()
    rejected(["run", str(path), "--quiet"], capsys, "rosbag.mcap", "/imu")
    assert not (tmp_path / "rosbag.rrd").exists()


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ('bias = "0.01 deg/h"', 'bais = "0.01 deg/h"', "bais"),
        ('bias = "0.01 deg/h"', 'bias = "0.01 deg/hr"', "deg/hr"),
    ],
    ids=["typo", "unknown-unit"],
)
def test_profile_mistakes(tmp_path, synthetic_csv, capsys, old, new, fragment):
    text = (ROOT / "fusion/profiles/navigation.toml").read_text()
    bad = tmp_path / "my_imu.toml"
    bad.write_text(text.replace(old, new, 1))
    rejected(
        ["run", str(synthetic_csv), "--imu", str(bad), "--quiet"], capsys, "my_imu.toml", fragment
    )


def test_verbose_shows_the_traceback(tmp_path, capsys):
    path = tmp_path / "empty.csv"
    path.write_text("")
    assert main(["--verbose", "ingest", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "empty.csv: the file is empty" in err


def test_outputs_are_never_the_input_and_kept_without_force(tmp_path, synthetic_csv, capsys):
    path = tmp_path / "flight.csv"
    path.write_bytes(synthetic_csv.read_bytes())
    before = path.read_bytes()
    rejected(
        ["run", str(path), "-o", str(path), "--force", "--quiet"], capsys, "overwrite the input"
    )
    rejected(
        ["ingest", str(path), "-o", str(path), "--force", "--quiet"], capsys, "overwrite the input"
    )
    assert path.read_bytes() == before
    legs = legs_file(tmp_path)
    taken = tmp_path / "two_legs.mcap"
    taken.write_bytes(b"mine")
    rejected(["ingest", str(legs), "--quiet"], capsys, "two_legs.mcap", "--force")
    assert taken.read_bytes() == b"mine" and not list(tmp_path.glob("two_legs-seg*"))


@pytest.mark.slow
def test_ingest_of_a_segmented_record_writes_the_named_file(tmp_path, capsys):
    """Once: -o track.mcap wrote track-seg1of2.mcap and track-seg2of2.mcap, and no track.mcap."""
    legs = legs_file(tmp_path)
    out = tmp_path / "track.mcap"
    code, err = run_cli(["ingest", str(legs), "-o", str(out), "--quiet"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.glob("*.mcap")) == ["track.mcap"]
    parts = split_streams(read_mcap(out))
    assert len(parts) == 2 and parts[0].truth.t[-1] < parts[1].truth.t[0]
    assert [p.metadata["run"]["segment"] for p in parts] == [1, 2]
    assert parts[0].metadata["errors"] != parts[1].metadata["errors"]  # drawn afresh (seed + 1)
    code, err = run_cli(["run", str(out), "-o", str(tmp_path / "t.rrd"), "--quiet"], capsys)
    assert code == 0, err
    props = load_metadata(tmp_path / "t.rrd")["properties"]
    assert [s["start"] for s in props["segments"]] == ["alignment", "alignment"]


# ---------------------------------------------------------------------------------------------
# Ctrl-C


def interrupted(folder: Path, source: Path, prefix: str) -> tuple[int, str]:
    """Start `replay run` in a subprocess, send SIGINT as soon as a file whose name starts with
    ``prefix`` appears in ``folder``, return the exit status and stderr."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "replay.cli", "run", str(source), "--quiet"],
        cwd=folder,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if any(p.name.startswith(prefix) for p in folder.iterdir()):
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.slow  # a real replay process, interrupted mid-run
def test_ctrl_c_leaves_no_partial_output(tmp_path):
    source = legs_file(tmp_path)
    code, err = interrupted(tmp_path, source, ".two_legs.rrd.")  # the recording's temp file
    assert code == 130, err
    assert "interrupted; no partial output was left" in err and "Traceback" not in err
    assert not (tmp_path / "two_legs.rrd").exists()
    no_leftovers(tmp_path)
    # interrupted while writing the MCAP, in a fresh folder: nothing is renamed into place
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    source = legs_file(fresh)
    code, err = interrupted(fresh, source, ".two_legs-navigation-seed0.mcap.")
    assert code == 130, err
    no_leftovers(fresh)
    assert not list(fresh.glob("*.mcap")) and not (fresh / "two_legs.rrd").exists()
