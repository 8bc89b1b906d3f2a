"""Textbook observability cases, derived by hand, reproduced with the project's machinery.

The model is the project's own (:func:`fusion.error_model.system_matrices`, the exact Jacobian
of the navigation equations, restricted where a case needs fewer states), scaled by the
``navigation`` profile's prior sigmas (:func:`fusion.observability_measures.prior_sigma`) and
classified by :mod:`fusion.observability_classes`. The expected ranks, null spaces, shares and
classes come from the derivations in the docstrings, never from the code's output.

Frames are the method's: geographic N, H (up), E; body X forward, Y up, Z right wing. The unit
stands level at heading 0, so body X, Y, Z are N, H, E, and the Euler-angle errors are the
small rotation ``r = (r_N, r_H, r_E) = (d_gamma, -d_psi, d_theta)`` of ``C_nb``:
``C_nb(psi + d_psi, ...) = (I + [r x]) C_nb`` (heading is clockwise seen from above, i.e. a
rotation by ``-psi`` about H; pitch is about E, roll about N). Sensor errors are "measured
minus true" (eqs. (10)-(15), ``E = -diag(dk) + M``: a positive scale-factor error reads low).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import expm, null_space, subspace_angles

from fusion import earth
from fusion import observability as ob
from fusion import observability_classes as cl
from fusion import observability_measures as om
from fusion import observability_study as ost
from fusion.error_model import system_matrices
from fusion.measurements import measurement_matrices
from fusion.profile import load_profile
from fusion.states import LAYOUT_33
from ingest import motion_study as ms

PROFILE = load_profile("navigation")
LAT = np.radians(51.652)  # the project's airfield (ingest.motions)
HEIGHT_M = 118.0
DURATION_S = 600  # one fix a second, as the nine-motion study
G = float(earth.normal_gravity(LAT, HEIGHT_M))
OMEGA_N, OMEGA_H = earth.RATE * np.cos(LAT), earth.RATE * np.sin(LAT)

#: the papers' reduced stationary-alignment model (Bar-Itzhack and Berman 1988, Jiang and Lin
#: 1992), in the project's state names: horizontal velocity errors, three attitude errors, three
#: gyro drifts, the two horizontal accelerometer offsets
REDUCED = (
    "velocity/north",
    "velocity/east",
    "attitude/heading",
    "attitude/pitch",
    "attitude/roll",
    "gyro_bias/x",
    "gyro_bias/y",
    "gyro_bias/z",
    "accel_bias/x",
    "accel_bias/z",
)


def _rest_point():
    """The rest point: level, heading 0, the Earth rate and normal gravity as the only inputs."""
    w_ib_b = np.array([[OMEGA_N, OMEGA_H, 0.0]])  # body = N, H, E
    f_b = np.array([[0.0, G, 0.0]])  # the accelerometers hold the unit up against gravity
    return (np.array([LAT]), np.array([HEIGHT_M]), np.zeros((1, 3)), np.zeros((1, 3)), w_ib_b, f_b)


def _stacked(a: NDArray, h: NDArray) -> NDArray:
    """Rows ``H Phi(t_j, t_0)`` of a constant system, one fix a second for ``DURATION_S``,
    referenced at the start (the null space is A-invariant, so the reference time does not
    matter)."""
    phi = expm(a * 1.0)
    rows, back = [], np.eye(a.shape[0])
    for _ in range(DURATION_S + 1):
        rows.append(h @ back)
        back = phi @ back
    return np.vstack(rows)


@functools.cache
def reduced_model() -> tuple[NDArray, NDArray, list[str]]:
    """The scaled M of the reduced model at rest, its state scales and names."""
    f = system_matrices(*_rest_point(), LAYOUT_33)[0]
    idx = [LAYOUT_33.names.index(n) for n in REDUCED]
    d = om.prior_sigma(PROFILE, LAYOUT_33, LAT, HEIGHT_M)[idx]
    a = f[np.ix_(idx, idx)]
    h = np.zeros((2, len(idx)))
    h[0, 0] = h[1, 1] = 1.0  # the horizontal velocity errors, as the papers measure
    sigma_v = om.measurement_sigma(PROFILE)[3]
    a_s = a * d[None, :] / d[:, None]
    return _stacked(a_s, h * d[None, :] / sigma_v), d, list(REDUCED)


def _reduced_null_basis(d: NDArray) -> NDArray:
    """The three unobservable directions derived in :func:`test_stationary_alignment_reduced_model`
    (state units, columns), then scaled."""
    i = {n: k for k, n in enumerate(REDUCED)}
    out = np.zeros((len(REDUCED), 3))
    # r_N = d_gamma = 1: Da_z = -g r_N, eps_E = -Omega_H r_N
    out[i["attitude/roll"], 0], out[i["accel_bias/z"], 0] = 1.0, -G
    out[i["gyro_bias/z"], 0] = -OMEGA_H
    # r_H = -d_psi = 1: eps_E = Omega_N r_H
    out[i["attitude/heading"], 1], out[i["gyro_bias/z"], 1] = -1.0, OMEGA_N
    # r_E = d_theta = 1: Da_x = g r_E, eps_N = Omega_H r_E, eps_H = -Omega_N r_E
    out[i["attitude/pitch"], 2], out[i["accel_bias/x"], 2] = 1.0, G
    out[i["gyro_bias/x"], 2], out[i["gyro_bias/y"], 2] = OMEGA_H, -OMEGA_N
    return out / d[:, None]


def test_stationary_alignment_reduced_model():
    """Bar-Itzhack and Berman (1988), Jiang and Lin (1992): at rest the ten-state model measured
    by the horizontal velocity errors has rank 7; three directions are unobservable.

    Derivation. With the Euler-angle errors as the rotation r = (d_gamma, -d_psi, d_theta) on
    N, H, E (module docstring), ``f = (0, g, 0)`` and ``w_in = (Omega_N, Omega_H, 0)``:

        dv_N' = -g r_E + Da_x        (+ Coriolis terms in dv)
        dv_E' =  g r_N + Da_z
        r' = eps - w_in x r:  r_N' = eps_N - Omega_H r_E,  r_H' = eps_H + Omega_N r_E,
                              r_E' = eps_E - Omega_N r_H + Omega_H r_N

    (eps = the gyro drifts, body = geographic axes; transport-rate terms are multiples of dv).
    The unobservable subspace is the largest A-invariant subspace with dv = 0: dv' = 0 for all t
    needs Da_x = g r_E, Da_z = -g r_N and r_N, r_E constant; r_E' = 0 for all t then needs
    r_H' = 0. So the null space is the equilibria with zero velocity error, one for each of
    r_N, r_H, r_E:

        r_N = 1: Da_z = -g,                 eps_E = -Omega_H
        r_H = 1: eps_E = Omega_N                           (the heading error of gyrocompassing,
                                                            d_psi = -eps_E / (Omega cos phi))
        r_E = 1: Da_x = g, eps_N = Omega_H, eps_H = -Omega_N

    Rank 10 - 3 = 7. The papers' reading: the offsets Da_x, Da_z and the east drift are the
    unobservable states; tilt, heading, eps_N and eps_H are observable, each estimated with an
    error driven by them.

    Classes, prior-scaled (navigation profile: tilt 0.05 deg = 8.7e-4 rad, heading 0.2 deg =
    3.5e-3 rad, drift 0.01 deg/h = 4.85e-8 rad/s, offset 50 ug = 4.9e-4 m/s^2): the r_E
    direction scales to (d_theta 1146, Da_x 2.0e4, eps_N 1179, eps_H 932), so d_theta has a
    null share 0.057, eps_N 0.059, eps_H 0.046 (all orthogonal within the 0.2 tolerance) and
    Da_x an observable share sqrt(1 - 0.9956^2) = 0.094 (in the null space: ``-``). The r_H
    direction scales to (d_psi 286, eps_E 932): heading null share 0.29 and the east drift
    0.96 -- both ``v``, each the other's partner. The r_N direction gives d_gamma 0.057 and
    Da_z an observable share 0.082 (``-``). The vertical drift reaches the velocity only through
    heading and Earth rate, dv ~ g Omega_N eps_H t^3 / 6: at its prior over 600 s that is 7.7e-4
    m/s at the end against 0.1 m/s of noise, so s <= 0.07 from its own signal (less once tilt
    and the other drifts absorb what of the t^3 shape they can) -- weak, ``*``, but above the
    null floor. The velocity errors are measured directly, and tilt enters the velocity through
    g within seconds: ``+``.
    """
    m, d, names = reduced_model()
    spec = cl.algebraic_spectrum(m)
    assert spec.rank == 7
    # the three null directions are at rounding; the weakest observable one (eps_H) is below
    # the 0.07 bound and clear of the floor doubled
    assert 2 * cl.NULL_FLOOR < spec.singular[6] < 0.07
    assert spec.singular[7] < 1e-6 * cl.NULL_FLOOR
    expected = _reduced_null_basis(d)
    assert np.max(subspace_angles(spec.null_space, expected)) < 1e-6
    symbols = {
        n: cl.algebraic_class(spec, e, names) for n, e in zip(names, np.eye(10), strict=True)
    }
    want = {
        "velocity/north": "+",
        "velocity/east": "+",
        "attitude/pitch": "+",
        "attitude/roll": "+",
        "attitude/heading": "v",
        "gyro_bias/z": "v",
        "gyro_bias/y": "*",
        "accel_bias/x": "-",
        "accel_bias/z": "-",
    }
    for name, symbol in want.items():
        assert symbols[name].symbol == symbol, name
    assert symbols["gyro_bias/x"].symbol in "+*"  # orthogonal; its strength is not derived here
    assert symbols["attitude/heading"].partners[0].name == "gyro_bias/z"
    assert symbols["gyro_bias/z"].partners[0].name == "attitude/heading"
    # the hand-computed shares
    assert symbols["attitude/heading"].null_share == pytest.approx(0.294, abs=0.005)
    assert symbols["gyro_bias/y"].null_share == pytest.approx(0.046, abs=0.003)
    assert symbols["accel_bias/x"].observable_share == pytest.approx(0.094, abs=0.003)


@functools.cache
def full_rest_model() -> tuple[om.Spectrum, NDArray]:
    """The scaled M of the 33-state model at the same rest point, measured as the filter
    measures (position and velocity on N, H, E), and its state scales."""
    pts = _rest_point()
    f = system_matrices(*pts, LAYOUT_33)[0]
    h = measurement_matrices(*pts[:4], pts[4], np.zeros(3), LAYOUT_33)[0]
    d = om.prior_sigma(PROFILE, LAYOUT_33, LAT, HEIGHT_M)
    sig_z = om.measurement_sigma(PROFILE)
    m = _stacked(f * d[None, :] / d[:, None], h * d[None, :] / sig_z[:, None])
    return cl.algebraic_spectrum(m), d


def test_stationary_full_model_adds_a_null_space_of_constant_inputs():
    """What the 33-state model adds at rest: rank 12, 21 unobservable directions.

    Derivation. At rest every sensor input is constant (w = Earth rate, f = g up), so by
    eqs. (10)-(15) the 24 instrument errors reach the navigation errors only through the six
    total sensor errors ``S z`` (S: 6 x 24, the rows of
    :func:`fusion.observability_study.sensor_error_rows` at the rest inputs). The model is then the
    15-state one (9 navigation errors, 6 total errors) plus ker S, 24 - 6 = 18 directions that
    never move anything. The 15-state model adds to the reduced one the position errors and the
    vertical channel, all measured directly (dh, dv_H; the vertical total accelerometer error
    from dv_H'), so its null space is the reduced model's three directions, with the totals
    carried by the offsets. Null space: ker S (18) + the three lifts = 21; rank 33 - 21 = 12.
    The rotation common to both triads lies in this span, and ker S holds the offset/scale pair
    of the up accelerometer (next test).
    """
    spec, d = full_rest_model()
    assert spec.rank == 12
    names = LAYOUT_33.names
    w, f = _rest_point()[4][0], _rest_point()[5][0]
    s_rows = ost.sensor_error_rows(w, f, LAYOUT_33)[:, LAYOUT_33.instrument]  # (6, 24)
    kernel = np.zeros((33, 18))
    kernel[LAYOUT_33.instrument] = null_space(s_rows)
    lifts = np.zeros((33, 3))
    basis = _reduced_null_basis(np.ones(len(REDUCED)))  # state units
    for k, name in enumerate(REDUCED):
        lifts[names.index(name)] = basis[k]
    expected = np.c_[kernel, lifts] / d[:, None]
    assert np.linalg.matrix_rank(expected) == 21
    assert np.max(subspace_angles(spec.null_space, expected)) < 1e-6


def test_constant_up_specific_force_ties_offset_and_scale_factor():
    """A constant specific force on one accelerometer axis: its offset and scale factor are
    observable only in combination, each the other's partner.

    Derivation. Level at rest the up accelerometer reads f_y = g, f_x = f_z = 0, so eq. (11)
    leaves ``da_y = Da_y - g dk_y`` (the misalignment terms a_z a_YX - a_x a_YZ vanish): the
    direction (Da_y, dk_y) = (g, 1) changes nothing and is unobservable, and no other
    unobservable direction touches these two states (the lifts of the reduced model do not,
    and the rest of ker S lives on other columns). In prior units (offset 50 ug = 4.90e-4
    m/s^2, scale factor 100 ppm: g sigma_k = 9.81e-4 m/s^2) it is (g sigma_k, sigma_Da) /
    norm: the offset has a null share g sigma_k / sqrt((g sigma_k)^2 + sigma_Da^2) = 0.894 and
    the scale factor sigma_Da / sqrt(...) = 0.447 -- both above the 0.2 tolerance and both
    observable in part (the combination da_y is, through dv_H): ``v``. The nearest null
    direction of each is that same pair, with the same sign (a positive scale-factor error
    reads low, E = -diag(dk): the pair Da_y = g dk_y cancels).
    """
    spec, d = full_rest_model()
    names = LAYOUT_33.names
    sigma_k = PROFILE.sigmas()["accel_scale"][1]
    sigma_b = PROFILE.sigmas()["accel_bias"][1]
    share_b = G * sigma_k / np.hypot(G * sigma_k, sigma_b)
    share_k = sigma_b / np.hypot(G * sigma_k, sigma_b)
    assert share_b == pytest.approx(0.894, abs=0.001) and share_k == pytest.approx(0.447, abs=0.001)
    bias = cl.algebraic_class(spec, np.eye(33)[names.index("accel_bias/y")], names)
    scale = cl.algebraic_class(spec, np.eye(33)[names.index("accel_scale/y")], names)
    assert bias.symbol == "v" and scale.symbol == "v"
    assert bias.null_share == pytest.approx(share_b, abs=1e-6)
    assert scale.null_share == pytest.approx(share_k, abs=1e-6)
    assert [p.name for p in bias.partners] == ["accel_scale/y"]
    assert [p.name for p in scale.partners] == ["accel_bias/y"]
    assert bias.partners[0].loading == pytest.approx(share_k, abs=1e-6)
    assert scale.partners[0].loading == pytest.approx(share_b, abs=1e-6)
    # the total up error itself is observable, and well
    total = ost.sensor_error_rows(_rest_point()[4][0], _rest_point()[5][0], LAYOUT_33)[4]
    assert cl.algebraic_class(spec, total * d, names).symbol == "+"


def _motion_classes(name: str) -> dict[str, cl.AlgebraicClass]:
    """Algebraic classes of the up accelerometer's offset and scale factor on a nominal motion
    (the study's model: fitted trajectory, exact sensor outputs, RK4; no filter needed)."""
    traj = ms.motion_trajectory(name, float(DURATION_S))
    t = np.arange(1.0, DURATION_S + 1.0)
    lin = ost.nominal_linearisation(traj, t, np.ones(len(t), bool), PROFILE, LAYOUT_33)
    spec = cl.algebraic_spectrum(ob.window_matrix(lin))
    out = {}
    for q in ("accel_bias/y", "accel_scale/y"):
        out[q] = cl.algebraic_class(spec, np.eye(33)[LAYOUT_33.names.index(q)], LAYOUT_33.names)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["stationary", "psi_rotation", "straight"])
def test_constant_up_force_motions_leave_the_pair_in_combination(name: str):
    """The motions whose up specific force does not vary: at rest and on the heading stand it
    is g cos(theta) cos(gamma) at a fixed tilt; in straight level flight g cos(alpha), with only
    normal gravity's change along the 70 km leg (5e-4 m/s^2, whose information sits below the
    null floor). As on the level stand, offset and scale factor stay ``v``, each the other's
    first partner (the shares move from 0.894 / 0.447 where small tilts add partners)."""
    got = _motion_classes(name)
    bias, scale = got["accel_bias/y"], got["accel_scale/y"]
    assert bias.symbol == "v" and scale.symbol == "v"
    assert bias.partners[0].name == "accel_scale/y" and scale.partners[0].name == "accel_bias/y"


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    ["theta_rotation", "gamma_rotation", "accelerated", "turn", "climb", "roll_manoeuvre"],
)
def test_varying_up_force_separates_offset_and_scale_factor(name: str):
    """A motion that varies the up specific force separates them.

    Derivation. On the theta stand the unit holds at theta0, theta0 + 45 deg and theta0 - 45
    deg, so f_y = g cos(theta) takes g, 0.69 g and 0.72 g; on the gamma stand (+-60 deg) g and
    g/2; in the roll manoeuvre (+-30 deg, no turn) g cos(alpha) and 0.87 of it; in the turn the
    load factor goes from 1 to 1/cos(25 deg) = 1.10; in the accelerated flight the angle of
    attack falls from 5.9 to 2.5 deg as the speed rises (f_y by 0.4 %, 0.04 m/s^2); in the climb
    the pitch rises by 4 deg and the pull-up and level-off add V gamma' (up to 1.2 m/s^2). Each
    hold gives one equation ``da_y = Da_y - f_y dk_y``; two different f_y determine both, so the
    direction (f_y, 1) is no longer unobservable: neither state has a null share above the
    tolerance (the separation is weak where the change is small against g: ``*`` or ``+``), and
    neither is the other's partner.
    """
    got = _motion_classes(name)
    for q, c in got.items():
        assert c.symbol in "+*", (name, q, c)
        assert c.null_share <= cl.ORTHOGONAL_TOL, (name, q)
