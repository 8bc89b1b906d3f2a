"""Every option of the tool, declared once: name, kind, unit, range, choices, default, help.

The command line (:func:`add`), its validation (:func:`validate`), the sweep and ``--config``
TOML files (:func:`parse`) and the labels of runs are all made from :data:`OPTIONS`, so that
an option is checked the same way wherever it is given: by type (a TOML ``"false"`` is not a
boolean, ``1.5`` is not a seed), dimension (``"2000 m"`` is not a duration), finiteness and
range, with one paragraph that names the flag or key, what is wrong and a right value.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

from foundation.errors import InputError
from foundation.units import QuantityError, parse_quantity


@dataclass(frozen=True)
class Option:
    """One option.

    Attributes
    ----------
    name : str
        The attribute of the parsed arguments and the key in TOML files.
    kind : str
        ``int``, ``factor`` (a finite float), ``choice``, ``flag`` (a boolean), ``duration``
        (a time, s), ``length`` (m), ``text`` or ``path``.
    default : object
        The value when the option is not given (already in SI).
    help : str
        One line for ``--help``.
    unit : str
        The SI unit of the parsed value (for help and messages).
    choices : tuple
        The allowed values of a ``choice``.
    low, high : float
        Valid range (inclusive; ``low`` exclusive when ``positive``).
    example : str
        A right value, for messages.
    repeat : bool
        Given several times on the command line (a list).
    """

    name: str
    kind: str
    default: object
    help: str
    unit: str = ""
    choices: tuple = ()
    low: float = -math.inf
    high: float = math.inf
    positive: bool = False
    example: str = ""
    repeat: bool = False

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def parse(self, value: object, where: str, path: str | Path | None = None) -> object:
        """The value in its type and SI unit, checked; ``value`` is the command line's text or
        a TOML value. An :class:`InputError` names ``where`` (``"option --seed"``,
        ``"key 'q_scale' in [grid]"``) and ``path`` (a TOML file)."""

        def bad(what: str) -> InputError:
            return InputError(what, f"Give {self._expect()}.", path=path, where=where)

        if self.kind == "flag":
            if not isinstance(value, bool):
                raise bad(f"{value!r} is not a boolean.")
            return value
        if self.kind in ("text", "path"):
            if not isinstance(value, str) or not value.strip():
                raise bad(f"{value!r} is not a non-empty string.")
            return value
        if self.kind == "choice":
            for c in self.choices:
                if value == c or (isinstance(value, str) and value == str(c)):
                    if isinstance(value, bool) != isinstance(c, bool):
                        continue
                    return c
            raise bad(f"{value!r} is not one of {', '.join(map(str, self.choices))}.")
        if self.kind == "int":
            number = _integer(value)
            if number is None:
                raise bad(f"{value!r} is not a whole number.")
        elif self.kind == "factor":
            number = _real(value)
            if number is None:
                raise bad(f"{value!r} is not a number.")
        else:  # a quantity: a bare number is in the option's unit
            if isinstance(value, bool) or not isinstance(value, str | int | float):
                raise bad(f"{value!r} is not a {self.kind}.")
            dimension = {"duration": "time", "length": "length"}[self.kind]
            try:
                number = parse_quantity(value, dimension, default_unit=self.unit)
            except QuantityError as exc:
                raise InputError(
                    exc.what, f"Give {self._expect()}.", path=path, where=where
                ) from None
        if not self._in_range(number):
            raise bad(f"{value!r} is outside the valid range.")
        return number

    def _in_range(self, x: float) -> bool:
        above = x > self.low if self.positive else x >= self.low
        return math.isfinite(x) and above and x <= self.high

    def _expect(self) -> str:
        if self.kind == "flag":
            return "true or false (without quotes in TOML)"
        if self.kind == "choice":
            return "one of " + ", ".join(map(str, self.choices))
        if self.kind in ("text", "path"):
            return f"a {self.kind}" + (f", like {self.example}" if self.example else "")
        what = {"int": "a whole number", "factor": "a finite number"}.get(
            self.kind, f"a {self.kind}"
        )
        low = "" if math.isinf(self.low) else f"{'above' if self.positive else 'from'} {self.low:g}"
        high = "" if math.isinf(self.high) else f"up to {self.high:g}"
        span = " ".join(p for p in (low, high) if p)
        unit = f" {self.unit}" if self.unit and span else ""
        return f"{what} {span}{unit}".strip() + (f", like {self.example}" if self.example else "")


def _integer(value: object) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            return None
    return None


def _real(value: object) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            return None
    return None


_SCALE = {"kind": "factor", "default": 1.0, "low": 0.0, "high": 1e6, "positive": True}

#: every option, by name
OPTIONS: dict[str, Option] = {
    o.name: o
    for o in (
        Option(
            "imu",
            "text",
            "navigation",
            "IMU profile: navigation (default), tactical, mems, ideal, or a TOML path",
            example='"tactical" or "prof/my.toml"',
        ),
        Option(
            "data_imu",
            "text",
            None,
            "profile generating the data (default: --imu); the filter is tuned from --imu",
            example='"navigation-gm"',
        ),
        Option(
            "seed",
            "int",
            0,
            "seed of the drawn errors and noise",
            low=0,
            high=2**32 - 1,
            example="0",
        ),
        Option("label", "text", "", "the name of a configuration in tables", example='"Q / 3"'),
        Option(
            "input",
            "path",
            None,
            "the telemetry CSV of a sweep, relative to the spec",
            example='"il96.csv"',
        ),
        Option(
            "aircraft",
            "text",
            None,
            "in a file of several aircraft (icao24/callsign columns), the one to replay",
            example='"4b1805" or "KLM1234"',
        ),
        Option("columns", "path", None, "column map TOML (name or path) for non-canonical CSVs"),
        Option(
            "format",
            "choice",
            "auto",
            "input kind (default: by suffix and header; .ulg is a PX4 ULog)",
            choices=("auto", "telemetry", "ulog", "imu-csv"),
        ),
        Option("rate", "factor", 100.0, "output rate, Hz (default 100)", "Hz", low=1, high=1000),
        Option(
            "outage",
            "duration",
            None,
            "GNSS outage length, e.g. 2000s, 30min, 1.5h (repeat for several windows)",
            "s",
            low=0.0,
            positive=True,
            example='"2000s"',
            repeat=True,
        ),
        Option(
            "outage_start",
            "duration",
            None,
            "start of the matching outage, s since the first sample (default: centred in the "
            "airborne part)",
            "s",
            low=0.0,
            example='"3600"',
            repeat=True,
        ),
        Option(
            "states",
            "choice",
            33,
            "filter states: 33 (all 24 instrument errors) or 15",
            choices=(33, 15),
        ),
        Option(
            "tuning",
            "choice",
            "theoretical",
            "theoretical (the profile's Q, R) or recommended (Q / 10, R x 10)",
            choices=("theoretical", "recommended"),
        ),
        Option("q_scale", help="extra factor on Q", example="0.1", **_SCALE),
        Option("r_scale", help="extra factor on R", example="10", **_SCALE),
        Option("p0_scale", help="extra factor on P0", example="4", **_SCALE),
        Option("open_loop", "flag", False, "no feedback (for comparison)"),
        Option("baro", "flag", False, "barometric height aiding (bounds the vertical channel)"),
        Option("smooth", "flag", False, "also run the RTS smoother (smoother/... in the .rrd)"),
        Option(
            "runs", "int", 20, "seeded realisations (default 20)", low=1, high=100000, example="20"
        ),
        Option(
            "jobs",
            "int",
            None,
            "local worker processes (default: one per core)",
            low=1,
            high=1024,
            example="2",
        ),
        Option("chunk", "int", 4, "runs per task on one ingest", low=1, high=10000, example="4"),
        Option(
            "duration",
            "duration",
            600.0,
            "length of each motion",
            "s",
            low=0.0,
            high=86400.0,
            positive=True,
            example='"600s"',
        ),
        Option(
            "flight_start",
            "duration",
            None,
            "start of the flight window, s (default: cruise)",
            "s",
            low=0.0,
            example='"3600"',
        ),
        Option(
            "max_error",
            "length",
            1000.0,
            "horizontal bound, e.g. 1000m, 2km",
            "m",
            low=0.0,
            positive=True,
            example='"1000m"',
        ),
    )
}

#: the options that decide a filter run's numbers, in the order labels and tables show them
FILTER_OPTIONS = (
    "states",
    "tuning",
    "q_scale",
    "r_scale",
    "p0_scale",
    "open_loop",
    "baro",
    "smooth",
)


def add(parser: argparse.ArgumentParser, *names: str, **overrides: object) -> None:
    """Add the named options to ``parser`` (validated later by :func:`validate`).

    ``overrides`` maps an option name to a replacement default or help text, as
    ``{name: {"default": ..., "help": ...}}``.
    """
    for name in names:
        o = OPTIONS[name]
        spec = dict(overrides.get(name, {}))
        default = spec.get("default", o.default)
        text = spec.get("help", o.help)
        if o.kind == "flag":
            parser.add_argument(o.flag, action="store_true", help=text)
        elif o.repeat:
            parser.add_argument(o.flag, action="append", metavar=o.name.upper(), help=text)
        else:
            parser.add_argument(o.flag, default=default, metavar=o.name.upper(), help=text)


def validate(args: argparse.Namespace) -> argparse.Namespace:
    """Parse and check every declared option present on ``args``, in place: text becomes the
    option's type in SI; a bad value is an :class:`InputError` naming the flag."""
    for name, o in OPTIONS.items():
        if not hasattr(args, name):
            continue
        value = getattr(args, name)
        if value is None or o.kind == "flag":
            continue
        where = f"option {o.flag}"
        if o.repeat:
            setattr(args, name, [o.parse(v, where) for v in value])
        elif isinstance(value, str) or o.kind not in ("text", "path"):
            setattr(args, name, o.parse(value, where))
    return args


def parse(name: str, value: object, where: str, path: str | Path | None = None) -> object:
    """A TOML value of option ``name`` (strict types), checked; see :meth:`Option.parse`."""
    return OPTIONS[name].parse(value, where, path)
