"""Snapshot of a real short run, read back from its ``.rrd``; its layout and its report.

The run: the first 1500 s of the bundled flight (16 min stationary alignment, taxi, take-off;
``bundled_segment(0, 1500)``), profile ``navigation``, seed 0, 33 states, theoretical tuning,
a 120 s GNSS outage at 1360-1480 s (taxi and take-off roll, then 20 s with GNSS again). It is
made once per module, recorded with :func:`recordings.rrd.write`, and everything compared is
read back from the file through :mod:`recordings.reader`, never taken from the RunResult.

``tests/snapshots/run_short.json`` holds, at the instants of :data:`TIMES`, every series the
filter's behaviour shows in: the estimate and sigma of all 33 states (``filter/estimate/**``,
``filter/sigma/**``, display units), the navigation errors with their +-3 sigma bands and the
radial error (``nav_error/**``), the NIS (``filter/nis/value``, null where no fix was used) and
mu / mu_i (``observability/**``; NaN until the observability issue fills them, stored as null
and compared as "both NaN", so filling them fails this test until it is re-blessed). No
wall-clock value (timings, dates) is in it.

Tolerance, for each value: ``|got - want| <= RTOL * |want| + ABS_FLOOR[unit]``, with
``RTOL = 1e-6`` and the absolute floors of :data:`ABS_FLOOR` (values near zero). Deterministic
runs agree to about 1e-9 relative; the margin is for BLAS and platform differences. A change of
the filter's behaviour fails it: ``q_scale=1.01`` moves the sigma by far more than 1e-6. A null
matches only a null (NaN), and the set of series and the number of filter steps must match.

To re-bless after an intentional change (writes the JSON, then the test passes)::

    REPLAY_BLESS=1 .venv/bin/python -m pytest tests/test_snapshots.py

and review ``git diff tests/snapshots/run_short.json`` before committing it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from argparse import Namespace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fusion import earth, observability
from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from fusion.result import RunResult
from fusion.states import BLOCKS, LAYOUT_33
from fusion.summary import run_figures
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
from recordings import NAV_QUANTITIES, rrd
from recordings.reader import Recording
from replay import cli, commands

SNAPSHOT = Path(__file__).resolve().parent / "snapshots" / "run_short.json"
BLESS_ENV = "REPLAY_BLESS"
BLESS_COMMAND = f"{BLESS_ENV}=1 .venv/bin/python -m pytest tests/test_snapshots.py"
BLESS = os.environ.get(BLESS_ENV, "") not in ("", "0")

SEGMENT = (0.0, 1500.0)  #: s of the bundled flight
PROFILE_NAME = "navigation"
SEED = 0
OUTAGE = (1360.0, 1480.0)  #: s; after alignment (ends ~948 s), across the take-off roll
CONFIG = FilterConfig(states=33, tuning="theoretical", outages=(OUTAGE,), seed=SEED)
#: flight_time instants: first step after alignment, taxi, last step before the outage, inside,
#: its last step, GNSS back, the last step
TIMES = (949.0, 1000.0, 1200.0, 1359.0, 1420.0, 1479.0, 1490.0, 1500.0)
FINAL_KINDS = ("truth", "estimate", "sigma")  #: the instrument table's columns
TIME_MATCH = 1e-6  #: s; a snapshot instant must be a filter step to within this

#: the series of the snapshot, as reader patterns
PATTERNS = (
    "filter/estimate/**",
    "filter/sigma/**",
    "nav_error/**",
    "filter/nis/value",
    "observability/**",
)
RTOL = 1e-6
#: absolute floor per unit (the unit of the column as recorded)
ABS_FLOOR = {
    "rad": 1e-13,  # position states lon, lat: 0.6 um
    "m": 1e-6,
    "m/s": 1e-8,
    "arcmin": 1e-6,
    "deg/h": 1e-8,
    "ug": 1e-4,
    "ppm": 1e-4,
    "arcsec": 1e-4,
    "1": 1e-9,  # NIS, mu, mu_i
}
POSITION_UNITS = {"lon": "rad", "lat": "rad", "h": "m"}
NAV_ERROR_UNITS = {q.name: q.error_unit for q in NAV_QUANTITIES} | {"radial": "m"}


def unit_of(column: str) -> str:
    """The unit of a snapshot column (a key of :data:`ABS_FLOOR`)."""
    parts = column.split("/")
    if parts[0] == "filter" and parts[1] in ("estimate", "sigma"):
        block, component = parts[2], parts[3]
        if block == "position":
            return POSITION_UNITS[component]
        return BLOCKS[block].display_unit
    if parts[0] == "nav_error":
        return NAV_ERROR_UNITS[parts[1]]
    if column == "filter/nis/value" or parts[0] == "observability":
        return "1"
    raise KeyError(f"{column}: no unit known for the snapshot tolerance")


# ---------------------------------------------------------------------------------------------
# The run, once per module
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_run(bundled_segment, tmp_path_factory) -> tuple[RunResult, Path, Path]:
    """The run of the module docstring, recorded as ``replay run`` records it; with its CSV."""
    csv = bundled_segment(*SEGMENT)
    profile = load_profile(PROFILE_NAME)
    streams, _ = build_streams(read_telemetry(csv), profile, seed=SEED)
    result = run_filter(streams, profile, CONFIG)
    observability.fill(result, profile)  # as replay run does
    # the provenance `replay run` adds before it records (input, seed, filter variant)
    result.properties.update(commands._properties(streams, profile, CONFIG))
    path = tmp_path_factory.mktemp("snapshot") / "run_short.rrd"
    rrd.write(result, path)
    return result, path, csv


# ---------------------------------------------------------------------------------------------
# Snapshot: observe, store, compare
# ---------------------------------------------------------------------------------------------


def at_times(frame: pd.DataFrame, times: tuple[float, ...]) -> pd.DataFrame:
    """The rows of ``frame`` at ``times`` (NaN where a series has no value there)."""
    return frame.reindex(pd.Index(times), method="nearest", tolerance=TIME_MATCH)


def observe(path: Path) -> dict:
    """What the snapshot stores, read from the recording at ``path``."""
    rec = Recording(path)
    meta = rec.metadata()
    steps = rec.load("filter/sigma/position/h").index.to_numpy()
    missing = [t for t in TIMES if np.min(np.abs(steps - t)) > TIME_MATCH]
    assert not missing, f"snapshot instants {missing} are not filter steps"
    series: dict[str, list[float | None]] = {}
    for pattern in PATTERNS:
        frame = at_times(rec.load(pattern), TIMES)
        for column in frame.columns:
            series[column] = [encode(v) for v in frame[column]]
    props = meta["properties"]
    return {
        "run": {
            "segment_s": list(SEGMENT),
            "profile": props.get("imu_profile"),
            "seed": props.get("seed"),
            "states": len(meta["layout"]["names"]),
            "tuning": props.get("filter", {}).get("tuning"),
            "outages_s": meta["outages"],
            "steps": int(len(steps)),
            "first_step_s": float(steps[0]),
            "last_step_s": float(steps[-1]),
        },
        "times_s": list(TIMES),
        "series": dict(sorted(series.items())),
    }


def encode(v: float) -> float | str | None:
    """JSON has no NaN or infinity: NaN is null, +-inf (mu_i in the null space) "inf"/"-inf"."""
    if math.isnan(v):
        return None
    return ("inf" if v > 0 else "-inf") if math.isinf(v) else float(v)


def dump(snapshot: dict) -> str:
    """JSON with one line per series, so a re-bless diff shows what moved."""
    head = {
        "about": "tests/test_snapshots.py: values read back from the short run's .rrd",
        "bless": BLESS_COMMAND,
        "run": snapshot["run"],
        "times_s": snapshot["times_s"],
    }
    lines = ["{"]
    lines += [f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False)}," for k, v in head.items()]
    lines.append('  "series": {')
    items = list(snapshot["series"].items())
    for i, (column, values) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        lines.append(f"    {json.dumps(column)}: {json.dumps(values, allow_nan=False)}{comma}")
    lines += ["  }", "}"]
    return "\n".join(lines) + "\n"


def mismatches(got: dict, want: dict) -> list[str]:
    """Every difference between two snapshots beyond the stated tolerance, as text."""
    problems = []
    if got["run"] != want["run"]:
        problems.append(f"run: got {got['run']}, snapshot {want['run']}")
    if got["times_s"] != want["times_s"]:
        problems.append(f"times: got {got['times_s']}, snapshot {want['times_s']}")
    g_cols, w_cols = set(got["series"]), set(want["series"])
    for column in sorted(w_cols - g_cols):
        problems.append(f"{column}: in the snapshot, not in the recording")
    for column in sorted(g_cols - w_cols):
        problems.append(f"{column}: in the recording, not in the snapshot")
    for column in sorted(g_cols & w_cols):
        floor = ABS_FLOOR[unit_of(column)]
        pairs = zip(got["series"][column], want["series"][column], strict=True)
        for t, (g, w) in zip(want["times_s"], pairs, strict=True):
            if g is None or w is None or isinstance(g, str) or isinstance(w, str):
                if g != w:  # null (NaN) and "inf" match only themselves
                    problems.append(f"{column} at {t} s: got {g}, snapshot {w} (NaN is null)")
                continue
            tol = RTOL * abs(w) + floor
            if abs(g - w) > tol:
                problems.append(
                    f"{column} at {t} s: got {g!r}, snapshot {w!r}, |diff| {abs(g - w):.3g} > "
                    f"tolerance {tol:.3g}"
                )
    return problems


@pytest.mark.slow
def test_recording_matches_the_snapshot(short_run) -> None:
    _, path, _ = short_run
    got = observe(path)
    if BLESS:
        SNAPSHOT.parent.mkdir(parents=True, exist_ok=True)
        SNAPSHOT.write_text(dump(got))
    if not SNAPSHOT.exists():
        pytest.fail(f"no snapshot at {SNAPSHOT}; write it with `{BLESS_COMMAND}`")
    want = json.loads(SNAPSHOT.read_text())
    problems = mismatches(got, want)
    shown = "\n".join(problems[:25])
    more = f"\n... and {len(problems) - 25} more" if len(problems) > 25 else ""
    assert not problems, (
        f"{len(problems)} values differ from {SNAPSHOT.name} (rtol {RTOL}, floors by unit "
        f"{ABS_FLOOR}):\n{shown}{more}\n"
        f"If the change is intended, re-bless with `{BLESS_COMMAND}` and review the diff."
    )


def test_snapshot_stores_what_it_claims() -> None:
    """The stored file covers all 33 states, the nine errors, the radial error, NIS, mu, mu_i."""
    if not SNAPSHOT.exists():
        pytest.skip(f"no snapshot yet: `{BLESS_COMMAND}`")
    series = json.loads(SNAPSHOT.read_text())["series"]
    names = LAYOUT_33.names
    assert len(names) == 33
    for name in names:
        for kind in ("filter/estimate", "filter/sigma", "observability/mu_i"):
            assert f"{kind}/{name}" in series, f"{kind}/{name}"
    for q in NAV_QUANTITIES:
        for band in ("error", "+3sigma", "-3sigma"):
            assert f"nav_error/{q.name}/{band}" in series
    for column in ("nav_error/radial/error", "nav_error/radial/+3sigma", "filter/nis/value"):
        assert column in series
    assert "observability/mu" in series
    assert all(len(v) == len(TIMES) for v in series.values())
    # inside the outage no fix is used: no NIS there, and there is one elsewhere
    nis = dict(zip(TIMES, series["filter/nis/value"], strict=True))
    assert nis[1420.0] is None and nis[1479.0] is None
    assert nis[1359.0] is not None and nis[1490.0] is not None
    for column in ABS_FLOOR:  # every unit of the table is used by some column
        assert any(unit_of(c) == column for c in series), column


# ---------------------------------------------------------------------------------------------
# Completeness on the real run
# ---------------------------------------------------------------------------------------------


def test_every_state_series_and_the_covariance_at_every_step(short_run) -> None:
    run, path, _ = short_run
    rec = Recording(path)
    steps, names = len(run.t), run.filt.layout.names
    assert len(names) == 33 and rec.metadata()["layout"]["names"] == names
    frame = rec.load("filter/**")
    mu_i = rec.load("observability/mu_i/**")
    np.testing.assert_allclose(frame.index.to_numpy(), run.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mu_i.index.to_numpy(), run.t, rtol=0, atol=1e-9)
    for name in names:
        for kind in ("estimate", "truth", "error", "sigma"):
            column = f"filter/{kind}/{name}"
            assert column in frame, f"{column} missing"
            assert np.isfinite(frame[column]).all(), f"{column} not finite at every step"
        assert (frame[f"filter/sigma/{name}"] > 0).all(), name
        # one value per step; NaN ("not computed") until the observability issue
        assert f"observability/mu_i/{name}" in mu_i, f"mu_i of {name} missing"
    assert len(rec.load("observability/mu")) == steps

    cov = rec.tensor("filter/covariance")
    assert cov.data.shape == (steps, 33, 33)
    np.testing.assert_allclose(cov.t, run.t, rtol=0, atol=1e-9)
    assert np.isfinite(cov.data).all()
    np.testing.assert_array_equal(cov.data, np.swapaxes(cov.data, 1, 2))
    # its diagonal is the recorded sigma squared (float32 against float64 display values)
    scales = np.tile(np.array(run.filt.layout.display_scales()), (steps, 1))
    # the recording shows d lambda, d phi as metres east and north
    m, n = earth.principal_radii(run.estimate.lat)
    lay = run.filt.layout
    scales[:, lay.pos("position", "lon")] *= (n + run.estimate.h) * np.cos(run.estimate.lat)
    scales[:, lay.pos("position", "lat")] *= m + run.estimate.h
    sigma_file = np.stack([frame[f"filter/sigma/{n}"] for n in names], axis=1)
    sd = np.sqrt(np.einsum("sii->si", cov.data.astype(np.float64))) * scales
    np.testing.assert_allclose(sd, sigma_file, rtol=1e-6)
    assert rec.tensor("filter/correlation").data.shape == (steps, 33, 33)


# ---------------------------------------------------------------------------------------------
# `replay report` on the real file
# ---------------------------------------------------------------------------------------------


def _row(text: str, *first: str) -> list[str]:
    """The cells of the table row of ``text`` whose first cell begins with ``first``."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if cells and cells[0].startswith(first):
            return cells
    raise AssertionError(f"no row starting with {first!r} in:\n{text}")


def test_report_prints_what_the_run_printed(short_run, capsys) -> None:
    """`replay report` on the recording: the run's own tables, every figure to the printed
    precision (the very text), and with --json the same figures in full."""
    run, path, csv = short_run
    commands.run_summary(run)
    ran = capsys.readouterr().err
    assert cli.main(["report", str(path)]) == 0
    reported = capsys.readouterr().out
    assert "radial error at end" in ran and reported.endswith(ran)
    assert hashlib.sha256(csv.read_bytes()).hexdigest() in reported  # the input's provenance
    assert commands.cmd_report(Namespace(recording=str(path), json=True)) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["figures"] == json.loads(json.dumps(run_figures(run).as_dict()))


def test_report_outage_end_is_the_last_step_without_gnss(short_run, capsys) -> None:
    """The outage figures are those of 1479 s, the last step before the fix at 1480 s (the
    report once took the step of the first fix back, and disagreed with the run)."""
    run, path, _ = short_run
    rec = Recording(path)
    radial = rec.load("nav_error/radial/*")["nav_error/radial/error"]
    last = OUTAGE[1] - 1.0
    assert cli.main(["report", str(path)]) == 0
    text = capsys.readouterr().out
    outage = _row(text, f"outage {OUTAGE[0]:.0f}-{OUTAGE[1]:.0f} s")
    assert outage[1].startswith(f"{radial.loc[last]:.1f} m (1σ ")
    # the first fix back already moves it: the old rule (t <= end) would print another figure
    assert f"{radial.loc[OUTAGE[1]]:.1f}" != f"{radial.loc[last]:.1f}"
    layout = run.filt.layout
    last_values = {kind: rec.load(f"filter/{kind}/**").iloc[-1] for kind in FINAL_KINDS}
    for name in layout.names[layout.instrument]:
        cells = _row(text, name)
        assert cells[1] == BLOCKS[name.split("/")[0]].display_unit, name
        # to the printed precision: 4 significant digits with a sign, sigma 3
        for kind, cell, spec in zip(FINAL_KINDS, cells[2:5], ("+.4g", "+.4g", ".3g"), strict=True):
            assert cell == format(last_values[kind][f"filter/{kind}/{name}"], spec), (name, kind)
