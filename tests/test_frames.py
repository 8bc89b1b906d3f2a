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
    (frames.ned2nhe, frames.nhe2ned, frames.ned2nhe_cov, frames.nhe2ned_cov),
    (frames.enu2nhe, frames.nhe2enu, frames.enu2nhe_cov, frames.nhe2enu_cov),
    (frames.frd2xyz, frames.xyz2frd, frames.frd2xyz_cov, frames.xyz2frd_cov),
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


@pytest.mark.parametrize(("fwd", "back", "fwd_cov", "back_cov"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(v=vectors)
def test_vector_round_trip_and_norm(fwd, back, fwd_cov, back_cov, v):
    out = fwd(v)
    assert out.shape == v.shape
    np.testing.assert_array_equal(back(out), v)
    np.testing.assert_array_equal(np.sort(np.abs(out), axis=-1), np.sort(np.abs(v), axis=-1))


@pytest.mark.parametrize(("fwd", "back", "fwd_cov", "back_cov"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(a=hnp.arrays(float, (3,), elements=finite), b=hnp.arrays(float, (3,), elements=finite))
def test_cross_product_preserved(fwd, back, fwd_cov, back_cov, a, b):
    np.testing.assert_allclose(np.cross(fwd(a), fwd(b)), fwd(np.cross(a, b)), rtol=1e-12,
                               atol=1e-6)  # fmt: skip


@pytest.mark.parametrize(("fwd", "back", "fwd_cov", "back_cov"), PAIRS, ids=IDS)
@settings(max_examples=50)
@given(m=hnp.arrays(float, (2, 3, 3), elements=st.floats(-100.0, 100.0)))
def test_covariance_matches_vectors(fwd, back, fwd_cov, back_cov, m):
    p = m @ np.swapaxes(m, -1, -2)  # symmetric positive semi-definite, batch of 2
    q = fwd_cov(p)
    assert q.shape == p.shape
    np.testing.assert_array_equal(back_cov(q), p)
    np.testing.assert_array_equal(q, np.swapaxes(q, -1, -2))
    # Var(u . x) is the same whichever axes x is written on.
    u = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(fwd(u) @ q @ fwd(u), u @ p @ u, rtol=1e-12, atol=1e-9)


def test_covariance_known():
    p = np.diag([1.0, 4.0, 9.0])  # NED: sigma N 1, E 2, D 3
    np.testing.assert_array_equal(frames.ned2nhe_cov(p), np.diag([1.0, 9.0, 4.0]))
    p = np.zeros((3, 3))
    p[0, 2] = p[2, 0] = 0.5  # FRD: forward and down correlated
    q = frames.frd2xyz_cov(p)
    assert q[0, 1] == q[1, 0] == -0.5 and np.count_nonzero(q) == 2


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
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        frames.ned2nhe_cov(np.eye(2))
