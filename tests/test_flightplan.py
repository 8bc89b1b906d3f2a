"""The bundled flight ``il96.csv`` and its generator :mod:`ingest.flightplan`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foundation.units import HOUR
from fusion import earth
from fusion.rotation import euler2mat, euler_rate_to_body_rate
from ingest import flightplan

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "il96.csv"

PHASE_NAMES = {
    "stationary",
    "taxi",
    "takeoff",
    "climb",
    "heading_manoeuvre",
    "turn",
    "cruise",
    "step",
    "descent",
    "approach",
    "landing",
    "taxi_in",
    "stop",
}


@pytest.fixture(scope="module")
def rec() -> dict[str, np.ndarray]:
    """The committed CSV, column name to array."""
    with CSV.open() as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(CSV, delimiter=",", skiprows=1)
    return {name: data[:, i] for i, name in enumerate(header)}


def _between(rec: dict[str, np.ndarray], t0: float, t1: float) -> np.ndarray:
    return (rec["time_s"] >= t0) & (rec["time_s"] <= t1)


@pytest.mark.slow
def test_regeneration_is_byte_identical():
    assert flightplan.csv_text().encode("ascii") == CSV.read_bytes()


@pytest.mark.slow
def test_command_line_writes_the_same_bytes(tmp_path, capsys):
    # in-process (``python -m ingest.flightplan -o PATH`` runs this same ``main``)
    out = tmp_path / "il96.csv"
    assert flightplan.main(["-o", str(out)]) == 0
    assert out.read_bytes() == CSV.read_bytes()
    assert "runway closure" in capsys.readouterr().out


def test_layout(rec):
    assert tuple(rec) == flightplan.COLUMNS
    t = rec["time_s"]
    np.testing.assert_array_equal(t, np.arange(len(t)))  # 1 Hz, no gaps
    assert t[-1] >= 3 * HOUR
    assert CSV.stat().st_size < 2_000_000


def test_phases_are_contiguous_and_named():
    ph = flightplan.phases()
    assert ph[0][1] == 0.0
    assert all(a[2] == b[1] for a, b in zip(ph[:-1], ph[1:], strict=True))
    assert {name for name, _, _ in ph} == PHASE_NAMES
    ev = flightplan.events()
    assert ph[-1][2] == ev["end"]
    (takeoff,) = [p for p in ph if p[0] == "takeoff"]
    (landing,) = [p for p in ph if p[0] == "landing"]
    assert takeoff[1] == ev["brake_release"] < ev["liftoff"] < takeoff[2]
    assert landing[1] < ev["touchdown"] < landing[2]
    # the heading manoeuvre comes early: within the first 15 min after lift-off
    (orbit,) = [p for p in ph if p[0] == "heading_manoeuvre"]
    assert orbit[1] - ev["liftoff"] < 900.0


def test_stationary_start(rec):
    name, t0, t1 = flightplan.phases()[0]
    assert name == "stationary" and t1 - t0 >= 900.0
    still = _between(rec, t0, t1)
    assert still.sum() >= 900
    for col in ("vn_mps", "vu_mps", "ve_mps"):
        assert np.all(rec[col][still] == 0.0)
    for col in flightplan.COLUMNS[1:]:
        assert np.ptp(rec[col][still]) == 0.0, col


def test_heading_range_and_bank_limit(rec):
    assert rec["heading_deg"].min() >= 0.0 and rec["heading_deg"].max() < 360.0
    assert np.abs(rec["roll_deg"]).max() <= 25.0
    ev = flightplan.events()
    ground = ~_between(rec, ev["liftoff"], ev["touchdown"])
    assert np.all(rec["roll_deg"][ground] == 0.0)
    assert np.abs(rec["roll_deg"]).max() > 20.0  # the turns are really flown


def test_cruise_altitude_and_speed(rec):
    cruise = np.zeros(len(rec["time_s"]), dtype=bool)
    for name, t0, t1 in flightplan.phases():
        if name == "cruise":
            cruise |= _between(rec, t0, t1)
    assert cruise.sum() > 3600
    alt = rec["alt_m"][cruise]
    assert 9900.0 < alt.min() and alt.max() < 10800.0  # FL330 and FL350
    assert abs(np.median(alt) - 10_000.0) < 800.0
    gs = np.hypot(rec["vn_mps"][cruise], rec["ve_mps"][cruise])
    # 240 m/s true airspeed plus or minus a 15 m/s wind
    assert 220.0 < gs.min() and gs.max() < 260.0
    assert abs(np.median(gs) - 240.0) < 15.0


def test_runway_closure(rec):
    ev = flightplan.events()
    assert rec["alt_m"][0] == pytest.approx(flightplan.FIELD_HEIGHT_M, abs=0.05)
    roll = _between(rec, ev["touchdown"], ev["touchdown"] + 40.0)
    assert np.all(rec["heading_deg"][roll] == flightplan.RUNWAY_HEADING_DEG)
    assert np.all(np.abs(rec["alt_m"][roll] - flightplan.FIELD_HEIGHT_M) < 0.05)
    # the roll-out stays on the runway-31 centreline
    lat_t, lon_t = np.radians([flightplan.RUNWAY_MID_LAT_DEG, flightplan.RUNWAY_MID_LON_DEG])
    m, n = earth.principal_radii(lat_t)
    north = (np.radians(rec["lat_deg"][roll]) - lat_t) * (m + flightplan.FIELD_HEIGHT_M)
    east = (
        (np.radians(rec["lon_deg"][roll]) - lon_t) * (n + flightplan.FIELD_HEIGHT_M) * np.cos(lat_t)
    )
    psi = np.radians(flightplan.RUNWAY_HEADING_DEG)
    cross = -north * np.sin(psi) + east * np.cos(psi)
    along = north * np.cos(psi) + east * np.sin(psi)
    assert np.abs(cross).max() < 0.5
    assert np.all(np.abs(along) < 0.5 * flightplan.RUNWAY_LENGTH_M)


def test_velocity_matches_position_differences(rec):
    lat = np.radians(rec["lat_deg"])
    lon = np.radians(rec["lon_deg"])
    h = rec["alt_m"]
    m, n = earth.principal_radii(lat)
    # displacement over 2 s against Simpson's rule on the recorded velocity
    d_north = (lat[2:] - lat[:-2]) * (m[1:-1] + h[1:-1])
    d_east = (lon[2:] - lon[:-2]) * (n[1:-1] + h[1:-1]) * np.cos(lat[1:-1])
    d_up = h[2:] - h[:-2]

    def simpson(v):
        return (v[:-2] + 4.0 * v[1:-1] + v[2:]) / 3.0

    # 1e-7 deg is 1.1 cm, 0.005 m/s over 2 s is 1 cm; the rest is Simpson's error
    assert np.abs(d_north - simpson(rec["vn_mps"])).max() < 0.05
    assert np.abs(d_east - simpson(rec["ve_mps"])).max() < 0.05
    assert np.abs(d_up - simpson(rec["vu_mps"])).max() < 0.15  # alt is kept to 0.1 m


def test_body_rates_match_attitude_differences(rec):
    eul = np.radians(np.stack([rec["heading_deg"], rec["pitch_deg"], rec["roll_deg"]], axis=-1))
    unwrapped = eul.copy()
    unwrapped[:, 0] = np.unwrap(eul[:, 0])
    rate = 0.5 * (unwrapped[2:] - unwrapped[:-2])
    lat = np.radians(rec["lat_deg"][1:-1])
    h = rec["alt_m"][1:-1]
    v_n = np.stack([rec["vn_mps"], rec["vu_mps"], rec["ve_mps"]], axis=-1)[1:-1]
    c_nb = euler2mat(eul[1:-1])
    w_in = earth.earth_rate_n(lat) + earth.transport_rate_n(lat, h, v_n)
    w_fd = euler_rate_to_body_rate(eul[1:-1], rate) + np.einsum("...ji,...j->...i", c_nb, w_in)
    w_rec = np.radians(np.stack([rec["wx_dps"], rec["wy_dps"], rec["wz_dps"]], axis=-1))[1:-1]
    err = np.degrees(np.abs(w_fd - w_rec))
    ev = flightplan.events()
    t = rec["time_s"][1:-1]
    air = (t > ev["liftoff"] + 10.0) & (t < ev["touchdown"] - 10.0)
    # central differences at 1 Hz against 3 s taxi-turn ramps and the 5 s rotation: loose
    assert err[air].max() < 0.1
    assert err.max() < 0.5


def test_motion_is_smooth(rec):
    # no steps in acceleration or rate: the recorded force and rate change gradually
    f = np.stack([rec["fx_mps2"], rec["fy_mps2"], rec["fz_mps2"]], axis=-1)
    assert np.abs(np.diff(f, axis=0)).max() < 1.0
    assert np.abs(np.diff(f, 2, axis=0)).max() < 1.0
    w = np.stack([rec["wx_dps"], rec["wy_dps"], rec["wz_dps"]], axis=-1)
    assert np.abs(np.diff(w, axis=0)).max() < 3.0  # taxi turns: 4 deg/s reached in 3 s
