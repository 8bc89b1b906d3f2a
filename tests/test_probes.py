"""The probe kinds of issue 13 that ``tests/test_checked_inputs.py`` and the reader tests do not
already cover, each through the command line as a user meets it.

Each test names the probe it repeats: what was once silently wrong, unchecked, checked only
after the work, or a traceback. Inputs are short pieces of the bundled flight.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from replay import backends, experiments
from replay.cli import main
from tests import fuzz_inputs
from tests.conftest import ROOT


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


def one_paragraph(err: str) -> str:
    """The message of an exit 2: exactly one line starting with ``replay:``."""
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("replay: ")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture(scope="module")
def flight(bundled_segment) -> Path:
    """30 min of the bundled flight: 6 min at rest (alignment), taxi, take-off, climb (airborne
    from about 860 s after its first sample)."""
    return bundled_segment(600.0, 2400.0)


@pytest.fixture
def own(flight, tmp_path) -> Path:
    """The flight in a folder of the test's own."""
    path = tmp_path / "flight.csv"
    path.write_bytes(flight.read_bytes())
    return path


def _no_work(monkeypatch, *targets: tuple[object, str]) -> None:
    """Make each ``(module, name)`` fail if called: the refusal must come before the work."""

    def refuse(*args, **kwargs):
        raise AssertionError("the work started before the arguments were checked")

    for module, name in targets:
        monkeypatch.setattr(module, name, refuse)


# ---------------------------------------------------------------------------------------------
# silently wrong outages: one rule for run, compare and sweep


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--outage", "200s", "--outage-start", "5000"], "not wholly inside"),  # after the end
        (["--outage", "200s", "--outage-start", "60"], "not wholly inside"),  # in the alignment
        (["--outage", "1e9s"], "longer than"),
    ],
)
def test_compare_refuses_outages_outside_the_flight(own, tmp_path, capsys, monkeypatch, extra,
                                                    fragment):  # fmt: skip
    """``replay compare`` once clipped or dropped such windows and compared 80 runs anyway."""
    _no_work(monkeypatch, (experiments, "run_compare"))
    out = tmp_path / "cmp.csv"
    argv = ["compare", own, "--runs", "1", "--jobs", "1", "-o", out, "--quiet", *extra]
    code, err = run_cli(argv, capsys)
    assert code == 2 and fragment in one_paragraph(err), err
    assert "s since the first sample" in err  # the valid range is given
    assert not out.exists() and not out.with_suffix(".rrd").exists()


@pytest.mark.parametrize(
    ("defaults", "fragment"),
    [
        ('outage = "200s"\noutage_start = "5000s"\n', "not wholly inside"),
        ('outage = "200s"\noutage_start = "60s"\n', "not wholly inside"),
        ('outage = "1e9s"\n', "longer than"),  # a default start: centred, still too long
    ],
)
def test_sweep_refuses_outages_outside_the_flight_before_any_run(
    own, tmp_path, capsys, monkeypatch, defaults, fragment
):
    _no_work(monkeypatch, (backends, "execute"))
    spec = tmp_path / "spec.toml"
    spec.write_text(f'input = "{own.name}"\nseeds = 1\n[defaults]\n{defaults}')
    results = tmp_path / "res.jsonl"
    code, err = run_cli(["sweep", spec, "-o", results, "--jobs", "1", "--quiet"], capsys)
    assert code == 2 and fragment in one_paragraph(err), err
    assert not results.exists() and not results.with_suffix(".csv").exists()


def test_an_outage_that_leaves_no_fix_out_is_refused(tmp_path, capsys):
    """A short log with a fix a second: an outage between two fixes once ran with exit 0 and
    no outage in the summary (the window held no filter step, and the summary skips those)."""
    from tests.fixtures_ulog import synthetic_log

    log = tmp_path / "few.ulg"
    synthetic_log(log, window=(400.0, 405.0), imu_hz=100, ref_hz=10, gnss_hz=1)
    out = tmp_path / "few.rrd"
    argv = ["run", log, "--imu", "mems", "-o", out, "--quiet"]
    code, err = run_cli([*argv, "--outage", "0.5s", "--outage-start", "1.2"], capsys)
    assert code == 2 and "holds no GNSS fix" in one_paragraph(err), err
    assert not out.exists()
    code, err = run_cli([*argv, "--outage", "2s", "--outage-start", "1"], capsys)
    assert code == 0, err
    assert "outage 1-3 s: radial error" in err  # the window asked, in the summary


@pytest.mark.parametrize(
    ("line", "fragment"),
    [
        ("config = 5", "key 'config'"),  # once TypeError: 'int' object is not iterable
        ("config = [5]", "key 'config'"),
        ("defaults = []", "key 'defaults'"),  # once AttributeError: 'list' ... 'items'
        ("grid = 5", "key 'grid'"),  # once "the [grid] is empty"
    ],
)
def test_sweep_spec_tables_of_the_wrong_type(tmp_path, capsys, line, fragment):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'input = "flight.csv"\n{line}\n')
    code, err = run_cli(["sweep", spec, "--quiet"], capsys)
    assert code == 2 and fragment in one_paragraph(err) and "not a" in err, err
    assert not list(tmp_path.glob("spec.*[!l]"))  # no results, no CSV


@pytest.mark.parametrize("kind", ["folder", "binary"])
@pytest.mark.parametrize("command", ["compare --config", "sweep"])
def test_toml_that_is_a_folder_or_not_text(own, tmp_path, capsys, monkeypatch, command, kind):
    """``--config adir`` once: IsADirectoryError (found by the fuzz); a binary file: a
    UnicodeDecodeError."""
    _no_work(monkeypatch, (experiments, "run_compare"), (experiments, "run_sweep"))
    toml = tmp_path / "conf.toml"
    if kind == "folder":
        toml.mkdir()
    else:
        toml.write_bytes(b"\xff\xfe\x00q_scale = 1\n")
    argv = {
        "compare --config": ["compare", own, "--runs", "1", "--outage", "60s", "--config", toml],
        "sweep": ["sweep", toml, "-o", tmp_path / "res.jsonl"],
    }[command]
    code, err = run_cli([*argv, "--quiet"], capsys)
    assert code == 2 and ("folder" if kind == "folder" else "UTF-8") in one_paragraph(err), err


# ---------------------------------------------------------------------------------------------
# numbers and dimensions: a unit that cannot be right stops the work, it is not a warning


def test_time_in_milliseconds_read_as_seconds_is_refused(flight, tmp_path, capsys):
    """Once a warning, then an 83 h replay of a 5 min record (4 GB of MCAP, 4 minutes)."""
    df = pd.read_csv(flight)
    df["time_s"] *= 1000.0  # a logger's unix milliseconds in the time_s column
    path = tmp_path / "ms.csv"
    df.to_csv(path, index=False)
    out = tmp_path / "ms.mcap"
    t0 = time.perf_counter()
    code, err = run_cli(["ingest", path, "-o", out, "--quiet"], capsys)
    message = one_paragraph(err)
    assert code == 2 and "ms vs s" in message and "time_s" in message, err
    assert time.perf_counter() - t0 < 10.0 and not out.exists()


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        pytest.param(  # a record in seconds declared as ms: the flight would last 1.8 s
            '[units]\ntime_s = "ms"\n',
            "time_s",
        ),
        pytest.param(  # the flight elsewhere, north turned into east: against the velocity
            '[columns]\nlat_deg = "lon_deg"\nlon_deg = "lat_deg"\n',
            "velocity",
        ),
    ],
    ids=["ms on seconds", "lat lon swapped"],
)
def test_column_map_that_cannot_be_right_is_refused(flight, tmp_path, capsys, doc, fragment):
    """A map that makes the record another flight stops the work; it is not a warning."""
    cmap = tmp_path / "map.toml"
    cmap.write_text(doc)
    out = tmp_path / "x.mcap"
    code, err = run_cli(["ingest", flight, "--columns", cmap, "-o", out, "--quiet"], capsys)
    assert code == 2 and fragment in one_paragraph(err), err
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# outputs checked before the work, for every command


def _work_of(command: str) -> list[tuple[object, str]]:
    from ingest import pipeline
    from replay import observability_cmd

    return {
        "ingest": [(pipeline, "ingest_segments")],  # imported by the command when it runs
        "compare": [(experiments, "run_compare")],
        "sweep": [(experiments, "run_sweep")],
        "observability": [(observability_cmd, "study")],
        "sensitivity": [(observability_cmd, "sensitivity_conditions")],
        "requirements": [(observability_cmd, "requirements")],
    }[command]


@pytest.mark.parametrize("where", ["missing folder", "a folder", "empty name"])
@pytest.mark.parametrize(
    "command", ["ingest", "compare", "sweep", "observability", "sensitivity", "requirements"]
)
def test_outputs_checked_before_the_work(
    own, tmp_path, capsys, monkeypatch, request, command, where
):
    """``-o missing/dir/x``, ``-o`` an existing folder, ``-o ""`` (an unset shell variable):
    once a traceback after minutes of computing, for sweep after every run, or for ingest
    and run the default output written instead."""
    _no_work(monkeypatch, *_work_of(command))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    target = {"missing folder": "no/such/out.x", "a folder": "adir", "empty name": ""}[where]
    spec = tmp_path / "spec.toml"
    spec.write_text(f'input = "{own.name}"\nseeds = 1\n[defaults]\noutage = "60s"\n')
    base = {
        "ingest": ["ingest", own],
        "compare": ["compare", own, "--runs", "1", "--jobs", "1", "--outage", "60s"],
        "sweep": ["sweep", spec, "--jobs", "1"],
        "observability": ["observability"],
        "sensitivity": ["sensitivity", "--flight", own],
        "requirements": ["requirements"],
    }[command]
    before = set(tmp_path.rglob("*"))
    code, err = run_cli([*base, "-o", target, "--quiet"], capsys)
    assert code == 2, err
    assert any(w in one_paragraph(err) for w in ("folder", "does not exist", "empty")), err
    assert set(tmp_path.rglob("*")) == before  # nothing written, no folder made


def test_observability_keeps_an_existing_details_file(tmp_path, capsys, monkeypatch):
    """``observability -o X.csv`` once overwrote an existing ``X-details.csv`` without --force."""
    from replay import observability_cmd

    _no_work(monkeypatch, (observability_cmd, "study"))
    details = tmp_path / "obs-details.csv"
    details.write_text("precious\n")
    code, err = run_cli(["observability", "-o", tmp_path / "obs.csv", "--quiet"], capsys)
    assert code == 2 and "--force" in one_paragraph(err) and "obs-details.csv" in err
    assert details.read_text() == "precious\n"


# ---------------------------------------------------------------------------------------------
# tracebacks once


def test_profile_that_is_a_folder(own, tmp_path, capsys):
    """``--imu prof`` (a folder, e.g. a tab-completed directory) once: IsADirectoryError."""
    (tmp_path / "prof").mkdir()
    out = tmp_path / "x.mcap"
    code, err = run_cli(["ingest", own, "--imu", tmp_path / "prof", "-o", out, "--quiet"], capsys)
    assert code == 2 and "prof" in one_paragraph(err)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("rows", [1, 2, 3])
def test_a_record_of_a_few_rows(flight, tmp_path, capsys, rows):
    """A 2-row CSV was accepted by ingest and crashed ``run``: both end the same way, with
    their output and finite figures, or with one paragraph and nothing written."""
    path = tmp_path / "tiny.csv"
    pd.read_csv(flight).iloc[:rows].to_csv(path, index=False)
    mcap, rrd = tmp_path / "tiny.mcap", tmp_path / "tiny.rrd"
    codes = []
    for argv, out in ((["ingest", path, "-o", mcap], mcap), (["run", path, "-o", rrd], rrd)):
        code = main([str(a) for a in [*argv, "--quiet"]])
        text = "".join(capsys.readouterr())
        assert "Traceback" not in text, text
        assert code in (0, 2) and out.exists() == (code == 0), text
        assert not fuzz_inputs.non_finite(text) if code == 0 else one_paragraph(text), text
        codes.append(code)
    assert codes[0] == codes[1]


# ---------------------------------------------------------------------------------------------
# a scheduler's SIGTERM, a closed terminal's SIGHUP: through a real command


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_signal_during_ingest_leaves_no_temporary_file(tmp_path, sig):
    """SIGTERM once left hidden ``.NAME.PID.tmp`` files (66 MB) that nothing removed."""
    source = tmp_path / "il96.csv"
    source.write_bytes((ROOT / "il96.csv").read_bytes())
    out = tmp_path / "out.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "replay.cli", "ingest", str(source), "-o", str(out), "--quiet"],
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120.0
    sent = False
    while time.monotonic() < deadline and proc.poll() is None:
        if list(tmp_path.glob(".out.mcap.*.tmp")):
            proc.send_signal(sig)
            sent = True
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    assert sent, f"the ingest ended before writing its output: {err[-500:]}"
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert not out.exists() and not list(tmp_path.glob(".*"))
