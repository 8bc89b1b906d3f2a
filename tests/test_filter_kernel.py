"""The compiled filter loop against its numpy oracle (``tests/reference_filter.py``), for every
filter variant.

Both loops take the same streams; every recorded series must agree to round-off (the two do
the same arithmetic in a different order and through different BLAS calls). The oracle writes
every model piece again in textbook numpy form (F, H, Phi, Q, the Joseph update), so this also
tests each compiled piece in the places the filter uses it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numba
import numpy as np
import pytest

from fusion import error_model, filter_kernel, kalman, measurements
from fusion.filter import FilterConfig, run_filter
from fusion.measurements import point
from fusion.profile import error_matrix, load_profile
from ingest.pipeline import ingest
from tests.reference_filter import run_filter_reference

PROFILE = load_profile("navigation")
#: the same filter model with a GNSS antenna 12 m ahead, 2 m up, 0.5 m right of the IMU
LEVER = dataclasses.replace(PROFILE, lever_arm_b=np.array([12.0, 2.0, 0.5]))
#: with an outage (prediction only) and the fixes back, on the ground and in the air
OUTAGE = (1000.0, 1150.0)

VARIANTS = {
    "33 closed loop": (PROFILE, FilterConfig(outages=(OUTAGE,))),
    "15 states": (PROFILE, FilterConfig(states=15, outages=(OUTAGE,))),
    "open loop": (PROFILE, FilterConfig(open_loop=True, outages=(OUTAGE,))),
    "baro, recommended tuning": (
        PROFILE,
        FilterConfig(baro=True, tuning="recommended", outages=(OUTAGE,)),
    ),
    "transitions kept": (PROFILE, FilterConfig(keep_transition=True, q_scale=2.0, p0_scale=3.0)),
    "lever arm": (LEVER, FilterConfig(outages=(OUTAGE,))),
    "lever arm, 15 states, open loop": (LEVER, FilterConfig(states=15, open_loop=True)),
}


@pytest.fixture(scope="module")
def streams(bundled_segment, tmp_path_factory):
    # alignment at rest, taxi, take-off: the early part of the bundled flight
    csv = bundled_segment(0.0, 1300.0)
    s, _ = ingest(csv, tmp_path_factory.mktemp("kernel") / "seg.mcap")
    return s


def _series(result) -> dict[str, np.ndarray]:
    f, est, lin = result.filt, result.estimate, result.lin_nav
    out = {
        "estimate": f.estimate,
        "truth": f.truth,
        "sigma": f.sigma,
        "covariance": f.covariance,
        "innovation": f.innovation,
        "innovation_sigma": f.innovation_sigma,
        "nis": f.nis,
        "lat": est.lat,
        "lon": est.lon,
        "h": est.h,
        "v_n": est.v_n,
        "euler": est.euler,
        "lin_lat": lin.lat,
        "lin_euler": lin.euler,
        "w_ib_b": result.sensed["w_ib_b"],
        "f_b": result.sensed["f_b"],
    }
    out.update({f"transition/{k}": v for k, v in result.transition.items()})
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", list(VARIANTS))
def test_compiled_loop_matches_numpy_reference(streams, name):
    profile, config = VARIANTS[name]
    ref = run_filter_reference(streams, profile, config)
    fast = run_filter(streams, profile, config)
    a, b = _series(ref), _series(fast)
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        assert x.shape == y.shape, key
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=key)
        ok = ~np.isnan(x)
        # relative to each series' own scale: round-off grows slowly over 1000+ steps
        scale = np.max(np.abs(x[ok])) if ok.any() else 1.0
        np.testing.assert_allclose(y[ok], x[ok], rtol=0, atol=1e-9 * scale + 1e-300, err_msg=key)
    assert ref.events == fast.events
    np.testing.assert_array_equal(ref.gnss_used, fast.gnss_used)


def test_progress_counts_every_epoch(streams):
    seen = []
    res = run_filter(streams, *VARIANTS["15 states"], progress=seen.append)
    assert sum(seen) == len(res.t)


def test_every_compiled_model_piece_caches_by_the_model_sources():
    """numba's own cache=True would keep a caller's stale machine code after an edit of a
    compiled function it calls in another file (or of the aiding-source registry): every
    compiled piece of the model must use the cache keyed by all the model's sources."""
    modules = [error_model, kalman, filter_kernel, measurements, point, *measurements.SOURCES]
    seen = 0
    for mod in modules:
        for name, obj in vars(mod).items():
            if not isinstance(obj, numba.core.dispatcher.Dispatcher):
                continue
            if obj.py_func.__module__ != mod.__name__ and name != "_gravity_derivative":
                continue  # imported from elsewhere
            assert isinstance(obj._cache, error_model._ModelCache), f"{mod.__name__}.{name}"
            seen += 1
    assert seen >= 30
    files = {p.resolve() for p in error_model.model_source_files()}
    for mod in modules:
        assert Path(mod.__file__).resolve() in files, mod.__name__


@pytest.mark.parametrize("m", [1, 3, 6])
def test_update_lu_solves_as_lapack(m):
    """The update's own LU (partial pivoting) against numpy's solve, on innovation covariances
    S = H P H^T + R and on a matrix that needs its rows interchanged."""
    rng = np.random.default_rng(m)
    a = rng.normal(size=(m, m))
    cases = [a @ a.T + np.eye(m) * 1e-3]
    if m > 1:  # a zero diagonal: no column's first pivot lies on it
        cases.append(a - np.diag(a.diagonal()))
    for s in cases:
        b = rng.normal(size=(m, 4))
        lu, piv = np.empty((m, m)), np.empty(m, dtype=np.int64)
        kalman._lu_into(s, lu, piv)
        x = b.copy()
        kalman._lu_solve(lu, piv, x)
        np.testing.assert_allclose(x, np.linalg.solve(s, b), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("size", [1e-5, 1e-2, 0.3])
def test_imu_inverse_by_cofactors_is_lapacks(size):
    """(I + E)^-1 by cofactors against numpy's inverse of I + E, E from the instrument model
    (``fusion.profile.error_matrix``, as the oracle builds it): at the ppm of real instruments
    and far beyond."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        scale, mis = rng.normal(scale=size, size=3), rng.normal(scale=size, size=6)
        a = np.eye(3) + error_matrix(scale, mis)
        out = np.empty((3, 3))
        filter_kernel._imu_inverse_into(scale, mis, out)
        np.testing.assert_allclose(out, np.linalg.inv(a), rtol=0, atol=1e-15 / (1 - 3 * size))
        np.testing.assert_allclose(out @ a, np.eye(3), rtol=0, atol=1e-15 / (1 - 3 * size))
