"""A telemetry CSV as a table: its text, delimiter and header, its columns and each row's line.

:func:`header` decodes the file (UTF-8, a BOM, any line ends), finds the delimiter and checks the
header; :func:`read_table` gives the columns by name and each row's line in the file, reading a
table of plain numbers with pyarrow's CSV reader and any other with pandas (:func:`parse_csv`,
which :mod:`ingest.imu_csv` parses with too); :func:`one_aircraft` keeps the rows of one aircraft
of a file naming several (ADS-B). What the columns mean is :mod:`ingest.telemetry_csv`'s.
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
from ingest.telemetry_csv import LIST_LINES

# pandas is imported by the functions that parse with it, not here: a table of plain numbers,
# a cached MCAP and a ULog are read without it (its import is a quarter of a second)
if TYPE_CHECKING:
    import pandas as pd

_EMPTY_FIX = (
    "Export the telemetry again: the reader needs a header row naming the columns "
    "(time_s, lat_deg, lon_deg, alt_m, ...) and one row per sample."
)


def header(path: Path, data: bytes) -> tuple[str, str, list[str]]:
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
    line = text.split("\n", 1)[0]
    # The delimiter is the candidate found most often in the header (European exports use ';').
    sep = max((",", ";", "\t"), key=line.count)
    sep = sep if line.count(sep) else ","
    names = [n.strip() for n in next(csv.reader([line], delimiter=sep))]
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


def parse_csv(path: Path, data: bytes) -> tuple[pd.DataFrame, NDArray, str]:
    """The table (all cells as pandas infers them), each row's file line, the delimiter."""
    text, sep, _ = header(path, data)
    df, lines = _pandas_table(path, text, sep)
    return df, lines, sep


def _pandas_table(path: Path, text: str, sep: str) -> tuple[pd.DataFrame, NDArray]:
    """The table of :func:`header`'s ``text`` as pandas infers its cells, each row's line."""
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
    aircraft) is read by pyarrow (:func:`plain_numbers`), as pandas would read it, bit for bit
    (``tests/test_telemetry`` compares them): pandas' import is a quarter of a second of every
    run from a CSV. Any other table is pandas', with its inference of the cells and its
    messages."""
    text, sep, names = header(path, data)
    plain = None if aircraft is not None else plain_numbers(text, sep, names)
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


def plain_numbers(text: str, sep: str, names: list[str]) -> dict[str, NDArray] | None:
    """The columns of ``text`` when it is a table of plain numbers, else None.

    Parsed by pyarrow's CSV reader (rerun's dependency, loaded by every run; on two threads,
    0.11 s for a 24 h table of 16 columns), as pandas reads such a table: a column of integers
    as integers (``-0`` is 0), any other as correctly rounded floats (pandas' parser rounds them
    so)."""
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
            return None  # perhaps an integer beyond int64, which pandas reads otherwise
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
