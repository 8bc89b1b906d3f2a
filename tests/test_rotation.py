"""fusion.rotation's angle wrapping: the antimeridian, whole turns, bit-exact inside."""

from __future__ import annotations

import numpy as np


def test_wrap_pi_at_the_antimeridian_and_inside_bit_for_bit():
    from fusion.rotation import wrap_2pi, wrap_pi

    inside = np.array([-np.pi + 1e-15, -1.0, 0.0, 1e-300, 3.0, np.pi])
    assert np.array_equal(wrap_pi(inside), inside)  # no rounding of what needs no wrapping
    # the antimeridian from either side, and whole turns away
    got = wrap_pi(np.array([-np.pi, np.pi + 1e-9, -np.pi - 1e-9, 3 * np.pi, 2 * np.pi + 0.5]))
    np.testing.assert_allclose(got, [np.pi, -np.pi + 1e-9, np.pi - 1e-9, np.pi, 0.5], atol=1e-12)
    assert np.all((got > -np.pi) & (got <= np.pi))
    heading = np.array([0.0, 6.0, 2 * np.pi, -1e-20, -0.5, 7.0])
    got = wrap_2pi(heading)
    np.testing.assert_allclose(got, [0.0, 6.0, 0.0, 0.0, 2 * np.pi - 0.5, 7.0 - 2 * np.pi])
    assert np.all((got >= 0.0) & (got < 2 * np.pi))


def test_compiled_wrap_equals_wrap_pi():
    from fusion.rotation import wrap_pi, wrap_pi_one

    a = np.random.default_rng(3).uniform(-20.0, 20.0, 2000)
    a = np.r_[a, np.pi, -np.pi, 0.0, 3 * np.pi]
    assert np.array_equal([wrap_pi_one(x) for x in a], wrap_pi(a))


def test_compiled_rotation_vector_equals_rodrigues():
    from scipy.spatial.transform import Rotation

    from fusion.rotation import rotvec2mat
    from fusion.strapdown import SERIES_ANGLE_RAD, _rotvec2mat

    rng = np.random.default_rng(4)
    # small, up to the end of the kernel's series branch, ordinary, and up to pi
    axes = rng.normal(size=(6, 3))
    edge = [a * u / np.linalg.norm(u) for a in (1e-4, 0.999 * SERIES_ANGLE_RAD) for u in axes]
    vectors = np.r_[
        [[0, 0, 0]],
        rng.normal(0, 1e-7, (20, 3)),
        edge,
        rng.normal(0, 0.3, (20, 3)),
        [[0, 0, np.pi]],
    ]
    out = np.empty((3, 3))
    for v in vectors:
        _rotvec2mat(v, out)
        np.testing.assert_allclose(out, rotvec2mat(v), rtol=0, atol=1e-15)
        np.testing.assert_allclose(out, Rotation.from_rotvec(v).as_matrix(), rtol=0, atol=4e-16)
        np.testing.assert_allclose(out @ out.T, np.eye(3), atol=1e-15)
