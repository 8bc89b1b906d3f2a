"""Error budget (method section 8): each instrument error's share of the free-inertial radial
error, and the sensor accuracy a mission needs.

The linear error model of :mod:`fusion.error_model` propagated without measurements
(:func:`propagate`), the horizontal radial error of each instrument error alone
(:func:`radial_error`, :func:`instrument_unit_states`), its normalised share dr* of the
time-mean-square error (:func:`error_shares`), and the analytic inverse: the largest 1-sigma
per error kind that keeps the horizontal error within a bound (:func:`allocate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion import earth, observability
from fusion import observability_measures as om
from fusion.blas_threads import single_threaded_blas
from fusion.error_model import system_matrices
from fusion.rotation import wrap_pi
from fusion.states import BLOCKS, INSTRUMENT_33, Layout

#: the IMU rate of the motion studies, Hz (the system's working rate)
IMU_RATE_HZ = 100.0

#: the instrument-error kinds of the sensitivity study and of the requirements, in the method's
#: labels: gyro drift (drx..drz), accelerometer offset (ofx..ofz), scale factors (mkw, mka),
#: misalignments (wij, aij)
ERROR_KINDS = {
    "gyro_bias": "drift",
    "accel_bias": "offset",
    "gyro_scale": "mkw",
    "accel_scale": "mka",
    "gyro_misalignment": "wij",
    "accel_misalignment": "aij",
}
#: probability that the horizontal error stays within the bound, for the requirements: with a
#: circular normal error of total variance E[r^2], P(r <= R) = 1 - exp(-R^2 / E[r^2])
CONTAINMENT = 0.95


@single_threaded_blas()
def propagate(phi: NDArray, x0: NDArray) -> NDArray:
    """Free-inertial error histories ``x(t_k) = Phi(t_k, t_0) x0`` for several initial errors.

    Parameters
    ----------
    phi : (K, n, n) step transitions; x0 : (n, P) initial error states, one per column

    Returns
    -------
    (K + 1, n, P) the error states at t_0 .. t_K
    """
    out = np.empty((phi.shape[0] + 1,) + x0.shape)
    out[0] = x0
    for k in range(phi.shape[0]):
        out[k + 1] = phi[k] @ out[k]
    return out


def radial_error(x: NDArray, lat: NDArray, h: NDArray, layout: Layout) -> NDArray:
    """Horizontal radial position error, m, from error states (K, n, P) at lat, h (K,): (K, P)."""
    m, n = earth.principal_radii(lat)
    north = x[:, layout.pos("position", "lat")] * (m + h)[:, None]
    east = x[:, layout.pos("position", "lon")] * ((n + h) * np.cos(lat))[:, None]
    return np.hypot(north, east)


def instrument_unit_states(layout: Layout, sigma: NDArray) -> tuple[list[str], NDArray]:
    """Each instrument error alone at ``sigma`` (its 1-sigma, state units): names and (n, P)."""
    names, cols = [], []
    for block in layout.instrument_blocks:
        if block not in INSTRUMENT_33:
            continue
        for i, comp in zip(
            range(layout.index[block].start, layout.index[block].stop),
            BLOCKS[block].components,
            strict=True,
        ):
            x0 = np.zeros(layout.size)
            x0[i] = sigma[i]
            names.append(f"{block}/{comp}")
            cols.append(x0)
    return names, np.array(cols).T


def error_shares(radial: NDArray) -> NDArray:
    """The normalised radial error dr* (%) of each error alone, (P,), from histories (K, P).

    The share of the time-mean square: independent errors add in variance, so the shares of
    ``mean_t r_i(t)^2`` sum to 100 % (the end value alone would depend on where the Schuler
    oscillation happens to be).
    """
    ms = np.mean(np.square(radial), axis=0)
    return 100.0 * ms / np.sum(ms)


def kind_totals(names: list[str], values: NDArray) -> dict[str, float]:
    """Sum of ``values`` (P,) over the components of each error kind of ``ERROR_KINDS``."""
    return {
        k: float(sum(v for n, v in zip(names, values, strict=True) if n.startswith(k + "/")))
        for k in ERROR_KINDS
    }


def kind_peaks(names: list[str], radial_unit: NDArray) -> dict[str, float]:
    """Peak over time of the RSS over a kind's components of radial errors (K, P) per unit
    error, m per SI unit of the error: the kind's radial error if every component had the same
    1-sigma."""
    out = {}
    for kind in ERROR_KINDS:
        cols = [i for i, n in enumerate(names) if n.startswith(kind + "/")]
        out[kind] = float(np.sqrt(np.sum(np.square(radial_unit[:, cols]), axis=1)).max())
    return out


def containment_factor(probability: float = CONTAINMENT) -> float:
    """R / sqrt(E[r^2]) for a circular normal horizontal error contained with ``probability``."""
    return float(np.sqrt(-np.log(1.0 - probability)))


def allocate(peaks: dict[str, float], bound_m: float, probability: float = CONTAINMENT):
    """The largest 1-sigma of each error kind keeping the horizontal error within ``bound_m``.

    Linear error propagation makes each kind's radial error proportional to its size; with K
    kinds sharing the bound equally in RSS, ``sigma_k = bound / (kappa sqrt(K) peak_k)``, where
    ``peak_k`` is the kind's worst radial error per unit (over time and the chosen motions) and
    ``kappa`` the containment factor. Then ``kappa^2 E[r(t)^2] = kappa^2 sum_k sigma_k^2
    r_k(t)^2 <= bound^2`` at every time.

    Parameters
    ----------
    peaks : kind -> m per SI unit (:func:`kind_peaks`, worst over motions); bound_m : m;
    probability : containment

    Returns
    -------
    kind -> largest 1-sigma, SI
    """
    kappa = containment_factor(probability)
    share = bound_m / (kappa * np.sqrt(len(peaks)))
    return {k: share / p if p > 0 else np.inf for k, p in peaks.items()}


# --- sensitivity and requirements along a motion ------------------------------------------------

#: step of the linear error propagation, s (RK4 with F at both ends and the middle)
PROPAGATION_STEP_S = 1.0


@dataclass
class Response:
    """Radial error histories of each instrument error alone at its 1-sigma, free inertial.

    label : the condition; t : (K + 1,) s from the start; names : the P instrument errors;
    sigma : (P,) their 1-sigma, SI; radial : (K + 1, P) m
    """

    label: str
    t: NDArray
    names: list[str]
    sigma: NDArray
    radial: NDArray

    @property
    def shares(self) -> NDArray:
        return error_shares(self.radial)

    @property
    def per_unit(self) -> NDArray:
        return self.radial / self.sigma[None, :]


def free_inertial_response(
    traj,
    t0: float,
    duration_s: float,
    profile,
    label: str,
    layout: Layout | None = None,
    align_s: float = 0.0,
    rate_hz: float = IMU_RATE_HZ,
) -> Response:
    """Linear propagation of each instrument error alone along ``traj`` from ``t0`` (no GNSS),
    at the profile's 1-sigma.

    With ``align_s`` > 0 the unit starts from a stationary alignment over ``[t0, t0 +
    align_s]`` made with the same error (levelling and gyrocompassing of
    :func:`fusion.alignment.align` on increments at ``rate_hz``): its initial attitude error is
    the alignment's response to the error, as when the unit really starts on the ground.
    Otherwise the start is exact.

    Parameters
    ----------
    traj : an :class:`ingest.trajectory.Trajectory`; t0, duration_s : s; profile : the
    instrument sigmas; label : the condition's name; layout : default the 33 states
    """
    from fusion.states import LAYOUT_33

    layout = layout or LAYOUT_33
    step = PROPAGATION_STEP_S
    k = int(round(duration_s / step))
    nodes = t0 + 0.5 * step * np.arange(2 * k + 1)
    mo = traj.at(nodes)
    f_b, w_b = mo.sensed()
    f = system_matrices(mo.lat, mo.h, mo.v_n, mo.euler, w_b, f_b, layout)
    phi = observability.rk4_transitions(f, step)
    sigma_all = om.prior_sigma(profile, layout, float(mo.lat[0]), float(mo.h[0]))
    names, x0 = instrument_unit_states(layout, sigma_all)
    if align_s > 0:
        x0 = x0 + alignment_response(traj, t0, align_s, layout, names, x0, rate_hz)
    x = propagate(phi, x0)
    radial = radial_error(x, mo.lat[::2], mo.h[::2], layout)
    sigma = np.array([sigma_all[layout.names.index(n)] for n in names])
    return Response(label, nodes[::2] - t0, names, sigma, radial)


#: column of each instrument block in :func:`fusion.error_model.sensor_error_jacobian`
_JACOBIAN_COLUMNS = {"bias": 0, "scale": 3, "misalignment": 6}


def alignment_response(
    traj,
    t0: float,
    align_s: float,
    layout: Layout,
    names: list[str],
    x0: NDArray,
    rate_hz: float = IMU_RATE_HZ,
) -> NDArray:
    """The attitude error an alignment over ``[t0, t0 + align_s]`` leaves for each column of
    ``x0`` (n, P), one instrument error ``names[p]`` each."""
    from fusion.alignment import align

    grid = t0 + np.arange(int(round(align_s * rate_hz)) + 1) / rate_hz
    dtheta, dvel = traj.increments(grid)
    al = align(dtheta, dvel, (grid[0], grid[-1]), 0.0, 0.0)
    out = np.zeros_like(x0)
    att = layout.index["attitude"]
    for p, name in enumerate(names):
        block, comp = name.split("/")
        triad, kind = block.split("_", 1)
        col = _JACOBIAN_COLUMNS[kind] + BLOCKS[block].components.index(comp)
        jac = al.d_euler_d_gyro if triad == "gyro" else al.d_euler_d_accel
        out[att, p] = jac[:, col] * x0[layout.index[block], p].sum()
    return out


def dominant_kind(resp: Response) -> str:
    """The error kind with the largest share of the radial error."""
    totals = kind_totals(resp.names, resp.shares)
    return max(totals, key=totals.get)


def drift_dominates(responses: list[Response]) -> dict[str, bool]:
    """The method's claim, per condition: gyro drift has the largest share of all kinds."""
    return {r.label: dominant_kind(r) == "gyro_bias" for r in responses}


def method_label(name: str) -> str:
    """The method's short name of an instrument error: drx, ofy, mkwz, mkax, wxy, azy."""
    block, comp = name.split("/")
    return {
        "gyro_bias": "dr",
        "accel_bias": "of",
        "gyro_scale": "mkw",
        "accel_scale": "mka",
        "gyro_misalignment": "w",
        "accel_misalignment": "a",
    }[block] + comp


@dataclass
class Verification:
    """Free-inertial SINS runs with the derived errors drawn at random, on one motion.

    max_error : (R,) the largest horizontal error of each run over the autonomous time, m;
    linear : (R,) the same from the linear model for the same draws, m
    """

    motion: str
    max_error: NDArray
    linear: NDArray


def draw_errors(layout: Layout, sig_kind: dict[str, float], rng: np.random.Generator) -> NDArray:
    """Every component of each error kind drawn from N(0, sigma_kind^2), as a state (n,)."""
    x0 = np.zeros(layout.size)
    for kind, sig in sig_kind.items():
        x0[layout.index[kind]] = rng.normal(
            0.0, sig, layout.index[kind].stop - layout.index[kind].start
        )
    return x0


def verify(
    traj,
    duration_s: float,
    sig_kind: dict[str, float],
    runs: int,
    seed: int,
    name: str,
    rate_hz: float = IMU_RATE_HZ,
) -> Verification:
    """Inject draws of the derived errors into the ideal increments; SINS minus the error-free
    SINS gives the horizontal error; the linear model predicts the same draw.

    Parameters
    ----------
    traj : an :class:`ingest.trajectory.Trajectory` (its ideal increments at ``rate_hz``);
    duration_s : s; sig_kind : kind -> 1-sigma, SI; runs : draws; seed : of the draws; name :
    the motion's
    """
    from fusion.profile import error_matrix  # the generator's (I + E), so that both agree
    from fusion.states import LAYOUT_33
    from fusion.strapdown import NavState, Strapdown

    lay = LAYOUT_33
    n_steps = int(round(duration_s * rate_hz))
    grid = np.arange(n_steps + 1) / rate_hz
    dtheta, dvel = traj.increments(grid)
    dt = np.diff(grid)
    true0 = traj.at(np.array([0.0]))
    start = NavState.from_euler(
        true0.lat[0], true0.lon[0], true0.h[0], true0.v_n[0], true0.euler[0]
    )
    nominal = Strapdown(start).run(dtheta, dvel, dt).pos
    m, n = earth.principal_radii(nominal[:, 0])
    # the linear model of the same draws
    step = PROPAGATION_STEP_S
    k = int(round(duration_s / step))
    nodes = 0.5 * step * np.arange(2 * k + 1)
    mo = traj.at(nodes)
    f_b, w_b = mo.sensed()
    phi = observability.rk4_transitions(
        system_matrices(mo.lat, mo.h, mo.v_n, mo.euler, w_b, f_b, lay), step
    )
    rng = np.random.default_rng(np.random.SeedSequence([seed, 5]))
    errs, lins = [], []
    for _ in range(runs):
        x0 = draw_errors(lay, sig_kind, rng)
        e = {b: x0[lay.index[b]] for b in INSTRUMENT_33}
        th = dtheta + dtheta @ error_matrix(e["gyro_scale"], e["gyro_misalignment"]).T
        th += e["gyro_bias"] * dt[:, None]
        dv = dvel + dvel @ error_matrix(e["accel_scale"], e["accel_misalignment"]).T
        dv += e["accel_bias"] * dt[:, None]
        pos = Strapdown(start).run(th, dv, dt).pos
        d_n = (pos[:, 0] - nominal[:, 0]) * (m + nominal[:, 2])
        d_e = wrap_pi(pos[:, 1] - nominal[:, 1]) * (n + nominal[:, 2]) * np.cos(nominal[:, 0])
        errs.append(float(np.hypot(d_n, d_e).max()))
        x = propagate(phi, x0[:, None])
        lins.append(float(radial_error(x, mo.lat[::2], mo.h[::2], lay).max()))
    return Verification(name, np.array(errs), np.array(lins))
