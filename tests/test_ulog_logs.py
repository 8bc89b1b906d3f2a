"""Real and awkward IMU + GNSS logs through ``replay run``, in process: PX4's own two sample
logs as they are (``../shared/data/ulog``), and logs of our own writer (tests/fixtures_ulog.py)
that are short, at rest, with few fixes, truncated, damaged, with several IMUs, or a CSV of two
rows. Each must end in exit 0 with a recording, or exit 2 with one paragraph and nothing left
behind; never a traceback."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np
import pytest

from fusion import earth
from fusion.alignment import (
    MIN_ALIGNMENT_S,
    earth_rate_resolved,
    rest_at_start,
    stationary_end,
)
from fusion.streams import GnssStream
from ingest.ulog import read_imu_log, read_ulog
from replay.cli import main
from tests.fixtures_ulog import (
    US_PER_S,
    Topic,
    flight_trajectory,
    imu_csv_from_log,
    synthetic_log,
    write_ulog,
)

SHARED_ULOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "ulog"
SAMPLE = SHARED_ULOG / "sample.ulg"
EVENTS = SHARED_ULOG / "sample_px4_events.ulg"
needs_shared = pytest.mark.skipif(
    not SAMPLE.exists() or not EVENTS.exists(),
    reason=f"PX4's sample logs are not at {SHARED_ULOG} (the shared/ folder beside the clone)",
)


@pytest.fixture(scope="module")
def traj():
    """The motion of every log of our own: 60 s at rest, then the take-off run and flight."""
    return flight_trajectory(900.0, 60.0)


def replay(path: Path, tmp_path: Path, capsys, *extra: str) -> tuple[int, str, Path]:
    """``replay run PATH --imu mems`` in process; (exit status, stderr, the recording path).
    Exit 2 must come with one paragraph and no output, exit 0 with the recording."""
    out = tmp_path / (path.stem + ".rrd")
    code = main(["run", str(path), "--imu", "mems", "-o", str(out), "--quiet", *extra])
    err = capsys.readouterr().err
    assert code in (0, 2), err
    assert "Traceback" not in err
    if code == 2:
        refusal = [line for line in err.splitlines() if line.startswith("replay:")]
        assert len(refusal) == 1, err
        assert not out.exists()
    else:
        assert out.exists() and out.stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp"))
    return code, err, out


# ---------------------------------------------------------------------------------------------
# PX4's own logs


@needs_shared
def test_px4_sample_without_gnss_is_refused_in_one_paragraph(tmp_path, capsys):
    code, err, _ = replay(SAMPLE, tmp_path, capsys)
    assert code == 2
    assert "no GNSS at all" in err and "vehicle_gps_position" in err


@needs_shared
def test_px4_events_sample_replays(tmp_path, capsys):
    """31 s of SITL, mostly on the ground: sensor_combined at 250 Hz (vehicle_imu is logged at
    2 Hz, 4 ms each), vehicle_gps_position with timestamp_sample left 0 and 423 3-D fixes."""
    code, err, out = replay(EVENTS, tmp_path, capsys)
    assert code == 0, err
    assert "using sensor_combined" in err and "vehicle_imu (2 Hz" in err
    # too little turning to check the gyro's unit, too short to tell whether it is at rest
    assert "not checked" in err and "cannot be told" in err
    streams, _ = read_imu_log(EVENTS, "ulog")
    assert len(streams.gnss.t) > 300
    assert np.isfinite(streams.truth.lat).all() and np.isfinite(streams.truth.euler).all()
    run = streams.metadata["run"]
    # time_utc_usec of this SITL log equals its timestamp: UTC 2024-03-18, 14:49 and after
    start = dt.datetime.fromtimestamp(run["utc_start_unix_s"], tz=dt.UTC)
    assert start.date() == dt.date(2024, 3, 18)
    assert run["utc_start"].startswith("2024-03-18T")
    assert run["utc_start_unix_s"] == pytest.approx(run["t0_in_file_s"], abs=1e-3)


@needs_shared
def test_px4_events_sample_ingests_to_mcap_with_its_utc_start(tmp_path, capsys):
    from ingest.mcap_read import read_mcap

    mcap = tmp_path / "events.mcap"
    assert main(["ingest", str(EVENTS), "-o", str(mcap), "--quiet"]) == 0
    capsys.readouterr()
    run = read_mcap(mcap).metadata["run"]
    assert run["format"] == "ulog" and run["utc_start"].startswith("2024-03-18T14:49")
    code, err, _ = replay(mcap, tmp_path, capsys)
    assert code == 0, err


# ---------------------------------------------------------------------------------------------
# the stationary test and gyrocompassing on their own


def gnss_at_rest(count: int, rate_hz: float, sigma_vel: float = 0.05) -> GnssStream:
    n = count
    return GnssStream(
        t=np.arange(n) / rate_hz,
        lat=np.full(n, 0.9),
        lon=np.full(n, 0.7),
        h=np.full(n, 100.0),
        v_n=np.zeros((n, 3)),
        sigma_pos=np.ones((n, 3)),
        sigma_vel=np.full((n, 3), sigma_vel),
    )


@pytest.mark.parametrize(("count", "rate_hz"), [(1, 1.0), (2, 20.0), (19, 20.0), (19, 1.7)])
def test_stationary_test_on_too_few_fixes_decides_nothing(count, rate_hz):
    """19 fixes at 20 Hz at rest made stationary_end index past its array (IndexError)."""
    rest = rest_at_start(gnss_at_rest(count, rate_hz))
    assert rest.end_s == 0.0 and not rest.decided and rest.why
    assert stationary_end(gnss_at_rest(count, rate_hz)) == 0.0


def test_stationary_test_at_rest_long_enough():
    rest = rest_at_start(gnss_at_rest(200, 1.0))
    # 200 s at rest: the last 10 s window's start less the margin, 199 - 9 - 10 s
    assert rest.decided and rest.end_s == pytest.approx(180.0)
    assert rest.end_s >= MIN_ALIGNMENT_S


def test_stationary_test_with_a_noisy_receiver_says_why():
    g = gnss_at_rest(200, 1.0, sigma_vel=0.5)
    g.v_n[:] = np.random.default_rng(0).normal(0.0, 0.5, (200, 3))  # |v| ~ 0.8 m/s of noise
    rest = rest_at_start(g)
    assert rest.end_s == 0.0 and not rest.decided and "noise" in rest.why


@pytest.mark.parametrize(("drift_dph", "resolved"), [(0.0, True), (0.5, True), (20.0, False)])
def test_gyrocompassing_needs_the_earth_rate(drift_dph, resolved):
    """At rest, level, heading north, 60 deg N: the gyros sense (W cos phi, W sin phi, 0) in
    body axes X north, Y up, Z east; a drift of 20 deg/h (MEMS) hides the Earth's 15 deg/h."""
    lat, steps, dt_s = math.radians(60.0), 6000, 0.01
    w = np.array([earth.RATE * math.cos(lat), earth.RATE * math.sin(lat), 0.0])
    w = w + math.radians(drift_dph) / 3600.0 / math.sqrt(3.0)
    f = np.array([0.0, 9.81, 0.0])
    dtheta, dvel = np.tile(w * dt_s, (steps, 1)), np.tile(f * dt_s, (steps, 1))
    why = earth_rate_resolved(dtheta, dvel, steps * dt_s, lat)
    assert (why == "") is resolved
    if not resolved:
        assert "cannot find north" in why and "deg/h" in why


# ---------------------------------------------------------------------------------------------
# logs of our own


def test_short_log_replays(traj, tmp_path, capsys):
    """10.8 s in flight, 22 fixes at 2 Hz: replayed from the autopilot's estimate."""
    synthetic_log(tmp_path / "short.ulg", window=(400.0, 410.8), gnss_hz=2, traj=traj)
    code, err, _ = replay(tmp_path / "short.ulg", tmp_path, capsys)
    assert code == 0, err
    assert "cannot be told" in err


def test_short_log_at_rest_with_fast_gnss_replays(traj, tmp_path, capsys):
    """At rest, 19 fixes at 20 Hz within 1 s (the IndexError of stationary_end)."""
    synthetic_log(tmp_path / "rest19.ulg", window=(5.0, 6.0), gnss_hz=20, traj=traj)
    code, err, _ = replay(tmp_path / "rest19.ulg", tmp_path, capsys)
    assert code == 0, err


def test_log_at_rest_is_not_refused_on_its_noise(traj, tmp_path, capsys):
    """6.5 s at rest, the autopilot's attitude jittering by 0.015 rad: its windows "turn" by the
    jitter alone, 0.05 rad in all, too little to judge the gyro's unit on (without the
    threshold it is refused as 'the gyro turns 0.003 times as much'); the gyro's increments
    are the motion's."""
    log = synthetic_log(tmp_path / "rest.ulg", window=(5.0, 11.5), traj=traj,
                        attitude_noise_rad=0.015)  # fmt: skip
    code, err, _ = replay(tmp_path / "rest.ulg", tmp_path, capsys)
    assert code == 0, err
    assert "gyro's unit is not checked" in err
    streams, _ = read_imu_log(tmp_path / "rest.ulg", "ulog")
    dth, _ = traj.increments(log.grid(streams))
    assert np.max(np.abs(streams.imu.dtheta - dth)) < 2e-8


def test_deg_per_s_gyro_is_still_refused_where_the_log_turns(traj, tmp_path):
    """The unit check keeps deciding on a log that turns (the 90 deg turn of the flight)."""
    from foundation.errors import InputError
    from ingest.log_streams import log_to_streams

    synthetic_log(tmp_path / "turn.ulg", window=(440.0, 560.0), traj=traj)
    raw = read_ulog(tmp_path / "turn.ulg")
    raw.gyro.value = np.degrees(raw.gyro.value)
    with pytest.raises(InputError, match="deg/s read as rad/s"):
        log_to_streams(raw)


@pytest.mark.parametrize(("window", "code"), [((400.0, 400.9), 2), ((400.0, 401.5), 0)])
def test_few_fixes(traj, tmp_path, capsys, window, code):
    """One fix is refused; two are enough to replay."""
    synthetic_log(tmp_path / "few.ulg", window=window, gnss_hz=1, traj=traj)
    got, err, _ = replay(tmp_path / "few.ulg", tmp_path, capsys)
    assert got == code, err
    if code == 2:
        assert "GNSS fix" in err


@pytest.mark.slow
@pytest.mark.parametrize("share", [0.0005, 0.01, 0.1, 0.35, 0.6, 0.97])
def test_truncated_log(traj, tmp_path, capsys, share):
    """Cut anywhere (in the definitions, mid-message, near the end): exit 0 or one paragraph."""
    synthetic_log(tmp_path / "whole.ulg", window=(400.0, 440.0), traj=traj)
    data = (tmp_path / "whole.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: max(int(len(data) * share), 1) + 3])
    code, err, _ = replay(cut, tmp_path, capsys)
    if share >= 0.35:
        assert code == 0, err


def damaged_copy(path: Path, seed: int, count: int) -> Path:
    """``path`` with ``count`` bytes overwritten at random (seeded) after the definitions, as
    ``damaged.ulg`` beside it."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    for k in rng.integers(2000, len(data), count):
        data[k] = int(rng.integers(0, 256))
    out = path.with_name("damaged.ulg")
    out.write_bytes(bytes(data))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_damaged_log(traj, tmp_path, capsys, seed):
    """Bytes overwritten at random: exit 0 or one paragraph."""
    synthetic_log(tmp_path / "whole.ulg", window=(400.0, 440.0), traj=traj)
    replay(damaged_copy(tmp_path / "whole.ulg", seed, 100), tmp_path, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_damaged_values_are_dropped(traj, tmp_path, seed):
    """What a damaged log keeps is the intact log's to within the spike floors: no GNSS
    velocity 60 m/s off (one such fix turned a replay's heading by 80 deg), no reference
    position 1e12 rad off; and at most 5 % of the fixes read are dropped as spikes."""
    from ingest.ulog import SPIKE_FLOOR_M, SPIKE_FLOOR_MPS

    synthetic_log(tmp_path / "whole.ulg", window=(400.0, 460.0), traj=traj)
    intact = read_ulog(tmp_path / "whole.ulg")
    damaged = read_ulog(damaged_copy(tmp_path / "whole.ulg", seed, 200))

    def common(t_a, t_b):
        k = np.clip(np.searchsorted(t_a, t_b), 0, len(t_a) - 1)
        same = t_a[k] == t_b
        return k[same], same

    k, same = common(intact.gnss_t, damaged.gnss_t)
    spiky = [w for w in damaged.warnings if "GNSS fixes of" in w and "damaged values" in w]
    dropped = int(spiky[0].split("dropped ")[1].split()[0]) if spiky else 0
    assert dropped <= 0.05 * len(damaged.gnss_t)  # the rest is lost to the damage itself
    d_v = np.abs(damaged.gnss_v[same] - intact.gnss_v[k])
    assert d_v.max() < SPIKE_FLOOR_MPS
    m, _ = earth.principal_radii(intact.gnss_lat[k])
    assert np.max(np.abs(damaged.gnss_lat[same] - intact.gnss_lat[k]) * m) < SPIKE_FLOOR_M
    t_i, t_d = intact.ref_pos[0], damaged.ref_pos[0]
    k, same = common(t_i, t_d)
    assert np.max(np.abs(damaged.ref_pos[1][same] - intact.ref_pos[1][k])) * 6.4e6 < SPIKE_FLOOR_M
    assert np.max(np.abs(damaged.ref_pos[3][same] - intact.ref_pos[3][k])) < SPIKE_FLOOR_M


def test_several_imu_instances_the_selected_one_is_used(traj, tmp_path):
    """Three vehicle_imu instances; sensor_selection names the last (the others read 1 % high):
    its increments are the motion's, and the warning says which one was used."""
    log = synthetic_log(tmp_path / "imus.ulg", window=(400.0, 430.0), layout="v1.14",
                        traj=traj, imu_instances=3)  # fmt: skip
    streams, report = read_imu_log(tmp_path / "imus.ulg", "ulog")
    assert "vehicle_imu instance 2" in streams.metadata["log"]["imu"]
    said = [w for w in report.warnings if "3 IMU topics" in w]
    assert len(said) == 1 and "using vehicle_imu instance 2" in said[0]
    assert "sensor_selection" in said[0]
    dth, _ = traj.increments(log.grid(streams))
    assert np.max(np.abs(streams.imu.dtheta - dth)) < 2e-8


def test_imu_logged_below_its_rate_is_refused(tmp_path, capsys):
    """A vehicle_imu at 2 Hz, each message 4 ms of integral: a strapdown cannot run on it."""
    t = np.arange(1, 40, dtype=np.uint64) * 500_000
    n = len(t)
    topics = [
        Topic(
            "vehicle_imu",
            [
                ("uint64_t", "timestamp"),
                ("float[3]", "delta_angle"),
                ("float[3]", "delta_velocity"),
                ("uint16_t", "delta_angle_dt"),
                ("uint16_t", "delta_velocity_dt"),
            ],  # fmt: skip
            {
                "timestamp": t,
                "delta_angle": np.zeros((n, 3)),
                "delta_velocity": np.tile([0.0, 0.0, -9.81 * 0.004], (n, 1)),
                "delta_angle_dt": np.full(n, 4000),
                "delta_velocity_dt": np.full(n, 4000),
            },
        )
    ]
    write_ulog(tmp_path / "slow.ulg", topics)
    code, err, _ = replay(tmp_path / "slow.ulg", tmp_path, capsys)
    assert code == 2 and "logged at 2 Hz" in err


def test_sensor_gps_without_sample_times_and_utc(traj, tmp_path):
    """sensor_gps whose timestamp_sample is 0 (the fixes are read at their timestamp, not as one
    repeated fix), and the UTC start from time_utc_usec."""
    offset_us = 1_700_000_000 * US_PER_S
    log = synthetic_log(tmp_path / "gps.ulg", window=(400.0, 430.0), layout="v1.14", traj=traj,
                        gnss_sample_zero=True, utc_offset_us=offset_us)  # fmt: skip
    streams, _ = read_imu_log(tmp_path / "gps.ulg", "ulog")
    assert len(streams.gnss.t) >= len(log.gnss_t) - 2
    run = streams.metadata["run"]
    # without timestamp_sample each fix is on the log's clock when published, 40 ms after its
    # UTC time_utc_usec: UTC reads the log's clock plus the offset less those 40 ms
    assert run["utc_start_unix_s"] == pytest.approx(run["t0_in_file_s"] + 1.7e9 - 0.04, abs=1e-6)
    expected = dt.datetime.fromtimestamp(run["utc_start_unix_s"], tz=dt.UTC)
    assert run["utc_start"] == expected.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def test_unix_time_csv_gives_the_utc_start(traj, tmp_path):
    log = synthetic_log(tmp_path / "a.ulg", window=(400.0, 420.0), traj=traj)
    csv = imu_csv_from_log(log, tmp_path / "plain.csv")
    lines = csv.read_text().splitlines()
    unix = tmp_path / "unix.csv"
    shifted = [lines[0]]
    for line in lines[1:]:
        head, _, rest = line.partition(",")
        shifted.append(f"{float(head) + 1.6e9:.6f},{rest}")
    unix.write_text("\n".join(shifted) + "\n")
    plain, _ = read_imu_log(csv, "imu-csv")
    assert "utc_start" not in plain.metadata["run"]
    streams, _ = read_imu_log(unix, "imu-csv")
    run = streams.metadata["run"]
    assert run["utc_start_unix_s"] == pytest.approx(run["t0_in_file_s"], abs=1e-6)
    assert run["utc_start"].startswith("2020-09-13T")  # unix 1.6e9 + 400 s


@pytest.mark.slow
def test_at_rest_with_drifting_gyros_takes_the_autopilots_heading(traj, tmp_path, capsys):
    """90 s at rest with gyros drifting 0.002 rad/s (400 deg/h): they cannot find north, so the
    heading is the autopilot's (levelling from the accelerometers), said in a warning."""
    synthetic_log(tmp_path / "mems.ulg", window=(0.0, 90.0), traj=traj, gyro_drift_rps=0.002)
    code, err, _ = replay(tmp_path / "mems.ulg", tmp_path, capsys)
    assert code == 0 and "heading comes from the autopilot's attitude" in err
    streams, _ = read_imu_log(tmp_path / "mems.ulg", "ulog")
    start = streams.metadata["log"]["start"]
    assert start["kind"] == "stationary alignment" and start["heading"] == "autopilot attitude"
    synthetic_log(tmp_path / "nav.ulg", window=(0.0, 90.0), traj=traj)
    streams, _ = read_imu_log(tmp_path / "nav.ulg", "ulog")
    assert streams.metadata["log"]["start"]["heading"] == "gyrocompassing"


def test_at_rest_without_attitude_and_drifting_gyros_is_refused(traj, tmp_path, capsys):
    """90 s at rest, no autopilot estimate, gyros drifting 0.002 rad/s (400 deg/h, MEMS):
    gyrocompassing cannot find north, so there is no heading to start from."""
    synthetic_log(tmp_path / "mems.ulg", window=(0.0, 90.0), traj=traj, reference=False,
                  gyro_drift_rps=0.002)  # fmt: skip
    code, err, _ = replay(tmp_path / "mems.ulg", tmp_path, capsys)
    assert code == 2 and "cannot find north" in err and "vehicle_attitude" in err


@pytest.mark.parametrize("rows", [2, 12])
def test_tiny_imu_csv(tmp_path, capsys, rows):
    """A CSV of 2 rows (IMU and fix on each), and of 12 IMU rows with 2 fixes (it reached the
    filter and crashed in stationary_end): one paragraph each."""
    header = "time_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,accel_x_mps2,accel_y_mps2," \
        "accel_z_mps2,lat_deg,lon_deg,alt_m,vn_mps,ve_mps,vd_mps"  # fmt: skip
    body = []
    for i in range(rows):
        fix = "51.5,39.2,180.0,0.0,0.0,0.0" if i in (0, rows - 1) else ",,,,,"
        body.append(f"{i * 0.01:.2f},0.0001,0.0,0.00005,0.01,0.02,-9.81,{fix}")
    path = tmp_path / "tiny.csv"
    path.write_text("\n".join([header, *body]) + "\n")
    code, err, _ = replay(path, tmp_path, capsys)
    assert code == 2


def test_at_rest_without_attitude_needs_a_profile_that_finds_north(traj, tmp_path, capsys):
    """90 s at rest, no autopilot estimate, gyros as exact as the motion: replayed with the
    navigation profile (it gyrocompasses), refused with --imu mems, whose 20 deg/h model
    cannot find north and has no recorded heading to fall back on (a NaN run before)."""
    synthetic_log(tmp_path / "rest.ulg", window=(0.0, 90.0), traj=traj, reference=False)
    code, err, _ = replay(tmp_path / "rest.ulg", tmp_path, capsys)
    assert code == 2 and "no heading to start from" in err and "'mems'" in err
    out = tmp_path / "nav.rrd"
    assert main(["run", str(tmp_path / "rest.ulg"), "-o", str(out), "--quiet"]) == 0
    assert out.exists()
