"""A flight too long to hold (:data:`ingest.mcap_blocks.HOLD_STEPS`) is synthesised into its MCAP
block by block and read back by the filter a block at a time: the same file, byte for byte, the
same streams and the same run as when it is held whole. Here the limit is lowered so that the
short synthetic flight is such a flight."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

import ingest.mcap_blocks
from fusion.filter import FilterConfig, discard_covariance, run_filter
from fusion.profile import load_profile
from fusion.streams import ImuStream, TruthStream
from fusion.summary import run_figures
from ingest import pipeline
from ingest.cache import REBUILD_FIX
from ingest.mcap_blocks import DtCounts, StoredImu, StoredTruth
from ingest.mcap_read import read_mcap
from ingest.mcap_schema import CHUNK_TARGET_BYTES, TRUTH_DTYPE
from ingest.mcap_write import ENCODE_AHEAD, BlockFeed
from ingest.segments import split_streams

PROFILE = load_profile("navigation")
IMU_FIELDS = ("t", "dt", "dtheta", "dvel")
TRUTH_FIELDS = ("t", "lat", "lon", "h", "v_n", "euler")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same(a, b, fields) -> None:
    for name in fields:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.fixture(scope="module")
def flights(synthetic_csv, tmp_path_factory):
    """(held streams, streamed streams, their two MCAP files) of the synthetic flight."""
    folder = tmp_path_factory.mktemp("blocks")
    held, _ = pipeline.ingest(synthetic_csv, folder / "held.mcap")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ingest.mcap_blocks, "HOLD_STEPS", 1000)
        streamed, report = pipeline.ingest(synthetic_csv, folder / "streamed.mcap")
    assert "IMU synthesis + MCAP write" in report.timings  # it did go block by block
    return held, streamed, folder / "held.mcap", folder / "streamed.mcap"


def test_the_streamed_file_is_the_held_one_byte_for_byte(flights) -> None:
    held, streamed, held_path, streamed_path = flights
    assert isinstance(held.imu, ImuStream) and isinstance(streamed.imu, StoredImu)
    assert len(held.imu) > 2 * pipeline.BLOCK_STEPS  # several synthesis blocks
    assert _digest(held_path) == _digest(streamed_path)


def test_blocks_read_back_are_the_held_streams(flights) -> None:
    held, streamed, _, _ = flights
    n = len(held.imu)
    assert len(streamed.imu) == n and len(streamed.truth) == n + 1
    rng = np.random.default_rng(7)
    # chunk boundaries, the ends, empty and past-the-end blocks, and random ones
    spans = [(0, 1), (0, 0), (n - 3, n), (n - 3, n + 5), (10_000, 10_700), (0, n)]
    spans += [tuple(sorted(rng.integers(0, n, 2))) for _ in range(12)]
    for a, b in spans:
        _same(streamed.imu.block(a, b), held.imu.block(a, b), IMU_FIELDS)
        _same(streamed.truth.block(a, b + 1), held.truth.block(a, b + 1), TRUTH_FIELDS)
        assert streamed.imu.block(a, b).dtheta.flags.c_contiguous  # as the kernel takes it
    index = np.unique(rng.integers(0, n + 1, 3000))
    _same(streamed.truth.rows(index), held.truth.rows(index), TRUTH_FIELDS)
    assert streamed.truth.span() == held.truth.span()
    assert streamed.imu.dt_median() == held.imu.dt_median() == float(np.median(held.imu.dt))
    whole = read_mcap(Path(flights[3]), hold_steps=None)  # the file read whole: the same
    _same(whole.imu, held.imu, IMU_FIELDS)


def test_the_truth_kept_at_the_fixes_is_the_files(flights) -> None:
    """What the feed kept of the truth as it passed (the filter's epochs) is what the file
    gives back there; other samples are read from the file."""
    _, streamed, _, _ = flights
    at, _ = streamed.truth.kept
    assert len(at) > 1000  # one per fix
    unkept = StoredTruth(streamed.truth.chunks, 0, len(streamed.truth))
    for index in (at, at[5:900:7], np.r_[at[:3], at[3] + 1]):
        _same(streamed.truth.rows(index), unkept.rows(index), TRUTH_FIELDS)


def test_a_stored_stream_finds_its_own_median(flights) -> None:
    _, streamed, _, _ = flights
    fresh = StoredImu(streamed.imu.chunks, 0, len(streamed.imu))  # without the feed's median
    assert fresh.dt_median() == streamed.imu.dt_median()


def test_the_filter_on_stored_streams_is_the_filter_on_held_ones(flights) -> None:
    held, streamed, _, _ = flights
    config = FilterConfig(outages=((1000.0, 1300.0),))
    a = run_filter(held, PROFILE, config, covariance=discard_covariance)
    b = run_filter(streamed, PROFILE, config, covariance=discard_covariance)
    assert run_figures(a) == run_figures(b)
    for name in ("estimate", "sigma", "truth", "nees", "innovation"):
        np.testing.assert_array_equal(getattr(b.filt, name), getattr(a.filt, name))
    _same(b.truth, a.truth, TRUTH_FIELDS)


def test_a_stored_stream_refuses_what_the_whole_read_refuses(flights, tmp_path) -> None:
    """An IMU chunk of big-endian CDR (its CRC cleared, so that the records are what is read):
    refused with the same reason, naming the file, whether read whole or a block at a time."""
    from mcap.reader import make_reader

    from foundation.errors import InputError
    from ingest.mcap_read import _ENCAPSULATION
    from ingest.mcap_schema import TOPIC_IMU
    from ingest.mcap_write import write_mcap

    path = tmp_path / "raw.mcap"
    write_mcap(path, flights[0], compression="")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    imu_id = next(c.id for c in summary.channels.values() if c.topic == TOPIC_IMU)
    chunk = next(i for i in summary.chunk_indexes if imu_id in i.message_index_offsets)
    data = bytearray(path.read_bytes())
    head = chunk.chunk_start_offset + 9  # past the opcode and the record's length
    data[head + 24 : head + 28] = bytes(4)  # after start, end and size: the CRC, 0 = none
    first = head + 28 + 4 + 8  # past the compression name ("") and the records' length
    data[first + _ENCAPSULATION.start + 1] ^= 1  # 00 01 00 00 (little-endian) -> 00 00 00 00
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    for read in (lambda: read_mcap(bad), lambda: read_mcap(bad, hold_steps=10).imu.block(0, 10)):
        with pytest.raises(InputError, match="not little-endian CDR") as info:
            read()
        assert str(bad) in str(info.value)
    # a cache entry's stream, found damaged once the lookup is past, says how to rebuild it
    stored = read_mcap(bad, hold_steps=10, fix=REBUILD_FIX)
    with pytest.raises(InputError, match="--rebuild"):
        stored.imu.block(0, 10)


def test_segments_cut_a_stored_flight(synthetic_csv, tmp_path) -> None:
    """A record split at a gap into two segments in one file, read a block at a time, cut as
    the held one is."""
    import pandas as pd

    rows = pd.read_csv(synthetic_csv)
    later = rows.assign(time_s=rows.time_s + rows.time_s.iloc[-1] + 3600.0)
    source = tmp_path / "two.csv"
    pd.concat([rows, later]).to_csv(source, index=False, float_format="%.10f")
    made = pipeline.ingest_segments(source, tmp_path / "two.mcap")
    parts_held = split_streams(read_mcap(tmp_path / "two.mcap"))
    parts_stored = split_streams(read_mcap(tmp_path / "two.mcap", hold_steps=10))
    assert len(made) == len(parts_stored) == 2
    for h, s in zip(parts_held, parts_stored, strict=True):
        assert isinstance(s.truth, StoredTruth)
        assert len(s.imu) == len(h.imu) and s.duration == h.duration
        _same(s.imu.block(0, len(h.imu)), h.imu, IMU_FIELDS)
        _same(s.truth.block(0, len(h.truth)), h.truth, TRUTH_FIELDS)
        assert s.imu.dt_median() == h.imu.dt_median()


def test_the_feed_holds_a_few_blocks_whatever_the_flight(synthetic_csv, tmp_path, monkeypatch):
    """With blocks 16x smaller the flight is ~44 of them; at no time are more held than the
    chunks the writer encodes ahead need (a bound that does not grow with the flight), and the
    file is still that of the flight synthesised whole with the same blocks."""
    monkeypatch.setattr(pipeline, "BLOCK_STEPS", 1 << 12)
    held, _ = pipeline.ingest(synthetic_csv, tmp_path / "held.mcap")
    most = []
    ready = BlockFeed.ready

    def counting(self, kind, stop):
        ready(self, kind, stop)
        most.append(sum(len(imu) for _, _, imu in self._held))

    monkeypatch.setattr(BlockFeed, "ready", counting)
    monkeypatch.setattr(ingest.mcap_blocks, "HOLD_STEPS", 1000)
    pipeline.ingest(synthetic_csv, tmp_path / "streamed.mcap")
    blocks = -(-len(held.imu) // pipeline.BLOCK_STEPS)
    chunk_rows = CHUNK_TARGET_BYTES // TRUTH_DTYPE.itemsize + 1  # the larger chunks' rows
    bound = (ENCODE_AHEAD + 2) * chunk_rows + pipeline.BLOCK_STEPS
    assert blocks > 40 and 0 < max(most) <= bound < len(held.imu) / 2
    assert _digest(tmp_path / "held.mcap") == _digest(tmp_path / "streamed.mcap")


@pytest.mark.parametrize(
    "dt",
    [
        np.full(7, 0.01),
        np.r_[np.full(5, 0.01), np.full(4, 0.02)],  # even count, two middle values differ
        np.random.default_rng(1).choice([0.0099, 0.01, 0.0101, 0.02], 1001),
        np.random.default_rng(2).normal(0.01, 1e-6, 10),
        np.r_[0.01, np.nan, 0.02],
    ],
)
def test_median_from_counts_is_numpys(dt) -> None:
    counts = DtCounts()
    for part in np.array_split(dt, 3):
        counts.add(part)
    np.testing.assert_array_equal(counts.median(), np.median(dt))


def test_truth_rows_of_a_held_stream() -> None:
    t = np.arange(10.0)
    tr = TruthStream(t, t + 1, t + 2, t + 3, np.c_[t, t, t], np.c_[t, -t, t])
    got = tr.rows(np.array([0, 4, 9]))
    np.testing.assert_array_equal(got.h, [3.0, 7.0, 12.0])
    np.testing.assert_array_equal(got.euler[:, 1], [0.0, -4.0, -9.0])
    assert tr.span() == (0.0, 9.0) and len(tr.block(2, 5)) == 3
