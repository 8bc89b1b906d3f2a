"""The reading of a telemetry table's columns, cells, rows and time.

:class:`_Reader` takes the columns of :func:`ingest.csv_table.read_table`, resolves them through
the column map, turns the cells read into numbers, leaves out empty groups, drops incomplete and
duplicate rows, sorts late rows into place and checks the time for steps back and gaps, and
words every message (the file, the line, the column as the file spells it). The thresholds of
those errors and repairs are here; the errors and repairs themselves are listed in
:mod:`ingest.telemetry`, which calls this module.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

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

# Thresholds of the table's repairs and errors, and how much of a list a message shows.
NAN_DROP_FRACTION = 0.01  # incomplete rows dropped with a warning up to this share, else error
GAP_FACTOR = 10.0  # a step longer than this many median steps is a gap
GAP_MAX_S = 10.0  # s; a gap longer than this is not bridged (error, or a segment break)
LATE_MAX_S = GAP_MAX_S  # s; a row later than this behind an earlier one is a clock jump, not late
MIN_SAMPLES = 2  # the fewest samples that make a trajectory (a time step at least)
LIST_LINES = 10  # line numbers listed in a message before "... (N in all)"
LIST_COLUMNS = 40  # column names listed in a message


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
        # equal rows share their time (time_s is always used): no time twice, no duplicate,
        # told by sorting the times (whole rows sort 10x slower: 0.1 s for a 24 h table)
        t = self.values("time_s")[idx]
        if np.unique(t).size == t.size:
            return keep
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
