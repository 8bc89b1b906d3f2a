"""Fuzzing and properties of the readers: whatever the bytes, the outcome is a result or the
clear InputError (one paragraph), never another exception; and what the reader promises
(sorting, segments, the antimeridian and the poles) holds for any table.

The readers are fuzzed with hypothesis (bounded examples, derandomised: seconds). The
commands are fuzzed end to end (``@pytest.mark.slow``): 500 seeded cases of
:mod:`tests.fuzz_inputs` (bad CSVs, profiles, column maps, sweep specs, command lines and
ULogs), each run in-process through ``replay.cli.main`` in a folder of its own, and none may end
in a traceback, leave a file that is not a declared output (or any output on failure), modify
its input, accept a value that must be refused, or exit 0 with a non-finite figure printed.
Reproduce one case by hand with ``python -m tests.fuzz_inputs CASE-ID FOLDER``.
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
import traceback
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foundation.errors import InputError
from fusion.profile import load_profile
from ingest.column_map import CANONICAL, load_column_map
from ingest.segments import split_segments
from ingest.telemetry import Telemetry, read_telemetry
from ingest.telemetry_csv import GAP_MAX_S, LATE_MAX_S
from ingest.ulog import log_to_streams, read_imu_csv, read_ulog
from replay.cli import main
from tests import fuzz_inputs
from tests.conftest import BUNDLED, ROOT, synthetic_flight
from tests.fixtures_ulog import imu_csv_from_log, synthetic_log

FUZZ = settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
PROPERTY = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

#: cells that real exports contain and readers trip over
NASTY_CELLS = [
    "", " ", "nan", "NaN", "inf", "-inf", "1e999", "-", "--", "N/A", "null", "0x1F", "1,5",
    "1.2.3", "１２", "TRUE", "false", '"', '""', "'", "\\", "\t", "1e-400", "+", ".", "e5",
    "12:34:56", "2024-06-10T06:00:00Z", "\x00", "∞", "9" * 400, "-0", "0" * 50,
]  # fmt: skip
NASTY_NAMES = ["time_s", "lat_deg", "", " ", "time_s ", "ﾟ", "lat_deg", "a,b", '"q"', "\ufeff"]


def expect_clear(func, *args, **kwargs):
    """Call; an InputError is fine when it is one paragraph. Return the result or None."""
    try:
        return func(*args, **kwargs)
    except InputError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "Traceback" not in msg, msg
        return None


# ---------------------------------------------------------------------------------------------
# the telemetry CSV reader


@pytest.fixture(scope="module")
def base_csv() -> str:
    df = synthetic_flight(duration=40.0, stationary=10.0)
    rng = np.random.default_rng(0)
    for name, value in (("fx_mps2", 0.0), ("fy_mps2", 9.81), ("fz_mps2", 0.0)):
        df[name] = value + 0.01 * rng.standard_normal(len(df))
    for name in ("wx_dps", "wy_dps", "wz_dps"):
        df[name] = 0.01 * rng.standard_normal(len(df))
    df["note"] = "ok"
    return df.to_csv(index=False, float_format="%.8f")


@st.composite
def mutated(draw, text: str) -> bytes:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(
            st.sampled_from(
                ["cell", "delete", "duplicate", "swap", "header", "delimiter", "bytes", "cut",
                 "blank", "extra"]
            )
        )  # fmt: skip
        if len(lines) < 2:
            break
        i = draw(st.integers(1, len(lines) - 1))
        if kind == "cell":
            cells = lines[i].split(",")
            j = draw(st.integers(0, len(cells) - 1))
            cells[j] = draw(st.sampled_from(NASTY_CELLS) | st.text(max_size=8))
            lines[i] = ",".join(cells)
        elif kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(draw(st.integers(1, len(lines))), lines[i])
        elif kind == "swap":
            k = draw(st.integers(1, len(lines) - 1))
            lines[i], lines[k] = lines[k], lines[i]
        elif kind == "header":
            cells = lines[0].split(",")
            j = draw(st.integers(0, len(cells) - 1))
            cells[j] = draw(st.sampled_from(NASTY_NAMES) | st.text(max_size=6))
            lines[0] = ",".join(cells)
        elif kind == "delimiter":
            lines[i] = lines[i].replace(",", draw(st.sampled_from([";", "\t", " ", ",,"])))
        elif kind == "blank":
            lines.insert(i, draw(st.sampled_from(["", " ", ",,,,"])))
        elif kind == "extra":
            lines[i] += "," + draw(st.sampled_from(NASTY_CELLS))
        else:
            data = "\n".join(lines).encode()
            k = draw(st.integers(0, len(data)))
            if kind == "cut":
                return data[:k]
            return data[:k] + draw(st.binary(min_size=1, max_size=16)) + data[k:]
    return ("\n".join(lines) + "\n").encode()


@pytest.mark.slow
@FUZZ
@given(data=st.data())
def test_fuzz_telemetry_csv(tmp_path, base_csv, data):
    raw = data.draw(mutated(base_csv))
    path = tmp_path / "fuzz.csv"
    path.write_bytes(raw)
    sort, split = data.draw(st.booleans()), data.draw(st.booleans())
    tel = expect_clear(read_telemetry, path, None, sort=sort, split=split)
    if tel is not None:
        assert isinstance(tel, Telemetry) and np.all(np.diff(tel.t) > 0)
        assert np.all(np.isfinite(tel.lat)) and np.all(np.abs(tel.lon) <= math.pi)
        segments = expect_clear(split_segments, tel)
        if segments:
            assert sum(len(s) for s in segments) <= len(tel)


# ---------------------------------------------------------------------------------------------
# column maps and profiles (TOML)

MAP_KEYS = ["description", "time_unit", "columns", "units", "scale", "frame", "colums", "x"]
NAMES = [*CANONICAL, "latt_deg", "time", "", "x y", "vd_mps"]
VALUES = st.one_of(
    st.sampled_from(
        ['"s"', '"ms"', '"ft"', '"kt"', '"deg/h"', '"rad"', '"g"', '"m/s^2"', '"frd"', '"ned"',
         '"xyz"', "-1.0", "0", "1e400", "nan", "true", '["a", "b"]', "[]", "[1, 2]", '""',
         '"time_s"', '"lat"', "{a = 1}"]
    ),
    st.text(max_size=10).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
)  # fmt: skip


@st.composite
def toml_maps(draw) -> str:
    out = []
    for _ in range(draw(st.integers(0, 3))):
        out.append(f"{draw(st.sampled_from(MAP_KEYS[:2] + ['x']))} = {draw(VALUES)}")
    for _ in range(draw(st.integers(0, 4))):
        out.append(f"[{draw(st.sampled_from(MAP_KEYS[2:]))}]")
        for _ in range(draw(st.integers(0, 4))):
            key = draw(st.sampled_from(NAMES + ["body", "velocity", "speed"]))
            out.append(f'"{key}" = {draw(VALUES)}')
    if draw(st.booleans()):  # a line of plain garbage: a syntax error somewhere
        out.insert(draw(st.integers(0, len(out))), draw(st.text(max_size=12)))
    return "\n".join(out) + "\n"


@FUZZ
@given(doc=toml_maps())
def test_fuzz_column_map_toml(tmp_path, base_csv, doc):
    path = tmp_path / "map.toml"
    path.write_text(doc, encoding="utf-8", errors="replace")
    cmap = expect_clear(load_column_map, path)
    if cmap is not None:
        csv = tmp_path / "flight.csv"
        csv.write_text(base_csv)
        expect_clear(read_telemetry, csv, path, sort=True, split=True)


@FUZZ
@given(data=st.data())
def test_fuzz_profile_toml(tmp_path, data):
    text = (ROOT / "fusion/profiles/navigation.toml").read_text().splitlines()
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text) - 1))
        line = text[i]
        if "=" in line and data.draw(st.booleans()):
            key = line.split("=", 1)[0]
            text[i] = f"{key}= {data.draw(VALUES)}"
        elif data.draw(st.booleans()):
            text[i] = data.draw(st.text(max_size=20))
        else:
            del text[i]
    path = tmp_path / "profile.toml"
    path.write_text("\n".join(text) + "\n", encoding="utf-8", errors="replace")
    expect_clear(load_profile, path)


# ---------------------------------------------------------------------------------------------
# IMU + GNSS logs


@pytest.fixture(scope="module")
def small_logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzzlogs")
    log = synthetic_log(folder / "small.ulg", window=(400.0, 412.0), imu_hz=100, ref_hz=10)
    csv = imu_csv_from_log(log, folder / "small.csv")
    return (folder / "small.ulg").read_bytes(), csv.read_text()


@pytest.mark.slow
@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_fuzz_ulog_bytes(tmp_path, small_logs, data):
    raw = bytearray(small_logs[0])
    kind = data.draw(st.sampled_from(["flip", "cut", "insert", "zero"]))
    k = data.draw(st.integers(0, len(raw) - 1))
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 20))):
            j = data.draw(st.integers(0, len(raw) - 1))
            raw[j] ^= data.draw(st.integers(1, 255))
    elif kind == "cut":
        raw = raw[:k]
    elif kind == "insert":
        raw[k:k] = data.draw(st.binary(min_size=1, max_size=64))
    else:
        raw[k : k + 64] = bytes(min(64, len(raw) - k))
    path = tmp_path / "fuzz.ulg"
    path.write_bytes(bytes(raw))
    log = expect_clear(read_ulog, path)
    if log is not None:
        expect_clear(log_to_streams, log)


@pytest.mark.slow
@FUZZ
@given(data=st.data())
def test_fuzz_imu_csv(tmp_path, small_logs, data):
    raw = data.draw(mutated(small_logs[1]))
    path = tmp_path / "fuzz_imu.csv"
    path.write_bytes(raw)
    log = expect_clear(read_imu_csv, path)
    if log is not None:
        expect_clear(log_to_streams, log)


# ---------------------------------------------------------------------------------------------
# properties the fuzzing does not check


@st.composite
def tracks(draw):
    """A track through any latitude (poles included) and longitude (crossing +-180 or not)."""
    n = draw(st.integers(3, 25))
    lat0 = draw(st.sampled_from([-90.0, 90.0, -89.99, 89.99]) | st.floats(-90.0, 90.0))
    lon0 = draw(st.sampled_from([-180.0, 180.0, 179.999, -179.999]) | st.floats(-180.0, 180.0))
    d_lon = draw(st.floats(-0.01, 0.01))
    lat = np.clip(lat0 + draw(st.floats(-0.001, 0.001)) * np.arange(n), -90.0, 90.0)
    lon = lon0 + d_lon * np.arange(n)
    lon = (lon + 180.0) % 360.0 - 180.0  # as exports write it: within +-180
    return pd.DataFrame({"time_s": np.arange(n, dtype=float), "lat_deg": lat, "lon_deg": lon,
                         "alt_m": np.full(n, 1000.0)})  # fmt: skip


DEGREES_MAP = '[units]\nlat_deg = "deg"\nlon_deg = "deg"\n'  # confirms degrees near 0 N 0 E


@PROPERTY
@given(df=tracks())
def test_property_poles_and_antimeridian_round_trip(tmp_path, df):
    path = tmp_path / "track.csv"
    df.to_csv(path, index=False, float_format="%.12f")
    cmap = tmp_path / "deg.toml"
    cmap.write_text(DEGREES_MAP)
    tel = read_telemetry(path, cmap, sort=True, split=True)
    assert np.all(np.abs(tel.lat) <= math.pi / 2) and np.all(np.abs(tel.lon) <= math.pi)
    np.testing.assert_allclose(tel.lat, np.radians(df.lat_deg), atol=1e-12)
    d = np.angle(np.exp(1j * (tel.lon - np.radians(df.lon_deg))))
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    # across the antimeridian the unwrapped track is continuous: no 360 deg step
    assert np.all(np.abs(np.diff(np.unwrap(tel.lon))) < math.radians(1.0))


@pytest.mark.slow
@PROPERTY
@given(data=st.data())
def test_property_late_rows_are_sorted_into_place(tmp_path, data):
    n = data.draw(st.integers(10, 60))
    df = synthetic_flight(duration=float(n - 1), stationary=1e6)
    order = list(range(n))
    late: set[int] = set()
    for _ in range(data.draw(st.integers(1, 5))):
        i = data.draw(st.integers(0, n - 2))
        # move row i later by at most LATE_MAX_S rows (1 s each)
        k = data.draw(st.integers(i + 1, min(n - 1, i + int(LATE_MAX_S))))
        pos = order.index(i)
        order.insert(order.index(k) + 1, order.pop(pos))
        late.add(i)
    path = tmp_path / "late.csv"
    df.iloc[order].to_csv(path, index=False)
    t = df.time_s.to_numpy()[order]
    lateness = float(np.max(np.maximum.accumulate(t) - t))
    if lateness > LATE_MAX_S:  # moves on top of moves: a real step back, refused
        with pytest.raises(InputError, match="goes back by"):
            read_telemetry(path, sort=True)
        return
    tel = read_telemetry(path, sort=True)
    sorted_path = tmp_path / "sorted.csv"
    df.to_csv(sorted_path, index=False)
    ref = read_telemetry(sorted_path)
    np.testing.assert_array_equal(tel.t, ref.t)
    np.testing.assert_array_equal(tel.lat, ref.lat)
    # each sample keeps the line it came from, and the warning names the late ones
    np.testing.assert_array_equal(tel.line, np.argsort(order) + 2)
    assert (lateness > 0) == any("sorted" in w for w in tel.warnings)


@pytest.mark.slow
@PROPERTY
@given(gaps=st.lists(st.tuples(st.integers(5, 90), st.floats(0.5, 120.0)), min_size=1, max_size=4))
def test_property_breaks_are_exactly_the_long_gaps(tmp_path, gaps):
    t = np.arange(0.0, 100.0)
    for at, length in gaps:
        t = np.where(t > at, t + length, t)
    df = synthetic_flight(duration=99.0, stationary=1e6).assign(time_s=t)
    path = tmp_path / "gappy.csv"
    df.to_csv(path, index=False, float_format="%.6f")
    tel = read_telemetry(path, split=True)
    dt = np.diff(tel.t)
    expected = np.flatnonzero((dt > 10.0 * np.median(dt)) & (dt > GAP_MAX_S)) + 1
    np.testing.assert_array_equal(tel.breaks, expected)
    with pytest.raises(InputError) if expected.size else contextlib.nullcontext():
        read_telemetry(path)  # without split a long gap stays an error


# ---------------------------------------------------------------------------------------------
# the commands, end to end (slow): 500 seeded cases of tests/fuzz_inputs.py

#: cases that fail for a known bug in a file this suite's owner may not change: id -> reason
KNOWN: dict[str, str] = {}


def invoke(argv: list[str], capsys) -> tuple[int | None, str, str]:
    """``replay.cli.main(argv)`` in this process: (exit status or None for an escaped
    exception, stdout, stderr with the traceback of an escaped exception appended)."""
    escaped = ""
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    except Exception:
        rc, escaped = None, traceback.format_exc()
    out, err = capsys.readouterr()
    return rc, out, err + escaped


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        p.relative_to(folder).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
        if p.is_file()
    }


def _matches(name: str, patterns: list[str]) -> bool:
    return any(Path(name).match(p) and name.count("/") == p.count("/") for p in patterns)


def problems_of(built: fuzz_inputs.Built, folder: Path, capsys) -> list[str]:
    """Run one built case in ``folder`` (the working directory) and say what went wrong."""
    before = _files(folder)
    dirs_before = {p for p in folder.rglob("*") if p.is_dir()}
    rc, out, err = invoke(built.argv, capsys)
    text = out + err
    after = _files(folder)
    found = []
    if rc is None or "Traceback" in text:
        last = [ln for ln in text.strip().splitlines() if ln.strip()][-1:]
        found.append(f"traceback: {last[0] if last else '?'}")
    elif rc not in built.allowed:
        found.append(f"exit status {rc}")
    if rc == 0 and built.refuse:
        found.append("exit 0 although the case holds a value that must be refused")
    if rc == 2 and "replay: " not in err and "error:" not in err:
        found.append("exit 2 without a message")
    new = sorted(set(after) - set(before))
    hidden = [n for n in new if Path(n).name.startswith(".") or n.endswith(".tmp")]
    if hidden:
        found.append(f"temporary files left: {hidden}")
    stray = [n for n in new if not _matches(n, built.outputs + built.byproducts)]
    if stray and not hidden:
        found.append(f"undeclared files written: {stray}")
    if rc == 2 and any(_matches(n, built.outputs) for n in new):
        found.append(f"output left on failure: {[n for n in new if _matches(n, built.outputs)]}")
    if rc == 0 and built.argv[:1] in (["ingest"], ["run"]) and not new:
        found.append("exit 0 without an output")
    changed = [n for n, stamp in before.items() if after.get(n) != stamp]
    if changed:
        found.append(f"inputs modified or removed: {changed}")
    new_dirs = {p for p in folder.rglob("*") if p.is_dir()} - dirs_before
    if new_dirs and rc != 0:
        found.append(f"folders created on failure: {sorted(map(str, new_dirs))}")
    if rc == 0 and built.argv[:1] == ["run"]:
        found += _outage_problems(built.argv, text)
    bad = fuzz_inputs.non_finite(text) if rc == 0 else []
    if bad:
        found.append(f"exit 0 with a non-finite figure: {bad[0][:160]}")
    return found


def _outage_problems(argv: list[str], text: str) -> list[str]:
    """A run's summary describes the experiment asked: one row per --outage, of its length,
    at its --outage-start when one was given (else anywhere: centred by the tool)."""
    given = list(zip(argv, argv[1:], strict=False))
    lengths = [fuzz_inputs.SECONDS[v] for f, v in given if f == "--outage"]
    starts = [float(v) for f, v in given if f == "--outage-start"]
    found_rows = re.findall(r"outage (\S+)-(\S+) s: radial error", text)
    # distinct windows: the smoother's and the variants' tables repeat the run's rows
    rows = list(dict.fromkeys((float(a), float(b)) for a, b in found_rows))
    if len(rows) != len(lengths):
        return [f"{len(lengths)} outage(s) asked, {len(rows)} in the summary"]
    found = []
    for k, ((a, b), length) in enumerate(zip(rows, lengths, strict=True)):
        if abs(b - a - length) > 1.0 or (k < len(starts) and abs(a - starts[k]) > 0.5):
            start = starts[k] if k < len(starts) else "default"
            found.append(f"outage {length:g} s at {start} asked, {a:g}-{b:g} s in the summary")
    return found


@pytest.fixture(scope="session")
def fuzz_bases(tmp_path_factory) -> fuzz_inputs.Bases:
    if not BUNDLED.exists():
        pytest.skip("il96.csv is not generated yet")
    return fuzz_inputs.make_bases(tmp_path_factory.mktemp("fuzzbase"), BUNDLED, main)


@pytest.fixture
def in_folder(tmp_path, monkeypatch) -> Path:
    """A case's own folder as the working directory (relative default outputs land in it)."""
    folder = tmp_path / "case"
    folder.mkdir()
    monkeypatch.chdir(folder)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("name", fuzz_inputs.CONTROLS)
def test_fuzz_controls_succeed(name, fuzz_bases, in_folder, capsys):
    """The unmutated base of each kind exits 0 with its output: the mutants' failures are
    theirs, not a broken base's."""
    built = fuzz_inputs.build_control(name, fuzz_bases, in_folder)
    rc, out, err = invoke(built.argv, capsys)
    assert rc == 0, err[-2000:]
    assert all(any(in_folder.glob(p)) for p in built.outputs)


@pytest.mark.slow
def test_fuzz_cases_are_reproducible(fuzz_bases, tmp_path):
    """The same case writes the same bytes and command line (fixed seeds everywhere)."""
    for case in fuzz_inputs.all_cases()[::25]:
        folders = [tmp_path / f"{case.id}-{k}" for k in range(2)]
        built = []
        for f in folders:
            f.mkdir()
            built.append(fuzz_inputs.build(case, fuzz_bases, f))
        assert built[0].argv == built[1].argv, case.id
        assert _files_bytes(folders[0]) == _files_bytes(folders[1]), case.id


def _files_bytes(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def _case_param(case: fuzz_inputs.Case):
    marks = ()
    if case.id in KNOWN:
        marks = (pytest.mark.xfail(strict=True, reason=KNOWN[case.id]),)
    return pytest.param(case, id=case.id, marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("case", [_case_param(c) for c in fuzz_inputs.all_cases()])
def test_fuzz_command(case, fuzz_bases, in_folder, capsys):
    built = fuzz_inputs.build(case, fuzz_bases, in_folder)
    found = problems_of(built, in_folder, capsys)
    assert not found, f"{case.id}: replay {' '.join(built.argv)} ({', '.join(built.note)}): " + (
        "; ".join(found)
    )


@pytest.mark.parametrize(
    ("behaviour", "fragment"),
    [
        ("raise", "traceback: ZeroDivisionError"),
        ("tmp", "temporary files left"),
        ("stray", "undeclared files written"),
        ("partial", "output left on failure"),
        ("nan", "non-finite figure"),
        ("accept", "must be refused"),
        ("touch", "inputs modified"),
        ("status", "exit status 3"),
        ("outage", "outage 30 s at 100.0 asked, 90-120 s"),
    ],
)
def test_fuzz_checks_can_fail(behaviour, fragment, in_folder, capsys, monkeypatch):
    """The checks of :func:`problems_of` against a stand-in command that misbehaves once each
    way: a check that cannot fail would pass every case."""

    def command(argv: list[str]) -> int:
        if behaviour == "raise":
            return 1 // 0
        if behaviour == "tmp":
            Path(".out.rrd.123.tmp").write_bytes(b"partial")
        if behaviour == "stray":
            Path("elsewhere.mcap").write_bytes(b"x")
        if behaviour == "partial":
            Path("out.rrd").write_bytes(b"half")
            print("replay: bad input.", file=sys.stderr)
            return 2
        if behaviour == "nan":
            print("│ radial error │ nan m │", file=sys.stderr)
        if behaviour == "touch":
            Path("in.csv").write_text("changed")
        if behaviour == "outage":
            print("│ outage 90-120 s: radial error at end │ 1.0 m │", file=sys.stderr)
        Path("out.rrd").write_bytes(b"whole")
        return 3 if behaviour == "status" else 0

    monkeypatch.setattr(sys.modules[__name__], "main", command)
    (in_folder / "in.csv").write_text("time_s\n")
    argv = ["run", "in.csv", "--outage", "30s", "--outage-start", "100", "-o", "out.rrd"]
    built = fuzz_inputs.Built(argv, ["out.rrd"], refuse=behaviour == "accept")
    found = problems_of(built, in_folder, capsys)
    assert any(fragment in f for f in found), found
