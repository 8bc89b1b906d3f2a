"""Shared fixtures: short, deterministic flight segments (CI stays fast)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import settings

from fusion import earth

# Property tests: the same examples on every CI run (CI=true), so that CI fails only on a
# change; the slow tests carry a larger random run of their own (derandomize=False there).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") == "true":
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "il96.csv"


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C2 ramp 0 -> 1 on [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


def synthetic_flight(
    duration: float = 1800.0,
    stationary: float = 600.0,
    lat0_deg: float = 51.65,
    lon0_deg: float = 39.26,
    heading0_deg: float = 30.0,
) -> pd.DataFrame:
    """A short canonical telemetry table: rest, take-off run, climb, turns (1 Hz)."""
    t = np.arange(0.0, duration + 1.0)
    spd = 230.0 * smoothstep((t - stationary) / 300.0)
    hdg = (
        np.radians(30)
        + np.radians(90) * smoothstep((t - stationary - 400) / 60)
        - np.radians(180) * smoothstep((t - stationary - 800) / 120)
    )
    vu = 10.0 * (smoothstep((t - stationary - 300) / 60) - smoothstep((t - stationary - 700) / 60))
    lat, lon, h = np.empty_like(t), np.empty_like(t), np.empty_like(t)
    lat[0], lon[0], h[0] = np.radians(lat0_deg), np.radians(lon0_deg), 180.0
    vn, ve = spd * np.cos(hdg), spd * np.sin(hdg)
    for i in range(len(t) - 1):
        m, n = earth.principal_radii(lat[i])
        lat[i + 1] = lat[i] + 0.5 * (vn[i] + vn[i + 1]) / (m + h[i])
        lon[i + 1] = lon[i] + 0.5 * (ve[i] + ve[i + 1]) / ((n + h[i]) * np.cos(lat[i]))
        h[i + 1] = h[i] + 0.5 * (vu[i] + vu[i + 1])
    roll = np.arctan(spd * np.gradient(hdg, t) / 9.81)
    pitch = np.arctan2(vu, np.maximum(spd, 1.0)) + np.radians(2) * smoothstep(
        (t - stationary) / 100
    )
    return pd.DataFrame(
        {
            "time_s": t,
            "lat_deg": np.degrees(lat),
            "lon_deg": np.degrees(lon),
            "alt_m": h,
            "vn_mps": vn,
            "vu_mps": vu,
            "ve_mps": ve,
            "heading_deg": np.degrees(np.mod(hdg, 2 * np.pi)),
            "pitch_deg": np.degrees(pitch),
            "roll_deg": np.degrees(roll),
        }
    )


@pytest.fixture(scope="session")
def synthetic_csv(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("flight") / "synthetic.csv"
    synthetic_flight().to_csv(path, index=False, float_format="%.10f")
    return path


@pytest.fixture(scope="session")
def bundled_segment(tmp_path_factory):
    """A factory: the bundled flight's rows with start <= time_s <= end, as a new CSV."""
    if not BUNDLED.exists():
        pytest.skip("il96.csv is not generated yet")
    table = pd.read_csv(BUNDLED)
    folder = tmp_path_factory.mktemp("segments")

    def make(start: float, end: float) -> Path:
        path = folder / f"il96_{start:.0f}_{end:.0f}.csv"
        if not path.exists():
            seg = table[(table.time_s >= start) & (table.time_s <= end)]
            seg.to_csv(path, index=False)
        return path

    return make
