"""Flight telemetry CSV reader: the canonical columns, :class:`Telemetry`, :func:`read_telemetry`.

Canonical CSV
-------------
One header row naming the columns, any column order, one row per sample, ``,`` (or ``;`` or
tab, detected from the header) between cells, ``.`` as decimal point, UTF-8 (a BOM is fine).
Columns that are not read are carried along in :attr:`Telemetry.rows` and otherwise ignored.

==================================  =======  ==============================================
column                              unit     meaning
==================================  =======  ==============================================
``time_s``                          s        sample time, strictly increasing, any origin
``lat_deg``, ``lon_deg``            deg      WGS-84 latitude, longitude
``alt_m``                           m        height above the WGS-84 ellipsoid
``vn_mps``, ``vu_mps``, ``ve_mps``  m/s      ground velocity north, up, east (optional)
``heading_deg``, ``pitch_deg``,     deg      true heading, pitch nose up +, roll right
``roll_deg``                                 wing down + (optional)
``fx_mps2``, ``fy_mps2``,           m/s^2    specific force on body X fwd, Y up, Z right;
``fz_mps2``                                  (0, +9.8, 0) level at rest (optional)
``wx_dps``, ``wy_dps``, ``wz_dps``  deg/s    absolute angular rate, body axes (optional)
==================================  =======  ==============================================

Time and position are required. Each optional group is read when all three of its columns are
present; a partial group is an error. A column map may also give, instead of the velocity
components, ``gs_mps`` (ground speed), ``track_deg`` (true track) and ``vs_mps`` (vertical speed,
up +), or with ``[frame] velocity = "ned"`` the down component ``vd_mps`` instead of ``vu_mps``.

Column maps (``--columns MAP.toml``, or a shipped map): :mod:`ingest.column_map`. The CSV
table (parsing, one aircraft of several): :mod:`ingest.csv_table`; its columns, cells, rows and
time: :mod:`ingest.telemetry_csv`. The physical plausibility checks of the values read, with their
thresholds: :mod:`ingest.telemetry_checks`.

Validation
----------
Errors (:class:`foundation.errors.InputError`, one paragraph naming the file, the line or column,
what is wrong and how to fix it): empty file, header only, a header naming a column twice,
a row with more cells than the header, missing required column, partial group, a cell that is
not a number (or is infinite) in a column that is read, more than 1 % of the rows incomplete,
equal times with different values, time going backwards, a gap longer than 10 x the median step
and longer than 10 s, fewer than two samples; and the values no aircraft gives or that betray a
wrong unit, which :mod:`ingest.telemetry_checks` lists.

Repairs, each reported in :attr:`Telemetry.warnings`: blank lines are skipped (silently); an
optional group with a column that is entirely empty is left out; rows with empty or NaN cells
in the columns that are read are dropped when they are at most 1 % of the rows; rows identical
to an earlier row in every column that is read are dropped; gaps longer than 10 x the median
step but at most 10 s are kept (later stages interpolate across them); the second choice of a
list of alternative column names is used. Longitude is wrapped to (-180, 180], roll to
(-180, 180] and heading to [0, 360) silently. The positions are compared with the velocity, and
the height with the vertical velocity (:mod:`ingest.telemetry_checks`): a disagreement is a
warning.

Two more repairs are asked for by ``replay`` (keywords of :func:`read_telemetry`): with
``sort=True`` rows at most 10 s late (an earlier line has a later time) are sorted into place
with a warning naming them, while a larger step back (a clock reset, two records joined) stays
an error; with ``split=True`` a gap longer than 10 s is not an error but a segment break
(:attr:`Telemetry.breaks`, used by :mod:`ingest.segments`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.input_files import read_bytes
from fusion.rotation import wrap_2pi, wrap_pi
from ingest import frames
from ingest.column_map import (
    ANGULAR_RATE,
    ATTITUDE,
    CANONICAL,
    GROUND_TRACK,
    REQUIRED,
    SPECIFIC_FORCE,
    VELOCITY_NED,
    VELOCITY_NUE,
    ColumnMap,
    load_column_map,
)
from ingest.csv_table import blank_rows, read_table
from ingest.telemetry_checks import (
    ANGLE_EPS,
    MAX_RATE_RPS,
    MAX_SPEED_MPS,
    _check_heading_unit,
    _check_magnitude,
    _check_position,
    _check_specific_force,
    _check_units_against_positions,
)
from ingest.telemetry_csv import _Reader


@dataclass
class Telemetry:
    """Telemetry samples in the project's units and axes (see :mod:`fusion`).

    Attributes
    ----------
    source : Path
        The CSV file read.
    sha256 : str
        SHA-256 of the file's bytes, hex.
    t : (n,) float, s
        Time relative to the first kept sample (``t[0] == 0``), strictly increasing.
    t0 : float, s
        The first kept sample's time on the file's time scale (e.g. unix seconds), in seconds.
    lat, lon : (n,) float, rad
        WGS-84 latitude; longitude wrapped to (-pi, pi].
    h : (n,) float, m
        Height above the WGS-84 ellipsoid.
    v_n : (n, 3) float, m/s, or None
        Ground velocity on (N, H, E).
    euler : (n, 3) float, rad, or None
        (heading, pitch, roll) = (psi, theta, gamma); heading in [0, 2 pi), roll in (-pi, pi].
    f_b : (n, 3) float, m/s^2, or None
        Specific force on body axes (X fwd, Y up, Z right).
    w_b : (n, 3) float, rad/s, or None
        Absolute angular rate on body axes.
    rows : dict[str, (n,) float ndarray]
        Every numeric column of the kept rows as read: the file's names and units (provenance).
    line : (n,) int
        The 1-based line of the CSV file each kept sample comes from (the header is line 1).
    warnings : list[str]
        The repairs made, one sentence each, naming the file and the lines.
    noise : dict[str, float]
        The samples' 1-sigma noise and the smoothing cut-off declared by the column map's
        ``[noise]`` section (SI: ``position`` m, ``velocity`` m/s, ``attitude`` rad,
        ``cutoff`` s); empty for the defaults of :class:`ingest.trajectory.FitSettings`.
    breaks : (b,) int
        Indices ``k`` where a new segment starts: a gap too long to bridge lies between samples
        ``k - 1`` and ``k``. Empty unless read with ``split=True`` (see
        :mod:`ingest.segments`).
    """

    source: Path
    sha256: str
    t: NDArray
    t0: float
    lat: NDArray
    lon: NDArray
    h: NDArray
    v_n: NDArray | None
    euler: NDArray | None
    f_b: NDArray | None
    w_b: NDArray | None
    rows: dict[str, NDArray]
    line: NDArray
    warnings: list[str] = field(default_factory=list)
    breaks: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    noise: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])


def read_telemetry(
    path: str | Path,
    columns: str | Path | None = None,
    *,
    sort: bool = False,
    split: bool = False,
    aircraft: str | None = None,
) -> Telemetry:
    """Read a telemetry CSV into project units and axes, checking it on the way.

    Parameters
    ----------
    path : str or Path
        The CSV file (canonical columns, or any columns described by ``columns``).
    columns : str or Path, optional
        A column map: the path of a TOML file or the name of a shipped map (``"adsb"``,
        ``"recorder-frd"``). None reads canonical column names and units.
    sort : bool
        Put rows that are at most ``LATE_MAX_S`` late back in time order (with a warning
        naming them) instead of rejecting the time going backwards; a larger step back stays
        an error. ``replay`` reads with True.
    split : bool
        Accept gaps longer than ``GAP_MAX_S``: they are returned in ``Telemetry.breaks`` for
        :func:`ingest.segments.split_segments` instead of being an error. ``replay`` reads with
        True.
    aircraft : str, optional
        In a file of several aircraft (``AIRCRAFT_COLUMNS``: several icao24 addresses or
        callsigns), the one to keep (either, case-insensitive); without it such a file is
        refused with the list of aircraft (:func:`ingest.csv_table.one_aircraft`).

    Returns
    -------
    Telemetry
        The kept samples; repairs are listed in ``warnings``.

    Raises
    ------
    InputError
        For every problem the module docstring (and :mod:`ingest.telemetry_checks`') lists as an
        error; the message names the file, the line or column, what is wrong and how to fix it.
    """
    path = Path(path)
    cmap = load_column_map(columns) if columns is not None else ColumnMap()
    data = read_bytes(path, "the telemetry file")
    sha256 = hashlib.sha256(data).hexdigest()
    table, lines = read_table(path, data, aircraft)
    r = _Reader(path, cmap, table, lines)

    blank = blank_rows(table)
    if blank.all():
        raise InputError(
            "the file has a header but no data rows.",
            "Export the telemetry again with one row per sample below the header.",
            path=path,
            where="line 2",
        )
    r.resolve()
    groups = r.groups()
    r.to_numbers(list(REQUIRED) + [m for g in groups.values() for m in g])

    # Blank lines are not samples: they are skipped without a word, as any CSV reader does.
    keep = r.drop_incomplete(~blank, groups)
    used = list(REQUIRED) + [m for g in groups.values() for m in g]
    keep = r.drop_duplicates(keep, used)
    if sort:
        keep = r.sort_by_time(keep)  # row indices in time order from here on

    lines = lines[keep]

    def value(canon: str) -> NDArray:
        return r.values(canon)[keep] * cmap.factor(canon)

    def raw(canon: str) -> NDArray:
        return r.values(canon)[keep]

    t_raw = raw("time_s")
    t = (t_raw - t_raw[0]) * cmap.factor("time_s")
    breaks = r.check_time(t, t_raw, lines, split=split)
    t0 = float(t_raw[0] * cmap.factor("time_s"))

    lat, lon, h = value("lat_deg"), value("lon_deg"), value("alt_m")
    _check_position(r, lat, lon, h, lines, raw)

    v_n = None
    if "velocity" in groups:
        if groups["velocity"] == GROUND_TRACK:
            gs, track, vs = (value(c) for c in GROUND_TRACK)
            v_n = np.column_stack([gs * np.cos(track), vs, gs * np.sin(track)])
        elif groups["velocity"] == VELOCITY_NED:
            v_n = frames.ned2nhe(np.column_stack([value(c) for c in VELOCITY_NED]))
        else:
            v_n = np.column_stack([value(c) for c in VELOCITY_NUE])
        speeds = [c for c in groups["velocity"] if CANONICAL[c].dimension == "speed"]
        _check_magnitude(
            r,
            np.linalg.norm(v_n, axis=1),
            MAX_SPEED_MPS,
            lines,
            "speed",
            "m/s",
            ", ".join(sorted({cmap.unit(c) for c in speeds})),
            "any aircraft flies",
            "The unit of the velocity columns is probably wrong: declare it in the "
            "column map's [units] (m/s, kt, ft/min).",
            "columns " + ", ".join(f"'{r.file_col[c]}'" for c in groups["velocity"]),
        )

    _check_units_against_positions(r, t, lat, lon, h, v_n, raw)

    euler = None
    if "attitude" in groups:
        psi, theta, gamma = (value(c) for c in ATTITUDE)
        r.refuse_outside(
            "pitch_deg",
            np.abs(theta) > np.pi / 2 + ANGLE_EPS,
            lines,
            raw("pitch_deg"),
            "pitch",
            "[-90, 90] deg",
            "Check the unit of the pitch column and that it is the pitch (nose up +).",
        )
        _check_heading_unit(r, t, lat, lon, h, v_n, raw("heading_deg"))
        euler = np.column_stack([wrap_2pi(psi), theta, wrap_pi(gamma)])

    f_b = w_b = None
    if "specific force" in groups:
        f_b = np.column_stack([value(c) for c in SPECIFIC_FORCE])
        f_b = frames.frd2xyz(f_b) if cmap.body == "frd" else f_b
        _check_specific_force(r, f_b, lines)
    if "angular rate" in groups:
        w_b = np.column_stack([value(c) for c in ANGULAR_RATE])
        w_b = frames.frd2xyz(w_b) if cmap.body == "frd" else w_b
        _check_magnitude(
            r,
            np.linalg.norm(w_b, axis=1),
            MAX_RATE_RPS,
            lines,
            "angular rate",
            "rad/s",
            ", ".join(sorted({cmap.unit(c) for c in ANGULAR_RATE})),
            "an aircraft turns",
            'The unit is probably wrong: declare [units] wx_dps = "deg/s" (and wy_dps, '
            "wz_dps) in the column map.",
            r.col("wx_dps"),
        )

    rows = {name: values[keep] for name, values in table.items() if values.dtype == np.float64}
    return Telemetry(
        source=path,
        sha256=sha256,
        t=t,
        t0=t0,
        lat=lat,
        lon=wrap_pi(lon),
        h=h,
        v_n=v_n,
        euler=euler,
        f_b=f_b,
        w_b=w_b,
        rows=rows,
        line=lines.astype(np.int64),
        warnings=r.warnings,
        breaks=breaks,
        noise=dict(cmap.noise),
    )
