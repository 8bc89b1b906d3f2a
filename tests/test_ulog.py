"""ingest.ulog: PX4 ULog and IMU + GNSS CSV logs to streams, on files written by the test's own
ULog writer (tests/fixtures_ulog.py) and parsed by pyulog."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyulog import ULog

from foundation.errors import InputError
from fusion import earth
from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.rotation import euler2mat
from fusion.summary import rms_with_gnss
from ingest import frames
from ingest.mcap_read import read_mcap
from ingest.ulog import (
    PX4_EARTH_RADIUS_M,
    detect_format,
    euler_from_quaternion,
    local_to_geodetic,
    log_to_streams,
    quaternion_from_euler,
    read_imu_csv,
    read_imu_log,
    read_ulog,
)
from replay.cli import main
from tests.fixtures_ulog import (
    GEOID_SEPARATION_M,
    Topic,
    imu_csv_from_log,
    px4_project,
    synthetic_log,
    write_ulog,
)

WINDOW = (400.0, 640.0)  # s of the synthetic flight: cruise, a climb and a 90 deg turn
RATE_HZ = 100.0


@pytest.fixture(scope="session")
def logs(tmp_path_factory):
    """The same 240 s of flight as a v1.12-style and a v1.14-style ULog, and as a CSV."""
    folder = tmp_path_factory.mktemp("ulog")
    old = synthetic_log(folder / "old.ulg", window=WINDOW, layout="v1.12")
    new = synthetic_log(folder / "new.ulg", window=WINDOW, layout="v1.14", traj=old.traj, seed=1)
    csv = imu_csv_from_log(old, folder / "imu.csv")
    return {"old": (folder / "old.ulg", old), "new": (folder / "new.ulg", new), "csv": csv}


def horizontal_m(lat_a, lon_a, lat_b, lon_b, h) -> np.ndarray:
    m, n = earth.principal_radii(lat_b)
    d_lon = np.angle(np.exp(1j * (lon_a - lon_b)))
    return np.hypot((lat_a - lat_b) * (m + h), d_lon * (n + h) * np.cos(lat_b))


# ---------------------------------------------------------------------------------------------
# the writer itself


@pytest.mark.slow
def test_writer_output_parses_with_pyulog(logs):
    path, log = logs["old"]
    ulog = ULog(str(path))
    assert not ulog.file_corruption
    names = {d.name: d for d in ulog.data_list}
    assert set(names) == {
        "sensor_combined",
        "vehicle_gps_position",
        "vehicle_global_position",
        "vehicle_local_position",
        "vehicle_attitude",
        "vehicle_air_data",
    }
    sc = names["sensor_combined"].data
    assert len(sc["timestamp"]) == len(log.gyro_t)
    assert "_padding0[0]" not in sc  # declared, not logged
    gyro_frd = np.column_stack([sc[f"gyro_rad[{i}]"] for i in range(3)])
    np.testing.assert_array_equal(gyro_frd, frames.xyz2frd(log.gyro).astype(np.float32))
    assert ulog.msg_info_dict["sys_name"] == "PX4"
    assert ulog.initial_parameters["SDLOG_PROFILE"] == 1
    assert ulog.logged_messages[0].message == "[logger] synthetic log"


def test_px4_projection_matches_the_writers_own():
    """The reader's inverse projection against the fixture's transcription of PX4's forward
    projection (a separate one): forward of the inverse is the identity."""
    rng = np.random.default_rng(3)
    ref_lat, ref_lon = math.radians(47.4), math.radians(8.5)
    north, east = rng.uniform(-1000.0, 1000.0, (2, 50))
    lat, lon = local_to_geodetic(north, east, ref_lat, ref_lon)
    np.testing.assert_allclose(px4_project(lat, lon, ref_lat, ref_lon), np.c_[north, east],
                               atol=1e-6)  # fmt: skip
    # one kilometre north on the sphere
    la, lo = local_to_geodetic(np.array([1000.0]), np.array([0.0]), ref_lat, ref_lon)
    assert la[0] - ref_lat == pytest.approx(1000.0 / PX4_EARTH_RADIUS_M, rel=1e-12)
    assert lo[0] == pytest.approx(ref_lon, abs=1e-15)


# ---------------------------------------------------------------------------------------------
# reading


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["old", "new"])
def test_ulog_streams_match_the_flight(logs, layout):
    path, log = logs[layout]
    streams, report = read_imu_log(path, "ulog", rate_hz=RATE_HZ)
    grid = log.grid(streams)
    assert np.all(np.diff(streams.imu.t) > 0) and streams.imu.t[0] == pytest.approx(0.01)
    # increments: the integral of the sensor means, against the motion's exact integrals
    dth, dvl = log.traj.increments(grid)
    assert np.max(np.abs(streams.imu.dtheta - dth)) < 2e-8  # rad per 10 ms step
    assert np.max(np.abs(streams.imu.dvel - dvl)) < 1e-6  # m/s per step
    # the reference (the autopilot estimate) on the grid: here the motion itself
    mo = log.traj.at(grid)
    ok = np.isfinite(streams.truth.lat)
    assert ok.mean() > 0.99
    assert (
        np.max(horizontal_m(streams.truth.lat, streams.truth.lon, mo.lat, mo.lon, mo.h)[ok]) < 0.05
    )
    assert np.nanmax(np.abs(streams.truth.h - mo.h)) < 0.05  # MSL + the receiver's separation
    assert np.nanmax(np.abs(streams.truth.v_n - mo.v_n)) < 1e-3
    d_att = np.angle(np.exp(1j * (streams.truth.euler - mo.euler)))
    assert np.nanmax(np.abs(d_att)) < 1e-5
    # GNSS: the fixes written, moved onto the grid (at most half a step)
    g = streams.gnss
    assert np.all(np.isclose(g.t * RATE_HZ, np.rint(g.t * RATE_HZ)))
    assert len(g.t) >= len(log.gnss_t) - 2
    mog = log.traj.at(grid[np.rint(g.t * RATE_HZ).astype(int)])
    err = horizontal_m(g.lat, g.lon, mog.lat, mog.lon, mog.h)
    assert 0.3 < np.sqrt(np.mean(err**2)) < 1.2  # the 0.5 m per axis written
    np.testing.assert_array_equal(g.sigma_pos[:, 0], np.float32(0.6))  # eph, above the floor
    # no drawn errors: the instrument states have no truth
    assert "errors" not in streams.metadata
    assert "autopilot" in streams.metadata["log"]["truth"]
    assert report.steps == len(streams.imu.t)


@pytest.mark.slow
def test_ulog_height_datum_and_baro(logs):
    path, log = logs["old"]
    streams, _ = read_imu_log(path, "ulog")
    info = streams.metadata["log"]["gnss"]
    assert info["height"] == "ellipsoid"
    assert info["geoid_separation_m"] == pytest.approx(GEOID_SEPARATION_M, abs=1e-3)
    # the baro starts near the GNSS height (its offset removed over the first minute)
    d = streams.baro.h - streams.gnss.h
    assert abs(np.mean(d[streams.gnss.t < 60])) < 0.2 and np.all(np.isfinite(d))


@pytest.mark.slow
def test_imu_csv_reads_like_the_ulog(logs):
    path, _ = logs["old"]
    a, _ = read_imu_log(path, "ulog")
    b, _ = read_imu_log(logs["csv"], "imu-csv")
    assert detect_format(logs["csv"]) == "imu-csv" and detect_format(path) == "ulog"
    n = min(len(a.imu.t), len(b.imu.t))
    # the CSV holds rate samples (trapezoid), the ULog interval means: the same motion
    d_th = np.abs(a.imu.dtheta[10 : n - 10] - b.imu.dtheta[10 : n - 10]).max()
    assert d_th < 2e-6
    assert np.abs(a.imu.dvel[10 : n - 10] - b.imu.dvel[10 : n - 10]).max() < 2e-3
    assert b.metadata["run"]["format"] == "imu-csv"


def test_filter_on_the_ulog_follows_the_autopilot(logs):
    path, _ = logs["new"]
    streams, _ = read_imu_log(path, "ulog")
    res = run_filter(streams, load_profile("navigation"), FilterConfig())
    rms = rms_with_gnss(res)
    assert np.all(rms["position"] < 0.5) and np.all(rms["velocity"] < 0.05)
    assert np.degrees(rms["attitude"][0]) < 0.2
    assert np.all(np.isnan(res.filt.truth[:, 9:]))  # instrument errors: no truth
    assert res.properties["alignment"]["alignment_s"] == 0.0  # starts airborne


@pytest.mark.slow
def test_replay_ingest_and_run_a_ulog(logs, tmp_path, capsys):
    path, _ = logs["old"]
    mcap, rrd = tmp_path / "log.mcap", tmp_path / "log.rrd"
    assert main(["ingest", str(path), "-o", str(mcap), "--quiet"]) == 0
    assert read_mcap(mcap).metadata["run"]["format"] == "ulog"
    args = ["run", str(mcap), "-o", str(rrd), "--outage", "60s", "--quiet"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "does not start at rest" in err and "outage" in err and rrd.exists()
    assert not list(tmp_path.glob(".*.tmp")) and not list(path.parent.glob("*.mcap"))


# ---------------------------------------------------------------------------------------------
# failing well


def error_of(func, *args) -> str:
    with pytest.raises(InputError) as info:
        func(*args)
    msg = str(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_not_a_ulog(tmp_path, logs):
    text = tmp_path / "flight.ulg"
    text.write_text("time_s,lat_deg\n0,1\n")
    msg = error_of(read_ulog, text)
    assert "flight.ulg" in msg and "not a PX4 ULog" in msg and "--format" in msg
    missing = error_of(read_ulog, tmp_path / "nosuch.ulg")
    assert "does not exist" in missing
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(logs["old"][0].read_bytes()[:300])
    assert "no IMU data" in error_of(read_ulog, cut)


def test_truncated_ulog_reads_up_to_the_cut(tmp_path, logs):
    data = logs["old"][0].read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: int(len(data) * 0.6) + 7])  # mid-message
    streams, _ = read_imu_log(cut, "ulog")
    assert 100.0 < streams.duration < 160.0


def test_no_gnss_at_all(tmp_path):
    log = synthetic_log(tmp_path / "nogps.ulg", window=(400.0, 430.0), gnss=False)
    msg = error_of(read_ulog, tmp_path / "nogps.ulg")
    assert "no GNSS at all" in msg and "vehicle_gps_position" in msg
    synthetic_log(tmp_path / "nofix.ulg", window=(400.0, 430.0), gnss_fix_type=2, traj=log.traj)
    assert "3-D fix" in error_of(read_ulog, tmp_path / "nofix.ulg")


def test_airborne_without_reference_attitude_is_refused(tmp_path):
    synthetic_log(tmp_path / "noref.ulg", window=(400.0, 430.0), reference=False)
    raw = read_ulog(tmp_path / "noref.ulg")
    msg = error_of(log_to_streams, raw)
    assert "no attitude, position or velocity estimate" in msg and "at rest" in msg


def test_no_reference_at_rest_aligns(tmp_path):
    synthetic_log(tmp_path / "rest.ulg", window=(0.0, 130.0), reference=False)
    streams, _ = read_imu_log(tmp_path / "rest.ulg", "ulog")
    assert np.all(np.isnan(streams.truth.euler))
    res = run_filter(streams, load_profile("navigation"), FilterConfig())
    assert res.properties["alignment"]["alignment_s"] > 60.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda r: setattr(r.gyro, "value", np.degrees(r.gyro.value) + 1.0), "deg/s"),
        (lambda r: setattr(r.accel, "value", r.accel.value / 9.81), "unit is probably g"),
        (lambda r: setattr(r.accel, "value", -r.accel.value), "not forward-right-down"),
        (lambda r: setattr(r.gyro, "t", np.r_[r.gyro.t[:100], r.gyro.t[200:]]), "no samples"),
    ],
    ids=["gyro-deg", "accel-g", "accel-axes", "dropout"],
)
def test_sensor_mistakes(logs, change, fragment):
    raw = read_ulog(logs["old"][0])
    if fragment == "no samples":  # a 0.5 s dropout: drop the values with the times
        raw.gyro.value = np.r_[raw.gyro.value[:100], raw.gyro.value[200:]]
    change(raw)
    assert fragment in error_of(log_to_streams, raw)


@pytest.mark.slow
def test_imu_csv_mistakes(tmp_path, logs):
    good = logs["csv"].read_text().splitlines()
    header = good[0].split(",")

    def variant(name: str, lines: list[str]) -> str:
        p = tmp_path / name
        p.write_text("\n".join(lines) + "\n")
        return error_of(read_imu_csv, p)

    col = header.index("lat_deg")
    no_gnss = [good[0]] + [ln for ln in good[1:] if ln.split(",")[col] == ""]
    assert "no GNSS at all" in variant("nognss.csv", no_gnss)
    bad = list(good)
    cells = bad[5].split(",")
    cells[header.index("gyro_x_radps")] = "x1"
    bad[5] = ",".join(cells)
    msg = variant("cell.csv", bad)
    assert "line 6" in msg and "gyro_x_radps" in msg and "'x1'" in msg
    swapped = [good[0], *good[1:], good[3]]  # an IMU row again at the end: time goes back
    assert "does not increase" in variant("back.csv", swapped)
    dropped = [",".join(c for i, c in enumerate(ln.split(",")) if i != 1) for ln in good]
    assert "lacks the column" in variant("cols.csv", dropped)


def test_unknown_layout_field_is_named(tmp_path):
    t = np.arange(1, 200, dtype=np.uint64) * 5000
    topics = [
        Topic("sensor_combined", [("uint64_t", "timestamp"), ("float[3]", "gyro")],
              {"timestamp": t, "gyro": np.zeros((len(t), 3))}),
    ]  # fmt: skip
    write_ulog(tmp_path / "odd.ulg", topics)
    msg = error_of(read_ulog, tmp_path / "odd.ulg")
    assert "sensor_combined lacks" in msg and "gyro_rad[0]" in msg


# ---------------------------------------------------------------------------------------------
# angles and projection: properties


def unit_vector(lat, lon) -> np.ndarray:
    """(..., 3) earth-centred unit vectors of latitude and longitude (rad) on the sphere."""
    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)


def offset_on_sphere(lat, lon, ref_lat, ref_lon) -> tuple[np.ndarray, np.ndarray]:
    """The azimuthal-equidistant (north, east) m of a point from a reference, by spherical
    trigonometry written here (arc by atan2 of the cross and dot products, direction in the
    reference's north/east plane; north along the reference meridian, also at a pole)."""
    p0, p1 = unit_vector(ref_lat, ref_lon), unit_vector(lat, lon)
    north0 = np.array([-math.sin(ref_lat) * math.cos(ref_lon),
                       -math.sin(ref_lat) * math.sin(ref_lon), math.cos(ref_lat)])  # fmt: skip
    east0 = np.array([-math.sin(ref_lon), math.cos(ref_lon), 0.0])
    arc = np.arctan2(np.linalg.norm(np.cross(p0, p1), axis=-1), p1 @ p0)
    d_n, d_e = p1 @ north0, p1 @ east0
    length = np.hypot(d_n, d_e)  # sin(arc): the direction's length in the tangent plane
    scale = arc / np.where(length > 0, length, 1.0)
    return scale * d_n * PX4_EARTH_RADIUS_M, scale * d_e * PX4_EARTH_RADIUS_M


def check_inverse_projection(ref_lat_deg, ref_lon_deg, north, east) -> None:
    """local -> geodetic, then back by :func:`offset_on_sphere`: the same offset (0.1 mm on
    up to 50 km); the result's latitude and longitude in range."""
    ref_lat, ref_lon = math.radians(ref_lat_deg), math.radians(ref_lon_deg)
    la, lo = local_to_geodetic(np.array([north]), np.array([east]), ref_lat, ref_lon)
    assert -math.pi <= lo[0] <= math.pi and -math.pi / 2 <= la[0] <= math.pi / 2
    n2, e2 = offset_on_sphere(la, lo, ref_lat, ref_lon)
    assert math.hypot(n2[0] - north, e2[0] - east) < 1e-4


POLAR_LATITUDES = st.one_of(st.sampled_from([-90.0, -89.9999, -89.78, 89.78, 89.9999, 90.0]),
                            st.floats(-90.0, 90.0))  # fmt: skip
ANTIMERIDIAN = st.one_of(st.sampled_from([-180.0, -179.9999, 179.9999, 180.0, 0.0]),
                         st.floats(-180.0, 180.0))  # fmt: skip
OFFSETS = st.floats(-50e3, 50e3)


@settings(max_examples=100, deadline=None)
@given(lat=POLAR_LATITUDES, lon=ANTIMERIDIAN, north=OFFSETS, east=OFFSETS)
def test_inverse_projection_at_the_poles_and_the_antimeridian(lat, lon, north, east):
    check_inverse_projection(lat, lon, north, east)


@pytest.mark.slow
@settings(max_examples=3000, deadline=None, derandomize=False)
@given(lat=POLAR_LATITUDES, lon=ANTIMERIDIAN, north=OFFSETS, east=OFFSETS)
def test_inverse_projection_large_random_run(lat, lon, north, east):
    """The same property on a larger random sample (the slow tests; CI's default run is
    derandomised, tests/conftest.py)."""
    check_inverse_projection(lat, lon, north, east)


@pytest.mark.parametrize("d_lat", [-0.25, 0.25])
@pytest.mark.parametrize("lat", [-89.78, 89.78, -90.0, 90.0])
def test_inverse_projection_next_to_the_pole_is_exact(lat, d_lat):
    """The case that made the old round trip 9.5 cm off (-89.78 deg, d_lat -0.25 deg: the point
    is the pole itself, where asin lost 1e-8 rad), and the poles as references: closed forms."""
    ref_lat = math.radians(lat)
    target = float(np.clip(ref_lat + math.radians(d_lat), -math.pi / 2, math.pi / 2))
    north = (target - ref_lat) * PX4_EARTH_RADIUS_M
    la, _ = local_to_geodetic(np.array([north]), np.array([0.0]), ref_lat, math.radians(179.9999))
    assert abs(la[0] - target) * PX4_EARTH_RADIUS_M < 1e-6
    # from a pole, "north" runs along the reference meridian: 1 km of it from the north pole
    # reaches latitude 90 deg - 1 km / R on the opposite meridian (PX4's convention)
    la, lo = local_to_geodetic(np.array([1000.0]), np.array([0.0]), math.pi / 2, 0.3)
    assert la[0] == pytest.approx(math.pi / 2 - 1000.0 / PX4_EARTH_RADIUS_M, abs=1e-15)
    assert lo[0] == pytest.approx(0.3 - math.pi, abs=1e-12)


@settings(max_examples=80, deadline=None)
@given(
    psi=st.floats(0.0, 2 * math.pi, exclude_max=True),
    theta=st.floats(-1.55, 1.55),
    gamma=st.floats(-math.pi, math.pi),
)
def test_attitude_quaternion_means_our_angles(psi, theta, gamma):
    """PX4's body(FRD)-to-NED quaternion of (psi, theta, gamma) is our C_nb through frames."""
    q = quaternion_from_euler(np.array([psi, theta, gamma]))
    w, x, y, z = q
    c_ned_frd = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    c_nb = frames.T_NED2NHE @ c_ned_frd @ frames.T_XYZ2FRD
    np.testing.assert_allclose(c_nb, euler2mat([psi, theta, gamma]), atol=1e-12)
    back = euler_from_quaternion(q)
    # heading and roll are angles on a circle: a roll of -pi comes back as +pi, the same attitude
    assert np.angle(np.exp(1j * (back[0] - psi))) == pytest.approx(0.0, abs=1e-9)
    assert back[1] == pytest.approx(theta, abs=1e-8)
    assert np.angle(np.exp(1j * (back[2] - gamma))) == pytest.approx(0.0, abs=1e-8)
