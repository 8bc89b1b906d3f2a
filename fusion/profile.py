"""Error profiles of a unit's sensors, and the sensor-error model of the method's eqs. (10)-(15).

For each triad (gyro: w, accelerometer: a), on body axes X, Y, Z::

    (13) dw_x = Dw_x - w_x dk_x - w_z m_XY + w_y m_XZ
    (14) dw_y = Dw_y - w_y dk_y + w_z m_YX - w_x m_YZ
    (15) dw_z = Dw_z - w_z dk_z - w_y m_ZX + w_x m_ZY

i.e. ``measured = (I + E) true + D`` with ``E = -diag(dk) + M`` and ``M`` the misalignment
matrix of :func:`misalignment_matrix`. Note the method's sign of the scale factor: a positive
``dk`` makes the sensor read *low*.

A profile is what the data are generated with (:mod:`ingest.imu` draws the errors and the
noise) and what the filter models (:mod:`fusion.filter` tunes Q, R and P0 from it), so it lives
here, below both. Profiles are TOML files (``fusion/profiles/*.toml``) with quantities quoted as
``"value unit"``, every key declared once in :data:`SECTIONS` with its dimension and range; an
optional ``[envelope]`` declares the limits of the vehicle's motion (:class:`Envelope`, checked
by :mod:`ingest.envelope`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError
from foundation.input_files import read_toml, refuse_unknown
from foundation.units import FACTORS, STANDARD_GRAVITY, QuantityError, parse_quantity
from fusion.states import BLOCKS, INSTRUMENT_33

PROFILE_DIR = Path(__file__).parent / "profiles"
PROFILES = tuple(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))


@dataclass(frozen=True)
class Key:
    """One profile key: the dimension of its value and its valid range (SI, inclusive; a
    ``positive`` key must be above ``low``)."""

    dimension: str
    low: float = 0.0
    high: float = math.inf
    positive: bool = False


def _triad_keys(rate: str, walk: str, step: str, bias_max: float) -> dict[str, Key]:
    return {
        "bias": Key(rate, high=bias_max),
        "scale_factor": Key("dimensionless", high=0.1),
        "misalignment": Key("angle", high=5.0 * FACTORS["deg"]),
        "random_walk": Key(walk),
        "bias_instability": Key(rate, high=bias_max),
        "correlation_time": Key("time", positive=True),
        "quantisation": Key(step),
    }


#: every section and key of a profile, declared once; ranges refuse what no instrument has
SECTIONS: dict[str, dict[str, Key]] = {
    "gyro": _triad_keys("angular rate", "angle random walk", "angle", 1000.0 * FACTORS["deg/h"]),
    "accel": _triad_keys("acceleration", "velocity random walk", "speed", 0.1 * FACTORS["g"]),
    "gnss": {
        "rate": Key("frequency", high=100.0, positive=True),
        "horizontal": Key("length", high=1000.0, positive=True),
        "vertical": Key("length", high=1000.0, positive=True),
        "velocity": Key("speed", high=100.0, positive=True),
        "lever_arm": Key("length", low=-100.0, high=100.0),
    },
    "baro": {"noise": Key("length", positive=True), "bias": Key("length")},
    "initial": {
        "position": Key("length", positive=True),
        "velocity": Key("speed", positive=True),
        "tilt": Key("angle", high=FACTORS["deg"] * 90.0, positive=True),
        "heading": Key("angle", high=FACTORS["deg"] * 180.0, positive=True),
    },
}
_TRIAD_KEYS = tuple(SECTIONS["gyro"])


@dataclass(frozen=True)
class Triad:
    """Error parameters of one sensor triad, SI (rad/s or m/s^2 for biases).

    bias, scale_factor, misalignment : 1-sigma of the constants drawn per run
    random_walk : white-noise density (rad/sqrt(s) or m/s/sqrt(s))
    bias_instability : 1-sigma of the Gauss-Markov bias; correlation_time : its tau (s)
    quantisation : increment quantum (rad or m/s); 0 = off
    """

    bias: float
    scale_factor: float
    misalignment: float
    random_walk: float
    bias_instability: float
    correlation_time: float
    quantisation: float


@dataclass(frozen=True)
class Profile:
    """An IMU/GNSS/baro error profile (all SI)."""

    name: str
    description: str
    source: str
    gyro: Triad
    accel: Triad
    gnss_rate_hz: float
    gnss_sigma_pos: NDArray  # (3,) m on (N, H, E)
    gnss_sigma_vel: float
    lever_arm_b: NDArray  # (3,) m, body axes
    baro_noise: float
    baro_bias: float
    initial_position: float
    initial_velocity: float
    initial_tilt: float
    initial_heading: float
    quoted: dict  # the TOML as written, for provenance
    envelope: Envelope | None = None  # [envelope]: the motion's limits (None: a transport's)

    def sigmas(self) -> dict[str, NDArray]:
        """1-sigma of every instrument-error block, by layout block name (SI)."""
        out = {}
        for name in INSTRUMENT_33:
            triad = self.gyro if name.startswith("gyro") else self.accel
            kind = name.split("_", 1)[1]
            value = {
                "bias": triad.bias,
                "scale": triad.scale_factor,
                "misalignment": triad.misalignment,
            }[kind]
            out[name] = np.full(len(BLOCKS[name].components), value)
        return out


def _quantity(text: object, key: Key, path: Path, where: str) -> float:
    """A quoted profile value in SI, its dimension, finiteness and range checked."""
    try:
        value = parse_quantity(text, key.dimension)
    except QuantityError as exc:
        raise InputError(exc.what, exc.fix, path=path, where=f"key '{where}'") from None
    low_ok = value > key.low if key.positive else value >= key.low
    if not (math.isfinite(value) and low_ok and value <= key.high):
        raise InputError(
            f"{text!r} is outside the valid range.",
            f"This key takes a finite value {'above' if key.positive else 'from'} "
            f"{_si(key.low, key.dimension)}"
            + ("" if math.isinf(key.high) else f" up to {_si(key.high, key.dimension)}")
            + ".",
            path=path,
            where=f"key '{where}'",
        )
    return value


def _si(value: float, dimension: str) -> str:
    unit = {"angle": "rad", "angular rate": "rad/s", "acceleration": "m/s^2", "frequency": "Hz"}
    unit |= {"length": "m", "time": "s", "speed": "m/s", "dimensionless": ""}
    return f"{value:g} {unit.get(dimension, 'SI')}".strip()


def load_profile(name_or_path: str | Path) -> Profile:
    """Load a profile by name (``navigation``, ``tactical``, ``mems``, ``ideal``) or TOML path."""
    path = Path(name_or_path)
    if not path.suffix and (PROFILE_DIR / f"{name_or_path}.toml").exists():
        path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise InputError(
            f"there is no IMU profile {str(name_or_path)!r}"
            + (" (that is a folder)." if path.is_dir() else "."),
            f"Give one of {', '.join(PROFILES)} or the path of a TOML profile.",
        )
    doc = read_toml(path, "the profile")
    for section, keys in doc.items():
        if section in ("name", "description", "envelope"):
            continue
        if section not in SECTIONS or not isinstance(keys, dict):
            raise InputError(
                f"unknown section [{section}].", f"Sections are {', '.join(SECTIONS)}.", path=path
            )
        refuse_unknown(keys, SECTIONS[section], path=path, where=f"[{section}]")

    def get(section: str, key: str) -> float:
        try:
            raw = doc[section][key]
        except KeyError:
            raise InputError(
                f"the key '{key}' is missing from [{section}].",
                "Every key of the shipped profiles is required.",
                path=path,
            ) from None
        return _quantity(raw, SECTIONS[section][key], path, f"{section}.{key}")

    def triad(section: str) -> Triad:
        return Triad(**{k: get(section, k) for k in _TRIAD_KEYS})

    lever = doc.get("gnss", {}).get("lever_arm", ["0 m"] * 3)
    if not isinstance(lever, list) or len(lever) != 3:
        raise InputError(
            "lever_arm must be a list of three lengths.",
            'Write lever_arm = ["10 m", "-1 m", "0 m"] (X, Y, Z).',
            path=path,
        )
    horizontal, vertical = get("gnss", "horizontal"), get("gnss", "vertical")
    return Profile(
        name=str(doc.get("name", path.stem)),
        description=str(doc.get("description", "")),
        source=str(path),
        gyro=triad("gyro"),
        accel=triad("accel"),
        gnss_rate_hz=get("gnss", "rate"),
        gnss_sigma_pos=np.array([horizontal, vertical, horizontal]),
        gnss_sigma_vel=get("gnss", "velocity"),
        lever_arm_b=np.array(
            [_quantity(q, SECTIONS["gnss"]["lever_arm"], path, "gnss.lever_arm") for q in lever]
        ),
        baro_noise=get("baro", "noise"),
        baro_bias=get("baro", "bias"),
        initial_position=get("initial", "position"),
        initial_velocity=get("initial", "velocity"),
        initial_tilt=get("initial", "tilt"),
        initial_heading=get("initial", "heading"),
        quoted=doc,
        envelope=from_table(doc["envelope"], path) if "envelope" in doc else None,
    )


def misalignment_matrix(m: NDArray) -> NDArray:
    """The matrix M of eqs. (10)-(15) from the six angles (xy, xz, yx, yz, zx, zy), rad.

    ``m[..., 6]`` -> ``(..., 3, 3)``; the measured-minus-true part is ``M @ true``.
    """
    m = np.asarray(m, dtype=float)
    if m.ndim == 1:  # the filter's per-step case: skip the stacking machinery
        xy, xz, yx, yz, zx, zy = m
        return np.array([[0.0, xz, -xy], [-yz, 0.0, yx], [zy, -zx, 0.0]])
    xy, xz, yx, yz, zx, zy = (m[..., i] for i in range(6))
    z = np.zeros_like(xy)
    return np.stack(
        [np.stack([z, xz, -xy], -1), np.stack([-yz, z, yx], -1), np.stack([zy, -zx, z], -1)], -2
    )


def error_matrix(scale: NDArray, misalignment: NDArray) -> NDArray:
    """E = -diag(dk) + M, so that measured = (I + E) true + bias (method's sign of dk)."""
    return -np.diag(np.asarray(scale, dtype=float)) + misalignment_matrix(misalignment)


@dataclass(frozen=True)
class Envelope:
    """Limits of the reconstructed motion (SI: m/s^2 as multiples of g are given in g here
    for readability: ``*_g`` in g, ``roll_rate_dps`` in deg/s, distances in m)."""

    forward_g: tuple[float, float] = (-0.5, 0.5)
    right_g: tuple[float, float] = (-0.2, 0.2)
    up_g: tuple[float, float] = (0.5, 1.6)
    roll_rate_dps: float = 15.0
    load_factor_g: float = 2.5
    track_median_m: float = 30.0
    track_p95_m: float = 120.0


#: a transport aircraft in normal operation (module docstring)
TRANSPORT = Envelope()


#: ``[envelope]`` keys of a profile: key -> (Envelope field, dimension, a pair of limits?)
PROFILE_KEYS = {
    "forward": ("forward_g", "acceleration", True),
    "right": ("right_g", "acceleration", True),
    "up": ("up_g", "acceleration", True),
    "roll_rate": ("roll_rate_dps", "angular rate", False),
    "load_factor": ("load_factor_g", "acceleration", False),
    "track_median": ("track_median_m", "length", False),
    "track_p95": ("track_p95_m", "length", False),
}
_EXAMPLE = (
    '[envelope]\nforward = ["-1 g", "1 g"]\nright = ["-0.5 g", "0.5 g"]\nup = ["-1 g", "6 g"]\n'
    'roll_rate = "200 deg/s"\nload_factor = "6 g"\ntrack_median = "30 m"\ntrack_p95 = "120 m"'
)


def from_table(table: dict, path) -> Envelope:
    """An :class:`Envelope` from a profile's ``[envelope]`` table (missing keys: transport's).

    Accelerations are quoted (``"1.5 g"``, ``"3 m/s^2"``), the roll rate as an angular rate,
    the track distances as lengths; forward, right and up as ``[low, high]``.
    """
    scale = {"acceleration": STANDARD_GRAVITY, "angular rate": FACTORS["deg/s"], "length": 1.0}
    values: dict[str, object] = {}
    refuse_unknown(table, PROFILE_KEYS, path=path, where="[envelope]", example=_EXAMPLE)
    for key, raw in table.items():
        name, dim, pair = PROFILE_KEYS[key]
        items = raw if pair else [raw]
        if not isinstance(items, list) or len(items) != (2 if pair else 1):
            raise InputError(
                f"[envelope] {key} must be {'a list of two quantities' if pair else 'a quantity'}.",
                f"For example\n{_EXAMPLE}",
                path=path,
                where=f"[envelope] {key}",
            )
        try:
            q = [parse_quantity(x, dim) / scale[dim] for x in items]
        except QuantityError as exc:
            raise InputError(exc.what, exc.fix, path=path, where=f"[envelope] {key}") from None
        if pair and not q[0] < q[1]:
            raise InputError(
                f"[envelope] {key} has its low limit {q[0]:g} not below its high limit {q[1]:g}.",
                "Write [low, high].",
                path=path,
                where=f"[envelope] {key}",
            )
        values[name] = (q[0], q[1]) if pair else q[0]
    return Envelope(**values)
