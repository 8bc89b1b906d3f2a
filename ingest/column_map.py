"""Column maps: how a telemetry file's columns relate to the canonical ones read by
:func:`ingest.telemetry.read_telemetry`: the canonical columns and their groups, the map
(:class:`ColumnMap`), its TOML file (:func:`load_column_map`) and the shipped maps.

Column map (``--columns MAP.toml``, or the name of a shipped map: ``adsb``, ``recorder-frd``)
---------------------------------------------------------------------------------------------
::

    description = "free text"            # optional
    time_unit = "ms"                     # optional, short for [units] time_s = "ms"

    [columns]                            # canonical name = the file's column name
    time_s = "TIME"
    alt_m = ["geoaltitude", "baroaltitude"]   # alternatives: the first one present is used

    [units]                              # canonical name = the file's unit
    alt_m = "ft"                         # time: s, ms; angles: deg, rad; lengths: m, ft;
    gs_mps = "kt"                        # speeds: m/s, kt, ft/min; specific force: m/s^2, g;
    vs_mps = "ft/min"                    # angular rates: deg/s, rad/s

    [scale]                              # optional factor applied after the unit, e.g. -1
    fz_mps2 = -1.0                       # for a channel whose sign is opposite to the axis

    [frame]
    body = "frd"                         # "xyz" (ours: forward-up-right, default) or
                                         # "frd" (forward-right-down): f and w columns are
                                         # then along forward, right, down
    velocity = "ned"                     # "nue" (default) or "ned": allows vd_mps (down +)

Columns not named in ``[columns]`` are looked for under their canonical name. Unknown keys,
canonical names or units are errors naming the map file and the key. A unit declared in
``[units]`` is trusted: the checks for degrees that look like radians are skipped for it.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

from foundation.errors import InputError
from foundation.input_files import read_toml
from foundation.units import QuantityError, parse_quantity, unit_factor


@dataclass(frozen=True)
class CanonicalColumn:
    """A column the reader understands: its dimension, canonical unit and meaning."""

    dimension: str
    unit: str
    meaning: str


#: Every canonical column name; ``vd_mps`` only with ``[frame] velocity = "ned"``.
CANONICAL: dict[str, CanonicalColumn] = {
    "time_s": CanonicalColumn("time", "s", "sample time (any origin, e.g. unix seconds)"),
    "lat_deg": CanonicalColumn("angle", "deg", "WGS-84 latitude"),
    "lon_deg": CanonicalColumn("angle", "deg", "WGS-84 longitude"),
    "alt_m": CanonicalColumn("length", "m", "height above the WGS-84 ellipsoid"),
    "vn_mps": CanonicalColumn("speed", "m/s", "north ground velocity"),
    "vu_mps": CanonicalColumn("speed", "m/s", "up ground velocity"),
    "ve_mps": CanonicalColumn("speed", "m/s", "east ground velocity"),
    "vd_mps": CanonicalColumn("speed", "m/s", "down ground velocity"),
    "gs_mps": CanonicalColumn("speed", "m/s", "ground speed"),
    "track_deg": CanonicalColumn("angle", "deg", "true track"),
    "vs_mps": CanonicalColumn("speed", "m/s", "vertical speed, up +"),
    "heading_deg": CanonicalColumn("angle", "deg", "true heading"),
    "pitch_deg": CanonicalColumn("angle", "deg", "pitch, nose up +"),
    "roll_deg": CanonicalColumn("angle", "deg", "roll, right wing down +"),
    "fx_mps2": CanonicalColumn("acceleration", "m/s^2", "specific force, body axis 1"),
    "fy_mps2": CanonicalColumn("acceleration", "m/s^2", "specific force, body axis 2"),
    "fz_mps2": CanonicalColumn("acceleration", "m/s^2", "specific force, body axis 3"),
    "wx_dps": CanonicalColumn("angular rate", "deg/s", "angular rate, body axis 1"),
    "wy_dps": CanonicalColumn("angular rate", "deg/s", "angular rate, body axis 2"),
    "wz_dps": CanonicalColumn("angular rate", "deg/s", "angular rate, body axis 3"),
}

REQUIRED: tuple[str, ...] = ("time_s", "lat_deg", "lon_deg", "alt_m")
VELOCITY_NUE: tuple[str, str, str] = ("vn_mps", "vu_mps", "ve_mps")
VELOCITY_NED: tuple[str, str, str] = ("vn_mps", "ve_mps", "vd_mps")
GROUND_TRACK: tuple[str, str, str] = ("gs_mps", "track_deg", "vs_mps")
ATTITUDE: tuple[str, str, str] = ("heading_deg", "pitch_deg", "roll_deg")
SPECIFIC_FORCE: tuple[str, str, str] = ("fx_mps2", "fy_mps2", "fz_mps2")
ANGULAR_RATE: tuple[str, str, str] = ("wx_dps", "wy_dps", "wz_dps")

#: Where the shipped column maps live; ``--columns NAME`` means ``NAME.toml`` here.
MAPS_DIR = Path(__file__).resolve().parent / "columns"


@dataclass(frozen=True)
class ColumnMap:
    """How a file's columns relate to the canonical ones (see the module docstring).

    Attributes
    ----------
    source : Path or None
        The TOML file (None for the identity map of a canonical file).
    names : dict[str, tuple[str, ...]]
        Canonical name to the file's column name(s), first choice first.
    units : dict[str, str]
        Canonical name to the file's unit, for the columns whose unit the map declares.
    scale : dict[str, float]
        Canonical name to a factor applied after the unit conversion.
    body : {"xyz", "frd"}
        Axes of the specific-force and angular-rate columns.
    velocity : {"nue", "ned"}
        "ned" admits ``vd_mps`` (down +).
    description : str
    noise : dict[str, float]
        ``[noise]``: the samples' 1-sigma noise and smoothing cut-off, SI (see ``_NOISE_KEYS``).
    """

    source: Path | None = None
    names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    scale: dict[str, float] = field(default_factory=dict)
    body: str = "xyz"
    velocity: str = "nue"
    description: str = ""
    noise: dict[str, float] = field(default_factory=dict)

    def unit(self, canonical: str) -> str:
        """The file's unit of a canonical column."""
        return self.units.get(canonical, CANONICAL[canonical].unit)

    def factor(self, canonical: str) -> float:
        """Multiply the file's values by this to get SI (rad, m, s...), scale included."""
        return unit_factor(self.unit(canonical)) * self.scale.get(canonical, 1.0)

    def canonical_names(self) -> tuple[str, ...]:
        """The canonical names valid under this map's frame declaration."""
        if self.velocity == "ned":
            return tuple(CANONICAL)
        return tuple(c for c in CANONICAL if c != "vd_mps")


_MAP_KEYS = ("description", "time_unit", "columns", "units", "scale", "frame", "noise")
#: [noise] keys, the dimension of each, and the FitSettings field it sets
_NOISE_KEYS = {
    "position": ("length", "sigma_pos_m"),
    "velocity": ("speed", "sigma_vel_mps"),
    "attitude": ("angle", "sigma_att_rad"),
    "cutoff": ("time", "cutoff_s"),
}
_FRAME_VALUES = {"body": ("xyz", "frd"), "velocity": ("nue", "ned")}


def _suggest(name: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def shipped_maps() -> list[str]:
    """Names of the column maps shipped in ``ingest/columns``, for ``--columns NAME``."""
    return sorted(p.stem for p in MAPS_DIR.glob("*.toml"))


def _find_map(columns: str | Path) -> Path:
    p = Path(columns)
    if p.is_file():
        return p
    name = str(columns)
    # A bare name ("adsb", or "adsb.toml") that is not a file here means a shipped map.
    if isinstance(columns, str) and "/" not in name and "\\" not in name:
        shipped = MAPS_DIR / (name if p.suffix == ".toml" else f"{name}.toml")
        if shipped.is_file():
            return shipped
    raise InputError(
        "there is no such column map file, nor a shipped map of that name.",
        "Give the path of a TOML column map or the name of a shipped one "
        f"({', '.join(shipped_maps()) or 'none'}).",
        path=name,
    )


def load_column_map(columns: str | Path) -> ColumnMap:
    """Read and check a column map (TOML), given by path or by the name of a shipped map.

    Parameters
    ----------
    columns : str or Path
        A path to a ``.toml`` file, or a name from :func:`shipped_maps`.

    Returns
    -------
    ColumnMap

    Raises
    ------
    InputError
        Unreadable or invalid TOML, unknown keys, canonical names, units or frame values; each
        message names the map file and the key.
    """
    path = _find_map(columns)
    doc = read_toml(
        path,
        "the column map",
        'Fix the syntax: every entry is  name = "value"  under a [section] header.',
    )

    def bad(key: str, what: str, fix: str) -> InputError:
        return InputError(what, fix, path=path, where=f"key '{key}'")

    for key in doc:
        if key not in _MAP_KEYS:
            raise bad(
                key,
                f"'{key}' is not a column-map key{_suggest(key, _MAP_KEYS)}.",
                f"A map may contain {', '.join(_MAP_KEYS)} (sections in brackets).",
            )
    tables = {}
    for key in ("columns", "units", "scale", "frame", "noise"):
        value = doc.get(key, {})
        if not isinstance(value, dict):
            raise bad(key, f"'{key}' must be a section.", f"Write it as a [{key}] header.")
        tables[key] = value

    frame = {"body": "xyz", "velocity": "nue"}
    for key, value in tables["frame"].items():
        if key not in _FRAME_VALUES:
            raise bad(
                f"frame.{key}",
                f"'{key}' is not a [frame] key{_suggest(key, tuple(_FRAME_VALUES))}.",
                "[frame] may contain body and velocity.",
            )
        if value not in _FRAME_VALUES[key]:
            choices = " or ".join(f'"{v}"' for v in _FRAME_VALUES[key])
            raise bad(f"frame.{key}", f"{value!r} is not a {key} frame.", f"Use {choices}.")
        frame[key] = value
    canonical = ColumnMap(velocity=frame["velocity"]).canonical_names()

    def check_canonical(section: str, key: str) -> None:
        if key in canonical:
            return
        if key == "vd_mps":
            raise bad(
                f"{section}.{key}",
                "vd_mps (down velocity) is only read with a north-east-down velocity frame.",
                'Add  velocity = "ned"  under [frame], or give vu_mps (up) instead.',
            )
        raise bad(
            f"{section}.{key}",
            f"'{key}' is not a canonical column name{_suggest(key, canonical)}.",
            f"The keys of [{section}] are canonical names: {', '.join(canonical)}.",
        )

    names: dict[str, tuple[str, ...]] = {}
    claimed: dict[str, str] = {}
    for key, value in tables["columns"].items():
        check_canonical("columns", key)
        alternatives = [value] if isinstance(value, str) else value
        if (
            not isinstance(alternatives, list)
            or not alternatives
            or not all(isinstance(a, str) and a.strip() for a in alternatives)
        ):
            raise bad(
                f"columns.{key}",
                f"the column name of {key} must be a non-empty string or a list of them.",
                f'Write e.g.  {key} = "their name"  or  {key} = ["first choice", "second"].',
            )
        alternatives = [a.strip() for a in alternatives]
        for a in alternatives:
            if a in claimed and claimed[a] != key:
                raise bad(
                    f"columns.{key}",
                    f"the file column '{a}' is mapped to both {claimed[a]} and {key}.",
                    "Map each file column to one canonical name.",
                )
            claimed[a] = key
        names[key] = tuple(alternatives)

    def unit(key: str, value: object, dimension: str) -> str:
        if not isinstance(value, str):
            raise bad(key, f"{value!r} is not a unit.", "Write the unit in quotes.")
        try:
            unit_factor(value, dimension)
        except QuantityError as exc:
            raise bad(key, exc.what, exc.fix) from None
        return value

    units: dict[str, str] = {}
    for key, value in tables["units"].items():
        check_canonical("units", key)
        units[key] = unit(f"units.{key}", value, CANONICAL[key].dimension)
    if "time_unit" in doc:
        value = unit("time_unit", doc["time_unit"], "time")
        if units.get("time_s", value) != value:
            raise bad(
                "time_unit",
                f"time_unit = {value!r} contradicts [units] time_s = {units['time_s']!r}.",
                "Keep one of the two.",
            )
        units["time_s"] = value

    scale: dict[str, float] = {}
    for key, value in tables["scale"].items():
        check_canonical("scale", key)
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or value == 0:
            raise bad(
                f"scale.{key}",
                f"the scale of {key} must be a finite, non-zero number, not {value!r}.",
                f"Write e.g.  {key} = -1.0  for a channel of opposite sign.",
            )
        scale[key] = float(value)

    description = doc.get("description", "")
    if not isinstance(description, str):
        raise bad("description", "the description must be a string.", 'Write it in "quotes".')
    noise = {}
    for key, value in tables["noise"].items():
        if key not in _NOISE_KEYS:
            raise bad(
                f"noise.{key}",
                f"'{key}' is not a [noise] key{_suggest(key, tuple(_NOISE_KEYS))}.",
                f"[noise] may contain {', '.join(_NOISE_KEYS)}.",
            )
        try:
            noise[key] = parse_quantity(value, _NOISE_KEYS[key][0])
        except QuantityError as exc:
            raise bad(f"noise.{key}", exc.what, exc.fix) from None
        if not (math.isfinite(noise[key]) and noise[key] > 0):
            raise bad(
                f"noise.{key}", f"{value!r} is not a finite value above 0.", "Give a sigma above 0."
            )
    return ColumnMap(
        source=path,
        names=names,
        units=units,
        scale=scale,
        body=frame["body"],
        velocity=frame["velocity"],
        description=description,
        noise=noise,
    )
