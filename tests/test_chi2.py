"""The written-out chi-square quantile against scipy (the reference) and a published table."""

import numpy as np
import pytest
from scipy.special import gammainc, gammaincc
from scipy.stats import chi2

from fusion.chi2 import chi2_quantile, gamma_p, gamma_q


@pytest.mark.parametrize("a", [0.5, 1.0, 3.0, 4.5, 16.5, 45.0, 300.0, 5000.0])
def test_incomplete_gamma_matches_scipy(a: float) -> None:
    xs = a * np.array([1e-3, 0.1, 0.5, 0.9, 1.0, 1.1, 2.0, 5.0]) + [0, 0, 0, 0, 0, 0, 1, 3]
    # rtol 1e-10: at a = 5000 lgamma's own rounding shows in the 11th digit
    tol = {"rtol": 1e-10, "atol": 1e-15}
    np.testing.assert_allclose([gamma_p(a, x) for x in xs], gammainc(a, xs), **tol)
    np.testing.assert_allclose([gamma_q(a, x) for x in xs], gammaincc(a, xs), **tol)


@pytest.mark.parametrize("dof", [1, 2, 3, 6, 9, 15, 33, 90, 99, 330, 9000])
@pytest.mark.parametrize("p", [1e-6, 0.001, 0.025, 0.05, 0.5, 0.95, 0.975, 0.999, 1 - 1e-9])
def test_quantile_matches_scipy(dof: int, p: float) -> None:
    assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-11)


def test_quantile_published_table() -> None:
    # NIST/SEMATECH e-Handbook 1.3.6.7.4, upper-tail critical values
    assert chi2_quantile(0.95, 1) == pytest.approx(3.841, abs=1e-3)
    assert chi2_quantile(0.99, 10) == pytest.approx(23.209, abs=1e-3)
    assert chi2_quantile(0.05, 20) == pytest.approx(10.851, abs=1e-3)


@pytest.mark.parametrize("p, dof", [(0.0, 3), (1.0, 3), (0.5, 0), (-0.1, 2)])
def test_quantile_refuses_outside_its_domain(p: float, dof: int) -> None:
    with pytest.raises(ValueError):
        chi2_quantile(p, dof)
