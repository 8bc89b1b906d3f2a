"""ingest.mcap_schema, mcap_write, mcap_read: exact round trip, independent decoding, byte
layout, errors, atomic writes."""

from __future__ import annotations

import io
import json
import re
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import MessageIndex
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from foundation.errors import InputError
from fusion.streams import BaroStream, GnssStream, ImuStream, Streams, TruthStream
from ingest import mcap_read, mcap_schema, mcap_write
from ingest.mcap_read import read_mcap
from ingest.mcap_schema import describe_layout, ns_to_seconds
from ingest.mcap_write import as_stored, stored_angles, write_mcap

SEED = 20240611
STEPS = 3000  # 30 s at 100 Hz
SMALL_STEPS = 600
STEP_NS = 10_000_000
GNSS_EVERY = 10  # steps: 10 Hz
BARO_EVERY = 4  # steps: 25 Hz
TELEMETRY_EVERY = 100  # steps: 1 Hz
TOPICS = ("/imu", "/truth", "/gnss/fix", "/gnss/velocity", "/baro", "/telemetry")
# The shared checker (checks/closure.py) finds fields by these patterns; each must hit one field.
IMU_PATTERNS = (r"theta.*\.x$", r"theta.*\.y$", r"theta.*\.z$", r"vel.*\.x$", r"vel.*\.y$",
                r"vel.*\.z$")  # fmt: skip
TRUTH_PATTERNS = (r"^lat", r"^lon", r"^(height|alt)", r"(v_?n|north)", r"(v_?[hu]|up)",
                  r"(v_?e|east)", r"^(heading|psi)", r"^(pitch|theta)",
                  r"^(roll|gamma)")  # fmt: skip
UNIT_SUFFIX = re.compile(r"_(s|rad|deg|m|mps)(\.[xyz])?$")


def make_streams(steps: int = STEPS, seed: int = SEED, on_grid: bool = True) -> Streams:
    """Small random streams with the real layout; times on the ns grid unless ``on_grid=False``."""
    rng = np.random.default_rng(seed)
    t = ns_to_seconds(np.arange(steps + 1) * STEP_NS) if on_grid else np.arange(steps + 1) * 0.01
    truth = TruthStream(
        t=t,
        lat=0.96 + np.cumsum(rng.normal(0, 1e-7, steps + 1)),
        lon=-2.1 + np.cumsum(rng.normal(0, 1e-7, steps + 1)),
        h=rng.uniform(-50.0, 12_000.0, steps + 1),
        v_n=rng.normal(0, 100.0, (steps + 1, 3)),
        euler=rng.uniform(-np.pi, np.pi, (steps + 1, 3)),
    )
    imu = ImuStream(
        t=t[1:],
        dt=np.diff(t),
        dtheta=rng.normal(0, 1e-3, (steps, 3)),
        dvel=rng.normal(0, 0.1, (steps, 3)),
    )
    gi = np.arange(0, steps + 1, GNSS_EVERY)
    gnss = GnssStream(
        t=t[gi],
        lat=truth.lat[gi] + rng.normal(0, 1e-7, len(gi)),
        lon=truth.lon[gi] + rng.normal(0, 1e-7, len(gi)),
        h=truth.h[gi] + rng.normal(0, 3.0, len(gi)),
        v_n=truth.v_n[gi] + rng.normal(0, 0.1, (len(gi), 3)),
        sigma_pos=rng.uniform(0.5, 8.0, (len(gi), 3)),
        sigma_vel=rng.uniform(0.02, 0.5, (len(gi), 3)),
    )
    bi = np.arange(0, steps + 1, BARO_EVERY)
    baro = BaroStream(t=t[bi], h=truth.h[bi] + 12.0, sigma=rng.uniform(1.0, 3.0, len(bi)))
    rows = len(np.arange(0, steps + 1, TELEMETRY_EVERY))
    # Names of every length mod 4 (CDR string padding), a non-ASCII one, and NaN/inf values.
    names = ["time", "Lat (deg)", "lon_deg", "h", "GS kt", "Höhe über Grund m", "flags"]
    telemetry = {name: rng.normal(size=rows) for name in names}
    telemetry["flags"][::3] = np.nan
    telemetry["GS kt"][1] = np.inf
    metadata = {
        "profile": {"name": "navigation", "gyro_bias_deg_h": 0.01, "list": [1, 2.5, None]},
        "run": {"seed": seed, "input_sha256": "ab" * 32, "nested": {"a": {"b": [True, False]}}},
        "empty": {},
    }
    return Streams(imu, truth, gnss, baro, telemetry, metadata)


def telemetry_times(streams: Streams) -> np.ndarray:
    return streams.truth.t[::TELEMETRY_EVERY][: len(next(iter(streams.telemetry.values())))]


def arrays(streams: Streams) -> dict[str, np.ndarray]:
    """Every array of the streams by dotted name."""
    out = {}
    for part in ("imu", "truth", "gnss", "baro"):
        stream = getattr(streams, part)
        for name in stream.__dataclass_fields__:
            out[f"{part}.{name}"] = getattr(stream, name)
    out.update({f"telemetry.{k}": v for k, v in streams.telemetry.items()})
    return out


def assert_bit_equal(a: np.ndarray, b: np.ndarray, name: str) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype == np.float64, name
    assert np.array_equal(a.view(np.uint64), b.view(np.uint64)), name


@pytest.fixture(scope="module")
def streams() -> Streams:
    return make_streams()


@pytest.fixture(scope="module")
def mcap_file(tmp_path_factory, streams) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "flight.mcap"
    write_mcap(path, streams, telemetry_t=telemetry_times(streams))
    return path


@pytest.fixture(scope="module")
def small() -> Streams:
    """For the tests that go through the mcap library message by message."""
    return make_streams(steps=SMALL_STEPS, seed=SEED + 1)


@pytest.fixture(scope="module")
def small_file(tmp_path_factory, small) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "small.mcap"
    write_mcap(path, small, telemetry_t=telemetry_times(small))
    return path


def decoded(path: Path, topic: str) -> list:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return list(reader.iter_decoded_messages(topics=[topic]))


def flatten(msg, prefix: str = "") -> dict[str, float]:
    """Numeric fields by dotted name, as the shared checker (checks/mcapread.py) flattens them."""
    out = {}
    for name in msg.__slots__:
        value = getattr(msg, name)
        if isinstance(value, (int, float)):
            out[prefix + name] = float(value)
        elif hasattr(value, "__slots__"):
            out.update(flatten(value, f"{prefix}{name}."))
    return out


# ---------------------------------------------------------------------------------------------
# Round trip
# ---------------------------------------------------------------------------------------------


def test_round_trip_is_bit_exact_to_the_stored_form(mcap_file, streams):
    back = read_mcap(mcap_file)
    stored, original = arrays(as_stored(streams)), arrays(streams)
    got = arrays(back)
    assert got.keys() == original.keys()
    assert list(back.telemetry) == list(streams.telemetry)  # column order kept
    for name, value in got.items():
        assert value.flags.c_contiguous, name
        assert_bit_equal(value, stored[name], name)
        if name.endswith((".lat", ".lon")):
            # Degrees in the file: within 2 ulp of the radians written.
            np.testing.assert_array_max_ulp(value, original[name], maxulp=2)
        else:
            assert_bit_equal(value, original[name], name)  # everything else unchanged
    assert back.metadata == streams.metadata


def test_off_grid_times_move_less_than_half_a_nanosecond_and_stay_equal(tmp_path):
    streams = make_streams(steps=500, on_grid=False)
    path = tmp_path / "offgrid.mcap"
    write_mcap(path, streams)
    back = read_mcap(path)
    for name, value in arrays(back).items():
        assert_bit_equal(value, arrays(as_stored(streams))[name], name)
    assert np.abs(back.truth.t - streams.truth.t).max() <= 0.5e-9 + 1e-15
    assert np.array_equal(back.imu.t, back.truth.t[1:])  # imu.t[k] == truth.t[k+1] survives
    assert np.array_equal(back.gnss.t, back.truth.t[::GNSS_EVERY])


def test_as_stored_keeps_times_on_the_grid():
    t = np.arange(100_000) * 0.01 + 1e-13
    once = ns_to_seconds(mcap_schema.seconds_to_ns(t))
    assert np.array_equal(once, ns_to_seconds(mcap_schema.seconds_to_ns(once)))
    assert np.abs(once - t).max() <= 0.5e-9


@pytest.mark.parametrize("compression", ["lz4", ""])
def test_other_compressions(tmp_path, compression):
    streams = make_streams(steps=300)
    path = tmp_path / "c.mcap"
    write_mcap(path, streams, compression=compression)
    for name, value in arrays(read_mcap(path)).items():
        assert_bit_equal(value, arrays(as_stored(streams))[name], name)


def test_empty_streams_round_trip(tmp_path):
    streams = make_streams(steps=200)
    e1, e3 = np.zeros(0), np.zeros((0, 3))
    streams.gnss = GnssStream(e1, e1, e1, e1, e3, e3, e3)
    streams.baro = BaroStream(e1, e1, e1)
    streams.telemetry = {"a": e1, "b": e1}
    streams.metadata = {}
    path = tmp_path / "empty.mcap"
    write_mcap(path, streams)
    back = read_mcap(path)
    assert back.gnss.v_n.shape == (0, 3) and back.baro.t.shape == (0,)
    assert list(back.telemetry) == ["a", "b"] and back.telemetry["a"].shape == (0,)
    assert back.metadata == {}
    assert_bit_equal(back.imu.dtheta, streams.imu.dtheta, "imu.dtheta")


def test_telemetry_without_times_is_stamped_zero(tmp_path, streams):
    path = tmp_path / "notime.mcap"
    write_mcap(path, streams)
    messages = decoded(path, "/telemetry")
    assert {m.message.log_time for m in messages} == {0}
    assert [m.message.sequence for m in messages] == list(range(len(messages)))
    back = read_mcap(path)
    for name, value in streams.telemetry.items():
        assert_bit_equal(back.telemetry[name], value, name)


def test_invalid_streams_are_refused_before_writing(tmp_path, streams):
    bad = make_streams(steps=100)
    bad.imu.t = bad.imu.t - 1.0  # negative time
    with pytest.raises(ValueError, match="imu.t"):
        write_mcap(tmp_path / "x.mcap", bad)
    bad = make_streams(steps=100)
    bad.truth.v_n = bad.truth.v_n[:, :2]
    with pytest.raises(ValueError, match="truth.v_n"):
        write_mcap(tmp_path / "x.mcap", bad)
    bad = make_streams(steps=100)
    bad.metadata = {"run": {"when": object()}}
    with pytest.raises(ValueError, match="JSON"):
        write_mcap(tmp_path / "x.mcap", bad)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------
# What other readers see
# ---------------------------------------------------------------------------------------------


def test_independent_decoder_reads_the_same_values(mcap_file, streams):
    imu = decoded(mcap_file, "/imu")
    assert [m.schema.name for m in imu[:1]] == ["replay_msgs/msg/ImuIncrement"]
    assert [m.message.log_time for m in imu] == list(mcap_schema.seconds_to_ns(streams.imu.t))
    fields = [flatten(m.decoded_message) for m in imu]
    for pattern in IMU_PATTERNS:
        assert len([k for k in fields[0] if re.search(pattern, k, re.I)]) == 1, pattern
    col = {k: np.array([f[k] for f in fields]) for k in fields[0]}
    np.testing.assert_array_equal(col["dt_s"], streams.imu.dt)
    for i, axis in enumerate("xyz"):
        np.testing.assert_array_equal(col[f"delta_theta_rad.{axis}"], streams.imu.dtheta[:, i])
        np.testing.assert_array_equal(col[f"delta_velocity_mps.{axis}"], streams.imu.dvel[:, i])
    ns = col["stamp.sec"].astype(np.int64) * 10**9 + col["stamp.nanosec"].astype(np.int64)
    np.testing.assert_array_equal(ns, mcap_schema.seconds_to_ns(streams.imu.t))

    truth = [flatten(m.decoded_message) for m in decoded(mcap_file, "/truth")]
    names = [k for k in truth[0] if not k.startswith("stamp.")]
    assert all(UNIT_SUFFIX.search(k) for k in names), names  # every field names its unit
    for pattern in TRUTH_PATTERNS:
        assert len([k for k in truth[0] if re.search(pattern, k, re.I)]) == 1, pattern
    col = {k: np.array([f[k] for f in truth]) for k in truth[0]}
    tru = streams.truth
    # the degrees of the stored form (its own round trip), within 2 ulp of the radians given
    np.testing.assert_array_equal(col["latitude_deg"], np.degrees(stored_angles(tru.lat)))
    np.testing.assert_array_equal(col["longitude_deg"], np.degrees(stored_angles(tru.lon)))
    np.testing.assert_array_max_ulp(np.radians(col["latitude_deg"]), tru.lat, maxulp=2)
    np.testing.assert_array_equal(col["height_m"], tru.h)
    for i, name in enumerate(("v_north_mps", "v_up_mps", "v_east_mps")):
        np.testing.assert_array_equal(col[name], tru.v_n[:, i])
    for i, name in enumerate(("heading_rad", "pitch_rad", "roll_rad")):
        np.testing.assert_array_equal(col[name], tru.euler[:, i])

    vel = [m.decoded_message for m in decoded(mcap_file, "/gnss/velocity")]
    np.testing.assert_array_equal([v.v_up_mps for v in vel], streams.gnss.v_n[:, 1])
    np.testing.assert_array_equal([v.sigma_east_mps for v in vel], streams.gnss.sigma_vel[:, 2])
    baro = [m.decoded_message for m in decoded(mcap_file, "/baro")]
    np.testing.assert_array_equal([b.height_m for b in baro], streams.baro.h)
    rows = [m.decoded_message for m in decoded(mcap_file, "/telemetry")]
    assert rows[0].names == list(streams.telemetry)
    values = np.array([r.values for r in rows])
    for i, column in enumerate(streams.telemetry.values()):
        np.testing.assert_array_equal(values[:, i], column)


def test_navsatfix_covariance_is_enu(mcap_file, streams):
    fixes = decoded(mcap_file, "/gnss/fix")
    assert fixes[0].schema.name == "sensor_msgs/msg/NavSatFix"
    gnss = streams.gnss
    for k, item in enumerate(fixes):
        fix = item.decoded_message
        cov = np.reshape(fix.position_covariance, (3, 3))
        north, up, east = gnss.sigma_pos[k]
        np.testing.assert_array_equal(np.diag(cov), [east * east, north * north, up * up])
        assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
        assert fix.position_covariance_type == 2  # COVARIANCE_TYPE_DIAGONAL_KNOWN
        assert fix.status.status == 0 and fix.header.frame_id == mcap_schema.GNSS_FRAME_ID
        assert fix.latitude == np.degrees(stored_angles(gnss.lat[k])) and fix.altitude == gnss.h[k]


def test_cdr_bytes_match_the_mcap_ros2_serialiser(mcap_file):
    """Our numpy records hold exactly the bytes mcap_ros2 would write for the same messages."""
    count = 5
    ours = {}
    with open(mcap_file, "rb") as f:
        for topic in TOPICS:
            items = []
            f.seek(0)
            it = make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[topic], log_time_order=False
            )
            for _, (schema, _, message, msg) in zip(range(count), it, strict=False):
                items.append((schema, message, msg))
            ours[topic] = items
    buf = io.BytesIO()
    writer = Ros2Writer(buf)
    schemas = {}
    for topic, items in ours.items():
        schema = items[0][0]
        if schema.name not in schemas:
            schemas[schema.name] = writer.register_msgdef(schema.name, schema.data.decode())
        for _, message, msg in items:
            writer.write_message(topic, schemas[schema.name], msg, log_time=message.log_time)
    writer.finish()
    buf.seek(0)
    theirs: dict[str, list[bytes]] = {}
    for _, channel, message in make_reader(buf).iter_messages(log_time_order=False):
        theirs.setdefault(channel.topic, []).append(message.data)
    for topic, items in ours.items():
        assert [m.data for _, m, _ in items] == theirs[topic], topic


def test_message_index_matches_the_mcap_library():
    log_time = np.array([30, 10, 20, 20], dtype=np.uint64)
    offsets = np.array([0, 99, 198, 297], dtype=np.uint64)
    records = sorted(zip(log_time.tolist(), offsets.tolist(), strict=True), key=lambda r: r[0])
    assert mcap_write._message_index_bytes(7, log_time, offsets) == mcap_write._record_bytes(
        MessageIndex(channel_id=7, records=records)
    )


def test_file_structure_is_standard(small_file, small):
    """CRCs, indexes, statistics and summary offsets as the mcap library expects them."""
    with open(small_file, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts.get(i, 0)
                  for i, c in summary.channels.items()}  # fmt: skip
        assert counts["/imu"] == len(small.imu.t) and counts["/truth"] == len(small.truth.t)
        assert summary.statistics.message_count == sum(counts.values())
        assert summary.statistics.metadata_count == len(small.metadata)
        seen: dict[str, int] = {}
        last = -1
        for _, channel, message in reader.iter_messages():  # log-time order, CRCs checked
            assert message.log_time >= last
            last = message.log_time
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
        assert seen == {t: n for t, n in counts.items() if n}
        assert {m.name for m in reader.iter_metadata()} == set(small.metadata)
    # Footer CRC: every byte from the summary start through the footer's summary_offset_start.
    data = small_file.read_bytes()
    footer_at = len(data) - len(mcap_schema.MCAP_MAGIC) - (1 + 8 + 8 + 8 + 4)
    start, offsets, crc = struct.unpack_from("<QQI", data, footer_at + 1 + 8)
    assert data[footer_at] == 0x02 and start > 0 and offsets > start
    assert zlib.crc32(data[start : footer_at + 1 + 8 + 8 + 8]) == crc
    # The linear reader (what a pipe gets) walks every record, checking chunk CRCs.
    with open(small_file, "rb") as f:
        linear = NonSeekingReader(f, validate_crcs=True)
        assert sum(1 for _ in linear.iter_messages()) == summary.statistics.message_count


def test_a_file_rechunked_by_the_mcap_library_still_reads(tmp_path, small_file, small):
    """Interleaved chunks with schema and channel records inside them: the slow path."""
    path = tmp_path / "rechunked.mcap"
    with open(small_file, "rb") as src, open(path, "wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        writer = McapWriter(dst, chunk_size=16 * 1024)
        writer.start(profile="ros2")
        ids = {}
        for sid, schema in summary.schemas.items():
            ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids = {}
        for cid, channel in summary.channels.items():
            channel_ids[cid] = writer.register_channel(
                channel.topic, channel.message_encoding, ids[channel.schema_id], channel.metadata
            )
        for _, channel, message in reader.iter_messages():
            writer.add_message(
                channel_ids[channel.id], message.log_time, message.data, message.publish_time,
                message.sequence,
            )  # fmt: skip
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        writer.finish()
    back = read_mcap(path)
    for name, value in arrays(back).items():
        assert_bit_equal(value, arrays(as_stored(small))[name], name)
    assert back.metadata == small.metadata


def test_rerun_converts_the_file(tmp_path, mcap_file):
    exe = Path(sys.executable).with_name("rerun")
    rerun = str(exe) if exe.exists() else shutil.which("rerun")
    if rerun is None:
        pytest.skip("the rerun CLI is not installed")
    out = tmp_path / "flight.rrd"
    done = subprocess.run(
        [rerun, "mcap", "convert", str(mcap_file), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 0


def test_describe_layout_documents_every_topic_and_field():
    table = describe_layout()
    for topic in TOPICS:
        assert f"`{topic}`" in table
    for name in (
        mcap_schema._TRUTH_FIELDS + mcap_schema._VELOCITY_FIELDS + ("dt_s", "delta_theta_rad")
    ):
        assert name in table
    assert table in mcap_schema.__doc__


# ---------------------------------------------------------------------------------------------
# Refusals
# ---------------------------------------------------------------------------------------------


def refused(path: Path, *words: str) -> str:
    with pytest.raises(InputError) as info:
        read_mcap(path)
    text = str(info.value)
    assert str(path) in text
    for word in words:
        assert word in text, text
    assert "\n" not in text  # one paragraph
    return text


@pytest.mark.parametrize("keep", [0.7, 0.999])
def test_truncated_file(tmp_path, small_file, keep):
    data = small_file.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: int(len(data) * keep)])
    refused(path, "incomplete")


def test_damaged_chunk(tmp_path, small_file):
    data = bytearray(small_file.read_bytes())
    with open(small_file, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 64] = bytes(64)
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(data))
    refused(path, "damaged")


def test_not_mcap(tmp_path):
    path = tmp_path / "flight.mcap"
    path.write_text("time,lat,lon\n0,55.0,37.0\n")
    refused(path, "not an MCAP file")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    refused(path, "empty")


def test_missing_file(tmp_path):
    refused(tmp_path / "nowhere.mcap", "cannot open")


def foreign(path: Path, topics: dict[str, tuple[str, str]]) -> Path:
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        for topic, (name, text) in topics.items():
            schema = writer.register_msgdef(name, text)
            writer.write_message(topic, schema, {"x": 1.0}, log_time=1)
        writer.finish()
    return path


def test_mcap_of_another_tool_without_our_topics(tmp_path):
    path = foreign(tmp_path / "other.mcap", {"/camera/info": ("other_msgs/msg/X", "float64 x")})
    refused(path, "/imu", "/camera/info")


def test_mcap_of_another_tool_with_other_schemas(tmp_path):
    topics = {t: ("sensor_msgs/msg/Imu", "float64 x") for t in mcap_read._REQUIRED}
    path = foreign(tmp_path / "other.mcap", topics)
    refused(path, "sensor_msgs/msg/Imu", "another tool")


def test_a_filtered_file_missing_messages(tmp_path, small_file):
    """Dropping messages from /imu (e.g. a time-filtered copy) is caught by sequence numbers."""
    path = tmp_path / "filtered.mcap"
    with open(small_file, "rb") as src, open(path, "wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        writer = McapWriter(dst)
        writer.start(profile="ros2")
        ids = {s: writer.register_schema(x.name, x.encoding, x.data)
               for s, x in summary.schemas.items()}  # fmt: skip
        chans = {
            c: writer.register_channel(x.topic, x.message_encoding, ids[x.schema_id], x.metadata)
            for c, x in summary.channels.items()
        }
        for _, channel, m in reader.iter_messages():
            if channel.topic == "/imu" and m.sequence == 5:
                continue
            writer.add_message(chans[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()
    refused(path, "/imu", "missing")


# ---------------------------------------------------------------------------------------------
# Atomic output
# ---------------------------------------------------------------------------------------------


def test_a_failing_write_leaves_no_file(tmp_path, monkeypatch, streams):
    real = mcap_write._compress
    calls = []

    def compress_then_fail(raw, compression):
        calls.append(1)
        if len(calls) > 2:
            raise OSError("No space left on device")
        return real(raw, compression)

    monkeypatch.setattr(mcap_write, "_compress", compress_then_fail)
    target = tmp_path / "out.mcap"
    with pytest.raises(OSError, match="No space"):
        write_mcap(target, streams)
    # it did fail midway, after writing chunks (those queued behind the failing one may have
    # been compressed already: the encoder runs ENCODE_AHEAD chunks ahead of the writer)
    assert 3 <= len(calls) <= 3 + mcap_write.ENCODE_AHEAD
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


def test_a_failing_write_keeps_the_previous_file(tmp_path, monkeypatch, streams):
    target = tmp_path / "out.mcap"
    write_mcap(target, streams)
    before = target.read_bytes()

    def fail(raw, compression):
        raise OSError("No space left on device")

    monkeypatch.setattr(mcap_write, "_compress", fail)
    with pytest.raises(OSError):
        write_mcap(target, make_streams(steps=100))
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["out.mcap"]


def test_metadata_values_are_json_text(mcap_file, streams):
    with open(mcap_file, "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records["run"]["seed"] == json.dumps(streams.metadata["run"]["seed"])
    assert json.loads(records["profile"]["list"]) == [1, 2.5, None]
