"""The IMU + GNSS CSV (``--format imu-csv``, or a ``.csv`` whose header has ``gyro_x_radps``)
to a :class:`~ingest.rawlog.RawLog`: any logger's IMU and receiver, one file, one clock.

One CSV, each row an IMU sample, a GNSS fix, a reference sample, or several at once; a group is
read from a row when its first column has a value there, and then all of its columns must. Any
order of columns, extra columns ignored, rows of each kind in increasing time. A ``time_s`` in
unix seconds is UTC: the flight's start in UTC goes into the streams' metadata.

    ==================================================  ===========================================
    ``time_s``                                          s, any origin, the same clock for all
    ``gyro_x_radps``, ``gyro_y_radps``, ``gyro_z_radps``  rate samples, rad/s, body forward-right-
                                                        down (the IMU's own axes, as logged)
    ``accel_x_mps2``, ``accel_y_mps2``, ``accel_z_mps2``  specific force, m/s^2, forward-right-down
                                                        (about (0, 0, -9.8) level at rest)
    ``lat_deg``, ``lon_deg``, ``alt_m``                  GNSS fix, WGS-84, height above the
                                                        ellipsoid
    ``vn_mps``, ``ve_mps``, ``vd_mps``                   GNSS velocity north, east, down
    ``sigma_h_m``, ``sigma_v_m``, ``sigma_vel_mps``      optional GNSS 1-sigma (default 3 m,
                                                        5 m, 0.1 m/s)
    ``ref_lat_deg``, ``ref_lon_deg``, ``ref_alt_m``      optional reference position
    ``ref_vn_mps``, ``ref_ve_mps``, ``ref_vd_mps``       optional reference velocity
    ``ref_heading_deg``, ``ref_pitch_deg``,              optional reference attitude
    ``ref_roll_deg``
    ==================================================  ===========================================

The axes are converted by :mod:`ingest.frames` (body forward-right-down to ours, north-east-down
to north-up-east); attitude angles need no conversion.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.input_files import read_bytes
from ingest import frames
from ingest.rawlog import (
    DEFAULT_SIGMA_H_M,
    DEFAULT_SIGMA_V_M,
    DEFAULT_SIGMA_VEL_MPS,
    MIN_IMU_SAMPLES,
    ImuSamples,
    RawLog,
    gnss_arrays,
    is_unix_time,
    listing,
    quaternion_from_euler,
)

if TYPE_CHECKING:  # pandas is imported where a file is parsed: ulog imports this module
    import pandas as pd

GYRO = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
ACCEL = ("accel_x_mps2", "accel_y_mps2", "accel_z_mps2")
GNSS_POS = ("lat_deg", "lon_deg", "alt_m")
GNSS_VEL = ("vn_mps", "ve_mps", "vd_mps")
GNSS_SIGMA = ("sigma_h_m", "sigma_v_m", "sigma_vel_mps")
REF_POS = ("ref_lat_deg", "ref_lon_deg", "ref_alt_m")
REF_VEL = ("ref_vn_mps", "ref_ve_mps", "ref_vd_mps")
REF_ATT = ("ref_heading_deg", "ref_pitch_deg", "ref_roll_deg")
COLUMNS = ("time_s", *GYRO, *ACCEL, *GNSS_POS, *GNSS_VEL, *GNSS_SIGMA, *REF_POS, *REF_VEL,
           *REF_ATT)  # fmt: skip


def read_imu_csv(path: str | Path) -> RawLog:
    """Parse an IMU + GNSS CSV (see the module docstring) into :class:`RawLog`."""
    from ingest.csv_table import parse_csv

    path = Path(path)
    data = read_bytes(path, "the IMU + GNSS file")
    df, lines, _ = parse_csv(path, data)
    header = list(df.columns)
    required = ("time_s", *GYRO, *ACCEL)
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"the IMU + GNSS CSV lacks the column(s) {', '.join(missing)}; the header has "
            f"{listing(header)}.",
            "Name the columns time_s, gyro_x_radps ... (rad/s), accel_x_mps2 ... (m/s^2), "
            "lat_deg, lon_deg, alt_m, vn_mps, ve_mps, vd_mps as described in ingest/imu_csv.py; "
            "a telemetry CSV is read with --format telemetry.",
            path=path,
            where="line 1 (header)",
        )
    if not all(c in header for c in (*GNSS_POS, *GNSS_VEL)):
        absent = [c for c in (*GNSS_POS, *GNSS_VEL) if c not in header]
        raise InputError(
            f"the file has no GNSS at all: the column(s) {', '.join(absent)} are missing.",
            "The filter needs GNSS fixes to aid the IMU: add rows with lat_deg, lon_deg, alt_m, "
            "vn_mps, ve_mps, vd_mps at the receiver's rate.",
            path=path,
            where="line 1 (header)",
        )
    values = {c: _numbers(path, df, c, lines) for c in header if c in COLUMNS}
    warnings: list[str] = []

    def rows_of(group: tuple[str, ...], what: str) -> NDArray:
        if not all(c in values for c in group):
            return np.zeros(0, dtype=int)
        have = np.isfinite(values[group[0]])
        for c in group[1:]:
            lack = have & ~np.isfinite(values[c])
            if lack.any():
                k = int(np.flatnonzero(lack)[0])
                raise InputError(
                    f"a {what} row has {group[0]} but no {c} ({int(lack.sum())} rows in all).",
                    f"Give all of {', '.join(group)} on every {what} row.",
                    path=path,
                    where=f"line {lines[k]}, column '{c}'",
                )
        return np.flatnonzero(have)

    t = values["time_s"]
    blank_time = ~np.isfinite(t)
    if blank_time.all():
        raise InputError("the time column is empty.", "Fill time_s on every row.", path=path)
    imu = rows_of((*GYRO, *ACCEL), "IMU")
    imu = imu[~blank_time[imu]]
    _check_rows_increasing(path, t, imu, lines, "IMU")
    gnss = rows_of((*GNSS_POS, *GNSS_VEL), "GNSS")
    gnss = gnss[~blank_time[gnss]]
    if not gnss.size:
        raise InputError(
            "the file has no GNSS at all: no row has a value in lat_deg.",
            "Add the receiver's fixes as rows with lat_deg, lon_deg, alt_m, vn_mps, ve_mps, "
            "vd_mps.",
            path=path,
            where="column 'lat_deg'",
        )
    _check_rows_increasing(path, t, gnss, lines, "GNSS")
    gyro = np.column_stack([values[c][imu] for c in GYRO])
    accel = np.column_stack([values[c][imu] for c in ACCEL])
    sig = [
        values[c][gnss] if c in values else np.full(gnss.size, d)
        for c, d in zip(
            GNSS_SIGMA,
            (DEFAULT_SIGMA_H_M, DEFAULT_SIGMA_V_M, DEFAULT_SIGMA_VEL_MPS),
            strict=True,
        )
    ]
    fixes = gnss_arrays(
        path,
        f"lines {lines[gnss[0]]}-{lines[gnss[-1]]} (GNSS rows)",
        t[gnss],
        values["lat_deg"][gnss],
        values["lon_deg"][gnss],
        values["alt_m"][gnss],
        np.column_stack([values[c][gnss] for c in GNSS_VEL]),
        *sig,
    )
    ref_pos = ref_vel = ref_att = None
    info = {"position": None, "velocity": None, "attitude": None}
    rp = rows_of(REF_POS, "reference position")
    if rp.size:
        _check_rows_increasing(path, t, rp, lines, "reference position")
        ref_pos = (
            t[rp],
            np.radians(values["ref_lat_deg"][rp]),
            np.radians(values["ref_lon_deg"][rp]),
            values["ref_alt_m"][rp],
        )
        info["position"] = "ref_lat_deg, ref_lon_deg, ref_alt_m"
    rv = rows_of(REF_VEL, "reference velocity")
    if rv.size:
        _check_rows_increasing(path, t, rv, lines, "reference velocity")
        ref_vel = (t[rv], frames.ned2nhe(np.column_stack([values[c][rv] for c in REF_VEL])))
        info["velocity"] = "ref_vn_mps, ref_ve_mps, ref_vd_mps"
    ra = rows_of(REF_ATT, "reference attitude")
    if ra.size:
        _check_rows_increasing(path, t, ra, lines, "reference attitude")
        euler = np.radians(np.column_stack([values[c][ra] for c in REF_ATT]))
        ref_att = (t[ra], quaternion_from_euler(euler))
        info["attitude"] = "ref_heading_deg, ref_pitch_deg, ref_roll_deg"
    return RawLog(
        path,
        hashlib.sha256(data).hexdigest(),
        "imu-csv",
        ImuSamples(t[imu], frames.frd2xyz(gyro), False),
        ImuSamples(t[imu], frames.frd2xyz(accel), False),
        *fixes,
        ref_pos=ref_pos,
        ref_vel=ref_vel,
        ref_att=ref_att,
        # a clock in unix seconds is UTC itself
        utc_offset_s=0.0 if is_unix_time(t[imu]) else None,
        warnings=warnings,
        info={
            "imu": "gyro_*_radps, accel_*_mps2 (rate samples)",
            "gnss": {"topic": None, "height": "ellipsoid", "geoid_separation_m": None},
            "reference": info,
            "baro": None,
        },
    )


def _numbers(path: Path, df: pd.DataFrame, column: str, lines: NDArray) -> NDArray:
    """A column as float, empty cells NaN; a cell that is not a number is an error."""
    import pandas as pd

    s = df[column]
    if not pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s):
        text = s.astype(object).where(s.notna(), "").astype(str).str.strip()
        num = pd.to_numeric(text.where(text != ""), errors="coerce")
        bad = np.flatnonzero((num.isna() & (text != "")).to_numpy())
        if bad.size:
            raise InputError(
                f"the cell {text.iloc[bad[0]]!r} in column '{column}' is not a number"
                + (f" ({bad.size} such cells)." if bad.size > 1 else "."),
                "Cells hold plain numbers with a '.' decimal point, or nothing.",
                path=path,
                where=f"line {lines[bad[0]]}, column '{column}'",
            )
        s = num
    values = s.to_numpy(dtype=float)
    inf = np.flatnonzero(np.isinf(values))
    if inf.size:
        raise InputError(
            f"the cell in column '{column}' is not finite.",
            "Leave a missing value empty.",
            path=path,
            where=f"line {lines[inf[0]]}, column '{column}'",
        )
    return values


def _check_rows_increasing(path: Path, t: NDArray, rows: NDArray, lines: NDArray, what: str):
    if rows.size < (MIN_IMU_SAMPLES if what == "IMU" else 1):
        raise InputError(
            f"there are only {rows.size} {what} rows; a replay needs at least {MIN_IMU_SAMPLES}.",
            "Give the IMU samples at their own rate, one row each.",
            path=path,
        )
    bad = np.flatnonzero(np.diff(t[rows]) <= 0)
    if bad.size:
        a, b = lines[rows[bad[0]]], lines[rows[bad[0] + 1]]
        raise InputError(
            f"the time of the {what} rows does not increase ({t[rows[bad[0]]]:.10g} s at line "
            f"{a}, then {t[rows[bad[0] + 1]]:.10g} s at line {b}).",
            f"Sort the {what} rows by time and remove repeated samples.",
            path=path,
            where=f"lines {a} and {b}",
        )
