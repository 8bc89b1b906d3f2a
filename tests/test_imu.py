"""The IMU model against eqs. (10)-(15), and the profiles' parsing."""

import numpy as np
import pytest

from foundation.errors import InputError
from fusion.profile import PROFILES, load_profile
from fusion.states import BLOCKS, INSTRUMENT_33
from ingest.imu import ImuSimulator, _quantise

RNG = np.random.default_rng(7)
DT = np.full(50, 0.01)
TRUE_W = RNG.normal(0, 0.05, (50, 3)) * DT[:, None]  # rad per step
TRUE_F = (np.array([0.5, 9.81, -0.2]) + RNG.normal(0, 0.3, (50, 3))) * DT[:, None]


def one_error(block: str, comp: str, value: float):
    errors = {b: np.zeros(len(BLOCKS[b].components)) for b in INSTRUMENT_33}
    errors[block][BLOCKS[block].components.index(comp)] = value
    sim = ImuSimulator(load_profile("ideal"), errors, np.random.default_rng(0))
    return sim.apply(TRUE_W, TRUE_F, DT)


def expected_delta(u: np.ndarray, bias, dk, m) -> np.ndarray:
    """Eqs. (10)-(15) written out per axis, for increments u (K, 3) over DT."""
    xy, xz, yx, yz, zx, zy = m
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    return np.stack(
        [
            bias[0] * DT - x * dk[0] - z * xy + y * xz,
            bias[1] * DT - y * dk[1] + z * yx - x * yz,
            bias[2] * DT - z * dk[2] - y * zx + x * zy,
        ],
        axis=1,
    )


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
@pytest.mark.parametrize(
    "kind,comp",
    [("bias", c) for c in "xyz"]
    + [("scale", c) for c in "xyz"]
    + [("misalignment", p) for p in ("xy", "xz", "yx", "yz", "zx", "zy")],
)
def test_one_error_at_a_time_follows_the_equations(sensor: str, kind: str, comp: str) -> None:
    value = 1e-3
    d_th, d_v = one_error(f"{sensor}_{kind}", comp, value)
    bias, dk, m = np.zeros(3), np.zeros(3), np.zeros(6)
    if kind == "bias":
        bias["xyz".index(comp)] = value
    elif kind == "scale":
        dk["xyz".index(comp)] = value
    else:
        m[BLOCKS["gyro_misalignment"].components.index(comp)] = value
    true, meas, other, other_true = (
        (TRUE_W, d_th, d_v, TRUE_F) if sensor == "gyro" else (TRUE_F, d_v, d_th, TRUE_W)
    )
    np.testing.assert_allclose(meas - true, expected_delta(true, bias, dk, m), atol=1e-16)
    np.testing.assert_array_equal(other, other_true)  # the other triad is untouched


def test_white_noise_level() -> None:
    prof = load_profile("navigation")
    zero = {b: np.zeros(len(BLOCKS[b].components)) for b in INSTRUMENT_33}
    n = 200_000
    dt = np.full(n, 0.01)
    sim = ImuSimulator(prof, zero, np.random.default_rng(1))
    d_th, d_v = sim.apply(np.zeros((n, 3)), np.zeros((n, 3)), dt)
    assert np.std(d_th) == pytest.approx(prof.gyro.random_walk * 0.1, rel=0.01)
    assert np.std(d_v) == pytest.approx(prof.accel.random_walk * 0.1, rel=0.01)


def test_quantisation_carries_the_residual() -> None:
    inc = np.full((1000, 3), 0.3)
    carry = np.zeros(3)
    out = _quantise(inc, 1.0, carry)
    assert set(np.unique(out)) <= {0.0, 1.0}
    # the sum never drifts from the truth by more than one quantum
    assert np.max(np.abs(np.cumsum(out, 0) - np.cumsum(inc, 0))) <= 0.5 + 1e-12


def test_profiles_load_with_engineering_units() -> None:
    assert {"navigation", "tactical", "mems", "ideal"} <= set(PROFILES)
    nav = load_profile("navigation")
    assert nav.gyro.bias == pytest.approx(np.radians(0.01) / 3600)
    assert nav.accel.bias == pytest.approx(50e-6 * 9.80665)
    assert nav.gyro.scale_factor == pytest.approx(50e-6)
    assert nav.gyro.misalignment == pytest.approx(np.radians(20 / 3600))


@pytest.mark.parametrize(
    "line,message",
    [
        ('bias = "0.01 ppm"', "measures dimensionless, not angular rate"),
        ('bias = "fast deg/h"', "does not start with a number"),
        ('biass = "0.01 deg/h"', "unknown key"),
        # an accelerometer unit on a gyro: once drawn as 146 deg/h without a word
        ('bias = "50 ug"', "'ug' measures acceleration, not angular rate"),
        ('bias = "nan deg/h"', "outside the valid range"),
        ('bias = "-0.01 deg/h"', "outside the valid range"),
        ('bias = "1e9 deg/h"', "outside the valid range"),
        ("bias = 0.01", "has no unit"),
        ("bias = true", "not a quantity"),
        ('bias = "0.01"', "has no unit"),
    ],
)
def test_profile_typos_are_clear_errors(tmp_path, line: str, message: str) -> None:
    text = load_profile("navigation").source and open(load_profile("navigation").source).read()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('bias = "0.01 deg/h"', line, 1))
    with pytest.raises(InputError) as exc:
        load_profile(bad)
    assert message in str(exc.value) and "bad.toml" in str(exc.value)


@pytest.mark.parametrize(
    "old,new,message",
    [
        ('rate = "1 Hz"', 'rate = "0 Hz"', "key 'gnss.rate'"),
        ('horizontal = "3 m"', 'horizontal = "0 m"', "key 'gnss.horizontal'"),
        ('velocity = "0.1 m/s"', 'velocity = "inf m/s"', "key 'gnss.velocity'"),
        ('scale_factor = "50 ppm"', 'scale_factor = "50 %"', "key 'gyro.scale_factor'"),
        ('random_walk = "10 ug/sqrt(Hz)"', 'random_walk = "10 ug"', "velocity random walk"),
    ],
)
def test_profile_ranges_and_dimensions(tmp_path, old: str, new: str, message: str) -> None:
    text = open(load_profile("navigation").source).read()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as exc:
        load_profile(bad)
    assert message in str(exc.value) and "bad.toml" in str(exc.value)


def test_negative_lever_arm_components_are_lengths_not_sigmas(tmp_path) -> None:
    """The README's own example lever arm was once refused as a negative sigma."""
    text = open(load_profile("navigation").source).read()
    own = tmp_path / "own.toml"
    own.write_text(
        text.replace('lever_arm = ["0 m", "0 m", "0 m"]', 'lever_arm = ["10 m", "-1 m", "0 m"]')
    )
    assert load_profile(own).lever_arm_b.tolist() == [10.0, -1.0, 0.0]
