"""Kalman filter steps, compiled: prediction through the second-order transition and the
Joseph-form update (numpydoc shapes: n states, m measurements).

Both work in place on the caller's x (n,) and P (n, n) and use the structure of this filter's
model to skip products with known zeros; ``tests/reference_filter.py`` holds the textbook numpy
forms they are tested against (through the whole filter, ``tests/test_filter_kernel.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import compiled, process_noise, transition


@compiled
def _symmetrise_into(a, out):
    """``out = (a + a^T) / 2`` (n, n), element by element."""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (a[i, j] + a[j, i])


@compiled
def predict(x, p, fdt, gq, q_states, dt, n_nav) -> NDArray:
    """x, P through ``Phi`` (:func:`fusion.error_model.transition`) and the trapezoidal Q
    (:func:`fusion.error_model.process_noise`) plus the bias random walks, in place; returns Phi.

    Parameters
    ----------
    x : (n,); p : (n, n); fdt : (n, n) F dt; gq : (n_nav, n_nav) G Qc G^T over the navigation
    rows; q_states : (n,) random-walk densities; dt : s; n_nav : navigation states (F's and G's
    only non-zero rows, so Phi = [[A, B], [0, I]] and only its first n_nav rows need products)
    """
    n = len(x)
    phi = transition(fdt, n_nav)
    a = np.ascontiguousarray(phi[:n_nav, :n_nav])
    q_nav = process_noise(a, gq, dt)
    phi_nav = np.ascontiguousarray(phi[:n_nav])
    # element loops rather than slice assignments: the same values, and numba compiles no
    # shape-checking (with its error-message formatting) for each assignment
    x_nav = phi_nav @ x
    p_rows = phi_nav @ p
    for i in range(n_nav):
        x[i] = x_nav[i]
    tmp = p.copy()
    for i in range(n_nav):
        for j in range(n):
            tmp[i, j] = p_rows[i, j]
    p_cols = tmp @ phi_nav.T
    p_new = tmp.copy()
    for i in range(n):
        for j in range(n_nav):
            p_new[i, j] = p_cols[i, j]
    for i in range(n_nav):
        for j in range(n_nav):
            p_new[i, j] += 0.5 * (q_nav[i, j] + q_nav[j, i])
    for i in range(n):
        p_new[i, i] += q_states[i] * dt
    _symmetrise_into(p_new, p)
    return phi


@compiled
def update(x, p, z, h, r, cols, nu, s_sigma) -> float:
    """Joseph-form update of x, P in place; returns the NIS ``nu^T S^-1 nu`` and writes the
    innovation ``nu`` (m,) and the square root of S's diagonal ``s_sigma`` (m,).

    H (m, n) is zero outside the columns ``cols`` (the GNSS rows see only navigation errors,
    the baro row height and baro offset), so every product with H or K H runs over those
    columns only: (I - K H) P (I - K H)^T = A - A[:, c] (K H[:, c])^T with A = P - K H[:, c]
    P[c, :], the same matrix in a third of the operations.
    """
    hc = np.ascontiguousarray(h[:, cols])
    pc = np.ascontiguousarray(p[cols, :])
    hp = hc @ pc
    s = np.ascontiguousarray(hp[:, cols]) @ hc.T + r
    k = np.linalg.solve(s, hp).T
    nu_new = z - hc @ x[cols]
    for i in range(len(nu)):
        nu[i] = nu_new[i]
    khc = k @ hc
    a = p - khc @ pc
    p_new = a - np.ascontiguousarray(a[:, cols]) @ khc.T + k @ r @ k.T
    dx = k @ nu
    for i in range(len(x)):
        x[i] += dx[i]
    _symmetrise_into(p_new, p)
    for i in range(len(nu)):
        s_sigma[i] = np.sqrt(s[i, i])
    # a one-column 2-D right-hand side: the same LAPACK call as a vector, one specialisation less
    s_inv_nu = np.linalg.solve(s, np.ascontiguousarray(nu).reshape((len(nu), 1)))
    return nu @ s_inv_nu[:, 0]
