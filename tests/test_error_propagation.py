"""The error model against the nonlinear SINS on the method's nine test motions (section 3).

The source validated its error model by integrating it and comparing with the difference of a
perturbed and an unperturbed ideal SINS run, for each motion type; this is that test.

For each motion of :mod:`ingest.motions` (600 s):

* the 1 Hz samples are fitted (:func:`ingest.trajectory.fit_trajectory`) and the ideal IMU
  increments of the fitted motion are taken at ``SINS_RATE_HZ``;
* the *nominal* run integrates the ideal increments from the true initial state of the fit;
* each *perturbed* run starts from the true initial state plus one small navigation error, or
  integrates increments distorted by one instrument error alone, ``measured = (I + E) true +
  bias dt`` (:func:`ingest.imu.error_matrix`);
* the reference is the perturbed minus the nominal solution, in state units (d lambda, d phi
  in rad, dh in m, dv in m/s, Euler-angle errors in rad with heading and roll wrapped);
* the prediction is ``x(t) = Phi(t, t0) x0`` with ``Phi`` integrated from
  :func:`fusion.error_model.system_matrix` by fourth-order Runge-Kutta at ``MODEL_STEP_S``,
  F linearised along the nominal solution and its sensor outputs (every half step).

Criterion, per perturbation and per navigation error: the largest deviation of the prediction
from the reference over the run is below ``RTOL`` of the reference's own peak, or of a small
absolute floor (``FLOOR_*``) for a quantity the perturbation leaves at ~0. The vertical channel
(unstable over 600 s) is judged by the same measure. Nothing here compares the model with its
own output: the reference is the nonlinear SINS of :mod:`fusion.strapdown`.

What is left over is the nonlinearity of the reference, not a model error: the largest
deviations (~1.5 %, in h and v_H under gyro scale-factor and misalignment errors during the
stand rotations and the roll manoeuvre) halve when the perturbation is halved. To show the check
has teeth, the published signs of eqs. (1) and (5), which the derivation corrects, must fail it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from foundation.units import FACTORS
from fusion import earth
from fusion.error_model import Linearisation, system_matrix
from fusion.profile import error_matrix
from fusion.rotation import mat2euler
from fusion.states import BLOCKS, INSTRUMENT_33, LAYOUT_33
from fusion.strapdown import NavState, Strapdown
from ingest.motions import EDGE_MARGIN_S, MOTIONS, motion
from ingest.trajectory import fit_trajectory

L = LAYOUT_33
DURATION_S = 600.0
#: SINS rate, Hz: the system's working rate
SINS_RATE_HZ = 100
#: step of the error-model propagation, s (Runge-Kutta 4 with F at both ends and the middle)
MODEL_STEP_S = 1.0
#: agreement required: prediction error below this fraction of the reference's peak
RTOL = 0.03

#: one small initial navigation error per run: (block, component, size in m, m/s or rad)
INITIAL_ERRORS = {
    "lat 1 m": ("position", "lat", 1.0),
    "h 1 m": ("position", "h", 1.0),
    "v_N 0.01 m/s": ("velocity", "north", 0.01),
    "v_E 0.01 m/s": ("velocity", "east", 0.01),
    "heading 10 arcsec": ("attitude", "heading", 10.0 * FACTORS["arcsec"]),
    "pitch 10 arcsec": ("attitude", "pitch", 10.0 * FACTORS["arcsec"]),
    "roll 10 arcsec": ("attitude", "roll", 10.0 * FACTORS["arcsec"]),
}
#: size of each instrument error, one at a time (SI)
INSTRUMENT_ERRORS = {
    "gyro_bias": 0.01 * FACTORS["deg/h"],
    "accel_bias": 50.0 * FACTORS["ug"],
    "gyro_scale": 100.0 * FACTORS["ppm"],
    "accel_scale": 100.0 * FACTORS["ppm"],
    "gyro_misalignment": 20.0 * FACTORS["arcsec"],
    "accel_misalignment": 20.0 * FACTORS["arcsec"],
}
#: absolute floors of the relative measure, for quantities that stay ~0: 1 mm of position,
#: 1e-6 m/s of velocity, 1e-9 rad (0.2 mas) of attitude -- far below what any of the
#: perturbations above produces in the errors it drives
FLOOR_POSITION_M = 1e-3
FLOOR_VELOCITY_MPS = 1e-6
FLOOR_ATTITUDE_RAD = 1e-9


@dataclass
class Runs:
    """The SINS runs on one motion and where to linearise the model.

    labels : (P,) perturbation names ("initial: ...", or "block/component")
    kind : (P,) "initial" or the instrument block name
    x0 : (33, P) the perturbations as error states
    t : (T,) s, the comparison times (every ``MODEL_STEP_S``)
    reference : (P, T, 9) perturbed minus nominal SINS, navigation errors in state order
    lin : the nominal solution and its sensor outputs at every half model step:
        (pos [lat, lon, h], v_n, euler, w_ib_b, f_b), each (2T - 1, 3)
    floors : (9,) absolute floors of the relative measure, state units
    truth_error : (3,) max |nominal SINS - fitted truth|: horizontal position (m), velocity
        (m/s), attitude (rad) -- that the reference run itself follows the motion
    """

    labels: list[str]
    kind: list[str]
    x0: NDArray
    t: NDArray
    reference: NDArray
    lin: tuple[NDArray, ...]
    floors: NDArray
    truth_error: NDArray

    def predict(self, matrix: Callable = system_matrix) -> NDArray:
        """(P, T, 9) linear prediction ``Phi(t, t0) x0``, F = ``matrix(lin, LAYOUT_33)[0]``."""
        x = self.x0
        nav = L.navigation
        out = [x[nav].T]
        for step in _propagator(*self.lin, MODEL_STEP_S, matrix):
            x = step @ x
            out.append(x[nav].T)
        return np.transpose(np.array(out), (1, 0, 2))

    def relative_deviation(self, prediction: NDArray) -> NDArray:
        """(P, 9) max_t |prediction - reference| / max(max_t |reference|, floor)."""
        dev = np.abs(prediction - self.reference).max(axis=1)
        peak = np.maximum(np.abs(self.reference).max(axis=1), self.floors[None, :])
        return dev / peak


def _nav_names() -> list[str]:
    """``block/component`` of the nine navigation errors, in state order."""
    names = [""] * L.navigation.stop
    for block in ("position", "velocity", "attitude"):
        for comp in BLOCKS[block].components:
            names[L.pos(block, comp)] = f"{block}/{comp}"
    return names


def nav_errors(pos: NDArray, v_n: NDArray, c_nb: NDArray, nominal: tuple) -> NDArray:
    """Navigation errors (T, 9) of a run against the nominal run, in state order.

    pos (T, 3) [lat, lon, h]; v_n (T, 3); c_nb (T, 3, 3); ``nominal`` the same triple.
    """
    pos0, v0, c0 = nominal
    out = np.empty(pos.shape[:1] + (L.navigation.stop,))
    out[:, L.pos("position", "lon")] = pos[:, 1] - pos0[:, 1]
    out[:, L.pos("position", "lat")] = pos[:, 0] - pos0[:, 0]
    out[:, L.pos("position", "h")] = pos[:, 2] - pos0[:, 2]
    out[:, L.index["velocity"]] = v_n - v0
    d_euler = mat2euler(c_nb) - mat2euler(c0)
    # heading lives in [0, 2 pi) and roll in (-pi, pi]: an error across the cut is small
    for name in ("heading", "roll"):
        k = BLOCKS["attitude"].components.index(name)
        d_euler[:, k] = np.angle(np.exp(1j * d_euler[:, k]))
    out[:, L.index["attitude"]] = d_euler
    return out


def _rates(inc: NDArray, dt: NDArray, idx: NDArray) -> NDArray:
    """Sensor output at grid points ``idx``: centred mean of the increments either side."""
    before = np.clip(idx - 1, 0, len(dt) - 1)
    after = np.clip(idx, 0, len(dt) - 1)
    return (inc[before] + inc[after]) / (dt[before] + dt[after])[:, None]


def _propagator(
    pos: NDArray,
    v_n: NDArray,
    euler: NDArray,
    w_ib: NDArray,
    f_b: NDArray,
    step: float,
    matrix: Callable = system_matrix,
) -> NDArray:
    """RK4 step matrices (K, 33, 33) of x' = F(t) x from F at the nodes 0, 1/2, 1, 3/2, ...

    pos, v_n, euler, w_ib, f_b : (2K + 1, 3) the linearisation at the half-step nodes.
    """
    f = np.stack([
        matrix(Linearisation(p[0], p[2], v, e, w, fb), L)[0]
        for p, v, e, w, fb in zip(pos, v_n, euler, w_ib, f_b, strict=True)
    ])  # fmt: skip
    eye = np.eye(L.size)
    f0, fh, f1 = f[0:-1:2], f[1::2], f[2::2]
    k1 = f0
    k2 = fh @ (eye + 0.5 * step * k1)
    k3 = fh @ (eye + 0.5 * step * k2)
    k4 = f1 @ (eye + step * k3)
    return eye + step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _perturbations(lat: float, h: float) -> list[tuple[str, str, NDArray]]:
    """(label, kind, x0) for every run: initial navigation errors, then each instrument error."""
    m, _ = earth.principal_radii(lat)
    out = []
    for label, (block, comp, size) in INITIAL_ERRORS.items():
        x0 = np.zeros(L.size)
        # a position error quoted in metres becomes radians of latitude
        scale = 1.0 / (m + h) if (block, comp) == ("position", "lat") else 1.0
        x0[L.pos(block, comp)] = size * scale
        out.append((f"initial: {label}", "initial", x0))
    for block in INSTRUMENT_33:
        for comp in BLOCKS[block].components:
            x0 = np.zeros(L.size)
            x0[L.pos(block, comp)] = INSTRUMENT_ERRORS[block]
            out.append((f"{block}/{comp}", block, x0))
    return out


def _measured(inc: NDArray, dt: NDArray, bias: NDArray, scale: NDArray, mis: NDArray) -> NDArray:
    """Increments (K, 3) of one triad with these errors: ``(I + E) true + bias dt``."""
    if not (bias.any() or scale.any() or mis.any()):
        return inc
    # einsum, not matmul: a (K, 3) x (3, 3) product is too small to be worth BLAS threads
    return inc + np.einsum("ij,kj->ki", error_matrix(scale, mis), inc) + bias * dt[:, None]


def _distort(dtheta: NDArray, dvel: NDArray, dt: NDArray, x0: NDArray) -> tuple[NDArray, NDArray]:
    """Increments measured by an IMU with the instrument errors of ``x0``."""
    e = {b: x0[L.index[b]] for b in INSTRUMENT_33}
    return (
        _measured(dtheta, dt, e["gyro_bias"], e["gyro_scale"], e["gyro_misalignment"]),
        _measured(dvel, dt, e["accel_bias"], e["accel_scale"], e["accel_misalignment"]),
    )


@functools.cache
def runs(name: str) -> Runs:
    """Run the nominal and all perturbed SINS on motion ``name``."""
    traj = fit_trajectory(*motion(name, DURATION_S, margin_s=EDGE_MARGIN_S))
    n_steps = int(round(DURATION_S * SINS_RATE_HZ))
    grid = np.arange(n_steps + 1) / SINS_RATE_HZ
    dtheta, dvel = traj.increments(grid)
    dt = np.diff(grid)
    true0 = traj.at(np.array([0.0]))
    start = NavState.from_euler(true0.lat[0], true0.lon[0], true0.h[0], true0.v_n[0],
                                true0.euler[0])  # fmt: skip
    per_step = int(round(MODEL_STEP_S * SINS_RATE_HZ))
    if per_step % 2:
        raise ValueError("the model step must hold an even number of SINS steps")
    # grid indices of the comparison times and of the linearisation nodes (half steps)
    idx = np.arange(0, n_steps + 1, per_step)
    nodes = np.arange(0, n_steps + 1, per_step // 2)

    def run(state: NavState, th: NDArray, dv: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        tr = Strapdown(state).run(th, dv, dt)
        pos = np.vstack([[state.lat, state.lon, state.h], tr.pos])
        v_n = np.vstack([state.v_n[None, :], tr.v_n])
        c_nb = np.concatenate([state.c_nb[None], tr.c_nb])
        return pos, v_n, c_nb

    nominal_all = run(start, dtheta, dvel)
    nominal = tuple(a[idx] for a in nominal_all)
    pos_n, v_n, c_n = (a[nodes] for a in nominal_all)
    lin = (pos_n, v_n, mat2euler(c_n), _rates(dtheta, dt, nodes), _rates(dvel, dt, nodes))
    del nominal_all

    truth = traj.at(grid[idx])
    m, n = earth.principal_radii(truth.lat)
    horiz = np.hypot((nominal[0][:, 0] - truth.lat) * (m + truth.h),
                     (np.angle(np.exp(1j * (nominal[0][:, 1] - truth.lon))))
                     * (n + truth.h) * np.cos(truth.lat))  # fmt: skip
    d_att = mat2euler(nominal[2]) - truth.euler
    truth_error = np.array([
        horiz.max(),
        np.abs(nominal[1] - truth.v_n).max(),
        np.abs(np.angle(np.exp(1j * d_att))).max(),
    ])  # fmt: skip

    perts = _perturbations(start.lat, start.h)
    reference, x0s = [], []
    nav = L.navigation
    for _, kind, x0 in perts:
        if kind == "initial":
            d = x0[nav]
            state = NavState.from_euler(
                start.lat + d[L.pos("position", "lat")],
                start.lon + d[L.pos("position", "lon")],
                start.h + d[L.pos("position", "h")],
                start.v_n + d[L.index["velocity"]],
                true0.euler[0] + d[L.index["attitude"]],
            )
            th, dv = dtheta, dvel
        else:
            state = start
            th, dv = _distort(dtheta, dvel, dt, x0)
        pos, vel, c_nb = (a[idx] for a in run(state, th, dv))
        reference.append(nav_errors(pos, vel, c_nb, nominal))
        x0s.append(x0)

    m0, n0 = earth.principal_radii(start.lat)
    floors = np.empty(nav.stop)
    floors[L.pos("position", "lon")] = FLOOR_POSITION_M / ((n0 + start.h) * np.cos(start.lat))
    floors[L.pos("position", "lat")] = FLOOR_POSITION_M / (m0 + start.h)
    floors[L.pos("position", "h")] = FLOOR_POSITION_M
    floors[L.index["velocity"]] = FLOOR_VELOCITY_MPS
    floors[L.index["attitude"]] = FLOOR_ATTITUDE_RAD
    return Runs(
        labels=[p[0] for p in perts],
        kind=[p[1] for p in perts],
        x0=np.array(x0s).T,
        t=grid[idx],
        reference=np.array(reference),
        lin=lin,
        floors=floors,
        truth_error=truth_error,
    )


def agreement_table() -> dict[str, dict[str, float]]:
    """motion -> perturbation class -> max relative deviation (for reports)."""
    out = {}
    for name in MOTIONS:
        r = runs(name)
        rel = r.relative_deviation(r.predict()).max(axis=1)
        kind = np.array(r.kind)
        out[name] = {k: float(rel[kind == k].max()) for k in dict.fromkeys(r.kind)}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MOTIONS))
def test_error_model_propagation_matches_sins(name: str) -> None:
    r = runs(name)
    rel = r.relative_deviation(r.predict())
    names = _nav_names()
    bad = [
        f"{label}: {names[i]} deviates by {rel[p, i]:.1%} of its peak"
        for p, label in enumerate(r.labels)
        for i in np.flatnonzero(rel[p] > RTOL)
    ]
    assert not bad, f"{name}: linear prediction off the SINS difference:\n" + "\n".join(bad)


#: how closely the error-free SINS must follow the fitted motion over the run (it does to
#: ~3 mm, 1e-4 m/s and 1e-9 rad on the roll manoeuvre, the hardest of the nine)
TRUTH_TOL_POSITION_M = 0.05
TRUTH_TOL_VELOCITY_MPS = 1e-3
TRUTH_TOL_ATTITUDE_RAD = 1e-8


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MOTIONS))
def test_reference_run_follows_the_motion(name: str) -> None:
    # the nominal SINS is the linearisation point and stands for the truth: it must stay on the
    # fitted motion, i.e. the ideal increments are consistent with it
    horiz_m, vel_mps, att_rad = runs(name).truth_error
    assert horiz_m < TRUTH_TOL_POSITION_M, horiz_m
    assert vel_mps < TRUTH_TOL_VELOCITY_MPS, vel_mps
    assert att_rad < TRUTH_TOL_ATTITUDE_RAD, att_rad


def _published_eq_1(lin: Linearisation, layout=L) -> tuple[NDArray, NDArray]:
    """F with the published sign of the d phi term of eq. (1) (see fusion.error_model)."""
    f, g = system_matrix(lin, layout)
    lon, lat = L.pos("position", "lon"), L.pos("position", "lat")
    f[lon, lat] = -f[lon, lat]
    return f, g


def _published_eq_5(lin: Linearisation, layout=L) -> tuple[NDArray, NDArray]:
    """F with the published signs of the dv_E and dv_N terms of eq. (5).

    As printed, ``dv_H' = ... - dv_E (W_N + w_N) - v_E dw_N + dv_N (W_E + w_E) + v_N dw_E``;
    the Jacobian of ``-(2 W_ie + w_en) x v`` has the opposite sign on all four (with the
    notation's ``W + w`` read as 2 W_ie + w_en in the Coriolis terms).
    """
    f, g = system_matrix(lin, layout)
    up = L.pos("velocity", "up")
    for comp in ("north", "east"):
        col = L.pos("velocity", comp)
        f[up, col] = -f[up, col]
    return f, g


@pytest.mark.slow
@pytest.mark.parametrize("matrix", [_published_eq_1, _published_eq_5], ids=["eq1", "eq5"])
def test_comparison_rejects_the_published_signs(matrix: Callable) -> None:
    # the check has teeth: the two published signs the derivation corrects fail it by far
    r = runs("straight")
    assert r.relative_deviation(r.predict(matrix)).max() > 10.0 * RTOL


#: what the generators promise, checked on their samples
SPEED_TOL_MPS = 1e-9
#: bank against V psi'/g with psi' by fourth-order differences of the 1 Hz heading (error ~1e-4)
BANK_TOL_RAD = 3e-4


@pytest.mark.slow
def test_motions_are_the_methods_nine() -> None:
    assert [spec.number for spec in MOTIONS.values()] == list(range(1, 10))
    for name, spec in MOTIONS.items():
        s = motion(name, DURATION_S)
        assert s.t[0] == 0.0 and s.t[-1] == DURATION_S and np.all(np.diff(s.t) == 1.0)
        if spec.on_stand:
            assert not s.v_n.any() and np.ptp(s.lat) == 0.0 and np.ptp(s.h) == 0.0, name
    # (7) coordinated: tan(bank) = V psi' / g
    s = motion("turn", DURATION_S)
    speed = np.linalg.norm(s.v_n, axis=1)
    psi = np.unwrap(s.euler[:, 0])
    psi_dot = (-psi[4:] + 8.0 * psi[3:-1] - 8.0 * psi[1:-3] + psi[:-4]) / 12.0  # 1 s steps
    g = earth.normal_gravity(s.lat[0], s.h[0])
    bank = np.arctan(speed[2:-2] * psi_dot / g)
    assert np.abs(bank - s.euler[2:-2, 2]).max() < BANK_TOL_RAD
    assert np.abs(speed - speed[0]).max() < SPEED_TOL_MPS
    # (5) uniform: constant velocity vector on (N, H, E); (8) the climb ends level, higher
    s = motion("straight", DURATION_S)
    assert np.abs(s.v_n - s.v_n[0]).max() < SPEED_TOL_MPS
    s = motion("climb", DURATION_S)
    assert s.h[-1] > s.h[0] and abs(s.v_n[-1, 1]) < SPEED_TOL_MPS
