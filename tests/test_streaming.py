"""The covariance history streamed instead of held: the filter's chunks against the history it
holds otherwise, and the recording written beside the run against the one written after it."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.filter import KERNEL_CHUNK, FilterConfig, discard_covariance, run_filter
from fusion.profile import load_profile
from fusion.summary import run_figures
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
from recordings import rrd
from recordings.background import MAX_WAITING, BackgroundRecording
from recordings.reader import Recording, load_tensor

PROFILE = load_profile("navigation")


@pytest.fixture(scope="module")
def streams(synthetic_csv):
    return build_streams(read_telemetry(synthetic_csv), PROFILE, seed=3)[0]


@pytest.fixture(scope="module")
def held(streams):
    """The run holding its history, and the same run streaming it (chunks collected)."""
    config = FilterConfig(outages=((300.0, 500.0),))
    chunks: list[tuple[np.ndarray, np.ndarray]] = []
    streamed = run_filter(
        streams, PROFILE, config, covariance=lambda t, p: chunks.append((t.copy(), p.copy()))
    )
    return run_filter(streams, PROFILE, config), streamed, chunks


def test_chunks_are_the_held_history_bit_for_bit(held) -> None:
    whole, streamed, chunks = held
    assert len(whole.t) > 2 * KERNEL_CHUNK  # several chunks, the last one short
    assert [len(t) for t, _ in chunks[:-1]] == [KERNEL_CHUNK] * (len(chunks) - 1)
    np.testing.assert_array_equal(np.concatenate([t for t, _ in chunks]), whole.t)
    np.testing.assert_array_equal(np.concatenate([p for _, p in chunks]), whole.filt.covariance)
    assert streamed.filt.covariance.shape == (0,) + whole.filt.covariance.shape[1:]
    np.testing.assert_array_equal(streamed.filt.nees, whole.filt.nees)
    for name in ("estimate", "sigma", "innovation", "nis"):
        np.testing.assert_array_equal(getattr(streamed.filt, name), getattr(whole.filt, name))


def test_figures_do_not_depend_on_holding_the_history(held) -> None:
    whole, streamed, _ = held
    assert run_figures(streamed) == run_figures(whole)


def test_discarding_keeps_the_figures(streams, held) -> None:
    whole, _, _ = held
    run = run_filter(
        streams, PROFILE, FilterConfig(outages=((300.0, 500.0),)), None, discard_covariance
    )
    assert run_figures(run) == run_figures(whole)


def test_background_recording_holds_what_write_records(streams, held, tmp_path) -> None:
    whole, _, _ = held
    after = rrd.write(whole, tmp_path / "after.rrd")
    beside = BackgroundRecording(
        tmp_path / "beside.rrd", whole.filt.layout, whole.filt.measurement_names, whole.properties
    )
    config = FilterConfig(outages=((300.0, 500.0),))
    run = run_filter(streams, PROFILE, config, covariance=beside.covariance)
    run.properties = whole.properties
    beside.finish(run)
    for entity in ("filter/covariance", "filter/correlation"):
        a, b = load_tensor(after, entity), load_tensor(tmp_path / "beside.rrd", entity)
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.data, b.data)
    assert Recording(tmp_path / "beside.rrd").metadata() == Recording(after).metadata()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["after.rrd", "beside.rrd"]


def test_an_error_in_the_recording_thread_reaches_the_caller(held, tmp_path, monkeypatch):
    whole, _, _ = held
    target = tmp_path / "run.rrd"
    target.write_bytes(b"an older recording")

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rrd, "log_covariance", boom)
    rec = BackgroundRecording(target, whole.filt.layout, whole.filt.measurement_names, {})
    with pytest.raises(RuntimeError, match="disk full"):
        for _ in range(2 * MAX_WAITING + 2):  # the error shows at a later chunk or at the end
            rec.covariance(whole.t[:5], whole.filt.covariance[:5])
        rec.finish(whole)
    rec.abort()
    assert target.read_bytes() == b"an older recording"  # nothing replaced, nothing left
    assert list(tmp_path.iterdir()) == [target]


def test_abort_leaves_no_file(held, tmp_path) -> None:
    whole, _, _ = held
    rec = BackgroundRecording(tmp_path / "run.rrd", whole.filt.layout, ["a"], {})
    rec.covariance(whole.t[:5], whole.filt.covariance[:5])
    rec.abort()
    assert list(tmp_path.iterdir()) == []


def test_replay_run_that_fails_after_the_filter_leaves_no_recording(
    synthetic_csv, tmp_path, monkeypatch
) -> None:
    from foundation.errors import InputError
    from fusion import observability
    from replay import cli

    def refuse(*args, **kwargs):
        raise InputError("stop here.", "Nothing to fix: a test.")

    monkeypatch.setattr(observability, "fill", refuse)
    out = tmp_path / "run.rrd"
    code = cli.main(["run", str(synthetic_csv), "--outage", "200s", "-o", str(out), "--quiet"])
    assert code == 2
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra", [[], ["--smooth"]])
def test_replay_run_lets_the_streams_go_before_mu_i(
    synthetic_csv, tmp_path, monkeypatch, extra
) -> None:
    """Past the filter a run needs its results only: the 100 Hz streams are freed before
    mu_i and the recording (for a 24 h flight that is the difference of 1.92 and 1.66 GB)."""
    import gc
    import shutil
    import weakref

    from fusion import observability
    from replay import commands
    from replay.cli import main

    loaded: list[weakref.ref] = []
    held_at_mu: list[int] = []
    load, fill = commands.load_segments, observability.fill

    def load_and_watch(*args, **kwargs):
        parts, where = load(*args, **kwargs)
        loaded.extend(weakref.ref(s.imu.dtheta) for s, _ in parts)
        return parts, where

    def fill_and_count(*args, **kwargs):
        gc.collect()
        held_at_mu.append(sum(ref() is not None for ref in loaded))
        return fill(*args, **kwargs)

    monkeypatch.setattr(commands, "load_segments", load_and_watch)
    monkeypatch.setattr(observability, "fill", fill_and_count)
    csv = tmp_path / "flight.csv"
    shutil.copy(synthetic_csv, csv)
    argv = ["run", str(csv), "--outage", "100s", "--quiet", *extra]
    assert main(argv) == 0
    assert len(loaded) == 1 and held_at_mu == [0]
