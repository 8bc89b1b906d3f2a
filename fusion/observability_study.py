"""The nine-motion study's quantities (sensor errors, navigation-frame errors, the common
rotation) and its models (nominal and filter-model linearisations), on the observability
matrices of :mod:`fusion.observability`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.blas_threads import single_threaded_blas
from fusion.error_model import sensor_error_jacobian, system_matrices
from fusion.observability import (
    Linearised,
    gnss_used_per_step,
    linearise,
    rk4_transitions,
    window_matrix,
)
from fusion.rotation import (
    euler2mat,
    euler2mat_derivatives,
    skew,
)
from fusion.states import BLOCKS, INSTRUMENT_33, Layout

#: the six total sensor errors of eqs. (10)-(15), body axes
SENSOR_ERRORS = ("gyro/x", "gyro/y", "gyro/z", "accel/x", "accel/y", "accel/z")


SENSOR_ERROR_SYMBOLS = ("dw_x", "dw_y", "dw_z", "da_x", "da_y", "da_z")


def sensor_error_rows(w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> NDArray:
    """The six total sensor errors (dw_x..dw_z, da_x..da_z) as rows over the states (6, n).

    Eqs. (10)-(15) at the given sensor outputs (the motion's mean): each total error is the
    linear combination of its triad's bias, scale factor and misalignments (only the blocks the
    layout has; with 15 states, the biases alone).

    Parameters
    ----------
    w_ib_b : (3,) rad/s; f_b : (3,) m/s^2; layout : state layout
    """
    out = np.zeros((6, layout.size))
    for row0, triad, u in ((0, "gyro", w_ib_b), (3, "accel", f_b)):
        jac = sensor_error_jacobian(np.asarray(u, dtype=float))
        for kind, cols in (
            ("bias", slice(0, 3)),
            ("scale", slice(3, 6)),
            ("misalignment", slice(6, 12)),
        ):
            name = f"{triad}_{kind}"
            if layout.has(name):
                out[row0 : row0 + 3, layout.index[name]] = jac[:, cols]
    return out


#: the total sensor errors projected on the geographic axes: gyro drift and accelerometer
#: error north, up, east (the classic stationary-alignment quantities)
NAVIGATION_FRAME_ERRORS = ("eps_N", "eps_H", "eps_E", "da_N", "da_H", "da_E")


def navigation_frame_rows(euler: NDArray, w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> NDArray:
    """The total sensor errors on geographic axes, ``C_nb`` times :func:`sensor_error_rows`,
    as rows over the states (6, n): eps_N, eps_H, eps_E, da_N, da_H, da_E."""
    rows = sensor_error_rows(w_ib_b, f_b, layout)
    c_nb = euler2mat(euler)
    return np.vstack([c_nb @ rows[0:3], c_nb @ rows[3:6]])


def common_rotation_basis(euler: NDArray, layout: Layout) -> NDArray:
    """The error states of a rotation common to both sensor triads (n, 3), state units.

    Rotating the whole unit by a small eps (sensor axes ``(I - [eps x]) b``) gives each triad
    the misalignments ``m_ij = eps_j`` (eqs. (10)-(15)); an INS started on the rotated axes
    carries the attitude error ``C_nb (I + [eps x])`` and navigates exactly like the true one,
    so these three directions never show in position or velocity: they are unobservable on
    every motion. Zero columns if the layout has no misalignments.

    Parameters
    ----------
    euler : (3,) rad, the attitude at the reference time; layout : state layout
    """
    out = np.zeros((layout.size, 3))
    if not (layout.has("gyro_misalignment") and layout.has("accel_misalignment")):
        return out
    c_nb = euler2mat(euler)
    dc = euler2mat_derivatives(euler)  # (3 angles, 3, 3)
    basis = dc.reshape(3, 9).T  # d vec(C) / d euler
    pairs = BLOCKS["gyro_misalignment"].components
    for j in range(3):
        eps = np.eye(3)[j]
        d_euler = np.linalg.lstsq(basis, (c_nb @ skew(eps)).reshape(9), rcond=None)[0]
        out[layout.index["attitude"], j] = d_euler
        for block in ("gyro_misalignment", "accel_misalignment"):
            for k, pair in enumerate(pairs):
                # m_ij = eps_j: the rotation about axis j seen by sensitive axis i
                out[layout.index[block].start + k, j] = eps["xyz".index(pair[1])]
    return out


def quantity_rows(w_ib_b: NDArray, f_b: NDArray, layout: Layout) -> tuple[list[str], NDArray]:
    """The 30 quantities of the study (6 total sensor errors, then the instrument errors).

    Returns
    -------
    names : sensor errors as ``sensor/gyro/x`` ..., instrument errors by layout name;
    rows : (q, n) each quantity as a row over the states, state units
    """
    names = [f"sensor/{s}" for s in SENSOR_ERRORS]
    rows = [sensor_error_rows(w_ib_b, f_b, layout)]
    eye = np.eye(layout.size)
    for block in layout.instrument_blocks:
        if block not in INSTRUMENT_33:
            continue
        idx = layout.index[block]
        names += [f"{block}/{c}" for c in BLOCKS[block].components]
        rows.append(eye[idx])
    return names, np.vstack(rows)


def nominal_linearisation(traj, t: NDArray, used: NDArray, profile, layout: Layout) -> Linearised:
    """The scaled model along the nominal motion at the steps ending at ``t`` (S,).

    F at every step end and midpoint from the true motion and its exact sensor outputs, RK4
    transitions; H at the step ends. Along the nominal motion exactly unobservable directions
    stay at rounding level (~1e-14 of s_max) or RK4's (<= 1e-9), instead of being lifted by
    sensor noise and discretisation as along the filter's own model.

    Parameters
    ----------
    traj : an :class:`ingest.trajectory.Trajectory` (``at(t)`` with ``sensed()``); t : (S,) s,
    the step ends; used : (S,) bool, a fix at the step; profile : the scales; layout : states
    """
    step = float(np.median(np.diff(t)))
    nodes = np.r_[t[0] - step, np.repeat(t, 2)]
    nodes[1::2] -= 0.5 * step
    mo = traj.at(nodes)
    f_b, w_b = mo.sensed()
    f = system_matrices(mo.lat, mo.h, mo.v_n, mo.euler, w_b, f_b, layout)
    end = slice(2, None, 2)
    lin = linearise(
        t,
        mo.lat[end],
        mo.h[end],
        mo.v_n[end],
        mo.euler[end],
        w_b[end],
        f_b[end],
        used,
        profile,
        layout,
    )
    lin.phi = rk4_transitions(f, step)
    return lin


def filter_model_linearisation(result, profile) -> Linearised:
    """The model exactly as the filter used it: step-mean sensor outputs, second-order Phi."""
    nav, sensed = result.lin_nav, result.sensed
    return linearise(
        result.t,
        nav.lat,
        nav.h,
        nav.v_n,
        nav.euler,
        sensed["w_ib_b"],
        sensed["f_b"],
        gnss_used_per_step(result),
        profile,
        result.filt.layout,
    )


@single_threaded_blas()
def common_rotation_residual(
    lin: Linearised, euler_end: NDArray, m: NDArray | None = None
) -> NDArray:
    """|M q| / s_max for the orthonormalised common-rotation directions q (3,), scaled units:
    how far a model lifts the rotation common to both triads (:func:`common_rotation_basis`)
    out of the null space. ``m``: the window matrix of ``lin`` if already built."""
    m = window_matrix(lin) if m is None else m
    basis = common_rotation_basis(euler_end, lin.layout) / lin.sigma_x[:, None]
    if not np.any(basis):
        return np.zeros(3)
    q, _ = np.linalg.qr(basis)
    s_max = np.linalg.norm(m, 2)
    return np.linalg.norm(m @ q, axis=0) / s_max
