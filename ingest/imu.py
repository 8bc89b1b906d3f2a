"""The IMU model: instrument-error profiles and the sensor errors of the method's eqs. (10)-(15).

For each triad (gyro: w, accelerometer: a), on body axes X, Y, Z::

    (13) dw_x = Dw_x - w_x dk_x - w_z m_XY + w_y m_XZ
    (14) dw_y = Dw_y - w_y dk_y + w_z m_YX - w_x m_YZ
    (15) dw_z = Dw_z - w_z dk_z - w_y m_ZX + w_x m_ZY

i.e. ``measured = (I + E) true + D`` with ``E = -diag(dk) + M`` and ``M`` the misalignment
matrix of :func:`misalignment_matrix`. Note the method's sign of the scale factor: a positive
``dk`` makes the sensor read *low*. On increments over a step dt the same holds with
``true -> increment`` and ``D -> D dt``. On top come white noise (angle / velocity random walk),
optional bias instability (first-order Gauss-Markov) and optional quantisation (with the
residual carried to the next sample, as pulse-counting sensors do).

Profiles are TOML files (``ingest/profiles/*.toml``) with quantities quoted as ``"value unit"``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fusion.states import BLOCKS, INSTRUMENT_33
from fusion.units import FACTORS, QuantityError, parse_quantity
from ingest.envelope import Envelope, from_table
from replay.errors import InputError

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
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(
            f"the profile cannot be read ({exc}).", "Save it as UTF-8 TOML text.", path=path
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(
            f"the file is not valid TOML ({exc}).", "Fix the syntax.", path=path
        ) from None
    for section, keys in doc.items():
        if section in ("name", "description", "envelope"):
            continue
        if section not in SECTIONS or not isinstance(keys, dict):
            raise InputError(
                f"unknown section [{section}].", f"Sections are {', '.join(SECTIONS)}.", path=path
            )
        for key in keys:
            if key not in SECTIONS[section]:
                raise InputError(
                    f"unknown key '{key}' in [{section}].",
                    f"Known keys: {', '.join(SECTIONS[section])}.",
                    path=path,
                    where=f"[{section}] {key}",
                )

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


def draw_errors(profile: Profile, rng: np.random.Generator) -> dict[str, NDArray]:
    """Draw the constant instrument errors of one unit: block name -> values (SI)."""
    return {name: rng.normal(0.0, sig) for name, sig in profile.sigmas().items()}


def _gauss_markov(
    n: int, dt: float, sigma: float, tau: float, rng: np.random.Generator, x0: NDArray | None
) -> NDArray:
    """(n, 3) first-order Gauss-Markov sequence from ``x0`` (a stationary start if None)."""
    from scipy.signal import lfilter

    a = np.exp(-dt / tau)
    if x0 is None:
        x0 = rng.normal(0.0, sigma, 3)
    drive = rng.normal(0.0, sigma * np.sqrt(1.0 - a * a), (n, 3))
    seq, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * x0)[None, :])
    return seq


def _quantise(inc: NDArray, q: float, carry: NDArray) -> NDArray:
    """Quantise increments, carrying the unreported residual to the next sample.

    ``carry`` (3,) is the residual left by the previous block; it is updated in place.
    """
    if q == 0.0:
        return inc
    total = carry + np.cumsum(inc, axis=0)
    counts = np.round(total / q)
    out = np.diff(counts, axis=0, prepend=0.0) * q
    carry[:] = total[-1] - counts[-1] * q
    return out


@dataclass
class ImuSimulator:
    """Applies one unit's errors to ideal increments, block after block, reproducibly.

    Parameters
    ----------
    profile : the error profile
    errors : drawn constants, by block name (see :func:`draw_errors`)
    rng : generator for the noise (its state advances block by block)
    """

    profile: Profile
    errors: dict[str, NDArray]
    rng: np.random.Generator

    def __post_init__(self) -> None:
        e = self.errors
        self._e_gyro = error_matrix(e["gyro_scale"], e["gyro_misalignment"])
        self._e_accel = error_matrix(e["accel_scale"], e["accel_misalignment"])
        self._carry = {"gyro": np.zeros(3), "accel": np.zeros(3)}
        self._gm_state = {"gyro": None, "accel": None}

    def apply(self, dtheta: NDArray, dvel: NDArray, dt: NDArray) -> tuple[NDArray, NDArray]:
        """Measured increments from ideal ones (K, 3), body axes; dt (K,) s."""
        out = []
        for kind, inc, e_mat, bias in (
            ("gyro", dtheta, self._e_gyro, self.errors["gyro_bias"]),
            ("accel", dvel, self._e_accel, self.errors["accel_bias"]),
        ):
            triad: Triad = getattr(self.profile, kind)
            meas = inc + inc @ e_mat.T + bias[None, :] * dt[:, None]
            if triad.random_walk > 0.0:
                meas += self.rng.normal(0.0, 1.0, inc.shape) * (
                    triad.random_walk * np.sqrt(dt)[:, None]
                )
            if triad.bias_instability > 0.0:
                meas += self._instability(kind, triad, dt) * dt[:, None]
            out.append(_quantise(meas, triad.quantisation, self._carry[kind]))
        return out[0], out[1]

    def _instability(self, kind: str, triad: Triad, dt: NDArray) -> NDArray:
        seq = _gauss_markov(
            len(dt),
            float(np.median(dt)),
            triad.bias_instability,
            triad.correlation_time,
            self.rng,
            self._gm_state[kind],
        )
        self._gm_state[kind] = seq[-1]
        return seq
