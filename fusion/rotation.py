"""Rotations between the body frame (X fwd, Y up, Z right) and the geographic frame (N, H, E).

``euler2mat`` and ``mat2euler`` implement ``C_nb = R_H(-psi) R_E(theta) R_X(gamma)`` (see the
package docstring). Everything broadcasts over leading axes; Euler triples are (psi, theta,
gamma) in rad, matrices have trailing shape (3, 3).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_pi(angle: ArrayLike) -> NDArray:
    """Angles (rad) into (-pi, pi]; angles already inside come back bit for bit (a longitude
    or a heading difference; the antimeridian and +-pi map to +pi)."""
    a = np.asarray(angle, dtype=float)
    inside = (a > -np.pi) & (a <= np.pi)
    return np.where(inside, a, np.pi - np.mod(np.pi - a, 2.0 * np.pi))


def wrap_2pi(angle: ArrayLike) -> NDArray:
    """Angles (rad) into [0, 2 pi) (a heading); angles already inside come back bit for bit."""
    a = np.asarray(angle, dtype=float)
    out = np.where((a >= 0.0) & (a < 2.0 * np.pi), a, np.mod(a, 2.0 * np.pi))
    # mod rounds a tiny negative angle up to 2 pi itself, which is outside the range.
    return np.where(out >= 2.0 * np.pi, 0.0, out)


def skew(v: ArrayLike) -> NDArray:
    """Cross-product matrix ``[v x]`` so that ``skew(a) @ b == cross(a, b)``; shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _factors(euler: ArrayLike):
    e = np.asarray(euler, dtype=float)
    psi, th, ga = e[..., 0], e[..., 1], e[..., 2]
    return np.cos(psi), np.sin(psi), np.cos(th), np.sin(th), np.cos(ga), np.sin(ga)


def euler2mat(euler: ArrayLike) -> NDArray:
    """C_nb from (psi, theta, gamma), rad; shape (..., 3, 3)."""
    cp, sp, ct, st, cg, sg = _factors(euler)
    c = np.empty(np.shape(cp) + (3, 3))
    c[..., 0, 0] = cp * ct
    c[..., 0, 1] = -cp * st * cg - sp * sg
    c[..., 0, 2] = cp * st * sg - sp * cg
    c[..., 1, 0] = st
    c[..., 1, 1] = ct * cg
    c[..., 1, 2] = -ct * sg
    c[..., 2, 0] = sp * ct
    c[..., 2, 1] = cp * sg - sp * st * cg
    c[..., 2, 2] = sp * st * sg + cp * cg
    return c


@numba.njit(cache=True, inline="always")
def euler2mat_into(psi: float, theta: float, gamma: float, out: NDArray) -> None:
    """:func:`euler2mat` of one triple, written into ``out`` (3, 3): for the compiled kernels."""
    cp, sp, ct, st = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    out[0, 0], out[0, 1], out[0, 2] = cp * ct, -cp * st * cg - sp * sg, cp * st * sg - sp * cg
    out[1, 0], out[1, 1], out[1, 2] = st, ct * cg, -ct * sg
    out[2, 0], out[2, 1], out[2, 2] = sp * ct, cp * sg - sp * st * cg, sp * st * sg + cp * cg


@numba.njit(cache=True, inline="always")
def mat3_mul_into(a: NDArray, b: NDArray, out: NDArray) -> None:
    """``out = a @ b`` for 3 x 3 matrices, element by element (no BLAS call, no temporary)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@numba.njit(cache=True, inline="always")
def mat3_vec_into(a: NDArray, x: NDArray, out: NDArray) -> None:
    """``out = a @ x`` for a 3 x 3 matrix and a 3-vector, element by element."""
    for i in range(3):
        out[i] = a[i, 0] * x[0] + a[i, 1] * x[1] + a[i, 2] * x[2]


@numba.njit(cache=True, inline="always")
def skew_into(x: float, y: float, z: float, out: NDArray) -> None:
    """:func:`skew` of ``(x, y, z)`` written into ``out`` (3, 3)."""
    out[0, 0], out[0, 1], out[0, 2] = 0.0, -z, y
    out[1, 0], out[1, 1], out[1, 2] = z, 0.0, -x
    out[2, 0], out[2, 1], out[2, 2] = -y, x, 0.0


def mat2euler(c_nb: ArrayLike) -> NDArray:
    """(psi, theta, gamma) in rad from C_nb; psi in [0, 2 pi), shape (..., 3)."""
    c = np.asarray(c_nb, dtype=float)
    if c.ndim == 2:  # one matrix (the filter's per-step case): scalar maths, no stacking
        psi = math.atan2(c[2, 0], c[0, 0]) % (2.0 * math.pi)
        theta = math.atan2(c[1, 0], math.hypot(c[0, 0], c[2, 0]))
        return np.array([psi, theta, math.atan2(-c[1, 2], c[1, 1])])
    psi = np.arctan2(c[..., 2, 0], c[..., 0, 0])
    theta = np.arctan2(c[..., 1, 0], np.hypot(c[..., 0, 0], c[..., 2, 0]))
    gamma = np.arctan2(-c[..., 1, 2], c[..., 1, 1])
    return np.stack([np.mod(psi, 2.0 * np.pi), theta, gamma], axis=-1)


@numba.njit(cache=True, inline="always")
def mat2euler_into(c_nb: NDArray, out: NDArray) -> None:
    """:func:`mat2euler` of one matrix, written into ``out`` (3,): for the compiled kernels."""
    out[0] = np.arctan2(c_nb[2, 0], c_nb[0, 0]) % (2.0 * np.pi)
    out[1] = np.arctan2(c_nb[1, 0], np.hypot(c_nb[0, 0], c_nb[2, 0]))
    out[2] = np.arctan2(-c_nb[1, 2], c_nb[1, 1])


@numba.njit(cache=True, inline="always")
def wrap_pi_one(angle: float) -> float:
    """:func:`wrap_pi` of one angle, for the compiled kernels (the same result, bit for bit)."""
    if -np.pi < angle <= np.pi:
        return angle
    return np.pi - (np.pi - angle) % (2.0 * np.pi)


def euler2mat_derivatives(euler: ArrayLike) -> NDArray:
    """dC_nb/d(psi, theta, gamma); shape (..., 3, 3, 3), the first trailing axis the angle."""
    e = np.asarray(euler, dtype=float)
    c = euler2mat(e)
    cp, sp, ct, st, cg, sg = _factors(e)
    # C = R_H(-psi) R_E(theta) R_X(gamma): each factor's generator, moved to the outside.
    out = np.empty(e.shape[:-1] + (3, 3, 3))
    out[..., 0, :, :] = -skew(np.broadcast_to(np.eye(3)[1], e.shape)) @ c
    axis_e = np.stack([-sp, np.zeros_like(sp), cp], axis=-1)  # R_H(-psi) e_E
    out[..., 1, :, :] = skew(axis_e) @ c
    out[..., 2, :, :] = c @ skew(np.broadcast_to(np.eye(3)[0], e.shape))
    return out


def body_rate_to_euler_rate(euler: ArrayLike) -> NDArray:
    """Matrix E with (psi', theta', gamma') = E @ w_nb_b; shape (..., 3, 3).

    From ``w_nb_b = (gamma' - psi' sin theta, -psi' cos theta cos gamma + theta' sin gamma,
    psi' cos theta sin gamma + theta' cos gamma)``.
    """
    _, _, ct, st, cg, sg = _factors(euler)
    m = np.zeros(np.shape(ct) + (3, 3))
    m[..., 0, 1], m[..., 0, 2] = -cg / ct, sg / ct
    m[..., 1, 1], m[..., 1, 2] = sg, cg
    m[..., 2, 0] = 1.0
    m[..., 2, 1], m[..., 2, 2] = -st * cg / ct, st * sg / ct
    return m


def body_rate_to_euler_rate_derivatives(euler: ArrayLike) -> NDArray:
    """dE/d(psi, theta, gamma); shape (..., 3, 3, 3), the first trailing axis the angle."""
    _, _, ct, st, cg, sg = _factors(euler)
    out = np.zeros(np.shape(ct) + (3, 3, 3))
    # d/dtheta
    out[..., 1, 0, 1], out[..., 1, 0, 2] = -cg * st / ct**2, sg * st / ct**2
    out[..., 1, 2, 1], out[..., 1, 2, 2] = -cg / ct**2, sg / ct**2
    # d/dgamma
    out[..., 2, 0, 1], out[..., 2, 0, 2] = sg / ct, cg / ct
    out[..., 2, 1, 1], out[..., 2, 1, 2] = cg, -sg
    out[..., 2, 2, 1], out[..., 2, 2, 2] = st * sg / ct, st * cg / ct
    return out


def euler_rate_to_body_rate(euler: ArrayLike, euler_rate: ArrayLike) -> NDArray:
    """w_nb_b (rad/s, shape (..., 3)) from Euler angles and their rates."""
    _, _, ct, st, cg, sg = _factors(euler)
    r = np.asarray(euler_rate, dtype=float)
    dpsi, dth, dga = r[..., 0], r[..., 1], r[..., 2]
    return np.stack(
        [dga - dpsi * st, -dpsi * ct * cg + dth * sg, dpsi * ct * sg + dth * cg], axis=-1
    )


def rotvec2mat(rv: ArrayLike) -> NDArray:
    """Rodrigues: the rotation matrix exp([rv x]); shape (..., 3, 3)."""
    rv = np.asarray(rv, dtype=float)
    a2 = np.sum(rv * rv, axis=-1)[..., None, None]
    small = a2 < 1e-12
    a = np.sqrt(a2)
    s1 = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(a) / np.where(small, 1, a))
    s2 = np.where(
        small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1 - np.cos(a)) / np.where(small, 1, a2)
    )
    k = skew(rv)
    return np.eye(3) + s1 * k + s2 * (k @ k)
