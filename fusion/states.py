"""The error-state layout, declared once by name (method eq. (19) and section 4).

Use ``layout.index["gyro_bias"]`` (a slice) or ``layout.pos("gyro_bias", "x")`` (an int);
never a bare index. ``LAYOUT_33`` is the full model, ``LAYOUT_15`` the "without detailing"
variant (navigation errors and zero offsets only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from foundation.units import STANDARD_GRAVITY

AXES = ("x", "y", "z")
MISALIGNMENT_PAIRS = ("xy", "xz", "yx", "yz", "zx", "zy")  #: m_ij: axis i rotated about axis j


@dataclass(frozen=True)
class Block:
    """A named group of states.

    name : identifier used in code and entity paths (``gyro_bias``)
    components : the names of its members (``("x", "y", "z")``)
    unit : SI unit of the state; display_unit and display_scale : how engineers quote it
    """

    name: str
    components: tuple[str, ...]
    unit: str
    display_unit: str
    display_scale: float
    kind: str  # "navigation" or "instrument"
    description: str


_DEG_H = math.degrees(1.0) * 3600.0  # rad/s -> deg/h
_UG = 1e6 / STANDARD_GRAVITY  # m/s^2 -> micro-g
_ARCSEC = math.degrees(1.0) * 3600.0
_ARCMIN = math.degrees(1.0) * 60.0

BLOCKS = {
    "position": Block(
        "position",
        ("lon", "lat", "h"),
        "rad, rad, m",
        "m",  # recordings show d lambda, d phi as metres east and north
        1.0,
        "navigation",
        "longitude, latitude and height errors (d lambda, d phi, dh)",
    ),
    "velocity": Block(
        "velocity",
        ("north", "up", "east"),
        "m/s",
        "m/s",
        1.0,
        "navigation",
        "ground-velocity errors on N, H, E",
    ),
    "attitude": Block(
        "attitude",
        ("heading", "pitch", "roll"),
        "rad",
        "arcmin",
        _ARCMIN,
        "navigation",
        "Euler-angle errors (d psi, d theta, d gamma)",
    ),
    "gyro_bias": Block(
        "gyro_bias", AXES, "rad/s", "deg/h", _DEG_H, "instrument", "gyro zero offsets (drift) Dw_i"
    ),
    "accel_bias": Block(
        "accel_bias", AXES, "m/s^2", "ug", _UG, "instrument", "accelerometer zero offsets Da_i"
    ),
    "gyro_scale": Block(
        "gyro_scale", AXES, "1", "ppm", 1e6, "instrument", "gyro scale-factor errors dk_w_i"
    ),
    "accel_scale": Block(
        "accel_scale",
        AXES,
        "1",
        "ppm",
        1e6,
        "instrument",
        "accelerometer scale-factor errors dk_a_i",
    ),
    "gyro_misalignment": Block(
        "gyro_misalignment",
        MISALIGNMENT_PAIRS,
        "rad",
        "arcsec",
        _ARCSEC,
        "instrument",
        "gyro misalignment angles w_ij",
    ),
    "accel_misalignment": Block(
        "accel_misalignment",
        MISALIGNMENT_PAIRS,
        "rad",
        "arcsec",
        _ARCSEC,
        "instrument",
        "accelerometer misalignment angles a_ij",
    ),
    "baro_bias": Block(
        "baro_bias",
        ("h",),
        "m",
        "m",
        1.0,
        "instrument",
        "barometric height offset (a state only with baro aiding)",
    ),
}

NAVIGATION = ("position", "velocity", "attitude")
INSTRUMENT_33 = (
    "gyro_bias",
    "accel_bias",
    "gyro_scale",
    "accel_scale",
    "gyro_misalignment",
    "accel_misalignment",
)
INSTRUMENT_15 = ("gyro_bias", "accel_bias")


@dataclass(frozen=True)
class Layout:
    """An ordered set of blocks with their index ranges."""

    blocks: tuple[str, ...]
    index: dict[str, slice] = field(init=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        index, start = {}, 0
        for name in self.blocks:
            n = len(BLOCKS[name].components)
            index[name] = slice(start, start + n)
            start += n
        object.__setattr__(self, "index", index)
        object.__setattr__(self, "size", start)

    def pos(self, block: str, component: str) -> int:
        """The index of one state, e.g. ``pos("gyro_scale", "x")``."""
        return self.index[block].start + BLOCKS[block].components.index(component)

    def has(self, block: str) -> bool:
        return block in self.index

    @property
    def names(self) -> list[str]:
        """``block/component`` for every state, in order (entity-path friendly)."""
        return [f"{b}/{c}" for b in self.blocks for c in BLOCKS[b].components]

    @property
    def instrument_blocks(self) -> tuple[str, ...]:
        return tuple(b for b in self.blocks if BLOCKS[b].kind == "instrument")

    @property
    def navigation(self) -> slice:
        return slice(0, self.index["attitude"].stop)

    @property
    def instrument(self) -> slice:
        return slice(self.index["attitude"].stop, self.size)

    def display_scales(self) -> list[float]:
        return [BLOCKS[b].display_scale for b in self.blocks for _ in BLOCKS[b].components]


LAYOUT_33 = Layout(NAVIGATION + INSTRUMENT_33)
LAYOUT_15 = Layout(NAVIGATION + INSTRUMENT_15)
#: every state any layout uses: the error model is built on this and restricted
LAYOUT_ALL = Layout(NAVIGATION + INSTRUMENT_33 + ("baro_bias",))


def layout_for(n_states: int, baro: bool = False) -> Layout:
    """The layout with ``n_states`` IMU-model states (33 or 15), plus the baro offset if aided."""
    layouts = {LAYOUT_33.size: LAYOUT_33, LAYOUT_15.size: LAYOUT_15}
    if n_states not in layouts:
        raise ValueError(f"no layout with {n_states} states; use 33 or 15")
    base = layouts[n_states]
    return Layout(base.blocks + ("baro_bias",)) if baro else base
