"""Units engineers quote, and the one parser of quoted quantities (``"50 ug"``, ``"2000 s"``).

Every quantity the tool reads — a profile value, a column map's unit or ``[noise]`` entry, a
command-line duration or length — goes through :func:`parse_quantity` or :func:`unit_factor`
with the *dimension* the value must have, so that a length where a rate belongs, ``"50 ug"``
for a gyro drift or ``"2000 m"`` for an outage is refused by name rather than converted.

Units are products and quotients of the names in :data:`UNITS` with integer or ``0.5``
powers: ``m/s^2``, ``deg/sqrt(h)`` (= ``deg/h^0.5``), ``ug/sqrt(Hz)``, ``m/s/sqrt(h)``, ``ft/min``.
There are no general prefixes, on purpose: ``ug`` is micro-g and ``mg`` milli-g (a units
library reads them as micro- and milligrams), ``m`` is always the metre (minutes are ``min``).
Angles count as a dimension of their own, so an angle is never taken for a plain number.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

STANDARD_GRAVITY = 9.80665  #: m/s^2, the g of "micro-g" (CGPM 1901)
FOOT = 0.3048  #: m
KNOT = 1852.0 / 3600.0  #: m/s
NAUTICAL_MILE = 1852.0  #: m
HOUR = 3600.0  #: s
MINUTE = 60.0  #: s

#: a dimension as exponents of (length, time, angle)
Dimension = tuple[Fraction, Fraction, Fraction]


def _dim(length: float = 0, time: float = 0, angle: float = 0) -> Dimension:
    return Fraction(length), Fraction(time), Fraction(angle)


#: the dimensions values are checked against, by the name messages use
DIMENSIONS: dict[str, Dimension] = {
    "dimensionless": _dim(),
    "length": _dim(length=1),
    "time": _dim(time=1),
    "angle": _dim(angle=1),
    "frequency": _dim(time=-1),
    "speed": _dim(length=1, time=-1),
    "acceleration": _dim(length=1, time=-2),
    "angular rate": _dim(time=-1, angle=1),
    "angle random walk": _dim(time=-0.5, angle=1),
    "velocity random walk": _dim(length=1, time=-1.5),
}

#: every unit name: its factor to SI (radians for angles) and its dimension
UNITS: dict[str, tuple[float, Dimension]] = {
    "1": (1.0, DIMENSIONS["dimensionless"]),
    "ppm": (1e-6, DIMENSIONS["dimensionless"]),
    "%": (1e-2, DIMENSIONS["dimensionless"]),
    "rad": (1.0, DIMENSIONS["angle"]),
    "mrad": (1e-3, DIMENSIONS["angle"]),
    "urad": (1e-6, DIMENSIONS["angle"]),
    "deg": (math.pi / 180.0, DIMENSIONS["angle"]),
    "arcmin": (math.pi / 180.0 / 60.0, DIMENSIONS["angle"]),
    "arcsec": (math.pi / 180.0 / 3600.0, DIMENSIONS["angle"]),
    "m": (1.0, DIMENSIONS["length"]),
    "km": (1000.0, DIMENSIONS["length"]),
    "ft": (FOOT, DIMENSIONS["length"]),
    "nmi": (NAUTICAL_MILE, DIMENSIONS["length"]),
    "s": (1.0, DIMENSIONS["time"]),
    "ms": (1e-3, DIMENSIONS["time"]),
    "min": (MINUTE, DIMENSIONS["time"]),
    "h": (HOUR, DIMENSIONS["time"]),
    "Hz": (1.0, DIMENSIONS["frequency"]),
    "kt": (KNOT, DIMENSIONS["speed"]),
    "g": (STANDARD_GRAVITY, DIMENSIONS["acceleration"]),
    "mg": (1e-3 * STANDARD_GRAVITY, DIMENSIONS["acceleration"]),
    "ug": (1e-6 * STANDARD_GRAVITY, DIMENSIONS["acceleration"]),
}


class QuantityError(ValueError):
    """A quantity that cannot be read, or has the wrong dimension.

    ``what`` says what is wrong, ``fix`` how to write it; callers add the file and key (an
    ``InputError``), which this layer does not know.
    """

    def __init__(self, what: str, fix: str) -> None:
        self.what, self.fix = what, fix
        super().__init__(f"{what} {fix}")


_TOKEN = re.compile(r"\s*(sqrt\(|\(|\)|\*|/|\^|[A-Za-z%]+|[0-9.]+)")
_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf))", re.I)


def _tokens(text: str) -> list[str]:
    out, pos = [], 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or not m.group(1):
            if text[pos:].strip():
                raise QuantityError(f"cannot read the unit {text!r}.", _UNIT_HELP)
            break
        out.append(m.group(1))
        pos = m.end()
    return out


_UNIT_HELP = (
    "Units are names like m, ft, s, min, h, deg, rad, deg/h, m/s^2, g, ug, ppm, "
    "combined with * and /, powers ^2 and sqrt(...)."
)


def unit_factor(unit: str, dimension: str | None = None) -> float:
    """The factor that turns a value in ``unit`` into SI, checking its dimension.

    Parameters
    ----------
    unit : str
        A unit expression, e.g. ``"deg/sqrt(h)"``.
    dimension : str, optional
        A key of :data:`DIMENSIONS` the unit must measure; None accepts any.

    Raises
    ------
    QuantityError
        An unknown name, a malformed expression or a unit of another dimension.
    """
    tokens = _tokens(unit.strip())
    if not tokens:
        raise QuantityError("the unit is missing.", _UNIT_HELP)
    factor, dim, rest = _product(tokens, unit)
    if rest:
        raise QuantityError(f"cannot read the unit {unit!r}.", _UNIT_HELP)
    if dimension is not None and dim != DIMENSIONS[dimension]:
        raise QuantityError(
            f"{unit!r} measures {dimension_name(dim)}, not {dimension}.",
            f"Use a unit of {dimension}, such as {', '.join(units_of(dimension)[:6])}.",
        )
    return factor


def _product(tokens: list[str], text: str) -> tuple[float, Dimension, list[str]]:
    factor, dim, tokens = _power(tokens, text)
    while tokens and tokens[0] in ("*", "/"):
        op, (f, d, tokens) = tokens[0], _power(tokens[1:], text)
        if op == "*":
            factor, dim = factor * f, tuple(a + b for a, b in zip(dim, d, strict=True))
        else:
            factor, dim = factor / f, tuple(a - b for a, b in zip(dim, d, strict=True))
    return factor, dim, tokens


def _power(tokens: list[str], text: str) -> tuple[float, Dimension, list[str]]:
    if not tokens:
        raise QuantityError(f"the unit {text!r} ends too early.", _UNIT_HELP)
    head, tokens = tokens[0], tokens[1:]
    if head in ("sqrt(", "("):
        factor, dim, tokens = _product(tokens, text)
        if not tokens or tokens[0] != ")":
            raise QuantityError(f"a bracket of {text!r} is not closed.", _UNIT_HELP)
        tokens = tokens[1:]
        if head == "sqrt(":
            factor, dim = math.sqrt(factor), tuple(x / 2 for x in dim)
    elif head in UNITS:
        factor, dim = UNITS[head]
    elif head == "1" or head.replace(".", "", 1).isdigit():
        raise QuantityError(f"{text!r} has a number inside the unit.", _UNIT_HELP)
    else:
        close = [u for u in UNITS if u.lower() == head.lower()]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise QuantityError(f"{head!r} is not a unit this tool knows{hint}.", _UNIT_HELP)
    if tokens and tokens[0] == "^":
        if len(tokens) < 2:
            raise QuantityError(f"the power in {text!r} is missing.", _UNIT_HELP)
        try:
            exponent = Fraction(tokens[1])
        except ValueError:
            raise QuantityError(f"{tokens[1]!r} is not a power.", _UNIT_HELP) from None
        if exponent.denominator not in (1, 2):
            raise QuantityError(f"the power {tokens[1]} is not a whole or half.", _UNIT_HELP)
        factor, dim, tokens = (
            factor ** float(exponent),
            tuple(x * exponent for x in dim),
            tokens[2:],
        )
    return factor, dim, tokens


def parse_quantity(
    text: object,
    dimension: str,
    *,
    default_unit: str | None = None,
    example: str | None = None,
) -> float:
    """A quoted quantity, ``"value unit"`` (the space optional: ``"2000s"``), in SI.

    Parameters
    ----------
    text : str or number
        What the user wrote. A bare number is accepted only with ``default_unit``.
    dimension : str
        A key of :data:`DIMENSIONS` the unit must measure.
    default_unit : str, optional
        The unit of a bare number (the command line's seconds, for instance).
    example : str, optional
        A right value, for the message.

    Returns
    -------
    float
        The value in SI (radians for angles). It may be negative, zero or non-finite: ranges
        are the caller's to check, because they differ (a lever arm may be negative, a sigma
        may not).
    """
    example = example or f'"{_example(dimension)}"'
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise QuantityError(
            f"{text!r} is not a quantity.", f"Write a value and a unit in quotes, like {example}."
        )
    if isinstance(text, int | float):
        if default_unit is None:
            raise QuantityError(
                f"{text!r} has no unit.", f"Write a value and a unit in quotes, like {example}."
            )
        text = str(text)
    m = _NUMBER.match(text)
    if m is None:
        raise QuantityError(f"{text!r} does not start with a number.", f"Write it like {example}.")
    value = float(m.group(1))
    unit = text[m.end() :].strip()
    if not unit:
        if default_unit is None:
            raise QuantityError(f"{text!r} has no unit.", f"Write it like {example}.")
        unit = default_unit
    try:
        return value * unit_factor(unit, dimension)
    except QuantityError as exc:
        raise QuantityError(f"in {text!r}, {exc.what}", exc.fix) from None


def dimension_name(dim: Dimension) -> str:
    """The name of a dimension, or its exponents when it has none."""
    for name, d in DIMENSIONS.items():
        if d == dim:
            return name
    parts = [f"{b}^{e}" for b, e in zip(("length", "time", "angle"), dim, strict=True) if e]
    return " ".join(parts) or "dimensionless"


def units_of(dimension: str) -> list[str]:
    """The unit names of :data:`UNITS` that measure ``dimension`` (for messages)."""
    return [u for u, (_, d) in UNITS.items() if d == DIMENSIONS[dimension]] or [
        _example(dimension).split(" ", 1)[1]
    ]


_EXAMPLES = {
    "dimensionless": "100 ppm",
    "length": "10 m",
    "time": "2000 s",
    "angle": "20 arcsec",
    "frequency": "1 Hz",
    "speed": "0.1 m/s",
    "acceleration": "50 ug",
    "angular rate": "0.01 deg/h",
    "angle random walk": "0.002 deg/sqrt(h)",
    "velocity random walk": "10 ug/sqrt(Hz)",
}


def _example(dimension: str) -> str:
    return _EXAMPLES[dimension]


#: plain factors of the common names and composites, for code that converts known units
FACTORS: dict[str, float] = {name: factor for name, (factor, _) in UNITS.items()} | {
    u: unit_factor(u)
    for u in (
        "rad/s",
        "deg/s",
        "deg/h",
        "deg/sqrt(h)",
        "rad/sqrt(s)",
        "m/s^2",
        "m/s/sqrt(h)",
        "ug/sqrt(Hz)",
        "m/s/sqrt(s)",
        "m/s",
        "ft/min",
    )
}
