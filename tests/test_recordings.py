"""Recordings: a synthetic run written to .rrd, read back by entity path and summarised."""

from __future__ import annotations

import json
import math
import re
from argparse import Namespace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import rerun as rr
from numpy.typing import NDArray
from rerun.chunk import RrdReader

from foundation.errors import InputError
from foundation.units import FACTORS
from fusion import earth, summary
from fusion.filter import MEASUREMENTS as FILTER_MEASUREMENTS
from fusion.result import Event, FilterSeries, NavSeries, RunResult, nav_error
from fusion.states import BLOCKS, LAYOUT_15, LAYOUT_33, Layout
from recordings import export, report, rrd, series, tensors
from recordings.reader import Recording, load_tensor
from replay import cli, commands

STEPS = 300
SEED = 20240607
DT = 1.0  # s, one filter step per GNSS fix
LAT0, LON0 = math.radians(55.97), math.radians(37.41)
CRUISE_SPEED, CRUISE_HEIGHT = 230.0, 10_000.0  # m/s, m
MEASUREMENTS = FILTER_MEASUREMENTS  # position/north ... velocity/east, as the filter names them
# Phases as fractions of the run: alignment ends, takeoff, outage start and end, landing.
ALIGN, TAKEOFF, OUT_START, OUT_END, LANDING = 0.05, 0.1, 0.5, 0.65, 0.9
GNSS_SIGMA = np.array([3.0, 5.0, 3.0, 0.1, 0.1, 0.1])  # m (N, H, E), m/s
NAV_SIGMA_FREE = np.array([4.0, 6.0, 4.0, 0.05, 0.05, 0.05, 3.0, 0.5, 0.5])  # m, m/s, arcmin
OUTAGE_GROWTH = 0.01  # m/s^2: how fast the horizontal sigma grows during an outage
INSTRUMENT_SIGMA = {  # drawn 1 sigma in display units
    "gyro_bias": 0.05,
    "accel_bias": 100.0,
    "gyro_scale": 100.0,
    "accel_scale": 100.0,
    "gyro_misalignment": 20.0,
    "accel_misalignment": 20.0,
}
FINAL_FRACTION = 0.3  # sigma of an instrument state at the end, as a fraction of its prior


def _profile(t: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Speed, climb rate and heading of a takeoff-cruise-landing flight."""
    span = t[-1] - t[0]
    frac = (t - t[0]) / span
    air = np.clip((frac - TAKEOFF) / (LANDING - TAKEOFF), 0.0, 1.0)
    speed = CRUISE_SPEED * np.sin(np.pi * air) ** 0.3
    height = CRUISE_HEIGHT * np.sin(np.pi * air) ** 2
    climb = np.gradient(height, t)
    heading = math.radians(45.0) + math.radians(30.0) * np.sin(2 * np.pi * frac)
    return speed, climb, heading


def _truth(t: NDArray) -> NavSeries:
    speed, climb, heading = _profile(t)
    v_n = np.stack([speed * np.cos(heading), climb, speed * np.sin(heading)], axis=1)
    h = np.concatenate([[0.0], np.cumsum(climb[1:] * np.diff(t))]) + 150.0
    lat = np.full_like(t, LAT0)
    lon = np.full_like(t, LON0)
    for k in range(1, len(t)):
        m, n = earth.principal_radii(lat[k - 1])
        lat[k] = lat[k - 1] + v_n[k, 0] / (m + h[k]) * DT
        lon[k] = lon[k - 1] + v_n[k, 2] / ((n + h[k]) * math.cos(lat[k - 1])) * DT
    pitch = np.arctan2(climb, np.maximum(speed, 1.0))
    roll = np.radians(10.0) * np.cos(2 * np.pi * (t - t[0]) / (t[-1] - t[0]))
    return NavSeries(t, lat, lon, h, v_n, np.stack([heading, pitch, roll], axis=1))


def _nav_sigma(t: NDArray, outages: list[tuple[float, float]]) -> NDArray:
    """1 sigma of the nine navigation errors (m, m/s, arcmin), growing inside the outage."""
    sig = np.tile(NAV_SIGMA_FREE, (len(t), 1))
    for start, end in outages:
        inside = (t >= start) & (t <= end)
        grow = OUTAGE_GROWTH * (t[inside] - start) ** 2
        sig[inside, 0] += grow
        sig[inside, 2] += grow
    return sig


def _offset(nav: NavSeries, d_nhe: NDArray, d_v: NDArray, d_att: NDArray) -> NavSeries:
    """nav displaced by metres (N, H, E), m/s and rad."""
    m, n = earth.principal_radii(nav.lat)
    lat = nav.lat + d_nhe[:, 0] / (m + nav.h)
    lon = nav.lon + d_nhe[:, 2] / ((n + nav.h) * np.cos(nav.lat))
    return NavSeries(nav.t, lat, lon, nav.h + d_nhe[:, 1], nav.v_n + d_v, nav.euler + d_att)


def _nav_state_sigma(truth: NavSeries, sig: NDArray) -> NDArray:
    """The nine sigma as states: position (lon, lat rad; h m), velocity, attitude rad."""
    m, n = earth.principal_radii(truth.lat)
    arcmin = FACTORS["arcmin"]
    return np.stack(
        [
            sig[:, 2] / ((n + truth.h) * np.cos(truth.lat)),
            sig[:, 0] / (m + truth.h),
            sig[:, 1],
            sig[:, 3],
            sig[:, 4],
            sig[:, 5],
            sig[:, 6] * arcmin,
            sig[:, 7] * arcmin,
            sig[:, 8] * arcmin,
        ],
        axis=1,
    )


def _instrument_sigma(t: NDArray, layout: Layout) -> tuple[NDArray, NDArray]:
    """Prior sigma (SI) per instrument state and its decay over the run."""
    prior = np.concatenate(
        [
            np.full(len(BLOCKS[b].components), INSTRUMENT_SIGMA[b] / BLOCKS[b].display_scale)
            for b in layout.instrument_blocks
        ]
    )
    frac = (t - t[0]) / (t[-1] - t[0])
    decay = FINAL_FRACTION + (1.0 - FINAL_FRACTION) * np.exp(-5.0 * frac)
    return prior, decay[:, None] * prior[None, :]


def _covariance(sigma: NDArray, rng: np.random.Generator) -> NDArray:
    """P_k = D_k R D_k with one fixed random correlation R, so sqrt(diag P_k) = sigma_k."""
    n = sigma.shape[1]
    a = rng.standard_normal((n, 2 * n))
    c = a @ a.T
    d = np.sqrt(np.diag(c))
    r = c / np.outer(d, d)
    np.fill_diagonal(r, 1.0)
    return sigma[:, :, None] * r[None, :, :] * sigma[:, None, :]


def synthetic_run(steps: int = STEPS, layout: Layout = LAYOUT_33, seed: int = SEED) -> RunResult:
    """A takeoff-cruise-landing run with one GNSS outage, plausible errors and sigma."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * DT
    span = t[-1]
    outages = [(OUT_START * span, OUT_END * span)]
    truth = _truth(t)
    sig9 = _nav_sigma(t, outages)
    err9 = sig9 * rng.standard_normal(sig9.shape) * 0.8
    arcmin = FACTORS["arcmin"]
    estimate = _offset(truth, err9[:, :3], err9[:, 3:6], err9[:, 6:] * arcmin)
    fix = rng.standard_normal((steps, 6)) * GNSS_SIGMA
    gnss = _offset(truth, fix[:, :3], fix[:, 3:], np.zeros((steps, 3)))
    gnss.euler = np.full((steps, 3), np.nan)
    used = ~((t >= outages[0][0]) & (t <= outages[0][1]))

    n = layout.size
    prior, inst_sigma = _instrument_sigma(t, layout)
    sigma = np.concatenate([_nav_state_sigma(truth, sig9), inst_sigma], axis=1)
    state_truth = np.empty((steps, n))
    state_truth[:, layout.navigation] = sigma[:, layout.navigation] * rng.standard_normal(
        (steps, 9)
    )
    state_truth[:, layout.instrument] = prior * rng.standard_normal(len(prior))
    estimate_states = state_truth + sigma * rng.standard_normal((steps, n)) * 0.7
    innovation_sigma = np.tile(GNSS_SIGMA * 1.5, (steps, 1))
    innovation = innovation_sigma * rng.standard_normal((steps, 6))
    innovation[~used] = np.nan
    nis = np.sum((innovation / innovation_sigma) ** 2, axis=1)
    mu_i = rng.uniform(0.0, 1.0, (steps, n))
    mu_i[~used] = np.nan  # stands for "not computed"
    filt = FilterSeries(
        layout=layout,
        estimate=estimate_states,
        truth=state_truth,
        sigma=sigma,
        covariance=_covariance(sigma, rng),
        innovation=innovation,
        innovation_sigma=innovation_sigma,
        nis=nis,
        measurement_names=list(MEASUREMENTS),
        mu=np.where(used, rng.uniform(0.0, 1.0, steps), np.nan),
        mu_i=mu_i,
    )
    events = [
        Event(ALIGN * span, "alignment_end", "fine alignment done"),
        Event(TAKEOFF * span, "takeoff", "wheels up"),
        Event(outages[0][0], "outage_start", "GNSS withheld"),
        Event(outages[0][1], "outage_end", "GNSS back"),
        Event(LANDING * span, "landing", "touchdown"),
    ]
    properties = {
        "input": {"file": "flights/il96.csv", "sha256": "ab" * 32},
        "imu": {"profile": "navigation-grade", "drawn": {"gyro_bias_deg_h": [0.01, -0.02, 0.005]}},
        "seed": seed,
        "filter": {"variant": f"{n}-state", "tuning": {"q_gyro": 1e-4, "r_pos_m": 3.0}},
        "tool": {"version": "0.1.0"},
    }
    return RunResult(
        t=t,
        truth=truth,
        estimate=estimate,
        gnss=gnss,
        gnss_used=used,
        filt=filt,
        outages=outages,
        events=events,
        properties=properties,
        timings={"ingest_s": 1.25, "filter_s": 3.5},
    )


# ---------------------------------------------------------------------------------------------
# Fixtures
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[LAYOUT_33, LAYOUT_15], ids=["33", "15"])
def written(request, tmp_path_factory) -> tuple[RunResult, Path]:
    run = synthetic_run(layout=request.param)
    path = tmp_path_factory.mktemp("rrd") / f"run{request.param.size}.rrd"
    rrd.write(run, path)
    return run, path


@pytest.fixture(scope="module")
def rec33(tmp_path_factory) -> tuple[RunResult, Recording]:
    run = synthetic_run(layout=LAYOUT_33)
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rrd.write(run, path)
    return run, Recording(path)


def _chunks(path: Path, store=None) -> list:
    """The raw chunks of the recording (or of another store in the file)."""
    reader = RrdReader(path)
    return reader.store(store=store).stream().to_chunks()


def _display(values: NDArray, layout: Layout, name: str, run=None) -> NDArray:
    """Display units; position errors d lambda, d phi as metres east and north."""
    block, component = name.split("/")
    out = values[:, layout.pos(block, component)] * BLOCKS[block].display_scale
    if block == "position" and component != "h" and run is not None:
        m, n = earth.principal_radii(run.estimate.lat)
        h = run.estimate.h
        out = out * ((n + h) * np.cos(run.estimate.lat) if component == "lon" else m + h)
    return out


# ---------------------------------------------------------------------------------------------
# Series
# ---------------------------------------------------------------------------------------------


def test_every_state_has_estimate_sigma_error_truth_and_mu_i(written):
    run, path = written
    rec, filt = Recording(path), run.filt
    frame = rec.load("filter/**")
    mu_i = rec.load("observability/mu_i/**")
    np.testing.assert_allclose(frame.index.to_numpy(), run.t, rtol=0, atol=1e-9)
    assert len(filt.layout.names) == filt.layout.size
    for name in filt.layout.names:
        for kind, values in (
            ("estimate", filt.estimate),
            ("truth", filt.truth),
            ("error", filt.error),
            ("sigma", filt.sigma),
        ):
            # float64 logged, float64 back: bit for bit.
            got = frame[f"filter/{kind}/{name}"].to_numpy()
            np.testing.assert_allclose(got, _display(values, filt.layout, name, run), rtol=1e-15)
        got = mu_i[f"observability/mu_i/{name}"].to_numpy()
        np.testing.assert_array_equal(got, filt.mu_i[:, filt.layout.pos(*name.split("/"))])
    np.testing.assert_array_equal(rec.load("observability/mu")["observability/mu"], filt.mu)


def test_covariance_and_correlation_at_every_step(written):
    run, path = written
    cov = load_tensor(path, "filter/covariance")
    n = run.filt.layout.size
    assert cov.data.shape == (len(run.t), n, n) and cov.data.dtype == np.float32
    np.testing.assert_allclose(cov.t, run.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cov.data, run.filt.covariance, rtol=1e-6, atol=0)
    corr = load_tensor(path, "filter/correlation").data
    sd = np.sqrt(np.einsum("sii->si", run.filt.covariance))
    expected = run.filt.covariance / (sd[:, :, None] * sd[:, None, :])
    np.testing.assert_allclose(corr, expected, rtol=0, atol=1e-6)


def test_mat3x3_column_is_what_rerun_makes_of_the_matrices():
    from fusion.rotation import euler2mat

    euler = np.random.default_rng(SEED).uniform(-3.0, 3.0, (7, 3))
    mats = euler2mat(euler)  # (7, 3, 3), not symmetric: the order of the elements shows
    ours = rr.Transform3D.columns(mat3x3=tensors.mat3x3_column(mats))
    theirs = rr.Transform3D.columns(mat3x3=mats)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        assert a.component_descriptor() == b.component_descriptor()
        assert a.as_arrow_array().equals(b.as_arrow_array())


def test_tensor_column_is_what_per_step_logging_writes(tmp_path):
    stack = np.random.default_rng(SEED).standard_normal((5, 4, 4)).astype(np.float32)
    t = np.arange(5) * 0.1
    rec = rrd.new_stream("test", "tensors")
    path = tmp_path / "tensors.rrd"
    rec.save(path)
    rec.send_columns(
        "fast",
        indexes=series.time_columns(t),
        columns=[tensors.tensor_column(stack, tensors.DIM_NAMES)],
    )
    tensors.log_tensors_per_step(rec, "slow", t, stack)
    rec.flush()
    rec.disconnect()
    back = Recording(path)
    fast, slow = back.tensor("fast"), back.tensor("slow")
    np.testing.assert_array_equal(fast.data, stack)
    np.testing.assert_array_equal(slow.data, stack)
    np.testing.assert_array_equal(fast.t, slow.t)
    types = {
        c.entity_path: c.to_record_batch().schema.field("Tensor:data").type for c in _chunks(path)
    }
    assert types["/fast"] == types["/slow"]


def test_navigation_values_errors_and_bands(rec33):
    run, rec = rec33
    nav = rec.load("nav/*/*")
    np.testing.assert_array_equal(nav["nav/latitude/truth"], np.degrees(run.truth.lat))
    np.testing.assert_array_equal(nav["nav/v_up/estimate"], run.estimate.v_n[:, 1])
    used = run.gnss_used
    gnss = nav["nav/height/gnss"].dropna()
    np.testing.assert_allclose(gnss.index, run.gnss.t[used], atol=1e-9)
    np.testing.assert_array_equal(gnss.to_numpy(), run.gnss.h[used])
    assert "nav/roll/gnss" not in nav  # GNSS has no attitude

    err = nav_error(run.estimate, run.truth)
    m, n = earth.principal_radii(run.truth.lat)
    lay, sig = run.filt.layout, run.filt.sigma
    sig_n = sig[:, lay.pos("position", "lat")] * (m + run.truth.h)
    sig_e = sig[:, lay.pos("position", "lon")] * (n + run.truth.h) * np.cos(run.truth.lat)
    errors = rec.load("nav_error/**")
    np.testing.assert_allclose(
        errors["nav_error/latitude/error"], err["position"][:, 0], rtol=1e-12
    )
    np.testing.assert_allclose(errors["nav_error/longitude/+3sigma"], 3 * sig_e, rtol=1e-12)
    np.testing.assert_allclose(errors["nav_error/longitude/-3sigma"], -3 * sig_e, rtol=1e-12)
    arcmin = 1.0 / FACTORS["arcmin"]
    np.testing.assert_allclose(
        errors["nav_error/pitch/error"], err["attitude"][:, 1] * arcmin, rtol=1e-12
    )
    np.testing.assert_allclose(errors["nav_error/radial/error"], err["radial"], rtol=1e-12)
    np.testing.assert_allclose(
        errors["nav_error/radial/+3sigma"], 3 * np.hypot(sig_n, sig_e), rtol=1e-12
    )


def test_innovations_nis_and_bounds(rec33):
    run, rec = rec33
    frame = rec.load("filter/innovation/position/east")
    measured = np.isfinite(run.filt.innovation[:, 2])
    np.testing.assert_allclose(frame.index, run.t[measured], atol=1e-9)
    np.testing.assert_array_equal(
        frame["filter/innovation/position/east/error"], run.filt.innovation[measured, 2]
    )
    s = 3 * run.filt.innovation_sigma[measured, 2]
    np.testing.assert_array_equal(frame["filter/innovation/position/east/+3sigma"], s)
    bounds = rec.load("filter/nis/chi2_95")
    assert bounds.shape == (2, 2)
    np.testing.assert_allclose(bounds.iloc[0], [1.2373, 14.4494], atol=1e-4)  # chi2(6) tables
    np.testing.assert_array_equal(
        rec.load("filter/nis/value").to_numpy()[:, 0], run.filt.nis[measured]
    )


def test_patterns_select_entities_and_series(rec33):
    _, rec = rec33
    assert list(rec.load("filter/sigma/gyro_bias/x").columns) == ["filter/sigma/gyro_bias/x"]
    assert list(rec.load("/filter/sigma/gyro_bias").columns) == [
        f"filter/sigma/gyro_bias/{c}" for c in "xyz"
    ]
    assert rec.load("filter/*/gyro_bias/z").shape[1] == 4
    assert rec.load("no/such/**").empty
    assert rec.load("filter/covariance").empty  # a tensor, not scalars


# ---------------------------------------------------------------------------------------------
# Metadata, events, map, blueprint
# ---------------------------------------------------------------------------------------------


def test_metadata_keeps_properties_and_timings(rec33):
    run, rec = rec33
    meta = rec.metadata()
    assert meta["properties"] == run.properties
    assert meta["timings"] == run.timings
    assert meta["outages"] == [list(o) for o in run.outages]
    assert meta["layout"]["names"] == run.filt.layout.names


def test_events_phases_and_map(rec33):
    run, rec = rec33
    events = rec.events()
    np.testing.assert_allclose(events.index, [e.t for e in run.events], atol=1e-9)
    assert [t.split(":")[0] for t in events["text"]] == [e.kind for e in run.events]
    assert events["level"].tolist().count("WARN") == 1
    for entity in ("phase/flight", "phase/gnss", "map/truth", "map/estimate_outage", "map/gnss"):
        assert entity in rec.entities
    states = {
        c.entity_path: c.to_record_batch().column("StateChange:state").to_pylist()
        for c in _chunks(rec.path)
        if c.entity_path.startswith("/phase") and not c.is_static
    }
    assert [s[0] for s in states["/phase/flight"]] == ["alignment", "ground", "airborne", "ground"]
    assert [s[0] for s in states["/phase/gnss"]] == ["available", "outage", "available"]


def _blueprint_names(path: Path) -> set[str]:
    names = set()
    (entry,) = RrdReader(path).blueprints()
    for chunk in _chunks(path, entry):
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith(":display_name"):
                names.update(v for cell in batch.column(column).to_pylist() for v in cell or [])
    return names


def test_blueprint_is_embedded_with_the_tabs(written):
    run, path = written
    names = _blueprint_names(path)
    tabs = {
        "Overview",
        "Navigation",
        "Navigation errors",
        "Instrument errors",
        "Covariance",
        "Observability",
        "Innovations",
    }
    assert tabs <= names
    assert ("gyro scale factor, ppm" in names) == (run.filt.layout.size == LAYOUT_33.size)


# ---------------------------------------------------------------------------------------------
# Summary and atomic output
# ---------------------------------------------------------------------------------------------


#: the synthetic outage (149.5, 194.35) s on 1 s steps: steps 150 ... 194 are inside, and the
#: figures "with GNSS" start again 60 s after its end, at 255 s
OUTAGE_STEPS = np.arange(150, 195)
FIRST_WITH_GNSS_AGAIN = 255


def test_report_figures_are_the_runs_bit_for_bit(written):
    run, path = written
    got, meta = report.read_figures(path)
    assert got.as_dict() == summary.run_figures(run).as_dict()
    assert meta["outages"] == [list(o) for o in run.outages]


def test_report_of_a_run_without_instrument_truth(tmp_path):
    """A real log has no truth of the instrument errors (NaN): the report says so, as the run."""
    run = synthetic_run(steps=60)
    run.filt.truth[:, run.filt.layout.instrument] = np.nan
    path = rrd.write(run, tmp_path / "real.rrd")
    got, _ = report.read_figures(path)
    assert json.dumps(got.as_dict()) == json.dumps(summary.run_figures(run).as_dict())
    assert all(math.isnan(r.truth) and math.isfinite(r.estimate) for r in got.instruments)


def test_report_figures_follow_the_stated_rules(written):
    """Against the synthetic run's construction, not against fusion.summary's code."""
    run, path = written
    fig, _ = report.read_figures(path)
    (o,) = fig.outages
    radial = run.errors()["radial"]
    assert run.t[OUTAGE_STEPS[0] - 1] < run.outages[0][0] <= run.t[OUTAGE_STEPS[0]]
    assert run.t[OUTAGE_STEPS[-1]] < run.outages[0][1] <= run.t[OUTAGE_STEPS[-1] + 1]
    assert o.radial_end_m == radial[OUTAGE_STEPS[-1]]
    assert o.radial_max_m == radial[OUTAGE_STEPS].max()
    assert o.t_max_s == run.t[OUTAGE_STEPS[np.argmax(radial[OUTAGE_STEPS])]]
    sig = _nav_sigma(run.t, run.outages)  # the construction's metres north and east
    # built on the true position, recorded on the estimated: they differ by ~1e-7
    assert o.sigma_end_m == pytest.approx(np.hypot(*sig[OUTAGE_STEPS[-1], [0, 2]]), rel=1e-5)
    with_gnss = (run.t < OUTAGE_STEPS[0]) | (run.t >= FIRST_WITH_GNSS_AGAIN)
    pos = run.errors()["position"][with_gnss]
    np.testing.assert_allclose(fig.rms_position_m, np.sqrt((pos**2).mean(0)), rtol=1e-12)


def test_nees_is_recorded_at_every_step_in_float64(rec33):
    run, rec = rec33
    nees = rec.load(rrd.NEES)[rrd.NEES].to_numpy()
    nav = run.filt.layout.navigation
    err = run.filt.truth[:, nav] - run.filt.estimate[:, nav]
    want = np.einsum("si,sij,sj->s", err, np.linalg.inv(run.filt.covariance[:, nav, nav]), err)
    np.testing.assert_allclose(nees, want, rtol=1e-9)
    bounds = rec.load(f"{rrd.NEES_BOUNDS}/*")
    # the 2.5 % and 97.5 % quantiles of chi-square with 9 dof (published tables: 2.700, 19.023)
    np.testing.assert_allclose(bounds.iloc[0], [2.700, 19.023], atol=5e-4)


def test_run_and_report_print_the_same_tables(written, capsys):
    run, path = written
    commands.run_summary(run)
    ran = capsys.readouterr().err
    assert cli.main(["report", str(path)]) == 0
    reported = capsys.readouterr().out
    assert ran.strip() and reported.endswith(ran)  # after the report's provenance table
    assert run.properties["input"]["sha256"] in reported
    assert commands.cmd_report(Namespace(recording=str(path), json=True)) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["figures"] == json.loads(json.dumps(summary.run_figures(run).as_dict()))
    assert doc["provenance"]["sha256"] == run.properties["input"]["sha256"]


# ---------------------------------------------------------------------------------------------
# Files that are not a run's recording
# ---------------------------------------------------------------------------------------------


def _other_command_recording(path: Path) -> Path:
    """A recording as ``replay observability`` writes one: its own application id, bar charts
    and a markdown table, no run metadata."""
    import rerun as rr

    rec = rrd.new_stream("replay-observability", "observability-study")
    rec.save(path)
    rec.log(
        "observability/table", rr.TextDocument("| a |", media_type="text/markdown"), static=True
    )
    rec.log("observability/1_rest/ratio_filter", rr.BarChart(np.ones(30)), static=True)
    rec.flush()
    rec.disconnect()
    return path


def _bad_inputs(tmp_path: Path, good: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, a phrase its message must hold)."""
    csv = tmp_path / "flight.csv"
    csv.write_text("time_s,lat_deg,lon_deg,alt_m\n0,55,37,100\n")
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    data = good.read_bytes()
    truncated = tmp_path / "truncated.rrd"
    truncated.write_bytes(data[: len(data) // 2])
    no_footer = tmp_path / "no_footer.rrd"
    no_footer.write_bytes(data[:-40])
    mcap = tmp_path / "flight.mcap"
    mcap.write_bytes(b"\x89MCAP0\r\n" + bytes(64))
    return {
        "csv": (csv, "is text (a CSV?)"),
        "empty": (empty, "empty"),
        "truncated": (truncated, "cut short"),
        "no footer": (no_footer, "cut short"),
        "mcap": (mcap, "MCAP file"),
        "other command": (_other_command_recording(tmp_path / "obs.rrd"), "replay-observability"),
        "missing": (tmp_path / "nothing.rrd", "does not exist"),
        "directory": (tmp_path, "directory"),
    }


@pytest.mark.parametrize(
    "name", ["csv", "empty", "truncated", "no footer", "mcap", "other command", "missing",
             "directory"],
)  # fmt: skip
def test_report_and_export_refuse_what_is_not_a_run_recording(name, written, tmp_path, capsys):
    _, good = written
    path, phrase = _bad_inputs(tmp_path, good)[name]
    assert cli.main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert phrase in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err  # one paragraph
    out = tmp_path / "out.parquet"
    with pytest.raises(InputError, match=re.escape(phrase)):
        commands.cmd_export(Namespace(recording=str(path), output=str(out), force=False))
    assert not out.exists()


def test_a_recording_without_the_nees_is_refused(tmp_path, monkeypatch):
    """A recording from before the NEES was recorded: re-run, rather than a wrong figure."""
    monkeypatch.setattr(rrd, "log_nees", lambda rec, run: None)
    path = rrd.write(synthetic_run(steps=40), tmp_path / "old.rrd")
    with pytest.raises(InputError, match="filter/nees/value"):
        report.read_figures(path)


# ---------------------------------------------------------------------------------------------
# Export
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def exported(written, tmp_path_factory) -> tuple[RunResult, pd.DataFrame, Path]:
    run, path = written
    out = tmp_path_factory.mktemp("export") / f"{path.stem}.parquet"
    assert commands.cmd_export(Namespace(recording=str(path), output=str(out), force=False)) == 0
    return run, pd.read_parquet(out), out


@pytest.mark.slow
def test_export_holds_every_series_in_si_units(exported):
    run, table, _ = exported
    steps = table.loc[run.t]  # every filter step is a row (events may add rows)
    lay = run.filt.layout
    np.testing.assert_allclose(steps["truth/latitude_rad"], run.truth.lat, rtol=1e-15)
    np.testing.assert_allclose(steps["estimate/heading_rad"], np.mod(run.estimate.euler[:, 0],
                               2 * np.pi), rtol=1e-14)  # fmt: skip
    np.testing.assert_allclose(steps["truth/v_up_mps"], run.truth.v_n[:, 1], rtol=0)
    err = run.errors()
    np.testing.assert_allclose(steps["nav_error/north_m"], err["position"][:, 0], rtol=1e-15)
    np.testing.assert_allclose(steps["nav_error/up_m"], err["position"][:, 1], rtol=1e-15)
    np.testing.assert_allclose(steps["nav_error/roll_rad"], err["attitude"][:, 2], rtol=1e-14)
    sig = _nav_sigma(run.t, run.outages)
    np.testing.assert_allclose(steps["nav_sigma/east_m"], sig[:, 2], rtol=1e-5)
    np.testing.assert_allclose(steps["nav_sigma/v_north_mps"], sig[:, 3], rtol=1e-14)
    for block in lay.instrument_blocks:
        unit = {"rad/s": "radps", "m/s^2": "mps2", "1": "ratio", "rad": "rad"}[BLOCKS[block].unit]
        for comp in BLOCKS[block].components:
            i = lay.pos(block, comp)
            for kind, values in (("estimate", run.filt.estimate), ("sigma", run.filt.sigma)):
                column = f"filter/{kind}/{block}/{comp}_{unit}"
                np.testing.assert_allclose(steps[column], values[:, i], rtol=1e-14)
    used = np.isfinite(run.filt.innovation[:, 0])
    name = run.filt.measurement_names[0]
    np.testing.assert_allclose(
        steps[f"innovation/{name}_m"].to_numpy()[used], run.filt.innovation[used, 0], rtol=1e-15
    )
    assert steps[f"innovation/{name}_m"].isna().to_numpy()[~used].all()
    np.testing.assert_allclose(steps["filter/nis"].to_numpy()[used], run.filt.nis[used])
    assert "filter/nees" in table and "observability/mu_log10" in table
    for column in table.columns:  # every column of numbers names its unit
        if table[column].dtype.kind == "f" and not column.startswith("filter/n"):
            assert re.search(r"_(m|mps|rad|radps|mps2|ratio|log10)$", column), column


def test_export_events_and_phases(exported):
    run, table, _ = exported
    for event in run.events:  # at its time on the recording's nanosecond timeline
        t = summary.recorded_time(np.array([event.t]))[0]
        assert f"{event.kind}: {event.text}" in table.loc[t, "event"]
    start, end = run.outages[0]
    inside = table.index[(table.index > start) & (table.index < end)]
    assert (table.loc[inside, "phase/gnss"] == "outage").all()
    assert (table.loc[table.index < start, "phase/gnss"] == "available").all()
    landing = next(e.t for e in run.events if e.kind == "landing")
    assert (table.loc[table.index > landing, "phase/flight"] == "ground").all()


def test_export_names_the_smoother_as_the_filter_and_refuses_unknown_series():
    for recorded, name, factor in (
        ("smoother/nav/latitude", "smoother/estimate/latitude_rad", math.pi / 180),
        ("smoother/nav_error/longitude/+3sigma", "smoother/nav_sigma/east_m", 1 / 3),
        ("smoother/sigma/gyro_bias/x", "smoother/filter/sigma/gyro_bias/x_radps",
         math.radians(1.0) / 3600.0),
        ("filter/estimate/accel_scale/y", "filter/estimate/accel_scale/y_ratio", 1e-6),
        ("filter/truth/position/lat", "filter/truth/position/north_m", 1.0),
    ):  # fmt: skip
        col = export.column_for(recorded)
        assert (col.name, col.factor) == (name, pytest.approx(factor, rel=1e-15)), recorded
    assert export.column_for("nav_error/heading/-3sigma") is None
    with pytest.raises(KeyError):
        export.column_for("observability/table_of_something_new")


@pytest.mark.slow
def test_export_csv_is_the_same_table_and_outputs_are_kept(exported, written, tmp_path):
    _, table, parquet = exported
    _, path = written
    csv = tmp_path / "run.csv"
    commands.cmd_export(Namespace(recording=str(path), output=str(csv), force=False))
    back = pd.read_csv(csv, index_col="flight_time_s")
    pd.testing.assert_frame_equal(back, table, check_dtype=False, rtol=1e-15)
    before = csv.read_bytes()
    with pytest.raises(InputError, match="--force"):
        commands.cmd_export(Namespace(recording=str(path), output=str(csv), force=False))
    assert csv.read_bytes() == before
    commands.cmd_export(Namespace(recording=str(path), output=str(csv), force=True))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]  # no temporary left
    with pytest.raises(InputError, match="suffix"):
        commands.cmd_export(Namespace(recording=str(path), output=str(tmp_path / "x.xlsx"),
                                      force=False))  # fmt: skip
    with pytest.raises(InputError, match="input"):
        commands.cmd_export(Namespace(recording=str(path), output=str(path), force=True))


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    run = synthetic_run(steps=50)
    target = tmp_path / "run.rrd"

    def boom(*args, **kwargs):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(rrd, "log_covariance", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        rrd.write(run, target)
    assert list(tmp_path.iterdir()) == []

    monkeypatch.undo()
    rrd.write(run, target)
    before = target.read_bytes()
    monkeypatch.setattr(rrd, "log_covariance", boom)
    with pytest.raises(RuntimeError):
        rrd.write(run, target)
    assert target.read_bytes() == before  # the old recording survives a failed rewrite
    assert list(tmp_path.iterdir()) == [target]


def test_existing_file_needs_force(tmp_path):
    run = synthetic_run(steps=20)
    target = tmp_path / "run.rrd"
    rrd.write(run, target)
    with pytest.raises(InputError):
        rrd.write(run, target, force=False)
