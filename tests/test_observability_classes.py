"""The rules of the two notions on closed-form systems (:mod:`fusion.observability_classes`).

Each case has a hand-made matrix M (prior-scaled: unit prior on every state, unit noise) or a
posterior computed from it, P = (I + M^T M)^-1, whose classes follow from the definitions.
"""

from __future__ import annotations

import numpy as np
import pytest

from fusion import observability_classes as cl

NAMES = ["a", "b", "c", "d"]


def _classes(m: np.ndarray, floor: float = cl.NULL_FLOOR) -> list[cl.AlgebraicClass]:
    spec = cl.algebraic_spectrum(m, floor)
    return [cl.algebraic_class(spec, e, NAMES[: m.shape[1]]) for e in np.eye(m.shape[1])]


def test_algebraic_symbols_from_the_three_subspaces():
    """M = diag(30, 0.1, 0): a strong (s = 30), b weak (s = 0.1, between the floor and 1), c
    never seen (s = 0), so a ``+``, b ``*``, c ``-``; no partners."""
    m = np.diag([30.0, 0.1, 0.0])
    got = _classes(m)
    assert [c.symbol for c in got] == ["+", "*", "-"]
    assert got[0].strong_share == pytest.approx(1.0) and got[1].weak_share == pytest.approx(1.0)
    assert got[2].null_share == pytest.approx(1.0) and not any(c.partners for c in got)


def test_a_combination_is_v_with_its_partner_and_the_tolerance_decides():
    """z = a + k b seen strongly (one row, s = 50 sqrt(1 + k^2)): the null direction is
    (k, -1) / sqrt(1 + k^2), so a has a null share k / sqrt(1 + k^2) and b 1 / sqrt(1 + k^2).
    k = 1: both 0.707, both ``v``, each the other's partner with opposite sign. k = 10: a's null
    share 0.995 (only 0.0995 of it observable, below tau = 0.2: ``-``) and b's 0.0995 (within
    tau of orthogonal: ``+``) -- the prior-scaled state that holds almost all of the observed
    sum counts as observed by itself."""
    for k, want in ((1.0, ("v", "v")), (10.0, ("-", "+"))):
        m = 50.0 * np.array([[1.0, k]])
        got = _classes(m)
        assert (got[0].symbol, got[1].symbol) == want, k
        assert got[0].null_share == pytest.approx(k / np.hypot(1, k))
        assert got[1].null_share == pytest.approx(1 / np.hypot(1, k))
    a, b = _classes(50.0 * np.array([[1.0, 1.0]]))
    assert [p.name for p in a.partners] == ["b"] and [p.name for p in b.partners] == ["a"]
    assert a.partners[0].loading == pytest.approx(-1 / np.sqrt(2))


def test_the_floor_makes_a_minute_direction_null_and_robust_says_so():
    """A direction with s = 1.5e-3 is weak at the floor 1e-3 but null at twice the floor: the
    class of its state changes, so it is not robust; a state at s = 30 is."""
    m = np.diag([30.0, 1.5e-3])
    _, got = cl.algebraic_classes(m, np.eye(2), NAMES[:2])
    assert [c.symbol for c in got] == ["+", "*"]
    assert got[0].robust and not got[1].robust


def _posterior(m: np.ndarray) -> np.ndarray:
    return np.linalg.inv(np.eye(m.shape[1]) + m.T @ m)


def test_estimability_a_pair_seen_only_together_is_v_never_plus():
    """z = a + 2 b measured 100 times (unit noise and priors): the information along u = (1, 2)
    / sqrt(5) is N = 100 * 5, so P = I - u u^T N / (1 + N); a keeps sigma ratio sqrt(1 - (1/5)
    N / (1 + N)) = 0.895 and b sqrt(1 - (4/5) N / (1 + N)) = 0.449 -- by the ratio alone b would
    be ``+`` -- and their correlation is close to -1: both ``v``, each the other's partner."""
    m = np.tile([[1.0, 2.0]], (100, 1))
    got = cl.estimability_classes(_posterior(m), np.ones(2), np.eye(2), _Layout(2))
    keep = 500.0 / 501.0
    assert got[1].ratio == pytest.approx(np.sqrt(1 - 0.8 * keep), rel=1e-9)
    assert got[0].ratio == pytest.approx(np.sqrt(1 - 0.2 * keep), rel=1e-9)
    assert [e.symbol for e in got] == ["v", "v"]
    assert got[0].rho > 0.99 and [p.name for p in got[0].partners] == ["b"]


def test_estimability_a_shared_direction_without_a_strong_pair_is_v():
    """z = a + b + c, 100 times: P = I - u u^T N / (1 + N) with u = (1, 1, 1) / sqrt(3) and
    N = 300: each keeps sigma ratio sqrt(1 - N / (3 (1 + N))) = 0.82 (``*`` by the ratio),
    pairwise rho = -1/2 (below 0.9), but the direction that reduces each is two thirds other
    states (>= 50 %): ``v``."""
    m = np.tile([[1.0, 1.0, 1.0]], (100, 1))
    got = cl.estimability_classes(_posterior(m), np.ones(3), np.eye(3), _Layout(3))
    for e in got:
        assert e.ratio == pytest.approx(np.sqrt(1 - 300.0 / (3 * 301.0)), rel=1e-9)
        assert e.rho == pytest.approx(0.5, abs=0.01) and e.shared == pytest.approx(2 / 3, abs=0.01)
        assert e.symbol == "v" and len(e.partners) == 2


def test_estimability_a_state_determined_by_itself_stays_plus_whatever_its_correlation():
    """a measured directly (100 rows) and a + b once: the posterior of a is ~0.1 of its prior,
    and it correlates with b only through the one shared row; below sigma ratio 0.2 it is
    determined, so ``+``."""
    m = np.vstack([np.tile([[1.0, 0.0]], (100, 1)), [[1.0, 1.0]]])
    a = cl.estimability_classes(_posterior(m), np.ones(2), np.eye(2), _Layout(2))[0]
    assert a.ratio < cl.DETERMINED_RATIO and a.symbol == "+"


class _Layout:
    """A layout stand-in of n states named a, b, c, ... with no position or velocity."""

    def __init__(self, n: int) -> None:
        self.names = NAMES[:n]
        self.size = n
        self.index: dict[str, slice] = {"position": slice(0, 0), "velocity": slice(0, 0)}
