"""ingest.telemetry: the canonical CSV, column maps, and every validation (error or repair)."""

from __future__ import annotations

import hashlib
import io
import math
from pathlib import Path
from unittest import mock

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foundation.errors import InputError
from foundation.units import FACTORS, FOOT, KNOT, STANDARD_GRAVITY
from ingest import frames
from ingest.column_map import CANONICAL, MAPS_DIR, load_column_map, shipped_maps
from ingest.telemetry import Telemetry, read_telemetry

BUNDLED = Path(__file__).resolve().parents[1] / "il96.csv"
EARTH_RADIUS_M = 6371e3  # spherical approximation, ample for a synthetic track
FT_PER_MIN = FACTORS["ft/min"]


def flight(n: int = 200, dt: float = 1.0, t0: float = 1000.0, seed: int = 0) -> pd.DataFrame:
    """A canonical table of a climbing flight with one turn, positions integrated from the
    velocity so that every consistency check passes."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    turning = (k > n // 4) & (k < n // 2)
    heading = 30.0 + np.cumsum(np.where(turning, 1.0, 0.0)) * dt  # a 1 deg/s turn
    speed, climb = 120.0, 5.0
    vn, ve = speed * np.cos(np.radians(heading)), speed * np.sin(np.radians(heading))
    lat = 48.0 + np.degrees(np.cumsum(vn * dt) / EARTH_RADIUS_M)
    lon = 11.0 + np.degrees(np.cumsum(ve * dt) / (EARTH_RADIUS_M * math.cos(math.radians(48))))
    noise = 0.01 * rng.standard_normal((n, 5))
    return pd.DataFrame(
        {
            "time_s": t0 + dt * k,
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": 1000.0 + climb * dt * k,
            "vn_mps": vn,
            "vu_mps": np.full(n, climb),
            "ve_mps": ve,
            "heading_deg": heading % 360.0,
            "pitch_deg": np.full(n, 3.0),
            "roll_deg": np.where(turning, 15.0, 0.0),
            "fx_mps2": 0.3 + noise[:, 0],
            "fy_mps2": 9.8 + noise[:, 1],
            "fz_mps2": noise[:, 2],
            "wx_dps": noise[:, 3],
            "wy_dps": noise[:, 4],
            "wz_dps": np.where(turning, 1.0, 0.0),
        }
    )


def write(tmp_path: Path, df: pd.DataFrame, name: str = "flight.csv") -> Path:
    path = tmp_path / name
    df.to_csv(path, index=False)
    return path


def write_text(tmp_path: Path, text: str, name: str = "flight.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(path: Path, columns=None) -> str:
    with pytest.raises(InputError) as info:
        read_telemetry(path, columns)
    msg = str(info.value)
    assert "\n" not in msg, "one paragraph"
    assert "Traceback" not in msg
    return msg


def edited(df: pd.DataFrame, row: int, column: str, value) -> pd.DataFrame:
    out = df.copy()
    if not isinstance(value, float | int):
        out[column] = out[column].astype(object)
    out.loc[row, column] = value
    return out


# ---------------------------------------------------------------------------------------------
# good files


def test_canonical_file(tmp_path):
    df = flight()
    path = write(tmp_path, df)
    tel = read_telemetry(path)
    n = len(df)
    assert len(tel) == n and tel.warnings == []
    assert tel.source == path
    assert tel.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert tel.t[0] == 0.0 and tel.t0 == 1000.0
    np.testing.assert_allclose(tel.t, df.time_s - 1000.0)
    np.testing.assert_allclose(tel.lat, np.radians(df.lat_deg), rtol=1e-15)
    np.testing.assert_allclose(tel.lon, np.radians(df.lon_deg), rtol=1e-15)
    np.testing.assert_array_equal(tel.h, df.alt_m)
    np.testing.assert_array_equal(tel.v_n, df[["vn_mps", "vu_mps", "ve_mps"]].to_numpy())
    np.testing.assert_allclose(
        tel.euler, np.radians(df[["heading_deg", "pitch_deg", "roll_deg"]].to_numpy())
    )
    np.testing.assert_array_equal(tel.f_b, df[["fx_mps2", "fy_mps2", "fz_mps2"]].to_numpy())
    np.testing.assert_allclose(tel.w_b, np.radians(df[["wx_dps", "wy_dps", "wz_dps"]]))
    np.testing.assert_array_equal(tel.line, np.arange(2, n + 2))
    assert tel.line.dtype.kind == "i"
    assert set(tel.rows) == set(df.columns)
    np.testing.assert_array_equal(tel.rows["alt_m"], df.alt_m)
    for a in (tel.v_n, tel.euler, tel.f_b, tel.w_b):
        assert a.shape == (n, 3)


def test_shuffled_columns_with_extra_column(tmp_path):
    df = flight()
    ref = read_telemetry(write(tmp_path, df, "ref.csv"))
    shuffled = df[list(np.random.default_rng(1).permutation(df.columns))].copy()
    shuffled.insert(3, "flap_deg", 5.0)
    shuffled.insert(0, "callsign", "DLH4X")
    tel = read_telemetry(write(tmp_path, shuffled))
    for name in ("t", "lat", "lon", "h", "v_n", "euler", "f_b", "w_b"):
        np.testing.assert_array_equal(getattr(tel, name), getattr(ref, name))
    np.testing.assert_array_equal(tel.rows["flap_deg"], 5.0)
    assert "callsign" not in tel.rows  # not numeric: carried in the file only


def test_position_only(tmp_path):
    df = flight()[["time_s", "lat_deg", "lon_deg", "alt_m"]]
    tel = read_telemetry(write(tmp_path, df))
    assert tel.v_n is None and tel.euler is None and tel.f_b is None and tel.w_b is None


def test_recorder_frd_export_matches_canonical(tmp_path):
    df = flight()
    ref = read_telemetry(write(tmp_path, df, "ref.csv"))
    g = STANDARD_GRAVITY
    f_frd = frames.xyz2frd(df[["fx_mps2", "fy_mps2", "fz_mps2"]].to_numpy())
    w_frd = frames.xyz2frd(df[["wx_dps", "wy_dps", "wz_dps"]].to_numpy())
    qar = pd.DataFrame(
        {
            "TIME": df.time_s,
            "LATP": df.lat_deg,
            "LONP": df.lon_deg,
            "ALT": df.alt_m / FOOT,
            "GS": np.hypot(df.vn_mps, df.ve_mps) / KNOT,
            "TRK": np.degrees(np.arctan2(df.ve_mps, df.vn_mps)) % 360.0,
            "IVV": df.vu_mps / FT_PER_MIN,
            "HEAD": df.heading_deg,
            "PTCH": df.pitch_deg,
            "ROLL": df.roll_deg,
            "LONG": f_frd[:, 0] / g,
            "LATG": f_frd[:, 1] / g,
            "VRTG": -f_frd[:, 2] / g,  # load factor: +1 g level, up-positive
            "ROLR": w_frd[:, 0],
            "PTCR": w_frd[:, 1],
            "YAWR": w_frd[:, 2],
            "FLAP": 0.0,
        }
    )
    np.testing.assert_allclose(qar.VRTG, 9.8 / g, atol=0.01)
    tel = read_telemetry(write(tmp_path, qar, "qar.csv"), "recorder-frd")
    assert tel.warnings == []
    for name in ("t", "lat", "lon", "euler"):
        np.testing.assert_array_equal(getattr(tel, name), getattr(ref, name))
    for name in ("h", "v_n", "f_b", "w_b"):
        np.testing.assert_allclose(getattr(tel, name), getattr(ref, name), rtol=1e-12, atol=1e-9)
    assert set(tel.rows) == set(qar.columns)  # the file's names and units, for provenance
    np.testing.assert_array_equal(tel.rows["ALT"], qar.ALT)


def test_adsb_track(tmp_path):
    df = flight(n=120)
    epoch = 1.7e9
    adsb = pd.DataFrame(
        {
            "time": epoch + df.time_s,
            "icao24": "3c6444",
            "lat": df.lat_deg,
            "lon": df.lon_deg,
            "groundspeed": np.hypot(df.vn_mps, df.ve_mps) / KNOT,
            "track": np.degrees(np.arctan2(df.ve_mps, df.vn_mps)) % 360.0,
            "vertical_rate": df.vu_mps / FT_PER_MIN,
            "callsign": "DLH4X",
            "onground": False,
            "geoaltitude": df.alt_m / FOOT,
            "baroaltitude": df.alt_m / FOOT - 300.0,
        }
    )
    tel = read_telemetry(write(tmp_path, adsb), "adsb")
    assert tel.warnings == []
    assert tel.t0 == epoch + 1000.0 and tel.t[0] == 0.0
    np.testing.assert_allclose(tel.t, df.time_s - 1000.0)
    np.testing.assert_allclose(tel.h, df.alt_m, rtol=1e-12)
    np.testing.assert_allclose(tel.v_n, df[["vn_mps", "vu_mps", "ve_mps"]], atol=1e-9)
    assert tel.euler is None and tel.f_b is None and tel.w_b is None

    # Without the GNSS altitude the map's second choice is used, with a warning.
    path = write(tmp_path, adsb.drop(columns="geoaltitude"), "baro.csv")
    tel = read_telemetry(path, "adsb")
    np.testing.assert_allclose(tel.h, df.alt_m - 300.0 * FOOT, rtol=1e-12)
    assert len(tel.warnings) == 1 and "'geoaltitude'" in tel.warnings[0]
    assert "baroaltitude" in tel.warnings[0] and str(path) in tel.warnings[0]


def test_map_by_path_ned_velocity_ms_time_and_radians(tmp_path):
    df = flight()
    ref = read_telemetry(write(tmp_path, df, "ref.csv"))
    other = pd.DataFrame(
        {
            "t_ms": (df.time_s * 1000.0).round().astype(np.int64),
            "phi": np.radians(df.lat_deg),
            "lam": np.radians(df.lon_deg),
            "h": df.alt_m,
            "vN": df.vn_mps,
            "vE": df.ve_mps,
            "vD": -df.vu_mps,
        }
    )
    cmap = write_text(
        tmp_path,
        """
time_unit = "ms"
[columns]
time_s = "t_ms"
lat_deg = "phi"
lon_deg = "lam"
alt_m = "h"
vn_mps = "vN"
ve_mps = "vE"
vd_mps = "vD"
[units]
lat_deg = "rad"
lon_deg = "rad"
[frame]
velocity = "ned"
""",
        "mine.toml",
    )
    tel = read_telemetry(write(tmp_path, other), cmap)
    assert tel.warnings == []
    np.testing.assert_allclose(tel.t, ref.t, atol=1e-9)
    assert tel.t0 == pytest.approx(1000.0)
    np.testing.assert_array_equal(tel.lat, np.radians(df.lat_deg))
    np.testing.assert_allclose(tel.v_n, ref.v_n, atol=1e-12)
    assert load_column_map(cmap).source == cmap


def test_wrapping_of_longitude_heading_and_roll(tmp_path):
    df = flight()[["time_s", "lat_deg", "lon_deg", "alt_m", "heading_deg", "pitch_deg"]]
    df = df.assign(lon_deg=df.lon_deg + 179.0, heading_deg=-10.0, roll_deg=350.0)
    tel = read_telemetry(write(tmp_path, df))
    assert np.all(tel.lon <= np.pi) and np.all(tel.lon > -np.pi)
    np.testing.assert_allclose(np.degrees(tel.lon), ((df.lon_deg + 180.0) % 360.0) - 180.0)
    np.testing.assert_allclose(np.degrees(tel.euler[:, 0]), 350.0)
    np.testing.assert_allclose(np.degrees(tel.euler[:, 2]), -10.0)


def test_blank_lines_bom_and_line_numbers(tmp_path):
    df = flight(n=20)
    text = df.to_csv(index=False).splitlines()
    text.insert(5, "")  # a blank line between samples 3 and 4
    path = tmp_path / "flight.csv"
    path.write_bytes(b"\xef\xbb\xbf" + ("\n".join(text) + "\n\n").encode())
    tel = read_telemetry(path)
    assert len(tel) == 20 and tel.warnings == []
    assert list(tel.line[:5]) == [2, 3, 4, 5, 7]


def test_quoted_line_break_keeps_line_numbers(tmp_path):
    df = flight(n=20)[["time_s", "lat_deg", "lon_deg", "alt_m"]].assign(note="")
    df.loc[2, "note"] = "two\nlines"
    tel = read_telemetry(write(tmp_path, df))
    assert list(tel.line[:5]) == [2, 3, 4, 6, 7]


def test_semicolon_delimiter(tmp_path):
    df = flight(n=30)
    tel = read_telemetry(write_text(tmp_path, df.to_csv(index=False, sep=";")))
    np.testing.assert_array_equal(tel.h, df.alt_m)


def test_ten_thousand_rows_read_whole(tmp_path):
    # how fast is the benchmark's business (benchmarks/bench_run.py, "CSV read")
    df = flight(n=10_000, dt=0.1)
    tel = read_telemetry(write(tmp_path, df))
    assert len(tel) == 10_000
    np.testing.assert_allclose(tel.t, df.time_s - df.time_s.iloc[0])
    np.testing.assert_array_equal(tel.h, df.alt_m)


@st.composite
def tables(draw):
    n = draw(st.integers(min_value=2, max_value=30))
    floats = st.floats
    dt = draw(st.lists(floats(0.5, 1.5), min_size=n - 1, max_size=n - 1))
    t0 = draw(floats(-1e6, 2e9))

    def col(lo, hi):
        return np.array(draw(st.lists(floats(lo, hi), min_size=n, max_size=n)))

    return pd.DataFrame(
        {
            "time_s": t0 + np.concatenate([[0.0], np.cumsum(dt)]),
            # Away from 0 N 0 E, where degrees may look like radians.
            "lat_deg": col(10.0, 89.0),
            "lon_deg": col(-180.0, 359.0),
            "alt_m": col(-500.0, 20000.0),
            "vn_mps": col(-300.0, 300.0),
            "vu_mps": col(-50.0, 50.0),
            "ve_mps": col(-300.0, 300.0),
            "heading_deg": col(10.0, 359.0),
            "pitch_deg": col(-89.0, 89.0),
            "roll_deg": col(-179.0, 180.0),
            "fx_mps2": col(-5.0, 5.0),
            "fy_mps2": col(6.0, 15.0),
            "fz_mps2": col(-5.0, 5.0),
            "wx_dps": col(-100.0, 100.0),
            "wy_dps": col(-100.0, 100.0),
            "wz_dps": col(-100.0, 100.0),
        }
    )


@pytest.mark.slow
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(df=tables())
def test_property_canonical_round_trip(tmp_path, df):
    """Any valid canonical table written to CSV reads back equal (repr round trip)."""
    df = df.drop_duplicates(subset="time_s")
    if df.time_s.diff().min() <= 0:
        return
    tel = read_telemetry(write(tmp_path, df, "prop.csv"))
    assert len(tel) == len(df)
    np.testing.assert_allclose(tel.t, df.time_s.to_numpy() - df.time_s.iloc[0], atol=1e-6)
    np.testing.assert_allclose(tel.lat, np.radians(df.lat_deg), rtol=1e-15)
    assert np.all((tel.lon > -np.pi) & (tel.lon <= np.pi))
    np.testing.assert_allclose(np.angle(np.exp(1j * (tel.lon - np.radians(df.lon_deg)))), 0.0,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_array_equal(tel.h, df.alt_m)
    np.testing.assert_array_equal(tel.v_n, df[["vn_mps", "vu_mps", "ve_mps"]].to_numpy())
    np.testing.assert_allclose(tel.euler[:, 1:], np.radians(df[["pitch_deg", "roll_deg"]]))
    np.testing.assert_allclose(tel.euler[:, 0], np.radians(df.heading_deg), rtol=1e-15)
    np.testing.assert_array_equal(tel.f_b, df[["fx_mps2", "fy_mps2", "fz_mps2"]].to_numpy())
    for name in df.columns:
        np.testing.assert_array_equal(tel.rows[name], df[name])


# ---------------------------------------------------------------------------------------------
# a table of plain numbers, read without pandas: the same telemetry as pandas' reading


def read_by_pandas(path: Path, **options) -> Telemetry:
    """:func:`read_telemetry` with every table parsed by pandas (the reference)."""
    with mock.patch("ingest.csv_table.plain_numbers", return_value=None):
        return read_telemetry(path, **options)


def assert_same_telemetry(a: Telemetry, b: Telemetry) -> None:
    for name in ("t", "lat", "lon", "h", "v_n", "euler", "f_b", "w_b", "line", "breaks"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:  # bit for bit: the MCAP of a plain table is the one pandas' gives
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), name
    assert list(a.rows) == list(b.rows)
    for name in a.rows:
        assert a.rows[name].tobytes() == b.rows[name].tobytes(), name
    assert (a.t0, a.warnings, a.noise) == (b.t0, b.warnings, b.noise)


def read_plain(path: Path, **options) -> Telemetry:
    """:func:`read_telemetry` of a table that must be read without pandas."""
    with mock.patch("ingest.csv_table._pandas_table", side_effect=AssertionError):
        return read_telemetry(path, **options)


def test_plain_table_is_read_without_pandas_as_pandas_reads_it():
    if not BUNDLED.exists():
        pytest.skip("il96.csv is not generated yet")
    assert_same_telemetry(read_plain(BUNDLED), read_by_pandas(BUNDLED))


def test_plain_cells_of_every_form_read_as_pandas_reads_them(tmp_path):
    rows = [r.split(",") for r in flight(40).to_csv(index=False, float_format="%.17g").split()]
    col = {name: i for i, name in enumerate(rows[0])}

    def cell(k: int, name: str, text: str) -> None:
        rows[k][col[name]] = text

    # a column of integers is read as integers by pandas (-0 is 0; vu_mps, roll_deg, wz_dps
    # are such columns), any other as floats (-0.0 stays -0.0); minus signs, exponents, leading
    # and trailing points, leading zeros; an extra column carried along
    cell(2, "roll_deg", "-0")
    cell(3, "vu_mps", "05")
    cell(4, "wz_dps", "000")
    cell(3, "pitch_deg", "-0.0")
    cell(5, "pitch_deg", "3.")
    cell(6, "pitch_deg", ".3E+01")
    cell(7, "heading_deg", "3e1")
    cell(8, "fz_mps2", "-.5e-3")
    rows[0].append("count")
    for k in range(1, len(rows)):
        rows[k].append(["-0", "5", "007", "12", "-3"][k % 5])
    # a duplicate row (0 and -0 are equal), dropped with a warning naming both lines
    cell(11, "fz_mps2", "0.0")
    rows.insert(12, list(rows[11]))
    cell(12, "fz_mps2", "-0.0")
    for name, sep, end in (("comma.csv", ",", "\n"), ("semi.csv", ";", "\r\n")):
        path = write_text(tmp_path, end.join(sep.join(r) for r in rows) + end, name)
        fast = read_plain(path)
        assert any("identical to an earlier row" in w for w in fast.warnings)
        assert_same_telemetry(fast, read_by_pandas(path))
    assert np.signbit(fast.euler[2, 1]) and not np.signbit(fast.euler[1, 2])
    # late rows sorted into place, no line end after the last row, a byte-order mark
    late = rows[:20] + [rows[21], rows[20]] + rows[22:]
    path = tmp_path / "late.csv"
    path.write_bytes(b"\xef\xbb\xbf" + "\n".join(",".join(r) for r in late).encode())
    fast = read_plain(path, sort=True)
    assert any("sorted 1 row" in w for w in fast.warnings)
    assert_same_telemetry(fast, read_by_pandas(path, sort=True))


@pytest.mark.parametrize(
    "edit",
    [
        lambda r: r.replace(",", ",,", 1),  # an empty cell
        lambda r: r.replace(",", ", ", 1),  # white space
        lambda r: r.replace(",", ',"', 1) + '"',  # quotes
        lambda r: r + "\n",  # a blank line
        lambda r: r + ",1",  # a cell too many
        lambda r: r.rsplit(",", 1)[0] + ",nan",
        lambda r: r.rsplit(",", 1)[0] + ",inf",
        lambda r: r.rsplit(",", 1)[0] + ",1e",
        lambda r: r.rsplit(",", 1)[0] + ",-",
        lambda r: r.rsplit(",", 1)[0] + ",99999999999999999999",  # beyond int64
        lambda r: r.replace(",", ",+", 1),  # pandas reads "+5" as an integer, pyarrow not
        lambda r: r.rsplit(",", 1)[0] + ",2020-01-01",  # pyarrow would read a date
    ],
)
def test_any_other_table_is_left_to_pandas(edit):
    from ingest.csv_table import plain_numbers

    rows = ["a,b,c", "1,2.5,3", "2,3.5,4", "3,4.5,5"]
    assert plain_numbers("\n".join(rows) + "\n", ",", ["a", "b", "c"]) is not None
    rows[2] = edit(rows[2])
    assert plain_numbers("\n".join(rows) + "\n", ",", ["a", "b", "c"]) is None
    # an aircraft's column (ADS-B): pandas' reading picks the aircraft
    assert plain_numbers("a,icao24\n1,400123\n", ",", ["a", "icao24"]) is None


def test_a_column_turning_from_integers_to_floats_far_down_reads_as_pandas_reads_it():
    # pyarrow infers a column's type from its first block (1 MB): a later float is an error
    # of its own, and the table goes to pandas
    from ingest.csv_table import plain_numbers

    n = 200_000
    a = np.arange(n).astype(str)
    a[-1] = "1.5"
    text = "a,b\n" + "\n".join(f"{x},{k}" for k, x in enumerate(a)) + "\n"
    plain = plain_numbers(text, ",", ["a", "b"])
    ref = pd.read_csv(io.StringIO(text))
    if plain is not None:
        for name in ("a", "b"):
            assert plain[name].tobytes() == ref[name].to_numpy(dtype=float).tobytes()


# ---------------------------------------------------------------------------------------------
# structural errors


def test_empty_file(tmp_path):
    path = write_text(tmp_path, "")
    msg = error_of(path)
    assert str(path) in msg and "empty" in msg


def test_header_only(tmp_path):
    path = write_text(tmp_path, "time_s,lat_deg,lon_deg,alt_m\n")
    msg = error_of(path)
    assert str(path) in msg and "line 2" in msg and "no data rows" in msg


def test_not_utf8(tmp_path):
    path = tmp_path / "flight.csv"
    path.write_bytes(b"PK\x03\x04\xff\xfe binary")
    assert "not UTF-8" in error_of(path)


def test_missing_file(tmp_path):
    msg = error_of(tmp_path / "nope.csv")
    assert "nope.csv" in msg and "does not exist" in msg


def test_missing_required_column(tmp_path):
    df = flight().drop(columns="alt_m").rename(columns={"lat_deg": "Lat_deg"})
    path = write(tmp_path, df)
    msg = error_of(path)
    assert str(path) in msg and "line 1" in msg
    assert "lat_deg (did you mean 'Lat_deg'?)" in msg and "alt_m" in msg
    assert "'time_s', 'Lat_deg'" in msg  # the columns found
    assert "--columns" in msg and "adsb" in msg and "recorder-frd" in msg


def test_no_header_row(tmp_path):
    df = flight(n=5)[["time_s", "lat_deg", "lon_deg", "alt_m"]]
    path = write_text(tmp_path, df.to_csv(index=False, header=False))
    assert "no header row" in error_of(path)


def test_duplicate_header_name(tmp_path):
    path = write_text(tmp_path, "time_s,lat_deg,lon_deg,alt_m,lat_deg\n0,1,2,3,4\n")
    msg = error_of(path)
    assert "line 1" in msg and "'lat_deg' twice" in msg


def test_row_with_too_many_cells(tmp_path):
    text = flight(n=10)[["time_s", "lat_deg", "lon_deg", "alt_m"]].to_csv(index=False)
    lines = text.splitlines()
    lines[6] += ",99"
    path = write_text(tmp_path, "\n".join(lines) + "\n")
    msg = error_of(path)
    assert str(path) in msg and "line 7" in msg and "more cells" in msg


def test_partial_group(tmp_path):
    path = write(tmp_path, flight().drop(columns="ve_mps"))
    msg = error_of(path)
    assert str(path) in msg and "velocity group" in msg and "ve_mps" in msg
    assert "'vn_mps'" in msg and "line 1" in msg


def test_non_numeric_cell(tmp_path):
    path = write(tmp_path, edited(flight(), 5, "lat_deg", "48.1N"))
    msg = error_of(path)
    assert str(path) in msg and "line 7, column 'lat_deg'" in msg and "'48.1N'" in msg


def test_non_numeric_cell_mapped_name(tmp_path):
    df = flight().rename(columns={"alt_m": "ALT"})
    cmap = write_text(tmp_path, '[columns]\nalt_m = "ALT"\n', "m.toml")
    msg = error_of(write(tmp_path, edited(df, 0, "ALT", "FL350")), cmap)
    assert "line 2, column 'ALT'" in msg and "(alt_m)" in msg


def test_infinite_cell(tmp_path):
    msg = error_of(write(tmp_path, edited(flight(), 9, "alt_m", math.inf)))
    assert "line 11, column 'alt_m'" in msg and "not finite" in msg


def test_non_numeric_cell_in_ignored_column_is_fine(tmp_path):
    df = flight().assign(remark="ok")
    assert read_telemetry(write(tmp_path, df)).warnings == []


# ---------------------------------------------------------------------------------------------
# repairs and errors on the rows


def test_few_nan_rows_dropped_with_warning(tmp_path):
    df = flight(n=300)
    df.loc[[10, 200], "alt_m"] = np.nan
    df.loc[50, "vn_mps"] = np.nan
    path = write(tmp_path, df)
    tel = read_telemetry(path)
    assert len(tel) == 297 and 12 not in tel.line and 52 not in tel.line
    assert len(tel.warnings) == 1
    assert str(path) in tel.warnings[0] and "lines 12, 52, 202" in tel.warnings[0]


def test_many_nan_rows_are_an_error(tmp_path):
    df = flight(n=100)
    df.loc[[10, 11, 40], "lon_deg"] = np.nan
    msg = error_of(write(tmp_path, df))
    assert "column 'lon_deg'" in msg and "3 of 100 rows" in msg and "lines 12, 13, 42" in msg


def test_empty_optional_group_left_out(tmp_path):
    df = flight().assign(wx_dps=np.nan)
    tel = read_telemetry(write(tmp_path, df))
    assert tel.w_b is None and tel.f_b is not None
    assert len(tel.warnings) == 1 and "'wx_dps'" in tel.warnings[0]


def test_exact_duplicates_dropped_with_warning(tmp_path):
    df = flight()
    df = pd.concat([df.iloc[:5], df.iloc[4:5], df.iloc[5:]], ignore_index=True)
    path = write(tmp_path, df)
    tel = read_telemetry(path)
    assert len(tel) == 200 and 7 not in tel.line
    assert len(tel.warnings) == 1 and "line 7 (= line 6)" in tel.warnings[0]


def test_equal_time_different_values(tmp_path):
    df = flight()
    df.loc[6, "time_s"] = df.loc[5, "time_s"]
    msg = error_of(write(tmp_path, df))
    assert "lines 7 and 8" in msg and "same time" in msg and "sort" in msg


def test_time_going_backwards(tmp_path):
    df = flight()
    df.loc[[20, 21], "time_s"] = df.loc[[21, 20], "time_s"].to_numpy()
    path = write(tmp_path, df)
    msg = error_of(path)
    assert str(path) in msg and "lines 22 and 23" in msg and "backwards" in msg
    assert "sort the rows by time" in msg


def test_short_gap_warned(tmp_path):
    df = flight(n=400, dt=0.1)
    df = df.drop(index=range(100, 160)).reset_index(drop=True)  # 6.1 s, 61 median steps
    path = write(tmp_path, df)
    tel = read_telemetry(path)
    assert len(tel) == 340 and len(tel.warnings) == 1
    assert str(path) in tel.warnings[0] and "6.1 s after line 101" in tel.warnings[0]


def test_long_gap_is_an_error(tmp_path):
    df = flight().drop(index=range(50, 70)).reset_index(drop=True)
    msg = error_of(write(tmp_path, df))
    assert "between lines 51 and 52" in msg and "21 s" in msg and "Split the file" in msg


def test_single_sample(tmp_path):
    msg = error_of(write(tmp_path, flight(n=1)))
    assert "at least 2" in msg


# ---------------------------------------------------------------------------------------------
# physical checks


def test_latitude_out_of_range(tmp_path):
    msg = error_of(write(tmp_path, edited(flight(), 3, "lat_deg", 91.0)))
    assert "line 5, column 'lat_deg'" in msg and "91 deg" in msg and "[-90, 90]" in msg


def test_longitude_out_of_range(tmp_path):
    msg = error_of(write(tmp_path, edited(flight(), 8, "lon_deg", 360.0)))
    assert "line 10, column 'lon_deg'" in msg and "[-180, 360)" in msg


def test_pitch_out_of_range(tmp_path):
    msg = error_of(write(tmp_path, edited(flight(), 0, "pitch_deg", 95.0)))
    assert "line 2, column 'pitch_deg'" in msg


def test_positions_in_radians(tmp_path):
    df = flight()
    df = df.assign(lat_deg=np.radians(df.lat_deg), lon_deg=np.radians(df.lon_deg))
    path = write(tmp_path, df)
    msg = error_of(path)
    assert str(path) in msg and "column 'lat_deg'" in msg and "radians" in msg
    assert '[units] lat_deg = "rad"' in msg and "times as far as the velocity says" in msg
    # Without velocity the values alone decide; a declared unit is trusted.
    pos = df[["time_s", "lat_deg", "lon_deg", "alt_m"]]
    assert "radians" in error_of(write(tmp_path, pos, "pos.csv"))
    cmap = write_text(tmp_path, '[units]\nlat_deg = "deg"\nlon_deg = "deg"\n', "deg.toml")
    read_telemetry(tmp_path / "pos.csv", cmap)
    tel = read_telemetry(path, write_text(tmp_path, '[units]\nlat_deg = "rad"\nlon_deg = "rad"\n',
                                          "rad.toml"))  # fmt: skip
    np.testing.assert_allclose(tel.lat, np.radians(flight().lat_deg))


def test_real_degrees_near_null_island_pass_with_velocity(tmp_path):
    df = flight()
    df = df.assign(lat_deg=df.lat_deg - 47.0, lon_deg=df.lon_deg - 10.0)
    read_telemetry(write(tmp_path, df))


def test_heading_in_radians(tmp_path):
    df = flight()
    df = df.assign(heading_deg=np.radians(df.heading_deg))
    msg = error_of(write(tmp_path, df))
    assert "column 'heading_deg'" in msg and '[units] heading_deg = "rad"' in msg
    # The same without velocity: the track comes from the positions.
    msg = error_of(write(tmp_path, df.drop(columns=["vn_mps", "vu_mps", "ve_mps"]), "nov.csv"))
    assert "track over ground" in msg


def test_small_true_headings_are_not_radians(tmp_path):
    df = flight().assign(heading_deg=3.0)  # heading 3 deg against a track of 30..120 deg
    read_telemetry(write(tmp_path, df.drop(columns=["vn_mps", "vu_mps", "ve_mps"])))


def test_altitude_impossible(tmp_path):
    df = flight().assign(alt_m=flight().alt_m * 1000.0)  # millimetres
    msg = error_of(write(tmp_path, df))
    assert "line 2, column 'alt_m'" in msg and "1000000 m" in msg and "200 rows" in msg
    assert "unit of the height column" in msg


def test_speed_impossible(tmp_path):
    df = flight()
    df = df.assign(vn_mps=df.vn_mps * 20.0)
    msg = error_of(write(tmp_path, df))
    assert "line 2" in msg and "'vn_mps'" in msg and "2000 m/s" in msg


def test_specific_force_in_frd_not_declared(tmp_path):
    df = flight()
    f = frames.xyz2frd(df[["fx_mps2", "fy_mps2", "fz_mps2"]].to_numpy())
    df[["fx_mps2", "fy_mps2", "fz_mps2"]] = f
    msg = error_of(write(tmp_path, df))
    assert "column 'fy_mps2'" in msg and 'body = "frd"' in msg and "axis Z with sign -" in msg


def test_specific_force_in_g_not_declared(tmp_path):
    df = flight()
    df[["fx_mps2", "fy_mps2", "fz_mps2"]] /= STANDARD_GRAVITY
    msg = error_of(write(tmp_path, df))
    assert 'fx_mps2 = "g"' in msg


def test_rates_declared_wrongly(tmp_path):
    df = flight().assign(wz_dps=30.0)
    cmap = write_text(tmp_path, '[units]\nwx_dps = "rad/s"\nwy_dps = "rad/s"\nwz_dps = "rad/s"\n',
                      "rad.toml")  # fmt: skip
    msg = error_of(write(tmp_path, df), cmap)
    assert "line 2" in msg and "angular rate" in msg and "deg/s" in msg


def test_velocity_unit_mismatch_warned(tmp_path):
    df = flight()
    df[["vn_mps", "vu_mps", "ve_mps"]] /= KNOT  # knots written into m/s columns
    tel = read_telemetry(write(tmp_path, df))
    assert len(tel.warnings) == 2
    assert "0.51" in tel.warnings[0] and "kt vs m/s" in tel.warnings[0]
    assert "vertical velocity" in tel.warnings[1]


# ---------------------------------------------------------------------------------------------
# column maps


def test_shipped_maps_load():
    assert shipped_maps() == ["adsb", "recorder-frd"]
    frd = load_column_map("recorder-frd")
    assert frd.body == "frd" and frd.unit("alt_m") == "ft" and frd.scale == {"fz_mps2": -1.0}
    assert load_column_map(MAPS_DIR / "adsb.toml").names["alt_m"] == (
        "geoaltitude",
        "baroaltitude",
        "altitude",
    )
    assert load_column_map("adsb.toml").source == MAPS_DIR / "adsb.toml"


def test_unknown_map_name(tmp_path):
    with pytest.raises(InputError) as info:
        read_telemetry(write(tmp_path, flight()), "opensky")
    assert "opensky" in str(info.value) and "adsb, recorder-frd" in str(info.value)


@pytest.mark.parametrize(
    ("toml", "fragments"),
    [
        ("colums = {}\n", ["key 'colums'", "did you mean 'columns'"]),
        ('[columns]\nlatitude = "LAT"\n', ["key 'columns.latitude'", "not a canonical"]),
        ('[units]\nalt_m = "feet"\n', ["key 'units.alt_m'", "'feet'", "m, ft"]),
        ('[units]\nalt_m = "kt"\n', ["key 'units.alt_m'", "'kt' measures speed", "not length"]),
        ('[units]\ngs_mps = "m"\n', ["key 'units.gs_mps'", "'m' measures length", "not speed"]),
        ("[units]\nalt_m = 3\n", ["key 'units.alt_m'", "not a unit"]),
        ('[noise]\nposition = "nan m"\n', ["key 'noise.position'", "finite value above 0"]),
        ('[noise]\nposition = "0 m"\n', ["key 'noise.position'", "finite value above 0"]),
        ('[noise]\nposition = "3 m/s"\n', ["key 'noise.position'", "measures speed"]),
        ('[noise]\ncutoff = "3 m"\n', ["key 'noise.cutoff'", "measures length, not time"]),
        ('[frame]\nbody = "nwu"\n', ["key 'frame.body'", '"xyz" or "frd"']),
        ('[frame]\naxes = "frd"\n', ["key 'frame.axes'"]),
        ('[columns]\nvd_mps = "VD"\n', ["key 'columns.vd_mps'", 'velocity = "ned"']),
        ("[columns]\nalt_m = 3\n", ["key 'columns.alt_m'"]),
        ('[columns]\nalt_m = "A"\nlat_deg = "A"\n', ["mapped to both alt_m and lat_deg"]),
        ("[scale]\nfz_mps2 = 0\n", ["key 'scale.fz_mps2'"]),
        ('time_unit = "m"\n', ["key 'time_unit'", "measures length, not time"]),
        ('time_unit = "ms"\n[units]\ntime_s = "s"\n', ["contradicts"]),
        ("[columns\nalt_m = 'x'\n", ["line 1", "not valid TOML"]),
    ],
)
def test_bad_maps(tmp_path, toml, fragments):
    cmap = write_text(tmp_path, toml, "bad.toml")
    with pytest.raises(InputError) as info:
        load_column_map(cmap)
    msg = str(info.value)
    assert str(cmap) in msg
    for f in fragments:
        assert f in msg


def test_mapped_required_column_missing(tmp_path):
    path = write(tmp_path, flight())
    msg = error_of(path, "adsb")
    assert str(path) in msg and "time_s (mapped to 'time' by adsb.toml)" in msg
    assert "'geoaltitude' or 'baroaltitude'" in msg


def test_mapped_group_absent_is_a_warning(tmp_path):
    df = flight()[["time_s", "lat_deg", "lon_deg", "alt_m"]]
    cmap = write_text(tmp_path, '[columns]\npitch_deg = "PTCH"\n', "m.toml")
    tel = read_telemetry(write(tmp_path, df), cmap)
    assert tel.euler is None and len(tel.warnings) == 1 and "'PTCH'" in tel.warnings[0]


def test_canonical_names_documented():
    assert set(CANONICAL) >= {"time_s", "vd_mps", "gs_mps", "track_deg", "vs_mps"}


def test_canonical_file_read_with_a_map_by_mistake(tmp_path):
    msg = error_of(write(tmp_path, flight()), "adsb")
    assert "read it without --columns" in msg


def test_longitude_in_radians_when_only_latitude_declared(tmp_path):
    df = flight()
    df = df.assign(lat_deg=np.radians(df.lat_deg), lon_deg=np.radians(df.lon_deg))
    cmap = write_text(tmp_path, '[units]\nlat_deg = "rad"\n', "lat.toml")
    assert 'lon_deg = "rad"' in error_of(write(tmp_path, df), cmap)


def test_single_impossible_value_blames_the_row_not_the_unit(tmp_path):
    msg = error_of(write(tmp_path, edited(flight(n=300), 99, "fx_mps2", 1000.0)))
    assert "line 101, column 'fx_mps2'" in msg and "correct or delete" in msg
    assert "unit is probably wrong" not in msg


def test_heading_in_radians_while_stationary(tmp_path):
    n = 700  # a long record without track information: only the span of the values tells
    df = pd.DataFrame(
        {
            "time_s": np.arange(n, dtype=float),
            "lat_deg": 48.0,
            "lon_deg": 11.0,
            "alt_m": 500.0,
            "heading_deg": np.linspace(0.5, 2.0, n),
            "pitch_deg": 0.0,
            "roll_deg": 0.0,
        }
    )
    msg = error_of(write(tmp_path, df))
    assert "column 'heading_deg'" in msg and "86 deg if radians" in msg
    read_telemetry(write(tmp_path, df.iloc[:300], "short.csv"))  # too short to tell: accepted


def test_speed_beyond_any_aircraft_refused(tmp_path):
    df = flight()
    df.loc[5, "vn_mps"] = 3000.0  # one row, e.g. a value in ft/min that slipped into m/s
    msg = error_of(write(tmp_path, df))
    assert "the speed is 3000.6" in msg and "m/s, more than any aircraft flies (2000 m/s)." in msg
    assert "line 7, columns 'vn_mps', 'vu_mps', 've_mps'" in msg and "Only line 7" in msg
