"""The simulated IMU: one unit's constant errors drawn from its profile, then noise, bias
instability and quantisation, applied to ideal increments block after block.

The error model itself (eqs. (10)-(15), ``measured = (I + E) true + D``) and the profiles are
in :mod:`fusion.profile`; on increments over a step dt the same holds with ``true ->
increment`` and ``D -> D dt``. On top come white noise (angle / velocity random walk), optional
bias instability (first-order Gauss-Markov) and optional quantisation (with the residual carried
to the next sample, as pulse-counting sensors do).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion.profile import Profile, Triad, error_matrix


def draw_errors(profile: Profile, rng: np.random.Generator) -> dict[str, NDArray]:
    """Draw the constant instrument errors of one unit: block name -> values (SI)."""
    return {name: rng.normal(0.0, sig) for name, sig in profile.sigmas().items()}


def _gauss_markov(
    n: int, dt: float, sigma: float, tau: float, rng: np.random.Generator, x0: NDArray | None
) -> NDArray:
    """(n, 3) first-order Gauss-Markov sequence from ``x0`` (a stationary start if None)."""
    from scipy.signal import lfilter

    a = np.exp(-dt / tau)
    if x0 is None:
        x0 = rng.normal(0.0, sigma, 3)
    drive = rng.normal(0.0, sigma * np.sqrt(1.0 - a * a), (n, 3))
    seq, _ = lfilter([1.0], [1.0, -a], drive, axis=0, zi=(a * x0)[None, :])
    return seq


def _quantise(inc: NDArray, q: float, carry: NDArray) -> NDArray:
    """Quantise increments, carrying the unreported residual to the next sample.

    ``carry`` (3,) is the residual left by the previous block; it is updated in place.
    """
    if q == 0.0:
        return inc
    total = carry + np.cumsum(inc, axis=0)
    counts = np.round(total / q)
    out = np.diff(counts, axis=0, prepend=0.0) * q
    carry[:] = total[-1] - counts[-1] * q
    return out


@dataclass
class ImuSimulator:
    """Applies one unit's errors to ideal increments, block after block, reproducibly.

    Parameters
    ----------
    profile : the error profile
    errors : drawn constants, by block name (see :func:`draw_errors`)
    rng : generator for the noise (its state advances block by block)
    """

    profile: Profile
    errors: dict[str, NDArray]
    rng: np.random.Generator

    def __post_init__(self) -> None:
        e = self.errors
        self._e_gyro = error_matrix(e["gyro_scale"], e["gyro_misalignment"])
        self._e_accel = error_matrix(e["accel_scale"], e["accel_misalignment"])
        self._carry = {"gyro": np.zeros(3), "accel": np.zeros(3)}
        self._gm_state = {"gyro": None, "accel": None}

    def apply(self, dtheta: NDArray, dvel: NDArray, dt: NDArray) -> tuple[NDArray, NDArray]:
        """Measured increments from ideal ones (K, 3), body axes; dt (K,) s."""
        out = []
        for kind, inc, e_mat, bias in (
            ("gyro", dtheta, self._e_gyro, self.errors["gyro_bias"]),
            ("accel", dvel, self._e_accel, self.errors["accel_bias"]),
        ):
            triad: Triad = getattr(self.profile, kind)
            # inc + inc E^T + D dt, in place (the sums and products of the textbook form, so
            # the same numbers, without its temporaries: this runs for every seed of a sweep)
            meas = inc @ e_mat.T
            meas += inc
            meas += np.multiply.outer(dt, bias)
            if triad.random_walk > 0.0:
                noise = self.rng.normal(0.0, 1.0, inc.shape)
                noise *= (triad.random_walk * np.sqrt(dt))[:, None]
                meas += noise
            if triad.bias_instability > 0.0:
                meas += self._instability(kind, triad, dt) * dt[:, None]
            out.append(_quantise(meas, triad.quantisation, self._carry[kind]))
        return out[0], out[1]

    def _instability(self, kind: str, triad: Triad, dt: NDArray) -> NDArray:
        seq = _gauss_markov(
            len(dt),
            float(np.median(dt)),
            triad.bias_instability,
            triad.correlation_time,
            self.rng,
            self._gm_state[kind],
        )
        self._gm_state[kind] = seq[-1]
        return seq
