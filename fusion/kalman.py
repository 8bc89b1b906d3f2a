"""Kalman filter steps, compiled: prediction through the second-order transition and the
Joseph-form update (numpydoc shapes: n states, m measurements).

Both work in place on the caller's x (n,) and P (n, n) and use the structure of this filter's
model to skip products with known zeros; ``tests/reference_filter.py`` holds the textbook numpy
forms they are tested against (through the whole filter, ``tests/test_filter_kernel.py``).

At these sizes (n = 33, m = 6) the cost is the number of products and temporaries: the large
products go to BLAS once each, gathers and the m-sized algebra (S's LU) are element loops.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion.error_model import compiled, process_noise, transition


@compiled
def predict(x, p, fdt, gq, q_states, dt, n_nav) -> NDArray:
    """x, P through ``Phi`` (:func:`fusion.error_model.transition`) and the trapezoidal Q
    (:func:`fusion.error_model.process_noise`) plus the bias random walks, in place; returns Phi.

    Parameters
    ----------
    x : (n,); p : (n, n); fdt : (n, n) F dt; gq : (n_nav, n_nav) G Qc G^T over the navigation
    rows; q_states : (n,) random-walk densities; dt : s; n_nav : navigation states (F's and G's
    only non-zero rows, so Phi = [[A, B], [0, I]] and only its first n_nav rows need products)

    With W = Phi[:n_nav] P (n_nav, n), the new P is W Phi[:n_nav]^T + Q on the navigation
    block, W on the navigation-instrument block (and its transpose), P on the instrument block.
    """
    n = len(x)
    phi = transition(fdt, n_nav)
    q_nav = process_noise(np.ascontiguousarray(phi[:n_nav, :n_nav]), gq, dt)
    phi_nav = np.ascontiguousarray(phi[:n_nav])
    x_nav = phi_nav @ x
    w = phi_nav @ p
    nav = w @ phi_nav.T
    for i in range(n_nav):
        x[i] = x_nav[i]
        for j in range(n_nav):
            nav[i, j] += 0.5 * (q_nav[i, j] + q_nav[j, i])
        nav[i, i] += q_states[i] * dt
    for i in range(n_nav):
        for j in range(n_nav):
            p[i, j] = 0.5 * (nav[i, j] + nav[j, i])
        for j in range(n_nav, n):
            p[i, j] = w[i, j]
            p[j, i] = w[i, j]
    for i in range(n_nav, n):
        p[i, i] += q_states[i] * dt
    return phi


@compiled
def _lu_into(s, lu, piv):
    """LU factors of ``s`` (m, m) with partial pivoting (as LAPACK's getrf) into ``lu``, the
    row interchanges into ``piv`` (m,) int."""
    m = s.shape[0]
    for i in range(m):
        for j in range(m):
            lu[i, j] = s[i, j]
    for c in range(m):
        best = c
        for i in range(c + 1, m):
            if abs(lu[i, c]) > abs(lu[best, c]):
                best = i
        piv[c] = best
        if best != c:
            for j in range(m):
                lu[c, j], lu[best, j] = lu[best, j], lu[c, j]
        for i in range(c + 1, m):
            lu[i, c] /= lu[c, c]
            for j in range(c + 1, m):
                lu[i, j] -= lu[i, c] * lu[c, j]


@compiled
def _lu_solve(lu, piv, b):
    """``b = S^-1 b`` in place for ``b`` (m, k) from :func:`_lu_into`'s factors of S."""
    m = lu.shape[0]
    for c in range(m):
        if piv[c] != c:
            for j in range(b.shape[1]):
                b[c, j], b[piv[c], j] = b[piv[c], j], b[c, j]
    for i in range(m):
        for c in range(i):
            for j in range(b.shape[1]):
                b[i, j] -= lu[i, c] * b[c, j]
    for i in range(m - 1, -1, -1):
        for c in range(i + 1, m):
            for j in range(b.shape[1]):
                b[i, j] -= lu[i, c] * b[c, j]
        for j in range(b.shape[1]):
            b[i, j] /= lu[i, i]


@compiled
def update(x, p, z, h, r, cols, nu, s_sigma) -> float:
    """Joseph-form update of x, P in place; returns the NIS ``nu^T S^-1 nu`` and writes the
    innovation ``nu`` (m,) and the square root of S's diagonal ``s_sigma`` (m,).

    H (m, n) is zero outside the columns ``cols`` (the GNSS rows see only navigation errors,
    the baro row height and baro offset), so every product with H runs over those columns
    only, and the Joseph form is grouped around the (n, m) factors:
    (I - K H) P (I - K H)^T + K R K^T = A - (A H^T - K R) K^T with A = P - K (H P): the same
    matrix, with no (n, n) product other than the two of rank m.
    """
    m, n, nc = len(z), len(x), len(cols)
    hc = np.empty((m, nc))
    for i in range(m):
        for c in range(nc):
            hc[i, c] = h[i, cols[c]]
    # H P (m, n) and S = H P H^T + R
    pc = np.empty((nc, n))
    for c in range(nc):
        for j in range(n):
            pc[c, j] = p[cols[c], j]
    hp = hc @ pc
    s = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for c in range(nc):
                acc += hp[i, cols[c]] * hc[j, c]
            s[i, j] = acc + r[i, j]
    lu, piv = np.empty((m, m)), np.empty(m, dtype=np.int64)
    _lu_into(s, lu, piv)
    kt = hp.copy()  # K^T = S^-1 H P (m, n)
    _lu_solve(lu, piv, kt)
    for i in range(m):
        acc = 0.0
        for c in range(nc):
            acc += hc[i, c] * x[cols[c]]
        nu[i] = z[i] - acc
        s_sigma[i] = np.sqrt(s[i, i])
    # A = P - K (H P), then P+ = A (I - K H)^T + K R K^T = A - (A H^T - K R) K^T
    k = np.ascontiguousarray(kt.T)
    k_hp = k @ hp
    ac = np.empty((n, nc))
    for i in range(n):
        for c in range(nc):
            ac[i, c] = p[i, cols[c]] - k_hp[i, cols[c]]
    a_ht = ac @ hc.T
    a_ht -= k @ r
    a_ht_kt = a_ht @ kt
    for i in range(n):
        for l in range(m):
            x[i] += kt[l, i] * nu[l]
    # P+ = (A - (A H^T - K R) K^T + its transpose) / 2, pair by pair in place
    for i in range(n):
        for j in range(i, n):
            upper = p[i, j] - k_hp[i, j] - a_ht_kt[i, j]
            lower = p[j, i] - k_hp[j, i] - a_ht_kt[j, i]
            p[i, j] = p[j, i] = 0.5 * (upper + lower)
    s_inv_nu = np.empty((m, 1))
    for i in range(m):
        s_inv_nu[i, 0] = nu[i]
    _lu_solve(lu, piv, s_inv_nu)
    nis = 0.0
    for i in range(m):
        nis += nu[i] * s_inv_nu[i, 0]
    return nis
