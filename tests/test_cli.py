"""The command line: exit codes, clear errors, no partial or overwritten outputs."""

from __future__ import annotations

import pandas as pd
import pytest

from replay.cli import main


@pytest.mark.slow
def test_ingest_writes_mcap_and_summary(synthetic_csv, tmp_path, capsys) -> None:
    out = tmp_path / "flight.mcap"
    assert main(["ingest", str(synthetic_csv), "-o", str(out), "--quiet"]) == 0
    assert out.stat().st_size > 0
    assert "100 Hz steps" in capsys.readouterr().err
    assert not list(tmp_path.glob(".*.tmp"))


def test_bad_csv_is_one_paragraph_and_leaves_nothing(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"time_s": [0.0, 1.0, 2.0], "lat_deg": [51.0, 51.0, 51.0]}).to_csv(bad)
    out = tmp_path / "bad.mcap"
    assert main(["ingest", str(bad), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "lon_deg" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))


def test_existing_output_is_kept_without_force(synthetic_csv, tmp_path, capsys) -> None:
    out = tmp_path / "keep.mcap"
    out.write_bytes(b"precious")
    assert main(["ingest", str(synthetic_csv), "-o", str(out), "--quiet"]) == 2
    assert out.read_bytes() == b"precious"
    assert "--force" in capsys.readouterr().err


def test_unknown_profile_and_bad_duration(synthetic_csv, capsys) -> None:
    assert main(["run", str(synthetic_csv), "--imu", "nosuch", "--quiet"]) == 2
    assert "navigation" in capsys.readouterr().err
    assert main(["run", str(synthetic_csv), "--outage", "long", "--quiet", "--force"]) == 2
    assert "duration" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["-5s", "-.5h", "-100"])
def test_a_negative_value_is_the_options_own_error(synthetic_csv, capsys, value) -> None:
    """Once argparse's "expected one argument" for --outage -5s (a value with a minus)."""
    assert main(["run", str(synthetic_csv), "--outage", value, "--quiet", "--force"]) == 2
    err = capsys.readouterr().err
    assert "option --outage" in err and f"'{value}' is outside the valid range" in err


@pytest.mark.slow
def test_run_records_and_reports(synthetic_csv, tmp_path, capsys) -> None:
    out = tmp_path / "run.rrd"
    args = ["run", str(synthetic_csv), "--outage", "300s", "--outage-start", "1300", "-o", str(out)]
    assert main(args + ["--quiet"]) == 0
    text = capsys.readouterr().err
    assert "outage 1300-1600 s" in text and "gyro_bias/x" in text
    assert out.exists()
    # the MCAP beside the input is reused on the second run (same input, profile, seed)
    mcap = synthetic_csv.with_name(f"{synthetic_csv.stem}-navigation-seed0.mcap")
    stamp = mcap.stat().st_mtime_ns
    assert main(args + ["--quiet", "--force"]) == 0
    assert mcap.stat().st_mtime_ns == stamp


def test_the_command_exits_with_its_code_and_every_line() -> None:
    """``replay`` ends the process without Python's teardown (:func:`replay.cli.entry`): the
    exit code and what was written to a pipe (block-buffered) still get out."""
    import os
    import subprocess
    import sys

    fake = (
        "import replay.cli as c; c.main = lambda: print('summary' * 1000, end='') or 3; c.entry()"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a buffered pipe
    run = [sys.executable, "-c", fake]
    done = subprocess.run(run, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 3 and done.stdout == "summary" * 1000, done.stderr
