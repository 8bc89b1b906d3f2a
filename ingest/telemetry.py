"""Flight telemetry CSV reader: canonical columns, column maps for real exports, validation.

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

Column maps (``--columns MAP.toml``, or a shipped map): :mod:`ingest.column_map`.

Validation
----------
Errors (:class:`foundation.errors.InputError`, one paragraph naming the file, the line or column,
what is wrong and how to fix it): empty file, header only, a header naming a column twice,
a row with more cells than the header, missing required column, partial group, a cell that is
not a number (or is infinite) in a column that is read, more than 1 % of the rows incomplete,
equal times with different values, time going backwards, a gap longer than 10 x the median step
and longer than 10 s, fewer than two samples, latitude outside [-90, 90], longitude outside
[-180, 360), pitch outside [-90, 90], degrees that look like radians, height outside
[-1 km, 100 km], speed above 2000 m/s, specific force above 20 g or a median vertical specific
force outside [0.5 g, 2 g], angular rate above 10 rad/s.

Repairs, each reported in :attr:`Telemetry.warnings`: blank lines are skipped (silently); an
optional group with a column that is entirely empty is left out; rows with empty or NaN cells
in the columns that are read are dropped when they are at most 1 % of the rows; rows identical
to an earlier row in every column that is read are dropped; gaps longer than 10 x the median
step but at most 10 s are kept (later stages interpolate across them); the second choice of a
list of alternative column names is used. Longitude is wrapped to (-180, 180], roll to
(-180, 180] and heading to [0, 360) silently. The positions are compared with the velocity, and
the height with the vertical velocity: a disagreement by more than a factor 1.5 (a unit wrong
somewhere) is a warning.

Two more repairs are asked for by ``replay`` (keywords of :func:`read_telemetry`): with
``sort=True`` rows at most 10 s late (an earlier line has a later time) are sorted into place
with a warning naming them, while a larger step back (a clock reset, two records joined) stays
an error; with ``split=True`` a gap longer than 10 s is not an error but a segment break
(:attr:`Telemetry.breaks`, used by :mod:`ingest.segments`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.units import STANDARD_GRAVITY
from fusion import earth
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
    _suggest,
    load_column_map,
    shipped_maps,
)

# Validation thresholds. Each one separates "plausible flight data" from "a unit or a column is
# wrong" with a wide margin, so that they fire on mistakes and not on unusual flights.
NAN_DROP_FRACTION = 0.01  # incomplete rows dropped with a warning up to this share, else error
GAP_FACTOR = 10.0  # a step longer than this many median steps is a gap
GAP_MAX_S = 10.0  # s; a gap longer than this is not bridged (error, or a segment break)
LATE_MAX_S = GAP_MAX_S  # s; a row later than this behind an earlier one is a clock jump, not late
MIN_SAMPLES = 2  # the fewest samples that make a trajectory (a time step at least)
MAX_HEIGHT_M = 100e3  # m; the Karman line: no aircraft flies there
MIN_HEIGHT_M = -1e3  # m; below the Dead Sea (-430 m) plus the geoid's deepest dip (-106 m)
MAX_SPEED_MPS = 2000.0  # m/s; about Mach 6, beyond any aircraft
MAX_SPECIFIC_FORCE = 20.0 * STANDARD_GRAVITY  # m/s^2; twice a fighter's structural limit
UP_FORCE_RANGE = (0.5 * STANDARD_GRAVITY, 2.0 * STANDARD_GRAVITY)  # median f_y of a flight
G_READ_AS_MPS2 = (0.5, 2.0)  # m/s^2: a median |f| here is about 1 g quoted in g, read as m/s^2
MAX_RATE_RPS = 10.0  # rad/s; 570 deg/s, beyond the roll rate of aerobatic aircraft
ANGLE_EPS = 1e-9  # rad; slack on range limits for the rounding of the deg -> rad factor
MOVING_SPEED_MPS = 30.0  # m/s; above taxi speed the position noise is small against a step
MIN_MOVING_STEPS = 10  # moving steps needed before positions are compared with velocity
MIN_PATH_M = 5e3  # m; distance flown needed before positions are compared with velocity
RATIO_TOLERANCE = 1.5  # positions vs velocity: wind or crab never explain more than this
UNIT_RATIO_REFUSED = 20.0  # ... beyond this factor, with a sample step outside the next line's
TELEMETRY_STEP_S = (0.01, 60.0)  # range, the time is in another unit (ms read as s: 1000)
RADIAN_PATH_RATIO = 0.1  # path / integral of speed below this: positions are radians (1/57)
MIN_CLIMB_M = 300.0  # m of integrated vertical speed before height is compared with it
HEADING_AGREES = math.radians(30.0)  # heading vs track: crab and magnetic variation stay inside
HEADING_DISAGREES = math.radians(45.0)  # ... and a heading read in the wrong unit lands outside
LONG_RECORD_S = 600.0  # s; without track information "radian" headings need this long a record
MIN_TURN_RAD = 1.0  # rad; span of the heading values that counts as turning in that case
LIST_LINES = 10  # line numbers listed in a message before "... (N in all)"
LIST_COLUMNS = 40  # column names listed in a message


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


# ----------------------------------------------------------------------------------------------
# small helpers for messages


def _quote_list(items: list[str] | tuple[str, ...], limit: int = LIST_COLUMNS) -> str:
    shown = ", ".join(f"'{s}'" for s in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def _lines_text(lines: NDArray | list[int], limit: int = LIST_LINES) -> str:
    lines = [int(x) for x in lines]
    word = "line" if len(lines) == 1 else "lines"
    shown = ", ".join(str(x) for x in lines[:limit])
    more = f", ... ({len(lines)} in all)" if len(lines) > limit else ""
    return f"{word} {shown}{more}"


def _fmt(x: float) -> str:
    return f"{x:.10g}"


# ----------------------------------------------------------------------------------------------
# CSV parsing


def _parse_csv(path: Path, data: bytes) -> tuple[pd.DataFrame, NDArray, str]:
    """The table (all cells as pandas infers them), each row's file line, the delimiter."""
    empty_fix = (
        "Export the telemetry again: the reader needs a header row naming the columns "
        "(time_s, lat_deg, lon_deg, alt_m, ...) and one row per sample."
    )
    if not data.strip():
        raise InputError("the file is empty.", empty_fix, path=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"the file is not UTF-8 text (byte {exc.start} cannot be decoded); "
            "it may be a spreadsheet or a binary log rather than a CSV export.",
            "Export it as CSV (UTF-8).",
            path=path,
        ) from None
    # One line-end convention (classic Mac CR, Windows CRLF), so that pandas, the csv module and
    # the line numbers in messages agree on what a line is.
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    header = text.split("\n", 1)[0]
    # The delimiter is the candidate found most often in the header (European exports use ';').
    sep = max((",", ";", "\t"), key=header.count)
    sep = sep if header.count(sep) else ","
    names = [n.strip() for n in next(csv.reader([header], delimiter=sep))]
    if all(_is_number(n) for n in names):
        raise InputError(
            "the first line holds numbers, not column names: the file has no header row.",
            "Add a header row naming the columns (time_s, lat_deg, lon_deg, alt_m, ...) as line 1.",
            path=path,
            where="line 1",
        )
    seen: dict[str, int] = {}
    for i, n in enumerate(names, start=1):
        if n and n in seen:
            raise InputError(
                f"the header names column '{n}' twice (columns {seen[n]} and {i}).",
                "Rename or remove one of them.",
                path=path,
                where="line 1",
            )
        seen[n] = i
    try:
        # low_memory=False: one pass, so a stray text cell gives our message, not a DtypeWarning
        df = pd.read_csv(io.StringIO(text), sep=sep, skip_blank_lines=False, low_memory=False)
    except pd.errors.ParserError as exc:
        m = re.search(r"line (\d+)", str(exc))
        detail = re.sub(r"^.*error: ", "", str(exc).strip(), flags=re.IGNORECASE)
        raise InputError(
            f"a row has more cells than the header has columns ({detail}).",
            "Remove the extra cells, or name the missing columns in the header (line 1).",
            path=path,
            where=f"line {m[1]}" if m else None,
        ) from None
    except pd.errors.EmptyDataError:
        raise InputError("the file is empty.", empty_fix, path=path) from None
    df.columns = [str(c).strip() for c in df.columns]

    # Row i is line i + 2 unless a quoted cell spans lines; then count with the csv module.
    n_lines = text.count("\n") + (0 if text.endswith("\n") else 1)
    if n_lines == len(df) + 1:
        lines = np.arange(2, len(df) + 2)
    else:
        reader = csv.reader(io.StringIO(text), delimiter=sep)
        starts, prev = [], 1
        try:
            next(reader)
            prev = reader.line_num
            for _ in reader:
                starts.append(prev + 1)
                prev = reader.line_num
        except csv.Error as exc:
            raise InputError(
                f"the file's quoting cannot be read ({exc}).",
                'Export it again as plain CSV: quotes (") only around whole cells.',
                path=path,
                where=f"line {prev + 1}",
            ) from None
        lines = np.asarray(starts[: len(df)], dtype=int)
        if len(lines) < len(df):  # csv and pandas disagree (stray quotes): count plainly
            lines = np.arange(2, len(df) + 2)
    return df, lines, sep


def _empty_cells(df: pd.DataFrame) -> pd.DataFrame:
    """True where a cell is missing: NaN, empty or only white space."""
    empty = df.isna()
    for c in df.columns:
        if not pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c]):
            empty[c] = empty[c] | (df[c].astype(str).str.strip() == "")
    return empty


# ----------------------------------------------------------------------------------------------
# the reader


class _Reader:
    """One read: the file, its table and the decisions taken so far (kept together so that
    every message can name the file, the lines and the column the way the file spells it)."""

    def __init__(self, path: Path, cmap: ColumnMap, df: pd.DataFrame, lines: NDArray) -> None:
        self.path, self.cmap, self.df, self.lines = path, cmap, df, lines
        self.warnings: list[str] = []
        self.file_col: dict[str, str] = {}  # canonical -> the file's column
        self.missing_mapped: dict[str, tuple[str, ...]] = {}

    # -- messages

    def col(self, canonical: str) -> str:
        fname = self.file_col.get(canonical, canonical)
        return f"column '{fname}'" + (f" ({canonical})" if fname != canonical else "")

    def error(self, what: str, fix: str, where: str | None = None) -> InputError:
        return InputError(what, fix, path=self.path, where=where)

    def warn(self, text: str) -> None:
        self.warnings.append(f"{self.path}: {text}")

    def map_hint(self) -> str:
        shipped = ", ".join(shipped_maps())
        return f"--columns MAP.toml (shipped maps: {shipped})"

    # -- columns

    def resolve(self) -> None:
        found = list(self.df.columns)
        claimed = {a for alts in self.cmap.names.values() for a in alts}
        for canon in self.cmap.canonical_names():
            if canon in self.cmap.names:
                alts = self.cmap.names[canon]
                hit = next((a for a in alts if a in found), None)
                if hit is None:
                    self.missing_mapped[canon] = alts
                    continue
                self.file_col[canon] = hit
                if hit != alts[0]:
                    tried = " or ".join(f"'{a}'" for a in alts[: alts.index(hit)])
                    self.warn(f"no column {tried}; {canon} is read from '{hit}' instead.")
            elif canon in found and canon not in claimed:
                self.file_col[canon] = canon

        missing = [c for c in REQUIRED if c not in self.file_col]
        if missing:
            self.raise_missing(missing, found)

    def raise_missing(self, missing: list[str], found: list[str]) -> None:
        parts = []
        for c in missing:
            if c in self.missing_mapped:
                alts = " or ".join(f"'{a}'" for a in self.missing_mapped[c])
                src = self.cmap.source.name if self.cmap.source else "the map"
                parts.append(f"{c} (mapped to {alts} by {src})")
            else:
                parts.append(c + _suggest(c, found))
        verb = "is" if len(missing) == 1 else "are"
        what = f"the required column{'s' if len(missing) > 1 else ''} {', '.join(parts)} {verb}"
        what += f" missing; the header has {_quote_list(found)}."
        if self.cmap.source is not None and all(c in found for c in REQUIRED):
            raise self.error(
                what,
                "The file already has the canonical column names: read it without --columns.",
                where="line 1 (header)",
            )
        raise self.error(
            what,
            "Name the columns time_s, lat_deg, lon_deg, alt_m (and optionally vn_mps, vu_mps, "
            "ve_mps, heading_deg, pitch_deg, roll_deg, fx_mps2..., wx_dps...), or describe the "
            f"file's own names and units with {self.map_hint()}.",
            where="line 1 (header)",
        )

    def group(self, name: str, members: tuple[str, ...]) -> tuple[str, ...] | None:
        """The group's canonical names when all are present, None when none is; else error."""
        present = [m for m in members if m in self.file_col]
        if len(present) == len(members):
            return members
        if present:
            absent = []
            for m in members:
                if m in self.file_col:
                    continue
                alts = self.missing_mapped.get(m)
                label = m + (
                    " (or vd_mps)" if m == "vu_mps" and self.cmap.velocity == "ned" else ""
                )
                absent.append(label + (f" (mapped to '{alts[0]}')" if alts else ""))
            have = ", ".join(self.col(m) for m in present)
            raise self.error(
                f"the {name} group is incomplete: {have} "
                f"{'is' if len(present) == 1 else 'are'} given but {', '.join(absent)} "
                f"{'is' if len(absent) == 1 else 'are'} missing.",
                "Give all three columns of the group or none of them: rename the columns, or "
                "map them under [columns] in a column map (--columns MAP.toml).",
                where="line 1 (header)",
            )
        mapped = [m for m in members if m in self.missing_mapped]
        if mapped:
            names = _quote_list([self.missing_mapped[m][0] for m in mapped])
            self.warn(
                f"the column map names {names} for {name} but the file has none; "
                f"{name} is not read."
            )
        return None

    def groups(self) -> dict[str, tuple[str, ...]]:
        out: dict[str, tuple[str, ...]] = {}
        if "vu_mps" in self.file_col and "vd_mps" in self.file_col:
            raise self.error(
                f"both {self.col('vu_mps')} and {self.col('vd_mps')} are given.",
                "Give the vertical velocity once: up (vu_mps) or down (vd_mps).",
                where="line 1 (header)",
            )
        components = VELOCITY_NED if "vd_mps" in self.file_col else VELOCITY_NUE
        if any(c in self.file_col for c in components):
            velocity = self.group("velocity", components)
            if any(c in self.file_col for c in GROUND_TRACK):
                self.warn(
                    "the velocity is read from its components; the ground speed, track and "
                    "vertical speed columns are ignored."
                )
        else:
            velocity = self.group("velocity", GROUND_TRACK)
            if velocity is None:
                self.group("velocity", components)  # only to warn of mapped, absent columns
        if velocity:
            out["velocity"] = velocity
        for name, members in (
            ("attitude", ATTITUDE),
            ("specific force", SPECIFIC_FORCE),
            ("angular rate", ANGULAR_RATE),
        ):
            got = self.group(name, members)
            if got:
                out[name] = got
        return out

    # -- cells

    def to_numbers(self, used: list[str]) -> None:
        """Turn the read columns into float; a cell that is not a number is an error."""
        for canon in used:
            fname = self.file_col[canon]
            s = self.df[fname]
            if pd.api.types.is_bool_dtype(s):
                s = s.astype(object).astype(str)
            if not pd.api.types.is_numeric_dtype(s):
                text = s.astype(object).where(s.notna(), "").astype(str).str.strip()
                num = pd.to_numeric(text.where(text != ""), errors="coerce")
                bad = np.flatnonzero((num.isna() & (text != "")).to_numpy())
                if bad.size:
                    more = (
                        f" ({bad.size - 1} more cells of it are not numbers)"
                        if bad.size > 1
                        else ""
                    )
                    raise self.error(
                        f"the cell {text.iloc[bad[0]]!r} in {self.col(canon)} is not a "
                        f"number{more}.",
                        "The columns that are read must hold plain numbers with a '.' decimal "
                        "point (an empty cell for a missing value); correct or delete the row.",
                        where=f"line {self.lines[bad[0]]}, column '{fname}'",
                    )
                s = num
            values = s.to_numpy(dtype=float)
            inf = np.flatnonzero(np.isinf(values))
            if inf.size:
                raise self.error(
                    f"the cell {_fmt(values[inf[0]])} in {self.col(canon)} is not finite.",
                    "Leave the cell empty for a missing value, or correct or delete the row.",
                    where=f"line {self.lines[inf[0]]}, column '{fname}'",
                )
            self.df[fname] = values

    def drop_incomplete(self, keep: NDArray, groups: dict[str, tuple[str, ...]]) -> NDArray:
        """Leave out empty optional groups; drop the few rows with NaN in the read columns."""
        for name, members in list(groups.items()):
            empty = [m for m in members if not np.isfinite(self.values(m)[keep]).any()]
            if empty:
                del groups[name]
                self.warn(
                    f"{', '.join(self.col(m) for m in empty)} "
                    f"{'is' if len(empty) == 1 else 'are'} empty; {name} is not read."
                )
        used = list(REQUIRED) + [m for g in groups.values() for m in g]
        nan = np.column_stack([np.isnan(self.values(c)) for c in used]) & keep[:, None]
        bad_rows = nan.any(axis=1)
        n_rows, n_bad = int(keep.sum()), int(bad_rows.sum())
        if not n_bad:
            return keep
        if n_bad <= NAN_DROP_FRACTION * n_rows:
            self.warn(
                f"dropped {n_bad} row(s) with empty or NaN cells in the columns that are "
                f"read: {_lines_text(self.lines[bad_rows])}."
            )
            return keep & ~bad_rows
        per_col = nan.sum(axis=0)
        worst = int(np.argmax(per_col))
        canon = used[worst]
        optional = canon not in REQUIRED
        raise self.error(
            f"{n_bad} of {n_rows} rows ({100.0 * n_bad / n_rows:.1f} %) have empty or NaN cells "
            f"in the columns that are read, {per_col[worst]} of them in {self.col(canon)} "
            f"(first at {_lines_text(self.lines[nan[:, worst]])}).",
            f"Up to {100 * NAN_DROP_FRACTION:g} % of the rows may be incomplete (they are "
            "dropped with a warning): fill the gaps or remove those rows"
            + (", or leave the group out (remove or un-map its columns)." if optional else "."),
            where=self.col(canon),
        )

    def values(self, canonical: str) -> NDArray:
        return self.df[self.file_col[canonical]].to_numpy(dtype=float)

    def drop_duplicates(self, keep: NDArray, used: list[str]) -> NDArray:
        idx = np.flatnonzero(keep)
        sub = self.df.iloc[idx][[self.file_col[c] for c in used]]
        dup = sub.duplicated(keep="first").to_numpy()
        if not dup.any():
            return keep
        codes = sub.groupby(list(sub.columns), sort=False).ngroup().to_numpy()
        _, first = np.unique(codes, return_index=True)
        original = idx[first[codes]]
        pairs = [
            f"line {self.lines[i]} (= line {self.lines[o]})"
            for i, o in zip(idx[dup], original[dup], strict=True)
        ]
        shown = ", ".join(pairs[:LIST_LINES])
        more = f", ... ({len(pairs)} in all)" if len(pairs) > LIST_LINES else ""
        self.warn(
            f"dropped {len(pairs)} row(s) identical to an earlier row in every column that "
            f"is read: {shown}{more}."
        )
        out = keep.copy()
        out[idx[dup]] = False
        return out

    # -- time

    def sort_by_time(self, keep: NDArray) -> NDArray:
        """The kept rows in time order: rows at most ``LATE_MAX_S`` late are moved to their
        place with a warning naming them; a larger step back is an error (a clock reset or two
        records joined, which sorting would interleave). Returns row indices."""
        idx = np.flatnonzero(keep)
        t_raw = self.values("time_s")[idx]
        factor = self.cmap.factor("time_s")
        # A row is late when an earlier line already had a later time.
        ahead = np.maximum.accumulate(t_raw)
        late = np.flatnonzero(t_raw < ahead)
        if not late.size:
            return idx
        lateness = (ahead[late] - t_raw[late]) * factor
        worst = int(np.argmax(lateness))
        if lateness[worst] > LATE_MAX_S:
            k = int(late[worst])
            j = int(np.flatnonzero(t_raw[:k] == ahead[k])[0])
            unit = self.cmap.unit("time_s")
            a, b = self.lines[idx[j]], self.lines[idx[k]]
            raise self.error(
                f"the time in {self.col('time_s')} goes back by {_fmt(lateness[worst])} s "
                f"({_fmt(t_raw[j])} {unit} at line {a}, then {_fmt(t_raw[k])} {unit} at line "
                f"{b}), more than the {LATE_MAX_S:g} s a late row can be: this looks like a "
                "clock reset or two records joined together, which sorting would interleave.",
                f"Split the file before line {b} and replay the pieces separately, or fix the "
                f"time column; rows at most {LATE_MAX_S:g} s late are sorted automatically.",
                where=f"lines {a} and {b}",
            )
        order = np.argsort(t_raw, kind="stable")
        shown = ", ".join(
            f"line {self.lines[idx[k]]} ({_fmt(t_raw[k])} after {_fmt(ahead[k])})"
            for k in late[:LIST_LINES]
        )
        more = f", ... ({late.size} in all)" if late.size > LIST_LINES else ""
        self.warn(
            f"sorted {late.size} row(s) that come after rows with a later time in "
            f"{self.col('time_s')}: {shown}{more}."
        )
        return idx[order]

    def check_time(
        self, t: NDArray, t_raw: NDArray, lines: NDArray, split: bool = False
    ) -> NDArray:
        """Strictly increasing, no long gaps; ``t`` in s, ``t_raw`` as in the file.

        With ``split`` a gap too long to bridge is not an error: the indices of the samples
        after such gaps are returned (segment starts), else an empty array."""
        col = self.col("time_s")
        if t.size < MIN_SAMPLES:
            raise self.error(
                f"only {t.size} usable sample(s) remain; a trajectory needs at least "
                f"{MIN_SAMPLES}.",
                "Check the warnings above and the contents of the file.",
            )
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0.0)
        if bad.size:
            k = bad[0]
            a, b = lines[k], lines[k + 1]
            unit = self.cmap.unit("time_s")
            if dt[k] == 0.0:
                what = f"two rows with different values have the same time in {col}"
            else:
                what = f"the time goes backwards in {col}"
            more = f"; {bad.size} such steps in all" if bad.size > 1 else ""
            raise self.error(
                f"{what} ({_fmt(t_raw[k])} {unit} at line {a}, then {_fmt(t_raw[k + 1])} "
                f"{unit} at line {b}{more}).",
                "The time must increase strictly: sort the rows by time and remove the "
                "repeated samples (or fix the export).",
                where=f"lines {a} and {b}",
            )
        step = float(np.median(dt))
        gap = np.flatnonzero(dt > GAP_FACTOR * step)
        breaks = np.zeros(0, dtype=np.int64)
        if not gap.size:
            return breaks
        long = gap[dt[gap] > GAP_MAX_S]
        if long.size and split:
            # ingest.segments splits here and says so; only the bridged gaps are reported below
            breaks = (long + 1).astype(np.int64)
            gap = gap[dt[gap] <= GAP_MAX_S]
            if not gap.size:
                return breaks
        elif long.size:
            k = long[0]
            more = f" ({long.size} such gaps in all)" if long.size > 1 else ""
            raise self.error(
                f"{col} jumps by {_fmt(dt[k])} s between lines {lines[k]} and {lines[k + 1]}, "
                f"more than {GAP_FACTOR:g} x the median step ({_fmt(step)} s) and more than "
                f"{GAP_MAX_S:g} s{more}; the motion across so long a gap is unknown and is not "
                "interpolated.",
                "Split the file at the gap and replay the pieces as separate recordings.",
                where=f"lines {lines[k]} and {lines[k + 1]}",
            )
        listing = ", ".join(f"{_fmt(dt[k])} s after line {lines[k]}" for k in gap[:LIST_LINES]) + (
            f", ... ({gap.size} in all)" if gap.size > LIST_LINES else ""
        )
        self.warn(
            f"{gap.size} gap(s) longer than {GAP_FACTOR:g} x the median step "
            f"({_fmt(step)} s): {listing}; later stages interpolate across them."
        )
        return breaks

    # -- physics

    def first_bad(self, canon: str, bad: NDArray, lines: NDArray, raw: NDArray) -> tuple:
        k = int(np.flatnonzero(bad)[0])
        more = f" ({int(bad.sum())} rows in all)" if bad.sum() > 1 else ""
        value = f"{_fmt(raw[k])} {self.cmap.unit(canon)}"
        return k, value, more, f"line {lines[k]}, column '{self.file_col[canon]}'"


def _converted(units: str, si: str) -> str:
    """Say where a value quoted in SI came from, e.g. " (converted from kt)"; "" if SI."""
    return "" if units == si else f" (converted from {units})"


def _unit_or_rows(bad: NDArray, lines: NDArray, unit_fix: str) -> str:
    """The fix for impossible values: a wrong unit when many rows have them, else bad rows."""
    if bad.sum() > NAN_DROP_FRACTION * bad.size:
        return unit_fix
    which = _lines_text(lines[bad])
    return (
        f"Only {which} {'has' if bad.sum() == 1 else 'have'} such values, so they look corrupt "
        "rather than in a wrong unit: correct or delete those rows."
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _steps(t: NDArray, lat: NDArray, lon: NDArray, h: NDArray):
    """North and east displacement of each step (m, local flat-Earth) and its duration (s)."""
    m, n = earth.principal_radii(lat[:-1])
    d_n = np.diff(lat) * (m + h[:-1])
    d_e = wrap_pi(np.diff(lon)) * (n + h[:-1]) * np.cos(lat[:-1])
    return d_n, d_e, np.diff(t)


def _bridged(dt: NDArray) -> NDArray:
    """The steps that are not segment breaks (see :meth:`_Reader.check_time`)."""
    if not dt.size:
        return np.ones(0, bool)
    return ~((dt > GAP_FACTOR * float(np.median(dt))) & (dt > GAP_MAX_S))


def _path_ratio(t, lat, lon, h, v_n) -> tuple[float, float] | None:
    """Distance between the positions / distance the velocity accounts for, over the moving
    steps, and that distance (m); None when the record moves too little to tell.

    Sums, not per-step ratios: ADS-B positions are often repeated and then jump, which sums
    forgive."""
    d_n, d_e, dt = _steps(t, lat, lon, h)
    speed = np.hypot(v_n[:, 0], v_n[:, 2])
    mean = 0.5 * (speed[:-1] + speed[1:])
    # a step across a gap too long to bridge (a segment break) says nothing about the units
    moving = (mean > MOVING_SPEED_MPS) & _bridged(dt)
    flown = float(np.sum(mean[moving] * dt[moving]))
    if moving.sum() < MIN_MOVING_STEPS or flown < MIN_PATH_M:
        return None
    return float(np.sum(np.hypot(d_n, d_e)[moving])) / flown, flown


def _track(t, lat, lon, h, v_n) -> tuple[NDArray, NDArray]:
    """Track over ground (rad) and the sample it belongs to, where the aircraft moves."""
    if v_n is not None:
        speed = np.hypot(v_n[:, 0], v_n[:, 2])
        idx = np.flatnonzero(speed > MOVING_SPEED_MPS)
        return np.arctan2(v_n[idx, 2], v_n[idx, 0]), idx
    d_n, d_e, dt = _steps(t, lat, lon, h)
    idx = np.flatnonzero(np.hypot(d_n, d_e) > MOVING_SPEED_MPS * dt)
    return np.arctan2(d_e[idx], d_n[idx]), idx


def _median_angle_diff(a: NDArray, b: NDArray) -> float:
    return float(np.median(np.abs(wrap_pi(a - b))))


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
        refused with the list of aircraft (:func:`one_aircraft`).

    Returns
    -------
    Telemetry
        The kept samples; repairs are listed in ``warnings``.

    Raises
    ------
    InputError
        For every problem the module docstring lists as an error; the message names the file,
        the line or column, what is wrong and how to fix it.
    """
    path = Path(path)
    cmap = load_column_map(columns) if columns is not None else ColumnMap()
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(
            "the telemetry file does not exist.", "Check the path and the name.", path=path
        ) from None
    except OSError as exc:
        raise InputError(
            f"the telemetry file cannot be read ({exc.strerror}).",
            "Check that it is a readable file.",
            path=path,
        ) from None
    sha256 = hashlib.sha256(data).hexdigest()
    df, lines, _ = _parse_csv(path, data)
    df, lines = one_aircraft(path, df, lines, aircraft)
    r = _Reader(path, cmap, df, lines)

    blank = _empty_cells(df).all(axis=1).to_numpy()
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
        bad = np.abs(theta) > np.pi / 2 + ANGLE_EPS
        if bad.any():
            k, val, more, where = r.first_bad("pitch_deg", bad, lines, raw("pitch_deg"))
            raise r.error(
                f"the pitch {val} is outside [-90, 90] deg{more}.",
                "Check the unit of the pitch column and that it is the pitch (nose up +).",
                where=where,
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

    rows = {
        name: df[name].to_numpy(dtype=float)[keep]
        for name in df.columns
        if pd.api.types.is_numeric_dtype(df[name]) and not pd.api.types.is_bool_dtype(df[name])
    }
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


def _check_position(r: _Reader, lat, lon, h, lines: NDArray, raw) -> None:
    """Latitude, longitude and height within the ranges an aircraft can be in."""
    bad = np.abs(lat) > np.pi / 2 + ANGLE_EPS
    if bad.any():
        k, val, more, where = r.first_bad("lat_deg", bad, lines, raw("lat_deg"))
        raise r.error(
            f"the latitude {val} is outside [-90, 90] deg{more}.",
            "Check that the latitude and longitude columns are not swapped and that their "
            "unit is right ([units] lat_deg in the column map).",
            where=where,
        )
    bad = (lon < -np.pi - ANGLE_EPS) | (lon >= 2.0 * np.pi - ANGLE_EPS)
    if bad.any():
        k, val, more, where = r.first_bad("lon_deg", bad, lines, raw("lon_deg"))
        raise r.error(
            f"the longitude {val} is outside [-180, 360) deg{more}.",
            "Check the longitude column and its unit ([units] lon_deg in the column map).",
            where=where,
        )
    bad = (h > MAX_HEIGHT_M) | (h < MIN_HEIGHT_M)
    if bad.any():
        k, val, more, where = r.first_bad("alt_m", bad, lines, raw("alt_m"))
        conv = f" ({_fmt(h[k])} m)" if r.cmap.unit("alt_m") != "m" else ""
        raise r.error(
            f"the height {val}{conv} is outside the "
            f"[{MIN_HEIGHT_M / 1e3:g}, {MAX_HEIGHT_M / 1e3:g}] km any aircraft flies in{more}.",
            _unit_or_rows(
                bad,
                lines,
                "The unit of the height column is probably wrong: declare it in the column "
                'map\'s [units] (alt_m = "m" or "ft").',
            ),
            where=where,
        )


def _check_units_against_positions(r: _Reader, t, lat, lon, h, v_n, raw) -> None:
    """Degrees that are radians; positions, height and velocity that disagree by a unit."""
    cmap = r.cmap
    # Only the columns whose degrees are implied by their canonical name are suspects; a unit
    # the map declares is trusted (that is how a real flight near 0 N 0 E is confirmed).
    suspects = [c for c in ("lat_deg", "lon_deg") if c not in cmap.units]
    ratio = _path_ratio(t, lat, lon, h, v_n) if v_n is not None else None
    if suspects and all(np.all(np.abs(raw(c)) <= np.pi) for c in suspects):
        # Read as degrees these all lie in a patch of the Gulf of Guinea. Decisive on top: the
        # other coordinate declared in radians, or positions that move 57 times too little.
        partner = {"lat_deg": "lon_deg", "lon_deg": "lat_deg"}
        other_rad = len(suspects) == 1 and cmap.unit(partner[suspects[0]]) == "rad"
        if other_rad or ratio is None or ratio[0] < RADIAN_PATH_RATIO:
            if other_rad:
                why = " while the other coordinate is declared in radians"
            elif ratio is not None:
                why = (
                    f" and the positions move only {ratio[0]:.3f} times as far as the velocity says"
                )
            else:
                why = ""
            ranges = " and ".join(
                f"{'latitude' if c == 'lat_deg' else 'longitude'} "
                f"({_fmt(raw(c).min())} to {_fmt(raw(c).max())})"
                for c in suspects
            )
            declare = " and ".join(f'{c} = "rad"' for c in suspects)
            confirm = " and ".join(f'{c} = "deg"' for c in suspects)
            raise r.error(
                f"every {ranges} lies within +-pi{why}: these look like radians, not the "
                "degrees they are read as.",
                f"If they are radians, declare [units] {declare} in a column map (--columns "
                f"MAP.toml); if they really are degrees near 0 N 0 E, declare [units] {confirm} "
                "there to confirm it.",
                where=" and ".join(r.col(c) for c in suspects),
            )
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    if (
        ratio is not None
        and not 1.0 / UNIT_RATIO_REFUSED <= ratio[0] <= UNIT_RATIO_REFUSED
        and not TELEMETRY_STEP_S[0] <= step <= TELEMETRY_STEP_S[1]
    ):
        # Not a warning: a replay of a record in ms read as s would last 1000 times as long
        # (an 83 h replay of 5 min, 4 GB of MCAP), and no recorder samples every 1000 s.
        raise r.error(
            f"the samples are {step:.3g} s apart and the positions move {ratio[0]:.3g} times "
            "as far as the velocity says: the time is in another unit than it is read in "
            "(1000 or 0.001 means ms vs s).",
            'Declare the unit of the time column in [units] of a column map, e.g. time_s = "ms" '
            "(--columns MAP.toml).",
            where=r.col("time_s"),
        )
    if ratio is not None and not 1.0 / RATIO_TOLERANCE <= ratio[0] <= RATIO_TOLERANCE:
        r.warn(
            f"the positions move {ratio[0]:.3g} times as far as the velocity says (over "
            f"{ratio[1] / 1e3:.0f} km flown faster than {MOVING_SPEED_MPS:g} m/s): a unit is "
            "probably wrong (1.94 or 0.51 means kt vs m/s, 1000 or 0.001 s vs ms): check "
            "[units] of the time, position and velocity columns."
        )
    if v_n is not None:
        dt = np.diff(t)
        vdt = np.where(_bridged(dt), 0.5 * (v_n[:-1, 1] + v_n[1:, 1]) * dt, 0.0)
        if np.sum(np.abs(vdt)) >= MIN_CLIMB_M:
            # Least squares through the origin: height noise does not bias it, unlike a ratio.
            slope = float(np.sum(np.diff(h) * vdt) / np.sum(vdt * vdt))
            if not 1.0 / RATIO_TOLERANCE <= slope <= RATIO_TOLERANCE:
                r.warn(
                    f"the height changes {slope:.3g} times as much as the vertical velocity "
                    "says: a unit is probably wrong (3.28 or 0.305 means ft vs m, 197 or "
                    "0.0051 ft/min vs m/s): check [units] of alt_m and the vertical velocity."
                )


def _check_heading_unit(r: _Reader, t, lat, lon, h, v_n, psi_raw: NDArray) -> None:
    """A heading read as degrees whose values all fit within a turn's worth of radians."""
    if "heading_deg" in r.cmap.units or r.cmap.unit("heading_deg") != "deg":
        return
    if not np.all((psi_raw >= -np.pi) & (psi_raw <= 2.0 * np.pi)):
        return
    track, idx = _track(t, lat, lon, h, v_n)
    if idx.size >= MIN_MOVING_STEPS:
        as_deg = _median_angle_diff(np.radians(psi_raw[idx]), track)
        as_rad = _median_angle_diff(psi_raw[idx], track)
        radians = as_rad < HEADING_AGREES and as_deg > HEADING_DISAGREES
        why = (
            f"; read as radians they follow the track over ground (median difference "
            f"{math.degrees(as_rad):.0f} deg against {math.degrees(as_deg):.0f} deg as degrees)"
        )
    else:
        span = float(np.ptp(psi_raw))
        radians = t[-1] >= LONG_RECORD_S and span > MIN_TURN_RAD
        why = (
            f" over {t[-1]:.0f} s, spanning {span:.3g} (a turn of "
            f"{math.degrees(span):.0f} deg if radians, {span:.3g} deg if degrees)"
        )
    if radians:
        raise r.error(
            f"every heading lies between {_fmt(psi_raw.min())} and {_fmt(psi_raw.max())}"
            f"{why}: these look like radians, not the degrees they are read as.",
            'Declare [units] heading_deg = "rad" (and pitch_deg, roll_deg if they are radians '
            "too) in a column map (--columns MAP.toml); if they really are degrees, declare "
            '[units] heading_deg = "deg" there to confirm it.',
            where=r.col("heading_deg"),
        )


def _check_magnitude(
    r, norm: NDArray, limit: float, lines: NDArray, what: str, unit: str, units: str,
    beyond: str, hint: str, where: str,
) -> None:  # fmt: skip
    """Refuse rows whose ``what`` (``norm``, SI ``unit``) is beyond what an aircraft does
    (``limit``): most often a wrong unit (``units``, as declared); ``where`` names the columns."""
    bad = norm > limit
    if not bad.any():
        return
    k = int(np.flatnonzero(bad)[0])
    raise r.error(
        f"the {what} is {_fmt(norm[k])} {unit}{_converted(units, unit)}, more than {beyond} "
        f"({limit:g} {unit})" + (f" ({int(bad.sum())} rows in all)." if bad.sum() > 1 else "."),
        _unit_or_rows(bad, lines, hint),
        where=f"line {lines[k]}, {where}",
    )


def _check_specific_force(r: _Reader, f_b: NDArray, lines: NDArray) -> None:
    g = STANDARD_GRAVITY
    mag = np.linalg.norm(f_b, axis=1)
    unit_set = {r.cmap.unit(c) for c in SPECIFIC_FORCE}
    units = ", ".join(sorted(unit_set))
    bad = mag > MAX_SPECIFIC_FORCE
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise r.error(
            f"the specific force is {_fmt(mag[k])} m/s^2{_converted(units, 'm/s^2')}, more "
            f"than {MAX_SPECIFIC_FORCE / g:g} g"
            + (f" ({int(bad.sum())} rows in all)." if bad.sum() > 1 else "."),
            _unit_or_rows(
                bad,
                lines,
                'The unit is probably wrong: declare [units] fx_mps2 = "g" or "m/s^2" (and '
                "fy_mps2, fz_mps2) in the column map.",
            ),
            where=f"line {lines[k]}, {r.col('fx_mps2')}",
        )
    med = np.median(f_b, axis=0)
    med_mag = float(np.median(mag))
    low, high = UP_FORCE_RANGE
    if low <= med[1] <= high:
        return
    if G_READ_AS_MPS2[0] <= med_mag <= G_READ_AS_MPS2[1] and "g" not in unit_set:
        hint = 'it looks like units of g: declare [units] fx_mps2 = "g" (and fy_mps2, fz_mps2).'
    elif low <= med_mag <= high:
        axis = int(np.argmax(np.abs(med)))
        hint = (
            f"gravity shows on body axis {'XYZ'[axis]} with sign {'+-'[int(med[axis] < 0)]}, "
            "so the axes are not ours (X forward, Y up, Z right): for forward-right-down "
            'columns declare [frame] body = "frd"; for a channel of opposite sign (a load '
            "factor, +1 g at rest, is up-positive) use [scale] ... = -1.0."
        )
    elif med_mag < low:
        hint = (
            "gravity seems to be removed (an acceleration rather than a specific force) or the "
            "unit is wrong; the reader needs what accelerometers measure."
        )
    else:
        hint = "the unit is probably wrong (m/s^2 or g)."
    raise r.error(
        f"the median specific force on the up axis Y is {_fmt(med[1])} m/s^2 (median magnitude "
        f"{_fmt(med_mag)} m/s^2), where flight gives about +{g:.2f} m/s^2.",
        f"Check the specific-force columns: {hint}",
        where=", ".join(r.col(c) for c in SPECIFIC_FORCE),
    )


#: columns naming the aircraft of a row (ADS-B, OpenSky, traffic), in the order asked
AIRCRAFT_COLUMNS = ("icao24", "callsign")


def one_aircraft(
    path: Path, df: pd.DataFrame, lines: NDArray, aircraft: str | None
) -> tuple[pd.DataFrame, NDArray]:
    """The rows of one aircraft: all rows when the file names one (or none), those of
    ``aircraft`` (an icao24 or a callsign, case-insensitive) when it names several; a file of
    several aircraft without ``aircraft`` is refused with their list."""
    named = {c.lower(): c for c in df.columns if c.lower() in AIRCRAFT_COLUMNS}
    ids = {
        key: df[col].astype("string").str.strip().str.lower()
        for key in AIRCRAFT_COLUMNS
        if (col := named.get(key)) is not None
    }
    found = {key: sorted(v.dropna().unique()) for key, v in ids.items()}
    if aircraft is None:
        several = {k: v for k, v in found.items() if len(v) > 1}
        if not several:
            return df, lines
        key, values = next(iter(several.items()))
        listed = ", ".join(f"{v} ({int((ids[key] == v).sum())} rows)" for v in values[:LIST_LINES])
        more = f" ... ({len(values)} in all)" if len(values) > LIST_LINES else ""
        raise InputError(
            f"the file holds {len(values)} aircraft by its '{named[key]}' column: {listed}{more}.",
            "Name the one to replay (the aircraft option, icao24 or callsign) or keep its rows "
            "only.",
            path=path,
        )
    want = aircraft.strip().lower()
    keep = np.zeros(len(df), dtype=bool)
    for v in ids.values():
        keep |= (v == want).fillna(False).to_numpy(dtype=bool)
    if not keep.any():
        listed = "; ".join(f"{named[k]}: {', '.join(v[:LIST_LINES])}" for k, v in found.items())
        raise InputError(
            f"no rows of the aircraft {aircraft!r} ({listed or 'no icao24 or callsign column'}).",
            "Give one of the listed icao24 addresses or callsigns.",
            path=path,
        )
    return df[keep].reset_index(drop=True), lines[keep]
