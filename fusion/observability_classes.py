"""Observability classes: the algebraic notion and the estimability notion, side by side.

Both use the method's four symbols (section 5) for a quantity ``c^T x`` -- one state, or a
linear combination such as a total sensor error of eqs. (10)-(15):

====  =====================================================================================
``+`` well observable
``*`` weakly observable
``v`` observable only in a linear combination (with the *partners* named)
``-`` not observable
====  =====================================================================================

Everything is in **prior-scaled** coordinates ``x~ = D^-1 x`` (D: the a-priori 1-sigma of each
state, :func:`fusion.observability_measures.prior_sigma`) with measurements divided by their noise
sigma, so that units do not decide: a singular value s of the scaled matrix M means that the
motion's measurements carry ``s^2`` times the prior's information along that direction.

Algebraic classes (:func:`algebraic_class`)
-------------------------------------------
The method's definition: the observability matrix of the motion, noise-free and prior-free in
everything but the scale. ``M = U S V^T`` splits the prior-scaled state space into three
subspaces of right singular vectors: **strong** (``s >= STRONG_SINGULAR`` = 1: the motion's
measurements alone pin that direction to its prior sigma or better), **weak** (``NULL_FLOOR <
s < 1``) and the **null space** N (``s <= NULL_FLOOR``, or ``RANK_RTOL`` of the largest). A unit
quantity c has a share (the norm of its projection) in each, ``null^2 + weak^2 + strong^2 = 1``:

* ``-`` when its share outside N is at most ``ORTHOGONAL_TOL`` (0.2): it lies in the null space;
* ``v`` when both its null share and its share outside N exceed the tolerance: only a
  combination is observable. The *partners* are the other states of the unobservable direction
  nearest to c, ``w = P_N c / |P_N c|`` (the states that cancel c in it), largest first;
* ``+`` when it is orthogonal to N (null share <= tolerance) and its share outside the strong
  subspace is at most the tolerance too;
* ``*`` when it is orthogonal to N but more than the tolerance of it lies in weak directions.

The tolerance is needed because a prior-scaled state can lie a few per cent along an
unobservable direction: at rest the north and vertical gyro drifts enter the tilt/offset null
directions with 5 % of their length (Earth rate times the tilt prior over the drift prior),
which no engineer would call "only in combination"; a heading error (29 % there) is.

The null floor is the algebraic notion's one concession to numbers. Exactly unobservable
directions of the nominal model sit at rounding level (~1e-13 in these units) or, lifted by the
RK4 transitions, at <= 1e-5 (1.4e-9 of s_max, the common rotation on all nine motions). Flight
motions, however, also have a continuum of real but minute singular values down to 1e-9: the
normal gravity changing along a 70 km leg, Earth curvature, the transport rate. ``NULL_FLOOR =
1e-3`` (information 1e-6 of the prior's: a million repetitions of the motion to halve a sigma)
counts those as unobservable. Where the spectrum is a continuum around the floor a class can
depend on it; :func:`algebraic_classes` says for every quantity whether its symbol is the same
with the floor halved and doubled (``robust``).

Estimability classes (:func:`estimability_class`)
-------------------------------------------------
What a Kalman filter with the given priors, noise and duration actually achieves: the posterior
P normalised by the prior, ``P~ = D^-1 P D^-1`` (Ham and Brown), the sigma ratio ``r =
sqrt(c^T P~ c)`` and the loading on the observed eigen-directions, classed by
:func:`fusion.observability_measures.symbol_of` (``+`` r < 0.5, ``*`` r < 0.9, ``v`` when
unreduced but loading >= 0.03 on the directions reduced to half, ``-``). Then the combination
test: a quantity reduced (``+`` or ``*``) but not determined by itself (sigma ratio at least
``DETERMINED_RATIO`` = 0.2, the algebraic tolerance: below it the residual is under 4 % of the
prior variance, whatever it correlates with) is ``v``, never ``+``, when

* its posterior correlation with another state reaches ``RHO_COMBINATION`` (0.9): what is left of
  its uncertainty is that state's; or
* the reduction is shared along one direction with other states: the eigen-direction of ``P~``
  that contributes most of its reduction holds ``SHARED_DIRECTION`` (half) or more outside the
  quantity itself.

Position and velocity errors are measured directly at every fix, so a posterior correlation
with them (the current velocity error and the accelerometer error the filter is learning move
together) is no combination: they are never partners, and the shared share counts the other
states only. Attitude errors are not measured and stay candidates (the tilt of a level unit is
the textbook partner of a horizontal accelerometer offset). The partners are the correlated
states and the other states of that direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fusion import observability_measures as om
from fusion.blas_threads import single_threaded_blas

# --- settings -----------------------------------------------------------------------------------

#: a singular value of the prior-scaled M at or below this is a null direction: it carries at
#: most 1e-6 of the prior's information (see the module docstring)
NULL_FLOOR = 1e-3
#: and at or below this fraction of the largest (numerics only; far below the floor here)
RANK_RTOL = om.RANK_RTOL
#: a unit quantity is orthogonal to the null space when at most this much of it (prior-scaled
#: length; 4 % of its variance) lies in it, and in the null space when at most this much lies
#: outside
ORTHOGONAL_TOL = 0.2
#: singular value from which a direction is strong: the motion's measurements alone carry at
#: least the prior's information along it (sigma ratio 1/sqrt(2) or better with the prior)
STRONG_SINGULAR = 1.0
#: the floors at which :func:`algebraic_classes` checks that a class does not depend on the floor
FLOOR_CHECK = (0.5, 2.0)
#: posterior |rho| at which a reduced quantity counts as observed only together with a partner
RHO_COMBINATION = 0.9
#: sigma ratio below which a quantity is determined by itself, whatever its correlations
DETERMINED_RATIO = ORTHOGONAL_TOL
#: share of the reducing eigen-direction held by other states that makes the reduction shared
SHARED_DIRECTION = 0.5
#: partners are listed, largest first, until they hold this share of what is not the quantity
PARTNER_SHARE = 0.9
#: at most this many partners, each with at least this loading
MAX_PARTNERS = 4
PARTNER_MIN_LOADING = 0.05

SYMBOLS = om.CLASS_SYMBOLS


# --- common -------------------------------------------------------------------------------------


@dataclass
class Partner:
    """A state sharing a combination: name and signed loading in the shared direction."""

    name: str
    loading: float

    def __str__(self) -> str:
        return f"{self.name} ({self.loading:+.2f})"


def partners_of(
    direction: NDArray, names: list[str], support: NDArray, share: float = PARTNER_SHARE
) -> list[Partner]:
    """The states of a unit ``direction`` (n,) outside ``support`` (n,) bool, largest first,
    until they hold ``share`` of its part outside the support (at most ``MAX_PARTNERS``, each
    with a loading of at least ``PARTNER_MIN_LOADING``)."""
    w = np.where(support, 0.0, np.asarray(direction, dtype=float))
    total = float(np.sum(w**2))
    out: list[Partner] = []
    if total <= 0.0:
        return out
    held = 0.0
    for j in np.argsort(-np.abs(w)):
        if len(out) >= MAX_PARTNERS or abs(w[j]) < PARTNER_MIN_LOADING or held >= share * total:
            break
        out.append(Partner(names[j], float(w[j])))
        held += float(w[j] ** 2)
    return out


def _unit(c: NDArray) -> NDArray:
    c = np.asarray(c, dtype=float)
    return c / np.linalg.norm(c)


def support_of(c: NDArray, rtol: float = 1e-9) -> NDArray:
    """The states a quantity (n,) is made of (bool): its own states are nobody's partner."""
    c = np.abs(np.asarray(c, dtype=float))
    return c > rtol * c.max()


def format_partners(partners: list[Partner]) -> str:
    """``a (+0.45); b (-0.12)`` for a CSV cell."""
    return "; ".join(str(p) for p in partners)


# --- algebraic ----------------------------------------------------------------------------------


@dataclass
class AlgebraicClass:
    """The algebraic class of one quantity (module docstring).

    symbol : ``+ * v -``; null_share, weak_share, strong_share : norms of its projections on
    the null, weak and strong subspaces (squares sum to 1); partners : for ``v``, the other
    states of the null direction nearest to it; robust : the same symbol with the null floor
    halved and doubled (set by :func:`algebraic_classes`)
    """

    symbol: str
    null_share: float
    weak_share: float
    strong_share: float
    partners: list[Partner] = field(default_factory=list)
    robust: bool = True

    @property
    def observable_share(self) -> float:
        """Norm of its projection outside the null space."""
        return float(np.hypot(self.weak_share, self.strong_share))


def algebraic_spectrum(m_scaled: NDArray, floor: float = NULL_FLOOR) -> om.Spectrum:
    """The SVD of a prior-scaled observability matrix (rows, n) with the algebraic null floor."""
    return om.spectrum(m_scaled, RANK_RTOL, floor)


def symbol_of_shares(null: float, weak: float, strong: float) -> str:
    """The algebraic symbol from the three shares of a unit quantity (module docstring)."""
    if np.hypot(weak, strong) <= ORTHOGONAL_TOL:
        return "-"
    if null > ORTHOGONAL_TOL:
        return "v"
    return "+" if np.hypot(null, weak) <= ORTHOGONAL_TOL else "*"


def algebraic_class(spec: om.Spectrum, c: NDArray, names: list[str]) -> AlgebraicClass:
    """Class of ``c^T x~`` (c: (n,) prior-scaled, any norm) from the spectrum of M.

    Parameters
    ----------
    spec : :func:`algebraic_spectrum` of the motion; c : the quantity; names : state names
    """
    c = _unit(c)
    proj = spec.v.T @ c
    within = np.arange(len(spec.singular)) < spec.rank
    strong = within & (spec.singular >= STRONG_SINGULAR)
    null = float(np.linalg.norm(proj[~within]))
    weak = float(np.linalg.norm(proj[within & ~strong]))
    strong_share = float(np.linalg.norm(proj[strong]))
    symbol = symbol_of_shares(null, weak, strong_share)
    partners: list[Partner] = []
    if symbol == "v":
        w = spec.null_space @ proj[~within] / null  # the null direction nearest to c
        partners = partners_of(w, names, support_of(c))
    return AlgebraicClass(symbol, null, weak, strong_share, partners)


def algebraic_classes(
    m_scaled: NDArray, rows: NDArray, names: list[str], floor: float = NULL_FLOOR
) -> tuple[om.Spectrum, list[AlgebraicClass]]:
    """The classes of every quantity (rows: (q, n) prior-scaled), and whether each survives the
    floor halved and doubled (``FLOOR_CHECK``): one SVD, three cut-offs."""
    spec = algebraic_spectrum(m_scaled, floor)
    out = [algebraic_class(spec, row, names) for row in rows]
    for factor in FLOOR_CHECK:
        other = _with_floor(spec, floor * factor)
        for cls, row in zip(out, rows, strict=True):
            if algebraic_class(other, row, names).symbol != cls.symbol:
                cls.robust = False
    return spec, out


def _with_floor(spec: om.Spectrum, floor: float) -> om.Spectrum:
    """The same SVD with another null floor (only rank and the null space change)."""
    s = spec.singular
    rank = int(np.sum(s > max(RANK_RTOL * s[0], floor)))
    return om.Spectrum(
        s, spec.v, rank, spec.log10_mu, spec.log10_pdet, spec.mu_i, spec.null_projection, spec.pinv
    )


# --- estimability -------------------------------------------------------------------------------


@dataclass
class EstimabilityClass:
    """The estimability class of one quantity from the filter's posterior (module docstring).

    symbol : ``+ * v -``; ratio : posterior / prior sigma; loading : norm of its projection on the
    eigen-directions reduced to half; rho : the largest |posterior correlation| with a state
    outside it; shared : the share of the eigen-direction that reduces it most held outside it;
    partners : for ``v``
    """

    symbol: str
    ratio: float
    loading: float
    rho: float
    shared: float
    partners: list[Partner] = field(default_factory=list)


def normalised_posterior(p: NDArray, prior: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``P~ = D^-1 P D^-1`` (symmetrised) and its eigen-decomposition (ascending)."""
    d = np.asarray(prior, dtype=float)
    pn = p / np.outer(d, d)
    pn = 0.5 * (pn + pn.T)
    lam, vec = np.linalg.eigh(pn)
    return pn, lam, vec


def estimability_class(
    pn: NDArray,
    lam: NDArray,
    vec: NDArray,
    c: NDArray,
    names: list[str],
    candidates: NDArray | None = None,
) -> EstimabilityClass:
    """Class of ``c^T x~`` (c: (n,) prior-scaled) from the normalised posterior and its
    eigen-decomposition (:func:`normalised_posterior`).

    candidates : (n,) bool, the states that may be partners (default all; the study passes
    :func:`partner_candidates`: not position, not velocity)
    """
    c = _unit(c)
    cand = np.ones(len(c), dtype=bool) if candidates is None else np.asarray(candidates)
    support = support_of(c) | ~cand
    proj = vec.T @ c
    ratio = float(np.sqrt(np.sum(proj**2 * np.clip(lam, 0.0, None))))
    loading = float(np.linalg.norm(proj[lam <= om.RATIO_COMBINATION**2]))
    base = om.symbol_of(ratio, loading)
    # correlation of c^T x~ with every state
    var_c = float(c @ pn @ c)
    sd = np.sqrt(np.clip(np.diag(pn), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(sd > 0, (pn @ c) / (np.sqrt(max(var_c, 0.0)) * sd), 0.0)
    rho = np.where(support, 0.0, np.nan_to_num(rho))
    rho_max = float(np.max(np.abs(rho))) if rho.size else 0.0
    # the eigen-direction that contributes most of the reduction
    gain = proj**2 * np.clip(1.0 - lam, 0.0, None)
    k = int(np.argmax(gain))
    u = vec[:, k] * np.sign(proj[k] or 1.0)
    shared = float(np.sum(np.where(support, 0.0, u**2))) if gain[k] > 0 else 0.0
    partners: list[Partner] = []
    symbol = base
    tied = rho_max >= RHO_COMBINATION or shared >= SHARED_DIRECTION
    if base in "+*" and ratio >= DETERMINED_RATIO and tied:
        symbol = "v"
        tied = [Partner(names[j], float(rho[j])) for j in np.argsort(-np.abs(rho))]
        partners = [p for p in tied if abs(p.loading) >= RHO_COMBINATION][:MAX_PARTNERS]
        if shared >= SHARED_DIRECTION:
            seen = {p.name for p in partners}
            partners += [p for p in partners_of(u, names, support) if p.name not in seen]
            partners = partners[:MAX_PARTNERS]
    elif base == "v":
        observed = np.nonzero(lam <= om.RATIO_COMBINATION**2)[0]
        j = observed[int(np.argmax(np.abs(proj[observed])))]
        partners = partners_of(vec[:, j], names, support)
    return EstimabilityClass(symbol, ratio, loading, rho_max, shared, partners)


def partner_candidates(layout) -> NDArray:
    """(n,) bool: every state but the directly measured ones (position, velocity)."""
    out = np.ones(layout.size, dtype=bool)
    for block in ("position", "velocity"):
        out[layout.index[block]] = False
    return out


def estimability_classes(
    p: NDArray, prior: NDArray, rows: NDArray, layout
) -> list[EstimabilityClass]:
    """:func:`estimability_class` of every quantity (rows: (q, n) in state units), partners
    among :func:`partner_candidates` of ``layout``."""
    pn, lam, vec = normalised_posterior(p, prior)
    d = np.asarray(prior, dtype=float)
    cand = partner_candidates(layout)
    return [estimability_class(pn, lam, vec, row * d, layout.names, cand) for row in rows]


# --- both, per quantity -----------------------------------------------------------------------


@dataclass
class Verdict:
    """Both notions for one quantity on one motion.

    algebraic, estimability : the two classes; noise_free_ratio : the sigma ratio a filter
    without process noise would reach from the same prior, ``sqrt(c^T (I + M^T M)^+ c)`` within
    the rank; mu : the method's mu_i of the quantity, ``max_j |(c^T M^+)_j|`` (inf when its null
    share exceeds :data:`fusion.observability_measures.NULL_TOL`)
    """

    algebraic: AlgebraicClass
    estimability: EstimabilityClass
    noise_free_ratio: float
    mu: float

    @property
    def agree(self) -> bool:
        return self.algebraic.symbol == self.estimability.symbol

    def reason(self) -> str:
        """Why the two notions differ, from the numbers (empty when they agree)."""
        a, e = self.algebraic, self.estimability
        if self.agree:
            return ""
        if a.symbol == "*" and e.symbol == "-":
            return (
                f"weak: {a.weak_share:.2f} of it on directions carrying less than the prior's "
                f"information; the filter keeps {e.ratio:.2f} of its sigma"
            )
        if a.symbol == "-":
            return (
                f"{a.observable_share:.2f} of it outside the null space (tolerance "
                f"{ORTHOGONAL_TOL}); the filter's loading on reduced directions is {e.loading:.3f}"
            )
        if e.symbol == "v":
            return (
                f"the algebra separates it ({a.null_share:.2f} in the null space), the filter "
                f"still holds it with {format_partners(e.partners) or 'others'} (|rho| "
                f"{e.rho:.2f}, shared {e.shared:.2f}, sigma ratio {e.ratio:.2f})"
            )
        if a.symbol == "v":
            return (
                f"only a combination is observable ({a.null_share:.2f} in the null space, with "
                f"{format_partners(a.partners)}); the filter reaches sigma ratio {e.ratio:.2f} "
                f"(loading {e.loading:.3f}, |rho| {e.rho:.2f}, shared {e.shared:.2f})"
            )
        if e.ratio > self.noise_free_ratio + FLOOR_MARGIN:
            return (
                f"the filter reaches {e.ratio:.2f}, the noise-free algebra "
                f"{self.noise_free_ratio:.2f}: process noise (random walks) hides part of it"
            )
        return f"at a threshold: sigma ratio {e.ratio:.2f}, noise-free {self.noise_free_ratio:.2f}"


#: a filter's sigma ratio this far above the noise-free one is put down to process noise
FLOOR_MARGIN = 0.05


@single_threaded_blas()
def verdicts(
    m_scaled: NDArray,
    sigma_x: NDArray,
    p: NDArray,
    prior: NDArray,
    rows: NDArray,
    layout,
) -> tuple[om.Spectrum, list[Verdict]]:
    """Both classes of every quantity on one motion.

    Parameters
    ----------
    m_scaled : (rows, n) the motion's prior-scaled observability matrix; sigma_x : (n,) its
    state scales; p : (n, n) the filter's posterior at the end, state units; prior : (n,) the
    filter's prior sigmas; rows : (q, n) the quantities in state units; layout : state layout

    Returns
    -------
    the algebraic spectrum; one :class:`Verdict` per quantity
    """
    spec, alg = algebraic_classes(m_scaled, rows * sigma_x, layout.names)
    est = estimability_classes(p, prior, rows, layout)
    out = []
    for row, a, e in zip(rows, alg, est, strict=True):
        d = om.classify(spec, row * sigma_x)
        out.append(Verdict(a, e, d.ratio, d.mu))
    return spec, out
