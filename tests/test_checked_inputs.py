"""Options, quantities, outage windows, the MCAP cache and outputs: checked before the work.

Each test is one of the probes that once gave a plausible but wrong answer with exit status 0,
a traceback, or a stale result.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from foundation.errors import InputError
from foundation.units import FACTORS, QuantityError, parse_quantity, unit_factor
from fusion.profile import load_profile
from ingest import cache
from ingest.mcap_read import read_mcap
from replay import options
from replay.cli import main
from replay.experiments import parse_config, read_spec
from tests.conftest import synthetic_flight

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------
# the quantity parser against published definitions


def test_units_are_the_published_definitions() -> None:
    assert FACTORS["ft"] == 0.3048  # international foot, 1959
    assert FACTORS["kt"] == 1852.0 / 3600.0  # international nautical mile per hour
    assert FACTORS["g"] == 9.80665  # standard gravity, CGPM 1901
    assert parse_quantity("50 ug", "acceleration") == pytest.approx(50e-6 * 9.80665, rel=1e-15)
    assert parse_quantity("1 deg/h", "angular rate") == pytest.approx(math.pi / 180 / 3600)
    # 1 deg/sqrt(h) = (pi/180) / 60 rad/sqrt(s)
    assert parse_quantity("1 deg/sqrt(h)", "angle random walk") == pytest.approx(math.pi / 10800)
    assert unit_factor("deg/h^0.5", "angle random walk") == unit_factor("deg/sqrt(h)")
    # 1 ug/sqrt(Hz) is 1 ug * sqrt(s): a velocity random walk in m/s/sqrt(s)
    assert unit_factor("ug/sqrt(Hz)", "velocity random walk") == pytest.approx(9.80665e-6)
    assert parse_quantity("100 ft/min", "speed") == pytest.approx(0.508)
    assert parse_quantity("2000s", "time") == 2000.0
    assert parse_quantity("33min", "time") == 1980.0


@pytest.mark.parametrize(
    ("text", "dimension", "fragment"),
    [
        ("50 ug", "angular rate", "'ug' measures acceleration, not angular rate"),
        ("2000m", "time", "'m' measures length, not time"),  # m is metres, minutes are min
        ("2000", "time", "has no unit"),
        ("3 furlong", "length", "not a unit this tool knows"),
        ("1 M", "length", "did you mean 'm'"),
        ("1 m/", "speed", "ends too early"),
        ("1 sqrt(h", "time", "not closed"),
        ("fast", "time", "does not start with a number"),
        ("1 m^x", "length", "not a power"),
    ],
)
def test_quantities_of_the_wrong_kind_are_refused(text, dimension, fragment) -> None:
    with pytest.raises(QuantityError) as info:
        parse_quantity(text, dimension)
    assert fragment in str(info.value)


# ---------------------------------------------------------------------------------------------
# options: one declaration, strict types, ranges


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--seed", "-1"], "option --seed"),
        (["--seed", "1.5"], "not a whole number"),
        (["--r-scale", "0"], "option --r-scale"),
        (["--p0-scale", "nan"], "option --p0-scale"),
        (["--q-scale", "-1"], "option --q-scale"),
        (["--q-scale", "inf"], "option --q-scale"),
        (["--outage", "0s"], "option --outage"),
        (["--outage", "nans"], "option --outage"),
        (["--outage", "inf"], "option --outage"),
        (["--outage", "2000m"], "'m' measures length, not time"),
        (["--states", "16"], "option --states"),
        (["--tuning", "best"], "option --tuning"),
    ],
)
def test_bad_options_are_refused_before_any_work(tmp_path, capsys, argv, fragment) -> None:
    missing = tmp_path / "never-read.csv"  # nothing is read: the options fail first
    code = main(["run", str(missing), "--quiet", *argv])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err


def test_options_declared_once_feed_every_command() -> None:
    from dataclasses import fields

    from fusion.filter import OPTION_FIELDS, FilterConfig

    for name in options.FILTER_OPTIONS:
        assert name in options.OPTIONS
    # the filter's option fields are those options (smooth sets keep_transition), same defaults;
    # the filter cannot import the command line's declarations, so this test holds them together
    assert options.FILTER_OPTIONS == (*OPTION_FIELDS, "smooth")
    defaults = {f.name: f.default for f in fields(FilterConfig)}
    for name in OPTION_FIELDS:
        assert defaults[name] == options.OPTIONS[name].default, name
    assert options.parse("q_scale", 0.5, "key 'q_scale'") == 0.5
    assert options.parse("outage", "30min", "key 'outage'") == 1800.0


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        ({"baro": "false"}, "not a boolean"),  # once read as true
        ({"open_loop": 1}, "not a boolean"),
        ({"states": "33"}, None),  # text of a valid choice is the choice
        ({"q_scale": "x"}, "not a number"),
        ({"q_scale": 0}, "outside the valid range"),
        ({"outage": "2000 m"}, "measures length"),
        ({"label": ""}, "non-empty"),
    ],
)
def test_sweep_configuration_keys_are_strict(doc, fragment) -> None:
    if fragment is None:
        assert parse_config(doc).states == 33
        return
    with pytest.raises(InputError) as info:
        parse_config(doc, where="[grid]")
    assert fragment in str(info.value) and "[grid]" in str(info.value)


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("input = 5\n", "key 'input'"),
        ('input = "f.csv"\n[grid]\n', "[grid] is empty"),
        ('input = "f.csv"\nseeds = -3\n', "key 'seeds'"),
        ('input = "f.csv"\nseeds = []\n', "key 'seeds'"),
        ('input = "f.csv"\nseeds = true\n', "key 'seeds'"),
    ],
)
def test_sweep_spec_checked(tmp_path, spec, fragment) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(spec)
    with pytest.raises(InputError) as info:
        read_spec(path)
    assert fragment in str(info.value) and "spec.toml" in str(info.value)


# ---------------------------------------------------------------------------------------------
# outage windows: one rule, against the record


@pytest.fixture(scope="module")
def short_flight(tmp_path_factory) -> Path:
    """15 min: 5 min at rest (alignment), take-off run, climb, two turns."""
    path = tmp_path_factory.mktemp("short") / "short.csv"
    synthetic_flight(duration=900.0, stationary=300.0).to_csv(path, index=False)
    return path


@pytest.mark.slow
@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--outage", "200s", "--outage-start", "5000"], "not wholly inside"),  # after the end
        (["--outage", "200s", "--outage-start", "100"], "not wholly inside"),  # in the alignment
        (["--outage", "1e9s"], "longer than"),
        (["--outage-start", "700"], "--outage-start but 0 --outage"),
        (["--outage", "100s", "--outage", "100s"], "overlap"),
    ],
)
def test_outage_windows_outside_the_flight_are_refused(short_flight, capsys, argv, fragment):
    out = short_flight.with_name("never.rrd")
    code = main(["run", str(short_flight), "-o", str(out), "--quiet", *argv])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err, err
    assert "airborne part" in err or "outage length" in err or "overlap" in err
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# the cache: keyed by contents, verified on read


@pytest.fixture
def own_flight(short_flight, tmp_path) -> Path:
    """The short flight in a folder of the test's own (a cache of its own)."""
    path = tmp_path / "short.csv"
    path.write_bytes(short_flight.read_bytes())
    return path


def _run_ingest(source: Path, imu: str = "navigation", rebuild: bool = False):
    from foundation.progress import Stages
    from replay.commands import load_segments

    with Stages(quiet=True) as stages:
        return load_segments(source, imu, 0, None, stages, rebuild=rebuild)


@pytest.mark.slow
def test_cache_reuses_only_unchanged_data(own_flight, tmp_path) -> None:
    parts, line = _run_ingest(own_flight)
    assert line.endswith("written")
    mcap = own_flight.with_name("short-navigation-seed0.mcap")
    stamp = mcap.stat().st_mtime_ns
    again, line = _run_ingest(own_flight)
    assert line.endswith("reused") and mcap.stat().st_mtime_ns == stamp
    assert (again[0][0].imu.dvel == parts[0][0].imu.dvel).all()
    _, line = _run_ingest(own_flight, rebuild=True)
    assert line.endswith("written") and mcap.stat().st_mtime_ns != stamp


@pytest.mark.slow
def test_a_stale_entry_is_told_from_its_metadata(own_flight, monkeypatch) -> None:
    """An entry of another key is refused without reading its messages (0.4 s for il96);
    the entry of this key still reads whole and checked."""
    parts, _ = _run_ingest(own_flight)
    mcap = own_flight.with_name("short-navigation-seed0.mcap")
    key = parts[0][0].metadata["run"]["cache_key"]
    import ingest.mcap_read

    read_whole = ingest.mcap_read.read_mcap
    calls = []
    monkeypatch.setattr(
        ingest.mcap_read, "read_mcap", lambda p, *hold: calls.append(p) or read_whole(p, *hold)
    )
    assert cache.lookup(mcap, "0" * 64) is None and calls == []
    found = cache.lookup(mcap, key)
    assert calls == [mcap] and (found[0].imu.dvel == parts[0][0].imu.dvel).all()
    assert read_mcap(mcap).metadata == ingest.mcap_read.read_metadata(mcap)


@pytest.mark.slow
def test_an_edited_profile_never_reuses_old_data(own_flight, tmp_path) -> None:
    """Once keyed by the profile's name: an edit was served the data of the old profile."""
    text = Path(load_profile("navigation").source).read_text()
    own = own_flight.with_name("own.toml")
    own.write_text(text)
    first, _ = _run_ingest(own_flight, str(own))
    own.write_text(text.replace('bias = "0.01 deg/h"', 'bias = "1 deg/h"', 1))
    second, line = _run_ingest(own_flight, str(own))
    assert line.endswith("written")
    drawn = [p[0][0].metadata["errors"]["gyro_bias/x"] for p in (first, second)]
    assert drawn[1] == pytest.approx(100 * drawn[0])  # the same seed, a 100x larger sigma


def test_profile_given_as_a_path_with_folders(own_flight) -> None:
    """``--imu prof/my.toml`` once made an invalid cache name (a slash inside it)."""
    folder = own_flight.parent / "prof"
    folder.mkdir(exist_ok=True)
    (folder / "my.toml").write_text(Path(load_profile("tactical").source).read_text())
    _, line = _run_ingest(own_flight, str(folder / "my.toml"))
    assert "short-my-seed0.mcap" in line


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncate", "foreign"])
def test_a_damaged_or_foreign_cache_is_rebuilt(own_flight, damage) -> None:
    _run_ingest(own_flight)
    mcap = own_flight.with_name("short-navigation-seed0.mcap")
    if damage == "truncate":
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
    else:
        mcap.write_bytes(b"\x89MCAP0\r\n not ours")
    parts, line = _run_ingest(own_flight)
    assert line.endswith("written")
    assert read_mcap(mcap).metadata["run"]["cache_key"] == parts[0][0].metadata["run"]["cache_key"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_read_only_input_folder_uses_the_user_cache(short_flight, tmp_path, monkeypatch) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    src = ro / "flight.csv"
    src.write_bytes(short_flight.read_bytes())
    ro.chmod(0o555)
    monkeypatch.setenv("REPLAY_CACHE_DIR", str(tmp_path / "cache"))
    try:
        _, line = _run_ingest(src)
    finally:
        ro.chmod(0o755)
    assert str(tmp_path / "cache") in line and not list(ro.glob("*.mcap"))


def test_cache_location_falls_back_when_the_folder_is_not_writable(tmp_path, monkeypatch):
    """The same decision as above, through the permission test the code makes (root-proof)."""
    monkeypatch.setenv("REPLAY_CACHE_DIR", str(tmp_path / "cache"))
    src = tmp_path / "flight.csv"
    monkeypatch.setattr(cache.os, "access", lambda path, mode: False)
    assert cache.cache_path(src, "navigation", 3, "ab" * 32).parent == tmp_path / "cache"
    monkeypatch.undo()
    assert cache.cache_path(src, "navigation", 3, "ab" * 32) == tmp_path / (
        "flight-navigation-seed3.mcap"
    )


def test_user_cache_is_capped_and_cleared(tmp_path, monkeypatch, capsys) -> None:
    folder = tmp_path / "cache"
    folder.mkdir()
    monkeypatch.setenv("REPLAY_CACHE_DIR", str(folder))
    for i in range(4):
        p = folder / f"f{i}.mcap"
        p.write_bytes(b"x" * 1000)
        os.utime(p, (1000 + i, 1000 + i))
    removed = cache.prune(cap=2500)
    assert [p.name for p in removed] == ["f0.mcap", "f1.mcap"]  # the oldest go first
    assert main(["cache", "--clear"]) == 0
    assert not list(folder.glob("*.mcap")) and "removed 2 files" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "ingest"])
def test_a_folder_given_as_the_telemetry_is_one_paragraph(tmp_path, capsys, command) -> None:
    """``replay run FOLDER`` once ended in IsADirectoryError: the cache key read the input's
    bytes before any reader looked at it."""
    folder = tmp_path / "flight"
    folder.mkdir()
    code = main([command, str(folder), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "is a folder" in err and "Traceback" not in err


# ---------------------------------------------------------------------------------------------
# outputs: checked first, never left half-written


@pytest.mark.parametrize("where", ["missing", "directory"])
def test_output_path_checked_before_the_work(short_flight, tmp_path, capsys, where) -> None:
    out = tmp_path / "no" / "such" / "x.rrd" if where == "missing" else tmp_path
    t0 = time.perf_counter()
    code = main(["run", str(short_flight), "--outage", "100s", "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert ("does not exist" in err) if where == "missing" else ("is a folder" in err)
    assert time.perf_counter() - t0 < 5.0  # refused at once, not after the filter


def test_sigterm_removes_the_temporary_output(tmp_path) -> None:
    target = tmp_path / "out.rrd"
    code = (
        "import sys, time\n"
        "from foundation.atomic import atomic_output, terminate_as_interrupt\n"
        "terminate_as_interrupt()\n"
        "with atomic_output(sys.argv[1]) as tmp:\n"
        "    tmp.write_bytes(b'partial')\n"
        "    print('ready', flush=True)\n"
        "    time.sleep(60)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(target)], stdout=subprocess.PIPE, cwd=ROOT
    )
    assert proc.stdout.readline().strip() == b"ready"
    assert list(tmp_path.glob(".out.rrd.*.tmp"))
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=20)
    assert not target.exists() and not list(tmp_path.glob(".*.tmp"))


def test_stale_temporary_files_of_a_killed_run_are_removed(tmp_path) -> None:
    from foundation.atomic import atomic_output

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".out.rrd.{dead.pid}.tmp"
    stale.write_bytes(b"66 MB once")
    with atomic_output(tmp_path / "out.rrd") as tmp:
        tmp.write_bytes(b"whole")
    assert not stale.exists() and (tmp_path / "out.rrd").read_bytes() == b"whole"


def test_a_file_of_several_aircraft_through_the_command_line(tmp_path, capsys) -> None:
    """Refused with the list; ``--aircraft`` picks one, and the cache is keyed by it."""
    import pandas as pd

    track = pd.read_csv(ROOT / "tests/data/belevingsvlucht.csv").iloc[:400]
    other = track.assign(icao24="3c6444", callsign="DLH4AB", lat=track.lat + 0.5)
    path = tmp_path / "two.csv"
    pd.concat([track, other]).to_csv(path, index=False)
    out = tmp_path / "one.mcap"
    assert main(["ingest", str(path), "--columns", "adsb", "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "2 aircraft" in err and "3c6444" in err and not out.exists()
    argv = ["ingest", str(path), "--columns", "adsb", "-o", str(out), "--quiet"]
    assert main([*argv, "--aircraft", "3c6444"]) == 0, capsys.readouterr().err
    assert read_mcap(out).metadata["run"]["input_name"] == "two.csv"
    keys = {cache.cache_key(path, "adsb", "navigation", 0, 100.0, a) for a in ("484506", None)}
    assert len(keys) == 2
