"""The chi-square quantile, for the NEES and NIS bands.

Written out (the regularised lower incomplete gamma function by its series and its continued
fraction, Numerical Recipes 3rd ed. §6.2, inverted by safeguarded Newton steps) because
importing ``scipy.special`` for this one number costs 0.18–0.37 s of every ``replay run``'s
start-up (``python -X importtime``). ``tests/test_chi2.py`` checks it against
``scipy.stats.chi2.ppf`` and the published table values.
"""

from __future__ import annotations

import math

_EPS = 1e-15  #: relative accuracy of the series and continued fraction
_TINY = 1e-300  #: Lentz's guard against a zero denominator
_MAX_TERMS = 10_000


def gamma_p(a: float, x: float) -> float:
    """Regularised lower incomplete gamma function P(a, x), ``a > 0``, ``x >= 0``."""
    return _gamma_pq(a, x)[0]


def gamma_q(a: float, x: float) -> float:
    """Its complement Q(a, x) = 1 - P(a, x), accurate where P is close to 1."""
    return _gamma_pq(a, x)[1]


def _gamma_pq(a: float, x: float) -> tuple[float, float]:
    """(P, Q), each from whichever of the series and continued fraction converges."""
    if x <= 0.0:
        return 0.0, 1.0
    log_front = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:  # the series converges fast here
        term = total = 1.0 / a
        ap = a
        for _ in range(_MAX_TERMS):
            ap += 1.0
            term *= x / ap
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        p = total * math.exp(log_front)
        return p, 1.0 - p
    # Q(a, x) by its continued fraction (modified Lentz)
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = _TINY if abs(d) < _TINY else d
        c = b + an / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    q = math.exp(log_front) * h
    return 1.0 - q, q


def chi2_quantile(p: float, dof: float) -> float:
    """The ``p`` quantile (0 < p < 1) of the chi-square distribution with ``dof`` (> 0)
    degrees of freedom: x with P(dof/2, x/2) = p."""
    if not (0.0 < p < 1.0) or dof <= 0:
        raise ValueError(f"chi2_quantile needs 0 < p < 1 and dof > 0, got p={p}, dof={dof}")
    a = dof / 2.0
    # Wilson-Hilferty start, then Newton on P(a, y) - p in y = x/2, kept inside a bracket
    z = _normal_quantile(p)
    y = max(a * (1.0 - 1.0 / (9.0 * a) + z / (3.0 * math.sqrt(a))) ** 3, 1e-8)
    lo, hi = 0.0, math.inf
    upper = p > 0.5  # solve Q(a, y) = 1 - p there: 1 - P would lose the digits
    for _ in range(200):
        f = (1.0 - p) - gamma_q(a, y) if upper else gamma_p(a, y) - p
        if f > 0.0:
            hi = min(hi, y)
        else:
            lo = max(lo, y)
        density = math.exp((a - 1.0) * math.log(y) - y - math.lgamma(a))
        step = f / density if density > 0.0 else math.inf
        new = y - step
        if not (lo < new < hi):  # Newton left the bracket: bisect (or grow it)
            new = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * y
        if abs(new - y) <= 1e-14 * max(y, 1e-300):
            y = new
            break
        y = new
    return 2.0 * y


def _normal_quantile(p: float) -> float:
    """Standard normal quantile to ~1e-3 (a start for Newton only): Tukey's lambda fit."""
    return 4.91 * (p**0.14 - (1.0 - p) ** 0.14)
