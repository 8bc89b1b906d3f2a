"""ingest.frames: known vectors, round trips, covariances, and attitude-angle invariance."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from foundation.units import STANDARD_GRAVITY
from fusion.rotation import euler2mat
from ingest import frames

PAIRS = [
    (frames.ned2nhe, frames.nhe2ned, frames.T_NED2NHE),
    (frames.enu2nhe, frames.nhe2enu, frames.T_ENU2NHE),
    (frames.frd2xyz, frames.xyz2frd, frames.T_FRD2XYZ),
]
IDS = ["ned", "enu", "frd"]

finite = st.floats(-1e6, 1e6, allow_nan=False)
vectors = hnp.arrays(float, hnp.array_shapes(min_dims=1, max_dims=3).map(lambda s: s + (3,)),
                     elements=finite)  # fmt: skip


def test_known_vectors():
    # NED (north 1, east 2, down 3) is north 1, up -3, east 2.
    np.testing.assert_array_equal(frames.ned2nhe([1.0, 2.0, 3.0]), [1.0, -3.0, 2.0])
    np.testing.assert_array_equal(frames.nhe2ned([1.0, -3.0, 2.0]), [1.0, 2.0, 3.0])
    # ENU (east 1, north 2, up 3) is north 2, up 3, east 1.
    np.testing.assert_array_equal(frames.enu2nhe([1.0, 2.0, 3.0]), [2.0, 3.0, 1.0])
    np.testing.assert_array_equal(frames.nhe2enu([2.0, 3.0, 1.0]), [1.0, 2.0, 3.0])
    # FRD (forward 1, right 2, down 3) is forward 1, up -3, right 2.
    np.testing.assert_array_equal(frames.frd2xyz([1.0, 2.0, 3.0]), [1.0, -3.0, 2.0])
    np.testing.assert_array_equal(frames.xyz2frd([1.0, -3.0, 2.0]), [1.0, 2.0, 3.0])


def test_physical_examples():
    g = STANDARD_GRAVITY
    # A level accelerometer at rest: FRD reads (0, 0, -g), ours (0, +g, 0).
    np.testing.assert_array_equal(frames.frd2xyz([0.0, 0.0, -g]), [0.0, g, 0.0])
    # Descending at 5 m/s: NED down +5 is up -5.
    np.testing.assert_array_equal(frames.ned2nhe([0.0, 0.0, 5.0]), [0.0, -5.0, 0.0])
    # Flying east in ENU and NED alike.
    np.testing.assert_array_equal(frames.enu2nhe([100.0, 0.0, 0.0]), [0.0, 0.0, 100.0])
    np.testing.assert_array_equal(frames.ned2nhe([0.0, 100.0, 0.0]), [0.0, 0.0, 100.0])


@pytest.mark.parametrize("t", [frames.T_NED2NHE, frames.T_ENU2NHE, frames.T_FRD2XYZ], ids=IDS)
def test_proper_rotations(t):
    """Signed permutations with det +1: right-handed frames stay right-handed."""
    np.testing.assert_array_equal(t @ t.T, np.eye(3))
    assert np.linalg.det(t) == pytest.approx(1.0)
    assert not t.flags.writeable


@pytest.mark.slow
@pytest.mark.parametrize(("fwd", "back", "t"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(v=vectors)
def test_vector_round_trip_and_norm(fwd, back, t, v):
    out = fwd(v)
    assert out.shape == v.shape
    np.testing.assert_array_equal(back(out), v)
    np.testing.assert_array_equal(np.sort(np.abs(out), axis=-1), np.sort(np.abs(v), axis=-1))


@pytest.mark.parametrize(("fwd", "back", "t"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(a=hnp.arrays(float, (3,), elements=finite), b=hnp.arrays(float, (3,), elements=finite))
def test_cross_product_preserved(fwd, back, t, a, b):
    np.testing.assert_allclose(np.cross(fwd(a), fwd(b)), fwd(np.cross(a, b)), rtol=1e-12,
                               atol=1e-6)  # fmt: skip


@pytest.mark.parametrize(("fwd", "back", "t"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(m=hnp.arrays(float, (2, 3, 3), elements=st.floats(-100.0, 100.0)))
def test_covariance_matches_vectors(fwd, back, t, m):
    """The matrix T of each pair maps a covariance as T P T^T, consistently with its vectors."""
    p = m @ np.swapaxes(m, -1, -2)  # symmetric positive semi-definite, batch of 2
    q = t @ p @ t.T
    np.testing.assert_array_equal(t.T @ q @ t, p)
    # Var(u . x) is the same whichever axes x is written on.
    u = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(fwd(u) @ q @ fwd(u), u @ p @ u, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(("fwd", "back", "t"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(v=vectors)
def test_vectors_are_the_matrix_product(fwd, back, t, v):
    np.testing.assert_array_equal(fwd(v), v @ t.T)
    np.testing.assert_array_equal(back(v), v @ t)


def test_non_finite_components_stay_in_their_axis():
    """An index and a sign, not a product: 0 * inf would smear a NaN into the other axes."""
    out = frames.ned2nhe([np.inf, 1.0, np.nan])
    assert out[0] == np.inf and np.isnan(out[1]) and out[2] == 1.0


def _c_ned_frd(psi, theta, phi):
    """The textbook body(FRD)-to-NED direction cosines of heading, pitch and roll."""
    cp, sp, ct, st_, cf, sf = (np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta),
                               np.cos(phi), np.sin(phi))  # fmt: skip
    return np.array(
        [
            [ct * cp, -cf * sp + sf * st_ * cp, sf * sp + cf * st_ * cp],
            [ct * sp, cf * cp + sf * st_ * sp, -sf * cp + cf * st_ * sp],
            [-st_, sf * ct, cf * ct],
        ]
    )


@settings(max_examples=50)
@given(
    psi=st.floats(0.0, 2 * np.pi),
    theta=st.floats(-1.5, 1.5),
    gamma=st.floats(-np.pi, np.pi),
)
def test_attitude_angles_mean_the_same(psi, theta, gamma):
    """Heading, pitch, roll need no conversion: C_nb = T_ned2nhe C_ned_frd T_xyz2frd."""
    c_nb = frames.T_NED2NHE @ _c_ned_frd(psi, theta, gamma) @ frames.T_XYZ2FRD
    np.testing.assert_allclose(c_nb, euler2mat([psi, theta, gamma]), atol=1e-12)


def test_bad_shapes():
    with pytest.raises(ValueError, match="trailing axis of 3"):
        frames.ned2nhe([1.0, 2.0])
