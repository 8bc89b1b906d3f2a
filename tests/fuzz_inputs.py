"""Seeded generators of bad inputs for the command-level fuzz suite (``tests/test_fuzz.py``).

Each case is a kind and an index; :func:`build` turns it, with its own ``random.Random``, into
the files of one case (written into the case's folder) and the command line to run on them.
The same case always gives the same bytes and the same command line. The inputs start from a
short, valid piece of the bundled flight (:func:`make_bases`) so that what a case tests is its
mutation, not a trivially broken base: :data:`CONTROLS` are the unmutated commands, each of
which must succeed.

Kinds: ``csv`` (telemetry CSVs), ``profile`` (IMU profiles), ``columns`` (column maps),
``sweep`` (sweep specs), ``cli`` (command lines of all eight commands), ``ulog`` (PX4 logs
from the independent writer of :mod:`tests.fixtures_ulog`, and their IMU + GNSS CSVs).
"""

from __future__ import annotations

import random
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

SEED = 13
#: cases per kind (500 in all)
COUNTS = {"csv": 100, "profile": 80, "columns": 70, "sweep": 60, "cli": 130, "ulog": 60}
KINDS = tuple(COUNTS)
#: the piece of the bundled flight every telemetry case starts from (airborne, 5 min)
AIR_WINDOW_S = (2000.0, 2300.0)


@dataclass(frozen=True)
class Case:
    kind: str
    index: int

    @property
    def id(self) -> str:
        return f"{self.kind}-{self.index:03d}"

    def rng(self) -> random.Random:
        return random.Random(SEED * 1_000_003 + KINDS.index(self.kind) * 10_007 + self.index)


#: a printed figure that is not finite (a word on its own: not "information", "nano")
NON_FINITE = re.compile(r"(?<![A-Za-z_])[-+]?(nan|inf|infinity)(?![A-Za-z_])", re.IGNORECASE)
#: words of messages that name NaN without printing a figure
NAN_WORDS = ("empty or NaN cells",)


def non_finite(text: str) -> list[str]:
    """The lines of a command's output that print a non-finite figure."""
    for words in NAN_WORDS:
        text = text.replace(words, "")
    return [line.strip() for line in text.splitlines() if NON_FINITE.search(line)]


#: the valid durations the generators give, in seconds (the expected windows are computed from
#: these, not by the parser under test)
SECONDS = {"30s": 30.0, "1 min": 60.0, "20": 20.0, "1s": 1.0, "2s": 2.0, "5s": 5.0, "60s": 60.0}


def all_cases() -> list[Case]:
    return [Case(kind, i) for kind in KINDS for i in range(COUNTS[kind])]


@dataclass
class Built:
    """One case, ready to run in its folder.

    argv : the command line (paths relative to the folder, the working directory)
    outputs : glob patterns of what the command may write; absent unless it succeeds
    byproducts : glob patterns it may leave whatever the outcome (an ingest cache)
    refuse : the case holds a value that must be refused (exit status 2)
    allowed : exit statuses that are not a failure of the case
    note : what was done, for the failure message
    """

    argv: list[str]
    outputs: list[str] = field(default_factory=list)
    byproducts: list[str] = field(default_factory=list)
    refuse: bool = False
    allowed: tuple[int, ...] = (0, 2)
    note: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# the valid material every case starts from


@dataclass
class Bases:
    folder: Path
    air_csv: Path  # canonical telemetry, airborne, 301 rows
    air_mcap: Path  # its ingest
    rrd: Path  # a run of it (--outage 30s)
    export_csv: Path  # the same flight as a recorder export (ms, ft, kt, ft/min, own names)
    export_map: str  # the column map that reads it
    ulogs: dict[str, Path]  # PX4 logs by variant
    imu_csv: Path  # an IMU + GNSS CSV of the small log


EXPORT_MAP = """description = "fuzz base: unix ms, deg, ft, kt, ft/min"
[columns]
time_s = "TIME"
lat_deg = "LAT"
lon_deg = "LON"
alt_m = "ALT_FT"
vn_mps = "VN_KT"
vu_mps = "VU_FPM"
ve_mps = "VE_KT"
heading_deg = "HDG"
pitch_deg = "PITCH"
roll_deg = "ROLL"
[units]
time_s = "ms"
alt_m = "ft"
vn_mps = "kt"
vu_mps = "ft/min"
ve_mps = "kt"
[noise]
position = "0.05 m"
"""
FT, KT, FPM = 0.3048, 1852.0 / 3600.0, 0.3048 / 60.0


def make_bases(folder: Path, bundled: Path, run) -> Bases:
    """Write the valid inputs into ``folder``; ``run(argv) -> int`` is the in-process CLI."""
    from tests.fixtures_ulog import flight_trajectory, imu_csv_from_log, synthetic_log

    folder.mkdir(parents=True, exist_ok=True)
    table = pd.read_csv(bundled)
    a, b = AIR_WINDOW_S
    air = table[(table.time_s >= a) & (table.time_s <= b)]
    air_csv = folder / "air.csv"
    air.to_csv(air_csv, index=False)
    air_mcap, rrd = folder / "air.mcap", folder / "air.rrd"
    assert run(["ingest", str(air_csv), "-o", str(air_mcap), "--quiet"]) == 0
    assert run(["run", str(air_mcap), "-o", str(rrd), "--outage", "30s", "--quiet"]) == 0
    export = pd.DataFrame(
        {
            "TIME": (1.7e12 + air.time_s * 1000.0).round(0),
            "LAT": air.lat_deg,
            "LON": air.lon_deg,
            "ALT_FT": (air.alt_m / FT).round(1),
            "VN_KT": (air.vn_mps / KT).round(2),
            "VU_FPM": (air.vu_mps / FPM).round(1),
            "VE_KT": (air.ve_mps / KT).round(2),
            "HDG": air.heading_deg,
            "PITCH": air.pitch_deg,
            "ROLL": air.roll_deg,
            "FLAPS": 0,
        }
    )
    export_csv = folder / "export.csv"
    export.to_csv(export_csv, index=False)
    traj = flight_trajectory(900.0, 60.0)
    ulogs = {}
    variants = {
        "small": {"window": (400.0, 412.0), "imu_hz": 100, "ref_hz": 10},
        "v114": {"window": (400.0, 410.0), "imu_hz": 100, "ref_hz": 10, "layout": "v1.14"},
        "rest": {"window": (5.0, 35.0), "imu_hz": 100, "ref_hz": 10},
        "fewfix": {"window": (400.0, 404.0), "imu_hz": 100, "ref_hz": 10, "gnss_hz": 1},
        "noref": {"window": (400.0, 410.0), "imu_hz": 100, "reference": False},
        "nofix": {"window": (400.0, 410.0), "imu_hz": 100, "ref_hz": 10, "gnss_fix_type": 1},
    }
    logs = {}
    for name, kw in variants.items():
        ulogs[name] = folder / f"{name}.ulg"
        logs[name] = synthetic_log(ulogs[name], traj=traj, **kw)
    imu_csv = imu_csv_from_log(logs["small"], folder / "imu.csv")
    return Bases(folder, air_csv, air_mcap, rrd, export_csv, EXPORT_MAP, ulogs, imu_csv)


def _copy(src: Path, folder: Path, name: str | None = None) -> str:
    dst = folder / (name or src.name)
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    return str(dst.relative_to(folder))


#: the unmutated command of each kind: each must exit 0 (else the mutants test nothing)
CONTROLS = ("csv", "profile", "columns", "sweep", "ulog", "imu-csv", "report")


def build_control(name: str, bases: Bases, folder: Path) -> Built:
    if name == "csv":
        return Built(["ingest", _copy(bases.air_csv, folder), "-o", "out.mcap"], ["out.mcap"])
    if name == "profile":
        _copy(Path(__file__).parents[1] / "fusion/profiles/navigation.toml", folder, "p/my.toml")
        src = _copy(bases.air_csv, folder)
        return Built(
            ["run", src, "--imu", "p/my.toml", "--outage", "30s", "-o", "out.rrd"],
            ["out.rrd"],
            ["air-*.mcap"],
        )
    if name == "columns":
        (folder / "map.toml").write_text(bases.export_map)
        src = _copy(bases.export_csv, folder)
        return Built(["ingest", src, "--columns", "map.toml", "-o", "out.mcap"], ["out.mcap"])
    if name == "sweep":
        _copy(bases.air_csv, folder)
        (folder / "spec.toml").write_text(SWEEP_BASE)
        return Built(
            ["sweep", "spec.toml", "-o", "res.jsonl", "--jobs", "1", "--quiet"],
            ["res.jsonl", "res.csv"],
            ["res.jsonl.lock"],
        )
    if name == "ulog":
        src = _copy(bases.ulogs["small"], folder)
        return Built(["run", src, "--imu", "mems", "-o", "out.rrd"], ["out.rrd"])
    if name == "imu-csv":
        src = _copy(bases.imu_csv, folder)
        return Built(["ingest", src, "-o", "out.mcap"], ["out.mcap"])
    src = _copy(bases.rrd, folder)
    return Built(["report", src])


# ---------------------------------------------------------------------------------------------
# telemetry CSVs

#: cells that real exports contain and readers trip over
NASTY_CELLS = [
    "", " ", "nan", "NaN", "inf", "-inf", "1e999", "-", "N/A", "null", "0x1F", "1,5", "1.2.3",
    "１２", "TRUE", '"', "'", "\\", "\t", "1e-400", "+", ".", "e5", "12:34:56",
    "2024-06-10T06:00:00Z", "\x00", "∞", "9" * 400, "-0", "1e300", "-1e300",
]  # fmt: skip
NASTY_NAMES = ["time_s", "lat_deg", "", " ", "time_s ", "ﾟ", "a,b", '"q"', "\ufeff", "LAT"]


def _text(rng: random.Random, size: int) -> str:
    alphabet = "abc,;\"' \t\n\r0123456789.-+eE\x00é∞"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, size)))


def mutate_csv_text(rng: random.Random, text: str, note: list[str]) -> bytes:
    """1-4 structural or semantic mutations of a CSV table (header line first)."""
    df = None
    lines = text.splitlines()
    header = lines[0].split(",")
    for _ in range(rng.randint(1, 4)):
        kind = rng.choice(
            ["cell", "cell", "delete", "duplicate", "swap", "header", "delimiter", "blank",
             "extra", "cut", "bytes", "swap_latlon", "time_ms", "time_const", "reverse",
             "radians", "alt_ft", "gap", "few_rows", "nan_rows", "drop_col", "huge", "teleport",
             "stop", "empty"]
        )  # fmt: skip
        note.append(kind)
        if len(lines) < 2 and kind not in ("cut", "bytes", "empty"):
            continue
        i = rng.randint(1, max(1, len(lines) - 1))
        col = {name: k for k, name in enumerate(header)}
        if kind in ("swap_latlon", "time_ms", "time_const", "reverse", "radians", "alt_ft",
                    "gap", "nan_rows", "drop_col", "huge", "teleport", "stop"):  # fmt: skip
            try:
                from io import StringIO

                df = pd.read_csv(StringIO("\n".join(lines)), dtype=str, keep_default_na=False)
            except Exception:
                continue
            df = _semantic(rng, df, kind)
            lines = df.to_csv(index=False).splitlines()
            header = lines[0].split(",")
        elif kind == "cell":
            cells = lines[i].split(",")
            j = rng.randrange(len(cells))
            cells[j] = rng.choice(NASTY_CELLS) if rng.random() < 0.8 else _text(rng, 8)
            lines[i] = ",".join(cells)
        elif kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(rng.randint(1, len(lines)), lines[i])
        elif kind == "swap":
            k = rng.randint(1, len(lines) - 1)
            lines[i], lines[k] = lines[k], lines[i]
        elif kind == "header":
            j = rng.randrange(len(header))
            header[j] = rng.choice(NASTY_NAMES) if rng.random() < 0.8 else _text(rng, 6)
            lines[0] = ",".join(header)
        elif kind == "delimiter":
            lines[i] = lines[i].replace(",", rng.choice([";", "\t", " ", ",,"]))
        elif kind == "blank":
            lines.insert(i, rng.choice(["", " ", ",,,,"]))
        elif kind == "extra":
            lines[i] += "," + rng.choice(NASTY_CELLS)
        elif kind == "few_rows":
            lines = lines[: 1 + rng.choice([0, 1, 2, 3, 5])]
        elif kind == "empty":
            return rng.choice([b"", b"\n", b"\xef\xbb\xbf", b"time_s,lat_deg\n"])
        else:
            data = "\n".join(lines).encode()
            k = rng.randint(0, len(data))
            if kind == "cut":
                return data[:k]
            return data[:k] + rng.randbytes(rng.randint(1, 16)) + data[k:]
        del col
    return ("\n".join(lines) + "\n").encode()


def _semantic(rng: random.Random, df: pd.DataFrame, kind: str) -> pd.DataFrame:
    def num(name: str) -> np.ndarray:
        return np.array(pd.to_numeric(df[name], errors="coerce"), dtype=float)  # a copy

    cols = list(df.columns)
    have = set(cols)
    if kind == "swap_latlon" and {"lat_deg", "lon_deg"} <= have:
        df = df.rename(columns={"lat_deg": "lon_deg", "lon_deg": "lat_deg"})
    elif kind == "time_ms" and "time_s" in have:
        df["time_s"] = num("time_s") * 1000.0
    elif kind == "time_const" and "time_s" in have:
        df["time_s"] = "5"
    elif kind == "reverse":
        df = df.iloc[::-1]
    elif kind == "radians" and {"lat_deg", "lon_deg"} <= have:
        df["lat_deg"], df["lon_deg"] = np.radians(num("lat_deg")), np.radians(num("lon_deg"))
    elif kind == "alt_ft" and "alt_m" in have:
        df["alt_m"] = num("alt_m") / FT
    elif kind == "gap" and "time_s" in have and len(df) > 2:
        k = rng.randint(1, len(df) - 1)
        t = num("time_s")
        t[k:] += rng.choice([11.0, 30.0, 120.0, 3600.0])
        df["time_s"] = t
    elif kind == "nan_rows" and len(df):
        rows = rng.sample(range(len(df)), k=max(1, int(len(df) * rng.choice([0.005, 0.05, 0.5]))))
        df.iloc[rows, rng.randrange(len(cols))] = "nan"
    elif kind == "drop_col":
        df = df.drop(columns=rng.choice(cols))
    elif kind == "huge" and len(df):
        df[rng.choice(cols)] = rng.choice(["1e300", "-1e300", "1e20", "0"])
    elif kind == "teleport" and "lat_deg" in have and len(df) > 2:
        lat = num("lat_deg")
        lat[rng.randint(1, len(df) - 1)] += rng.choice([10.0, 0.01, -50.0])
        df["lat_deg"] = lat
    elif kind == "stop" and "time_s" in have and len(df) > 2:  # the record's clock freezes
        t = num("time_s")
        k = rng.randint(1, len(df) - 1)
        t[k:] = t[k]
        df["time_s"] = t
    return df


def build_csv(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    note: list[str] = []
    raw = mutate_csv_text(rng, bases.air_csv.read_text(), note)
    (folder / "in.csv").write_bytes(raw)
    if rng.random() < 0.75:
        return Built(["ingest", "in.csv", "-o", "out.mcap", "--quiet"], ["out.mcap"], note=note)
    return Built(
        ["run", "in.csv", "--outage", "30s", "-o", "out.rrd", "--quiet"],
        ["out.rrd"],
        ["in-*.mcap"],
        note=note,
    )


# ---------------------------------------------------------------------------------------------
# IMU profiles

BAD_QUANTITIES = [
    '"nan deg/h"', '"inf deg/h"', '"-1 deg/h"', '"50 ug"', '"0.01"', '"0.01 deg"', '"1e400 deg/h"',
    '""', "true", "[]", '"0 Hz"', '"0 m"', '"-3 m"', '"1e9 m"', '"10 m/s"', '"deg/h"',
    '"0.01 deg/h extra"', '"0,01 deg/h"', "0.01", '"1 / 0 deg/h"', '"nan m"', '"5 furlong"',
    '"1e-400 m"', '"0 s"', '"1 ppm"', '"3 m/s^2"', '"2 g"', '"100 Hz"', '"1e6 ppm"', '"91 deg"',
    "{a = 1}", '"0x10 m"', '"1 m m"', '"m 1"', '"-0 m"',
]  # fmt: skip
FINE_QUANTITIES = ['"0.02 deg/h"', '"3 m"', '"2 Hz"', '"0.5 m/s"', '"30 arcsec"', '"200 ppm"']
LEVER_ARMS = [
    '["10 m", "-1 m", "0 m"]', '["1 m", "2 m"]', '["nan m", "0 m", "0 m"]', '"1 m"', "[1, 2, 3]",
    '["1 m", "2 m", "3 m", "4 m"]', '["1 s", "0 m", "0 m"]', '["1000 m", "0 m", "0 m"]', "[]",
]  # fmt: skip


def mutate_profile(rng: random.Random, text: str, note: list[str]) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        kind = rng.choice(
            ["value", "value", "value", "value", "fine", "lever", "delete", "section", "duplicate",
             "unknown", "garbage", "rename_section"]
        )  # fmt: skip
        keyed = [k for k, line in enumerate(lines) if "=" in line and not line.startswith("#")]
        i = rng.choice(keyed) if keyed else 0
        key = lines[i].split("=", 1)[0].strip() if keyed else ""
        note.append(f"{kind}:{key}")
        if kind in ("value", "fine"):
            pool = BAD_QUANTITIES if kind == "value" else FINE_QUANTITIES
            lines[i] = f"{key} = {rng.choice(pool)}"
        elif kind == "lever":
            lines = [ln for ln in lines if not ln.startswith("lever_arm")]
            at = next((k for k, ln in enumerate(lines) if ln.strip() == "[gnss]"), len(lines) - 1)
            lines.insert(at + 1, f"lever_arm = {rng.choice(LEVER_ARMS)}")
        elif kind == "delete":
            del lines[i]
        elif kind == "section":
            heads = [k for k, ln in enumerate(lines) if ln.startswith("[")]
            if heads:
                del lines[rng.choice(heads)]
        elif kind == "duplicate":
            lines.insert(i + 1, lines[i])
        elif kind == "unknown":
            lines.insert(i + 1, rng.choice(['biass = "1 deg/h"', "x = 1", '"" = "1 m"']))
        elif kind == "rename_section":
            heads = [k for k, ln in enumerate(lines) if ln.startswith("[")]
            if heads:
                lines[rng.choice(heads)] = rng.choice(["[gyros]", "[GNSS]", "[]", "[gyro.x]"])
        else:
            lines.insert(i, _text(rng, 20).replace("\n", " "))
    return "\n".join(lines) + "\n"


def build_profile(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    note: list[str] = []
    base = rng.choice(["navigation", "navigation", "mems", "tactical"])
    text = (Path(__file__).parents[1] / f"fusion/profiles/{base}.toml").read_text()
    prof = folder / "prof" / "my.toml"
    prof.parent.mkdir()
    prof.write_text(mutate_profile(rng, text, note), encoding="utf-8", errors="replace")
    note.insert(0, base)
    r = rng.random()
    if r < 0.5:
        src = _copy(bases.air_csv, folder)
        argv = ["ingest", src, "--imu", "prof/my.toml", "-o", "out.mcap", "--quiet"]
        return Built(argv, ["out.mcap"], note=note)
    if r < 0.8:  # the filter's model of the data's sensors
        src = _copy(bases.air_mcap, folder)
        argv = ["run", src, "--imu", "prof/my.toml", "--outage", "30s", "-o", "out.rrd"]
        return Built(argv + ["--quiet"], ["out.rrd"], note=note)
    src = _copy(bases.air_csv, folder)
    argv = ["run", src, "--imu", "prof/my.toml", "--outage", "30s", "-o", "out.rrd", "--quiet"]
    return Built(argv, ["out.rrd"], ["air-*.mcap"], note=note)


# ---------------------------------------------------------------------------------------------
# column maps

MAP_UNITS = [
    '"ms"', '"s"', '"ft"', '"m"', '"kt"', '"deg"', '"rad"', '"m/s^2"', '"ft/min"', '"g"', '""',
    '"furlong"', "5", "true", '["ft"]', '"deg/s"', '"m/s"', '"h"', '"us"', '"1 ft"',
]  # fmt: skip
MAP_NAMES = [
    '"NOPE"', '""', "[]", '["X", "Y"]', "3", '"LON"', '"LAT"', '"TIME"', '"FLAPS"', '"ALT_FT"',
    '["ALT_FT", "LAT"]', "{a = 1}",
]  # fmt: skip
MAP_SCALES = ["0", "nan", "-1.0", '"x"', "inf", "1e308", "true", "0.3048", "[1]", "-inf"]
MAP_NOISE = [
    '"nan m"', '"0 m"', '"-1 m"', '"1 s"', '"1e9 m"', '"inf m/s"', '"0 s"', '"nan s"', '"1 m"',
    '"10 m"', '"1 m/s"', "1", "true", '"3 s"', '"1e-9 s"', '"1e6 s"',
]  # fmt: skip


def mutate_map(rng: random.Random, text: str, note: list[str]) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        kind = rng.choice(
            ["unit", "unit", "name", "name", "key", "scale", "frame", "noise", "noise",
             "section", "garbage", "delete", "swap_latlon", "description", "duplicate"]
        )  # fmt: skip
        note.append(kind)

        def section_at(name: str, lines: list[str] = lines) -> int:
            if f"[{name}]" not in lines:
                lines.append(f"[{name}]")
            return lines.index(f"[{name}]")

        def in_section(name: str, lines: list[str] = lines) -> list[int]:
            k = section_at(name, lines) + 1
            out = []
            while k < len(lines) and not lines[k].startswith("["):
                if "=" in lines[k]:
                    out.append(k)
                k += 1
            return out

        if kind == "unit":
            keys = in_section("units")
            key = rng.choice(["time_s", "alt_m", "vn_mps", "lat_deg", "heading_deg", "vu_mps"])
            lines.insert(section_at("units") + 1, f"{key} = {rng.choice(MAP_UNITS)}")
            for k in sorted(keys, reverse=True):
                if lines[k + 1].startswith(f"{key} ="):
                    del lines[k + 1]
        elif kind == "name":
            keys = in_section("columns")
            if keys:
                k = rng.choice(keys)
                lines[k] = f"{lines[k].split('=')[0].strip()} = {rng.choice(MAP_NAMES)}"
        elif kind == "key":
            at = section_at(rng.choice(["columns", "units", "scale", "noise", "frame"])) + 1
            lines.insert(at, f'{rng.choice(["latt_deg", "x", "vd_mps", "gs_mps", "time"])} = "LAT"')
        elif kind == "scale":
            key = rng.choice(["alt_m", "vn_mps", "time_s", "lat_deg"])
            lines.insert(section_at("scale") + 1, f"{key} = {rng.choice(MAP_SCALES)}")
        elif kind == "frame":
            key = rng.choice(["body", "velocity", "speed"])
            value = rng.choice(['"fru"', '"enu"', "1", '"frd"', '"ned"', '"xyz"', '"nue"', '""'])
            lines.insert(section_at("frame") + 1, f"{key} = {value}")
        elif kind == "noise":
            key = rng.choice(["position", "velocity", "cutoff", "attitude"])
            for k in sorted(in_section("noise"), reverse=True):
                if lines[k].startswith(f"{key} ="):
                    del lines[k]
            lines.insert(section_at("noise") + 1, f"{key} = {rng.choice(MAP_NOISE)}")
        elif kind == "section":
            lines.append(rng.choice(["[colums]", "[columns.x]", "[]", "columns = 5", "[units]"]))
        elif kind == "garbage":
            lines.insert(rng.randrange(len(lines)), _text(rng, 12).replace("\n", " "))
        elif kind == "delete":
            del lines[rng.randrange(len(lines))]
        elif kind == "swap_latlon":
            text2 = "\n".join(lines).replace('"LAT"', '"@@"').replace('"LON"', '"LAT"')
            lines = text2.replace('"@@"', '"LON"').splitlines()
        elif kind == "description":
            lines[0] = "description = " + rng.choice(["5", "[]", "true", '""'])
        else:
            k = rng.randrange(len(lines))
            lines.insert(k + 1, lines[k])
    return "\n".join(lines) + "\n"


def build_columns(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    note: list[str] = []
    (folder / "map.toml").write_text(mutate_map(rng, bases.export_map, note))
    if rng.random() < 0.25:  # and the export itself
        raw = mutate_csv_text(rng, bases.export_csv.read_text(), note)
        (folder / "export.csv").write_bytes(raw)
    else:
        _copy(bases.export_csv, folder)
    if rng.random() < 0.8:
        argv = ["ingest", "export.csv", "--columns", "map.toml", "-o", "out.mcap", "--quiet"]
        return Built(argv, ["out.mcap"], note=note)
    argv = ["run", "export.csv", "--columns", "map.toml", "--outage", "30s", "-o", "out.rrd"]
    return Built(argv + ["--quiet"], ["out.rrd"], ["export-*.mcap"], note=note)


# ---------------------------------------------------------------------------------------------
# sweep specs

SWEEP_BASE = """input = "air.csv"
seeds = 1
[defaults]
outage = "30s"
"""
SPEC_TOP = {
    "input": ["5", '""', '"missing.csv"', "[]", '"air.csv"', '"."', '"spec.toml"'],
    "seeds": ["-1", "0", "[]", "[1.5]", '"3"', "1.5", "{start = -1, count = 2}", "{count = 0}",
              "[0, 0]", "2", "[0, 1]", "{start = 5, count = 1}", "true", "{start = 1, n = 2}"],
    "columns": ['"nosuch"', "5", '""'],
}  # fmt: skip
SPEC_VALUES = {
    "baro": ['"false"', "1", "true", "false", '"true"'],
    "states": ["16", "15", '"33"', "33.0", "0"],
    "tuning": ['"x"', '"recommended"', '"Theoretical"', "1"],
    "q_scale": ["0", "-1", "nan", "inf", '"1"', "2.0", "1e400", "true"],
    "r_scale": ["0", "nan", "10.0", "-inf"],
    "p0_scale": ["0", "nan", "4.0", "1e7"],
    "outage": ['"nan s"', '"1e9s"', '"-5s"', '"0s"', '"2000 m"', "20", '"20s"', '"1 min"', "0",
               '"none"', '"inf s"', "nan", "true", '"400s"'],
    "outage_start": ['"1e9"', '"-1"', '"default"', "5000", '"60"', "60", "nan", '"280"', '"1 m"'],
    "data_imu": ['"nosuch"', '"navigation-gm"', '""', "5"],
    "imu": ['"prof/bad.toml"', '"tactical"', '"nosuch"'],
    "smooth": ["1", "true", '"yes"'],
    "open_loop": ["true", "0"],
    "label": ["3", '"a"', '""'],
    "seedz": ["1"],
}  # fmt: skip


RAW_SPEC_LINES = [
    "grid = 5", "config = 5", "[grid]", "defaults = []", "x y", "[[config]]", 'outage = "30s"',
    "input = 'a' 'b'",
]  # fmt: skip


def build_sweep(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    note: list[str] = []
    _copy(bases.air_csv, folder)
    top = {"input": '"air.csv"', "seeds": "1"}
    defaults = {"outage": '"30s"'}
    grid: dict[str, list[str]] | None = None
    configs: list[dict[str, str]] = []
    extra: list[str] = []
    for _ in range(rng.randint(1, 3)):
        kind = rng.choice(["top", "top", "default", "default", "grid", "grid", "config", "raw"])
        if kind == "top":
            key = rng.choice(list(SPEC_TOP))
            top[key] = rng.choice(SPEC_TOP[key])
            note.append(f"{key}={top[key]}")
        elif kind == "default":
            key = rng.choice(list(SPEC_VALUES))
            defaults[key] = rng.choice(SPEC_VALUES[key])
            note.append(f"defaults.{key}={defaults[key]}")
        elif kind == "grid":
            grid = grid or {}
            key = rng.choice(list(SPEC_VALUES))
            grid[key] = [rng.choice(SPEC_VALUES[key]) for _ in range(rng.randint(0, 2))]
            note.append(f"grid.{key}={grid[key]}")
        elif kind == "config":
            key = rng.choice(list(SPEC_VALUES))
            configs.append({key: rng.choice(SPEC_VALUES[key])} if rng.random() < 0.9 else {})
            note.append(f"config={configs[-1]}")
        else:
            extra.append(rng.choice(RAW_SPEC_LINES))
            note.append(f"raw={extra[-1]}")
    out = [f"{k} = {v}" for k, v in top.items()] + extra
    out.append("[defaults]")
    out += [f"{k} = {v}" for k, v in defaults.items()]
    if grid is not None:
        out.append("[grid]")
        out += [f"{k} = [{', '.join(v)}]" for k, v in grid.items()]
    for c in configs:
        out.append("[[config]]")
        out += [f"{k} = {v}" for k, v in c.items()]
    (folder / "spec.toml").write_text("\n".join(out) + "\n")
    if any("prof/bad.toml" in n for n in note):
        (folder / "prof").mkdir()
        (folder / "prof/bad.toml").write_text('[gyro]\nbias = "nan deg/h"\n')
    argv = ["sweep", "spec.toml", "-o", "res.jsonl", "--jobs", "1", "--quiet"]
    outputs = ["res.jsonl", "res.csv"]
    return Built(argv, outputs, ["res.jsonl.lock"], allowed=(0, 1, 2), note=note)


# ---------------------------------------------------------------------------------------------
# command lines

#: per command: option -> (values that must be refused, values that are fine)
RUN_OPTIONS = {
    "--outage": (["0s", "0", "-5s", "nans", "nan", "inf", "infs", "1e9s", "1e999s", "2000 m",
                  "long", "", "400s", "5 min 3", "-inf"], ["30s", "1 min", "20"]),
    "--seed": (["-1", "1.5", "1e3", "1099511627776", "x", "", "0x10"], ["3", "007"]),
    "--q-scale": (["0", "-1", "nan", "inf", "1e400", "x", "", "1e7"], ["2", "0.5"]),
    "--r-scale": (["0", "-1", "nan", "inf", "x"], ["10"]),
    "--p0-scale": (["0", "nan", "-2", "inf"], ["4"]),
    "--states": (["16", "0", "33.0", "x", ""], ["15", "33"]),
    "--tuning": (["x", "Theoretical", ""], ["recommended"]),
    "--imu": (["nosuch", "", "prof/missing.toml", "adir", "air.mcap"], ["tactical", "p/nav.toml"]),
    "-o": (["missing/dir/x.rrd", "adir", "", "air.mcap"], ["sub.rrd"]),
    "--format": (["bogus", "ulog", "imu-csv", ""], ["auto"]),
}  # fmt: skip
RUN_FLAGS = ["--open-loop", "--baro", "--smooth", "--compare", "--force"]
INGEST_OPTIONS = {
    "--rate": (["0", "-1", "nan", "1e9", "x", "0.5", "100 Hz", "inf", ""], ["50", "200"]),
    "-o": (["missing/dir/x.mcap", "adir", "", "air.csv"], ["sub.mcap"]),
    "--seed": (["-1", "1.5", "x"], ["2"]),
    "--imu": (["nosuch", "", "adir", "air.csv"], ["mems", "p/nav.toml"]),
    "--format": (["bogus", "ulog", "imu-csv"], ["telemetry"]),
    "--columns": (["nosuch", "", "adir", "air.csv"], []),
}
COMPARE_OPTIONS = {
    "--runs": (["0", "-1", "1.5", "x", "", "1e2"], []),
    "--jobs": (["0", "-3", "x", "1.0"], []),
    "--outage": (["0s", "nan", "1e9s", "-5s", "2000 m", "400s"], []),
    "--outage-start": (["1e9", "-1", "nan", "290"], []),
    "--data-imu": (["nosuch", "", "adir"], []),
    "--config": (["missing.toml", "bad.toml", "adir"], []),
    "-o": (["missing/dir/x.csv", "adir"], []),
    "--rrd": (["missing/dir/x.rrd", "adir"], []),
    "--seed": (["-1", "x"], []),
}
SWEEP_OPTIONS = {
    "--chunk": (["0", "-1", "x", "1.5"], []),
    "--jobs": (["0", "-1", "x"], []),
    "-o": (["missing/dir/x.jsonl", "adir"], []),
    "--csv": (["missing/dir/x.csv", "adir"], []),
}
OBS_OPTIONS = {
    "--duration": (["0", "-1", "nan", "600 m", "1e9", "x", "", "inf"], []),
    "--states": (["16", "x"], []),
    "-o": (["missing/dir/x.csv", "adir", ""], []),
    "--rrd": (["missing/dir/x.rrd", "adir"], []),
}
SENS_OPTIONS = {
    "--duration": (["0", "-1", "nan", "2000 m", "x"], []),
    "--flight": (["missing.csv", "adir", "air.mcap", "empty.csv"], []),
    "--flight-start": (["nan", "-1", "1e9", "x"], []),
    "-o": (["missing/dir/x.csv", "adir"], []),
    "--rrd": (["missing/dir/x.rrd", "adir"], []),
}
REQ_OPTIONS = {
    "--max-error": (["0", "-1m", "1000 s", "nan", "x", "inf"], []),
    "--duration": (["0", "nan", "x"], []),
    "--runs": (["0", "-2", "x"], []),
    "--motions": (["nosuch", "", "0", "99", "1,,2", "a,b"], []),
    "-o": (["missing/dir/x.csv", "adir"], []),
}
REPORT_TARGETS = ["air.csv", "air.mcap", "empty.rrd", "cut.rrd", "flip.rrd", "noise.rrd",
                  "adir", "missing.rrd", "spec.toml", "air.rrd", "zero.rrd"]  # fmt: skip


def _options(rng: random.Random, table: dict, n: int, must_refuse: bool) -> tuple[list, bool]:
    """``n`` options from ``table``; at least one refused value when ``must_refuse``."""
    argv: list[str] = []
    refuse = False
    names = rng.sample(list(table), k=min(n, len(table)))
    for k, name in enumerate(names):
        bad, fine = table[name]
        take_bad = not fine or rng.random() < 0.6 or (must_refuse and k == 0)
        value = rng.choice(bad if take_bad else fine)
        refuse |= take_bad
        argv += [name, value]
    return argv, refuse


def build_cli(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    (folder / "adir").mkdir()
    (folder / "p").mkdir()
    _copy(Path(__file__).parents[1] / "fusion/profiles/navigation.toml", folder, "p/nav.toml")
    (folder / "bad.toml").write_text('[[config]]\nq_scale = "nan"\n')
    (folder / "empty.csv").write_bytes(b"")
    command = rng.choices(
        ["run", "ingest", "compare", "report", "sweep", "observability", "sensitivity",
         "requirements", "none"],
        weights=[40, 15, 8, 12, 5, 5, 5, 5, 3],
    )[0]  # fmt: skip
    n = rng.randint(1, 3)
    if command == "run" and rng.random() < 0.25:  # a valid experiment: the summary must match
        src = _copy(bases.air_mcap, folder)
        argv = ["--outage", rng.choice(["30s", "1 min", "20"])]
        argv += ["--outage-start", rng.choice(["50", "100", "150.5", "200"])]
        argv += rng.choice(
            [[], ["--states", "15"], ["--open-loop"], ["--baro"], ["--smooth"], ["--compare"]]
        )
        return Built(["run", src, *argv, "-o", "out.rrd", "--quiet"], ["out.rrd"], note=["run"])
    if command == "run":
        src = _copy(bases.air_mcap, folder)
        argv, refuse = _options(rng, RUN_OPTIONS, n, must_refuse=rng.random() < 0.8)
        opts = dict(zip(argv[::2], argv[1::2], strict=True))
        if "--outage" not in opts and rng.random() < 0.7:
            argv += ["--outage", "30s"]
        if rng.random() < 0.4:  # a start: inside, after the end, before the start, alone
            start, bad = rng.choice(
                [("100", False), ("5000", True), ("-1", True), ("290", True), ("nan", True),
                 ("1e9", True), ("0 m", True)]
            )  # fmt: skip
            argv += ["--outage-start", start]
            refuse |= bad or "--outage" not in argv
        if rng.random() < 0.3:
            argv.append(rng.choice(RUN_FLAGS))
        if "-o" not in opts:
            argv += ["-o", "out.rrd"]
        outputs = [opts.get("-o") or "out.rrd"]
        if opts.get("--format") == "auto" and "--imu" not in opts:
            pass
        return Built(["run", src, *argv, "--quiet"], outputs, refuse=refuse, note=[command])
    if command == "ingest":
        src = _copy(bases.air_csv, folder)
        argv, refuse = _options(rng, INGEST_OPTIONS, n, must_refuse=rng.random() < 0.8)
        opts = dict(zip(argv[::2], argv[1::2], strict=True))
        if "-o" not in opts:
            argv += ["-o", "out.mcap"]
        outputs = [opts.get("-o") or "out.mcap"]
        return Built(["ingest", src, *argv, "--quiet"], outputs, refuse=refuse, note=[command])
    if command == "compare":
        src = _copy(bases.air_csv, folder)
        argv, refuse = _options(rng, COMPARE_OPTIONS, n, must_refuse=True)
        base = ["compare", src, "--runs", "1", "--jobs", "1", "--outage", "30s"]
        base += ["-o", "cmp.csv", "--rrd", "cmp.rrd", "--quiet"]
        return Built(
            base + argv, ["cmp.csv", "cmp.rrd"], refuse=refuse, allowed=(0, 1, 2), note=[command]
        )
    if command == "sweep":
        _copy(bases.air_csv, folder)
        (folder / "spec.toml").write_text(SWEEP_BASE)
        argv, refuse = _options(rng, SWEEP_OPTIONS, n, must_refuse=True)
        base = ["sweep", "spec.toml", "-o", "res.jsonl", "--jobs", "1", "--quiet"]
        outputs = ["res.jsonl", "res.csv", "*.jsonl", "*.csv"]
        return Built(
            base + argv, outputs, ["*.lock"], refuse=refuse, allowed=(0, 1, 2), note=[command]
        )
    if command == "report":
        _make_report_targets(rng, bases, folder)
        target = rng.choice(REPORT_TARGETS)
        # a damaged recording may still hold the summary; anything else must be refused
        refuse = target not in ("air.rrd", "cut.rrd", "flip.rrd", "zero.rrd")
        return Built(["report", target], refuse=refuse, note=[command, target])
    if command in ("observability", "sensitivity", "requirements"):
        table = {"observability": OBS_OPTIONS, "sensitivity": SENS_OPTIONS}.get(
            command, REQ_OPTIONS
        )
        if command == "sensitivity":
            _copy(bases.air_csv, folder)
            _copy(bases.air_mcap, folder)
        argv, refuse = _options(rng, table, n, must_refuse=True)
        opts = dict(zip(argv[::2], argv[1::2], strict=True))
        if "-o" not in opts:
            argv += ["-o", "res.csv"]
        outputs = [opts.get("-o") or "res.csv", "*.csv", "*.rrd"]
        return Built([command, *argv, "--quiet"], outputs, refuse=refuse, note=[command])
    argv = rng.choice([[], ["nosuch"], ["run"], ["--seed", "1"], ["run", "--outage"], ["-o"]])
    return Built(argv, refuse=True, note=["bare"])


def _make_report_targets(rng: random.Random, bases: Bases, folder: Path) -> None:
    data = bases.rrd.read_bytes()
    _copy(bases.rrd, folder)
    _copy(bases.air_csv, folder)
    _copy(bases.air_mcap, folder)
    (folder / "empty.rrd").write_bytes(b"")
    (folder / "cut.rrd").write_bytes(data[: rng.randint(1, len(data) - 1)])
    flipped = bytearray(data)
    for _ in range(rng.randint(1, 50)):
        flipped[rng.randrange(len(flipped))] ^= rng.randint(1, 255)
    (folder / "flip.rrd").write_bytes(bytes(flipped))
    (folder / "noise.rrd").write_bytes(rng.randbytes(rng.randint(1, 4096)))
    zero = bytearray(data)
    k = rng.randrange(len(zero))
    zero[k : k + 4096] = bytes(len(zero[k : k + 4096]))
    (folder / "zero.rrd").write_bytes(bytes(zero))
    (folder / "spec.toml").write_text(SWEEP_BASE)


# ---------------------------------------------------------------------------------------------
# PX4 logs and IMU + GNSS CSVs


def mutate_bytes(rng: random.Random, raw: bytes, note: list[str]) -> bytes:
    data = bytearray(raw)
    kind = rng.choice(["flip", "cut", "insert", "zero", "cut_early", "none"])
    note.append(kind)
    k = rng.randrange(len(data))
    if kind == "flip":
        for _ in range(rng.randint(1, 20)):
            data[rng.randrange(len(data))] ^= rng.randint(1, 255)
    elif kind == "cut":
        data = data[:k]
    elif kind == "cut_early":  # within the definitions or the first data
        data = data[: rng.randint(0, min(len(data), 4000))]
    elif kind == "insert":
        data[k:k] = rng.randbytes(rng.randint(1, 64))
    elif kind == "zero":
        data[k : k + 64] = bytes(len(data[k : k + 64]))
    return bytes(data)


def build_ulog(case: Case, bases: Bases, folder: Path) -> Built:
    rng = case.rng()
    note: list[str] = []
    if rng.random() < 0.2:  # the IMU + GNSS CSV of the same log
        raw = mutate_csv_text(rng, bases.imu_csv.read_text(), note)
        (folder / "log.csv").write_bytes(raw)
        src = "log.csv"
        note.insert(0, "imu-csv")
    else:
        variant = rng.choice(sorted(bases.ulogs))
        raw = mutate_bytes(rng, bases.ulogs[variant].read_bytes(), note)
        (folder / "log.ulg").write_bytes(raw)
        src = "log.ulg"
        note.insert(0, variant)
    if rng.random() < 0.5:
        return Built(["ingest", src, "-o", "out.mcap", "--quiet"], ["out.mcap"], note=note)
    argv = ["run", src, "--imu", "mems", "-o", "out.rrd", "--quiet"]
    if rng.random() < 0.4:
        argv += ["--outage", rng.choice(["2s", "1s", "5s", "60s"])]
    return Built(argv, ["out.rrd"], note=note)


BUILDERS = {
    "csv": build_csv,
    "profile": build_profile,
    "columns": build_columns,
    "sweep": build_sweep,
    "cli": build_cli,
    "ulog": build_ulog,
}


def build(case: Case, bases: Bases, folder: Path) -> Built:
    return BUILDERS[case.kind](case, bases, folder)


if __name__ == "__main__":  # write one case's files and print its command line
    import sys

    from replay.cli import main
    from tests.conftest import BUNDLED

    kind, _, index = sys.argv[1].rpartition("-")
    root = Path(sys.argv[2])
    bases = make_bases(root / "bases", BUNDLED, main)
    (root / "case").mkdir(parents=True, exist_ok=True)
    built = build(Case(kind, int(index)), bases, root / "case")
    print(
        f"cd {root / 'case'} && replay "
        + " ".join(repr(a) if not a or " " in a else a for a in built.argv)
    )
