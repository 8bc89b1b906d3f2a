"""The reconstruction stage (ingest.reconstruction): each acceptance item of issue 12.

References are outside the code under test: injected noise of known sigma, a synthetic flight
whose truth is known in closed form (a zero-g parabola, a turning climb), channels corrupted in
known places, and the real ADS-B sample against the envelope of a transport aircraft (the
shared independent check ../shared/checks/envelope.py measures the same from the MCAP; its
numbers are in the README).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from foundation.errors import InputError
from foundation.units import STANDARD_GRAVITY
from fusion import earth
from fusion.profile import TRANSPORT, Envelope, load_profile
from ingest.consistency import local_channels
from ingest.envelope import Figures, verdict
from ingest.pipeline import IngestReport, build_streams, fit_motion
from ingest.reconstruction import estimate_noise, reconstruct
from ingest.telemetry import read_telemetry
from ingest.trajectory import FitSettings, fit_trajectory
from tests.conftest import BUNDLED, synthetic_flight

TRACK = Path(__file__).parent / "data" / "belevingsvlucht.csv"
KT, FT, FPM = 1852.0 / 3600.0, 0.3048, 0.3048 / 60.0
SIGMA_ATT_RAD = math.radians(0.1)


def canonical_adsb(path: Path) -> Path:
    """The ADS-B sample in canonical columns and SI units, velocity from ground speed and
    track, no attitude and no noise hint (what a user without a column map would write)."""
    d = pd.read_csv(TRACK)
    trk, gs = np.radians(d.track), d.groundspeed * KT
    pd.DataFrame(
        {
            "time_s": d.time,
            "lat_deg": d.lat,
            "lon_deg": d.lon,
            "alt_m": d.altitude * FT,
            "vn_mps": gs * np.cos(trk),
            "vu_mps": d.vertical_rate * FPM,
            "ve_mps": gs * np.sin(trk),
        }
    ).to_csv(path, index=False)
    return path


def report_of(tel) -> IngestReport:
    return IngestReport(duration_s=float(tel.t[-1]), samples_in=len(tel), steps=0)


# ---------------------------------------------------------------------------------------------
# a noisy track of our own: a turning climb, 3 m position and 0.3 m/s velocity noise


def own_track(seed: int = 3) -> pd.DataFrame:
    """An airborne track as a GPS logger or ADS-B would give it: positions with 3 m noise,
    ground speed, track and vertical speed with 0.3 m/s (and its angle) of noise, 1 Hz."""
    df = synthetic_flight(duration=1200.0, stationary=0.0)
    df = df[df.time_s >= 300.0].reset_index(drop=True)  # moving from here on
    rng = np.random.default_rng(seed)
    n = len(df)
    lat = np.radians(df.lat_deg.to_numpy())
    m, nr = earth.principal_radii(lat)
    gs = np.hypot(df.vn_mps, df.ve_mps).to_numpy()
    return pd.DataFrame(
        {
            "time_s": df.time_s,
            "lat_deg": df.lat_deg + np.degrees(rng.normal(0, 3.0, n) / (m + df.alt_m)),
            "lon_deg": df.lon_deg
            + np.degrees(rng.normal(0, 3.0, n) / ((nr + df.alt_m) * np.cos(lat))),
            "alt_m": df.alt_m + rng.normal(0, 3.0, n),
            "gs_mps": gs + rng.normal(0, 0.3, n),
            "track_deg": np.degrees(np.arctan2(df.ve_mps, df.vn_mps)) % 360.0
            + np.degrees(rng.normal(0, 0.3, n) / gs),
            "vs_mps": df.vu_mps + rng.normal(0, 0.3, n),
        }
    )


def reconstructed(df: pd.DataFrame, tmp_path: Path, name: str):
    path = tmp_path / name
    df.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path)
    report = report_of(tel)
    traj = fit_motion(tel, FitSettings(), report)
    return tel, traj, report


def truth_distance(traj, truth: pd.DataFrame) -> float:
    """Largest horizontal distance (m) of the reconstruction from the noise-free track."""
    t = truth.time_s.to_numpy()
    mo = traj.at(t - t[0])
    lat, lon = np.radians(truth.lat_deg.to_numpy()), np.radians(truth.lon_deg.to_numpy())
    return float(np.max(np.hypot((mo.lat - lat) * 6.371e6, (mo.lon - lon) * 6.371e6 * np.cos(lat))))


def test_noisy_track_passes_without_false_alarms(tmp_path) -> None:
    df = own_track()
    _, _, report = reconstructed(df, tmp_path, "clean.csv")
    rec = report.reconstruction
    assert rec.masked == [] and rec.dropped == {}
    assert rec.verdict == "inside"


def test_contradicting_track_channel_is_dropped_with_a_warning(tmp_path) -> None:
    """The recorded track 100 deg off the direction the positions move, everywhere (as in the
    ADS-B track of the issue): the track is dropped, named, and the motion still follows the
    positions, with ground speed and vertical speed kept."""
    df = own_track()
    df["track_deg"] = (df.track_deg + 100.0) % 360.0
    tel, traj, report = reconstructed(df, tmp_path, "bad_track.csv")
    rec = report.reconstruction
    assert list(rec.dropped) == ["track"]
    assert any("recorded track contradicts the positions" in w for w in report.warnings)
    assert rec.verdict == "inside"
    truth = synthetic_flight(duration=1200.0, stationary=0.0)
    assert truth_distance(traj, truth[truth.time_s >= 300.0]) < 15.0  # 3 m noise, no velocity


def test_stale_repeats_are_masked_and_named(tmp_path) -> None:
    """Latitude and longitude held bit for bit for 6 s while the aircraft flies on at 230 m/s,
    and the height held for 4 s in the 10 m/s climb. A held sample is stale once the motion
    has moved it beyond the noise (4 sigma of the difference, 17 m): every held position, but
    the height only from its second held second on (10 m after one second is noise)."""
    df = own_track()
    hold = (df.time_s > 700) & (df.time_s <= 706)
    df.loc[hold, ["lat_deg", "lon_deg"]] = df.loc[df.time_s == 700, ["lat_deg", "lon_deg"]].values
    climb = (df.time_s > 500) & (df.time_s <= 504)
    df.loc[climb, "alt_m"] = float(df.loc[df.time_s == 500, "alt_m"].iloc[0])
    tel, traj, report = reconstructed(df, tmp_path, "stale.csv")
    rec = report.reconstruction
    found = {(m.channel, m.kind, m.span()) for m in rec.masked}
    t0 = 300.0  # the first sample's time
    assert ("latitude", "stale repeat", f"{701 - t0:.0f}-{706 - t0:.0f}") in found
    assert ("longitude", "stale repeat", f"{701 - t0:.0f}-{706 - t0:.0f}") in found
    assert ("height", "stale repeat", f"{502 - t0:.0f}-{504 - t0:.0f}") in found
    assert sum(m.samples for m in rec.masked) == 6 + 6 + 3  # nothing else
    assert any("latitude: masked 6 stale repeat samples" in w for w in report.warnings)
    truth = synthetic_flight(duration=1200.0, stationary=0.0)
    assert truth_distance(traj, truth[truth.time_s >= 300.0]) < 15.0
    assert rec.verdict == "inside"


def test_stale_velocity_in_a_turn_is_masked_and_named(tmp_path) -> None:
    """Ground speed, track and vertical speed held for 8 s in the turn (the receiver repeating
    its last velocity message) while the positions curve on: every held sample is masked as a
    stale repeat (those the positions' departure from the held straight line shows at once,
    the first two or three by the fit), the last fresh one at most as a jump, no position."""
    df = own_track()
    hold = (df.time_s > 425) & (df.time_s <= 433)
    df.loc[hold, ["gs_mps", "track_deg", "vs_mps"]] = df.loc[
        df.time_s == 425, ["gs_mps", "track_deg", "vs_mps"]
    ].values
    tel, traj, report = reconstructed(df, tmp_path, "stale_velocity.csv")
    rec = report.reconstruction
    t0 = 300.0
    stale = [m for m in rec.masked if m.kind == "stale repeat"]
    assert {m.channel for m in rec.masked} == {"horizontal velocity"}
    held = {t for m in stale for t in range(round(m.t0_s), round(m.t1_s) + 1)}
    assert held == set(range(round(426 - t0), round(433 - t0) + 1))
    assert all(425 - t0 <= m.t0_s for m in rec.masked if m.kind == "jump")
    assert sum(m.samples for m in rec.masked if m.kind == "jump") <= 1
    assert any(w.startswith("horizontal velocity: masked") for w in report.warnings)
    assert rec.verdict == "inside"


def test_position_jumps_are_masked_and_named(tmp_path) -> None:
    """One sample 600 m north of the track, three samples 400 m east of it."""
    df = own_track()
    lat0 = math.radians(float(df.lat_deg.iloc[0]))
    df.loc[df.time_s == 800, "lat_deg"] += math.degrees(600.0 / 6.37e6)
    east = (df.time_s >= 900) & (df.time_s <= 902)
    df.loc[east, "lon_deg"] += math.degrees(400.0 / (6.39e6 * math.cos(lat0)))
    tel, traj, report = reconstructed(df, tmp_path, "jumps.csv")
    rec = report.reconstruction
    found = {(m.channel, m.kind, m.span()) for m in rec.masked}
    assert ("latitude", "jump", "500") in found
    assert ("longitude", "jump", "600-602") in found
    assert sum(m.samples for m in rec.masked) == 4
    assert any("longitude: masked 3 jump samples" in w and "600-602" in w for w in report.warnings)
    truth = synthetic_flight(duration=1200.0, stationary=0.0)
    assert truth_distance(traj, truth[truth.time_s >= 300.0]) < 15.0
    assert rec.verdict == "inside"


def test_contradicting_heading_is_dropped_and_derived(tmp_path) -> None:
    """A recorded attitude whose heading is 90 deg off both the track and the positions'
    bearing (a magnetic/true or axis mix-up): the heading is dropped and derived from the
    track; pitch and roll, which agree, are kept."""
    truth = synthetic_flight(duration=1200.0, stationary=0.0)
    truth = truth[truth.time_s >= 300.0].reset_index(drop=True)
    df = own_track().assign(
        heading_deg=(truth.heading_deg + 90.0) % 360.0,
        pitch_deg=truth.pitch_deg,
        roll_deg=truth.roll_deg,
    )
    tel, traj, report = reconstructed(df, tmp_path, "bad_heading.csv")
    rec = report.reconstruction
    assert list(rec.dropped) == ["heading"] and rec.derived_attitude == ("heading",)
    psi = traj.at(tel.t).euler[:, 0]
    off = np.degrees(np.angle(np.exp(1j * (psi - np.radians(truth.heading_deg)))))
    assert np.max(np.abs(off)) < 2.0  # the track's direction, not the recorded heading
    assert rec.verdict == "inside"


def test_positions_that_contradict_everything_are_refused(tmp_path, capsys) -> None:
    """Positions moving twice as far and at right angles to what ground speed, track and the
    recorded heading (which agree with each other) say: nothing consistent remains."""
    df = own_track()
    lat0, lon0 = df.lat_deg.iloc[0], df.lon_deg.iloc[0]
    c = math.cos(math.radians(lat0))
    dn, de = df.lat_deg - lat0, (df.lon_deg - lon0) * c
    df["lat_deg"], df["lon_deg"] = lat0 - 2.0 * de, lon0 + 2.0 * dn / c  # rotated, doubled
    df["heading_deg"], df["pitch_deg"], df["roll_deg"] = df.track_deg, 0.0, 0.0
    path = tmp_path / "wrong_positions.csv"
    df.to_csv(path, index=False, float_format="%.10f")
    tel = read_telemetry(path)
    with pytest.raises(InputError, match="positions contradict every other channel"):
        fit_motion(tel, FitSettings(), report_of(tel))
    from replay.cli import main

    out = tmp_path / "wrong.mcap"
    assert main(["ingest", str(path), "-o", str(out)]) == 2  # one paragraph, no traceback
    assert "nothing consistent remains" in capsys.readouterr().err and not out.exists()


# ---------------------------------------------------------------------------------------------
# noise estimated from the data


@pytest.mark.parametrize("sigma_pos, sigma_vel", [(3.0, 0.5), (10.0, 0.5)])
def test_noise_estimates_within_a_quarter_of_the_injected_sigma(
    bundled_segment, sigma_pos, sigma_vel
) -> None:
    """The clean bundled flight (1 Hz recorder output, climb, orbit and cruise) with white
    noise of known sigma added to every position (m), velocity (m/s) and attitude channel
    (0.1 deg, a coarse recorder's)."""
    tel = read_telemetry(bundled_segment(1500.0, 5100.0))
    rng = np.random.default_rng(12)
    n = len(tel)
    m, nr = earth.principal_radii(tel.lat)
    noisy = dataclasses.replace(
        tel,
        lat=tel.lat + rng.normal(0, sigma_pos, n) / (m + tel.h),
        lon=tel.lon + rng.normal(0, sigma_pos, n) / ((nr + tel.h) * np.cos(tel.lat)),
        h=tel.h + rng.normal(0, sigma_pos, n),
        v_n=tel.v_n + rng.normal(0, sigma_vel, (n, 3)),
        euler=tel.euler + rng.normal(0, SIGMA_ATT_RAD, (n, 3)),
    )
    ch = local_channels(noisy.t, noisy.line, noisy.lat, noisy.lon, noisy.h, noisy.v_n, None)
    est = estimate_noise(noisy, ch)
    for name in ("latitude", "longitude", "height"):
        assert est[name] == pytest.approx(sigma_pos, rel=0.25), name
    for name in ("v_north", "v_east", "v_up"):
        assert est[name] == pytest.approx(sigma_vel, rel=0.25), name
    for name in ("heading", "pitch", "roll"):
        assert est[name] == pytest.approx(SIGMA_ATT_RAD, rel=0.25), name


def test_recorder_clean_noise_is_below_the_recorder_floor() -> None:
    """The bundled flight itself: its noise (quantisation, ~1 cm, 0.01 m/s) is estimated
    below the old fixed sigmas, which is why it is fitted exactly as before."""
    tel = read_telemetry(BUNDLED)
    ch = local_channels(tel.t, tel.line, tel.lat, tel.lon, tel.h, tel.v_n, tel.euler)
    est = estimate_noise(tel, ch)
    s = FitSettings()
    assert max(est["latitude"], est["longitude"], est["height"]) < s.sigma_pos_m
    assert max(est["v_north"], est["v_east"], est["v_up"]) < s.sigma_vel_mps


# ---------------------------------------------------------------------------------------------
# the smoother removes noise, not manoeuvres


def smoothstep3(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def parabola(path: Path, seed: int = 0, ramp: float = 3.0, plateau: float = 20.0):
    """A zero-g parabola as the aircraft flies it: thrust balancing drag (no specific force
    along the path, dV/dt = -g sin(gamma)), wings level, the load factor n normal to the path
    (d gamma/dt = g (n - cos gamma) / V) scheduled level 1 -> 1.8 g pull-up for 12 s -> 0 g
    for ``plateau`` s -> 1.8 g pull-out for 12 s -> 1, with ``ramp`` s transitions, from
    200 m/s north at 3000 m. Positions only, 1 Hz, 3 m noise on each axis.

    Returns the 0 g plateau (s) and the schedule (t, n).
    """
    from scipy.integrate import solve_ivp

    lead, pull = 60.0, 12.0
    seg = [(lead, 1.0), (pull, 1.8), (plateau, 0.0), (pull, 1.8), (lead, 1.0)]
    starts = np.cumsum([0.0] + [d + ramp for d, _ in seg[:-1]])
    values = [v for _, v in seg]

    def load(t: float) -> float:
        n = values[0]
        for k in range(1, len(seg)):
            n += (values[k] - values[k - 1]) * float(smoothstep3((t - starts[k]) / ramp))
        return n

    def rhs(t, x):  # north, up, speed, flight-path angle
        _, _, v, gam = x
        g = STANDARD_GRAVITY
        return [v * np.cos(gam), v * np.sin(gam), -g * np.sin(gam), g * (load(t) - np.cos(gam)) / v]

    ts = np.arange(0.0, starts[-1] + lead, 1.0)
    sol = solve_ivp(rhs, (0.0, ts[-1]), [0.0, 3000.0, 200.0, 0.0], t_eval=ts, rtol=1e-10,
                    atol=1e-8, max_step=0.25)  # fmt: skip
    north, up = sol.y[0], sol.y[1]
    rng = np.random.default_rng(seed)
    lat0 = math.radians(45.0)
    m, nr = earth.principal_radii(lat0)
    pd.DataFrame(
        {
            "time_s": ts,
            "lat_deg": np.degrees(lat0 + (north + rng.normal(0, 3.0, ts.size)) / (m + up)),
            "lon_deg": np.degrees(
                math.radians(5.0) + rng.normal(0, 3.0, ts.size) / ((nr + up) * math.cos(lat0))
            ),
            "alt_m": up + rng.normal(0, 3.0, ts.size),
        }
    ).to_csv(path, index=False, float_format="%.10f")
    plateau_s = (starts[2] + ramp, starts[2] + ramp + plateau)
    return plateau_s, (ts, np.array([load(t) for t in ts]))


@pytest.fixture(scope="module")
def parabola_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("parabola") / "parabola.csv"
    return path, parabola(path)


def test_zero_g_parabola_keeps_its_plateau(parabola_csv) -> None:
    """The smoother is no low-pass that flattens manoeuvres: on the 0 g plateau the 1 s mean
    load factor stays within 0.15 g of 0, and the 1.8 g pull-out is reached; the corners are
    rounded over about a second, so windows start 1 s inside the plateau."""
    path, ((z0, z1), _) = parabola_csv
    tel = read_telemetry(path)
    traj = fit_motion(tel, FitSettings(), report_of(tel))
    starts = np.arange(z0 + 1.0, z1 - 2.0 + 1e-9, 0.1)  # 1 s windows inside [z0 + 1, z1 - 1]
    grid = starts[:, None] + np.linspace(0.0, 1.0, 101)[None, :]
    f_b, _ = traj.sensed(grid.ravel())
    n_rec = np.linalg.norm(f_b.reshape(*grid.shape, 3).mean(axis=1), axis=1) / STANDARD_GRAVITY
    assert np.max(np.abs(n_rec - 0.0)) < 0.15
    pull = np.arange(z1 + 6.0, z1 + 12.0, 1.0)  # well inside the pull-out
    f_pull, _ = traj.sensed(pull)
    np.testing.assert_allclose(np.linalg.norm(f_pull, axis=1) / STANDARD_GRAVITY, 1.8, atol=0.15)


# ---------------------------------------------------------------------------------------------
# recorder-clean data come through unchanged


@pytest.mark.slow
def test_bundled_flight_unchanged_and_nothing_masked() -> None:
    """il96.csv: nothing masked, nothing dropped, and the splines bit for bit those of the fit
    with the fixed recorder settings (what ingest did before the stage)."""
    tel = read_telemetry(BUNDLED)
    traj, rec, euler = reconstruct(tel)
    assert rec.masked == [] and rec.dropped == {} and rec.derived_attitude == ()
    assert rec.verdict == "inside"
    before = fit_trajectory(tel.t, tel.lat, tel.lon, tel.h, tel.euler, tel.v_n, FitSettings())
    for name in ("lat", "lon", "h", "heading", "pitch", "roll"):
        np.testing.assert_array_equal(getattr(traj, name).c, getattr(before, name).c)
    assert rec.figures.track_median_m < 0.01  # spline - samples: millimetres


def test_recorded_rates_against_the_motion(bundled_segment, tmp_path) -> None:
    """The bundled flight's recorded specific force and rate agree with its positions'
    derivatives through the 360 deg orbit; with the rate about the up axis of the wrong sign
    (an axis convention mixed up), the rate contradicts them, and is named."""
    path = bundled_segment(1780.0, 2000.0)
    tel = read_telemetry(path)
    assert tel.f_b is not None and tel.w_b is not None
    _, rec, _ = reconstruct(tel)
    assert rec.dropped == {}
    flipped = pd.read_csv(path).assign(wy_dps=lambda d: -d.wy_dps)
    flipped.to_csv(tmp_path / "flipped.csv", index=False)
    _, rec, _ = reconstruct(read_telemetry(tmp_path / "flipped.csv"))
    assert list(rec.dropped) == ["angular rate"]
    assert "recorded angular rate contradicts the motion" in rec.dropped["angular rate"]


# ---------------------------------------------------------------------------------------------
# the real ADS-B sample


def check_adsb(tel) -> None:
    report = report_of(tel)
    fit_motion(tel, FitSettings(), report)
    rec, fig = report.reconstruction, report.reconstruction.figures
    assert rec.verdict == "inside", rec.verdict
    assert -0.5 <= fig.forward_g[0] and fig.forward_g[1] <= 0.5
    assert -0.2 <= fig.right_g[0] and fig.right_g[1] <= 0.2
    assert 0.5 <= fig.up_g[0] and fig.up_g[1] <= 1.6
    assert fig.roll_rate_dps <= 15.0
    assert fig.track_median_m <= 30.0 and fig.track_p95_m <= 120.0
    assert rec.dropped == {}  # every channel of the sample agrees as a whole
    for m in rec.masked:  # every masked range is listed, under its channel and kind
        (line,) = [w for w in report.warnings if w.startswith(f"{m.channel}: masked")
                   and f" {m.kind} samples" in w]  # fmt: skip
        listed = [[float(x) for x in r.split("-")] for r in line.split(", at ")[1][:-3].split(", ")]
        assert any(r[0] <= round(m.t0_s) and round(m.t1_s) <= r[-1] for r in listed), m
    assert 0 < sum(m.samples for m in rec.masked) < 0.2 * len(tel)


def test_real_adsb_track_inside_the_envelope() -> None:
    check_adsb(read_telemetry(TRACK, "adsb"))


@pytest.mark.slow
def test_real_adsb_track_with_a_contradicting_track_channel(tmp_path) -> None:
    """The issue's third case: the recorded track 100 deg from the direction the positions
    move over the middle 60 % of the flight. The track is dropped with a warning; the velocity
    is rebuilt from the ground speed and the positions' bearing; the motion stays inside."""
    d = pd.read_csv(TRACK)
    middle = d.index[int(0.2 * len(d)) : int(0.8 * len(d))]
    d.loc[middle, "track"] = (d.loc[middle, "track"] + 100) % 360
    d.to_csv(tmp_path / "bad_track.csv", index=False)
    tel = read_telemetry(tmp_path / "bad_track.csv", "adsb")
    report = report_of(tel)
    fit_motion(tel, FitSettings(), report)
    rec = report.reconstruction
    assert list(rec.dropped) == ["track"]
    assert any(
        w.startswith("the recorded track contradicts the positions") for w in report.warnings
    )
    assert rec.verdict == "inside", rec.verdict


@pytest.mark.slow
def test_real_adsb_track_in_canonical_columns_without_noise_hint(tmp_path) -> None:
    tel = read_telemetry(canonical_adsb(tmp_path / "canonical.csv"))
    assert tel.noise == {}
    check_adsb(tel)


# ---------------------------------------------------------------------------------------------
# the verdict, the profile's envelope, the metadata


def test_verdict_names_every_figure_beyond_its_limit() -> None:
    fig = Figures((-0.1, 0.2), (-0.3, 0.1), (0.9, 1.2), 20.0, 1.2, 10.0, 150.0)
    text = verdict(fig)
    assert text.startswith("outside: ")
    assert "right -0.30..+0.10 g" in text and "roll rate 20.0 deg/s" in text
    assert "95th percentile 150 m" in text and "forward" not in text and "up " not in text
    assert verdict(dataclasses.replace(fig, right_g=(-0.1, 0.1), roll_rate_dps=5.0,
                                       track_p95_m=90.0)) == "inside"  # fmt: skip


def test_profile_may_declare_its_own_envelope(tmp_path) -> None:
    text = Path(load_profile("navigation").source).read_text()
    path = tmp_path / "aerobatic.toml"
    path.write_text(
        text + '\n[envelope]\nup = ["-3 g", "6 g"]\nroll_rate = "300 deg/s"\ntrack_p95 = "200 m"\n'
    )
    env = load_profile(path).envelope
    assert env.up_g == pytest.approx((-3.0, 6.0)) and env.roll_rate_dps == pytest.approx(300.0)
    assert env.track_p95_m == 200.0 and env.forward_g == TRANSPORT.forward_g
    assert load_profile("navigation").envelope is None
    path.write_text(text + '\n[envelope]\nupp = ["-3 g", "6 g"]\n')
    with pytest.raises(InputError, match="unknown key 'upp'"):
        load_profile(path)
    path.write_text(text + '\n[envelope]\nup = ["6 g", "-3 g"]\n')
    with pytest.raises(InputError, match="low limit"):
        load_profile(path)


def test_parabola_is_outside_a_transport_envelope_but_inside_its_own(parabola_csv) -> None:
    tel = read_telemetry(parabola_csv[0])
    traj, rec, _ = reconstruct(tel)
    assert rec.verdict.startswith("outside: up ") and "forward" not in rec.verdict
    env = Envelope(up_g=(-0.25, 2.2))  # a parabolic-flight profile's
    _, own, _ = reconstruct(tel, envelope=env)
    assert own.verdict == "inside"


def test_figures_go_into_the_mcap_metadata(bundled_segment) -> None:
    tel = read_telemetry(bundled_segment(1000.0, 1300.0))
    streams, report = build_streams(tel, load_profile("ideal"), seed=0)
    meta = streams.metadata["reconstruction"]
    assert meta["verdict"] == report.reconstruction.verdict == "inside"
    assert set(meta["figures"]) == {f.name for f in dataclasses.fields(Figures)}
    assert meta["masked"] == [] and meta["dropped"] == {}
    json.dumps(meta)


def test_a_file_of_several_aircraft_is_refused_or_filtered(tmp_path) -> None:
    d = pd.read_csv(TRACK)
    other = d.iloc[:300].assign(icao24="3c6444", callsign="DLH4AB ")
    both = pd.concat([d, other])
    path = tmp_path / "two.csv"
    both.to_csv(path, index=False)
    with pytest.raises(InputError, match=r"2 aircraft .*'icao24'.*3c6444 \(300 rows\)"):
        read_telemetry(path, "adsb", sort=True)
    tel = read_telemetry(path, "adsb", sort=True, aircraft="484506")
    assert len(tel) == len(d)
    tel = read_telemetry(path, "adsb", sort=True, aircraft="dlh4ab")
    assert len(tel) == 300 and tel.line[0] == len(d) + 2  # the lines of the file
    with pytest.raises(InputError, match="no rows of the aircraft 'KLM1'"):
        read_telemetry(path, "adsb", aircraft="KLM1")


# ---------------------------------------------------------------------------------------------
# the smoothness the likelihood chooses against the best one in hindsight


@pytest.mark.slow
@pytest.mark.parametrize("period_s, sigma", [(60.0, 3.0), (20.0, 3.0), (100.0, 10.0)])
def test_restricted_likelihood_chooses_a_near_best_cutoff(period_s, sigma) -> None:
    """A smooth signal with white noise of known sigma: the REML cut-off's error against the
    truth is within 30 % of the best error any cut-off gives (found by trying them all, which
    needs the truth), and the noise scale it reports is the injected one (within 15 %)."""
    from ingest.smoothing import choose_cutoff
    from ingest.trajectory import fit_spline, spline_system

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 600.0)
    truth = 200.0 * np.sin(2.0 * np.pi * t / period_s)
    y = truth + rng.normal(0.0, sigma, t.size)
    chosen = choose_cutoff(spline_system(t, y, sigma), 3.0, 300.0)

    def error(cutoff: float) -> float:
        return float(np.sqrt(np.mean((fit_spline(t, y, sigma, cutoff)(t) - truth) ** 2)))

    best = min(error(c) for c in np.geomspace(3.0, 300.0, 60))
    assert error(chosen.cutoff_s) <= 1.3 * best
    assert chosen.scale == pytest.approx(1.0, abs=0.15)


def test_ingest_summary_states_the_verdict(tmp_path, capsys) -> None:
    from replay.cli import main

    csv = tmp_path / "own.csv"
    own_track().to_csv(csv, index=False, float_format="%.10f")
    assert main(["ingest", str(csv), "-o", str(tmp_path / "own.mcap")]) == 0
    text = capsys.readouterr()
    out = text.out + text.err
    assert "reconstruction" in out and "inside" in out
    assert "noise estimated (used) position, m" in out and "dropped channels" in out
