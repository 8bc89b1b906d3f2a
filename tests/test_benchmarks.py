"""The benchmarks still run (they are not timed here: speed is the benchmark's own business)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_bench_run_measures_every_stage_of_a_generated_flight(capsys):
    """One generated two-hour flight through bench_run's child, then its report and targets."""
    args = [sys.executable, str(ROOT / "benchmarks" / "bench_run.py"), "--child", "--long-haul"]
    out = subprocess.run([*args, "2"], capture_output=True, text=True, check=True, cwd=ROOT)
    flight = json.loads(out.stdout)
    assert flight["hours"] == pytest.approx(2.0, abs=0.01)
    stages = flight["stages"]
    for stage in ("reconstruction", "IMU synthesis", "strapdown + filter", "mu, mu_i", "recording"):
        assert stages[stage][0] > 0.0 and stages[stage][1] > 0.0, stage
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_run
    finally:
        sys.path.pop(0)
    two = [bench_run.median_run([flight]), bench_run.median_run([flight])]
    bench_run.report(two, {"replay compare --runs 20": (30.0, 500.0)})
    text = capsys.readouterr().out
    assert "strapdown + filter" in text and "target: replay compare --runs 20, s" in text
    assert "NOT MET" in text  # 30 s against the 25 s target
