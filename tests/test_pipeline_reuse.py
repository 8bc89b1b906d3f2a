"""``build_streams(reuse=True)``: a worker's seeds of one flight start from its kept seed-free
motion (fit, truth, ideal increments) and get the streams of a fresh ingest, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fusion.profile import load_profile
from ingest import pipeline
from ingest.telemetry import read_telemetry
from ingest.trajectory import FitSettings


def _assert_same(a, b, where: str = "streams") -> None:
    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            _assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), where
    else:
        assert a == b, where


@pytest.mark.slow
def test_kept_motion_gives_the_streams_of_a_fresh_ingest(bundled_segment, monkeypatch) -> None:
    monkeypatch.setattr(pipeline, "BLOCK_STEPS", 7000)  # several blocks on a short flight
    monkeypatch.setattr(pipeline, "_kept", None)
    fits = []
    fit_motion = pipeline.fit_motion
    monkeypatch.setattr(pipeline, "fit_motion", lambda *a: fits.append(1) or fit_motion(*a))
    profile = load_profile("navigation")
    first = read_telemetry(bundled_segment(2000, 2250))
    for seed in (3, 4):
        fresh, fresh_report = pipeline.build_streams(first, profile, seed)
        kept, kept_report = pipeline.build_streams(first, profile, seed, reuse=True)
        _assert_same(fresh, kept)
        assert fresh_report.warnings == kept_report.warnings
        _assert_same(fresh_report.residual_rms, kept_report.residual_rms)
    assert len(fits) == 3  # seed 4's second ingest refits nothing
    assert len(fresh.imu.t) > 3 * 7000
    # another flight of the same file (same sha256): not confused, and it replaces the first
    other = dataclasses.replace(
        read_telemetry(bundled_segment(2100, 2350)), sha256=first.sha256, source=first.source
    )
    _assert_same(
        pipeline.build_streams(other, profile, 5)[0],
        pipeline.build_streams(other, profile, 5, reuse=True)[0],
    )
    assert len(fits) == 5
    # nor are other fit settings or another rate
    pipeline.build_streams(other, profile, 5, settings=FitSettings(cutoff_s=4.0), reuse=True)
    pipeline.build_streams(other, profile, 5, rate_hz=50.0, reuse=True)
    assert len(fits) == 7


def test_ingest_streams_are_those_its_mcap_reads_back(bundled_segment, tmp_path, monkeypatch):
    """The synthesis makes the truth's times and angles in stored form block by block (not
    converted afterwards): exactly what the file gives back, latitudes and longitudes too
    (once 1 ulp apart in one value of six: the stored form was one degree round trip, not
    its fixed point), and ``imu.t`` is the truth's times from the second on."""
    from ingest.mcap_read import read_mcap

    monkeypatch.setattr(pipeline, "BLOCK_STEPS", 7000)  # several blocks on a short flight
    fresh, _ = pipeline.ingest(bundled_segment(2000, 2250), tmp_path / "seg.mcap", seed=2)
    back = read_mcap(tmp_path / "seg.mcap")
    for part in ("imu", "truth", "gnss", "baro"):
        _assert_same(getattr(fresh, part), getattr(back, part), part)
    assert np.array_equal(fresh.imu.t, fresh.truth.t[1:])
    assert len(fresh.imu.t) > 3 * 7000
