"""The table of a telemetry CSV: parsing it, and reading its columns, cells, rows and time.

:func:`_header` decodes the file (UTF-8, a BOM, any line ends), finds the delimiter and checks
the header; :func:`read_table` gives the columns and each row's line in the file, reading a
table of plain numbers with numpy and any other with pandas (:func:`_parse_csv`, which
:mod:`ingest.imu_csv` parses with too); :func:`one_aircraft` keeps the rows of one aircraft of a
file naming several (ADS-B);
:class:`_Reader` resolves the columns through the column map, turns the cells read into numbers,
leaves out empty groups, drops incomplete and duplicate rows, sorts late rows into place and
checks the time for steps back and gaps, and words every message (the file, the line, the
column as the file spells it). The thresholds of those errors and repairs are here; the errors
and repairs themselves are listed in :mod:`ingest.telemetry`, which calls this module.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from foundation.arrow import settle_arrow_without_pandas
from foundation.errors import InputError
from ingest.column_map import (
    ANGULAR_RATE,
    ATTITUDE,
    GROUND_TRACK,
    REQUIRED,
    SPECIFIC_FORCE,
    VELOCITY_NED,
    VELOCITY_NUE,
    ColumnMap,
    _suggest,
    shipped_maps,
)

# pandas is imported by the functions that parse a table, not here: the limits and messages of
# this module are also read on paths that never parse a CSV (replay run on a cached MCAP, ULog
# reading), where pandas alone would add most of a second of start-up
if TYPE_CHECKING:
    import pandas as pd

# Thresholds of the table's repairs and errors, and how much of a list a message shows.
NAN_DROP_FRACTION = 0.01  # incomplete rows dropped with a warning up to this share, else error
GAP_FACTOR = 10.0  # a step longer than this many median steps is a gap
GAP_MAX_S = 10.0  # s; a gap longer than this is not bridged (error, or a segment break)
LATE_MAX_S = GAP_MAX_S  # s; a row later than this behind an earlier one is a clock jump, not late
MIN_SAMPLES = 2  # the fewest samples that make a trajectory (a time step at least)
LIST_LINES = 10  # line numbers listed in a message before "... (N in all)"
LIST_COLUMNS = 40  # column names listed in a message


_EMPTY_FIX = (
    "Export the telemetry again: the reader needs a header row naming the columns "
    "(time_s, lat_deg, lon_deg, alt_m, ...) and one row per sample."
)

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


def _header(path: Path, data: bytes) -> tuple[str, str, list[str]]:
    """The file's text (one line end), its delimiter and the header's column names; a file with
    no text, no UTF-8, no header or a name given twice is refused here."""
    if not data.strip():
        raise InputError("the file is empty.", _EMPTY_FIX, path=path)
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
    return text, sep, names


def _parse_csv(path: Path, data: bytes) -> tuple[pd.DataFrame, NDArray, str]:
    """The table (all cells as pandas infers them), each row's file line, the delimiter."""
    text, sep, _ = _header(path, data)
    df, lines = _pandas_table(path, text, sep)
    return df, lines, sep


def _pandas_table(path: Path, text: str, sep: str) -> tuple[pd.DataFrame, NDArray]:
    """The table of :func:`_header`'s ``text`` as pandas infers its cells, each row's line."""
    import pandas as pd

    try:
        # low_memory=False: one pass, so a stray text cell gives our message, not a DtypeWarning;
        # UTF-8 bytes, which the parser reads in place (a text buffer costs it a copy of the
        # file: 72 against 39 MB for a 12 MB file)
        df = pd.read_csv(
            io.BytesIO(text.encode("utf-8")), sep=sep, skip_blank_lines=False, low_memory=False
        )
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
        raise InputError("the file is empty.", _EMPTY_FIX, path=path) from None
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
    return df, lines


#: what a cell of a plain numeric table is made of (with the delimiter and the line end)
_PLAIN_CHARACTERS = "0123456789.+-eE"


def read_table(
    path: Path, data: bytes, aircraft: str | None = None
) -> tuple[dict[str, NDArray], NDArray]:
    """The columns of a telemetry file by name (float64 where numeric, bool, or the cells as
    objects) and each row's line; the rows of one aircraft (:func:`one_aircraft`).

    A table of plain numbers only (every cell a decimal number, no quotes, no blank line, one
    aircraft) is read with numpy, as pandas would read it, bit for bit (``tests/test_telemetry``
    compares them): pandas' import is a quarter of a second of every run from a CSV. Any other
    table is pandas', with its inference of the cells and its messages."""
    text, sep, names = _header(path, data)
    plain = None if aircraft is not None else _plain_numbers(text, sep, names)
    if plain is not None:
        return plain, np.arange(2, len(next(iter(plain.values()))) + 2)
    import pandas as pd

    df, lines = _pandas_table(path, text, sep)
    df, lines = one_aircraft(path, df, lines, aircraft)
    columns = {}
    for name in df.columns:
        s = df[name]
        if pd.api.types.is_bool_dtype(s):
            columns[name] = s.to_numpy(dtype=bool)
        elif pd.api.types.is_numeric_dtype(s):
            columns[name] = s.to_numpy(dtype=float)
        else:
            columns[name] = s.to_numpy(dtype=object)
    return columns, lines


def _plain_numbers(text: str, sep: str, names: list[str]) -> dict[str, NDArray] | None:
    """The columns of ``text`` when it is a table of plain numbers, else None.

    Parsed by pyarrow's CSV reader (rerun's dependency, loaded by every run; 50 ns a cell on
    two threads), as pandas reads such a table: a column of integers as integers (``-0`` is 0),
    any other as correctly rounded floats (pandas' parser rounds them so)."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    if not all(names) or any(n.lower() in AIRCRAFT_COLUMNS for n in names):
        return None
    body = text.partition("\n")[2]
    if not body.strip() or body.translate(str.maketrans("", "", _PLAIN_CHARACTERS + sep + "\n")):
        return None
    # pyarrow reads "+5" as a float, pandas as an integer: a '+' but an exponent's is left
    if body.count("+") != body.count("e+") + body.count("E+"):
        return None
    settle_arrow_without_pandas()  # else pyarrow's reader imports it, to look for it
    try:
        table = pa_csv.read_csv(
            io.BytesIO(body.encode("ascii")),
            read_options=pa_csv.ReadOptions(column_names=names),
            parse_options=pa_csv.ParseOptions(delimiter=sep, ignore_empty_lines=False),
        )
    except pa.ArrowInvalid:
        return None  # a row of another length, a column whose type changes down the file
    columns = {}
    for name, column in zip(names, table.columns, strict=True):
        if column.null_count or column.type not in (pa.int64(), pa.float64()):
            return None  # an empty cell or a blank line (nulls), "1-2", a date: pandas decides
        values = column.to_numpy().astype(np.float64)
        if column.type == pa.float64() and np.any(np.abs(values) >= 2.0**63):
            return None  # perhaps an integer beyond int64, which pandas keeps as text
        columns[name] = values
    return columns


def blank_rows(columns: dict[str, NDArray]) -> NDArray:
    """True for a row whose every cell is missing: NaN, empty or only white space."""
    blank = None
    for values in columns.values():
        if values.dtype == np.float64:
            empty = np.isnan(values)
        elif values.dtype == bool:
            empty = np.zeros(len(values), dtype=bool)
        else:  # cells of a table pandas read
            import pandas as pd

            cells = pd.Series(values)
            empty = (cells.isna() | (cells.astype(str).str.strip() == "")).to_numpy()
        blank = empty if blank is None else blank & empty
    return blank if blank is not None else np.zeros(0, dtype=bool)


# ----------------------------------------------------------------------------------------------
# the reader


class _Reader:
    """One read: the file, its table and the decisions taken so far (kept together so that
    every message can name the file, the lines and the column the way the file spells it)."""

    def __init__(
        self, path: Path, cmap: ColumnMap, columns: dict[str, NDArray], lines: NDArray
    ) -> None:
        self.path, self.cmap, self.columns, self.lines = path, cmap, columns, lines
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
        found = list(self.columns)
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
            values = self.columns[fname]
            if values.dtype != np.float64:  # cells of a table pandas read
                values = self.numbers_of_cells(canon, fname, values)
            inf = np.flatnonzero(np.isinf(values))
            if inf.size:
                raise self.error(
                    f"the cell {_fmt(values[inf[0]])} in {self.col(canon)} is not finite.",
                    "Leave the cell empty for a missing value, or correct or delete the row.",
                    where=f"line {self.lines[inf[0]]}, column '{fname}'",
                )
            self.columns[fname] = values

    def numbers_of_cells(self, canon: str, fname: str, cells: NDArray) -> NDArray:
        """The numbers of a column of bool or text cells; a cell that is not one is an error."""
        import pandas as pd

        s = pd.Series(cells)
        if pd.api.types.is_bool_dtype(s):
            s = s.astype(object).astype(str)
        if not pd.api.types.is_numeric_dtype(s):
            text = s.astype(object).where(s.notna(), "").astype(str).str.strip()
            num = pd.to_numeric(text.where(text != ""), errors="coerce")
            bad = np.flatnonzero((num.isna() & (text != "")).to_numpy())
            if bad.size:
                more = f" ({bad.size - 1} more cells of it are not numbers)" if bad.size > 1 else ""
                raise self.error(
                    f"the cell {text.iloc[bad[0]]!r} in {self.col(canon)} is not a number{more}.",
                    "The columns that are read must hold plain numbers with a '.' decimal "
                    "point (an empty cell for a missing value); correct or delete the row.",
                    where=f"line {self.lines[bad[0]]}, column '{fname}'",
                )
            s = num
        return s.to_numpy(dtype=float)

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
        return np.asarray(self.columns[self.file_col[canonical]], dtype=float)

    def drop_duplicates(self, keep: NDArray, used: list[str]) -> NDArray:
        """Drop the kept rows equal to an earlier kept row in every column of ``used`` (which
        hold no NaN in kept rows: :meth:`drop_incomplete`); 0 and -0 are equal, as in pandas."""
        idx = np.flatnonzero(keep)
        rows = np.column_stack([self.values(c)[idx] for c in used]) + 0.0  # -0 -> 0
        _, first, codes = np.unique(rows, axis=0, return_index=True, return_inverse=True)
        original_pos = first[codes.reshape(-1)]  # the first row equal to each
        dup = original_pos != np.arange(len(idx))
        if not dup.any():
            return keep
        original = idx[original_pos]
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

    def refuse_outside(
        self, canon: str, bad: NDArray, lines: NDArray, raw: NDArray, name: str, span: str, fix: str
    ) -> None:
        """Raise for the first row of column ``canon`` where ``bad`` holds: "the ``name``
        <value as written> is outside ``span``" (``"latitude"``, ``"[-90, 90] deg"``)."""
        if bad.any():
            _, val, more, where = self.first_bad(canon, bad, lines, raw)
            raise self.error(f"the {name} {val} is outside {span}{more}.", fix, where=where)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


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
